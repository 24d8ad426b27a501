//! The UBJSON decoder on any bytes, then, for what decodes, the xgboost importer and the core's
//! checked constructor; an accepted model predicts and explains without panicking. Seeds:
//! `fixtures/trees/*/model.ubj` (tools/fuzz-smoke).
#![no_main]
use embex_io::trees::{TreeModel, ubjson};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.ubj");
    // Any bytes reach the decoder, not only those the sniffer would send there.
    let decoded = ubjson::decode(path, data);
    if decoded.is_err() || !ubjson::is_ubjson(data) {
        return;
    }
    let Ok(raw) = embex_io::trees::xgboost::parse(path, data) else { return };
    let Ok(model) = TreeModel::build(path, &raw) else { return };
    let ensemble = model.view().expect("a built model stays valid");
    embex_fuzz::exercise_trees(&ensemble);
});
