//! Observation normalization folded into a network as its first stage.
//!
//! stable-baselines3's `VecNormalize` feeds a policy `clip((obs - mean) / sqrt(var + eps),
//! -clip_obs, clip_obs)`, not the raw observation. A network exported without that stage sees
//! the wrong inputs on the device, and its attributions are in normalized units nobody reads.
//! [`MlpModel::with_obs_normalization`] puts the stage in front of the network, so the device
//! runs it and every attribution is in raw observation units.
//!
//! The stage is one diagonal dense layer and a [`Activation::HardTanh`]: with `s_i = sqrt(var_i +
//! eps)` and `c = clip_obs`, unit `i` computes `hardtanh((x_i - mean_i) / (s_i c))`, and the
//! next layer's column `i` is multiplied by `c`, which is `clip((x_i - mean_i) / s_i, -c, c)`
//! fed to the original layer. Without clipping (`clip_obs` infinite) the stage is linear
//! (identity activation, next layer unchanged).
//!
//! What each method does through the clip: DeepSHAP applies DeepLIFT's rescale rule to it as to
//! any elementwise activation (`(clip(z) - clip(z_r)) / (z - z_r)`, so a feature whose input and
//! reference are both clipped on the same side gets no credit through it); integrated gradients
//! and gradients use its derivative, 1 strictly inside the clip range and 0 outside, as
//! PyTorch's autograd does; exact Shapley values are exact whatever the stage.
//!
//! Precision: the stage runs in f32 (SB3 normalizes in f64 and casts to f32), so a normalized
//! input may differ from SB3's in its last bit or two.
//!
//! ```
//! use embex_io::mlp::{DenseParams, MlpModel, ObsNormalization};
//! use embex_core::mlp::Activation;
//! # fn main() -> embex_io::Result<()> {
//! let path = std::path::Path::new("policy.safetensors");
//! let head = DenseParams {
//!     name: "action_net.weight".into(), inputs: 2, outputs: 1,
//!     weights: vec![1.0, -1.0], bias: vec![0.0], activation: Activation::Identity,
//! };
//! let model = MlpModel::new(path, "nn.Sequential", vec![head])?;
//! let norm = ObsNormalization { mean: vec![1.0, 0.0], var: vec![4.0, 1.0], epsilon: 0.0, clip: 1.5 };
//! let folded = model.with_obs_normalization(&norm, std::path::Path::new("vec_normalize.pkl"))?;
//! let mut out = [0.0f32];
//! let mut scratch = vec![0.0f32; folded.view()?.trace_len()];
//! // x = (5, -3): normalized (2, -3), clipped to (1.5, -1.5); output 1.5 - (-1.5) = 3.
//! folded.view()?.forward(&[5.0, -3.0], &mut out, &mut scratch).unwrap();
//! assert_eq!(out, [3.0]);
//! # Ok(())
//! # }
//! ```

use super::{DenseParams, MlpModel};
use crate::error::{Error, Result};
use crate::pickle::{self, Value};
use embex_core::mlp::Activation;
use std::path::Path;

/// Largest `VecNormalize` pickle read (bytes). A real `vec_normalize.pkl` is a few kilobytes
/// (the statistics of one observation vector, and the wrapped environment's settings); a larger
/// file is refused before it is read.
pub const MAX_BYTES: u64 = 1 << 20;

/// Reads the statistics of a `VecNormalize.save("vec_normalize.pkl")` file with the safe
/// pickle reader ([`crate::pickle`]: nothing in the file is imported or run).
///
/// Rejected with one line naming the file: a file over [`MAX_BYTES`], anything but a pickled
/// `VecNormalize`, `norm_obs=False` (nothing to fold: leave the option out), dict observations
/// (several `obs_rms`), missing or non-numeric statistics.
pub fn load(path: &Path) -> Result<ObsNormalization> {
    let len = std::fs::metadata(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?.len();
    check_len(path, len)?;
    parse(path, &crate::limits::read_file(path, MAX_BYTES)?)
}

/// Fails when `len` bytes is more than a `VecNormalize` pickle holds ([`MAX_BYTES`]).
fn check_len(path: &Path, len: u64) -> Result<()> {
    if len > MAX_BYTES {
        return Err(Error::file(
            path,
            format!(
                "{len} bytes is too large for a VecNormalize pickle (at most {MAX_BYTES}; a real vec_normalize.pkl is a few KB)"
            ),
        ));
    }
    Ok(())
}

/// Parses `VecNormalize` pickle bytes (see [`load`]); `path` is used in messages.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<ObsNormalization> {
    check_len(path, bytes.len() as u64)?;
    let value = pickle::parse(path, bytes)?;
    let class = value.as_object().and_then(|o| o.class());
    if !matches!(class, Some((_, "VecNormalize"))) {
        let found = match class {
            Some((m, n)) => format!("{m}.{n}"),
            None => value.kind(),
        };
        return Err(Error::file(
            path,
            format!("not a stable-baselines3 VecNormalize pickle (found {found})"),
        ));
    }
    let field =
        |key: &str| value.get(key).ok_or_else(|| Error::file(path, format!("VecNormalize has no {key}")));
    let number = |key: &str| {
        let v = field(key)?;
        v.as_f64().ok_or_else(|| {
            Error::file(path, format!("VecNormalize {key} is {}, expected a number", v.kind()))
        })
    };
    if matches!(field("norm_obs")?, Value::Bool(false)) {
        return Err(Error::file(
            path,
            "norm_obs is False: the policy sees raw observations, so there is nothing to fold in (leave out --obs-normalization)",
        ));
    }
    let rms = field("obs_rms")?;
    if rms.as_dict().is_some() {
        return Err(Error::file(
            path,
            "obs_rms holds one statistic per key of a dict observation space; embex runs flat (Box) observations",
        ));
    }
    let stat = |key: &str| -> Result<Vec<f64>> {
        let v =
            rms.get(key).ok_or_else(|| Error::file(path, format!("VecNormalize obs_rms has no {key}")))?;
        let a = v.ndarray(path).map_err(|e| Error::file(path, format!("obs_rms.{key}: {}", e.message)))?;
        if a.shape.len() != 1 {
            return Err(Error::file(
                path,
                format!("obs_rms.{key} has shape {:?}; embex runs flat observations", a.shape),
            ));
        }
        Ok(a.data)
    };
    let norm = ObsNormalization {
        mean: stat("mean")?,
        var: stat("var")?,
        epsilon: number("epsilon")?,
        clip: number("clip_obs")?,
    };
    norm.check(path)?;
    Ok(norm)
}

/// Running observation statistics and the clip of stable-baselines3's `VecNormalize`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsNormalization {
    /// Mean of each observation feature (`obs_rms.mean`).
    pub mean: Vec<f64>,
    /// Variance of each observation feature (`obs_rms.var`).
    pub var: Vec<f64>,
    /// Added to the variance before the square root (`epsilon`, 1e-8 by default).
    pub epsilon: f64,
    /// Normalized values are clipped to `[-clip, clip]` (`clip_obs`, 10 by default); infinite
    /// for no clipping.
    pub clip: f64,
}

impl ObsNormalization {
    /// Checks the statistics: one mean and one variance per feature, all finite, variances
    /// and epsilon not negative with a positive sum, a positive clip. `path` names the file.
    pub fn check(&self, path: &Path) -> Result<()> {
        if self.mean.is_empty() || self.mean.len() != self.var.len() {
            return Err(Error::file(
                path,
                format!(
                    "{} means and {} variances: expected one of each per feature",
                    self.mean.len(),
                    self.var.len()
                ),
            ));
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(Error::file(path, format!("epsilon {} is not a finite number >= 0", self.epsilon)));
        }
        if self.clip.is_nan() || self.clip <= 0.0 {
            return Err(Error::file(path, format!("clip_obs {} is not positive", self.clip)));
        }
        for (i, (&m, &v)) in self.mean.iter().zip(&self.var).enumerate() {
            if !m.is_finite() || !v.is_finite() || v < 0.0 || v + self.epsilon <= 0.0 {
                return Err(Error::file(
                    path,
                    format!("feature {i}: mean {m}, variance {v} cannot normalize"),
                ));
            }
        }
        Ok(())
    }
}

impl MlpModel {
    /// This network with `norm` folded in as its first stage (see the module doc), checked by
    /// the core like any network; `norm_path` names the statistics' file in messages.
    pub fn with_obs_normalization(&self, norm: &ObsNormalization, norm_path: &Path) -> Result<MlpModel> {
        norm.check(norm_path)?;
        let n = self.inputs();
        if norm.mean.len() != n {
            return Err(Error::file(
                norm_path,
                format!(
                    "normalizes {} features but the model ({}) takes {n}",
                    norm.mean.len(),
                    self.path.display()
                ),
            ));
        }
        super::layout::check_diagonal(norm_path, "the observation normalization", n)?;
        let clipped = norm.clip.is_finite();
        // The stage's unit i divides by s_i (and by c where it clips) so that its hardtanh
        // clips at +-1; the next layer takes the factor c back.
        let divisor = |i: usize| {
            let s = (norm.var[i] + norm.epsilon).sqrt();
            if clipped { s * norm.clip } else { s }
        };
        let mut weights = vec![0.0f32; n * n];
        let mut bias = vec![0.0f32; n];
        for i in 0..n {
            let d = divisor(i);
            weights[i * n + i] = (1.0 / d) as f32;
            bias[i] = (-norm.mean[i] / d) as f32;
        }
        let stage = DenseParams {
            name: format!("{} (observation normalization)", norm_path.display()),
            inputs: n,
            outputs: n,
            weights,
            bias,
            activation: if clipped { Activation::HardTanh } else { Activation::Identity },
        };
        let mut layers = Vec::with_capacity(self.layers.len() + 1);
        layers.push(stage);
        layers.extend(self.layers.iter().cloned());
        if clipped {
            let first = &mut layers[1];
            let c = norm.clip;
            for row in first.weights.chunks_mut(n) {
                for w in row {
                    *w = (f64::from(*w) * c) as f32;
                }
            }
        }
        MlpModel::new(&self.path, format!("{} + observation normalization", self.layout), layers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(w: Vec<f32>, inputs: usize) -> MlpModel {
        let outputs = w.len() / inputs;
        let l = DenseParams {
            name: "w".into(),
            inputs,
            outputs,
            weights: w,
            bias: vec![0.5; outputs],
            activation: Activation::Identity,
        };
        MlpModel::new(Path::new("m"), "test", vec![l]).unwrap()
    }

    fn run(m: &MlpModel, x: &[f32]) -> Vec<f32> {
        let v = m.view().unwrap();
        let mut out = vec![0.0; v.outputs()];
        let mut scratch = vec![0.0; v.trace_len()];
        v.forward(x, &mut out, &mut scratch).unwrap();
        out
    }

    #[test]
    fn folded_stage_is_sb3s_formula() {
        let m = linear(vec![2.0, -1.0, 0.25], 3);
        let norm = ObsNormalization {
            mean: vec![0.5, -2.0, 10.0],
            var: vec![4.0, 0.25, 1.0],
            epsilon: 1e-8,
            clip: 2.0,
        };
        let f = m.with_obs_normalization(&norm, Path::new("n.pkl")).unwrap();
        assert_eq!(f.layers.len(), 2);
        assert_eq!(f.layers[0].activation, Activation::HardTanh);
        for x in [[0.5f32, -2.0, 10.0], [9.0, -1.0, 11.5], [-30.0, 5.0, 7.0], [1.7, -2.3, 10.2]] {
            let z: Vec<f64> = (0..3)
                .map(|i| {
                    let v = (f64::from(x[i]) - norm.mean[i]) / (norm.var[i] + norm.epsilon).sqrt();
                    v.clamp(-norm.clip, norm.clip)
                })
                .collect();
            let want = 2.0 * z[0] - z[1] + 0.25 * z[2] + 0.5;
            let got = f64::from(run(&f, &x)[0]);
            assert!((got - want).abs() <= 1e-6 * want.abs().max(1.0), "{x:?}: {got} vs {want}");
        }
    }

    #[test]
    fn no_clip_is_a_linear_stage() {
        let m = linear(vec![1.0, 1.0], 2);
        let norm =
            ObsNormalization { mean: vec![1.0, 2.0], var: vec![1.0, 4.0], epsilon: 0.0, clip: f64::INFINITY };
        let f = m.with_obs_normalization(&norm, Path::new("n.pkl")).unwrap();
        assert_eq!(f.layers[0].activation, Activation::Identity);
        assert_eq!(f.layers[1].weights, m.layers[0].weights);
        assert_eq!(run(&f, &[101.0, 202.0]), [100.0 + 100.0 + 0.5]);
    }

    #[test]
    fn bad_statistics_name_the_file() {
        let m = linear(vec![1.0, 1.0], 2);
        let cases = [
            (ObsNormalization { mean: vec![0.0], var: vec![1.0], epsilon: 1e-8, clip: 10.0 }, "takes 2"),
            (
                ObsNormalization { mean: vec![0.0, 0.0], var: vec![1.0], epsilon: 1e-8, clip: 10.0 },
                "2 means and 1 variances",
            ),
            (
                ObsNormalization {
                    mean: vec![0.0, f64::NAN],
                    var: vec![1.0, 1.0],
                    epsilon: 1e-8,
                    clip: 10.0,
                },
                "feature 1",
            ),
            (
                ObsNormalization { mean: vec![0.0, 0.0], var: vec![1.0, 0.0], epsilon: 0.0, clip: 10.0 },
                "feature 1",
            ),
            (
                ObsNormalization { mean: vec![0.0, 0.0], var: vec![1.0, 1.0], epsilon: 1e-8, clip: 0.0 },
                "clip_obs 0",
            ),
        ];
        for (norm, want) in cases {
            let e = m.with_obs_normalization(&norm, Path::new("vn.pkl")).unwrap_err().to_string();
            assert!(e.starts_with("vn.pkl: ") && e.contains(want), "{e}");
        }
    }
}
