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
pub mod stream;
pub mod train;
pub mod triage;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use embex_io::explain::{MlpMethod, TreeAlgorithm};
use embex_io::table::{AttributionRow, render_attributions, write_atomic};
use embex_io::trees::TreeFormat;
use std::path::Path;

/// Writes attribution rows to `out` (the `--out` of `explain-*` and `bench`): Parquet when the
/// path ends in `.parquet`, CSV otherwise; the same columns either way.
pub fn write_attributions(out: &Path, features: &[String], rows: &[AttributionRow]) -> embex_io::Result<()> {
    if embex_io::parquet::is_parquet(out) {
        embex_io::parquet::write_attributions(out, features, rows)
    } else {
        write_atomic(out, render_attributions(features, rows).as_bytes())
    }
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

/// A rayon pool of `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> embex_io::Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(embex_io::error::Error::usage("--threads: at least 1"));
        }
        b = b.num_threads(n);
    }
    b.build().map_err(|e| embex_io::error::Error::usage(format!("cannot start worker threads: {e}")))
}
