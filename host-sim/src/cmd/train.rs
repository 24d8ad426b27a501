//! `embex train`: train a dense policy for an environment without Python (cross-entropy method,
//! see [`crate::train`]) and write it as a safetensors `nn.Sequential` state dict.

use crate::env::EnvId;
use crate::task::Task;
use crate::train::{self, Config, EVAL_EPISODES, TEST_SEED};
use clap::Args;
use embex_core::mlp::Activation;
use embex_io::error::Result;
use embex_io::table::write_atomic;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `embex train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// Environment (cartpole-v1 or lunarlander-v3).
    #[arg(long, default_value = "cartpole-v1")]
    pub env: EnvId,
    /// Hidden layer widths, comma separated.
    #[arg(long, default_value = "32,32", value_delimiter = ',')]
    pub hidden: Vec<usize>,
    /// Hidden activation (identity, relu, tanh, sigmoid).
    #[arg(long, default_value = "tanh", value_parser = crate::cmd::parse_activation)]
    pub activation: Activation,
    /// Seed of every random draw (the run is reproducible for a seed, whatever the threads).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most generations (training stops earlier once the target return is reached; default: 50
    /// for CartPole, 300 for LunarLander).
    #[arg(long)]
    pub generations: Option<usize>,
    /// Candidates per generation.
    #[arg(long, default_value_t = 64)]
    pub population: usize,
    /// Episodes per candidate score (default: 4 for CartPole, 6 for LunarLander, whose random
    /// terrain and initial push make single episodes noisy).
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

/// Runs `embex train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    let task = Task::new(args.env)?;
    let pool = crate::cmd::thread_pool(args.threads)?;
    let mut config = Config::new(args.hidden.clone(), args.activation, args.seed);
    let (generations, episodes) = match args.env {
        EnvId::CartPoleV1 => (50, 4),
        EnvId::LunarLanderV3 => (300, 6),
    };
    config.generations = args.generations.unwrap_or(generations);
    config.population = args.population;
    config.episodes = args.episodes.unwrap_or(episodes).max(1);
    config.target = args.target;

    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(config.generations as u64);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] gen {pos}/{len} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Some(bar)
    } else {
        None
    };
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
        ("activation", args.activation.name().to_string()),
        ("env", args.env.name().to_string()),
        ("trainer", "embex train (cross-entropy method)".to_string()),
        ("seed", args.seed.to_string()),
        ("generations", trained.generations.to_string()),
        ("mean_return", format!("{test}")),
    ];
    let bytes = train::to_safetensors(&trained.model, &metadata)?;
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
