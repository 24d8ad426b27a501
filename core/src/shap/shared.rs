//! DeepSHAP for ReLU networks by the explained input's shared activation pattern.
//!
//! For a ReLU unit, DeepLIFT's rescale multiplier against a reference is exactly 1 where the
//! unit is on for both the input and the reference, exactly 0 where it is off for both, and a
//! ratio in between only where the two disagree. So every reference's multipliers are the
//! input's pattern `s` (1 on, 0 off) plus a sparse correction `e = m - s`, non-zero on the
//! few units where that reference disagrees with the input.
//!
//! Write `A_l = W_l^T` and `M_l = S_l + E_l`. The gradient of output `o` with respect to the
//! activations of layer `j` under one reference's multipliers, `t_j = A_{j+1} M_{j+1} ... A_L
//! M_L e_o`, expands (choosing, in each term, the lowest layer whose correction is taken) into
//!
//! `t_j = s_L[o] R_{j,L}[o] + sum_{i > j} R_{j,i} (E_i t_i)`,
//!
//! where `R_{j,i} = A_{j+1} S_{j+1} ... S_{i-1} A_i` depends on the input only. Its rows,
//! one per unit of layer `i` (`R_{j,i}[v]`: how unit `v` projects back onto layer `j` under
//! the shared pattern), are computed once per explanation. Then, per reference, only the
//! units with a correction are visited: `t_i` at those units, top down, and the input
//! multipliers `t_0 = s_L[o] R_{0,L}[o] + sum_i sum_v R_{0,i}[v] e_v t_i[v]`. The shared first
//! term is the same for every reference, so it is applied once with the mean of `x - r`.
//!
//! This is the same DeepSHAP value as the panel path in real arithmetic (only the rounding
//! differs), at a cost per reference that grows with the number of disagreeing units rather
//! than with the weights: for a trained Q-network most units agree.

use super::rescale::rescale;
use crate::mlp::{Activation, MAX_LAYERS, Mlp, axpy};
use crate::slices::{copy, proven, proven_at, proven_get, proven_mut};

/// Most units (hidden and output) a network may have for this path (its index list lives on
/// the stack); wider networks use the panel path.
#[cfg(target_arch = "arm")]
pub(crate) const MAX_UNITS: usize = 256;
/// Most units (hidden and output) a network may have for this path (its index list lives on
/// the stack); wider networks use the panel path.
#[cfg(not(target_arch = "arm"))]
pub(crate) const MAX_UNITS: usize = 2048;

/// Whether `mlp` takes this path: built with the `shared-pattern` feature (a default; about
/// 6 KB of code on a Cortex-M4F, which a firmware for a tanh policy can leave out), every
/// layer ReLU or identity, at most [`MAX_UNITS`] units.
pub(crate) fn applies(mlp: &Mlp<'_>) -> bool {
    if !cfg!(feature = "shared-pattern") {
        return false;
    }
    let units: usize = mlp.layers().iter().map(|l| l.outputs()).sum();
    units <= MAX_UNITS
        && mlp.layers().iter().all(|l| matches!(l.activation(), Activation::Relu | Activation::Identity))
}

/// Sizes of layer `0` (the inputs) to `L`.
#[cfg_attr(feature = "levels", inline(always))]
fn sizes(mlp: &Mlp<'_>) -> ([usize; MAX_LAYERS + 1], usize) {
    let mut n = [0usize; MAX_LAYERS + 1];
    n[0] = mlp.inputs();
    for (slot, layer) in n.iter_mut().skip(1).zip(mlp.layers()) {
        *slot = layer.outputs();
    }
    (n, mlp.depth())
}

/// Where each stored `R_{j,i}` (for `i >= j + 2`; `R_{i-1,i}` is `W_i` itself) starts in the
/// shared buffer, and the buffer's length.
#[cfg_attr(feature = "levels", inline(always))]
fn offsets(n: &[usize; MAX_LAYERS + 1], depth: usize) -> ([[usize; MAX_LAYERS + 1]; MAX_LAYERS + 1], usize) {
    let mut at = [[0usize; MAX_LAYERS + 1]; MAX_LAYERS + 1];
    let mut len = 0;
    for i in 2..=depth {
        for j in 0..i - 1 {
            if let Some(slot) = at.get_mut(j).and_then(|row| row.get_mut(i)) {
                *slot = len;
            }
            // `j < i <= depth <= MAX_LAYERS`.
            len += proven_at(n, i) * proven_at(n, j);
        }
    }
    (at, len)
}

/// Scratch values [`explain`] needs beyond the input's trace, for a network of `inputs` and
/// these layer widths (a `const fn`, to size a `static`).
pub(crate) const fn scratch_len(inputs: usize, layer_outputs: &[usize]) -> usize {
    let (mut units, mut width, mut outputs, mut shared) = (0, inputs, 0, 0);
    // Widths of the layers at least two below the current one, and of the one just below.
    let (mut below, mut prev) = (0, inputs);
    let mut rest = layer_outputs;
    while let [n_i, tail @ ..] = rest {
        // R_{j,i} for every layer j at least two below layer i (the inputs being layer 0).
        shared += *n_i * below;
        below += prev;
        prev = *n_i;
        units += *n_i;
        if *n_i > width {
            width = *n_i;
        }
        outputs = *n_i;
        rest = tail;
    }
    // pattern + R + (unit, output) sums + shared terms
    // + sum of x - r + one layer's multipliers
    let op = padded(outputs);
    units + shared + units * op + units * op + inputs + width
}

/// Per-unit runs of outputs in the (unit, output) buffers: padded to whole blocks of four.
const fn padded(outputs: usize) -> usize {
    if outputs > 4 { outputs.div_ceil(4) * 4 } else { 4 }
}

/// [`scratch_len`] for this network.
pub(crate) fn scratch_len_of(mlp: &Mlp<'_>) -> usize {
    let (n, depth) = sizes(mlp);
    scratch_len(n[0], proven(&n, 1..=depth))
}

/// Sizes and offsets of one network, worked out once per explanation.
struct Layout {
    /// Units of layer `0` (the inputs) to `depth`.
    n: [usize; MAX_LAYERS + 1],
    /// Layers, not counting the inputs.
    depth: usize,
    /// First unit of layer `l` in the unit-indexed buffers.
    first: [usize; MAX_LAYERS + 2],
    /// Where layer `l`'s `z` starts in a trace.
    trace_at: [usize; MAX_LAYERS + 1],
    /// Where each stored `R_{j,i}` starts in the back-projection buffer ([`offsets`]).
    at: [[usize; MAX_LAYERS + 1]; MAX_LAYERS + 1],
    /// Values of the back-projection buffer.
    shared_len: usize,
    /// Hidden and output units.
    units: usize,
    /// Units of the output layer.
    outputs: usize,
    /// Values per unit in the (unit, output) buffers ([`padded`] outputs).
    op: usize,
}

impl Layout {
    /// Values per unit in the (unit, output) buffers: `op`, which [`padded`] never makes less
    /// than 4; the `max` says so to the optimizer, so chunking by it has no panic path (the
    /// firmware's release image links only without one).
    #[cfg_attr(feature = "levels", inline(always))]
    fn op(&self) -> usize {
        self.op.max(4)
    }

    /// The layout of `mlp`.
    #[cfg_attr(feature = "levels", inline(always))]
    fn of(mlp: &Mlp<'_>) -> Self {
        let (n, depth) = sizes(mlp);
        let (at, shared_len) = offsets(&n, depth);
        let mut first = [0usize; MAX_LAYERS + 2];
        let mut trace_at = [0usize; MAX_LAYERS + 1];
        let mut offset = 0;
        for l in 1..=depth {
            // `l <= depth <= MAX_LAYERS`.
            let width = proven_at(&n, l);
            let start = proven_at(&first, l);
            if let Some(f) = first.get_mut(l + 1) {
                *f = start + width;
            }
            if let Some(t) = trace_at.get_mut(l) {
                *t = offset;
            }
            offset += 2 * width;
        }
        let units = n.iter().skip(1).sum();
        let outputs = mlp.outputs();
        Layout { n, depth, first, trace_at, at, shared_len, units, outputs, op: padded(outputs) }
    }

    /// Units of layer `l` (0 past the last, up to [`MAX_LAYERS`]).
    #[inline(always)]
    fn width(&self, l: usize) -> usize {
        proven_at(&self.n, l)
    }

    /// First unit of layer `l` in the unit-indexed buffers.
    #[inline(always)]
    fn first(&self, l: usize) -> usize {
        proven_at(&self.first, l)
    }

    /// Where `R_{j,i}` (`i >= j + 2`) starts in the back-projection buffer.
    #[inline(always)]
    fn at(&self, j: usize, i: usize) -> usize {
        proven_get(&self.at, j).map_or(0, |r| proven_at(r, i))
    }

    /// Layer `l`'s part of a unit-indexed buffer holding `per` values a unit.
    #[inline(always)]
    fn of_layer<'b>(&self, buf: &'b [f32], l: usize, per: usize) -> &'b [f32] {
        let start = self.first(l) * per;
        // Unit-indexed buffers hold every unit (`per` values each).
        proven(buf, start..start + per * self.width(l))
    }
}

/// The caller's scratch, split into the buffers of one explanation.
struct Parts<'s> {
    /// The input's pattern `s`, one value a unit.
    pattern: &'s mut [f32],
    /// The stored back-projections `R_{j,i}` (`i >= j + 2`), at [`Layout::at`].
    shared: &'s mut [f32],
    /// Per listed correction `q`, `op` values: `e_q t_i[u_q][o]`.
    sums: &'s mut [f32],
    /// Per unit, `op` values: the shared term of `t_i`.
    sigma: &'s mut [f32],
    /// Sum over references of `x - r`.
    sum_dx: &'s mut [f32],
    /// One layer's multipliers.
    m: &'s mut [f32],
}

impl<'s> Parts<'s> {
    /// Splits `scratch` (of [`scratch_len`] values) for a network of this layout.
    #[cfg_attr(feature = "levels", inline(always))]
    fn split(scratch: &'s mut [f32], layout: &Layout) -> Self {
        let (units, op) = (layout.units, layout.op());
        let (pattern, rest) = scratch.split_at_mut(units.min(scratch.len()));
        let (shared, rest) = rest.split_at_mut(layout.shared_len.min(rest.len()));
        let (sums, rest) = rest.split_at_mut((units * op).min(rest.len()));
        let (sigma, rest) = rest.split_at_mut((op * units).min(rest.len()));
        let (sum_dx, m) = rest.split_at_mut(layout.width(0).min(rest.len()));
        Parts { pattern, shared, sums, sigma, sum_dx, m }
    }
}

/// DeepSHAP of `x` (its trace in `x_trace`) against the references (`inputs`, `traces`) into
/// `phi` (`outputs x features`, row-major), through the shared pattern. The caller checked the
/// shapes, that [`applies`] holds and that `scratch` has [`scratch_len`] values.
///
/// Once per explanation: [`input_pattern`] (`s`), [`Active::of`], the rows `R_{j,L}`
/// ([`Down::fill_outputs`]) and [`shared_terms`]. Per reference: [`Corrections::list`] (`e`),
/// the rows of `R` those corrections first need ([`Down::fill_corrected`]), [`propagate`]
/// (`t_i` at the corrected units) and [`accumulate`] (their part of `phi`). Last,
/// [`add_shared_term`] and the mean over references.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(feature = "levels", inline(always))]
pub(crate) fn explain(
    mlp: &Mlp<'_>,
    inputs: &[f32],
    traces: &[f32],
    trace_len: usize,
    x: &[f32],
    x_trace: &[f32],
    phi: &mut [f32],
    scratch: &mut [f32],
) {
    let layout = Layout::of(mlp);
    debug_assert!(scratch.len() >= scratch_len_of(mlp), "the caller sized the scratch");
    let features = layout.width(0);
    let Parts { pattern, shared, sums, sigma, sum_dx, m } = Parts::split(scratch, &layout);

    // Once per explanation. Rows of R_{j,i} below the outputs wait until a reference first
    // corrects their unit: most are never needed.
    input_pattern(mlp, &layout, x_trace, pattern);
    let pattern = &*pattern;
    let active = Active::of(&layout, pattern);
    let down = Down { mlp, layout: &layout, active: &active };
    down.fill_outputs(shared);
    shared_terms(&Projections { mlp, layout: &layout, stored: shared }, pattern, sigma);
    let sigma = &*sigma;

    // Per reference.
    phi.fill(0.0);
    sum_dx.fill(0.0);
    let t = trace_len.max(1);
    let count = (traces.len() / t).min(inputs.len() / features.max(1));
    let mut corrections = Corrections::new();
    let mut ready = [false; MAX_UNITS];
    let mut row_at = [0usize; MAX_UNITS];
    for (r_in, r_trace) in inputs.chunks_exact(features.max(1)).zip(traces.chunks_exact(t)).take(count) {
        corrections.list(mlp, &layout, pattern, x_trace, r_trace, m);
        down.fill_corrected(shared, &mut ready, &corrections);
        let projections = Projections { mlp, layout: &layout, stored: shared };
        propagate(&projections, sigma, &corrections, &mut row_at, sums);
        accumulate(&projections, &corrections, sums, x, r_in, phi);
        for (s, (xi, ri)) in sum_dx.iter_mut().zip(x.iter().zip(r_in)) {
            *s += xi - ri;
        }
    }

    add_shared_term(&Projections { mlp, layout: &layout, stored: shared }, pattern, sum_dx, phi);
    let k = count.max(1) as f32;
    phi.iter_mut().for_each(|p| *p /= k);
}

/// The input's pattern `s` into `pattern` (one value a unit): 1 where a ReLU unit is on, and
/// for identity layers; 0 elsewhere.
#[inline(always)]
fn input_pattern(mlp: &Mlp<'_>, layout: &Layout, x_trace: &[f32], pattern: &mut [f32]) {
    for l in 1..=layout.depth {
        let width = layout.width(l);
        let act = mlp.layers().get(l - 1).map(|la| la.activation()).unwrap_or(Activation::Identity);
        let offset = proven_at(&layout.trace_at, l);
        let (z, _) = Mlp::trace_at(x_trace, offset, width);
        for (s, &z) in pattern.iter_mut().skip(layout.first(l)).take(width).zip(z) {
            *s = if act == Activation::Identity || z > 0.0 { 1.0 } else { 0.0 };
        }
    }
}

/// The input's active units (pattern 1), layer after layer: the only ones `R` sums over.
struct Active {
    /// Unit index within its layer.
    units: [u16; MAX_UNITS],
    /// Layer `l`'s active units end at `end[l]`.
    end: [usize; MAX_LAYERS + 1],
}

impl Active {
    /// Lists the units where `pattern` is 1.
    #[cfg_attr(feature = "levels", inline(always))]
    fn of(layout: &Layout, pattern: &[f32]) -> Self {
        let mut active = Active { units: [0; MAX_UNITS], end: [0; MAX_LAYERS + 1] };
        let mut count = 0;
        for l in 1..=layout.depth {
            for (u, &s) in (0u16..).zip(layout.of_layer(pattern, l, 1)) {
                if let Some(slot) = active.units.get_mut(count) {
                    *slot = u;
                }
                count += usize::from(s != 0.0);
            }
            if let Some(end) = active.end.get_mut(l) {
                *end = count;
            }
        }
        active
    }

    /// Layer `l`'s active units.
    #[inline(always)]
    fn of_layer(&self, l: usize) -> &[u16] {
        // `l <= depth`; the ends ascend.
        let (lo, hi) = (proven_at(&self.end, l.saturating_sub(1)), proven_at(&self.end, l));
        proven(&self.units, lo.min(hi)..hi)
    }
}

/// The back-projections `R_{j,i}` as read: `W_{j+1}` for `i == j + 1`, the stored rows above.
struct Projections<'p, 'm> {
    mlp: &'p Mlp<'m>,
    layout: &'p Layout,
    /// The stored `R_{j,i}` (`i >= j + 2`).
    stored: &'p [f32],
}

impl<'p> Projections<'p, '_> {
    /// `R_{j,i}` as rows of `n_j` values, one row per unit of layer `i`.
    #[inline(always)]
    fn rows(&self, j: usize, i: usize) -> &'p [f32] {
        if i == j + 1 {
            // None above the top layer (`propagate` asks, and reads none of it).
            return self.mlp.layers().get(j).map_or(&[], |l| l.weights());
        }
        let start = self.layout.at(j, i);
        let len = self.layout.width(i) * self.layout.width(j);
        // `offsets` made room for every `R_{j,i}`.
        proven(self.stored, start..start + len)
    }
}

/// The shared term of every `t_i`, `s_L[o] R_{i,L}[o]` (at the top, `t_L = e_o`), into
/// `sigma`: unit-major, `op` values a unit, so the outputs of one unit are adjacent.
#[inline(always)]
fn shared_terms(projections: &Projections<'_, '_>, pattern: &[f32], sigma: &mut [f32]) {
    let layout = projections.layout;
    let (depth, op) = (layout.depth, layout.op());
    sigma.fill(0.0);
    let s_out = layout.of_layer(pattern, depth, 1);
    for i in 1..=depth {
        let n_i = layout.width(i);
        let start = layout.first(i) * op;
        let dst = proven_mut(sigma, start..start + op * n_i);
        if i == depth {
            for (o, d) in dst.chunks_exact_mut(op).enumerate() {
                if let Some(d) = d.get_mut(o) {
                    *d = 1.0;
                }
            }
        } else {
            let top = projections.rows(i, depth);
            for (o, (r, &s)) in top.chunks_exact(n_i.max(1)).zip(s_out).enumerate() {
                for (d, &r) in dst.chunks_exact_mut(op).zip(r) {
                    if let Some(d) = d.get_mut(o) {
                        *d = s * r;
                    }
                }
            }
        }
    }
}

/// One reference's corrections `e = m - s`: the units where its multiplier differs from the
/// input's pattern, listed layer after layer.
struct Corrections {
    /// Unit index within its layer.
    units: [u16; MAX_UNITS],
    /// The correction `e`.
    values: [f32; MAX_UNITS],
    /// Corrections of layers `1..=l` end at `end[l]`.
    end: [usize; MAX_LAYERS + 1],
}

impl Corrections {
    /// An empty list.
    #[cfg_attr(feature = "levels", inline(always))]
    fn new() -> Self {
        Corrections { units: [0; MAX_UNITS], values: [0.0; MAX_UNITS], end: [0; MAX_LAYERS + 1] }
    }

    /// Lists the corrections of the reference with trace `r_trace` (`m` holds one layer's
    /// multipliers).
    #[inline(always)]
    fn list(
        &mut self,
        mlp: &Mlp<'_>,
        layout: &Layout,
        pattern: &[f32],
        x_trace: &[f32],
        r_trace: &[f32],
        m: &mut [f32],
    ) {
        let mut q = 0usize;
        for l in 1..=layout.depth {
            let width = layout.width(l);
            let layer = mlp.layers().get(l - 1);
            if layer.is_some_and(|la| la.activation() == Activation::Relu) {
                let off = proven_at(&layout.trace_at, l);
                let (z, a) = Mlp::trace_at(x_trace, off, width);
                let (zr, ar) = Mlp::trace_at(r_trace, off, width);
                // e = m - s for every unit (vector code), then 64 units at a time: a mask of
                // the non-zero corrections and a visit of its bits.
                // `m` holds the widest layer.
                let e = proven_mut(m, ..width);
                rescale(Activation::Relu, e, z, a, zr, ar);
                for (e, &s) in e.iter_mut().zip(layout.of_layer(pattern, l, 1)) {
                    *e -= s;
                }
                for (c0, ec) in (0u16..).step_by(64).zip(e.chunks(64)) {
                    let mut bits = 0u64;
                    for (k, &e) in ec.iter().enumerate() {
                        bits |= u64::from(e != 0.0) << k;
                    }
                    // Whole 64-value windows where the chunk is whole: loads without checks.
                    let window = <&[f32; 64]>::try_from(ec).ok();
                    while bits != 0 {
                        let k = bits.trailing_zeros() as usize;
                        bits &= bits - 1;
                        let e = match window {
                            Some(w) => proven_at(w, k & 63),
                            // Bits are set below the chunk's length only.
                            None => proven_at(ec, k),
                        };
                        // q never reaches MAX_UNITS (a power of two): the mask only spares
                        // the bounds checks.
                        if let (Some(slot), Some(c)) = (
                            self.units.get_mut(q & (MAX_UNITS - 1)),
                            self.values.get_mut(q & (MAX_UNITS - 1)),
                        ) {
                            *slot = c0 + k as u16;
                            *c = e;
                        }
                        q += 1;
                    }
                }
            }
            if let Some(end) = self.end.get_mut(l) {
                *end = q;
            }
        }
    }

    /// Where layer `l`'s corrections are listed: `end[l - 1]..end[l]`.
    #[inline(always)]
    fn span(&self, l: usize) -> (usize, usize) {
        let end = |l: usize| proven_at(&self.end, l);
        (end(l.saturating_sub(1)), end(l))
    }

    /// Layer `l`'s corrected units.
    #[inline(always)]
    fn units_of(&self, l: usize) -> &[u16] {
        let (lo, hi) = self.span(l);
        proven(&self.units, lo..hi)
    }
}

/// `t_i` at the corrected units, top down, into `sums` (`sums[q][o] = e_q t_i[u_q][o]`): the
/// shared term plus `R_{i,k}[v][u]` times each correction above, four outputs at a time in
/// registers.
#[inline(always)]
fn propagate(
    projections: &Projections<'_, '_>,
    sigma: &[f32],
    corrections: &Corrections,
    row_at: &mut [usize; MAX_UNITS],
    sums: &mut [f32],
) {
    let layout = projections.layout;
    let (depth, op) = (layout.depth, layout.op());
    let total = proven_at(&corrections.end, depth);
    for i in (1..=depth).rev() {
        let (lo, hi) = corrections.span(i);
        if lo == hi {
            continue;
        }
        let n_i = layout.width(i);
        let mid = if i < depth { proven_at(&corrections.end, i + 1).max(hi).min(total) } else { hi };
        row_starts(layout, corrections, i, row_at);
        let base = layout.of_layer(sigma, i, op);
        let (head, above) = sums.split_at_mut((hi * op).min(sums.len()));
        let above = &*above;
        // `lo <= hi <= MAX_UNITS`, and `sums` holds `op` values a unit.
        let ids = proven(&corrections.units, lo..hi);
        let es = proven(&corrections.values, lo..hi);
        let head = proven_mut(head, lo * op..);
        let rows = Rows {
            narrow: n_i <= 256,
            next: projections.rows(i, i + 1),
            next_at: proven(row_at, hi..mid),
            far: projections.stored,
            far_at: proven(row_at, mid..total),
        };
        match op {
            4 => cross::<4>(head, ids, es, base, above, &rows),
            8 => cross::<8>(head, ids, es, base, above, &rows),
            _ => cross_any(op, head, ids, es, base, above, &rows),
        }
    }
}

/// Where each correction above layer `i` finds its row of `R_{i,k}`, into `row_at` (in
/// listing order): in `W_{i+1}` for those of layer `i + 1`, in the stored `R` for the rest.
#[inline(always)]
fn row_starts(layout: &Layout, corrections: &Corrections, i: usize, row_at: &mut [usize; MAX_UNITS]) {
    let n_i = layout.width(i);
    for k in i + 1..=layout.depth {
        let start = if k == i + 1 { 0 } else { layout.at(i, k) };
        let (klo, khi) = corrections.span(k);
        for (slot, &v) in row_at.iter_mut().zip(corrections.units.iter()).take(khi).skip(klo) {
            *slot = start + usize::from(v) * n_i;
        }
    }
}

/// `phi[o] += (x - r) * sum over corrected units of sums[q][o] R_{0,i}[v]` for one reference
/// `r_in`, in blocks of 4 outputs by 8 inputs held in registers over every correction.
#[inline(always)]
fn accumulate(
    projections: &Projections<'_, '_>,
    corrections: &Corrections,
    sums: &[f32],
    x: &[f32],
    r_in: &[f32],
    phi: &mut [f32],
) {
    let layout = projections.layout;
    let (depth, op) = (layout.depth, layout.op());
    let (features, outputs) = (layout.width(0), layout.outputs);
    for o0 in (0..outputs).step_by(4) {
        for f0 in (0..features).step_by(8) {
            let (mut a0, mut a1, mut a2, mut a3) = ([0f32; 8], [0f32; 8], [0f32; 8], [0f32; 8]);
            for i in 1..=depth {
                let r_0i = projections.rows(0, i);
                let (lo, hi) = corrections.span(i);
                let ids = corrections.units_of(i);
                let cs = proven(sums, lo * op..hi * op);
                for (&v, c) in ids.iter().zip(cs.chunks_exact(op)) {
                    let row = load::<8>(r_0i, usize::from(v) * features + f0, features - f0);
                    let [c0, c1, c2, c3] = load::<4>(c, o0, op - o0);
                    axpy(&mut a0, c0, &row);
                    axpy(&mut a1, c1, &row);
                    axpy(&mut a2, c2, &row);
                    axpy(&mut a3, c3, &row);
                }
            }
            // Past the last feature 0 (a block of eight may overhang).
            let dx: [f32; 8] = core::array::from_fn(|j| {
                let i = f0 + j;
                x.get(i).copied().unwrap_or(0.0) - r_in.get(i).copied().unwrap_or(0.0)
            });
            for (k, a) in [a0, a1, a2, a3].iter().enumerate().take(outputs - o0) {
                let start = (o0 + k) * features + f0;
                let end = (start + 8).min((o0 + k + 1) * features);
                for ((p, a), d) in proven_mut(phi, start..end).iter_mut().zip(a).zip(dx) {
                    *p += d * a;
                }
            }
        }
    }
}

/// The shared first term, the same for every reference and so applied once:
/// `phi[o] += s_L[o] R_{0,L}[o] * sum_r (x - r)`.
#[inline(always)]
fn add_shared_term(projections: &Projections<'_, '_>, pattern: &[f32], sum_dx: &[f32], phi: &mut [f32]) {
    let layout = projections.layout;
    let (features, depth) = (layout.width(0), layout.depth);
    let s_out = layout.of_layer(pattern, depth, 1);
    let top = projections.rows(0, depth);
    for (o, p) in phi.chunks_exact_mut(features.max(1)).enumerate() {
        let s = proven_at(s_out, o);
        let row = proven(top, o * features..(o + 1) * features);
        for ((p, &r), &dx) in p.iter_mut().zip(row).zip(sum_dx.iter()) {
            *p += dx * (s * r);
        }
    }
}

/// `N` values of `s` from `start` (`len` of them at most; the rest 0).
#[inline(always)]
fn load<const N: usize>(s: &[f32], start: usize, len: usize) -> [f32; N] {
    if len >= N
        && let Some(Ok(v)) = s.get(start..start + N).map(<[f32; N]>::try_from)
    {
        return v;
    }
    let mut v = [0f32; N];
    // The callers' `len` values from `start` lie in `s`.
    copy(&mut v, proven(s, start..start + len.min(N)));
    v
}

/// Where the rows of `R_{i,k}` for the corrections above layer `i` start: in `next` (the
/// weights of layer `i + 1`) for that layer's corrections, in `far` (the stored `R`) for the
/// rest, in listing order.
struct Rows<'r> {
    /// The layer has at most 256 units (so every unit index is below 256).
    narrow: bool,
    next: &'r [f32],
    next_at: &'r [usize],
    far: &'r [f32],
    far_at: &'r [usize],
}

/// For each corrected unit `u` of a layer (`ids`, corrections `es`): `head[j] = e_j (base[u] +
/// sum_q R_q[u] above[q])`, over runs of `B` outputs. Eight units at a time share each row
/// offset and each `above[q]`, their sums in registers (eight independent chains of adds).
#[inline(always)]
fn cross<const B: usize>(
    head: &mut [f32],
    ids: &[u16],
    es: &[f32],
    base: &[f32],
    above: &[f32],
    rows: &Rows<'_>,
) {
    let (near, far) = above.split_at((rows.next_at.len() * B).min(above.len()));
    let start = |u: usize| -> [f32; B] {
        match base.get(u * B..(u + 1) * B).map(<&[f32; B]>::try_from) {
            Some(Ok(v)) => *v,
            _ => [0.0; B],
        }
    };
    const U: usize = 8;
    let mut heads = head.chunks_exact_mut(U * B);
    let mut units = ids.chunks_exact(U);
    let mut corrections = es.chunks_exact(U);
    for ((h, u), e) in (&mut heads).zip(&mut units).zip(&mut corrections) {
        let mut us = [0usize; U];
        for (d, &u) in us.iter_mut().zip(u) {
            *d = usize::from(u);
        }
        let mut acc = [[0f32; B]; U];
        for (a, &u) in acc.iter_mut().zip(&us) {
            *a = start(u);
        }
        for (src, at, c) in [(rows.next, rows.next_at, near), (rows.far, rows.far_at, far)] {
            for (&at, c) in at.iter().zip(c.chunks_exact(B)) {
                let Ok(c) = <&[f32; B]>::try_from(c) else { continue };
                // A window of 256 values from the row's start (units are below 256 here): its
                // loads need no bounds checks. Near the end of `src` the checked loads.
                match (rows.narrow, src.get(at..at + 256).map(<&[f32; 256]>::try_from)) {
                    (true, Some(Ok(r))) => {
                        for (a, &u) in acc.iter_mut().zip(&us) {
                            axpy(a, r.get(usize::from(u as u8)).copied().unwrap_or(0.0), c);
                        }
                    }
                    _ => {
                        // A row of `src` starts at `at` and holds every unit of the layer.
                        let r = proven(src, at..);
                        for (a, &u) in acc.iter_mut().zip(&us) {
                            axpy(a, proven_at(r, u), c);
                        }
                    }
                }
            }
        }
        for ((h, a), &e) in h.chunks_exact_mut(B).zip(acc).zip(e) {
            for (h, a) in h.iter_mut().zip(a) {
                *h = a * e;
            }
        }
    }
    let rest = heads.into_remainder();
    for ((h, &u), &e) in rest.chunks_exact_mut(B).zip(units.remainder()).zip(corrections.remainder()) {
        let u = usize::from(u);
        let mut acc = start(u);
        for (src, at, c) in [(rows.next, rows.next_at, near), (rows.far, rows.far_at, far)] {
            for (&at, c) in at.iter().zip(c.chunks_exact(B)) {
                if let (Some(&r), Ok(c)) = (src.get(at + u), <&[f32; B]>::try_from(c)) {
                    axpy(&mut acc, r, c);
                }
            }
        }
        for (h, a) in h.iter_mut().zip(acc) {
            *h = a * e;
        }
    }
}

/// [`cross`] for any `op` (more than eight outputs), one unit at a time.
#[inline(always)]
fn cross_any(
    op: usize,
    head: &mut [f32],
    ids: &[u16],
    es: &[f32],
    base: &[f32],
    above: &[f32],
    rows: &Rows<'_>,
) {
    for ((h, &u), &e) in head.chunks_exact_mut(op).zip(ids).zip(es) {
        let u = usize::from(u);
        copy(h, proven(base, u * op..(u + 1) * op));
        let at = rows.next_at.iter().map(|&at| (rows.next, at));
        let at = at.chain(rows.far_at.iter().map(|&at| (rows.far, at)));
        for ((src, at), c) in at.zip(above.chunks_exact(op)) {
            let r = proven_at(src, at + u);
            for (h, &c) in h.iter_mut().zip(c) {
                *h += r * c;
            }
        }
        h.iter_mut().for_each(|v| *v *= e);
    }
}

/// Computes rows of the input's back-projections `R_{j,i}` top down from the weights.
struct Down<'d, 'm> {
    mlp: &'d Mlp<'m>,
    layout: &'d Layout,
    /// The input's active units.
    active: &'d Active,
}

impl Down<'_, '_> {
    /// The rows of `R_{j,L}` of every output `v`, into `shared` (the shared terms need them).
    #[inline(always)]
    fn fill_outputs(&self, shared: &mut [f32]) {
        let depth = self.layout.depth;
        if depth >= 2 {
            for v in 0..self.layout.width(depth) {
                self.fill(shared, depth, v);
            }
        }
    }

    /// The rows of `R_{j,i}` of every unit `corrections` lists that no earlier reference did
    /// (`ready` marks those done), into `shared`.
    #[inline(always)]
    fn fill_corrected(&self, shared: &mut [f32], ready: &mut [bool; MAX_UNITS], corrections: &Corrections) {
        for i in 2..self.layout.depth {
            let start = self.layout.first(i);
            for &v in corrections.units_of(i) {
                let v = usize::from(v);
                if let Some(flag) = ready.get_mut(start + v)
                    && !*flag
                {
                    self.fill(shared, i, v);
                    *flag = true;
                }
            }
        }
    }

    /// Row `v` of `R_{j,i}` for every `j <= i - 2`, into `shared`: from `R_{i-1,i}[v] = W_i[v]`
    /// down, `R_{j,i}[v] = sum over the active units w of layer j + 1 of R_{j+1,i}[v][w]
    /// W_{j+1}[w]`.
    #[cfg_attr(feature = "levels", inline(always))]
    fn fill(&self, shared: &mut [f32], i: usize, v: usize) {
        let size = |l: usize| self.layout.width(l);
        // `l < i <= depth`.
        let weights = |l: usize| proven_get(self.mlp.layers(), l).map_or(&[][..], |la| la.weights());
        let start = |j: usize| self.layout.at(j, i);
        for j in (0..i.saturating_sub(1)).rev() {
            let (n_j, n_up) = (size(j), size(j + 1));
            let act = self.active.of_layer(j + 1);
            let below = weights(j);
            // R_{j+1,i}[v]: W_i's row for the first step, else the row just written.
            let (dst, prev): (&mut [f32], &[f32]) = if j + 2 == i {
                let dst = proven_mut(shared, start(j) + v * n_j..);
                (dst, proven(weights(i - 1), v * n_up..(v + 1) * n_up))
            } else {
                let (lower, upper) = shared.split_at_mut(start(j + 1).min(shared.len()));
                let dst = proven_mut(lower, start(j) + v * n_j..);
                (dst, proven(upper, v * n_up..(v + 1) * n_up))
            };
            let dst = proven_mut(dst, ..n_j);
            let mut c0 = 0;
            while c0 < n_j {
                let left = n_j - c0;
                c0 += if left >= 128 {
                    combine::<128>(dst, prev, act, below, n_j, c0)
                } else if left >= 32 {
                    combine::<32>(dst, prev, act, below, n_j, c0)
                } else if left >= 8 {
                    combine::<8>(dst, prev, act, below, n_j, c0)
                } else {
                    combine::<1>(dst, prev, act, below, n_j, c0)
                };
            }
        }
    }
}

/// `row[c0..][..W] = sum over the listed units w of coef[w] below[w][c0..][..W]` (rows of
/// `below` are `n_j` long), with the `W` sums in registers; returns `W`.
#[inline(always)]
fn combine<const W: usize>(
    row: &mut [f32],
    coef: &[f32],
    units: &[u16],
    below: &[f32],
    n_j: usize,
    c0: usize,
) -> usize {
    let mut acc = [0f32; W];
    for &w in units {
        let w = usize::from(w);
        let start = w * n_j + c0;
        if let (Some(&cv), Some(Ok(b))) =
            (coef.get(w), below.get(start..start + W).map(<&[f32; W]>::try_from))
        {
            axpy(&mut acc, cv, b);
        }
    }
    if let Some(dst) = row.get_mut(c0..c0 + W) {
        copy(dst, &acc);
    }
    W
}
