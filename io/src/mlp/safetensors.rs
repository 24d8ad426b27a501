//! Dense networks from safetensors files.
//!
//! Three layouts are recognised from the tensor names:
//! - a PyTorch `nn.Sequential` state dict: `0.weight`, `0.bias`, `2.weight`, ... (Linear layers
//!   at any indices, in index order); the hidden activation comes from `--activation` or the
//!   metadata key `activation`; the output layer is linear;
//! - a stable-baselines3 PPO policy: `mlp_extractor.policy_net.<i>.*` then `action_net.*`
//!   (tanh unless told otherwise); value-network tensors are ignored;
//! - a stable-baselines3 DQN policy: `q_net.q_net.<i>.*` (relu unless told otherwise); the
//!   target network is ignored.
//!
//! The stable-baselines3 layouts are the ones [`super::sb3`] reads from `model.zip` files
//! (one implementation for both).
//!
//! F32 tensors are read as they are; F64, F16 and BF16 are converted to f32; any other dtype is
//! rejected. Any tensor name outside the layout is rejected, so a mistyped export cannot load
//! half a network.

use super::MlpModel;
use super::layout::Layout;
use crate::dtype::StoredFloat;
use crate::error::{Error, Result};
use embex_core::mlp::Activation;
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::Path;

/// Reads a network from `path`; `activation` overrides the file's hidden activation.
pub fn load_mlp(path: &Path, activation: Option<Activation>) -> Result<MlpModel> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_FILE_BYTES)?;
    parse_mlp(path, &bytes, activation)
}

/// Parses safetensors bytes (see the module doc); `path` is used in messages.
pub fn parse_mlp(path: &Path, bytes: &[u8], activation: Option<Activation>) -> Result<MlpModel> {
    let (tensors, metadata) = open(path, bytes)?;
    let names = sorted_names(&tensors);
    if names.is_empty() {
        return Err(Error::file(path, "contains no tensors"));
    }
    let activation = activation.or(metadata_activation(path, &metadata)?);
    let mut layout = Layout::detect(path, &names, activation)?;
    if let Some(eps) = metadata.get("batch_norm_eps") {
        layout.batch_norm_eps =
            eps.parse().ok().filter(|e: &f64| e.is_finite() && *e >= 0.0).ok_or_else(|| {
                Error::file(path, format!("metadata batch_norm_eps '{eps}' is not a non-negative number"))
            })?;
    }
    let layers = layout.layers(path, |name| read_f32(path, &tensors, name))?;
    MlpModel::new(path, layout.name, layers)
}

/// Largest JSON header accepted (bytes). A dense network's header is about 100 bytes per
/// tensor, a few kilobytes; the safetensors crate parses a header into memory of 20 times
/// its size or more (a million empty tensor entries, 60 MB of header, took over 1 GiB), so a
/// larger one is refused before it is parsed.
pub const MAX_HEADER: u64 = 4 << 20;

/// The tensors and the header's metadata (empty if none); a file the safetensors crate
/// rejects is described in plain words.
fn open<'b>(path: &Path, bytes: &'b [u8]) -> Result<(SafeTensors<'b>, HashMap<String, String>)> {
    if let Some(n) = bytes.first_chunk::<8>().map(|b| u64::from_le_bytes(*b)).filter(|&n| n > MAX_HEADER) {
        return Err(Error::file(
            path,
            format!(
                "not a valid safetensors file: a header of {n} bytes is larger than the {MAX_HEADER} accepted"
            ),
        ));
    }
    let (_, meta) = SafeTensors::read_metadata(bytes)
        .map_err(|e| Error::file(path, format!("not a valid safetensors file: {}", describe(&e))))?;
    let tensors = SafeTensors::deserialize(bytes)
        .map_err(|e| Error::file(path, format!("not a valid safetensors file: {}", describe(&e))))?;
    Ok((tensors, meta.metadata().clone().unwrap_or_default()))
}

/// The tensor names, sorted.
fn sorted_names(tensors: &SafeTensors<'_>) -> Vec<String> {
    let mut names: Vec<String> = tensors.names().into_iter().map(str::to_string).collect();
    names.sort();
    names
}

/// The metadata key `activation`, if present; a name that is not an activation is rejected.
fn metadata_activation(path: &Path, metadata: &HashMap<String, String>) -> Result<Option<Activation>> {
    match metadata.get("activation") {
        Some(name) => Ok(Some(Activation::from_name(name).ok_or_else(|| {
            Error::file(path, format!("metadata activation '{name}' is not one of {}", Activation::SPELLINGS))
        })?)),
        None => Ok(None),
    }
}

/// A safetensors error in plain words.
fn describe(e: &safetensors::SafeTensorError) -> String {
    use safetensors::SafeTensorError as E;
    match e {
        E::HeaderTooSmall | E::HeaderTooLarge => "the header is truncated or too large".to_string(),
        E::InvalidHeaderLength => {
            "the header length points past the end of the file (truncated?)".to_string()
        }
        E::MetadataIncompleteBuffer => {
            "tensor data is truncated (offsets past the end of the file)".to_string()
        }
        E::InvalidOffset(name) => format!("tensor {name} has offsets outside the data"),
        other => other.to_string(),
    }
}

/// A tensor's shape and values as f32.
fn read_f32(path: &Path, tensors: &SafeTensors<'_>, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
    let t = tensors.tensor(name).map_err(|_| Error::file(path, format!("missing tensor {name}")))?;
    let shape = t.shape().to_vec();
    let data = t.data();
    let kind = match t.dtype() {
        Dtype::F32 => StoredFloat::F32,
        Dtype::F64 => StoredFloat::F64,
        Dtype::F16 => StoredFloat::F16,
        Dtype::BF16 => StoredFloat::Bf16,
        other => {
            return Err(Error::file(
                path,
                format!("tensor {name} has dtype {other:?}; expected F32, F64, F16 or BF16"),
            ));
        }
    };
    let values = kind.to_f32(data);
    let count: usize = shape.iter().product();
    if values.len() != count {
        return Err(Error::file(path, format!("tensor {name}: {} values for shape {shape:?}", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::file(path, format!("tensor {name}: value {i} is NaN or infinite")));
    }
    Ok((shape, values))
}

/// The model as safetensors bytes in the `nn.Sequential` layout, with `metadata` (which should
/// hold `activation`).
pub fn to_bytes(model: &MlpModel, metadata: &[(&str, String)]) -> Result<Vec<u8>> {
    use safetensors::tensor::TensorView;
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = model
        .layers
        .iter()
        .enumerate()
        .flat_map(|(i, l)| {
            let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
            [
                (format!("{}.weight", 2 * i), vec![l.outputs, l.inputs], le(&l.weights)),
                (format!("{}.bias", 2 * i), vec![l.outputs], le(&l.bias)),
            ]
        })
        .collect();
    let mut views = Vec::with_capacity(bytes.len());
    for (name, shape, data) in &bytes {
        let view = TensorView::new(safetensors::Dtype::F32, shape.clone(), data)
            .map_err(|e| Error::usage(format!("tensor {name}: {e}")))?;
        views.push((name.clone(), view));
    }
    let meta = metadata.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    safetensors::serialize(views, Some(meta)).map_err(|e| Error::usage(format!("safetensors: {e}")))
}
