//! Dense networks read from files, owning their parameters, viewed as embex-core models.
//!
//! [`load`] reads a safetensors state dict ([`safetensors`]: `nn.Sequential`, stable-baselines3
//! PPO and DQN policies), a stable-baselines3 `model.zip` ([`sb3`]: PPO, A2C, DQN, SAC, TD3) or an
//! ONNX graph ([`onnx`]: `torch.onnx.export` of a dense network; with a final Softmax the
//! outputs are its logits) into an [`MlpModel`], checked by the core's constructors;
//! [`MlpModel::view`] is the [`Mlp`] the core (and the firmware) runs. [`normalize`] folds
//! stable-baselines3's `VecNormalize` statistics in as the network's first stage.

mod layout;
pub mod normalize;
pub mod onnx;
pub mod safetensors;
pub mod sb3;

pub use normalize::ObsNormalization;

use crate::error::{Error, Result};
use embex_core::mlp::{Activation, Layer, Mlp};
use std::path::{Path, PathBuf};

/// Reads a network from `path` (format by content or extension, see [`parse`]); `activation`
/// overrides a safetensors file's hidden activation.
pub fn load(path: &Path, activation: Option<Activation>) -> Result<MlpModel> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_FILE_BYTES)?;
    parse(path, &bytes, activation)
}

/// Parses a network file's bytes: a zip archive (`PK\x03\x04`) is a stable-baselines3
/// `model.zip`, `.onnx` (or protobuf content) an ONNX graph, anything else a safetensors file;
/// `path` is used in messages and for its extension.
pub fn parse(path: &Path, bytes: &[u8], activation: Option<Activation>) -> Result<MlpModel> {
    if bytes.starts_with(sb3::ZIP_MAGIC) {
        return sb3::parse_zip(path, bytes, activation);
    }
    if onnx::looks_like_onnx(path, bytes) {
        return onnx::parse_mlp(path, bytes, activation);
    }
    safetensors::parse_mlp(path, bytes, activation)
}

/// Reads a network from `path` ([`load`]) and folds in the observation normalization stored
/// at `obs_normalization` ([`normalize::load`], [`MlpModel::with_obs_normalization`]).
pub fn load_with(
    path: &Path,
    activation: Option<Activation>,
    obs_normalization: Option<&Path>,
) -> Result<MlpModel> {
    let model = load(path, activation)?;
    match obs_normalization {
        Some(p) => model.with_obs_normalization(&normalize::load(p)?, p),
        None => Ok(model),
    }
}

/// One dense layer's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseParams {
    /// Name of the weight tensor in the source file (for messages).
    pub name: String,
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Row-major `outputs x inputs`.
    pub weights: Vec<f32>,
    /// One per output.
    pub bias: Vec<f32>,
    /// Activation after the layer.
    pub activation: Activation,
}

/// A dense network read from a file, validated by embex-core when loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpModel {
    /// Where it came from.
    pub path: PathBuf,
    /// The layout found (`nn.Sequential`, `stable-baselines3 PPO`, ...).
    pub layout: String,
    /// Layers, input side first.
    pub layers: Vec<DenseParams>,
}

impl MlpModel {
    /// Checks the layers with embex-core, naming the offending tensor on failure.
    pub fn new(path: &Path, layout: impl Into<String>, layers: Vec<DenseParams>) -> Result<Self> {
        let model = MlpModel { path: path.to_path_buf(), layout: layout.into(), layers };
        model.view()?;
        Ok(model)
    }

    /// The core view of the network (the code the firmware runs).
    pub fn view(&self) -> Result<Mlp<'_>> {
        let mut layers = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            let layer = Layer::new(l.inputs, l.outputs, &l.weights, &l.bias, l.activation)
                .map_err(|e| Error::file(&self.path, format!("tensor {}: {e}", l.name)))?;
            layers.push(layer);
        }
        Mlp::new(&layers).map_err(|e| {
            let detail = match e {
                embex_core::mlp::MlpError::LayerMismatch { layer, expected, found } => format!(
                    "tensor {} takes {found} inputs but the layer before it has {expected} outputs",
                    self.layers.get(layer).map_or("?", |l| l.name.as_str())
                ),
                other => other.to_string(),
            };
            Error::file(&self.path, detail)
        })
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }
}
