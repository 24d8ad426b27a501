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
    /// `nn.Sequential` only: the module indices of the Linear layers (one per prefix) and of
    /// the `BatchNorm1d` modules (`<i>.running_mean`, ...), folded into a Linear by
    /// [`Layout::layers`].
    pub batch_norms: Vec<BatchNorm>,
    /// The module index of each prefix (empty outside `nn.Sequential`).
    pub indices: Vec<usize>,
    /// `BatchNorm1d`'s epsilon (not part of a state dict: PyTorch's default, or metadata).
    pub batch_norm_eps: f64,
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
    /// The fields most layouts leave empty.
    const EMPTY: Layout = Layout {
        name: "",
        prefixes: Vec::new(),
        hidden: Activation::Identity,
        last: Activation::Identity,
        batch_norms: Vec::new(),
        indices: Vec::new(),
        batch_norm_eps: DEFAULT_BATCH_NORM_EPS,
    };

    /// Recognises the layout (PPO, DQN, else `nn.Sequential`) and its layers; `activation` (the
    /// caller's or the metadata's) overrides the layout's default, which `nn.Sequential` lacks.
    pub fn detect(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        if names.iter().any(|n| n.starts_with("mlp_extractor.policy_net.")) {
            Layout::actor_critic(path, names, activation, "stable-baselines3 PPO")
        } else if names.iter().any(|n| n.starts_with("q_net.q_net.")) {
            Layout::dqn(path, names, activation)
        } else {
            let (indices, batch_norms) = sequential_modules(path, names)?;
            let prefixes = indices.iter().map(usize::to_string).collect();
            let hidden = activation.ok_or_else(|| {
                Error::file(
                    path,
                    "no hidden activation: pass --activation or set the metadata key 'activation'",
                )
            })?;
            Ok(Layout { name: "nn.Sequential", prefixes, hidden, indices, batch_norms, ..Layout::EMPTY })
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
        Ok(Layout { name, prefixes, hidden, last: Activation::Identity, ..Layout::EMPTY })
    }

    /// DQN: `q_net.q_net.<i>` (relu unless told otherwise); the target network is ignored.
    pub fn dqn(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, DQN_NAMES)?;
        let prefixes = indexed_prefixes(path, names, "q_net.q_net.")?;
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout {
            name: "stable-baselines3 DQN",
            prefixes,
            hidden,
            last: Activation::Identity,
            ..Layout::EMPTY
        })
    }

    /// SAC: `actor.latent_pi.<i>` + `actor.mu`, then tanh (relu unless told otherwise).
    pub fn sac(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, ACTOR_NAMES)?;
        let mut prefixes = indexed_prefixes(path, names, "actor.latent_pi.")?;
        prefixes.push("actor.mu".to_string());
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout {
            name: "stable-baselines3 SAC",
            prefixes,
            hidden,
            last: Activation::Tanh,
            ..Layout::EMPTY
        })
    }

    /// TD3: `actor.mu.<i>`, the last followed by tanh (relu unless told otherwise).
    pub fn td3(path: &Path, names: &[String], activation: Option<Activation>) -> Result<Layout> {
        check_known(path, names, ACTOR_NAMES)?;
        let prefixes = indexed_prefixes(path, names, "actor.mu.")?;
        let hidden = activation.unwrap_or(Activation::Relu);
        Ok(Layout {
            name: "stable-baselines3 TD3",
            prefixes,
            hidden,
            last: Activation::Tanh,
            ..Layout::EMPTY
        })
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
        let mut layers = self
            .prefixes
            .iter()
            .enumerate()
            .map(|(i, prefix)| {
                read_layer(path, &mut read, prefix, if i == last { self.last } else { self.hidden })
            })
            .collect::<Result<Vec<_>>>()?;
        for (index, prefix, affine) in &self.batch_norms {
            let (scale, shift) = batch_norm(path, &mut read, prefix, *affine, self.batch_norm_eps)?;
            // Right after a Linear (index + 1): before its activation, so into its outputs;
            // elsewhere (after an activation, or first) into the next Linear's inputs.
            let before = self.indices.iter().position(|&i| i + 1 == *index);
            let after = self.indices.iter().position(|&i| i > *index);
            match (before, after) {
                (Some(l), _) => fold_outputs(path, prefix, layers.get_mut(l), &scale, &shift)?,
                (None, Some(l)) => fold_inputs(path, prefix, layers.get_mut(l), &scale, &shift)?,
                (None, None) => {
                    return Err(Error::file(
                        path,
                        format!(
                            "BatchNorm1d {prefix} follows the last Linear after its activation: it cannot be folded"
                        ),
                    ));
                }
            }
        }
        Ok(layers)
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

/// A tensor's shape and values.
type Tensor = (Vec<usize>, Vec<f32>);

/// A `BatchNorm1d` of an `nn.Sequential`: its module index, tensor prefix and whether it is
/// affine (has `weight` and `bias`).
pub(crate) type BatchNorm = (usize, String, bool);

/// PyTorch's `BatchNorm1d` epsilon, which a state dict does not record (metadata key
/// `batch_norm_eps` overrides it).
pub const DEFAULT_BATCH_NORM_EPS: f64 = 1e-5;

/// An eval-mode `BatchNorm1d` at `prefix` as `y = scale * x + shift`, computed in f64 from
/// `running_mean`, `running_var` and, if present (`affine=True`), `weight` and `bias`.
fn batch_norm(
    path: &Path,
    read: &mut impl FnMut(&str) -> Result<(Vec<usize>, Vec<f32>)>,
    prefix: &str,
    affine: bool,
    eps: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let vector = |read: &mut dyn FnMut(&str) -> Result<Tensor>, kind: &str, n: Option<usize>| {
        let name = format!("{prefix}.{kind}");
        let (shape, v) = read(&name)?;
        match (&shape[..], n) {
            ([_], None) => Ok(v),
            ([k], Some(n)) if *k == n => Ok(v),
            _ => Err(Error::file(
                path,
                format!("tensor {name} has shape {shape:?}, expected one value per feature"),
            )),
        }
    };
    let mean = vector(read, "running_mean", None)?;
    let n = mean.len();
    let var = vector(read, "running_var", Some(n))?;
    let mut scale: Vec<f64> = var.iter().map(|&v| 1.0 / (f64::from(v) + eps).sqrt()).collect();
    if let Some(bad) = scale.iter().position(|s| !s.is_finite()) {
        return Err(Error::file(
            path,
            format!("tensor {prefix}.running_var: value {bad} is {} (with eps {eps})", var[bad]),
        ));
    }
    let mut shift: Vec<f64> = mean.iter().zip(&scale).map(|(&m, s)| -f64::from(m) * s).collect();
    if affine {
        let gamma = vector(read, "weight", Some(n))?;
        let beta = vector(read, "bias", Some(n))?;
        for ((s, t), (g, b)) in scale.iter_mut().zip(&mut shift).zip(gamma.iter().zip(&beta)) {
            *s *= f64::from(*g);
            *t = *t * f64::from(*g) + f64::from(*b);
        }
    }
    Ok((scale, shift))
}

/// Folds `y = scale * z + shift` after `layer` into its weights and bias.
fn fold_outputs(
    path: &Path,
    prefix: &str,
    layer: Option<&mut DenseParams>,
    scale: &[f64],
    shift: &[f64],
) -> Result<()> {
    let layer = layer.filter(|l| l.outputs == scale.len()).ok_or_else(|| {
        Error::file(
            path,
            format!("BatchNorm1d {prefix} has {} features, unlike the Linear before it", scale.len()),
        )
    })?;
    let inputs = layer.inputs;
    for (j, (row, b)) in layer.weights.chunks_exact_mut(inputs).zip(&mut layer.bias).enumerate() {
        let (s, t) = (scale[j], shift[j]);
        row.iter_mut().for_each(|w| *w = (f64::from(*w) * s) as f32);
        *b = (f64::from(*b) * s + t) as f32;
    }
    Ok(())
}

/// Folds `x = scale * u + shift` before `layer` into its weights and bias.
fn fold_inputs(
    path: &Path,
    prefix: &str,
    layer: Option<&mut DenseParams>,
    scale: &[f64],
    shift: &[f64],
) -> Result<()> {
    let layer = layer.filter(|l| l.inputs == scale.len()).ok_or_else(|| {
        Error::file(
            path,
            format!("BatchNorm1d {prefix} has {} features, unlike the Linear after it", scale.len()),
        )
    })?;
    let inputs = layer.inputs;
    for (row, b) in layer.weights.chunks_exact_mut(inputs).zip(&mut layer.bias) {
        let mut bias = f64::from(*b);
        for ((w, s), t) in row.iter_mut().zip(scale).zip(shift) {
            bias += f64::from(*w) * t;
            *w = (f64::from(*w) * s) as f32;
        }
        *b = bias as f32;
    }
    Ok(())
}

/// The module indices of an `nn.Sequential` state dict: Linear layers (`<i>.weight`,
/// `<i>.bias`) and `BatchNorm1d` modules (`<i>.running_mean`, `<i>.running_var`,
/// `<i>.num_batches_tracked`, and `weight`/`bias` when affine), in index order.
fn sequential_modules(path: &Path, names: &[String]) -> Result<(Vec<usize>, Vec<BatchNorm>)> {
    let norms: std::collections::BTreeSet<usize> =
        names.iter().filter_map(|n| n.strip_suffix(".running_mean").and_then(|i| i.parse().ok())).collect();
    let linear: Vec<String> = names
        .iter()
        .filter(|n| {
            let index = n.split_once('.').and_then(|(i, _)| i.parse::<usize>().ok());
            match index {
                Some(i) if norms.contains(&i) => {
                    !n.ends_with(".running_var")
                        && !n.ends_with(".num_batches_tracked")
                        && !n.ends_with(".running_mean")
                        && !n.ends_with(".weight")
                        && !n.ends_with(".bias")
                }
                _ => true,
            }
        })
        .cloned()
        .collect();
    let prefixes = indexed_prefixes(path, &linear, "")?;
    let indices = prefixes.iter().filter_map(|p| p.parse().ok()).collect();
    let affine = |i: usize| names.iter().any(|n| *n == format!("{i}.weight"));
    Ok((indices, norms.into_iter().map(|i| (i, i.to_string(), affine(i))).collect()))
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
