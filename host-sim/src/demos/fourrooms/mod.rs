//! `embex demo fourrooms`: frontier exploration in Minigrid's FourRooms with clutter (thesis
//! chapter 7, the form of its Fig. 7.4), run on the core's `nav::explore` episodes.
//!
//! For every clutter density gamma in {0.01, 0.03, 0.1, 0.3} two methods explore the same
//! seeded maps (Minigrid's layout for seed `s`, then each empty cell blocked with probability
//! gamma, drawn from `np.random.default_rng(2^64 + s)`) for [`explore::Config::HUMAN`]'s 60
//! steps with its 120-degree, 6-cell view:
//!
//! - `nfbe`: nearest-frontier exploration (A*);
//! - `learned`: a 4-8-1 tanh network scoring each frontier by [`explore::features`], trained
//!   here per gamma by the cross-entropy method on other seeds (training maps never overlap
//!   the evaluation maps); the highest score wins.
//!
//! Each decision of the learned policy on the first evaluation map is explained with DeepSHAP:
//! the chosen frontier's score over its four features, against the features of the frontiers
//! it chose on earlier training maps (a bounded buffer, as for the control policies).

pub mod figures;

use crate::plot::{MapCell, MapPlot};
use embex_core::mlp::{Activation, Layer, Mlp};
use embex_core::shap::Attribution;
use embex_core::shap::deep::{References, deep_shap, scratch_len};
use embex_io::error::{Error, Result};
use embex_io::mlp::{DenseParams, MlpModel};
use embex_io::table::write_atomic;
use embex_tasks::env::fourrooms::FourRoomsLayout;
use embex_tasks::env::np_random::Generator;
use embex_tasks::nav::explain::{write_learned, write_nfbe};
use embex_tasks::nav::explore::{self, Chooser, Config, FEATURE_NAMES, FEATURES, Nearest, Scored};
use embex_tasks::nav::grid::CellKind;
use embex_tasks::nav::nfbe::FrontierChoice;
use figures::{CoveragePlot, FrontierAttribution};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The clutter densities of the thesis's Fig. 7.4.
pub const GAMMAS: [f64; 4] = [0.01, 0.03, 0.1, 0.3];
/// Hidden units of the learned scorer.
const HIDDEN: usize = 8;
/// Parameters of the 4-8-1 scorer.
const PARAMS: usize = HIDDEN * FEATURES + HIDDEN + HIDDEN + 1;

/// The cross-entropy method's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Cem {
    /// Iterations (each refits the Gaussian).
    pub iterations: usize,
    /// Samples per iteration.
    pub population: usize,
    /// Best samples the Gaussian is refitted to.
    pub elite: usize,
    /// Training maps every sample of an iteration is scored on (new maps each iteration).
    pub maps: usize,
}

impl Cem {
    /// The demo's settings: 25 iterations of 32 samples, elite 8, 24 maps each (19,200
    /// training episodes per gamma).
    pub const DEMO: Cem = Cem { iterations: 25, population: 32, elite: 8, maps: 24 };
}
/// First seed of the training maps (evaluation uses seeds from 0).
const TRAIN_SEED: u64 = 1_000_000;
/// References of the DeepSHAP buffer.
const BUFFER: usize = 100;

/// A seeded map with clutter `gamma` (the core's, shared with the firmware's check).
pub use embex_tasks::nav::explore::layout;

/// The learned scorer's parameters: `W1` (8 x 4, row-major), `b1`, `W2` (1 x 8), `b2`.
#[derive(Debug, Clone)]
pub struct Scorer {
    params: Vec<f32>,
}

impl Scorer {
    fn layers(&self) -> Result<[Layer<'_>; 2]> {
        let (w1, rest) = self.params.split_at(HIDDEN * FEATURES);
        let (b1, rest) = rest.split_at(HIDDEN);
        let (w2, b2) = rest.split_at(HIDDEN);
        let bad = |e| Error::usage(format!("fourrooms scorer: {e}"));
        Ok([
            Layer::new(FEATURES, HIDDEN, w1, b1, Activation::Tanh).map_err(bad)?,
            Layer::new(HIDDEN, 1, w2, b2, Activation::Identity).map_err(bad)?,
        ])
    }

    /// The scorer as an `nn.Sequential(Linear(4, 8), Tanh(), Linear(8, 1))`, the model every
    /// MLP command reads (`explain-mlp`, `predict`, the Python package).
    pub fn to_model(&self) -> Result<MlpModel> {
        let layers = self.layers()?;
        let dense = layers
            .iter()
            .enumerate()
            .map(|(i, l)| DenseParams {
                name: format!("{}.weight", 2 * i),
                inputs: l.inputs(),
                outputs: l.outputs(),
                weights: l.weights().to_vec(),
                bias: l.bias().to_vec(),
                activation: l.activation(),
            })
            .collect();
        MlpModel::new(Path::new("fourrooms scorer"), "nn.Sequential", dense)
    }
}

/// Coverage (0-1) of the scorer on the maps of `seeds` at clutter `gamma`, one per map.
pub fn evaluate(scorer: &Scorer, gamma: f64, seeds: std::ops::Range<u64>) -> Result<Vec<f32>> {
    seeds.into_par_iter().map(|s| scored_episode(scorer, &layout(s, gamma))).collect()
}

/// Coverage (0-1) of nearest-frontier exploration on the same maps.
pub fn evaluate_nfbe(gamma: f64, seeds: std::ops::Range<u64>) -> Result<Vec<f32>> {
    seeds.into_par_iter().map(|s| run_episode(&layout(s, gamma), &mut Nearest)).collect()
}

fn run_episode<C: Chooser>(l: &FourRoomsLayout, chooser: &mut C) -> Result<f32> {
    let mut planner = explore::planner();
    explore::run(l, &Config::HUMAN, chooser, &mut planner, |_| {})
        .map(|e| e.coverage())
        .map_err(|e| Error::usage(format!("fourrooms episode: {e}")))
}

fn scored_episode(scorer: &Scorer, l: &FourRoomsLayout) -> Result<f32> {
    let layers = scorer.layers()?;
    let net = Mlp::new(&layers).map_err(|e| Error::usage(format!("fourrooms scorer: {e}")))?;
    let mut scratch = vec![0.0; net.trace_len()];
    run_episode(l, &mut Scored { net: &net, scratch: &mut scratch })
}

pub(crate) fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64
}

pub(crate) fn sd(v: &[f32]) -> f64 {
    let m = mean(v);
    (v.iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
}

/// Trains the scorer for `gamma` by the cross-entropy method (a Gaussian over the parameters,
/// refitted to the best `elite` of `population` samples per iteration; every sample of an
/// iteration is scored on the same `maps` training maps). Returns the final mean.
pub fn train(gamma: f64, seed: u64, cem: Cem) -> Result<Scorer> {
    train_with(gamma, seed, cem, |_, _| {})
}

/// [`train`], calling `progress(iteration, elite)` after each iteration with the mean coverage
/// (0-1) of that iteration's elite samples on its training maps.
pub fn train_with(gamma: f64, seed: u64, cem: Cem, mut progress: impl FnMut(usize, f64)) -> Result<Scorer> {
    if !(0.0..1.0).contains(&gamma) {
        return Err(Error::usage(format!("fourrooms training: clutter density {gamma} is not in [0, 1)")));
    }
    if cem.elite == 0 || cem.elite > cem.population || cem.maps == 0 {
        return Err(Error::usage("fourrooms training: need 1 <= elite <= population and at least one map"));
    }
    let mut rng = Generator::default_rng(u128::from(seed) + 7);
    let mut normal = move || {
        // Box-Muller over numpy-compatible uniforms.
        let (u, v) = (1.0 - rng.random(), rng.random());
        ((-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()) as f32
    };
    let mut mu = vec![0.0f32; PARAMS];
    let mut sigma = vec![0.5f32; PARAMS];
    for it in 0..cem.iterations {
        let pop: Vec<Scorer> = (0..cem.population)
            .map(|_| Scorer { params: mu.iter().zip(&sigma).map(|(m, s)| m + s * normal()).collect() })
            .collect();
        let first = TRAIN_SEED + (it * cem.maps) as u64;
        let scores: Vec<f64> = pop
            .par_iter()
            .map(|p| -> Result<f64> {
                let c: Result<Vec<f32>> =
                    (first..first + cem.maps as u64).map(|s| scored_episode(p, &layout(s, gamma))).collect();
                Ok(mean(&c?))
            })
            .collect::<Result<_>>()?;
        let mut order: Vec<usize> = (0..cem.population).collect();
        order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let elite: Vec<&Scorer> = order.iter().take(cem.elite).map(|&i| &pop[i]).collect();
        progress(it, order.iter().take(cem.elite).map(|&i| scores[i]).sum::<f64>() / cem.elite as f64);
        for k in 0..PARAMS {
            let m = elite.iter().map(|e| e.params[k]).sum::<f32>() / cem.elite as f32;
            let v = elite.iter().map(|e| (e.params[k] - m).powi(2)).sum::<f32>() / cem.elite as f32;
            mu[k] = m;
            // A floor keeps the search from collapsing early.
            sigma[k] = v.sqrt().max(0.02);
        }
    }
    Ok(Scorer { params: mu })
}

/// One gamma's results.
struct Row {
    gamma: f64,
    nfbe: Vec<f32>,
    learned: Vec<f32>,
}

/// The map at one decision: belief cells, the trail so far, the frontiers, the chosen one, and
/// the decision's index.
type Snapshot = (Vec<MapCell>, Vec<(u16, u16)>, Vec<(u16, u16)>, (u16, u16), usize);

/// Features and DeepSHAP of every learned decision on the first evaluation map at `gamma`,
/// against the features chosen on training maps; one JSON object per decision.
fn explain_decisions(scorer: &Scorer, gamma: f64, plots: Option<&Path>) -> Result<String> {
    let layers = scorer.layers()?;
    let bad = |e: &dyn std::fmt::Display| Error::usage(format!("fourrooms explanation: {e}"));
    let net = Mlp::new(&layers).map_err(|e| bad(&e))?;
    let mut scratch = vec![0.0; net.trace_len()];
    // The buffer: features of the frontiers chosen on training maps, the first BUFFER of them.
    let mut background: Vec<f32> = Vec::new();
    let mut s = TRAIN_SEED;
    while background.len() < BUFFER * FEATURES && s < TRAIN_SEED + 1000 {
        let l = layout(s, gamma);
        let mut chooser = Scored { net: &net, scratch: &mut scratch };
        explore::run(&l, &Config::HUMAN, &mut chooser, &mut explore::planner(), |d| {
            if background.len() < BUFFER * FEATURES
                && let Some(c) = d.candidates.get(d.chosen)
            {
                background.extend(explore::features(c, d.agent, d.heading));
            }
        })
        .map_err(|e| bad(&e))?;
        s += 1;
    }
    let mut traces = vec![0.0; background.len() / FEATURES * net.trace_len()];
    let refs = References::build(&net, &background, &mut traces).map_err(|e| bad(&e))?;
    let mut deep_scratch = vec![0.0; scratch_len(&net)];
    let mut decisions: Vec<([f32; FEATURES], usize, usize, FrontierChoice)> = Vec::new();
    let l = layout(0, gamma);
    let mut chooser = Scored { net: &net, scratch: &mut scratch };
    let mut out = String::new();
    let start = l.agent();
    let mut trail = vec![(start.x as u16, start.y as u16)];
    // The map at the decision with the most candidates (the first such): belief, trail, frontiers.
    let mut snapshot: Option<Snapshot> = None;
    let trail_cell = std::cell::RefCell::new(&mut trail);
    explore::run_traced(
        &l,
        &Config::HUMAN,
        &mut chooser,
        &mut explore::planner(),
        |d| {
            if snapshot.as_ref().is_none_or(|s| d.candidates.len() > s.2.len())
                && let Some(c) = d.candidates.get(d.chosen)
            {
                let b = d.belief;
                let cells = (0..b.len())
                    .filter_map(|i| b.cell(i))
                    .map(|c| match b.get(c) {
                        Some(CellKind::Free) => MapCell::Free,
                        Some(CellKind::Blocked) => MapCell::Blocked,
                        _ => MapCell::Unknown,
                    })
                    .collect();
                let fronts = d.candidates.iter().map(|f| (f.frontier.cell.x, f.frontier.cell.y)).collect();
                snapshot = Some((
                    cells,
                    trail_cell.borrow().clone(),
                    fronts,
                    (c.frontier.cell.x, c.frontier.cell.y),
                    decisions.len(),
                ));
            }
            if let Some(c) = d.candidates.get(d.chosen) {
                decisions.push((
                    explore::features(c, d.agent, d.heading),
                    d.step as usize,
                    d.candidates.len(),
                    *c,
                ));
            }
        },
        |c, _| trail_cell.borrow_mut().push((c.x, c.y)),
    )
    .map_err(|e| bad(&e))?;
    let mut shown = None;
    for (k, (x, step, candidates, choice)) in decisions.into_iter().enumerate() {
        let (fx, fy) = (choice.frontier.cell.x, choice.frontier.cell.y);
        let (mut phi, mut base, mut pred) = ([0.0f32; FEATURES], [0.0f32], [0.0f32]);
        let mut a = Attribution::new(1, FEATURES, &mut phi, &mut base, &mut pred).map_err(|e| bad(&e))?;
        deep_shap(&net, &refs, &x, &mut a, &mut deep_scratch).map_err(|e| bad(&e))?;
        let features: serde_json::Map<String, serde_json::Value> =
            FEATURE_NAMES.iter().zip(x).map(|(n, v)| (n.to_string(), serde_json::json!(v))).collect();
        let shap: serde_json::Map<String, serde_json::Value> =
            FEATURE_NAMES.iter().zip(a.phi(0)).map(|(n, v)| (n.to_string(), serde_json::json!(v))).collect();
        let mut sentence = String::new();
        write_learned(&choice, a.prediction()[0], a.phi(0), &x, &mut sentence).map_err(|e| bad(&e))?;
        let line = serde_json::json!({
            "step": step, "frontier": [fx, fy], "candidates": candidates,
            "score": a.prediction()[0], "base_value": a.base()[0],
            "features": features, "deepshap": shap, "sentence": sentence,
        });
        let _ = writeln!(out, "{line}");
        if snapshot.as_ref().is_some_and(|s| s.4 == k) {
            shown = Some((x, a.phi(0).to_vec(), a.base()[0], a.prediction()[0], step));
        }
    }
    if let (Some(dir), Some((cells, trail, fronts, chosen, _)), Some((x, phi, base, score, step))) =
        (plots, snapshot, shown)
    {
        MapPlot {
            title: &format!("seed 0, gamma {gamma}: learned policy, step {step} (ring: chosen frontier)"),
            cells: &cells,
            width: embex_tasks::env::fourrooms::SIZE,
            trajectory: &trail,
            frontiers: &fronts,
            chosen,
        }
        .save(dir, &format!("map_gamma{gamma}"))?;
        let feats: Vec<(&str, f32)> = FEATURE_NAMES.iter().copied().zip(x).collect();
        FrontierAttribution {
            title: format!(
                "Why this frontier (step {step}): score {score:.3} = base {base:.3} + sum of the bars"
            ),
            features: &feats,
            phi: &phi,
        }
        .save(dir, &format!("frontier_attribution_gamma{gamma}"))?;
    }
    Ok(out)
}

/// NFBE's decisions on the first map at `gamma`, one JSON line each: the record the device
/// frames (`explore::Record`: where the agent stood and faced, the chosen frontier, the
/// runner-up, how many were weighed) and its sentence.
fn nfbe_decisions(gamma: f64) -> Result<String> {
    let mut out = String::new();
    let mut failed = None;
    explore::run(&layout(0, gamma), &Config::HUMAN, &mut Nearest, &mut explore::planner(), |d| {
        let record = d.record(0);
        let mut sentence = String::new();
        let line = write_nfbe(&record.decision, &mut sentence)
            .map_err(|e| e.to_string())
            .and_then(|()| serde_json::to_value(record).map_err(|e| e.to_string()));
        match line {
            Ok(mut v) => {
                v["sentence"] = sentence.into();
                let _ = writeln!(out, "{v}");
            }
            Err(e) => failed = Some(e),
        }
    })
    .map_err(|e| Error::usage(format!("fourrooms NFBE episode: {e}")))?;
    match failed {
        Some(e) => Err(Error::usage(format!("fourrooms NFBE decision: {e}"))),
        None => Ok(out),
    }
}

/// Runs `embex demo fourrooms`: prints one coverage line per method and gamma, writes
/// `coverage.csv`, `results.json`, `decisions_gamma<g>.jsonl` (the learned scorer's decisions
/// on the first map with their DeepSHAP attributions and sentences),
/// `nfbe_decisions_gamma<g>.jsonl` (NFBE's, with their records and sentences) and the plots (coverage against
/// gamma; per gamma the map of the explained episode at its widest decision with the trail,
/// the frontiers and the chosen one, and that decision's attributions) to `out`.
pub fn demo(out: &Path, episodes: usize, threads: Option<usize>, cem: Cem) -> Result<()> {
    if episodes == 0 {
        return Err(Error::usage("demo fourrooms: --episodes must be at least 1"));
    }
    let pool = crate::workers::thread_pool(threads)?;
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, format!("cannot create: {e}")))?;
    let seeds = 0..episodes as u64;
    let mut rows = Vec::new();
    let mut files = Vec::new();
    for gamma in GAMMAS {
        let (scorer, nfbe, learned) = pool.install(|| -> Result<_> {
            let scorer = train(gamma, 0, cem)?;
            let nfbe = evaluate_nfbe(gamma, seeds.clone())?;
            let learned = evaluate(&scorer, gamma, seeds.clone())?;
            Ok((scorer, nfbe, learned))
        })?;
        for (name, v) in [("nfbe", &nfbe), ("learned", &learned)] {
            println!(
                "coverage {name} gamma={gamma}: {:.1}% (sd {:.1}, {} episodes)",
                100.0 * mean(v),
                100.0 * sd(v),
                v.len()
            );
        }
        let name = format!("decisions_gamma{gamma}.jsonl");
        write_atomic(&out.join(&name), explain_decisions(&scorer, gamma, Some(out))?.as_bytes())?;
        files.push(name);
        let name = format!("nfbe_decisions_gamma{gamma}.jsonl");
        write_atomic(&out.join(&name), nfbe_decisions(gamma)?.as_bytes())?;
        files.push(name);
        rows.push(Row { gamma, nfbe, learned });
    }
    let mut csv = String::from("gamma,method,seed,coverage\n");
    for r in &rows {
        for (name, v) in [("nfbe", &r.nfbe), ("learned", &r.learned)] {
            for (s, c) in v.iter().enumerate() {
                let _ = writeln!(csv, "{},{name},{s},{c}", r.gamma);
            }
        }
    }
    write_atomic(&out.join("coverage.csv"), csv.as_bytes())?;
    let methods: Vec<(&str, Vec<(f64, f64)>)> = vec![
        ("nfbe", rows.iter().map(|r| (mean(&r.nfbe), sd(&r.nfbe))).collect()),
        ("learned (CEM)", rows.iter().map(|r| (mean(&r.learned), sd(&r.learned))).collect()),
    ];
    CoveragePlot { gammas: &GAMMAS, methods: &methods }.save(out)?;
    let results = serde_json::json!({
        "config": {"half_angle_rad": Config::HUMAN.half_angle, "range": Config::HUMAN.range,
                   "steps": Config::HUMAN.steps, "reveal_radius": Config::HUMAN.reveal_radius,
                   "episodes": episodes, "cem": cem},
        "coverage": rows.iter().map(|r| serde_json::json!({
            "gamma": r.gamma,
            "nfbe": {"mean": mean(&r.nfbe), "sd": sd(&r.nfbe)},
            "learned": {"mean": mean(&r.learned), "sd": sd(&r.learned)},
        })).collect::<Vec<_>>(),
    });
    write_atomic(&out.join("results.json"), format!("{results:#}\n").as_bytes())?;
    println!(
        "wrote coverage.csv, results.json, {}, coverage_gamma, map_gamma<g> and frontier_attribution_gamma<g> (svg, png) to {}",
        files.join(", "),
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_writes_coverage_and_additive_explanations() {
        let dir = tempfile::tempdir().unwrap();
        let tiny = Cem { iterations: 2, population: 4, elite: 2, maps: 2 };
        demo(dir.path(), 3, Some(2), tiny).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("coverage.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + GAMMAS.len() * 2 * 3);
        for line in csv.lines().skip(1) {
            let c: f64 = line.rsplit(',').next().unwrap().parse().unwrap();
            assert!((0.0..=1.0).contains(&c), "{line}");
        }
        assert!(dir.path().join("coverage_gamma.png").is_file());
        for gamma in GAMMAS {
            for stem in ["map_gamma", "frontier_attribution_gamma"] {
                for ext in ["svg", "png"] {
                    assert!(dir.path().join(format!("{stem}{gamma}.{ext}")).is_file(), "{stem}{gamma}.{ext}");
                }
            }
            let text =
                std::fs::read_to_string(dir.path().join(format!("decisions_gamma{gamma}.jsonl"))).unwrap();
            assert!(text.lines().count() > 1);
            for line in text.lines() {
                let v: serde_json::Value = serde_json::from_str(line).unwrap();
                let sum: f64 = FEATURE_NAMES.iter().map(|n| v["deepshap"][n].as_f64().unwrap()).sum();
                let (base, score) = (v["base_value"].as_f64().unwrap(), v["score"].as_f64().unwrap());
                assert!((base + sum - score).abs() < 1e-4, "{line}");
                let at = format!("to the frontier at ({}, {}) (score ", v["frontier"][0], v["frontier"][1]);
                assert!(v["sentence"].as_str().unwrap().starts_with(&at), "{line}");
            }
            let text = std::fs::read_to_string(dir.path().join(format!("nfbe_decisions_gamma{gamma}.jsonl")))
                .unwrap();
            assert!(text.lines().count() > 1);
            for line in text.lines() {
                let v: serde_json::Value = serde_json::from_str(line).unwrap();
                let cell = &v["decision"]["chosen"]["frontier"]["cell"];
                let at = format!("to the frontier at ({}, {}), the nearest: ", cell["x"], cell["y"]);
                assert!(v["sentence"].as_str().unwrap().starts_with(&at), "{line}");
                assert_eq!(v["episode"], 0, "{line}");
            }
        }
    }

    #[test]
    fn nfbe_coverage_does_not_depend_on_threads() {
        let one: Vec<f32> = (0..4).map(|s| run_episode(&layout(s, 0.1), &mut Nearest).unwrap()).collect();
        let pool = crate::workers::thread_pool(Some(2)).unwrap();
        let two: Vec<f32> = pool.install(|| {
            (0..4u64).into_par_iter().map(|s| run_episode(&layout(s, 0.1), &mut Nearest).unwrap()).collect()
        });
        assert_eq!(one, two);
    }

    #[test]
    fn bad_settings_are_errors() {
        assert!(train(0.1, 0, Cem { iterations: 1, population: 2, elite: 3, maps: 1 }).is_err());
        assert!(demo(Path::new("/nonexistent-embex/x"), 0, None, Cem::DEMO).is_err());
    }
}
