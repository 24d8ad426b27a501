//! Inputs in chunks: `explain-trees`, `explain-mlp` and `predict` read their `--data` table
//! in chunks of rows ([`open`], `--chunk-rows`), work on each chunk over the rayon
//! pool while the next one is read, and append each chunk's output, in row order, to a file
//! that appears only when complete ([`embex_io::table::AtomicFile`]). Memory is bounded by a
//! few chunks, whatever the file's length, and the output is the same bytes for any chunk
//! length. A progress bar (bytes of the input read) shows on stderr when it is a terminal and
//! the input is longer than one chunk; it is cleared before anything else is printed.

use clap::builder::RangedU64ValueParser;
use embex_io::Result;
use embex_io::parquet::{ParquetAttributionWriter, is_parquet};
use embex_io::table::{AttributionRow, CsvAttributionWriter, CsvLines, Table, TableReader};
use embex_io::trees::DataReader;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs::File;
use std::io::IsTerminal;
use std::path::Path;

/// Opens `--data` for reading in chunks of `chunk_rows` rows (`--chunk-rows`), or by default
/// of [`TableReader::DEFAULT_CHUNK_CELLS`] cells (17,476 rows of 30 features).
pub fn open(path: &Path, chunk_rows: Option<usize>) -> Result<TableReader<File>> {
    Ok(chunked(TableReader::open(path)?, chunk_rows))
}

/// `reader` in chunks of `chunk_rows` rows (`--chunk-rows`), or by default of
/// [`TableReader::DEFAULT_CHUNK_CELLS`] cells.
pub fn chunked(reader: TableReader<File>, chunk_rows: Option<usize>) -> TableReader<File> {
    match chunk_rows {
        Some(n) => reader.chunk_rows(n),
        None => reader,
    }
}

/// `--chunk-rows`: a row count of at least 1.
pub fn chunk_rows_arg() -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(1..)
}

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

/// The first chunk of `data` (a table with no rows is the reader's error, so there is one).
pub fn first_chunk(data: &mut impl Chunks, path: &Path) -> Result<Table> {
    data.next_chunk()?.ok_or_else(|| embex_io::Error::file(path, "no rows after the header"))
}

/// Moves the rows out of `table` (a job's first chunk, which then goes through
/// [`for_each_chunk`] like the others instead of staying in memory), leaving its header.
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
/// error.
pub fn for_each_chunk<T: Send>(
    first: Table,
    rest: &mut impl Chunks,
    work: impl Fn(&Table) -> Result<T> + Sync,
    mut write: impl FnMut(T) -> Result<()>,
) -> Result<usize> {
    let mut progress = Progress::default();
    let (mut next, done) = rayon::join(|| rest.next_chunk(), || work(&first));
    write(done?)?;
    let mut rows = first.rows();
    while let Some(chunk) = next? {
        progress.show(rest.bytes_read(), rest.len_bytes());
        let (n, done) = rayon::join(|| rest.next_chunk(), || work(&chunk));
        write(done?)?;
        rows += chunk.rows();
        next = n;
    }
    Ok(rows)
}

/// The progress bar of a run longer than one chunk, on a terminal; cleared when dropped, so an
/// error message after it is still one line.
#[derive(Default)]
struct Progress {
    bar: Option<ProgressBar>,
}

impl Progress {
    /// Shows `read` of `len` bytes, making the bar on the first call if stderr is a terminal.
    fn show(&mut self, read: u64, len: Option<u64>) {
        if self.bar.is_none() && std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(len.unwrap_or(0));
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {binary_bytes}/{binary_total_bytes} of the input, eta {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            self.bar = Some(bar);
        }
        if let Some(bar) = &self.bar {
            bar.set_position(read);
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

/// The `--out` of `explain-*`, written chunk by chunk: Parquet when the path ends in
/// `.parquet`, CSV otherwise; the bytes [`crate::cmd::write_attributions`] writes for all rows at once.
#[derive(Debug)]
pub enum AttributionOut {
    /// CSV, rendered on the workers ([`AttributionOut::block`]).
    Csv(CsvAttributionWriter),
    /// Parquet.
    Parquet(Box<ParquetAttributionWriter>),
}

/// One block of attribution rows as a worker hands it to [`AttributionOut::write`].
#[derive(Debug)]
pub enum Block {
    /// CSV lines, rendered by the worker.
    Csv(CsvLines),
    /// The rows, for Parquet.
    Rows(Vec<AttributionRow>),
}

impl AttributionOut {
    /// Starts the table at `out` (a temporary file until [`AttributionOut::finish`]).
    pub fn create(out: &Path, features: &[String]) -> Result<AttributionOut> {
        Ok(if is_parquet(out) {
            AttributionOut::Parquet(Box::new(ParquetAttributionWriter::create(out, features)?))
        } else {
            AttributionOut::Csv(CsvAttributionWriter::create(out, features)?)
        })
    }

    /// Whether workers should render their blocks as CSV ([`AttributionOut::block`]).
    pub fn is_csv(&self) -> bool {
        matches!(self, AttributionOut::Csv(_))
    }

    /// What a worker hands on for `rows`: CSV lines when `csv`, else the rows themselves.
    pub fn block(csv: bool, rows: Vec<AttributionRow>) -> Block {
        if csv { Block::Csv(CsvLines::render(&rows)) } else { Block::Rows(rows) }
    }

    /// Appends `blocks` in order.
    pub fn write(&mut self, blocks: Vec<Block>) -> Result<()> {
        for block in blocks {
            match (&mut *self, block) {
                (AttributionOut::Csv(w), Block::Csv(lines)) => w.write_lines(&lines)?,
                (AttributionOut::Csv(w), Block::Rows(rows)) => w.write_rows(&rows)?,
                (AttributionOut::Parquet(w), Block::Rows(rows)) => w.write_rows(&rows)?,
                (AttributionOut::Parquet(_), Block::Csv(_)) => {
                    return Err(embex_io::Error::usage("internal: CSV lines for a Parquet output"));
                }
            }
        }
        Ok(())
    }

    /// Completes the file and moves it into place.
    pub fn finish(self) -> Result<()> {
        match self {
            AttributionOut::Csv(w) => w.finish(),
            AttributionOut::Parquet(w) => w.finish(),
        }
    }
}

/// In-order results of `f` over the blocks `0..rows` in steps of `block`, spread over the
/// rayon pool; the first error in row order wins.
pub fn par_blocks<T: Send>(
    rows: usize,
    block: usize,
    f: impl Fn(std::ops::Range<usize>) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    use rayon::prelude::*;
    let starts: Vec<usize> = (0..rows).step_by(block.max(1)).collect();
    let per_block: Vec<Result<T>> = starts.par_iter().map(|&s| f(s..(s + block).min(rows))).collect();
    per_block.into_iter().collect()
}
