//! Simulated environments (plants) that the host and the firmware both run.
//!
//! An [`Environment`] is reset with a seed and stepped with an action, returning a [`Step`]:
//! observation, reward, and Gymnasium's two end flags (`terminated`: the task ended;
//! `truncated`: the time limit cut it short). The dynamics are Gymnasium's, operation for
//! operation, so a seeded episode replayed here gives Gymnasium's numbers.
//!
//! Trigonometry is a type parameter ([`Trig`]): Gymnasium calls the C library's `sin`/`cos`
//! (through numpy), and CartPole amplifies a one-ulp difference in them until it shows in the
//! observations after a few hundred steps. [`LibmTrig`] (the default, pure Rust, the same bits
//! on a Cortex-M and a PC) is what the firmware uses; the host plugs in the C library's
//! functions (`f64::sin`/`f64::cos`, glibc on Linux) to match Gymnasium bit for bit.
//!
//! - [`cartpole`] is CartPole-v1;
//! - [`fourrooms`] is Minigrid's FourRooms map generator (walls, doors, agent, goal);
//! - [`lunarlander`] holds LunarLander-v3's names and sentences (its physics are the host's);
//! - [`np_random`] is numpy's `default_rng` (SeedSequence, PCG64, `random`, `uniform`,
//!   `integers`), for Gymnasium's seeding.
//!
//! ```
//! use embex_tasks::env::{Environment, cartpole::{CartPole, Push}};
//! let mut env: CartPole = CartPole::new(42); // gym.make("CartPole-v1").reset(seed=42)
//! assert_eq!(env.observation()[0], 0.027395604);
//! let step = env.step(Push::Right);
//! assert_eq!((step.reward, step.terminated, step.truncated), (1.0, false, false));
//! ```

pub mod cartpole;
pub mod fourrooms;
pub mod lunarlander;
pub mod np_random;

use core::fmt;

/// Sine and cosine in f64, the only transcendental functions the environments use.
pub trait Trig {
    /// `sin(x)`.
    fn sin(x: f64) -> f64;
    /// `cos(x)`.
    fn cos(x: f64) -> f64;
}

/// [`Trig`] by the `libm` crate (musl's algorithms in Rust): identical on every target.
///
/// libm's `sin`/`cos` are within 1 ulp of the true value; glibc's are correctly rounded in
/// practice, so the two differ by one ulp for some arguments. Measured on x86-64 against glibc
/// 2.36 (`tests/tests/env_cartpole.rs`, `libm_trig_divergence_is_measured`):
///
/// - sin/cos: at most 1 ulp apart; 5 946 of 200 001 arguments in `[-0.5, 0.5]` differ (rarely
///   near 0: about 0.01 % of sines below 0.01 rad, 2 % between 0.1 and 0.21 rad).
/// - Gymnasium's 15 fixture episodes (2 745 steps, 5 of them 500 steps long): identical
///   observations under libm too.
/// - 1 000 episodes of 500 steps balanced near upright: 4 reach a different f64 state. A
///   difference grows about 1.08x per step: the largest state difference is 8e-14 by step
///   100, 2e-10 by 200, 4e-7 by 300, 7e-4 by 400 and 1.5 by 500.
///
/// So the firmware's plant matches Gymnasium to 1e-6 for about 300 steps whatever happens,
/// and usually (996 of 1 000 balanced episodes) for whole episodes; use the C library's
/// functions on the host when a 500-step trace must match Gymnasium exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LibmTrig;

impl Trig for LibmTrig {
    #[inline]
    fn sin(x: f64) -> f64 {
        libm::sin(x)
    }
    #[inline]
    fn cos(x: f64) -> f64 {
        libm::cos(x)
    }
}

/// What one step returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<O> {
    /// The observation after the step.
    pub observation: O,
    /// The reward for the step.
    pub reward: f64,
    /// The episode reached a terminal state (Gymnasium's `terminated`).
    pub terminated: bool,
    /// The time limit was reached (Gymnasium's `truncated`, from its `TimeLimit` wrapper).
    pub truncated: bool,
}

impl<O> Step<O> {
    /// The episode is over: terminated or truncated.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A seeded, deterministic environment with Gymnasium's reset/step contract.
///
/// There is no "step before reset": constructors return an environment that has already been
/// reset with a seed, so stepping never fails.
pub trait Environment {
    /// What the agent sees.
    type Observation: Copy;
    /// What the agent does.
    type Action: Copy;

    /// Starts a new episode. `Some(seed)` reseeds the generator as `reset(seed=seed)`; `None`
    /// keeps drawing from the current generator, as Gymnasium's `reset()` does.
    fn reset(&mut self, seed: Option<u128>) -> Self::Observation;

    /// Advances one step. Stepping after the episode ended follows Gymnasium (the dynamics run
    /// on; see each environment for the rewards it gives then).
    fn step(&mut self, action: Self::Action) -> Step<Self::Observation>;

    /// The current observation (the last one `reset` or `step` returned).
    fn observation(&self) -> Self::Observation;
}

/// Why an environment input was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EnvError {
    /// A discrete action index outside `0..count`.
    ActionOutOfRange {
        /// The index given.
        index: i64,
        /// How many actions the environment has.
        count: usize,
    },
}

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvError::ActionOutOfRange { index, count } => {
                write!(f, "action {index} is out of range: expected 0 to {}", count.saturating_sub(1))
            }
        }
    }
}

impl core::error::Error for EnvError {}
