//! Parquet output (feature `parquet`): attribution tables and decoded records as Parquet files,
//! with the same columns as their CSV and JSON-lines forms.
//!
//! - [`write_attributions`]: `row`, `output` (INT64), `base_value`, `prediction` and one column
//!   per input feature, named as the feature (FLOAT), one row per (row, output) in the order
//!   given, as [`crate::table::render_attributions`]'s CSV.
//! - [`write_records`]: the columns of [`RecordColumns`] (its doc lists them).
//!
//! Every f32 is stored as the FLOAT it is (the CSV prints the same f32 in its shortest
//! round-trip form), unsigned integers as INT32 with an unsigned integer logical type (pyarrow,
//! polars and DataFusion read them as `uint32`, `uint16`, `uint8`), strings as UTF-8 byte arrays,
//! nullable columns as OPTIONAL. Pages are uncompressed (no codec is built), in row groups of
//! at most [`ROW_GROUP_ROWS`] rows. The file is built in memory and written like
//! [`crate::table::write_atomic`]: a temporary file beside it, then a rename, so a failed run
//! leaves nothing behind.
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
use crate::table::{AttributionRow, write_atomic};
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

/// True when `path` names a Parquet file: it ends in `.parquet` (any case).
pub fn is_parquet(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Writes attribution rows (see the module doc) to `path`. Fails, writing nothing, when a
/// row's attributions are not one per feature or a feature is named like another column.
pub fn write_attributions(path: &Path, features: &[String], rows: &[AttributionRow]) -> Result<()> {
    if let Some(r) = rows.iter().find(|r| r.phi.len() != features.len()) {
        return Err(Error::file(
            path,
            format!(
                "row {} output {}: {} attributions for {} features",
                r.row,
                r.output,
                r.phi.len(),
                features.len()
            ),
        ));
    }
    let index = |f: fn(&AttributionRow) -> usize| -> Vec<i64> {
        rows.iter().map(|r| i64::try_from(f(r)).unwrap_or(i64::MAX)).collect()
    };
    let (row, output) = (index(|r| r.row), index(|r| r.output));
    let base_value: Vec<f32> = rows.iter().map(|r| r.base_value).collect();
    let prediction: Vec<f32> = rows.iter().map(|r| r.prediction).collect();
    let phi: Vec<Vec<f32>> = (0..features.len()).map(|j| rows.iter().map(|r| r.phi[j]).collect()).collect();
    let col = |name: &str, values| Column { name: name.to_string(), values };
    let mut columns = vec![
        col("row", ColumnValues::I64(&row)),
        col("output", ColumnValues::I64(&output)),
        col("base_value", ColumnValues::F32(&base_value)),
        col("prediction", ColumnValues::F32(&prediction)),
    ];
    columns.extend(features.iter().zip(&phi).map(|(name, v)| col(name, ColumnValues::F32(v))));
    write_columns(path, &columns)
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
    let mut names = std::collections::BTreeSet::new();
    if let Some(c) = columns.iter().find(|c| !names.insert(c.name.as_str())) {
        return Err(Error::file(
            path,
            format!("column name '{}' appears twice; Parquet readers need distinct names", c.name),
        ));
    }
    let bytes = encode(columns, rows).map_err(|e| Error::file(path, format!("cannot write Parquet: {e}")))?;
    write_atomic(path, &bytes)
}

/// The Parquet file of `columns` (each `rows` long), in memory.
fn encode(columns: &[Column<'_>], rows: usize) -> std::result::Result<Vec<u8>, ParquetError> {
    let fields = columns.iter().map(|c| field(c).map(Arc::new)).collect::<std::result::Result<_, _>>()?;
    let schema = Arc::new(Type::group_type_builder("schema").with_fields(fields).build()?);
    let properties = Arc::new(
        WriterProperties::builder()
            .set_created_by(format!("embex {}", env!("CARGO_PKG_VERSION")))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .build(),
    );
    let mut writer = SerializedFileWriter::new(Vec::new(), schema, properties)?;
    for start in (0..rows).step_by(ROW_GROUP_ROWS) {
        let range = start..(start + ROW_GROUP_ROWS).min(rows);
        let mut group = writer.next_row_group()?;
        for c in columns {
            let mut w =
                group.next_column()?.ok_or_else(|| ParquetError::General("schema ended early".into()))?;
            write_chunk(&mut w, &c.values, range.clone())?;
            w.close()?;
        }
        group.close()?;
    }
    writer.into_inner()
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
