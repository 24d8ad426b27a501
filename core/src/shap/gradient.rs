//! Gradient attributions: integrated gradients, plain gradients and gradient x input.
//!
//! Integrated gradients (Sundararajan et al. 2017) along the straight path from a baseline `b`
//! to `x`: `phi_i = (x_i - b_i) * integral_0^1 df/dx_i(b + t (x - b)) dt`, with the integral
//! taken by an `n`-point Gauss-Legendre rule (captum's default `gausslegendre`; `n = 50` by
//! default). Completeness, `sum(phi) == f(x) - f(b)`, holds up to the quadrature error, which
//! vanishes for piecewise-linear networks only when no ReLU switches between nodes; the
//! `base` written is `f(b)`, so `base + sum(phi)` differs from the prediction by exactly that
//! error.
//!
//! Gradients and gradient x input are local and not additive: for them `base` is `f(b)` as
//! well, for reference, and `base + sum(phi) != prediction` in general.
//!
//! The baseline is the caller's; the CLI uses the background mean unless told otherwise.

use super::{Attribution, Scratch, ShapError};
use crate::isa::{Isa, Kernel, Portable};
use crate::mlp::{Layer, Mlp, PANEL_ROWS, panel_rows};
use crate::quadrature::{MAX_POINTS, gauss_legendre_unit};
use crate::slices::{copy, proven, proven_at, rows_mut};

/// Quadrature points used when no other count is asked for (captum's default).
pub const DEFAULT_STEPS: usize = 50;

/// Scratch values each function here needs for this network.
pub fn scratch_len(mlp: &Mlp<'_>) -> usize {
    mlp.inputs() + (PANEL_ROWS + 1) * mlp.trace_len() + 3 * PANEL_ROWS * mlp.max_width()
}

/// Integrated gradients of `x` from `baseline` with `steps` Gauss-Legendre points.
pub fn integrated_gradients(
    mlp: &Mlp<'_>,
    x: &[f32],
    baseline: &[f32],
    steps: usize,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    integrated_gradients_on(Portable, mlp, x, baseline, steps, out, scratch)
}

/// [`integrated_gradients`] run on the CPU level `isa` ([`crate::isa`]): the same bits on
/// every level.
pub fn integrated_gradients_on<I: Isa>(
    isa: I,
    mlp: &Mlp<'_>,
    x: &[f32],
    baseline: &[f32],
    steps: usize,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    isa.run(Integrated { isa, mlp, x, baseline, steps, out, scratch })
}

/// One integrated-gradients computation as a [`Kernel`]: its arguments.
struct Integrated<'k, 'o, I> {
    isa: I,
    mlp: &'k Mlp<'k>,
    x: &'k [f32],
    baseline: &'k [f32],
    steps: usize,
    out: &'k mut Attribution<'o>,
    scratch: &'k mut [f32],
}

impl<I: Isa> Kernel for Integrated<'_, '_, I> {
    type Output = Result<(), ShapError>;

    #[inline(always)]
    fn call(self) -> Self::Output {
        let Integrated { isa, mlp, x, baseline, steps, out, scratch } = self;
        integrated(isa, mlp, x, baseline, steps, out, scratch)
    }
}

#[cfg_attr(feature = "levels", inline(always))]
fn integrated<I: Isa>(
    _: I,
    mlp: &Mlp<'_>,
    x: &[f32],
    baseline: &[f32],
    steps: usize,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    if steps == 0 || steps > MAX_POINTS {
        return Err(ShapError::InvalidSteps { steps });
    }
    mlp.check_input(x)?;
    mlp.check_input(baseline)?;
    let (features, outputs, width) = (mlp.inputs(), mlp.outputs(), mlp.max_width());
    out.check(outputs, features)?;
    let mut s = Scratch::new(scratch, scratch_len(mlp))?;
    let t = mlp.trace_len();
    let (point, traces, ends) = (s.take(features), s.take(PANEL_ROWS * t), s.take(t));
    let (grad, tmp, m) = (s.take(PANEL_ROWS * width), s.take(PANEL_ROWS * width), s.take(PANEL_ROWS * width));

    let (phi, base, prediction) = out.parts();
    phi.fill(0.0);
    // Rows are (quadrature point, output) pairs, point-major, back-propagated a panel at a
    // time; every phi still sums its points in ascending order.
    let outputs_1 = outputs.max(1);
    let total = steps * outputs;
    let mut first = 0;
    while first < total {
        let rows = (total - first).min(panel_rows::<I>());
        let p0 = first / outputs_1;
        let p1 = (first + rows).div_ceil(outputs_1);
        let mut weights = [0f32; PANEL_ROWS];
        for ((step, trace), w) in (p0..p1).zip(traces.chunks_exact_mut(t.max(1))).zip(weights.iter_mut()) {
            let (alpha, weight) = gauss_legendre_unit(steps, step);
            let alpha = alpha as f32;
            *w = weight as f32;
            for ((p, xi), bi) in point.iter_mut().zip(x).zip(baseline) {
                *p = bi + alpha * (xi - bi);
            }
            mlp.trace(point, trace);
        }
        let traces = &*traces;
        mlp.backprop::<I>(first, rows, None, grad, tmp, m, |layer, offset, step, m| {
            // The block's points are the panel's, their traces filled above.
            let trace = proven(traces, (step - p0) * t..(step - p0 + 1) * t);
            derivatives(layer, trace, offset, m);
        });
        for (r, k) in (first..first + rows).enumerate() {
            let (step, j) = (k / outputs_1, k % outputs_1);
            let weight = proven_at(&weights, step - p0);
            let Some(phi_j) = phi.get_mut(j * features..(j + 1) * features) else { continue };
            for (p, g) in phi_j.iter_mut().zip(mlp.panel_row(grad, r)) {
                *p += weight * g;
            }
        }
        first += rows;
    }
    for phi_j in rows_mut(phi, features) {
        for ((p, xi), bi) in phi_j.iter_mut().zip(x).zip(baseline) {
            *p *= xi - bi;
        }
    }
    mlp.trace(baseline, ends);
    copy(base, mlp.trace_output(ends));
    mlp.trace(x, ends);
    copy(prediction, mlp.trace_output(ends));
    Ok(())
}

/// Gradients `df_j/dx_i` at `x`; `times_input` multiplies them by `x_i` (gradient x input).
/// `base` receives `f(baseline)`.
pub fn gradients(
    mlp: &Mlp<'_>,
    x: &[f32],
    baseline: &[f32],
    times_input: bool,
    out: &mut Attribution<'_>,
    scratch: &mut [f32],
) -> Result<(), ShapError> {
    mlp.check_input(x)?;
    mlp.check_input(baseline)?;
    let (features, outputs, width) = (mlp.inputs(), mlp.outputs(), mlp.max_width());
    out.check(outputs, features)?;
    let mut s = Scratch::new(scratch, scratch_len(mlp))?;
    let (_, trace, ends) = (s.take(features), s.take(mlp.trace_len()), s.take(mlp.trace_len()));
    let (grad, tmp, m) = (s.take(PANEL_ROWS * width), s.take(PANEL_ROWS * width), s.take(PANEL_ROWS * width));

    let (phi, base, prediction) = out.parts();
    gradient_at::<Portable>(mlp, x, trace, grad, tmp, m, |j, i, g| {
        if let (Some(p), Some(xi)) = (phi.get_mut(j * features + i), x.get(i)) {
            *p = if times_input { g * xi } else { g };
        }
    });
    copy(prediction, mlp.trace_output(trace));
    mlp.trace(baseline, ends);
    copy(base, mlp.trace_output(ends));
    Ok(())
}

/// Forward at `point` into `trace`, then the gradient of every output: `each(j, i, g)` gets
/// `g = df_j/dx_i` (outputs a panel of the level's rows at a time, in `grad`).
fn gradient_at<I: Isa>(
    mlp: &Mlp<'_>,
    point: &[f32],
    trace: &mut [f32],
    grad: &mut [f32],
    tmp: &mut [f32],
    m: &mut [f32],
    mut each: impl FnMut(usize, usize, f32),
) {
    mlp.trace(point, trace);
    let trace = &*trace;
    let outputs = mlp.outputs();
    let mut first = 0;
    while first < outputs {
        let rows = (outputs - first).min(panel_rows::<I>());
        mlp.backprop::<I>(first, rows, None, grad, tmp, m, |layer, offset, _, m| {
            derivatives(layer, trace, offset, m)
        });
        for (j, r) in (first..).zip(0..rows) {
            for (i, &g) in mlp.panel_row(grad, r).iter().enumerate() {
                each(j, i, g);
            }
        }
        first += rows;
    }
}

/// The derivatives of `layer`'s activation at the point whose forward pass is `trace` (the
/// layer's `z` at `offset`), into `m`.
#[cfg_attr(feature = "levels", inline(always))]
fn derivatives(layer: &Layer<'_>, trace: &[f32], offset: usize, m: &mut [f32]) {
    let act = layer.activation();
    let (z, a) = Mlp::trace_at(trace, offset, layer.outputs());
    for (mu, (&z, &a)) in m.iter_mut().zip(z.iter().zip(a)) {
        *mu = act.derivative(z, a);
    }
}
