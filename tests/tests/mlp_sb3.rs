//! stable-baselines3 `model.zip` files read directly, against SB3 itself: the fixtures
//! `tools/sb3_fixtures.py` made hold a trained model per algorithm, the explained output as SB3
//! computes it (logits, Q-values, the Gaussian mean, or the deterministic action in the
//! environment's units) and shap.DeepExplainer's attributions of a torch module computing
//! exactly that output. Tolerances: predictions 1e-6 relative (absolute below 1), attributions
//! and base values 1e-4 of the case's largest |attribution|.

use embex_io::explain::{MlpJob, MlpMethod};
use embex_io::{mlp, table::Table};
use embex_tests::{assert_close, fixtures, from_rows, read_attributions};

/// Prediction tolerance relative to max(1, |v|).
const PRED_TOL: f64 = 1e-6;

fn check(case: &str, layout: &str, inputs: usize, outputs: usize) {
    let dir = fixtures().join("sb3").join(case);
    let load = || -> embex_io::Result<MlpJob> {
        let model = mlp::load(&dir.join("model.zip"), None)?;
        let background = Table::read(&dir.join("background.csv"))?;
        let data = Table::read(&dir.join("inputs.csv"))?;
        MlpJob::new(model, background, data, None, MlpMethod::Deepshap, 50)
    };
    let job = load().unwrap_or_else(|e| panic!("{case}: {e}"));
    assert_eq!(job.model.layout, layout, "{case}");
    assert_eq!((job.model.inputs(), job.model.outputs()), (inputs, outputs), "{case}");
    let rows = job.run().unwrap_or_else(|e| panic!("{case}: {e}"));
    let expected = read_attributions(&dir.join("deepshap.csv"));
    let got = from_rows(&job.data.names, &rows);
    let mut worst_pred = 0f64;
    for (e, g) in expected.lines.iter().zip(&got.lines) {
        let err = (e.3 - g.3).abs() / e.3.abs().max(1.0);
        worst_pred = worst_pred.max(err);
        assert!(err <= PRED_TOL, "{case}: row {} output {}: SB3 {} embex {} ({err:.2e})", e.0, e.1, e.3, g.3);
    }
    let worst = assert_close(&format!("{case}/deepshap.csv"), &expected, &got, 1e-4);
    eprintln!(
        "{case}: worst prediction error {worst_pred:.2e}, worst attribution error {worst:.2e} of the largest"
    );
}

#[test]
fn ppo_cartpole_logits() {
    check("ppo_cartpole", "stable-baselines3 PPO", 4, 2);
}

#[test]
fn a2c_cartpole_logits() {
    check("a2c_cartpole", "stable-baselines3 A2C", 4, 2);
}

#[test]
fn dqn_cartpole_q_values() {
    check("dqn_cartpole", "stable-baselines3 DQN", 4, 2);
}

#[test]
fn sac_pendulum_action() {
    check("sac_pendulum", "stable-baselines3 SAC (deterministic action, rescaled to the action space)", 3, 1);
}

#[test]
fn td3_pendulum_action() {
    check("td3_pendulum", "stable-baselines3 TD3 (deterministic action, rescaled to the action space)", 3, 1);
}

#[test]
fn ppo_pendulum_gaussian_mean() {
    check("ppo_pendulum", "stable-baselines3 PPO (Gaussian mean)", 3, 1);
}

/// The same PPO recipe as `fixtures/mlp/cartpole_ppo` (tools/mlp_fixtures.py, exported to
/// safetensors): when training reproduced bit for bit, the zip's layers equal the export's.
#[test]
fn ppo_cartpole_zip_equals_safetensors_export() {
    let zip = mlp::load(&fixtures().join("sb3/ppo_cartpole/model.zip"), None).unwrap();
    let st = mlp::load(&fixtures().join("mlp/cartpole_ppo/model.safetensors"), None).unwrap();
    assert_eq!(zip.layers.len(), st.layers.len());
    for (a, b) in zip.layers.iter().zip(&st.layers) {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!((a.inputs, a.outputs, a.activation), (b.inputs, b.outputs, b.activation), "{}", a.name);
        assert_eq!(bits(&a.weights), bits(&b.weights), "{}", a.name);
        assert_eq!(bits(&a.bias), bits(&b.bias), "{}", a.name);
    }
}
