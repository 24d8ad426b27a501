//! Numeric CSV tables: the input format of every `embex explain-*` command and the output
//! format of attributions.
//!
//! Input: a header of feature names, then one row per sample; an empty cell or `nan` (any
//! case) is a missing value, read as NaN. Output: `row,output,base_value,prediction,<features>`,
//! one line per (row, output), written to a temporary file beside the destination and renamed
//! into place at the end ([`AtomicFile`]), so a failed run leaves no partial output.
//!
//! A file is read whole ([`Table::read`]) or in chunks of rows ([`TableReader`]), and an
//! attribution table is written whole ([`render_attributions`] and [`write_atomic`]) or chunk
//! by chunk ([`CsvAttributionWriter`]). Both ways give the same values, the same bytes and the
//! same messages (line numbers count from the file's start in every chunk); streaming keeps
//! memory bounded by the chunk, whatever the file's length:
//!
//! ```
//! use embex_io::table::{AttributionRow, CsvAttributionWriter, Table, TableReader};
//! # let dir = std::env::temp_dir().join(format!("embex-io-table-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! let (input, output) = (dir.join("x.csv"), dir.join("sums.csv"));
//! std::fs::write(&input, "a,b\n1,2\n3,4\n5,6\n")?;
//! let mut reader = TableReader::open(&input)?.chunk_rows(2);
//! let mut out = CsvAttributionWriter::create(&output, reader.names())?;
//! let mut firsts = Vec::new();
//! while let Some(chunk) = reader.next_chunk()? {
//!     firsts.push(chunk.first_row); // the chunk's first row, counted from the file's start
//!     let rows: Vec<AttributionRow> = (0..chunk.rows())
//!         .map(|i| AttributionRow {
//!             row: chunk.first_row + i,
//!             output: 0,
//!             base_value: 0.0,
//!             prediction: chunk.row(i).iter().sum(),
//!             phi: chunk.row(i).to_vec(),
//!         })
//!         .collect();
//!     out.write_rows(&rows)?;
//! }
//! assert_eq!(firsts, [0, 2]);
//! assert!(!output.exists(), "nothing is visible before finish");
//! out.finish()?;
//! let text = std::fs::read_to_string(&output)?;
//! assert_eq!(text, "row,output,base_value,prediction,a,b\n0,0,0,3,1,2\n1,0,0,7,3,4\n2,0,0,11,5,6\n");
//! assert_eq!(Table::read(&input)?.values, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
//!
//! // An error in a later chunk names the file's line, as reading the file whole does.
//! std::fs::write(&input, "a,b\n1,2\n3,4\n5,x\n")?;
//! let mut reader = TableReader::open(&input)?.chunk_rows(2);
//! assert!(reader.next_chunk().is_ok());
//! let err = reader.next_chunk().unwrap_err();
//! assert_eq!(err.message, "line 4, column 'b': 'x' is not a number");
//! assert_eq!(err, Table::read(&input).unwrap_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A dense table of numbers with column names: the file's f64 values, and the f32 values the
/// models read. A table may be one chunk of a longer file ([`TableReader`]): then `first_row`
/// says where in the file it starts, and messages and attribution rows count from there.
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
    /// The file's row (0-based, header not counted) that is this table's row 0: 0 for a whole
    /// file or a table made in memory, the rows of the chunks before it for a chunk.
    pub first_row: usize,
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

    /// Reads a CSV file whole (see the module doc).
    pub fn read(path: &Path) -> Result<Table> {
        TableReader::open(path)?.into_table()
    }

    /// Parses CSV bytes (see the module doc); `path` is used in messages.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Table> {
        TableReader::new(path, bytes)?.into_table()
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
        Ok(Table::of_exact(path.to_path_buf(), names, exact, 0))
    }

    /// The table of row-major f64 cells `exact` whose first row is the file's row `first_row`.
    fn of_exact(path: PathBuf, names: Vec<String>, exact: Vec<f64>, first_row: usize) -> Table {
        // Nearest rounding, as numpy's float64 -> float32 cast (not a direct decimal -> f32
        // parse, which can differ from it in the last bit).
        let values = exact.iter().map(|&v| v as f32).collect();
        Table { path, names, values, exact, first_row }
    }

    /// Fails unless the table has `expected` columns.
    pub fn expect_width(&self, expected: usize, what: &str) -> Result<()> {
        if self.width() != expected {
            return Err(width_error(&self.path, self.width(), expected, what));
        }
        Ok(())
    }

    /// Fails on the first missing, NaN or infinite value (for models without a missing-value
    /// rule, such as MLPs). Line numbers count the header as line 1 (and, in a chunk, the rows
    /// before it).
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
                    self.first_row + row + 2,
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

/// Cells a chunk reserves room for up front (1 MiB of f64); more are added as rows come
/// (doubling), so that what is reserved never exceeds what the file has shown: a whole-file
/// read of a wide table does not reserve gigabytes before its first row (4,096 rows of a
/// 3,000,001-column header once asked for 98 GB).
const PREALLOCATE_CELLS: usize = 1 << 17;

/// Reads a CSV table in chunks of rows: the header once, then [`Table`]s of at most
/// [`TableReader::chunk_rows`] rows each, in file order, so that memory is bounded by a chunk
/// rather than the file. Every chunk has the header's names, the file's path, and its
/// `first_row` in the file; errors name the file's line, whichever chunk it falls in, and are
/// the errors [`Table::read`] gives for the same file. After an error, or once the rows are
/// exhausted, no more chunks come. The reader is also an iterator of `Result<Table>`.
#[derive(Debug)]
pub struct TableReader<R = File> {
    path: PathBuf,
    names: Vec<String>,
    csv: csv::Reader<R>,
    record: csv::StringRecord,
    chunk_rows: usize,
    /// Rows handed out so far.
    rows: usize,
    /// The input's length in bytes, when it is a file.
    len: Option<u64>,
    done: bool,
}

impl TableReader<File> {
    /// Opens a CSV file and reads its header.
    pub fn open(path: &Path) -> Result<TableReader<File>> {
        TableReader::open_inner(path, None)
    }

    /// Opens a CSV file whose header must have `width` columns (what `what` takes), and fails
    /// with [`Table::expect_width`]'s message otherwise, before any row is read and before the
    /// header's names are copied out: a header of millions of columns costs its line only.
    pub fn open_width(path: &Path, width: usize, what: &str) -> Result<TableReader<File>> {
        TableReader::open_inner(path, Some((width, what)))
    }

    fn open_inner(path: &Path, width: Option<(usize, &str)>) -> Result<TableReader<File>> {
        let file = File::open(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
        let len = file.metadata().ok().map(|m| m.len());
        let mut reader = TableReader::new_inner(path, file, width)?;
        reader.len = len;
        Ok(reader)
    }
}

impl<R: Read> TableReader<R> {
    /// Cells per chunk when [`TableReader::chunk_rows`] is not called: chunks of as many rows
    /// as make this many cells (6 MiB of table, f64 and f32; 17,476 rows of 30 columns), so
    /// that a chunk's memory does not grow with the table's width.
    pub const DEFAULT_CHUNK_CELLS: usize = 1 << 19;

    /// Reads the header from `input`; `path` is used in messages.
    pub fn new(path: &Path, input: R) -> Result<TableReader<R>> {
        TableReader::new_inner(path, input, None)
    }

    /// Reads the header, checking its width against `width` (the expected count and what
    /// takes it) before the names are made.
    fn new_inner(path: &Path, input: R, width: Option<(usize, &str)>) -> Result<TableReader<R>> {
        let mut csv = csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(input);
        let header = csv.headers().map_err(|e| match e.kind() {
            csv::ErrorKind::Io(io) => Error::file(path, format!("cannot read: {io}")),
            _ => Error::file(path, format!("cannot read the header: {}", csv_message(&e))),
        })?;
        if header.iter().all(|s| s.trim().is_empty()) {
            return Err(Error::file(path, "empty file: expected a header of feature names"));
        }
        if let Some((expected, what)) = width.filter(|&(w, _)| w != header.len()) {
            return Err(width_error(path, header.len(), expected, what));
        }
        if let Some(i) = header.iter().position(|s| s.trim().is_empty()) {
            return Err(Error::file(path, format!("header: column {} has no name", i + 1)));
        }
        let names: Vec<String> = header.iter().map(|s| s.trim().to_string()).collect();
        let chunk_rows = (Self::DEFAULT_CHUNK_CELLS / names.len()).max(1);
        Ok(TableReader {
            path: path.to_path_buf(),
            names,
            csv,
            record: csv::StringRecord::new(),
            chunk_rows,
            rows: 0,
            len: None,
            done: false,
        })
    }

    /// Fails unless the header has `expected` columns, with [`Table::expect_width`]'s message:
    /// a table too wide or too narrow for its model is refused before any row is read.
    pub fn expect_width(&self, expected: usize, what: &str) -> Result<()> {
        if self.names.len() != expected {
            return Err(width_error(&self.path, self.names.len(), expected, what));
        }
        Ok(())
    }

    /// Sets the most rows per chunk (at least 1; `usize::MAX` reads the rest in one chunk).
    pub fn chunk_rows(mut self, rows: usize) -> TableReader<R> {
        self.chunk_rows = rows.max(1);
        self
    }

    /// The column names, from the header.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The file named in messages.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows handed out in chunks so far.
    pub fn rows_read(&self) -> usize {
        self.rows
    }

    /// Bytes of the input consumed so far (header included), for progress reports.
    pub fn bytes_read(&self) -> u64 {
        self.csv.position().byte()
    }

    /// The input's length in bytes, when it was opened as a file ([`TableReader::open`]).
    pub fn len_bytes(&self) -> Option<u64> {
        self.len
    }

    /// The next chunk of up to `chunk_rows` rows; `None` once every row has been handed out.
    /// Fails on a malformed row (naming its line) and when the file has no rows at all.
    pub fn next_chunk(&mut self) -> Result<Option<Table>> {
        if self.done {
            return Ok(None);
        }
        let chunk = self.read_chunk();
        if !matches!(chunk, Ok(Some(_))) {
            self.done = true;
        }
        chunk
    }

    /// Every remaining row as one table (what [`Table::read`] returns for a whole file).
    pub fn into_table(self) -> Result<Table> {
        let mut reader = self.chunk_rows(usize::MAX);
        let table = reader.next_chunk()?;
        table.ok_or_else(|| Error::file(&reader.path, "no rows after the header"))
    }

    fn read_chunk(&mut self) -> Result<Option<Table>> {
        let width = self.names.len();
        let mut exact = Vec::with_capacity(self.chunk_rows.saturating_mul(width).min(PREALLOCATE_CELLS));
        let mut rows = 0;
        while rows < self.chunk_rows {
            let more = self.csv.read_record(&mut self.record).map_err(|e| match e.kind() {
                csv::ErrorKind::Io(io) => Error::file(&self.path, format!("cannot read: {io}")),
                _ => Error::file(&self.path, csv_message(&e)),
            })?;
            if !more {
                break;
            }
            self.push_record(&mut exact)?;
            rows += 1;
        }
        if rows == 0 {
            return match self.rows {
                0 => Err(Error::file(&self.path, "no rows after the header")),
                _ => Ok(None),
            };
        }
        let first_row = self.rows;
        self.rows += rows;
        Ok(Some(Table::of_exact(self.path.clone(), self.names.clone(), exact, first_row)))
    }

    /// Appends the cells of the record just read to `exact`, as f64 (NaN where missing).
    fn push_record(&self, exact: &mut Vec<f64>) -> Result<()> {
        let (record, names) = (&self.record, &self.names);
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != names.len() {
            return Err(Error::file(
                &self.path,
                format!("line {line}: {} values, the header has {} columns", record.len(), names.len()),
            ));
        }
        for (name, cell) in names.iter().zip(record.iter()) {
            let cell = cell.trim();
            let v = if cell.is_empty() || cell.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                cell.parse::<f64>().map_err(|_| {
                    Error::file(&self.path, format!("line {line}, column '{name}': '{cell}' is not a number"))
                })?
            };
            exact.push(v);
        }
        Ok(())
    }
}

impl<R: Read> Iterator for TableReader<R> {
    type Item = Result<Table>;

    fn next(&mut self) -> Option<Result<Table>> {
        self.next_chunk().transpose()
    }
}

/// The error of a table of `width` columns where `what` (e.g. `the model (m.json)`) takes
/// `expected`: "`width` columns, but `what` takes `expected` features", about `path`.
pub fn width_error(path: &Path, width: usize, expected: usize, what: &str) -> Error {
    Error::file(path, format!("{width} columns, but {what} takes {expected} features"))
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

/// The columns an attribution table starts with, before one column per feature.
pub const ATTRIBUTION_COLUMNS: [&str; 4] = ["row", "output", "base_value", "prediction"];

/// An attribution table read back (what `embex explain-*` writes, for `embex plot`): the
/// feature names and every (row, output) line, in file order.
///
/// Checked once when read: the header is `row,output,base_value,prediction,<features>`
/// (at least one feature), `row` and `output` are whole numbers from 0 to 2^24, and no (row,
/// output) pair appears twice. Attributions, base values and predictions may be NaN (a
/// missing cell): whoever draws them decides what NaN means.
///
/// ```
/// use embex_io::table::Attributions;
/// # let dir = std::env::temp_dir().join(format!("embex-io-attr-doc-{}", std::process::id()));
/// # std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("phi.csv");
/// std::fs::write(&path, "row,output,base_value,prediction,a,b\n0,0,0.5,1,0.25,0.25\n1,0,0.5,0,-0.5,0\n")?;
/// let t = Attributions::read_csv(&path)?;
/// assert_eq!((t.rows.len(), t.outputs()), (2, 1));
/// assert_eq!(t.features, ["a", "b"]);
/// assert_eq!(t.rows[1].phi, [-0.5, 0.0]);
/// std::fs::write(&path, "row,output,base_value,prediction,a\n0,0,0,0,0\n0,0,0,0,0\n")?;
/// let err = Attributions::read_csv(&path).unwrap_err();
/// assert_eq!(err.message, "line 3: row 0, output 0 appears twice (first on line 2)");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Attributions {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Feature names, the columns after `prediction`.
    pub features: Vec<String>,
    /// Every line, in file order; each has one attribution per feature.
    pub rows: Vec<AttributionRow>,
}

/// Largest `row` or `output` index an attribution table may hold: 2^24, the largest whole
/// number every f32 reader of the table holds exactly.
pub const MAX_ATTRIBUTION_INDEX: usize = 1 << 24;

impl Attributions {
    /// Reads a CSV attribution table whole (see the type's doc).
    pub fn read_csv(path: &Path) -> Result<Attributions> {
        let t = Table::read(path)?;
        Attributions::from_cells(path, t.names, &t.exact, |i| format!("line {}", i + 2))
    }

    /// Parses CSV bytes as [`Attributions::read_csv`] reads a file; `path` is used in messages.
    pub fn parse_csv(path: &Path, bytes: &[u8]) -> Result<Attributions> {
        let t = Table::parse(path, bytes)?;
        Attributions::from_cells(path, t.names, &t.exact, |i| format!("line {}", i + 2))
    }

    /// Checks a table of `names` and row-major f64 `cells` (NaN where missing) read from
    /// `path`; `place(i)` names the table's row `i` in messages (`line 3`, `record 2`).
    pub fn from_cells(
        path: &Path,
        names: Vec<String>,
        cells: &[f64],
        place: impl Fn(usize) -> String,
    ) -> Result<Attributions> {
        let features = attribution_features(path, names)?;
        let width = ATTRIBUTION_COLUMNS.len() + features.len();
        let mut first_seen = std::collections::HashMap::new();
        let mut rows = Vec::with_capacity(cells.len() / width);
        for (i, line) in cells.chunks_exact(width).enumerate() {
            // chunks_exact of `width`, which is at least 5: the four leading cells exist.
            let (index, values) = line.split_at(2);
            let whole = |v: f64, column: &str| -> Result<usize> {
                if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= MAX_ATTRIBUTION_INDEX as f64 {
                    Ok(v as usize)
                } else {
                    Err(Error::file(
                        path,
                        format!("{}, column '{column}': {v} is not a whole number from 0 to 2^24", place(i)),
                    ))
                }
            };
            let (row, output) = (whole(index[0], "row")?, whole(index[1], "output")?);
            if let Some(first) = first_seen.insert((row, output), i) {
                return Err(Error::file(
                    path,
                    format!(
                        "{}: row {row}, output {output} appears twice (first on {})",
                        place(i),
                        place(first)
                    ),
                ));
            }
            let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            let (head, phi) = values.split_at(2);
            let head = f32s(head);
            rows.push(AttributionRow {
                row,
                output,
                base_value: head[0],
                prediction: head[1],
                phi: f32s(phi),
            });
        }
        Ok(Attributions { path: path.to_path_buf(), features, rows })
    }

    /// Number of outputs: one more than the largest `output` (0 for a table without rows).
    pub fn outputs(&self) -> usize {
        self.rows.iter().map(|r| r.output + 1).max().unwrap_or(0)
    }
}

/// The features of an attribution table's header `names`, or an error saying what it should be.
pub fn attribution_features(path: &Path, mut names: Vec<String>) -> Result<Vec<String>> {
    let leading = ATTRIBUTION_COLUMNS.len();
    if names.len() <= leading || names[..leading] != ATTRIBUTION_COLUMNS {
        let shown: Vec<&str> = names.iter().take(leading + 1).map(String::as_str).collect();
        let more = if names.len() > leading + 1 { ",..." } else { "" };
        return Err(Error::file(
            path,
            format!(
                "not an attribution table: the columns are '{}{more}', expected \
                 'row,output,base_value,prediction,<features>' (what embex explain-* writes)",
                shown.join(",")
            ),
        ));
    }
    Ok(names.split_off(leading))
}

/// Renders attribution rows in the CLI's output format.
pub fn render_attributions(features: &[String], rows: &[AttributionRow]) -> String {
    let mut s = String::with_capacity(64 + rows.len() * (features.len() + 4) * 12);
    push_header(&mut s, features);
    push_rows(&mut s, rows);
    s
}

/// Appends the attribution table's header line.
fn push_header(s: &mut String, features: &[String]) {
    s.push_str("row,output,base_value,prediction");
    for f in features {
        s.push(',');
        s.push_str(&csv_field(f));
    }
    s.push('\n');
}

/// Appends one line per attribution row (f32 values in their shortest round-trip form).
fn push_rows(s: &mut String, rows: &[AttributionRow]) {
    use std::fmt::Write as _;
    for r in rows {
        let _ = write!(s, "{},{},{},{}", r.row, r.output, r.base_value, r.prediction);
        for v in &r.phi {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
}

pub(crate) fn csv_field(name: &str) -> String {
    if name.contains([',', '"', '\n']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// An attribution table written as CSV chunk by chunk: the bytes [`render_attributions`] gives
/// for all the rows at once, in an [`AtomicFile`], so nothing appears at the destination until
/// [`CsvAttributionWriter::finish`] (and nothing at all if the writer is dropped before).
#[derive(Debug)]
pub struct CsvAttributionWriter {
    file: AtomicFile,
}

impl CsvAttributionWriter {
    /// Starts the table at `path` (a temporary file beside it) with the header of `features`.
    pub fn create(path: &Path, features: &[String]) -> Result<CsvAttributionWriter> {
        let mut file = AtomicFile::create(path)?;
        let mut header = String::new();
        push_header(&mut header, features);
        file.write_bytes(header.as_bytes())?;
        Ok(CsvAttributionWriter { file })
    }

    /// Appends `rows` (in the order given).
    pub fn write_rows(&mut self, rows: &[AttributionRow]) -> Result<()> {
        self.write_lines(&CsvLines::render(rows))
    }

    /// Appends lines rendered by [`CsvLines::render`] (on any thread).
    pub fn write_lines(&mut self, lines: &CsvLines) -> Result<()> {
        self.file.write_bytes(lines.0.as_bytes())
    }

    /// Completes the file and moves it to its destination.
    pub fn finish(self) -> Result<()> {
        self.file.commit()
    }
}

/// Attribution rows rendered as the CSV lines [`CsvAttributionWriter`] writes for them, so that
/// worker threads can format their blocks while one thread writes the file in order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CsvLines(String);

impl CsvLines {
    /// The lines of `rows`, as [`render_attributions`] prints them after its header.
    pub fn render(rows: &[AttributionRow]) -> CsvLines {
        let mut s = String::with_capacity(rows.len() * (rows.first().map_or(0, |r| r.phi.len()) + 4) * 12);
        push_rows(&mut s, rows);
        CsvLines(s)
    }

    /// The text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// A file that appears at its destination only when complete: written to a temporary file in
/// the destination's folder (`.<name>.tmp<pid>.<n>`), synced and renamed over the destination
/// by [`AtomicFile::commit`]. Dropped without a commit (an error, a panic), it removes the
/// temporary file, so a failed run leaves neither a partial output nor a stray file.
///
/// A destination that exists and is not a regular file (`/dev/null`, `/dev/stdout`, a named
/// pipe) is written directly: a rename would replace the device or pipe itself with a regular
/// file (for root, `/dev/null` included), and a stream has no partial file to hold back.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    /// The temporary file; `None` when the destination is written directly.
    tmp: Option<PathBuf>,
    /// `None` once committed.
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary file for `path`.
    pub fn create(path: &Path) -> Result<AtomicFile> {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = path.file_name().ok_or_else(|| Error::file(path, "not a file name"))?;
        let cannot = |e: std::io::Error| Error::file(path, format!("cannot write: {e}"));
        match std::fs::metadata(path) {
            Ok(m) if !m.is_file() => {
                let file = std::fs::OpenOptions::new().write(true).open(path).map_err(cannot)?;
                let file = Some(BufWriter::with_capacity(1 << 16, file));
                return Ok(AtomicFile { path: path.to_path_buf(), tmp: None, file });
            }
            _ => {}
        }
        let n = COUNT.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{}.tmp{}.{n}", name.to_string_lossy(), std::process::id()));
        let file = File::create(&tmp).map_err(cannot)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp: Some(tmp),
            file: Some(BufWriter::with_capacity(1 << 16, file)),
        })
    }

    /// The destination.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `bytes`; an I/O error names the destination.
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<()> {
        self.write_all(bytes).map_err(|e| Error::file(&self.path, format!("cannot write: {e}")))
    }

    /// Flushes and syncs the temporary file and renames it over the destination (a destination
    /// written directly is only flushed).
    pub fn commit(mut self) -> Result<()> {
        let file = self.file.take();
        let done = || -> std::io::Result<()> {
            let file = file.ok_or_else(|| std::io::Error::other("already committed"))?;
            let file = file.into_inner().map_err(|e| e.into_error())?;
            match &self.tmp {
                Some(tmp) => {
                    file.sync_all()?;
                    std::fs::rename(tmp, &self.path)
                }
                None => Ok(()),
            }
        };
        done().map_err(|e| {
            if let Some(tmp) = &self.tmp {
                let _ = std::fs::remove_file(tmp);
            }
            Error::file(&self.path, format!("cannot write: {e}"))
        })
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match &mut self.file {
            Some(f) => f.write_all(buf),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().map_or(Ok(()), Write::flush)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(file) = self.file.take() {
            drop(file.into_parts()); // close without flushing what is about to be removed
            if let Some(tmp) = &self.tmp {
                let _ = std::fs::remove_file(tmp);
            }
        }
    }
}

/// Writes `contents` to `path` atomically: a temporary file beside it, then a rename
/// ([`AtomicFile`]).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    file.write_bytes(contents)?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every chunk length gives the whole read's cells, row numbers and (first) error.
    #[test]
    fn chunks_give_the_whole_read_cells_and_errors() {
        let inputs: [&[u8]; 12] = [
            b"a,b\n1,2\n3,4\n5,6\n7,8\n9,10\n",
            b"a,b\n1,\nnan,NaN\n 5 , 6 \n\n7,8\n",
            b"a,b\r\n1,2\r\n3,4",
            b"a,b\n1,2\n3,4\n5,x\n7,8\n",
            b"a,b\n1,2\n3,4\n5,6\n7\n",
            b"a,b\n1,2\n3,4\n5,6,7\n",
            b"a,b\n1,2\n3,\xff\n",
            b"a,b\n",
            b"",
            b"a,\n1,2\n",
            b"\"a\nb\",c\n1,2\n\"3\",\"4\n\"\n",
            b"a,b\n1,2\n\"3,4\n",
        ];
        let path = Path::new("t.csv");
        for input in inputs {
            let whole = Table::parse(path, input);
            for n in 1..=7 {
                let chunks: Result<Vec<Table>> = match TableReader::new(path, input) {
                    Ok(r) => r.chunk_rows(n).collect(),
                    Err(e) => Err(e),
                };
                let text = String::from_utf8_lossy(input);
                match (&whole, chunks) {
                    (Ok(w), Ok(chunks)) => {
                        let exact: Vec<f64> = chunks.iter().flat_map(|c| c.exact.clone()).collect();
                        let values: Vec<f32> = chunks.iter().flat_map(|c| c.values.clone()).collect();
                        assert_eq!(exact.len(), w.exact.len(), "{text:?} in chunks of {n}");
                        assert!(exact.iter().zip(&w.exact).all(|(a, b)| a.to_bits() == b.to_bits()));
                        assert!(values.iter().zip(&w.values).all(|(a, b)| a.to_bits() == b.to_bits()));
                        let mut next = 0;
                        for c in &chunks {
                            assert_eq!((c.first_row, &c.names), (next, &w.names));
                            assert!(c.rows() <= n && c.rows() > 0);
                            next += c.rows();
                        }
                    }
                    (Err(w), Err(e)) => assert_eq!(&e, w, "{text:?} in chunks of {n}"),
                    (w, c) => panic!("{text:?} in chunks of {n}: whole {w:?}, chunks {c:?}"),
                }
            }
        }
    }

    /// No more chunks after an error (the CLI stops at the first).
    #[test]
    fn no_chunk_after_an_error() {
        let mut r = TableReader::new(Path::new("t.csv"), &b"a\n1\nx\n2\n"[..]).unwrap().chunk_rows(1);
        assert!(r.next_chunk().unwrap().is_some());
        assert!(r.next_chunk().is_err());
        assert!(r.next_chunk().unwrap().is_none());
    }

    #[test]
    fn csv_writer_in_chunks_writes_render_attributions_bytes() {
        let dir = std::env::temp_dir().join(format!("embex-io-csv-writer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let features: Vec<String> = vec!["x".into(), "y, z".into()];
        let rows: Vec<AttributionRow> = (0..11)
            .map(|i| AttributionRow {
                row: i,
                output: i % 3,
                base_value: 0.1,
                prediction: i as f32 / 3.0,
                phi: vec![i as f32 * 1e-7, -1.5e30],
            })
            .collect();
        let path = dir.join("phi.csv");
        for n in [1, 4, 11] {
            let mut w = CsvAttributionWriter::create(&path, &features).unwrap();
            for c in rows.chunks(n) {
                w.write_rows(c).unwrap();
            }
            w.finish().unwrap();
            assert_eq!(std::fs::read_to_string(&path).unwrap(), render_attributions(&features, &rows));
        }
        // Dropped before finish: no output, no temporary file.
        std::fs::remove_file(&path).unwrap();
        let mut w = CsvAttributionWriter::create(&path, &features).unwrap();
        w.write_rows(&rows).unwrap();
        drop(w);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_device_destination_is_written_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let null = Path::new("/dev/null");
        write_atomic(null, b"row,output\n").unwrap();
        let mut file = AtomicFile::create(null).unwrap();
        file.write_bytes(b"dropped without a commit").unwrap();
        drop(file);
        // A rename over it (which root may do) would leave a regular file here.
        assert!(std::fs::metadata(null).unwrap().file_type().is_char_device());
    }

    #[test]
    fn a_folder_destination_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("embex-atomic-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = AtomicFile::create(&dir).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: cannot write: ", dir.display())), "{e}");
        assert!(std::fs::read_dir(dir.parent().unwrap()).unwrap().all(|f| {
            !f.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(&format!(".{}.tmp", dir.file_name().unwrap().to_string_lossy()))
        }));
        std::fs::remove_dir(&dir).unwrap();
    }
}
