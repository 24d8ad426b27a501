//! `embex_io::mlp::parse`: safetensors bytes (header, dtypes, offsets, key layouts) to a validated network.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(model) = embex_io::mlp::parse(Path::new("fuzz.safetensors"), data, None) {
        let mlp = model.view().expect("an accepted model stays valid");
        embex_fuzz::exercise_mlp(&mlp);
    }
});
