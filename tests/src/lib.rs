//! Shared helpers of the conformance tests: reading the fixtures the reference tools wrote.

use std::path::{Path, PathBuf};

/// The repository's `fixtures/` folder.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("fixtures")
}

/// An attribution CSV in the CLI's format, as written by the reference tools or by embex.
#[derive(Debug, Clone, PartialEq)]
pub struct Expected {
    /// Feature names (columns after `prediction`).
    pub features: Vec<String>,
    /// `(row, output, base_value, prediction, phi)` per line.
    pub lines: Vec<(usize, usize, f64, f64, Vec<f64>)>,
}

/// Reads an attribution CSV (`row,output,base_value,prediction,<features>`).
pub fn read_attributions(path: &Path) -> Expected {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().expect("header").iter().map(str::to_string).collect();
    assert_eq!(&header[..4], ["row", "output", "base_value", "prediction"], "{}", path.display());
    let mut lines = Vec::new();
    for rec in r.records() {
        let rec = rec.expect("record");
        let num = |i: usize| rec[i].parse::<f64>().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let phi = (4..rec.len()).map(num).collect();
        lines.push((num(0) as usize, num(1) as usize, num(2), num(3), phi));
    }
    Expected { features: header[4..].to_vec(), lines }
}

/// Largest |attribution| over a file: the scale tolerances are relative to.
pub fn scale(e: &Expected) -> f64 {
    e.lines.iter().flat_map(|l| l.4.iter()).fold(0f64, |m, v| m.max(v.abs())).max(1e-12)
}

/// Asserts two attribution files agree: phi within `rel * scale(expected)`, base value and
/// prediction within `rel * max(1, |value|)`. Returns the largest phi error relative to scale.
pub fn assert_close(what: &str, expected: &Expected, got: &Expected, rel: f64) -> f64 {
    assert_eq!(expected.features, got.features, "{what}: feature names");
    assert_eq!(expected.lines.len(), got.lines.len(), "{what}: line count");
    let s = scale(expected);
    let mut worst = 0f64;
    for (e, g) in expected.lines.iter().zip(&got.lines) {
        assert_eq!((e.0, e.1), (g.0, g.1), "{what}: row/output order");
        for (name, a, b) in [("base_value", e.2, g.2), ("prediction", e.3, g.3)] {
            assert!(
                (a - b).abs() <= rel * a.abs().max(1.0),
                "{what}: row {} output {} {name}: expected {a}, got {b}",
                e.0,
                e.1
            );
        }
        for (i, (a, b)) in e.4.iter().zip(&g.4).enumerate() {
            let err = (a - b).abs() / s;
            worst = worst.max(err);
            assert!(
                err <= rel,
                "{what}: row {} output {} feature {}: expected {a}, got {b} (error {err:.2e} of scale {s:.3e})",
                e.0,
                e.1,
                expected.features[i]
            );
        }
    }
    worst
}

/// Our attribution rows in the same shape as a fixture file.
pub fn from_rows(features: &[String], rows: &[embex_io::table::AttributionRow]) -> Expected {
    Expected {
        features: features.to_vec(),
        lines: rows
            .iter()
            .map(|r| {
                (
                    r.row,
                    r.output,
                    f64::from(r.base_value),
                    f64::from(r.prediction),
                    r.phi.iter().map(|&v| f64::from(v)).collect(),
                )
            })
            .collect(),
    }
}

/// A JSON fixture file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One row of an `embex replay` / Gymnasium trace CSV with `N` observations; `action` and
/// `reward` are `None` in row 0.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow<const N: usize> {
    /// Step number (0 = the reset observation).
    pub step: usize,
    /// Action taken to reach this row.
    pub action: Option<usize>,
    /// Reward for that step.
    pub reward: Option<f64>,
    /// Gymnasium's `terminated`.
    pub terminated: bool,
    /// Gymnasium's `truncated`.
    pub truncated: bool,
    /// The observation.
    pub obs: [f32; N],
}

/// Parses a trace CSV (header `step,action,reward,terminated,truncated,obs_0,...`); `what`
/// names it in messages.
pub fn parse_trace<const N: usize>(what: &str, text: &str) -> Vec<TraceRow<N>> {
    let mut lines = text.lines();
    let obs: Vec<String> = (0..N).map(|i| format!("obs_{i}")).collect();
    let header = format!("step,action,reward,terminated,truncated,{}", obs.join(","));
    assert_eq!(lines.next(), Some(header.as_str()), "{what}: header");
    let flag = |s: &str| match s {
        "0" => false,
        "1" => true,
        _ => panic!("{what}: flag '{s}'"),
    };
    lines
        .map(|line| {
            let c: Vec<&str> = line.split(',').collect();
            assert_eq!(c.len(), 5 + N, "{what}: {line}");
            TraceRow {
                step: c[0].parse().unwrap(),
                action: (!c[1].is_empty()).then(|| c[1].parse().unwrap()),
                reward: (!c[2].is_empty()).then(|| c[2].parse().unwrap()),
                terminated: flag(c[3]),
                truncated: flag(c[4]),
                // Gymnasium's cells are float32 values widened to float64 and printed with repr:
                // parsing as f32 recovers the exact float32.
                obs: std::array::from_fn(|i| c[5 + i].parse::<f32>().unwrap()),
            }
        })
        .collect()
}

/// Cases per property test: `EMBEX_PROPTEST_CASES` when set (a long run sets 10000), else
/// `default`.
pub fn proptest_cases(default: u32) -> u32 {
    std::env::var("EMBEX_PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// Each activation in f64, written from PyTorch's definitions (not embex-core's code).
pub fn act64(act: embex_core::mlp::Activation, v: f64) -> f64 {
    use embex_core::mlp::Activation;
    let elu = |alpha: f64| if v > 0.0 { v } else { alpha * v.exp_m1() };
    let erf = |x: f64| libm::erf(x);
    match act {
        Activation::Identity => v,
        Activation::Relu => v.max(0.0),
        Activation::Tanh => v.tanh(),
        Activation::Sigmoid => 1.0 / (1.0 + (-v).exp()),
        Activation::HardTanh => v.clamp(-1.0, 1.0),
        Activation::LeakyRelu { slope } => {
            if v > 0.0 {
                v
            } else {
                f64::from(slope) * v
            }
        }
        Activation::Elu { alpha } => elu(f64::from(alpha)),
        Activation::Selu => 1.050_700_987_355_480_5 * elu(1.673_263_242_354_377_3),
        Activation::Silu => v / (1.0 + (-v).exp()),
        Activation::Gelu => 0.5 * v * (1.0 + erf(v / std::f64::consts::SQRT_2)),
        Activation::GeluTanh => {
            0.5 * v * (1.0 + ((2.0 / std::f64::consts::PI).sqrt() * (v + 0.044715 * v.powi(3))).tanh())
        }
        Activation::Softplus { beta, threshold } => {
            let (b, t) = (f64::from(beta), f64::from(threshold));
            if b * v > t { v } else { (b * v).exp().ln_1p() / b }
        }
    }
}
