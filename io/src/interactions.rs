//! The interaction table `embex explain-trees --interactions` writes: `row,output,feature,
//! <features>`, one line per (row, output, feature) holding that feature's row of the row's
//! interaction matrix ([`embex_core::trees::shap::TreeShap::interactions`]), so a line sums to
//! the feature's SHAP value and a row's lines to `prediction - base_value`. CSV, or Parquet when
//! the path ends in `.parquet` (`row`, `output` INT64, `feature` a UTF-8 string, one FLOAT
//! column per feature). Written chunk by chunk into an [`AtomicFile`]: nothing appears at the
//! destination before [`InteractionSink::finish`].
//!
//! ```
//! use embex_io::interactions::{InteractionRow, InteractionSink};
//! # let dir = std::env::temp_dir().join(format!("embex-io-interactions-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("phi_ij.csv");
//! let names = vec!["x".to_string(), "y".to_string()];
//! let rows = [
//!     InteractionRow { row: 0, output: 0, feature: 0, values: vec![1.0, 0.5] },
//!     InteractionRow { row: 0, output: 0, feature: 1, values: vec![0.5, 1.0] },
//! ];
//! let mut sink = InteractionSink::create(&path, &names)?;
//! sink.append(&names, &rows)?;
//! sink.finish()?;
//! assert_eq!(std::fs::read_to_string(&path).unwrap(), "row,output,feature,x,y\n0,0,x,1,0.5\n0,0,y,0.5,1\n");
//! # Ok::<(), embex_io::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::stream::is_parquet;
use crate::table::{AtomicFile, csv_field};
use std::fmt::Write as _;
use std::path::Path;

/// One line of the table: `feature`'s row of the interaction matrix of (`row`, `output`).
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionRow {
    /// Row of the input file (0-based, after the header).
    pub row: usize,
    /// Output group.
    pub output: usize,
    /// Index of the feature whose row of the matrix this is.
    pub feature: usize,
    /// One value per feature.
    pub values: Vec<f32>,
}

/// Cells (values) of the interaction matrices a chunk of input may produce: the default chunk
/// of `--interactions` is this many cells of output, 64 MiB of f32.
pub const CHUNK_CELLS: usize = 1 << 24;

/// Most interaction values one row may have (`features^2 * outputs`: 2^26, 256 MiB of f32,
/// e.g. 8,192 features of one output): past it a model is refused, whatever it declares.
pub const MAX_ROW_CELLS: usize = 1 << 26;

/// Input rows per chunk for `features` and `outputs`: [`CHUNK_CELLS`] of output, at least 1.
pub fn chunk_rows(features: usize, outputs: usize) -> usize {
    (CHUNK_CELLS / features.saturating_mul(features).saturating_mul(outputs).max(1)).max(1)
}

/// The table's lines for `rows` (no header), as the CSV sink writes them.
pub fn render_lines(features: &[String], rows: &[InteractionRow]) -> String {
    let width = rows.first().map_or(0, |r| r.values.len());
    let mut s = String::with_capacity(rows.len() * (width + 3) * 12);
    for r in rows {
        let name = features.get(r.feature).map_or_else(|| r.feature.to_string(), |n| csv_field(n));
        let _ = write!(s, "{},{},{}", r.row, r.output, name);
        for v in &r.values {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

/// An interaction table being written (see the module doc).
#[derive(Debug)]
pub enum InteractionSink {
    /// CSV.
    Csv(AtomicFile),
    /// Parquet.
    #[cfg(feature = "parquet")]
    Parquet(Box<crate::parquet::ParquetInteractionWriter>),
}

impl InteractionSink {
    /// Starts the table at `out` for the columns of `features`, in the format its path names.
    pub fn create(out: &Path, features: &[String]) -> Result<InteractionSink> {
        if is_parquet(out) {
            #[cfg(feature = "parquet")]
            return Ok(InteractionSink::Parquet(Box::new(crate::parquet::ParquetInteractionWriter::create(
                out, features,
            )?)));
            #[cfg(not(feature = "parquet"))]
            return Err(Error::file(out, "Parquet output is not built in (embex-io's `parquet` feature)"));
        }
        let mut file = AtomicFile::create(out)?;
        let mut header = String::from("row,output,feature");
        for f in features {
            header.push(',');
            header.push_str(&csv_field(f));
        }
        header.push('\n');
        file.write_bytes(header.as_bytes())?;
        Ok(InteractionSink::Csv(file))
    }

    /// Appends `rows` (in the order given); a row whose values are not one per feature is an
    /// error naming the destination.
    pub fn append(&mut self, features: &[String], rows: &[InteractionRow]) -> Result<()> {
        if let Some(r) = rows.iter().find(|r| r.values.len() != features.len() || r.feature >= features.len())
        {
            let path = match self {
                InteractionSink::Csv(f) => f.path().to_path_buf(),
                #[cfg(feature = "parquet")]
                InteractionSink::Parquet(w) => w.path().to_path_buf(),
            };
            return Err(Error::file(
                &path,
                format!(
                    "row {} output {} feature {}: {} values for {} features",
                    r.row,
                    r.output,
                    r.feature,
                    r.values.len(),
                    features.len()
                ),
            ));
        }
        match self {
            InteractionSink::Csv(f) => f.write_bytes(render_lines(features, rows).as_bytes()),
            #[cfg(feature = "parquet")]
            InteractionSink::Parquet(w) => w.write_rows(features, rows),
        }
    }

    /// Completes the file and moves it into place.
    pub fn finish(self) -> Result<()> {
        match self {
            InteractionSink::Csv(f) => f.commit(),
            #[cfg(feature = "parquet")]
            InteractionSink::Parquet(w) => w.finish(),
        }
    }
}
