//! The control demo's figures: every plot of an explained episode ([`write_all`]: the summary,
//! force plots of chosen steps, a trajectory per feature) and the baseline-sensitivity figure
//! ([`Baselines`]), drawn with the [`crate::plot`] kit.

use super::{BASELINES, Demo};
use crate::plot::*;
use crate::plot::{Area, DrawResult};
use embex_io::error::Result;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

/// Baseline sensitivity: mean |phi| per feature under each reference, and the pairwise
/// agreement of their rankings.
pub struct Baselines<'a> {
    /// Names.
    pub names: Names<'a>,
    /// The demo.
    pub demo: &'a Demo,
}

/// The colour of each reference, in the order of [`BASELINES`].
const REFERENCE_COLOURS: [RGBColor; 4] =
    [RGBColor(90, 90, 90), RGBColor(240, 160, 30), RGBColor(20, 130, 230), RGBColor(230, 35, 80)];

/// Short names of the references for the agreement matrix, in the order of [`BASELINES`].
const REFERENCE_SHORT: [&str; 4] = ["zero", "mean", "ring", "reservoir"];

impl Baselines<'_> {
    /// Clears the canvas, draws the title; returns the bars' area and the matrix's area.
    fn layout<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
    ) -> std::result::Result<(Area<DB>, Area<DB>), String> {
        root.fill(&WHITE).map_err(err)?;
        let title = format!(
            "{}: DeepSHAP against four references (chosen action's output, {} steps)",
            self.names.env,
            self.demo.steps.len()
        );
        let root_t = root.titled(&title, font(24)).map_err(err)?;
        Ok(root_t.split_horizontally(820))
    }

    /// Left panel: mean |phi| per feature, a bar per reference, with the references' legend above.
    fn importance_bars<DB: DrawingBackend>(&self, root: &Area<DB>, area: &Area<DB>) -> DrawResult {
        let f = self.names.features.len();
        let k = BASELINES.len();
        let max = self.demo.baseline_importance.iter().flatten().copied().fold(0.0, f64::max).max(1e-9);
        let x = 0.0..max * 1.2;
        let x_ticks = tick_labels(&x);
        let below = captioned(area, "mean |attribution| per feature, by reference", 18, 20, (220, 20))?;
        let mut chart = ChartBuilder::on(&below)
            .margin_top(LEGEND_ROW)
            .margin_bottom(20)
            .x_label_area_size(55)
            .build_cartesian_2d(x, (f as f64 - 0.5)..-0.5)
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_label_formatter(&x_ticks)
            .disable_y_mesh()
            .disable_y_axis()
            .x_desc("mean |phi|")
            .label_style(font(14))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        let h = 0.8 / k as f64;
        for (b, imp) in self.demo.baseline_importance.iter().enumerate() {
            let colour = REFERENCE_COLOURS[b % REFERENCE_COLOURS.len()];
            chart
                .draw_series(imp.iter().enumerate().map(|(i, v)| {
                    let y0 = i as f64 - 0.4 + b as f64 * h;
                    Rectangle::new([(0.0, y0 + 0.02), (*v, y0 + h - 0.02)], colour.filled())
                }))
                .map_err(err)?;
        }
        let entries: Vec<(String, Mark)> = (BASELINES.iter().zip(REFERENCE_COLOURS))
            .map(|(name, colour)| (name.to_string(), Mark::Block(colour)))
            .collect();
        legend_above(&below, &chart, &entries)?;
        let labels: Vec<String> = self.names.features.iter().map(|s| s.to_string()).collect();
        row_labels(root, &chart, 0.0, &labels)
    }

    /// `(Kendall tau-b, top-1 agreement)` of references `a` and `b`; NaN where the demo has none.
    fn agreement(&self, a: usize, b: usize) -> (f64, f64) {
        if a == b {
            return (1.0, 1.0);
        }
        self.demo
            .agreement
            .iter()
            .find(|g| {
                (g.a == BASELINES[a] && g.b == BASELINES[b]) || (g.a == BASELINES[b] && g.b == BASELINES[a])
            })
            .map_or((f64::NAN, f64::NAN), |g| (g.kendall_tau, g.top1))
    }

    /// Right panel: the agreement of every pair of references, a cell per pair.
    fn agreement_matrix<DB: DrawingBackend>(&self, right: &Area<DB>) -> DrawResult {
        let k = BASELINES.len();
        let (w, _) = right.dim_in_pixel();
        let cell = ((w as i32 - 200) / k as i32).min(150);
        let (x0, y0) = (150i32, 90i32);
        right
            .draw(&Text::new("ranking agreement (Kendall tau-b; top-1 agreement)", (20, 20), font(18)))
            .map_err(err)?;
        for (a, label) in REFERENCE_SHORT.iter().enumerate().take(k) {
            right
                .draw(&Text::new(
                    *label,
                    (x0 - 10, y0 + cell * a as i32 + cell / 2),
                    anchored(15, HPos::Right, VPos::Center),
                ))
                .map_err(err)?;
            right
                .draw(&Text::new(
                    *label,
                    (x0 + cell * a as i32 + cell / 2, y0 - 14),
                    anchored(15, HPos::Center, VPos::Center),
                ))
                .map_err(err)?;
            for b in 0..k {
                let corner = (x0 + cell * b as i32, y0 + cell * a as i32);
                matrix_cell(right, corner, cell, self.agreement(a, b))?;
            }
        }
        Ok(())
    }
}

/// An agreement cell at `(cx, cy)`, shaded by tau (white at 1), with tau and the top-1 agreement.
fn matrix_cell<DB: DrawingBackend>(
    right: &Area<DB>,
    (cx, cy): (i32, i32),
    cell: i32,
    (t, top1): (f64, f64),
) -> DrawResult {
    let centred = |size| anchored(size, HPos::Center, VPos::Center);
    let shade = ((1.0 - t.clamp(-1.0, 1.0)) / 2.0 * 200.0) as u8;
    let colour = RGBColor(255 - shade / 3, 255 - shade, 255 - shade);
    right.draw(&Rectangle::new([(cx, cy), (cx + cell, cy + cell)], colour.filled())).map_err(err)?;
    right.draw(&Rectangle::new([(cx, cy), (cx + cell, cy + cell)], GREY.stroke_width(1))).map_err(err)?;
    right.draw(&Text::new(fixed(t, 2), (cx + cell / 2, cy + cell / 2 - 10), centred(17))).map_err(err)?;
    right
        .draw(&Text::new(format!("{:.0}%", top1 * 100.0), (cx + cell / 2, cy + cell / 2 + 14), centred(14)))
        .map_err(err)?;
    Ok(())
}

impl Figure for Baselines<'_> {
    fn size(&self) -> (u32, u32) {
        (1500, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        let (left, right) = self.layout(root)?;
        self.importance_bars(root, &left)?;
        self.agreement_matrix(&right)
    }
}

/// Writes every plot of `demo` to `dir`; returns the files written.
pub fn write_all(demo: &Demo, names: Names<'_>, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let f = names.features.len();
    let outputs = demo.steps.first().map_or(0, |s| s.outputs.len());
    let decision = Decision::for_outputs(outputs);
    let quantity = decision.label(names.actions);
    let deep: Vec<(f64, Vec<f64>, f64)> =
        demo.steps.iter().map(|s| decision.of(&s.deep, s.action, f)).collect();
    let exact: Vec<(usize, Vec<f64>)> = demo
        .steps
        .iter()
        .enumerate()
        .filter_map(|(k, s)| Some((k, decision.of(s.exact.as_ref()?, s.action, f).1)))
        .collect();
    let values: Vec<Vec<f64>> =
        demo.steps.iter().map(|s| s.state.iter().map(|v| f64::from(*v)).collect()).collect();
    let mut files = Vec::new();
    files.extend(save(
        &Summary {
            names,
            method: "DeepSHAP",
            quantity: quantity.clone(),
            phi: deep.iter().map(|d| d.1.clone()).collect(),
            values: values.clone(),
        },
        dir,
        "summary",
    )?);
    for step in force_steps(&deep) {
        let s = &demo.steps[step];
        let (base, phi, value) = deep[step].clone();
        files.extend(save(
            &Force {
                names,
                method: "DeepSHAP",
                quantity: quantity.clone(),
                step: s.step,
                action: s.action,
                state: values[step].clone(),
                base,
                phi,
                value,
            },
            dir,
            &format!("force_step{:03}", s.step),
        )?);
    }
    for i in 0..f {
        files.extend(save(
            &Trajectory {
                names,
                feature: i,
                quantity: quantity.clone(),
                phi: vec![
                    ("DeepSHAP", deep.iter().enumerate().map(|(k, d)| (k, d.1[i])).collect()),
                    ("exact Shapley", exact.iter().map(|(k, p)| (*k, p[i])).collect()),
                ],
                values: values.iter().map(|v| v[i]).collect(),
                actions: demo.steps.iter().map(|s| s.action).collect(),
            },
            dir,
            &format!("trajectory_{}", names.features[i]),
        )?);
    }
    files.extend(save(&Baselines { names, demo }, dir, "baselines")?);
    Ok(files)
}

/// The steps shown as force plots: the first, the most confident each way, and the last.
pub fn force_steps(deep: &[(f64, Vec<f64>, f64)]) -> Vec<usize> {
    if deep.is_empty() {
        return Vec::new();
    }
    let by = |better: fn(f64, f64) -> bool| {
        let mut best = 0;
        for (i, d) in deep.iter().enumerate() {
            if better(d.2, deep[best].2) {
                best = i;
            }
        }
        best
    };
    let mut steps = vec![0, by(|a, b| a > b), by(|a, b| a < b), deep.len() - 1];
    steps.sort_unstable();
    steps.dedup();
    steps
}
