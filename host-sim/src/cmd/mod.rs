//! The `embex` subcommands, one module each.

pub mod bench;
pub mod convert;
pub mod decode;
pub mod demo;
pub mod explain_mlp;
pub mod explain_trees;
pub mod firmware;
pub mod predict;
pub mod replay;
pub mod train;
pub mod triage;

use clap::builder::{PossibleValuesParser, RangedU64ValueParser, TypedValueParser};
use embex_io::explain::{MlpMethod, TreeAlgorithm};
use embex_io::trees::TreeFormat;

/// `--chunk-rows`: a row count of at least 1.
pub fn chunk_rows_arg() -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(1..)
}

/// `--format`: one of embex-io's tree formats, listed in `--help`.
pub fn format_arg() -> impl TypedValueParser<Value = TreeFormat> {
    PossibleValuesParser::new(TreeFormat::ALL.map(TreeFormat::name)).try_map(|s| s.parse::<TreeFormat>())
}

/// `--method` of `explain-mlp`.
pub fn method_arg() -> impl TypedValueParser<Value = MlpMethod> {
    PossibleValuesParser::new(MlpMethod::ALL.map(MlpMethod::name)).try_map(|s| s.parse::<MlpMethod>())
}

/// `--algorithm` of `explain-trees`.
pub fn algorithm_arg() -> impl TypedValueParser<Value = TreeAlgorithm> {
    PossibleValuesParser::new(["fast", "classic", "leaves"]).try_map(|s| s.parse::<TreeAlgorithm>())
}

/// `--activation`: a hidden activation by name.
pub fn parse_activation(s: &str) -> std::result::Result<embex_core::mlp::Activation, String> {
    embex_core::mlp::Activation::from_name(s)
        .ok_or_else(|| format!("'{s}' is not one of identity, relu, tanh, sigmoid"))
}
