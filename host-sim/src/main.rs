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
    /// Explain a dense network (safetensors or ONNX) on every row of a CSV.
    ExplainMlp(cmd::explain_mlp::ExplainMlpArgs),
    /// Explain a tree ensemble (XGBoost, LightGBM, CatBoost, scikit-learn) with TreeSHAP on every row.
    ExplainTrees(cmd::explain_trees::ExplainTreesArgs),
    /// Margins and probabilities of a tree ensemble on every row.
    Predict(cmd::predict::PredictArgs),
    /// Write a validated model as Rust source for the firmware (and trees as a postcard blob).
    Convert(cmd::convert::ConvertArgs),
    /// Figures of an explain-mlp / explain-trees table: summary, beeswarm, waterfall, force, dependence, trajectory (SVG and PNG).
    Plot(cmd::plot::PlotArgs),
    /// Time an explanation command (last line: `us_per_row=<float>`).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Decode record frames (firmware or demo output) to JSON lines or Parquet.
    Decode(cmd::decode::DecodeArgs),
    /// Firmware tools: `embex firmware check` runs it in QEMU and compares with the host.
    #[command(subcommand)]
    Firmware(cmd::firmware::FirmwareCommand),
    /// Replay a seeded episode from a file of actions and write its trace (CSV).
    Replay(cmd::replay::ReplayArgs),
    /// Roll a policy out into the reference buffer, explain a new episode, write logs and plots.
    Demo(cmd::demo::DemoArgs),
    /// Train a dense policy for an environment (cross-entropy method) and write it (safetensors).
    Train(cmd::train::TrainArgs),
    /// The thesis's search-and-rescue triage ("Towards Explainable Embodied AI", chapter 4): `simulate` missions, `demo` the explained models.
    #[command(subcommand)]
    Triage(cmd::triage::TriageCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The kernels' CPU level, checked before any work: a bad `EMBEX_LEVEL` is the one error.
    if let Err(e) = embex_levels::choice() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let result = match &cli.command {
        Command::ExplainMlp(args) => cmd::explain_mlp::run(args),
        Command::ExplainTrees(args) => cmd::explain_trees::run(args),
        Command::Predict(args) => cmd::predict::run(args),
        Command::Convert(args) => cmd::convert::run(args),
        Command::Plot(args) => cmd::plot::run(args),
        Command::Bench(b) => cmd::bench::run(b),
        Command::Replay(args) => cmd::replay::run(args),
        Command::Decode(args) => cmd::decode::run(args),
        Command::Firmware(c) => cmd::firmware::run(c),
        Command::Train(args) => cmd::train::run(args),
        Command::Demo(args) => cmd::demo::run(args),
        Command::Triage(c) => cmd::triage::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
