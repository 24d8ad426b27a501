//! The triage demo's models and explanations: accuracy against the majority baseline on fresh
//! missions, agreement with XGBoost's own accuracy (recorded by tools/triage_train.py in
//! models/triage/meta.json), sentences that follow the sign of their attributions.

use embex_core::explain::sentence::select;
use embex_core::explain::triage::{FEATURES, MAX_SENTENCES, MIN_SHARE, SENTENCES};
use embex_core::explain::{Contribution, TOP_K};
use embex_core::trees::shap::TreeShap;
use embex_host_sim::triage::demo::{self, BINS, LABELS, Models};
use embex_host_sim::triage::features;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

#[test]
fn models_beat_the_majority_baseline_in_every_bin() {
    // Seed 3: neither the training (1) nor the recorded test (2) missions.
    let models = Models::shipped().unwrap();
    let stats = demo::evaluate(&models, &features::missions(3, 30)).unwrap();
    for (l, label) in LABELS.iter().enumerate() {
        for (b, &(_, _, name)) in BINS.iter().enumerate() {
            let s = &stats[l][b];
            eprintln!("{} {name}: {:.3} vs majority {:.3}", label.name, s.accuracy(), s.majority());
            assert!(s.rows > 0);
            assert!(
                s.accuracy() > s.majority(),
                "{} {name}: {:.3} <= majority {:.3}",
                label.name,
                s.accuracy(),
                s.majority()
            );
        }
    }
}

#[test]
fn accuracy_matches_xgboost_on_its_test_missions() {
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{ROOT}/models/triage/meta.json")).unwrap())
            .unwrap();
    let test = &meta["test"];
    let (n, seed) = (test["missions"].as_u64().unwrap() as usize, test["seed"].as_u64().unwrap());
    let stats = demo::evaluate(&Models::shipped().unwrap(), &features::missions(seed, n)).unwrap();
    for (l, label) in LABELS.iter().enumerate() {
        for (b, &(_, _, name)) in BINS.iter().enumerate() {
            let want = &meta["labels"][label.name]["test_bins"][name];
            let s = &stats[l][b];
            assert_eq!(s.rows as u64, want["rows"].as_u64().unwrap(), "{} {name}", label.name);
            // A tie broken the other way moves one row: 1/12000.
            let close = |a: f64, key: &str| (a - want[key].as_f64().unwrap()).abs() < 5e-4;
            assert!(
                close(s.accuracy(), "accuracy"),
                "{} {name}: {} vs {}",
                label.name,
                s.accuracy(),
                want["accuracy"]
            );
            assert!(close(s.majority(), "majority"), "{} {name}", label.name);
            assert!(close(s.mean_confidence(), "mean_confidence"), "{} {name}", label.name);
        }
    }
}

#[test]
fn sentences_follow_the_sign_of_their_attributions() {
    let models = Models::shipped().unwrap();
    let views = [models.next_triage.view().unwrap(), models.knowledge.view().unwrap()];
    let shap = TreeShap::new();
    let mut checked = [0usize; 2];
    for (i, m) in features::missions(5, 6).iter().enumerate() {
        for row in features::rows(i, m).iter().step_by(37) {
            for (l, label) in LABELS.iter().enumerate() {
                let e = demo::explain(&shap, &views[l], label, 0, &row.x).unwrap();
                let r = &e.record;
                // Attributions are of the predicted class and add up to its margin.
                let sum: f32 = r.base_value + r.attributions.iter().sum::<f32>();
                assert!((sum - r.prediction()).abs() < 1e-4 * (1.0 + r.prediction().abs()));
                let mut picked = [Contribution { feature: 0, value: 0.0 }; TOP_K];
                let n = select(&r.attributions, MAX_SENTENCES, MIN_SHARE, &mut picked);
                assert!((1..=3).contains(&n));
                let (_, because) = e.line.split_once(" because ").unwrap();
                let parts: Vec<&str> = because.split("; ").collect();
                assert_eq!(parts.len(), n, "{}", e.line);
                for (c, text) in picked.iter().take(n).zip(parts) {
                    let s = SENTENCES[usize::from(c.feature)];
                    let (stem, _) = s.up.split_once("{value}").unwrap();
                    assert!(
                        text.starts_with(stem),
                        "{text} is not about {}",
                        FEATURES[usize::from(c.feature)]
                    );
                    let up = text.ends_with("makes it likelier");
                    assert_eq!(up, c.value > 0.0, "{text}: attribution {}", c.value);
                    checked[usize::from(up)] += 1;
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
fn treeshap_matches_xgboost_pred_contribs() {
    use embex_core::shap::Attribution;
    use embex_io::table::Table;
    use std::path::Path;
    let dir = Path::new(ROOT).join("fixtures/triage");
    let data = Table::read(&dir.join("data.csv")).unwrap();
    assert_eq!(data.names, FEATURES);
    let models = Models::shipped().unwrap();
    let shap = TreeShap::new();
    for (l, label) in LABELS.iter().enumerate() {
        let want = Table::read(&dir.join(format!("{}_contribs.csv", label.name))).unwrap();
        let m = models.get(l).view().unwrap();
        assert_eq!(want.rows(), data.rows() * 3);
        for r in 0..data.rows() {
            let (mut phi, mut base, mut pred) = ([0.0f32; 45], [0.0f32; 3], [0.0f32; 3]);
            let mut out = Attribution::new(3, 15, &mut phi, &mut base, &mut pred).unwrap();
            shap.explain(&m, data.row(r), &mut out).unwrap();
            for g in 0..3 {
                let w = want.row(r * 3 + g);
                let tol = |v: f32| 2e-5 * (1.0 + v.abs());
                assert!((out.base()[g] - w[2]).abs() < tol(w[2]), "{} row {r} class {g} base", label.name);
                assert!(
                    (out.prediction()[g] - w[3]).abs() < tol(w[3]),
                    "{} row {r} class {g} margin",
                    label.name
                );
                for (f, (a, b)) in out.phi(g).iter().zip(&w[4..]).enumerate() {
                    assert!(
                        (a - b).abs() < tol(*b),
                        "{} row {r} class {g} {}: {a} vs {b}",
                        label.name,
                        FEATURES[f]
                    );
                }
            }
        }
    }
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
    let header = format!("mission,{},next_triage,knowledge", FEATURES.join(","));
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
    for label in ["next_triage", "knowledge"] {
        for bin in ["0-150s", "150-300s", "300-600s"] {
            let prefix = format!("accuracy {label} {bin}: ");
            let line = text
                .lines()
                .find(|l| l.starts_with(&prefix))
                .unwrap_or_else(|| panic!("no {prefix} in {text}"));
            let rest = &line[prefix.len()..];
            let (acc, maj) = rest.split_once("% (majority ").unwrap();
            assert!(
                acc.parse::<f64>().is_ok() && maj.strip_suffix("%)").unwrap().parse::<f64>().is_ok(),
                "{line}"
            );
        }
    }
    assert!(text.contains("next victim: ") && text.contains(" because "), "{text}");
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3 * 5 * 2);
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(first["record"]["method"], "TreeShap");
    for f in ["summary_next_triage.svg", "summary_knowledge.png", "accuracy.csv"] {
        assert!(out.join(f).exists(), "{f}");
    }
    // `embex demo triage` is the same demo with its defaults.
    let help = Command::new(exe).args(["demo", "--help"]).output().unwrap();
    assert!(String::from_utf8(help.stdout).unwrap().contains("triage"));
}
