//! The catboost importer, then the core's checked constructor; an accepted model predicts and
//! explains without panicking.
#![no_main]
use embex_io::trees::TreeModel;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.model");
    let Ok(raw) = embex_io::trees::catboost::parse(path, data) else { return };
    let Ok(model) = TreeModel::build(path, &raw) else { return };
    let ensemble = model.view().expect("a built model stays valid");
    embex_fuzz::exercise_trees(&ensemble);
});
