//! `embex explain-trees`: TreeSHAP of a tree ensemble for every row of a CSV.
//!
//! Path-dependent TreeSHAP by default (what XGBoost's `pred_contribs`, LightGBM's
//! `pred_contrib` and `shap.TreeExplainer` compute); with `--background`, interventional
//! TreeSHAP against those rows. Output per the CLI contract: `row,output,base_value,prediction,
//! <features>` in margin space, `base_value + sum(features) == prediction`, as CSV or (for an
//! `--out` ending in `.parquet`) Parquet. The work is [`embex_io::explain::TreeJob`]'s; this
//! command reads the arguments and supplies the pool; [`embex_io::stream`] reads `--data` in
//! chunks, spreads each chunk's blocks of rows over the pool and writes the table.

use crate::cmd::{algorithm_arg, chunk_rows_arg, format_arg};
use crate::workers::{ByteProgress, thread_pool};
use clap::Args;
use embex_io::explain::{TreeAlgorithm, TreeJob};
use embex_io::interactions::{self, InteractionRow, InteractionSink};
use embex_io::stream::{self, Sink};
use embex_io::table::{AttributionRow, Table};
use embex_io::trees::{self, DataReader, TreeFormat, TreeModel};
use embex_io::{Error, Result};
use std::path::{Path, PathBuf};

/// Arguments of `embex explain-trees`.
#[derive(Debug, Clone, Args)]
pub struct ExplainTreesArgs {
    /// The model file (XGBoost JSON or UBJSON, LightGBM text, CatBoost JSON, exported
    /// scikit-learn JSON, embex blob); the format is detected from the content unless --format
    /// is given.
    #[arg(long)]
    pub model: PathBuf,
    /// The model's format (detected from the file when omitted).
    #[arg(long, value_parser = format_arg())]
    pub format: Option<TreeFormat>,
    /// Rows to explain (CSV with a header of feature names; empty or `nan` = missing).
    #[arg(long)]
    pub data: PathBuf,
    /// Reference rows: explain with interventional TreeSHAP against them.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Path-dependent algorithm: `fast`, the exact quadrature walk; `classic`, the O(L D^2) one
    /// XGBoost runs; or `leaves`, leaf by leaf in f32 as the firmware runs it (trees of depth 6
    /// at most). The same values to rounding.
    #[arg(long, value_parser = algorithm_arg(), default_value_t = TreeAlgorithm::Fast)]
    pub algorithm: TreeAlgorithm,
    /// Write path-dependent TreeSHAP interaction values instead: `row,output,feature,<features>`,
    /// one line per (row, output, feature), that feature's row of the interaction matrix (it sums
    /// to the feature's SHAP value). Not with --background.
    #[arg(long)]
    pub interactions: bool,
    /// Output table: `row,output,base_value,prediction,<features>`; Parquet when the path ends
    /// in `.parquet` (the same columns), CSV otherwise.
    #[arg(long)]
    pub out: PathBuf,
    /// Rows of --data read, explained and written at a time (default: 2^19 cells' worth, 17,476
    /// rows of 30 features): memory grows with it, the output does not change (`bench` reads
    /// the whole table).
    #[arg(long, value_parser = chunk_rows_arg())]
    pub chunk_rows: Option<usize>,
    /// Worker threads the rows are spread over (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Reads a table for `model` (see [`embex_io::trees::load_data`]), printing one warning line
/// per feature whose values float32 cannot route as the training library does.
pub fn load_data(model: &TreeModel, path: &Path) -> Result<Table> {
    let (data, unresolved) = trees::load_data(model, path)?;
    for u in unresolved {
        eprintln!("{}", u.message(&data));
    }
    Ok(data)
}

/// Loads and checks the files named by `args`.
pub fn load(args: &ExplainTreesArgs) -> Result<TreeJob> {
    let model = trees::load(&args.model, args.format)?;
    let data = load_data(&model, &args.data)?;
    let background = args.background.as_deref().map(|p| load_data(&model, p)).transpose()?;
    TreeJob::new(model, data, background, args.algorithm)
}

/// Checks `--interactions`' arguments: interactions are path-dependent only.
pub fn check_interactions(args: &ExplainTreesArgs) -> Result<()> {
    match &args.background {
        Some(b) => Err(Error::usage(format!(
            "--interactions with --background {}: interaction values are path-dependent (as shap's \
             and XGBoost's); leave out --background",
            b.display()
        ))),
        None => Ok(()),
    }
}

/// Every interaction row of `job`'s data, blocks of rows over the rayon pool, in row order.
pub fn interactions_parallel(job: &TreeJob) -> Result<Vec<InteractionRow>> {
    job.interactions_par(&job.model.view()?)
}

/// `embex explain-trees --interactions`: `--data` chunk by chunk (a chunk is
/// [`embex_io::interactions::CHUNK_CELLS`] of output unless --chunk-rows says otherwise).
fn run_interactions(args: &ExplainTreesArgs) -> Result<()> {
    check_interactions(args)?;
    let model = trees::load(&args.model, args.format)?;
    let view = model.view()?;
    let chunk = args.chunk_rows.unwrap_or_else(|| interactions::chunk_rows(view.features(), view.groups()));
    let mut data =
        DataReader::new(&model, stream::chunked(trees::open_data(&model, &args.data)?, Some(chunk)));
    let first = stream::first_chunk(&mut data, &args.data)?;
    let mut job = TreeJob::new(model, first, None, args.algorithm)?;
    let first = stream::take_rows(&mut job.data);
    let m = job.model.view()?;
    let names = job.data.names.clone();
    let mut out = InteractionSink::create(&args.out, &names)?;
    let mut progress = ByteProgress::default();
    let work = |chunk: &Table| {
        job.check_data(chunk)?;
        stream::par_blocks(chunk.rows(), TreeJob::INTERACTION_BLOCK, |rows| {
            job.interactions_in(&m, chunk, rows)
        })
    };
    let rows = stream::for_each_chunk(
        first,
        &mut data,
        work,
        |blocks| blocks.iter().try_for_each(|b| out.append(&names, b)),
        |read, len| progress.show(read, len),
    )?;
    drop(progress);
    for w in data.warnings() {
        eprintln!("{w}");
    }
    out.finish()?;
    eprintln!(
        "interactions of {} rows x {} outputs x {} features of {} ({}, {} trees, depth {}) -> {}",
        rows,
        m.groups(),
        m.features(),
        args.model.display(),
        job.model.description,
        m.trees(),
        m.max_depth(),
        args.out.display()
    );
    Ok(())
}

/// Every row of `job`, blocks of rows spread over the rayon pool, in row order.
pub fn run_parallel(job: &TreeJob) -> Result<Vec<AttributionRow>> {
    let m = job.model.view()?;
    stream::explain_all(job.data.rows(), TreeJob::BLOCK, |rows| job.explain_rows(&m, rows))
}

/// Runs `embex explain-trees`: `--data` chunk by chunk (see [`embex_io::stream`]). Warnings
/// about values float32 cannot route are printed once every chunk is read (their counts are
/// the whole file's), before the output is moved into place.
pub fn run(args: &ExplainTreesArgs) -> Result<()> {
    thread_pool(args.threads)?.install(|| run_here(args))
}

fn run_here(args: &ExplainTreesArgs) -> Result<()> {
    if args.interactions {
        return run_interactions(args);
    }
    let model = trees::load(&args.model, args.format)?;
    let mut data =
        DataReader::new(&model, stream::chunked(trees::open_data(&model, &args.data)?, args.chunk_rows));
    let first = stream::first_chunk(&mut data, &args.data)?;
    let background = args.background.as_deref().map(|p| trees::load_data(&model, p)).transpose()?;
    let (background, background_warnings) = background.unzip();
    let mut job = TreeJob::new(model, first, background, args.algorithm)?;
    let first = stream::take_rows(&mut job.data);
    let m = job.model.view()?;
    let mut out = Sink::create(&args.out, &job.data.names)?;
    let mut progress = ByteProgress::default();
    let rows = out.explain_chunks(
        first,
        &mut data,
        TreeJob::BLOCK,
        |chunk| job.check_data(chunk),
        |chunk, rows| job.explain_rows_in(&m, chunk, rows),
        |read, len| progress.show(read, len),
    )?;
    drop(progress);
    for w in data.warnings() {
        eprintln!("{w}");
    }
    if let (Some(b), Some(unresolved)) = (&job.background, background_warnings) {
        for u in unresolved {
            eprintln!("{}", u.message(b));
        }
    }
    out.finish()?;
    eprintln!(
        "explained {} rows x {} outputs of {} ({}, {} trees, depth {}) -> {}",
        rows,
        m.groups(),
        args.model.display(),
        job.model.description,
        m.trees(),
        m.max_depth(),
        args.out.display()
    );
    Ok(())
}
