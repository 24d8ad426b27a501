//! Numeric CSV tables: the input format of every `embex explain-*` command and the output
//! format of attributions.
//!
//! Input: a header of feature names, then one row per sample; an empty cell or `nan` (any
//! case) is a missing value, read as NaN. Output: `row,output,base_value,prediction,<features>`,
//! one line per (row, output), written whole to a temporary file and renamed into place, so a
//! failed run leaves no partial output.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A dense table of numbers with column names: the file's f64 values, and the f32 values the
/// models read.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Column names, from the header.
    pub names: Vec<String>,
    /// Row-major f32 values (`rows * names.len()`), NaN where missing: each cell read as f64
    /// and rounded to the nearest f32, as numpy's `astype(float32)` (and so torch, XGBoost and
    /// scikit-learn) does; a tree model's input grid may move them (`import::grid`).
    pub values: Vec<f32>,
    /// The same cells as the file states them, in f64 (what LightGBM compares).
    pub exact: Vec<f64>,
}

impl Table {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.values.len().checked_div(self.names.len()).unwrap_or(0)
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.names.len()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        let w = self.width();
        &self.values[i * w..(i + 1) * w]
    }

    /// Reads a CSV file.
    pub fn read(path: &Path) -> Result<Table> {
        let bytes = std::fs::read(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
        Self::parse(path, &bytes)
    }

    /// Parses CSV bytes (see the module doc); `path` is used in messages.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Table> {
        let mut reader = csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(bytes);
        let names: Vec<String> = reader
            .headers()
            .map_err(|e| Error::file(path, format!("cannot read the header: {}", csv_message(&e))))?
            .iter()
            .map(|s| s.trim().to_string())
            .collect();
        if names.is_empty() || names.iter().all(String::is_empty) {
            return Err(Error::file(path, "empty file: expected a header of feature names"));
        }
        if let Some(i) = names.iter().position(String::is_empty) {
            return Err(Error::file(path, format!("header: column {} has no name", i + 1)));
        }
        let mut exact = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| Error::file(path, csv_message(&e)))?;
            let line = record.position().map_or(0, |p| p.line());
            if record.len() != names.len() {
                return Err(Error::file(
                    path,
                    format!("line {line}: {} values, the header has {} columns", record.len(), names.len()),
                ));
            }
            for (col, cell) in record.iter().enumerate() {
                let cell = cell.trim();
                let v = if cell.is_empty() || cell.eq_ignore_ascii_case("nan") {
                    f64::NAN
                } else {
                    cell.parse::<f64>().map_err(|_| {
                        Error::file(
                            path,
                            format!("line {line}, column '{}': '{cell}' is not a number", names[col]),
                        )
                    })?
                };
                exact.push(v);
            }
        }
        if exact.is_empty() {
            return Err(Error::file(path, "no rows after the header"));
        }
        // Nearest rounding, as numpy's float64 -> float32 cast (not a direct decimal -> f32
        // parse, which can differ from it in the last bit).
        let values = exact.iter().map(|&v| v as f32).collect();
        Ok(Table { path: path.to_path_buf(), names, values, exact })
    }

    /// A table of `names.len()` columns from row-major f64 values (NaN where missing), made in
    /// memory rather than read from a file; `path` names it in messages. The f32 values are
    /// the nearest f32 of each, as [`Table::parse`] makes them.
    pub fn from_values(path: &Path, names: Vec<String>, exact: Vec<f64>) -> Result<Table> {
        if names.is_empty() {
            return Err(Error::file(path, "no columns"));
        }
        if !exact.len().is_multiple_of(names.len()) {
            return Err(Error::file(
                path,
                format!("{} values do not fill rows of {} columns", exact.len(), names.len()),
            ));
        }
        let values = exact.iter().map(|&v| v as f32).collect();
        Ok(Table { path: path.to_path_buf(), names, values, exact })
    }

    /// Fails unless the table has `expected` columns.
    pub fn expect_width(&self, expected: usize, what: &str) -> Result<()> {
        if self.width() != expected {
            return Err(Error::file(
                &self.path,
                format!("{} columns, but {what} takes {expected} features", self.width()),
            ));
        }
        Ok(())
    }

    /// Fails on the first missing, NaN or infinite value (for models without a missing-value
    /// rule, such as MLPs). Line numbers count the header as line 1.
    pub fn expect_finite(&self) -> Result<()> {
        if let Some(i) = self.values.iter().position(|v| !v.is_finite()) {
            let (row, col) = (i / self.width(), i % self.width());
            let what = if self.values[i].is_nan() {
                "missing or NaN"
            } else if self.exact.get(i).is_some_and(|v| v.is_finite()) {
                "beyond the f32 range"
            } else {
                "infinite"
            };
            return Err(Error::file(
                &self.path,
                format!(
                    "line {}, column '{}': value is {what}; this model needs finite inputs",
                    row + 2,
                    self.names[col]
                ),
            ));
        }
        Ok(())
    }

    /// Column means in f64, rounded to f32.
    pub fn column_means(&self) -> Vec<f32> {
        let w = self.width();
        let mut acc = vec![0f64; w];
        for row in self.values.chunks_exact(w) {
            for (a, v) in acc.iter_mut().zip(row) {
                *a += f64::from(*v);
            }
        }
        acc.iter().map(|a| (a / self.rows() as f64) as f32).collect()
    }
}

fn csv_message(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::Utf8 { pos, .. } => {
            format!("line {}: not valid UTF-8", pos.as_ref().map_or(0, |p| p.line()))
        }
        csv::ErrorKind::Io(e) => e.to_string(),
        _ => e.to_string(),
    }
}

/// Attributions for one (row, output) pair.
#[derive(Debug, Clone, PartialEq)]
pub struct AttributionRow {
    /// Input row, 0-based.
    pub row: usize,
    /// Output index, 0-based.
    pub output: usize,
    /// Base value (expected output under the reference).
    pub base_value: f32,
    /// Model output at the row.
    pub prediction: f32,
    /// One attribution per feature.
    pub phi: Vec<f32>,
}

/// Renders attribution rows in the CLI's output format.
pub fn render_attributions(features: &[String], rows: &[AttributionRow]) -> String {
    let mut s = String::with_capacity(64 + rows.len() * (features.len() + 4) * 12);
    s.push_str("row,output,base_value,prediction");
    for f in features {
        s.push(',');
        s.push_str(&csv_field(f));
    }
    s.push('\n');
    for r in rows {
        use std::fmt::Write as _;
        let _ = write!(s, "{},{},{},{}", r.row, r.output, r.base_value, r.prediction);
        for v in &r.phi {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

fn csv_field(name: &str) -> String {
    if name.contains([',', '"', '\n']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// Writes `contents` to `path` atomically: a temporary file beside it, then a rename.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| Error::file(path, "not a file name"))?;
    let tmp = dir.join(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::file(path, format!("cannot write: {e}"))
    })
}
