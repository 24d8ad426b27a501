//! Tree ensembles (gradient boosting, random forests) over borrowed, validated storage.
//!
//! An [`Ensemble`] is a flat struct of arrays: every node of every tree in one set of slices
//! ([`Parts`]), trees stored one after another in **pre-order** (a split's left child is the
//! next node, its right child is the index in `right`; a leaf has `right == 0`). The slices can
//! be `static` arrays in flash (the Rust source `embex convert` writes) or vectors the host
//! loaded at run time: both go through the same [`Ensemble::new_checked`], which proves that
//! every child index is in range and points forward in pre-order (so there are no cycles), that
//! no tree is deeper than [`MAX_DEPTH`], that feature ids are in range and that thresholds,
//! leaf values and covers are finite (a threshold may be `+inf` where the rule is `x <= t`). After that no method can panic or loop.
//!
//! Semantics, per node and per [`Source`]:
//! - LightGBM's input rule, before any split: every `|x| <=` [`LIGHTGBM_ZERO`] (its
//!   `kZeroThreshold`) reads as 0.0, as LightGBM's predictor keeps only larger inputs;
//! - numeric split: left when `x < t` (XGBoost) or `x <= t` (LightGBM, scikit-learn trees and
//!   HistGradientBoosting; CatBoost as [`Source::Sklearn`]);
//! - missing values ([`flags::MISSING_ZERO`], [`flags::MISSING_NONE`], else NaN): NaN (and for
//!   LightGBM's `Zero` type, `|x| <=` [`LIGHTGBM_ZERO`]) goes the default direction
//!   ([`flags::DEFAULT_LEFT`]); LightGBM's `None` type reads NaN as 0;
//! - categorical split ([`flags::CATEGORICAL`]): the category is looked up in the node's
//!   bitset; in the set goes right for XGBoost and left for LightGBM; NaN goes the default
//!   direction. Which values are categories follows each library: XGBoost takes `0 <= x <
//!   2^24` truncated (anything else is not in the set), LightGBM truncates toward zero, so
//!   `-0.5` is category 0, and sends `x <= -1` and `x >= 2^31` right;
//! - the margin of output group `g` is `base[g] + tree_scale * sum of the leaves of the trees
//!   of group g` (`tree_scale` is 1 for boosting, `1/trees` for forest averaging, the learning
//!   rate for scikit-learn gradient boosting), and [`Link`] maps margins to probabilities.
//!
//! # Split decisions equal to the training library's
//!
//! The device compares f32 inputs with f32 thresholds. Each library compares differently, and
//! [`f32_threshold`] turns its threshold into the f32 that decides every f32 input the same way:
//!
//! | source | the library compares | f32 threshold | exact for |
//! |---|---|---|---|
//! | XGBoost | f32 input `x < t`, `t` an f32 | `t` itself | every input (XGBoost casts to f32 itself) |
//! | scikit-learn | f32 input `x <= t`, `t` an f64 | `t` rounded down | every input (sklearn casts to f32 itself) |
//! | LightGBM | f64 input `x <= t`, `t` an f64 | `t` rounded down | every f32 input |
//! | scikit-learn HistGradientBoosting | f64 input `x <= t`, `t` an f64 | `t` rounded down | every f32 input |
//!
//! What each library does with the inputs where rules differ (observed on the libraries
//! themselves by `python/tests/test_differential.py`, which holds embex to them on every row;
//! `docs/exactness.md` has the long form). `t` is the threshold as the file writes it:
//!
//! | library | `-1e-35f <= x <= 1e-35f` (-0.0, subnormals) | NaN | +-inf | at `t`, one f64 step either side |
//! |---|---|---|---|---|
//! | LightGBM 4.7 | read as 0.0 before every split of every missing type (at its zero bin's `t = -1e-35f`: right) | type NaN: default side; None: 0.0; Zero: default side, as 0.0 | right / left | `t` and below left, above right (f64) |
//! | XGBoost 3.2 | ordinary f32 values after its cast (-0.0 and 5e-324 become 0.0; 1e-40 stays) | default side | right / left (`inplace_predict`; `DMatrix` refuses them) | all go where `f32(t)` goes: `x < t` on f32 |
//! | scikit-learn trees, forests | ordinary f32 values after its cast | `missing_go_to_left` (GradientBoosting refuses NaN) | refused by scikit-learn | all go where `f32(x) <= t` sends them |
//! | HistGradientBoosting | ordinary f64 values | `missing_go_to_left` | right / left; `t = +inf` (its split of the missing values from all others) sends `+inf` left, and the core keeps that `t` | `t` and below left, above right (f64) |
//! | CatBoost 1.2 | ordinary f32 values after its cast | `nan_mode` Min: left of every border (the importer's default side); Max: right | right / left | all go where `f32(x) > border` sends them |
//!
//! The core follows the f32 column of each (its inputs are f32); the host's grid (`embex-io`'s
//! `trees::grid`) turns f64 inputs of LightGBM and HistGradientBoosting into the f32 that the core
//! sends the same way, the zero band included.
//!
//! Rounding down is exact for f32 inputs: an f32 `x` is `<= t` exactly when it is `<=` the
//! largest f32 not above `t`. Rounding to nearest is not: LightGBM writes thresholds such as
//! `1.9600000000000002`, one f64 step above the training value 1.96, and nearest rounding gives
//! `f32(1.96)`, which is above `t` and so must go right, not left.
//!
//! LightGBM and HistGradientBoosting given f64 data compare in f64
//! ([`Source::compares_f64_input`]), which f32 cannot always follow: two f64 values on either
//! side of `t` may round to the same f32. The host therefore does not round such an input to
//! nearest; it picks, per feature, the f32 that falls on the same side of every
//! threshold of that feature as the f64 value does (`embex-io`'s `trees::grid`), which
//! exists unless two thresholds of the feature round down to the same f32 with the value
//! between them; then the host warns, naming the feature and the rows.
//!
//! ```
//! use embex_core::trees::{flags, Ensemble, Link, Parts, Source};
//! // One XGBoost stump: x0 < 0.5 -> -1, else 2 (NaN goes left); base margin 0.25.
//! let parts = Parts {
//!     features: 1, groups: 1, source: Source::Xgboost, link: Link::Identity,
//!     base: &[0.25], tree_scale: 1.0,
//!     tree_start: &[0, 3], tree_group: &[0], tree_depth: &[1],
//!     feature: &[0, 0, 0], value: &[0.5, -1.0, 2.0], cover: &[4.0, 1.0, 3.0],
//!     right: &[2, 0, 0], flags: &[flags::DEFAULT_LEFT, 0, 0],
//!     cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
//! };
//! let model = Ensemble::new_checked(parts)?;
//! let mut margin = [0.0];
//! model.predict_margin(&[0.7], &mut margin)?;
//! assert_eq!(margin, [2.25]);
//! model.predict_margin(&[f32::NAN], &mut margin)?;
//! assert_eq!(margin, [-0.75]);
//! # Ok::<(), embex_core::trees::TreeError>(())
//! ```

pub mod shap;

use core::fmt;

/// Deepest tree accepted (edges from the root to the deepest leaf).
pub const MAX_DEPTH: usize = 32;
/// Most input features a model may declare (2^24): far above any real model, low enough that
/// a row of attributions always fits in memory. A larger count is a corrupt file.
pub const MAX_FEATURES: usize = 1 << 24;

/// LightGBM's `kZeroThreshold` (the f32 `1e-35f`): with missing type `Zero`, `|x| <=` this is
/// missing. An f32 constant in LightGBM too, so the comparison is exact for every f32 input.
pub const LIGHTGBM_ZERO: f32 = 1e-35;

/// The f32 threshold that sends every f32 input the way `source` sends it for the file's
/// threshold `t` (see the module doc's table): XGBoost's thresholds are f32 values already
/// (rounded to nearest, which recovers them from their decimal form); scikit-learn's and
/// LightGBM's f64 thresholds are rounded down, so that for every f32 `x`,
/// `x <= f32_threshold(t) == (f64::from(x) <= t)`. `None` when `t` is NaN or no finite f32
/// works (an infinite XGBoost threshold, or `t` below `-f32::MAX`). `+inf` stays `+inf` for the
/// `x <= t` sources: HistGradientBoosting writes it for a split of the missing values from all
/// others, where `+inf` itself goes left (as `f32::MAX` it would go right).
pub fn f32_threshold(source: Source, t: f64) -> Option<f32> {
    if t.is_nan() {
        return None;
    }
    let f = match source {
        Source::Xgboost => t as f32,
        Source::Lightgbm | Source::Sklearn | Source::SklearnHist => {
            if t == f64::INFINITY {
                return Some(f32::INFINITY);
            }
            if t >= f64::from(f32::MAX) {
                return Some(f32::MAX);
            }
            let nearest = t as f32;
            if f64::from(nearest) > t { nearest.next_down() } else { nearest }
        }
    };
    f.is_finite().then_some(f)
}

/// Bits of [`Parts::flags`], one byte per node.
pub mod flags {
    /// Missing values (and LightGBM `Zero`-type zeros) go left.
    pub const DEFAULT_LEFT: u8 = 1;
    /// The split is a category-set test (bitset in [`super::Parts::cat_words`]).
    pub const CATEGORICAL: u8 = 2;
    /// LightGBM missing type `Zero`: NaN reads as 0, and `|x| <=` [`super::LIGHTGBM_ZERO`] is missing.
    pub const MISSING_ZERO: u8 = 4;
    /// LightGBM missing type `None`: NaN reads as 0, nothing is missing.
    pub const MISSING_NONE: u8 = 8;
    /// Every bit in use.
    pub const ALL: u8 = DEFAULT_LEFT | CATEGORICAL | MISSING_ZERO | MISSING_NONE;
}

/// Where a model came from: decides the comparison and which side a category set sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Source {
    /// `x < t`; category in set goes right.
    Xgboost,
    /// `x <= t`; category in set goes left.
    Lightgbm,
    /// `x <= t` (thresholds rounded down to f32 by the importer, as sklearn compares f32 input).
    Sklearn,
    /// scikit-learn's HistGradientBoosting: `x <= t` on f64 input, as LightGBM (thresholds
    /// rounded down; the host puts inputs on its grid). Its category sets would go left, but the
    /// importer rejects categorical splits. Last, so that blobs written before it still decode.
    SklearnHist,
}

impl Source {
    fn less_or_equal(self) -> bool {
        !matches!(self, Source::Xgboost)
    }

    fn in_set_goes_left(self) -> bool {
        matches!(self, Source::Lightgbm | Source::SklearnHist)
    }

    /// Whether the library compares the caller's f64 input with f64 thresholds (LightGBM,
    /// HistGradientBoosting) rather than casting the input to f32 first (XGBoost, scikit-learn
    /// trees and forests): then the nearest f32 of an input may fall on the other side of a
    /// threshold, and the host must pick the f32 per feature (`embex-io`'s `trees::grid`).
    pub fn compares_f64_input(self) -> bool {
        matches!(self, Source::Lightgbm | Source::SklearnHist)
    }
}

/// How margins become probabilities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Link {
    /// The margin is the prediction (regression, forest class fractions).
    Identity,
    /// `1 / (1 + exp(-m))` per output (binary classification, `reg:logistic`).
    Logistic,
    /// Softmax over the output groups (multi-class).
    Softmax,
    /// `exp(m)` (Poisson, gamma, Tweedie objectives).
    Exp,
}

/// The arrays of an ensemble, before validation. Node arrays are indexed by global node id.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parts<'a> {
    /// Input features the model reads.
    pub features: usize,
    /// Output groups (classes for multi-class, else 1).
    pub groups: usize,
    /// Split rule and category side.
    pub source: Source,
    /// Margin-to-probability link.
    pub link: Link,
    /// Margin offset per group (already in margin space).
    pub base: &'a [f32],
    /// Factor on the sum of the trees (1, `1/trees` for averaging, or a learning rate).
    pub tree_scale: f32,
    /// First node of each tree, plus one final entry equal to the node count.
    pub tree_start: &'a [u32],
    /// Output group of each tree.
    pub tree_group: &'a [u32],
    /// Longest root-to-leaf path of each tree, in edges (must match the structure).
    pub tree_depth: &'a [u8],
    /// Split feature per node (ignored at leaves).
    pub feature: &'a [u32],
    /// Threshold per split node, value per leaf (ignored at categorical splits).
    pub value: &'a [f32],
    /// Cover (hessian sum, sample count or weight) per node: TreeSHAP's path weights.
    pub cover: &'a [f32],
    /// Right child per split node (global id), 0 at leaves.
    pub right: &'a [u32],
    /// [`flags`] per node.
    pub flags: &'a [u8],
    /// Global ids of the categorical nodes, increasing.
    pub cat_nodes: &'a [u32],
    /// Bitset bounds into `cat_words`: `cat_nodes.len() + 1` increasing offsets from 0.
    pub cat_bounds: &'a [u32],
    /// Category bitsets: bit `c % 32` of word `c / 32` is set when category `c` is in the set.
    pub cat_words: &'a [u32],
}

/// Why a model was rejected (trees and nodes are numbered from 0, nodes within their tree in
/// pre-order), or a buffer did not fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TreeError {
    /// The model has no features or no output groups.
    Empty,
    /// The model declares more than [`MAX_FEATURES`] features.
    TooManyFeatures {
        /// The declared count.
        features: usize,
    },
    /// An array has the wrong length.
    Length {
        /// Which array.
        what: &'static str,
        /// Values required.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// A tree's node range is empty or not increasing.
    TreeRange {
        /// Tree index.
        tree: usize,
    },
    /// A tree adds to a group that does not exist.
    Group {
        /// Tree index.
        tree: usize,
        /// The group it names.
        group: usize,
    },
    /// A child index is out of the tree's range or not where pre-order puts it.
    Child {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
    },
    /// A tree is deeper than [`MAX_DEPTH`].
    TooDeep {
        /// Tree index.
        tree: usize,
        /// Node index within the tree where the bound was crossed.
        node: usize,
    },
    /// The stored depth of a tree differs from its structure.
    DepthRecord {
        /// Tree index.
        tree: usize,
        /// Depth stored in `tree_depth`.
        stored: usize,
        /// Depth of the structure.
        actual: usize,
    },
    /// A split names a feature id outside `0..features`.
    Feature {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
        /// The feature id.
        feature: usize,
    },
    /// A split threshold is NaN or `-inf`, or `+inf` where the rule is `x < t` (XGBoost).
    Threshold {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
    },
    /// A leaf value is NaN or infinite.
    LeafValue {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
    },
    /// A cover is negative or not finite, or a split's cover is zero.
    Cover {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
    },
    /// Unknown flag bits, or categorical flags and `cat_nodes` disagree.
    Categories {
        /// Tree index.
        tree: usize,
        /// Node index within the tree.
        node: usize,
    },
    /// A base margin or the tree scale is NaN or infinite.
    NonFiniteBase,
    /// An input has the wrong number of features.
    InputLength {
        /// Features the model reads.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// An output buffer has the wrong length.
    OutputLength {
        /// Values required.
        expected: usize,
        /// Values given.
        found: usize,
    },
}

impl fmt::Display for TreeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TreeError::Empty => write!(f, "model has no features or no outputs"),
            TreeError::TooManyFeatures { features } => {
                write!(f, "model declares {features} features, more than the limit of {MAX_FEATURES}")
            }
            TreeError::Length { what, expected, found } => {
                write!(f, "{what} has {found} values, expected {expected}")
            }
            TreeError::TreeRange { tree } => write!(f, "tree {tree}: empty or decreasing node range"),
            TreeError::Group { tree, group } => write!(f, "tree {tree}: output group {group} does not exist"),
            TreeError::Child { tree, node } => {
                write!(f, "tree {tree} node {node}: child index out of range or not pointing forward")
            }
            TreeError::TooDeep { tree, node } => {
                write!(f, "tree {tree} node {node}: deeper than the limit of {MAX_DEPTH}")
            }
            TreeError::DepthRecord { tree, stored, actual } => {
                write!(f, "tree {tree}: stored depth {stored}, structure has depth {actual}")
            }
            TreeError::Feature { tree, node, feature } => {
                write!(f, "tree {tree} node {node}: feature {feature} out of range")
            }
            TreeError::Threshold { tree, node } => {
                write!(f, "tree {tree} node {node}: threshold is NaN or infinite")
            }
            TreeError::LeafValue { tree, node } => {
                write!(f, "tree {tree} node {node}: leaf value is NaN or infinite")
            }
            TreeError::Cover { tree, node } => {
                write!(f, "tree {tree} node {node}: cover is negative, zero at a split, or not finite")
            }
            TreeError::Categories { tree, node } => {
                write!(f, "tree {tree} node {node}: bad flags or category set")
            }
            TreeError::NonFiniteBase => write!(f, "base score or tree scale is NaN or infinite"),
            TreeError::InputLength { expected, found } => {
                write!(f, "input has {found} values, the model reads {expected}")
            }
            TreeError::OutputLength { expected, found } => {
                write!(f, "output buffer has {found} values, expected {expected}")
            }
        }
    }
}

impl core::error::Error for TreeError {}

/// A validated ensemble: every accessor and inference method is panic-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ensemble<'a> {
    p: Parts<'a>,
    max_depth: usize,
}

fn len_check(what: &'static str, expected: usize, found: usize) -> Result<(), TreeError> {
    if expected == found { Ok(()) } else { Err(TreeError::Length { what, expected, found }) }
}

impl<'a> Ensemble<'a> {
    /// Validates `parts` (see the module doc); on success nothing afterwards can panic.
    pub fn new_checked(p: Parts<'a>) -> Result<Self, TreeError> {
        if p.features == 0 || p.groups == 0 {
            return Err(TreeError::Empty);
        }
        // Checked before anything sized by the feature count is allocated by a caller.
        if p.features > MAX_FEATURES {
            return Err(TreeError::TooManyFeatures { features: p.features });
        }
        len_check("base", p.groups, p.base.len())?;
        if !p.tree_scale.is_finite() || p.base.iter().any(|b| !b.is_finite()) {
            return Err(TreeError::NonFiniteBase);
        }
        let trees = p.tree_start.len().saturating_sub(1);
        if p.tree_start.is_empty() {
            return Err(TreeError::Length { what: "tree_start", expected: 1, found: 0 });
        }
        len_check("tree_group", trees, p.tree_group.len())?;
        len_check("tree_depth", trees, p.tree_depth.len())?;
        let nodes = p.feature.len();
        len_check("tree_start end", nodes, p.tree_start.last().map_or(0, |&n| n as usize))?;
        len_check("value", nodes, p.value.len())?;
        len_check("cover", nodes, p.cover.len())?;
        len_check("right", nodes, p.right.len())?;
        len_check("flags", nodes, p.flags.len())?;
        len_check("cat_bounds", p.cat_nodes.len() + 1, p.cat_bounds.len())?;
        if p.cat_bounds.first() != Some(&0)
            || p.cat_bounds.windows(2).any(|w| w.first() > w.get(1))
            || p.cat_bounds.last().map(|&b| b as usize) != Some(p.cat_words.len())
        {
            return Err(TreeError::Length { what: "cat_bounds", expected: p.cat_words.len(), found: 0 });
        }
        if p.tree_start.first() != Some(&0) {
            return Err(TreeError::TreeRange { tree: 0 });
        }
        let mut max_depth = 0;
        let mut cat_seen = 0usize;
        for (t, (w, (&group, &stored))) in
            p.tree_start.windows(2).zip(p.tree_group.iter().zip(p.tree_depth)).enumerate()
        {
            let (start, end) = match *w {
                [s, e] if s < e => (s as usize, e as usize),
                _ => return Err(TreeError::TreeRange { tree: t }),
            };
            if group as usize >= p.groups {
                return Err(TreeError::Group { tree: t, group: group as usize });
            }
            let depth = check_tree(&p, t, start, end, &mut cat_seen)?;
            if depth != usize::from(stored) {
                return Err(TreeError::DepthRecord { tree: t, stored: usize::from(stored), actual: depth });
            }
            max_depth = max_depth.max(depth);
        }
        if cat_seen != p.cat_nodes.len() {
            return Err(TreeError::Length {
                what: "cat_nodes",
                expected: cat_seen,
                found: p.cat_nodes.len(),
            });
        }
        Ok(Ensemble { p, max_depth })
    }

    /// The arrays the model was built from.
    pub fn parts(&self) -> &Parts<'a> {
        &self.p
    }

    /// Input features.
    pub fn features(&self) -> usize {
        self.p.features
    }

    /// Output groups.
    pub fn groups(&self) -> usize {
        self.p.groups
    }

    /// Number of trees.
    pub fn trees(&self) -> usize {
        self.p.tree_group.len()
    }

    /// Number of nodes over all trees.
    pub fn nodes(&self) -> usize {
        self.p.feature.len()
    }

    /// Longest root-to-leaf path over all trees.
    pub fn max_depth(&self) -> usize {
        self.max_depth
    }

    /// The link of the model.
    pub fn link(&self) -> Link {
        self.p.link
    }

    /// `(first node, node end, group, depth)` of tree `t` (`None` past the end).
    pub(crate) fn tree(&self, t: usize) -> Option<(usize, usize, usize, usize)> {
        let start = *self.p.tree_start.get(t)? as usize;
        let end = *self.p.tree_start.get(t + 1)? as usize;
        Some((start, end, *self.p.tree_group.get(t)? as usize, usize::from(*self.p.tree_depth.get(t)?)))
    }

    /// The right child of `node`, `None` at leaves.
    #[inline]
    pub(crate) fn right(&self, node: usize) -> Option<usize> {
        match self.p.right.get(node) {
            Some(&0) | None => None,
            Some(&r) => Some(r as usize),
        }
    }

    /// Threshold or leaf value of `node`.
    #[inline]
    pub(crate) fn value(&self, node: usize) -> f32 {
        // Callers walk the checked trees' nodes only.
        crate::slices::proven_at(self.p.value, node)
    }

    /// Cover of `node`.
    #[inline]
    pub(crate) fn cover(&self, node: usize) -> f32 {
        crate::slices::proven_at(self.p.cover, node)
    }

    /// Split feature of `node`.
    #[inline]
    pub(crate) fn feature(&self, node: usize) -> usize {
        self.p.feature.get(node).map_or(0, |&f| f as usize)
    }

    /// Whether `x` (the whole input row) goes to the left child at split `node` (a global node
    /// id of a split; for any other id the answer is meaningless but still panic-free).
    #[inline]
    pub fn goes_left(&self, node: usize, x: &[f32]) -> bool {
        let v = x.get(self.feature(node)).copied().unwrap_or(f32::NAN);
        self.goes_left_value(node, v)
    }

    /// Whether feature value `v` goes left at split `node`.
    #[inline]
    pub(crate) fn goes_left_value(&self, node: usize, v: f32) -> bool {
        let fl = self.p.flags.get(node).copied().unwrap_or(0);
        let default_left = fl & flags::DEFAULT_LEFT != 0;
        // LightGBM's input rule: its predictor keeps only inputs with `|x| > kZeroThreshold`
        // (or NaN) and reads every other one as 0.0, before any split of any missing type. On
        // the magnitude's bits (NaN's are above every finite value's): an integer compare, not
        // two float compares, which a core without an FPU makes as calls in the hot walk.
        let in_zero_band = (v.to_bits() & 0x7fff_ffff) <= LIGHTGBM_ZERO.to_bits();
        let v = if self.p.source == Source::Lightgbm && in_zero_band { 0.0 } else { v };
        if fl & flags::CATEGORICAL != 0 {
            if v.is_nan() {
                return default_left;
            }
            return self.in_category_set(node, v) == self.p.source.in_set_goes_left();
        }
        let mut v = v;
        if fl & (flags::MISSING_ZERO | flags::MISSING_NONE) != 0 {
            if v.is_nan() {
                v = 0.0;
            }
            if fl & flags::MISSING_ZERO != 0 && (-LIGHTGBM_ZERO..=LIGHTGBM_ZERO).contains(&v) {
                return default_left;
            }
        } else if v.is_nan() {
            return default_left;
        }
        let t = self.value(node);
        if self.p.source.less_or_equal() { v <= t } else { v < t }
    }

    fn in_category_set(&self, node: usize, v: f32) -> bool {
        // Which values are categories (module doc): XGBoost's valid range is [0, 2^24), LightGBM
        // truncates toward zero (C++ `static_cast<int>`) and sends negative results right. A
        // value beyond the node's bitset is not in the set.
        let valid = match self.p.source {
            Source::Xgboost | Source::Sklearn | Source::SklearnHist => (0.0..16_777_216.0).contains(&v),
            Source::Lightgbm => v > -1.0 && v < 2_147_483_648.0,
        };
        if !valid {
            return false;
        }
        let c = v as u32; // truncates toward zero; -0.5 is category 0
        let Ok(i) = self.p.cat_nodes.binary_search(&(node as u32)) else { return false };
        let (Some(&lo), Some(&hi)) = (self.p.cat_bounds.get(i), self.p.cat_bounds.get(i + 1)) else {
            return false;
        };
        // The model's check bounded every node's words by `cat_words`.
        let words = crate::slices::proven(self.p.cat_words, lo as usize..hi as usize);
        words.get((c / 32) as usize).is_some_and(|w| w & (1 << (c % 32)) != 0)
    }

    /// The leaf of tree `t` that `x` reaches (global node id).
    #[inline]
    pub(crate) fn leaf(&self, start: usize, x: &[f32]) -> usize {
        let mut node = start;
        // Validation proved every path ends at a leaf within MAX_DEPTH steps.
        for _ in 0..=MAX_DEPTH {
            match self.right(node) {
                None => break,
                Some(r) => node = if self.goes_left(node, x) { node + 1 } else { r },
            }
        }
        node
    }

    /// The leaf each tree sends `x` to (global node ids, one per tree, into `out`), as
    /// XGBoost's `pred_leaf`, LightGBM's `pred_leaf` and scikit-learn's `apply` report them in
    /// their own numbering.
    pub fn apply(&self, x: &[f32], out: &mut [u32]) -> Result<(), TreeError> {
        self.check_input(x)?;
        if out.len() != self.trees() {
            return Err(TreeError::OutputLength { expected: self.trees(), found: out.len() });
        }
        for (t, o) in out.iter_mut().enumerate() {
            // Node ids fit in u32: validation bounds them by `tree_start`'s u32 values.
            *o = self.tree(t).map_or(0, |(start, ..)| self.leaf(start, x) as u32);
        }
        Ok(())
    }

    fn check_input(&self, x: &[f32]) -> Result<(), TreeError> {
        if x.len() != self.p.features {
            return Err(TreeError::InputLength { expected: self.p.features, found: x.len() });
        }
        Ok(())
    }

    /// Raw margins of `x` (one per group; NaN = missing) into `out` (`groups` values).
    pub fn predict_margin(&self, x: &[f32], out: &mut [f32]) -> Result<(), TreeError> {
        self.check_input(x)?;
        if out.len() != self.p.groups {
            return Err(TreeError::OutputLength { expected: self.p.groups, found: out.len() });
        }
        for (g, o) in out.iter_mut().enumerate() {
            let mut acc = 0f64;
            for t in 0..self.trees() {
                if let Some((start, _, group, _)) = self.tree(t)
                    && group == g
                {
                    acc += f64::from(self.value(self.leaf(start, x)));
                }
            }
            // The check gave every group a base value.
            let base = f64::from(crate::slices::proven_at(self.p.base, g));
            *o = (base + f64::from(self.p.tree_scale) * acc) as f32;
        }
        Ok(())
    }

    /// Probabilities (or the prediction, for the identity link) of `x` into `out`.
    pub fn predict(&self, x: &[f32], out: &mut [f32]) -> Result<(), TreeError> {
        self.predict_margin(x, out)?;
        self.apply_link(out);
        Ok(())
    }

    /// Maps margins to the output space of the link, in place.
    pub fn apply_link(&self, margins: &mut [f32]) {
        match self.p.link {
            Link::Identity => {}
            Link::Logistic => margins.iter_mut().for_each(|m| *m = 1.0 / (1.0 + libm::expf(-*m))),
            Link::Exp => margins.iter_mut().for_each(|m| *m = libm::expf(*m)),
            Link::Softmax => {
                let max = margins.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0.0;
                for m in margins.iter_mut() {
                    *m = libm::expf(*m - max);
                    sum += *m;
                }
                margins.iter_mut().for_each(|m| *m /= sum);
            }
        }
    }
}

/// Checks one tree's nodes `start..end`; returns its depth. Walks in pre-order with an explicit
/// stack (at most `MAX_DEPTH + 2` frames) and requires the walk to visit `start, start+1, ...`.
fn check_tree(
    p: &Parts<'_>,
    t: usize,
    start: usize,
    end: usize,
    cat_seen: &mut usize,
) -> Result<usize, TreeError> {
    // (node, depth) waiting to be visited.
    let mut stack: heapless::Vec<(usize, usize), { MAX_DEPTH + 2 }> = heapless::Vec::new();
    let mut expected = start;
    let mut depth = 0;
    let local = |n: usize| n - start;
    stack.push((start, 0)).map_err(|_| TreeError::TooDeep { tree: t, node: 0 })?;
    while let Some((n, d)) = stack.pop() {
        if n != expected {
            return Err(TreeError::Child { tree: t, node: local(expected.min(n)) });
        }
        expected += 1;
        depth = depth.max(d);
        let node = local(n);
        let fl = p.flags.get(n).copied().unwrap_or(0);
        let cover = p.cover.get(n).copied().unwrap_or(f32::NAN);
        let value = p.value.get(n).copied().unwrap_or(f32::NAN);
        if !(cover.is_finite() && cover >= 0.0) {
            return Err(TreeError::Cover { tree: t, node });
        }
        if fl & !flags::ALL != 0 {
            return Err(TreeError::Categories { tree: t, node });
        }
        let is_cat_listed = p.cat_nodes.get(*cat_seen).is_some_and(|&c| c as usize == n);
        match p.right.get(n).copied().unwrap_or(0) as usize {
            0 => {
                if !value.is_finite() {
                    return Err(TreeError::LeafValue { tree: t, node });
                }
                if fl & flags::CATEGORICAL != 0 || is_cat_listed {
                    return Err(TreeError::Categories { tree: t, node });
                }
            }
            r => {
                if r <= n + 1 || r >= end {
                    return Err(TreeError::Child { tree: t, node });
                }
                if d + 1 > MAX_DEPTH {
                    return Err(TreeError::TooDeep { tree: t, node });
                }
                if cover <= 0.0 {
                    return Err(TreeError::Cover { tree: t, node });
                }
                let feature = p.feature.get(n).copied().unwrap_or(u32::MAX) as usize;
                if feature >= p.features {
                    return Err(TreeError::Feature { tree: t, node, feature });
                }
                if fl & flags::CATEGORICAL != 0 {
                    if !is_cat_listed {
                        return Err(TreeError::Categories { tree: t, node });
                    }
                    *cat_seen += 1;
                } else if is_cat_listed {
                    return Err(TreeError::Categories { tree: t, node });
                } else if !(value.is_finite() || value == f32::INFINITY && p.source.less_or_equal()) {
                    return Err(TreeError::Threshold { tree: t, node });
                }
                stack.push((r, d + 1)).map_err(|_| TreeError::TooDeep { tree: t, node })?;
                stack.push((n + 1, d + 1)).map_err(|_| TreeError::TooDeep { tree: t, node })?;
            }
        }
    }
    if expected != end {
        // Nodes after the walk: some right child skipped over them.
        return Err(TreeError::Child { tree: t, node: local(expected) });
    }
    Ok(depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stump<'a>(right: &'a [u32], depth: &'a [u8]) -> Parts<'a> {
        Parts {
            features: 2,
            groups: 1,
            source: Source::Lightgbm,
            link: Link::Identity,
            base: &[0.0],
            tree_scale: 1.0,
            tree_start: &[0, 3],
            tree_group: &[0],
            tree_depth: depth,
            feature: &[1, 0, 0],
            value: &[0.5, -1.0, 2.0],
            cover: &[4.0, 1.0, 3.0],
            right,
            flags: &[0, 0, 0],
            cat_nodes: &[],
            cat_bounds: &[0],
            cat_words: &[],
        }
    }

    #[test]
    fn rejects_backward_and_out_of_range_children() {
        assert!(Ensemble::new_checked(stump(&[2, 0, 0], &[1])).is_ok());
        assert_eq!(
            Ensemble::new_checked(stump(&[1, 0, 0], &[1])),
            Err(TreeError::Child { tree: 0, node: 0 })
        );
        assert_eq!(
            Ensemble::new_checked(stump(&[3, 0, 0], &[1])),
            Err(TreeError::Child { tree: 0, node: 0 })
        );
        assert_eq!(
            Ensemble::new_checked(stump(&[2, 0, 0], &[3])),
            Err(TreeError::DepthRecord { tree: 0, stored: 3, actual: 1 })
        );
    }

    #[test]
    fn rejects_chains_deeper_than_the_bound() {
        // A left-leaning chain of MAX_DEPTH + 1 splits: node i splits, its right child is a
        // leaf placed after the whole left subtree.
        const N: usize = 2 * (MAX_DEPTH + 1) + 1;
        let splits = MAX_DEPTH + 1;
        let mut right = [0u32; N];
        for (i, r) in right.iter_mut().enumerate().take(splits) {
            *r = (N - 1 - i) as u32;
        }
        let mut p = stump(&right, &[0]);
        p.tree_start = &[0, N as u32];
        p.feature = &[0; N];
        p.value = &[0.0; N];
        p.cover = &[1.0; N];
        p.flags = &[0; N];
        assert_eq!(Ensemble::new_checked(p), Err(TreeError::TooDeep { tree: 0, node: MAX_DEPTH }));
    }

    #[test]
    fn lightgbm_missing_types() {
        let e = Ensemble::new_checked(stump(&[2, 0, 0], &[1])).unwrap();
        assert!(e.goes_left_value(0, 0.5)); // x <= t
        assert!(!e.goes_left_value(0, f32::NAN)); // NaN type, default right
        let mut p = stump(&[2, 0, 0], &[1]);
        p.flags = &[flags::MISSING_NONE, 0, 0];
        let e = Ensemble::new_checked(p).unwrap();
        assert!(e.goes_left_value(0, f32::NAN)); // NaN reads as 0 <= 0.5
        p.flags = &[flags::MISSING_ZERO, 0, 0];
        let e = Ensemble::new_checked(p).unwrap();
        assert!(!e.goes_left_value(0, 0.0)); // zero is missing, default right
        assert!(!e.goes_left_value(0, LIGHTGBM_ZERO));
        assert!(e.goes_left_value(0, LIGHTGBM_ZERO.next_up())); // not missing, <= 0.5
    }

    /// LightGBM reads `|x| <= kZeroThreshold` as 0.0 before every split, whatever the missing
    /// type: at the zero bin's threshold `-kZeroThreshold` that input goes right (`0.0 <= t` is
    /// false), where comparing it as written would send it left. Other sources compare it as is.
    #[test]
    fn lightgbm_reads_the_zero_band_as_zero() {
        let t = [-LIGHTGBM_ZERO, -1.0, 2.0];
        for missing in [0, flags::MISSING_NONE] {
            let mut p = stump(&[2, 0, 0], &[1]);
            p.value = &t;
            let fl = [missing, 0, 0];
            p.flags = &fl;
            let e = Ensemble::new_checked(p).unwrap();
            for v in [-LIGHTGBM_ZERO, -0.0, 0.0, 1e-40, -1e-40, LIGHTGBM_ZERO] {
                assert!(!e.goes_left_value(0, v), "{v} reads as 0.0, right of {}", t[0]);
            }
            assert!(e.goes_left_value(0, (-LIGHTGBM_ZERO).next_down()), "outside the band");
            let mut xgb = p;
            xgb.source = Source::Xgboost;
            let e = Ensemble::new_checked(xgb).unwrap();
            assert!(e.goes_left_value(0, (-LIGHTGBM_ZERO).next_down()));
            assert!(!e.goes_left_value(0, -LIGHTGBM_ZERO), "x < t");
            let mut sk = p;
            sk.source = Source::Sklearn;
            let e = Ensemble::new_checked(sk).unwrap();
            assert!(e.goes_left_value(0, -LIGHTGBM_ZERO), "x <= t, compared as written");
        }
    }

    /// HistGradientBoosting's split of the missing values from all others: `t = +inf`, where
    /// `+inf` goes left with every other number and only NaN takes the missing side.
    #[test]
    fn infinite_threshold_where_the_rule_is_less_or_equal() {
        let t = [f32::INFINITY, -1.0, 2.0];
        for source in [Source::SklearnHist, Source::Sklearn, Source::Lightgbm] {
            assert_eq!(f32_threshold(source, f64::INFINITY), Some(f32::INFINITY));
            let mut p = stump(&[2, 0, 0], &[1]);
            p.source = source;
            p.value = &t;
            let e = Ensemble::new_checked(p).unwrap();
            assert!(e.goes_left_value(0, f32::INFINITY) && e.goes_left_value(0, f32::MAX), "{source:?}");
            assert!(!e.goes_left_value(0, f32::NAN), "{source:?}: NaN takes the default side");
        }
        assert_eq!(f32_threshold(Source::Xgboost, f64::INFINITY), None);
        let mut p = stump(&[2, 0, 0], &[1]);
        p.source = Source::Xgboost;
        p.value = &t;
        assert_eq!(Ensemble::new_checked(p).err(), Some(TreeError::Threshold { tree: 0, node: 0 }));
        let n = [f32::NEG_INFINITY, -1.0, 2.0];
        p.source = Source::SklearnHist;
        p.value = &n;
        assert_eq!(Ensemble::new_checked(p).err(), Some(TreeError::Threshold { tree: 0, node: 0 }));
    }

    /// Category sets {0, 2}: which values count as categories, per library (XGBoost's
    /// `InvalidCat`, LightGBM's truncating `static_cast<int>`).
    #[test]
    fn categories_per_source() {
        let mut p = stump(&[2, 0, 0], &[1]);
        p.flags = &[flags::CATEGORICAL, 0, 0];
        p.cat_nodes = &[0];
        p.cat_bounds = &[0, 1];
        p.cat_words = &[0b101];
        let lgb = Ensemble::new_checked(p).unwrap(); // in the set goes left
        for (v, left) in
            [(0.0, true), (-0.5, true), (0.9, true), (2.7, true), (1.0, false), (-1.0, false), (3e9, false)]
        {
            assert_eq!(lgb.goes_left_value(0, v), left, "lightgbm {v}");
        }
        p.source = Source::Xgboost;
        let xgb = Ensemble::new_checked(p).unwrap(); // in the set goes right
        for (v, left) in
            [(0.0, false), (-0.5, true), (0.9, false), (2.7, false), (1.0, true), (-1.0, true), (2e7, true)]
        {
            assert_eq!(xgb.goes_left_value(0, v), left, "xgboost {v}");
        }
    }

    #[test]
    fn f32_threshold_rounds_down_for_float64_libraries() {
        // 0.1 is not an f32: the rounded-down threshold must not admit the f32 just above 0.1.
        let t = f32_threshold(Source::Lightgbm, 0.1).unwrap();
        assert!(f64::from(t) <= 0.1 && f64::from(t.next_up()) > 0.1);
        assert_eq!(f32_threshold(Source::Xgboost, 0.1), Some(0.1));
        assert_eq!(f32_threshold(Source::Sklearn, 0.5), Some(0.5));
        assert_eq!(f32_threshold(Source::Sklearn, 1e300), Some(f32::MAX));
        assert_eq!(f32_threshold(Source::Lightgbm, f64::NAN), None);
        assert_eq!(f32_threshold(Source::Xgboost, 1e300), None);
        let t = f32_threshold(Source::SklearnHist, 0.1).unwrap();
        assert!(f64::from(t) <= 0.1 && f64::from(t.next_up()) > 0.1);
    }

    #[test]
    fn which_sources_compare_f64_input() {
        assert!(Source::Lightgbm.compares_f64_input());
        assert!(Source::SklearnHist.compares_f64_input());
        assert!(!Source::Xgboost.compares_f64_input());
        assert!(!Source::Sklearn.compares_f64_input());
    }
}
