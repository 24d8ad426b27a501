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

use super::raw::{Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, Source, flags};
use std::collections::HashMap;
use std::path::Path;

fn key_values(block: &str) -> HashMap<&str, &str> {
    block.lines().filter_map(|l| l.split_once('=')).map(|(k, v)| (k.trim(), v.trim())).collect()
}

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
    let obj_name = objective.split_whitespace().next().unwrap_or("");
    if let Some(s) = objective.split_whitespace().find_map(|p| p.strip_prefix("sigmoid:"))
        && s.parse::<f64>().ok() != Some(1.0)
    {
        return Err(Error::file(path, format!("objective '{objective}': only sigmoid:1 is supported")));
    }
    let link = match obj_name {
        "binary" | "cross_entropy" | "xentropy" | "multiclassova" => Link::Logistic,
        "multiclass" | "softmax" => Link::Softmax,
        "poisson" | "gamma" | "tweedie" => Link::Exp,
        _ => Link::Identity,
    };
    let average = header.lines().any(|l| l.trim() == "average_output");
    let groups = per_iter.max(num_class).max(1);
    super::raw::check_groups(path, "num_class/num_tree_per_iteration", groups)?;
    let feature_names = h.get("feature_names").map(|s| s.split_whitespace().map(str::to_string).collect());

    let mut trees = Vec::new();
    for (t, block) in blocks.enumerate() {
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
        let shrinkage = 1.0; // already folded into leaf_value by LightGBM
        let leaf_value: Vec<f64> = list(&kv, "leaf_value", leaves, path, t)?;
        if leaves == 1 {
            let count = list::<f64>(&kv, "leaf_count", 1, path, t).map(|c| c[0]).unwrap_or(0.0);
            trees.push(RawTree {
                group,
                nodes: vec![RawNode { split: None, value: leaf_value[0], cover: count }],
            });
            continue;
        }
        let splits = leaves - 1;
        let feature: Vec<i64> = list(&kv, "split_feature", splits, path, t)?;
        let threshold: Vec<f64> = list(&kv, "threshold", splits, path, t)?;
        let decision: Vec<u8> = list(&kv, "decision_type", splits, path, t)?;
        let left: Vec<i64> = list(&kv, "left_child", splits, path, t)?;
        let right: Vec<i64> = list(&kv, "right_child", splits, path, t)?;
        let leaf_count: Vec<f64> = list(&kv, "leaf_count", leaves, path, t)?;
        let internal_count: Vec<f64> = list(&kv, "internal_count", splits, path, t)?;
        let num_cat: usize = kv.get("num_cat").and_then(|s| s.parse().ok()).unwrap_or(0);
        let (cat_bounds, cat_words): (Vec<usize>, Vec<u32>) = if num_cat > 0 {
            let b: Vec<usize> = list(&kv, "cat_boundaries", num_cat.saturating_add(1), path, t)?;
            let n_words = b.last().copied().unwrap_or(0);
            (b, list(&kv, "cat_threshold", n_words, path, t)?)
        } else {
            (vec![0], vec![])
        };
        // File children: >= 0 a split, < 0 the leaf ~c. Ours: splits first, then leaves.
        // Saturating: an absurd leaf index stays absurd (and is rejected) rather than wrapping.
        let child = |c: i64| if c >= 0 { c } else { (splits as i64).saturating_add(!c) };
        let mut nodes = Vec::with_capacity(splits + leaves);
        for i in 0..splits {
            let d = decision[i];
            let categorical = d & 1 != 0;
            let missing = match (d >> 2) & 3 {
                0 => flags::MISSING_NONE,
                1 => flags::MISSING_ZERO,
                _ => 0,
            };
            let categories = if categorical {
                let idx = threshold[i];
                let k = idx as usize;
                if idx.fract() != 0.0 || idx < 0.0 || k + 1 >= cat_bounds.len() {
                    return Err(Error::file(
                        path,
                        format!("tree {t} node {i}: category set {idx} out of range"),
                    ));
                }
                let (lo, hi) = (cat_bounds[k], cat_bounds[k + 1]);
                let words = cat_words.get(lo..hi).ok_or_else(|| {
                    Error::file(path, format!("tree {t} node {i}: cat_boundaries {lo}..{hi} out of range"))
                })?;
                Some(words.to_vec())
            } else {
                None
            };
            nodes.push(RawNode {
                split: Some(RawSplit {
                    feature: feature[i],
                    threshold: threshold[i],
                    left: child(left[i]),
                    right: child(right[i]),
                    // LightGBM sends NaN right at categorical splits whatever the flag says.
                    default_left: d & 2 != 0 && !categorical,
                    missing: if categorical { 0 } else { missing },
                    categories,
                }),
                value: 0.0,
                cover: internal_count[i],
            });
        }
        for (v, c) in leaf_value.iter().zip(&leaf_count) {
            nodes.push(RawNode { split: None, value: v * shrinkage, cover: *c });
        }
        trees.push(RawTree { group, nodes });
    }
    if trees.is_empty() {
        return Err(Error::file(path, "no trees"));
    }
    let iterations = trees.len().div_ceil(per_iter);
    Ok(RawModel {
        features,
        groups,
        source: Source::Lightgbm,
        link,
        base: vec![0.0; groups],
        tree_scale: if average { 1.0 / iterations as f64 } else { 1.0 },
        trees,
        feature_names,
        numbering: Numbering::Lightgbm,
        description: format!("lightgbm {objective}"),
    })
}
