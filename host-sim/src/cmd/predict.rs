//! `embex predict`: margins and probabilities of a tree ensemble, or a network's outputs, for
//! every row of a CSV.
//!
//! Trees: `row,output,margin,probability`, one line per (row, output); `probability` is the
//! model's link applied to the margins (logistic, softmax over outputs, exp, or identity).
//! Networks (`.safetensors`, stable-baselines3 `.zip`): `row,output,prediction`, the output
//! explain-mlp explains (logits, Q-values, Gaussian mean, or SAC/TD3's action in env units).
//! `--data` is read in chunks and each chunk's rows are spread over the rayon pool
//! ([`embex_io::stream`]); the output appears, complete, at the end.

use crate::cmd::chunk_rows_arg;
use crate::workers::{ByteProgress, thread_pool};
use clap::Args;
use embex_io::error::Result;
use embex_io::stream;
use embex_io::trees::{self, DataReader, TreeFormat};
use std::path::PathBuf;

/// Arguments of `embex predict`.
#[derive(Debug, Clone, Args)]
pub struct PredictArgs {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// The model's format (detected when omitted).
    #[arg(long, value_enum)]
    pub format: Option<TreeFormat>,
    /// Rows (CSV with a header; empty or `nan` = missing).
    #[arg(long)]
    pub data: PathBuf,
    /// Output CSV: row,output,margin,probability.
    #[arg(long)]
    pub out: PathBuf,
    /// Rows of --data read, predicted and written at a time (default: 2^19 cells' worth, 17,476
    /// rows of 30 features): memory grows with it, the output does not change.
    #[arg(long, value_parser = chunk_rows_arg())]
    pub chunk_rows: Option<usize>,
    /// Worker threads the rows are spread over (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs `embex predict` on `--threads` workers.
pub fn run(args: &PredictArgs) -> Result<()> {
    thread_pool(args.threads)?.install(|| run_here(args))
}

fn run_here(args: &PredictArgs) -> Result<()> {
    let mut bar = ByteProgress::default();
    let progress = |read, len| bar.show(read, len);
    if args
        .model
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors") || e.eq_ignore_ascii_case("zip"))
    {
        let model = embex_io::mlp::load(&args.model, None)?;
        // The header's width is checked before any row is read.
        let mut data =
            stream::chunked(embex_io::explain::open_mlp_table(&model, &args.data)?, args.chunk_rows);
        let first = stream::first_chunk(&mut data, &args.data)?;
        stream::predict_mlp(&model.view()?, first, &mut data, &args.data, &args.out, progress)?;
        return Ok(());
    }
    let model = trees::load(&args.model, args.format)?;
    let mut data =
        DataReader::new(&model, stream::chunked(trees::open_data(&model, &args.data)?, args.chunk_rows));
    let first = stream::first_chunk(&mut data, &args.data)?;
    stream::predict_trees(&model.view()?, first, &mut data, &args.data, &args.out, progress)?;
    drop(bar);
    for w in data.warnings() {
        eprintln!("{w}");
    }
    Ok(())
}
