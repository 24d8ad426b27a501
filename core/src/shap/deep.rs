//! DeepSHAP for dense networks: DeepLIFT's rescale rule averaged over a reference set.
//!
//! For one reference `r`, every activation unit passes back the ratio
//! `m = (f(z) - f(z_r)) / (z - z_r)` in place of its derivative (the derivative at `z_r` where
//! `|z - z_r| < 1e-6`, as shap does); linear layers pass multipliers back unchanged. The
//! attribution of input `i` for output `j` is the mean over references of
//! `(x_i - r_i) * m_ij`, so that for every output
//!
//! `base + sum_i phi_i == f(x)`, with `base = mean_r f(r)`,
//!
//! up to f32 rounding (and the gradient fallback's `1e-6` window). Values are in raw output
//! space (logits or Q-values).
//!
//! The references' forward passes do not depend on the explained input, so they are computed
//! once and cached ([`References`]); an explanation then costs one forward pass of `x` and one
//! backward pass per reference for all outputs together.
//!
//! Two exact ways compute it, equal up to f32 rounding (a test holds them together):
//!
//! * **panels** (every network): the (reference, output) rows are back-propagated
//!   [`PANEL_ROWS`] at a time through a register-tiled product, each row's multipliers applied
//!   as the active units are listed. This is the path the firmware runs.
//! * **shared pattern** (ReLU and identity layers, with the `shared-pattern` feature, a
//!   default): a ReLU unit's multiplier is exactly 1 or 0 wherever the reference agrees with
//!   the input, so each reference only corrects the few units where it disagrees; the
//!   input's own back-projections are computed once per explanation. For the LunarLander
//!   Q-network this visits about a fifth of the units per reference.
//!
//! ```
//! use embex_core::mlp::{Activation, Dense, Mlp};
//! use embex_core::shap::{Attribution, deep::{References, deep_shap, scratch_len}};
//! let w = Dense::<2, 1>::new([[2.0, -1.0]], [0.5]);
//! let net = Mlp::new(&[w.layer(Activation::Identity)?])?;
//! let background = [0.0, 0.0, 2.0, 2.0]; // two references
//! let mut traces = [0.0; 4];
//! let refs = References::build(&net, &background, &mut traces)?;
//! let (mut phi, mut base, mut pred) = ([0.0; 2], [0.0; 1], [0.0; 1]);
//! let mut out = Attribution::new(1, 2, &mut phi, &mut base, &mut pred)?;
//! let mut scratch = vec![0.0; scratch_len(&net)];
//! deep_shap(&net, &refs, &[3.0, 1.0], &mut out, &mut scratch)?;
//! // A linear model: phi = w * (x - mean(background)).
//! assert_eq!(out.phi(0), &[4.0, 0.0]);
//! assert_eq!(out.base(), &[1.5]);
//! # Ok::<(), embex_core::shap::ShapError>(())
//! ```

pub use super::rescale::RESCALE_EPSILON;
use super::rescale::rescale;
use super::{Attribution, Scratch, ShapError, check_background, shared};
use crate::background::{Admission, Admitter};
use crate::isa::{Isa, Kernel, Portable};
use crate::mlp::{Activation, Mlp, PANEL_ROWS, panel_rows};
use crate::slices::{copy, proven, proven_mut, rows, rows_mut};

/// A reference set with the cached forward passes of each reference.
#[derive(Debug, Clone, Copy)]
pub struct References<'a> {
    inputs: &'a [f32],
    traces: &'a [f32],
    features: usize,
    trace_len: usize,
    count: usize,
}

impl<'a> References<'a> {
    /// Validates `background` (`rows x model inputs`, finite, non-empty) and fills `traces`
    /// (`rows * mlp.trace_len()` values) with its forward passes.
    pub fn build(mlp: &Mlp<'_>, background: &'a [f32], traces: &'a mut [f32]) -> Result<Self, ShapError> {
        let features = mlp.inputs();
        let count = check_background(background, features)?;
        let trace_len = mlp.trace_len();
        let expected = count * trace_len;
        let traces =
            traces.get_mut(..expected).ok_or(ShapError::ScratchTooSmall { needed: expected, found: 0 })?;
        for (row, trace) in rows(background, features).zip(rows_mut(traces, trace_len)) {
            mlp.trace(row, trace);
        }
        Ok(References { inputs: background, traces, features, trace_len, count })
    }

    /// Number of references.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Always false: an empty set is rejected when built.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The reference states, row-major.
    pub fn inputs(&self) -> &'a [f32] {
        self.inputs
    }

    /// The cached forward passes, one trace of `trace_len` values per reference.
    pub(crate) fn traces(&self) -> (&'a [f32], usize) {
        (self.traces, self.trace_len)
    }

    /// The first `n` references (at least one, at most all): for measuring how the cost of an
    /// explanation grows with the buffer.
    pub fn first(&self, n: usize) -> References<'a> {
        let n = n.clamp(1, self.count.max(1));
        // `build` checked `count` references and their traces.
        References {
            inputs: proven(self.inputs, ..n * self.features),
            traces: proven(self.traces, ..n * self.trace_len),
            count: n.min(self.count),
            ..*self
        }
    }

    /// `mean_r f(r)` for every output: the base value of DeepSHAP and exact Shapley.
    pub fn expected_value(&self, mlp: &Mlp<'_>, out: &mut [f32]) -> Result<(), ShapError> {
        self.check(mlp)?;
        expected_value(mlp, self.traces, self.trace_len, out)
    }

    fn check(&self, mlp: &Mlp<'_>) -> Result<(), ShapError> {
        if mlp.inputs() != self.features || mlp.trace_len() != self.trace_len {
            return Err(ShapError::StaleCache);
        }
        Ok(())
    }
}

#[cfg_attr(feature = "levels", inline(always))]
fn expected_value(mlp: &Mlp<'_>, traces: &[f32], trace_len: usize, out: &mut [f32]) -> Result<(), ShapError> {
    if out.len() != mlp.outputs() {
        return Err(ShapError::OutputLength { expected: mlp.outputs(), found: out.len() });
    }
    out.fill(0.0);
    let mut count = 0usize;
    for trace in rows(traces, trace_len) {
        for (o, y) in out.iter_mut().zip(mlp.trace_output(trace)) {
            *o += *y;
        }
        count += 1;
    }
    let n = count.max(1) as f32;
    out.iter_mut().for_each(|o| *o /= n);
    Ok(())
}

/// The one formula of DeepSHAP's scratch: a trace, plus the larger of the panel path's three
/// panels of the widest layer and the shared-pattern path's buffers (`shared_path`, 0 when that
/// path is not taken).
const fn scratch_of(trace: usize, width: usize, shared_path: usize) -> usize {
    let panel = 3 * PANEL_ROWS * width;
    trace + if panel > shared_path { panel } else { shared_path }
}

/// Scratch values [`deep_shap`] needs for this network.
pub fn scratch_len(mlp: &Mlp<'_>) -> usize {
    let path = if shared::applies(mlp) { shared::scratch_len_of(mlp) } else { 0 };
    scratch_of(mlp.trace_len(), mlp.max_width(), path)
}

/// [`scratch_len`] for any network of these sizes (whatever its activations), as a `const fn`
/// (to size a `static`); at least [`scratch_len`] of every such network.
pub const fn scratch_len_for(inputs: usize, layer_outputs: &[usize]) -> usize {
    // Without the feature no network takes the shared-pattern path.
    let path = if cfg!(feature = "shared-pattern") { shared::scratch_len(inputs, layer_outputs) } else { 0 };
    scratch_of(crate::mlp::trace_len(layer_outputs), crate::mlp::max_width(inputs, layer_outputs), path)
}

/// DeepSHAP attributions of `x` against `refs`, for every output. Rejects NaN/Inf in `x`.
pub fn deep_shap(
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    deep_shap_on(Portable, mlp, refs, x, out, scratch)
}

/// [`deep_shap`] run on the CPU level `isa` ([`crate::isa`]): the same bits on every level.
pub fn deep_shap_on<I: Isa>(
    isa: I,
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    refs.check(mlp)?;
    isa.run(Explain { isa, mlp, refs, x, only: None, out, scratch })
}

/// DeepSHAP attributions of `x` against `refs` for output `output` alone (what a controller
/// records for the action it took): `out`'s row of `output` holds the very bits [`deep_shap`]
/// gives it, the other outputs' rows are NaN (not computed); base values and predictions are
/// every output's. Networks without a shared-pattern path back-propagate only that output's
/// rows (half the work for two outputs); the others compute every output. `output` past the
/// last is an `Err`.
pub fn deep_shap_output(
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    output: usize,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    deep_shap_output_on(Portable, mlp, refs, x, output, out, scratch)
}

/// [`deep_shap_output`] run on the CPU level `isa` ([`crate::isa`]): the same bits on every
/// level.
pub fn deep_shap_output_on<I: Isa>(
    isa: I,
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    output: usize,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    refs.check(mlp)?;
    if output >= mlp.outputs() {
        return Err(ShapError::NoSuchOutput { output, outputs: mlp.outputs() });
    }
    isa.run(Explain { isa, mlp, refs, x, only: Some(output), out, scratch })
}

/// One DeepSHAP explanation as a [`Kernel`]: its arguments.
struct Explain<'k, 'o, I> {
    isa: I,
    mlp: &'k Mlp<'k>,
    refs: &'k References<'k>,
    x: &'k [f32],
    only: Option<usize>,
    out: &'k mut Attribution<'o>,
    scratch: &'k mut [f32],
}

impl<I: Isa> Kernel for Explain<'_, '_, I> {
    type Output = Result<(), ShapError>;

    #[inline(always)]
    fn call(self) -> Self::Output {
        let Explain { isa, mlp, refs, x, only, out, scratch } = self;
        explain(isa, mlp, refs, x, only, out, scratch)
    }
}

#[cfg_attr(feature = "levels", inline(always))]
fn explain<I: Isa>(
    _: I,
    mlp: &Mlp<'_>,
    refs: &References<'_>,
    x: &[f32],
    only: Option<usize>,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    let (inputs, traces, trace_len) = (refs.inputs, refs.traces, refs.trace_len);
    mlp.check_input(x)?;
    let (features, outputs) = (mlp.inputs(), mlp.outputs());
    out.check(outputs, features)?;
    let mut scratch = Scratch::new(scratch, scratch_len(mlp))?;
    let x_trace = scratch.take(mlp.trace_len());
    mlp.trace(x, x_trace);
    let (phi, base, prediction) = out.parts();
    let rest = scratch.rest();
    // ReLU networks by the input's shared pattern, others panel by panel: the same values
    // (up to rounding), the first much faster where most units agree with the input.
    if shared::applies(mlp) {
        shared::explain(mlp, inputs, traces, trace_len, x, x_trace, phi, rest);
    } else {
        panels::<I>(mlp, inputs, traces, trace_len, x, x_trace, only, phi, rest);
    }
    if let Some(o) = only {
        for (j, row) in phi.chunks_exact_mut(features.max(1)).enumerate() {
            if j != o {
                row.fill(f32::NAN);
            }
        }
    }
    expected_value(mlp, traces, trace_len, base)?;
    copy(prediction, mlp.trace_output(x_trace));
    Ok(())
}

/// DeepSHAP by back-propagating panels of (reference, output) rows through every unit (with
/// `only = Some(o)`, (reference) rows of output `o`: its row of `phi` alone is written).
/// `scratch` holds `3 * PANEL_ROWS * max_width` values.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(feature = "levels", inline(always))]
fn panels<I: Isa>(
    mlp: &Mlp<'_>,
    inputs: &[f32],
    traces: &[f32],
    trace_len: usize,
    x: &[f32],
    x_trace: &[f32],
    only: Option<usize>,
    phi: &mut [f32],
    scratch: &mut [f32],
) {
    let (features, outputs, width) = (mlp.inputs(), mlp.outputs(), mlp.max_width());
    let mut scratch = Scratch { rest: scratch };
    let panel_rows = panel_rows::<I>();
    let panel = scratch.take(panel_rows * width);
    let tmp = scratch.take(panel_rows * width);
    let m = scratch.take(panel_rows * width);
    phi.fill(0.0);
    let t = trace_len.max(1);
    let count = (traces.len() / t).min(inputs.len() / features.max(1));
    // Rows are (reference, output) pairs, reference-major (or references, for one output),
    // back-propagated a panel at a time; every phi sums its references in ascending order
    // whatever the panel size.
    let per_ref = if only.is_some() { 1 } else { outputs.max(1) };
    let total = count * per_ref;
    let mut first = 0;
    while first < total {
        let rows = (total - first).min(panel_rows);
        mlp.backprop::<I>(first, rows, only, panel, tmp, m, |layer, offset, b, m| {
            let act = layer.activation();
            if act == Activation::Identity {
                m.fill(1.0);
                return;
            }
            let n = layer.outputs();
            // `b` is one of the `count` references.
            let r_trace = proven(traces, b * t..(b + 1) * t);
            let (z, a) = Mlp::trace_at(x_trace, offset, n);
            let (zr, ar) = Mlp::trace_at(r_trace, offset, n);
            rescale(act, m, z, a, zr, ar);
        });
        for (r, k) in (first..first + rows).enumerate() {
            let (b, j) = (k / per_ref, only.unwrap_or(k % per_ref));
            let r_in = proven(inputs, b * features..(b + 1) * features);
            let Some(phi_j) = phi.get_mut(j * features..(j + 1) * features) else { continue };
            for (p, ((xi, ri), g)) in phi_j.iter_mut().zip(x.iter().zip(r_in).zip(mlp.panel_row(panel, r))) {
                *p += (xi - ri) * g;
            }
        }
        first += rows;
    }
    let n = count.max(1) as f32;
    phi.iter_mut().for_each(|p| *p /= n);
}

/// Storage of a [`DeepBackground`]: `N` references of `F` features and their `T` trace values
/// each. All zeros until used, so a `static` of it costs RAM (`.bss`) but no flash.
#[derive(Debug, Clone)]
pub struct ReferenceStore<const N: usize, const F: usize, const T: usize> {
    inputs: [[f32; F]; N],
    traces: [[f32; T]; N],
}

impl<const N: usize, const F: usize, const T: usize> ReferenceStore<N, F, T> {
    /// Empty (zeroed) storage.
    pub const fn new() -> Self {
        ReferenceStore { inputs: [[0.0; F]; N], traces: [[0.0; T]; N] }
    }
}

impl<const N: usize, const F: usize, const T: usize> Default for ReferenceStore<N, F, T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const F: usize, const T: usize> ReferenceStore<N, F, T> {
    /// The storage as the flat slices [`DeepBackground::new`] takes.
    pub fn slices(&mut self) -> (&mut [f32], &mut [f32]) {
        (self.inputs.as_flattened_mut(), self.traces.as_flattened_mut())
    }
}

/// A bounded reference buffer with its cached traces, over borrowed storage (a `static`
/// [`ReferenceStore`] on the device, `Vec`s on the host: the same code either way). This is the
/// thesis's Algorithm 1 (chapter 3) on the device: states visited by the policy are offered with
/// [`DeepBackground::observe`], the admission policy (ring or reservoir) picks the slot, and
/// that slot's forward pass is refreshed at once, so the cache and the expected value are
/// always current.
#[derive(Debug)]
pub struct DeepBackground<'s> {
    inputs: &'s mut [f32],
    traces: &'s mut [f32],
    features: usize,
    trace_len: usize,
    admit: Admitter,
}

impl<'s> DeepBackground<'s> {
    /// An empty buffer for `mlp` over `inputs` (`capacity x mlp.inputs()` values) and `traces`
    /// (`capacity x mlp.trace_len()` values), with the given admission policy and seed.
    pub fn new(
        mlp: &Mlp<'_>,
        inputs: &'s mut [f32],
        traces: &'s mut [f32],
        policy: Admission,
        seed: u64,
    ) -> Result<Self, ShapError> {
        let (features, trace_len) = (mlp.inputs(), mlp.trace_len());
        let capacity = inputs.len().checked_div(features).unwrap_or(0);
        if capacity == 0 || capacity * features != inputs.len() {
            return Err(ShapError::BackgroundShape { features, found: inputs.len() });
        }
        if traces.len() != capacity * trace_len {
            return Err(ShapError::ScratchTooSmall { needed: capacity * trace_len, found: traces.len() });
        }
        Ok(DeepBackground {
            inputs,
            traces,
            features,
            trace_len,
            admit: Admitter::new(policy, capacity, seed),
        })
    }

    /// Offers a visited state. Returns the slot written, or `None` if the policy discarded it.
    /// Non-finite states are rejected (they would poison every later explanation).
    pub fn observe(&mut self, mlp: &Mlp<'_>, state: &[f32]) -> Result<Option<usize>, ShapError> {
        if mlp.inputs() != self.features || mlp.trace_len() != self.trace_len {
            return Err(ShapError::StaleCache);
        }
        mlp.check_input(state)?;
        let Some(slot) = self.admit.admit() else { return Ok(None) };
        let (f, t) = (self.features, self.trace_len);
        // The admitter's slots are below the capacity `new` checked both buffers for.
        let input = proven_mut(self.inputs, slot * f..(slot + 1) * f);
        let trace = proven_mut(self.traces, slot * t..(slot + 1) * t);
        crate::slices::copy(input, state);
        mlp.trace(input, trace);
        Ok(Some(slot))
    }

    /// Stored references.
    pub fn len(&self) -> usize {
        self.admit.len()
    }

    /// True while nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.admit.is_empty()
    }

    /// The admission state (policy, states seen).
    pub fn admitter(&self) -> &Admitter {
        &self.admit
    }

    /// The references with their traces, for [`deep_shap`] and [`crate::shap::exact`].
    pub fn references(&self) -> Result<References<'_>, ShapError> {
        let n = self.len();
        if n == 0 {
            return Err(ShapError::EmptyBackground);
        }
        // The store admits at most its capacity.
        let inputs = proven(self.inputs, ..n * self.features);
        let traces = proven(self.traces, ..n * self.trace_len);
        Ok(References { inputs, traces, features: self.features, trace_len: self.trace_len, count: n })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::background::SplitMix64;
    use crate::mlp::Layer;
    use std::vec;
    use std::vec::Vec;

    /// The shared-pattern path (ReLU networks) and the panel path agree on random ReLU
    /// networks of every depth, with ReLU or identity outputs, to f32 rounding.
    #[test]
    fn shared_pattern_path_equals_panel_path() {
        let mut rng = SplitMix64::new(11);
        let shapes: [&[usize]; 6] =
            [&[3, 2], &[5, 7, 3], &[8, 16, 9, 4], &[4, 12, 10, 6, 1], &[6, 9, 8, 7, 5, 3], &[2, 1]];
        for (case, sizes) in shapes.iter().enumerate() {
            for relu_output in [false, true] {
                let params: Vec<(Vec<f32>, Vec<f32>)> = sizes
                    .windows(2)
                    .map(|w| {
                        let weights = (0..w[0] * w[1]).map(|_| rng.symmetric_f32()).collect();
                        let bias = (0..w[1]).map(|_| 0.3 * rng.symmetric_f32()).collect();
                        (weights, bias)
                    })
                    .collect();
                let depth = params.len();
                let layers: Vec<Layer<'_>> = params
                    .iter()
                    .zip(sizes.windows(2))
                    .enumerate()
                    .map(|(l, ((w, b), s))| {
                        let act = if l + 1 < depth || relu_output {
                            Activation::Relu
                        } else {
                            Activation::Identity
                        };
                        Layer::new(s[0], s[1], w, b, act).unwrap()
                    })
                    .collect();
                let mlp = Mlp::new(&layers).unwrap();
                assert!(shared::applies(&mlp));
                let (features, outputs) = (sizes[0], *sizes.last().unwrap());
                // Under Miri (which interprets every instruction) fewer references and rows
                // walk the same code paths.
                let (refs, rows) = if cfg!(miri) { (4, 1) } else { (13, 5) };
                let background: Vec<f32> = (0..refs * features).map(|_| 2.0 * rng.symmetric_f32()).collect();
                let mut traces = vec![0.0; refs * mlp.trace_len()];
                let references = References::build(&mlp, &background, &mut traces).unwrap();
                for _ in 0..rows {
                    let x: Vec<f32> = (0..features).map(|_| 2.0 * rng.symmetric_f32()).collect();
                    let mut x_trace = vec![0.0; mlp.trace_len()];
                    mlp.trace(&x, &mut x_trace);
                    type Path = fn(&Mlp<'_>, &[f32], &[f32], usize, &[f32], &[f32], &mut [f32], &mut [f32]);
                    let all_panels: Path =
                        |m, i, t, tl, x, xt, phi, s| panels::<Portable>(m, i, t, tl, x, xt, None, phi, s);
                    let [via_shared, via_panels] = [shared::explain as Path, all_panels].map(|path| {
                        let mut phi = vec![f32::NAN; outputs * features];
                        let mut scratch = vec![0.0; scratch_len(&mlp)];
                        let (traces, t) = (references.traces, references.trace_len);
                        path(&mlp, &background, traces, t, &x, &x_trace, &mut phi, &mut scratch);
                        phi
                    });
                    let scale = via_panels.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                    for (k, (a, b)) in via_shared.iter().zip(&via_panels).enumerate() {
                        assert!(
                            (a - b).abs() <= 1e-5 * scale,
                            "case {case} relu_output {relu_output} value {k}: {a} vs {b}"
                        );
                    }
                }
            }
        }
    }

    /// One output's DeepSHAP gives that output's row of every output's, bit for bit (tanh,
    /// sigmoid and ReLU networks; two and five outputs; 13 references, so panels hold different
    /// references in the two numberings), NaN in the other rows, and rejects an output past
    /// the last.
    #[test]
    fn one_output_is_that_row_of_all_outputs() {
        let mut rng = SplitMix64::new(5);
        for (sizes, act) in [
            (&[4usize, 32, 32, 2][..], Activation::Tanh),
            (&[3, 9, 5][..], Activation::Sigmoid),
            (&[6, 10, 7, 5][..], Activation::Relu),
        ] {
            let params: Vec<(Vec<f32>, Vec<f32>)> = sizes
                .windows(2)
                .map(|w| {
                    (
                        (0..w[0] * w[1]).map(|_| rng.symmetric_f32()).collect(),
                        (0..w[1]).map(|_| 0.2 * rng.symmetric_f32()).collect(),
                    )
                })
                .collect();
            let depth = params.len();
            let layers: Vec<Layer<'_>> = params
                .iter()
                .zip(sizes.windows(2))
                .enumerate()
                .map(|(l, ((w, b), s))| {
                    Layer::new(s[0], s[1], w, b, if l + 1 < depth { act } else { Activation::Identity })
                        .unwrap()
                })
                .collect();
            let mlp = Mlp::new(&layers).unwrap();
            let (features, outputs) = (sizes[0], *sizes.last().unwrap());
            let refs = if cfg!(miri) { 3 } else { 13 };
            let background: Vec<f32> = (0..refs * features).map(|_| 2.0 * rng.symmetric_f32()).collect();
            let mut traces = vec![0.0; refs * mlp.trace_len()];
            let references = References::build(&mlp, &background, &mut traces).unwrap();
            let x: Vec<f32> = (0..features).map(|_| 2.0 * rng.symmetric_f32()).collect();
            let mut scratch = vec![0.0; scratch_len(&mlp)];
            let (mut phi, mut base, mut pred) =
                (vec![0.0; outputs * features], vec![0.0; outputs], vec![0.0; outputs]);
            let mut all = Attribution::new(outputs, features, &mut phi, &mut base, &mut pred).unwrap();
            deep_shap(&mlp, &references, &x, &mut all, &mut scratch).unwrap();
            for o in 0..outputs {
                let (mut phi1, mut base1, mut pred1) =
                    (vec![0.0; outputs * features], vec![0.0; outputs], vec![0.0; outputs]);
                let mut one = Attribution::new(outputs, features, &mut phi1, &mut base1, &mut pred1).unwrap();
                deep_shap_output(&mlp, &references, &x, o, &mut one, &mut scratch).unwrap();
                for j in 0..outputs {
                    if j == o {
                        let bits = |a: &[f32]| a.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(one.phi(j)), bits(all.phi(j)), "{act:?} output {o}");
                    } else {
                        assert!(one.phi(j).iter().all(|v| v.is_nan()), "{act:?} row {j} of output {o}");
                    }
                }
                assert_eq!(one.base(), all.base());
                assert_eq!(one.prediction(), all.prediction());
            }
            let (mut phi1, mut base1, mut pred1) =
                (vec![0.0; outputs * features], vec![0.0; outputs], vec![0.0; outputs]);
            let mut one = Attribution::new(outputs, features, &mut phi1, &mut base1, &mut pred1).unwrap();
            assert_eq!(
                deep_shap_output(&mlp, &references, &x, outputs, &mut one, &mut scratch),
                Err(ShapError::NoSuchOutput { output: outputs, outputs })
            );
        }
    }
}
