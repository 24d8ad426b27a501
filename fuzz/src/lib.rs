//! What every fuzz target does with a model its parser accepted: run the core on it, so a
//! model that passed validation but still panics inference or attribution is a crash too.

use embex_core::mlp::Mlp;
use embex_core::shap::{Attribution, deep};
use embex_core::trees::Ensemble;
use embex_core::trees::shap::TreeShap;

/// Forward pass and DeepSHAP against a one-row background of zeros, on an input of ones.
pub fn exercise_mlp(mlp: &Mlp<'_>) {
    let (n_in, n_out) = (mlp.inputs(), mlp.outputs());
    // Keep each run fast: huge (but valid) networks are checked, not run.
    if mlp.parameters() > 1 << 16 {
        return;
    }
    let x = vec![1.0f32; n_in];
    let mut out = vec![0.0f32; n_out];
    let mut scratch = vec![0.0f32; mlp.max_width() * 2 + mlp.trace_len()];
    let _ = mlp.forward(&x, &mut out, &mut scratch);
    let background = vec![0.0f32; n_in];
    let mut traces = vec![0.0f32; mlp.trace_len()];
    let Ok(refs) = deep::References::build(mlp, &background, &mut traces) else { return };
    let (mut phi, mut base, mut pred) = (vec![0.0; n_in * n_out], vec![0.0; n_out], vec![0.0; n_out]);
    let Ok(mut attr) = Attribution::new(n_out, n_in, &mut phi, &mut base, &mut pred) else { return };
    let mut scratch = vec![0.0f32; deep::scratch_len(mlp)];
    deep::deep_shap(mlp, &refs, &x, &mut attr, &mut scratch).expect("valid buffers");
}

/// Prediction and path-dependent TreeSHAP on a few inputs (zeros, NaN = missing, large values).
pub fn exercise_trees(model: &Ensemble<'_>) {
    if model.nodes() > 1 << 14 {
        return;
    }
    let (f, g) = (model.features(), model.groups());
    static SHAP: std::sync::OnceLock<TreeShap> = std::sync::OnceLock::new();
    let shap = SHAP.get_or_init(TreeShap::new);
    for v in [0.0f32, f32::NAN, 1e30, -3.5, 7.0] {
        let x = vec![v; f];
        let mut out = vec![0.0f32; g];
        model.predict(&x, &mut out).expect("valid buffers");
        let (mut phi, mut base, mut pred) = (vec![0.0; f * g], vec![0.0; g], vec![0.0; g]);
        let mut attr = Attribution::new(g, f, &mut phi, &mut base, &mut pred).expect("sizes");
        shap.explain(model, &x, &mut attr).expect("valid buffers");
    }
}
