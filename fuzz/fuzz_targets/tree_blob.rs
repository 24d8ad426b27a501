//! `TreeModel::from_blob`: the converted model blob (magic, version, postcard) and the core's
//! checked constructor behind it.
#![no_main]
use embex_io::trees::{BLOB_MAGIC, BLOB_VERSION, TreeModel};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    // Most mutated inputs lose the magic; give the fuzzer the header for free half the time
    // (seeds, which have it, stay as they are).
    let mut bytes = Vec::with_capacity(data.len() + 10);
    if !data.starts_with(BLOB_MAGIC) && data.first().is_some_and(|b| b & 1 == 1) {
        bytes.extend_from_slice(BLOB_MAGIC);
        bytes.extend_from_slice(&BLOB_VERSION.to_le_bytes());
        bytes.extend_from_slice(&data[1..]);
    } else {
        bytes.extend_from_slice(data);
    }
    if let Ok(model) = TreeModel::from_blob(Path::new("fuzz.embex"), &bytes) {
        let ensemble = model.view().expect("an accepted blob stays valid");
        embex_fuzz::exercise_trees(&ensemble);
    }
});
