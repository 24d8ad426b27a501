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
pub fn from_rows(features: &[String], rows: &[embex_host_sim::table::AttributionRow]) -> Expected {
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
