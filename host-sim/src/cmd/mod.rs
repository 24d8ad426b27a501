//! The `embex` subcommands, one module each.

pub mod bench;
pub mod convert;
pub mod explain_mlp;
pub mod explain_trees;
pub mod predict;
