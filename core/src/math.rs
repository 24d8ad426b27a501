//! The math backend: every transcendental function the core evaluates goes through here.
//!
//! The default backend is [`libm`], a pure-Rust port of musl's math library: results are the same
//! bits on the host and on a Cortex-M, which is what lets the firmware reproduce host records
//! exactly. The host never calls `std`'s `f32::tanh` (the C library), for that reason.
//!
//! `tanh` is the one exception: the exact Shapley values run it 64 times per pass through a
//! CartPole policy, 28,672 times per explained step, and libm's `tanhf` (through `expm1f`) costs
//! about 72 instructions on the Cortex-M4F. [`tanh`] is a rational function instead,
//! `x P(x^2) / Q(x^2)` for `|x| < 8` (`P` of degree 5, `Q` of degree 3, fitted by
//! `tools/fit_tanh.py`) and `+-1` from there on: additions, multiplications and one division, each
//! rounded to f32 (no fused multiply-add), so every target computes the same bits. Its error
//! against the true tanh, measured by that script over **every** f32 in `[0, 9]` (the function
//! is odd): at most **3.81e-7 absolute, 6.4 units in the last place** (libm's `tanhf` is within
//! about 1 ulp); never above 1 in magnitude. That is 2,600 times below the 1e-3 of the
//! attributions' accuracy contract and changes no test against the reference tools.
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
        // micromath's exp gives +inf for NaN; NaN stays NaN here, as the module promises.
        if x.is_nan() { x } else { micromath::F32Ext::exp(x) }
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
        tanh_rational(x)
    }
}

/// The rational tanh of the module doc (the default backend's [`tanh`]). NaN stays NaN.
#[inline]
pub fn tanh_rational(x: f32) -> f32 {
    // tools/fit_tanh.py: P(0) = Q(0) = 1.
    const P: [f32; 5] = [0.129_193_56, 0.002_920_863_5, 9.267_705_5e-6, -1.277_910_04e-8, 1.824_711_2e-11];
    const Q: [f32; 3] = [0.462_526_47, 0.023_763_677, 0.000_228_109_81];
    // +-1 with the sign of `v` (bit operations: one comparison for both bounds).
    let unit = |v: f32| f32::from_bits((v.to_bits() & 0x8000_0000) | 0x3f80_0000);
    if abs(x) >= 8.0 {
        return unit(x);
    }
    let x2 = x * x;
    let [p1, p2, p3, p4, p5] = P;
    let [q1, q2, q3] = Q;
    let p = (((p5 * x2 + p4) * x2 + p3) * x2 + p2) * x2 + p1;
    let p = p * x2 + 1.0;
    let q = ((q3 * x2 + q2) * x2 + q1) * x2 + 1.0;
    // Below 8 the quotient never exceeds 1 in magnitude (tools/fit_tanh.py checks every f32;
    // it first would at 8.07). NaN fails the comparison above and stays NaN.
    x * p / q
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

/// `e^x - 1`, accurate near 0 (always libm: ELU and SELU, off the exact Shapley hot path).
#[inline]
pub fn expm1(x: f32) -> f32 {
    libm::expm1f(x)
}

/// `ln(1 + x)`, accurate near 0 (always libm: softplus).
#[inline]
pub fn log1p(x: f32) -> f32 {
    libm::log1pf(x)
}

/// The error function (always libm: the exact GELU).
#[inline]
pub fn erf(x: f32) -> f32 {
    libm::erff(x)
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

/// `ln(1 + x)` in f64.
#[inline]
pub fn log1p_f64(x: f64) -> f64 {
    libm::log1p(x)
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
        assert!(exp(f32::NAN).is_nan());
    }

    /// The rational tanh's bound of the module doc, on every 61st f32 in `[0, 9]` (about 18
    /// million values; `tools/fit_tanh.py` measures all of them), against libm's f64 tanh; odd,
    /// NaN in NaN out, +-1 at and past the clamp and at infinity.
    #[test]
    fn rational_tanh_error_bound() {
        let (end, stride) = (9.0f32.to_bits(), if cfg!(miri) { 1_000_003 } else { 61 });
        let (mut worst_abs, mut worst_ulp) = (0f64, 0f64);
        for bits in (0..=end).step_by(stride).chain([end - 1, 0x3f80_0000]) {
            let x = f32::from_bits(bits);
            let (got, want) = (tanh_rational(x), libm::tanh(f64::from(x)));
            let err = (f64::from(got) - want).abs();
            let ulp = f64::from(f32::from_bits((want as f32).to_bits() + 1) - want as f32).abs();
            worst_abs = worst_abs.max(err);
            worst_ulp = worst_ulp.max(err / ulp);
            assert!(got.abs() <= 1.0);
            assert_eq!(tanh_rational(-x).to_bits(), (-got).to_bits(), "odd at {x}");
        }
        std::println!("rational tanh: max abs error {worst_abs:.3e}, {worst_ulp:.2} ulp");
        assert!(worst_abs <= 3.81e-7 && worst_ulp <= 6.4, "{worst_abs:e} {worst_ulp}");
        assert!(tanh_rational(f32::NAN).is_nan());
        for x in [8.0, 9.0, 20.0, f32::INFINITY] {
            assert_eq!((tanh_rational(x), tanh_rational(-x)), (1.0, -1.0));
        }
        assert_eq!(tanh_rational(0.0).to_bits(), 0);
        assert_eq!(tanh_rational(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh_rational(1e-30), 1e-30);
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
