//! `embex train`: a short seeded run improves the policy, and its file loads as an MLP.

use embex_core::mlp::Activation;
use embex_host_sim::sim::env::EnvId;
use embex_host_sim::sim::task::Task;
use embex_host_sim::train::{Config, train};
use embex_io::mlp::load as load_mlp;
use std::process::Command;

#[test]
fn a_short_seeded_run_improves_the_mean_return() {
    let task = Task::new(EnvId::CartPoleV1).unwrap();
    let mut config = Config::new(vec![16, 16], Activation::Tanh, 7);
    config.generations = 4;
    config.population = 24;
    let mut seen = Vec::new();
    let trained = train(&task, &config, |g| seen.push(g.validation)).unwrap();
    assert_eq!(seen.len(), trained.generations);
    assert!(
        trained.validation > trained.initial_validation + 10.0,
        "validation return {} from {} ({seen:?})",
        trained.validation,
        trained.initial_validation
    );
    // Reproducible for a seed.
    let again = train(&task, &config, |_| {}).unwrap();
    assert_eq!(again.model, trained.model);
}

#[test]
fn train_writes_a_sequential_safetensors_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("policy.safetensors");
    let run = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["train", "--env", "cartpole-v1", "--hidden", "8,8", "--generations", "2", "--population", "8"])
        .args(["--seed", "3", "--threads", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8(run.stdout).unwrap();
    let line = stdout.lines().last().unwrap();
    assert!(line.starts_with("mean return: ") && line.ends_with(" over 100 episodes"), "{line}");
    let model = load_mlp(&out, None).unwrap();
    assert_eq!(model.layout, "nn.Sequential");
    let shapes: Vec<(usize, usize, Activation)> =
        model.layers.iter().map(|l| (l.inputs, l.outputs, l.activation)).collect();
    assert_eq!(shapes, [(4, 8, Activation::Tanh), (8, 8, Activation::Tanh), (8, 2, Activation::Identity)]);
}

#[test]
fn a_short_lunarlander_run_improves_on_the_initial_population() {
    let task = Task::new(EnvId::LunarLanderV3).unwrap();
    let mut config = Config::new(vec![8], Activation::Tanh, 1);
    config.generations = 4;
    config.population = 16;
    config.episodes = 2;
    let mut seen = Vec::new();
    let trained = train(&task, &config, |g| seen.push(g.population_mean)).unwrap();
    assert_eq!(seen.len(), 4);
    assert!(seen[3] > seen[0] + 10.0, "population mean return by generation: {seen:?}");
    assert!(
        trained.validation > trained.initial_validation,
        "validation return {} from {}",
        trained.validation,
        trained.initial_validation
    );
    let shapes: Vec<(usize, usize)> = trained.model.layers.iter().map(|l| (l.inputs, l.outputs)).collect();
    assert_eq!(shapes, [(8, 8), (8, 4)]);
}

#[test]
fn train_fourrooms_writes_the_frontier_scorer() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scorer.safetensors");
    let run = Command::new(env!("CARGO_BIN_EXE_embex"))
        .args(["train", "--env", "fourrooms", "--gamma", "0.3", "--generations", "2", "--population", "8"])
        .args(["--episodes", "2", "--threads", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8(run.stdout).unwrap();
    let line = stdout.lines().last().unwrap();
    assert!(
        line.starts_with("mean coverage: ")
            && line.contains(" over 100 maps at gamma 0.3; nearest frontier "),
        "{line}"
    );
    let model = load_mlp(&out, None).unwrap();
    let shapes: Vec<(usize, usize, Activation)> =
        model.layers.iter().map(|l| (l.inputs, l.outputs, l.activation)).collect();
    assert_eq!(shapes, [(4, 8, Activation::Tanh), (8, 1, Activation::Identity)]);
}

#[test]
fn train_fourrooms_refuses_what_does_not_apply() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scorer.safetensors");
    for (extra, says) in [
        (&["--hidden", "16"][..], "--hidden, --activation and --target do not apply"),
        (&["--gamma", "1.5"][..], "clutter density 1.5 is not in [0, 1)"),
        (&["--population", "0"][..], "must be at least 1"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_embex"))
            .args(["train", "--env", "fourrooms"])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!run.status.success(), "{extra:?}");
        let stderr = String::from_utf8(run.stderr).unwrap();
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
        assert!(!out.exists(), "{extra:?} left a file");
    }
}
