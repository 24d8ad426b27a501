//! Algorithm 1 of the thesis ("Towards Explainable Embodied AI", chapter 3) end to end: roll a policy out into a bounded reference buffer, then
//! explain every step of a new episode against it, and measure how much the explanation depends
//! on the reference.
//!
//! 1. `episodes` greedy episodes (seeds `seed ..`) offer every observed state to two
//!    [`DeepBackground`]s of `buffer` slots, one ring and one reservoir (seeded with `seed`), the
//!    device's own buffer code. The one chosen by `admission` is the demo's reference.
//! 2. A new episode (seed `seed + episodes`) is run and every step explained, in parallel, with
//!    DeepSHAP and exact interventional Shapley values against the reference, for every output
//!    (exact Shapley on every `exact_every`-th step only, when the whole episode would take too
//!    long: `2^features x references` forward passes per step). The log holds, per step and
//!    method, the device's [`Record`] (the chosen action's output).
//! 3. Baseline sensitivity: the same states are explained by DeepSHAP against a zero state, the
//!    buffer's mean state, the ring buffer and the reservoir buffer, and the feature rankings
//!    (by |attribution| of the chosen action's output) are compared pairwise: how often the top
//!    feature agrees, and Kendall's tau-b.
//!
//! Everything is determined by the arguments: parallel results are collected in step order.

pub mod figures;
pub mod report;

use crate::plot::Explained;
use crate::sim::task::Task;
use embex_core::background::Admission;
use embex_core::explain::{Method, Record};
use embex_core::mlp::Mlp;
use embex_core::shap::deep::{self, DeepBackground, References};
use embex_core::shap::{Attribution, exact};
use embex_io::error::{Error, Result};
use embex_io::mlp::MlpModel;
use rayon::prelude::*;

/// Demo settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Rollout episodes filling the buffer.
    pub episodes: usize,
    /// Seed of the episodes and of the reservoir.
    pub seed: u64,
    /// Buffer capacity (states).
    pub buffer: usize,
    /// Admission policy of the reference buffer.
    pub admission: Admission,
    /// Explain at most this many steps of the new episode.
    pub max_steps: Option<usize>,
    /// Exact Shapley values for steps `0, k, 2k, ...` only (1: every step).
    pub exact_every: usize,
}

/// One explained step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepExplained {
    /// Step number in the episode, from 0.
    pub step: usize,
    /// The observation the policy saw.
    pub state: Vec<f32>,
    /// The action taken (argmax of the outputs).
    pub action: usize,
    /// The policy's outputs.
    pub outputs: Vec<f32>,
    /// DeepSHAP against the reference buffer.
    pub deep: Explained,
    /// Exact Shapley values against the reference buffer (`None` on steps between
    /// [`Config::exact_every`]).
    pub exact: Option<Explained>,
    /// DeepSHAP attributions of the chosen action's output against each of [`BASELINES`].
    pub baselines: Vec<Vec<f32>>,
}

/// The references compared in the baseline study, in order.
pub const BASELINES: [&str; 4] = ["zero", "buffer mean", "ring buffer", "reservoir buffer"];

/// Pairwise agreement of two baselines' rankings over the explained steps.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Agreement {
    /// First baseline.
    pub a: String,
    /// Second baseline.
    pub b: String,
    /// Fraction of steps whose top feature (largest |attribution|) is the same.
    pub top1: f64,
    /// Mean Kendall tau-b of the |attribution| rankings.
    pub kendall_tau: f64,
}

/// What the demo computed.
#[derive(Debug, Clone)]
pub struct Demo {
    /// Returns of the rollout episodes.
    pub returns: Vec<f64>,
    /// States offered to the buffer.
    pub states_seen: u64,
    /// The explained episode's seed.
    pub explained_seed: u64,
    /// Its return.
    pub explained_return: f64,
    /// Every explained step.
    pub steps: Vec<StepExplained>,
    /// The reference buffer's states (row-major).
    pub reference: Vec<f32>,
    /// Pairwise agreement of the baselines.
    pub agreement: Vec<Agreement>,
    /// Mean |attribution| per feature for each baseline (chosen action's output).
    pub baseline_importance: Vec<Vec<f64>>,
}

impl Demo {
    /// Mean of the rollout returns.
    pub fn mean_return(&self) -> f64 {
        self.returns.iter().sum::<f64>() / self.returns.len().max(1) as f64
    }

    /// The log records, in sequence order: DeepSHAP then (where computed) exact Shapley for
    /// every step.
    pub fn records(&self) -> Result<Vec<Record>> {
        let mut out = Vec::with_capacity(2 * self.steps.len());
        let f = self.steps.first().map_or(0, |s| s.state.len());
        for s in &self.steps {
            let methods = [(Method::DeepShap, Some(&s.deep)), (Method::ExactShapley, s.exact.as_ref())];
            for (method, e) in methods.into_iter().filter_map(|(m, e)| Some((m, e?))) {
                let r = Record::new(
                    s.step as u32,
                    method,
                    s.action as u16,
                    &s.outputs,
                    e.base[s.action],
                    e.row(s.action, f),
                )
                .map_err(Error::usage)?;
                out.push(r);
            }
        }
        Ok(out)
    }
}

struct Buffer {
    inputs: Vec<f32>,
    traces: Vec<f32>,
    admission: Admission,
    seed: u64,
}

impl Buffer {
    fn new(policy: &Mlp<'_>, capacity: usize, admission: Admission, seed: u64) -> Buffer {
        Buffer {
            inputs: vec![0.0; capacity * policy.inputs()],
            traces: vec![0.0; capacity * policy.trace_len()],
            admission,
            seed,
        }
    }
}

/// Runs the demo for `model` on `task`; `progress(done, total)` is called as steps are explained.
pub fn run(task: &Task, model: &MlpModel, config: &Config, progress: impl Fn(u64) + Sync) -> Result<Demo> {
    let policy = model.view()?;
    task.check_policy(&policy, &model.path)?;
    check_config(config)?;
    let shap_err = |e: embex_core::shap::ShapError| Error::file(&model.path, e);
    let rollouts = fill_buffers(task, &policy, config).map_err(|e| e.map_shap(shap_err))?;
    let reference = match config.admission {
        Admission::Ring => rollouts.ring.clone(),
        Admission::Reservoir => rollouts.reservoir.clone(),
    };
    let baseline_sets = baseline_sets(&rollouts, &reference, policy.inputs());

    // 2. The explained episode: its states, then every state explained.
    let explained_seed = config.seed + config.episodes as u64;
    let mut visited: Vec<(Vec<f32>, Vec<f32>, usize)> = Vec::new();
    let ep =
        task.episode(&policy, explained_seed, |obs, out, a| visited.push((obs.to_vec(), out.to_vec(), a)))?;
    if let Some(m) = config.max_steps {
        visited.truncate(m.max(1));
    }
    let steps = explain_steps(&policy, &baseline_sets, &visited, config, &progress).map_err(shap_err)?;

    // 3. How far the baselines agree.
    let (agreement, baseline_importance) = agreement(&steps, policy.inputs());
    Ok(Demo {
        returns: rollouts.returns,
        states_seen: rollouts.states_seen,
        explained_seed,
        explained_return: ep.ret,
        steps,
        reference,
        agreement,
        baseline_importance,
    })
}

/// Rejects a configuration that would explain nothing.
fn check_config(config: &Config) -> Result<()> {
    if config.buffer == 0 {
        return Err(Error::usage("--buffer: at least one state"));
    }
    if config.episodes == 0 {
        return Err(Error::usage("--episodes: at least one episode"));
    }
    if config.exact_every == 0 {
        return Err(Error::usage("--exact-every: at least 1"));
    }
    Ok(())
}

/// What the rollouts left: their returns, how many states were offered, and the filled
/// prefixes of the ring and reservoir buffers (row-major states).
struct Rollouts {
    returns: Vec<f64>,
    states_seen: u64,
    ring: Vec<f32>,
    reservoir: Vec<f32>,
}

/// A failure of the rollouts: the environment's, or the buffer's (mapped to the model's file).
enum RolloutError {
    Task(Error),
    Shap(embex_core::shap::ShapError),
}

impl RolloutError {
    fn map_shap(self, f: impl Fn(embex_core::shap::ShapError) -> Error) -> Error {
        match self {
            RolloutError::Task(e) => e,
            RolloutError::Shap(e) => f(e),
        }
    }
}

/// Step 1 (Algorithm 1 of the thesis, chapter 3): `config.episodes` greedy rollouts, every
/// visited state offered to a ring and a reservoir buffer of `config.buffer` states.
fn fill_buffers(
    task: &Task,
    policy: &Mlp<'_>,
    config: &Config,
) -> std::result::Result<Rollouts, RolloutError> {
    let f = policy.inputs();
    let mut ring = Buffer::new(policy, config.buffer, Admission::Ring, config.seed);
    let mut reservoir = Buffer::new(policy, config.buffer, Admission::Reservoir, config.seed);
    let mut returns = Vec::with_capacity(config.episodes);
    let (states_seen, lens) = {
        let mut bufs = Vec::new();
        for b in [&mut ring, &mut reservoir] {
            bufs.push(
                DeepBackground::new(policy, &mut b.inputs, &mut b.traces, b.admission, b.seed)
                    .map_err(RolloutError::Shap)?,
            );
        }
        let mut failure = None;
        for e in 0..config.episodes as u64 {
            let ep = task
                .episode(policy, config.seed + e, |obs, _, _| {
                    for b in bufs.iter_mut() {
                        if let Err(err) = b.observe(policy, obs) {
                            failure.get_or_insert(err);
                        }
                    }
                })
                .map_err(RolloutError::Task)?;
            returns.push(ep.ret);
        }
        if let Some(err) = failure {
            return Err(RolloutError::Shap(err));
        }
        (bufs[0].admitter().seen(), [bufs[0].len(), bufs[1].len()])
    };
    Ok(Rollouts {
        returns,
        states_seen,
        ring: ring.inputs[..lens[0] * f].to_vec(),
        reservoir: reservoir.inputs[..lens[1] * f].to_vec(),
    })
}

/// The four reference sets of the baseline study, in [`BASELINES`] order: the zero state, the
/// mean of `reference`, the ring buffer, the reservoir buffer.
fn baseline_sets(rollouts: &Rollouts, reference: &[f32], f: usize) -> [Vec<f32>; 4] {
    let mean: Vec<f32> = (0..f)
        .map(|i| {
            let col = reference.chunks_exact(f).map(|r| f64::from(r[i]));
            (col.sum::<f64>() / (reference.len() / f).max(1) as f64) as f32
        })
        .collect();
    [vec![0.0; f], mean, rollouts.ring.clone(), rollouts.reservoir.clone()]
}

/// Explains every visited state (in parallel): DeepSHAP against the configured buffer, exact
/// Shapley every `exact_every` steps, and the chosen action's DeepSHAP row against each
/// baseline set.
fn explain_steps(
    policy: &Mlp<'_>,
    baseline_sets: &[Vec<f32>; 4],
    visited: &[(Vec<f32>, Vec<f32>, usize)],
    config: &Config,
    progress: &(impl Fn(u64) + Sync),
) -> std::result::Result<Vec<StepExplained>, embex_core::shap::ShapError> {
    let (f, outputs) = (policy.inputs(), policy.outputs());
    let mut traces: Vec<Vec<f32>> =
        baseline_sets.iter().map(|b| vec![0.0; b.len() / f * policy.trace_len()]).collect();
    let refs: Vec<References<'_>> = baseline_sets
        .iter()
        .zip(traces.iter_mut())
        .map(|(b, t)| References::build(policy, b, t))
        .collect::<std::result::Result<_, _>>()?;
    let main = match config.admission {
        Admission::Ring => refs[2],
        Admission::Reservoir => refs[3],
    };
    let explain = |method: Method,
                   r: &References<'_>,
                   state: &[f32]|
     -> std::result::Result<Explained, embex_core::shap::ShapError> {
        let (mut phi, mut base, mut pred) = (vec![0.0; outputs * f], vec![0.0; outputs], vec![0.0; outputs]);
        let mut att = Attribution::new(outputs, f, &mut phi, &mut base, &mut pred)?;
        if method == Method::ExactShapley {
            let mut scratch = vec![0.0; exact::scratch_len(policy)];
            exact::exact_shapley(policy, r.inputs(), state, &mut att, &mut scratch)?;
        } else {
            let mut scratch = vec![0.0; deep::scratch_len(policy)];
            deep::deep_shap(policy, r, state, &mut att, &mut scratch)?;
        }
        Ok(Explained { base, phi, prediction: pred })
    };
    visited
        .par_iter()
        .enumerate()
        .map(|(step, (state, out, action))| {
            let deep_e = explain(Method::DeepShap, &main, state)?;
            let exact_e = if step % config.exact_every == 0 {
                Some(explain(Method::ExactShapley, &main, state)?)
            } else {
                None
            };
            let mut baselines = Vec::with_capacity(refs.len());
            for r in &refs {
                baselines.push(explain(Method::DeepShap, r, state)?.row(*action, f).to_vec());
            }
            progress(1);
            Ok(StepExplained {
                step,
                state: state.clone(),
                action: *action,
                outputs: out.clone(),
                deep: deep_e,
                exact: exact_e,
                baselines,
            })
        })
        .collect()
}

/// Step 3: for each pair of baselines, how often they name the same top feature and the mean
/// Kendall tau-b of their |attribution| rankings; and each baseline's mean |attribution| per
/// feature.
fn agreement(steps: &[StepExplained], f: usize) -> (Vec<Agreement>, Vec<Vec<f64>>) {
    let n = steps.len().max(1) as f64;
    let mut agreement = Vec::new();
    for (a, name_a) in BASELINES.iter().enumerate() {
        for (b, name_b) in BASELINES.iter().enumerate().skip(a + 1) {
            let top1 =
                steps.iter().filter(|s| top_feature(&s.baselines[a]) == top_feature(&s.baselines[b])).count()
                    as f64
                    / n;
            let tau = steps
                .iter()
                .map(|s| kendall_tau_b(&abs(&s.baselines[a]), &abs(&s.baselines[b])))
                .sum::<f64>()
                / n;
            agreement.push(Agreement { a: (*name_a).into(), b: (*name_b).into(), top1, kendall_tau: tau });
        }
    }
    let importance = (0..BASELINES.len())
        .map(|k| {
            (0..f)
                .map(|i| steps.iter().map(|s| f64::from(s.baselines[k][i].abs())).sum::<f64>() / n)
                .collect()
        })
        .collect();
    (agreement, importance)
}

fn abs(v: &[f32]) -> Vec<f32> {
    v.iter().map(|x| x.abs()).collect()
}

/// Index of the largest |value| (the lower index on ties).
pub fn top_feature(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if x.abs() > v[best].abs() {
            best = i;
        }
    }
    best
}

/// Kendall's tau-b of two equally long vectors (1 when both are constant).
pub fn kendall_tau_b(x: &[f32], y: &[f32]) -> f64 {
    let (mut concordant, mut discordant, mut tx, mut ty) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let dx = (x[i] - x[j]).partial_cmp(&0.0).map_or(0, |o| o as i64);
            let dy = (y[i] - y[j]).partial_cmp(&0.0).map_or(0, |o| o as i64);
            match (dx, dy) {
                (0, 0) => {}
                (0, _) => tx += 1,
                (_, 0) => ty += 1,
                _ if dx == dy => concordant += 1,
                _ => discordant += 1,
            }
        }
    }
    let n1 = (concordant + discordant + tx) as f64;
    let n2 = (concordant + discordant + ty) as f64;
    if n1 == 0.0 || n2 == 0.0 {
        return 1.0;
    }
    (concordant - discordant) as f64 / (n1 * n2).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kendall_tau_b_extremes_and_ties() {
        assert_eq!(kendall_tau_b(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]), 1.0);
        assert_eq!(kendall_tau_b(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), -1.0);
        // scipy.stats.kendalltau([1, 2, 2, 3], [1, 3, 2, 4]) = 0.9128709291752769
        assert!(
            (kendall_tau_b(&[1.0, 2.0, 2.0, 3.0], &[1.0, 3.0, 2.0, 4.0]) - 0.912_870_929_175_276_9).abs()
                < 1e-12
        );
        assert_eq!(top_feature(&[0.1, -0.5, 0.5]), 1);
    }
}
