//! `embex predict`: margins and probabilities of a tree ensemble, or a network's outputs, for
//! every row of a CSV.
//!
//! Trees: `row,output,margin,probability`, one line per (row, output); `probability` is the
//! model's link applied to the margins (logistic, softmax over outputs, exp, or identity).
//! Networks (`.safetensors`, stable-baselines3 `.zip`): `row,output,prediction`, the output
//! explain-mlp explains (logits, Q-values, Gaussian mean, or SAC/TD3's action in env units).
//! `--data` is read in chunks and each chunk's rows are spread over the rayon pool
//! ([`crate::cmd::stream`]); the output appears, complete, at the end.

use crate::cmd::stream::{self, chunk_rows_arg, for_each_chunk, par_blocks};
use clap::Args;
use embex_io::error::{Error, Result};
use embex_io::table::{AtomicFile, Table};
use embex_io::trees::{self, DataReader, TreeFormat};
use std::fmt::Write as _;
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

/// Rows a worker predicts and renders at a time.
const BLOCK: usize = 256;

/// Runs `embex predict` on `--threads` workers.
pub fn run(args: &PredictArgs) -> Result<()> {
    crate::cmd::thread_pool(args.threads)?.install(|| run_here(args))
}

fn run_here(args: &PredictArgs) -> Result<()> {
    if args
        .model
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors") || e.eq_ignore_ascii_case("zip"))
    {
        return predict_mlp(args);
    }
    let model = trees::load(&args.model, args.format)?;
    let mut data =
        DataReader::new(&model, stream::chunked(trees::open_data(&model, &args.data)?, args.chunk_rows));
    let first = stream::first_chunk(&mut data, &args.data)?;
    let m = model.view()?;
    let g = m.groups();
    let mut out = AtomicFile::create(&args.out)?;
    out.write_bytes(b"row,output,margin,probability\n")?;
    let work = |chunk: &Table| {
        par_blocks(chunk.rows(), BLOCK, |rows| {
            let mut s = String::new();
            let (mut margin, mut prob) = (vec![0.0; g], vec![0.0; g]);
            for i in rows {
                let r = chunk.first_row + i;
                m.predict_margin(chunk.row(i), &mut margin)
                    .map_err(|e| Error::file(&args.data, format!("row {r}: {e}")))?;
                prob.copy_from_slice(&margin);
                m.apply_link(&mut prob);
                for j in 0..g {
                    let _ = writeln!(s, "{r},{j},{},{}", margin[j], prob[j]);
                }
            }
            Ok(s)
        })
    };
    for_each_chunk(first, &mut data, work, |blocks| write_blocks(&mut out, &blocks))?;
    for w in data.warnings() {
        eprintln!("{w}");
    }
    out.commit()
}

/// A network's outputs for every row of `--data`.
fn predict_mlp(args: &PredictArgs) -> Result<()> {
    let model = embex_io::mlp::load(&args.model, None)?;
    // The header's width is checked before any row is read.
    let mut data = stream::chunked(embex_io::explain::open_mlp_table(&model, &args.data)?, args.chunk_rows);
    let first = stream::first_chunk(&mut data, &args.data)?;
    let net = model.view()?;
    let mut out = AtomicFile::create(&args.out)?;
    out.write_bytes(b"row,output,prediction\n")?;
    let work = |chunk: &Table| {
        par_blocks(chunk.rows(), BLOCK, |rows| {
            let mut s = String::new();
            let mut y = vec![0.0; net.outputs()];
            let mut scratch = vec![0.0; net.trace_len()];
            for i in rows {
                let r = chunk.first_row + i;
                net.forward(chunk.row(i), &mut y, &mut scratch)
                    .map_err(|e| Error::file(&args.data, format!("row {r}: {e}")))?;
                for (j, v) in y.iter().enumerate() {
                    let _ = writeln!(s, "{r},{j},{v}");
                }
            }
            Ok(s)
        })
    };
    for_each_chunk(first, &mut data, work, |blocks| write_blocks(&mut out, &blocks))?;
    out.commit()
}

/// Appends rendered blocks in order.
fn write_blocks(out: &mut AtomicFile, blocks: &[String]) -> Result<()> {
    blocks.iter().try_for_each(|s| out.write_bytes(s.as_bytes()))
}
