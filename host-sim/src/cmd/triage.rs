//! `embex triage simulate|demo`: the thesis's search-and-rescue triage (chapter 4) missions.

use crate::demos::triage::{self as demo, EVERY, MISSIONS, Options, SEED};
use crate::sim::triage::features;
use clap::{Args, Subcommand};
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use std::path::PathBuf;

/// `embex triage` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum TriageCommand {
    /// Simulate seeded missions and write their per-second features and labels (CSV).
    Simulate(SimulateArgs),
    /// Simulate missions, predict both labels, explain them and write logs and plots.
    Demo(DemoArgs),
}

/// Arguments of `embex triage demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Missions to simulate.
    #[arg(long, default_value_t = MISSIONS)]
    pub missions: usize,
    /// Seed of the mission set (the models were trained on seed 1).
    #[arg(long, default_value_t = SEED)]
    pub seed: u64,
    /// Explain (and log) every N-th second of each mission; all seconds are predicted.
    #[arg(long, default_value_t = EVERY)]
    pub every: usize,
}

/// Arguments of `embex triage simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Missions to simulate (conditions and map types take turns).
    #[arg(long, default_value_t = 90)]
    pub missions: usize,
    /// Seed of the mission set.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory: writes `missions.csv`.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `embex triage simulate`.
pub fn simulate(args: &SimulateArgs) -> Result<()> {
    if args.missions == 0 {
        return Err(Error::usage("--missions must be at least 1"));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, format!("cannot create: {e}")))?;
    let missions = features::missions(args.seed, args.missions);
    let rows: Vec<_> = missions.iter().enumerate().flat_map(|(i, m)| features::rows(i, m)).collect();
    let path = args.out.join("missions.csv");
    write_atomic(&path, features::to_csv(&rows).as_bytes())?;
    let points: u32 = missions.iter().map(|m| m.points).sum();
    eprintln!(
        "simulated {} missions (seed {}), {} rows, mean score {:.1} -> {}",
        missions.len(),
        args.seed,
        rows.len(),
        points as f32 / missions.len() as f32,
        path.display()
    );
    Ok(())
}

/// Runs an `embex triage` subcommand.
pub fn run(c: &TriageCommand) -> Result<()> {
    match c {
        TriageCommand::Simulate(a) => simulate(a),
        TriageCommand::Demo(a) => {
            demo::run(&Options { out: a.out.clone(), missions: a.missions, seed: a.seed, every: a.every })
        }
    }
}
