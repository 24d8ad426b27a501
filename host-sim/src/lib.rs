//! embex on a PC: model importers, the `embex` command line, simulated environments, plots and
//! benchmarks, all running embex-core's code (never a second implementation).
#![forbid(unsafe_code)]

pub mod cmd;
pub mod codegen;
pub mod demo;
pub mod env;
pub mod error;
pub mod frames;
pub mod import;
pub mod model;
pub mod plot;
pub mod table;
pub mod task;
pub mod train;
pub mod triage;
