//! The input grid: the f32 each f64 input becomes, so that the f32 split decisions of the core
//! (and the device) equal the training library's for the numbers the user has.
//!
//! XGBoost and scikit-learn's trees and forests cast their input to f32 themselves (nearest
//! rounding), so the grid does the same and the core's thresholds
//! ([`embex_core::trees::f32_threshold`]) make every decision exact. LightGBM and scikit-learn's
//! HistGradientBoosting compare f64 input with f64 thresholds
//! ([`Source::compares_f64_input`]): a value one f64 step above a threshold goes right, while its
//! nearest f32 may equal the rounded threshold and go left. For those the grid therefore picks, per feature, an f32 on the same side of every threshold of
//! that feature as the f64 value: with the feature's thresholds `t_1 < ... < t_n` and their f32
//! forms `s_i` (rounded down), a value with `t_k < x <= t_(k+1)` needs `s_k < x32 <= s_(k+1)`;
//! the grid takes the nearest f32 of `x` and moves it into that interval if it fell outside.
//! The interval is empty only when `s_k == s_(k+1)`, two thresholds that f32 cannot tell apart
//! with `x` between them (values that differ below f32 resolution, such as large timestamps):
//! such a cell keeps its nearest f32 and is reported ([`Unresolved`]), never silently changed.
//!
//! LightGBM's input rule (every `|x| <= kZeroThreshold`, the f32 `1e-35`, reads as 0.0 before
//! any split, whatever the missing type: its predictor keeps only the inputs above it) and its
//! categorical splits (truncation toward zero; `x <= -1` and `x >= 2^31` go right) are followed
//! the same way: a value in that band becomes 0.0, a value just outside it stays outside.

use super::TreeModel;
use crate::table::Table;
use embex_core::trees::{LIGHTGBM_ZERO, Source, flags};
use std::path::Path;

/// How the values of one feature become f32.
#[derive(Debug, Clone, PartialEq)]
enum Feature {
    /// The nearest f32, as the library itself rounds (XGBoost, scikit-learn trees, unused
    /// features).
    Nearest,
    /// Numeric splits of a library that compares in f64: every threshold of the feature (f64,
    /// ascending, distinct) with its f32 form, whether `|x| <= 1e-35` reads as 0.0 (LightGBM's
    /// input rule), and whether a LightGBM `Zero`-type split reads the feature (there 0.0 is
    /// missing).
    Float64 { cuts: Vec<(f64, f32)>, zero_band: bool, zero_missing: bool },
    /// LightGBM categorical splits: the category is the value truncated toward zero; `bits` is
    /// one past the largest category any of the feature's bitsets can hold.
    LightgbmCategory { bits: u64 },
}

/// The f32 value of one input, and whether it decides every split as the library's does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapped {
    /// The value for the core.
    pub value: f32,
    /// `false`: no f32 falls on the same side of every threshold as the f64 input.
    pub exact: bool,
}

/// Cells of one feature that no f32 can route as the library routes the f64 value.
#[derive(Debug, Clone, PartialEq)]
pub struct Unresolved {
    /// The library whose comparisons are meant (`LightGBM`, `HistGradientBoosting`).
    pub library: &'static str,
    /// The feature (column) index.
    pub feature: usize,
    /// How many rows.
    pub rows: usize,
    /// The first such row (0-based in the file, header not counted) and its value.
    pub first: (usize, f64),
    /// The two thresholds of the feature that f32 cannot separate around that value.
    pub between: (f64, f64),
}

/// Per-feature rules for turning f64 inputs into f32 for one model.
#[derive(Debug, Clone, PartialEq)]
pub struct InputGrid {
    /// The features with splits that need more than nearest rounding, in order of first use.
    features: Vec<Feature>,
    /// Per declared feature, 1 + its index into `features`, or 0 for nearest rounding; empty when
    /// every feature rounds to nearest (4 bytes per feature: no more than one row of
    /// attributions, where a `Feature` each would cost ten times that for a wide model).
    slot: Vec<u32>,
    /// The library's name for messages.
    library: &'static str,
}

impl InputGrid {
    /// The grid of `model`: nearest rounding for XGBoost and scikit-learn's trees and forests;
    /// for LightGBM and HistGradientBoosting, the thresholds per feature from the file's f64
    /// values.
    pub fn new(model: &TreeModel) -> InputGrid {
        let mut features = Vec::new();
        let library = match model.source {
            Source::SklearnHist => "HistGradientBoosting",
            Source::Lightgbm => "LightGBM",
            Source::Xgboost => "XGBoost",
            Source::Sklearn => "scikit-learn",
        };
        if !model.source.compares_f64_input() {
            return InputGrid { features, slot: Vec::new(), library };
        }
        let mut slot = vec![0u32; model.features];
        let mut cat_index = 0;
        for node in 0..model.feature.len() {
            if model.right.get(node).is_none_or(|&r| r == 0) {
                continue;
            }
            let fl = model.flags.get(node).copied().unwrap_or(0);
            let Some(s) = model.feature.get(node).and_then(|&f| slot.get_mut(f as usize)) else {
                continue;
            };
            if *s == 0 {
                features.push(Feature::Nearest);
                *s = features.len() as u32; // at most one per split node
            }
            let Some(entry) = features.get_mut(*s as usize - 1) else { continue };
            if fl & flags::CATEGORICAL != 0 {
                let words = match (model.cat_bounds.get(cat_index), model.cat_bounds.get(cat_index + 1)) {
                    (Some(&lo), Some(&hi)) => u64::from(hi.saturating_sub(lo)),
                    _ => 0,
                };
                cat_index += 1;
                let bits = words * 32;
                match entry {
                    Feature::LightgbmCategory { bits: b } => *b = (*b).max(bits),
                    _ => *entry = Feature::LightgbmCategory { bits },
                }
                continue;
            }
            let (Some(&t64), Some(&t32)) = (model.file_threshold.get(node), model.value.get(node)) else {
                continue;
            };
            if !matches!(entry, Feature::Float64 { .. }) {
                let zero_band = model.source == Source::Lightgbm;
                *entry = Feature::Float64 { cuts: Vec::new(), zero_band, zero_missing: false };
            }
            if let Feature::Float64 { cuts, zero_missing, .. } = entry {
                cuts.push((t64, t32));
                *zero_missing |= fl & flags::MISSING_ZERO != 0;
            }
        }
        for f in &mut features {
            if let Feature::Float64 { cuts, .. } = f {
                cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
                cuts.dedup_by(|a, b| a.0 == b.0);
            }
        }
        InputGrid { features, slot, library }
    }

    /// The rule of feature `feature`; `None` for nearest rounding.
    fn rule(&self, feature: usize) -> Option<&Feature> {
        let i = *self.slot.get(feature)?;
        self.features.get((i as usize).checked_sub(1)?)
    }

    /// The f32 for value `x` of feature `feature` (NaN stays NaN).
    pub fn snap(&self, feature: usize, x: f64) -> Snapped {
        let nearest = Snapped { value: x as f32, exact: true };
        if x.is_nan() {
            return nearest;
        }
        match self.rule(feature) {
            None | Some(Feature::Nearest) => nearest,
            Some(Feature::Float64 { cuts, zero_band, zero_missing }) => {
                snap_numeric(cuts, *zero_band, *zero_missing, x)
            }
            Some(Feature::LightgbmCategory { bits }) => snap_category(*bits, x),
        }
    }

    /// Replaces `table.values` by the grid's f32 of each cell of `table.exact`, and reports the
    /// cells no f32 can route as the library does, one entry per feature, in feature order.
    /// Rows are the file's (a chunk's rows count from its `first_row`); the grid is per value,
    /// so applying it chunk by chunk gives the values of the whole table, and the chunks'
    /// reports, [`Unresolved::merge`]d, its report.
    pub fn apply(&self, table: &mut Table) -> Vec<Unresolved> {
        let width = table.width();
        let first_row = table.first_row;
        let mut unresolved: Vec<Option<Unresolved>> = vec![None; width];
        for (i, (&x, v)) in table.exact.iter().zip(table.values.iter_mut()).enumerate() {
            let (row, feature) = (first_row + i / width.max(1), i % width.max(1));
            let s = self.snap(feature, x);
            *v = s.value;
            if !s.exact {
                match &mut unresolved[feature] {
                    Some(u) => u.rows += 1,
                    slot => {
                        let between = self.bracket(feature, x);
                        let library = self.library;
                        *slot = Some(Unresolved { library, feature, rows: 1, first: (row, x), between });
                    }
                }
            }
        }
        unresolved.into_iter().flatten().collect()
    }

    /// The thresholds around `x` of an f64-compared numeric feature (for messages).
    fn bracket(&self, feature: usize, x: f64) -> (f64, f64) {
        match self.rule(feature) {
            Some(Feature::Float64 { cuts, .. }) => {
                let k = cuts.partition_point(|c| c.0 < x);
                let lo = k.checked_sub(1).and_then(|i| cuts.get(i)).map_or(f64::NEG_INFINITY, |c| c.0);
                (lo, cuts.get(k).map_or(f64::INFINITY, |c| c.0))
            }
            _ => (f64::NAN, f64::NAN),
        }
    }
}

impl Unresolved {
    /// Adds the report of a later chunk, `more`, to the reports so far, `into` (both one entry
    /// per feature in feature order, as [`InputGrid::apply`] gives them): counts add up, the
    /// first row stays the earliest. The result is the report of the chunks read as one table.
    pub fn merge(into: &mut Vec<Unresolved>, more: Vec<Unresolved>) {
        for u in more {
            match into.binary_search_by_key(&u.feature, |v| v.feature) {
                Ok(i) => into[i].rows += u.rows,
                Err(i) => into.insert(i, u),
            }
        }
    }

    /// The one-line warning for `table` (names the file, the feature, the rows).
    pub fn message(&self, table: &Table) -> String {
        self.message_in(&table.path, &table.names)
    }

    /// The one-line warning for the file `path` with columns `names` (as [`Unresolved::message`]
    /// for a table read from it, or any of its chunks).
    pub fn message_in(&self, path: &Path, names: &[String]) -> String {
        self.render(path, names, format!("line {}", self.first.0 + 2))
    }

    /// The same warning for a table made in memory ([`Table::from_values`]): the first row is
    /// given by its 0-based index, not a file line.
    pub fn message_for_rows(&self, table: &Table) -> String {
        self.render(&table.path, &table.names, format!("row {}", self.first.0))
    }

    fn render(&self, path: &Path, names: &[String], first: String) -> String {
        let name = names.get(self.feature).map_or("?", String::as_str);
        let lib = self.library;
        if self.between.0.is_nan() {
            return format!(
                "warning: {}: feature '{name}': {} row(s) hold categories too large for float32 to keep (first: {first}, {}); their branches may differ from LightGBM's",
                path.display(),
                self.rows,
                self.first.1
            );
        }
        format!(
            "warning: {}: feature '{name}': {} row(s) hold values that float32 cannot place on the same side of every {lib} threshold as float64 does (first: {first}, {} between thresholds {} and {}, which round to the same float32); their branches, predictions and attributions may differ from {lib}'s, on the device too",
            path.display(),
            self.rows,
            self.first.1,
            self.between.0,
            self.between.1
        )
    }
}

/// Numeric feature compared in f64: an f32 that the core reads (LightGBM: a value in the zero
/// band as 0.0) strictly above the f32 forms of the thresholds below `x` and at most those of
/// the thresholds at or above it; with `zero_missing`, not 0.0 unless LightGBM reads `x` as 0.0.
fn snap_numeric(cuts: &[(f64, f32)], zero_band: bool, zero_missing: bool, x: f64) -> Snapped {
    let zero = f64::from(LIGHTGBM_ZERO);
    if zero_band && (-zero..=zero).contains(&x) {
        // LightGBM reads it as 0.0 (and so does the core).
        return Snapped { value: 0.0, exact: true };
    }
    let k = cuts.partition_point(|c| c.0 < x);
    let lo = k.checked_sub(1).and_then(|i| cuts.get(i)).map(|c| c.1); // read(x32) must be > lo
    let hi = cuts.get(k).map(|c| c.1); // read(x32) must be <= hi
    let fits =
        |r: f32| lo.is_none_or(|lo| r > lo) && hi.is_none_or(|hi| r <= hi) && !(zero_missing && r == 0.0);
    let read = |v: f32| if zero_band && (-LIGHTGBM_ZERO..=LIGHTGBM_ZERO).contains(&v) { 0.0 } else { v };
    let mut v = x as f32;
    if let Some(lo) = lo
        && v <= lo
    {
        v = lo.next_up();
    }
    if let Some(hi) = hi
        && v > hi
    {
        v = hi;
    }
    if read(v) != v {
        // Not zero in f64: out of the core's zero band where that fits; else 0.0 may still
        // fall in the same cell (no threshold between 0 and `x`).
        let out = if x > 0.0 { LIGHTGBM_ZERO.next_up() } else { (-LIGHTGBM_ZERO).next_down() };
        if fits(out) {
            v = out;
        }
    }
    if fits(read(v)) { Snapped { value: v, exact: true } } else { Snapped { value: x as f32, exact: false } }
}

/// LightGBM categorical feature: the truncated category as an f32 (exact below 2^24; above,
/// exact as long as both the category and its f32 lie beyond every bitset).
fn snap_category(bits: u64, x: f64) -> Snapped {
    if x <= -1.0 {
        return Snapped { value: -1.0, exact: true };
    }
    if x >= 2_147_483_648.0 {
        return Snapped { value: 2_147_483_648.0, exact: true };
    }
    let c = x.trunc().max(0.0); // (-1, 0) truncates to category 0, as C++'s static_cast<int>
    let v = c as f32;
    let exact = f64::from(v) == c || (c >= bits as f64 && f64::from(v) >= bits as f64);
    Snapped { value: v, exact }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embex_core::trees::f32_threshold;

    fn numeric(ts: &[f64]) -> Feature {
        let mut cuts: Vec<(f64, f32)> =
            ts.iter().map(|&t| (t, f32_threshold(Source::Lightgbm, t).unwrap())).collect();
        cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
        Feature::Float64 { cuts, zero_band: true, zero_missing: false }
    }

    fn grid(f: Feature) -> InputGrid {
        InputGrid { features: vec![f], slot: vec![1], library: "LightGBM" }
    }

    /// The case LightGBM writes: a threshold one f64 step above the training value 1.96.
    #[test]
    fn a_training_value_just_below_the_threshold_goes_left() {
        let t = 1.9600000000000002;
        let g = grid(numeric(&[t]));
        let t32 = f32_threshold(Source::Lightgbm, t).unwrap();
        for (x, left) in
            [(1.96, true), (t, true), (f64::from(t32), true), (t.next_up(), false), (1.97, false)]
        {
            let s = g.snap(0, x);
            assert!(s.exact, "{x}");
            assert_eq!(s.value <= t32, left, "{x}: {}", s.value);
        }
        // Nearest rounding of 1.96 alone would send it right.
        assert!(1.96f64 as f32 > t32);
    }

    #[test]
    fn thresholds_float32_cannot_separate_are_reported() {
        let (a, b) = (1_700_000_928.000_000_2, 1_700_000_990.0);
        let g = grid(numeric(&[a, b]));
        assert!(!g.snap(0, 1_700_000_950.0).exact);
        assert!(g.snap(0, 1_700_000_900.0).exact);
        assert!(g.snap(0, 1_700_002_000.0).exact);
    }

    #[test]
    fn categories_truncate_toward_zero() {
        let g = grid(Feature::LightgbmCategory { bits: 32 });
        for (x, v) in
            [(-0.5, 0.0), (0.7, 0.0), (3.9, 3.0), (-1.0, -1.0), (-7.2, -1.0), (1e12, 2_147_483_648.0)]
        {
            assert_eq!(g.snap(0, x), Snapped { value: v, exact: true }, "{x}");
        }
        assert!(g.snap(0, f64::NAN).value.is_nan());
    }

    /// A model that declares many features and splits on few: the grid holds one rule per
    /// feature with splits and a 4-byte slot per declared feature, nothing for sources that
    /// round to nearest.
    #[test]
    fn a_wide_model_costs_a_slot_per_feature() {
        let text = "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\nmax_feature_idx=1048575\nobjective=regression\n\nTree=0\nnum_leaves=2\nnum_cat=0\nsplit_feature=7\nthreshold=0.5\ndecision_type=2\nleft_child=-1\nright_child=-2\nleaf_value=-1 1\nleaf_count=1 1\ninternal_count=2\n\nend of trees\n";
        let model = crate::trees::parse(Path::new("m.txt"), text.as_bytes(), None).unwrap();
        let g = InputGrid::new(&model);
        assert_eq!((g.features.len(), g.slot.len()), (1, 1 << 20));
        assert_eq!(g.snap(7, 0.5).value, 0.5);
        assert_eq!(g.snap(8, 1e-36).value, 1e-36, "no rule: nearest");
        let mut xgb = model;
        xgb.source = Source::Xgboost;
        let g = InputGrid::new(&xgb);
        assert!(g.features.is_empty() && g.slot.is_empty());
    }

    /// The zero bin's thresholds `+-kZeroThreshold`, as LightGBM writes them: a value in the
    /// band becomes 0.0 (right of `-kZeroThreshold`, left of `+kZeroThreshold`), a value one
    /// f64 step outside it stays on its own side, at splits of every missing type.
    #[test]
    fn lightgbm_zero_band_reads_as_zero() {
        let z = f64::from(LIGHTGBM_ZERO);
        let g = grid(numeric(&[-z, z]));
        let (lo, hi) = (-LIGHTGBM_ZERO, LIGHTGBM_ZERO);
        for x in [-z, -1e-36, -0.0, 0.0, 5e-324, 1e-40, z] {
            let s = g.snap(0, x);
            assert_eq!(s, Snapped { value: 0.0, exact: true }, "{x}");
        }
        let below = g.snap(0, (-z).next_down());
        assert!(below.exact && below.value <= lo, "{below:?}");
        let above = g.snap(0, z.next_up());
        assert!(above.exact && above.value > hi, "{above:?}");
    }

    #[test]
    fn zero_type_band_is_kept_apart() {
        let mut f = numeric(&[0.5]);
        if let Feature::Float64 { zero_missing, .. } = &mut f {
            *zero_missing = true;
        }
        let g = grid(f);
        assert_eq!(g.snap(0, 1e-36).value, 0.0);
        let just_out = f64::from(LIGHTGBM_ZERO).next_up();
        assert!(g.snap(0, just_out).value > LIGHTGBM_ZERO);
        assert!(g.snap(0, -just_out).value < -LIGHTGBM_ZERO);
    }
}
