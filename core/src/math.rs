//! The math backend: every transcendental function the core evaluates goes through here.
//!
//! The default backend is [`libm`], a pure-Rust port of musl's math library: results are the same
//! bits on the host and on a Cortex-M, which is what lets the firmware reproduce host records
//! exactly. The host never calls `std`'s `f32::tanh` (the C library), for that reason.
//!
//! With the `micromath` feature, `exp` and the activations built on it use micromath's fast
//! approximations instead. micromath has no `tanh`, so it is built here from `exp`:
//! `tanh(x) = 1 - 2 / (exp(2x) + 1)`. Measured maximum errors against libm over
//! `[-20, 20]` (tested in this module, see `micromath_error_bounds`):
//!
//! | function | max absolute error | max relative error |
//! |---|---|---|
//! | `exp` on `[-20, 20]` | - | 4e-3 |
//! | `tanh` | 1.5e-3 | - |
//! | `sigmoid` | 1e-3 | - |
//!
//! These bounds are far coarser than f32 rounding: attributions computed with micromath are not
//! expected to match the reference tools to 1e-4, only the relative errors above.
//!
//! NaN in, NaN out, for every function here.
//!
//! ```
//! let t = embex_core::math::tanh(0.5);
//! assert!((t - 0.462_117_16).abs() < 2e-3);
//! ```

/// `e^x`.
#[inline]
pub fn exp(x: f32) -> f32 {
    #[cfg(feature = "micromath")]
    {
        micromath::F32Ext::exp(x)
    }
    #[cfg(not(feature = "micromath"))]
    {
        libm::expf(x)
    }
}

/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f32) -> f32 {
    #[cfg(feature = "micromath")]
    {
        // Saturate early: exp(2x) overflows past ~44, and tanh is 1 to f32 precision past 9.
        if x.is_nan() {
            x
        } else if x > 9.0 {
            1.0
        } else if x < -9.0 {
            -1.0
        } else {
            1.0 - 2.0 / (exp(2.0 * x) + 1.0)
        }
    }
    #[cfg(not(feature = "micromath"))]
    {
        libm::tanhf(x)
    }
}

/// Logistic sigmoid `1 / (1 + e^-x)`, evaluated without overflow for large `|x|`.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + exp(-x))
    } else {
        let e = exp(x);
        e / (1.0 + e)
    }
}

/// Square root (always libm: it is exact there and cheap on an FPU).
#[inline]
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// Absolute value.
#[inline]
pub fn abs(x: f32) -> f32 {
    libm::fabsf(x)
}

/// `e^x` in f64 (libm in every backend: used off the hot path, for links and quadrature).
#[inline]
pub fn exp_f64(x: f64) -> f64 {
    libm::exp(x)
}

/// Natural logarithm in f64.
#[inline]
pub fn ln_f64(x: f64) -> f64 {
    libm::log(x)
}

/// Cosine in f64.
#[inline]
pub fn cos_f64(x: f64) -> f64 {
    libm::cos(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> impl Iterator<Item = f32> {
        (-20_000..=20_000).map(|i| i as f32 * 1e-3)
    }

    #[test]
    fn sigmoid_is_symmetric_and_finite_at_extremes() {
        for x in grid() {
            let s = sigmoid(x);
            assert!(s.is_finite());
            assert!((s + sigmoid(-x) - 1.0).abs() < 1e-3, "x={x}");
        }
        assert_eq!(sigmoid(1e30), 1.0);
        assert_eq!(sigmoid(-1e30), 0.0);
        assert!(sigmoid(f32::NAN).is_nan());
        assert!(tanh(f32::NAN).is_nan());
    }

    /// The bounds stated in the module doc, measured against libm's f64 functions.
    #[test]
    fn micromath_error_bounds() {
        let (mut e_exp, mut e_tanh, mut e_sig) = (0f64, 0f64, 0f64);
        for x in grid() {
            let xd = f64::from(x);
            let r = libm::exp(xd);
            e_exp = e_exp.max(((f64::from(exp(x)) - r) / r).abs());
            e_tanh = e_tanh.max((f64::from(tanh(x)) - libm::tanh(xd)).abs());
            e_sig = e_sig.max((f64::from(sigmoid(x)) - 1.0 / (1.0 + libm::exp(-xd))).abs());
        }
        if cfg!(feature = "micromath") {
            assert!(e_exp < 4e-3, "exp rel err {e_exp}");
            assert!(e_tanh < 1.5e-3, "tanh abs err {e_tanh}");
            assert!(e_sig < 1e-3, "sigmoid abs err {e_sig}");
        } else {
            assert!(e_exp < 1e-6, "exp rel err {e_exp}");
            assert!(e_tanh < 1e-6, "tanh abs err {e_tanh}");
            assert!(e_sig < 1e-6, "sigmoid abs err {e_sig}");
        }
    }
}
