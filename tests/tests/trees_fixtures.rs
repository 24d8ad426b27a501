//! embex's TreeSHAP and predictions against the libraries' own, on the fixtures written by
//! `tools/tree_fixtures.py` (xgboost pred_contribs, lightgbm pred_contrib, shap.TreeExplainer),
//! plus `tools/tree_fixtures_old_xgboost.py` (the `xgb17_*` / `xgb21_*` cases from xgboost 1.7 / 2.1),
//! `tools/catboost_fixtures.py` (the `cb_*` cases, CatBoost's ShapValues), `tools/ubj_fixtures.py`
//! (the `xgb_ubj_*` cases: one booster saved as UBJSON and JSON) and `tools/hgb_fixtures.py` (the
//! `sk_hgb_*` HistGradientBoosting cases).

use embex_io::explain::{TreeAlgorithm, TreeJob};
use embex_io::trees::{self, TreeFormat, TreeModel};
use embex_tests::{assert_close, fixtures, from_rows, read_attributions};
use std::path::{Path, PathBuf};

/// Attribution tolerance relative to the case's largest |attribution| (the contract).
const PHI_TOL: f64 = 1e-4;
/// Prediction tolerance: `1e-5 * max(1, |value|)`.
const PRED_TOL: f64 = 1e-5;

fn case_dir(case: &str) -> PathBuf {
    fixtures().join("trees").join(case)
}

fn model_file(dir: &Path) -> PathBuf {
    ["model.json", "model.txt"].iter().map(|f| dir.join(f)).find(|p| p.exists()).expect("model file")
}

/// The library-made model of `case` (or `model` in `format`) explained over its data rows.
fn explain_with(
    case: &str,
    model: Option<&Path>,
    format: Option<TreeFormat>,
    algorithm: TreeAlgorithm,
) -> embex_tests::Expected {
    let dir = case_dir(case);
    let background = dir.join("background.csv");
    let run = || -> embex_io::Result<embex_tests::Expected> {
        let model = trees::load(&model.map(Path::to_path_buf).unwrap_or_else(|| model_file(&dir)), format)?;
        let (data, _) = trees::load_data(&model, &dir.join("data.csv"))?;
        let background =
            if background.exists() { Some(trees::load_data(&model, &background)?.0) } else { None };
        let job = TreeJob::new(model, data, background, algorithm)?;
        Ok(from_rows(&job.data.names, &job.run()?))
    };
    run().unwrap_or_else(|e| panic!("{case}: {e}"))
}

fn explain(case: &str, model: Option<&Path>, format: Option<TreeFormat>) -> embex_tests::Expected {
    explain_with(case, model, format, TreeAlgorithm::Fast)
}

fn check_attributions(case: &str) {
    let expected = read_attributions(&case_dir(case).join("expected.csv"));
    let got = explain(case, None, None);
    let worst = assert_close(case, &expected, &got, PHI_TOL);
    // The classic algorithm meets the same tolerance (interventional cases ignore it).
    let classic = explain_with(case, None, None, TreeAlgorithm::Classic);
    assert_close(&format!("{case} (classic)"), &expected, &classic, PHI_TOL);
    // So does the firmware's f32 leaf-by-leaf algorithm, on every model shallow enough for it
    // (path-dependent cases; deeper models are refused with the depth in the message).
    let dir = case_dir(case);
    let depth = trees::load(&model_file(&dir), None).unwrap().view().unwrap().max_depth();
    if !dir.join("background.csv").exists() {
        if depth <= embex_core::trees::shap::LEAVES_MAX_DEPTH {
            let leaves = explain_with(case, None, None, TreeAlgorithm::Leaves);
            let worst = assert_close(&format!("{case} (leaves)"), &expected, &leaves, PHI_TOL);
            eprintln!("{case}: leaves worst phi error {worst:.2e} of scale (depth {depth})");
        } else {
            let model = trees::load(&model_file(&dir), None).unwrap();
            let (data, _) = trees::load_data(&model, &dir.join("data.csv")).unwrap();
            let job = TreeJob::new(model, data, None, TreeAlgorithm::Leaves).unwrap();
            let e = job.run().expect_err("a model deeper than the leaves algorithm's bound");
            assert!(e.to_string().contains(&format!("depth {depth}")), "{case}: {e}");
        }
    }
    // Efficiency in our own output: base + sum(phi) == prediction (f32 rounding).
    for l in &got.lines {
        let sum: f64 = l.2 + l.4.iter().sum::<f64>();
        assert!((sum - l.3).abs() <= 1e-4 * l.3.abs().max(1.0), "{case}: row {} not additive", l.0);
    }
    eprintln!("{case}: worst phi error {worst:.2e} of scale");
}

fn check_predictions(case: &str) {
    check_predictions_of(case, &model_file(&case_dir(case)));
}

/// Checks the predictions of `model` (a model file of `case`) against the library's and returns
/// ours, `[row, output, margin, probability]` per line.
fn check_predictions_of(case: &str, model: &Path) -> Vec<Vec<f64>> {
    let dir = case_dir(case);
    let model = trees::load(model, None).unwrap_or_else(|e| panic!("{case}: {e}"));
    let (data, _) = trees::load_data(&model, &dir.join("data.csv")).unwrap();
    let m = model.view().unwrap();
    let g = m.groups();
    let (mut margin, mut prob) = (vec![0.0; g], vec![0.0; g]);
    let mut ours = Vec::new();
    for r in 0..data.rows() {
        m.predict_margin(data.row(r), &mut margin).unwrap();
        prob.copy_from_slice(&margin);
        m.apply_link(&mut prob);
        for j in 0..g {
            ours.push(vec![r as f64, j as f64, f64::from(margin[j]), f64::from(prob[j])]);
        }
    }
    let read = |p: &Path| -> Vec<Vec<f64>> {
        let mut r = csv::Reader::from_path(p).unwrap();
        r.records().map(|rec| rec.unwrap().iter().map(|v| v.parse().unwrap()).collect()).collect()
    };
    let (want, got) = (read(&dir.join("predictions.csv")), ours);
    assert_eq!(want.len(), got.len(), "{case}: prediction count");
    let mut worst = 0f64;
    for (w, g) in want.iter().zip(&got) {
        assert_eq!((w[0], w[1]), (g[0], g[1]), "{case}: order");
        for (name, a, b) in [("margin", w[2], g[2]), ("probability", w[3], g[3])] {
            worst = worst.max((a - b).abs() / a.abs().max(1.0));
            assert!(
                (a - b).abs() <= PRED_TOL * a.abs().max(1.0),
                "{case}: row {} output {} {name}: library {a}, embex {b}",
                w[0],
                w[1]
            );
        }
    }
    eprintln!("{case}: worst prediction error {worst:.2e} (relative to max(1, |v|))");
    got
}

macro_rules! cases {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                check_attributions(stringify!($name));
                check_predictions(stringify!($name));
            }
        )*
    };
}

cases!(
    xgb_binary_missing,
    xgb_multiclass,
    xgb_softmax_wine,
    xgb_reg_logistic,
    xgb_regression_deep,
    xgb_forest,
    xgb_categorical,
    xgb_interventional,
    // Older releases' JSON layouts (tools/tree_fixtures_old_xgboost.py): 1.7 and 2.1.
    xgb17_binary_missing,
    xgb17_multiclass,
    xgb21_binary_missing,
    xgb21_multiclass,
    lgb_binary_missing,
    lgb_multiclass,
    lgb_categorical,
    lgb_zero_missing,
    lgb_rf,
    sk_rf_iris,
    sk_gbr_diabetes,
    sk_gbc_binary,
    sk_extratrees,
    sk_decision_tree,
    // CatBoost oblivious trees (tools/catboost_fixtures.py): NaN as nan_mode Min and Max,
    // rows at split borders, zero-weight leaves.
    cb_binary_nan_min,
    cb_binary_nan_max,
    cb_multiclass,
    cb_regression,
    cb_small,
    // HistGradientBoosting (tools/hgb_fixtures.py): f64 comparisons, NaN, rows at thresholds.
    sk_hgb_binary_missing,
    sk_hgb_multiclass,
    sk_hgb_regression_missing,
);

/// The fixtures cover what the issue asks for: depth >= 10, a 500-tree depth-7 forest.
#[test]
fn fixtures_cover_depth_and_forest() {
    let meta = |case: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(case_dir(case).join("meta.json")).unwrap()).unwrap()
    };
    assert!(meta("xgb_regression_deep")["max_depth_reached"].as_u64().unwrap() >= 10);
    let forest = meta("xgb_forest");
    assert_eq!(forest["max_depth_reached"].as_u64(), Some(7));
    assert_eq!(forest["params"]["num_parallel_tree"].as_u64(), Some(500));
}

/// A feature no split uses gets exactly zero (column `unused` of the categorical cases).
#[test]
fn unused_feature_is_exactly_zero() {
    for case in ["xgb_categorical", "lgb_categorical"] {
        let got = explain(case, None, None);
        let i = got.features.iter().position(|f| f == "unused").unwrap();
        assert!(got.lines.iter().all(|l| l.4[i] == 0.0), "{case}");
    }
}

/// The blob round-trips: it explains to the same values as the source file; the Rust source
/// declares the constructor the firmware calls.
#[test]
fn blob_round_trip_is_identical() {
    for case in ["xgb_categorical", "lgb_binary_missing", "sk_rf_iris", "sk_hgb_multiclass"] {
        let dir = case_dir(case);
        let tmp = tempfile::tempdir().unwrap();
        let blob = tmp.path().join("m.embex");
        let model = trees::load(&model_file(&dir), None).unwrap();
        std::fs::write(&blob, model.to_blob().unwrap()).unwrap();
        assert_eq!(TreeModel::from_blob(&blob, &std::fs::read(&blob).unwrap()).unwrap().value, model.value);
        let a = explain(case, None, None);
        let b = explain(case, Some(&blob), Some(TreeFormat::Embex));
        assert_eq!(a, b, "{case}");
        let src = embex_io::codegen::trees_to_rust(&model);
        assert!(src.contains("pub fn model() -> Result<Ensemble<'static>, TreeError>"), "{case}");
    }
}

/// Every value of an attribution file as bits (so -0 and 0, or NaN, count as different).
fn bits(e: &embex_tests::Expected) -> Vec<u64> {
    e.lines.iter().flat_map(|l| [l.2, l.3].into_iter().chain(l.4.iter().copied())).map(f64::to_bits).collect()
}

/// An XGBoost UBJSON case: `model.ubj` against the library's attributions and predictions, and
/// bit for bit against `model.json` (the same booster) in embex, the loaded arrays included.
fn check_ubj(case: &str) {
    let dir = case_dir(case);
    let (ubj, json) = (dir.join("model.ubj"), dir.join("model.json"));
    assert!(embex_io::trees::ubjson::is_ubjson(&std::fs::read(&ubj).unwrap()), "{case}: not UBJSON");
    let expected = read_attributions(&dir.join("expected.csv"));
    for algorithm in [TreeAlgorithm::Fast, TreeAlgorithm::Classic] {
        let from_ubj = explain_with(case, Some(&ubj), None, algorithm);
        let worst = assert_close(&format!("{case} ({algorithm:?})"), &expected, &from_ubj, PHI_TOL);
        eprintln!("{case} ({algorithm:?}): worst phi error {worst:.2e} of scale");
        let from_json = explain_with(case, Some(&json), Some(TreeFormat::Xgboost), algorithm);
        assert!(bits(&from_ubj) == bits(&from_json), "{case} ({algorithm:?}): UBJSON and JSON differ");
    }
    let (p_ubj, p_json) = (check_predictions_of(case, &ubj), check_predictions_of(case, &json));
    let p_bits = |p: &[Vec<f64>]| p.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert!(p_bits(&p_ubj) == p_bits(&p_json), "{case}: UBJSON and JSON predictions differ");
    let (a, b) = (trees::load(&ubj, None).unwrap(), trees::load(&json, None).unwrap());
    let f32_bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(f32_bits(&a.value), f32_bits(&b.value), "{case}: thresholds and leaf values");
    assert_eq!(f32_bits(&a.cover), f32_bits(&b.cover), "{case}: covers");
    assert_eq!(f32_bits(&a.base), f32_bits(&b.base), "{case}: base scores");
    assert_eq!((&a.feature, &a.right, &a.flags), (&b.feature, &b.right, &b.flags), "{case}: structure");
    assert_eq!((&a.cat_nodes, &a.cat_bounds), (&b.cat_nodes, &b.cat_bounds), "{case}: category sets");
    assert_eq!((&a.description, &a.feature_names), (&b.description, &b.feature_names), "{case}");
}

#[test]
fn xgb_ubj_binary_missing() {
    check_ubj("xgb_ubj_binary_missing");
}

#[test]
fn xgb_ubj_multiclass() {
    check_ubj("xgb_ubj_multiclass");
}

/// UBJSON is told from JSON by content, whatever the file is called; `--format xgboost` reads
/// both.
#[test]
fn ubj_detected_by_content() {
    let dir = case_dir("xgb_ubj_binary_missing");
    let bytes = std::fs::read(dir.join("model.ubj")).unwrap();
    assert_eq!(trees::detect(Path::new("m.bin"), &bytes).unwrap(), TreeFormat::Xgboost);
    let tmp = tempfile::tempdir().unwrap();
    let renamed = tmp.path().join("model.json");
    std::fs::write(&renamed, &bytes).unwrap();
    let want = explain("xgb_ubj_binary_missing", Some(&dir.join("model.ubj")), None);
    for format in [None, Some(TreeFormat::Xgboost)] {
        assert_eq!(bits(&explain("xgb_ubj_binary_missing", Some(&renamed), format)), bits(&want));
    }
}
