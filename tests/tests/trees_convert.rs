//! `embex convert --rust` output compiles, validates with the core's checks and predicts and
//! explains exactly as the model it came from. `generated/xgb_categorical.rs` is a snapshot of
//! the converter's output for `fixtures/trees/xgb_categorical/model.json`, run from the
//! repository root (`embex convert --model fixtures/trees/xgb_categorical/model.json --rust
//! tests/tests/generated/xgb_categorical.rs`); the first test fails if the converter changes.

#[allow(dead_code)]
mod generated {
    include!("generated/xgb_categorical.rs");
}

use embex_core::shap::Attribution;
use embex_core::trees::shap::TreeShap;
use embex_io::codegen::trees_to_rust;
use embex_io::trees;
use std::path::Path;

const MODEL: &str = "fixtures/trees/xgb_categorical/model.json";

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

#[test]
fn compiled_in_model_matches_the_loaded_one() {
    let flash = generated::model().unwrap();
    let loaded = trees::load(&root().join(MODEL), None).unwrap();
    let host = loaded.view().unwrap();
    let data = embex_io::table::Table::read(&root().join("fixtures/trees/xgb_categorical/data.csv")).unwrap();
    let shap = TreeShap::new();
    for r in 0..data.rows() {
        let x = data.row(r);
        let run = |m: &embex_core::trees::Ensemble<'_>| {
            let (mut phi, mut base, mut pred) = (vec![0.0; 4], vec![0.0; 1], vec![0.0; 1]);
            let mut out = Attribution::new(1, 4, &mut phi, &mut base, &mut pred).unwrap();
            shap.explain(m, x, &mut out).unwrap();
            (phi, base, pred)
        };
        assert_eq!(run(&flash), run(&host), "row {r}");
    }
}
