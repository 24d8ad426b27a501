//! `embex replay`: run a seeded episode open loop from a file of actions and write its trace.
//!
//! The actions file holds one integer action per line (CartPole: 0 push left, 1 push right;
//! LunarLander: 0 no-op, 1 fire left, 2 main engine, 3 fire right).
//! The whole file is checked before anything runs; a bad line is an error naming the file and
//! the line, and nothing is written.
//!
//! The trace is a CSV with the header `step,action,reward,terminated,truncated,obs_0,...`:
//!
//! - row 0 is the reset observation; its `action` and `reward` cells are **empty** (no action
//!   was taken; an empty cell cannot be mistaken for the reward 0.0 Gymnasium gives after
//!   termination), and both flags are 0;
//! - row `k` is the result of the `k`-th action: the reward, the flags as 0/1, and the
//!   observation after the step;
//! - rows stop at the first step that terminates or truncates the episode, or when the actions
//!   run out (unused actions are reported on stderr).
//!
//! Numbers are written as Python's `repr(float(v))` writes them (shortest round-trip digits,
//! Python's exponent rules): observations are the f32 values widened to f64, so they read back
//! to the exact f32; rewards are the f64 reward (CartPole `1.0` or `0.0`). `tools/gym_traces.py`
//! and `tools/lunar_traces.py` write Gymnasium's traces the same way, so a trace that agrees with Gymnasium is byte-identical to its file
//! (`cmp` or `diff` compares them).

use crate::sim::env::{EnvId, LibcTrig};
#[cfg(feature = "lunarlander")]
use crate::sim::lunarlander::{LunarLander, Thrust};
use crate::sim::replay::{Replay, read_actions, replay};
use clap::{Args, ValueEnum};
use embex_io::error::Result;
use embex_io::table::write_atomic;
use embex_tasks::env::cartpole::{CartPole, Push};
use embex_tasks::env::{LibmTrig, Trig};
use std::path::PathBuf;

/// Which sin/cos the dynamics use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrigChoice {
    /// The C library's (glibc on Linux), as Gymnasium: matches its traces to the bit.
    Libc,
    /// The libm crate's, as the firmware: identical on every target.
    Libm,
}

/// Arguments of `embex replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// Environment: cartpole-v1 or lunarlander-v3.
    #[arg(long)]
    pub env: String,
    /// Seed of the reset, as Gymnasium's `reset(seed=N)` (a non-negative integer below 2^128).
    #[arg(long)]
    pub seed: u128,
    /// Actions, one integer per line.
    #[arg(long)]
    pub actions: PathBuf,
    /// Output CSV: step,action,reward,terminated,truncated,obs_0,...
    #[arg(long)]
    pub out: PathBuf,
    /// Trigonometry of CartPole's dynamics (LunarLander always uses the C library's, as Gymnasium).
    #[arg(long, value_enum, default_value_t = TrigChoice::Libc)]
    pub trig: TrigChoice,
}

fn replay_cartpole<T: Trig>(seed: u128, actions: &[Push]) -> Replay {
    let mut env = CartPole::<T>::new(seed);
    replay(&mut env, actions, Push::index)
}

/// Loads the actions and replays them, without writing anything.
pub fn trace(args: &ReplayArgs) -> Result<Replay> {
    let env: EnvId = args.env.parse()?;
    match env {
        EnvId::CartPoleV1 => {
            let actions = read_actions(&args.actions, Push::try_from)?;
            Ok(match args.trig {
                TrigChoice::Libc => replay_cartpole::<LibcTrig>(args.seed, &actions),
                TrigChoice::Libm => replay_cartpole::<LibmTrig>(args.seed, &actions),
            })
        }
        #[cfg(feature = "lunarlander")]
        EnvId::LunarLanderV3 => {
            let actions = read_actions(&args.actions, Thrust::try_from)?;
            let mut env = LunarLander::new(args.seed);
            Ok(replay(&mut env, &actions, Thrust::index))
        }
        #[cfg(not(feature = "lunarlander"))]
        EnvId::LunarLanderV3 => Err(crate::sim::task::not_built(env)),
    }
}

/// Runs `embex replay`.
pub fn run(args: &ReplayArgs) -> Result<()> {
    let r = trace(args)?;
    write_atomic(&args.out, r.csv.as_bytes())?;
    let unused = if r.unused > 0 { format!(", {} actions unused", r.unused) } else { String::new() };
    eprintln!(
        "replayed {} seed {}: {} steps ({}{unused}) -> {}",
        args.env,
        args.seed,
        r.steps,
        r.ending,
        args.out.display()
    );
    Ok(())
}
