//! The triage demo's models and explanations: accuracy against the majority baseline on fresh
//! missions, agreement with the libraries' own accuracy per bin and per true class (recorded by
//! tools/triage_train.py in models/triage/meta.json), TreeSHAP against XGBoost and shap on the
//! shipped models, sentences that follow the sign of their attributions in both selections.

use embex_core::explain::sentence::select;
use embex_core::explain::{Contribution, TOP_K};
use embex_core::trees::shap::TreeShap;
use embex_host_sim::demos::triage::{self as demo, BINS, LABELS, Models};
use embex_host_sim::sim::triage::features;
use embex_tasks::triage::{COLUMNS, FEATURES, MAX_SENTENCES, MIN_SHARE, SENTENCES};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn meta() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(format!("{ROOT}/models/triage/meta.json")).unwrap())
        .unwrap()
}

#[test]
fn models_beat_the_majority_baseline_in_every_bin() {
    // Seed 3: neither the training (1) nor the recorded test (2) missions. The thesis's two
    // models (XGBoost, the random forest) of both labels; where one class is the whole bin (no
    // critical victim is left after 300 s), they must match it.
    let models = Models::shipped().unwrap();
    let tables = demo::evaluate(&models, &features::missions(3, 30)).unwrap();
    for (l, label) in LABELS.iter().enumerate() {
        for (k, model) in models.labels[l].iter().enumerate().take(2) {
            for (b, &(_, _, name)) in BINS.iter().enumerate() {
                let s = &tables[l][k].bins[b];
                eprintln!(
                    "{} {} {name}: {:.3} vs majority {:.3}",
                    label.name,
                    model.name,
                    s.accuracy(),
                    s.majority()
                );
                assert!(s.rows > 0);
                let beats = s.accuracy() > s.majority() || (s.majority() == 1.0 && s.accuracy() == 1.0);
                assert!(
                    beats,
                    "{} {} {name}: {:.3} <= majority {:.3}",
                    label.name,
                    model.name,
                    s.accuracy(),
                    s.majority()
                );
            }
        }
    }
}

#[test]
fn accuracy_matches_the_libraries_on_their_test_missions() {
    let meta = meta();
    let test = &meta["test"];
    let (n, seed) = (test["missions"].as_u64().unwrap() as usize, test["seed"].as_u64().unwrap());
    let models = Models::shipped().unwrap();
    let tables = demo::evaluate(&models, &features::missions(seed, n)).unwrap();
    let mut compared = 0;
    for (l, label) in LABELS.iter().enumerate() {
        for (k, model) in models.labels[l].iter().enumerate() {
            let want = &meta["labels"][label.name]["models"][model.name];
            let t = &tables[l][k];
            // A tie broken the other way moves one row: 1/12000 of a bin.
            let close = |a: f64, w: &serde_json::Value| (a - w.as_f64().unwrap()).abs() < 5e-4;
            for (b, &(_, _, name)) in BINS.iter().enumerate() {
                let (w, s) = (&want["test_bins"][name], &t.bins[b]);
                let what = format!("{} {} {name}", label.name, model.name);
                assert_eq!(s.rows as u64, w["rows"].as_u64().unwrap(), "{what}");
                assert!(close(s.accuracy(), &w["accuracy"]), "{what}: {} vs {}", s.accuracy(), w["accuracy"]);
                assert!(close(s.majority(), &w["majority"]), "{what}");
                assert!(close(s.mean_confidence(), &w["mean_confidence"]), "{what}");
                for c in 0..label.classes.len() {
                    let (w, s) = (&want["test_classes"][format!("{c} {name}")], &t.classes[c][b]);
                    assert_eq!(s.rows as u64, w["rows"].as_u64().unwrap(), "{what} class {c}");
                    if s.rows > 0 {
                        // Per class a bin is smaller: allow one row of it.
                        let one = 1.0 / s.rows as f64 + 1e-9;
                        assert!(
                            (s.accuracy() - w["accuracy"].as_f64().unwrap()).abs() <= one,
                            "{what} class {c}"
                        );
                        assert!((s.mean_confidence() - w["mean_confidence"].as_f64().unwrap()).abs() <= one);
                    }
                    compared += 1;
                }
            }
        }
    }
    assert_eq!(compared, 3 * (3 * 2 + 4 * 3));
}

#[test]
fn sentences_follow_the_sign_of_their_attributions() {
    let models = Models::shipped().unwrap();
    let shap = TreeShap::new();
    let mut checked = [0usize; 2];
    for (i, m) in features::missions(5, 6).iter().enumerate() {
        for row in features::rows(i, m).iter().step_by(37) {
            for l in 0..LABELS.len() {
                for model in &models.labels[l] {
                    let view = model.tree.view().unwrap();
                    let e = demo::explain(&shap, model, &view, 0, &row.x).unwrap();
                    let r = &e.record;
                    // Attributions are of the predicted class and add up to its margin (a
                    // forest's: its probability).
                    let sum: f32 = r.base_value + r.attributions.iter().sum::<f32>();
                    assert!(
                        (sum - r.prediction()).abs() < 1e-4 * (1.0 + r.prediction().abs()),
                        "{}",
                        model.name
                    );
                    let mut picked = [Contribution { feature: 0, value: 0.0 }; TOP_K];
                    let n = select(&r.attributions, MAX_SENTENCES, MIN_SHARE, &mut picked);
                    assert!((1..=3).contains(&n));
                    let (_, because) = e.line.split_once(" because ").unwrap();
                    let parts: Vec<&str> = because.split("; ").collect();
                    assert_eq!(parts.len(), n, "{}", e.line);
                    // The thesis's selection: every feature with a non-zero attribution, by |phi|.
                    let mut ranked: Vec<usize> =
                        (0..FEATURES.len()).filter(|&f| r.attributions[f] != 0.0).collect();
                    ranked.sort_by(|&a, &b| {
                        r.attributions[b].abs().total_cmp(&r.attributions[a].abs()).then(a.cmp(&b))
                    });
                    let (_, all) = e.thesis_line.split_once(" because ").unwrap();
                    let all: Vec<&str> = all.split("; ").collect();
                    assert_eq!(all.len(), ranked.len(), "{}", e.thesis_line);
                    let shown = picked.iter().take(n).map(|c| (usize::from(c.feature), c.value));
                    let every = ranked.iter().map(|&f| (f, r.attributions[f]));
                    for ((feature, value), text) in shown.zip(parts).chain(every.zip(all)) {
                        let s = SENTENCES[feature];
                        let (stem, _) = s.up.split_once("{value}").unwrap();
                        assert!(text.starts_with(stem), "{text} is not about {}", FEATURES[feature]);
                        let up = text.ends_with("makes it likelier");
                        assert_eq!(up, value > 0.0, "{text}: attribution {value}");
                        checked[usize::from(up)] += 1;
                    }
                }
            }
        }
    }
    assert!(checked[0] > 0 && checked[1] > 0, "{checked:?}");
}

#[test]
fn sentence_csv_equals_the_static_table() {
    let text = std::fs::read_to_string(format!("{ROOT}/models/triage/explanations.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("feature,up,down"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), FEATURES.len());
    for ((row, name), s) in rows.iter().zip(FEATURES).zip(&SENTENCES) {
        assert_eq!(row.as_slice(), [name, s.up, s.down]);
    }
}

#[test]
fn treeshap_matches_xgboost_and_shap_on_the_shipped_models() {
    use embex_core::shap::Attribution;
    use embex_io::table::Table;
    use std::path::Path;
    let dir = Path::new(ROOT).join("fixtures/triage");
    let data = Table::read(&dir.join("data.csv")).unwrap();
    assert_eq!(data.names, COLUMNS);
    let models = Models::shipped().unwrap();
    let shap = TreeShap::new();
    let mut compared = 0;
    for (l, label) in LABELS.iter().enumerate() {
        for model in models.labels[l].iter().take(2) {
            let want = Table::read(&dir.join(format!("{}_{}_contribs.csv", label.name, model.name))).unwrap();
            let m = model.tree.view().unwrap();
            let (groups, n) = (m.groups(), m.features());
            assert_eq!(want.rows(), data.rows() * groups);
            for r in 0..data.rows() {
                let (mut phi, mut base, mut pred) =
                    (vec![0.0f32; groups * n], vec![0.0f32; groups], vec![0.0f32; groups]);
                let mut out = Attribution::new(groups, n, &mut phi, &mut base, &mut pred).unwrap();
                shap.explain(&m, data.row(r), &mut out).unwrap();
                for g in 0..groups {
                    let w = want.row(r * groups + g);
                    let what = format!("{} {} row {r} output {g}", label.name, model.name);
                    let tol = |v: f32| 2e-5 * (1.0 + v.abs());
                    assert!((out.base()[g] - w[2]).abs() < tol(w[2]), "{what} base");
                    assert!((out.prediction()[g] - w[3]).abs() < tol(w[3]), "{what} prediction");
                    for (f, (a, b)) in out.phi(g).iter().zip(&w[4..]).enumerate() {
                        assert!((a - b).abs() < tol(*b), "{what} {}: {a} vs {b}", COLUMNS[f]);
                        compared += 1;
                    }
                }
            }
        }
    }
    assert!(compared > 1000, "{compared}");
}

#[test]
fn cli_simulates_and_demos() {
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_embex");
    let out = dir.path().join("sim");
    let s = Command::new(exe)
        .args(["triage", "simulate", "--missions", "3", "--seed", "9", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let csv = std::fs::read_to_string(out.join("missions.csv")).unwrap();
    let header = format!("mission,{},next_victim,knowledge", COLUMNS.join(","));
    assert_eq!(csv.lines().next(), Some(header.as_str()));
    assert_eq!(csv.lines().count(), 1 + 3 * 600);

    let out = dir.path().join("demo");
    let d = Command::new(exe)
        .args(["triage", "demo", "--missions", "3", "--every", "120", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(d.status.success(), "{}", String::from_utf8_lossy(&d.stderr));
    let text = String::from_utf8(d.stdout).unwrap();
    assert!(text.lines().any(|l| l == format!("features: {}", COLUMNS.join(","))), "{text}");
    let number = |s: &str| s.parse::<f64>().is_ok_and(|v| (0.0..=100.0).contains(&v));
    for label in ["next_victim", "knowledge"] {
        for bin in ["0-150s", "150-300s", "300-600s"] {
            let prefix = format!("accuracy {label} {bin}: ");
            let line = text
                .lines()
                .find(|l| l.starts_with(&prefix))
                .unwrap_or_else(|| panic!("no {prefix} in {text}"));
            let (acc, maj) = line[prefix.len()..].split_once("% (majority ").unwrap();
            assert!(number(acc) && number(maj.strip_suffix("%)").unwrap()), "{line}");
        }
    }
    // `table <label> <model> <class> <bin>s: acc <x>% conf <c>` for every model, class and bin.
    let tables: Vec<&str> = text.lines().filter(|l| l.starts_with("table ")).collect();
    assert_eq!(tables.len(), 3 * (3 * 2 + 4 * 3), "{text}");
    for line in &tables {
        let (_, figures) = line.split_once(": acc ").unwrap();
        if figures == "n/a conf n/a" {
            // Only where a class has no seconds: critical victims after 300 s.
            assert!(line.contains(" critical 300-600s"), "{line}");
            continue;
        }
        let (acc, conf) = figures.split_once("% conf ").unwrap();
        assert!(number(acc) && conf.parse::<f64>().is_ok(), "{line}");
    }
    for model in ["next_victim xgboost", "next_victim random_forest", "knowledge xgboost_indicator"] {
        let prefix = format!("decision points {model}: ");
        let line =
            text.lines().find(|l| l.starts_with(&prefix)).unwrap_or_else(|| panic!("no {prefix} in {text}"));
        let (acc, n) = line[prefix.len()..].split_once("% over ").unwrap();
        let n: usize = n.strip_suffix(" decisions").unwrap().parse().unwrap();
        assert!(number(acc) && n > 10, "{line}");
    }
    assert!(text.contains("next victim: ") && text.contains(" because "), "{text}");
    assert!(text.contains("thesis selection: knowledge: "), "{text}");
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    // Five explained seconds per mission: knowledge always, next victim until the last triage.
    let lines = log.lines().count();
    assert!((3 * 5 + 3..=3 * 5 * 2).contains(&lines), "{lines}");
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(first["record"]["method"], "TreeShap");
    assert!(first["sentence_thesis"].as_str().unwrap().contains(" because "));
    for f in [
        "summary_next_victim_xgboost_critical.svg",
        "summary_knowledge_random_forest_NoTriageNoSignal.png",
        "force_knowledge_TriageSignal_m0_t75.png",
        "accuracy.csv",
        "decisions.csv",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    // `embex demo triage` is the same demo with its defaults.
    let help = Command::new(exe).args(["demo", "--help"]).output().unwrap();
    assert!(String::from_utf8(help.stdout).unwrap().contains("triage"));
}
