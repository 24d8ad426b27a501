//! The control demo's run as `embex demo cartpole|lunarlander` gives it: the policy (the shipped
//! one by default), Algorithm 1 over the worker pool with a progress bar ([`super::run`]), the
//! logs (`explanations.jsonl`, `explanations.frames`, `baselines.json`, `run.json`), the figures
//! ([`super::figures`]) and the lines printed.

use super::{BASELINES, Config, Demo};
use crate::plot::{Decision, Names};
use crate::sim::env::EnvId;
use crate::sim::task::Task;
use embex_core::background::Admission;
use embex_core::explain::frame;
use embex_io::error::{Error, Result};
use embex_io::frames::record_json;
use embex_io::mlp::MlpModel;
use embex_io::mlp::parse as parse_mlp;
use embex_io::table::write_atomic;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The shipped CartPole policy (stable-baselines3 PPO, 4-64-64-2 tanh), so the demo runs
/// anywhere without training first.
static CARTPOLE_PPO: &[u8] = include_bytes!("../../../../fixtures/mlp/cartpole_ppo/model.safetensors");
const CARTPOLE_PPO_LABEL: &str = "fixtures/mlp/cartpole_ppo/model.safetensors (built in)";

/// The shipped LunarLander policy: the Q-network of a stable-baselines3 DQN (8-128-64-32-4
/// relu) trained to a mean return of 254.6 over 100 Gymnasium episodes
/// (`tools/mlp_fixtures.py`), acting greedily on its Q-values; the LunarLander firmware
/// application compiles in the same network.
static LUNAR_DQN: &[u8] =
    include_bytes!("../../../../fixtures/mlp/lunarlander_dqn_trained/model.safetensors");
const LUNAR_DQN_LABEL: &str = "fixtures/mlp/lunarlander_dqn_trained/model.safetensors (built in)";

/// Default `--exact-every` for LunarLander: exact Shapley costs 256 coalitions x the buffer's
/// states forward passes per step, too slow for every step of a 1000-step episode.
pub const LUNAR_EXACT_EVERY: usize = 10;

/// What the demo runs (`embex demo`'s arguments for a control environment).
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// CartPole-v1 or LunarLander-v3.
    pub env: EnvId,
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Rollout episodes that fill the reference buffer (default 10).
    pub episodes: Option<usize>,
    /// Seed of the episodes and the reservoir; the explained episode uses seed + episodes.
    pub seed: u64,
    /// The policy (safetensors); default: the shipped policy of the environment.
    pub policy: Option<PathBuf>,
    /// The policy's stable-baselines3 `VecNormalize` statistics, folded in as its first stage.
    pub obs_normalization: Option<PathBuf>,
    /// Reference buffer capacity (states).
    pub buffer: usize,
    /// How the full buffer admits new states.
    pub admission: Admission,
    /// Explain at most this many steps of the new episode (default: all).
    pub steps: Option<usize>,
    /// Exact Shapley values on every k-th explained step only (default: 1 for CartPole,
    /// [`LUNAR_EXACT_EVERY`] for LunarLander).
    pub exact_every: Option<usize>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
}

fn load_policy(args: &Options) -> Result<MlpModel> {
    match (&args.policy, args.env) {
        (Some(p), _) => embex_io::mlp::load_with(p, None, args.obs_normalization.as_deref()),
        (None, EnvId::CartPoleV1) => parse_mlp(Path::new(CARTPOLE_PPO_LABEL), CARTPOLE_PPO, None),
        (None, EnvId::LunarLanderV3) => parse_mlp(Path::new(LUNAR_DQN_LABEL), LUNAR_DQN, None),
    }
}

/// Runs the demo: writes the logs and figures to `args.out` and prints its summary lines.
pub fn run(args: &Options) -> Result<()> {
    let task = Task::new(args.env)?;
    let model = load_policy(args)?;
    let pool = crate::workers::thread_pool(args.threads)?;
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, format!("cannot create: {e}")))?;
    let config = Config {
        episodes: args.episodes.unwrap_or(10),
        seed: args.seed,
        buffer: args.buffer,
        admission: args.admission,
        max_steps: args.steps,
        exact_every: args.exact_every.unwrap_or(match args.env {
            EnvId::CartPoleV1 => 1,
            EnvId::LunarLanderV3 => LUNAR_EXACT_EVERY,
        }),
    };
    let start = Instant::now();
    let bar = crate::workers::bar(
        args.steps.unwrap_or(task.max_episode_steps()) as u64,
        "{elapsed_precise} [{bar:30}] explained {pos} steps {msg}",
    );
    if let Some(b) = &bar {
        b.set_message("(DeepSHAP, exact Shapley, 4 references)");
    }
    let result = pool.install(|| {
        super::run(&task, &model, &config, |n| {
            if let Some(b) = &bar {
                b.inc(n);
            }
        })
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let names =
        Names { env: task.env.name(), features: task.observation_names(), actions: task.action_names() };
    write_logs(&result, &task, &model, args, &config)?;
    let plots = pool.install(|| super::figures::write_all(&result, names, &args.out))?;
    eprintln!(
        "explained {} steps of episode seed {} (return {}) against {} references in {:.1} s; wrote {} plots to {}",
        result.steps.len(),
        result.explained_seed,
        result.explained_return,
        result.reference.len() / names.features.len().max(1),
        start.elapsed().as_secs_f64(),
        plots.len(),
        args.out.display()
    );
    println!("mean return: {:.2} over {} episodes", result.mean_return(), result.returns.len());
    let top: Vec<String> = importance(&result, names)
        .iter()
        .take(3)
        .map(|(i, v)| format!("{} (mean|phi|={v:.3})", names.features[*i]))
        .collect();
    println!("top features: {}", top.join(", "));
    println!("{}", baseline_line(&result, config.admission));
    println!("{}", exact_line(&result, config.exact_every));
    Ok(())
}

/// Mean |phi| of the plotted decision quantity per feature (DeepSHAP), largest first.
fn importance(demo: &Demo, names: Names<'_>) -> Vec<(usize, f64)> {
    let f = names.features.len();
    let decision = Decision::for_outputs(names.actions.len());
    let mut imp = vec![0.0; f];
    for s in &demo.steps {
        let (_, phi, _) = decision.of(&s.deep, s.action, f);
        for (m, p) in imp.iter_mut().zip(phi) {
            *m += p.abs();
        }
    }
    let n = demo.steps.len().max(1) as f64;
    let mut out: Vec<(usize, f64)> = imp.into_iter().map(|v| v / n).enumerate().collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    out
}

fn main_reference(admission: Admission) -> &'static str {
    match admission {
        Admission::Ring => BASELINES[2],
        Admission::Reservoir => BASELINES[3],
    }
}

fn baseline_line(demo: &Demo, admission: Admission) -> String {
    let main = main_reference(admission);
    let others: Vec<String> = demo
        .agreement
        .iter()
        .filter_map(|g| {
            let other = if g.a == main {
                &g.b
            } else if g.b == main {
                &g.a
            } else {
                return None;
            };
            Some(format!("{other} top-1 {:.0}% tau {:.2}", 100.0 * g.top1, g.kendall_tau))
        })
        .collect();
    format!("baselines vs {main}: {}", others.join(", "))
}

fn exact_line(demo: &Demo, every: usize) -> String {
    let exact = demo.steps.iter().filter(|s| s.exact.is_some()).count();
    let refs = demo.reference.len() / demo.steps.first().map_or(1, |s| s.state.len().max(1));
    let what = if every == 1 { "every step".to_string() } else { format!("every {every}th step") };
    format!(
        "exact Shapley: {what} ({exact} of {} steps; 2^{} coalitions x {refs} references each)",
        demo.steps.len(),
        demo.steps.first().map_or(0, |s| s.state.len())
    )
}

fn write_logs(demo: &Demo, task: &Task, model: &MlpModel, args: &Options, config: &Config) -> Result<()> {
    let records = demo.records()?;
    let mut jsonl = String::new();
    let mut frames = Vec::new();
    let mut buf = [0u8; frame::MAX_FRAME];
    for (seq, r) in records.iter().enumerate() {
        let step = &demo.steps[r.step as usize];
        let mut j = record_json(seq as u32, r);
        j["observation"] = serde_json::json!(step.state);
        j["action_name"] = serde_json::json!(task.action_names().get(step.action).copied().unwrap_or("?"));
        jsonl.push_str(&j.to_string());
        jsonl.push('\n');
        let bytes =
            frame::encode(seq as u32, r, &mut buf).map_err(|e| Error::usage(format!("record {seq}: {e}")))?;
        frames.extend_from_slice(bytes);
    }
    write_atomic(&args.out.join("explanations.jsonl"), jsonl.as_bytes())?;
    write_atomic(&args.out.join("explanations.frames"), &frames)?;

    let f = task.observation_names().len();
    let baselines = serde_json::json!({
        "method": "deepshap",
        "explained_output": "chosen action",
        "steps": demo.steps.len(),
        "reference": main_reference(config.admission),
        "references": BASELINES,
        "mean_abs_attribution": BASELINES.iter().zip(&demo.baseline_importance).map(|(b, imp)| {
            (b.to_string(), serde_json::json!(task.observation_names().iter().zip(imp).map(|(n, v)| (n.to_string(), serde_json::json!(*v))).collect::<serde_json::Map<String, serde_json::Value>>()))
        }).collect::<serde_json::Map<String, serde_json::Value>>(),
        "agreement": demo.agreement,
    });
    let text = serde_json::to_string_pretty(&baselines).map_err(Error::usage)? + "\n";
    write_atomic(&args.out.join("baselines.json"), text.as_bytes())?;

    let names =
        Names { env: task.env.name(), features: task.observation_names(), actions: task.action_names() };
    let run = serde_json::json!({
        "env": task.env.name(),
        "policy": model.path.display().to_string(),
        "layout": model.layout,
        "seed": args.seed,
        "episodes": demo.returns.len(),
        "returns": demo.returns,
        "mean_return": demo.mean_return(),
        "buffer": { "capacity": config.buffer, "admission": format!("{:?}", config.admission).to_lowercase(), "states_seen": demo.states_seen, "stored": demo.reference.len() / f.max(1) },
        "explained_episode": { "seed": demo.explained_seed, "return": demo.explained_return, "steps_explained": demo.steps.len(), "exact_every": config.exact_every, "steps_exact": demo.steps.iter().filter(|s| s.exact.is_some()).count() },
        "top_features": importance(demo, names).iter().map(|(i, v)| serde_json::json!({"feature": names.features[*i], "mean_abs_phi": v})).collect::<Vec<_>>(),
        "explained_quantity": Decision::for_outputs(names.actions.len()).label(names.actions),
    });
    let text = serde_json::to_string_pretty(&run).map_err(Error::usage)? + "\n";
    write_atomic(&args.out.join("run.json"), text.as_bytes())
}
