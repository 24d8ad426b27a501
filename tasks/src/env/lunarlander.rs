//! LunarLander-v3's names and sentences (its Box2D physics run on the host, in `embex-host-sim`;
//! the device explains the states the host's episode recorded).

use embex_core::explain::sentence::Sentence;

/// Observation names, in Gymnasium's order.
pub const OBSERVATION_NAMES: [&str; 8] =
    ["x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg_contact", "right_leg_contact"];

/// Action names, by index.
pub const ACTION_NAMES: [&str; 4] = ["noop", "fire left", "fire main", "fire right"];

/// LunarLander-v3's step limit (Gymnasium's `TimeLimit(max_episode_steps=1000)`).
pub const MAX_EPISODE_STEPS: u32 = 1000;

/// Sentences for a feature that raised the chosen action's Q-value (towards the action taken)
/// or lowered it, in [`OBSERVATION_NAMES`] order (positions and speeds in the observation's
/// normalised units; `SentenceTable::write_because` adds the connectives).
pub static SENTENCES: [Sentence<'static>; 8] = [
    Sentence { up: "the lander is at x {value}", down: "the lander is at x {value}" },
    Sentence { up: "the lander is at height {value}", down: "the lander is at height {value}" },
    Sentence { up: "it drifts sideways at {value}", down: "it drifts sideways at {value}" },
    Sentence { up: "it falls at {value}", down: "it falls at {value}" },
    Sentence { up: "it is tilted {value} rad", down: "it is tilted {value} rad" },
    Sentence { up: "it turns at {value}", down: "it turns at {value}" },
    Sentence { up: "the left leg touches ({value})", down: "the left leg touches ({value})" },
    Sentence { up: "the right leg touches ({value})", down: "the right leg touches ({value})" },
];
