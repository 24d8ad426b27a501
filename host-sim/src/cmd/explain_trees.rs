//! `embex explain-trees`: TreeSHAP of a tree ensemble for every row of a CSV.
//!
//! Path-dependent TreeSHAP by default (what XGBoost's `pred_contribs`, LightGBM's
//! `pred_contrib` and `shap.TreeExplainer` compute); with `--background`, interventional
//! TreeSHAP against those rows. Output per the CLI contract: `row,output,base_value,prediction,
//! <features>` in margin space, `base_value + sum(features) == prediction`, as CSV or (for an
//! `--out` ending in `.parquet`) Parquet. The work is [`embex_io::explain::TreeJob`]'s; this
//! command spreads blocks of rows over the rayon pool.

use crate::cmd::{algorithm_arg, format_arg, write_attributions};
use clap::Args;
use embex_io::Result;
use embex_io::explain::{TreeAlgorithm, TreeJob};
use embex_io::table::{AttributionRow, Table};
use embex_io::trees::{self, TreeFormat, TreeModel};
use rayon::prelude::*;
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
    /// Path-dependent algorithm: `fast`, the exact quadrature walk, or `classic`, the
    /// O(L D^2) one XGBoost runs (the same values; for comparison).
    #[arg(long, value_parser = algorithm_arg(), default_value_t = TreeAlgorithm::Fast)]
    pub algorithm: TreeAlgorithm,
    /// Output table: `row,output,base_value,prediction,<features>`; Parquet when the path ends
    /// in `.parquet` (the same columns), CSV otherwise.
    #[arg(long)]
    pub out: PathBuf,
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

/// Every row of `job`, blocks of rows spread over the rayon pool, in row order.
pub fn run_parallel(job: &TreeJob) -> Result<Vec<AttributionRow>> {
    let m = job.model.view()?;
    let rows = job.data.rows();
    let blocks: Vec<usize> = (0..rows).step_by(TreeJob::BLOCK).collect();
    let per_block: Vec<Result<Vec<AttributionRow>>> =
        blocks.par_iter().map(|&s| job.explain_rows(&m, s..(s + TreeJob::BLOCK).min(rows))).collect();
    let mut out = Vec::with_capacity(rows * job.model.groups);
    for r in per_block {
        out.extend(r?);
    }
    Ok(out)
}

/// Runs `embex explain-trees`.
pub fn run(args: &ExplainTreesArgs) -> Result<()> {
    let job = load(args)?;
    let rows = run_parallel(&job)?;
    write_attributions(&args.out, &job.data.names, &rows)?;
    let m = job.model.view()?;
    eprintln!(
        "explained {} rows x {} outputs of {} ({}, {} trees, depth {}) -> {}",
        job.data.rows(),
        m.groups(),
        args.model.display(),
        job.model.description,
        m.trees(),
        m.max_depth(),
        args.out.display()
    );
    Ok(())
}
