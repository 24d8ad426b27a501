//! Classic path-dependent TreeSHAP (Lundberg et al. 2020, Algorithm 2; XGBoost's
//! `pred_contribs`), `O(leaves * D^2)` per tree, as the reference the fast walk is checked
//! against and for callers that want the textbook algorithm.
//!
//! The recursion of the paper is an explicit stack here: one frame per tree level and one
//! "unique path" per level in a triangular buffer (level `l` holds at most `l + 1` path
//! elements), as XGBoost lays it out. Two buffer sizes are monomorphized: trees of depth up to
//! 16 use 153 path elements (**4896 bytes**) and 17 frames (**1088 bytes**); up to
//! [`MAX_DEPTH`] = 32, 561 elements (**17 952 bytes**) and 33 frames (**2112 bytes**).

use super::{Attribution, TreeShapError};
use crate::slices::{proven, proven_mut};
use crate::trees::{Ensemble, MAX_DEPTH};

/// One element of a unique path: a feature, its cover (zero) and indicator (one) fractions, and
/// the permutation weight of the path's subsets of this size.
#[derive(Debug, Clone, Copy)]
struct Element {
    feature: u32,
    zero: f64,
    one: f64,
    weight: f64,
}

const EMPTY: Element = Element { feature: u32::MAX, zero: 0.0, one: 0.0, weight: 0.0 };

/// One level of the walk: the node, how far it got, the path length after unwinding a repeat
/// of the split feature, and the fractions that repeat carried.
#[derive(Debug, Clone, Copy)]
struct Level {
    node: usize,
    state: u8,
    depth: usize,
    incoming_zero: f64,
    incoming_one: f64,
    hot: usize,
    cold: usize,
    /// Product of the cover fractions from the root (for the tree's mean).
    cover: f64,
}

const LEVEL: Level =
    Level { node: 0, state: 0, depth: 0, incoming_zero: 1.0, incoming_one: 1.0, hot: 0, cold: 0, cover: 1.0 };

/// Offset of level `l`'s path in the triangular buffer.
const fn offset(l: usize) -> usize {
    l * (l + 1) / 2
}

fn extend(path: &mut [Element], depth: usize, zero: f64, one: f64, feature: u32) {
    if let Some(e) = path.get_mut(depth) {
        *e = Element { feature, zero, one, weight: if depth == 0 { 1.0 } else { 0.0 } };
    }
    let d1 = (depth + 1) as f64;
    for i in (0..depth).rev() {
        let wi = path.get(i).map_or(0.0, |e| e.weight);
        if let Some(next) = path.get_mut(i + 1) {
            next.weight += one * wi * (i + 1) as f64 / d1;
        }
        if let Some(e) = path.get_mut(i) {
            e.weight = zero * wi * (depth - i) as f64 / d1;
        }
    }
}

fn unwind(path: &mut [Element], depth: usize, index: usize) {
    let Some(&Element { one, zero, .. }) = path.get(index) else { return };
    let mut next_one = path.get(depth).map_or(0.0, |e| e.weight);
    let d1 = (depth + 1) as f64;
    for i in (0..depth).rev() {
        let Some(e) = path.get_mut(i) else { continue };
        if one != 0.0 {
            let tmp = e.weight;
            e.weight = next_one * d1 / ((i + 1) as f64 * one);
            next_one = tmp - e.weight * zero * (depth - i) as f64 / d1;
        } else {
            e.weight = e.weight * d1 / (zero * (depth - i) as f64);
        }
    }
    for i in index..depth {
        if let Some(&n) = path.get(i + 1)
            && let Some(e) = path.get_mut(i)
        {
            (e.feature, e.zero, e.one) = (n.feature, n.zero, n.one);
        }
    }
}

fn unwound_sum(path: &[Element], depth: usize, index: usize) -> f64 {
    let Some(&Element { one, zero, .. }) = path.get(index) else { return 0.0 };
    let mut next_one = path.get(depth).map_or(0.0, |e| e.weight);
    let d1 = (depth + 1) as f64;
    let mut total = 0.0;
    for i in (0..depth).rev() {
        let wi = path.get(i).map_or(0.0, |e| e.weight);
        if one != 0.0 {
            let tmp = next_one * d1 / ((i + 1) as f64 * one);
            total += tmp;
            next_one = wi - tmp * zero * (depth - i) as f64 / d1;
        } else if zero != 0.0 {
            total += wi / zero / ((depth - i) as f64 / d1);
        }
    }
    total
}

/// Path-dependent TreeSHAP of `x` by the classic algorithm; the same values as
/// [`super::TreeShap::explain`] (to rounding), slower on deep trees.
pub fn explain_classic(
    model: &Ensemble<'_>,
    x: &[f32],
    out: &mut Attribution<'_>,
) -> Result<(), TreeShapError> {
    let (f, g) = (model.features(), model.groups());
    out.check(g, f)?;
    let (phi, base, prediction) = out.parts();
    model.predict_margin(x, prediction)?;
    phi.fill(0.0);
    for (b, mb) in base.iter_mut().zip(model.parts().base) {
        *b = *mb;
    }
    let scale = f64::from(model.parts().tree_scale);
    for t in 0..model.trees() {
        let Some((start, _, group, depth)) = model.tree(t) else { continue };
        let Some(row) = crate::slices::rows_mut(phi, f).nth(group) else { continue };
        let mean = if depth <= 16 {
            tree::<{ offset(17) }, 17>(model, start, x, scale, row)
        } else {
            tree::<{ offset(MAX_DEPTH + 1) }, { MAX_DEPTH + 1 }>(model, start, x, scale, row)
        };
        if let Some(b) = base.get_mut(group) {
            *b += (scale * mean) as f32;
        }
    }
    Ok(())
}

/// One tree with a path buffer of `P` elements and `L` levels; returns the tree's mean.
fn tree<const P: usize, const L: usize>(
    m: &Ensemble<'_>,
    start: usize,
    x: &[f32],
    scale: f64,
    phi: &mut [f32],
) -> f64 {
    let mut paths = [EMPTY; P];
    let mut levels = [LEVEL; L];
    let mut mean = 0.0;
    // Enter the root: path of one dummy element.
    extend(proven_mut(&mut paths, ..1), 0, 1.0, 1.0, u32::MAX);
    if let Some(root) = levels.first_mut() {
        root.node = start;
    }
    let mut l = 0usize;
    while let Some(&lv) = levels.get(l) {
        let node = lv.node;
        let Some(right) = m.right(node) else {
            let v = f64::from(m.value(node));
            mean += v * lv.cover;
            // `paths` holds a path for each of the `L` levels, `l` is one.
            credit_leaf(proven(&paths, offset(l)..offset(l + 1)), lv.depth, v, scale, phi);
            if l == 0 {
                break;
            }
            l -= 1;
            continue;
        };
        let lv = if lv.state == 0 {
            let path = proven_mut(&mut paths, offset(l)..offset(l + 1));
            let entered = enter_split(m, x, lv, right, path);
            if let Some(cur) = levels.get_mut(l) {
                *cur = entered;
            }
            entered
        } else {
            lv
        };
        if lv.state == 3 {
            if l == 0 {
                break;
            }
            l -= 1;
            continue;
        }
        let hot_edge = lv.state == 1;
        let child = if hot_edge { lv.hot } else { lv.cold };
        let ratio = f64::from(m.cover(child)) / f64::from(m.cover(node));
        let (zero, one) = (ratio * lv.incoming_zero, if hot_edge { lv.incoming_one } else { 0.0 });
        if !push_edge(&mut paths, l, lv.depth, zero, one, m.feature(node) as u32) {
            return mean;
        }
        if let Some(cur) = levels.get_mut(l) {
            cur.state += 1;
        }
        if let Some(next) = levels.get_mut(l + 1) {
            *next = Level { node: child, state: 0, depth: lv.depth + 1, cover: lv.cover * ratio, ..LEVEL };
            l += 1;
        }
    }
    mean
}

/// At a leaf of value `v` with the unique `path` of `depth` features (after the dummy element
/// 0): adds `scale * w * (o - p) * v` to each one's attribution, `w` its unwound path weight.
#[inline(always)]
fn credit_leaf(path: &[Element], depth: usize, v: f64, scale: f64, phi: &mut [f32]) {
    for i in 1..=depth {
        let Some(e) = path.get(i) else { continue };
        let w = unwound_sum(path, depth, i);
        if let Some(p) = phi.get_mut(e.feature as usize) {
            *p += (scale * w * (e.one - e.zero) * v) as f32;
        }
    }
}

/// The first visit of split `lv.node` (right child `right`): unwinds an earlier edge of its
/// feature from the level's `path` (its fractions carry over to the new edge) and orders the
/// children hot (the one `x` takes), then cold.
#[inline(always)]
fn enter_split(m: &Ensemble<'_>, x: &[f32], lv: Level, right: usize, path: &mut [Element]) -> Level {
    let node = lv.node;
    let feature = m.feature(node) as u32;
    let left = node + 1;
    let (hot, cold) = if m.goes_left(node, x) { (left, right) } else { (right, left) };
    let mut depth = lv.depth;
    let (mut iz, mut io) = (1.0, 1.0);
    if let Some(k) = path.get(..=depth).and_then(|p| p.iter().position(|e| e.feature == feature)) {
        if let Some(e) = path.get(k) {
            (iz, io) = (e.zero, e.one);
        }
        unwind(path, depth, k);
        depth -= 1;
    }
    Level { node, state: 1, depth, incoming_zero: iz, incoming_one: io, hot, cold, cover: lv.cover }
}

/// Level `l + 1`'s path: a copy of level `l`'s (unwound, `depth` features), extended by the
/// edge of `feature` with fractions `zero` and `one`; false if the buffer is too small.
#[inline(always)]
fn push_edge(paths: &mut [Element], l: usize, depth: usize, zero: f64, one: f64, feature: u32) -> bool {
    let Some((head, tail)) = paths.split_at_mut_checked(offset(l + 1)) else { return false };
    // Level `l`'s path holds its `depth + 1` elements.
    let src = proven(head, offset(l)..offset(l) + depth + 1);
    let Some(dst) = tail.get_mut(..offset(l + 2) - offset(l + 1)) else { return false };
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s;
    }
    extend(dst, depth + 1, zero, one, feature);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_buffer_sizes() {
        assert_eq!(core::mem::size_of::<Element>(), 32);
        assert_eq!(offset(17) * 32, 4896);
        assert_eq!(offset(MAX_DEPTH + 1) * 32, 17_952);
        assert_eq!(17 * core::mem::size_of::<Level>(), 1088);
        assert_eq!(33 * core::mem::size_of::<Level>(), 2112);
    }
}
