//! Training a dense policy without Python: the cross-entropy method over the flat parameter
//! vector.
//!
//! Each generation draws `population` parameter vectors from a diagonal Gaussian, scores each by
//! its mean greedy return over the same `episodes` seeded episodes (common random numbers, so
//! candidates are compared on equal terms), and refits the Gaussian to the best `elite` fraction,
//! with extra variance that decays over the generations (Szita and Lorincz 2006) so the search
//! does not collapse early. Candidates are scored in parallel (rayon); every random draw comes
//! from a generator seeded by `(seed, generation, candidate)`, so a run is reproducible whatever
//! the thread count.
//!
//! After each generation the Gaussian's mean is scored on 100 validation episodes; training
//! stops once that reaches [`Task::stop_return`] (the solved threshold plus a margin), and the best mean seen is kept. The reported figure
//! is a separate test set of 100 episodes, never used for selection.

use crate::sim::task::Task;
use embex_core::background::SplitMix64;
use embex_core::mlp::Activation;
use embex_io::error::{Error, Result};
use embex_io::mlp::{DenseParams, MlpModel};
use rayon::prelude::*;
use std::path::Path;

/// Seeds of the validation episodes (stopping and selection).
pub const VALIDATION_SEED: u64 = 1_000_000;
/// Seeds of the test episodes (the reported mean return).
pub const TEST_SEED: u64 = 2_000_000;
/// Episodes in the validation and test sets.
pub const EVAL_EPISODES: usize = 100;

/// Training settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Seed of every random draw.
    pub seed: u64,
    /// Most generations.
    pub generations: usize,
    /// Candidates per generation.
    pub population: usize,
    /// Fraction of candidates refitted to.
    pub elite_fraction: f64,
    /// Episodes per candidate score.
    pub episodes: usize,
    /// Initial standard deviation of every parameter.
    pub initial_std: f64,
    /// Stop once the validation mean reaches this ([`Task::stop_return`] by default).
    pub target: Option<f64>,
}

impl Config {
    /// Defaults that solve CartPole-v1 in a few generations.
    pub fn new(hidden: Vec<usize>, activation: Activation, seed: u64) -> Config {
        Config {
            hidden,
            activation,
            seed,
            generations: 50,
            population: 64,
            elite_fraction: 0.2,
            episodes: 4,
            initial_std: 0.5,
            target: None,
        }
    }
}

/// Layer shapes `(inputs, outputs)` of a network, input side first.
pub fn shapes(inputs: usize, hidden: &[usize], outputs: usize) -> Vec<(usize, usize)> {
    let mut widths = vec![inputs];
    widths.extend_from_slice(hidden);
    widths.push(outputs);
    widths.windows(2).map(|w| (w[0], w[1])).collect()
}

/// The network a flat parameter vector describes (per layer: weights row-major, then biases),
/// named as a PyTorch `nn.Sequential` (`0.weight`, `2.weight`, ...).
pub fn model_from_flat(
    path: &Path,
    shapes: &[(usize, usize)],
    activation: Activation,
    flat: &[f32],
) -> Result<MlpModel> {
    let mut layers = Vec::with_capacity(shapes.len());
    let mut rest = flat;
    for (i, &(inputs, outputs)) in shapes.iter().enumerate() {
        let (w, tail) =
            rest.split_at_checked(inputs * outputs).ok_or_else(|| Error::usage("short parameters"))?;
        let (b, tail) = tail.split_at_checked(outputs).ok_or_else(|| Error::usage("short parameters"))?;
        rest = tail;
        let act = if i + 1 == shapes.len() { Activation::Identity } else { activation };
        layers.push(DenseParams {
            name: format!("{}.weight", 2 * i),
            inputs,
            outputs,
            weights: w.to_vec(),
            bias: b.to_vec(),
            activation: act,
        });
    }
    MlpModel::new(path, "nn.Sequential", layers)
}

/// A standard normal draw (Box-Muller).
fn gaussian(rng: &mut SplitMix64) -> f64 {
    let u1 = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn stream(seed: u64, a: u64, b: u64) -> SplitMix64 {
    let mut mix =
        SplitMix64::new(seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03));
    mix.next_u64();
    mix
}

/// Mean greedy return of `flat` over the episodes seeded `seeds`.
pub fn mean_return(
    task: &Task,
    shapes: &[(usize, usize)],
    activation: Activation,
    flat: &[f32],
    seeds: impl IntoIterator<Item = u64>,
) -> Result<f64> {
    let model = model_from_flat(Path::new("candidate"), shapes, activation, flat)?;
    let policy = model.view()?;
    let mut total = 0.0;
    let mut n = 0usize;
    for s in seeds {
        total += task.episode(&policy, s, |_, _, _| {})?.ret;
        n += 1;
    }
    Ok(total / n.max(1) as f64)
}

/// Mean return over `episodes` episodes seeded from `first`, in parallel.
pub fn evaluate(task: &Task, model: &MlpModel, first: u64, episodes: usize) -> Result<f64> {
    let policy = model.view()?;
    let returns: Result<Vec<f64>> = (0..episodes as u64)
        .into_par_iter()
        .map(|i| Ok(task.episode(&policy, first + i, |_, _, _| {})?.ret))
        .collect();
    let returns = returns?;
    Ok(returns.iter().sum::<f64>() / episodes.max(1) as f64)
}

/// One generation's figures, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Generation {
    /// Generation number, from 0.
    pub index: usize,
    /// Best candidate score.
    pub best: f64,
    /// Mean score of the elite.
    pub elite_mean: f64,
    /// Mean score of the whole population.
    pub population_mean: f64,
    /// The mean parameters' return over the validation episodes.
    pub validation: f64,
}

/// What training produced.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The best policy (by validation return).
    pub model: MlpModel,
    /// Its validation return.
    pub validation: f64,
    /// Generations run.
    pub generations: usize,
    /// The initial mean parameters' validation return.
    pub initial_validation: f64,
}

/// Runs the cross-entropy method; `progress` is called after every generation.
pub fn train(task: &Task, config: &Config, mut progress: impl FnMut(&Generation)) -> Result<Trained> {
    let shapes = shapes(task.observation_names().len(), &config.hidden, task.action_names().len());
    check_config(config)?;
    let target = config.target.unwrap_or(task.stop_return());
    let mut mean = initial_parameters(&shapes, config.seed);
    let mut std = vec![config.initial_std; mean.len()];
    let initial = to_f32(&mean);
    let initial_validation = evaluate_flat(task, &shapes, config.activation, &initial)?;
    let mut best = (initial_validation, initial);
    let elite =
        ((config.population as f64 * config.elite_fraction).round() as usize).clamp(1, config.population);
    let mut generations = 0;
    for g in 0..config.generations {
        generations = g + 1;
        let scored = score_population(task, &shapes, config, g, &mean, &std)?;
        let elites = &scored[..elite];
        refit(&mut mean, &mut std, elites, config, g);
        let center = to_f32(&mean);
        let validation = evaluate_flat(task, &shapes, config.activation, &center)?;
        progress(&Generation {
            index: g,
            best: scored[0].0,
            elite_mean: elites.iter().map(|e| e.0).sum::<f64>() / elite as f64,
            population_mean: scored.iter().map(|e| e.0).sum::<f64>() / scored.len() as f64,
            validation,
        });
        if validation > best.0 {
            best = (validation, center);
        }
        if best.0 >= target {
            break;
        }
    }
    let model = model_from_flat(Path::new("trained"), &shapes, config.activation, &best.1)?;
    Ok(Trained { model, validation: best.0, generations, initial_validation })
}

/// Rejects hidden widths the core cannot hold and a population too small to select from.
fn check_config(config: &Config) -> Result<()> {
    if config.hidden.contains(&0) || config.hidden.len() + 1 > embex_core::mlp::MAX_LAYERS {
        return Err(Error::usage(format!(
            "--hidden: expected 0 to {} non-zero widths",
            embex_core::mlp::MAX_LAYERS - 1
        )));
    }
    if config.population < 2 {
        return Err(Error::usage("--population: at least 2 candidates"));
    }
    Ok(())
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// The starting mean: PyTorch's nn.Linear initialisation, uniform(-1/sqrt(fan_in),
/// 1/sqrt(fan_in)), from the run's seed.
fn initial_parameters(shapes: &[(usize, usize)], seed: u64) -> Vec<f64> {
    let mut rng = stream(seed, u64::MAX, 0);
    let mut mean = Vec::with_capacity(shapes.iter().map(|(i, o)| i * o + o).sum());
    for &(i, o) in shapes {
        let bound = 1.0 / (i as f64).sqrt();
        for _ in 0..(i * o + o) {
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            mean.push((2.0 * u - 1.0) * bound);
        }
    }
    mean
}

/// Generation `g`'s candidates (mean + std * noise, one seeded stream per candidate), each
/// scored on the generation's episode seeds in parallel; best first, ties in candidate order.
fn score_population(
    task: &Task,
    shapes: &[(usize, usize)],
    config: &Config,
    g: usize,
    mean: &[f64],
    std: &[f64],
) -> Result<Vec<(f64, Vec<f32>)>> {
    let episode_seeds: Vec<u64> = (0..config.episodes as u64)
        .map(|k| stream(config.seed, g as u64, 1 << 32 | k).next_u64() >> 32)
        .collect();
    let scored: Result<Vec<(f64, Vec<f32>)>> = (0..config.population)
        .into_par_iter()
        .map(|c| {
            let mut r = stream(config.seed, g as u64, c as u64 + 1);
            let theta: Vec<f32> =
                mean.iter().zip(std).map(|(m, s)| (m + s * gaussian(&mut r)) as f32).collect();
            let score = mean_return(task, shapes, config.activation, &theta, episode_seeds.iter().copied())?;
            Ok((score, theta))
        })
        .collect();
    let mut scored = scored?;
    // Stable sort: ties keep candidate order, so the run does not depend on the threads.
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    Ok(scored)
}

/// The new mean and spread: the elites' mean and standard deviation per parameter, plus a
/// little extra noise that decays over the generations.
fn refit(mean: &mut [f64], std: &mut [f64], elites: &[(f64, Vec<f32>)], config: &Config, g: usize) {
    let n = elites.len() as f64;
    let extra =
        config.initial_std * config.initial_std * (1.0 - g as f64 / config.generations as f64).max(0.0) * 0.1;
    for (j, (m, s)) in mean.iter_mut().zip(std.iter_mut()).enumerate() {
        let mu = elites.iter().map(|e| f64::from(e.1[j])).sum::<f64>() / n;
        let var = elites.iter().map(|e| (f64::from(e.1[j]) - mu).powi(2)).sum::<f64>() / n;
        *m = mu;
        *s = (var + extra).sqrt();
    }
}

fn evaluate_flat(
    task: &Task,
    shapes: &[(usize, usize)],
    activation: Activation,
    flat: &[f32],
) -> Result<f64> {
    let model = model_from_flat(Path::new("candidate"), shapes, activation, flat)?;
    evaluate(task, &model, VALIDATION_SEED, EVAL_EPISODES)
}
