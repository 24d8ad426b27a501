//! Which tensors of a state dict make the explained network, shared by every file format that
//! carries PyTorch state dicts (safetensors, stable-baselines3 zips).
//!
//! stable-baselines3's modules (2.x), by algorithm:
//! - PPO/A2C (`ActorCriticPolicy`): `mlp_extractor.policy_net.<i>` then `action_net`; the output
//!   is the action logits (Discrete) or the Gaussian mean (Box; `log_std` is not part of it);
//!   hidden activation tanh by default;
//! - DQN (`DQNPolicy`): `q_net.q_net.<i>`, the last one the Q-values; relu by default;
//! - SAC (`SACPolicy`): `actor.latent_pi.<i>` then `actor.mu`, squashed by tanh; relu by default;
//! - TD3 (`TD3Policy`): `actor.mu.<i>`, whose last module is already a tanh; relu by default.
//!
//! SAC's and TD3's squashed action is mapped to the action space as SB3's `unscale_action`
//! does (`low + 0.5 * (a + 1) * (high - low)`), by a final diagonal layer ([`rescale_layer`]).

use super::DenseParams;
use crate::error::{Error, Result};
use embex_core::mlp::Activation;
use std::collections::BTreeMap;
use std::path::Path;

/// Which network the tensor names describe.
pub(crate) struct Layout {
    /// The layout's name for messages.
    pub name: &'static str,
    /// The layers' tensor name prefixes (`<prefix>.weight`, `<prefix>.bias`), input first.
    pub prefixes: Vec<String>,
    /// The hidden layers' activation.
    pub hidden: Activation,
    /// The activation after the last layer (identity, or tanh for squashed actors).
    pub last: Activation,
}

/// The PPO/A2C policy's tensors (actor, critic, shared or separate features extractors).
const ACTOR_CRITIC_NAMES: &[&str] = &[
    "mlp_extractor.",
    "action_net.",
    "value_net.",
    "log_std",
    "features_extractor.",
    "pi_features_extractor.",
    "vf_features_extractor.",
];
/// The DQN policy's tensors.
const DQN_NAMES: &[&str] =
    &["q_net.q_net.", "q_net_target.", "q_net.features_extractor.", "q_net_target.features_extractor."];
/// The SAC and TD3 policies' tensors.
const ACTOR_NAMES: &[&str] = &["actor.", "actor_target.", "critic.", "critic_target."];

impl Layout {
    /// Recognises the layout (PPO, DQN, else `nn.Sequential`) and its layers; `activation` (the
    /// caller's or the metadata's) overrides the layout's default, which `nn.Sequential` lacks.
    pub fn detect(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        if names.iter().any(|n| n.starts_with("mlp_extractor.policy_net.")) {
            Layout::actor_critic(path, names, activation, "stable-baselines3 PPO")
        } else if names.iter().any(|n| n.starts_with("q_net.q_net.")) {
            Layout::dqn(path, names, activation)
        } else {
            let prefixes = indexed_prefixes(path, names, "")?;
            let hidden = activation.ok_or_else(|| {
                Error::file(
                    path,
                    "no hidden activation: pass --activation or set the metadata key 'activation'",
                )
            })?;
            Ok(Layout { name: "nn.Sequential", prefixes, hidden, last: Activation::Identity })
        }
    }

    /// PPO/A2C: `mlp_extractor.policy_net.<i>` + `action_net` (tanh unless told otherwise).
    pub fn actor_critic(
        path: &Path,
        names: &[String],
        activation: Option<Activation>,
        name: &'static str,
    ) -> Result<Layout> {
        check_known(path, names, ACTOR_CRITIC_NAMES)?;
        let mut prefixes = indexed_prefixes(path, names, "mlp_extractor.policy_net.")?;
        prefixes.push("action_net".to_string());
        let hidden = activation.unwrap_or(Activation::Tanh);
        Ok(Layout { name, prefixes, hidden, last: Activation::Identity })
    }

    /// DQN: `q_net.q_net.<i>` (relu unless told otherwise); the target network is ignored.
    pub fn dqn(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, DQN_NAMES)?;
        let prefixes = indexed_prefixes(path, names, "q_net.q_net.")?;
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout { name: "stable-baselines3 DQN", prefixes, hidden, last: Activation::Identity })
    }

    /// SAC: `actor.latent_pi.<i>` + `actor.mu`, then tanh (relu unless told otherwise).
    pub fn sac(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, ACTOR_NAMES)?;
        let mut prefixes = indexed_prefixes(path, names, "actor.latent_pi.")?;
        prefixes.push("actor.mu".to_string());
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout { name: "stable-baselines3 SAC", prefixes, hidden, last: Activation::Tanh })
    }

    /// TD3: `actor.mu.<i>`, the last followed by tanh (relu unless told otherwise).
    pub fn td3(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, ACTOR_NAMES)?;
        let prefixes = indexed_prefixes(path, names, "actor.mu.")?;
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout { name: "stable-baselines3 TD3", prefixes, hidden, last: Activation::Tanh })
    }

    /// The layers, reading each tensor with `read` (name -> shape and f32 values).
    pub fn layers(
        &self,
        path: &Path,
        mut read: impl FnMut(&str) -> Result<(Vec<usize>, Vec<f32>)>,
    ) -> Result<Vec<DenseParams>> {
        if self.prefixes.is_empty() {
            return Err(Error::file(path, "no layers found"));
        }
        let last = self.prefixes.len() - 1;
        self.prefixes
            .iter()
            .enumerate()
            .map(|(i, prefix)| {
                read_layer(path, &mut read, prefix, if i == last { self.last } else { self.hidden })
            })
            .collect()
    }
}

/// Widest diagonal layer built (a folded normalization or rescale is stored dense, `n x n`
/// weights: 4096 is 64 MiB): without it, a 1.5 MB file with 10^5 action bounds or
/// normalization statistics makes the importer allocate 40 GB.
pub const MAX_DIAGONAL: usize = 4096;

/// Fails when a diagonal layer of `n` units (`what`) is wider than [`MAX_DIAGONAL`].
pub(crate) fn check_diagonal(path: &Path, what: &str, n: usize) -> Result<()> {
    if n > MAX_DIAGONAL {
        return Err(Error::file(
            path,
            format!("{what} has {n} values: folding it into an {n} x {n} layer is limited to {MAX_DIAGONAL}"),
        ));
    }
    Ok(())
}

/// The diagonal layer `y = low + 0.5 * (x + 1) * (high - low)` that maps a tanh-squashed action
/// to the action space (SB3's `unscale_action`), as `w * x + b` with `w = 0.5 * (high - low)`
/// and `b = low + w`, computed in f32 as SB3 does.
pub(crate) fn rescale_layer(path: &Path, low: &[f32], high: &[f32]) -> Result<DenseParams> {
    let n = low.len();
    if high.len() != n || n == 0 {
        return Err(Error::file(
            path,
            format!("action space bounds have {} and {} values", low.len(), high.len()),
        ));
    }
    check_diagonal(path, "the action space", n)?;
    let mut weights = vec![0.0f32; n * n];
    let mut bias = vec![0.0f32; n];
    for i in 0..n {
        let (lo, hi) = (low[i], high[i]);
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(Error::file(
                path,
                format!("action space bound {i} is [{lo}, {hi}]; a squashed actor needs finite bounds"),
            ));
        }
        let half = 0.5 * (hi - lo);
        weights[i * n + i] = half;
        bias[i] = lo + half;
    }
    Ok(DenseParams {
        name: "action_space rescale".to_string(),
        inputs: n,
        outputs: n,
        weights,
        bias,
        activation: Activation::Identity,
    })
}

/// The layer `<prefix>.weight` (`[outputs, inputs]`) and `<prefix>.bias` (`[outputs]`) with
/// activation `act`; a missing tensor or a shape that does not fit is rejected.
fn read_layer(
    path: &Path,
    read: &mut impl FnMut(&str) -> Result<(Vec<usize>, Vec<f32>)>,
    prefix: &str,
    act: Activation,
) -> Result<DenseParams> {
    let wname = format!("{prefix}.weight");
    let bname = format!("{prefix}.bias");
    let (wshape, weights) = read(&wname)?;
    let (bshape, bias) = read(&bname)?;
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
            _ => return Err(Error::file(path, format!("unknown tensor '{n}'"))),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rescale_wider_than_the_limit_is_refused_before_allocating() {
        let n = MAX_DIAGONAL + 1;
        let e = rescale_layer(Path::new("m.zip"), &vec![-1.0; n], &vec![1.0; n]).unwrap_err().to_string();
        assert!(e.contains(&format!("the action space has {n} values")), "{e}");
        assert!(rescale_layer(Path::new("m.zip"), &[-1.0; 3], &[1.0; 3]).is_ok());
    }
}
