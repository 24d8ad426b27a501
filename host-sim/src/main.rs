//! The `embex` command line.

use clap::{Parser, Subcommand};
use embex_host_sim::cmd;
use std::process::ExitCode;

/// Explainable control on microcontrollers: run and explain policies and tree ensembles.
#[derive(Debug, Parser)]
#[command(name = "embex", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Explain a dense network (safetensors) on every row of a CSV.
    ExplainMlp(cmd::explain_mlp::ExplainMlpArgs),
    /// Explain a tree ensemble (XGBoost, LightGBM, scikit-learn) with TreeSHAP on every row.
    ExplainTrees(cmd::explain_trees::ExplainTreesArgs),
    /// Margins and probabilities of a tree ensemble on every row.
    Predict(cmd::predict::PredictArgs),
    /// Write a tree model as a postcard blob and/or Rust source for the firmware.
    Convert(cmd::convert::ConvertArgs),
    /// Time an explanation command (last line: us_per_row=<float>).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::ExplainMlp(args) => cmd::explain_mlp::run(args),
        Command::ExplainTrees(args) => cmd::explain_trees::run(args),
        Command::Predict(args) => cmd::predict::run(args),
        Command::Convert(args) => cmd::convert::run(args),
        Command::Bench(b) => cmd::bench::run(b),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
