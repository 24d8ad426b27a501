//! LightGBM text models (`Booster.save_model("m.txt")`, format v2 to v4).
//!
//! Read from the header: `max_feature_idx`, `num_class`, `num_tree_per_iteration`, `objective`
//! (its link), `feature_names`, and `average_output` (random forest mode: the mean of the
//! iterations). Each `Tree=` block gives the splits (`split_feature`, `threshold`,
//! `decision_type` bits: categorical, default left, missing type None/Zero/NaN), the children
//! (`~leaf` for leaves), `leaf_value`, and the counts TreeSHAP weighs paths by
//! (`internal_count`, `leaf_count`, as LightGBM's own `pred_contrib` does). Categorical splits
//! carry a bitset (`cat_boundaries`, `cat_threshold`); in the set goes left, NaN and negative
//! values go right. Trees with linear leaves are rejected. In messages, splits are `node N` and
//! leaves `leaf N`, as in the file.

use super::raw::{CategoryBudget, Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, Source, flags};
use std::collections::HashMap;
use std::path::Path;

/// The `key=value` lines of a block, trimmed (a repeated key: the last one).
fn key_values(block: &str) -> HashMap<&str, &str> {
    block.lines().filter_map(|l| l.split_once('=')).map(|(k, v)| (k.trim(), v.trim())).collect()
}

/// Tree `t`'s `key` as `len` whitespace-separated numbers; errors name the key and the entry.
fn list<T: std::str::FromStr>(
    kv: &HashMap<&str, &str>,
    key: &str,
    len: usize,
    path: &Path,
    t: usize,
) -> Result<Vec<T>> {
    let s = kv.get(key).ok_or_else(|| Error::file(path, format!("tree {t}: missing '{key}'")))?;
    let v: Vec<T> = s
        .split_whitespace()
        .enumerate()
        .map(|(i, x)| {
            x.parse().map_err(|_| {
                Error::file(path, format!("tree {t}: '{key}' entry {i} ('{x}') is not a number"))
            })
        })
        .collect::<Result<_>>()?;
    if v.len() != len {
        return Err(Error::file(path, format!("tree {t}: '{key}' has {} entries, expected {len}", v.len())));
    }
    Ok(v)
}

/// Parses a LightGBM text model.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let (header, blocks) = sections(path, bytes)?;
    let header = Header::parse(path, header)?;
    // A set is copied into every split that names it: the copies together may not outgrow the file.
    let mut words = CategoryBudget::for_file(bytes.len());
    let trees = blocks
        .enumerate()
        .map(|(t, block)| parse_tree(path, t, block, header.per_iter, &mut words))
        .collect::<Result<Vec<_>>>()?;
    if trees.is_empty() {
        return Err(Error::file(path, "no trees"));
    }
    Ok(header.into_model(trees))
}

/// The header and the `Tree=` blocks of the text; rejects non-UTF-8 bytes, a missing `tree`
/// header line and a missing `end of trees` line, in that order.
fn sections<'a>(path: &Path, bytes: &'a [u8]) -> Result<(&'a str, impl Iterator<Item = &'a str> + use<'a>)> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::file(path, "not a UTF-8 text model"))?;
    let trees_part = text.split("end of trees").next().unwrap_or("");
    let mut blocks = trees_part.split("\nTree=");
    let header = blocks.next().unwrap_or("");
    if !header.trim_start().starts_with("tree") {
        return Err(Error::file(path, "not a LightGBM text model (expected a 'tree' header line)"));
    }
    if !text.contains("end of trees") {
        return Err(Error::file(path, "truncated: no 'end of trees' line"));
    }
    Ok((header, blocks))
}

/// What the header says about the whole model.
struct Header<'a> {
    /// `max_feature_idx + 1`.
    features: usize,
    /// Trees per iteration (at least 1): tree `t` belongs to group `t % per_iter`.
    per_iter: usize,
    /// Output groups: the larger of `num_class` and `per_iter`, at least 1.
    groups: usize,
    /// The `objective` line as written (`regression` when absent).
    objective: &'a str,
    /// The objective's link.
    link: Link,
    /// Random forest mode: the output is the mean of the iterations.
    average: bool,
    /// `feature_names`, if present.
    feature_names: Option<Vec<String>>,
}

impl<'a> Header<'a> {
    /// Reads the counts, objective and feature names; errors name the header key.
    fn parse(path: &Path, header: &'a str) -> Result<Header<'a>> {
        let h = key_values(header);
        let hnum = |key: &str| -> Result<usize> {
            h.get(key)
                .ok_or_else(|| Error::file(path, format!("header: missing '{key}'")))?
                .parse()
                .map_err(|_| Error::file(path, format!("header: '{key}' is not a count")))
        };
        let features = hnum("max_feature_idx")?
            .checked_add(1)
            .ok_or_else(|| Error::file(path, "header: 'max_feature_idx' is too large"))?;
        let num_class = hnum("num_class")?;
        let per_iter = hnum("num_tree_per_iteration")?.max(1);
        let objective = h.get("objective").copied().unwrap_or("regression");
        let link = objective_link(path, objective)?;
        let average = header.lines().any(|l| l.trim() == "average_output");
        let groups = per_iter.max(num_class).max(1);
        super::raw::check_groups(path, "num_class/num_tree_per_iteration", groups)?;
        let feature_names =
            h.get("feature_names").map(|s| s.split_whitespace().map(str::to_string).collect());
        Ok(Header { features, per_iter, groups, objective, link, average, feature_names })
    }

    /// The model of these trees (in random forest mode scaled by one over the iterations).
    fn into_model(self, trees: Vec<RawTree>) -> RawModel {
        let iterations = trees.len().div_ceil(self.per_iter);
        RawModel {
            features: self.features,
            groups: self.groups,
            source: Source::Lightgbm,
            link: self.link,
            base: vec![0.0; self.groups],
            tree_scale: if self.average { 1.0 / iterations as f64 } else { 1.0 },
            trees,
            feature_names: self.feature_names,
            numbering: Numbering::Lightgbm,
            description: format!("lightgbm {}", self.objective),
        }
    }
}

/// The link of an objective line such as `binary sigmoid:1` (by its first word; identity for
/// the unknown); a sigmoid other than 1 is rejected.
fn objective_link(path: &Path, objective: &str) -> Result<Link> {
    if let Some(s) = objective.split_whitespace().find_map(|p| p.strip_prefix("sigmoid:"))
        && s.parse::<f64>().ok() != Some(1.0)
    {
        return Err(Error::file(path, format!("objective '{objective}': only sigmoid:1 is supported")));
    }
    Ok(match objective.split_whitespace().next().unwrap_or("") {
        "binary" | "cross_entropy" | "xentropy" | "multiclassova" => Link::Logistic,
        "multiclass" | "softmax" => Link::Softmax,
        "poisson" | "gamma" | "tweedie" => Link::Exp,
        _ => Link::Identity,
    })
}

/// Block `t` (output group `t % per_iter`) as a raw tree: the splits `0..leaves - 1`, then the
/// leaves, in the file's order; a linear tree is rejected.
fn parse_tree(
    path: &Path,
    t: usize,
    block: &str,
    per_iter: usize,
    words: &mut CategoryBudget,
) -> Result<RawTree> {
    let kv = key_values(block);
    let leaves: usize = kv
        .get("num_leaves")
        .and_then(|s| s.parse().ok())
        .filter(|&n| n >= 1)
        .ok_or_else(|| Error::file(path, format!("tree {t}: missing or bad 'num_leaves'")))?;
    if kv.get("is_linear").is_some_and(|v| *v != "0") {
        return Err(Error::file(path, format!("tree {t}: linear trees are not supported")));
    }
    let group = t % per_iter;
    // Shrinkage is already folded into leaf_value by LightGBM.
    let leaf_value: Vec<f64> = list(&kv, "leaf_value", leaves, path, t)?;
    if leaves == 1 {
        let count = list::<f64>(&kv, "leaf_count", 1, path, t).map(|c| c[0]).unwrap_or(0.0);
        return Ok(RawTree {
            group,
            nodes: vec![RawNode { split: None, value: leaf_value[0], cover: count }],
        });
    }
    let arrays = TreeArrays::read(&kv, leaves, path, t)?;
    let sets = CategorySets::read(&kv, path, t)?;
    let mut nodes = Vec::with_capacity(arrays.splits + leaves);
    for i in 0..arrays.splits {
        nodes.push(arrays.split_node(&sets, i, path, t, words)?);
    }
    for (v, c) in leaf_value.iter().zip(&arrays.leaf_count) {
        nodes.push(RawNode { split: None, value: *v, cover: *c });
    }
    Ok(RawTree { group, nodes })
}

/// The per-split and per-leaf arrays of a tree with at least one split, each of its length.
struct TreeArrays {
    splits: usize,
    feature: Vec<i64>,
    threshold: Vec<f64>,
    decision: Vec<u8>,
    left: Vec<i64>,
    right: Vec<i64>,
    leaf_count: Vec<f64>,
    internal_count: Vec<f64>,
}

impl TreeArrays {
    /// Reads the arrays of a tree of `leaves` leaves; errors name the first missing, non-numeric
    /// or mis-sized one, in the order of the file.
    fn read(kv: &HashMap<&str, &str>, leaves: usize, path: &Path, t: usize) -> Result<TreeArrays> {
        let splits = leaves - 1;
        Ok(TreeArrays {
            splits,
            feature: list(kv, "split_feature", splits, path, t)?,
            threshold: list(kv, "threshold", splits, path, t)?,
            decision: list(kv, "decision_type", splits, path, t)?,
            left: list(kv, "left_child", splits, path, t)?,
            right: list(kv, "right_child", splits, path, t)?,
            leaf_count: list(kv, "leaf_count", leaves, path, t)?,
            internal_count: list(kv, "internal_count", splits, path, t)?,
        })
    }

    /// Child `c` in our numbering: a split `c >= 0` stays, the leaf `~c` follows the splits.
    /// Saturating: an absurd leaf index stays absurd (and is rejected) rather than wrapping.
    fn child(&self, c: i64) -> i64 {
        if c >= 0 { c } else { (self.splits as i64).saturating_add(!c) }
    }

    /// Split `i` (`i < splits`) as a raw node: `decision_type` bit 0 categorical, bit 1 default
    /// left, bits 2-3 the missing type; a categorical split's set must exist.
    fn split_node(
        &self,
        sets: &CategorySets,
        i: usize,
        path: &Path,
        t: usize,
        words: &mut CategoryBudget,
    ) -> Result<RawNode> {
        let d = self.decision[i];
        let categorical = d & 1 != 0;
        let missing = match (d >> 2) & 3 {
            0 => flags::MISSING_NONE,
            1 => flags::MISSING_ZERO,
            _ => 0,
        };
        let categories =
            if categorical { Some(sets.get(self.threshold[i], path, t, i, words)?) } else { None };
        Ok(RawNode {
            split: Some(RawSplit {
                feature: self.feature[i],
                threshold: self.threshold[i],
                left: self.child(self.left[i]),
                right: self.child(self.right[i]),
                // LightGBM sends NaN right at categorical splits whatever the flag says.
                default_left: d & 2 != 0 && !categorical,
                missing: if categorical { 0 } else { missing },
                categories,
            }),
            value: 0.0,
            cover: self.internal_count[i],
        })
    }
}

/// A tree's category bitsets: set `k` is `words[bounds[k]..bounds[k + 1]]`.
struct CategorySets {
    bounds: Vec<usize>,
    words: Vec<u32>,
}

impl CategorySets {
    /// Reads `cat_boundaries` (`num_cat + 1` entries) and `cat_threshold` (as many words as the
    /// last boundary says); none without `num_cat`.
    fn read(kv: &HashMap<&str, &str>, path: &Path, t: usize) -> Result<CategorySets> {
        let num_cat: usize = kv.get("num_cat").and_then(|s| s.parse().ok()).unwrap_or(0);
        if num_cat == 0 {
            return Ok(CategorySets { bounds: vec![0], words: vec![] });
        }
        let bounds: Vec<usize> = list(kv, "cat_boundaries", num_cat.saturating_add(1), path, t)?;
        let n_words = bounds.last().copied().unwrap_or(0);
        Ok(CategorySets { words: list(kv, "cat_threshold", n_words, path, t)?, bounds })
    }

    /// The words of set `idx` (a categorical split's threshold), for split `i` of tree `t`,
    /// taken from the model's `budget`; an index that is not a whole set number, or bounds
    /// outside the words, is rejected.
    fn get(
        &self,
        idx: f64,
        path: &Path,
        t: usize,
        i: usize,
        budget: &mut CategoryBudget,
    ) -> Result<Vec<u32>> {
        let k = idx as usize;
        if idx.fract() != 0.0 || idx < 0.0 || k >= self.bounds.len().saturating_sub(1) {
            return Err(Error::file(path, format!("tree {t} node {i}: category set {idx} out of range")));
        }
        let (lo, hi) = (self.bounds[k], self.bounds[k + 1]);
        let words = self.words.get(lo..hi).ok_or_else(|| {
            Error::file(path, format!("tree {t} node {i}: cat_boundaries {lo}..{hi} out of range"))
        })?;
        budget.take(path, t, i, words.len())?;
        Ok(words.to_vec())
    }
}
