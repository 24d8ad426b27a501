//! Path-dependent TreeSHAP interaction values: what XGBoost's `pred_interactions`, LightGBM's
//! and `shap.TreeExplainer.shap_interaction_values` compute.
//!
//! The interaction of `i` and `j` (`i != j`) is half the change of `i`'s Shapley value when `j`
//! is switched from absent to present, the Shapley interaction index shap defines; the diagonal
//! holds what is left of `i`'s own value, `phi_ii = phi_i - sum_{j != i} phi_ij`, so each row of
//! the matrix sums to the SHAP value and the whole matrix to `margin - base`.
//!
//! With the path notation of [`super`] (a leaf of value `v`, distinct features `j` on its path
//! with cover fraction `p_j` and indicator `o_j`), switching `j` on or off turns its factor
//! `p_j + (o_j - p_j) t` into `o_j` or `p_j` and drops it from the players, so a leaf adds
//!
//! `phi_ij += v / 2 * (o_i - p_i) (o_j - p_j) * integral_0^1 prod_{k != i, j} (p_k + (o_k - p_k) t) dt`
//!
//! to both `phi_ij` and `phi_ji`, and `phi_i` as in the SHAP values. Both integrands are
//! polynomials of degree below the path length `d`, integrated exactly by the Gauss-Legendre rule
//! of `ceil(d / 2)` points. The products that leave out one or two factors are taken from prefix
//! and suffix products (no division, so zero covers are exact too): a leaf costs `O(Q d^2)`,
//! where the libraries run the whole SHAP walk twice per feature.
//!
//! The walk is depth first with an explicit stack (one pending node per level and the path's
//! edges); a leaf's sums are kept for the deepest path the build allows
//! ([`super::SUPPORTED_DEPTH`]), its square in f64 for the pairs: a call takes about 11 KiB of
//! stack (8 KiB of it the pair table) whatever the model; in a `small-trees` build (depth 6) the
//! pair table is 288 bytes, and the triage firmware's whole stack stays under 5 KiB. Sums are in f64 per leaf and f32 in `phi`, in a fixed order,
//! so every target computes the same bits.

use super::SUPPORTED_DEPTH as DEPTH;
use super::{TreeShap, TreeShapError};
use crate::shap::ShapError;
use crate::slices::{proven, proven_mut};
use crate::trees::Ensemble;

/// One edge of the current path: its split feature, cover fraction and whether `x` follows it.
#[derive(Debug, Clone, Copy)]
struct Edge {
    feature: u32,
    ratio: f64,
    hot: bool,
}

/// A node still to visit: its depth and the edge into it.
#[derive(Debug, Clone, Copy)]
struct Pending {
    node: u32,
    depth: u8,
    edge: Edge,
}

const NO_EDGE: Edge = Edge { feature: u32::MAX, ratio: 1.0, hot: true };

impl TreeShap {
    /// Path-dependent interaction values of `x` for every output group: `phi` receives
    /// `groups x features x features` (row-major, symmetric; row `i` sums to `i`'s SHAP value),
    /// `base` the `groups` base values and `prediction` the `groups` margins, as
    /// [`TreeShap::explain`] gives them. NaN in `x` is a missing value.
    ///
    /// ```
    /// use embex_core::trees::{flags, shap::TreeShap, Ensemble, Link, Parts, Source};
    /// // x0 < 0.5 ? (x1 < 0.5 ? 0 : 4) : 0, every cover split evenly: x0 and x1 interact.
    /// let model = Ensemble::new_checked(Parts {
    ///     features: 2, groups: 1, source: Source::Xgboost, link: Link::Identity,
    ///     base: &[0.0], tree_scale: 1.0,
    ///     tree_start: &[0, 5], tree_group: &[0], tree_depth: &[2],
    ///     feature: &[0, 1, 0, 0, 0], value: &[0.5, 0.5, 0.0, 4.0, 0.0],
    ///     cover: &[4.0, 2.0, 1.0, 1.0, 2.0], right: &[4, 3, 0, 0, 0],
    ///     flags: &[0; 5], cat_nodes: &[], cat_bounds: &[0], cat_words: &[],
    /// })?;
    /// let (mut phi, mut base, mut pred) = ([0.0; 4], [0.0], [0.0]);
    /// TreeShap::new().interactions(&model, &[0.0, 1.0], &mut phi, &mut base, &mut pred)?;
    /// assert_eq!((base, pred), ([1.0], [4.0]));
    /// // SHAP values 1.5 each; switching x1 on moves x0's value from 1 to 2: half of it shared.
    /// assert_eq!(phi, [1.0, 0.5, 0.5, 1.0]);
    /// # Ok::<(), Box<dyn core::error::Error>>(())
    /// ```
    pub fn interactions(
        &self,
        model: &Ensemble<'_>,
        x: &[f32],
        phi: &mut [f32],
        base: &mut [f32],
        prediction: &mut [f32],
    ) -> Result<(), TreeShapError> {
        self.ready(model)?;
        let (f, g) = (model.features(), model.groups());
        let cells = f.saturating_mul(f).saturating_mul(g);
        if phi.len() != cells {
            return Err(ShapError::OutputLength { expected: cells, found: phi.len() }.into());
        }
        for buf in [&*base, &*prediction] {
            if buf.len() != g {
                return Err(ShapError::OutputLength { expected: g, found: buf.len() }.into());
            }
        }
        model.predict_margin(x, prediction)?;
        phi.fill(0.0);
        for (b, mb) in base.iter_mut().zip(model.parts().base) {
            *b = *mb;
        }
        let scale = f64::from(model.parts().tree_scale);
        for t in 0..model.trees() {
            let Some((start, _, group, _)) = model.tree(t) else { continue };
            let Some(matrix) = phi.get_mut(group * f * f..(group + 1) * f * f) else { continue };
            let mean = self.interaction_tree(model, start, x, scale, matrix);
            if let Some(b) = base.get_mut(group) {
                *b += (scale * mean) as f32;
            }
        }
        Ok(())
    }

    /// Adds one tree's interactions (times `scale`) to `matrix` (`features x features`);
    /// returns the tree's cover-weighted mean.
    fn interaction_tree(
        &self,
        m: &Ensemble<'_>,
        start: usize,
        x: &[f32],
        scale: f64,
        matrix: &mut [f32],
    ) -> f64 {
        let mut stack = [Pending { node: 0, depth: 0, edge: NO_EDGE }; DEPTH + 2];
        let mut path = [NO_EDGE; DEPTH];
        let mut top = 0usize;
        if let Some(root) = stack.first_mut() {
            root.node = start as u32;
            top = 1;
        }
        let mut mean = 0.0;
        while let Some(cur) = top.checked_sub(1) {
            let Some(&p) = stack.get(cur) else { break };
            top = cur;
            let depth = usize::from(p.depth);
            if let Some(slot) = depth.checked_sub(1).and_then(|d| path.get_mut(d)) {
                *slot = p.edge;
            }
            let node = p.node as usize;
            let Some(right) = m.right(node) else {
                let edges = proven(&path, ..depth);
                let v = f64::from(m.value(node));
                mean += v * edges.iter().map(|e| e.ratio).product::<f64>();
                self.credit_pairs(edges, scale * v, matrix, m.features());
                continue;
            };
            let hot_left = m.goes_left(node, x);
            let feature = m.feature(node) as u32;
            let parent = f64::from(m.cover(node));
            // `ready` proved the depth at most DEPTH, so both children have slots.
            for (child, hot) in [(right, !hot_left), (node + 1, hot_left)] {
                if let Some(s) = stack.get_mut(top) {
                    let ratio = f64::from(m.cover(child)) / parent;
                    *s = Pending {
                        node: child as u32,
                        depth: p.depth + 1,
                        edge: Edge { feature, ratio, hot },
                    };
                    top += 1;
                }
            }
        }
        mean
    }

    /// Credits a leaf (value times scale: `sv`) reached by `edges` to the features of its path.
    fn credit_pairs(&self, edges: &[Edge], sv: f64, matrix: &mut [f32], f: usize) {
        // The distinct features of the path: (feature, p, o).
        let mut uniq = [(0u32, 1.0f64, 1.0f64); DEPTH];
        let mut d = 0usize;
        for e in edges {
            let o = if e.hot { 1.0 } else { 0.0 };
            match proven(&uniq, ..d).iter().position(|u| u.0 == e.feature) {
                Some(k) => {
                    if let Some(u) = uniq.get_mut(k) {
                        u.1 *= e.ratio;
                        u.2 *= o;
                    }
                }
                None => {
                    if let Some(u) = uniq.get_mut(d) {
                        *u = (e.feature, e.ratio, o);
                        d += 1;
                    }
                }
            }
        }
        if d == 0 {
            return;
        }
        let uniq = proven(&uniq, ..d);
        // `ceil(d / 2)` points integrate the degree `d - 1` of the main effect exactly.
        let q = d.div_ceil(2);
        let (Some(nodes), Some(weights)) = (self.nodes.get(q - 1), self.weights.get(q - 1)) else { return };
        // Per distinct feature: its SHAP integral; per pair (i < j): the pair's integral.
        let mut single = [0.0f64; DEPTH];
        let mut pair = [[0.0f64; DEPTH]; DEPTH];
        for (&t, &w) in nodes.iter().zip(weights).take(q) {
            let mut fac = [0.0f64; DEPTH];
            for (fk, u) in fac.iter_mut().zip(uniq) {
                *fk = u.1 + (u.2 - u.1) * t;
            }
            let fac = proven(&fac, ..d);
            // pre[k] = prod_{l < k} f_l, suf[k] = prod_{l > k} f_l.
            let (mut pre, mut suf) = ([1.0f64; DEPTH], [1.0f64; DEPTH]);
            let mut acc = 1.0;
            for (p, &fk) in pre.iter_mut().zip(fac) {
                *p = acc;
                acc *= fk;
            }
            acc = 1.0;
            // Both reversed on their own (a reversed zip keeps an unreachable branch the
            // device's release link check refuses).
            for (s, &fk) in proven_mut(&mut suf, ..d).iter_mut().rev().zip(fac.iter().rev()) {
                *s = acc;
                acc *= fk;
            }
            let rows = pre.iter().zip(&suf).zip(single.iter_mut()).zip(pair.iter_mut()).take(d);
            for (i, (((&pi, &si), s), row)) in rows.enumerate() {
                *s += w * pi * si;
                // prod_{k != i, j} = pre[i] * (prod over i < k < j) * suf[j], for j > i.
                let mut mid = w * pi;
                for ((pij, &sj), &fj) in row.iter_mut().zip(&suf).zip(fac).skip(i + 1) {
                    *pij += mid * sj;
                    mid *= fj;
                }
            }
        }
        for (i, ui) in uniq.iter().enumerate() {
            let di = ui.2 - ui.1;
            let fi = ui.0 as usize;
            let main = sv * di * single.get(i).copied().unwrap_or(0.0);
            add(matrix, fi * f + fi, main);
            for (j, uj) in uniq.iter().enumerate().skip(i + 1) {
                let fj = uj.0 as usize;
                let c = 0.5
                    * sv
                    * di
                    * (uj.2 - uj.1)
                    * pair.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0);
                add(matrix, fi * f + fj, c);
                add(matrix, fj * f + fi, c);
                add(matrix, fi * f + fi, -c);
                add(matrix, fj * f + fj, -c);
            }
        }
    }
}

/// `matrix[at] += v` (in f32, as the attributions are kept).
#[inline(always)]
fn add(matrix: &mut [f32], at: usize, v: f64) {
    if let Some(c) = matrix.get_mut(at) {
        *c += v as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shap::Attribution;
    use crate::trees::{Link, Parts, Source, flags};

    /// A depth-3 tree over 3 features with a repeated feature on one path, and a second tree
    /// in the same group: rows sum to the SHAP values, the matrix is symmetric.
    #[test]
    fn rows_sum_to_shap_values() {
        // Layout: depth first, left child next.
        let feature = [0, 1, 0, 0, 0, 2, 0, 0, 1, 0, 0, /* tree 2 */ 2, 0, 0];
        let value = [0.5, 0.3, -0.2, 1.0, 2.0, 0.7, 3.0, -1.0, 0.4, 0.5, -2.0, 0.1, 0.25, -0.75];
        let cover = [10.0, 6.0, 4.0, 1.0, 3.0, 2.0, 1.0, 1.0, 4.0, 1.0, 3.0, 10.0, 7.0, 3.0];
        let right = [8, 5, 4, 0, 0, 7, 0, 0, 10, 0, 0, 13, 0, 0];
        let model = Ensemble::new_checked(Parts {
            features: 3,
            groups: 1,
            source: Source::Xgboost,
            link: Link::Identity,
            base: &[0.5],
            tree_scale: 1.0,
            tree_start: &[0, 11, 14],
            tree_group: &[0, 0],
            tree_depth: &[3, 1],
            feature: &feature,
            value: &value,
            cover: &cover,
            right: &right,
            flags: &[flags::DEFAULT_LEFT; 14],
            cat_nodes: &[],
            cat_bounds: &[0],
            cat_words: &[],
        })
        .unwrap();
        let shap = TreeShap::new();
        for x in [[0.0f32, 0.0, 0.0], [0.4, 0.9, 0.1], [0.9, 0.0, 0.5], [f32::NAN, 0.35, 0.0]] {
            let (mut phi, mut base, mut pred) = ([0.0; 3], [0.0], [0.0]);
            let mut out = Attribution::new(1, 3, &mut phi, &mut base, &mut pred).unwrap();
            shap.explain(&model, &x, &mut out).unwrap();
            let (mut m, mut b2, mut p2) = ([0.0f32; 9], [0.0], [0.0]);
            shap.interactions(&model, &x, &mut m, &mut b2, &mut p2).unwrap();
            assert_eq!((b2, p2), (base, pred));
            for i in 0..3 {
                let row: f32 = m[i * 3..i * 3 + 3].iter().sum();
                assert!((row - phi[i]).abs() < 1e-6, "{x:?} row {i}: {row} vs {}", phi[i]);
                for j in 0..3 {
                    assert_eq!(m[i * 3 + j], m[j * 3 + i]);
                }
            }
        }
    }

    #[test]
    fn wrong_buffers_are_errors() {
        let model = Ensemble::new_checked(Parts {
            features: 2,
            groups: 1,
            source: Source::Xgboost,
            link: Link::Identity,
            base: &[0.0],
            tree_scale: 1.0,
            tree_start: &[0, 3],
            tree_group: &[0],
            tree_depth: &[1],
            feature: &[0, 0, 0],
            value: &[0.5, -1.0, 2.0],
            cover: &[4.0, 1.0, 3.0],
            right: &[2, 0, 0],
            flags: &[0; 3],
            cat_nodes: &[],
            cat_bounds: &[0],
            cat_words: &[],
        })
        .unwrap();
        let (mut m, mut b, mut p) = ([0.0f32; 3], [0.0], [0.0]);
        let e = TreeShap::new().interactions(&model, &[0.0, 0.0], &mut m, &mut b, &mut p);
        assert_eq!(e, Err(TreeShapError::Output(ShapError::OutputLength { expected: 4, found: 3 })));
    }
}
