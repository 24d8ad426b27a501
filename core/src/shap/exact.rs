//! Exact interventional Shapley values by enumerating every coalition.
//!
//! The value of a coalition `S` is the mean output with the features in `S` taken from `x` and
//! the rest from each reference: `v(S) = mean_k f(x_S, r_k,rest)`. The Shapley value of feature
//! `i` is `sum over S not containing i of |S|! (F - |S| - 1)! / F! * (v(S + i) - v(S))`, so
//! `v(empty) + sum(phi) == v(all) == f(x)` (efficiency) up to rounding.
//!
//! Cost: `2^F * references` forward passes, so this is for few features (CartPole has 4): up
//! to [`MAX_FEATURES`]. It is the oracle the other methods are tested against, and an option on
//! the device for low-dimensional policies. The weighted sums are taken in f64.

use super::{Attribution, Scratch, ShapError, check_background};
use crate::mlp::Mlp;
use crate::slices::{copy, rows, rows_mut};

/// Most features exact enumeration accepts (4096 coalitions).
pub const MAX_FEATURES: usize = 12;

/// Scratch values [`exact_shapley`] needs for this network.
pub fn scratch_len(mlp: &Mlp<'_>) -> usize {
    scratch_len_for(mlp.inputs(), mlp.trace_len(), mlp.outputs())
}

/// [`scratch_len`] from the network's sizes, as a `const fn` (to size a `static`): the input,
/// one trace, and every coalition's outputs.
pub const fn scratch_len_for(inputs: usize, trace: usize, outputs: usize) -> usize {
    let coalitions = 1usize << if inputs < MAX_FEATURES { inputs } else { MAX_FEATURES };
    inputs + trace + coalitions * outputs
}

/// Exact interventional Shapley values of `x` against `background` (`rows x inputs`), for every
/// output. `base` receives `v(empty)`, the mean output over the background.
pub fn exact_shapley(
    mlp: &Mlp<'_>,
    background: &[f32],
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    let features = mlp.inputs();
    if features > MAX_FEATURES {
        return Err(ShapError::TooManyFeatures { features, max: MAX_FEATURES });
    }
    mlp.check_input(x)?;
    let n_refs = check_background(background, features)?;
    let outputs = mlp.outputs();
    out.check(outputs, features)?;
    let mut s = Scratch::new(scratch, scratch_len(mlp))?;
    let (point, trace) = (s.take(features), s.take(mlp.trace_len()));
    let coalitions = 1usize << features;
    let values = s.take(coalitions * outputs);

    // v(S) for every coalition, one row of `outputs` values per mask.
    for (mask, v) in rows_mut(values, outputs).enumerate() {
        v.fill(0.0);
        for r in rows(background, features) {
            for (i, (p, (xi, ri))) in point.iter_mut().zip(x.iter().zip(r)).enumerate() {
                *p = if mask & (1 << i) != 0 { *xi } else { *ri };
            }
            mlp.trace(point, trace);
            for (vj, y) in v.iter_mut().zip(mlp.trace_output(trace)) {
                *vj += *y;
            }
        }
        v.iter_mut().for_each(|vj| *vj /= n_refs as f32);
    }

    // Shapley weights w[s] = s! (F - 1 - s)! / F!.
    let mut weights = [0f64; MAX_FEATURES];
    let mut w = 1.0 / features as f64;
    for (s, slot) in weights.iter_mut().enumerate().take(features) {
        *slot = w;
        if s + 1 < features {
            w *= (s + 1) as f64 / (features - 1 - s) as f64;
        }
    }

    let (phi, base, prediction) = out.parts();
    for (j, phi_j) in rows_mut(phi, features).enumerate() {
        for (i, p) in phi_j.iter_mut().enumerate() {
            // Paired differences v(S + i) - v(S): a dummy feature gets exactly zero.
            let bit = 1usize << i;
            let value = |mask: usize| f64::from(values.get(mask * outputs + j).copied().unwrap_or(0.0));
            let mut acc = 0f64;
            for mask in (0..coalitions).filter(|m| m & bit == 0) {
                let w = weights.get(mask.count_ones() as usize).copied().unwrap_or(0.0);
                acc += w * (value(mask | bit) - value(mask));
            }
            *p = acc as f32;
        }
    }
    let first = values.get(..outputs).unwrap_or(&[]);
    copy(base, first);
    // f(x) itself, not v(all) (they agree up to the mean's rounding).
    mlp.trace(x, trace);
    copy(prediction, mlp.trace_output(trace));
    Ok(())
}
