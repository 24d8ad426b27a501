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
    /// Parameters of LeakyReLU, ELU and Softplus (any value: a layer refuses non-finite ones).
    params: (f32, f32),
    /// Shape the parameter vectors to fit `inputs x outputs` (else keep them as given).
    fit: bool,
}

/// The activation numbered `k` (modulo the 12 families), with parameters `p`.
fn activation(k: u8, p: (f32, f32)) -> Activation {
    match k % 12 {
        0 => Activation::Identity,
        1 => Activation::Relu,
        2 => Activation::Tanh,
        3 => Activation::Sigmoid,
        4 => Activation::HardTanh,
        5 => Activation::LeakyRelu { slope: p.0 },
        6 => Activation::Elu { alpha: p.0 },
        7 => Activation::Selu,
        8 => Activation::Silu,
        9 => Activation::Gelu,
        10 => Activation::GeluTanh,
        _ => Activation::Softplus { beta: p.0, threshold: p.1 },
    }
}

fuzz_target!(|raw: Vec<RawLayer>| {
    let mut owned = Vec::new();
    for l in raw.iter().take(8) {
        let (i, o) = (usize::from(l.inputs % 64), usize::from(l.outputs % 64));
        let (mut w, mut b) = (l.weights.clone(), l.bias.clone());
        if l.fit {
            w.resize(i * o, 0.5);
            b.resize(o, -0.25);
        }
        owned.push((i, o, w, b, activation(l.activation, l.params)));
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
