//! CartPole-v1, as `gymnasium.make("CartPole-v1")` (Gymnasium 1.4).
//!
//! The state `(x, x_dot, theta, theta_dot)` is f64; observations are the state rounded to f32,
//! as Gymnasium returns them. One step integrates the Barto-Sutton-Anderson equations with
//! explicit Euler over `tau = 0.02 s`, each expression evaluated in the same order as
//! `gymnasium/envs/classic_control/cartpole.py` (IEEE arithmetic is not associative, and the
//! pole amplifies any difference). No fused multiply-add is used, here or by rustc.
//!
//! - Termination: `|x| > 2.4` or `|theta| > 12 degrees` (strict comparisons, as Gymnasium).
//! - Truncation: after 500 steps (Gymnasium's `TimeLimit(max_episode_steps=500)`); both flags
//!   can be set on the same step.
//! - Reward: 1.0 for every step, including the terminating one. Stepped on after termination,
//!   Gymnasium keeps integrating and gives 0.0 while the state stays outside the bounds, and
//!   1.0 again on a step where it happens to be back inside; this does the same.
//! - Reset: each state component is `uniform(-0.05, 0.05)` from numpy's `default_rng(seed)`
//!   ([`super::np_random`]), drawn in order.
//!
//! Agreement with Gymnasium is exact (the same f32 bits) with the C library's trigonometry, and
//! within the bound measured in `tests/tests/env_cartpole.rs` with [`LibmTrig`].
//!
//! ```
//! use embex_tasks::env::{Environment, cartpole::{CartPole, Push}};
//! let mut env: CartPole = CartPole::new(0);
//! let mut steps = 0;
//! while !env.step(Push::Right).done() {
//!     steps += 1;
//! }
//! assert!(steps < 50); // always pushing right tips the pole over quickly
//! let again = env.reset(Some(0));
//! assert_eq!(again, CartPole::<embex_tasks::env::LibmTrig>::new(0).observation());
//! ```

use super::np_random::Generator;
use super::{EnvError, Environment, LibmTrig, Step, Trig};
use core::marker::PhantomData;

/// Gravity (m/s^2).
pub const GRAVITY: f64 = 9.8;
/// Cart mass (kg).
pub const MASS_CART: f64 = 1.0;
/// Pole mass (kg).
pub const MASS_POLE: f64 = 0.1;
/// Cart plus pole (kg), computed as Gymnasium does.
pub const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
/// Half the pole's length (m).
pub const LENGTH: f64 = 0.5;
/// Pole mass times half-length.
pub const POLEMASS_LENGTH: f64 = MASS_POLE * LENGTH;
/// Magnitude of the push (N).
pub const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates.
pub const TAU: f64 = 0.02;
/// Pole angle beyond which the episode terminates: 12 degrees, as `12 * 2 * math.pi / 360`.
pub const THETA_THRESHOLD_RADIANS: f64 = 24.0 * core::f64::consts::PI / 360.0;
/// Cart position beyond which the episode terminates (m).
pub const X_THRESHOLD: f64 = 2.4;
/// Steps after which the episode is truncated.
pub const MAX_EPISODE_STEPS: u32 = 500;
/// Bound of the uniform initial state.
pub const RESET_BOUND: f64 = 0.05;
/// Observation names, in order.
pub const OBSERVATION_NAMES: [&str; 4] =
    ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"];

/// The two actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Push {
    /// Action 0: push the cart to the left.
    Left,
    /// Action 1: push the cart to the right.
    Right,
}

impl Push {
    /// Number of actions.
    pub const COUNT: usize = 2;

    /// The action's index (Gymnasium's action value).
    pub fn index(self) -> usize {
        match self {
            Push::Left => 0,
            Push::Right => 1,
        }
    }
}

impl TryFrom<i64> for Push {
    type Error = EnvError;

    fn try_from(index: i64) -> Result<Self, EnvError> {
        match index {
            0 => Ok(Push::Left),
            1 => Ok(Push::Right),
            _ => Err(EnvError::ActionOutOfRange { index, count: Self::COUNT }),
        }
    }
}

/// CartPole-v1 with Gymnasium's dynamics, seeding and time limit; `T` supplies sin/cos.
#[derive(Debug, Clone)]
pub struct CartPole<T: Trig = LibmTrig> {
    state: [f64; 4],
    rng: Generator,
    elapsed_steps: u32,
    terminated_before: bool,
    trig: PhantomData<fn() -> T>,
}

impl<T: Trig> CartPole<T> {
    /// `gym.make("CartPole-v1")` followed by `reset(seed=seed)`.
    pub fn new(seed: u128) -> Self {
        let mut env = CartPole {
            state: [0.0; 4],
            rng: Generator::default_rng(seed),
            elapsed_steps: 0,
            terminated_before: false,
            trig: PhantomData,
        };
        env.reset(None);
        env
    }

    /// The f64 state `(x, x_dot, theta, theta_dot)`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Steps taken since the last reset.
    pub fn elapsed_steps(&self) -> u32 {
        self.elapsed_steps
    }

    /// The state after one Euler step under `force` (Gymnasium's expressions, in its order).
    fn integrate(state: [f64; 4], force: f64) -> [f64; 4] {
        let [x, x_dot, theta, theta_dot] = state;
        let costheta = T::cos(theta);
        let sintheta = T::sin(theta);
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        [x + TAU * x_dot, x_dot + TAU * xacc, theta + TAU * theta_dot, theta_dot + TAU * thetaacc]
    }

    fn observe(state: [f64; 4]) -> [f32; 4] {
        state.map(|v| v as f32) // round to nearest, as np.array(state, dtype=np.float32)
    }
}

impl<T: Trig> Environment for CartPole<T> {
    type Observation = [f32; 4];
    type Action = Push;

    fn reset(&mut self, seed: Option<u128>) -> [f32; 4] {
        if let Some(seed) = seed {
            self.rng = Generator::default_rng(seed);
        }
        for v in self.state.iter_mut() {
            *v = self.rng.uniform(-RESET_BOUND, RESET_BOUND);
        }
        self.elapsed_steps = 0;
        self.terminated_before = false;
        Self::observe(self.state)
    }

    fn step(&mut self, action: Push) -> Step<[f32; 4]> {
        let force = if action == Push::Right { FORCE_MAG } else { -FORCE_MAG };
        self.state = Self::integrate(self.state, force);
        let [x, _, theta, _] = self.state;
        // Gymnasium's four comparisons, not `!range.contains()`: a NaN state does not terminate.
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD_RADIANS
            || theta > THETA_THRESHOLD_RADIANS;
        let reward = if !terminated {
            1.0
        } else if !self.terminated_before {
            self.terminated_before = true; // the pole just fell: the last rewarded step
            1.0
        } else {
            0.0
        };
        self.elapsed_steps = self.elapsed_steps.saturating_add(1);
        let truncated = self.elapsed_steps >= MAX_EPISODE_STEPS;
        Step { observation: Self::observe(self.state), reward, terminated, truncated }
    }

    fn observation(&self) -> [f32; 4] {
        Self::observe(self.state)
    }
}

/// Action names, by index.
pub const ACTION_NAMES: [&str; 2] = ["push left", "push right"];

/// Sentences for a feature that pushed the chosen action's logit up (towards the action taken)
/// or down (against it), in [`OBSERVATION_NAMES`] order; `SentenceTable::write_because` adds
/// the connectives ("because ...; although ...").
pub static SENTENCES: [embex_core::explain::sentence::Sentence<'static>; 4] = [
    embex_core::explain::sentence::Sentence {
        up: "the cart is at {value} m",
        down: "the cart is at {value} m",
    },
    embex_core::explain::sentence::Sentence {
        up: "the cart moves at {value} m/s",
        down: "the cart moves at {value} m/s",
    },
    embex_core::explain::sentence::Sentence {
        up: "the pole leans {value} rad",
        down: "the pole leans {value} rad",
    },
    embex_core::explain::sentence::Sentence {
        up: "the pole turns at {value} rad/s",
        down: "the pole turns at {value} rad/s",
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_indices_round_trip() {
        for i in 0..2 {
            assert_eq!(Push::try_from(i).unwrap().index() as i64, i);
        }
        assert_eq!(Push::try_from(2), Err(EnvError::ActionOutOfRange { index: 2, count: 2 }));
        assert!(Push::try_from(-1).is_err());
    }

    #[test]
    fn truncates_at_500_steps_even_if_balanced() {
        let mut env: CartPole = CartPole::new(1);
        for k in 1..=MAX_EPISODE_STEPS {
            // Hold the state at the origin so only the time limit can end the episode.
            env.state = [0.0; 4];
            let s = env.step(if k % 2 == 0 { Push::Left } else { Push::Right });
            assert!(!s.terminated);
            assert_eq!(s.truncated, k == MAX_EPISODE_STEPS, "step {k}");
        }
        env.reset(None);
        assert_eq!(env.elapsed_steps(), 0);
    }
}
