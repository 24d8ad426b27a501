//! `embex demo`: Algorithm 1 of the thesis (chapter 3) end to end (see [`crate::demos::control`]): fill the bounded
//! reference buffer from policy rollouts, explain every step of a new episode with DeepSHAP and
//! exact Shapley values, compare references, and write the logs and plots to `--out`.
//!
//! Files: `explanations.jsonl` (one JSON object per step and method: the `embex decode` fields
//! plus `observation` and `action_name`), `explanations.frames` (the same records as COBS/CRC
//! postcard frames, as the firmware writes them), `baselines.json`, `run.json`, and SVG + PNG
//! plots (`summary`, `force_stepNNN`, `trajectory_<feature>`, `baselines`).

use crate::demos;
use crate::sim::env::EnvId;
use clap::{Args, ValueEnum};
use embex_core::background::Admission;
use embex_io::error::Result;
use std::path::PathBuf;

/// Environments the demo knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DemoEnv {
    /// CartPole-v1 with the shipped PPO policy.
    Cartpole,
    /// LunarLander-v3 with the shipped DQN Q-network.
    Lunarlander,
    /// Frontier exploration in Minigrid's FourRooms with clutter (thesis chapter 7): NFBE
    /// against a learned frontier scorer, coverage per clutter density (`--episodes` maps,
    /// default 100; the policy and buffer options do not apply).
    Fourrooms,
    /// The goal rule of the thesis's chapter 6 on 100 x 50 house maps against a fully observing
    /// expert: SR and SPL over `--episodes` seeded instructions (default 100; the policy and
    /// buffer options do not apply).
    Goal,
    /// Embedding-guided object search (thesis chapter 5, Algorithm 2) in household grid
    /// worlds: SR and SPL per embedding (DeepWalk, text, random), room type and path length,
    /// and the chapter-6 goal rule on the same episodes (`--episodes` rooms, default 1000; the
    /// policy and buffer options do not apply).
    Objectnav,
    /// The thesis's search-and-rescue triage ("Towards Explainable Embodied AI", chapter 4): `embex triage demo --out DIR` with its defaults
    /// (the policy and buffer options do not apply).
    Triage,
}

/// Reference-buffer admission on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AdmissionArg {
    /// A uniform sample of every state seen (Algorithm R).
    Reservoir,
    /// The last states seen.
    Ring,
}

/// Arguments of `embex demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// The environment.
    #[arg(value_enum, default_value_t = DemoEnv::Cartpole)]
    pub env: DemoEnv,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Rollout episodes that fill the reference buffer (default 10); for fourrooms, the
    /// evaluation maps per clutter density (default 100).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed of the episodes and the reservoir; the explained episode uses seed + episodes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The policy (safetensors); default: the shipped CartPole PPO policy or LunarLander DQN.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// The policy's stable-baselines3 `VecNormalize` statistics (`vec_normalize.pkl`), folded
    /// into it as its first stage; attributions stay in raw observation units.
    #[arg(long, value_name = "VECNORM.pkl", requires = "policy")]
    pub obs_normalization: Option<PathBuf>,
    /// Reference buffer capacity (states).
    #[arg(long, default_value_t = 100)]
    pub buffer: usize,
    /// How the full buffer admits new states.
    #[arg(long, value_enum, default_value_t = AdmissionArg::Reservoir)]
    pub admission: AdmissionArg,
    /// Explain at most this many steps of the new episode (default: all).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Exact Shapley values on every k-th explained step only (DeepSHAP explains every step;
    /// default: 1 for CartPole, 10 for LunarLander).
    #[arg(long)]
    pub exact_every: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs `embex demo`.
pub fn run(args: &DemoArgs) -> Result<()> {
    let threads = args.threads;
    match args.env {
        DemoEnv::Fourrooms => demos::fourrooms::demo(
            &args.out,
            args.episodes.unwrap_or(100),
            threads,
            demos::fourrooms::Cem::DEMO,
        ),
        DemoEnv::Objectnav => demos::objectnav::demo(&args.out, args.episodes.unwrap_or(1000), threads),
        DemoEnv::Goal => demos::goal::demo(&args.out, args.episodes.unwrap_or(100), threads),
        DemoEnv::Triage => demos::triage::run(&demos::triage::Options::defaults(args.out.clone())),
        DemoEnv::Cartpole | DemoEnv::Lunarlander => {
            demos::control::report::run(&demos::control::report::Options {
                env: if args.env == DemoEnv::Cartpole { EnvId::CartPoleV1 } else { EnvId::LunarLanderV3 },
                out: args.out.clone(),
                episodes: args.episodes,
                seed: args.seed,
                policy: args.policy.clone(),
                obs_normalization: args.obs_normalization.clone(),
                buffer: args.buffer,
                admission: match args.admission {
                    AdmissionArg::Reservoir => Admission::Reservoir,
                    AdmissionArg::Ring => Admission::Ring,
                },
                steps: args.steps,
                exact_every: args.exact_every,
                threads,
            })
        }
    }
}
