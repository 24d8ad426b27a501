//! `embex triage demo` (also `embex demo triage`): simulate fresh missions, predict both labels
//! with every shipped model, explain predictions with TreeSHAP and sentences (the core's
//! selectors and static table, as the firmware would print them), and report what the thesis's
//! chapter 4 reports: accuracy and mean confidence per model, true class and mission-time bin
//! (the form of Tables 4.1-4.3), accuracy at decision points (the second before each triage
//! begins) and the features of largest mean |attribution| per model.
//!
//! The models (`models/triage/<label>/<model>/`, trained by `tools/triage_train.py` on missions
//! of seed 1; [`SHIPPED`]) are compiled into the binary, so the demo needs neither Python nor
//! the repository at run time. The demo's default seed (2) is not the training seed.
//!
//! Writes to `--out`: `log.jsonl` (one line per explained prediction of the XGBoost models:
//! mission, second, label, truth, predicted class and probabilities, the feature values, the
//! [`Record`] and the sentence line in both selections), `accuracy.csv`
//! (`label,model,class,bin,rows,accuracy,mean_confidence,majority`; class `all` for the whole
//! bin), `decisions.csv`, `summary_<label>_<class>.{svg,png}` and
//! `force_<label>_<class>_m<mission>_t<second>.{svg,png}` for the examples printed (drawn by
//! [`crate::plot`]; margin space).

use crate::plot;
use crate::sim::triage::features::{self, COLUMNS, FEATURES, Row, WIDTH};
use crate::sim::triage::mission::Mission;
use embex_core::explain::Record;
use embex_core::shap::Attribution;
use embex_core::trees::Ensemble;
use embex_core::trees::shap::TreeShap;
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_io::trees::TreeModel;
use embex_tasks::triage::{
    self, KNOWLEDGE, Label, MAX_CLASSES, NEXT_VICTIM, Selection, feature_values, write_line,
};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Missions the demo simulates by default.
pub const MISSIONS: usize = 30;
/// The demo's default seed: the recorded test set's (`models/triage/meta.json`), not the
/// training set's (1).
pub const SEED: u64 = 2;
/// By default every 10th second is explained.
pub const EVERY: usize = 10;

/// What the demo runs (`embex triage demo`'s arguments).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Options {
    /// Output directory.
    pub out: PathBuf,
    /// Missions to simulate.
    pub missions: usize,
    /// Seed of the mission set.
    pub seed: u64,
    /// Explain (and log) every N-th second of each mission; all seconds are predicted.
    pub every: usize,
}

impl Options {
    /// The defaults of `embex triage demo`, writing to `out`.
    pub fn defaults(out: PathBuf) -> Options {
        Options { out, missions: MISSIONS, seed: SEED, every: EVERY }
    }
}

/// The mission-time bins of the thesis's Tables 4.1-4.3: `[lo, hi)` seconds and a name.
pub const BINS: [(f32, f32, &str); 3] =
    [(0.0, 150.0, "0-150s"), (150.0, 300.0, "150-300s"), (300.0, 600.0, "300-600s")];

/// The two labels, in the order of [`Models::labels`].
pub const LABELS: [Label; 2] = [NEXT_VICTIM, KNOWLEDGE];

/// What a model reads of a row's [`COLUMNS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Every column.
    Full,
    /// Every column but `mission_timer`.
    NoTimer,
    /// Every column, counts as indicators ([`features::indicators`]).
    Indicator,
}

impl Variant {
    /// The model's inputs of a row.
    pub fn input(self, x: &[f32; WIDTH]) -> Vec<f32> {
        match self {
            Variant::Full => x.to_vec(),
            Variant::NoTimer => x[1..].to_vec(),
            Variant::Indicator => features::indicators(x).to_vec(),
        }
    }

    /// Number of model inputs.
    pub fn columns(self) -> usize {
        if self == Variant::NoTimer { WIDTH - 1 } else { WIDTH }
    }

    /// Model-input attributions (or values) back on all [`COLUMNS`]; `fill` for the columns
    /// the model does not read.
    pub fn to_columns(self, v: &[f32], fill: f32) -> [f32; WIDTH] {
        let mut out = [fill; WIDTH];
        let skip = usize::from(self == Variant::NoTimer);
        for (o, x) in out.iter_mut().skip(skip).zip(v) {
            *o = *x;
        }
        out
    }
}

/// One shipped model: label, name, what it reads, its file under `models/triage` and bytes.
#[derive(Debug, Clone, Copy)]
pub struct Shipped {
    /// Index in [`LABELS`].
    pub label: usize,
    /// Name in tables (`xgboost`, `random_forest`, ...).
    pub name: &'static str,
    /// Inputs.
    pub variant: Variant,
    /// Path under the repository.
    pub file: &'static str,
    /// The file's bytes.
    pub bytes: &'static [u8],
}

macro_rules! shipped {
    ($label:expr, $name:literal, $variant:expr, $file:literal) => {
        Shipped {
            label: $label,
            name: $name,
            variant: $variant,
            file: concat!("models/triage/", $file),
            bytes: include_bytes!(concat!("../../../../models/triage/", $file)),
        }
    };
}

/// Every shipped model; the first of each label is its XGBoost model, the one the accuracy
/// lines, the log and the plots use.
pub static SHIPPED: [Shipped; 7] = [
    shipped!(0, "xgboost", Variant::Full, "next_victim/xgboost/model.json"),
    shipped!(0, "random_forest", Variant::Full, "next_victim/random_forest/model.bin"),
    shipped!(0, "xgboost_no_timer", Variant::NoTimer, "next_victim/xgboost_no_timer/model.json"),
    shipped!(1, "xgboost", Variant::Full, "knowledge/xgboost/model.json"),
    shipped!(1, "random_forest", Variant::Full, "knowledge/random_forest/model.bin"),
    shipped!(1, "xgboost_no_timer", Variant::NoTimer, "knowledge/xgboost_no_timer/model.json"),
    shipped!(1, "xgboost_indicator", Variant::Indicator, "knowledge/xgboost_indicator/model.json"),
];

/// A parsed model.
#[derive(Debug, Clone)]
pub struct Model {
    /// Index in [`LABELS`].
    pub label: usize,
    /// Name in tables.
    pub name: &'static str,
    /// Inputs.
    pub variant: Variant,
    /// The trees.
    pub tree: TreeModel,
}

/// The shipped models, per label.
#[derive(Debug, Clone)]
pub struct Models {
    /// Per label of [`LABELS`], its models in [`SHIPPED`] order.
    pub labels: [Vec<Model>; 2],
}

impl Models {
    /// Parses and validates the models compiled into the binary.
    pub fn shipped() -> Result<Models> {
        let mut labels: [Vec<Model>; 2] = [Vec::new(), Vec::new()];
        for s in &SHIPPED {
            let path = Path::new(s.file);
            let tree = embex_io::trees::parse(path, s.bytes, None)?;
            let classes = LABELS[s.label].classes.len();
            let groups_ok = tree.groups == classes || (classes == 2 && tree.groups == 1);
            if tree.features != s.variant.columns() || !groups_ok {
                return Err(Error::file(
                    path,
                    format!(
                        "{} features x {} outputs, expected {} x {classes}",
                        tree.features,
                        tree.groups,
                        s.variant.columns()
                    ),
                ));
            }
            labels[s.label].push(Model { label: s.label, name: s.name, variant: s.variant, tree });
        }
        Ok(Models { labels })
    }

    /// The XGBoost model of label `l`.
    pub fn primary(&self, l: usize) -> &Model {
        &self.labels[l][0]
    }
}

/// The truth of label `l` of [`LABELS`] for a row (`None`: the row has no such label).
pub fn truth(row: &Row, l: usize) -> Option<usize> {
    if l == 0 { row.next_victim } else { Some(row.knowledge) }
}

/// Accuracy and confidence of one label in one bin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BinStats {
    /// Rows in the bin.
    pub rows: usize,
    /// Rows predicted right.
    pub correct: usize,
    /// Sum of the predicted class's probability.
    pub confidence: f64,
    /// Rows per true class.
    pub counts: [usize; 3],
}

impl BinStats {
    /// Share predicted right.
    pub fn accuracy(&self) -> f64 {
        self.correct as f64 / self.rows.max(1) as f64
    }
    /// Mean probability of the predicted class.
    pub fn mean_confidence(&self) -> f64 {
        self.confidence / self.rows.max(1) as f64
    }
    /// Share of the bin's most frequent true class: the accuracy of the best constant guess.
    pub fn majority(&self) -> f64 {
        *self.counts.iter().max().unwrap_or(&0) as f64 / self.rows.max(1) as f64
    }
}

/// The bin of a mission second.
pub fn bin_of(t: f32) -> usize {
    BINS.iter().position(|&(lo, hi, _)| t >= lo && t < hi).unwrap_or(BINS.len() - 1)
}

/// Class probabilities (`classes` of them, the rest 0) and the predicted class of a model's
/// input row ([`triage::predict`], the code the firmware runs).
pub fn predict(m: &Ensemble<'_>, classes: usize, input: &[f32]) -> Result<([f32; MAX_CLASSES], usize)> {
    triage::predict(m, input, classes).map_err(Error::usage)
}

/// The seconds at which the rescuer is about to triage: the last whole second before each
/// triage begins (a triage ends at its event's time and takes its kind's seconds).
pub fn decision_points(m: &Mission) -> Vec<usize> {
    let last = m.seconds.len().saturating_sub(1);
    m.triages()
        .iter()
        .map(|&(t, kind)| {
            let start = (t - kind.triage_seconds()).max(0.0);
            (start.ceil() as usize).saturating_sub(1).min(last)
        })
        .collect()
}

/// One model's figures over a set of missions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tables {
    /// Per bin.
    pub bins: [BinStats; 3],
    /// Per true class and bin.
    pub classes: [[BinStats; 3]; MAX_CLASSES],
    /// At decision points.
    pub decisions: BinStats,
}

impl Tables {
    fn add(&mut self, o: &Tables) {
        let both = self.bins.iter_mut().chain(self.classes.iter_mut().flatten());
        let theirs = o.bins.iter().chain(o.classes.iter().flatten());
        for (a, b) in both.zip(theirs).chain(std::iter::once((&mut self.decisions, &o.decisions))) {
            a.rows += b.rows;
            a.correct += b.correct;
            a.confidence += b.confidence;
            for (x, y) in a.counts.iter_mut().zip(b.counts) {
                *x += y;
            }
        }
    }
}

impl BinStats {
    fn count(&mut self, truth: usize, class: usize, confidence: f32) {
        self.rows += 1;
        self.correct += usize::from(class == truth);
        self.confidence += f64::from(confidence);
        if let Some(c) = self.counts.get_mut(truth) {
            *c += 1;
        }
    }
}

/// Every model's [`Tables`] over every second of `missions`, per label in [`Models::labels`]
/// order.
pub fn evaluate(models: &Models, missions: &[Mission]) -> Result<[Vec<Tables>; 2]> {
    let views: Vec<Vec<Ensemble<'_>>> =
        models.labels.iter().map(|ms| ms.iter().map(|m| m.tree.view()).collect()).collect::<Result<_>>()?;
    let per_mission: Vec<Result<[Vec<Tables>; 2]>> = missions
        .par_iter()
        .enumerate()
        .map(|(i, m)| {
            let mut t: [Vec<Tables>; 2] = [0, 1].map(|l| vec![Tables::default(); models.labels[l].len()]);
            let rows = features::rows(i, m);
            let decisions = decision_points(m);
            for (second, row) in rows.iter().enumerate() {
                let b = bin_of(row.x[0]);
                let at_decision = decisions.contains(&second);
                for (l, label) in LABELS.iter().enumerate() {
                    let Some(y) = truth(row, l) else { continue };
                    for (k, model) in models.labels[l].iter().enumerate() {
                        let (p, class) =
                            predict(&views[l][k], label.classes.len(), &model.variant.input(&row.x))?;
                        let s = &mut t[l][k];
                        s.bins[b].count(y, class, p[class]);
                        s.classes[y][b].count(y, class, p[class]);
                        if at_decision {
                            s.decisions.count(y, class, p[class]);
                        }
                    }
                }
            }
            Ok(t)
        })
        .collect();
    // Summed in mission order, so the result does not depend on the thread count.
    let mut total: [Vec<Tables>; 2] = [0, 1].map(|l| vec![Tables::default(); models.labels[l].len()]);
    for m in per_mission {
        for (acc, mine) in total.iter_mut().zip(m?) {
            for (a, b) in acc.iter_mut().zip(&mine) {
                a.add(b);
            }
        }
    }
    Ok(total)
}

/// One explained prediction.
#[derive(Debug, Clone)]
pub struct Explained {
    /// Class probabilities.
    pub p: [f32; MAX_CLASSES],
    /// The predicted class (the same in every entry of [`explain_classes`]).
    pub predicted: usize,
    /// The record: action = the explained class, its attributions per [`FEATURES`] (margin
    /// space; one-hot area columns added into `area_present_in`).
    pub record: Record,
    /// The feature values the sentences name.
    pub values: [f32; FEATURES.len()],
    /// What a person is shown, concise ([`Selection::Concise`]).
    pub line: String,
    /// Every feature with a sentence, ranked ([`Selection::Thesis`]).
    pub thesis_line: String,
}

/// Predicts a row with `model` and explains every class with path-dependent TreeSHAP (one
/// walk), per feature, with both sentence lines; entry `c` explains class `c`. A binary model's
/// one margin is class 1's; class 0's attributions, base and margin are its negation, and the
/// record's outputs are both classes' (`-margin`, `margin`).
pub fn explain_classes(
    shap: &TreeShap,
    model: &Model,
    view: &Ensemble<'_>,
    step: u32,
    x: &[f32; WIDTH],
) -> Result<Vec<Explained>> {
    let label = &LABELS[model.label];
    let input = model.variant.input(x);
    let (p, predicted) = predict(view, label.classes.len(), &input)?;
    let (groups, n) = (view.groups(), input.len());
    let (mut phi, mut base, mut margin) =
        (vec![0.0f32; groups * n], vec![0.0f32; groups], vec![0.0f32; groups]);
    let mut out = Attribution::new(groups, n, &mut phi, &mut base, &mut margin).map_err(Error::usage)?;
    shap.explain(view, &input, &mut out).map_err(Error::usage)?;
    // On all the columns (a no-timer model's `mission_timer` attributes 0), as the core's
    // record reads them.
    let mut all: Vec<f32> = (0..groups).flat_map(|g| model.variant.to_columns(out.phi(g), 0.0)).collect();
    let (mut all_base, mut all_margin) = (out.base().to_vec(), out.prediction().to_vec());
    let full =
        Attribution::new(groups, WIDTH, &mut all, &mut all_base, &mut all_margin).map_err(Error::usage)?;
    let mut shown = model.variant.to_columns(&input, 0.0);
    if model.variant == Variant::NoTimer {
        shown[0] = x[0];
    }
    let mut values = [0.0f32; FEATURES.len()];
    feature_values(&shown, &mut values);
    (0..label.classes.len())
        .map(|class| {
            let record = triage::record(step, class, &full).map_err(Error::usage)?;
            let (mut line, mut thesis_line) = (String::new(), String::new());
            for (selection, text) in [(Selection::Concise, &mut line), (Selection::Thesis, &mut thesis_line)]
            {
                write_line(label, class, p[class], &record.attributions, &values, selection, text)
                    .map_err(Error::usage)?;
            }
            Ok(Explained { p, predicted, record, values, line, thesis_line })
        })
        .collect()
}

/// [`explain_classes`] for the predicted class only.
pub fn explain(
    shap: &TreeShap,
    model: &Model,
    view: &Ensemble<'_>,
    step: u32,
    x: &[f32; WIDTH],
) -> Result<Explained> {
    let mut all = explain_classes(shap, model, view, step, x)?;
    let class = all.first().map_or(0, |e| e.predicted);
    Ok(all.swap_remove(class))
}

/// The explained quantity on the plots' axes: a forest's trees hold class fractions, so its
/// TreeSHAP values are in probability space (the base value is the class's share of the
/// training rows, as in the thesis's force plots); boosted trees' are margins.
fn quantity(model: &Model) -> &'static str {
    if model.name == "random_forest" { "probability of" } else { "margin (log-odds) of" }
}

/// The plots' method line.
fn method(model: &Model) -> String {
    format!("TreeSHAP ({})", model.name)
}

/// What the shared plots call things: the label as the environment, its classes as actions.
fn names(label: &Label) -> plot::Names<'static> {
    plot::Names { env: label.name, features: &FEATURES, actions: label.classes }
}

/// Runs the demo.
pub fn run(args: &Options) -> Result<()> {
    if args.missions == 0 || args.every == 0 {
        return Err(Error::usage("--missions and --every must be at least 1"));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, format!("cannot create: {e}")))?;
    let models = Models::shipped()?;
    let missions = features::missions(args.seed, args.missions);
    let shap = TreeShap::new();
    println!("features: {}", COLUMNS.join(","));
    let explained = explain_missions(&shap, &models, &missions, args.every)?;
    write_atomic(&args.out.join("log.jsonl"), explained.log.as_bytes())?;
    summaries(&args.out, &models, &explained)?;
    examples(&args.out, &shap, &models, &missions)?;
    accuracy(&args.out, &models, &missions)?;
    let points: u32 = missions.iter().map(|m| m.points).sum();
    println!(
        "mean return: {:.1} over {} episodes (mission points)",
        points as f64 / missions.len() as f64,
        missions.len()
    );
    eprintln!(
        "wrote log.jsonl ({} seconds), accuracy.csv, decisions.csv and plots to {}",
        explained.values.len(),
        args.out.display()
    );
    Ok(())
}

/// What [`explain_missions`] gathers.
#[derive(Debug, Default)]
struct Explanations {
    /// `log.jsonl`.
    log: String,
    /// `phi[label][model][class]`: per explained row, the attributions per feature.
    phi: Vec<Vec<Vec<Vec<Vec<f64>>>>>,
    /// Per explained row and label: the feature values, or `None` where the row has no label.
    values: Vec<[Option<Vec<f64>>; 2]>,
}

/// Explains every `every`-th second of every mission with every model for every class
/// (missions in parallel), in mission order; the XGBoost models' predicted class goes to the log.
fn explain_missions(
    shap: &TreeShap,
    models: &Models,
    missions: &[Mission],
    every: usize,
) -> Result<Explanations> {
    let views: Vec<Vec<Ensemble<'_>>> =
        models.labels.iter().map(|ms| ms.iter().map(|m| m.tree.view()).collect()).collect::<Result<_>>()?;
    let empty = || -> Vec<Vec<Vec<Vec<Vec<f64>>>>> {
        (0..2).map(|l| vec![vec![Vec::new(); LABELS[l].classes.len()]; models.labels[l].len()]).collect()
    };
    let explain_mission = |(i, m): (usize, &Mission)| -> Result<Explanations> {
        let mut e = Explanations { phi: empty(), ..Explanations::default() };
        for row in features::rows(i, m).iter().step_by(every) {
            let mut values: [Option<Vec<f64>>; 2] = [None, None];
            for (l, label) in LABELS.iter().enumerate() {
                let Some(y) = truth(row, l) else { continue };
                for (k, model) in models.labels[l].iter().enumerate() {
                    for (c, x) in explain_classes(shap, model, &views[l][k], row.x[0] as u32, &row.x)?
                        .iter()
                        .enumerate()
                    {
                        e.phi[l][k][c].push(x.record.attributions.iter().map(|a| f64::from(*a)).collect());
                        if k == 0 && c == 0 {
                            values[l] = Some(x.values.iter().map(|v| f64::from(*v)).collect());
                        }
                    }
                }
                let x = explain(shap, models.primary(l), &views[l][0], row.x[0] as u32, &row.x)?;
                let line = serde_json::json!({
                    "mission": i,
                    "t": row.x[0],
                    "label": label.name,
                    "model": models.primary(l).name,
                    "truth": label.classes[y],
                    "predicted": label.classes[usize::from(x.record.action)],
                    "p": &x.p[..label.classes.len()],
                    "x": x.values,
                    "record": x.record,
                    "sentence": x.line,
                    "sentence_thesis": x.thesis_line,
                });
                let _ = writeln!(e.log, "{line}");
            }
            e.values.push(values);
        }
        Ok(e)
    };
    let parts: Vec<Result<Explanations>> = missions.par_iter().enumerate().map(explain_mission).collect();
    let mut all = Explanations { phi: empty(), ..Explanations::default() };
    for part in parts {
        let part = part?;
        all.log.push_str(&part.log);
        for (a, p) in all.phi.iter_mut().flatten().flatten().zip(part.phi.into_iter().flatten().flatten()) {
            a.extend(p);
        }
        all.values.extend(part.values);
    }
    Ok(all)
}

/// Per label: the summary plot of each class for XGBoost (margins) and the random forest
/// (probabilities), and per model the features of largest mean |attribution| over the classes
/// (the form of Figs 4.4, 4.9, 4.10, 4.15).
fn summaries(out: &Path, models: &Models, e: &Explanations) -> Result<()> {
    for (l, label) in LABELS.iter().enumerate() {
        let values: Vec<Vec<f64>> = e.values.iter().filter_map(|v| v[l].clone()).collect();
        for (k, model) in models.labels[l].iter().enumerate().take(2) {
            for (c, class) in label.classes.iter().enumerate() {
                let summary = plot::Summary {
                    names: names(label),
                    method: &method(model),
                    quantity: format!("{} {class}", quantity(model)),
                    phi: e.phi[l][k][c].clone(),
                    values: values.clone(),
                };
                summary.save(out, &format!("summary_{}_{}_{class}", label.name, model.name))?;
            }
        }
        for (k, model) in models.labels[l].iter().enumerate() {
            let per_class = &e.phi[l][k];
            let rows = per_class.first().map_or(0, Vec::len).max(1) as f64;
            let means: Vec<f64> = (0..FEATURES.len())
                .map(|f| {
                    per_class.iter().map(|rows| rows.iter().map(|p| p[f].abs()).sum::<f64>()).sum::<f64>()
                        / (rows * per_class.len() as f64)
                })
                .collect();
            let mut order: Vec<usize> = (0..FEATURES.len()).collect();
            order.sort_by(|&a, &b| means[b].total_cmp(&means[a]));
            let top: Vec<String> =
                order.iter().take(5).map(|&f| format!("{} ({:.3})", FEATURES[f], means[f])).collect();
            println!("top features {} {}: {}", label.name, model.name, top.join(", "));
        }
    }
    Ok(())
}

/// Examples: one mission per condition, one second per bin (its middle), printed in both
/// selections (XGBoost) and drawn as force plots of every class (the random forest).
fn examples(out: &Path, shap: &TreeShap, models: &Models, missions: &[Mission]) -> Result<()> {
    println!("examples:");
    for (b, &(lo, hi, _)) in BINS.iter().enumerate() {
        let mi = b % missions.len();
        let t = ((lo + hi) / 2.0) as usize;
        let rows = features::rows(mi, &missions[mi]);
        let row = &rows[t.min(rows.len() - 1)];
        for (l, label) in LABELS.iter().enumerate() {
            let model = models.primary(l);
            let view = model.tree.view()?;
            let e = explain(shap, model, &view, t as u32, &row.x)?;
            let truth = truth(row, l).map_or("none (no further triage)", |y| label.classes[y]);
            println!("  mission {mi} t={t}s (truth {truth}): {}", e.line);
            println!("    thesis selection: {}", e.thesis_line);
            // Force plots of every class in probability space (the random forest), as the
            // thesis draws them: the predicted class and the others at one time.
            let forest = &models.labels[l][1];
            let all = explain_classes(shap, forest, &forest.tree.view()?, t as u32, &row.x)?;
            for (c, (class, e)) in label.classes.iter().zip(&all).enumerate() {
                let force = plot::Force {
                    names: names(label),
                    method: &method(forest),
                    quantity: format!("{} {class}", quantity(forest)),
                    step: t,
                    action: c,
                    state: e.values.iter().map(|v| f64::from(*v)).collect(),
                    base: f64::from(e.record.base_value),
                    phi: e.record.attributions.iter().map(|a| f64::from(*a)).collect(),
                    value: f64::from(e.record.prediction()),
                };
                force.save(out, &format!("force_{}_{class}_m{mi}_t{t}", label.name))?;
            }
        }
    }
    Ok(())
}

/// The tables: accuracy and the majority baseline per label and bin (XGBoost), per model,
/// true class and bin, and at decision points; printed, and written to `accuracy.csv` and
/// `decisions.csv`.
fn accuracy(out: &Path, models: &Models, missions: &[Mission]) -> Result<()> {
    let tables = evaluate(models, missions)?;
    let mut csv = String::from("label,model,class,bin,rows,accuracy,mean_confidence,majority\n");
    let mut decisions = String::from("label,model,decisions,accuracy,mean_confidence\n");
    for (l, label) in LABELS.iter().enumerate() {
        for (b, &(_, _, name)) in BINS.iter().enumerate() {
            let s = &tables[l][0].bins[b];
            println!(
                "accuracy {} {name}: {:.1}% (majority {:.1}%)",
                label.name,
                100.0 * s.accuracy(),
                100.0 * s.majority()
            );
        }
    }
    for (l, label) in LABELS.iter().enumerate() {
        for (k, model) in models.labels[l].iter().enumerate() {
            let t = &tables[l][k];
            for (b, &(_, _, name)) in BINS.iter().enumerate() {
                let s = &t.bins[b];
                let _ = writeln!(
                    csv,
                    "{},{},all,{name},{},{:.4},{:.4},{:.4}",
                    label.name,
                    model.name,
                    s.rows,
                    s.accuracy(),
                    s.mean_confidence(),
                    s.majority()
                );
                for (c, class) in label.classes.iter().enumerate() {
                    let s = &t.classes[c][b];
                    if s.rows == 0 {
                        // No such seconds (no critical victim is left after 300 s).
                        println!("table {} {} {class} {name}: acc n/a conf n/a", label.name, model.name);
                    } else {
                        println!(
                            "table {} {} {class} {name}: acc {:.1}% conf {:.2}",
                            label.name,
                            model.name,
                            100.0 * s.accuracy(),
                            s.mean_confidence()
                        );
                    }
                    let _ = writeln!(
                        csv,
                        "{},{},{class},{name},{},{:.4},{:.4},",
                        label.name,
                        model.name,
                        s.rows,
                        s.accuracy(),
                        s.mean_confidence()
                    );
                }
            }
            let d = &t.decisions;
            println!(
                "decision points {} {}: {:.1}% over {} decisions",
                label.name,
                model.name,
                100.0 * d.accuracy(),
                d.rows
            );
            let _ = writeln!(
                decisions,
                "{},{},{},{:.4},{:.4}",
                label.name,
                model.name,
                d.rows,
                d.accuracy(),
                d.mean_confidence()
            );
        }
    }
    write_atomic(&out.join("accuracy.csv"), csv.as_bytes())?;
    write_atomic(&out.join("decisions.csv"), decisions.as_bytes())
}
