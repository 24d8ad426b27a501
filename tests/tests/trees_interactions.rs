//! embex's TreeSHAP interaction values against the libraries' own, on the fixtures written by
//! `tools/interaction_fixtures.py` (XGBoost's `pred_interactions`, checked there against shap;
//! `shap.TreeExplainer.shap_interaction_values` for LightGBM and scikit-learn models), and
//! against embex's own SHAP values: every matrix row sums to the feature's SHAP value.

use embex_io::explain::{TreeAlgorithm, TreeJob};
use embex_io::trees;
use embex_tests::fixtures;
use std::path::PathBuf;

/// Tolerance relative to the case's largest |interaction| (the SHAP values' contract).
const TOL: f64 = 1e-4;

fn case_dir(case: &str) -> PathBuf {
    fixtures().join("trees").join(case)
}

/// One line of the table: row, output, feature name, values.
type Line = (usize, usize, String, Vec<f64>);

/// The feature columns and lines of a `row,output,feature,<features>` table.
fn read_table(path: &std::path::Path) -> (Vec<String>, Vec<Line>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let names: Vec<String> = r.headers().unwrap().iter().skip(3).map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            let num = |i: usize| rec[i].parse::<usize>().unwrap();
            let values = rec.iter().skip(3).map(|v| v.parse::<f64>().unwrap()).collect();
            (num(0), num(1), rec[2].to_string(), values)
        })
        .collect();
    (names, rows)
}

fn check(case: &str) {
    let dir = case_dir(case);
    let model_path = ["model.json", "model.txt"].iter().map(|f| dir.join(f)).find(|p| p.exists()).unwrap();
    let model = trees::load(&model_path, None).unwrap();
    let (data, _) = trees::load_data(&model, &dir.join("data.csv")).unwrap();
    let job = TreeJob::new(model, data, None, TreeAlgorithm::Fast).unwrap();
    let m = job.model.view().unwrap();
    let got = job.interactions_in(&m, &job.data, 0..job.data.rows()).unwrap();
    let (names, expected) = read_table(&dir.join("interactions.csv"));
    assert_eq!(names, job.data.names, "{case}: columns");
    assert_eq!(got.len(), expected.len(), "{case}: lines");
    let scale = expected.iter().flat_map(|e| e.3.iter()).fold(1.0f64, |a, v| a.max(v.abs()));
    let mut worst = 0.0f64;
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!((g.row, g.output, names[g.feature].as_str()), (e.0, e.1, e.2.as_str()), "{case}");
        for (a, b) in g.values.iter().zip(&e.3) {
            worst = worst.max((f64::from(*a) - b).abs() / scale);
        }
    }
    assert!(worst <= TOL, "{case}: worst interaction error {worst:.2e} (relative)");
    // Rows sum to embex's SHAP values of the same rows.
    let phi = job.run().unwrap();
    let f = names.len();
    for (k, line) in got.iter().enumerate() {
        let a = &phi[k / f];
        assert_eq!((a.row, a.output), (line.row, line.output));
        let sum: f64 = line.values.iter().map(|&v| f64::from(v)).sum();
        let want = f64::from(a.phi[line.feature]);
        assert!(
            (sum - want).abs() <= 1e-5 * scale,
            "{case}: row {} feature {}: {sum} vs {want}",
            line.row,
            line.feature
        );
    }
    eprintln!("{case}: worst interaction error {worst:.2e} (relative to the largest)");
}

macro_rules! cases {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                check(stringify!($name));
            }
        )*
    };
}

cases!(
    xgb_binary_missing,
    xgb_multiclass,
    xgb_regression_deep,
    xgb_categorical,
    xgb_forest,
    lgb_binary_missing,
    lgb_categorical,
    sk_rf_iris,
    sk_gbc_binary,
    sk_decision_tree,
);
