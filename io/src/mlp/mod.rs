//! Dense networks read from files, owning their parameters, viewed as embex-core models.
//!
//! [`load`] reads a safetensors state dict ([`safetensors`]: `nn.Sequential`, stable-baselines3
//! PPO and DQN policies) into an [`MlpModel`], checked by the core's constructors; [`MlpModel::view`]
//! is the [`Mlp`] the core (and the firmware) runs.

pub mod safetensors;

pub use safetensors::{load_mlp as load, parse_mlp as parse};

use crate::error::{Error, Result};
use embex_core::mlp::{Activation, Layer, Mlp};
use std::path::{Path, PathBuf};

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
