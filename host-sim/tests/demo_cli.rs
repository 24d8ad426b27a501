//! `embex demo`: every file exists and parses (JSON lines, frames that decode to the same
//! records, valid SVG, decodable PNG), and a seeded run is reproducible.

use embex_host_sim::frames::{decode_stream, record_json};
use std::path::Path;
use std::process::Command;

fn demo(out: &Path) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args([
            "demo",
            "cartpole",
            "--episodes",
            "2",
            "--seed",
            "5",
            "--buffer",
            "16",
            "--steps",
            "40",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    String::from_utf8(run.stdout).unwrap()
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

    // JSON lines: two records (DeepSHAP, exact) per explained step, identical to the frames.
    let jsonl = std::fs::read_to_string(a.join("explanations.jsonl")).unwrap();
    let json: Vec<serde_json::Value> = jsonl.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(json.len(), 80);
    let frames = decode_stream(&std::fs::read(a.join("explanations.frames")).unwrap());
    assert_eq!((frames.damaged.len(), frames.trailing, frames.missing.len()), (0, 0, 0));
    assert_eq!(frames.records.len(), json.len());
    for ((seq, r), j) in frames.records.iter().zip(&json) {
        let mut j = j.clone();
        let obj = j.as_object_mut().unwrap();
        assert_eq!(obj.remove("observation").unwrap().as_array().unwrap().len(), 4);
        assert!(obj.remove("action_name").unwrap().as_str().unwrap().starts_with("push "));
        // Through JSON text both ways, so f32 values compare as the log prints them.
        let decoded: serde_json::Value = serde_json::from_str(&record_json(*seq, r).to_string()).unwrap();
        assert_eq!(decoded, j);
        // Efficiency: base + sum(phi) = prediction.
        let sum: f32 = r.attributions.iter().sum();
        assert!((r.base_value + sum - r.prediction()).abs() < 1e-3, "record {seq}");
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
    for entry in std::fs::read_dir(&a).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) == Some("svg") {
            {
                let text = std::fs::read_to_string(&path).unwrap();
                let doc =
                    roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                assert_eq!(doc.root_element().tag_name().name(), "svg");
                assert!(doc.descendants().any(|n| n.has_tag_name("text")), "{}", path.display());
                let png_path = path.with_extension("png");
                let decoder =
                    png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png_path).unwrap()));
                let mut reader = decoder.read_info().unwrap();
                let mut buf = vec![0; reader.output_buffer_size()];
                let info = reader.next_frame(&mut buf).unwrap();
                assert!(info.width >= 800 && info.height >= 300, "{}", png_path.display());
                svgs += 1;
            }
        }
    }
    // summary, baselines, 4 trajectories, at least 2 force plots.
    assert!(svgs >= 8, "{svgs} plots");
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
fn demo_lunarlander_says_the_environment_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["demo", "lunarlander", "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("lunarlander-v3") && err.contains("not implemented"), "{err}");
    assert!(!dir.path().join("out").exists());
}
