//! XGBoost JSON models (`Booster.save_model("m.json")`, format versions 1.x to 3.x).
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

use super::raw::{Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, Source};
use serde_json::Value;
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

/// Parses an XGBoost JSON model.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let root: Value =
        serde_json::from_slice(bytes).map_err(|e| Error::file(path, format!("invalid JSON: {e}")))?;
    let learner = get(&root, "learner", path, "XGBoost model")?;
    let param = get(learner, "learner_model_param", path, "learner")?;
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
    let objective = learner
        .get("objective")
        .and_then(|o| o.get("name"))
        .and_then(Value::as_str)
        .ok_or_else(|| Error::file(path, "learner.objective.name is missing"))?
        .to_string();
    let (link, margin_of): (Link, fn(f64) -> f64) = match objective.as_str() {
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
    };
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
    let mut trees = Vec::with_capacity(trees_json.len());
    for (t, (tj, &group)) in trees_json.iter().zip(&info).enumerate() {
        if !(group >= 0.0 && (group as usize) < groups) {
            return Err(Error::file(
                path,
                format!("tree {t}: tree_info group {group} out of range 0..{groups}"),
            ));
        }
        if let Some(nf) = tj.get("tree_param").and_then(|p| p.get("num_feature")).and_then(num_of)
            && nf as usize != features
        {
            return Err(Error::file(
                path,
                format!("tree {t}: num_feature {nf} differs from the model's {features}"),
            ));
        }
        if tj
            .get("tree_param")
            .and_then(|p| p.get("size_leaf_vector"))
            .and_then(num_of)
            .is_some_and(|s| s > 1.0)
        {
            return Err(Error::file(path, format!("tree {t}: vector leaves are not supported")));
        }
        trees.push(parse_tree(path, t, tj, group as usize)?);
    }
    let feature_names = learner
        .get("feature_names")
        .and_then(Value::as_array)
        .filter(|a| !a.is_empty())
        .map(|a| a.iter().map(|v| v.as_str().unwrap_or("").to_string()).collect());
    let version = root
        .get("version")
        .and_then(Value::as_array)
        .map(|v| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("."))
        .unwrap_or_else(|| "?".into());
    Ok(RawModel {
        features,
        groups,
        source: Source::Xgboost,
        link,
        base,
        tree_scale: 1.0,
        trees,
        feature_names,
        numbering: Numbering::Plain,
        description: format!("xgboost {version} {objective}"),
    })
}

fn parse_tree(path: &Path, t: usize, tj: &Value, group: usize) -> Result<RawTree> {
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
    // Category sets: categories_nodes[i] owns categories[segments[i] .. + sizes[i]].
    let mut cats: std::collections::HashMap<usize, Vec<u32>> = Default::default();
    if split_type.contains(&1.0) {
        let nodes = numbers(tj, "categories_nodes", path, t)?;
        let segs = numbers(tj, "categories_segments", path, t)?;
        let sizes = numbers(tj, "categories_sizes", path, t)?;
        let values = numbers(tj, "categories", path, t)?;
        if segs.len() != nodes.len() || sizes.len() != nodes.len() {
            return Err(Error::file(path, format!("tree {t}: category arrays differ in length")));
        }
        for ((&node, &seg), &size) in nodes.iter().zip(&segs).zip(&sizes) {
            let (lo, hi) = (seg as usize, seg as usize + size as usize);
            let set = values.get(lo..hi).ok_or_else(|| {
                Error::file(path, format!("tree {t} node {node}: category segment {lo}..{hi} out of range"))
            })?;
            let mut words: Vec<u32> = Vec::new();
            for &c in set {
                if !(0.0..16_777_216.0).contains(&c) {
                    return Err(Error::file(
                        path,
                        format!("tree {t} node {node}: category {c} out of range"),
                    ));
                }
                let c = c as usize;
                if words.len() <= c / 32 {
                    words.resize(c / 32 + 1, 0);
                }
                words[c / 32] |= 1 << (c % 32);
            }
            cats.insert(node as usize, words);
        }
    }
    let mut nodes = Vec::with_capacity(n);
    for i in 0..n {
        let cover = hess[i];
        if left[i] == -1.0 {
            nodes.push(RawNode { split: None, value: cond[i], cover });
            continue;
        }
        let categories = if split_type[i] == 1.0 {
            Some(cats.remove(&i).ok_or_else(|| {
                Error::file(path, format!("tree {t} node {i}: categorical split without a category set"))
            })?)
        } else {
            None
        };
        nodes.push(RawNode {
            split: Some(RawSplit {
                feature: index(feat[i]),
                threshold: cond[i],
                left: index(left[i]),
                right: index(right[i]),
                default_left: dleft[i] != 0.0,
                missing: 0,
                categories,
            }),
            value: 0.0,
            cover,
        });
    }
    Ok(RawTree { group, nodes })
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
