//! embex's ONNX reader against the reference tools, on the fixtures `tools/onnx_fixtures.py`
//! made with `torch.onnx.export`: DeepSHAP attributions against `shap.DeepExplainer` on the
//! exported torch module (within 1e-4 of the case's largest |attribution|), predictions
//! against onnxruntime on the `.onnx` file and the float64 forward pass (within 1e-6 relative,
//! absolute below 1, unless onnxruntime's own float32 error is larger: see [`predictions`];
//! with a final Softmax the logits and the probabilities), and the network read from ONNX equal, bit for
//! bit, to the one read from the same weights in safetensors.

use embex_io::explain::{MlpJob, MlpMethod};
use embex_io::mlp::{self, MlpModel};
use embex_io::table::Table;
use embex_tests::{assert_close, fixtures, from_rows, read_attributions};
use std::path::PathBuf;

/// Prediction tolerance relative to max(1, |value|).
const PRED_TOL: f64 = 1e-6;
/// Where onnxruntime's own float32 error exceeds [`PRED_TOL`], the tolerance is this many times it.
const F32_SLACK: f64 = 4.0;

/// A case: its folder under fixtures/onnx, the folder its CSVs come from, its safetensors twin.
struct Case {
    dir: PathBuf,
    data: PathBuf,
    safetensors: PathBuf,
}

fn case(name: &str) -> Case {
    let dir = fixtures().join("onnx").join(name);
    // The trained policies reuse fixtures/mlp/<case>'s CSVs and weights (named in meta.json).
    let twin = fixtures().join("mlp").join(name);
    let data = if twin.join("inputs.csv").exists() { twin } else { dir.clone() };
    let safetensors = data.join("model.safetensors");
    Case { dir, data, safetensors }
}

fn load(c: &Case) -> MlpModel {
    let path = c.dir.join("model.onnx");
    mlp::load(&path, None).unwrap_or_else(|e| panic!("{e}"))
}

fn deepshap(name: &str) {
    let c = case(name);
    let model = load(&c);
    let run = || -> embex_io::Result<_> {
        let background = Table::read(&c.data.join("background.csv"))?;
        let data = Table::read(&c.data.join("inputs.csv"))?;
        let job = MlpJob::new(model, background, data, None, MlpMethod::Deepshap, 50)?;
        let rows = job.run()?;
        Ok(from_rows(&job.data.names, &rows))
    };
    let got = run().unwrap_or_else(|e| panic!("{name}: {e}"));
    let expected = read_attributions(&c.dir.join("deepshap.csv"));
    let worst = assert_close(&format!("onnx/{name}/deepshap.csv"), &expected, &got, 1e-4);
    eprintln!("onnx/{name}: DeepSHAP worst error {worst:.2e} of the largest |attribution|");
}

/// The network in float64 on the float32 parameters: the exact value both float32 forward
/// passes (embex's and onnxruntime's) approximate.
fn forward_f64(model: &MlpModel, x: &[f32]) -> Vec<f64> {
    let mut h: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    for l in &model.layers {
        h = (0..l.outputs)
            .map(|o| {
                let row = &l.weights[o * l.inputs..(o + 1) * l.inputs];
                let z =
                    f64::from(l.bias[o]) + row.iter().zip(&h).map(|(&w, &v)| f64::from(w) * v).sum::<f64>();
                embex_tests::act64(l.activation, z)
            })
            .collect();
    }
    h
}

fn softmax(z: &[f64]) -> Vec<f64> {
    let max = z.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
    let sum: f64 = z.iter().map(|&v| (v - max).exp()).sum();
    z.iter().map(|&v| (v - max).exp() / sum).collect()
}

/// embex's float32 forward pass against onnxruntime's, both also against the float64 pass.
/// Tolerance: [`PRED_TOL`] relative, widened to [`F32_SLACK`] times onnxruntime's own worst
/// error (its distance from the float64 pass, relative) over the case where float32 rounding
/// alone is larger than [`PRED_TOL`] (the LunarLander Q-network: 128-64-32 units, outputs
/// made of sums that cancel).
fn predictions(name: &str) {
    let c = case(name);
    let model = load(&c);
    let mlp = model.view().unwrap();
    let data = Table::read(&c.data.join("inputs.csv")).unwrap();
    let mut r = csv::Reader::from_path(c.dir.join("predictions.csv")).unwrap();
    let with_probs = r.headers().unwrap().iter().any(|h| h == "probability");
    let expected: Vec<Vec<f64>> =
        r.records().map(|rec| rec.unwrap().iter().map(|v| v.parse::<f64>().unwrap()).collect()).collect();
    assert_eq!(expected.len(), data.rows() * mlp.outputs(), "{name}: prediction count");
    let (mut out, mut scratch) = (vec![0.0f32; mlp.outputs()], vec![0.0f32; mlp.trace_len()]);
    // (what, row, output, onnxruntime, embex, float64)
    let mut checks = Vec::new();
    for row in 0..data.rows() {
        mlp.forward(data.row(row), &mut out, &mut scratch).unwrap();
        let ours: Vec<f64> = out.iter().map(|&v| f64::from(v)).collect();
        let exact = forward_f64(&model, data.row(row));
        let (our_probs, exact_probs) = (softmax(&ours), softmax(&exact));
        for o in 0..mlp.outputs() {
            let line = &expected[row * mlp.outputs() + o];
            assert_eq!((line[0] as usize, line[1] as usize), (row, o), "{name}: row/output order");
            checks.push(("prediction", row, o, line[2], ours[o], exact[o]));
            if with_probs {
                checks.push(("probability", row, o, line[3], our_probs[o], exact_probs[o]));
            }
        }
    }
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1.0);
    let ort_own = checks.iter().fold(0f64, |m, c| m.max(rel(c.5, c.3)));
    let tol = PRED_TOL.max(F32_SLACK * ort_own);
    let (mut worst_ort, mut worst_exact) = (0f64, 0f64);
    for (what, row, o, ort, ours, exact) in checks {
        let (err, err_exact) = (rel(ort, ours), rel(exact, ours));
        (worst_ort, worst_exact) = (worst_ort.max(err), worst_exact.max(err_exact));
        assert!(
            err <= tol,
            "{name}: row {row} output {o} {what}: onnxruntime {ort}, embex {ours} (tolerance {tol:.1e})"
        );
        assert!(
            err_exact <= tol,
            "{name}: row {row} output {o} {what}: float64 {exact}, embex {ours} (tolerance {tol:.1e})"
        );
    }
    eprintln!(
        "onnx/{name}: predictions vs onnxruntime {worst_ort:.2e}, vs float64 {worst_exact:.2e}; onnxruntime vs float64 {ort_own:.2e}; tolerance {tol:.1e} (relative, absolute below 1)"
    );
}

fn same_as_safetensors(name: &str) {
    let c = case(name);
    let onnx = load(&c);
    let st = mlp::load(&c.safetensors, None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(onnx.layers.len(), st.layers.len(), "{name}: layer count");
    for (i, (a, b)) in onnx.layers.iter().zip(&st.layers).enumerate() {
        assert_eq!(
            (a.inputs, a.outputs, a.activation),
            (b.inputs, b.outputs, b.activation),
            "{name}: layer {i}"
        );
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.weights), bits(&b.weights), "{name}: layer {i} weights");
        assert_eq!(bits(&a.bias), bits(&b.bias), "{name}: layer {i} bias");
    }
}

macro_rules! onnx_cases {
    ($($case:ident),* $(,)?) => {
        mod deepshap { $(#[test] fn $case() { super::deepshap(stringify!($case)); })* }
        mod predictions { $(#[test] fn $case() { super::predictions(stringify!($case)); })* }
        mod same_as_safetensors { $(#[test] fn $case() { super::same_as_safetensors(stringify!($case)); })* }
    };
}

onnx_cases!(cartpole_ppo, lunarlander_dqn, softmax_sigmoid, flatten_relu, gemm_attrs);

/// Networks with a different activation after each hidden layer (LeakyReLU, SiLU as Sigmoid
/// then Mul, GELU, Clip to [-1, 1]; ELU, SELU, GELU tanh, Softplus as dynamo's
/// Softplus-Greater-Where; the TorchScript exporter's single Softplus): no safetensors twin, a
/// state dict names one hidden activation.
mod mixed {
    macro_rules! mixed_cases {
        ($($case:ident),* $(,)?) => {
            mod deepshap { $(#[test] fn $case() { super::super::deepshap(stringify!($case)); })* }
            mod predictions { $(#[test] fn $case() { super::super::predictions(stringify!($case)); })* }
        };
    }
    mixed_cases!(mixed_leaky_silu_gelu_hardtanh, mixed_elu_selu_gelu_tanh_softplus, mixed_torchscript);
}

#[test]
fn softmax_is_dropped_and_said() {
    let model = load(&case("softmax_sigmoid"));
    assert!(model.layout.contains("logits"), "{}", model.layout);
    assert_eq!(model.outputs(), 5);
}
