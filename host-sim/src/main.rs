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
    /// Time an explanation command (last line: us_per_row=<float>).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Write a validated model as Rust source for the firmware.
    Convert(cmd::convert::ConvertArgs),
    /// Decode record frames (firmware or demo output) to JSON lines.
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::ExplainMlp(args) => cmd::explain_mlp::run(args),
        Command::Bench(b) => cmd::bench::run(b),
        Command::Replay(args) => cmd::replay::run(args),
        Command::Convert(args) => cmd::convert::run(args),
        Command::Decode(args) => cmd::decode::run(args),
        Command::Firmware(c) => cmd::firmware::run(c),
        Command::Train(args) => cmd::train::run(args),
        Command::Demo(args) => cmd::demo::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
