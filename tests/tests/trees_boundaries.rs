//! Split decisions at every threshold, against the libraries, on models trained on float64 data
//! (fixtures by `tools/boundary_fixtures.py`: rows at each split's threshold, one f64 step either
//! side of it, the training values next to it, and the f32 values next to it; categorical splits
//! at every category, c + 0.5, -0.5, -1, a category beyond every set and NaN; and the `sk_hgb_*`
//! HistGradientBoosting cases by `tools/hgb_fixtures.py`, at a selection of thresholds).
//!
//! For every row and every tree the leaf embex reaches must be the leaf the library reports
//! (LightGBM and XGBoost `pred_leaf`, scikit-learn `apply`, HistGradientBoosting's own
//! `TreePredictor` on leaves numbered by node id); attributions within 1e-4 of the
//! case's largest |attribution| of `pred_contrib` / `pred_contribs` / `shap.TreeExplainer`;
//! margins and probabilities within 1e-6 relative. The rounding rules themselves are property
//! tests at the end.

use embex_core::trees::{LIGHTGBM_ZERO, Source, f32_threshold};
use embex_io::explain::{TreeAlgorithm, TreeJob};
use embex_io::table::Table;
use embex_io::trees::grid::InputGrid;
use embex_io::trees::{self, TreeModel};
use embex_tests::{assert_close, fixtures, read_attributions};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

const PHI_TOL: f64 = 1e-4;
const PRED_TOL: f64 = 1e-6;

fn case_dir(case: &str) -> PathBuf {
    fixtures().join("trees").join(case)
}

fn model_path(dir: &Path) -> PathBuf {
    ["model.json", "model.txt"].iter().map(|f| dir.join(f)).find(|p| p.exists()).expect("model file")
}

fn read_rows(path: &Path) -> Vec<Vec<f64>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    r.records().map(|rec| rec.unwrap().iter().map(|v| v.parse().unwrap()).collect()).collect()
}

/// Rows whose leaf differs from the library's in some tree, with the first difference.
fn leaf_mismatches(model: &TreeModel, data: &Table, leaves: &[Vec<f64>]) -> Vec<(usize, usize, u32, u32)> {
    let m = model.view().unwrap();
    assert_eq!(leaves.len(), data.rows(), "leaves.csv rows");
    let mut out = vec![0u32; m.trees()];
    let mut bad = Vec::new();
    for (r, want) in leaves.iter().enumerate() {
        assert_eq!(want.len(), m.trees() + 1, "leaves.csv columns");
        m.apply(data.row(r), &mut out).unwrap();
        if let Some(t) = (0..m.trees()).find(|&t| model.file_node[out[t] as usize] != want[t + 1] as u32) {
            bad.push((r, t, model.file_node[out[t] as usize], want[t + 1] as u32));
        }
    }
    bad
}

fn check_predictions(case: &str, model: &TreeModel, data: &Table) {
    let m = model.view().unwrap();
    let g = m.groups();
    let want = read_rows(&case_dir(case).join("predictions.csv"));
    let (mut margin, mut prob) = (vec![0.0; g], vec![0.0; g]);
    for w in &want {
        let (r, j) = (w[0] as usize, w[1] as usize);
        m.predict_margin(data.row(r), &mut margin).unwrap();
        prob.copy_from_slice(&margin);
        m.apply_link(&mut prob);
        for (name, a, b) in
            [("margin", w[2], f64::from(margin[j])), ("probability", w[3], f64::from(prob[j]))]
        {
            assert!(
                (a - b).abs() <= PRED_TOL * a.abs().max(1.0),
                "{case}: row {r} output {j} {name}: library {a}, embex {b}"
            );
        }
    }
}

fn check_attributions(case: &str, model: TreeModel, data: Table) {
    let job = TreeJob::new(model, data, None, TreeAlgorithm::Fast).unwrap();
    let got = embex_tests::from_rows(&job.data.names, &job.run().unwrap());
    let worst = assert_close(case, &read_attributions(&case_dir(case).join("expected.csv")), &got, PHI_TOL);
    eprintln!("{case}: worst phi error {worst:.2e} of scale");
}

fn check_case(case: &str) {
    let dir = case_dir(case);
    let model = trees::load(&model_path(&dir), None).unwrap();
    let (data, _) = trees::load_data(&model, &dir.join("data.csv")).unwrap();
    let leaves = read_rows(&dir.join("leaves.csv"));
    let bad = leaf_mismatches(&model, &data, &leaves);
    assert!(
        bad.is_empty(),
        "{case}: {} rows reach another leaf than the library's; first (row, tree, embex, library): {:?}",
        bad.len(),
        bad[0]
    );
    // Nothing to warn about: every value is separable.
    let mut again = Table::read(&dir.join("data.csv")).unwrap();
    assert!(InputGrid::new(&model).apply(&mut again).is_empty(), "{case}: unexpected warning");
    check_predictions(case, &model, &data);
    check_attributions(case, model, data);
}

macro_rules! cases {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                check_case(stringify!($name));
            }
        )*
    };
}

cases!(
    boundary_lgb_cancer,
    boundary_lgb_diabetes,
    boundary_lgb_wine,
    boundary_lgb_counts,
    boundary_lgb_zero,
    boundary_xgb_cancer,
    boundary_xgb_counts,
    boundary_xgb_wine,
    boundary_sk_rf_cancer,
    boundary_sk_gbc_counts,
    // HistGradientBoosting (tools/hgb_fixtures.py; leaves from sklearn's own TreePredictor).
    sk_hgb_binary_missing,
    sk_hgb_multiclass,
    sk_hgb_regression_missing,
);

/// HistGradientBoosting compares f64 input: on its fixtures the nearest f32 of the inputs sends
/// rows to other leaves than scikit-learn's, so the grid (keyed on
/// `Source::compares_f64_input`) is what makes them exact.
#[test]
fn hgb_rows_need_the_float64_grid() {
    for case in ["sk_hgb_binary_missing", "sk_hgb_multiclass", "sk_hgb_regression_missing"] {
        let dir = case_dir(case);
        let model = trees::load(&model_path(&dir), None).unwrap();
        assert_eq!(model.source, Source::SklearnHist, "{case}");
        let nearest = Table::read(&dir.join("data.csv")).unwrap();
        let leaves = read_rows(&dir.join("leaves.csv"));
        let bad = leaf_mismatches(&model, &nearest, &leaves);
        assert!(bad.len() >= 5, "{case}: only {} rows differ under nearest rounding", bad.len());
    }
}

/// The fixtures hold what they claim: LightGBM thresholds one f64 step above a training value
/// (the case that rounding to nearest gets wrong), and rows at exactly those values.
#[test]
fn fixtures_put_training_values_at_thresholds() {
    let dir = case_dir("boundary_lgb_cancer");
    let model = trees::load(&model_path(&dir), None).unwrap();
    let data = Table::read(&dir.join("data.csv")).unwrap();
    let mut at_rounding_trap = 0;
    for (node, &t) in model.file_threshold.iter().enumerate() {
        if t.is_nan() {
            continue;
        }
        let j = model.feature[node] as usize;
        // A training value v just below t (t = next_up(v) or a few steps), whose nearest f32 is above t.
        let trapped = (0..data.rows()).any(|r| {
            let v = data.exact[r * data.width() + j];
            v < t && t - v <= 4.0 * f64::EPSILON * t.abs() && f64::from(v as f32) > t
        });
        at_rounding_trap += usize::from(trapped);
    }
    assert!(at_rounding_trap >= 10, "only {at_rounding_trap} thresholds with a trapped training value");
    // The plain nearest cast would send those rows the wrong way: the grid is what fixes them.
    let leaves = read_rows(&dir.join("leaves.csv"));
    assert!(
        !leaf_mismatches(&model, &data, &leaves).is_empty(),
        "nearest rounding would be right everywhere"
    );
}

/// A feature whose values differ below f32 resolution (seconds around 1.7e9, f32 steps of 128):
/// the rows no f32 can route as LightGBM's f64 comparison does are exactly those warned about,
/// and every other row reaches LightGBM's leaves.
#[test]
fn unresolvable_values_are_reported_not_hidden() {
    let dir = case_dir("boundary_lgb_timestamps");
    let model = trees::load(&model_path(&dir), None).unwrap();
    let mut data = Table::read(&dir.join("data.csv")).unwrap();
    let grid = InputGrid::new(&model);
    let flagged: Vec<usize> = (0..data.rows())
        .filter(|&r| (0..data.width()).any(|j| !grid.snap(j, data.exact[r * data.width() + j]).exact))
        .collect();
    let warnings = grid.apply(&mut data);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(data.names[warnings[0].feature], "timestamp");
    assert_eq!(warnings[0].rows, flagged.len());
    let line = warnings[0].message(&data);
    assert!(
        line.contains("feature 'timestamp'") && line.contains("data.csv") && !line.contains('\n'),
        "{line}"
    );
    let leaves = read_rows(&dir.join("leaves.csv"));
    let bad = leaf_mismatches(&model, &data, &leaves);
    assert!(!bad.is_empty(), "no row differs: the case does not exercise f32 resolution");
    for (r, ..) in &bad {
        assert!(flagged.contains(r), "row {r} differs from LightGBM without a warning");
    }
}

// ---------------------------------------------------------------- the rounding rules

/// f64 thresholds near f32 values and at random, as LightGBM and scikit-learn write them.
fn threshold() -> impl Strategy<Value = f64> {
    prop_oneof![
        (any::<f32>().prop_filter("finite", |v| v.is_finite()), -3i64..=3).prop_map(|(v, k)| (0..k
            .unsigned_abs())
            .fold(f64::from(v), |t, _| if k > 0 { t.next_up() } else { t.next_down() })),
        (-1e6f64..1e6),
        (-3e38f64..3e38),
        // LightGBM's zero bin (`+-kZeroThreshold`), its neighbours, signed zeros, subnormals.
        prop::sample::select(zero_band()),
    ]
}

/// Values at and around LightGBM's `kZeroThreshold` (the f32 `1e-35`).
fn zero_band() -> Vec<f64> {
    let z = f64::from(LIGHTGBM_ZERO);
    vec![
        0.0,
        -0.0,
        z,
        -z,
        z.next_up(),
        (-z).next_down(),
        z.next_down(),
        1e-36,
        -1e-36,
        5e-324,
        -5e-324,
        1e-40,
    ]
}

/// LightGBM's decision at a numeric split of missing type `None`: its predictor reads every
/// `|x| <= kZeroThreshold` as 0.0, then compares `x <= t` in f64.
fn lightgbm_goes_left(x: f64, t: f64) -> bool {
    let x = if x.abs() <= f64::from(LIGHTGBM_ZERO) { 0.0 } else { x };
    x <= t
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(embex_tests::proptest_cases(2000)))]

    /// LightGBM and scikit-learn: every f32 input decides `x <= t32` as `f64(x) <= t` does, for
    /// the f32 values around the threshold.
    #[test]
    fn rounded_down_threshold_decides_every_f32_input(t in threshold(), steps in -4i32..=4) {
        for source in [Source::Lightgbm, Source::Sklearn] {
            let Some(t32) = f32_threshold(source, t) else { continue };
            let mut x = (t as f32).clamp(-f32::MAX, f32::MAX);
            for _ in 0..steps.unsigned_abs() {
                x = if steps > 0 { x.next_up() } else { x.next_down() };
            }
            prop_assert_eq!(x <= t32, f64::from(x) <= t, "t={} x={} t32={}", t, x, t32);
        }
    }

    /// XGBoost writes each f32 threshold as a decimal; reading it back through f64 recovers it.
    #[test]
    fn xgboost_decimal_threshold_is_recovered(bits in any::<u32>()) {
        let v = f32::from_bits(bits);
        prop_assume!(v.is_finite());
        let t: f64 = format!("{v}").parse().unwrap();
        prop_assert_eq!(f32_threshold(Source::Xgboost, t).map(f32::to_bits), Some(v.to_bits()));
    }

    /// The LightGBM input grid: a value it reports as exact is sent by the core's split (on its
    /// f32) where LightGBM sends the f64 value, at every threshold; one it reports as not exact
    /// lies between two thresholds with the same f32.
    #[test]
    fn grid_agrees_with_float64_or_says_why(mut ts in prop::collection::vec(threshold(), 1..8), x in threshold()) {
        // Thresholds close together, as on a feature of large values.
        let base = ts[0];
        for t in ts.iter_mut().skip(1) {
            if t.abs() > 1e3 { *t = base + (*t % 64.0); }
        }
        let model = one_feature_lightgbm(&ts);
        let grid = InputGrid::new(&model);
        let s = grid.snap(0, x);
        let cuts: Vec<(f64, f32)> = ts.iter().filter_map(|&t| Some((t, f32_threshold(Source::Lightgbm, t)?))).collect();
        if s.exact {
            let m = model.view().unwrap();
            for (tree, &t) in ts.iter().enumerate() {
                let root = m.parts().tree_start[tree] as usize;
                prop_assert_eq!(m.goes_left(root, &[s.value]), lightgbm_goes_left(x, t), "x={} t={} v={}", x, t, s.value);
            }
        } else {
            let below = cuts.iter().filter(|c| c.0 < x).map(|c| c.1).fold(f32::NEG_INFINITY, f32::max);
            let above = cuts.iter().filter(|c| c.0 >= x).map(|c| c.1).fold(f32::INFINITY, f32::min);
            // No f32 the core reads in the cell: two thresholds with the same f32, or a cell
            // inside LightGBM's zero band without 0.0 (thresholds in the band, which the core
            // reads as 0.0).
            let in_band = |r: f32| (-LIGHTGBM_ZERO..=LIGHTGBM_ZERO).contains(&r);
            let band_cell = in_band(below.next_up()) && in_band(above) && !(below < 0.0 && above >= 0.0);
            prop_assert!(below >= above || band_cell, "x={} reported, but {} < {}", x, below, above);
        }
    }
}

/// A one-feature LightGBM model with a chain of splits at `thresholds` (one tree each).
fn one_feature_lightgbm(thresholds: &[f64]) -> TreeModel {
    let mut text = String::from(
        "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\nlabel_index=0\nmax_feature_idx=0\nobjective=regression\nfeature_names=x\n\n",
    );
    for (i, t) in thresholds.iter().enumerate() {
        text += &format!(
            "Tree={i}\nnum_leaves=2\nnum_cat=0\nsplit_feature=0\nsplit_gain=1\nthreshold={t:?}\ndecision_type=2\nleft_child=-1\nright_child=-2\nleaf_value=-1 1\nleaf_weight=1 1\nleaf_count=1 1\ninternal_value=0\ninternal_weight=2\ninternal_count=2\nis_linear=0\nshrinkage=1\n\n\n"
        );
    }
    text += "end of trees\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.txt");
    std::fs::write(&path, text).unwrap();
    trees::load(&path, None).unwrap()
}

/// Thresholds are read to the nearest f64 of their decimal form (a JSON parser one step off
/// moves a scikit-learn threshold across a training value: the `boundary_sk_rf_cancer` case).
#[test]
fn json_thresholds_read_to_the_exact_f64() {
    let dir = case_dir("boundary_sk_rf_cancer");
    let model = trees::load(&model_path(&dir), None).unwrap();
    let json: serde_json::Value = embex_tests::read_json(&model_path(&dir));
    let text = std::fs::read_to_string(model_path(&dir)).unwrap();
    let mut want: Vec<u64> = Vec::new();
    for tree in json["trees"].as_array().unwrap() {
        for (t, l) in
            tree["threshold"].as_array().unwrap().iter().zip(tree["children_left"].as_array().unwrap())
        {
            if l.as_i64() != Some(-1) {
                // The decimal as written, parsed by the standard library (correctly rounded).
                let s = t.to_string();
                assert!(text.contains(&s), "{s}");
                want.push(s.parse::<f64>().unwrap().to_bits());
            }
        }
    }
    let mut got: Vec<u64> =
        model.file_threshold.iter().filter(|t| !t.is_nan()).map(|t| t.to_bits()).collect();
    want.sort_unstable();
    got.sort_unstable();
    assert_eq!(want, got);
}
