//! `embex predict`: margins and probabilities of a tree ensemble, or a network's outputs, for
//! every row of a CSV.
//!
//! Trees: `row,output,margin,probability`, one line per (row, output); `probability` is the
//! model's link applied to the margins (logistic, softmax over outputs, exp, or identity).
//! Networks (`.safetensors`, stable-baselines3 `.zip`): `row,output,prediction`, the output
//! explain-mlp explains (logits, Q-values, Gaussian mean, or SAC/TD3's action in env units).

use crate::cmd::explain_trees::load_data;
use clap::Args;
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_io::trees::{self, TreeFormat};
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
}

/// Runs `embex predict`.
pub fn run(args: &PredictArgs) -> Result<()> {
    if args
        .model
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors") || e.eq_ignore_ascii_case("zip"))
    {
        return predict_mlp(args);
    }
    let model = trees::load(&args.model, args.format)?;
    let data = load_data(&model, &args.data)?;
    let m = model.view()?;
    let g = m.groups();
    let mut s = String::from("row,output,margin,probability\n");
    let (mut margin, mut prob) = (vec![0.0; g], vec![0.0; g]);
    for r in 0..data.rows() {
        m.predict_margin(data.row(r), &mut margin)
            .map_err(|e| Error::file(&args.data, format!("row {r}: {e}")))?;
        prob.copy_from_slice(&margin);
        m.apply_link(&mut prob);
        for j in 0..g {
            let _ = writeln!(s, "{r},{j},{},{}", margin[j], prob[j]);
        }
    }
    write_atomic(&args.out, s.as_bytes())
}

/// A network's outputs for every row of `--data`.
fn predict_mlp(args: &PredictArgs) -> Result<()> {
    let model = embex_io::mlp::load(&args.model, None)?;
    let data = embex_io::table::Table::read(&args.data)?;
    let net = model.view()?;
    if data.width() != net.inputs() {
        return Err(Error::file(
            &args.data,
            format!("{} columns, but the model takes {} inputs", data.width(), net.inputs()),
        ));
    }
    let mut s = String::from("row,output,prediction\n");
    let mut out = vec![0.0; net.outputs()];
    let mut scratch = vec![0.0; net.trace_len()];
    for r in 0..data.rows() {
        net.forward(data.row(r), &mut out, &mut scratch)
            .map_err(|e| Error::file(&args.data, format!("row {r}: {e}")))?;
        for (j, v) in out.iter().enumerate() {
            let _ = writeln!(s, "{r},{j},{v}");
        }
    }
    write_atomic(&args.out, s.as_bytes())
}
