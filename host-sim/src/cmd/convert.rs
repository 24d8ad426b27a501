//! `embex convert`: a validated model as Rust source for the firmware to compile in.

use crate::codegen::mlp_to_rust;
use crate::error::{Error, Result};
use crate::import::safetensors::load_mlp;
use crate::table::write_atomic;
use clap::Args;
use embex_core::mlp::Activation;
use std::path::PathBuf;

/// Arguments of `embex convert`.
#[derive(Debug, Clone, Args)]
pub struct ConvertArgs {
    /// The model (a safetensors network).
    #[arg(long)]
    pub model: PathBuf,
    /// Hidden activation, overriding the file's metadata.
    #[arg(long, value_parser = crate::cmd::explain_mlp::parse_activation)]
    pub activation: Option<Activation>,
    /// Write Rust source (`static` layers and a `policy()` constructor) here.
    #[arg(long)]
    pub rust: PathBuf,
}

/// Runs `embex convert`.
pub fn run(args: &ConvertArgs) -> Result<()> {
    let is_safetensors = args.model.extension().is_some_and(|e| e.eq_ignore_ascii_case("safetensors"));
    if !is_safetensors {
        return Err(Error::file(&args.model, "expected a .safetensors network"));
    }
    let model = load_mlp(&args.model, args.activation)?;
    let source = crate::codegen::source_label(&args.model);
    write_atomic(&args.rust, mlp_to_rust(&model, &source).as_bytes())?;
    eprintln!(
        "wrote {} ({} layers, {} inputs, {} outputs)",
        args.rust.display(),
        model.layers.len(),
        model.inputs(),
        model.outputs()
    );
    Ok(())
}
