//! `embex train`: train a dense policy for an environment without Python (cross-entropy method,
//! see [`crate::train`]) and write it as a safetensors `nn.Sequential` state dict. With
//! `--env fourrooms`, the frontier scorer of the FourRooms exploration (thesis chapter 7, see
//! [`crate::demos::fourrooms`]) at one clutter density.

use crate::demos::fourrooms as nav;
use crate::sim::env::EnvId;
use crate::sim::task::Task;
use crate::train::{self, Config, EVAL_EPISODES, TEST_SEED};
use clap::Args;
use embex_core::mlp::Activation;
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_tasks::nav::explore;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Instant;

/// Arguments of `embex train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// Environment: cartpole-v1, lunarlander-v3, or fourrooms (the frontier scorer of FourRooms
    /// exploration with clutter, a 4-8-1 tanh network over the frontier's features).
    #[arg(long, default_value = "cartpole-v1")]
    pub env: TrainEnv,
    /// Hidden layer widths, comma separated (default 32,32; the fourrooms scorer's are fixed).
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Hidden activation (any of `--activation`'s spellings: relu, tanh, leaky_relu(0.1), gelu,
    /// ...; default tanh, fixed for fourrooms).
    #[arg(long, value_parser = crate::cmd::parse_activation)]
    pub activation: Option<Activation>,
    /// Clutter density of the fourrooms maps: the chance that a free cell is blocked (in [0, 1);
    /// the thesis's are 0.01, 0.03, 0.1 and 0.3).
    #[arg(long, default_value_t = 0.1)]
    pub gamma: f64,
    /// Seed of every random draw (the run is reproducible for a seed, whatever the threads).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most generations (training stops earlier once the target return is reached; default: 50
    /// for CartPole, 300 for LunarLander, 25 for fourrooms).
    #[arg(long)]
    pub generations: Option<usize>,
    /// Candidates per generation (default 64; 32 for fourrooms).
    #[arg(long)]
    pub population: Option<usize>,
    /// Episodes per candidate score (default: 4 for CartPole, 6 for LunarLander, whose random
    /// terrain and initial push make single episodes noisy; for fourrooms, the 24 maps every
    /// candidate of a generation explores).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Stop once the validation mean return reaches this (default: 495 for CartPole and 220 for
    /// LunarLander, whose solved thresholds are 475 and 200).
    #[arg(long)]
    pub target: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to write the policy (safetensors).
    #[arg(long)]
    pub out: PathBuf,
}

/// What `embex train` trains for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainEnv {
    /// A control policy for a simulated environment.
    Control(EnvId),
    /// The FourRooms frontier scorer.
    FourRooms,
}

impl FromStr for TrainEnv {
    type Err = Error;

    fn from_str(s: &str) -> Result<TrainEnv> {
        if s.trim().eq_ignore_ascii_case("fourrooms") {
            return Ok(TrainEnv::FourRooms);
        }
        s.parse().map(TrainEnv::Control).map_err(|_| {
            let names: Vec<&str> = EnvId::ALL.iter().map(|e| e.name()).collect();
            Error::usage(format!(
                "--env {s}: unknown environment, expected one of {}, fourrooms",
                names.join(", ")
            ))
        })
    }
}

/// A progress bar on a terminal (none when stderr is not one).
pub(crate) fn progress_bar(len: usize, unit: &str) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(len as u64);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{elapsed_precise}} [{{bar:30}}] {unit} {{pos}}/{{len}} {{msg}}"
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar
    })
}

/// Runs `embex train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    let env = match args.env {
        TrainEnv::Control(env) => env,
        TrainEnv::FourRooms => return run_fourrooms(args),
    };
    let task = Task::new(env)?;
    let pool = crate::workers::thread_pool(args.threads)?;
    let activation = args.activation.unwrap_or(Activation::Tanh);
    let mut config = Config::new(args.hidden.clone().unwrap_or_else(|| vec![32, 32]), activation, args.seed);
    let (generations, episodes) = match env {
        EnvId::CartPoleV1 => (50, 4),
        EnvId::LunarLanderV3 => (300, 6),
    };
    config.generations = args.generations.unwrap_or(generations);
    config.population = args.population.unwrap_or(64);
    config.episodes = args.episodes.unwrap_or(episodes).max(1);
    config.target = args.target;

    let bar = progress_bar(config.generations, "gen");
    let start = Instant::now();
    let trained = pool.install(|| {
        train::train(&task, &config, |g| {
            let line = format!(
                "best {:.1} elite {:.1} validation {:.1} (100 episodes)",
                g.best, g.elite_mean, g.validation
            );
            match &bar {
                Some(b) => {
                    b.set_position(g.index as u64 + 1);
                    b.set_message(line);
                }
                None => eprintln!(
                    "generation {}: {line} after {:.1} s",
                    g.index + 1,
                    start.elapsed().as_secs_f64()
                ),
            }
        })
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let seconds = start.elapsed().as_secs_f64();
    let test = pool.install(|| train::evaluate(&task, &trained.model, TEST_SEED, EVAL_EPISODES))?;
    let metadata = [
        ("activation", activation.to_string()),
        ("env", env.name().to_string()),
        ("trainer", "embex train (cross-entropy method)".to_string()),
        ("seed", args.seed.to_string()),
        ("generations", trained.generations.to_string()),
        ("mean_return", format!("{test}")),
    ];
    let bytes = embex_io::mlp::safetensors::to_bytes(&trained.model, &metadata)?;
    write_atomic(&args.out, &bytes)?;
    eprintln!(
        "trained {} generations in {seconds:.1} s ({} threads): validation return {:.1} (from {:.1}); wrote {}",
        trained.generations,
        pool.current_num_threads(),
        trained.validation,
        trained.initial_validation,
        args.out.display()
    );
    println!("mean return: {test:.2} over {EVAL_EPISODES} episodes");
    Ok(())
}

/// Maps the frontier scorer is tested on after training: the demo's seeds.
const FOURROOMS_TEST_MAPS: u64 = 100;

/// `embex train --env fourrooms`: the cross-entropy method over the frontier scorer's weights at
/// one clutter density; prints the coverage of the trained scorer and of nearest-frontier
/// exploration on the same 100 maps.
fn run_fourrooms(args: &TrainArgs) -> Result<()> {
    if args.hidden.is_some() || args.activation.is_some() || args.target.is_some() {
        return Err(Error::usage(
            "train --env fourrooms: the scorer is a 4-8-1 tanh network trained for a fixed number of \
             generations; --hidden, --activation and --target do not apply",
        ));
    }
    let d = nav::Cem::DEMO;
    let cem = nav::Cem {
        iterations: args.generations.unwrap_or(d.iterations),
        population: args.population.unwrap_or(d.population),
        elite: d.elite.min(args.population.unwrap_or(d.population).div_ceil(4).max(1)),
        maps: args.episodes.unwrap_or(d.maps),
    };
    if cem.iterations == 0 || cem.population == 0 || cem.maps == 0 {
        return Err(Error::usage(
            "train --env fourrooms: --generations, --population and --episodes must be at least 1",
        ));
    }
    let pool = crate::workers::thread_pool(args.threads)?;
    let bar = progress_bar(cem.iterations, "gen");
    let start = Instant::now();
    let scorer = pool.install(|| {
        nav::train_with(args.gamma, args.seed, cem, |it, elite| {
            let line = format!("elite coverage {:.1}%", 100.0 * elite);
            match &bar {
                Some(b) => {
                    b.set_position(it as u64 + 1);
                    b.set_message(line);
                }
                None => {
                    eprintln!("generation {}: {line} after {:.1} s", it + 1, start.elapsed().as_secs_f64())
                }
            }
        })
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let seconds = start.elapsed().as_secs_f64();
    let maps = 0..FOURROOMS_TEST_MAPS;
    let (learned, nfbe) = pool.install(|| -> Result<_> {
        Ok((nav::evaluate(&scorer, args.gamma, maps.clone())?, nav::evaluate_nfbe(args.gamma, maps.clone())?))
    })?;
    let coverage = nav::mean(&learned);
    let metadata = [
        ("activation", Activation::Tanh.name().to_string()),
        ("env", "fourrooms".to_string()),
        ("gamma", args.gamma.to_string()),
        ("features", explore::FEATURE_NAMES.join(",")),
        ("trainer", "embex train (cross-entropy method)".to_string()),
        ("seed", args.seed.to_string()),
        ("generations", cem.iterations.to_string()),
        ("mean_coverage", format!("{coverage}")),
    ];
    let bytes = embex_io::mlp::safetensors::to_bytes(&scorer.to_model()?, &metadata)?;
    write_atomic(&args.out, &bytes)?;
    eprintln!(
        "trained {} generations of {} in {seconds:.1} s ({} threads); wrote {}",
        cem.iterations,
        cem.population,
        pool.current_num_threads(),
        args.out.display()
    );
    println!(
        "mean coverage: {:.1}% (sd {:.1}) over {FOURROOMS_TEST_MAPS} maps at gamma {}; nearest frontier {:.1}% (sd {:.1})",
        100.0 * coverage,
        100.0 * nav::sd(&learned),
        args.gamma,
        100.0 * nav::mean(&nfbe),
        100.0 * nav::sd(&nfbe)
    );
    Ok(())
}
