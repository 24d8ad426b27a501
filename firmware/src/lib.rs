//! embex on a microcontroller: what the applications in `src/bin/` share.
//!
//! | module | what it is |
//! |---|---|
//! | [`generated`] | the compiled-in models, written by `embex convert` and checked by `embex firmware check` |
//! | [`board`] | what differs between the QEMU targets: runtime, instruction counter, semihosting, exit |
//! | [`hostfile`] | files on the host, through semihosting (inputs, frames, stats) |
//! | `logger` | the defmt global logger, to the host's console through semihosting |
//! | [`stack`] | the stack's high-water mark |
//! | [`board_app`] | the CartPole loop over real boards' embedded-hal devices (`boards/`) |
//!
//! The applications, one image each: `cartpole` (the control loop, every step acted on,
//! explained and framed; the Cortex-M4F, Cortex-M0 and RISC-V images), `triage` (the chapter-4
//! models explaining a recorded mission), `lunarlander` (the trained DQN explaining a recorded
//! episode; built with `--features shared-pattern`) and `explore` (nearest-frontier exploration
//! of FourRooms maps with clutter). Each is checked against the host by `embex firmware check`.
//!
//! The QEMU support (`board`, `hostfile`, the logger, `stack` and the release panic handler)
//! comes with the default feature `qemu`; the board examples depend on this library without it
//! (they log over RTT and keep `panic-probe`). Nothing allocates; a release image links only if
//! no panic path is left (see `panic`).
#![no_std]
#![deny(unsafe_code)]

pub mod generated;

#[cfg(feature = "qemu")]
pub mod board;
#[cfg(feature = "qemu")]
pub mod hostfile;
#[cfg(feature = "qemu")]
mod logger;
#[cfg(feature = "qemu")]
mod panic;
#[cfg(feature = "qemu")]
pub mod stack;

// ARMv7-M and up (the boards' Cortex-M4F): it times steps with the DWT cycle counter, which
// the Cortex-M0 lacks.
#[cfg(all(target_arch = "arm", target_has_atomic = "32"))]
pub mod board_app;

/// Logs why the run cannot go on; returns `false` (the run's result).
#[cfg(feature = "qemu")]
pub fn rejected(what: &str, e: impl defmt::Format) -> bool {
    defmt::error!("{=str}: {}", what, e);
    false
}
