//! `embex convert`: a validated model as Rust source for the firmware to compile in, and for
//! tree models also as a compact postcard blob.
//!
//! A `.safetensors` or `.onnx` network (see [`embex_io::mlp`]; an ONNX graph's final Softmax is
//! left out: the compiled network gives logits) becomes `static` [`embex_core::mlp::Dense`] layers and a `policy()`
//! constructor (see [`embex_io::codegen::mlp_to_rust`]). For tree models:
//!
//! The blob (`--blob`) is `EMBXTREE`, a little-endian u16 layout version, then the postcard
//! encoding of [`embex_io::trees::TreeModel`]; `embex` reads it back with `--format embex`. The Rust source
//! (`--rust`) holds the arrays as `static`s and a `model()` function that runs the core's
//! `Ensemble::new_checked` over them, so firmware compiles the model into flash.

use crate::cmd::format_arg;
use clap::Args;
use embex_io::table::write_atomic;
use embex_io::trees::{self, TreeFormat};
use embex_io::{Error, Result};
use std::path::PathBuf;

/// Arguments of `embex convert`.
#[derive(Debug, Clone, Args)]
pub struct ConvertArgs {
    /// The model file: a tree model, or a network (.safetensors, or .onnx from torch.onnx.export;
    /// a final Softmax is left out, so the compiled network gives logits).
    #[arg(long)]
    pub model: PathBuf,
    /// The model's format (detected when omitted).
    #[arg(long, value_parser = format_arg())]
    pub format: Option<TreeFormat>,
    /// Write the postcard blob here.
    #[arg(long)]
    pub blob: Option<PathBuf>,
    /// Write Rust source here.
    #[arg(long)]
    pub rust: Option<PathBuf>,
    /// A network's hidden activation, overriding the file's metadata.
    #[arg(long, value_parser = crate::cmd::parse_activation)]
    pub activation: Option<embex_core::mlp::Activation>,
    /// A network's stable-baselines3 `VecNormalize` statistics (`vec_normalize.pkl`), folded in
    /// as its first stage so the device takes raw observations.
    #[arg(long, value_name = "VECNORM.pkl")]
    pub obs_normalization: Option<std::path::PathBuf>,
}

/// Runs `embex convert`.
pub fn run(args: &ConvertArgs) -> Result<()> {
    if args.blob.is_none() && args.rust.is_none() {
        return Err(Error::usage("convert: give --blob FILE and/or --rust FILE"));
    }
    let network = ["safetensors", "onnx", "zip"];
    if args.model.extension().is_some_and(|e| network.iter().any(|n| e.eq_ignore_ascii_case(n))) {
        return convert_mlp(args);
    }
    let model = trees::load(&args.model, args.format)?;
    if let Some(p) = &args.blob {
        let blob = model.to_blob()?;
        write_atomic(p, &blob)?;
        eprintln!("wrote {} ({} bytes)", p.display(), blob.len());
    }
    if let Some(p) = &args.rust {
        write_atomic(p, embex_io::codegen::trees_to_rust(&model).as_bytes())?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// A network (safetensors, stable-baselines3 model.zip or ONNX) to Rust source.
fn convert_mlp(args: &ConvertArgs) -> Result<()> {
    if args.blob.is_some() {
        return Err(Error::file(
            &args.model,
            "--blob is for tree models; networks are compiled in with --rust",
        ));
    }
    let Some(rust) = &args.rust else {
        return Err(Error::usage("convert: give --rust FILE for a network"));
    };
    let model = embex_io::mlp::load_with(&args.model, args.activation, args.obs_normalization.as_deref())?;
    let source = embex_io::codegen::source_label(&args.model);
    write_atomic(rust, embex_io::codegen::mlp_to_rust(&model, &source).as_bytes())?;
    eprintln!(
        "wrote {} ({} layers, {} inputs, {} outputs)",
        rust.display(),
        model.layers.len(),
        model.inputs(),
        model.outputs()
    );
    Ok(())
}
