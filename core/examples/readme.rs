//! The README's example: a policy compiled into flash, explained on a microcontroller.
//!
//! A library example (`crate-type = ["rlib"]`), so it builds for `thumbv7em-none-eabihf`
//! without a panic handler or a linker script: `cargo build -p embex-core --example readme
//! --target thumbv7em-none-eabihf --no-default-features`. `core/tests/readme.rs` holds the
//! README's copy of the marked region to this file and checks the explanation is additive.
#![no_std]

// README:BEGIN
use embex_core::mlp::{Activation, Dense, Mlp, trace_len};
use embex_core::shap::deep::{References, deep_shap, scratch_len_for};
use embex_core::shap::{Attribution, ShapError};

/// A 2-4-1 tanh policy, weights and biases in flash (as `embex convert --rust` writes them).
static HIDDEN: Dense<2, 4> =
    Dense::new([[0.8, -0.4], [0.3, 0.9], [-0.6, 0.5], [0.2, 0.2]], [0.0, 0.1, -0.1, 0.0]);
static OUTPUT: Dense<4, 1> = Dense::new([[1.0, -0.5, 0.7, 0.4]], [0.2]);
/// Three reference states (rows of 2 features): what "usual" means for the policy.
static REFERENCES: [f32; 6] = [0.0, 0.0, 0.5, -0.2, -0.3, 0.4];
const TRACE: usize = trace_len(&[4, 1]);
const SCRATCH: usize = scratch_len_for(2, &[4, 1]);

/// DeepSHAP of one observation: `phi` gets each feature's share, the result is
/// `(base, prediction)` with `base + phi[0] + phi[1] == prediction` up to f32 rounding.
pub fn explain(obs: &[f32; 2], phi: &mut [f32; 2]) -> Result<(f32, f32), ShapError> {
    let net = Mlp::new(&[HIDDEN.layer(Activation::Tanh)?, OUTPUT.layer(Activation::Identity)?])?;
    let mut traces = [0.0; 3 * TRACE]; // the references' forward passes, cached
    let refs = References::build(&net, &REFERENCES, &mut traces)?;
    let (mut base, mut prediction, mut scratch) = ([0.0], [0.0], [0.0; SCRATCH]);
    let mut out = Attribution::new(1, 2, phi, &mut base, &mut prediction)?;
    deep_shap(&net, &refs, obs, &mut out, &mut scratch)?;
    let ([base], [prediction]) = (base, prediction);
    Ok((base, prediction))
}
// README:END
