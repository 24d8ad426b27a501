//! embex on a PC: the `embex` command line, simulated environments, training, demos, plots,
//! benchmarks and the firmware check, over embex-io (every file format) and embex-core (every
//! computation; never a second implementation).
#![forbid(unsafe_code)]

pub mod cmd;
pub mod demo;
pub mod env;
pub mod firmware;
pub mod goalnav;
pub mod nav;
pub mod objectnav;
pub mod plot;
pub mod task;
pub mod train;
pub mod triage;
