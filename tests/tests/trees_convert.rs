//! `embex convert --rust` output compiles, validates with the core's checks and predicts and
//! explains exactly as the model it came from. `generated/xgb_categorical.rs` is a snapshot of
//! the converter's output for `fixtures/trees/xgb_categorical/model.json`, run from the
//! repository root (`embex convert --model fixtures/trees/xgb_categorical/model.json --rust
//! tests/tests/generated/xgb_categorical.rs`); the first test fails if the converter changes.
//! `generated/cb_small.rs` is the same for the CatBoost model `fixtures/trees/cb_small/model.json`
//! (oblivious trees expanded, NaN sent right by `nan_mode` Max).
//! `generated/sk_hgb_binary_missing.rs` is the same for a scikit-learn HistGradientBoosting
//! export (`Source::SklearnHist`: f64 input on the host's grid).

#[allow(dead_code)]
mod generated {
    include!("generated/xgb_categorical.rs");
}

#[allow(dead_code)]
mod generated_catboost {
    include!("generated/cb_small.rs");
}

mod generated_hgb {
    include!("generated/sk_hgb_binary_missing.rs");
}

use embex_core::shap::Attribution;
use embex_core::trees::Ensemble;
use embex_core::trees::shap::TreeShap;
use embex_io::codegen::trees_to_rust;
use embex_io::table::Table;
use embex_io::trees::{self, TreeFormat};
use std::path::Path;

const MODEL: &str = "fixtures/trees/xgb_categorical/model.json";
const CB_MODEL: &str = "fixtures/trees/cb_small/model.json";

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn snapshot_is_current() {
    let dir = std::env::current_dir().unwrap();
    std::env::set_current_dir(root()).unwrap();
    let model = trees::load(Path::new(MODEL), None).unwrap();
    std::env::set_current_dir(dir).unwrap();
    let want = std::fs::read_to_string(root().join("tests/tests/generated/xgb_categorical.rs")).unwrap();
    assert_eq!(trees_to_rust(&model), want);
}

/// The CatBoost snapshot (the source names the model by its path from the repository root,
/// wherever it is loaded from).
#[test]
fn catboost_snapshot_is_current() {
    let model = trees::load(&root().join(CB_MODEL), None).unwrap();
    let want = std::fs::read_to_string(root().join("tests/tests/generated/cb_small.rs")).unwrap();
    assert_eq!(trees_to_rust(&model), want);
}

#[test]
fn compiled_in_model_matches_the_loaded_one() {
    let flash = generated::model().unwrap();
    let loaded = trees::load(&root().join(MODEL), None).unwrap();
    let data = Table::read(&root().join("fixtures/trees/xgb_categorical/data.csv")).unwrap();
    same_on_rows(&flash, &loaded.view().unwrap(), &data);
}

/// Path-dependent TreeSHAP of one row: (attributions, base values, predictions).
fn explain_row(m: &Ensemble<'_>, x: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (g, f) = (m.groups(), m.features());
    let (mut phi, mut base, mut pred) = (vec![0.0; g * f], vec![0.0; g], vec![0.0; g]);
    let mut out = Attribution::new(g, f, &mut phi, &mut base, &mut pred).unwrap();
    TreeShap::new().explain(m, x, &mut out).unwrap();
    (phi, base, pred)
}

/// Predictions and path-dependent TreeSHAP of `flash` and `host` on every row of `data`, bit
/// for bit.
fn same_on_rows(flash: &Ensemble<'_>, host: &Ensemble<'_>, data: &Table) {
    for r in 0..data.rows() {
        assert_eq!(explain_row(flash, data.row(r)), explain_row(host, data.row(r)), "row {r}");
    }
}

/// A CatBoost model: the compiled-in source and the blob predict and explain as the JSON file.
#[test]
fn catboost_model_converts() {
    let loaded = trees::load(&root().join(CB_MODEL), None).unwrap();
    assert!(loaded.description.starts_with("catboost 1.2.10 Logloss"), "{}", loaded.description);
    let host = loaded.view().unwrap();
    let flash = generated_catboost::model().unwrap();
    let data = Table::read(&root().join("fixtures/trees/cb_small/data.csv")).unwrap();
    same_on_rows(&flash, &host, &data);
    let tmp = tempfile::tempdir().unwrap();
    let blob = tmp.path().join("m.embex");
    std::fs::write(&blob, loaded.to_blob().unwrap()).unwrap();
    let back = trees::load(&blob, Some(TreeFormat::Embex)).unwrap();
    // Detected by its magic; the same bytes again (the models hold NaN, so compare encodings).
    assert_eq!(trees::load(&blob, None).unwrap().to_blob().unwrap(), back.to_blob().unwrap());
    same_on_rows(&back.view().unwrap(), &host, &data);
}

/// `embex convert` of an XGBoost UBJSON model: the same Rust source as its JSON form (but for
/// the file name it cites), and a blob that explains as the UBJSON file does.
#[test]
fn ubj_converts_like_its_json_form() {
    let dir = root().join("fixtures/trees/xgb_ubj_multiclass");
    let (ubj, json) = (
        trees::load(&dir.join("model.ubj"), None).unwrap(),
        trees::load(&dir.join("model.json"), None).unwrap(),
    );
    assert_eq!(trees_to_rust(&ubj).replace("model.ubj", "model.json"), trees_to_rust(&json));
    let blob = trees::TreeModel::from_blob(Path::new("m.embex"), &ubj.to_blob().unwrap()).unwrap();
    let data = Table::read(&dir.join("data.csv")).unwrap();
    same_on_rows(&ubj.view().unwrap(), &blob.view().unwrap(), &data);
}

const HGB: &str = "fixtures/trees/sk_hgb_binary_missing/model.json";

#[test]
fn hgb_snapshot_is_current() {
    let dir = std::env::current_dir().unwrap();
    std::env::set_current_dir(root()).unwrap();
    let model = trees::load(Path::new(HGB), None).unwrap();
    std::env::set_current_dir(dir).unwrap();
    let want =
        std::fs::read_to_string(root().join("tests/tests/generated/sk_hgb_binary_missing.rs")).unwrap();
    assert_eq!(trees_to_rust(&model), want);
}

/// The compiled-in HistGradientBoosting model predicts and explains the grid's inputs (the
/// fixture's rows at thresholds, with NaN) exactly as the loaded one, and as scikit-learn.
#[test]
fn hgb_compiled_in_model_matches_the_loaded_one() {
    let flash = generated_hgb::model().unwrap();
    let loaded = trees::load(&root().join(HGB), None).unwrap();
    let host = loaded.view().unwrap();
    let dir = root().join("fixtures/trees/sk_hgb_binary_missing");
    let (data, unresolved) = trees::load_data(&loaded, &dir.join("data.csv")).unwrap();
    assert!(unresolved.is_empty());
    let mut want = csv::Reader::from_path(dir.join("predictions.csv")).unwrap();
    let want: Vec<f64> = want.records().map(|r| r.unwrap()[2].parse().unwrap()).collect();
    assert_eq!(want.len(), data.rows());
    for (r, &want) in want.iter().enumerate() {
        let (a, b) = (explain_row(&flash, data.row(r)), explain_row(&host, data.row(r)));
        assert_eq!(a, b, "row {r}");
        let p = f64::from(a.2[0]);
        assert!((p - want).abs() <= 1e-6 * want.abs().max(1.0), "row {r}: {p} vs sklearn {want}");
    }
}
