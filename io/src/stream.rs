//! Long tables in one place: reading an input in chunks, explaining (or predicting) each chunk
//! over the rayon pool while the next one is read, and writing each chunk's output in row order
//! to a file that appears only when complete ([`crate::table::AtomicFile`]).
//!
//! Memory is bounded by a few chunks, whatever the file's length, and the output is the same
//! bytes for any chunk length and any thread count. The caller supplies the pool (run these
//! inside `pool.install`) and, if it wants one, a progress display ([`for_each_chunk`]'s
//! `progress`); everything else is here, for the `embex` command line and the Python package
//! alike.
//!
//! The output format is chosen once, from the output's path, by [`Sink::create`]: CSV, or
//! Parquet when the path ends in `.parquet`. The workers hand on blocks of the sink's own kind
//! ([`BlockSink::Block`]: rendered CSV lines, or the rows for Parquet), so a block of one format
//! cannot reach a writer of the other.
//!
//! ```
//! use embex_io::{explain::{TreeAlgorithm, TreeJob}, stream::{self, Sink}, table::TableReader, trees};
//! # let dir = std::env::temp_dir().join(format!("embex-io-stream-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! # let (model_path, data_path) = (dir.join("m.txt"), dir.join("x.csv"));
//! # std::fs::write(&model_path, "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\n\
//! #     max_feature_idx=0\nobjective=regression\nfeature_names=x\n\nTree=0\nnum_leaves=2\nnum_cat=0\n\
//! #     split_feature=0\nthreshold=0.5\ndecision_type=2\nleft_child=-1\nright_child=-2\n\
//! #     leaf_value=-1 1\nleaf_count=3 3\ninternal_count=6\n\nend of trees\n").unwrap();
//! # std::fs::write(&data_path, "x\n0.25\n0.75\n0.5\n").unwrap();
//! let model = trees::load(&model_path, None)?;
//! let mut data = trees::DataReader::new(&model, trees::open_data(&model, &data_path)?.chunk_rows(2));
//! let first = stream::first_chunk(&mut data, &data_path)?;
//! // The job keeps the first chunk's header; its rows are streamed like every other chunk's.
//! let mut job = TreeJob::new(model, first, None, TreeAlgorithm::Fast)?;
//! let first = stream::take_rows(&mut job.data);
//! let m = job.model.view()?;
//! let out = dir.join("phi.csv");
//! let mut sink = Sink::create(&out, &job.data.names)?;
//! let rows = sink.explain_chunks(first, &mut data, TreeJob::BLOCK, |c| job.check_data(c),
//!     |c, rows| job.explain_rows_in(&m, c, rows), |_, _| ())?;
//! sink.finish()?;
//! assert_eq!(rows, 3);
//! // The stump's leaves are -1 (x <= 0.5) and +1, with 3 training samples each: base value 0.
//! let csv = std::fs::read_to_string(&out).unwrap();
//! assert_eq!(csv, "row,output,base_value,prediction,x\n0,0,0,-1,-1\n1,0,0,1,1\n2,0,0,-1,-1\n");
//! # Ok::<(), embex_io::Error>(())
//! ```

use crate::error::{Error, Result};
#[cfg(feature = "parquet")]
use crate::parquet::ParquetAttributionWriter;
use crate::table::{
    AttributionRow, Attributions, CsvAttributionWriter, CsvLines, Table, TableReader, render_attributions,
    write_atomic,
};
use crate::trees::DataReader;
use rayon::prelude::*;
use std::fs::File;
use std::ops::Range;
use std::path::Path;

/// A table read chunk by chunk, in file order.
pub trait Chunks: Send {
    /// The next chunk; `None` after the last.
    fn next_chunk(&mut self) -> Result<Option<Table>>;
    /// Bytes of the input read so far.
    fn bytes_read(&self) -> u64;
    /// The input's length in bytes, if known.
    fn len_bytes(&self) -> Option<u64>;
}

impl Chunks for TableReader<File> {
    fn next_chunk(&mut self) -> Result<Option<Table>> {
        TableReader::next_chunk(self)
    }
    fn bytes_read(&self) -> u64 {
        TableReader::bytes_read(self)
    }
    fn len_bytes(&self) -> Option<u64> {
        TableReader::len_bytes(self)
    }
}

impl Chunks for DataReader<File> {
    fn next_chunk(&mut self) -> Result<Option<Table>> {
        DataReader::next_chunk(self)
    }
    fn bytes_read(&self) -> u64 {
        self.table().bytes_read()
    }
    fn len_bytes(&self) -> Option<u64> {
        self.table().len_bytes()
    }
}

/// `reader` in chunks of `chunk_rows` rows (`--chunk-rows`), or by default of
/// [`TableReader::DEFAULT_CHUNK_CELLS`] cells (17,476 rows of 30 features).
pub fn chunked(reader: TableReader<File>, chunk_rows: Option<usize>) -> TableReader<File> {
    match chunk_rows {
        Some(n) => reader.chunk_rows(n),
        None => reader,
    }
}

/// The first chunk of `data` (a table with no rows is the reader's error, so there is one).
pub fn first_chunk(data: &mut impl Chunks, path: &Path) -> Result<Table> {
    data.next_chunk()?.ok_or_else(|| Error::file(path, "no rows after the header"))
}

/// Moves the rows out of `table` and returns them, leaving its header: a job is made from the
/// header of the first chunk, whose rows then go through [`for_each_chunk`] like the others
/// instead of staying in memory.
pub fn take_rows(table: &mut Table) -> Table {
    let header = Table {
        path: table.path.clone(),
        names: table.names.clone(),
        values: Vec::new(),
        exact: Vec::new(),
        first_row: table.first_row,
    };
    std::mem::replace(table, header)
}

/// Runs `work` on `first` and then on every chunk of `rest`, each while the next chunk is read,
/// and hands the results to `write` in file order; returns the rows of all chunks. The first
/// error in file order wins: a chunk's `work` or `write` error before the next chunk's read
/// error. `progress` is told the bytes read and the input's length after each chunk past the
/// first.
pub fn for_each_chunk<T: Send>(
    first: Table,
    rest: &mut impl Chunks,
    work: impl Fn(&Table) -> Result<T> + Sync,
    mut write: impl FnMut(T) -> Result<()>,
    mut progress: impl FnMut(u64, Option<u64>),
) -> Result<usize> {
    let (mut next, done) = rayon::join(|| rest.next_chunk(), || work(&first));
    write(done?)?;
    let mut rows = first.rows();
    while let Some(chunk) = next? {
        progress(rest.bytes_read(), rest.len_bytes());
        let (n, done) = rayon::join(|| rest.next_chunk(), || work(&chunk));
        write(done?)?;
        rows += chunk.rows();
        next = n;
    }
    Ok(rows)
}

/// In-order results of `f` over the blocks `0..rows` in steps of `block`, spread over the
/// rayon pool; the first error in row order wins.
pub fn par_blocks<T: Send>(
    rows: usize,
    block: usize,
    f: impl Fn(Range<usize>) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let starts: Vec<usize> = (0..rows).step_by(block.max(1)).collect();
    let per_block: Vec<Result<T>> = starts.par_iter().map(|&s| f(s..(s + block).min(rows))).collect();
    per_block.into_iter().collect()
}

/// Every attribution row of `0..rows`, explained `block` rows at a time over the rayon pool, in
/// row order: a table already in memory (the Python package's arrays, `embex bench`).
pub fn explain_all(
    rows: usize,
    block: usize,
    explain: impl Fn(Range<usize>) -> Result<Vec<AttributionRow>> + Sync,
) -> Result<Vec<AttributionRow>> {
    Ok(par_blocks(rows, block, explain)?.into_iter().flatten().collect())
}

/// A writer of attribution rows that takes them in blocks prepared on the workers.
pub trait BlockSink {
    /// What a worker prepares from its rows.
    type Block: Send;
    /// Prepares `rows` for [`BlockSink::append`] (on a worker thread).
    fn prepare(rows: Vec<AttributionRow>) -> Self::Block;
    /// Appends `block` after the blocks appended before it.
    fn append(&mut self, block: Self::Block) -> Result<()>;
}

impl BlockSink for CsvAttributionWriter {
    /// The rows rendered as CSV lines, so the formatting runs in parallel.
    type Block = CsvLines;
    fn prepare(rows: Vec<AttributionRow>) -> CsvLines {
        CsvLines::render(&rows)
    }
    fn append(&mut self, block: CsvLines) -> Result<()> {
        self.write_lines(&block)
    }
}

#[cfg(feature = "parquet")]
impl BlockSink for ParquetAttributionWriter {
    /// The rows themselves: the column writer takes them in order.
    type Block = Vec<AttributionRow>;
    fn prepare(rows: Vec<AttributionRow>) -> Vec<AttributionRow> {
        rows
    }
    fn append(&mut self, block: Vec<AttributionRow>) -> Result<()> {
        self.write_rows(&block)
    }
}

/// True when `path` names a Parquet file: it ends in `.parquet` (any case).
pub fn is_parquet(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Reads back an attribution table (the `--out` of `explain-*`): Parquet when the path ends in
/// `.parquet` (`parquet::read_attributions`, with the `parquet` feature), CSV otherwise
/// ([`crate::table::Attributions::read_csv`]); the same checks either way.
pub fn read_attributions(path: &Path) -> Result<Attributions> {
    if is_parquet(path) {
        #[cfg(feature = "parquet")]
        return crate::parquet::read_attributions(path);
        #[cfg(not(feature = "parquet"))]
        return Err(Error::file(path, "Parquet input is not built in (embex-io's `parquet` feature)"));
    }
    Attributions::read_csv(path)
}

/// An attribution table being written (the `--out` of `explain-*`): CSV, or Parquet when the
/// path ends in `.parquet`, the same columns either way. It appears at its path only on
/// [`Sink::finish`]; dropped before, it leaves nothing.
#[derive(Debug)]
pub enum Sink {
    /// CSV.
    Csv(CsvAttributionWriter),
    /// Parquet.
    #[cfg(feature = "parquet")]
    Parquet(Box<ParquetAttributionWriter>),
}

impl Sink {
    /// Starts the table at `out` with the columns of `features`, in the format its path names.
    pub fn create(out: &Path, features: &[String]) -> Result<Sink> {
        if is_parquet(out) {
            #[cfg(feature = "parquet")]
            return Ok(Sink::Parquet(Box::new(ParquetAttributionWriter::create(out, features)?)));
            #[cfg(not(feature = "parquet"))]
            return Err(Error::file(out, "Parquet output is not built in (embex-io's `parquet` feature)"));
        }
        Ok(Sink::Csv(CsvAttributionWriter::create(out, features)?))
    }

    /// Writes all of `rows` to `out` at once: the bytes a [`Sink`] writes for them chunk by
    /// chunk.
    pub fn write_all(out: &Path, features: &[String], rows: &[AttributionRow]) -> Result<()> {
        if is_parquet(out) {
            #[cfg(feature = "parquet")]
            return crate::parquet::write_attributions(out, features, rows);
        }
        write_atomic(out, render_attributions(features, rows).as_bytes())
    }

    /// Explains `first` and every chunk of `rest` into this table: each chunk is checked by
    /// `check`, then explained `block` rows at a time by `explain` (rows are indices into the
    /// chunk) over the rayon pool while the next chunk is read, and appended in row order.
    /// Returns the rows of all chunks; `progress` is as [`for_each_chunk`]'s.
    pub fn explain_chunks(
        &mut self,
        first: Table,
        rest: &mut impl Chunks,
        block: usize,
        check: impl Fn(&Table) -> Result<()> + Sync,
        explain: impl Fn(&Table, Range<usize>) -> Result<Vec<AttributionRow>> + Sync,
        progress: impl FnMut(u64, Option<u64>),
    ) -> Result<usize> {
        match self {
            Sink::Csv(w) => drive(w, first, rest, block, check, explain, progress),
            #[cfg(feature = "parquet")]
            Sink::Parquet(w) => drive(&mut **w, first, rest, block, check, explain, progress),
        }
    }

    /// Completes the file and moves it into place.
    pub fn finish(self) -> Result<()> {
        match self {
            Sink::Csv(w) => w.finish(),
            #[cfg(feature = "parquet")]
            Sink::Parquet(w) => w.finish(),
        }
    }
}

/// [`Sink::explain_chunks`] for one kind of writer.
fn drive<S: BlockSink>(
    sink: &mut S,
    first: Table,
    rest: &mut impl Chunks,
    block: usize,
    check: impl Fn(&Table) -> Result<()> + Sync,
    explain: impl Fn(&Table, Range<usize>) -> Result<Vec<AttributionRow>> + Sync,
    progress: impl FnMut(u64, Option<u64>),
) -> Result<usize> {
    let work = |chunk: &Table| {
        check(chunk)?;
        par_blocks(chunk.rows(), block, |rows| explain(chunk, rows).map(S::prepare))
    };
    for_each_chunk(first, rest, work, |blocks| blocks.into_iter().try_for_each(|b| sink.append(b)), progress)
}

/// Rows a worker predicts and renders at a time ([`predict_trees`], [`predict_mlp`]).
const PREDICT_BLOCK: usize = 256;

/// `embex predict` for a tree ensemble: `row,output,margin,probability` for every row of
/// `first` and the chunks of `rest` (read from `data`, named in errors), one line per (row,
/// output), `probability` being the model's link applied to the margins; written to `out`,
/// which appears only when complete. Returns the rows.
pub fn predict_trees(
    m: &embex_core::trees::Ensemble<'_>,
    first: Table,
    rest: &mut impl Chunks,
    data: &Path,
    out: &Path,
    progress: impl FnMut(u64, Option<u64>),
) -> Result<usize> {
    use std::fmt::Write as _;
    let g = m.groups();
    let work = |chunk: &Table| {
        par_blocks(chunk.rows(), PREDICT_BLOCK, |rows| {
            let mut s = String::new();
            let (mut margin, mut prob) = (vec![0.0; g], vec![0.0; g]);
            for i in rows {
                let r = chunk.first_row + i;
                m.predict_margin(chunk.row(i), &mut margin)
                    .map_err(|e| Error::file(data, format!("row {r}: {e}")))?;
                prob.copy_from_slice(&margin);
                m.apply_link(&mut prob);
                for (j, (margin, prob)) in margin.iter().zip(&prob).enumerate() {
                    let _ = writeln!(s, "{r},{j},{margin},{prob}");
                }
            }
            Ok(s)
        })
    };
    predict_into(out, "row,output,margin,probability\n", first, rest, work, progress)
}

/// `embex predict` for a network: `row,output,prediction` for every row of `first` and the
/// chunks of `rest` (read from `data`, named in errors), one line per (row, output); written to
/// `out`, which appears only when complete. Returns the rows.
pub fn predict_mlp(
    net: &embex_core::mlp::Mlp<'_>,
    first: Table,
    rest: &mut impl Chunks,
    data: &Path,
    out: &Path,
    progress: impl FnMut(u64, Option<u64>),
) -> Result<usize> {
    use std::fmt::Write as _;
    let work = |chunk: &Table| {
        par_blocks(chunk.rows(), PREDICT_BLOCK, |rows| {
            let mut s = String::new();
            let mut y = vec![0.0; net.outputs()];
            let mut scratch = vec![0.0; net.trace_len()];
            for i in rows {
                let r = chunk.first_row + i;
                net.forward(chunk.row(i), &mut y, &mut scratch)
                    .map_err(|e| Error::file(data, format!("row {r}: {e}")))?;
                for (j, v) in y.iter().enumerate() {
                    let _ = writeln!(s, "{r},{j},{v}");
                }
            }
            Ok(s)
        })
    };
    predict_into(out, "row,output,prediction\n", first, rest, work, progress)
}

/// Writes `header` and then the blocks `work` renders for every chunk to `out`, in order.
fn predict_into(
    out: &Path,
    header: &str,
    first: Table,
    rest: &mut impl Chunks,
    work: impl Fn(&Table) -> Result<Vec<String>> + Sync,
    progress: impl FnMut(u64, Option<u64>),
) -> Result<usize> {
    let mut file = crate::table::AtomicFile::create(out)?;
    file.write_bytes(header.as_bytes())?;
    let rows = for_each_chunk(
        first,
        rest,
        work,
        |blocks| blocks.iter().try_for_each(|s| file.write_bytes(s.as_bytes())),
        progress,
    )?;
    file.commit()?;
    Ok(rows)
}
