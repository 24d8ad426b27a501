//! `TreeModel::from_blob`: the converted model blob (magic, version, postcard) and the core's
//! checked constructor behind it.
#![no_main]
use embex_host_sim::import::forest::TreeModel;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    // Most inputs lack the magic; give the fuzzer the header for free half the time.
    let mut bytes = Vec::with_capacity(data.len() + 10);
    if data.first().is_some_and(|b| b & 1 == 1) {
        bytes.extend_from_slice(b"EMBXTREE");
        bytes.extend_from_slice(&embex_host_sim::import::forest::BLOB_VERSION.to_le_bytes());
        bytes.extend_from_slice(&data[1..]);
    } else {
        bytes.extend_from_slice(data);
    }
    if let Ok(model) = TreeModel::from_blob(Path::new("fuzz.embex"), &bytes) {
        let ensemble = model.view().expect("an accepted blob stays valid");
        embex_fuzz::exercise_trees(&ensemble);
    }
});
