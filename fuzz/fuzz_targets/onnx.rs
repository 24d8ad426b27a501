//! `embex_io::mlp::onnx::parse_mlp`: ONNX protobuf bytes (messages, initializers, the chain of
//! Gemm/MatMul/Add/activation nodes, shapes) to a validated network.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(model) = embex_io::mlp::onnx::parse_mlp(Path::new("fuzz.onnx"), data, None) {
        let mlp = model.view().expect("an accepted model stays valid");
        embex_fuzz::exercise_mlp(&mlp);
    }
});
