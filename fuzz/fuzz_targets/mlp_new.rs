//! `Layer::new` / `Mlp::new`: arbitrary shapes, parameter slices and activations.
#![no_main]
use arbitrary::Arbitrary;
use embex_core::mlp::{Activation, Layer, Mlp};
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct RawLayer {
    inputs: u16,
    outputs: u16,
    weights: Vec<f32>,
    bias: Vec<f32>,
    activation: u8,
    /// Shape the parameter vectors to fit `inputs x outputs` (else keep them as given).
    fit: bool,
}

const ACTIVATIONS: [Activation; 4] =
    [Activation::Identity, Activation::Relu, Activation::Tanh, Activation::Sigmoid];

fuzz_target!(|raw: Vec<RawLayer>| {
    let mut owned = Vec::new();
    for l in raw.iter().take(8) {
        let (i, o) = (usize::from(l.inputs % 64), usize::from(l.outputs % 64));
        let (mut w, mut b) = (l.weights.clone(), l.bias.clone());
        if l.fit {
            w.resize(i * o, 0.5);
            b.resize(o, -0.25);
        }
        owned.push((i, o, w, b, ACTIVATIONS[usize::from(l.activation) % 4]));
    }
    let mut layers = Vec::new();
    for (i, o, w, b, a) in &owned {
        match Layer::new(*i, *o, w, b, *a) {
            Ok(layer) => layers.push(layer),
            Err(e) => {
                let _ = e.to_string();
            }
        }
    }
    if let Ok(mlp) = Mlp::new(&layers) {
        embex_fuzz::exercise_mlp(&mlp);
    }
});
