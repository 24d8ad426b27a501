//! Reading a stream of record frames (see `embex_core::explain::frame`), with an account of
//! what was lost: every intact record is recovered, damaged frames are skipped (never
//! returned) and reported with their byte position and the last intact record before them, and
//! gaps in the sequence numbers are reported.
//!
//! A damaged frame's own sequence number cannot be trusted (its checksum failed), so "which
//! records were lost" is [`Decoded::missing`]: every number between the first and the last
//! intact record that no intact frame carried, whether its frame was damaged or never arrived.

use embex_core::explain::{Record, frame};

/// One frame that did not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Damaged {
    /// Byte offset of the frame's first byte in the stream.
    pub offset: usize,
    /// Its length, terminator excluded.
    pub len: usize,
    /// Why it was rejected.
    pub error: frame::FrameError,
    /// Sequence number of the last intact record before it in the stream, if any.
    pub after: Option<u32>,
}

/// Most missing sequence numbers [`Decoded::missing`] lists (4 MiB of them); the count,
/// [`Decoded::missing_total`], goes on. Two intact frames numbered 0 and 4,294,967,295 are a
/// few dozen bytes, and listing the numbers between them would take 16 GiB.
pub const MAX_MISSING_LISTED: usize = 1 << 20;

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// Intact records with their sequence numbers, in stream order (first copy of each).
    pub records: Vec<(u32, Record)>,
    /// Frames whose framing, checksum or body was broken, in stream order.
    pub damaged: Vec<Damaged>,
    /// Sequence numbers absent between the first and the last intact record, ascending: all of
    /// them, or the first [`MAX_MISSING_LISTED`] when there are more.
    pub missing: Vec<u32>,
    /// How many sequence numbers are absent between the first and the last intact record
    /// (`missing.len()` unless that list was cut at [`MAX_MISSING_LISTED`]).
    pub missing_total: u64,
    /// Sequence numbers seen more than once (the repeats were dropped), in stream order.
    pub duplicates: Vec<u32>,
    /// Bytes after the last frame terminator (a frame cut short).
    pub trailing: usize,
}

impl Decoded {
    /// True when nothing was damaged, missing or cut short.
    pub fn is_clean(&self) -> bool {
        self.damaged.is_empty() && self.missing_total == 0 && self.trailing == 0
    }
}

/// Decodes every frame in `bytes`.
pub fn decode_stream(bytes: &[u8]) -> Decoded {
    let mut out = Decoded::default();
    let mut scratch = [0u8; frame::MAX_FRAME];
    let mut seen = std::collections::BTreeSet::new();
    let mut last_intact = None;
    let mut offset = 0usize;
    let mut parts = bytes.split(|b| *b == 0).peekable();
    while let Some(part) = parts.next() {
        let start = offset;
        offset += part.len() + 1;
        if parts.peek().is_none() {
            out.trailing = part.len();
            break;
        }
        if part.is_empty() {
            continue;
        }
        match frame::decode(part, &mut scratch) {
            Ok((seq, record)) => {
                last_intact = Some(seq);
                if seen.insert(seq) {
                    out.records.push((seq, record));
                } else {
                    out.duplicates.push(seq);
                }
            }
            Err(error) => {
                out.damaged.push(Damaged { offset: start, len: part.len(), error, after: last_intact })
            }
        }
    }
    // The gaps between consecutive intact numbers, counted in full, listed up to the cap.
    for (&a, &b) in seen.iter().zip(seen.iter().skip(1)) {
        out.missing_total += u64::from(b - a - 1);
        let room = MAX_MISSING_LISTED - out.missing.len();
        out.missing.extend((a + 1..b).take(room));
    }
    out
}

/// One record as a JSON object (the `embex decode` line format).
pub fn record_json(seq: u32, r: &Record) -> serde_json::Value {
    serde_json::json!({
        "seq": seq,
        "step": r.step,
        "method": r.method.name(),
        "action": r.action,
        "outputs": r.outputs.as_slice(),
        "base_value": r.base_value,
        "prediction": r.prediction(),
        "attributions": r.attributions.as_slice(),
        "top": r.top.iter().map(|c| serde_json::json!({"feature": c.feature, "value": c.value})).collect::<Vec<_>>(),
    })
}

/// The values of one column of a flat table, borrowed; `Option` columns are nullable (`None`
/// is a null, never written as NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColumnValues<'a> {
    /// Signed 64-bit integers.
    I64(&'a [i64]),
    /// Unsigned 32-bit integers.
    U32(&'a [u32]),
    /// Unsigned 16-bit integers.
    U16(&'a [u16]),
    /// Nullable unsigned 8-bit integers.
    OptU8(&'a [Option<u8>]),
    /// f32 values, exactly as computed.
    F32(&'a [f32]),
    /// Nullable f32 values.
    OptF32(&'a [Option<f32>]),
    /// UTF-8 strings.
    Str(&'a [&'a str]),
    /// Booleans.
    Bool(&'a [bool]),
}

impl ColumnValues<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            ColumnValues::I64(v) => v.len(),
            ColumnValues::U32(v) => v.len(),
            ColumnValues::U16(v) => v.len(),
            ColumnValues::OptU8(v) => v.len(),
            ColumnValues::F32(v) => v.len(),
            ColumnValues::OptF32(v) => v.len(),
            ColumnValues::Str(v) => v.len(),
            ColumnValues::Bool(v) => v.len(),
        }
    }

    /// True when the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A named column of a flat table: what a columnar writer (Parquet, a pyarrow table) takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Column<'a> {
    /// The column's name.
    pub name: String,
    /// Its values, one per row.
    pub values: ColumnValues<'a>,
}

/// The records of a decoded stream as flat columns, one row per intact record in stream order
/// (the rows of `embex decode`'s JSON lines, plus fault flags): what `embex decode --out
/// x.parquet` writes and what a reader of records into a data frame builds on.
///
/// Columns, in [`RecordColumns::columns`]'s order:
///
/// | column | type | value |
/// |---|---|---|
/// | `seq` | u32 | the frame's sequence number |
/// | `step` | u32 | [`Record::step`] |
/// | `method` | string | [`embex_core::explain::Method::name`] (`deepshap`, `exact`, `treeshap`, ...) |
/// | `action` | u16 | [`Record::action`], the index of the explained output |
/// | `output_0` .. `output_{k-1}` | f32, nullable | [`Record::outputs`]; k is the most outputs of any record, null where a record has fewer |
/// | `base_value` | f32 | [`Record::base_value`] |
/// | `prediction` | f32 | [`Record::prediction`] (the explained output) |
/// | `phi_0` .. `phi_{f-1}`, or the feature names given | f32, nullable | [`Record::attributions`]; f is the most attributions of any record (or the number of names given), null where a record has fewer |
/// | `top_{i}_feature`, `top_{i}_value` for i < [`TOP_K`](embex_core::explain::TOP_K) | u8 and f32, nullable | [`Record::top`]: the i-th largest attribution by magnitude, its feature index (into the `phi` columns) and value; null where a record has fewer |
/// | `missing_before` | u32 | sequence numbers missing ([`Decoded::missing`]) between the next lower intact sequence number and this one: `seq - previous - 1`, 0 for the lowest; counted in sequence order, so a reordered stream gets the same counts, and they sum to [`Decoded::missing_total`] |
/// | `duplicate` | bool | true when further intact copies of this sequence number were dropped ([`Decoded::duplicates`]) |
///
/// Missing values are nulls rather than NaN so that they cannot be mistaken for a computed
/// value. Every f32 is the record's own, bit for bit.
///
/// ```
/// use embex_core::explain::{Method, Record, frame};
/// use embex_io::frames::{RecordColumns, decode_stream};
/// let mut stream = Vec::new();
/// for (seq, outputs) in [(0, &[0.5, 1.5][..]), (3, &[2.0][..])] {
///     let r = Record::new(seq, Method::DeepShap, 0, outputs, 0.25, &[0.25, -0.5])?;
///     stream.extend_from_slice(frame::encode(seq, &r, &mut [0; frame::MAX_FRAME])?);
/// }
/// let decoded = decode_stream(&stream);
/// let c = RecordColumns::new(&decoded, None)?;
/// assert_eq!((c.rows(), c.seq.clone(), c.missing_before.clone()), (2, vec![0, 3], vec![0, 2]));
/// assert_eq!(c.outputs[1], [Some(1.5), None]); // output_1: the second record has one output
/// let names: Vec<String> = c.columns().into_iter().map(|c| c.name).collect();
/// assert_eq!(names[..7], ["seq", "step", "method", "action", "output_0", "output_1", "base_value"]);
/// assert_eq!(names[8..10], ["phi_0", "phi_1"]);
/// // Feature names for the attribution columns: at least one per attribution.
/// let named = RecordColumns::new(&decoded, Some(&["x".into(), "v".into()]))?;
/// assert_eq!(named.columns()[8].name, "x");
/// assert!(RecordColumns::new(&decoded, Some(&["x".into()])).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordColumns {
    /// Column `seq`.
    pub seq: Vec<u32>,
    /// Column `step`.
    pub step: Vec<u32>,
    /// Column `method`.
    pub method: Vec<&'static str>,
    /// Column `action`.
    pub action: Vec<u16>,
    /// Columns `output_0` .. `output_{k-1}`: `outputs[j][row]`.
    pub outputs: Vec<Vec<Option<f32>>>,
    /// Column `base_value`.
    pub base_value: Vec<f32>,
    /// Column `prediction`.
    pub prediction: Vec<f32>,
    /// The attribution columns' names (`phi_0`, ... or the names given), one per `phi` column.
    pub phi_names: Vec<String>,
    /// The attribution columns: `phi[j][row]`.
    pub phi: Vec<Vec<Option<f32>>>,
    /// Columns `top_{i}_feature`: `top_feature[i][row]`.
    pub top_feature: Vec<Vec<Option<u8>>>,
    /// Columns `top_{i}_value`: `top_value[i][row]`.
    pub top_value: Vec<Vec<Option<f32>>>,
    /// Column `missing_before`.
    pub missing_before: Vec<u32>,
    /// Column `duplicate`.
    pub duplicate: Vec<bool>,
}

impl RecordColumns {
    /// The columns of `decoded`'s records; `feature_names`, if given, name the attribution
    /// columns (then no record may have more attributions than names: an
    /// [`Error::usage`](crate::Error::usage) otherwise). Names that repeat or equal another
    /// column's are kept; the Parquet writer refuses them.
    pub fn new(decoded: &Decoded, feature_names: Option<&[String]>) -> crate::Result<RecordColumns> {
        let records = &decoded.records;
        let k = records.iter().map(|(_, r)| r.outputs.len()).max().unwrap_or(0);
        let f = records.iter().map(|(_, r)| r.attributions.len()).max().unwrap_or(0);
        let phi_names: Vec<String> = match feature_names {
            Some(names) if names.len() < f => {
                return Err(crate::Error::usage(format!(
                    "{} feature names given, but a record has {f} attributions",
                    names.len()
                )));
            }
            Some(names) => names.to_vec(),
            None => (0..f).map(|j| format!("phi_{j}")).collect(),
        };
        let top_k = embex_core::explain::TOP_K;
        let n = records.len();
        let mut c = RecordColumns {
            outputs: empty_columns(k, n),
            phi: empty_columns(phi_names.len(), n),
            top_feature: empty_columns(top_k, n),
            top_value: empty_columns(top_k, n),
            phi_names,
            ..RecordColumns::default()
        };
        let mut intact: Vec<u32> = records.iter().map(|(s, _)| *s).collect();
        intact.sort_unstable();
        let duplicates: std::collections::BTreeSet<u32> = decoded.duplicates.iter().copied().collect();
        for (seq, r) in records {
            c.seq.push(*seq);
            c.step.push(r.step);
            c.method.push(r.method.name());
            c.action.push(r.action);
            fill(&mut c.outputs, &r.outputs);
            c.base_value.push(r.base_value);
            c.prediction.push(r.prediction());
            fill(&mut c.phi, &r.attributions);
            for (i, (feature, value)) in c.top_feature.iter_mut().zip(&mut c.top_value).enumerate() {
                let t = r.top.get(i);
                feature.push(t.map(|t| t.feature));
                value.push(t.map(|t| t.value));
            }
            // `intact` holds each sequence number once, so the one below `seq` is its predecessor.
            let below = intact.partition_point(|s| s < seq);
            let previous = below.checked_sub(1).and_then(|i| intact.get(i));
            c.missing_before.push(previous.map_or(0, |p| seq - p - 1));
            c.duplicate.push(duplicates.contains(seq));
        }
        Ok(c)
    }

    /// Number of rows (records).
    pub fn rows(&self) -> usize {
        self.seq.len()
    }

    /// Every column with its name, in the order of the table in the type's doc.
    pub fn columns(&self) -> Vec<Column<'_>> {
        use ColumnValues as V;
        let col = |name: &str, values| Column { name: name.to_string(), values };
        let mut out = vec![
            col("seq", V::U32(&self.seq)),
            col("step", V::U32(&self.step)),
            col("method", V::Str(&self.method)),
            col("action", V::U16(&self.action)),
        ];
        for (j, v) in self.outputs.iter().enumerate() {
            out.push(col(&format!("output_{j}"), V::OptF32(v)));
        }
        out.push(col("base_value", V::F32(&self.base_value)));
        out.push(col("prediction", V::F32(&self.prediction)));
        out.extend(self.phi_names.iter().zip(&self.phi).map(|(n, v)| col(n, V::OptF32(v))));
        for (i, (feature, value)) in self.top_feature.iter().zip(&self.top_value).enumerate() {
            out.push(col(&format!("top_{i}_feature"), V::OptU8(feature)));
            out.push(col(&format!("top_{i}_value"), V::OptF32(value)));
        }
        out.push(col("missing_before", V::U32(&self.missing_before)));
        out.push(col("duplicate", V::Bool(&self.duplicate)));
        out
    }
}

/// `count` empty columns with room for `rows` values each.
fn empty_columns<T>(count: usize, rows: usize) -> Vec<Vec<T>> {
    (0..count).map(|_| Vec::with_capacity(rows)).collect()
}

/// Appends row values to columns `cols`, a null to those beyond `values`.
fn fill(cols: &mut [Vec<Option<f32>>], values: &[f32]) {
    for (j, col) in cols.iter_mut().enumerate() {
        col.push(values.get(j).copied());
    }
}
