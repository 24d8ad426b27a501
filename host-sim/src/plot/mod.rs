//! The figure kit: plots of explanations for people, and what every figure shares. The
//! figures of explanations are here: a summary (mean |attribution| per feature and a beeswarm
//! coloured by feature value, [`summary`]), force plots of single decisions ([`force`]),
//! trajectories of every feature over an episode ([`trajectory`]), shap's waterfall of one row
//! ([`waterfall`]), a feature's value against its attribution ([`dependence`]), and a grid
//! world's belief map ([`map`]). [`explanations`] draws these from any table `embex explain-*`
//! writes (`embex plot`). A demo's own figures live with the demo ([`crate::demos`]) and draw
//! with this kit.
//!
//! Every figure is drawn once, generically over the plotters backend, and saved as SVG and as
//! PNG. The PNG text uses the DejaVu Sans font shipped in `host-sim/assets` (compiled in), so no
//! system font is needed.
//!
//! Plots show the decision quantity [`Decision`]: for two actions the margin of the second
//! output over the first (CartPole: logit(push right) - logit(push left), positive pushes
//! right), otherwise the chosen action's output. Both are additive: base + sum(phi) = value.

use embex_io::error::{Error, Result};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

pub mod dependence;
pub mod explanations;
pub mod force;
pub mod map;
pub mod summary;
pub mod trajectory;
pub mod waterfall;

pub use dependence::Dependence;
pub use force::Force;
pub use map::{MapCell, MapPlot};
pub use summary::Summary;
pub use trajectory::Trajectory;
pub use waterfall::Waterfall;

pub(crate) static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";
/// Pushes towards the second action (SHAP's red).
pub(crate) const RED: RGBColor = RGBColor(230, 35, 80);
/// Pushes towards the first action (SHAP's blue).
pub(crate) const BLUE: RGBColor = RGBColor(20, 130, 230);
pub(crate) const GREY: RGBColor = RGBColor(120, 120, 120);

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is compiled in and known to parse (tested); nothing to do on failure.
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

/// Attributions of every output at one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Explained {
    /// Base value per output.
    pub base: Vec<f32>,
    /// `outputs x features`, row-major.
    pub phi: Vec<f32>,
    /// The outputs at the state.
    pub prediction: Vec<f32>,
}

impl Explained {
    /// Attributions of output `j`.
    pub fn row(&self, j: usize, features: usize) -> &[f32] {
        &self.phi[j * features..(j + 1) * features]
    }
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

pub(crate) type DrawResult = std::result::Result<(), String>;
/// The pixel area a figure, or a panel of it, is drawn on.
pub(crate) type Area<DB> = DrawingArea<DB, Shift>;
/// A chart with an f64 axis each way.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(crate) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A figure that can be drawn on any backend.
pub(crate) trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult;
}

/// Saves `fig` as `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the two paths.
pub(crate) fn save(fig: &impl Figure, dir: &Path, stem: &str) -> Result<Vec<std::path::PathBuf>> {
    let files = render(fig, dir, stem)?;
    for f in &files {
        f.write()?;
    }
    Ok(files.into_iter().map(|f| f.path).collect())
}

/// A figure file drawn in memory and not yet written.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Where it goes.
    pub path: std::path::PathBuf,
    /// Its bytes (SVG text or PNG).
    pub bytes: Vec<u8>,
}

impl Rendered {
    /// Writes the file (a temporary file beside it, then a rename).
    pub fn write(&self) -> Result<()> {
        embex_io::table::write_atomic(&self.path, &self.bytes)
    }
}

/// Draws `fig` as `<dir>/<stem>.svg` and `<dir>/<stem>.png` in memory, writing nothing: a
/// figure that cannot be drawn fails here, before any file of a set of figures is written.
pub(crate) fn render(fig: &impl Figure, dir: &Path, stem: &str) -> Result<Vec<Rendered>> {
    register_font();
    let (w, h) = fig.size();
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        fig.draw(&root).map_err(|e| Error::file(&svg_path, e))?;
        root.present().map_err(|e| Error::file(&svg_path, e))?;
    }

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
    Ok(vec![Rendered { path: svg_path, bytes: svg.into_bytes() }, Rendered { path: png_path, bytes }])
}

pub(crate) fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&BLACK)
}

/// Pads a range so points do not sit on the frame.
pub(crate) fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = (hi - lo).abs().max(1e-6);
    (lo - 0.06 * span)..(hi + 0.06 * span)
}

/// A bar chart's x range: the bars' `ends` [`padded`], with `room` (a fraction of the padded
/// width) more on either side for labels drawn beyond a bar's end.
pub(crate) fn bar_range(ends: impl Iterator<Item = f64> + Clone, room: f64) -> std::ops::Range<f64> {
    let lo = ends.clone().fold(f64::INFINITY, f64::min);
    let hi = ends.fold(f64::NEG_INFINITY, f64::max);
    let x = padded(lo, hi);
    let room = room * (x.end - x.start);
    x.start - room..x.end + room
}

/// The axes of `rows` horizontal bars over `x`, the first at the top: the light grid, an x axis
/// labelled `quantity` in an area `x_label_area` pixels high, no y axis, and a left margin of
/// `margin_left` pixels for the bars' names.
pub(crate) fn bar_axes<'p, DB: DrawingBackend>(
    plot: &'p Area<DB>,
    x: std::ops::Range<f64>,
    rows: usize,
    quantity: &str,
    (margin_left, x_label_area): (u32, u32),
) -> std::result::Result<Chart<'p, DB>, String> {
    let n = rows as f64;
    let x_ticks = tick_labels(&x);
    let mut chart = ChartBuilder::on(plot)
        .margin(20)
        .margin_left(margin_left)
        .margin_top(60)
        .x_label_area_size(x_label_area)
        .build_cartesian_2d(x, (n - 0.5)..-0.5)
        .map_err(err)?;
    light_grid(&mut chart.configure_mesh())
        .x_label_formatter(&x_ticks)
        .disable_y_mesh()
        .disable_y_axis()
        .x_desc(quantity)
        .label_style(font(14))
        .axis_desc_style(font(15))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// SHAP's colour map from blue (low feature value) to red (high), `t` in `[0, 1]`.
pub(crate) fn value_colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    RGBColor(mix(0, 255), mix(138, 0), mix(255, 82))
}

/// Most labelled ticks per axis. plotters steps them by 1, 2 or 5 times a power of ten, so an
/// axis gets 4 to 10, each with a grid line: enough to read values off, few enough to stay quiet.
pub(crate) const TICKS: usize = 10;

/// The grid lines' colour: light enough that bars and points stand out.
pub(crate) const GRID: RGBColor = RGBColor(232, 232, 232);

/// The grid every chart uses: a light line at each labelled tick and no minor lines.
pub(crate) fn light_grid<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.max_light_lines(0).bold_line_style(GRID).x_labels(TICKS).y_labels(TICKS)
}

/// Tick labels for an axis over `range`: every tick with the decimals that the step plotters
/// picks for [`TICKS`] needs, and `0` for a value that rounds to zero (never `-0.0`).
pub(crate) fn tick_labels(range: &std::ops::Range<f64>) -> impl Fn(&f64) -> String + use<> {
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
pub(crate) fn tick_label(v: f64, decimals: usize) -> String {
    let s = fixed(v, decimals);
    if is_zero(&s) { "0".to_string() } else { s }
}

/// `v` with `decimals` decimals, without a sign where it prints as zero (never `-0.000`).
pub(crate) fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(zero) if is_zero(zero) => zero.to_string(),
        _ => s,
    }
}

/// A feature value as a label: three decimals, or `missing` for NaN (an empty cell).
pub(crate) fn value_label(v: f64) -> String {
    if v.is_nan() { "missing".to_string() } else { fixed(v, 3) }
}

/// [`fixed`] with a `+` before a positive value.
pub(crate) fn signed(v: f64, decimals: usize) -> String {
    let s = fixed(v, decimals);
    if s.starts_with('-') || is_zero(&s) { s } else { format!("+{s}") }
}

/// Whether a formatted number is all zeros (ignoring a sign).
pub(crate) fn is_zero(s: &str) -> bool {
    s.trim_start_matches('-').bytes().all(|c| c == b'0' || c == b'.')
}

/// A text style of `size` anchored at `h`, `v` of its position.
pub(crate) fn anchored(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size).pos(Pos::new(h, v))
}

/// Draws feature names right-aligned left of the plot, one per row `0..n` (row 0 at the top).
pub(crate) fn row_labels<DB: DrawingBackend>(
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

/// Width of the colour bar, pixels.
pub(crate) const BAR_WIDTH: i32 = 18;

/// Where the colour bar sits in a legend area `h` pixels tall: `(left, top, bottom)`, bottom
/// exclusive.
pub(crate) fn colour_bar_span(h: u32) -> (i32, i32, i32) {
    (20, 80, h as i32 - 90)
}

/// The colour bar of the summary plot in `legend`: feature value from low (bottom) to high (top).
///
/// Bands of colour tile `top..bottom` exactly (at most 256, one per shade the 8-bit colour
/// map has, never thinner than a pixel), so neither backend leaves a gap at any size; each band
/// reaches one pixel into the next so that anti-aliasing SVG viewers show no seams.
pub(crate) fn colour_bar<DB: DrawingBackend>(legend: &Area<DB>) -> DrawResult {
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
pub(crate) fn swarm(xs: &[f64], lo: f64, span: f64) -> Vec<f64> {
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

/// Labels the bar from pixel `from` to `to`: inside if it fits, else past its end on a white patch.
///
/// The patch keeps a reference line behind the label from running through its digits.
pub(crate) fn bar_label<DB: DrawingBackend>(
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

/// Pixels between a chart's caption and its plot, where its legend row goes.
pub(crate) const LEGEND_ROW: u32 = 40;

/// The sample drawn before a legend entry's text.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Mark {
    /// A line segment `width` pixels thick, with a dot in its middle if `dot`.
    Line { colour: RGBColor, width: u32, dot: bool },
    /// A dot.
    Dot(RGBColor),
    /// A small filled square.
    Block(RGBColor),
}

/// Draws `caption` in `size` points centred over `area` less `top`, `left` and `right` pixels of
/// margin (where plotters puts a chart's own caption); returns the area below the caption.
pub(crate) fn captioned<DB: DrawingBackend>(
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
pub(crate) fn legend_above<DB: DrawingBackend>(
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

/// The dot colour of action `a` of `count`: SHAP's blue and red for two actions, otherwise a
/// palette that tells four apart (grey for the first, the no-op).
pub(crate) fn action_colour(a: usize, count: usize) -> RGBColor {
    if count == 2 {
        return if a == 0 { BLUE } else { RED };
    }
    const PALETTE: [RGBColor; 4] =
        [RGBColor(150, 150, 150), BLUE, RGBColor(240, 140, 0), RGBColor(20, 160, 60)];
    PALETTE[a % PALETTE.len()]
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
