//! Parquet output (feature `parquet`): attribution tables and decoded records as Parquet files,
//! with the same columns as their CSV and JSON-lines forms.
//!
//! - [`write_attributions`]: `row`, `output` (INT64), `base_value`, `prediction` and one column
//!   per input feature, named as the feature (FLOAT), one row per (row, output) in the order
//!   given, as [`crate::table::render_attributions`]'s CSV. [`ParquetAttributionWriter`] writes
//!   the same table chunk by chunk, a row group per chunk, for inputs read in chunks.
//! - [`write_records`]: the columns of [`RecordColumns`] (its doc lists them).
//!
//! Every f32 is stored as the FLOAT it is (the CSV prints the same f32 in its shortest
//! round-trip form), unsigned integers as INT32 with an unsigned integer logical type (pyarrow,
//! polars and DataFusion read them as `uint32`, `uint16`, `uint8`), strings as UTF-8 byte arrays,
//! nullable columns as OPTIONAL. Pages are uncompressed (no codec is built), in row groups of
//! at most [`ROW_GROUP_ROWS`] rows. The file is written like [`crate::table::write_atomic`]: a
//! temporary file beside it ([`AtomicFile`]), then a rename, so a failed run leaves nothing
//! behind.
//!
//! ```
//! use embex_io::table::AttributionRow;
//! # let dir = std::env::temp_dir().join(format!("embex-io-parquet-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("phi.parquet");
//! let rows = [AttributionRow { row: 0, output: 0, base_value: 0.5, prediction: 1.0, phi: vec![0.25, 0.25] }];
//! embex_io::parquet::write_attributions(&path, &["x".into(), "y".into()], &rows)?;
//! let bytes = std::fs::read(&path).unwrap();
//! assert!(bytes.starts_with(b"PAR1") && bytes.ends_with(b"PAR1"));
//! // Two tables' columns may not share a name: Parquet readers need distinct names.
//! let err = embex_io::parquet::write_attributions(&path, &["row".into(), "y".into()], &rows);
//! assert!(err.unwrap_err().message.contains("'row' appears twice"));
//! # Ok::<(), embex_io::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::frames::{Column, ColumnValues, RecordColumns};
use crate::table::{AtomicFile, AttributionRow, Attributions, write_atomic};
use ::parquet::basic::{LogicalType, Repetition, Type as PhysicalType};
use ::parquet::data_type::{BoolType, ByteArray, ByteArrayType, FloatType, Int32Type, Int64Type};
use ::parquet::errors::ParquetError;
use ::parquet::file::properties::WriterProperties;
use ::parquet::file::writer::{SerializedColumnWriter, SerializedFileWriter};
use ::parquet::schema::types::Type;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

/// Most rows in one row group (parquet-rs's default).
pub const ROW_GROUP_ROWS: usize = 1 << 20;

pub use crate::stream::is_parquet;

/// Writes attribution rows (see the module doc) to `path`. Fails, writing nothing, when a
/// row's attributions are not one per feature or a feature is named like another column.
pub fn write_attributions(path: &Path, features: &[String], rows: &[AttributionRow]) -> Result<()> {
    check_phi(path, features.len(), rows)?;
    let mut writer = ParquetAttributionWriter::create(path, features)?;
    writer.write_rows(rows)?;
    writer.finish()
}

/// Fails unless every row has one attribution per feature.
fn check_phi(path: &Path, features: usize, rows: &[AttributionRow]) -> Result<()> {
    match rows.iter().find(|r| r.phi.len() != features) {
        Some(r) => Err(Error::file(
            path,
            format!(
                "row {} output {}: {} attributions for {} features",
                r.row,
                r.output,
                r.phi.len(),
                features
            ),
        )),
        None => Ok(()),
    }
}

/// An attribution table (see the module doc) written as Parquet chunk by chunk: the bytes
/// [`write_attributions`] gives for all the rows at once. Rows are gathered, as columns, into
/// row groups of [`ROW_GROUP_ROWS`] (the whole-table writer's groups), each written as soon as
/// it is full, so memory holds at most one group's columns (`ROW_GROUP_ROWS * (24 + 4 *
/// features)` bytes) whatever the table's length. The file is an [`AtomicFile`] and appears at
/// the destination, complete, at [`ParquetAttributionWriter::finish`].
///
/// ```
/// use embex_io::parquet::{ParquetAttributionWriter, write_attributions};
/// use embex_io::table::AttributionRow;
/// # let dir = std::env::temp_dir().join(format!("embex-io-parquet-writer-doc-{}", std::process::id()));
/// # std::fs::create_dir_all(&dir).unwrap();
/// let rows: Vec<AttributionRow> = (0..3)
///     .map(|row| AttributionRow { row, output: 0, base_value: 0.5, prediction: 1.0, phi: vec![0.5] })
///     .collect();
/// let (chunked, whole) = (dir.join("chunked.parquet"), dir.join("whole.parquet"));
/// let mut w = ParquetAttributionWriter::create(&chunked, &["x".into()])?;
/// for chunk in rows.chunks(2) {
///     w.write_rows(chunk)?;
/// }
/// assert!(!chunked.exists(), "nothing is visible before finish");
/// w.finish()?;
/// write_attributions(&whole, &["x".into()], &rows)?;
/// assert_eq!(std::fs::read(&chunked).unwrap(), std::fs::read(&whole).unwrap());
/// # Ok::<(), embex_io::Error>(())
/// ```
pub struct ParquetAttributionWriter {
    path: std::path::PathBuf,
    writer: SerializedFileWriter<AtomicFile>,
    group_rows: usize,
    /// The rows of the group being gathered, column by column.
    pending: PendingGroup,
}

/// Attribution rows gathered as the columns of one row group.
#[derive(Debug, Default)]
struct PendingGroup {
    row: Vec<i64>,
    output: Vec<i64>,
    base_value: Vec<f32>,
    prediction: Vec<f32>,
    /// One column per feature.
    phi: Vec<Vec<f32>>,
}

impl PendingGroup {
    fn len(&self) -> usize {
        self.row.len()
    }

    fn push(&mut self, r: &AttributionRow) {
        self.row.push(i64::try_from(r.row).unwrap_or(i64::MAX));
        self.output.push(i64::try_from(r.output).unwrap_or(i64::MAX));
        self.base_value.push(r.base_value);
        self.prediction.push(r.prediction);
        for (column, &v) in self.phi.iter_mut().zip(&r.phi) {
            column.push(v);
        }
    }

    /// The columns in schema order.
    fn columns(&self) -> Vec<ColumnValues<'_>> {
        let mut columns = vec![
            ColumnValues::I64(&self.row),
            ColumnValues::I64(&self.output),
            ColumnValues::F32(&self.base_value),
            ColumnValues::F32(&self.prediction),
        ];
        columns.extend(self.phi.iter().map(|v| ColumnValues::F32(v)));
        columns
    }

    fn clear(&mut self) {
        self.row.clear();
        self.output.clear();
        self.base_value.clear();
        self.prediction.clear();
        self.phi.iter_mut().for_each(Vec::clear);
    }
}

impl std::fmt::Debug for ParquetAttributionWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParquetAttributionWriter").field("path", &self.path).finish_non_exhaustive()
    }
}

impl ParquetAttributionWriter {
    /// Starts the table at `path` (a temporary file beside it) with one column per feature.
    /// Fails, writing nothing, when a feature is named like another column.
    pub fn create(path: &Path, features: &[String]) -> Result<ParquetAttributionWriter> {
        Self::with_group_rows(path, features, ROW_GROUP_ROWS)
    }

    /// [`ParquetAttributionWriter::create`] with row groups of `group_rows` rows (for tests of
    /// the group boundaries on small tables).
    fn with_group_rows(
        path: &Path,
        features: &[String],
        group_rows: usize,
    ) -> Result<ParquetAttributionWriter> {
        let mut names: Vec<&str> = ATTRIBUTION_INDEX_COLUMNS.to_vec();
        names.extend(features.iter().map(String::as_str));
        check_names(path, names.iter().copied())?;
        let kinds =
            [ColumnValues::I64(&[]), ColumnValues::I64(&[]), ColumnValues::F32(&[]), ColumnValues::F32(&[])];
        let mut columns: Vec<Column<'_>> =
            names.iter().zip(kinds).map(|(n, values)| Column { name: n.to_string(), values }).collect();
        columns.extend(features.iter().map(|n| Column { name: n.clone(), values: ColumnValues::F32(&[]) }));
        let file = AtomicFile::create(path)?;
        let writer = new_writer(file, &columns, group_rows).map_err(|e| cannot_write(path, &e))?;
        let pending = PendingGroup { phi: vec![Vec::new(); features.len()], ..PendingGroup::default() };
        Ok(ParquetAttributionWriter {
            path: path.to_path_buf(),
            writer,
            group_rows: group_rows.max(1),
            pending,
        })
    }

    /// Appends `rows` (in the order given), writing each row group as it fills; fails when a
    /// row's attributions are not one per feature.
    pub fn write_rows(&mut self, rows: &[AttributionRow]) -> Result<()> {
        check_phi(&self.path, self.pending.phi.len(), rows)?;
        for r in rows {
            self.pending.push(r);
            if self.pending.len() == self.group_rows {
                self.flush_group()?;
            }
        }
        Ok(())
    }

    /// Writes the rows gathered so far as one row group.
    fn flush_group(&mut self) -> Result<()> {
        let n = self.pending.len();
        write_group(&mut self.writer, &self.pending.columns(), 0..n)
            .map_err(|e| cannot_write(&self.path, &e))?;
        self.pending.clear();
        Ok(())
    }

    /// Writes the last row group and the footer, and moves the file to its destination.
    pub fn finish(mut self) -> Result<()> {
        if self.pending.len() > 0 {
            self.flush_group()?;
        }
        let file = self.writer.into_inner().map_err(|e| cannot_write(&self.path, &e))?;
        file.commit()
    }
}

/// The interaction table of [`crate::interactions`] as Parquet: `row`, `output` (INT64),
/// `feature` (UTF-8) and one FLOAT column per feature; each [`ParquetInteractionWriter::write_rows`]
/// call is one row group (the caller's chunk), so memory holds one chunk's columns.
pub struct ParquetInteractionWriter {
    path: std::path::PathBuf,
    writer: SerializedFileWriter<AtomicFile>,
}

impl std::fmt::Debug for ParquetInteractionWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParquetInteractionWriter").field("path", &self.path).finish_non_exhaustive()
    }
}

impl ParquetInteractionWriter {
    /// Starts the table at `path` (a temporary file beside it). Fails, writing nothing, when a
    /// feature is named like another column.
    pub fn create(path: &Path, features: &[String]) -> Result<ParquetInteractionWriter> {
        let mut names: Vec<&str> = vec!["row", "output", "feature"];
        names.extend(features.iter().map(String::as_str));
        check_names(path, names.iter().copied())?;
        let mut columns = vec![
            Column { name: "row".into(), values: ColumnValues::I64(&[]) },
            Column { name: "output".into(), values: ColumnValues::I64(&[]) },
            Column { name: "feature".into(), values: ColumnValues::Str(&[]) },
        ];
        columns.extend(features.iter().map(|n| Column { name: n.clone(), values: ColumnValues::F32(&[]) }));
        let file = AtomicFile::create(path)?;
        let writer = new_writer(file, &columns, ROW_GROUP_ROWS).map_err(|e| cannot_write(path, &e))?;
        Ok(ParquetInteractionWriter { path: path.to_path_buf(), writer })
    }

    /// The destination.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `rows` as one row group (nothing for no rows); `features` names the feature
    /// column's values.
    pub fn write_rows(
        &mut self,
        features: &[String],
        rows: &[crate::interactions::InteractionRow],
    ) -> Result<()> {
        if rows.is_empty() {
            return Ok(());
        }
        let index = |f: fn(&crate::interactions::InteractionRow) -> usize| -> Vec<i64> {
            rows.iter().map(|r| i64::try_from(f(r)).unwrap_or(i64::MAX)).collect()
        };
        let (row, output) = (index(|r| r.row), index(|r| r.output));
        let feature: Vec<&str> =
            rows.iter().map(|r| features.get(r.feature).map_or("", String::as_str)).collect();
        let values: Vec<Vec<f32>> = (0..features.len())
            .map(|j| rows.iter().map(|r| r.values.get(j).copied().unwrap_or(f32::NAN)).collect())
            .collect();
        let mut columns =
            vec![ColumnValues::I64(&row), ColumnValues::I64(&output), ColumnValues::Str(&feature)];
        columns.extend(values.iter().map(|v| ColumnValues::F32(v)));
        write_group(&mut self.writer, &columns, 0..rows.len()).map_err(|e| cannot_write(&self.path, &e))
    }

    /// Writes the footer and moves the file to its destination.
    pub fn finish(self) -> Result<()> {
        let file = self.writer.into_inner().map_err(|e| cannot_write(&self.path, &e))?;
        file.commit()
    }
}

/// Reads an attribution table written by [`write_attributions`] (or any Parquet file of the
/// same columns: whole numbers or floats, nullable or not, a null read as NaN), checked as
/// [`Attributions`] says; messages name a line as `record <n>`, counting from 1. Files over
/// [`crate::limits::MAX_FILE_BYTES`] are refused before they are read.
///
/// ```
/// use embex_io::table::AttributionRow;
/// # let dir = std::env::temp_dir().join(format!("embex-io-parquet-read-doc-{}", std::process::id()));
/// # std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("phi.parquet");
/// let rows = [AttributionRow { row: 0, output: 1, base_value: 0.5, prediction: 1.0, phi: vec![0.25, 0.25] }];
/// embex_io::parquet::write_attributions(&path, &["x".into(), "y".into()], &rows)?;
/// let t = embex_io::parquet::read_attributions(&path)?;
/// assert_eq!((t.features, t.rows), (vec!["x".to_string(), "y".to_string()], rows.to_vec()));
/// # Ok::<(), embex_io::Error>(())
/// ```
pub fn read_attributions(path: &Path) -> Result<Attributions> {
    parse_attributions(path, crate::limits::read_file(path, crate::limits::MAX_FILE_BYTES)?)
}

/// [`read_attributions`] of a file's bytes; `path` names it in messages. A file the parquet
/// crate cannot decode is an error, never a panic (the crate panics on some malformed files;
/// those panics are caught and reported as the error).
pub fn parse_attributions(path: &Path, bytes: Vec<u8>) -> Result<Attributions> {
    let bytes = bytes::Bytes::from(bytes);
    let decoded = without_panics(|| decode_attributions(path, bytes));
    let (names, cells) = decoded.map_err(|message| {
        Error::file(path, format!("not a readable Parquet file: the reader failed ({message})"))
    })??;
    Attributions::from_cells(path, names, &cells, |i| format!("record {}", i + 1))
}

/// The column names and row-major cells of the Parquet attribution table in `file`.
fn decode_attributions(path: &Path, file: bytes::Bytes) -> Result<(Vec<String>, Vec<f64>)> {
    use ::parquet::file::reader::{FileReader, SerializedFileReader};
    let file_len = file.len();
    use ::parquet::record::Field;
    let not_parquet = |e: ParquetError| Error::file(path, format!("not a readable Parquet file: {e}"));
    let reader = SerializedFileReader::new(file).map_err(not_parquet)?;
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let width = names.len();
    // The header is checked before any row is decoded.
    crate::table::attribution_features(path, names.clone())?;
    check_amplification(path, &reader, width, file_len)?;
    let rows = reader.metadata().file_metadata().num_rows();
    let mut cells = Vec::with_capacity(usize::try_from(rows).unwrap_or(0).min(1 << 20).saturating_mul(width));
    for (i, row) in reader.get_row_iter(None).map_err(not_parquet)?.enumerate() {
        let row = row.map_err(not_parquet)?;
        let columns = row.get_column_iter();
        let before = cells.len();
        for ((_, field), name) in columns.zip(&names) {
            let v = match field {
                Field::Null => f64::NAN,
                Field::Float(v) => f64::from(*v),
                Field::Double(v) => *v,
                Field::Long(v) => *v as f64,
                Field::Int(v) => f64::from(*v),
                Field::UInt(v) => f64::from(*v),
                Field::ULong(v) => *v as f64,
                Field::Short(v) => f64::from(*v),
                Field::UShort(v) => f64::from(*v),
                Field::Byte(v) => f64::from(*v),
                Field::UByte(v) => f64::from(*v),
                other => {
                    return Err(Error::file(
                        path,
                        format!("record {}, column '{name}': {other} is not a number", i + 1),
                    ));
                }
            };
            cells.push(v);
        }
        if cells.len() - before != width {
            return Err(Error::file(path, format!("record {}: not one value per column", i + 1)));
        }
    }
    if cells.is_empty() {
        return Err(Error::file(path, "no rows"));
    }
    Ok((names, cells))
}

/// Runs `f`, returning the message of a panic in it instead of unwinding, and without the
/// panic's report on stderr: the parquet crate panics on some malformed files where it should
/// return an error (a negative column offset, a dictionary page that is missing), and a reader
/// of outside data answers with one line. Panics on other threads are reported as before.
fn without_panics<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    use std::cell::Cell;
    thread_local! {
        static QUIET: Cell<bool> = const { Cell::new(false) };
    }
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                previous(info);
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    result.map_err(|payload| {
        let text = payload.downcast_ref::<&str>().map(|s| s.to_string());
        text.or_else(|| payload.downcast_ref::<String>().cloned()).unwrap_or_else(|| "a panic".to_string())
    })
}

/// Decoded values an attribution table may hold per byte of its file (and at least
/// [`MIN_CELLS`]): a few bytes of run-length or dictionary encoding can declare billions of
/// values, so memory is held to the file's size before anything is decoded.
pub const CELLS_PER_BYTE: usize = 64;

/// Values any attribution table may hold, whatever its size (16 Mi: 128 MiB decoded).
pub const MIN_CELLS: usize = 1 << 24;

/// Refuses a file whose declared rows, data pages or dictionaries would decode to more than
/// [`CELLS_PER_BYTE`] values per byte of the file: the row groups' row counts times the
/// columns, every data page's values against its row group's rows (a flat table has one value
/// per row and column), and every dictionary's entries against its page's bytes (a dictionary
/// value takes at least one bit; the decoder allocates the declared count up front).
fn check_amplification(
    path: &Path,
    reader: &::parquet::file::reader::SerializedFileReader<bytes::Bytes>,
    width: usize,
    file_len: usize,
) -> Result<()> {
    use ::parquet::column::page::Page;
    use ::parquet::file::reader::FileReader;
    let not_parquet = |e: ParquetError| Error::file(path, format!("not a readable Parquet file: {e}"));
    let budget = file_len.saturating_mul(CELLS_PER_BYTE).max(MIN_CELLS);
    let groups = reader.metadata().row_groups();
    let rows = groups
        .iter()
        .try_fold(0usize, |acc, g| usize::try_from(g.num_rows()).ok().map(|r| acc.saturating_add(r)));
    let Some(rows) = rows else {
        return Err(Error::file(path, "not a readable Parquet file: a row group has a negative row count"));
    };
    if rows.saturating_mul(width) > budget {
        return Err(Error::file(
            path,
            format!(
                "declares {rows} rows of {width} columns, more than {CELLS_PER_BYTE} values per byte of its {file_len} bytes"
            ),
        ));
    }
    for (i, g) in groups.iter().enumerate() {
        let group_rows = usize::try_from(g.num_rows()).unwrap_or(0);
        let group = reader.get_row_group(i).map_err(not_parquet)?;
        for c in 0..group.num_columns() {
            let mut pages = group.get_column_page_reader(c).map_err(not_parquet)?;
            while let Some(page) = pages.get_next_page().map_err(not_parquet)? {
                let (values, bytes, limit, what) = match &page {
                    Page::DictionaryPage { buf, num_values, .. } => {
                        (*num_values as usize, buf.len(), buf.len().saturating_mul(8), "dictionary")
                    }
                    Page::DataPage { buf, num_values, .. } | Page::DataPageV2 { buf, num_values, .. } => {
                        (*num_values as usize, buf.len(), group_rows, "data page")
                    }
                };
                if values > limit {
                    return Err(Error::file(
                        path,
                        format!(
                            "row group {i}, column {c}: a {what} of {bytes} bytes declares {values} values (at most {limit})"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The columns before the features' in an attribution table.
const ATTRIBUTION_INDEX_COLUMNS: [&str; 4] = ["row", "output", "base_value", "prediction"];

fn cannot_write(path: &Path, e: &ParquetError) -> Error {
    Error::file(path, format!("cannot write Parquet: {e}"))
}

/// Fails when two columns share a name (Parquet readers need distinct names).
fn check_names<'a>(path: &Path, names: impl IntoIterator<Item = &'a str>) -> Result<()> {
    let mut seen = std::collections::BTreeSet::new();
    match names.into_iter().find(|n| !seen.insert(*n)) {
        Some(n) => Err(Error::file(
            path,
            format!("column name '{n}' appears twice; Parquet readers need distinct names"),
        )),
        None => Ok(()),
    }
}

/// Writes decoded records' columns (see [`RecordColumns`]) to `path`.
pub fn write_records(path: &Path, records: &RecordColumns) -> Result<()> {
    write_columns(path, &records.columns())
}

/// Writes a table of named columns to `path`. Fails, writing nothing, when the columns differ in
/// length or two share a name.
pub fn write_columns(path: &Path, columns: &[Column<'_>]) -> Result<()> {
    let rows = columns.first().map_or(0, |c| c.values.len());
    if let Some(c) = columns.iter().find(|c| c.values.len() != rows) {
        return Err(Error::file(
            path,
            format!("column '{}' has {} rows, not {rows}", c.name, c.values.len()),
        ));
    }
    check_names(path, columns.iter().map(|c| c.name.as_str()))?;
    let bytes = encode(columns, rows, ROW_GROUP_ROWS).map_err(|e| cannot_write(path, &e))?;
    write_atomic(path, &bytes)
}

/// The Parquet file of `columns` (each `rows` long) in row groups of `group_rows`, in memory.
fn encode(
    columns: &[Column<'_>],
    rows: usize,
    group_rows: usize,
) -> std::result::Result<Vec<u8>, ParquetError> {
    let mut writer = new_writer(Vec::new(), columns, group_rows)?;
    let values: Vec<ColumnValues<'_>> = columns.iter().map(|c| c.values).collect();
    for start in (0..rows).step_by(group_rows.max(1)) {
        write_group(&mut writer, &values, start..(start + group_rows).min(rows))?;
    }
    writer.into_inner()
}

/// A file writer into `sink` with the schema of `columns` (their names and kinds; their values
/// are not read).
fn new_writer<W: std::io::Write + Send>(
    sink: W,
    columns: &[Column<'_>],
    group_rows: usize,
) -> std::result::Result<SerializedFileWriter<W>, ParquetError> {
    let fields = columns.iter().map(|c| field(c).map(Arc::new)).collect::<std::result::Result<_, _>>()?;
    let schema = Arc::new(Type::group_type_builder("schema").with_fields(fields).build()?);
    let properties = Arc::new(
        WriterProperties::builder()
            .set_created_by(format!("embex {}", env!("CARGO_PKG_VERSION")))
            .set_max_row_group_row_count(Some(group_rows))
            .build(),
    );
    SerializedFileWriter::new(sink, schema, properties)
}

/// Writes rows `range` of every column (in schema order) as one row group.
fn write_group<W: std::io::Write + Send>(
    writer: &mut SerializedFileWriter<W>,
    columns: &[ColumnValues<'_>],
    range: Range<usize>,
) -> std::result::Result<(), ParquetError> {
    let mut group = writer.next_row_group()?;
    for values in columns {
        let mut w = group.next_column()?.ok_or_else(|| ParquetError::General("schema ended early".into()))?;
        write_chunk(&mut w, values, range.clone())?;
        w.close()?;
    }
    group.close()?;
    Ok(())
}

/// The schema field of a column: its physical type, logical type and whether it is nullable.
fn field(c: &Column<'_>) -> std::result::Result<Type, ParquetError> {
    use ColumnValues as V;
    let unsigned = |bits| Some(LogicalType::integer(bits, false));
    let (physical, logical, repetition) = match c.values {
        V::I64(_) => (PhysicalType::INT64, None, Repetition::REQUIRED),
        V::U32(_) => (PhysicalType::INT32, unsigned(32), Repetition::REQUIRED),
        V::U16(_) => (PhysicalType::INT32, unsigned(16), Repetition::REQUIRED),
        V::OptU8(_) => (PhysicalType::INT32, unsigned(8), Repetition::OPTIONAL),
        V::F32(_) => (PhysicalType::FLOAT, None, Repetition::REQUIRED),
        V::OptF32(_) => (PhysicalType::FLOAT, None, Repetition::OPTIONAL),
        V::Str(_) => (PhysicalType::BYTE_ARRAY, Some(LogicalType::String), Repetition::REQUIRED),
        V::Bool(_) => (PhysicalType::BOOLEAN, None, Repetition::REQUIRED),
    };
    Type::primitive_type_builder(&c.name, physical)
        .with_repetition(repetition)
        .with_logical_type(logical)
        .build()
}

/// Writes rows `range` of one column into its column chunk (typed as [`field`] declares it).
fn write_chunk(
    w: &mut SerializedColumnWriter<'_>,
    values: &ColumnValues<'_>,
    range: Range<usize>,
) -> std::result::Result<(), ParquetError> {
    use ColumnValues as V;
    match values {
        V::I64(v) => w.typed::<Int64Type>().write_batch(&v[range], None, None),
        // Parquet stores an unsigned 32-bit integer as the INT32 of the same bits.
        V::U32(v) => w.typed::<Int32Type>().write_batch(&ints(&v[range], |x| x as i32), None, None),
        V::U16(v) => w.typed::<Int32Type>().write_batch(&ints(&v[range], i32::from), None, None),
        V::OptU8(v) => {
            let (present, defined) = nullable(&v[range]);
            w.typed::<Int32Type>().write_batch(&ints(&present, i32::from), Some(&defined), None)
        }
        V::F32(v) => w.typed::<FloatType>().write_batch(&v[range], None, None),
        V::OptF32(v) => {
            let (present, defined) = nullable(&v[range]);
            w.typed::<FloatType>().write_batch(&present, Some(&defined), None)
        }
        V::Str(v) => {
            let bytes: Vec<ByteArray> = v[range].iter().map(|s| ByteArray::from(*s)).collect();
            w.typed::<ByteArrayType>().write_batch(&bytes, None, None)
        }
        V::Bool(v) => w.typed::<BoolType>().write_batch(&v[range], None, None),
    }
    .map(|_| ())
}

fn ints<T: Copy>(v: &[T], f: impl Fn(T) -> i32) -> Vec<i32> {
    v.iter().map(|&x| f(x)).collect()
}

/// The present values and the definition levels (1 present, 0 null) of a nullable column.
fn nullable<T: Copy>(v: &[Option<T>]) -> (Vec<T>, Vec<i16>) {
    (v.iter().flatten().copied().collect(), v.iter().map(|x| i16::from(x.is_some())).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize, features: usize) -> Vec<AttributionRow> {
        (0..n)
            .map(|i| AttributionRow {
                row: i / 2,
                output: i % 2,
                base_value: 0.25,
                prediction: i as f32 * 0.5,
                phi: (0..features).map(|j| (i * features + j) as f32 / 7.0).collect(),
            })
            .collect()
    }

    /// Chunks that end before, at and after a row group's end give the whole-table bytes.
    #[test]
    fn chunked_rows_give_the_whole_table_bytes_at_every_group_boundary() {
        let dir = std::env::temp_dir().join(format!("embex-io-parquet-groups-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let features: Vec<String> = vec!["a".into(), "b".into(), "c".into()];
        let all = rows(23, features.len());
        let index =
            |f: fn(&AttributionRow) -> usize| -> Vec<i64> { all.iter().map(|r| f(r) as i64).collect() };
        let (row, output) = (index(|r| r.row), index(|r| r.output));
        let base: Vec<f32> = all.iter().map(|r| r.base_value).collect();
        let pred: Vec<f32> = all.iter().map(|r| r.prediction).collect();
        let phi: Vec<Vec<f32>> = (0..3).map(|j| all.iter().map(|r| r.phi[j]).collect()).collect();
        let mut columns = vec![
            Column { name: "row".into(), values: ColumnValues::I64(&row) },
            Column { name: "output".into(), values: ColumnValues::I64(&output) },
            Column { name: "base_value".into(), values: ColumnValues::F32(&base) },
            Column { name: "prediction".into(), values: ColumnValues::F32(&pred) },
        ];
        columns.extend(
            features.iter().zip(&phi).map(|(n, v)| Column { name: n.clone(), values: ColumnValues::F32(v) }),
        );
        for group in [1, 5, 7, 23, 100] {
            let whole = encode(&columns, all.len(), group).unwrap();
            for chunk in [1, 3, 5, 7, 23] {
                let path = dir.join(format!("g{group}c{chunk}.parquet"));
                let mut w = ParquetAttributionWriter::with_group_rows(&path, &features, group).unwrap();
                for c in all.chunks(chunk) {
                    w.write_rows(c).unwrap();
                }
                w.finish().unwrap();
                assert_eq!(std::fs::read(&path).unwrap(), whole, "groups of {group}, chunks of {chunk}");
            }
        }
        // The whole-table writer is the streaming one with one call.
        let path = dir.join("whole.parquet");
        write_attributions(&path, &features, &all).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), encode(&columns, all.len(), ROW_GROUP_ROWS).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_writer_dropped_before_finish_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("embex-io-parquet-drop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("phi.parquet");
        let mut w = ParquetAttributionWriter::with_group_rows(&path, &["a".into()], 2).unwrap();
        w.write_rows(&rows(5, 1)).unwrap();
        drop(w);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
