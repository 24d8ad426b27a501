//! TreeSHAP for [`Ensemble`]s: exact path-dependent Shapley values (fast, by Gauss-Legendre
//! quadrature of the path polynomial) and interventional Shapley values against a background.
//!
//! **Path-dependent** ([`TreeShap::explain`]; [`classic`] has the textbook `O(leaves D^2)`
//! algorithm as a reference, what XGBoost's `pred_contribs`, LightGBM's
//! `pred_contrib` and `shap.TreeExplainer` compute by default): the value of a coalition `S` is
//! the tree's output with the features outside `S` integrated out by the covers along the path.
//! For a leaf of value `v` whose path holds the distinct features `j` with cover fraction `p_j`
//! and indicator `o_j` (1 if `x` follows every edge of feature `j` on the path), Shapley's
//! weights are Beta integrals, so
//!
//! `phi_i += v (o_i - p_i) * integral_0^1 prod_{j != i} (p_j + (o_j - p_j) t) dt`,
//!
//! a polynomial of degree below the tree depth `D`. A Gauss-Legendre rule of `ceil(D / 2)`
//! points integrates it exactly, and the sums over leaves are pushed up the tree (each edge
//! carries the quadrature values of `sum v * prod` of its subtree), so a tree costs
//! `O(nodes * Q)` instead of the classic `O(leaves * D^2)`. The order is chosen per tree from its
//! longest path, so the result is exact (the f64 rounding of the nodes aside: agreement with the
//! libraries is about 1e-7 relative). The base value is `base + tree_scale * sum over trees of
//! the cover-weighted mean leaf value`, so `base + sum(phi) == margin` to f32 rounding.
//!
//! **Interventional** ([`interventional`], `shap.TreeExplainer(data=..., feature_perturbation=
//! "interventional")`): the average over background rows `z` of the exact Shapley values of the
//! game `v(S) = f(x_S, z_rest)`, computed per tree by walking the paths on which `x` and `z`
//! disagree (Lundberg et al. 2020, Algorithm 3). `base` is the mean margin over the background.
//! The background is any `rows x features` slice, e.g. [`crate::background::Background::flat`].
//! NaN in `x` or the background is a missing value, routed as in prediction.
//!
//! Working memory is on the stack, no recursion: the path-dependent walk keeps one frame per
//! level, four arrays of `Q = ceil(D/2)` f64 per frame, monomorphized per `Q` with `2Q + 1` frames;
//! [`stack_bytes`] gives the exact figure for one row: for trees of depth 16 (`Q = 8`)
//! **5032 bytes**, for the bound of 32 (`Q = 16`) **18 216 bytes** (plus the quadrature rule
//! copied to the stack, `3Q` f64, and a few scalars). [`TreeShap::explain_rows`] walks
//! [`BATCH`] rows per tree at once (shared node reads, cover fractions and reciprocals), which
//! is what the host uses. The interventional walk keeps `MAX_DEPTH + 2` pending nodes and a
//! `MAX_DEPTH`-entry path, under 2 KiB whatever the depth.
//!
//! ```
//! use embex_core::shap::Attribution;
//! use embex_core::trees::{flags, shap::TreeShap, Ensemble, Link, Parts, Source};
//! // x0 < 0.5 ? -1 : 2, covers 1 and 3: mean 1.25.
//! let model = Ensemble::new_checked(Parts {
//!     features: 2, groups: 1, source: Source::Xgboost, link: Link::Identity,
//!     base: &[0.0], tree_scale: 1.0,
//!     tree_start: &[0, 3], tree_group: &[0], tree_depth: &[1],
//!     feature: &[0, 0, 0], value: &[0.5, -1.0, 2.0], cover: &[4.0, 1.0, 3.0],
//!     right: &[2, 0, 0], flags: &[flags::DEFAULT_LEFT, 0, 0],
//!     cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
//! })?;
//! let (mut phi, mut base, mut pred) = ([0.0; 2], [0.0], [0.0]);
//! let mut out = Attribution::new(1, 2, &mut phi, &mut base, &mut pred)?;
//! TreeShap::new().explain(&model, &[0.9, 7.0], &mut out)?;
//! assert_eq!(out.base(), &[1.25]);
//! assert_eq!(out.phi(0), &[0.75, 0.0]); // feature 1 is never used: exactly zero
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```

pub mod classic;

pub mod interactions;

pub mod leaves;

pub use classic::explain_classic;
pub use leaves::{LEAVES_MAX_DEPTH, explain_leaves};

use super::{Ensemble, MAX_DEPTH, TreeError};
use crate::isa::{Isa, Kernel, Portable};
use crate::quadrature::gauss_legendre_unit;
use crate::shap::{Attribution, ShapError};
use crate::slices::{blocks, blocks_mut, proven, rows, rows_mut};
use core::fmt;

/// Most quadrature points a tree needs (`MAX_DEPTH / 2`).
pub const MAX_POINTS: usize = MAX_DEPTH.div_ceil(2);

/// Deepest tree this build explains: [`MAX_DEPTH`], or 6 (XGBoost's default `max_depth`) with
/// the `small-trees` feature, which compiles one walk per quadrature order only up to that depth
/// (a firmware's flash budget).
pub const SUPPORTED_DEPTH: usize = if cfg!(feature = "small-trees") { 6 } else { MAX_DEPTH };

/// Why an attribution could not be computed (the model itself was validated already).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TreeShapError {
    /// The input does not fit the model.
    Model(TreeError),
    /// The attribution buffers do not fit the model.
    Output(ShapError),
    /// The model has trees deeper than [`SUPPORTED_DEPTH`] (a `small-trees` build).
    TooDeep {
        /// The model's deepest tree.
        depth: usize,
        /// What this build explains.
        supported: usize,
    },
    /// The quadrature rules were never computed ([`TreeShap::empty`] without
    /// [`TreeShap::compute`]).
    NotReady,
    /// Probability-space attributions are defined for one logistic output only.
    Probability {
        /// The model's link.
        link: super::Link,
        /// Its outputs.
        outputs: usize,
    },
    /// A log-loss label outside [0, 1] (or NaN).
    Label,
    /// The background is empty or not whole rows of the model's features.
    Background {
        /// The model's features.
        features: usize,
        /// Values given.
        found: usize,
    },
}

impl fmt::Display for TreeShapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TreeShapError::Model(e) => e.fmt(f),
            TreeShapError::Output(e) => e.fmt(f),
            TreeShapError::NotReady => f.write_str("TreeSHAP's quadrature rules were not computed"),
            TreeShapError::TooDeep { depth, supported } => {
                write!(f, "trees of depth {depth}; this build explains depth {supported} at most")
            }
            TreeShapError::Probability { link, outputs } => write!(
                f,
                "probability output is defined for one logistic output (binary models); this model has {outputs} output(s) with link {link:?}"
            ),
            TreeShapError::Background { features, found } => {
                write!(f, "background has {found} values, not one or more rows of {features} features")
            }
            TreeShapError::Label => write!(f, "the label is not in [0, 1] (binary cross-entropy)"),
        }
    }
}

impl core::error::Error for TreeShapError {}

impl From<TreeError> for TreeShapError {
    fn from(e: TreeError) -> Self {
        TreeShapError::Model(e)
    }
}

impl From<ShapError> for TreeShapError {
    fn from(e: ShapError) -> Self {
        TreeShapError::Output(e)
    }
}

/// Stack bytes the path-dependent walk of one tree of `depth` uses for its frames (one row;
/// [`TreeShap::explain_rows`] keeps [`BATCH`] rows' `g` and `h` arrays per frame).
pub const fn stack_bytes(depth: usize) -> usize {
    let q = if depth == 0 { 1 } else { depth.div_ceil(2) };
    (2 * q + 1) * (core::mem::size_of::<Frame<1, 1>>() + (q - 1) * 4 * 8)
}

/// Gauss-Legendre rules on `[0, 1]` for `1..=MAX_POINTS` points, computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeShap {
    nodes: [[f64; MAX_POINTS]; MAX_POINTS],
    weights: [[f64; MAX_POINTS]; MAX_POINTS],
}

impl Default for TreeShap {
    fn default() -> Self {
        Self::new()
    }
}

/// Rows [`TreeShap::explain_rows`] walks each tree with at once: the node data, cover fractions
/// and reciprocals are shared, only the path products differ per row. 16 rows are four vectors
/// of f64 per `t_q` on AVX2 and still keep a depth-8 walk's frames in L1: on the 500-tree
/// depth-7 forest of tools/bench_trees.py, 8 rows took 748 us/row, 16 rows 493, 32 rows 540.
pub const BATCH: usize = 16;

/// What the rows left after the whole batches are walked by first.
const QUARTER_BATCH: usize = BATCH / 4;

/// One edge of the path as the edges below it and its credit need it: the same for every row
/// but the one fractions (a bit per row).
#[derive(Debug, Clone, Copy)]
struct Cut<const Q: usize> {
    /// Bit `r`: row `r` followed every edge of the feature on the path (its one fraction `o`).
    one: u32,
    /// Cumulative zero fraction `p` of the feature up to this edge (the same for every row).
    zero: f64,
    /// `1 / (p + (1 - p) t_q)` and `1 / (p (1 - t_q))`: the reciprocal of this edge's cumulative
    /// factor for rows with `o = 1` and `o = 0` (0 where the factor is 0).
    inv_hot: [f64; Q],
    inv_cold: [f64; Q],
}

/// One level of the path-dependent walk for `R` rows at once.
#[derive(Debug, Clone, Copy)]
struct Frame<const Q: usize, const R: usize> {
    node: u32,
    /// 0: no child visited yet, 1: left visited, 2: both.
    state: u8,
    /// Level of the previous edge with the same feature, or `NONE`.
    prev: u8,
    /// Bit `r`: row `r` goes left at this node (set when the first child is entered).
    x_left: u32,
    /// Feature of the edge into this node (unused at the root).
    feature: u32,
    /// Product of all cover fractions to here (for the tree's mean).
    cover_product: f64,
    /// The edge into this node.
    cut: Cut<Q>,
    /// Per node `t_q`, per row, `prod_j (p_j + (o_j - p_j) t_q)` over the distinct features of
    /// the path. Rows are the inner index so that each step is one vector operation across the
    /// rows (no per-row horizontal sums, the row's case chosen by a blend).
    g: [[f64; R]; Q],
    /// Per node `t_q`, per row, the sum over the leaves below of `v * g_leaf(t_q)`.
    h: [[f64; R]; Q],
}

const NONE: u8 = u8::MAX;

impl<const Q: usize, const R: usize> Frame<Q, R> {
    const EMPTY: Self = Frame {
        node: 0,
        state: 0,
        prev: NONE,
        x_left: 0,
        feature: u32::MAX,
        cover_product: 1.0,
        cut: Cut { one: u32::MAX, zero: 1.0, inv_hot: [1.0; Q], inv_cold: [1.0; Q] },
        g: [[1.0; R]; Q],
        h: [[0.0; R]; Q],
    };
}

impl TreeShap {
    /// Computes the quadrature rules (once; about 4 KiB).
    pub fn new() -> Self {
        let mut t = Self::empty();
        t.compute();
        t
    }

    /// Rules not computed yet, all zeros: a `static` placeholder that costs no flash and that
    /// [`TreeShap::compute`] fills in place (no 4 KiB copy through the stack).
    pub const fn empty() -> Self {
        TreeShap { nodes: [[0.0; MAX_POINTS]; MAX_POINTS], weights: [[0.0; MAX_POINTS]; MAX_POINTS] }
    }

    /// Computes the rules in place.
    pub fn compute(&mut self) {
        for (q, (n, w)) in self.nodes.iter_mut().zip(self.weights.iter_mut()).enumerate() {
            for (i, (ni, wi)) in n.iter_mut().zip(w.iter_mut()).enumerate().take(q + 1) {
                (*ni, *wi) = gauss_legendre_unit(q + 1, i);
            }
        }
    }

    /// The one-point rule's weight is 1 once computed.
    fn ready(&self, model: &Ensemble<'_>) -> Result<(), TreeShapError> {
        if model.max_depth() > SUPPORTED_DEPTH {
            return Err(TreeShapError::TooDeep { depth: model.max_depth(), supported: SUPPORTED_DEPTH });
        }
        match self.weights.first().and_then(|w| w.first()) {
            Some(w) if *w == 1.0 => Ok(()),
            _ => Err(TreeShapError::NotReady),
        }
    }

    /// Path-dependent TreeSHAP of `x` for every output group, into `out` (`groups x features`).
    /// Values are in margin space; NaN in `x` is a missing value.
    pub fn explain(
        &self,
        model: &Ensemble<'_>,
        x: &[f32],
        out: &mut Attribution<'_>,
    ) -> Result<(), TreeShapError> {
        self.ready(model)?;
        let (f, g) = (model.features(), model.groups());
        out.check(g, f)?;
        let (phi, base, prediction) = out.parts();
        model.predict_margin(x, prediction)?;
        self.rows::<Portable, 1>(Portable, model, x, phi, base);
        Ok(())
    }

    /// Path-dependent TreeSHAP of many rows: `xs` is `rows x features`, `phi` receives
    /// `rows x groups x features`, `prediction` `rows x groups` margins, `base` the `groups`
    /// base values (the same for every row). Rows are walked [`BATCH`] at a time (twice that
    /// first on a level with 512-bit vectors; the rest a quarter batch at a time, then one by
    /// one), which shares the tree walk between them (the
    /// frames take `BATCH` times the stack of [`stack_bytes`]); the values are those of
    /// [`TreeShap::explain`] for each row, bit for bit.
    pub fn explain_rows(
        &self,
        model: &Ensemble<'_>,
        xs: &[f32],
        phi: &mut [f32],
        base: &mut [f32],
        prediction: &mut [f32],
    ) -> Result<(), TreeShapError> {
        self.explain_rows_on(Portable, model, xs, phi, base, prediction)
    }

    /// [`TreeShap::explain_rows`] with the walk run on the CPU level `isa` ([`crate::isa`]):
    /// the same bits on every level.
    pub fn explain_rows_on<I: Isa>(
        &self,
        isa: I,
        model: &Ensemble<'_>,
        xs: &[f32],
        phi: &mut [f32],
        base: &mut [f32],
        prediction: &mut [f32],
    ) -> Result<(), TreeShapError> {
        self.ready(model)?;
        let (f, g) = (model.features(), model.groups());
        if !xs.len().is_multiple_of(f) {
            return Err(TreeError::InputLength { expected: f, found: xs.len() % f }.into());
        }
        let n_rows = xs.len() / f;
        for (buf, want) in [(&*phi, n_rows * g * f), (&*prediction, n_rows * g), (&*base, g)] {
            if buf.len() != want {
                return Err(ShapError::OutputLength { expected: want, found: buf.len() }.into());
            }
        }
        for (x, p) in rows(xs, f).zip(rows_mut(prediction, g)) {
            model.predict_margin(x, p)?;
        }
        // Whole batches, then the rest by a quarter batch, then one by one.
        // A level with 512-bit vectors walks twice the rows at once first.
        let (xs, phi) =
            if I::WIDE { self.batches::<I, { 2 * BATCH }>(isa, model, xs, phi, base) } else { (xs, phi) };
        let (xs, phi) = self.batches::<I, BATCH>(isa, model, xs, phi, base);
        let (xs, phi) = self.batches::<I, QUARTER_BATCH>(isa, model, xs, phi, base);
        self.batches::<I, 1>(isa, model, xs, phi, base);
        Ok(())
    }

    /// Attributions of the whole blocks of `R` rows at the start of `xs` (see `rows`); returns
    /// the rows left and their part of `phi`.
    fn batches<'x, 'p, I: Isa, const R: usize>(
        &self,
        isa: I,
        model: &Ensemble<'_>,
        xs: &'x [f32],
        phi: &'p mut [f32],
        base: &mut [f32],
    ) -> (&'x [f32], &'p mut [f32]) {
        let (f, g) = (model.features(), model.groups());
        let whole = xs.len() / (f * R).max(1);
        let (Some((done, xs_rest)), Some((phi_done, phi_rest))) =
            (xs.split_at_checked(whole * f * R), phi.split_at_mut_checked(whole * g * f * R))
        else {
            return (&[], &mut []); // the callers checked the lengths
        };
        for (x, ph) in blocks(done, f * R).zip(blocks_mut(phi_done, g * f * R)) {
            self.rows::<I, R>(isa, model, x, ph, base);
        }
        (xs_rest, phi_rest)
    }

    /// Attributions of `R` rows (`xs`: `R x features`) into `phi` (`R x groups x features`),
    /// base values into `base`. Buffer sizes were checked by the callers.
    fn rows<I: Isa, const R: usize>(
        &self,
        isa: I,
        model: &Ensemble<'_>,
        xs: &[f32],
        phi: &mut [f32],
        base: &mut [f32],
    ) {
        phi.fill(0.0);
        for (b, mb) in base.iter_mut().zip(model.parts().base) {
            *b = *mb;
        }
        let scale = f64::from(model.parts().tree_scale);
        for t in 0..model.trees() {
            let Some((start, _, group, depth)) = model.tree(t) else { continue };
            let mean = self.tree::<I, R>(isa, model, start, depth, xs, scale, group, phi);
            if let Some(b) = base.get_mut(group) {
                *b += (scale * mean) as f32;
            }
        }
    }

    /// Adds one tree's attributions (scaled) for `R` rows; returns its cover-weighted mean.
    #[allow(clippy::too_many_arguments)]
    fn tree<I: Isa, const R: usize>(
        &self,
        isa: I,
        m: &Ensemble<'_>,
        start: usize,
        depth: usize,
        xs: &[f32],
        scale: f64,
        group: usize,
        phi: &mut [f32],
    ) -> f64 {
        macro_rules! dispatch {
            ($($q:literal => $l:literal),*) => {
                match depth.div_ceil(2) {
                    0 => f64::from(m.value(start)),
                    // The constant guard lets the optimizer drop the walks a `small-trees`
                    // build never runs (`explain` rejected deeper models up front).
                    $($q if 2 * $q <= SUPPORTED_DEPTH + 1 => self.walk::<I, $q, $l, R>(isa, m, start, xs, scale, group, phi),)*
                    _ => 0.0, // deeper than SUPPORTED_DEPTH: rejected before the walk
                }
            };
        }
        dispatch!(1 => 3, 2 => 5, 3 => 7, 4 => 9, 5 => 11, 6 => 13, 7 => 15, 8 => 17,
                  9 => 19, 10 => 21, 11 => 23, 12 => 25, 13 => 27, 14 => 29, 15 => 31, 16 => 33)
    }

    /// The walk with a `Q`-point rule over `L = 2Q + 1` levels (trees of depth up to `2Q`) for
    /// `R` rows. Not inlined: one tight function per order keeps the frames in registers (its
    /// steps are `#[inline(always)]` so that this stays one function).
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn walk<I: Isa, const Q: usize, const L: usize, const R: usize>(
        &self,
        isa: I,
        m: &Ensemble<'_>,
        start: usize,
        xs: &[f32],
        scale: f64,
        group: usize,
        phi: &mut [f32],
    ) -> f64 {
        isa.run(Walk::<Q, L, R> { shap: self, m, start, xs, scale, group, phi })
    }
}

/// One tree's walk as a [`Kernel`]: its arguments.
struct Walk<'k, const Q: usize, const L: usize, const R: usize> {
    shap: &'k TreeShap,
    m: &'k Ensemble<'k>,
    start: usize,
    xs: &'k [f32],
    scale: f64,
    group: usize,
    phi: &'k mut [f32],
}

impl<const Q: usize, const L: usize, const R: usize> Kernel for Walk<'_, Q, L, R> {
    type Output = f64;

    #[inline(always)]
    fn call(self) -> f64 {
        let Walk { shap, m, start, xs, scale, group, phi } = self;
        shap.walk_body::<Q, L, R>(m, start, xs, scale, group, phi)
    }
}

impl TreeShap {
    /// The body of [`TreeShap::walk`], inlined into each level's function.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn walk_body<const Q: usize, const L: usize, const R: usize>(
        &self,
        m: &Ensemble<'_>,
        start: usize,
        xs: &[f32],
        scale: f64,
        group: usize,
        phi: &mut [f32],
    ) -> f64 {
        let f = m.features();
        let row_len = m.groups() * f;
        let rule = Rule::<Q>::of(self);
        let mut levels = [Frame::<Q, R>::EMPTY; L];
        // Edge features per level, apart from the frames so the repeat search stays in one line.
        let mut feats = [u32::MAX; L];
        let mut mean = 0.0;
        let mut d = 0usize;
        if let Some(root) = levels.first_mut() {
            root.node = start as u32;
        }
        while let Some(cur) = levels.get_mut(d) {
            let node = cur.node as usize;
            let child = match m.right(node) {
                None => {
                    mean += cur.leaf(f64::from(m.value(node)));
                    None
                }
                Some(r) => cur.next_child(m, node, r, xs, f),
            };
            if let Some((c, hot)) = child {
                let feature = m.feature(node) as u32;
                let ratio = f64::from(m.cover(c)) / f64::from(m.cover(node));
                let edge = Edge { child: c as u32, feature, ratio, hot };
                // `split_at_mut_checked`: the depth bound was validated, but the optimizer cannot
                // see it, and a plain split would leave a panic path in the firmware.
                let Some((head, tail)) = levels.split_at_mut_checked(d + 1) else { break };
                let prev = previous_edge(&feats, head, d, feature);
                if m.right(c).is_none() {
                    let prev = prev.map(|(_, l)| l.cut);
                    let Some(parent) = head.last_mut() else { break };
                    let v = f64::from(m.value(c));
                    mean += parent.leaf_child(edge, prev.as_ref(), v, &rule, phi, row_len, group * f, scale);
                    continue;
                }
                let (Some(parent), Some(next)) = (head.last(), tail.first_mut()) else { break };
                if let Some(slot) = feats.get_mut(d + 1) {
                    *slot = feature;
                }
                next.enter(edge, parent, prev.map(|(i, l)| (i, &l.cut)), &rule);
                d += 1;
                continue;
            }
            // This subtree is done: credit its edge's feature and hand `h` up.
            if d == 0 {
                break;
            }
            let Some((head, tail)) = levels.split_at_mut_checked(d) else { break };
            let Some(done) = tail.first() else { break };
            let prev = head.get(usize::from(done.prev)).map(|l| &l.cut);
            let mut coef = [[[0.0; Q]; 2]; 2];
            done.cut.credit_coefficients(prev, &rule.w, &mut coef);
            done.credit(prev, &coef, phi, row_len, group * f, scale);
            if let Some(parent) = head.last_mut() {
                parent.absorb(done);
            }
            d -= 1;
        }
        mean
    }
}

/// A `Q`-point Gauss-Legendre rule on `[0, 1]`, copied to the stack for one walk.
struct Rule<const Q: usize> {
    /// The nodes `t_q`.
    t: [f64; Q],
    /// The weights `w_q`.
    w: [f64; Q],
    /// `1 / (1 - t_q)`: a cold edge's factor is `p (1 - t)`, so its reciprocal needs one division.
    inv_1mt: [f64; Q],
}

impl<const Q: usize> Rule<Q> {
    /// The `Q`-point rule of `shap` (zeros for a `Q` above [`MAX_POINTS`], which the dispatch
    /// rules out).
    #[inline(always)]
    fn of(shap: &TreeShap) -> Self {
        let mut t = [0.0; Q];
        let mut w = [0.0; Q];
        if let (Some(nodes), Some(weights)) = (shap.nodes.get(Q - 1), shap.weights.get(Q - 1)) {
            t.iter_mut().zip(nodes).for_each(|(a, b)| *a = *b);
            w.iter_mut().zip(weights).for_each(|(a, b)| *a = *b);
        }
        let inv_1mt = t.map(|tq| 1.0 / (1.0 - tq));
        Rule { t, w, inv_1mt }
    }
}

/// An edge the walk enters: the child, the split's feature, the cover fraction
/// `cover(child) / cover(node)`, and the rows that follow it (bit `r`).
#[derive(Debug, Clone, Copy)]
struct Edge {
    child: u32,
    feature: u32,
    ratio: f64,
    hot: u32,
}

/// Bit `i`: row `i` of `xs` (`R` rows of `f` features) goes left at `node`.
#[inline(always)]
fn left_rows<const R: usize>(m: &Ensemble<'_>, node: usize, xs: &[f32], f: usize) -> u32 {
    let feature = m.feature(node);
    let mut mask = 0u32;
    for i in 0..R {
        let v = xs.get(i * f + feature).copied().unwrap_or(f32::NAN);
        if m.goes_left_value(node, v) {
            mask |= 1 << i;
        }
    }
    mask
}

/// The level and frame of the previous edge of `feature` on the path to level `d` (edges are
/// at levels `1..=d`; `head` holds the frames `0..=d`), if any.
#[inline(always)]
fn previous_edge<'a, const Q: usize, const R: usize>(
    feats: &[u32],
    head: &'a [Frame<Q, R>],
    d: usize,
    feature: u32,
) -> Option<(usize, &'a Frame<Q, R>)> {
    feats
        .get(1..=d)
        .and_then(|fs| fs.iter().rposition(|&pf| pf == feature))
        .and_then(|i| head.get(i + 1).map(|l| (i + 1, l)))
}

impl<const Q: usize> Cut<Q> {
    /// The edge of cover fraction `ratio` that the rows `hot` follow, merged with `prev`, the
    /// previous edge of its feature on the path (zero fractions multiply, one fractions and),
    /// with its reciprocals.
    #[inline(always)]
    fn new(ratio: f64, hot: u32, prev: Option<&Self>, rule: &Rule<Q>) -> Self {
        let (prev_one, prev_zero) = prev.map_or((u32::MAX, 1.0), |l| (l.one, l.zero));
        let zero = prev_zero * ratio;
        let inv_zero = if zero == 0.0 { 0.0 } else { 1.0 / zero };
        let mut cut = Cut { one: prev_one & hot, zero, inv_hot: [0.0; Q], inv_cold: [0.0; Q] };
        for ((ih, ic), (tq, iq)) in
            cut.inv_hot.iter_mut().zip(&mut cut.inv_cold).zip(rule.t.iter().zip(&rule.inv_1mt))
        {
            *ih = 1.0 / (zero + (1.0 - zero) * tq);
            *ic = inv_zero * iq;
        }
        cut
    }

    /// Fills `mult` with the edge's factor at each `t_q`, `[previous][this]` for the hot (1) /
    /// cold (0) cases: hot `p + (1 - p) t`, cold `p (1 - t)`, divided by the factor the previous
    /// edge of the feature (if any) put into `g`. Four cases, so computed once for all rows.
    #[inline(always)]
    fn factors(&self, prev: Option<&Self>, t: &[f64; Q], mult: &mut [[[f64; Q]; 2]; 2]) {
        let zero = self.zero;
        let f_sel = [t.map(|tq| zero * (1.0 - tq)), t.map(|tq| zero + (1.0 - zero) * tq)];
        *mult = [f_sel, f_sel];
        if let Some(pl) = prev {
            for (m2, pinv) in mult.iter_mut().zip([&pl.inv_cold, &pl.inv_hot]) {
                for mv in m2.iter_mut() {
                    mv.iter_mut().zip(pinv).for_each(|(a, b)| *a *= b);
                }
            }
        }
    }

    /// Fills `coef` with `w_q (diff / f - prev_diff / prev_f)` at each `t_q`, `[previous][this]`
    /// for the hot / cold cases: what `h` is weighed by to credit this edge's feature
    /// (`diff = o - p`, `f` the cumulative factor, the previous edge of the feature, if any,
    /// taken back out).
    #[inline(always)]
    fn credit_coefficients(&self, prev: Option<&Self>, w: &[f64; Q], coef: &mut [[[f64; Q]; 2]; 2]) {
        let this = [(-self.zero, &self.inv_cold), (1.0 - self.zero, &self.inv_hot)];
        for (pb, c2) in coef.iter_mut().enumerate() {
            let (pdiff, pinv) = match (prev, pb) {
                (None, _) => (0.0, &self.inv_hot),
                (Some(pl), 0) => (-pl.zero, &pl.inv_cold),
                (Some(pl), _) => (1.0 - pl.zero, &pl.inv_hot),
            };
            for (c, (diff, inv)) in c2.iter_mut().zip(this) {
                for (((cq, wq), iq), piq) in c.iter_mut().zip(w).zip(inv).zip(pinv) {
                    *cq = wq * (diff * iq - pdiff * piq);
                }
            }
        }
    }
}

/// The row's case of four per-`t_q` arrays `[previous][this]` (see [`Cut::factors`]) at `t_q`
/// for each row, by the rows' lane masks of this edge (`hot`) and the previous one (`prev_hot`).
#[inline(always)]
fn row_case<const Q: usize>(cases: &[[[f64; Q]; 2]; 2], q: usize, hot: u64, prev_hot: u64) -> f64 {
    let [[c00, c01], [c10, c11]] = cases;
    let at = |c: &[f64; Q]| c.get(q).copied().unwrap_or(0.0);
    select(prev_hot, select(hot, at(c11), at(c10)), select(hot, at(c01), at(c00)))
}

/// Adds `scale * acc[r]` to row `r`'s attribution at `col` of its `row_len` values in `phi`.
#[inline(always)]
fn add_credit<const R: usize>(acc: &[f64; R], phi: &mut [f32], row_len: usize, col: usize, scale: f64) {
    for (r, a) in acc.iter().enumerate() {
        if let Some(p) = phi.get_mut(r * row_len + col) {
            *p += (scale * a) as f32;
        }
    }
}

impl<const Q: usize, const R: usize> Frame<Q, R> {
    /// At a leaf of value `v`: `h = v g` for every row; returns `v` times the cover product
    /// (the leaf's share of the tree's mean).
    #[inline(always)]
    fn leaf(&mut self, v: f64) -> f64 {
        let share = v * self.cover_product;
        for (hq, gq) in self.h.iter_mut().zip(&self.g) {
            *hq = gq.map(|g| v * g);
        }
        share
    }

    /// At split `node` with right child `r`: the next child to enter and the rows that go to it
    /// (the left child first, then the right), or `None` once both were entered.
    #[inline(always)]
    fn next_child(
        &mut self,
        m: &Ensemble<'_>,
        node: usize,
        r: usize,
        xs: &[f32],
        f: usize,
    ) -> Option<(usize, u32)> {
        if self.state >= 2 {
            return None;
        }
        self.state += 1;
        if self.state == 1 {
            self.x_left = left_rows::<R>(m, node, xs, f);
            Some((node + 1, self.x_left))
        } else {
            Some((r, !self.x_left))
        }
    }

    /// Makes this the frame below `parent` across `edge`, merged with `prev` (its level and
    /// edge), the previous edge of its feature on the path: `g` extended by the edge's factor,
    /// and `h` cleared.
    #[inline(always)]
    fn enter(&mut self, edge: Edge, parent: &Self, prev: Option<(usize, &Cut<Q>)>, rule: &Rule<Q>) {
        self.node = edge.child;
        self.state = 0;
        self.prev = prev.map_or(NONE, |(i, _)| i as u8);
        self.feature = edge.feature;
        self.cover_product = parent.cover_product * edge.ratio;
        let prev = prev.map(|(_, l)| l);
        self.cut = Cut::new(edge.ratio, edge.hot, prev, rule);
        // `factors` and `credit_coefficients` fill the caller's arrays: returned by value, they
        // were copied once more (the walk on xgb_forest about 3% slower, measured).
        let mut mult = [[[0.0; Q]; 2]; 2];
        self.cut.factors(prev, &rule.t, &mut mult);
        let hot = row_masks::<R>(self.cut.one);
        let prev_hot = row_masks::<R>(prev.map_or(0, |pl| pl.one));
        for (q, (gq, pq)) in self.g.iter_mut().zip(&parent.g).enumerate() {
            for (((g, p), &b), &pb) in gq.iter_mut().zip(pq).zip(&hot).zip(&prev_hot) {
                *g = p * row_case(&mult, q, b, pb);
            }
        }
        self.h = [[0.0; R]; Q];
    }

    /// Adds `scale * sum_q h_q coef_q` (the row's case) to each row's attribution of this
    /// edge's feature: value `group_col + feature` of the row's `row_len` values in `phi`.
    #[inline(always)]
    fn credit(
        &self,
        prev: Option<&Cut<Q>>,
        coef: &[[[f64; Q]; 2]; 2],
        phi: &mut [f32],
        row_len: usize,
        group_col: usize,
        scale: f64,
    ) {
        let hot = row_masks::<R>(self.cut.one);
        let prev_hot = row_masks::<R>(prev.map_or(0, |pl| pl.one));
        // The sum over q in order, as `Iterator::sum` (from -0.0), for all rows at once.
        let mut acc = [-0.0f64; R];
        for (q, hq) in self.h.iter().enumerate() {
            for (((a, h), &b), &pb) in acc.iter_mut().zip(hq).zip(&hot).zip(&prev_hot) {
                *a += h * row_case(coef, q, b, pb);
            }
        }
        add_credit(&acc, phi, row_len, group_col + self.feature as usize, scale);
    }

    /// A leaf child of value `v` across `edge` (merged with `prev`), without a frame of its
    /// own: what `enter`, `leaf`, `credit` and `absorb` do for it, in their order and with their
    /// arithmetic, in one pass over `t_q` and the rows (half the nodes are leaves: the walk of
    /// a 500-tree depth-7 forest about 20% faster, measured). Returns the leaf's share of the
    /// mean.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn leaf_child(
        &mut self,
        edge: Edge,
        prev: Option<&Cut<Q>>,
        v: f64,
        rule: &Rule<Q>,
        phi: &mut [f32],
        row_len: usize,
        group_col: usize,
        scale: f64,
    ) -> f64 {
        let cut = Cut::new(edge.ratio, edge.hot, prev, rule);
        let mut mult = [[[0.0; Q]; 2]; 2];
        cut.factors(prev, &rule.t, &mut mult);
        let mut coef = [[[0.0; Q]; 2]; 2];
        cut.credit_coefficients(prev, &rule.w, &mut coef);
        let hot = row_masks::<R>(cut.one);
        let prev_hot = row_masks::<R>(prev.map_or(0, |pl| pl.one));
        let mut acc = [-0.0f64; R];
        for (q, (hq, gq)) in self.h.iter_mut().zip(&self.g).enumerate() {
            for ((((a, ph), pg), &b), &pb) in acc.iter_mut().zip(hq).zip(gq).zip(&hot).zip(&prev_hot) {
                let h = v * (pg * row_case(&mult, q, b, pb));
                *a += h * row_case(&coef, q, b, pb);
                *ph += h;
            }
        }
        add_credit(&acc, phi, row_len, group_col + edge.feature as usize, scale);
        v * (self.cover_product * edge.ratio)
    }

    /// Adds a finished child's `h` into this frame's.
    #[inline(always)]
    fn absorb(&mut self, child: &Self) {
        for (pq, dq) in self.h.iter_mut().zip(&child.h) {
            pq.iter_mut().zip(dq).for_each(|(a, b)| *a += b);
        }
    }
}

/// Bit `r` of `bits` for each of the `R` rows, as an all-ones or all-zeros lane mask.
#[inline(always)]
fn row_masks<const R: usize>(bits: u32) -> [u64; R] {
    core::array::from_fn(|r| 0u64.wrapping_sub(u64::from((bits >> r) & 1)))
}

/// `a` where `mask` is all ones, else `b`: a bit select, which the compiler turns into one
/// vector operation across the rows (a `bool` choice stayed scalar branches, measured).
#[inline(always)]
fn select(mask: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// Interventional TreeSHAP of `x` against `background` (`rows x features`, row-major), for
/// every output group, into `out`. `base` is the mean margin over the background rows.
///
/// ```
/// use embex_core::background::Background;
/// use embex_core::shap::Attribution;
/// use embex_core::trees::{flags, shap::interventional, Ensemble, Link, Parts, Source};
/// // x0 < 0.5 ? -1 : 2.
/// let model = Ensemble::new_checked(Parts {
///     features: 2, groups: 1, source: Source::Xgboost, link: Link::Identity,
///     base: &[0.0], tree_scale: 1.0,
///     tree_start: &[0, 3], tree_group: &[0], tree_depth: &[1],
///     feature: &[0, 0, 0], value: &[0.5, -1.0, 2.0], cover: &[4.0, 1.0, 3.0],
///     right: &[2, 0, 0], flags: &[flags::DEFAULT_LEFT, 0, 0],
///     cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
/// })?;
/// // The same bounded buffer the MLP explainers use, filled from a rollout.
/// let mut background: Background<8, 2> = Background::reservoir(1);
/// background.observe([0.1, 3.0]);
/// background.observe([0.9, 1.0]);
/// let (mut phi, mut base, mut pred) = ([0.0; 2], [0.0], [0.0]);
/// let mut out = Attribution::new(1, 2, &mut phi, &mut base, &mut pred)?;
/// interventional(&model, &[0.9, 7.0], background.flat(), &mut out)?;
/// assert_eq!(out.base(), &[0.5]); // mean of -1 and 2
/// assert_eq!(out.phi(0), &[1.5, 0.0]);
/// # Ok::<(), Box<dyn core::error::Error>>(())
/// ```
pub fn interventional(
    model: &Ensemble<'_>,
    x: &[f32],
    background: &[f32],
    out: &mut Attribution<'_>,
) -> Result<(), TreeShapError> {
    let (f, g) = (model.features(), model.groups());
    out.check(g, f)?;
    if background.is_empty() || !background.len().is_multiple_of(f) {
        return Err(TreeShapError::Background { features: f, found: background.len() });
    }
    let n_refs = background.len() / f;
    let (phi, base, prediction) = out.parts();
    model.predict_margin(x, prediction)?;
    phi.fill(0.0);
    base.fill(0.0);
    let scale = f64::from(model.parts().tree_scale) / n_refs as f64;
    for z in rows(background, f) {
        for t in 0..model.trees() {
            let Some((start, _, group, _)) = model.tree(t) else { continue };
            if let Some(row) = rows_mut(phi, f).nth(group) {
                interventional_tree(model, start, x, z, scale, row);
            }
            if let Some(b) = base.get_mut(group) {
                *b += (scale * f64::from(model.value(model.leaf(start, z)))) as f32;
            }
        }
    }
    for (b, mb) in base.iter_mut().zip(model.parts().base) {
        *b += *mb;
    }
    Ok(())
}

/// Interventional TreeSHAP of `x` in probability space, as `shap.TreeExplainer(model, data,
/// model_output="probability")` gives it for a model with one logistic output: per background
/// row `z`, the margin attributions against `z` (as [`interventional`]) are scaled by
/// `(sigmoid(m_x) - sigmoid(m_z)) / (m_x - m_z)` (1 where the margins are equal), so they sum
/// to `sigmoid(m_x) - sigmoid(m_z)`, then averaged; `base` is the mean of `sigmoid(m_z)` and
/// `prediction` is `sigmoid(m_x)`. `scratch` holds one row of attributions (`features`
/// values). A model of another link or several outputs is `Err(Probability)`.
///
/// ```
/// use embex_core::shap::Attribution;
/// use embex_core::trees::{flags, shap::interventional_probability, Ensemble, Link, Parts, Source};
/// // x0 < 0.5 ? -1 : 2, in log-odds.
/// let model = Ensemble::new_checked(Parts {
///     features: 2, groups: 1, source: Source::Xgboost, link: Link::Logistic,
///     base: &[0.0], tree_scale: 1.0,
///     tree_start: &[0, 3], tree_group: &[0], tree_depth: &[1],
///     feature: &[0, 0, 0], value: &[0.5, -1.0, 2.0], cover: &[4.0, 1.0, 3.0],
///     right: &[2, 0, 0], flags: &[flags::DEFAULT_LEFT, 0, 0],
///     cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
/// })?;
/// let (mut phi, mut base, mut pred, mut scratch) = ([0.0; 2], [0.0], [0.0], [0.0; 2]);
/// let mut out = Attribution::new(1, 2, &mut phi, &mut base, &mut pred)?;
/// interventional_probability(&model, &[0.9, 7.0], &[0.1, 3.0], &mut scratch, &mut out)?;
/// let (p, q) = (1.0 / (1.0 + (-2.0f32).exp()), 1.0 / (1.0 + 1.0f32.exp()));
/// assert!((out.prediction()[0] - p).abs() < 1e-6 && (out.base()[0] - q).abs() < 1e-6);
/// assert!((out.phi(0)[0] - (p - q)).abs() < 1e-6);
/// # Ok::<(), Box<dyn core::error::Error>>(())
/// ```
pub fn interventional_probability(
    model: &Ensemble<'_>,
    x: &[f32],
    background: &[f32],
    scratch: &mut [f32],
    out: &mut Attribution<'_>,
) -> Result<(), TreeShapError> {
    interventional_transformed(model, x, background, scratch, out, |m| 1.0 / (1.0 + crate::math::exp_f64(-m)))
}

/// Interventional TreeSHAP of the log loss of `x`'s prediction against its label `y`, as
/// `shap.TreeExplainer(model, data, model_output="log_loss").shap_values(X, y)` gives it for
/// a model with one logistic output: the loss `ln(1 + e^m) - y m` of the margin `m` (binary
/// cross-entropy, `y` in [0, 1]) takes the place of [`interventional_probability`]'s sigmoid,
/// so the attributions sum to the loss at `x` less `base`, the mean loss over the background
/// with the same label. `prediction` is the loss at `x`. A label outside [0, 1] is
/// `Err(Label)`; another link or several outputs `Err(Probability)`.
///
/// ```
/// use embex_core::shap::Attribution;
/// use embex_core::trees::{flags, shap::interventional_log_loss, Ensemble, Link, Parts, Source};
/// // x0 < 0.5 ? -1 : 2, in log-odds.
/// let model = Ensemble::new_checked(Parts {
///     features: 1, groups: 1, source: Source::Xgboost, link: Link::Logistic,
///     base: &[0.0], tree_scale: 1.0,
///     tree_start: &[0, 3], tree_group: &[0], tree_depth: &[1],
///     feature: &[0, 0, 0], value: &[0.5, -1.0, 2.0], cover: &[4.0, 1.0, 3.0],
///     right: &[2, 0, 0], flags: &[flags::DEFAULT_LEFT, 0, 0],
///     cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
/// })?;
/// let (mut phi, mut base, mut pred, mut scratch) = ([0.0; 1], [0.0], [0.0], [0.0; 1]);
/// let mut out = Attribution::new(1, 1, &mut phi, &mut base, &mut pred)?;
/// // Label 1 at x (margin 2) against a reference at margin -1.
/// interventional_log_loss(&model, &[0.9], 1.0, &[0.1], &mut scratch, &mut out)?;
/// let loss = |m: f64| (1.0 + (-m).exp()).ln(); // -ln(sigmoid(m))
/// assert!((f64::from(out.prediction()[0]) - loss(2.0)).abs() < 1e-6);
/// assert!((f64::from(out.base()[0]) - loss(-1.0)).abs() < 1e-6);
/// assert!((f64::from(out.phi(0)[0]) - (loss(2.0) - loss(-1.0))).abs() < 1e-6);
/// # Ok::<(), Box<dyn core::error::Error>>(())
/// ```
pub fn interventional_log_loss(
    model: &Ensemble<'_>,
    x: &[f32],
    y: f32,
    background: &[f32],
    scratch: &mut [f32],
    out: &mut Attribution<'_>,
) -> Result<(), TreeShapError> {
    if !(0.0..=1.0).contains(&y) {
        return Err(TreeShapError::Label);
    }
    let y = f64::from(y);
    // ln(1 + e^m) without overflow: m + ln(1 + e^-m) above 0.
    let softplus = |m: f64| {
        use crate::math::{exp_f64, log1p_f64};
        if m > 0.0 { m + log1p_f64(exp_f64(-m)) } else { log1p_f64(exp_f64(m)) }
    };
    interventional_transformed(model, x, background, scratch, out, |m| softplus(m) - y * m)
}

/// [`interventional`] of `transform(margin)` for a model with one logistic output: per
/// background row `z` the margin attributions are scaled by `(t(m_x) - t(m_z)) / (m_x - m_z)`
/// (1 where the margins are equal), then averaged; `base` is the mean of `t(m_z)` and
/// `prediction` is `t(m_x)`.
fn interventional_transformed(
    model: &Ensemble<'_>,
    x: &[f32],
    background: &[f32],
    scratch: &mut [f32],
    out: &mut Attribution<'_>,
    transform: impl Fn(f64) -> f64,
) -> Result<(), TreeShapError> {
    let (f, g) = (model.features(), model.groups());
    out.check(g, f)?;
    if g != 1 || model.parts().link != super::Link::Logistic {
        return Err(TreeShapError::Probability { link: model.parts().link, outputs: g });
    }
    if background.is_empty() || !background.len().is_multiple_of(f) {
        return Err(TreeShapError::Background { features: f, found: background.len() });
    }
    if scratch.len() != f {
        return Err(ShapError::OutputLength { expected: f, found: scratch.len() }.into());
    }
    let n_refs = background.len() / f;
    let (phi, base, prediction) = out.parts();
    model.predict_margin(x, prediction)?;
    phi.fill(0.0);
    let tree_scale = f64::from(model.parts().tree_scale);
    let offset = f64::from(model.parts().base.first().copied().unwrap_or(0.0));
    let margin = |row: &[f32]| {
        let sum: f64 = (0..model.trees())
            .filter_map(|t| model.tree(t))
            .map(|(start, ..)| f64::from(model.value(model.leaf(start, row))))
            .sum();
        offset + tree_scale * sum
    };
    let m_x = margin(x);
    let t_x = transform(m_x);
    let mut mean_base = 0.0f64;
    for z in rows(background, f) {
        scratch.fill(0.0);
        for t in 0..model.trees() {
            let Some((start, ..)) = model.tree(t) else { continue };
            interventional_tree(model, start, x, z, tree_scale, scratch);
        }
        let m_z = margin(z);
        let t_z = transform(m_z);
        let rescale = if m_x == m_z { 1.0 } else { (t_x - t_z) / (m_x - m_z) };
        for (p, s) in phi.iter_mut().zip(scratch.iter()) {
            *p += (f64::from(*s) * rescale / n_refs as f64) as f32;
        }
        mean_base += t_z / n_refs as f64;
    }
    if let Some(b) = base.first_mut() {
        *b = mean_base as f32;
    }
    if let Some(p) = prediction.first_mut() {
        *p = t_x as f32;
    }
    Ok(())
}

/// A pending node of the interventional walk: the path length when it was pushed and the
/// feature assignment its edge adds (`x_side`: the feature takes `x`'s value).
#[derive(Debug, Clone, Copy)]
struct Pending {
    node: usize,
    path_len: usize,
    assign: Option<(usize, bool)>,
}

/// `s! r! / (s + r + 1)!`: the Shapley weight of a coalition of `s` others out of `s + r + 1`.
fn shapley_weight(s: usize, r: usize) -> f64 {
    // 1 / ((s + r + 1) * C(s + r, s)), with C computed incrementally.
    let n = s + r;
    let mut c = 1.0f64;
    for k in 0..s.min(r) {
        c = c * (n - k) as f64 / (k + 1) as f64;
    }
    1.0 / ((n + 1) as f64 * c)
}

fn interventional_tree(m: &Ensemble<'_>, start: usize, x: &[f32], z: &[f32], scale: f64, phi: &mut [f32]) {
    let empty = Pending { node: 0, path_len: 0, assign: None };
    let mut stack = [empty; MAX_DEPTH + 2];
    let mut path = [(0usize, false); MAX_DEPTH];
    let mut top = 1usize;
    if let Some(s) = stack.first_mut() {
        s.node = start;
    }
    while top > 0 {
        top -= 1;
        let Some(&p) = stack.get(top) else { break };
        let mut path_len = p.path_len;
        if let Some(a) = p.assign
            && let Some(slot) = path.get_mut(path_len)
        {
            *slot = a;
            path_len += 1;
        }
        let node = p.node;
        let Some(r) = m.right(node) else {
            // `path_len` grows only when the path had room.
            let assigned = proven(&path, ..path_len);
            let nx = assigned.iter().filter(|a| a.1).count();
            let nz = path_len - nx;
            if path_len == 0 {
                continue;
            }
            let v = scale * f64::from(m.value(node));
            let wx = if nx > 0 { shapley_weight(nx - 1, nz) } else { 0.0 };
            let wz = if nz > 0 { shapley_weight(nx, nz - 1) } else { 0.0 };
            for &(feat, x_side) in assigned {
                if let Some(ph) = phi.get_mut(feat) {
                    *ph += (if x_side { v * wx } else { -v * wz }) as f32;
                }
            }
            continue;
        };
        let feature = m.feature(node);
        let child = |left: bool| if left { node + 1 } else { r };
        let x_left = m.goes_left(node, x);
        let z_left = m.goes_left(node, z);
        let mut push = |item: Pending| {
            if let Some(s) = stack.get_mut(top) {
                *s = item;
                top += 1;
            }
        };
        if x_left == z_left {
            push(Pending { node: child(x_left), path_len, assign: None });
            continue;
        }
        match proven(&path, ..path_len).iter().find(|a| a.0 == feature) {
            Some(&(_, true)) => push(Pending { node: child(x_left), path_len, assign: None }),
            Some(&(_, false)) => push(Pending { node: child(z_left), path_len, assign: None }),
            None => {
                push(Pending { node: child(z_left), path_len, assign: Some((feature, false)) });
                push(Pending { node: child(x_left), path_len, assign: Some((feature, true)) });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figures in the module doc.
    #[test]
    fn documented_stack_use() {
        std::println!("depth 16: {} B, depth 32: {} B", stack_bytes(16), stack_bytes(32));
        assert_eq!(core::mem::size_of::<Frame<8, 1>>() * 17, stack_bytes(16));
        assert_eq!(core::mem::size_of::<Frame<16, 1>>() * 33, stack_bytes(32));
        assert_eq!((stack_bytes(16), stack_bytes(32)), (5032, 18_216));
        let interventional = (MAX_DEPTH + 2) * core::mem::size_of::<Pending>()
            + MAX_DEPTH * core::mem::size_of::<(usize, bool)>();
        assert!(interventional < 2048, "{interventional}");
    }

    #[test]
    fn shapley_weights_match_factorials() {
        let fact = |n: usize| (1..=n).map(|k| k as f64).product::<f64>();
        for s in 0..8 {
            for r in 0..8 {
                let want = fact(s) * fact(r) / fact(s + r + 1);
                assert!((shapley_weight(s, r) - want).abs() <= 1e-15 * want.max(1e-300), "{s} {r}");
            }
        }
    }
}
