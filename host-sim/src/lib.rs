//! embex on a PC: the `embex` command line over embex-io (every file format) and embex-core
//! (every computation; never a second implementation).
//!
//! By purpose, each layer using only those below it:
//! - [`cmd`]: one module per subcommand, its arguments and the hand-off to the work;
//! - [`demos`]: the thesis's demos, each with its run and its figures;
//! - [`plot`]: the figure kit the demos draw with;
//! - [`firmware`]: `embex firmware check`: the firmware built, run in QEMU and held to the host
//!   record for record and to its budgets;
//! - [`sim`]: host-only simulation: the control environments by name (LunarLander-v3's Box2D
//!   world among them) and the search-and-rescue missions;
//! - [`train`]: training a dense policy without Python;
//! - [`workers`]: the thread pool and the progress bars everything above shares.
#![forbid(unsafe_code)]

pub mod cmd;
pub mod demos;
pub mod firmware;
pub mod plot;
pub mod sim;
pub mod train;
pub mod workers;
