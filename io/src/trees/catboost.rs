//! CatBoost JSON models (`model.save_model("m.json", format="json")`, CatBoost 1.x).
//!
//! Read: `features_info.float_features` (each one's `feature_index`, the input column
//! `flat_feature_index`, `nan_value_treatment` and `feature_id`), `oblivious_trees` (each with
//! `splits`, `leaf_values` and `leaf_weights`), `scale_and_bias` (the factor on every leaf value
//! and one bias per output) and `model_info.params.loss_function.type` for the link: `Logloss`
//! and `CrossEntropy` logistic, `MultiClass` softmax, `MultiClassOneVsAll` logistic per class,
//! `Poisson` and `Tweedie` exp, the regression losses (`RMSE`, `MAE`, `Quantile`, ...) identity.
//!
//! An oblivious tree of depth `D` applies all its splits to every input (`x > border` at split
//! `i` sets bit `i` of the leaf index). It is expanded here into an ordinary binary tree with
//! the file's last split at the root and split 0 just above the leaves, the order CatBoost's
//! own TreeSHAP walks (the order leaves predictions alone but changes path-dependent
//! attributions). Leaf `k`'s value for output `g` is `leaf_values[k * outputs + g]`; a node's
//! cover is the sum of its leaves' `leaf_weights`. A
//! subtree of zero weight (no training row reached it) is one leaf of cover 0: CatBoost's
//! TreeSHAP skips such subtrees, and its leaves are all 0 (a file where they differ is
//! rejected, as no cover could weigh them).
//!
//! CatBoost casts inputs and borders to f32 and sends `x > border` right, so `x <= border` goes
//! left: [`Source::Sklearn`]'s rule, exact for every f32 input with the border rounded to the f32
//! CatBoost reads from the file. Missing values follow `nan_value_treatment`: `AsFalse`
//! (training with `nan_mode` Min) and `AsIs` (no NaN in training; `NaN > border` is false) send
//! NaN left at every split, `AsTrue` (`nan_mode` Max) right.
//!
//! Rejected, each with one line naming it: categorical, text and embedding features (and any
//! split that is not a `FloatFeature`), non-symmetric trees (`grow_policy` Depthwise or
//! Lossguide, saved under `trees`), loss functions not listed above.
//!
//! ```
//! use embex_io::trees::{self, TreeFormat};
//! # let dir = std::env::temp_dir().join(format!("embex-io-cb-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! # let path = dir.join("stump.json");
//! // One split, x0 > 0.5 (NaN: AsTrue, right); margin = 0.5 + 2 * leaf.
//! std::fs::write(&path, r#"{"features_info":{"float_features":[{"borders":[0.5],
//!     "feature_index":0,"flat_feature_index":0,"nan_value_treatment":"AsTrue"}]},
//!   "model_info":{"params":{"loss_function":{"type":"Logloss"}}},
//!   "oblivious_trees":[{"leaf_values":[-1,1],"leaf_weights":[3,5],
//!     "splits":[{"border":0.5,"float_feature_index":0,"split_type":"FloatFeature"}]}],
//!   "scale_and_bias":[2,[0.5]]}"#).unwrap();
//! let model = trees::load(&path, None)?;
//! assert_eq!(trees::detect(&path, &std::fs::read(&path).unwrap())?, TreeFormat::Catboost);
//! let ensemble = model.view()?;
//! let mut margin = [0.0];
//! ensemble.predict_margin(&[0.5], &mut margin).unwrap();
//! assert_eq!(margin, [-1.5]);
//! ensemble.predict_margin(&[f32::NAN], &mut margin).unwrap();
//! assert_eq!(margin, [2.5]);
//! # Ok::<(), embex_io::Error>(())
//! ```

use super::raw::{Numbering, RawModel, RawNode, RawSplit, RawTree};
use crate::error::{Error, Result};
use embex_core::trees::{Link, MAX_DEPTH, MAX_FEATURES, Source};
use serde::Deserialize;
use serde::de::IgnoredAny;
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Deserialize)]
struct File {
    features_info: FeaturesInfo,
    oblivious_trees: Option<Vec<Tree>>,
    /// Non-symmetric trees (Depthwise, Lossguide) are saved under this key instead.
    trees: Option<IgnoredAny>,
    scale_and_bias: Option<(f64, Vec<f64>)>,
    #[serde(default)]
    model_info: Value,
}

#[derive(Debug, Deserialize)]
struct FeaturesInfo {
    #[serde(default)]
    float_features: Vec<FloatFeature>,
    #[serde(default)]
    categorical_features: Vec<IgnoredAny>,
    #[serde(default)]
    text_features: Vec<IgnoredAny>,
    #[serde(default)]
    embedding_features: Vec<IgnoredAny>,
}

#[derive(Debug, Deserialize)]
struct FloatFeature {
    feature_index: i64,
    flat_feature_index: i64,
    #[serde(default)]
    nan_value_treatment: Option<String>,
    #[serde(default)]
    feature_id: Option<String>,
}

#[derive(Debug, Deserialize)]
struct Tree {
    /// Kept up to one past [`MAX_DEPTH`] (the rest counted, not held): `{}` is a split of 56
    /// bytes in three bytes of JSON, and a deeper tree is refused anyway.
    splits: Capped<Split, { MAX_DEPTH + 1 }>,
    leaf_values: Vec<f64>,
    leaf_weights: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
struct Split {
    split_type: Option<String>,
    float_feature_index: Option<i64>,
    border: Option<f64>,
}

/// A JSON array of which the first `N` elements are kept and the rest only counted (read and
/// dropped as they come), so that its length can be reported without holding it.
#[derive(Debug)]
struct Capped<T, const N: usize> {
    items: Vec<T>,
    len: usize,
}

impl<T, const N: usize> Capped<T, N> {
    fn len(&self) -> usize {
        self.len
    }

    /// The elements kept (all of them when `len() <= N`).
    fn iter(&self) -> std::slice::Iter<'_, T> {
        self.items.iter()
    }
}

impl<'de, T: Deserialize<'de>, const N: usize> Deserialize<'de> for Capped<T, N> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit<T, const N: usize>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const N: usize> serde::de::Visitor<'de> for Visit<T, N> {
            type Value = Capped<T, N>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an array")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut items = Vec::new();
                while items.len() < N {
                    match seq.next_element()? {
                        Some(x) => items.push(x),
                        None => return Ok(Capped { len: items.len(), items }),
                    }
                }
                let mut len = items.len();
                while seq.next_element::<IgnoredAny>()?.is_some() {
                    len += 1;
                }
                Ok(Capped { items, len })
            }
        }
        d.deserialize_seq(Visit(std::marker::PhantomData))
    }
}

/// What a split needs to know about its float feature.
#[derive(Debug, Clone, Copy)]
struct Column {
    /// The input column (`flat_feature_index`).
    flat: usize,
    /// NaN goes left (`AsIs`, `AsFalse`).
    nan_left: bool,
}

/// Parses a CatBoost JSON model.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<RawModel> {
    let f: File =
        serde_json::from_slice(bytes).map_err(|e| Error::file(path, format!("invalid JSON: {e}")))?;
    if f.trees.is_some() && f.oblivious_trees.is_none() {
        let policy = f.model_info.pointer("/params/tree_learner_options/grow_policy").and_then(Value::as_str);
        return Err(Error::file(
            path,
            format!(
                "non-symmetric trees (grow_policy {}) are not supported; only SymmetricTree",
                policy.unwrap_or("Depthwise or Lossguide")
            ),
        ));
    }
    let info = &f.features_info;
    for (what, n) in [
        ("categorical", info.categorical_features.len()),
        ("text", info.text_features.len()),
        ("embedding", info.embedding_features.len()),
    ] {
        if n > 0 {
            return Err(Error::file(
                path,
                format!("{n} {what} feature(s): only float features are supported"),
            ));
        }
    }
    let trees_json = f.oblivious_trees.as_ref().ok_or_else(|| Error::file(path, "no 'oblivious_trees'"))?;
    let (columns, features) = float_columns(path, &info.float_features)?;
    let (scale, bias) = f.scale_and_bias.clone().unwrap_or((1.0, vec![0.0]));
    let groups = bias.len();
    if groups == 0 {
        return Err(Error::file(path, "scale_and_bias has no bias (no outputs)"));
    }
    super::raw::check_groups(path, "scale_and_bias outputs", groups)?;
    let loss = f
        .model_info
        .pointer("/params/loss_function/type")
        .and_then(Value::as_str)
        .ok_or_else(|| Error::file(path, "model_info.params.loss_function.type is missing"))?;
    let link = loss_link(path, loss, groups)?;
    let mut trees = Vec::with_capacity(trees_json.len() * groups);
    for (t, tree) in trees_json.iter().enumerate() {
        let shape = Shape::read(path, t, tree, groups, &columns)?;
        for g in 0..groups {
            trees.push(shape.expand(path, t, tree, g)?);
        }
    }
    Ok(RawModel {
        features,
        groups,
        source: Source::Sklearn,
        link,
        base: bias,
        tree_scale: scale,
        trees,
        feature_names: feature_names(&info.float_features, features),
        numbering: Numbering::Plain,
        description: format!("catboost {} {loss}", version(&f.model_info)),
    })
}

/// Each float feature's column and NaN direction by `feature_index`, and the input width (the
/// largest `flat_feature_index` plus one); an index out of range or an unknown NaN treatment is
/// rejected.
fn float_columns(path: &Path, floats: &[FloatFeature]) -> Result<(HashMap<i64, Column>, usize)> {
    let mut columns = HashMap::with_capacity(floats.len());
    let mut features = 0;
    for ff in floats {
        let flat =
            usize::try_from(ff.flat_feature_index).ok().filter(|&i| i < MAX_FEATURES).ok_or_else(|| {
                Error::file(
                    path,
                    format!(
                        "float feature {}: flat_feature_index {} out of range",
                        ff.feature_index, ff.flat_feature_index
                    ),
                )
            })?;
        let nan_left = match ff.nan_value_treatment.as_deref().unwrap_or("AsIs") {
            "AsIs" | "AsFalse" => true,
            "AsTrue" => false,
            other => {
                return Err(Error::file(
                    path,
                    format!(
                        "float feature {}: nan_value_treatment '{other}' is not AsIs, AsFalse or AsTrue",
                        ff.feature_index
                    ),
                ));
            }
        };
        if columns.insert(ff.feature_index, Column { flat, nan_left }).is_some() {
            return Err(Error::file(path, format!("float feature {} is listed twice", ff.feature_index)));
        }
        features = features.max(flat + 1);
    }
    if features == 0 {
        return Err(Error::file(path, "features_info lists no float features"));
    }
    Ok((columns, features))
}

/// The link of CatBoost loss `loss`; more than one output is only for the multi-class losses,
/// and a loss not listed is rejected.
fn loss_link(path: &Path, loss: &str, groups: usize) -> Result<Link> {
    let link = match loss {
        "Logloss" | "CrossEntropy" | "MultiClassOneVsAll" => Link::Logistic,
        "MultiClass" => Link::Softmax,
        "Poisson" | "Tweedie" => Link::Exp,
        "RMSE" | "MAE" | "Quantile" | "Expectile" | "MAPE" | "Huber" | "Lq" | "LogCosh"
        | "LogLinQuantile" | "SMAPE" => Link::Identity,
        other => return Err(Error::file(path, format!("loss function '{other}' is not supported"))),
    };
    if groups != 1 && !matches!(loss, "MultiClass" | "MultiClassOneVsAll") {
        return Err(Error::file(path, format!("loss {loss} with {groups} outputs, expected 1")));
    }
    Ok(link)
}

/// Feature names from `feature_id`, by input column, if every float feature has one.
fn feature_names(floats: &[FloatFeature], features: usize) -> Option<Vec<String>> {
    if floats.len() != features || floats.iter().any(|f| f.feature_id.as_deref().unwrap_or("").is_empty()) {
        return None;
    }
    let mut names = vec![String::new(); features];
    for ff in floats {
        let slot = usize::try_from(ff.flat_feature_index).ok().and_then(|i| names.get_mut(i))?;
        slot.clone_from(ff.feature_id.as_ref()?);
    }
    Some(names)
}

/// The writer's version from `catboost_version_info` (`Branch: tags/v1.2.10`), or `?`.
fn version(model_info: &Value) -> String {
    model_info
        .get("catboost_version_info")
        .and_then(Value::as_str)
        .and_then(|s| s.split("tags/v").nth(1))
        .and_then(|s| s.split_whitespace().next())
        .unwrap_or("?")
        .to_string()
}

/// An oblivious tree's checked splits, root first, and its subtree weights.
struct Shape {
    /// Per level from the root: the split's input column, its border as the f32 CatBoost
    /// compares with, and whether NaN goes left. Level `d` is split `D - 1 - d` of the file.
    levels: Vec<(usize, f64, bool)>,
    /// `weights[d][p]`: the weight of the node of level `d` whose leaves are those whose top `d`
    /// bits are `p` (level `D` holds `leaf_weights`).
    weights: Vec<Vec<f64>>,
    /// Outputs per leaf.
    groups: usize,
}

impl Shape {
    /// Checks tree `t`: its depth within [`MAX_DEPTH`] (before anything is sized by `2^depth`),
    /// every split a float split of a known feature with a finite f32 border, `leaf_values`
    /// of `2^depth * groups` entries and `leaf_weights` of `2^depth`.
    fn read(
        path: &Path,
        t: usize,
        tree: &Tree,
        groups: usize,
        columns: &HashMap<i64, Column>,
    ) -> Result<Shape> {
        let depth = tree.splits.len();
        if depth > MAX_DEPTH {
            return Err(Error::file(
                path,
                format!("tree {t}: depth {depth} exceeds the limit of {MAX_DEPTH}"),
            ));
        }
        let mut levels = Vec::with_capacity(depth);
        for (i, s) in tree.splits.iter().enumerate().rev() {
            let kind = s.split_type.as_deref().unwrap_or("FloatFeature");
            if kind != "FloatFeature" {
                return Err(Error::file(
                    path,
                    format!("tree {t} split {i}: split type {kind} is not supported"),
                ));
            }
            let (Some(index), Some(border)) = (s.float_feature_index, s.border) else {
                return Err(Error::file(
                    path,
                    format!("tree {t} split {i}: missing float_feature_index or border"),
                ));
            };
            let col = columns.get(&index).ok_or_else(|| {
                Error::file(
                    path,
                    format!("tree {t} split {i}: float_feature_index {index} is not a float feature"),
                )
            })?;
            // CatBoost reads the border into an f32 (to nearest).
            let b32 = border as f32;
            if !b32.is_finite() {
                return Err(Error::file(
                    path,
                    format!("tree {t} split {i}: border {border} is not a finite f32"),
                ));
            }
            levels.push((col.flat, f64::from(b32), col.nan_left));
        }
        let leaves = 1usize << depth;
        let want = leaves.saturating_mul(groups);
        if tree.leaf_values.len() != want {
            return Err(Error::file(
                path,
                format!(
                    "tree {t}: leaf_values has {} entries, expected {want} (2^{depth} leaves x {groups} outputs)",
                    tree.leaf_values.len()
                ),
            ));
        }
        let leaf_weights = tree
            .leaf_weights
            .as_ref()
            .ok_or_else(|| Error::file(path, format!("tree {t}: no leaf_weights (TreeSHAP's covers)")))?;
        if leaf_weights.len() != leaves {
            return Err(Error::file(
                path,
                format!("tree {t}: leaf_weights has {} entries, expected {leaves}", leaf_weights.len()),
            ));
        }
        // Level d - 1 sums the pairs of level d (leaves 2p and 2p + 1 differ in bit 0, the
        // file's split 0, which is the deepest level).
        let mut weights = vec![leaf_weights.clone()];
        for _ in 0..depth {
            let below = weights.last().map_or(&[][..], Vec::as_slice);
            let level = below.chunks_exact(2).map(|pair| pair[0] + pair[1]).collect();
            weights.push(level);
        }
        weights.reverse();
        Ok(Shape { levels, weights, groups })
    }

    /// Tree `t`'s output `g` as a binary tree (nodes numbered depth first, the root 0): the
    /// node of level `d` splits on `levels[d]` (the file's split `D - 1 - d`) and its right
    /// child sets leaf bit `D - 1 - d`; a zero-weight subtree is a leaf (its values must agree).
    fn expand(&self, path: &Path, t: usize, tree: &Tree, g: usize) -> Result<RawTree> {
        let depth = self.levels.len();
        let value = |leaf: usize| tree.leaf_values[leaf * self.groups + g];
        let mut nodes = vec![RawNode { split: None, value: 0.0, cover: 0.0 }];
        // (node id, level, leaf bits so far: the top `level` bits)
        let mut stack = vec![(0usize, 0usize, 0usize)];
        while let Some((id, d, q)) = stack.pop() {
            let below = depth - d;
            let cover = self.weights[d][q >> below];
            if below == 0 || cover == 0.0 {
                // The leaves below are q..q + 2^below; with no weight they must agree.
                let v = value(q);
                if (q..q + (1usize << below)).any(|leaf| value(leaf) != v) {
                    return Err(Error::file(
                        path,
                        format!(
                            "tree {t}: leaves {q}..{} have no weight and differ in value",
                            q + (1 << below)
                        ),
                    ));
                }
                nodes[id] = RawNode { split: None, value: v, cover };
                continue;
            }
            let (flat, border, nan_left) = self.levels[d];
            let left = nodes.len();
            nodes.push(RawNode { split: None, value: 0.0, cover: 0.0 });
            nodes.push(RawNode { split: None, value: 0.0, cover: 0.0 });
            nodes[id] = RawNode {
                split: Some(RawSplit {
                    feature: flat as i64,
                    threshold: border,
                    left: left as i64,
                    right: left as i64 + 1,
                    default_left: nan_left,
                    missing: 0,
                    categories: None,
                }),
                value: 0.0,
                cover,
            };
            stack.push((left + 1, d + 1, q | 1 << (below - 1)));
            stack.push((left, d + 1, q));
        }
        Ok(RawTree { group: g, nodes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A depth-2 tree over features 0 and 1 (split 0 on x0 > 0.5, split 1 on x1 > 1.5): leaf
    /// `k` has value `k` and weight 1, except leaf 3 (x0 > 0.5 and x1 > 1.5).
    fn model(weights: &str, values: &str, nan: &str) -> String {
        format!(
            r#"{{"features_info":{{"float_features":[
                {{"borders":[0.5],"feature_index":0,"flat_feature_index":0,"nan_value_treatment":"{nan}"}},
                {{"borders":[1.5],"feature_index":1,"flat_feature_index":1,"nan_value_treatment":"AsIs"}}]}},
              "model_info":{{"params":{{"loss_function":{{"type":"RMSE"}}}}}},
              "oblivious_trees":[{{"leaf_values":{values},"leaf_weights":{weights},"splits":[
                {{"border":0.5,"float_feature_index":0,"split_type":"FloatFeature"}},
                {{"border":1.5,"float_feature_index":1,"split_type":"FloatFeature"}}]}}],
              "scale_and_bias":[2,[0.25]]}}"#
        )
    }

    fn predict(json: &str, x: [f32; 2]) -> f32 {
        let raw = parse(Path::new("m.json"), json.as_bytes()).unwrap();
        let m = super::super::TreeModel::build(Path::new("m.json"), &raw).unwrap();
        let mut out = [0.0];
        m.view().unwrap().predict_margin(&x, &mut out).unwrap();
        out[0]
    }

    #[test]
    fn leaf_bits_follow_the_split_order() {
        let json = model("[1,1,1,1]", "[0,1,2,3]", "AsIs");
        // bit 0: x0 > 0.5, bit 1: x1 > 1.5; margin = 0.25 + 2 * leaf.
        assert_eq!(predict(&json, [0.0, 0.0]), 0.25);
        assert_eq!(predict(&json, [0.7, 0.0]), 2.25);
        assert_eq!(predict(&json, [0.0, 2.0]), 4.25);
        assert_eq!(predict(&json, [0.7, 2.0]), 6.25);
        // At the border: not greater, so left.
        assert_eq!(predict(&json, [0.5, 1.5]), 0.25);
    }

    #[test]
    fn nan_follows_the_treatment() {
        assert_eq!(predict(&model("[1,1,1,1]", "[0,1,2,3]", "AsFalse"), [f32::NAN, 0.0]), 0.25);
        assert_eq!(predict(&model("[1,1,1,1]", "[0,1,2,3]", "AsIs"), [f32::NAN, 0.0]), 0.25);
        assert_eq!(predict(&model("[1,1,1,1]", "[0,1,2,3]", "AsTrue"), [f32::NAN, 0.0]), 2.25);
    }

    #[test]
    fn zero_weight_subtrees_are_leaves() {
        // The root splits on the file's last split (x1 > 1.5); leaves 2 and 3 (x1 > 1.5) never
        // saw a row, so the root's right child is one leaf.
        let raw = parse(Path::new("m.json"), model("[2,1,0,0]", "[5,7,0,0]", "AsIs").as_bytes()).unwrap();
        let nodes = &raw.trees[0].nodes;
        assert_eq!(nodes.len(), 5);
        assert_eq!((nodes[0].split.as_ref().unwrap().feature, nodes[0].cover), (1, 3.0));
        assert_eq!((nodes[2].split.as_ref().map(|_| ()), nodes[2].cover), (None, 0.0));
        let err = parse(Path::new("m.json"), model("[2,1,0,0]", "[5,7,1,0]", "AsIs").as_bytes()).unwrap_err();
        assert!(err.to_string().contains("have no weight and differ in value"), "{err}");
    }
}
