//! embex-tasks: the tasks of the thesis "Towards Explainable Embodied AI", over embex-core.
//!
//! `#![no_std]`, no heap, no `unsafe`, no panicking paths, as the core. The core infers and
//! explains; this crate holds what the thesis's experiments run it on, so that a user who wants
//! DeepSHAP or TreeSHAP on their own robot takes `embex-core` alone:
//!
//! - [`env`](mod@env): CartPole-v1 (chapter 3), Minigrid's FourRooms generator (chapter 7), numpy's
//!   seeding, LunarLander-v3's names (its physics are the host's).
//! - [`nav`]: occupancy grids, field of view, frontiers, A*, and explained navigation decisions
//!   (nearest-frontier exploration, embedding-guided object search, the goal rule; chapters 5-7).
//! - `control` (feature `hal`): the sense-act-explain-log loop over embedded-hal 1.0 traits.
//! - [`triage`]: the search-and-rescue models' features, classes and sentences (chapter 4).
//!
//! It depends on embex-core and never the other way.

#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

#[cfg(test)]
extern crate std;

#[cfg(feature = "hal")]
pub mod control;
pub mod env;
pub mod nav;
pub mod triage;
