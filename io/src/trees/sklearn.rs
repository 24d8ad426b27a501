//! scikit-learn trees, forests, gradient boosting and HistGradientBoosting, through the JSON
//! `tools/export_sklearn.py` writes.
//!
//! The schema (documented in full in that script): `format: "embex-sklearn-trees"`,
//! `version` (1 or 2), `n_features`, `n_outputs`, `link` (`identity` | `logistic` | `softmax`,
//! and in version 2 also `exp`), `base_score` (one margin per output), `tree_scale`
//! (`1/n_trees` for forests, the learning rate for gradient boosting, 1 for
//! HistGradientBoosting, whose leaves are already shrunk) and `trees`, each with sklearn's
//! `tree_` arrays: `children_left`, `children_right` (-1 at leaves), `feature`, `threshold`
//! (rule `x <= t`, float64; rounded down to f32 so f32 inputs split as sklearn splits them),
//! `missing_go_to_left`, `value` (this tree's output group) and `weighted_n_node_samples`
//! (the cover), plus `group`.
//!
//! Version 2 (written for HistGradientBoosting; version 1 files read as before) adds `input`:
//! `"float32"` when the library casts its input to f32 before comparing (trees, forests,
//! gradient boosting: [`Source::Sklearn`]) or `"float64"` when it compares f64 input
//! (HistGradientBoosting: [`Source::SklearnHist`], whose inputs go on the host's grid,
//! [`super::grid`], as LightGBM's do). The version changes so that a reader of version 1 refuses
//! such a file instead of rounding its inputs to nearest. Its trees may carry `is_categorical`
//! (one 0/1 per node); a categorical split is rejected, naming the tree, node and feature.
//!
//! ```
//! let json = br#"{"format":"embex-sklearn-trees","version":2,"input":"float64",
//!   "estimator":"HistGradientBoostingRegressor","n_features":1,"n_outputs":1,
//!   "link":"identity","base_score":[0.5],"tree_scale":1.0,"trees":[{"group":0,
//!   "children_left":[1,-1,-1],"children_right":[2,-1,-1],"feature":[0,-2,-2],
//!   "threshold":[0.1,0.0,0.0],"missing_go_to_left":[1,0,0],"value":[0.0,-1.0,1.0],
//!   "weighted_n_node_samples":[4.0,2.0,2.0],"is_categorical":[0,0,0]}]}"#;
//! let path = std::path::Path::new("hgb.json");
//! let raw = embex_io::trees::sklearn::parse(path, json)?;
//! assert_eq!(raw.source, embex_core::trees::Source::SklearnHist);
//! let model = embex_io::trees::TreeModel::build(path, &raw)?;
//! // 0.1 + one f64 step goes right in sklearn; the grid gives an f32 that does too.
//! let grid = embex_io::trees::grid::InputGrid::new(&model);
//! let x = grid.snap(0, 0.1f64.next_up()).value;
//! let mut margin = [0.0];
//! model.view()?.predict_margin(&[x], &mut margin).unwrap();
//! assert_eq!(margin, [1.5]);
//! # Ok::<(), embex_io::Error>(())
//! ```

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
    /// Version 2: `float32` or `float64`, how the library compares inputs.
    #[serde(default)]
    input: Option<String>,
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
    /// Version 2 (HistGradientBoosting): 1 at categorical splits.
    #[serde(default)]
    is_categorical: Option<Vec<u8>>,
}

/// Parses an exported scikit-learn model.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let f: File =
        serde_json::from_slice(bytes).map_err(|e| Error::file(path, format!("invalid JSON: {e}")))?;
    if f.format != "embex-sklearn-trees" || !(1..=2).contains(&f.version) {
        return Err(Error::file(
            path,
            format!("format '{}' version {}: expected embex-sklearn-trees 1 or 2", f.format, f.version),
        ));
    }
    let source = match (f.version, f.input.as_deref()) {
        (1, None) | (2, Some("float32")) => Source::Sklearn,
        (2, Some("float64")) => Source::SklearnHist,
        (1, Some(_)) => return Err(Error::file(path, "'input' is a version 2 key, the file says version 1")),
        (_, None) => return Err(Error::file(path, "version 2 needs 'input' (float32 or float64)")),
        (_, Some(other)) => {
            return Err(Error::file(path, format!("input '{other}' is not float32 or float64")));
        }
    };
    let link = match (f.link.as_str(), f.version) {
        ("identity", _) => Link::Identity,
        ("logistic", _) => Link::Logistic,
        ("softmax", _) => Link::Softmax,
        ("exp", 2) => Link::Exp,
        (other, 1) => {
            return Err(Error::file(path, format!("link '{other}' is not identity, logistic or softmax")));
        }
        (other, _) => {
            return Err(Error::file(
                path,
                format!("link '{other}' is not identity, logistic, softmax or exp"),
            ));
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
            ("is_categorical", tr.is_categorical.as_ref().map_or(n, Vec::len)),
        ] {
            if len != n {
                return Err(Error::file(
                    path,
                    format!("tree {t}: '{key}' has {len} entries, children_left has {n}"),
                ));
            }
        }
        if f.version == 1 && tr.is_categorical.is_some() {
            return Err(Error::file(path, format!("tree {t}: 'is_categorical' is a version 2 key")));
        }
        let categorical = tr.is_categorical.as_deref().unwrap_or(&[]);
        if let Some(i) =
            (0..n).find(|&i| tr.children_left[i] != -1 && categorical.get(i).is_some_and(|&c| c != 0))
        {
            return Err(Error::file(
                path,
                format!(
                    "tree {t} node {i}: categorical split on feature {}: HistGradientBoosting categorical features are not supported (encode the feature as numbers, or leave it out of categorical_features)",
                    tr.feature[i]
                ),
            ));
        }
        let nodes = (0..n)
            .map(|i| RawNode {
                split: (tr.children_left[i] != -1).then(|| RawSplit {
                    feature: tr.feature[i],
                    // The schema writes +inf as DBL_MAX (JSON has no infinity).
                    threshold: if tr.threshold[i] == f64::MAX { f64::INFINITY } else { tr.threshold[i] },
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
        source,
        link,
        base: f.base_score,
        tree_scale: f.tree_scale,
        trees,
        feature_names: None,
        numbering: Numbering::Plain,
        description: format!("scikit-learn {} {}", f.sklearn, f.estimator),
    })
}
