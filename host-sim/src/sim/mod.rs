//! Simulation on the host only: the control environments by name ([`env`], [`task`]), with
//! LunarLander-v3's Box2D world ([`lunarlander`], behind the `lunarlander` feature), open-loop
//! replays ([`replay`]), and the
//! thesis's search-and-rescue missions ([`triage`]).
//!
//! CartPole-v1 and FourRooms are embex-tasks' (what the firmware runs); this module adds what
//! only a PC has: the C library's trigonometry, Box2D, and the mission simulator.

pub mod env;
#[cfg(feature = "lunarlander")]
pub mod lunarlander;
pub mod replay;
pub mod task;
pub mod triage;
