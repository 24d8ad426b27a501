//! The `embex` subcommands, one module each.

pub mod bench;
pub mod convert;
pub mod decode;
pub mod explain_mlp;
pub mod explain_trees;
pub mod firmware;
pub mod predict;
pub mod replay;
