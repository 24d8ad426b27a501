//! `embex_io::mlp::normalize::parse`: any bytes read as a VecNormalize pickle, and statistics
//! that parse folded into a small network; never a panic.
#![no_main]
use embex_core::mlp::Activation;
use embex_io::mlp::{DenseParams, MlpModel, normalize};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.pkl");
    let Ok(norm) = normalize::parse(path, data) else { return };
    let n = norm.mean.len();
    if n == 0 || n > 64 {
        return;
    }
    let head = DenseParams {
        name: "w".into(),
        inputs: n,
        outputs: 1,
        weights: vec![1.0; n],
        bias: vec![0.0],
        activation: Activation::Identity,
    };
    let Ok(model) = MlpModel::new(Path::new("m"), "fuzz", vec![head]) else { return };
    if let Ok(folded) = model.with_obs_normalization(&norm, path) {
        let net = folded.view().expect("a folded model was checked");
        let mut out = [0.0f32];
        let mut scratch = vec![0.0; net.trace_len()];
        net.forward(&norm.mean.iter().map(|&m| m as f32).collect::<Vec<_>>(), &mut out, &mut scratch)
            .expect("input of the model's width");
    }
});
