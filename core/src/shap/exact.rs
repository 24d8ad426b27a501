//! Exact interventional Shapley values by enumerating every coalition.
//!
//! The value of a coalition `S` is the mean output with the features in `S` taken from `x` and
//! the rest from each reference: `v(S) = mean_k f(x_S, r_k,rest)`. The Shapley value of feature
//! `i` is `sum over S not containing i of |S|! (F - |S| - 1)! / F! * (v(S + i) - v(S))`, so
//! `v(empty) + sum(phi) == v(all) == f(x)` (efficiency) up to rounding.
//!
//! Cost: `2^F * references` forward passes, so this is for few features (CartPole has 4): up
//! to [`MAX_FEATURES`]. It is the oracle the other methods are tested against, and an option on
//! the device for low-dimensional policies. The passes run [`crate::mlp::BLOCK`] references at
//! a time (one weight read for the block, eight independent sums in input order), `v(all)` is
//! `f(x)` itself, and [`exact_shapley_refs`] takes `v(empty)` from the references' cached
//! outputs, leaving `(2^F - 2) * references` passes. An identity output layer is applied once
//! per coalition to the mean of its inputs (it is linear). The first layer of a pass against a
//! cached reference is that reference's pre-activation plus the coalition's columns times
//! `x - r`. A feature whose first-layer column is all zero is no player: its value is exactly 0
//! and the game is played by the others (Shapley's null-player property; the other values do
//! not change). The weighted sums are taken in f64.

use super::deep::References;
use super::{Attribution, Scratch, ShapError, check_background};
use crate::isa::{Isa, Kernel, Portable};
use crate::mlp::{BLOCK, Mlp};
use crate::slices::{copy, proven, proven_at, proven_mut, rows_mut};

/// Most features exact enumeration accepts (4096 coalitions).
pub const MAX_FEATURES: usize = 12;

/// Scratch values [`exact_shapley`] needs for this network.
pub fn scratch_len(mlp: &Mlp<'_>) -> usize {
    scratch_of(mlp.inputs(), mlp.max_width(), mlp.trace_len(), mlp.outputs())
}

/// [`scratch_len`] for a network of these sizes, as a `const fn` (to size a `static`).
pub const fn scratch_len_for(inputs: usize, layer_outputs: &[usize]) -> usize {
    let outputs = match layer_outputs.last() {
        Some(o) => *o,
        None => 0,
    };
    scratch_of(
        inputs,
        crate::mlp::max_width(inputs, layer_outputs),
        crate::mlp::trace_len(layer_outputs),
        outputs,
    )
}

/// Three blocks of [`BLOCK`] points of the widest layer (two for the layers, one for the
/// references' cached first layer), one trace (for `f(x)`), and per coalition its outputs and
/// the sum over the references of the last layer's inputs (or outputs).
const fn scratch_of(inputs: usize, width: usize, trace: usize, outputs: usize) -> usize {
    let coalitions = 1usize << if inputs < MAX_FEATURES { inputs } else { MAX_FEATURES };
    3 * width * BLOCK + trace + coalitions * (outputs + width)
}

/// Exact interventional Shapley values of `x` against `background` (`rows x inputs`), for every
/// output. `base` receives `v(empty)`, the mean output over the background; `prediction`
/// `f(x)`, which is also taken as `v(all)`.
pub fn exact_shapley(
    mlp: &Mlp<'_>,
    background: &[f32],
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    exact_shapley_on(Portable, mlp, background, x, out, scratch)
}

/// [`exact_shapley`] run on the CPU level `isa` ([`crate::isa`]): the same bits on every level.
pub fn exact_shapley_on<I: Isa>(
    isa: I,
    mlp: &Mlp<'_>,
    background: &[f32],
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    isa.run(Exact { mlp, background, refs: None, x, out, scratch })
}

/// [`exact_shapley`] against a reference set whose forward passes are cached (DeepSHAP's
/// [`References`]): `v(empty)` is the mean of the cached outputs, so the coalitions left to
/// run are those strictly between empty and all, `(2^F - 2) * references` passes.
pub fn exact_shapley_refs(
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    exact_shapley_refs_on(Portable, mlp, refs, x, out, scratch)
}

/// [`exact_shapley_refs`] run on the CPU level `isa` ([`crate::isa`]): the same bits on every
/// level.
pub fn exact_shapley_refs_on<I: Isa>(
    isa: I,
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    isa.run(Exact { mlp, background: refs.inputs(), refs: Some(refs), x, out, scratch })
}

/// One exact Shapley computation as a [`Kernel`]: its arguments.
struct Exact<'k, 'o> {
    mlp: &'k Mlp<'k>,
    background: &'k [f32],
    refs: Option<&'k References<'k>>,
    x: &'k [f32],
    out: &'k mut Attribution<'o>,
    scratch: &'k mut [f32],
}

impl Kernel for Exact<'_, '_> {
    type Output = Result<(), ShapError>;

    #[inline(always)]
    fn call(self) -> Self::Output {
        let Exact { mlp, background, refs, x, out, scratch } = self;
        exact(mlp, background, refs, x, out, scratch)
    }
}

#[cfg_attr(feature = "levels", inline(always))]
fn exact(
    mlp: &Mlp<'_>,
    background: &[f32],
    refs: Option<&References<'_>>,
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
    let width = mlp.max_width();
    let (a, b, zr) = (s.take(width * BLOCK), s.take(width * BLOCK), s.take(width * BLOCK));
    let trace = s.take(mlp.trace_len());
    let layers = mlp.layers();
    let (Some(first_layer), Some(last_layer)) = (layers.first(), layers.last()) else {
        return Err(crate::mlp::MlpError::NoLayers.into());
    };
    // The players: features whose first-layer column is not all zero. The others cannot change
    // the output, so their value is exactly 0 and leaving them out of the game changes no other
    // feature's (Shapley's null-player property); coalitions are masks over the players.
    let mut players = [0usize; MAX_FEATURES];
    let mut n_players = 0;
    for k in 0..features {
        let column = crate::slices::rows(first_layer.weights(), features).filter_map(|row| row.get(k));
        if column.into_iter().any(|w| *w != 0.0)
            && let Some(slot) = players.get_mut(n_players)
        {
            *slot = k;
            n_players += 1;
        }
    }
    // One player at most per feature, `features <= MAX_FEATURES`.
    let players = proven(&players, ..n_players);
    // The features of a coalition of players.
    let spread = |mask: usize| {
        players
            .iter()
            .enumerate()
            .filter(|(b, _)| mask & (1 << b) != 0)
            .fold(0usize, |m, (_, k)| m | (1 << k))
    };
    let coalitions = 1usize << n_players;
    let values = s.take(coalitions * outputs);
    let all = coalitions - 1;

    // v(all) = f(x), v(empty) from the cache when there is one; every other coalition's
    // `mean_k f(x_S, r_k,rest)` from blocks of BLOCK references at a time.
    mlp.trace(x, trace);
    if let Some(v) = rows_mut(values, outputs).nth(all) {
        copy(v, mlp.trace_output(trace));
    }
    let first = match refs {
        Some(r) => {
            // `values` holds every coalition's outputs.
            r.expected_value(mlp, proven_mut(values, ..outputs))?;
            1
        }
        None => 0,
    };
    // An identity output layer is linear: the mean of its outputs over the references is the
    // layer applied once to the mean of its inputs, so the blocks stop before it.
    let linear_last = layers.len() >= 2 && last_layer.activation() == crate::mlp::Activation::Identity;
    let stop = if linear_last { layers.len() - 1 } else { layers.len() };
    let summed = if linear_last { last_layer.inputs() } else { outputs };
    let sums = s.take(coalitions * summed);
    sums.fill(0.0);
    let hidden = first_layer.outputs();
    // Blocks outside, coalitions inside: a block's references are gathered once.
    for (block, lo) in background.chunks((features * BLOCK).max(1)).zip((0..).step_by(BLOCK)) {
        let n = block.len() / features.max(1);
        let mut delta = [[0f32; BLOCK]; MAX_FEATURES];
        if let Some(r) = refs {
            // The first layer from the cached pre-activations: `z(x_S, r) = z(r) + sum over j
            // in S of w_j (x_j - r_j)`, |S| products per unit instead of F.
            for (k, (d, xk)) in delta.iter_mut().zip(x).enumerate() {
                for (dp, rp) in d.iter_mut().zip(block.iter().skip(k).step_by(features.max(1))) {
                    *dp = xk - rp;
                }
            }
            let (traces, trace_len) = r.traces();
            let (zr, _) = zr.as_chunks_mut::<BLOCK>();
            // Block `lo..` of the references whose traces these are.
            let cached = proven(traces, lo * trace_len..);
            for (p, t) in cached.chunks(trace_len.max(1)).take(n).enumerate() {
                for (zu, tu) in zr.iter_mut().zip(t).take(hidden) {
                    if let Some(z) = zu.get_mut(p) {
                        *z = *tu;
                    }
                }
            }
        }
        for (mask, sum) in rows_mut(sums, summed).enumerate().take(all).skip(first) {
            let fmask = spread(mask);
            match refs {
                Some(_) => {
                    let (za, _) = a.as_chunks_mut::<BLOCK>();
                    let (zr, _) = zr.as_chunks::<BLOCK>();
                    let rows = crate::slices::rows(first_layer.weights(), features);
                    for ((zu, w), z0) in za.iter_mut().zip(rows).zip(zr) {
                        let mut acc = *z0;
                        for (k, (wk, d)) in w.iter().zip(&delta).enumerate() {
                            if fmask & (1 << k) != 0 {
                                for (s, dp) in acc.iter_mut().zip(d) {
                                    *s += wk * dp;
                                }
                            }
                        }
                        *zu = acc;
                    }
                }
                // Unit-major inputs b[k * BLOCK + p], then the first layer like the others.
                None => {
                    for (k, (col, xk)) in b.chunks_exact_mut(BLOCK).zip(x).enumerate() {
                        let from_x = fmask & (1 << k) != 0;
                        for (p, slot) in col.iter_mut().enumerate() {
                            *slot = match block.get(p * features + k) {
                                Some(r) if !from_x => *r,
                                _ => *xk,
                            };
                        }
                    }
                    let (inputs, _) = b.as_chunks::<BLOCK>();
                    first_layer.affine_block(inputs, a.as_chunks_mut::<BLOCK>().0);
                }
            }
            // (The cached path's sums are in memory already: a pass of its own.)
            first_layer.activation().apply_all(proven_mut(a, ..hidden * BLOCK));
            // Lanes past the last reference hold stale values that are never read back.
            let y = mlp.forward_block(1..stop, a, b);
            let (y, _) = y.as_chunks::<BLOCK>();
            for (sj, lanes) in sum.iter_mut().zip(y) {
                // A full block's fixed trip count lets the loop unroll; same order either way.
                if n == BLOCK {
                    for yp in lanes {
                        *sj += *yp;
                    }
                } else {
                    for yp in lanes.iter().take(n) {
                        *sj += *yp;
                    }
                }
            }
        }
    }
    for (mask, v) in rows_mut(values, outputs).enumerate().take(all).skip(first) {
        let sum = proven_mut(sums, mask * summed..(mask + 1) * summed);
        sum.iter_mut().for_each(|sj| *sj /= n_refs as f32);
        if linear_last {
            last_layer.affine(sum, v);
        } else {
            copy(v, sum);
        }
    }

    // Shapley weights w[s] = s! (P - 1 - s)! / P! over the P players.
    let mut weights = [0f64; MAX_FEATURES];
    let mut w = 1.0 / n_players.max(1) as f64;
    for (s, slot) in weights.iter_mut().enumerate().take(n_players) {
        *slot = w;
        if s + 1 < n_players {
            w *= (s + 1) as f64 / (n_players - 1 - s) as f64;
        }
    }

    let (phi, base, prediction) = out.parts();
    phi.fill(0.0);
    for (j, phi_j) in rows_mut(phi, features).enumerate() {
        for (i, &k) in players.iter().enumerate() {
            let Some(p) = phi_j.get_mut(k) else { continue };
            // Paired differences v(S + i) - v(S) over the coalitions of the other players.
            let bit = 1usize << i;
            let value = |mask: usize| f64::from(proven_at(values, mask * outputs + j));
            let mut acc = 0f64;
            for mask in (0..coalitions).filter(|m| m & bit == 0) {
                // A coalition of the others has fewer than `n_players` members.
                let w = proven_at(&weights, mask.count_ones() as usize);
                acc += w * (value(mask | bit) - value(mask));
            }
            *p = acc as f32;
        }
    }
    copy(base, proven(values, ..outputs));
    copy(prediction, mlp.trace_output(trace));
    Ok(())
}
