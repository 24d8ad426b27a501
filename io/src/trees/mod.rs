//! Tree ensembles from XGBoost (JSON or UBJSON), LightGBM, CatBoost and scikit-learn files, and
//! embex's own blob.
//!
//! [`load`] reads a file, detects its format ([`detect`]) unless told, parses it with the
//! format's parser into a [`RawModel`] (nodes as the file numbers them) and checks it into a
//! [`TreeModel`], the core's validated pre-order arrays. [`grid::InputGrid`] turns a table's
//! f64 values into the f32 values the core routes as the training library does.
//!
//! ```
//! use embex_io::trees;
//! # let dir = std::env::temp_dir().join(format!("embex-io-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! # let path = dir.join("stump.txt");
//! // A LightGBM stump: x <= 1.9600000000000002 -> -1, else 1.
//! std::fs::write(&path, "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\n\
//!     max_feature_idx=0\nobjective=regression\nfeature_names=x\n\n\
//!     Tree=0\nnum_leaves=2\nnum_cat=0\nsplit_feature=0\nthreshold=1.9600000000000002\n\
//!     decision_type=2\nleft_child=-1\nright_child=-2\nleaf_value=-1 1\nleaf_count=3 3\n\
//!     internal_count=6\n\nend of trees\n").unwrap();
//! let model = trees::load(&path, None)?;
//! let ensemble = model.view()?;
//! let mut margin = [0.0];
//! ensemble.predict_margin(&[1.5], &mut margin).unwrap();
//! assert_eq!(margin, [-1.0]);
//! # Ok::<(), embex_io::Error>(())
//! ```

pub mod catboost;
pub mod grid;
pub mod lightgbm;
mod raw;
pub mod sklearn;
pub mod ubjson;
pub mod xgboost;

pub use raw::{
    BLOB_MAGIC, BLOB_VERSION, MAX_GROUPS, Numbering, RawModel, RawNode, RawSplit, RawTree, TreeModel,
    check_groups,
};

use crate::error::{Error, Result};
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// The model file formats `embex` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TreeFormat {
    /// XGBoost `save_model("m.json")` (1.x to 3.x) or `save_model("m.ubj")` (UBJSON, the
    /// default binary format since 2.1); the content tells the two apart, not the extension.
    Xgboost,
    /// LightGBM `save_model("m.txt")`.
    Lightgbm,
    /// scikit-learn through `tools/export_sklearn.py`.
    Sklearn,
    /// CatBoost `save_model("m.json", format="json")`: oblivious trees over float features.
    Catboost,
    /// The postcard blob `embex convert --blob` writes.
    Embex,
}

impl TreeFormat {
    /// Every format, by its command-line name.
    pub const ALL: [TreeFormat; 5] = [
        TreeFormat::Xgboost,
        TreeFormat::Lightgbm,
        TreeFormat::Sklearn,
        TreeFormat::Catboost,
        TreeFormat::Embex,
    ];

    /// The name on the command line (`xgboost`, `lightgbm`, `sklearn`, `catboost`, `embex`).
    pub fn name(self) -> &'static str {
        match self {
            TreeFormat::Xgboost => "xgboost",
            TreeFormat::Lightgbm => "lightgbm",
            TreeFormat::Sklearn => "sklearn",
            TreeFormat::Catboost => "catboost",
            TreeFormat::Embex => "embex",
        }
    }
}

impl fmt::Display for TreeFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TreeFormat {
    type Err = Error;

    fn from_str(s: &str) -> Result<TreeFormat> {
        TreeFormat::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
            Error::usage(format!("'{s}' is not a tree format (xgboost, lightgbm, sklearn, catboost, embex)"))
        })
    }
}

/// Guesses the format from the first bytes: the blob's magic, an XGBoost UBJSON object
/// ([`ubjson::is_ubjson`]: `{` then a length marker), a JSON object (`sklearn` when it names
/// `embex-sklearn-trees`, CatBoost when it has CatBoost's first key `"features_info"`, else
/// XGBoost), LightGBM's text header.
pub fn detect(path: &Path, bytes: &[u8]) -> Result<TreeFormat> {
    if bytes.starts_with(BLOB_MAGIC) {
        return Ok(TreeFormat::Embex);
    }
    if ubjson::is_ubjson(bytes) {
        return Ok(TreeFormat::Xgboost);
    }
    let head = String::from_utf8_lossy(bytes.get(..bytes.len().min(4096)).unwrap_or(bytes));
    let trimmed = head.trim_start();
    if trimmed.starts_with('{') {
        if head.contains("\"embex-sklearn-trees\"") {
            return Ok(TreeFormat::Sklearn);
        }
        if head.contains("\"features_info\"") || head.contains("\"oblivious_trees\"") {
            return Ok(TreeFormat::Catboost);
        }
        return Ok(TreeFormat::Xgboost);
    }
    if trimmed.starts_with("tree") || head.contains("\nTree=") || head.contains("num_tree_per_iteration") {
        return Ok(TreeFormat::Lightgbm);
    }
    Err(Error::file(
        path,
        "cannot tell the model format; pass --format xgboost|lightgbm|sklearn|catboost|embex",
    ))
}

/// Loads a tree model in `format` (detected when `None`).
pub fn load(path: &Path, format: Option<TreeFormat>) -> Result<TreeModel> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_FILE_BYTES)?;
    parse(path, &bytes, format)
}

/// Parses a tree model's bytes in `format` (detected when `None`); `path` names the model in
/// messages (the Python package passes a label such as `<xgboost.Booster>` for a model saved
/// to memory).
pub fn parse(path: &Path, bytes: &[u8], format: Option<TreeFormat>) -> Result<TreeModel> {
    let format = match format {
        Some(f) => f,
        None => detect(path, bytes)?,
    };
    let raw = match format {
        TreeFormat::Embex => return TreeModel::from_blob(path, bytes),
        TreeFormat::Xgboost => xgboost::parse(path, bytes)?,
        TreeFormat::Lightgbm => lightgbm::parse(path, bytes)?,
        TreeFormat::Sklearn => sklearn::parse(path, bytes)?,
        TreeFormat::Catboost => catboost::parse(path, bytes)?,
    };
    TreeModel::build(path, &raw)
}

/// Reads the CSV table at `path` for `model`: checks its width and puts every value on the
/// model's input grid ([`grid::InputGrid`]: the f32 that splits as the training library splits
/// the file's number). Returns the cells no f32 can route that way, one entry per feature, for
/// the caller to report ([`grid::Unresolved::message`]).
pub fn load_data(model: &TreeModel, path: &Path) -> Result<(crate::table::Table, Vec<grid::Unresolved>)> {
    let mut data = open_data(model, path)?.into_table()?;
    let unresolved = prepare_data(model, &mut data)?;
    Ok((data, unresolved))
}

/// Opens the CSV table at `path` as input of `model`: its header must have one column per
/// feature, checked before any row is read (a table of a million columns costs its header
/// line). Its chunks are put on the model's grid by [`DataReader`].
pub fn open_data(model: &TreeModel, path: &Path) -> Result<crate::table::TableReader<std::fs::File>> {
    crate::table::TableReader::open_width(path, model.features, &model_what(model))
}

/// Checks a table's width against `model` and puts its values on the model's input grid, as
/// [`load_data`] does for a file; for tables made in memory ([`crate::table::Table::from_values`]).
pub fn prepare_data(model: &TreeModel, data: &mut crate::table::Table) -> Result<Vec<grid::Unresolved>> {
    check_width(model, data)?;
    Ok(grid::InputGrid::new(model).apply(data))
}

fn check_width(model: &TreeModel, data: &crate::table::Table) -> Result<()> {
    data.expect_width(model.features, &model_what(model))
}

/// The model as width messages name it: `the model (<path>)`.
fn model_what(model: &TreeModel) -> String {
    format!("the model ({})", model.path.display())
}

/// [`load_data`] in chunks: a CSV table for `model` read chunk by chunk
/// ([`crate::table::TableReader`]), each chunk checked against the model's width and put on its
/// input grid as [`load_data`] puts the whole table, with the cells no f32 can route as the
/// library does tallied over every chunk read so far ([`DataReader::unresolved`]). Once the last
/// chunk is read, the chunks' values and the tally are those [`load_data`] returns for the file.
///
/// ```
/// use embex_io::{table::TableReader, trees};
/// # let dir = std::env::temp_dir().join(format!("embex-io-data-reader-doc-{}", std::process::id()));
/// # std::fs::create_dir_all(&dir).unwrap();
/// # let (model_path, data_path) = (dir.join("m.txt"), dir.join("x.csv"));
/// # std::fs::write(&model_path, "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\n\
/// #     max_feature_idx=0\nobjective=regression\nfeature_names=x\n\nTree=0\nnum_leaves=2\nnum_cat=0\n\
/// #     split_feature=0\nthreshold=0.5\ndecision_type=2\nleft_child=-1\nright_child=-2\n\
/// #     leaf_value=-1 1\nleaf_count=3 3\ninternal_count=6\n\nend of trees\n").unwrap();
/// std::fs::write(&data_path, "x\n0.25\n0.75\n1.5\n")?;
/// let model = trees::load(&model_path, None)?;
/// let mut reader = trees::DataReader::new(&model, TableReader::open(&data_path)?.chunk_rows(2));
/// let mut values = Vec::new();
/// while let Some(chunk) = reader.next_chunk()? {
///     values.extend(chunk.values);
/// }
/// let (whole, unresolved) = trees::load_data(&model, &data_path)?;
/// assert_eq!(values, whole.values);
/// assert_eq!(reader.unresolved(), unresolved.as_slice());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct DataReader<R = std::fs::File> {
    table: crate::table::TableReader<R>,
    grid: grid::InputGrid,
    /// The model's feature count and file, for the width check's message.
    features: usize,
    model_path: std::path::PathBuf,
    unresolved: Vec<grid::Unresolved>,
}

impl<R: std::io::Read> DataReader<R> {
    /// Reads `table`'s chunks for `model` (which need not outlive the reader).
    pub fn new(model: &TreeModel, table: crate::table::TableReader<R>) -> DataReader<R> {
        DataReader {
            table,
            grid: grid::InputGrid::new(model),
            features: model.features,
            model_path: model.path.clone(),
            unresolved: Vec::new(),
        }
    }

    /// The next chunk on the model's grid (`None` after the last); fails as
    /// [`crate::table::TableReader::next_chunk`] does, or when the width is not the model's.
    pub fn next_chunk(&mut self) -> Result<Option<crate::table::Table>> {
        let what = format!("the model ({})", self.model_path.display());
        // The header first: a table of the wrong width fails before any row is read.
        self.table.expect_width(self.features, &what)?;
        let Some(mut chunk) = self.table.next_chunk()? else { return Ok(None) };
        grid::Unresolved::merge(&mut self.unresolved, self.grid.apply(&mut chunk));
        Ok(Some(chunk))
    }

    /// The cells no f32 can route as the library does, in the chunks read so far: one entry
    /// per feature, rows counted in the file.
    pub fn unresolved(&self) -> &[grid::Unresolved] {
        &self.unresolved
    }

    /// One warning line per entry of [`DataReader::unresolved`]
    /// ([`grid::Unresolved::message`]), naming the file's lines.
    pub fn warnings(&self) -> Vec<String> {
        let (path, names) = (self.table.path(), self.table.names());
        self.unresolved.iter().map(|u| u.message_in(path, names)).collect()
    }

    /// The underlying table reader (its position, for progress reports).
    pub fn table(&self) -> &crate::table::TableReader<R> {
        &self.table
    }
}
