//! `embex triage demo` (also `embex demo triage`): simulate fresh missions, predict both labels
//! with the shipped XGBoost models, explain predictions with TreeSHAP and one to three
//! sentences (the core's selector and static table, as the firmware would print them), and
//! report accuracy and mean confidence per mission-time bin against the majority baseline.
//!
//! The models (`models/triage/{next_triage,knowledge}/model.json`, trained by
//! `tools/triage_train.py` on missions of seed 1) are compiled into the binary, so the demo needs
//! neither Python nor the repository at run time. The demo's default seed (2) is not the
//! training seed.
//!
//! Writes to `--out`: `log.jsonl` (one line per explained prediction: mission, second, label,
//! truth, predicted class and probability, the feature values, the [`Record`] and the sentence
//! line), `accuracy.csv` (`label,bin,rows,accuracy,mean_confidence,majority`),
//! `summary_<label>.{svg,png}` and `force_<label>_m<mission>_t<second>.{svg,png}` for the examples
//! printed (drawn by [`crate::plot`]).

use super::features::{self, FEATURES, Row, WIDTH};
use super::sim::Mission;
use crate::plot;
use clap::Args;
use embex_core::explain::triage::{KNOWLEDGE, Label, NEXT_TRIAGE, write_line};
use embex_core::explain::{Method, Record};
use embex_core::shap::Attribution;
use embex_core::trees::Ensemble;
use embex_core::trees::shap::TreeShap;
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_io::trees::TreeModel;
use embex_io::trees::xgboost;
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

/// Arguments of `embex triage demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Missions to simulate.
    #[arg(long, default_value_t = MISSIONS)]
    pub missions: usize,
    /// Seed of the mission set (the models were trained on seed 1).
    #[arg(long, default_value_t = SEED)]
    pub seed: u64,
    /// Explain (and log) every N-th second of each mission; all seconds are predicted.
    #[arg(long, default_value_t = EVERY)]
    pub every: usize,
}

impl DemoArgs {
    /// The defaults of `embex triage demo`, writing to `out`.
    pub fn defaults(out: PathBuf) -> DemoArgs {
        DemoArgs { out, missions: MISSIONS, seed: SEED, every: EVERY }
    }
}

/// The mission-time bins of the thesis's Tables 4.1-4.3: `[lo, hi)` seconds and a name.
pub const BINS: [(f32, f32, &str); 3] =
    [(0.0, 150.0, "0-150s"), (150.0, 300.0, "150-300s"), (300.0, 600.0, "300-600s")];

/// The two labels, in the order of [`Models::get`].
pub const LABELS: [Label; 2] = [NEXT_TRIAGE, KNOWLEDGE];

static NEXT_TRIAGE_JSON: &[u8] = include_bytes!("../../../models/triage/next_triage/model.json");
static KNOWLEDGE_JSON: &[u8] = include_bytes!("../../../models/triage/knowledge/model.json");

/// The shipped models.
#[derive(Debug, Clone)]
pub struct Models {
    /// Next victim triaged (3 classes).
    pub next_triage: TreeModel,
    /// Knowledge condition (3 classes).
    pub knowledge: TreeModel,
}

impl Models {
    /// Parses and validates the models compiled into the binary.
    pub fn shipped() -> Result<Models> {
        let load = |name: &str, bytes: &[u8]| -> Result<TreeModel> {
            let path = Path::new("models/triage").join(name).join("model.json");
            let m = TreeModel::build(&path, &xgboost::parse(&path, bytes)?)?;
            if m.features != WIDTH || m.groups != 3 {
                return Err(Error::file(
                    &path,
                    format!("{} features x {} classes, expected {WIDTH} x 3", m.features, m.groups),
                ));
            }
            Ok(m)
        };
        Ok(Models {
            next_triage: load("next_triage", NEXT_TRIAGE_JSON)?,
            knowledge: load("knowledge", KNOWLEDGE_JSON)?,
        })
    }

    /// The model of label `i` of [`LABELS`].
    pub fn get(&self, i: usize) -> &TreeModel {
        if i == 0 { &self.next_triage } else { &self.knowledge }
    }
}

/// The truth of label `i` of [`LABELS`] for a row.
pub fn truth(row: &Row, i: usize) -> usize {
    if i == 0 { row.next_triage } else { row.knowledge }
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

/// Class probabilities and the predicted class (ties to the lower class).
pub fn predict(m: &Ensemble<'_>, x: &[f32]) -> Result<([f32; 3], usize)> {
    let mut p = [0.0f32; 3];
    m.predict(x, &mut p).map_err(Error::usage)?;
    let class = (0..3).fold(0, |best, c| if p[c] > p[best] { c } else { best });
    Ok((p, class))
}

/// Per label and bin statistics over every second of `missions`.
pub fn evaluate(models: &Models, missions: &[Mission]) -> Result<[[BinStats; 3]; 2]> {
    let views = [models.next_triage.view()?, models.knowledge.view()?];
    let per_mission: Vec<Result<[[BinStats; 3]; 2]>> = missions
        .par_iter()
        .enumerate()
        .map(|(i, m)| {
            let mut stats = [[BinStats::default(); 3]; 2];
            for row in features::rows(i, m) {
                let b = bin_of(row.x[0]);
                for (l, view) in views.iter().enumerate() {
                    let (p, class) = predict(view, &row.x)?;
                    let s = &mut stats[l][b];
                    let y = truth(&row, l);
                    s.rows += 1;
                    s.correct += usize::from(class == y);
                    s.confidence += f64::from(p[class]);
                    s.counts[y] += 1;
                }
            }
            Ok(stats)
        })
        .collect();
    // Summed in mission order, so the result does not depend on the thread count.
    let mut stats = [[BinStats::default(); 3]; 2];
    for m in per_mission {
        for (acc, s) in stats.iter_mut().flatten().zip(m?.iter().flatten()) {
            acc.rows += s.rows;
            acc.correct += s.correct;
            acc.confidence += s.confidence;
            for (a, c) in acc.counts.iter_mut().zip(s.counts) {
                *a += c;
            }
        }
    }
    Ok(stats)
}

/// One explained prediction.
#[derive(Debug, Clone)]
pub struct Explained {
    /// Class probabilities.
    pub p: [f32; 3],
    /// The record: action = predicted class, attributions of that class (margin space).
    pub record: Record,
    /// What a person is shown.
    pub line: String,
}

/// Predicts, explains with path-dependent TreeSHAP and writes the sentence line.
pub fn explain(shap: &TreeShap, m: &Ensemble<'_>, label: &Label, step: u32, x: &[f32]) -> Result<Explained> {
    let (p, class) = predict(m, x)?;
    let (mut phi, mut base, mut margin) = ([0.0f32; 3 * WIDTH], [0.0f32; 3], [0.0f32; 3]);
    let mut out = Attribution::new(3, WIDTH, &mut phi, &mut base, &mut margin).map_err(Error::usage)?;
    shap.explain(m, x, &mut out).map_err(Error::usage)?;
    let record = Record::new(
        step,
        Method::TreeShap,
        class as u16,
        out.prediction(),
        out.base()[class],
        out.phi(class),
    )
    .map_err(Error::usage)?;
    let mut line = String::new();
    write_line(label, class, p[class], &record.attributions, x, &mut line).map_err(Error::usage)?;
    Ok(Explained { p, record, line })
}

/// The explained quantity on the plots' axes.
const QUANTITY: &str = "margin (log-odds) of the predicted class";

/// What the shared plots call things: the label as the environment, its classes as actions.
fn names(label: &Label) -> plot::Names<'static> {
    plot::Names { env: label.name, features: &FEATURES, actions: label.classes }
}

/// Runs the demo.
pub fn run(args: &DemoArgs) -> Result<()> {
    if args.missions == 0 || args.every == 0 {
        return Err(Error::usage("--missions and --every must be at least 1"));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, format!("cannot create: {e}")))?;
    let models = Models::shipped()?;
    let views = [models.next_triage.view()?, models.knowledge.view()?];
    let missions = features::missions(args.seed, args.missions);
    let shap = TreeShap::new();
    let (log, phi, values) = explain_missions(&shap, &views, &missions, args.every)?;
    let explained = values.len();
    write_atomic(&args.out.join("log.jsonl"), log.as_bytes())?;
    summaries(&args.out, &phi, &values)?;
    examples(&args.out, &shap, &views, &missions)?;
    accuracy(&args.out, &models, &missions)?;
    let points: u32 = missions.iter().map(|m| m.points).sum();
    println!(
        "mean return: {:.1} over {} episodes (mission points)",
        points as f64 / missions.len() as f64,
        missions.len()
    );
    eprintln!(
        "wrote log.jsonl ({explained} seconds x 2 labels), accuracy.csv and plots to {}",
        args.out.display()
    );
    Ok(())
}

/// The log lines, the attributions per label and the feature values of every `every`-th
/// second of every mission.
type Explanations = (String, [Vec<Vec<f64>>; 2], Vec<Vec<f64>>);

/// Explains every `every`-th second of every mission with both models (missions in parallel),
/// in mission order.
fn explain_missions(
    shap: &TreeShap,
    views: &[Ensemble<'_>; 2],
    missions: &[Mission],
    every: usize,
) -> Result<Explanations> {
    let explain_mission = |(i, m): (usize, &Mission)| -> Result<Explanations> {
        let mut log = String::new();
        let mut phi: [Vec<Vec<f64>>; 2] = [Vec::new(), Vec::new()];
        let mut values = Vec::new();
        for row in features::rows(i, m).iter().step_by(every) {
            for (l, label) in LABELS.iter().enumerate() {
                let e = explain(shap, &views[l], label, row.x[0] as u32, &row.x)?;
                phi[l].push(e.record.attributions.iter().map(|a| f64::from(*a)).collect());
                let line = serde_json::json!({
                    "mission": i,
                    "t": row.x[0],
                    "label": label.name,
                    "truth": label.classes[truth(row, l)],
                    "predicted": label.classes[usize::from(e.record.action)],
                    "p": e.p,
                    "x": row.x,
                    "record": e.record,
                    "sentence": e.line,
                });
                let _ = writeln!(log, "{line}");
            }
            values.push(row.x.iter().map(|v| f64::from(*v)).collect());
        }
        Ok((log, phi, values))
    };
    let parts: Vec<Result<Explanations>> = missions.par_iter().enumerate().map(explain_mission).collect();
    let (mut log, mut phi, mut values) = (String::new(), [Vec::new(), Vec::new()], Vec::new());
    for part in parts {
        let (text, p, v) = part?;
        log.push_str(&text);
        for (all, mine) in phi.iter_mut().zip(p) {
            all.extend(mine);
        }
        values.extend(v);
    }
    Ok((log, phi, values))
}

/// The summary plot of each label, and its three features of largest mean |attribution|.
fn summaries(out: &Path, phi: &[Vec<Vec<f64>>; 2], values: &[Vec<f64>]) -> Result<()> {
    for (l, label) in LABELS.iter().enumerate() {
        let summary = plot::Summary {
            names: names(label),
            method: "TreeSHAP",
            quantity: QUANTITY.to_string(),
            phi: phi[l].clone(),
            values: values.to_vec(),
        };
        summary.save(out, &format!("summary_{}", label.name))?;
        let means: Vec<f64> = (0..WIDTH)
            .map(|f| phi[l].iter().map(|p| p[f].abs()).sum::<f64>() / values.len().max(1) as f64)
            .collect();
        let mut order: Vec<usize> = (0..WIDTH).collect();
        order.sort_by(|&a, &b| means[b].total_cmp(&means[a]));
        let top: Vec<String> =
            order.iter().take(3).map(|&f| format!("{} ({:.3})", FEATURES[f], means[f])).collect();
        let head = if l == 0 { "top features".to_string() } else { format!("top features ({})", label.name) };
        println!("{head}: {}", top.join(", "));
    }
    Ok(())
}

/// Examples: one mission per condition, one second per bin, printed and drawn as force plots.
fn examples(out: &Path, shap: &TreeShap, views: &[Ensemble<'_>; 2], missions: &[Mission]) -> Result<()> {
    println!("examples:");
    for (b, &(lo, hi, _)) in BINS.iter().enumerate() {
        let mi = b % missions.len();
        let t = ((lo + hi) / 2.0) as usize;
        let rows = features::rows(mi, &missions[mi]);
        let row = &rows[t.min(rows.len() - 1)];
        for (l, label) in LABELS.iter().enumerate() {
            let e = explain(shap, &views[l], label, t as u32, &row.x)?;
            println!("  mission {mi} t={t}s (truth {}): {}", label.classes[truth(row, l)], e.line);
            let force = plot::Force {
                names: names(label),
                method: "TreeSHAP",
                quantity: QUANTITY.to_string(),
                step: t,
                action: usize::from(e.record.action),
                state: row.x.iter().map(|v| f64::from(*v)).collect(),
                base: f64::from(e.record.base_value),
                phi: e.record.attributions.iter().map(|a| f64::from(*a)).collect(),
                value: f64::from(e.record.prediction()),
            };
            force.save(out, &format!("force_{}_m{mi}_t{t}", label.name))?;
        }
    }
    Ok(())
}

/// Accuracy, confidence and the majority baseline per label and time bin: printed, and
/// written to `accuracy.csv`.
fn accuracy(out: &Path, models: &Models, missions: &[Mission]) -> Result<()> {
    let stats = evaluate(models, missions)?;
    let mut csv = String::from("label,bin,rows,accuracy,mean_confidence,majority\n");
    for (l, label) in LABELS.iter().enumerate() {
        for (b, &(_, _, name)) in BINS.iter().enumerate() {
            let s = &stats[l][b];
            println!(
                "accuracy {} {name}: {:.1}% (majority {:.1}%)",
                label.name,
                100.0 * s.accuracy(),
                100.0 * s.majority()
            );
            let _ = writeln!(
                csv,
                "{},{name},{},{:.4},{:.4},{:.4}",
                label.name,
                s.rows,
                s.accuracy(),
                s.mean_confidence(),
                s.majority()
            );
        }
    }
    for (l, label) in LABELS.iter().enumerate() {
        let c: Vec<String> = BINS
            .iter()
            .enumerate()
            .map(|(b, (_, _, name))| format!("{name} {:.2}", stats[l][b].mean_confidence()))
            .collect();
        println!("mean confidence {}: {}", label.name, c.join(", "));
    }
    write_atomic(&out.join("accuracy.csv"), csv.as_bytes())
}
