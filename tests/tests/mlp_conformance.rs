//! embex's MLP attributions against the reference tools, on the fixtures `tools/mlp_fixtures.py`
//! made: shap.DeepExplainer (DeepSHAP), captum IntegratedGradients (Gauss-Legendre, 50 steps,
//! baseline = background mean), torch autograd (gradients) and shap's exact explainer with an
//! independent masker (exact interventional Shapley). Tolerance: 1e-4 of the case's largest
//! |attribution|; base values and predictions within 1e-4 (relative above 1).

use embex_io::explain::{MlpJob, MlpMethod};
use embex_io::{mlp, table::Table};
use embex_tests::{assert_close, fixtures, from_rows, read_attributions};

fn check(case: &str, method: MlpMethod, file: &str) {
    let dir = fixtures().join("mlp").join(case);
    // Policies trained behind VecNormalize (tools/vecnorm_fixtures.py) ship its statistics; the
    // references explain the deployed function of the raw observation.
    let norm = dir.join("vec_normalize.pkl");
    let load = || -> embex_io::Result<MlpJob> {
        let model =
            mlp::load_with(&dir.join("model.safetensors"), None, norm.exists().then_some(norm.as_path()))?;
        let background = Table::read(&dir.join("background.csv"))?;
        let data = Table::read(&dir.join("inputs.csv"))?;
        MlpJob::new(model, background, data, None, method, 50)
    };
    let job = load().unwrap_or_else(|e| panic!("{case}: {e}"));
    let rows = job.run().unwrap_or_else(|e| panic!("{case}: {e}"));
    let expected = read_attributions(&dir.join(file));
    let got = from_rows(&job.data.names, &rows);
    let worst = assert_close(&format!("{case}/{file}"), &expected, &got, 1e-4);
    eprintln!("{case}/{file}: worst error {worst:.2e} of the largest |attribution|");
}

macro_rules! conformance {
    ($($name:ident: $case:literal, $method:ident, $file:literal;)*) => {
        $(#[test] fn $name() { check($case, MlpMethod::$method, $file); })*
    };
}

conformance! {
    cartpole_ppo_deepshap: "cartpole_ppo", Deepshap, "deepshap.csv";
    cartpole_ppo_ig: "cartpole_ppo", Ig, "ig.csv";
    cartpole_ppo_grad: "cartpole_ppo", Grad, "grad.csv";
    cartpole_ppo_exact: "cartpole_ppo", Exact, "exact.csv";
    cartpole_ppo_small_deepshap: "cartpole_ppo_small", Deepshap, "deepshap.csv";
    cartpole_ppo_small_ig: "cartpole_ppo_small", Ig, "ig.csv";
    cartpole_ppo_small_grad: "cartpole_ppo_small", Grad, "grad.csv";
    cartpole_ppo_small_exact: "cartpole_ppo_small", Exact, "exact.csv";
    lunarlander_dqn_deepshap: "lunarlander_dqn", Deepshap, "deepshap.csv";
    lunarlander_dqn_ig: "lunarlander_dqn", Ig, "ig.csv";
    lunarlander_dqn_grad: "lunarlander_dqn", Grad, "grad.csv";
    lunarlander_dqn_exact: "lunarlander_dqn", Exact, "exact.csv";
    // The well-trained Q-network (150 rows; its exact.csv is left to the benchmarks: exact
    // Shapley of 150 rows over 200 references takes minutes in a test build, and the network
    // shape's exact path is covered by lunarlander_dqn_exact).
    lunarlander_dqn_trained_deepshap: "lunarlander_dqn_trained", Deepshap, "deepshap.csv";
    lunarlander_dqn_trained_ig: "lunarlander_dqn_trained", Ig, "ig.csv";
    lunarlander_dqn_trained_grad: "lunarlander_dqn_trained", Grad, "grad.csv";
    random_relu_deepshap: "random_relu", Deepshap, "deepshap.csv";
    random_relu_ig: "random_relu", Ig, "ig.csv";
    random_relu_grad: "random_relu", Grad, "grad.csv";
    random_relu_exact: "random_relu", Exact, "exact.csv";
    random_relu_deep_deepshap: "random_relu_deep", Deepshap, "deepshap.csv";
    random_relu_deep_ig: "random_relu_deep", Ig, "ig.csv";
    random_relu_deep_grad: "random_relu_deep", Grad, "grad.csv";
    random_tanh_deepshap: "random_tanh", Deepshap, "deepshap.csv";
    random_tanh_ig: "random_tanh", Ig, "ig.csv";
    random_tanh_grad: "random_tanh", Grad, "grad.csv";
    random_tanh_exact: "random_tanh", Exact, "exact.csv";
    random_sigmoid_deepshap: "random_sigmoid", Deepshap, "deepshap.csv";
    random_sigmoid_ig: "random_sigmoid", Ig, "ig.csv";
    random_sigmoid_grad: "random_sigmoid", Grad, "grad.csv";
    random_sigmoid_exact: "random_sigmoid", Exact, "exact.csv";
    random_identity_deepshap: "random_identity", Deepshap, "deepshap.csv";
    random_identity_ig: "random_identity", Ig, "ig.csv";
    random_identity_grad: "random_identity", Grad, "grad.csv";
    random_identity_exact: "random_identity", Exact, "exact.csv";
    // LeakyReLU, ELU, SELU, SiLU, GELU (both forms), Softplus, Hardtanh and BatchNorm1d
    // (folded), tools/mlp_fixtures.py's MORE_CASES and random_batchnorm.
    random_leaky_relu_deepshap: "random_leaky_relu", Deepshap, "deepshap.csv";
    random_leaky_relu_ig: "random_leaky_relu", Ig, "ig.csv";
    random_leaky_relu_grad: "random_leaky_relu", Grad, "grad.csv";
    random_leaky_relu_exact: "random_leaky_relu", Exact, "exact.csv";
    random_elu_deepshap: "random_elu", Deepshap, "deepshap.csv";
    random_elu_ig: "random_elu", Ig, "ig.csv";
    random_elu_grad: "random_elu", Grad, "grad.csv";
    random_elu_exact: "random_elu", Exact, "exact.csv";
    random_selu_deepshap: "random_selu", Deepshap, "deepshap.csv";
    random_selu_ig: "random_selu", Ig, "ig.csv";
    random_selu_grad: "random_selu", Grad, "grad.csv";
    random_selu_exact: "random_selu", Exact, "exact.csv";
    random_silu_deepshap: "random_silu", Deepshap, "deepshap.csv";
    random_silu_ig: "random_silu", Ig, "ig.csv";
    random_silu_grad: "random_silu", Grad, "grad.csv";
    random_silu_exact: "random_silu", Exact, "exact.csv";
    random_gelu_deepshap: "random_gelu", Deepshap, "deepshap.csv";
    random_gelu_ig: "random_gelu", Ig, "ig.csv";
    random_gelu_grad: "random_gelu", Grad, "grad.csv";
    random_gelu_exact: "random_gelu", Exact, "exact.csv";
    random_gelu_tanh_deepshap: "random_gelu_tanh", Deepshap, "deepshap.csv";
    random_gelu_tanh_ig: "random_gelu_tanh", Ig, "ig.csv";
    random_gelu_tanh_grad: "random_gelu_tanh", Grad, "grad.csv";
    random_gelu_tanh_exact: "random_gelu_tanh", Exact, "exact.csv";
    random_softplus_deepshap: "random_softplus", Deepshap, "deepshap.csv";
    random_softplus_ig: "random_softplus", Ig, "ig.csv";
    random_softplus_grad: "random_softplus", Grad, "grad.csv";
    random_softplus_exact: "random_softplus", Exact, "exact.csv";
    random_hardtanh_deepshap: "random_hardtanh", Deepshap, "deepshap.csv";
    random_hardtanh_ig: "random_hardtanh", Ig, "ig.csv";
    random_hardtanh_grad: "random_hardtanh", Grad, "grad.csv";
    random_hardtanh_exact: "random_hardtanh", Exact, "exact.csv";
    random_batchnorm_deepshap: "random_batchnorm", Deepshap, "deepshap.csv";
    random_batchnorm_ig: "random_batchnorm", Ig, "ig.csv";
    random_batchnorm_grad: "random_batchnorm", Grad, "grad.csv";
    random_batchnorm_exact: "random_batchnorm", Exact, "exact.csv";
    random_tanh_f64_deepshap: "random_tanh_f64", Deepshap, "deepshap.csv";
    random_tanh_f16_deepshap: "random_tanh_f16", Deepshap, "deepshap.csv";
    random_tanh_bf16_deepshap: "random_tanh_bf16", Deepshap, "deepshap.csv";
    vecnorm_deepshap: "sb3_ppo_cartpole_vecnorm", Deepshap, "deepshap.csv";
    vecnorm_ig: "sb3_ppo_cartpole_vecnorm", Ig, "ig.csv";
    vecnorm_grad: "sb3_ppo_cartpole_vecnorm", Grad, "grad.csv";
    vecnorm_exact: "sb3_ppo_cartpole_vecnorm", Exact, "exact.csv";
    vecnorm_clip2_deepshap: "sb3_ppo_cartpole_vecnorm_clip2", Deepshap, "deepshap.csv";
    vecnorm_clip2_ig: "sb3_ppo_cartpole_vecnorm_clip2", Ig, "ig.csv";
    vecnorm_clip2_grad: "sb3_ppo_cartpole_vecnorm_clip2", Grad, "grad.csv";
    vecnorm_clip2_exact: "sb3_ppo_cartpole_vecnorm_clip2", Exact, "exact.csv";
}

/// A policy trained behind VecNormalize, with its statistics folded in, predicts the logits of
/// the deployed function (torch's float32 Sequential of the fixture script, which agrees with
/// SB3's own `normalize_obs` + actor to the `sequential_vs_sb3_logits_max_abs_diff` in its
/// meta.json) within 1e-6 relative.
#[test]
fn vecnorm_predictions_are_the_deployed_logits() {
    for case in ["sb3_ppo_cartpole_vecnorm", "sb3_ppo_cartpole_vecnorm_clip2"] {
        let dir = fixtures().join("mlp").join(case);
        let model =
            mlp::load_with(&dir.join("model.safetensors"), None, Some(&dir.join("vec_normalize.pkl")))
                .unwrap();
        let net = model.view().unwrap();
        let data = Table::read(&dir.join("inputs.csv")).unwrap();
        let expected = read_attributions(&dir.join("deepshap.csv"));
        let mut out = vec![0.0; net.outputs()];
        let mut scratch = vec![0.0; net.trace_len()];
        let mut worst = 0f64;
        for line in &expected.lines {
            net.forward(data.row(line.0), &mut out, &mut scratch).unwrap();
            let (want, got) = (line.3, f64::from(out[line.1]));
            let err = (got - want).abs() / want.abs().max(1.0);
            worst = worst.max(err);
            assert!(err <= 1e-6, "{case}: row {} output {}: {got} vs {want}", line.0, line.1);
        }
        eprintln!("{case}: worst prediction error {worst:.2e} (relative)");
    }
}

/// The same policies read from the `model.zip` SB3 saved: with the same VecNormalize file
/// folded in, the network equals the safetensors export's bit for bit.
#[test]
fn vecnorm_zip_equals_safetensors_export() {
    for case in ["sb3_ppo_cartpole_vecnorm", "sb3_ppo_cartpole_vecnorm_clip2"] {
        let dir = fixtures().join("mlp").join(case);
        let norm = dir.join("vec_normalize.pkl");
        let st = mlp::load_with(&dir.join("model.safetensors"), None, Some(&norm)).unwrap();
        let zip = mlp::load_with(&dir.join("model.zip"), None, Some(&norm)).unwrap();
        assert_eq!(zip.layers, st.layers, "{case}");
    }
}
