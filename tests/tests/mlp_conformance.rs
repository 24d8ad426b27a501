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
    let load = || -> embex_io::Result<MlpJob> {
        let model = mlp::load(&dir.join("model.safetensors"), None)?;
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
    random_tanh_f64_deepshap: "random_tanh_f64", Deepshap, "deepshap.csv";
    random_tanh_f16_deepshap: "random_tanh_f16", Deepshap, "deepshap.csv";
    random_tanh_bf16_deepshap: "random_tanh_bf16", Deepshap, "deepshap.csv";
}
