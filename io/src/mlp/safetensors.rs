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
//! F32 tensors are read as they are; F64, F16 and BF16 are converted to f32; any other dtype is
//! rejected. Any tensor name outside the layout is rejected, so a mistyped export cannot load
//! half a network.

use super::{DenseParams, MlpModel};
use crate::error::{Error, Result};
use embex_core::mlp::Activation;
use safetensors::{Dtype, SafeTensors};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Reads a network from `path`; `activation` overrides the file's hidden activation.
pub fn load_mlp(path: &Path, activation: Option<Activation>) -> Result<MlpModel> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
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
    let layout = Layout::of(path, &names, activation)?;
    if layout.prefixes.is_empty() {
        return Err(Error::file(path, "no layers found"));
    }
    let last = layout.prefixes.len() - 1;
    let layers = layout
        .prefixes
        .iter()
        .enumerate()
        .map(|(i, prefix)| {
            read_layer(path, &tensors, prefix, if i == last { Activation::Identity } else { layout.hidden })
        })
        .collect::<Result<Vec<_>>>()?;
    MlpModel::new(path, layout.name, layers)
}

/// The tensors and the header's metadata (empty if none); a file the safetensors crate
/// rejects is described in plain words.
fn open<'b>(path: &Path, bytes: &'b [u8]) -> Result<(SafeTensors<'b>, HashMap<String, String>)> {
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
            Error::file(
                path,
                format!("metadata activation '{name}' is not one of identity, relu, tanh, sigmoid"),
            )
        })?)),
        None => Ok(None),
    }
}

/// Which network the tensor names describe.
struct Layout {
    /// The layout's name for messages.
    name: &'static str,
    /// The layers' tensor name prefixes (`<prefix>.weight`, `<prefix>.bias`), input first.
    prefixes: Vec<String>,
    /// The hidden layers' activation.
    hidden: Activation,
}

impl Layout {
    /// Recognises the layout (PPO, DQN, else `nn.Sequential`) and its layers; `activation` (the
    /// caller's or the metadata's) overrides the layout's default, which `nn.Sequential` lacks.
    fn of(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        if names.iter().any(|n| n.starts_with("mlp_extractor.policy_net.")) {
            check_known(
                path,
                names,
                &[
                    "mlp_extractor.",
                    "action_net.",
                    "value_net.",
                    "log_std",
                    "features_extractor.",
                    "pi_features_extractor.",
                    "vf_features_extractor.",
                ],
            )?;
            let mut prefixes = indexed_prefixes(path, names, "mlp_extractor.policy_net.")?;
            prefixes.push("action_net".to_string());
            let hidden = activation.unwrap_or(Activation::Tanh);
            Ok(Layout { name: "stable-baselines3 PPO", prefixes, hidden })
        } else if names.iter().any(|n| n.starts_with("q_net.q_net.")) {
            check_known(
                path,
                names,
                &[
                    "q_net.q_net.",
                    "q_net_target.",
                    "q_net.features_extractor.",
                    "q_net_target.features_extractor.",
                ],
            )?;
            let prefixes = indexed_prefixes(path, names, "q_net.q_net.")?;
            let hidden = activation.unwrap_or(Activation::Relu);
            Ok(Layout { name: "stable-baselines3 DQN", prefixes, hidden })
        } else {
            let prefixes = indexed_prefixes(path, names, "")?;
            let hidden = activation.ok_or_else(|| {
                Error::file(
                    path,
                    "no hidden activation: pass --activation or set the metadata key 'activation'",
                )
            })?;
            Ok(Layout { name: "nn.Sequential", prefixes, hidden })
        }
    }
}

/// The layer `<prefix>.weight` (`[outputs, inputs]`) and `<prefix>.bias` (`[outputs]`) with
/// activation `act`; a missing tensor or a shape that does not fit is rejected.
fn read_layer(path: &Path, tensors: &SafeTensors<'_>, prefix: &str, act: Activation) -> Result<DenseParams> {
    let wname = format!("{prefix}.weight");
    let bname = format!("{prefix}.bias");
    let (wshape, weights) = read_f32(path, tensors, &wname)?;
    let (bshape, bias) = read_f32(path, tensors, &bname)?;
    let [outputs, inputs] = wshape[..] else {
        return Err(Error::file(
            path,
            format!("tensor {wname} has shape {wshape:?}, expected [outputs, inputs]"),
        ));
    };
    if bshape != [outputs] {
        return Err(Error::file(path, format!("tensor {bname} has shape {bshape:?}, expected [{outputs}]")));
    }
    Ok(DenseParams { name: wname, inputs, outputs, weights, bias, activation: act })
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

/// Rejects names outside the allowed prefixes.
fn check_known(path: &Path, names: &[String], allowed: &[&str]) -> Result<()> {
    match names.iter().find(|n| !allowed.iter().any(|a| n.starts_with(a))) {
        Some(n) => Err(Error::file(path, format!("unknown tensor '{n}' for this layout"))),
        None => Ok(()),
    }
}

/// The `<prefix><i>` layer names with both `.weight` and `.bias`, by index. Under an empty
/// prefix every tensor must be such a name.
fn indexed_prefixes(path: &Path, names: &[String], prefix: &str) -> Result<Vec<String>> {
    let mut found: BTreeMap<usize, (bool, bool)> = BTreeMap::new();
    for n in names {
        let Some(rest) = n.strip_prefix(prefix) else { continue };
        let parsed = rest.split_once('.').and_then(|(i, kind)| Some((i.parse::<usize>().ok()?, kind)));
        match parsed {
            Some((i, "weight")) => found.entry(i).or_default().0 = true,
            Some((i, "bias")) => found.entry(i).or_default().1 = true,
            _ if prefix.is_empty() => {
                return Err(Error::file(
                    path,
                    format!(
                        "unknown tensor '{n}': expected nn.Sequential names like 0.weight, 0.bias, or a stable-baselines3 policy"
                    ),
                ));
            }
            _ if prefix.starts_with("mlp_extractor.") || prefix.starts_with("q_net.") => {
                return Err(Error::file(path, format!("unknown tensor '{n}'")));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    for (i, (w, b)) in found {
        let base = format!("{prefix}{i}");
        if !w {
            return Err(Error::file(path, format!("missing tensor {base}.weight (found {base}.bias)")));
        }
        if !b {
            return Err(Error::file(path, format!("missing tensor {base}.bias (found {base}.weight)")));
        }
        out.push(base);
    }
    Ok(out)
}

/// A tensor's shape and values as f32.
fn read_f32(path: &Path, tensors: &SafeTensors<'_>, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
    let t = tensors.tensor(name).map_err(|_| Error::file(path, format!("missing tensor {name}")))?;
    let shape = t.shape().to_vec();
    let data = t.data();
    let values: Vec<f32> = match t.dtype() {
        Dtype::F32 => data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect(),
        Dtype::F16 => data.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
        Dtype::BF16 => {
            data.chunks_exact(2).map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32()).collect()
        }
        other => {
            return Err(Error::file(
                path,
                format!("tensor {name} has dtype {other:?}; expected F32, F64, F16 or BF16"),
            ));
        }
    };
    let count: usize = shape.iter().product();
    if values.len() != count {
        return Err(Error::file(path, format!("tensor {name}: {} values for shape {shape:?}", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::file(path, format!("tensor {name}: value {i} is NaN or infinite")));
    }
    Ok((shape, values))
}
