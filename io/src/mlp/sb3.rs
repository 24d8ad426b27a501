//! stable-baselines3 `model.zip` files (`model.save(...)`), read without running their code.
//!
//! The zip holds `data` (JSON; objects that JSON cannot hold are cloudpickled under
//! `:serialized:`, read here by [`crate::pickle`]) and `policy.pth` (a torch checkpoint of the
//! policy's state dict, [`crate::torch`]). From `data`: the policy class (which algorithm, and
//! that it is an MLP policy), the observation space (a flat `Box`), the action space
//! (`Discrete(n)` or a flat `Box`) and `policy_kwargs` (`activation_fn`,
//! `features_extractor_class`). The explained network, its output in the environment's terms:
//!
//! | algorithm | layers | output |
//! |---|---|---|
//! | PPO, A2C (Discrete) | `mlp_extractor.policy_net.*`, `action_net` | action logits |
//! | PPO, A2C (Box) | the same | the Gaussian mean (log_std ignored; before clipping) |
//! | DQN | `q_net.q_net.*` | Q-values |
//! | SAC | `actor.latent_pi.*`, `actor.mu`, tanh, rescale | deterministic action in env units |
//! | TD3 | `actor.mu.*` (ends in tanh), rescale | deterministic action in env units |
//!
//! The rescale is a final diagonal layer computing SB3's `unscale_action`,
//! `low + 0.5 * (a + 1) * (high - low)`, so the output is `predict(obs, deterministic=True)`
//! before clipping. Hidden activations default to SB3's (tanh for PPO/A2C, relu otherwise).
//! Rejected, each with one line: CNN and multi-input policies, image (non-flat) or `Dict`
//! observations, `MultiDiscrete`/`MultiBinary` actions, features extractors other than
//! `FlattenExtractor`, activations other than the eleven `torch.nn` classes embex computes
//! (ReLU, Tanh, Sigmoid, Identity, LeakyReLU, ELU, SELU, SiLU, GELU, Softplus, Hardtanh), squashed PPO
//! outputs, other algorithms, and missing or misshapen tensors.

use super::MlpModel;
use super::layout::{Layout, rescale_layer};
use crate::error::{Error, Result};
use crate::pickle::{self, Value};
use crate::torch::{self, Zip};
use embex_core::mlp::Activation;
use std::path::Path;

/// The first bytes of a zip archive (a local file header).
pub const ZIP_MAGIC: &[u8; 4] = b"PK\x03\x04";

/// Largest `data` entry read (bytes): the JSON of the algorithm's settings and pickled spaces,
/// tens of kilobytes in a real `model.zip`; decoded JSON takes up to about 30 times its size.
pub const MAX_DATA: u64 = 4 << 20;

/// Which algorithm saved the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    /// Proximal policy optimisation (`ActorCriticPolicy`).
    Ppo,
    /// Advantage actor-critic (`ActorCriticPolicy`).
    A2c,
    /// Deep Q-network (`DQNPolicy`).
    Dqn,
    /// Soft actor-critic (`SACPolicy`).
    Sac,
    /// Twin delayed DDPG (`TD3Policy`).
    Td3,
}

/// An action space the explained network maps to.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionSpace {
    /// `Discrete(n)`: one output per action.
    Discrete(usize),
    /// A flat `Box` with these bounds.
    Box {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
}

/// What `data` says about the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Sb3Info {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Observation size (a flat `Box`).
    pub observations: usize,
    /// The action space.
    pub actions: ActionSpace,
    /// `policy_kwargs["activation_fn"]`, if given.
    pub activation: Option<Activation>,
}

/// Reads a stable-baselines3 `model.zip` (see the module doc); `activation` overrides the
/// hidden activation; `path` names the file in errors.
pub fn parse_zip(path: &Path, bytes: &[u8], activation: Option<Activation>) -> Result<MlpModel> {
    let mut zip = Zip::open(path, bytes)?;
    if !zip.has("data") {
        return Err(Error::file(path, "not a stable-baselines3 model.zip: it has no 'data' entry"));
    }
    let data = zip.read_at_most("data", MAX_DATA)?;
    let info = read_info(path, &data)?;
    if !zip.has("policy.pth") {
        return Err(Error::file(
            path,
            "stable-baselines3 model.zip without 'policy.pth' (the policy's weights)",
        ));
    }
    let pth = zip.read("policy.pth")?;
    let pth_label = path.join("policy.pth");
    let state = torch::read_state_dict(&pth_label, &pth)?;
    from_state_dict(path, &pth_label, &info, &state, activation)
}

/// The explained network of a stable-baselines3 policy from its state dict and what `data`
/// says (the algorithm, the spaces, the activation), as [`parse_zip`] builds it from a
/// `model.zip`: the Python package calls it with the tensors of a live policy object.
/// `path` names the model and `pth_label` its weights in messages; `activation` overrides
/// `info.activation`.
pub fn from_state_dict(
    path: &Path,
    pth_label: &Path,
    info: &Sb3Info,
    state: &torch::StateDict,
    activation: Option<Activation>,
) -> Result<MlpModel> {
    let mut names: Vec<String> = state.tensors.keys().cloned().chain(state.skipped.iter().cloned()).collect();
    names.sort();
    if let Some(n) = names.iter().find(|n| n.contains("features_extractor.")) {
        return Err(Error::file(
            pth_label,
            format!(
                "tensor '{n}': features extractors with parameters are not supported (only FlattenExtractor)"
            ),
        ));
    }
    let act = activation.or(info.activation);
    let layout = match info.algorithm {
        Algorithm::Ppo => Layout::actor_critic(pth_label, &names, act, "stable-baselines3 PPO")?,
        Algorithm::A2c => Layout::actor_critic(pth_label, &names, act, "stable-baselines3 A2C")?,
        Algorithm::Dqn => Layout::dqn(pth_label, &names, act)?,
        Algorithm::Sac => Layout::sac(pth_label, &names, act)?,
        Algorithm::Td3 => Layout::td3(pth_label, &names, act)?,
    };
    let mut layers = layout.layers(pth_label, |name| match state.tensors.get(name) {
        Some(t) => Ok((t.shape.clone(), t.data.clone())),
        None if state.skipped.iter().any(|s| s == name) => {
            Err(Error::file(pth_label, format!("tensor {name} is not a float tensor")))
        }
        None => Err(Error::file(pth_label, format!("missing tensor {name}"))),
    })?;
    if let Some(first) = layers.first()
        && first.inputs != info.observations
    {
        return Err(Error::file(
            pth_label,
            format!(
                "tensor {} takes {} inputs but the observation space has {}",
                first.name, first.inputs, info.observations
            ),
        ));
    }
    let (outputs, what) = match &info.actions {
        ActionSpace::Discrete(n) => (*n, "actions"),
        ActionSpace::Box { low, .. } => (low.len(), "action dimensions"),
    };
    if let Some(last) = layers.last()
        && last.outputs != outputs
    {
        return Err(Error::file(
            pth_label,
            format!(
                "tensor {} has {} outputs but the action space has {outputs} {what}",
                last.name, last.outputs
            ),
        ));
    }
    let mut name = layout.name.to_string();
    if let (Algorithm::Sac | Algorithm::Td3, ActionSpace::Box { low, high }) = (info.algorithm, &info.actions)
    {
        layers.push(rescale_layer(path, low, high)?);
        name.push_str(" (deterministic action, rescaled to the action space)");
    } else if let ActionSpace::Box { .. } = info.actions {
        name.push_str(" (Gaussian mean)");
    }
    MlpModel::new(path, name, layers)
}

/// Reads the `data` entry: algorithm, spaces and policy keyword arguments.
pub fn read_info(path: &Path, data: &[u8]) -> Result<Sb3Info> {
    let label = path.join("data");
    let json: serde_json::Value =
        serde_json::from_slice(data).map_err(|e| Error::file(&label, format!("not valid JSON: {e}")))?;
    let policy = serialized(&label, &json, "policy_class")?;
    let Value::Global { module, name } = &policy else {
        return Err(Error::file(&label, format!("policy_class is a {}, expected a class", policy.kind())));
    };
    let algorithm = match (module.as_str(), name.as_str()) {
        ("stable_baselines3.common.policies", "ActorCriticPolicy") => {
            if json.get("clip_range").is_some() {
                Algorithm::Ppo
            } else {
                Algorithm::A2c
            }
        }
        ("stable_baselines3.dqn.policies", "DQNPolicy") => Algorithm::Dqn,
        ("stable_baselines3.sac.policies", "SACPolicy") => Algorithm::Sac,
        ("stable_baselines3.td3.policies", "TD3Policy") => Algorithm::Td3,
        (_, n) if n.contains("Cnn") => {
            return Err(Error::file(
                &label,
                format!(
                    "policy {module}.{name} (CnnPolicy, image observations) is not supported; use MlpPolicy"
                ),
            ));
        }
        (_, n) if n.contains("MultiInput") => {
            return Err(Error::file(
                &label,
                format!(
                    "policy {module}.{name} (MultiInputPolicy, Dict observations) is not supported; use MlpPolicy"
                ),
            ));
        }
        _ => {
            return Err(Error::file(
                &label,
                format!(
                    "policy {module}.{name} is not supported (stable-baselines3 PPO, A2C, DQN, SAC or TD3 with MlpPolicy)"
                ),
            ));
        }
    };
    let obs = serialized(&label, &json, "observation_space")?;
    let observations = match space_class(&obs) {
        "Box" => {
            let shape = box_shape(&label, "observation_space", &obs)?;
            match shape[..] {
                [n] => n,
                _ => {
                    return Err(Error::file(
                        &label,
                        format!(
                            "observation space of shape {shape:?} (images?) is not supported; flat Box observations only"
                        ),
                    ));
                }
            }
        }
        "Dict" => {
            return Err(Error::file(
                &label,
                "Dict observation spaces are not supported; flat Box observations only",
            ));
        }
        other => {
            return Err(Error::file(
                &label,
                format!("observation space {other} is not supported; flat Box observations only"),
            ));
        }
    };
    let act = serialized(&label, &json, "action_space")?;
    let actions = match space_class(&act) {
        "Discrete" => {
            let n = act
                .get("n")
                .and_then(count)
                .ok_or_else(|| Error::file(&label, "action_space: Discrete without n"))?;
            ActionSpace::Discrete(n)
        }
        "Box" => {
            let shape = box_shape(&label, "action_space", &act)?;
            if shape.len() != 1 {
                return Err(Error::file(
                    &label,
                    format!("action space of shape {shape:?}: flat Box actions only"),
                ));
            }
            let bound = |key: &str| -> Result<Vec<f32>> {
                let a = act
                    .get(key)
                    .ok_or_else(|| Error::file(&label, format!("action_space: Box without {key}")))?
                    .ndarray(&label)?;
                if a.data.len() != shape[0] {
                    return Err(Error::file(
                        &label,
                        format!("action_space.{key} has {} values for shape {shape:?}", a.data.len()),
                    ));
                }
                Ok(a.to_f32())
            };
            ActionSpace::Box { low: bound("low")?, high: bound("high")? }
        }
        other => {
            return Err(Error::file(
                &label,
                format!("action space {other} is not supported (Discrete or a flat Box)"),
            ));
        }
    };
    let activation = policy_activation(&label, &json)?;
    Ok(Sb3Info { algorithm, observations, actions, activation })
}

/// `policy_kwargs`: the activation, after rejecting what the reader cannot follow.
fn policy_activation(label: &Path, json: &serde_json::Value) -> Result<Option<Activation>> {
    let Some(kwargs) = json.get("policy_kwargs") else { return Ok(None) };
    if kwargs.get(":serialized:").is_none() {
        // Plain JSON: only JSON-able values (net_arch, flags), none of which we need.
        if kwargs.get("squash_output") == Some(&serde_json::Value::Bool(true)) {
            return Err(Error::file(label, "policy_kwargs squash_output=True is not supported"));
        }
        return Ok(None);
    }
    let kw = serialized(label, json, "policy_kwargs")?;
    if kw.get("squash_output") == Some(&Value::Bool(true)) {
        return Err(Error::file(label, "policy_kwargs squash_output=True is not supported"));
    }
    if let Some(fe) = kw.get("features_extractor_class") {
        match fe {
            Value::Global { name, .. } if name == "FlattenExtractor" => {}
            other => {
                return Err(Error::file(
                    label,
                    format!(
                        "policy_kwargs features_extractor_class {} is not supported (FlattenExtractor only)",
                        global_name(other)
                    ),
                ));
            }
        }
    }
    match kw.get("activation_fn") {
        None => Ok(None),
        Some(Value::Global { module, name }) if module.starts_with("torch.nn") => {
            // A class, so PyTorch's default parameters (LeakyReLU's 0.01, ELU's 1, ...).
            match TORCH_ACTIVATIONS.iter().find(|n| *n == name) {
                Some(n) => Ok(Activation::from_name(n)),
                None => Err(Error::file(
                    label,
                    format!(
                        "policy_kwargs activation_fn {module}.{name} is not supported ({})",
                        TORCH_ACTIVATIONS.join(", ")
                    ),
                )),
            }
        }
        Some(other) => Err(Error::file(
            label,
            format!(
                "policy_kwargs activation_fn {} is not supported ({})",
                global_name(other),
                TORCH_ACTIVATIONS.join(", ")
            ),
        )),
    }
}

/// The `torch.nn` activation classes an SB3 `activation_fn` may name.
const TORCH_ACTIVATIONS: [&str; 11] = [
    "ReLU",
    "Tanh",
    "Sigmoid",
    "Identity",
    "LeakyReLU",
    "ELU",
    "SELU",
    "SiLU",
    "GELU",
    "Softplus",
    "Hardtanh",
];

fn global_name(v: &Value) -> String {
    match v {
        Value::Global { module, name } => format!("{module}.{name}"),
        other => other.kind(),
    }
}

/// The class name of a gymnasium (or gym) space object, e.g. `Box`.
fn space_class(v: &Value) -> &str {
    match v.as_object().and_then(|o| o.class()) {
        Some((m, n)) if m.starts_with("gymnasium.spaces") || m.starts_with("gym.spaces") => n,
        _ => "(not a gymnasium space)",
    }
}

/// A Box's `_shape`.
fn box_shape(label: &Path, key: &str, v: &Value) -> Result<Vec<usize>> {
    v.get("_shape")
        .and_then(Value::as_seq)
        .and_then(|s| s.iter().map(count).collect::<Option<Vec<_>>>())
        .ok_or_else(|| Error::file(label, format!("{key}: Box without a shape")))
}

/// A non-negative integer (a Python int or a numpy integer scalar).
fn count(v: &Value) -> Option<usize> {
    match v.as_i64() {
        Some(i) => usize::try_from(i).ok(),
        None => v.as_f64().filter(|f| f.fract() == 0.0 && *f >= 0.0 && *f < 1e15).map(|f| f as usize),
    }
}

/// The cloudpickled value of `json[key][":serialized:"]`.
fn serialized(label: &Path, json: &serde_json::Value, key: &str) -> Result<Value> {
    let text =
        json.get(key).and_then(|v| v.get(":serialized:")).and_then(serde_json::Value::as_str).ok_or_else(
            || Error::file(label, format!("'{key}' is missing or has no ':serialized:' field")),
        )?;
    let bytes =
        base64(text).ok_or_else(|| Error::file(label, format!("'{key}': ':serialized:' is not base64")))?;
    pickle::parse(&label.join(key), &bytes)
}

/// Decodes standard base64 (with optional `=` padding, no line breaks).
fn base64(s: &str) -> Option<Vec<u8>> {
    let s = s.trim_end_matches('=');
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::base64;

    #[test]
    fn base64_decodes() {
        assert_eq!(base64("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64("aGk").unwrap(), b"hi");
        assert!(base64("a$").is_none());
    }
}
