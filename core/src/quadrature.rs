//! Gauss-Legendre quadrature nodes and weights, computed on the device (no tables).
//!
//! An `n`-point rule integrates polynomials of degree `2n - 1` exactly. Integrated gradients use
//! it on `[0, 1]` (as captum's default `gausslegendre` method does).
//!
//! Nodes are found by Newton's method on the Legendre polynomial `P_n` in f64 from Tricomi's
//! initial guess; they agree with numpy's `leggauss` to about 1e-15.
//!
//! ```
//! use embex_core::quadrature::gauss_legendre_unit;
//! // A 3-point rule integrates x^5 on [0, 1] exactly: 1/6.
//! let sum: f64 = (0..3).map(|i| { let (x, w) = gauss_legendre_unit(3, i); w * x.powi(5) }).sum();
//! assert!((sum - 1.0 / 6.0).abs() < 1e-14);
//! ```

/// Most points a rule may have here.
pub const MAX_POINTS: usize = 4096;

/// Node `i` (`0..n`, descending) and weight of the `n`-point rule on `[-1, 1]`.
/// Returns `(0, 0)` for `n == 0` or `i >= n`.
pub fn gauss_legendre(n: usize, i: usize) -> (f64, f64) {
    if n == 0 || i >= n {
        return (0.0, 0.0);
    }
    let nf = n as f64;
    let mut x = crate::math::cos_f64(core::f64::consts::PI * (i as f64 + 0.75) / (nf + 0.5));
    let mut dp = 0.0;
    for _ in 0..100 {
        let (p, d) = legendre(n, x);
        dp = d;
        let step = p / d;
        x -= step;
        if step.abs() <= 1e-16 {
            break;
        }
    }
    // The derivative at the converged node gives the weight.
    let (_, d) = legendre(n, x);
    if d.is_finite() && d != 0.0 {
        dp = d;
    }
    (x, 2.0 / ((1.0 - x * x) * dp * dp))
}

/// The same rule mapped to `[0, 1]`: node `(1 + x) / 2`, weight `w / 2`.
pub fn gauss_legendre_unit(n: usize, i: usize) -> (f64, f64) {
    let (x, w) = gauss_legendre(n, i);
    (0.5 * (1.0 + x), 0.5 * w)
}

/// `(P_n(x), P_n'(x))` by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0f64, x);
    for k in 2..=n {
        let kf = k as f64;
        let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
        p0 = p1;
        p1 = p2;
    }
    let p = if n == 0 { 1.0 } else { p1 };
    let prev = if n == 0 { 0.0 } else { p0 };
    (p, n as f64 * (x * p - prev) / (x * x - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    #[test]
    fn weights_sum_to_interval_length_and_integrate_polynomials() {
        for n in [1, 2, 5, 16, 50, 64, 200] {
            let w: f64 = (0..n).map(|i| gauss_legendre(n, i).1).sum();
            assert!((w - 2.0).abs() < 1e-12, "n={n}: {w}");
            // Exact for degree 2n-1: integral of x^(2n-2) over [-1,1] = 2/(2n-1).
            let d = 2 * n as i32 - 2;
            let s: f64 = (0..n)
                .map(|i| {
                    let (x, w) = gauss_legendre(n, i);
                    w * x.powi(d)
                })
                .sum();
            assert!((s - 2.0 / (d as f64 + 1.0)).abs() < 1e-10, "n={n}: {s}");
        }
    }

    #[test]
    fn nodes_are_distinct_and_descending() {
        let n = 50;
        let xs: Vec<f64> = (0..n).map(|i| gauss_legendre(n, i).0).collect();
        assert!(xs.windows(2).all(|p| p[0] > p[1]));
        assert!(xs.iter().all(|x| x.abs() < 1.0));
    }
}
