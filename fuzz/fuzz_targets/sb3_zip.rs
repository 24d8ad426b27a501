//! `embex_io::mlp::parse` on zip bytes: stable-baselines3 `model.zip` (zip, JSON `data`,
//! cloudpickled spaces, the torch checkpoint `policy.pth`) to a validated network.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(model) = embex_io::mlp::sb3::parse_zip(Path::new("fuzz.zip"), data, None) {
        let mlp = model.view().expect("an accepted model stays valid");
        embex_fuzz::exercise_mlp(&mlp);
    }
    let _ = embex_io::torch::read_state_dict(Path::new("fuzz.pth"), data);
});
