//! Plots of explanations, for people: a summary (mean |attribution| per feature and a beeswarm
//! coloured by feature value), force plots of single decisions, trajectories of every feature
//! over an episode, and the baseline-sensitivity figure.
//!
//! Every figure is drawn once, generically over the plotters backend, and saved as SVG and as
//! PNG. The PNG text uses the DejaVu Sans font shipped in `host-sim/assets` (compiled in), so no
//! system font is needed.
//!
//! Plots show the decision quantity [`Decision`]: for two actions the margin of the second
//! output over the first (CartPole: logit(push right) - logit(push left), positive pushes
//! right), otherwise the chosen action's output. Both are additive: base + sum(phi) = value.

use crate::demo::{BASELINES, Demo, Explained};
use embex_io::error::{Error, Result};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
/// Pushes towards the second action (SHAP's red).
const RED: RGBColor = RGBColor(230, 35, 80);
/// Pushes towards the first action (SHAP's blue).
const BLUE: RGBColor = RGBColor(20, 130, 230);
const GREY: RGBColor = RGBColor(120, 120, 120);

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is compiled in and known to parse (tested); nothing to do on failure.
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

/// The explained quantity of a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Output 1 minus output 0.
    Margin,
    /// The chosen action's output.
    Chosen,
}

impl Decision {
    /// The quantity for a policy with `outputs` outputs.
    pub fn for_outputs(outputs: usize) -> Decision {
        if outputs == 2 { Decision::Margin } else { Decision::Chosen }
    }

    /// `(base, phi, value)` of the quantity.
    pub fn of(self, e: &Explained, action: usize, features: usize) -> (f64, Vec<f64>, f64) {
        let (j0, j1) = match self {
            Decision::Margin => (Some(0), 1),
            Decision::Chosen => (None, action),
        };
        let pick = |v: &[f32], j: usize| f64::from(v[j]);
        let row1 = e.row(j1, features);
        match j0 {
            Some(j0) => {
                let row0 = e.row(j0, features);
                (
                    pick(&e.base, j1) - pick(&e.base, j0),
                    row1.iter().zip(row0).map(|(a, b)| f64::from(*a) - f64::from(*b)).collect(),
                    pick(&e.prediction, j1) - pick(&e.prediction, j0),
                )
            }
            None => {
                (pick(&e.base, j1), row1.iter().map(|v| f64::from(*v)).collect(), pick(&e.prediction, j1))
            }
        }
    }

    /// Axis label of the quantity.
    pub fn label(self, actions: &[&str]) -> String {
        match self {
            Decision::Margin => format!(
                "logit({}) - logit({})",
                actions.get(1).copied().unwrap_or("1"),
                actions.first().copied().unwrap_or("0")
            ),
            Decision::Chosen => "output of the chosen action".to_string(),
        }
    }
}

/// Names the plots need.
#[derive(Debug, Clone, Copy)]
pub struct Names<'a> {
    /// Environment name (titles).
    pub env: &'a str,
    /// Features, in input order.
    pub features: &'a [&'a str],
    /// Actions, by index.
    pub actions: &'a [&'a str],
}

type DrawResult = std::result::Result<(), String>;
/// The pixel area a figure, or a panel of it, is drawn on.
type Area<DB> = DrawingArea<DB, Shift>;
/// A chart with an f64 axis each way.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A figure that can be drawn on any backend.
trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult;
}

/// Saves `fig` as `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the two paths.
fn save(fig: &impl Figure, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
    register_font();
    let (w, h) = fig.size();
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        fig.draw(&root).map_err(|e| Error::file(&svg_path, e))?;
        root.present().map_err(|e| Error::file(&svg_path, e))?;
    }
    embex_io::table::write_atomic(&svg_path, svg.as_bytes())?;

    let png_path = dir.join(format!("{stem}.png"));
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        fig.draw(&root).map_err(|e| Error::file(&png_path, e))?;
        root.present().map_err(|e| Error::file(&png_path, e))?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| Error::file(&png_path, e))?;
        writer.write_image_data(&rgb).map_err(|e| Error::file(&png_path, e))?;
    }
    embex_io::table::write_atomic(&png_path, &bytes)?;
    Ok(vec![svg_path, png_path])
}

fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&BLACK)
}

/// Pads a range so points do not sit on the frame.
fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = (hi - lo).abs().max(1e-6);
    (lo - 0.06 * span)..(hi + 0.06 * span)
}

/// SHAP's colour map from blue (low feature value) to red (high), `t` in `[0, 1]`.
fn value_colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    RGBColor(mix(0, 255), mix(138, 0), mix(255, 82))
}

/// Most labelled ticks per axis. plotters steps them by 1, 2 or 5 times a power of ten, so an
/// axis gets 4 to 10, each with a grid line: enough to read values off, few enough to stay quiet.
const TICKS: usize = 10;

/// The grid lines' colour: light enough that bars and points stand out.
const GRID: RGBColor = RGBColor(232, 232, 232);

/// The grid every chart uses: a light line at each labelled tick and no minor lines.
fn light_grid<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.max_light_lines(0).bold_line_style(GRID).x_labels(TICKS).y_labels(TICKS)
}

/// Tick labels for an axis over `range`: every tick with the decimals that the step plotters
/// picks for [`TICKS`] needs, and `0` for a value that rounds to zero (never `-0.0`).
fn tick_labels(range: &std::ops::Range<f64>) -> impl Fn(&f64) -> String + use<> {
    let ticks = RangedCoordf64::from(range.clone()).key_points(TICKS);
    let step = match ticks.as_slice() {
        [a, b, ..] => (b - a).abs(),
        _ => (range.end - range.start).abs(),
    };
    // A step of 5, 2 or 1 times 10^-d needs d decimals.
    let decimals = if step.is_finite() && step > 0.0 {
        (-step.log10() - 1e-9).ceil().clamp(0.0, 9.0) as usize
    } else {
        3
    };
    move |v| tick_label(*v, decimals)
}

/// `v` with `decimals` decimals, or `0` where that would print zero with or without a sign.
fn tick_label(v: f64, decimals: usize) -> String {
    let s = fixed(v, decimals);
    if is_zero(&s) { "0".to_string() } else { s }
}

/// `v` with `decimals` decimals, without a sign where it prints as zero (never `-0.000`).
fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(zero) if is_zero(zero) => zero.to_string(),
        _ => s,
    }
}

/// [`fixed`] with a `+` before a positive value.
fn signed(v: f64, decimals: usize) -> String {
    let s = fixed(v, decimals);
    if s.starts_with('-') || is_zero(&s) { s } else { format!("+{s}") }
}

/// Whether a formatted number is all zeros (ignoring a sign).
fn is_zero(s: &str) -> bool {
    s.trim_start_matches('-').bytes().all(|c| c == b'0' || c == b'.')
}

/// A text style of `size` anchored at `h`, `v` of its position.
fn anchored(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size).pos(Pos::new(h, v))
}

/// Draws feature names right-aligned left of the plot, one per row `0..n` (row 0 at the top).
fn row_labels<DB: DrawingBackend>(
    root: &Area<DB>,
    chart: &Chart<'_, DB>,
    x_left: f64,
    labels: &[String],
) -> DrawResult {
    let style = anchored(15, HPos::Right, VPos::Center);
    for (i, name) in labels.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(x_left, i as f64));
        root.draw(&Text::new(name.clone(), (px - 8, py), style.clone())).map_err(err)?;
    }
    Ok(())
}

/// The summary plot: mean |phi| per feature (bars) and every step's phi (beeswarm).
pub struct Summary<'a> {
    /// Names.
    pub names: Names<'a>,
    /// Method name for the title.
    pub method: &'a str,
    /// Quantity label.
    pub quantity: String,
    /// `phi[step][feature]`.
    pub phi: Vec<Vec<f64>>,
    /// `values[step][feature]`.
    pub values: Vec<Vec<f64>>,
}

impl Summary<'_> {
    /// Saves the plot as `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the two paths.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
        save(self, dir, stem)
    }

    fn order(&self) -> Vec<(usize, f64)> {
        let n = self.phi.len().max(1) as f64;
        let mut imp: Vec<(usize, f64)> = (0..self.names.features.len())
            .map(|i| (i, self.phi.iter().map(|p| p[i].abs()).sum::<f64>() / n))
            .collect();
        imp.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        imp
    }

    /// Clears the canvas, draws the title; returns the bars', beeswarm's and colour bar's areas.
    fn layout<DB: DrawingBackend>(&self, root: &Area<DB>) -> std::result::Result<[Area<DB>; 3], String> {
        root.fill(&WHITE).map_err(err)?;
        let title = format!(
            "{}: {} attributions over one episode ({} steps)",
            self.names.env,
            self.method,
            self.phi.len()
        );
        let root_t = root.titled(&title, font(24)).map_err(err)?;
        let (bars, rest) = root_t.split_horizontally(560);
        let (swarm, legend) = rest.split_horizontally(760);
        Ok([bars, swarm, legend])
    }

    /// Left panel: mean |phi| per feature in `order` as bars, largest on top, each with its value.
    fn bars<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        area: &Area<DB>,
        order: &[(usize, f64)],
        labels: &[String],
    ) -> DrawResult {
        let n = order.len() as f64;
        let max = order.iter().map(|o| o.1).fold(0.0, f64::max).max(1e-9);
        let x = 0.0..max * 1.15;
        let x_ticks = tick_labels(&x);
        let mut chart = ChartBuilder::on(area)
            .margin(20)
            .margin_left(210)
            .x_label_area_size(55)
            .caption("mean |attribution| per feature", font(18))
            .build_cartesian_2d(x, (n - 0.5)..-0.5)
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_label_formatter(&x_ticks)
            .disable_y_mesh()
            .disable_y_axis()
            .x_desc(format!("mean |phi| ({})", self.quantity))
            .label_style(font(14))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(order.iter().enumerate().map(|(row, (_, v))| {
                let y = row as f64;
                Rectangle::new([(0.0, y - 0.32), (*v, y + 0.32)], GREY.mix(0.8).filled())
            }))
            .map_err(err)?;
        chart
            .draw_series(order.iter().enumerate().map(|(row, (_, v))| {
                let label = Text::new(format!("{v:.3}"), (6, 0), anchored(13, HPos::Left, VPos::Center));
                EmptyElement::at((*v, row as f64)) + label
            }))
            .map_err(err)?;
        row_labels(root, &chart, 0.0, labels)
    }

    /// The smallest and the largest phi of any step and feature, widened to take in 0.
    fn phi_range(&self) -> (f64, f64) {
        let all = self.phi.iter().flatten().copied();
        let lo = all.clone().fold(f64::INFINITY, f64::min).min(0.0);
        let hi = all.fold(f64::NEG_INFINITY, f64::max).max(0.0);
        (lo, hi)
    }

    /// Right panel: one beeswarm row per feature in `order`, a dot per step at its phi.
    fn beeswarm<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        area: &Area<DB>,
        order: &[(usize, f64)],
        labels: &[String],
    ) -> DrawResult {
        let n = order.len() as f64;
        let (lo, hi) = self.phi_range();
        let x_ticks = tick_labels(&padded(lo, hi));
        let mut chart = ChartBuilder::on(area)
            .margin(20)
            .margin_left(210)
            .x_label_area_size(55)
            .caption("attribution of every step, coloured by feature value", font(18))
            .build_cartesian_2d(padded(lo, hi), (n - 0.5)..-0.5)
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_label_formatter(&x_ticks)
            .disable_y_mesh()
            .disable_y_axis()
            .x_desc(format!("phi: {} (pushes the value up >0)", self.quantity))
            .label_style(font(14))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, -0.5), (0.0, n - 0.5)],
                GREY.stroke_width(1),
            )))
            .map_err(err)?;
        let span = (hi - lo).max(1e-9);
        for (row, (i, _)) in order.iter().enumerate() {
            self.swarm_row(&mut chart, row, *i, lo, span)?;
        }
        row_labels(root, &chart, padded(lo, hi).start, labels)
    }

    /// Beeswarm row `row`: feature `i`'s phi per step, blue (its lowest value) to red (highest).
    fn swarm_row<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        row: usize,
        i: usize,
        lo: f64,
        span: f64,
    ) -> DrawResult {
        let vals: Vec<f64> = self.values.iter().map(|v| v[i]).collect();
        let (vmin, vmax) =
            vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        let offsets = swarm(&self.phi.iter().map(|p| p[i]).collect::<Vec<_>>(), lo, span);
        chart
            .draw_series(self.phi.iter().zip(&vals).zip(offsets).map(|((p, v), dy)| {
                let t = if vmax > vmin { (v - vmin) / (vmax - vmin) } else { 0.5 };
                Circle::new((p[i], row as f64 + dy), 3, value_colour(t).mix(0.85).filled())
            }))
            .map_err(err)?;
        Ok(())
    }
}

impl Figure for Summary<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 160 + 70 * self.names.features.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        let [bars, swarm, legend] = self.layout(root)?;
        let order = self.order();
        let labels: Vec<String> = order.iter().map(|(i, _)| self.names.features[*i].to_string()).collect();
        self.bars(root, &bars, &order, &labels)?;
        self.beeswarm(root, &swarm, &order, &labels)?;
        colour_bar(&legend)
    }
}

/// Width of the colour bar, pixels.
const BAR_WIDTH: i32 = 18;

/// Where the colour bar sits in a legend area `h` pixels tall: `(left, top, bottom)`, bottom
/// exclusive.
fn colour_bar_span(h: u32) -> (i32, i32, i32) {
    (20, 80, h as i32 - 90)
}

/// The colour bar of the summary plot in `legend`: feature value from low (bottom) to high (top).
///
/// Bands of colour tile `top..bottom` exactly (at most 256, one per shade the 8-bit colour
/// map has, never thinner than a pixel), so neither backend leaves a gap at any size; each band
/// reaches one pixel into the next so that anti-aliasing SVG viewers show no seams.
fn colour_bar<DB: DrawingBackend>(legend: &Area<DB>) -> DrawResult {
    let (_, h) = legend.dim_in_pixel();
    let (x0, top, bottom) = colour_bar_span(h);
    let height = bottom - top;
    let bands = height.min(256);
    let edge = |k: i32| top + height * k / bands.max(1);
    for k in 0..bands {
        let (y0, y1) = (edge(k), (edge(k + 1) + 1).min(bottom));
        // The top band is the highest value's colour, the bottom band the lowest's.
        let t = if bands > 1 { 1.0 - f64::from(k) / f64::from(bands - 1) } else { 0.5 };
        legend
            .draw(&Rectangle::new([(x0, y0), (x0 + BAR_WIDTH, y1)], value_colour(t).filled()))
            .map_err(err)?;
    }
    legend.draw(&Text::new("high", (x0 + 24, top - 6), font(14))).map_err(err)?;
    legend.draw(&Text::new("low", (x0 + 24, bottom - 6), font(14))).map_err(err)?;
    legend.draw(&Text::new("feature", (x0 - 6, top - 46), font(14))).map_err(err)?;
    legend.draw(&Text::new("value", (x0 - 6, top - 28), font(14))).map_err(err)?;
    Ok(())
}

/// Vertical offsets for a beeswarm row: points in the same x bin are stacked alternately up and
/// down, 0.035 of a row apart, or closer where the fullest bin would otherwise pass +-0.4 (so a
/// dense row shows its density instead of flattening against its edges).
fn swarm(xs: &[f64], lo: f64, span: f64) -> Vec<f64> {
    const BINS: f64 = 90.0;
    const GAP: f64 = 0.035;
    const HALF_ROW: f64 = 0.4;
    let mut count = std::collections::HashMap::<i64, usize>::new();
    let levels: Vec<f64> = xs
        .iter()
        .map(|x| {
            let bin = ((x - lo) / span * BINS).floor() as i64;
            let k = count.entry(bin).or_insert(0);
            let level = (*k).div_ceil(2) as f64;
            let sign = if *k % 2 == 1 { -1.0 } else { 1.0 };
            *k += 1;
            sign * level
        })
        .collect();
    let widest = levels.iter().fold(0.0, |m: f64, l| m.max(l.abs()));
    let gap = if widest * GAP > HALF_ROW { HALF_ROW / widest } else { GAP };
    levels.iter().map(|l| l * gap).collect()
}

/// A force (waterfall) plot of one decision: from the base value, each feature's push, to the
/// output.
pub struct Force<'a> {
    /// Names.
    pub names: Names<'a>,
    /// Method name.
    pub method: &'a str,
    /// Quantity label.
    pub quantity: String,
    /// Step number.
    pub step: usize,
    /// Action taken.
    pub action: usize,
    /// Feature values.
    pub state: Vec<f64>,
    /// Base value.
    pub base: f64,
    /// Attributions.
    pub phi: Vec<f64>,
    /// The output.
    pub value: f64,
}

/// A waterfall row: feature index, where its bar starts and where it ends.
type Bar = (usize, f64, f64);

impl Force<'_> {
    /// Saves the plot as `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the two paths.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
        save(self, dir, stem)
    }

    /// Clears the canvas, draws the title; returns the plot area and the footnote strip below it.
    fn layout<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
    ) -> std::result::Result<(Area<DB>, Area<DB>), String> {
        root.fill(&WHITE).map_err(err)?;
        let action = self.names.actions.get(self.action).copied().unwrap_or("?");
        let title = format!(
            "{} step {}: the policy chose {action} ({} attributions)",
            self.names.env, self.step, self.method
        );
        let root_t = root.titled(&title, font(24)).map_err(err)?;
        Ok(root_t.split_vertically(root_t.dim_in_pixel().1 - 50))
    }

    /// The rows, largest |phi| first, each starting where the one above ended (first: the base).
    fn waterfall(&self) -> Vec<Bar> {
        let mut order: Vec<usize> = (0..self.phi.len()).collect();
        order.sort_by(|a, b| self.phi[*b].abs().total_cmp(&self.phi[*a].abs()).then(a.cmp(b)));
        let mut cum = self.base;
        let mut bars = Vec::new();
        for &i in &order {
            bars.push((i, cum, cum + self.phi[i]));
            cum += self.phi[i];
        }
        bars
    }

    /// The x range: every bar end, base and output, with room either side for an outside label.
    fn x_range(&self, bars: &[Bar]) -> std::ops::Range<f64> {
        let ends = || bars.iter().flat_map(|b| [b.1, b.2]).chain([self.base, self.value]);
        let lo = ends().fold(f64::INFINITY, f64::min);
        let hi = ends().fold(f64::NEG_INFINITY, f64::max);
        let x = padded(lo, hi);
        let room = 0.08 * (x.end - x.start);
        x.start - room..x.end + room
    }

    /// The chart over `x` with `rows` rows, its grid and its x axis.
    fn axes<'p, DB: DrawingBackend>(
        &self,
        plot: &'p Area<DB>,
        x: std::ops::Range<f64>,
        rows: usize,
    ) -> std::result::Result<Chart<'p, DB>, String> {
        let n = rows as f64;
        let x_ticks = tick_labels(&x);
        let mut chart = ChartBuilder::on(plot)
            .margin(20)
            .margin_left(300)
            .margin_top(60)
            .x_label_area_size(55)
            .build_cartesian_2d(x, (n - 0.5)..-0.5)
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_label_formatter(&x_ticks)
            .disable_y_mesh()
            .disable_y_axis()
            .x_desc(self.quantity.clone())
            .label_style(font(14))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        Ok(chart)
    }

    /// The base value and the output as vertical lines over `rows` rows, labelled above the plot.
    fn reference_lines<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        chart: &mut Chart<'_, DB>,
        rows: usize,
    ) -> DrawResult {
        let n = rows as f64;
        for (value, label, colour) in [
            (self.base, format!("base value {}", fixed(self.base, 3)), GREY),
            (self.value, format!("output {}", fixed(self.value, 3)), BLACK),
        ] {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(value, -0.5), (value, n - 0.5)],
                    colour.stroke_width(2),
                )))
                .map_err(err)?;
            let (px, py) = chart.backend_coord(&(value, -0.5));
            let style = anchored(15, HPos::Center, VPos::Bottom);
            // Two lines of labels, so the two never overlap however close the values are.
            let dy = if label.starts_with("base") { 24 } else { 4 };
            root.draw(&Text::new(label, (px, py - dy), style)).map_err(err)?;
        }
        Ok(())
    }

    /// Each row's bar, red where phi raises the value and blue where it lowers it, with its phi.
    fn bars<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        chart: &mut Chart<'_, DB>,
        bars: &[Bar],
    ) -> DrawResult {
        for (row, &(i, from, to)) in bars.iter().enumerate() {
            let y = row as f64;
            let colour = if to >= from { RED } else { BLUE };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(from, y - 0.3), (to, y + 0.3)],
                    colour.filled(),
                )))
                .map_err(err)?;
            let ends = (chart.backend_coord(&(from, y)), chart.backend_coord(&(to, y)));
            bar_label(root, ends, signed(self.phi[i], 3), colour)?;
        }
        Ok(())
    }

    /// The line below the plot that says which colour pushes which way.
    fn footnote<DB: DrawingBackend>(&self, foot: &Area<DB>) -> DrawResult {
        let legend = match self.names.actions {
            [a, b] => format!("red: pushes towards {b}; blue: pushes towards {a}"),
            _ => "red: raises the chosen action's output; blue: lowers it".to_string(),
        };
        foot.draw(&Text::new(legend, (300, 10), font(16))).map_err(err)?;
        Ok(())
    }
}

impl Figure for Force<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 260 + 70 * self.phi.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        let (plot, foot) = self.layout(root)?;
        let bars = self.waterfall();
        let x = self.x_range(&bars);
        let mut chart = self.axes(&plot, x.clone(), bars.len())?;
        self.reference_lines(root, &mut chart, bars.len())?;
        self.bars(root, &mut chart, &bars)?;
        let labels: Vec<String> = bars
            .iter()
            .map(|(i, _, _)| format!("{} = {}", self.names.features[*i], fixed(self.state[*i], 3)))
            .collect();
        row_labels(root, &chart, x.start, &labels)?;
        self.footnote(&foot)
    }
}

/// Labels the bar from pixel `from` to `to`: inside if it fits, else past its end on a white patch.
///
/// The patch keeps a reference line behind the label from running through its digits.
fn bar_label<DB: DrawingBackend>(
    root: &Area<DB>,
    (from, to): ((i32, i32), (i32, i32)),
    text: String,
    colour: RGBColor,
) -> DrawResult {
    let inside = anchored(14, HPos::Center, VPos::Center).color(&WHITE);
    let (w, h) = root.estimate_text_size(&text, &inside).map_err(err)?;
    let (w, h) = (w as i32, h as i32);
    let y = from.1;
    if (to.0 - from.0).abs() >= w + 12 {
        return root.draw(&Text::new(text, ((from.0 + to.0) / 2, y), inside)).map_err(err);
    }
    let (x, h_pos) = if to.0 >= from.0 { (to.0 + 6, HPos::Left) } else { (to.0 - 6, HPos::Right) };
    let left = if to.0 >= from.0 { x } else { x - w };
    root.draw(&Rectangle::new([(left - 3, y - h / 2 - 3), (left + w + 3, y + h / 2 + 3)], WHITE.filled()))
        .map_err(err)?;
    root.draw(&Text::new(text, (x, y), anchored(14, h_pos, VPos::Center).color(&colour))).map_err(err)
}

/// One feature over the episode: its attribution (top) and its value (bottom) at every step.
pub struct Trajectory<'a> {
    /// Names.
    pub names: Names<'a>,
    /// Feature index.
    pub feature: usize,
    /// Quantity label.
    pub quantity: String,
    /// `(method, (step, phi))` for the steps the method explained.
    pub phi: Vec<(&'a str, Vec<(usize, f64)>)>,
    /// Value per step.
    pub values: Vec<f64>,
    /// Action per step.
    pub actions: Vec<usize>,
}

impl Trajectory<'_> {
    /// Clears the canvas, draws the title; returns the attribution panel and the value panel.
    fn layout<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
    ) -> std::result::Result<(Area<DB>, Area<DB>), String> {
        root.fill(&WHITE).map_err(err)?;
        let name = self.names.features[self.feature];
        let title = format!("{}: {name} over the explained episode", self.names.env);
        let root_t = root.titled(&title, font(24)).map_err(err)?;
        Ok(root_t.split_vertically(400))
    }

    /// A panel's caption over `area`; returns the area below it, for [`Trajectory::panel`].
    fn caption<DB: DrawingBackend>(area: &Area<DB>, caption: &str) -> std::result::Result<Area<DB>, String> {
        captioned(area, caption, 17, 15, (15, 30))
    }

    /// A chart over every step and `y` below a [`Trajectory::caption`], with a legend row's room.
    fn panel<'p, DB: DrawingBackend>(
        &self,
        below: &'p Area<DB>,
        y: std::ops::Range<f64>,
        y_desc: &str,
    ) -> std::result::Result<Chart<'p, DB>, String> {
        let steps = self.values.len().max(1) as f64;
        let y_ticks = tick_labels(&y);
        let mut chart = ChartBuilder::on(below)
            .margin_top(LEGEND_ROW)
            .margin_bottom(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..steps, y)
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_desc("step")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&y_ticks)
            .y_desc(y_desc)
            .label_style(font(13))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        Ok(chart)
    }

    /// Top panel: the feature's phi per step, one line per method (the first thick and red).
    fn attribution_panel<DB: DrawingBackend>(&self, area: &Area<DB>) -> DrawResult {
        let name = self.names.features[self.feature];
        let steps = self.values.len().max(1) as f64;
        let all = self.phi.iter().flat_map(|p| p.1.iter().map(|v| v.1));
        let lo = all.clone().fold(0.0, f64::min);
        let hi = all.fold(0.0, f64::max);
        let below = Self::caption(area, &format!("attribution of {name} to {}", self.quantity))?;
        let mut chart = self.panel(&below, padded(lo, hi), "phi")?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (steps, 0.0)],
                GREY.stroke_width(1),
            )))
            .map_err(err)?;
        let mut entries = Vec::new();
        for (k, (method, phi)) in self.phi.iter().enumerate() {
            entries.push(self.method_series(&mut chart, k, method, phi)?);
        }
        legend_above(&below, &chart, &entries)
    }

    /// The `k`-th method's phi as a line (dotted where sparse); returns its legend entry.
    fn method_series<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        k: usize,
        method: &str,
        phi: &[(usize, f64)],
    ) -> std::result::Result<(String, Mark), String> {
        let colour = if k == 0 { RED } else { BLACK };
        let width = if k == 0 { 3 } else { 1 };
        let sparse = phi.len() < self.values.len();
        let label = if sparse {
            format!("{method} ({} of {} steps)", phi.len(), self.values.len())
        } else {
            method.to_string()
        };
        chart
            .draw_series(LineSeries::new(
                phi.iter().map(|(s, v)| (*s as f64, *v)),
                colour.stroke_width(width),
            ))
            .map_err(err)?;
        if sparse {
            chart
                .draw_series(phi.iter().map(|(s, v)| Circle::new((*s as f64, *v), 3, colour.filled())))
                .map_err(err)?;
        }
        Ok((label, Mark::Line { colour, width, dot: sparse }))
    }

    /// Bottom panel: the feature's value per step, with a dot per step coloured by the action.
    fn value_panel<DB: DrawingBackend>(&self, area: &Area<DB>) -> DrawResult {
        let name = self.names.features[self.feature];
        let lo = self.values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let below = Self::caption(area, &format!("value of {name} (dots: action taken)"))?;
        let mut chart = self.panel(&below, padded(lo, hi), name)?;
        chart
            .draw_series(LineSeries::new(
                self.values.iter().enumerate().map(|(s, v)| (s as f64, *v)),
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
        for a in 0..self.names.actions.len() {
            let colour = action_colour(a, self.names.actions.len());
            chart
                .draw_series(
                    self.values
                        .iter()
                        .zip(&self.actions)
                        .enumerate()
                        .filter(|(_, (_, act))| **act == a)
                        .map(|(s, (v, _))| Circle::new((s as f64, *v), 2, colour.filled())),
                )
                .map_err(err)?;
        }
        let entries: Vec<(String, Mark)> = (self.names.actions.iter().enumerate())
            .map(|(a, action)| (action.to_string(), Mark::Dot(action_colour(a, self.names.actions.len()))))
            .collect();
        legend_above(&below, &chart, &entries)
    }
}

/// Pixels between a chart's caption and its plot, where its legend row goes.
const LEGEND_ROW: u32 = 40;

/// The sample drawn before a legend entry's text.
#[derive(Debug, Clone, Copy)]
enum Mark {
    /// A line segment `width` pixels thick, with a dot in its middle if `dot`.
    Line { colour: RGBColor, width: u32, dot: bool },
    /// A dot.
    Dot(RGBColor),
    /// A small filled square.
    Block(RGBColor),
}

/// Draws `caption` in `size` points centred over `area` less `top`, `left` and `right` pixels of
/// margin (where plotters puts a chart's own caption); returns the area below the caption.
fn captioned<DB: DrawingBackend>(
    area: &Area<DB>,
    caption: &str,
    size: u32,
    top: i32,
    (left, right): (i32, i32),
) -> std::result::Result<Area<DB>, String> {
    area.margin(top, 0, left, right).titled(caption, font(size)).map_err(err)
}

/// Draws `entries` in one row above `chart`'s plot, starting at its left edge, in the gap of
/// [`LEGEND_ROW`] pixels that the chart leaves below its caption, so no entry covers data.
fn legend_above<DB: DrawingBackend>(
    area: &Area<DB>,
    chart: &Chart<'_, DB>,
    entries: &[(String, Mark)],
) -> DrawResult {
    let (px, py) = chart.plotting_area().get_base_pixel();
    let (ax, ay) = area.get_base_pixel();
    let (mut x, y) = (px - ax, py - ay - LEGEND_ROW as i32 / 2);
    let style = anchored(14, HPos::Left, VPos::Center);
    for (label, mark) in entries {
        match *mark {
            Mark::Line { colour, width, dot } => {
                area.draw(&PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(width)))
                    .map_err(err)?;
                if dot {
                    area.draw(&Circle::new((x + 11, y), 3, colour.filled())).map_err(err)?;
                }
            }
            Mark::Dot(colour) => area.draw(&Circle::new((x + 11, y), 4, colour.filled())).map_err(err)?,
            Mark::Block(colour) => {
                area.draw(&Rectangle::new([(x + 4, y - 7), (x + 18, y + 7)], colour.filled())).map_err(err)?
            }
        }
        area.draw(&Text::new(label.clone(), (x + 28, y), style.clone())).map_err(err)?;
        let (w, _) = area.estimate_text_size(label, &style).map_err(err)?;
        x += 28 + w as i32 + 28;
    }
    Ok(())
}

impl Figure for Trajectory<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        let (top, bottom) = self.layout(root)?;
        self.attribution_panel(&top)?;
        self.value_panel(&bottom)
    }
}

/// The dot colour of action `a` of `count`: SHAP's blue and red for two actions, otherwise a
/// palette that tells four apart (grey for the first, the no-op).
fn action_colour(a: usize, count: usize) -> RGBColor {
    if count == 2 {
        return if a == 0 { BLUE } else { RED };
    }
    const PALETTE: [RGBColor; 4] =
        [RGBColor(150, 150, 150), BLUE, RGBColor(240, 140, 0), RGBColor(20, 160, 60)];
    PALETTE[a % PALETTE.len()]
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_that_rounds_to_zero_prints_0() {
        assert_eq!(tick_label(-1.3877787807814457e-17, 1), "0");
        assert_eq!(tick_label(-0.04, 1), "0");
        assert_eq!(tick_label(0.0, 2), "0");
        assert_eq!(tick_label(-0.0, 0), "0");
        assert_eq!(tick_label(-0.05, 1), "-0.1");
        assert_eq!(tick_label(0.30000000000000004, 1), "0.3");
        assert_eq!(tick_label(-2.0, 0), "-2");
    }

    #[test]
    fn a_value_label_that_rounds_to_zero_has_no_sign() {
        assert_eq!(fixed(-0.0004, 3), "0.000");
        assert_eq!(fixed(-0.0, 2), "0.00");
        assert_eq!(fixed(-0.0006, 3), "-0.001");
        assert_eq!(signed(-0.0004, 3), "0.000");
        assert_eq!(signed(0.0004, 3), "0.000");
        assert_eq!(signed(0.931, 3), "+0.931");
        assert_eq!(signed(-0.829, 3), "-0.829");
    }

    #[test]
    fn every_tick_of_an_axis_has_the_decimals_of_its_step_and_zero_is_0() {
        use plotters::coord::ranged1d::ValueFormatter;
        // Axes of the demos' plots: a phi axis of a LunarLander trajectory, the LunarLander
        // beeswarm, a CartPole value axis, a bar chart's.
        let cases = [
            (
                padded(-0.51, 1.05),
                ["-0.6", "-0.4", "-0.2", "0", "0.2", "0.4", "0.6", "0.8", "1.0"].as_slice(),
            ),
            (padded(-10.2, 8.8), &["-10", "-8", "-6", "-4", "-2", "0", "2", "4", "6", "8"]),
            (padded(-0.026, 0.033), &["-0.02", "-0.01", "0", "0.01", "0.02", "0.03"]),
            (0.0..2.3, &["0", "0.5", "1.0", "1.5", "2.0"]),
        ];
        for (range, want) in cases.clone() {
            let format = tick_labels(&range);
            let ticks = RangedCoordf64::from(range.clone()).key_points(TICKS);
            let got: Vec<String> = ticks.iter().map(format).collect();
            assert_eq!(got, want, "{range:?}");
        }
        // The first axis's zero tick is a hair below zero: plotters' own labels print "-0.0".
        let ticks = RangedCoordf64::from(cases[0].0.clone()).key_points(TICKS);
        assert!(ticks.iter().any(|t| RangedCoordf64::format(t) == "-0.0"));
    }

    #[test]
    fn a_beeswarm_row_stays_within_its_row_and_keeps_its_spacing_when_sparse() {
        // Three points in one bin: one on the row, one above, one below, 0.035 apart.
        assert_eq!(swarm(&[0.5, 0.5, 0.5], 0.0, 1.0), [0.0, -0.035, 0.035]);
        // A thousand in one bin fill the row to its edges without piling up on them.
        let dense = swarm(&[0.5; 1000], 0.0, 1.0);
        let (min, max) = dense.iter().fold((0.0f64, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
        assert!((min + 0.4).abs() < 1e-9 && max <= 0.4 && max > 0.39, "{min} {max}");
        // No pile-up on the edge: a single point sits at the lowest offset.
        assert_eq!(dense.iter().filter(|v| (**v - min).abs() < 1e-9).count(), 1);
    }

    /// Legend heights from the smallest summary plot up to one far taller than any demo draws.
    const HEIGHTS: [u32; 7] = [200, 333, 410, 517, 720, 1181, 3001];

    #[test]
    fn the_colour_bar_has_no_gap_in_svg_at_any_height() {
        register_font();
        for h in HEIGHTS {
            let (x0, top, bottom) = colour_bar_span(h);
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (80, h)).into_drawing_area();
                colour_bar(&root).unwrap();
                root.present().unwrap();
            }
            let doc = roxmltree::Document::parse(&svg).unwrap();
            let int = |n: &roxmltree::Node, a: &str| n.attribute(a).unwrap().parse::<i32>().unwrap();
            let mut bands: Vec<(i32, i32)> = doc
                .descendants()
                .filter(|n| n.has_tag_name("rect"))
                .map(|n| {
                    assert_eq!((int(&n, "x"), int(&n, "width")), (x0, BAR_WIDTH), "height {h}");
                    (int(&n, "y"), int(&n, "y") + int(&n, "height"))
                })
                .collect();
            bands.sort_unstable();
            assert_eq!(bands.first().map(|b| b.0), Some(top), "height {h}");
            assert_eq!(bands.iter().map(|b| b.1).max(), Some(bottom), "height {h}");
            for pair in bands.windows(2) {
                assert!(pair[1].0 <= pair[0].1, "height {h}: gap between {:?} and {:?}", pair[0], pair[1]);
            }
        }
    }

    #[test]
    fn the_colour_bar_has_no_gap_in_png_at_any_height() {
        register_font();
        for h in HEIGHTS {
            let (x0, top, bottom) = colour_bar_span(h);
            let w = 80u32;
            let mut rgb = vec![255u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                colour_bar(&root).unwrap();
                root.present().unwrap();
            }
            let pixel = |x: i32, y: i32| {
                let at = ((y as u32 * w + x as u32) * 3) as usize;
                (rgb[at], rgb[at + 1], rgb[at + 2])
            };
            for x in [x0, x0 + BAR_WIDTH / 2, x0 + BAR_WIDTH - 1] {
                assert_eq!(pixel(x, top - 1), (255, 255, 255), "height {h}: above the bar");
                assert_eq!(pixel(x, bottom), (255, 255, 255), "height {h}: below the bar");
                // Red (the high end) fades from top to bottom with no white row between.
                let mut red = u8::MAX;
                for y in top..bottom {
                    let p = pixel(x, y);
                    assert_ne!(p, (255, 255, 255), "height {h}: gap at row {y}");
                    assert!(p.0 <= red, "height {h}: row {y} redder than the row above");
                    red = p.0;
                }
                let rgb = |c: RGBColor| (c.0, c.1, c.2);
                assert_eq!(pixel(x, top), rgb(value_colour(1.0)), "height {h}: top");
                assert_eq!(pixel(x, bottom - 1), rgb(value_colour(0.0)), "height {h}: bottom");
            }
        }
    }
}

/// Coverage against clutter density, one line per method with ±1 sd bars (the form of the
/// thesis's Fig. 7.4).
#[derive(Debug, Clone)]
pub struct CoveragePlot<'a> {
    /// Clutter densities (x).
    pub gammas: &'a [f64],
    /// Per method: name and (mean, sd) per gamma, in [0, 1].
    pub methods: &'a [(&'a str, Vec<(f64, f64)>)],
}

impl CoveragePlot<'_> {
    /// Saves `coverage_gamma.svg` / `.png` in `dir`.
    pub fn save(&self, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
        save(self, dir, "coverage_gamma")
    }
}

impl Figure for CoveragePlot<'_> {
    fn size(&self) -> (u32, u32) {
        (800, 520)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let n = self.gammas.len();
        let mut chart = ChartBuilder::on(root)
            .caption("FourRooms: coverage after 60 steps against clutter", font(22))
            .margin(16)
            .x_label_area_size(46)
            .y_label_area_size(62)
            .build_cartesian_2d(-0.4f64..(n as f64 - 0.6), 0.0f64..100.0)
            .map_err(err)?;
        let gammas = self.gammas.to_vec();
        chart
            .configure_mesh()
            .x_labels(n)
            .x_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 {
                    gammas.get(i as usize).map_or(String::new(), |g| format!("{g}"))
                } else {
                    String::new()
                }
            })
            .x_desc("clutter density gamma")
            .y_desc("coverage of the reachable free cells (%)")
            .label_style(font(15))
            .axis_desc_style(font(16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for (k, (name, points)) in self.methods.iter().enumerate() {
            let colour = if k == 0 { BLUE } else { RED };
            let dx = (k as f64 - 0.5) * 0.08;
            let xy: Vec<(f64, f64)> =
                points.iter().enumerate().map(|(i, p)| (i as f64 + dx, 100.0 * p.0)).collect();
            chart
                .draw_series(LineSeries::new(xy.clone(), colour.stroke_width(2)))
                .map_err(err)?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(xy.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(err)?;
            for (i, p) in points.iter().enumerate() {
                let x = i as f64 + dx;
                let (lo, hi) = ((100.0 * (p.0 - p.1)).max(0.0), (100.0 * (p.0 + p.1)).min(100.0));
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, lo), (x, hi)],
                        colour.stroke_width(1),
                    )))
                    .map_err(err)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .label_font(font(15))
            .background_style(WHITE.mix(0.9))
            .border_style(GREY)
            .draw()
            .map_err(err)
    }
}

/// One map cell as the map plot draws it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapCell {
    /// Not seen.
    Unknown,
    /// Seen, free.
    Free,
    /// Seen, blocked (wall or clutter).
    Blocked,
}

impl MapCell {
    /// A true map's cells, row-major: blocked or free (nothing is unknown on it).
    pub fn of_truth<const W: usize, const H: usize, const N: usize>(
        g: &embex_tasks::nav::grid::Grid<W, H, N>,
    ) -> Vec<MapCell> {
        use embex_tasks::nav::grid::CellKind;
        (0..g.len())
            .filter_map(|k| g.cell(k))
            .map(|c| if g.get(c) == Some(CellKind::Blocked) { MapCell::Blocked } else { MapCell::Free })
            .collect()
    }
}

/// The agent's belief map with its trajectory, the frontiers of one decision and the chosen one
/// (the form of the thesis's Figs. 7.1-7.2).
#[derive(Debug, Clone)]
pub struct MapPlot<'a> {
    /// Title.
    pub title: &'a str,
    /// Cells, row-major, `width` per row.
    pub cells: &'a [MapCell],
    /// Cells per row.
    pub width: usize,
    /// The agent's cells so far, in order.
    pub trajectory: &'a [(u16, u16)],
    /// Frontier representatives considered at the decision.
    pub frontiers: &'a [(u16, u16)],
    /// The chosen frontier.
    pub chosen: (u16, u16),
}

impl MapPlot<'_> {
    /// Saves `<stem>.svg` / `.png` in `dir`.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
        save(self, dir, stem)
    }
}

impl Figure for MapPlot<'_> {
    fn size(&self) -> (u32, u32) {
        (640, 680)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let w = self.width.max(1);
        let h = self.cells.len().div_ceil(w).max(1);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, font(18))
            .margin(14)
            .build_cartesian_2d(0f64..w as f64, h as f64..0f64)
            .map_err(err)?;
        chart
            .draw_series(self.cells.iter().enumerate().map(|(i, c)| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let colour = match c {
                    MapCell::Unknown => RGBColor(200, 200, 200),
                    MapCell::Free => WHITE,
                    MapCell::Blocked => RGBColor(40, 40, 40),
                };
                Rectangle::new([(x, y), (x + 1.0, y + 1.0)], colour.filled())
            }))
            .map_err(err)?;
        let centre = |&(x, y): &(u16, u16)| (f64::from(x) + 0.5, f64::from(y) + 0.5);
        chart
            .draw_series(std::iter::once(PathElement::new(
                self.trajectory.iter().map(centre).collect::<Vec<_>>(),
                BLUE.stroke_width(3),
            )))
            .map_err(err)?;
        if let Some(a) = self.trajectory.last() {
            chart.draw_series(std::iter::once(Circle::new(centre(a), 7, BLUE.filled()))).map_err(err)?;
        }
        chart
            .draw_series(
                self.frontiers.iter().map(|f| Circle::new(centre(f), 6, RGBColor(255, 165, 0).filled())),
            )
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Circle::new(centre(&self.chosen), 9, RED.stroke_width(3))))
            .map_err(err)?;
        Ok(())
    }
}

/// Attribution bars of one frontier decision: each feature's DeepSHAP share of the chosen
/// frontier's score, with the base value and the score in the title.
#[derive(Debug, Clone)]
pub struct FrontierAttribution<'a> {
    /// Title.
    pub title: String,
    /// Feature names and values shown beside each bar.
    pub features: &'a [(&'a str, f32)],
    /// Attribution per feature.
    pub phi: &'a [f32],
}

impl FrontierAttribution<'_> {
    /// Saves `<stem>.svg` / `.png` in `dir`.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
        save(self, dir, stem)
    }
}

impl Figure for FrontierAttribution<'_> {
    fn size(&self) -> (u32, u32) {
        (820, 380)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let m = self.phi.iter().fold(1e-6f64, |a, &v| a.max(f64::from(v).abs()));
        let n = self.phi.len();
        let labels: Vec<String> = self.features.iter().map(|(name, v)| format!("{name} = {v:.2}")).collect();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, font(17))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(220)
            .build_cartesian_2d(-1.15 * m..1.15 * m, -0.5f64..(n as f64 - 0.5))
            .map_err(err)?;
        chart
            .configure_mesh()
            .y_labels(n)
            .y_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .x_desc("DeepSHAP attribution to the frontier's score")
            .label_style(font(14))
            .axis_desc_style(font(15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(self.phi.iter().enumerate().map(|(i, &v)| {
                let (v, y) = (f64::from(v), i as f64);
                let colour = if v >= 0.0 { RED } else { BLUE };
                Rectangle::new([(0.0, y - 0.3), (v, y + 0.3)], colour.filled())
            }))
            .map_err(err)?;
        Ok(())
    }
}
