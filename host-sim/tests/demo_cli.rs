//! `embex demo`: every file exists and parses (JSON lines, frames that decode to the same
//! records, valid SVG, decodable PNG), and a seeded run is reproducible.

use embex_io::frames::{decode_stream, record_json};
use std::path::Path;
use std::process::Command;

fn run_demo(args: &[&str], out: &Path) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_embex"))
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    String::from_utf8(run.stdout).unwrap()
}

fn demo(out: &Path) -> String {
    run_demo(&["cartpole", "--episodes", "2", "--seed", "5", "--buffer", "16", "--steps", "40"], out)
}

/// Checks every file of a demo run in `dir`: `records` log records with `features` inputs whose
/// action names are among `actions`, DeepSHAP first; at least `min_plots` SVG + PNG pairs.
fn check_files(dir: &Path, records: usize, features: usize, actions: &[&str], min_plots: usize) {
    let a = dir;
    // JSON lines: a DeepSHAP record per explained step, then exact Shapley where computed,
    // identical to the frames.
    let jsonl = std::fs::read_to_string(a.join("explanations.jsonl")).unwrap();
    let json: Vec<serde_json::Value> = jsonl.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(json.len(), records);
    let frames = decode_stream(&std::fs::read(a.join("explanations.frames")).unwrap());
    assert_eq!((frames.damaged.len(), frames.trailing, frames.missing.len()), (0, 0, 0));
    assert_eq!(frames.records.len(), json.len());
    for ((seq, r), j) in frames.records.iter().zip(&json) {
        let mut j = j.clone();
        let obj = j.as_object_mut().unwrap();
        assert_eq!(obj.remove("observation").unwrap().as_array().unwrap().len(), features);
        let action = obj.remove("action_name").unwrap();
        assert!(actions.contains(&action.as_str().unwrap()), "{action}");
        // Through JSON text both ways, so f32 values compare as the log prints them.
        let decoded: serde_json::Value = serde_json::from_str(&record_json(*seq, r).to_string()).unwrap();
        assert_eq!(decoded, j);
        // Efficiency: base + sum(phi) = prediction.
        let sum: f32 = r.attributions.iter().sum();
        assert!(
            (r.base_value + sum - r.prediction()).abs() < 1e-3 * r.prediction().abs().max(1.0),
            "record {seq}"
        );
    }
    let methods: Vec<&str> = json.iter().take(2).map(|j| j["method"].as_str().unwrap()).collect();
    assert_eq!(methods, ["deepshap", "exact"]);

    let baselines: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("baselines.json")).unwrap()).unwrap();
    let agreement = baselines["agreement"].as_array().unwrap();
    assert_eq!(agreement.len(), 6);
    for g in agreement {
        let (top1, tau) = (g["top1"].as_f64().unwrap(), g["kendall_tau"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&top1) && (-1.0..=1.0).contains(&tau), "{g}");
    }
    serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(a.join("run.json")).unwrap()).unwrap();

    let mut svgs = 0;
    for entry in std::fs::read_dir(a).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) == Some("svg") {
            let text = std::fs::read_to_string(&path).unwrap();
            let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(doc.root_element().tag_name().name(), "svg");
            assert!(doc.descendants().any(|n| n.has_tag_name("text")), "{}", path.display());
            // No label is a signed zero ("-0", "-0.0", ...).
            for text in doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()) {
                let digits = text.trim().strip_prefix('-').unwrap_or("x");
                assert!(
                    !digits.bytes().all(|c| c == b'0' || c == b'.'),
                    "{}: label {text:?}",
                    path.display()
                );
            }
            let png_path = path.with_extension("png");
            let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png_path).unwrap()));
            let mut reader = decoder.read_info().unwrap();
            let mut buf = vec![0; reader.output_buffer_size()];
            let info = reader.next_frame(&mut buf).unwrap();
            assert!(info.width >= 800 && info.height >= 300, "{}", png_path.display());
            svgs += 1;
        }
    }
    assert!(svgs >= min_plots, "{svgs} plots");
}

#[test]
fn demo_files_parse_and_a_seeded_run_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let stdout = demo(&a);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines[0], "mean return: 500.00 over 2 episodes", "{stdout}");
    assert!(lines[1].starts_with("top features: ") && lines[1].contains("(mean|phi|="), "{stdout}");
    assert!(lines[2].starts_with("baselines vs reservoir buffer: "), "{stdout}");

    // summary, baselines, 4 trajectories, at least 2 force plots.
    check_files(&a, 80, 4, &["push left", "push right"], 8);
    for name in ["summary.svg", "baselines.svg", "trajectory_pole_angle.svg"] {
        assert!(a.join(name).exists(), "{name}");
    }

    // The same seed gives the same logs and plots.
    demo(&b);
    for name in [
        "explanations.jsonl",
        "explanations.frames",
        "baselines.json",
        "run.json",
        "summary.svg",
        "summary.png",
    ] {
        assert_eq!(std::fs::read(a.join(name)).unwrap(), std::fs::read(b.join(name)).unwrap(), "{name}");
    }
}

#[test]
fn demo_lunarlander_files_parse() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // The shipped DQN; exact Shapley on every 10th step (0, 10, 20) by default.
    let stdout = run_demo(&["lunarlander", "--episodes", "1", "--steps", "30", "--seed", "3"], &out);
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(lines[0].starts_with("mean return: ") && lines[0].ends_with(" over 1 episodes"), "{stdout}");
    assert!(lines[1].starts_with("top features: ") && lines[1].contains("(mean|phi|="), "{stdout}");
    assert!(lines[2].starts_with("baselines vs reservoir buffer: "), "{stdout}");
    assert!(lines[3].starts_with("exact Shapley: every 10th step (3 of 30 steps"), "{stdout}");
    // summary, baselines, 8 trajectories, at least 2 force plots.
    check_files(&out, 33, 8, &["noop", "fire left", "fire main", "fire right"], 12);
    for name in
        ["summary.svg", "baselines.svg", "trajectory_angular_velocity.svg", "trajectory_left_leg_contact.png"]
    {
        assert!(out.join(name).exists(), "{name}");
    }
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["policy"], "fixtures/mlp/lunarlander_dqn_trained/model.safetensors (built in)");
    assert_eq!(run["explained_episode"]["steps_exact"], 3);
}

#[test]
fn demo_goal_prints_sr_and_spl_and_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = run_demo(&["goal", "--episodes", "3"], dir.path());
    let first = stdout.lines().next().unwrap();
    assert!(
        first.starts_with("goal rule: SR=")
            && first.contains(" SPL=")
            && first.ends_with("(3 episodes; expert SR=1 SPL=1)"),
        "{first}"
    );
    assert_eq!(stdout.lines().filter(|l| l.starts_with("goal rule l")).count(), 3, "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap()).unwrap();
    let sr = results["goal_rule"]["sr"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    let decisions = std::fs::read_to_string(dir.path().join("decisions.txt")).unwrap();
    assert!(decisions.lines().nth(1).is_some_and(|l| l.starts_with("step 0: ")), "{decisions}");
    for ext in ["svg", "png"] {
        assert!(dir.path().join(format!("map_episode0.{ext}")).is_file());
    }
    let zero = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["demo", "goal", "--episodes", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!zero.status.success());
    assert_eq!(String::from_utf8(zero.stderr).unwrap().trim_end().lines().count(), 1);
}

#[test]
fn demo_objectnav_prints_the_contract_lines_and_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = run_demo(&["objectnav", "--episodes", "8"], dir.path());
    let lines: Vec<&str> = stdout.lines().collect();
    // Four room types and `all`, three embeddings each, then the goal rule.
    assert_eq!(lines.len(), 16, "{stdout}");
    let rooms = ["kitchen", "living_room", "bedroom", "bathroom", "all"];
    for (k, room) in rooms.iter().enumerate() {
        for (m, emb) in ["deepwalk", "text", "random"].iter().enumerate() {
            let l = lines[3 * k + m];
            let prefix = format!("objectnav {room} {emb}: SR=");
            assert!(l.starts_with(&prefix) && l.contains(" SPL=") && l.contains(" l<10="), "{l}");
            assert!(l.contains(" l10-20=") && l.contains(" l>=20="), "{l}");
        }
    }
    assert!(lines[4 * 3 + 2].ends_with("(8 episodes)"), "{stdout}");
    assert!(lines[15].starts_with("goal rule: SR=") && lines[15].contains(" SPL="), "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9);
    let graph = std::fs::read_to_string(dir.path().join("relations.csv")).unwrap();
    assert!(graph.lines().any(|l| l == "milk,refrigerator,in"), "{graph}");
    assert!(graph.lines().any(|l| l == "room:kitchen,refrigerator,has"), "{graph}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap()).unwrap();
    assert_eq!(results["results"].as_array().unwrap().len(), 5 * 4);
    for m in ["deepwalk", "text", "random", "goal_rule"] {
        let d = std::fs::read_to_string(dir.path().join(format!("decisions_{m}.txt"))).unwrap();
        assert!(d.starts_with("episode 0: find the "), "{d}");
        assert!(d.lines().nth(1).is_some_and(|l| l.starts_with("step 0: ")), "{d}");
        assert!(dir.path().join(format!("map_episode0_{m}.png")).is_file());
    }
    let zero = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["demo", "objectnav", "--episodes", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!zero.status.success());
    assert_eq!(
        String::from_utf8(zero.stderr).unwrap().trim_end(),
        "error: demo objectnav: --episodes must be at least 1"
    );
}
