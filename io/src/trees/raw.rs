//! The importers' common form of a tree ensemble ([`RawModel`]), its checked conversion into
//! the core's pre-order arrays ([`TreeModel`]), and the compact postcard blob `embex convert`
//! writes. Every parser produces a [`RawModel`]; none of them is imported here.
//!
//! Every importer parses its file into [`RawModel`] (nodes numbered as in the file), then
//! [`TreeModel::build`] walks each tree from its root with an explicit stack, rejecting child
//! indices out of range, nodes reached twice (cycles, shared children), paths deeper than
//! [`MAX_DEPTH`], feature ids outside `0..num_feature` and non-finite thresholds or values, each
//! with the file, the tree and the node (file numbering) in a one-line message. The result is
//! then validated again by [`Ensemble::new_checked`], the very check the firmware runs.

use crate::error::{Error, Result};
use embex_core::trees::{Ensemble, Link, MAX_DEPTH, Parts, Source, f32_threshold, flags};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A split as the file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawSplit {
    /// Feature id (checked against the model's feature count).
    pub feature: i64,
    /// Threshold in the file's precision (unused for categorical splits).
    pub threshold: f64,
    /// Left child (file numbering).
    pub left: i64,
    /// Right child (file numbering).
    pub right: i64,
    /// Missing values go left.
    pub default_left: bool,
    /// [`flags::MISSING_ZERO`] or [`flags::MISSING_NONE`] for LightGBM, else 0 (NaN).
    pub missing: u8,
    /// Category bitset words for a categorical split.
    pub categories: Option<Vec<u32>>,
}

/// A node as the file describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawNode {
    /// The split, or `None` for a leaf.
    pub split: Option<RawSplit>,
    /// Leaf value (unused at splits).
    pub value: f64,
    /// Cover (hessian sum, count, weight).
    pub cover: f64,
}

/// A tree as the file describes it; node 0 is the root.
#[derive(Debug, Clone, PartialEq)]
pub struct RawTree {
    /// Output group.
    pub group: usize,
    /// Nodes in file numbering.
    pub nodes: Vec<RawNode>,
}

/// How a format numbers nodes in messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Numbering {
    /// `node N` as in the file.
    Plain,
    /// LightGBM: splits `0..splits` are `node N`, the rest `leaf N - splits`.
    Lightgbm,
}

/// An ensemble as an importer read it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawModel {
    /// Features the model reads.
    pub features: usize,
    /// Output groups.
    pub groups: usize,
    /// Split rule.
    pub source: Source,
    /// Link.
    pub link: Link,
    /// Margin offset per group.
    pub base: Vec<f64>,
    /// Factor on the sum of the trees.
    pub tree_scale: f64,
    /// The trees.
    pub trees: Vec<RawTree>,
    /// Feature names, if the file has them.
    pub feature_names: Option<Vec<String>>,
    /// Node numbering for messages.
    pub numbering: Numbering,
    /// A short description (format, objective) for logs.
    pub description: String,
}

/// A validated ensemble owning its arrays (the layout of [`Parts`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreeModel {
    /// Where it was loaded from (not serialized).
    #[serde(skip)]
    pub path: PathBuf,
    /// What it is (format, objective).
    pub description: String,
    /// Feature names from the model file, if any.
    pub feature_names: Option<Vec<String>>,
    /// See [`Parts::features`].
    pub features: usize,
    /// See [`Parts::groups`].
    pub groups: usize,
    /// See [`Parts::source`].
    pub source: Source,
    /// See [`Parts::link`].
    pub link: Link,
    /// See [`Parts::base`].
    pub base: Vec<f32>,
    /// See [`Parts::tree_scale`].
    pub tree_scale: f32,
    /// See [`Parts::tree_start`].
    pub tree_start: Vec<u32>,
    /// See [`Parts::tree_group`].
    pub tree_group: Vec<u32>,
    /// See [`Parts::tree_depth`].
    pub tree_depth: Vec<u8>,
    /// See [`Parts::feature`].
    pub feature: Vec<u32>,
    /// See [`Parts::value`].
    pub value: Vec<f32>,
    /// See [`Parts::cover`].
    pub cover: Vec<f32>,
    /// See [`Parts::right`].
    pub right: Vec<u32>,
    /// See [`Parts::flags`].
    pub flags: Vec<u8>,
    /// See [`Parts::cat_nodes`].
    pub cat_nodes: Vec<u32>,
    /// See [`Parts::cat_bounds`].
    pub cat_bounds: Vec<u32>,
    /// See [`Parts::cat_words`].
    pub cat_words: Vec<u32>,
    /// Per node, the threshold as the file states it (f64; NaN at leaves and categorical
    /// splits): what the host's input grid ([`super::grid`]) compares LightGBM's f64 inputs with.
    pub file_threshold: Vec<f64>,
    /// Per node, its number in the file: the node id for XGBoost and scikit-learn, the split
    /// index or leaf index for LightGBM (what each library's `pred_leaf` / `apply` reports).
    pub file_node: Vec<u32>,
}

/// Most output groups (classes) an importer accepts: a larger count in a file is corrupt, and
/// would otherwise size allocations before the model is validated.
pub const MAX_GROUPS: usize = 1 << 16;

/// Rejects a class count no real model has, before anything is sized by it.
pub fn check_groups(path: &Path, key: &str, groups: usize) -> Result<()> {
    if groups > MAX_GROUPS {
        return Err(Error::file(
            path,
            format!("{key} {groups} is more than the limit of {MAX_GROUPS} outputs"),
        ));
    }
    Ok(())
}

/// Most attributions of one row an importer accepts (features x outputs; 64 MiB of f32): real
/// models have millions of features or thousands of classes, not both, and a few hundred bytes
/// declaring 10^7 features and 65,536 classes would otherwise make explaining one row allocate
/// terabytes.
pub const MAX_ATTRIBUTIONS: usize = 1 << 24;

/// Rejects a model whose one row of attributions (features x outputs) is beyond the limit.
fn check_width(path: &Path, features: usize, groups: usize) -> Result<()> {
    if features.saturating_mul(groups) > MAX_ATTRIBUTIONS {
        return Err(Error::file(
            path,
            format!(
                "{features} features x {groups} outputs is more than the limit of {MAX_ATTRIBUTIONS} attributions per row"
            ),
        ));
    }
    Ok(())
}

/// The bitset words all category sets of a model may take, shared by its importers: 1 Mi words
/// (4 MiB; one set reaching a category id of 33 million) plus one per byte of the file. A set
/// costs words by its largest category id, not by the entries the file lists, and a file may
/// give many splits one set: without a budget, one id near 2^24 listed at every split (ten
/// bytes of JSON each) costs 2 MiB per split, and a LightGBM set of a million words shared by
/// a thousand splits 4 GB from a 2 MB file.
#[derive(Debug)]
pub(crate) struct CategoryBudget {
    left: usize,
}

impl CategoryBudget {
    /// The budget of a model read from a file of `len` bytes.
    pub(crate) fn for_file(len: usize) -> CategoryBudget {
        CategoryBudget { left: (1 << 20) + len }
    }

    /// Takes `words` words for the set of tree `t`, node `node` (as the file numbers it), or
    /// fails naming them.
    pub(crate) fn take(
        &mut self,
        path: &Path,
        t: usize,
        node: impl std::fmt::Display,
        words: usize,
    ) -> Result<()> {
        self.left = self.left.checked_sub(words).ok_or_else(|| {
            Error::file(
                path,
                format!(
                    "tree {t} node {node}: the model's category sets take more bitset words than its file size allows"
                ),
            )
        })?;
        Ok(())
    }
}

/// Magic bytes at the start of an `embex convert` blob (then a little-endian u16 version).
pub const BLOB_MAGIC: &[u8; 8] = b"EMBXTREE";
/// Blob layout version (2: the file's f64 thresholds and node numbers are kept).
pub const BLOB_VERSION: u16 = 2;

/// Where a tree's nodes are: messages name the file, the tree and the node (file numbering).
struct TreeSite<'a> {
    path: &'a Path,
    raw: &'a RawModel,
    t: usize,
    tree: &'a RawTree,
    /// LightGBM numbering: the tree's split count (its leaves are numbered from 0 after them).
    splits: usize,
}

impl<'a> TreeSite<'a> {
    fn new(path: &'a Path, raw: &'a RawModel, t: usize, tree: &'a RawTree) -> TreeSite<'a> {
        let splits = match raw.numbering {
            Numbering::Plain => 0,
            Numbering::Lightgbm => tree.nodes.iter().take_while(|n| n.split.is_some()).count(),
        };
        TreeSite { path, raw, t, tree, splits }
    }

    /// Whether node `id` is a LightGBM leaf, and its number as the library reports it.
    fn number(&self, id: usize) -> (bool, usize) {
        match self.raw.numbering {
            Numbering::Plain => (false, id),
            Numbering::Lightgbm if id >= self.splits => (true, id - self.splits),
            Numbering::Lightgbm => (false, id),
        }
    }

    /// Node `id`'s number as the library reports it (`pred_leaf`, `apply`).
    fn file_number(&self, id: usize) -> u32 {
        u32::try_from(self.number(id).1).unwrap_or(u32::MAX)
    }

    /// The error `msg` about node `id` of this tree.
    fn error(&self, id: usize, msg: String) -> Error {
        let (leaf, n) = self.number(id);
        let kind = if leaf { "leaf" } else { "node" };
        Error::file(self.path, format!("tree {} {kind} {n}: {msg}", self.t))
    }
}

impl TreeModel {
    /// Checks and converts what an importer read from `path`.
    pub fn build(path: &Path, raw: &RawModel) -> Result<TreeModel> {
        let mut m = TreeModel::header(path, raw)?;
        for (t, tree) in raw.trees.iter().enumerate() {
            m.push_tree(&TreeSite::new(path, raw, t, tree))?;
        }
        m.view()?;
        Ok(m)
    }

    /// The model without trees, after checking its header: features and outputs, one base
    /// score per output, base scores and tree scale finite in f32.
    fn header(path: &Path, raw: &RawModel) -> Result<TreeModel> {
        if raw.features == 0 || raw.groups == 0 {
            return Err(Error::file(path, "model has no features or no outputs"));
        }
        check_width(path, raw.features, raw.groups)?;
        if raw.base.len() != raw.groups {
            return Err(Error::file(
                path,
                format!("base score has {} values for {} outputs", raw.base.len(), raw.groups),
            ));
        }
        let m = TreeModel {
            path: path.to_path_buf(),
            description: raw.description.clone(),
            feature_names: raw.feature_names.clone(),
            features: raw.features,
            groups: raw.groups,
            source: raw.source,
            link: raw.link,
            base: raw.base.iter().map(|&b| b as f32).collect(),
            tree_scale: raw.tree_scale as f32,
            tree_start: vec![0],
            tree_group: Vec::with_capacity(raw.trees.len()),
            tree_depth: Vec::with_capacity(raw.trees.len()),
            feature: Vec::new(),
            value: Vec::new(),
            cover: Vec::new(),
            right: Vec::new(),
            flags: Vec::new(),
            cat_nodes: Vec::new(),
            cat_bounds: vec![0],
            cat_words: Vec::new(),
            file_threshold: Vec::new(),
            file_node: Vec::new(),
        };
        if m.base.iter().any(|b| !b.is_finite()) || !m.tree_scale.is_finite() {
            return Err(Error::file(path, "base score or tree scale is NaN or infinite"));
        }
        Ok(m)
    }

    /// Appends a tree in pre-order (left subtree first, each right child's index patched into
    /// its parent when it is emitted), walking from the root with an explicit stack; a tree of
    /// no nodes or of a group out of range, and a node reached twice, are rejected.
    fn push_tree(&mut self, at: &TreeSite<'_>) -> Result<()> {
        let (t, tree, groups) = (at.t, at.tree, at.raw.groups);
        if tree.group >= groups {
            return Err(Error::file(at.path, format!("tree {t}: output group {} of {groups}", tree.group)));
        }
        if tree.nodes.is_empty() {
            return Err(Error::file(at.path, format!("tree {t}: has no nodes")));
        }
        let mut seen = vec![false; tree.nodes.len()];
        // (file id, depth, global index of the parent whose right child this is)
        let mut stack: Vec<(usize, usize, Option<usize>)> = vec![(0, 0, None)];
        let mut depth = 0;
        while let Some((id, d, patch)) = stack.pop() {
            let global = self.feature.len();
            if let Some(p) = patch {
                self.right[p] =
                    u32::try_from(global).map_err(|_| Error::file(at.path, "more than 2^32 nodes"))?;
            }
            if std::mem::replace(&mut seen[id], true) {
                return Err(at.error(id, "reached twice (a cycle or a shared child)".into()));
            }
            depth = depth.max(d);
            let node = &tree.nodes[id];
            self.push_node(at, id, node)?;
            match &node.split {
                None => self.push_leaf(at, id, node)?,
                Some(s) => {
                    self.push_split(at, id, d, s)?;
                    stack.push((s.right as usize, d + 1, Some(global)));
                    stack.push((s.left as usize, d + 1, None));
                }
            }
        }
        self.tree_start.push(self.feature.len() as u32);
        self.tree_group.push(tree.group as u32);
        self.tree_depth.push(depth as u8);
        Ok(())
    }

    /// Appends what every node has: its cover (finite, not negative), its file number, and its
    /// file threshold (NaN at leaves and categorical splits).
    fn push_node(&mut self, at: &TreeSite<'_>, id: usize, node: &RawNode) -> Result<()> {
        if !(node.cover.is_finite() && node.cover >= 0.0) {
            return Err(at.error(id, format!("cover {} is negative or not finite", node.cover)));
        }
        self.cover.push(node.cover as f32);
        self.file_node.push(at.file_number(id));
        self.file_threshold
            .push(node.split.as_ref().filter(|s| s.categories.is_none()).map_or(f64::NAN, |s| s.threshold));
        Ok(())
    }

    /// Appends a leaf: its value, which must be finite in f32.
    fn push_leaf(&mut self, at: &TreeSite<'_>, id: usize, node: &RawNode) -> Result<()> {
        let v = node.value as f32;
        if !v.is_finite() {
            return Err(at.error(id, format!("leaf value {} is not a finite f32", node.value)));
        }
        self.feature.push(0);
        self.value.push(v);
        self.right.push(0);
        self.flags.push(0);
        Ok(())
    }

    /// Appends split `s` at depth `d` (its right child left to be patched): the depth within
    /// [`MAX_DEPTH`], the feature in range, both children in the tree, and a finite threshold
    /// (as the split rule rounds it to f32) or a category set.
    fn push_split(&mut self, at: &TreeSite<'_>, id: usize, d: usize, s: &RawSplit) -> Result<()> {
        let (n, features) = (at.tree.nodes.len(), at.raw.features);
        if d + 1 > MAX_DEPTH {
            return Err(at.error(id, format!("depth exceeds the limit of {MAX_DEPTH}")));
        }
        if s.feature < 0 || s.feature as u64 >= features as u64 {
            return Err(at.error(id, format!("feature index {} out of range 0..{features}", s.feature)));
        }
        for (side, c) in [("left", s.left), ("right", s.right)] {
            if c < 0 || c as u64 >= n as u64 {
                return Err(at.error(id, format!("{side} child {c} out of range 0..{n}")));
            }
        }
        let mut fl = s.missing;
        if s.default_left {
            fl |= flags::DEFAULT_LEFT;
        }
        let threshold = match &s.categories {
            Some(words) => {
                fl |= flags::CATEGORICAL;
                self.cat_nodes.push(self.feature.len() as u32);
                self.cat_words.extend_from_slice(words);
                self.cat_bounds.push(self.cat_words.len() as u32);
                0.0
            }
            None => f32_threshold(at.raw.source, s.threshold)
                .ok_or_else(|| at.error(id, format!("threshold {} is NaN or infinite", s.threshold)))?,
        };
        self.feature.push(s.feature as u32);
        self.value.push(threshold);
        self.right.push(0); // patched when the right child is emitted
        self.flags.push(fl);
        Ok(())
    }

    /// The core view over the arrays (validated again, as on the device).
    pub fn view(&self) -> Result<Ensemble<'_>> {
        Ensemble::new_checked(Parts {
            features: self.features,
            groups: self.groups,
            source: self.source,
            link: self.link,
            base: &self.base,
            tree_scale: self.tree_scale,
            tree_start: &self.tree_start,
            tree_group: &self.tree_group,
            tree_depth: &self.tree_depth,
            feature: &self.feature,
            value: &self.value,
            cover: &self.cover,
            right: &self.right,
            flags: &self.flags,
            cat_nodes: &self.cat_nodes,
            cat_bounds: &self.cat_bounds,
            cat_words: &self.cat_words,
        })
        .map_err(|e| Error::file(&self.path, e))
    }

    /// The compact blob: [`BLOB_MAGIC`], [`BLOB_VERSION`], then postcard.
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let mut out = BLOB_MAGIC.to_vec();
        out.extend_from_slice(&BLOB_VERSION.to_le_bytes());
        let body = postcard::to_allocvec(self)
            .map_err(|e| Error::file(&self.path, format!("cannot encode: {e}")))?;
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// Reads a blob written by [`TreeModel::to_blob`], validating it.
    pub fn from_blob(path: &Path, bytes: &[u8]) -> Result<TreeModel> {
        let rest = bytes
            .strip_prefix(BLOB_MAGIC.as_slice())
            .ok_or_else(|| Error::file(path, "not an embex tree blob (bad magic)"))?;
        let (version, body) = rest.split_at_checked(2).ok_or_else(|| Error::file(path, "truncated blob"))?;
        if version != BLOB_VERSION.to_le_bytes() {
            return Err(Error::file(path, format!("blob version {version:?}, expected {BLOB_VERSION}")));
        }
        check_blob_names(path, body)?;
        let mut m: TreeModel =
            postcard::from_bytes(body).map_err(|e| Error::file(path, format!("invalid blob: {e}")))?;
        m.path = path.to_path_buf();
        check_width(path, m.features, m.groups)?;
        m.view()?;
        Ok(m)
    }
}

/// Refuses a blob whose feature names would take more than 16 times the blob's size plus
/// 1 MiB once decoded, before decoding it. Every other field of the blob takes at most 4 bytes
/// per byte (a one-byte varint becomes a `u32`), but an empty name is one byte in the blob and
/// a 24-byte `String` (48 with the room its `Vec` grows into). The names are read off the
/// postcard bytes (`description`, then `Option<Vec<String>>`); a blob too short for them is
/// left to the decoder to describe.
fn check_blob_names(path: &Path, body: &[u8]) -> Result<()> {
    /// A postcard varint (LEB128, at most 10 bytes).
    fn varint(b: &mut &[u8]) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let (&x, rest) = b.split_first()?;
            *b = rest;
            v |= u64::from(x & 0x7f).checked_shl(shift).unwrap_or(0);
            if x & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }
    /// Skips a length-prefixed string, returning its length.
    fn string(b: &mut &[u8]) -> Option<usize> {
        let n = usize::try_from(varint(b)?).ok()?;
        *b = b.get(n..)?;
        Some(n)
    }
    let mut b = body;
    let mut names = || -> Option<(usize, usize)> {
        string(&mut b)?; // description
        let (&some, rest) = b.split_first()?;
        b = rest;
        if some != 1 {
            return Some((0, 0));
        }
        let n = usize::try_from(varint(&mut b)?).ok()?;
        let mut text = 0usize;
        for _ in 0..n {
            text += string(&mut b)?;
        }
        Some((n, text))
    };
    // A blob cut short among its names holds no more of them than its bytes.
    let (n, text) = names().unwrap_or((0, 0));
    let need = n.saturating_mul(2 * std::mem::size_of::<String>()).saturating_add(text);
    let allowed = body.len().saturating_mul(16).saturating_add(1 << 20);
    if need > allowed {
        return Err(Error::file(
            path,
            format!(
                "invalid blob: {n} feature names would take {need} bytes, more than 16 times the blob's size"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blob_keeps_the_file_thresholds_and_numbers() {
        let path = Path::new("m.txt");
        let split = |threshold: f64| RawSplit {
            feature: 0,
            threshold,
            left: 1,
            right: 2,
            default_left: false,
            missing: 0,
            categories: None,
        };
        let leaf = |value: f64| RawNode { split: None, value, cover: 1.0 };
        let raw = RawModel {
            features: 1,
            groups: 1,
            source: Source::Lightgbm,
            link: Link::Identity,
            base: vec![0.0],
            tree_scale: 1.0,
            trees: vec![RawTree {
                group: 0,
                nodes: vec![
                    RawNode { split: Some(split(1.9600000000000002)), value: 0.0, cover: 2.0 },
                    leaf(-1.0),
                    leaf(1.0),
                ],
            }],
            feature_names: None,
            numbering: Numbering::Lightgbm,
            description: String::new(),
        };
        let m = TreeModel::build(path, &raw).unwrap();
        assert_eq!(m.file_node, [0, 0, 1]);
        assert_eq!(m.file_threshold[0], 1.9600000000000002);
        assert!(m.file_threshold[1].is_nan());
        let back = TreeModel::from_blob(path, &m.to_blob().unwrap()).unwrap();
        assert_eq!(back.file_node, m.file_node);
        assert_eq!(back.file_threshold[0].to_bits(), m.file_threshold[0].to_bits());
    }
}
