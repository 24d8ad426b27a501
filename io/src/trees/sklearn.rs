//! scikit-learn trees and forests, through the JSON `tools/export_sklearn.py` writes.
//!
//! The schema (documented in full in that script): `format: "embex-sklearn-trees"`,
//! `version: 1`, `n_features`, `n_outputs`, `link` (`identity` | `logistic` | `softmax`),
//! `base_score` (one margin per output), `tree_scale` (`1/n_trees` for forests, the learning
//! rate for gradient boosting) and `trees`, each with sklearn's `tree_` arrays:
//! `children_left`, `children_right` (-1 at leaves), `feature`, `threshold` (rule `x <= t`,
//! float64; rounded down to f32 so f32 inputs split as sklearn splits them),
//! `missing_go_to_left`, `value` (this tree's output group) and `weighted_n_node_samples`
//! (the cover), plus `group`.

use super::raw::{Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, Source};
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
struct File {
    format: String,
    version: u32,
    #[serde(default)]
    estimator: String,
    #[serde(default)]
    sklearn: String,
    n_features: usize,
    n_outputs: usize,
    link: String,
    base_score: Vec<f64>,
    tree_scale: f64,
    trees: Vec<Tree>,
}

#[derive(Debug, Deserialize)]
struct Tree {
    group: usize,
    children_left: Vec<i64>,
    children_right: Vec<i64>,
    feature: Vec<i64>,
    threshold: Vec<f64>,
    missing_go_to_left: Vec<u8>,
    value: Vec<f64>,
    weighted_n_node_samples: Vec<f64>,
}

/// Parses an exported scikit-learn model.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let f: File =
        serde_json::from_slice(bytes).map_err(|e| Error::file(path, format!("invalid JSON: {e}")))?;
    if f.format != "embex-sklearn-trees" || f.version != 1 {
        return Err(Error::file(
            path,
            format!("format '{}' version {}: expected embex-sklearn-trees 1", f.format, f.version),
        ));
    }
    let link = match f.link.as_str() {
        "identity" => Link::Identity,
        "logistic" => Link::Logistic,
        "softmax" => Link::Softmax,
        other => {
            return Err(Error::file(path, format!("link '{other}' is not identity, logistic or softmax")));
        }
    };
    let mut trees = Vec::with_capacity(f.trees.len());
    for (t, tr) in f.trees.iter().enumerate() {
        let n = tr.children_left.len();
        for (key, len) in [
            ("children_right", tr.children_right.len()),
            ("feature", tr.feature.len()),
            ("threshold", tr.threshold.len()),
            ("missing_go_to_left", tr.missing_go_to_left.len()),
            ("value", tr.value.len()),
            ("weighted_n_node_samples", tr.weighted_n_node_samples.len()),
        ] {
            if len != n {
                return Err(Error::file(
                    path,
                    format!("tree {t}: '{key}' has {len} entries, children_left has {n}"),
                ));
            }
        }
        let nodes = (0..n)
            .map(|i| RawNode {
                split: (tr.children_left[i] != -1).then(|| RawSplit {
                    feature: tr.feature[i],
                    threshold: tr.threshold[i],
                    left: tr.children_left[i],
                    right: tr.children_right[i],
                    default_left: tr.missing_go_to_left[i] != 0,
                    missing: 0,
                    categories: None,
                }),
                value: tr.value[i],
                cover: tr.weighted_n_node_samples[i],
            })
            .collect();
        trees.push(RawTree { group: tr.group, nodes });
    }
    Ok(RawModel {
        features: f.n_features,
        groups: f.n_outputs,
        source: Source::Sklearn,
        link,
        base: f.base_score,
        tree_scale: f.tree_scale,
        trees,
        feature_names: None,
        numbering: Numbering::Plain,
        description: format!("scikit-learn {} {}", f.sklearn, f.estimator),
    })
}
