//! Environments on the host: core's environments with the C library's trigonometry, which is
//! what Gymnasium uses, plus the names the command line accepts.
//!
//! Gymnasium's CartPole calls `np.sin`/`np.cos` on float64 scalars; numpy 2.4 on x86-64 Linux
//! hands those to glibc's `sin`/`cos` (checked by `tools/gym_traces.py`: 0 mismatches with
//! Python's `math.sin`/`math.cos` over 100 000 arguments, recorded in `fixtures/env/meta.json`).
//! Rust's `f64::sin`/`f64::cos` call the same glibc functions, so [`GymCartPole`] reproduces
//! Gymnasium's traces to the bit on such a machine. On another C library (macOS, musl) the
//! last bits may differ, as they would for Gymnasium itself there.
//!
//! The firmware cannot call a C library; it runs `CartPole<LibmTrig>`, whose divergence from
//! this one is measured in `tests/tests/env_cartpole.rs`.

use embex_io::error::{Error, Result};
use embex_tasks::env::Trig;
use embex_tasks::env::cartpole::CartPole;
use std::fmt;
use std::str::FromStr;

/// [`Trig`] by the platform's C library (`f64::sin`/`f64::cos`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LibcTrig;

impl Trig for LibcTrig {
    #[inline]
    fn sin(x: f64) -> f64 {
        x.sin()
    }
    #[inline]
    fn cos(x: f64) -> f64 {
        x.cos()
    }
}

/// CartPole-v1 with the C library's trigonometry: Gymnasium's numbers on the host.
pub type GymCartPole = CartPole<LibcTrig>;

/// Environment names on the command line (Gymnasium's ids, matched ignoring case).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvId {
    /// `CartPole-v1`.
    CartPoleV1,
    /// `LunarLander-v3` (discrete actions).
    LunarLanderV3,
}

impl EnvId {
    /// Every id, in the order help texts list them.
    pub const ALL: [EnvId; 2] = [EnvId::CartPoleV1, EnvId::LunarLanderV3];

    /// The name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            EnvId::CartPoleV1 => "cartpole-v1",
            EnvId::LunarLanderV3 => "lunarlander-v3",
        }
    }
}

impl fmt::Display for EnvId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EnvId {
    type Err = Error;

    fn from_str(s: &str) -> Result<EnvId> {
        Self::ALL.into_iter().find(|e| e.name().eq_ignore_ascii_case(s.trim())).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|e| e.name()).collect();
            Error::usage(format!("--env {s}: unknown environment, expected one of {}", names.join(", ")))
        })
    }
}
