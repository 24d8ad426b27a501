//! The `embex` subcommands, one module each.

pub mod bench;
pub mod convert;
pub mod decode;
pub mod demo;
pub mod explain_mlp;
pub mod explain_trees;
pub mod firmware;
pub mod plot;
pub mod predict;
pub mod replay;
pub mod train;
pub mod triage;

use crate::plot::explanations::{Kind, parse_rows};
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
        .ok_or_else(|| format!("'{s}' is not one of {}", embex_core::mlp::Activation::SPELLINGS))
}

/// The kind of figure of `embex plot`, listed in `--help`.
pub fn plot_kind_arg() -> impl TypedValueParser<Value = Kind> {
    PossibleValuesParser::new(Kind::ALL.map(Kind::name)).try_map(|s| s.parse::<Kind>())
}

/// The rows of `embex plot --rows`, in the order given (one argument, not a list of them).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RowList(pub Vec<usize>);

/// `--rows` of `embex plot`: row numbers and ranges, `0,5,10-12`.
pub fn rows_arg() -> impl TypedValueParser<Value = RowList> {
    clap::builder::NonEmptyStringValueParser::new().try_map(|s| parse_rows(&s).map(RowList))
}

/// `--max-display` of `embex plot`: at least 1.
pub fn max_display_arg() -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::new().range(1..)
}
