//! The register-tiled backward product of [`Mlp::backprop`](super::Mlp::backprop):
//! `out = W^T (m * g)` over a panel of gradient rows, with its cut as parameters.
//!
//! A [`Tiling`] names the cut: rows per panel, inputs per tile, units listed at a time, and
//! whether the code is the device's lean one. Every tiling sums every output value over the
//! units in ascending order from 0.0, so every tiling gives the same bits. A level without
//! 512-bit vectors takes [`NARROW_PANEL`] rows by [`NARROW_COLS`], one with them
//! [`WIDE_PANEL`] by [`WIDE_COLS`] (at most [`PANEL_ROWS`]), with [`UNIT_CHUNK`] and [`LEAN`]
//! ([`crate::isa`]); the tests hold
//! every tiling a target uses (the Cortex-M's, AVX2's and AVX-512's) to the plain sum on
//! whatever machine runs them.

use super::{Layer, TILE_ROWS, axpy};
#[cfg(doc)]
use super::{NARROW_COLS, NARROW_PANEL, PANEL_ROWS, WIDE_COLS, WIDE_PANEL};
use crate::slices::{proven, proven_mut};

/// How [`Tiling::backward_panel`] cuts its work: `PANEL` gradient rows (whole tiles of
/// [`TILE_ROWS`]), tiles of `COLS` inputs (fewer at a layer's last inputs), units listed
/// `CHUNK` at a time (the list lives on the stack), and `LEAN`: the device's smaller code (a
/// layer's last inputs one at a time, the list always taken) rather than the host's.
pub(crate) struct Tiling<const PANEL: usize, const COLS: usize, const CHUNK: usize, const LEAN: bool>;

/// Whether this target runs the lean code (the Cortex-M keeps one path in its flash).
pub(crate) const LEAN: bool = cfg!(target_arch = "arm");

/// On the host, layers with fewer inputs than this sum over every unit rather than list the
/// active ones.
const LIST_MIN_INPUTS: usize = 16;
/// Units listed at a time by [`Tiling::backward_panel`] on this target.
#[cfg(target_arch = "arm")]
pub(crate) const UNIT_CHUNK: usize = 128;
/// Units listed at a time by [`Tiling::backward_panel`] on this target.
#[cfg(not(target_arch = "arm"))]
pub(crate) const UNIT_CHUNK: usize = 512;

/// The multipliers [`Tiling::backward_panel`] scales a panel's rows by: row `r` by
/// `rows[r]`, one per unit of the layer (an empty slice for rows past the block: 0).
pub(crate) struct Scale<'a, const PANEL: usize> {
    /// Row `r`'s multipliers.
    pub(crate) rows: [&'a [f32]; PANEL],
}

impl<const PANEL: usize, const COLS: usize, const CHUNK: usize, const LEAN: bool>
    Tiling<PANEL, COLS, CHUNK, LEAN>
{
    /// The cut's own rules, checked where a tiling is used: whole tiles of rows, at least one
    /// input per tile and one unit per chunk, units numbered in `u32`.
    const VALID: () = {
        assert!(PANEL > 0 && PANEL.is_multiple_of(TILE_ROWS), "a panel is whole tiles of rows");
        assert!(COLS > 0, "a tile has inputs");
        assert!(CHUNK > 0 && CHUNK <= u32::MAX as usize, "a chunk has units numbered in u32");
    };

    /// `out = W^T (m * g)` for a panel of `PANEL` gradient rows, each a run of `width`
    /// values (row `r`'s value of unit `u` at `r * width + u`): `g` holds the layer's
    /// `outputs` units in each row and is scaled in place by each row's multipliers
    /// (`scale`); `out` receives the layer's `inputs` the same way.
    ///
    /// A register-tiled product: after a ReLU or HardTanh layer, whose multipliers are often
    /// zero, the units where some row is non-zero are listed first; other layers sum over every
    /// unit without a list. A tile is [`TILE_ROWS`] rows by `COLS` (or fewer) inputs:
    /// for each unit the tile loads that unit's weights of its inputs (contiguous, a vector
    /// load on the host) once and multiplies them by each row's value of the unit, so its sums
    /// stay in registers and each weight serves every row. Every output value is the sum over
    /// the units in ascending order from 0.0, whatever the tiling, so every target and tiling
    /// computes the same bits. Skipping zero products never changes a sum's bits (weights are
    /// finite; sums start at +0.0 and never become -0.0).
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn backward_panel(
        layer: &Layer<'_>,
        g: &mut [f32],
        scale: &Scale<'_, PANEL>,
        width: usize,
        out: &mut [f32],
    ) {
        let () = Self::VALID;
        let n_out = layer.outputs;
        // Row by row against its multipliers (contiguous runs); a row past the block has none
        // and is multiplied by 0.
        for (r, m) in scale.rows.iter().enumerate() {
            // A panel holds `PANEL` rows of `width >= n_out` values.
            let row = proven_mut(g, r * width..r * width + n_out);
            if m.len() >= row.len() {
                for (v, mu) in row.iter_mut().zip(*m) {
                    *v *= mu;
                }
            } else {
                for (u, v) in row.iter_mut().enumerate() {
                    *v *= m.get(u).copied().unwrap_or(0.0);
                }
            }
        }
        if layer.activation.has_dead_zone() {
            Self::backward_listed(layer, g, width, out);
        } else {
            Self::backward_every(layer, g, width, 0, n_out, out);
        }
    }

    /// [`Tiling::backward_panel`]'s product over every unit of `u0..u1`, in order, without a
    /// list: the rows' runs side by side with the weight rows (added to the partial sums in
    /// `out` after the first chunk of units).
    #[cfg_attr(feature = "levels", inline(always))]
    fn backward_every(layer: &Layer<'_>, g: &[f32], width: usize, u0: usize, u1: usize, out: &mut [f32]) {
        let n_in = layer.inputs;
        Self::tiles(layer, out, width, u0 > 0, |r0| {
            let weights = proven(layer.weights, u0 * n_in..).chunks_exact(n_in.max(1));
            rows_of(g, width, r0, u0, u1 - u0).zip(weights)
        });
    }

    /// [`Tiling::backward_panel`]'s product over the units where some row is non-zero, listed
    /// in chunks of `CHUNK` (one chunk for every layer of a policy); later chunks carry
    /// on from the partial sums the earlier ones stored. Each row's listed values are moved to
    /// the front of the chunk's run (in place: a listed unit never moves back), so the tiles
    /// read them as contiguous runs.
    #[cfg_attr(feature = "levels", inline(always))]
    fn backward_listed(layer: &Layer<'_>, g: &mut [f32], width: usize, out: &mut [f32]) {
        let (n_in, n_out) = (layer.inputs, layer.outputs);
        let mut units = [0u32; CHUNK];
        let mut active = [0u8; CHUNK];
        let mut u0 = 0;
        while u0 < n_out {
            let u1 = (u0 + CHUNK).min(n_out);
            // Which units some row needs, row by row along the contiguous runs.
            // `u1 - u0 <= CHUNK`; a panel holds `PANEL` rows of `width >= n_out` values.
            let active = proven_mut(&mut active, ..u1 - u0);
            active.fill(0);
            for r in 0..PANEL {
                let run = proven(g, r * width + u0..r * width + u1);
                for (a, v) in active.iter_mut().zip(run) {
                    *a |= u8::from(*v != 0.0);
                }
            }
            let mut n = 0;
            for (&a, slot) in active.iter().zip(u0 as u32..) {
                // Branch-free compaction: always write, advance only when active.
                if let Some(s) = units.get_mut(n) {
                    *s = slot;
                }
                n += usize::from(a);
            }
            let listed = proven(&units, ..n);
            if !LEAN && (n_in < LIST_MIN_INPUTS || 4 * n >= 3 * (u1 - u0)) {
                // On the host (the lean code keeps the one path in the device's flash), most
                // units listed or a layer so narrow that moving a unit's values costs about
                // what its products do: every unit of the chunk without the list costs less,
                // and sums the same bits (a zero product never changes a sum).
                Self::backward_every(layer, g, width, u0, u1, out);
                u0 = u1;
                continue;
            }
            for r in 0..PANEL {
                let run = proven_mut(g, r * width + u0..r * width + u1);
                for (k, &u) in listed.iter().enumerate() {
                    // `k <= u - u0 < u1 - u0`: the list is ascending units of this chunk.
                    if let Some(v) = run.get(u as usize - u0).copied()
                        && let Some(dst) = run.get_mut(k)
                    {
                        *dst = v;
                    }
                }
            }
            let g = &*g;
            Self::tiles(layer, out, width, u0 > 0, |r0| {
                let weights = listed
                    .iter()
                    .map_while(move |&u| layer.weights.get(u as usize * n_in..(u as usize + 1) * n_in));
                rows_of(g, width, r0, u0, n).zip(weights)
            });
            u0 = u1;
        }
    }

    /// The tiles of every row and input, widest first (every width sums in the same order);
    /// `units(r0)` yields, for each summed unit in ascending order, rows `r0..r0 + 4`'s values
    /// of it and its row of weights.
    #[inline(always)]
    fn tiles<'g, I>(
        layer: &Layer<'_>,
        out: &mut [f32],
        width: usize,
        resume: bool,
        units: impl Fn(usize) -> I,
    ) where
        I: Iterator<Item = ([f32; TILE_ROWS], &'g [f32])>,
    {
        let n_in = layer.inputs;
        for r0 in (0..PANEL).step_by(TILE_ROWS) {
            let mut i0 = 0;
            while i0 < n_in {
                let left = n_in - i0;
                let at = Tile { r0, i0, width, resume };
                // (The conditions on COLS and LEAN are constants: narrower tilings drop the
                // widths they never take.) Fewer than four inputs left: a tile of four over
                // weights padded with zeros, of which only those inputs are stored.
                i0 += if left >= COLS {
                    at.sum::<COLS, false>(units(r0), COLS, out)
                } else if COLS > 16 && left >= 16 {
                    at.sum::<16, false>(units(r0), 16, out)
                } else if COLS > 8 && left >= 8 {
                    at.sum::<8, false>(units(r0), 8, out)
                } else if left >= 4 {
                    at.sum::<4, false>(units(r0), 4, out)
                } else if LEAN {
                    // (One input at a time: less code in the device's flash.)
                    at.sum::<1, false>(units(r0), 1, out)
                } else {
                    at.sum::<4, true>(units(r0), left, out)
                };
            }
        }
    }
}

/// Rows `r0..r0 + TILE_ROWS` of a panel side by side: each one's values of units
/// `u0..u0 + n`, in order (the panel holds those rows and units).
#[inline(always)]
fn rows_of(
    g: &[f32],
    width: usize,
    r0: usize,
    u0: usize,
    n: usize,
) -> impl Iterator<Item = [f32; TILE_ROWS]> + '_ {
    let row = move |r: usize| proven(g, (r0 + r) * width + u0..(r0 + r) * width + u0 + n);
    row(0).iter().zip(row(1)).zip(row(2)).zip(row(3)).map(|(((&a, &b), &c), &d)| [a, b, c, d])
}

/// Where a tile of the backward product sits in its panels: rows `r0..r0 + TILE_ROWS`,
/// inputs from `i0`, rows `width` apart; `resume` adds to the sums already in the output.
#[derive(Clone, Copy)]
struct Tile {
    r0: usize,
    i0: usize,
    width: usize,
    resume: bool,
}

impl Tile {
    /// The tile's `C` inputs by [`TILE_ROWS`] rows, summed over the units `units` yields
    /// (each one's values in the tile's rows and its row of weights, in ascending order); the
    /// first `valid` inputs are written to `out`; returns `valid`. `PAD`: the rows hold fewer
    /// than `C` weights from the tile's first input on, read into a copy padded with zeros.
    #[inline(always)]
    fn sum<'g, const C: usize, const PAD: bool>(
        self,
        units: impl Iterator<Item = ([f32; TILE_ROWS], &'g [f32])>,
        valid: usize,
        out: &mut [f32],
    ) -> usize {
        let Tile { r0, i0, width, resume } = self;
        let run = |r: usize| (r0 + r) * width + i0..(r0 + r) * width + i0 + valid;
        // One accumulator local per row, so the compiler keeps each in vector registers (an
        // array of them gets vectorised across rows, through shuffles).
        let load = |r: usize| -> [f32; C] {
            let mut a = [0.0; C];
            if let (true, Some(src)) = (resume, out.get(run(r))) {
                a.iter_mut().zip(src).for_each(|(a, s)| *a = *s);
            }
            a
        };
        let (mut a0, mut a1, mut a2, mut a3) = (load(0), load(1), load(2), load(3));
        for (g, row) in units {
            let padded;
            let w = if PAD {
                let mut p = [0.0; C];
                for (k, p) in p.iter_mut().enumerate() {
                    *p = row.get(i0 + k).copied().unwrap_or(0.0);
                }
                padded = p;
                &padded
            } else {
                let Some(Ok(w)) = row.get(i0..i0 + C).map(<&[f32; C]>::try_from) else { continue };
                w
            };
            axpy(&mut a0, g[0], w);
            axpy(&mut a1, g[1], w);
            axpy(&mut a2, g[2], w);
            axpy(&mut a3, g[3], w);
        }
        for (r, a) in [a0, a1, a2, a3].iter().enumerate() {
            if let Some(dst) = out.get_mut(run(r)) {
                dst.iter_mut().zip(a).for_each(|(d, a)| *d = *a);
            }
        }
        valid
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Activation, Mlp, NARROW_COLS, NARROW_PANEL};
    use super::*;
    use crate::background::SplitMix64;
    use std::vec;
    use std::vec::Vec;

    /// Uniform in `0..n`.
    fn below(rng: &mut SplitMix64, n: usize) -> usize {
        rng.below_or_equal(n as u64 - 1) as usize
    }

    /// Random weights, each zero with probability `zeros` (in percent).
    fn values(rng: &mut SplitMix64, n: usize, zeros: usize) -> Vec<f32> {
        (0..n).map(|_| if below(rng, 100) < zeros { 0.0 } else { rng.symmetric_f32() }).collect()
    }

    /// One layer's product through `Tiling<PANEL, COLS, CHUNK, LEAN>` against the plain sum,
    /// every row and input, on the bits: `active` rows have multipliers (`shared`: rows in
    /// pairs share one point's), the rest are past the block; `zeros` is the share of zero
    /// gradient values (percent), and `dead` units are zero in every row (skipped by the list).
    #[allow(clippy::too_many_arguments)]
    fn check<const PANEL: usize, const COLS: usize, const CHUNK: usize, const LEAN: bool>(
        rng: &mut SplitMix64,
        n_in: usize,
        n_out: usize,
        activation: Activation,
        active: usize,
        shared: bool,
        zeros: usize,
        dead: &dyn Fn(usize) -> bool,
    ) {
        let w = values(rng, n_in * n_out, 0);
        let b = vec![0.0; n_out];
        let layer = Layer::new(n_in, n_out, &w, &b, activation).unwrap();
        // Rows longer than either side; past a layer's units NaN, which must not be read.
        let width = n_in.max(n_out) + below(rng, 4);
        let g: Vec<f32> = (0..width * PANEL)
            .map(|k| match k % width {
                u if u >= n_out => f32::NAN,
                u if dead(u) => 0.0,
                _ if below(rng, 100) < zeros => 0.0,
                _ => rng.symmetric_f32(),
            })
            .collect();
        let m: Vec<Vec<f32>> = (0..PANEL).map(|_| values(rng, n_out, 10)).collect();
        let rows: [&[f32]; PANEL] = core::array::from_fn(|r| match r {
            r if r >= active => &[][..],
            r if shared => &m[r / 2 * 2][..],
            r => &m[r][..],
        });
        // NaN wherever the product must not write.
        let mut out = vec![f32::NAN; width * PANEL];
        let mut scaled = g.clone();
        Tiling::<PANEL, COLS, CHUNK, LEAN>::backward_panel(
            &layer,
            &mut scaled,
            &Scale { rows },
            width,
            &mut out,
        );
        for r in 0..PANEL {
            for i in 0..width {
                let got = out[r * width + i];
                if i >= n_in {
                    assert!(
                        got.is_nan(),
                        "tiling {PANEL}/{COLS}/{CHUNK}/{LEAN}: {n_in}x{n_out} row {r} input {i} written"
                    );
                    continue;
                }
                let mut plain = 0f32;
                for u in 0..n_out {
                    let mu = rows[r].get(u).copied().unwrap_or(0.0);
                    plain += (g[r * width + u] * mu) * w[u * n_in + i];
                }
                assert_eq!(
                    got.to_bits(),
                    plain.to_bits(),
                    "tiling {PANEL}/{COLS}/{CHUNK}/{LEAN}: {n_in}x{n_out} {activation:?} width {width} \
                     active {active} shared {shared} zeros {zeros}% row {r} input {i}"
                );
            }
        }
    }

    /// The tiled backward product gives the same bits as the plain ascending-order sum for
    /// every row, whatever the zero pattern, the tile widths a layer's inputs split into, the
    /// chunks its units split into, the width of the panels' rows, how many rows are in the
    /// block, and whether rows read their own multipliers or share a point's: first on fixed
    /// shapes around the tiling's sizes, then on random ones.
    fn ascending_sum<const PANEL: usize, const COLS: usize, const CHUNK: usize, const LEAN: bool>(seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let activations = [
            Activation::Relu,
            Activation::HardTanh,
            Activation::Tanh,
            Activation::Identity,
            Activation::Sigmoid,
        ];
        let fixed = [
            (1, 1),
            (3, 5),
            (4, 64),
            (8, 128),
            (33, 17),
            (64, 64),
            (128, 8),
            (53, 61),
            (24, 64),
            (24, 65),
            (COLS.max(2) - 1, 9),
            (COLS + 1, 9),
            (2 * COLS + 3, 9),
            (5, 2 * CHUNK + 3),
            (17, 2 * CHUNK + 3),
            (19, CHUNK),
        ];
        // Under Miri (about 1000 times slower) the smaller shapes and a chunked one.
        let fixed: &[(usize, usize)] = if cfg!(miri) { &fixed[..3] } else { &fixed };
        for &(n_in, n_out) in fixed {
            for activation in [Activation::Relu, Activation::Tanh] {
                for shared in [false, true] {
                    // Every third value zero and unit 1 zero in every row; or, for the list's
                    // compaction, all but every fifth unit zero.
                    let sparse = n_out % 2 == 1;
                    let dead = move |u: usize| u == 1 || (sparse && !u.is_multiple_of(5));
                    check::<PANEL, COLS, CHUNK, LEAN>(
                        &mut rng,
                        n_in,
                        n_out,
                        activation,
                        PANEL - 1,
                        shared,
                        33,
                        &dead,
                    );
                }
            }
        }
        let cases = if cfg!(miri) { 4 } else { 150 };
        for case in 0..cases {
            // Inputs around multiples of the tile's widths, units around the chunk's.
            let n_in = match below(&mut rng, 3) {
                0 => 1 + below(&mut rng, 8),
                1 => (1 + below(&mut rng, 3)) * COLS.max(4) + below(&mut rng, 3) - 1,
                _ => 1 + below(&mut rng, 80),
            }
            .max(1);
            let n_out = match below(&mut rng, 4) {
                0 if !cfg!(miri) => CHUNK * (1 + below(&mut rng, 2)) + below(&mut rng, 3) - 1,
                _ => 1 + below(&mut rng, 40),
            }
            .max(1);
            let activation = activations[case % activations.len()];
            // No row, one row, a full block, or any number between.
            let active = match below(&mut rng, 4) {
                0 => 0,
                1 => 1,
                2 => PANEL,
                _ => below(&mut rng, PANEL + 1),
            };
            let zeros = [0, 30, 90, 100][below(&mut rng, 4)];
            let step = 1 + below(&mut rng, 7);
            let dead = move |u: usize| step > 4 && !u.is_multiple_of(step);
            check::<PANEL, COLS, CHUNK, LEAN>(
                &mut rng,
                n_in,
                n_out,
                activation,
                active,
                case % 2 == 1,
                zeros,
                &dead,
            );
        }
    }

    /// Row `r` of the plain back-propagation [`Mlp::backprop`] stands for: from its output's
    /// unit vector down every layer, each unit scaled by `mult(layer, point, unit)`, each
    /// input the ascending sum from 0.0 over the units (a linear output layer is not scaled).
    fn plain_backprop(
        mlp: &Mlp<'_>,
        point: usize,
        output: usize,
        mult: &dyn Fn(usize, usize, usize) -> f32,
    ) -> Vec<f32> {
        let mut g = vec![0.0f32; mlp.outputs()];
        g[output] = 1.0;
        let depth = mlp.depth();
        for (l, layer) in mlp.layers().iter().enumerate().rev() {
            let linear_top = l + 1 == depth && layer.activation() == Activation::Identity;
            if !linear_top {
                for (u, v) in g.iter_mut().enumerate() {
                    *v *= mult(l, point, u);
                }
            }
            let (n_in, w) = (layer.inputs(), layer.weights());
            g = (0..n_in)
                .map(|i| (0..layer.outputs()).fold(0f32, |s, u| s + g[u] * w[u * n_in + i]))
                .collect();
        }
        g
    }

    /// [`Mlp::backprop_tiled`] gives, for every row, the bits of the plain back-propagation,
    /// on random networks (one to five layers, widths around the tiling's), blocks of any
    /// size from any first row, every output or one.
    fn backprop_is_the_plain_chain<
        const PANEL: usize,
        const COLS: usize,
        const CHUNK: usize,
        const LEAN: bool,
    >(
        seed: u64,
    ) {
        let mut rng = SplitMix64::new(seed);
        let activations = [Activation::Relu, Activation::HardTanh, Activation::Tanh, Activation::Sigmoid];
        let cases = if cfg!(miri) { 2 } else { 60 };
        for case in 0..cases {
            let depth = 1 + below(&mut rng, 5);
            let mut sizes = vec![1 + below(&mut rng, 3 * COLS.max(4) + 2)];
            sizes.extend((0..depth).map(|_| 1 + below(&mut rng, 40)));
            let params: Vec<(Vec<f32>, Vec<f32>)> = sizes
                .windows(2)
                .map(|s| (values(&mut rng, s[0] * s[1], 5), values(&mut rng, s[1], 0)))
                .collect();
            let layers: Vec<Layer<'_>> = params
                .iter()
                .zip(sizes.windows(2))
                .enumerate()
                .map(|(l, ((w, b), s))| {
                    let top = l + 1 == depth;
                    let activation = if top && case % 2 == 0 {
                        Activation::Identity
                    } else {
                        activations[below(&mut rng, activations.len())]
                    };
                    Layer::new(s[0], s[1], w, b, activation).unwrap()
                })
                .collect();
            let mlp = Mlp::new(&layers).unwrap();
            // Multipliers per (layer, point, unit), some zero.
            let table: Vec<f32> = values(&mut rng, MAX_TABLE, 20);
            let mult = |l: usize, p: usize, u: usize| table[(l * 7919 + p * 104_729 + u) % MAX_TABLE];
            // Where each layer's z starts in a trace, to name the layer `fill` is asked about.
            let offsets: Vec<usize> = mlp
                .layers()
                .iter()
                .scan(0, |at, l| Some(core::mem::replace(at, *at + 2 * l.outputs())))
                .collect();
            let only = (case % 3 == 0).then(|| below(&mut rng, mlp.outputs()));
            let outputs = if only.is_some() { 1 } else { mlp.outputs() };
            let first = below(&mut rng, 3 * PANEL);
            let rows = 1 + below(&mut rng, PANEL);
            let width = mlp.max_width();
            let (mut panel, mut tmp, mut m) =
                (vec![f32::NAN; PANEL * width], vec![f32::NAN; PANEL * width], vec![f32::NAN; PANEL * width]);
            mlp.backprop_tiled::<PANEL, COLS, CHUNK, LEAN>(
                first,
                rows,
                only,
                &mut panel,
                &mut tmp,
                &mut m,
                |layer, offset, point, m| {
                    let l = offsets.iter().position(|&o| o == offset).unwrap();
                    assert_eq!(layer.outputs(), mlp.layers()[l].outputs());
                    for (u, v) in m.iter_mut().enumerate() {
                        *v = mult(l, point, u);
                    }
                },
            );
            for r in 0..rows {
                let k = first + r;
                let (point, output) = (k / outputs, only.unwrap_or(k % outputs));
                let plain = plain_backprop(&mlp, point, output, &mult);
                let got = mlp.panel_row(&panel, r);
                assert_eq!(got.len(), plain.len());
                for (i, (a, b)) in got.iter().zip(&plain).enumerate() {
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "tiling {PANEL}/{COLS}/{CHUNK}/{LEAN}: sizes {sizes:?} first {first} rows {rows} \
                         only {only:?} row {r} input {i}"
                    );
                }
            }
        }
    }

    /// Entries of the multiplier table of [`backprop_is_the_plain_chain`].
    const MAX_TABLE: usize = 4099;

    /// Both checks for each tiling: the Cortex-M's, AVX2's (also riscv32's and other
    /// hosts'), AVX-512's, this build's, and cuts no target uses (a narrow host tiling, a lean
    /// one with wide tiles, small odd chunks that resume often), each on its own seed.
    macro_rules! every_tiling {
        ($($name:ident: $panel:expr, $cols:expr, $chunk:expr, $lean:expr, $seed:expr;)*) => {$(
            mod $name {
                use super::*;
                #[test]
                fn backward_panel_is_the_ascending_sum() {
                    ascending_sum::<{ $panel }, { $cols }, { $chunk }, { $lean }>($seed);
                }
                #[test]
                fn backprop_is_the_plain_chain() {
                    super::backprop_is_the_plain_chain::<{ $panel }, { $cols }, { $chunk }, { $lean }>($seed);
                }
            }
        )*};
    }

    every_tiling! {
        cortex_m: 4, 4, 128, true, 7;
        avx2: 8, 16, 512, false, 8;
        avx512: 16, 32, 512, false, 9;
        this_build: NARROW_PANEL, NARROW_COLS, UNIT_CHUNK, LEAN, 10;
        narrow_host: 4, 4, 512, false, 11;
        wide_lean: 8, 16, 128, true, 12;
        odd_chunks: 12, 8, 7, false, 13;
    }
}
