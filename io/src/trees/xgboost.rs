//! XGBoost models: JSON (`Booster.save_model("m.json")`, format versions 1.x to 3.x) and
//! UBJSON (`save_model("m.ubj")`, the default binary format since 2.1, and `save_raw()`).
//!
//! The content decides the form ([`super::ubjson::is_ubjson`]); a UBJSON file is decoded into
//! the same JSON value tree ([`super::ubjson::decode`]) and read by the same code. XGBoost's
//! UBJSON holds split conditions, leaf values and hessians as float32, which reach the trees
//! exactly; the JSON form prints the same float32 values as decimals that parse back to them,
//! so both forms of one booster give bit-identical predictions and attributions.
//!
//! Read: `learner.learner_model_param` (`num_feature`, `num_class`, `base_score` as a number
//! string such as `"5E-1"` or a bracketed list such as `"[5E-1]"` / one value per class),
//! `learner.objective.name`, `learner.feature_names`, and the `gbtree` trees (`tree_info` gives
//! each tree's output group; `num_parallel_tree` forests are simply more trees per round). The
//! base score is stored in output space and converted to a margin by the objective's link:
//! `logit` for `binary:logistic`, `binary:logitraw`, `reg:logistic`, `log` for `count:poisson`,
//! `reg:gamma`, `reg:tweedie`, identity otherwise (multi-class intercepts are already margins).
//! Categorical splits (`split_type` 1) send the listed categories right. DART boosters are
//! rejected (their tree weights are not supported yet).

use super::raw::{CategoryBudget, Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, Source};
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;

fn get<'v>(v: &'v Value, key: &str, path: &Path, what: &str) -> Result<&'v Value> {
    v.get(key).ok_or_else(|| Error::file(path, format!("{what}: missing key '{key}'")))
}

fn num_of(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse().ok(),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    }
}

fn array<'v>(tree: &'v Value, key: &str, path: &Path, t: usize) -> Result<&'v Vec<Value>> {
    tree.get(key)
        .and_then(Value::as_array)
        .ok_or_else(|| Error::file(path, format!("tree {t}: missing or non-array '{key}'")))
}

fn numbers(tree: &Value, key: &str, path: &Path, t: usize) -> Result<Vec<f64>> {
    array(tree, key, path, t)?
        .iter()
        .enumerate()
        .map(|(i, v)| {
            num_of(v).ok_or_else(|| Error::file(path, format!("tree {t} node {i}: '{key}' is not a number")))
        })
        .collect()
}

/// Parses the base score string: `"5E-1"`, `"[5E-1]"` or `"[a,b,c]"`.
pub fn parse_base_score(s: &str) -> Option<Vec<f64>> {
    let inner = s.trim().trim_start_matches('[').trim_end_matches(']');
    inner.split(',').map(|p| p.trim().parse::<f64>().ok()).collect()
}

/// Parses an XGBoost model, JSON or UBJSON.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let root: Value = if super::ubjson::is_ubjson(bytes) {
        super::ubjson::decode(path, bytes)?
    } else {
        serde_json::from_slice(bytes).map_err(|e| Error::file(path, format!("invalid JSON: {e}")))?
    };
    let learner = get(&root, "learner", path, "XGBoost model")?;
    let param = get(learner, "learner_model_param", path, "learner")?;
    let (features, groups) = counts(path, param)?;
    let objective = learner
        .get("objective")
        .and_then(|o| o.get("name"))
        .and_then(Value::as_str)
        .ok_or_else(|| Error::file(path, "learner.objective.name is missing"))?
        .to_string();
    let (link, margin_of) = objective_link(path, &objective)?;
    let base = base_margins(path, param, groups, &objective, margin_of)?;
    let (trees_json, info) = booster_trees(path, learner)?;
    let mut trees = Vec::with_capacity(trees_json.len());
    let mut words = CategoryBudget::for_file(bytes.len());
    for (t, (tj, &group)) in trees_json.iter().zip(&info).enumerate() {
        check_tree_param(path, t, tj, group, groups, features)?;
        trees.push(parse_tree(path, t, tj, group as usize, &mut words)?);
    }
    Ok(RawModel {
        features,
        groups,
        source: Source::Xgboost,
        link,
        base,
        tree_scale: 1.0,
        trees,
        feature_names: feature_names(learner),
        numbering: Numbering::Plain,
        description: format!("xgboost {} {objective}", version(&root)),
    })
}

/// `(features, groups)` from `learner_model_param`: `num_feature` a count in `1..=1e7`,
/// `num_class` (0 means 1 group) within the limit, and a single target.
fn counts(path: &Path, param: &Value) -> Result<(usize, usize)> {
    let pnum = |key: &str| -> Result<f64> {
        num_of(get(param, key, path, "learner_model_param")?)
            .ok_or_else(|| Error::file(path, format!("learner_model_param.{key} is not a number")))
    };
    let features = pnum("num_feature")?;
    if !(1.0..=1e7).contains(&features) || features.fract() != 0.0 {
        return Err(Error::file(path, format!("num_feature {features} is not a positive count")));
    }
    let features = features as usize;
    let num_class = pnum("num_class")? as usize;
    if param.get("num_target").and_then(num_of).is_some_and(|n| n > 1.0) {
        return Err(Error::file(path, "multi-target models (num_target > 1) are not supported"));
    }
    let groups = num_class.max(1);
    super::raw::check_groups(path, "num_class", groups)?;
    Ok((features, groups))
}

/// Maps a value in an objective's output space to a margin.
type ToMargin = fn(f64) -> f64;

/// The objective's link and the map from its output space to margins (for the base score);
/// an objective not listed is rejected.
fn objective_link(path: &Path, objective: &str) -> Result<(Link, ToMargin)> {
    Ok(match objective {
        "binary:logistic" | "reg:logistic" => (Link::Logistic, |p| (p / (1.0 - p)).ln()),
        "binary:logitraw" => (Link::Identity, |p| (p / (1.0 - p)).ln()),
        "multi:softprob" | "multi:softmax" => (Link::Softmax, |m| m),
        "count:poisson" | "reg:gamma" | "reg:tweedie" => (Link::Exp, f64::ln),
        "reg:squarederror"
        | "reg:squaredlogerror"
        | "reg:pseudohubererror"
        | "reg:absoluteerror"
        | "reg:quantileerror"
        | "reg:linear"
        | "binary:hinge"
        | "rank:pairwise"
        | "rank:ndcg"
        | "rank:map" => (Link::Identity, |m| m),
        other => return Err(Error::file(path, format!("objective '{other}' is not supported"))),
    })
}

/// `base_score` as one finite margin per group (one value is repeated for every group); a
/// missing, malformed or mis-sized one is rejected.
fn base_margins(
    path: &Path,
    param: &Value,
    groups: usize,
    objective: &str,
    margin_of: ToMargin,
) -> Result<Vec<f64>> {
    // Every release writes base_score as a string; a bare JSON number is accepted too. A missing
    // one is an error: a silent default would shift every margin.
    let base_owned = match param.get("base_score") {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Number(n)) => n.to_string(),
        Some(other) => return Err(Error::file(path, format!("base_score is {other}, expected a number"))),
        None => return Err(Error::file(path, "learner_model_param has no base_score")),
    };
    let base_str = base_owned.as_str();
    let base_out = parse_base_score(base_str).ok_or_else(|| {
        Error::file(path, format!("base_score '{base_str}' is not a number or list of numbers"))
    })?;
    let base_out = match base_out.len() {
        1 => vec![base_out[0]; groups],
        n if n == groups => base_out,
        n => return Err(Error::file(path, format!("base_score has {n} values for {groups} outputs"))),
    };
    let base: Vec<f64> = base_out.iter().map(|&b| margin_of(b)).collect();
    if base.iter().any(|b| !b.is_finite()) {
        return Err(Error::file(
            path,
            format!("base_score '{base_str}' has no finite margin under {objective}"),
        ));
    }
    Ok(base)
}

/// The `gbtree` booster's trees and each one's output group from `tree_info` (all 0 without it;
/// -1 for an entry that is not a number); other boosters are rejected.
fn booster_trees<'v>(path: &Path, learner: &'v Value) -> Result<(&'v Vec<Value>, Vec<f64>)> {
    let booster = get(learner, "gradient_booster", path, "learner")?;
    let name = booster.get("name").and_then(Value::as_str).unwrap_or("gbtree");
    if name != "gbtree" {
        return Err(Error::file(path, format!("booster '{name}' is not supported (only gbtree)")));
    }
    let model = get(booster, "model", path, "gradient_booster")?;
    let trees_json = get(model, "trees", path, "model")?
        .as_array()
        .ok_or_else(|| Error::file(path, "model.trees is not an array"))?;
    let info: Vec<f64> = match model.get("tree_info").and_then(Value::as_array) {
        Some(a) => a.iter().map(|v| num_of(v).unwrap_or(-1.0)).collect(),
        None => vec![0.0; trees_json.len()],
    };
    if info.len() != trees_json.len() {
        return Err(Error::file(
            path,
            format!("tree_info has {} entries for {} trees", info.len(), trees_json.len()),
        ));
    }
    Ok((trees_json, info))
}

/// Checks tree `t` against the model: its group in `0..groups`, its `tree_param` (if any) of
/// the model's feature count and with scalar leaves.
fn check_tree_param(
    path: &Path,
    t: usize,
    tj: &Value,
    group: f64,
    groups: usize,
    features: usize,
) -> Result<()> {
    if !(group >= 0.0 && (group as usize) < groups) {
        return Err(Error::file(path, format!("tree {t}: tree_info group {group} out of range 0..{groups}")));
    }
    if let Some(nf) = tj.get("tree_param").and_then(|p| p.get("num_feature")).and_then(num_of)
        && nf as usize != features
    {
        return Err(Error::file(
            path,
            format!("tree {t}: num_feature {nf} differs from the model's {features}"),
        ));
    }
    if tj.get("tree_param").and_then(|p| p.get("size_leaf_vector")).and_then(num_of).is_some_and(|s| s > 1.0)
    {
        return Err(Error::file(path, format!("tree {t}: vector leaves are not supported")));
    }
    Ok(())
}

/// `learner.feature_names`, if a non-empty array (a non-string entry reads as "").
fn feature_names(learner: &Value) -> Option<Vec<String>> {
    learner
        .get("feature_names")
        .and_then(Value::as_array)
        .filter(|a| !a.is_empty())
        .map(|a| a.iter().map(|v| v.as_str().unwrap_or("").to_string()).collect())
}

/// The writer's version as `major.minor.patch`, or `?`.
fn version(root: &Value) -> String {
    root.get("version")
        .and_then(Value::as_array)
        .map(|v| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("."))
        .unwrap_or_else(|| "?".into())
}

/// Tree `t` (of output group `group`) as a raw tree, nodes numbered as in the file; its
/// category sets take their words from `words`.
fn parse_tree(
    path: &Path,
    t: usize,
    tj: &Value,
    group: usize,
    words: &mut CategoryBudget,
) -> Result<RawTree> {
    let arrays = TreeArrays::read(path, t, tj)?;
    let mut cats =
        if arrays.split_type.contains(&1.0) { category_sets(path, t, tj, words)? } else { HashMap::new() };
    let nodes = (0..arrays.left.len()).map(|i| arrays.node(i, &mut cats, path, t)).collect::<Result<_>>()?;
    Ok(RawTree { group, nodes })
}

/// A tree's per-node arrays, all as long as `left_children`.
struct TreeArrays {
    left: Vec<f64>,
    right: Vec<f64>,
    feat: Vec<f64>,
    cond: Vec<f64>,
    dleft: Vec<f64>,
    hess: Vec<f64>,
    /// 1 at a categorical split (all 0 without `split_type`).
    split_type: Vec<f64>,
}

impl TreeArrays {
    /// Reads the arrays; errors name the first missing, non-numeric or mis-sized one.
    fn read(path: &Path, t: usize, tj: &Value) -> Result<TreeArrays> {
        let left = numbers(tj, "left_children", path, t)?;
        let right = numbers(tj, "right_children", path, t)?;
        let feat = numbers(tj, "split_indices", path, t)?;
        let cond = numbers(tj, "split_conditions", path, t)?;
        let dleft = numbers(tj, "default_left", path, t)?;
        let hess = numbers(tj, "sum_hessian", path, t)?;
        let n = left.len();
        for (key, len) in [
            ("right_children", right.len()),
            ("split_indices", feat.len()),
            ("split_conditions", cond.len()),
            ("default_left", dleft.len()),
            ("sum_hessian", hess.len()),
        ] {
            if len != n {
                return Err(Error::file(
                    path,
                    format!("tree {t}: '{key}' has {len} entries, left_children has {n}"),
                ));
            }
        }
        let split_type = match tj.get("split_type") {
            Some(_) => numbers(tj, "split_type", path, t)?,
            None => vec![0.0; n],
        };
        if split_type.len() != n {
            return Err(Error::file(
                path,
                format!("tree {t}: 'split_type' has {} entries, expected {n}", split_type.len()),
            ));
        }
        Ok(TreeArrays { left, right, feat, cond, dleft, hess, split_type })
    }

    /// Node `i` as a raw node (a leaf where `left_children` is -1); a categorical split takes
    /// its set out of `cats`, and must have one.
    fn node(&self, i: usize, cats: &mut HashMap<usize, Vec<u32>>, path: &Path, t: usize) -> Result<RawNode> {
        let cover = self.hess[i];
        if self.left[i] == -1.0 {
            return Ok(RawNode { split: None, value: self.cond[i], cover });
        }
        let categories = if self.split_type[i] == 1.0 {
            Some(cats.remove(&i).ok_or_else(|| {
                Error::file(path, format!("tree {t} node {i}: categorical split without a category set"))
            })?)
        } else {
            None
        };
        Ok(RawNode {
            split: Some(RawSplit {
                feature: index(self.feat[i]),
                threshold: self.cond[i],
                left: index(self.left[i]),
                right: index(self.right[i]),
                default_left: self.dleft[i] != 0.0,
                missing: 0,
                categories,
            }),
            value: 0.0,
            cover,
        })
    }
}

/// The category bitset of each categorical split: `categories_nodes[i]` owns
/// `categories[categories_segments[i]..][..categories_sizes[i]]` (a node listed twice: the last);
/// the sets' words are taken from `budget`.
fn category_sets(
    path: &Path,
    t: usize,
    tj: &Value,
    budget: &mut CategoryBudget,
) -> Result<HashMap<usize, Vec<u32>>> {
    let nodes = numbers(tj, "categories_nodes", path, t)?;
    let segs = numbers(tj, "categories_segments", path, t)?;
    let sizes = numbers(tj, "categories_sizes", path, t)?;
    let values = numbers(tj, "categories", path, t)?;
    if segs.len() != nodes.len() || sizes.len() != nodes.len() {
        return Err(Error::file(path, format!("tree {t}: category arrays differ in length")));
    }
    let mut cats = HashMap::new();
    for ((&node, &seg), &size) in nodes.iter().zip(&segs).zip(&sizes) {
        let whole = |v: f64| v >= 0.0 && v.fract() == 0.0;
        let set = (whole(seg) && whole(size))
            .then(|| values.get(seg as usize..(seg as usize).saturating_add(size as usize)))
            .flatten()
            .ok_or_else(|| {
                Error::file(
                    path,
                    format!("tree {t} node {node}: category segment of {size} at {seg} out of range"),
                )
            })?;
        cats.insert(node as usize, bitset(set, node, path, t, budget)?);
    }
    Ok(cats)
}

/// The categories `set` of node `node` as bitset words (bit `c % 32` of word `c / 32`, as
/// many words as the largest needs, taken from `budget` before they are made); a category
/// outside `0..2^24` is rejected, as is a set beyond the budget.
fn bitset(set: &[f64], node: f64, path: &Path, t: usize, budget: &mut CategoryBudget) -> Result<Vec<u32>> {
    let mut words: Vec<u32> = Vec::new();
    for &c in set {
        if !(0.0..16_777_216.0).contains(&c) {
            return Err(Error::file(path, format!("tree {t} node {node}: category {c} out of range")));
        }
        let c = c as usize;
        if let Some(more) = (c / 32 + 1).checked_sub(words.len()).filter(|&m| m > 0) {
            budget.take(path, t, node, more)?;
        }
        if words.len() <= c / 32 {
            words.resize(c / 32 + 1, 0);
        }
        words[c / 32] |= 1 << (c % 32);
    }
    Ok(words)
}

/// A JSON number as an index (saturating; a fraction maps to `i64::MIN`, out of every range).
fn index(v: f64) -> i64 {
    if v.fract() == 0.0 { v as i64 } else { i64::MIN }
}

#[cfg(test)]
mod tests {
    use super::parse_base_score;

    #[test]
    fn base_score_forms_of_1x_to_3x() {
        assert_eq!(parse_base_score("5E-1"), Some(vec![0.5]));
        assert_eq!(parse_base_score("[5E-1]"), Some(vec![0.5]));
        assert_eq!(parse_base_score("[1E0,-2.5E-1,0E0]"), Some(vec![1.0, -0.25, 0.0]));
        assert_eq!(parse_base_score("[oops]"), None);
    }
}
