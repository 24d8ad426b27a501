//! Path-dependent TreeSHAP leaf by leaf, in f32, for shallow trees (depth up to
//! [`LEAVES_MAX_DEPTH`]): the explanation a microcontroller with a single-precision FPU runs.
//!
//! The values are those of [`super::TreeShap::explain`] and [`super::explain_classic`] (XGBoost's
//! `pred_contribs`, LightGBM's `pred_contrib`, `shap.TreeExplainer`'s default). The game of a
//! tree is a sum over its leaves, and each leaf's part only involves the distinct features `U`
//! on its path: with `p_j` the product of the cover fractions of the path's edges on feature
//! `j` and `o_j` 1 when `x` follows all of them (else 0), a leaf of value `v` adds
//!
//! `phi_i += v (o_i - p_i) * integral_0^1 prod_{j in U, j != i} (p_j + (o_j - p_j) t) dt`
//!
//! for each `i` in `U` (see the module doc of [`super`]). Here the polynomial is multiplied out
//! (at most `|U| - 1 <= 5` linear factors) and integrated term by term, so no quadrature rule
//! and no f64 are needed: a tree of depth `D` costs `O(leaves * D^3)` f32 operations, which for
//! the shallow trees of a device's model is far below the quadrature walk's f64 work on a part
//! whose f64 arithmetic is software (about 50x fewer instructions on the Cortex-M4F for
//! 20 trees of depth 3). On the host the quadrature walk stays the faster choice for deep trees.
//!
//! Working memory is on the stack: [`LEAVES_MAX_DEPTH`] + 1 frames of the path so far,
//! 588 bytes. The sums are taken in f32 in a fixed order (trees in order, leaves in depth-first
//! order, left subtree first), so every target computes the same bits; agreement with the
//! libraries is that of f32 sums (about 1e-6 of the largest attribution on the fixtures).
//!
//! ```
//! use embex_core::shap::Attribution;
//! use embex_core::trees::{flags, shap::explain_leaves, Ensemble, Link, Parts, Source};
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
//! explain_leaves(&model, &[0.9, 7.0], &mut out)?;
//! assert_eq!(out.base(), &[1.25]);
//! assert_eq!(out.phi(0), &[0.75, 0.0]);
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```

use super::{Attribution, TreeShapError};
use crate::slices::{proven, rows_mut};
use crate::trees::Ensemble;

/// Deepest trees [`explain_leaves`] accepts.
pub const LEAVES_MAX_DEPTH: usize = 6;

/// `1 / (m + 1)`: the integral of `t^m` over `[0, 1]`.
const INV: [f32; LEAVES_MAX_DEPTH] = [1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0, 1.0 / 5.0, 1.0 / 6.0];

/// One distinct feature of a path: its cover fraction `p` and indicator `o` (0 or 1).
#[derive(Debug, Clone, Copy)]
struct Elem {
    feature: u32,
    p: f32,
    o: f32,
}

/// A node still to visit, with the path that leads to it.
#[derive(Debug, Clone, Copy)]
struct Frame {
    node: u32,
    len: u8,
    /// Product of the cover fractions from the root (the leaf's share of the tree's mean).
    cover: f32,
    path: [Elem; LEAVES_MAX_DEPTH],
}

impl Frame {
    /// Adds the edge on `feature` (cover fraction `ratio`, followed by `x` when `hot`) to the
    /// path: a feature seen higher on the path keeps one element with the fractions multiplied.
    #[inline(always)]
    fn follow(&mut self, feature: u32, ratio: f32, hot: bool) {
        let o = if hot { 1.0 } else { 0.0 };
        let len = usize::from(self.len);
        match self.path.iter_mut().take(len).find(|e| e.feature == feature) {
            Some(e) => {
                e.p *= ratio;
                e.o *= o;
            }
            None => {
                if let Some(e) = self.path.get_mut(len) {
                    *e = Elem { feature, p: ratio, o };
                    self.len += 1;
                }
            }
        }
    }
}

const FRAME: Frame =
    Frame { node: 0, len: 0, cover: 1.0, path: [Elem { feature: 0, p: 1.0, o: 1.0 }; LEAVES_MAX_DEPTH] };

/// Path-dependent TreeSHAP of `x` for every output group, into `out` (`groups x features`), in
/// margin space; NaN in `x` is a missing value. Models with trees deeper than
/// [`LEAVES_MAX_DEPTH`] are `Err(TooDeep)`.
// Inlined into callers of other crates (the device's control loop, embex-tasks): as a call
// across crates, fat LTO at the firmware's opt-level "s" kept its frame apart, 16-20 B more on
// the deepest stack (M0 6,148 B, over its 6,144 B budget); inlined, the M0 needs 6,020 B.
#[inline]
pub fn explain_leaves(
    model: &Ensemble<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
) -> Result<(), TreeShapError> {
    if model.max_depth() > LEAVES_MAX_DEPTH {
        return Err(TreeShapError::TooDeep { depth: model.max_depth(), supported: LEAVES_MAX_DEPTH });
    }
    let (f, g) = (model.features(), model.groups());
    out.check(g, f)?;
    let (phi, base, prediction) = out.parts();
    model.predict_margin(x, prediction)?;
    phi.fill(0.0);
    for (b, mb) in base.iter_mut().zip(model.parts().base) {
        *b = *mb;
    }
    let scale = model.parts().tree_scale;
    for t in 0..model.trees() {
        let Some((start, _, group, _)) = model.tree(t) else { continue };
        let Some(row) = rows_mut(phi, f).nth(group) else { continue };
        let mean = tree(model, start, x, scale, row);
        if let Some(b) = base.get_mut(group) {
            *b += scale * mean;
        }
    }
    Ok(())
}

/// Adds one tree's attributions (times `scale`) to `phi`; returns its cover-weighted mean.
fn tree(m: &Ensemble<'_>, start: usize, x: &[f32], scale: f32, phi: &mut [f32]) -> f32 {
    // Depth-first with an explicit stack: popping a split pushes both children, so a tree of
    // depth D never holds more than D + 1 frames.
    let mut stack = [FRAME; LEAVES_MAX_DEPTH + 1];
    let mut top = 0usize;
    if let Some(root) = stack.first_mut() {
        root.node = start as u32;
        top = 1;
    }
    let mut mean = 0.0f32;
    while let Some(cur) = top.checked_sub(1) {
        let Some(fr) = stack.get(cur) else { break };
        let node = fr.node as usize;
        let Some(right) = m.right(node) else {
            let v = m.value(node);
            mean += v * fr.cover;
            credit(fr, scale * v, phi);
            top = cur;
            continue;
        };
        // A split is at most at depth D - 1 < LEAVES_MAX_DEPTH, so its child's slot exists.
        let Some((head, tail)) = stack.split_at_mut_checked(cur + 1) else { break };
        let (Some(fr), Some(nx)) = (head.last_mut(), tail.first_mut()) else { break };
        // The left child goes on top (it is visited, and summed, first); the split's own frame
        // becomes the right child in place, so one short path copy per split.
        let hot_left = m.goes_left(node, x);
        let feature = m.feature(node) as u32;
        let parent = m.cover(node);
        let (len, cover) = (usize::from(fr.len), fr.cover);
        nx.len = fr.len;
        if let (Some(dst), Some(src)) = (nx.path.get_mut(..len), fr.path.get(..len)) {
            dst.copy_from_slice(src);
        }
        for (f, child, hot) in [(nx, node + 1, hot_left), (fr, right, !hot_left)] {
            let ratio = m.cover(child) / parent;
            f.node = child as u32;
            f.cover = cover * ratio;
            f.follow(feature, ratio, hot);
        }
        top = cur + 2;
    }
    mean
}

/// Credits a leaf (value times scale: `sv`) to the features of its path.
fn credit(fr: &Frame, sv: f32, phi: &mut [f32]) {
    // A frame's `len` counts the elements of its path.
    let path = proven(&fr.path, ..usize::from(fr.len));
    for (i, ei) in path.iter().enumerate() {
        let d = ei.o - ei.p;
        if d == 0.0 {
            continue;
        }
        // prod_{j != i} (p_j + (o_j - p_j) t), coefficient of t^m in c[m].
        let mut c = [0f32; LEAVES_MAX_DEPTH];
        let mut deg = 0usize;
        if let Some(c0) = c.first_mut() {
            *c0 = 1.0;
        }
        for (j, ej) in path.iter().enumerate() {
            if j == i {
                continue;
            }
            let (a, b) = (ej.p, ej.o - ej.p);
            if let Some(top) = c.get(deg).copied()
                && let Some(next) = c.get_mut(deg + 1)
            {
                *next = top * b;
            }
            for k in (1..=deg).rev() {
                let lower = c.get(k - 1).copied().unwrap_or(0.0);
                if let Some(ck) = c.get_mut(k) {
                    *ck = *ck * a + lower * b;
                }
            }
            if let Some(c0) = c.first_mut() {
                *c0 *= a;
            }
            deg += 1;
        }
        let integral: f32 = c.iter().zip(INV).take(deg + 1).map(|(ck, inv)| ck * inv).sum();
        if let Some(p) = phi.get_mut(ei.feature as usize) {
            *p += sv * d * integral;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trees::shap::explain_classic;
    use crate::trees::{Link, Parts, Source, flags};

    /// A full binary tree of `depth` over `features` features, laid out depth-first (left child
    /// next), features, thresholds and covers from a small generator; repeats a feature on a
    /// path whenever the generator says so.
    struct Forest {
        feature: std::vec::Vec<u32>,
        value: std::vec::Vec<f32>,
        cover: std::vec::Vec<f32>,
        right: std::vec::Vec<u32>,
        flags: std::vec::Vec<u8>,
        starts: std::vec::Vec<u32>,
        groups: std::vec::Vec<u32>,
        depths: std::vec::Vec<u8>,
    }

    fn next(state: &mut u64) -> u32 {
        *state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (*state >> 33) as u32
    }

    fn grow(fo: &mut Forest, depth: usize, features: u32, cover: f32, s: &mut u64) {
        let me = fo.feature.len();
        if depth == 0 {
            fo.feature.push(0);
            fo.value.push((next(s) % 2001) as f32 / 1000.0 - 1.0);
            fo.cover.push(cover);
            fo.right.push(0);
            fo.flags.push(0);
            return;
        }
        fo.feature.push(next(s) % features);
        // Thresholds on a coarse grid, so test rows land on them.
        fo.value.push((next(s) % 9) as f32 * 0.25 - 1.0);
        fo.cover.push(cover);
        fo.right.push(0);
        fo.flags.push(if next(s).is_multiple_of(2) { flags::DEFAULT_LEFT } else { 0 });
        let share = (1 + next(s) % 9) as f32 / 10.0;
        grow(fo, depth - 1, features, cover * share, s);
        fo.right[me] = fo.feature.len() as u32;
        grow(fo, depth - 1, features, cover * (1.0 - share), s);
    }

    fn forest(trees: usize, max_depth: usize, features: u32, groups: u32, seed: u64) -> Forest {
        let mut fo = Forest {
            feature: std::vec![],
            value: std::vec![],
            cover: std::vec![],
            right: std::vec![],
            flags: std::vec![],
            starts: std::vec![],
            groups: std::vec![],
            depths: std::vec![],
        };
        let mut s = seed;
        for t in 0..trees {
            fo.starts.push(fo.feature.len() as u32);
            let depth = 1 + next(&mut s) as usize % max_depth;
            fo.groups.push(t as u32 % groups);
            fo.depths.push(depth as u8);
            grow(&mut fo, depth, features, 100.0, &mut s);
        }
        fo.starts.push(fo.feature.len() as u32);
        fo
    }

    #[test]
    fn matches_the_classic_algorithm_on_random_forests() {
        let (features, groups) = (5usize, 2usize);
        let base = [0.25f32, -0.5];
        let mut worst = 0f32;
        // Miri interprets every instruction: a few forests there, all of them natively.
        let (seeds, rows) = if cfg!(miri) { (2u64, 3) } else { (40, 20) };
        for seed in 0..seeds {
            let fo = forest(12, LEAVES_MAX_DEPTH, features as u32, groups as u32, seed);
            let model = Ensemble::new_checked(Parts {
                features,
                groups,
                source: Source::Xgboost,
                link: Link::Identity,
                base: &base,
                tree_scale: if seed.is_multiple_of(2) { 1.0 } else { 0.1 },
                tree_start: &fo.starts,
                tree_group: &fo.groups,
                tree_depth: &fo.depths,
                feature: &fo.feature,
                value: &fo.value,
                cover: &fo.cover,
                right: &fo.right,
                flags: &fo.flags,
                cat_nodes: &[],
                cat_bounds: &[0],
                cat_words: &[],
            })
            .unwrap();
            let mut s = seed ^ 0xabcd;
            for r in 0..rows {
                // Values on the threshold grid, off it, and missing.
                let x: std::vec::Vec<f32> = (0..features)
                    .map(|_| match next(&mut s) % 4 {
                        0 => f32::NAN,
                        1 => (next(&mut s) % 9) as f32 * 0.25 - 1.0,
                        _ => (next(&mut s) % 1000) as f32 / 400.0 - 1.25,
                    })
                    .collect();
                let n = groups * features;
                let (mut phi, mut b, mut p) =
                    (std::vec![0f32; n], std::vec![0f32; groups], std::vec![0f32; groups]);
                let (mut phi2, mut b2, mut p2) =
                    (std::vec![0f32; n], std::vec![0f32; groups], std::vec![0f32; groups]);
                let mut out = Attribution::new(groups, features, &mut phi, &mut b, &mut p).unwrap();
                explain_leaves(&model, &x, &mut out).unwrap();
                let mut want = Attribution::new(groups, features, &mut phi2, &mut b2, &mut p2).unwrap();
                explain_classic(&model, &x, &mut want).unwrap();
                let scale = want.phi(0).iter().chain(want.phi(1)).fold(1e-3f32, |a, v| a.max(v.abs()));
                for g in 0..groups {
                    for (a, w) in out.phi(g).iter().zip(want.phi(g)) {
                        let e = (a - w).abs() / scale;
                        worst = worst.max(e);
                        assert!(e < 1e-5, "seed {seed} row {r}: {a} vs {w}");
                    }
                    assert!((out.base()[g] - want.base()[g]).abs() < 1e-5, "seed {seed} base");
                    let sum: f32 = out.base()[g] + out.phi(g).iter().sum::<f32>();
                    assert!((sum - out.prediction()[g]).abs() < 1e-4, "seed {seed} row {r}: not additive");
                }
            }
        }
        std::println!("worst relative difference from the classic algorithm: {worst:.2e}");
    }

    #[test]
    fn deeper_trees_are_an_error() {
        let fo = forest(3, LEAVES_MAX_DEPTH + 1, 3, 1, 7);
        // Force one tree to the full depth.
        let mut s = 99u64;
        let mut deep = Forest { starts: std::vec![0], groups: std::vec![0], depths: std::vec![7], ..fo };
        deep.feature.clear();
        deep.value.clear();
        deep.cover.clear();
        deep.right.clear();
        deep.flags.clear();
        grow(&mut deep, LEAVES_MAX_DEPTH + 1, 3, 10.0, &mut s);
        deep.starts.push(deep.feature.len() as u32);
        let model = Ensemble::new_checked(Parts {
            features: 3,
            groups: 1,
            source: Source::Xgboost,
            link: Link::Identity,
            base: &[0.0],
            tree_scale: 1.0,
            tree_start: &deep.starts,
            tree_group: &deep.groups,
            tree_depth: &deep.depths,
            feature: &deep.feature,
            value: &deep.value,
            cover: &deep.cover,
            right: &deep.right,
            flags: &deep.flags,
            cat_nodes: &[],
            cat_bounds: &[0],
            cat_words: &[],
        })
        .unwrap();
        let (mut phi, mut b, mut p) = ([0f32; 3], [0f32], [0f32]);
        let mut out = Attribution::new(1, 3, &mut phi, &mut b, &mut p).unwrap();
        assert_eq!(
            explain_leaves(&model, &[0.0, 0.0, 0.0], &mut out),
            Err(TreeShapError::TooDeep { depth: 7, supported: LEAVES_MAX_DEPTH })
        );
    }

    #[test]
    fn documented_stack_use() {
        assert_eq!(core::mem::size_of::<[Frame; LEAVES_MAX_DEPTH + 1]>(), 588);
    }
}
