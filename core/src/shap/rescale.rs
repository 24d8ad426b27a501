//! DeepLIFT's rescale rule, which both DeepSHAP paths need: [`super::deep`] (the panels, and
//! the dispatch to the shared pattern) and [`super::shared`]. It lives here, below both, so
//! that `shared` does not import `deep`, which imports it.
//!
//! For an activation `f`, input `z` and reference `z_r`, a unit's multiplier is
//! `m = (f(z) - f(z_r)) / (z - z_r)`, or the derivative at `z_r` where `|z - z_r|` is below
//! [`RESCALE_EPSILON`] (as shap does).

use crate::mlp::Activation;

/// Below this `|z - z_ref|` a unit uses its derivative (shap's threshold).
pub const RESCALE_EPSILON: f32 = 1e-6;

/// DeepLIFT's rescale multipliers of one layer for one reference, written to `m`.
///
/// Both the ratio and the derivative are computed for every unit and one is selected, with
/// the activation chosen outside the loop, so the loop compiles to vector code.
#[inline(always)]
pub(super) fn rescale(act: Activation, m: &mut [f32], z: &[f32], a: &[f32], zr: &[f32], ar: &[f32]) {
    #[inline(always)]
    fn each(
        m: &mut [f32],
        z: &[f32],
        a: &[f32],
        zr: &[f32],
        ar: &[f32],
        derivative: impl Fn(f32, f32) -> f32,
    ) {
        for (mu, (((&z, &a), &zr), &ar)) in m.iter_mut().zip(z.iter().zip(a).zip(zr).zip(ar)) {
            let dz = z - zr;
            let ratio = (a - ar) / dz;
            let slope = derivative(zr, ar);
            *mu = if crate::math::abs(dz) < RESCALE_EPSILON { slope } else { ratio };
        }
    }
    match act {
        Activation::Identity => m.fill(1.0),
        Activation::Relu => each(m, z, a, zr, ar, |zr, _| if zr > 0.0 { 1.0 } else { 0.0 }),
        Activation::Tanh => each(m, z, a, zr, ar, |_, ar| 1.0 - ar * ar),
        Activation::Sigmoid => each(m, z, a, zr, ar, |_, ar| ar * (1.0 - ar)),
        Activation::HardTanh => each(m, z, a, zr, ar, |zr, _| crate::mlp::hardtanh_slope(zr)),
        #[cfg(feature = "more-activations")]
        Activation::LeakyRelu { slope } => each(m, z, a, zr, ar, |zr, _| if zr > 0.0 { 1.0 } else { slope }),
        // The smooth ones: their derivatives need the input (and exp), taken at the reference.
        #[cfg(feature = "more-activations")]
        other => each(m, z, a, zr, ar, |zr, ar| other.derivative(zr, ar)),
    }
}
