//! The dependence plot: one feature's value against its attribution, a dot per row (shap's
//! `dependence_plot` / `plots.scatter` without an interaction colour).

use super::*;

/// A feature's value (x) against its attribution (y), a dot per row, with the zero line: how
/// the feature's push on the output changes with its value. Rows whose value is missing (NaN
/// or infinite) are drawn as shap draws them: grey ticks on the left edge at their attribution.
pub struct Dependence<'a> {
    /// The figure's title.
    pub title: String,
    /// The feature's name (the x axis).
    pub feature: &'a str,
    /// What the attributions are of (`output 0`).
    pub quantity: String,
    /// `(value, phi)` per row; the value NaN where missing.
    pub points: Vec<(f64, f64)>,
}

impl Dependence<'_> {
    /// Draws the plot as SVG and PNG in memory (see [`render`]).
    pub fn render(&self, dir: &Path, stem: &str) -> Result<Vec<Rendered>> {
        render(self, dir, stem)
    }

    /// The smallest and largest finite `f` over the points, padded (`0..1` for none).
    fn range(&self, f: impl Fn(&(f64, f64)) -> f64) -> std::ops::Range<f64> {
        let finite = || self.points.iter().map(&f).filter(|v| v.is_finite());
        let lo = finite().fold(f64::INFINITY, f64::min);
        let hi = finite().fold(f64::NEG_INFINITY, f64::max);
        padded(lo, hi)
    }
}

impl Figure for Dependence<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 720)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let area = root.titled(&self.title, font(24)).map_err(err)?;
        let (x, y) = (self.range(|p| p.0), self.range(|p| p.1));
        let (x_ticks, y_ticks) = (tick_labels(&x), tick_labels(&y));
        let mut chart = ChartBuilder::on(&area)
            .margin(20)
            .margin_top(LEGEND_ROW as i32 + 10)
            .margin_right(40)
            .x_label_area_size(60)
            .y_label_area_size(120)
            .build_cartesian_2d(x.clone(), y.clone())
            .map_err(err)?;
        light_grid(&mut chart.configure_mesh())
            .x_label_formatter(&x_ticks)
            .y_label_formatter(&y_ticks)
            .x_desc(self.feature)
            .y_desc(format!("attribution of {} to {}", self.feature, self.quantity))
            .label_style(font(14))
            .axis_desc_style(font(15))
            .draw()
            .map_err(err)?;
        // The zero line, where it is inside the plot (plotters would draw it on the frame).
        if y.contains(&0.0) {
            let zero = PathElement::new(vec![(x.start, 0.0), (x.end, 0.0)], GREY.stroke_width(1));
            chart.draw_series(std::iter::once(zero)).map_err(err)?;
        }
        let present = self.points.iter().filter(|p| p.0.is_finite());
        chart.draw_series(present.map(|p| Circle::new(*p, 4, BLUE.mix(0.75).filled()))).map_err(err)?;
        let missing: Vec<f64> = self.points.iter().filter(|p| !p.0.is_finite()).map(|p| p.1).collect();
        for phi in &missing {
            let (px, py) = chart.backend_coord(&(x.start, *phi));
            root.draw(&PathElement::new(vec![(px, py), (px + 10, py)], GREY.stroke_width(2))).map_err(err)?;
        }
        if !missing.is_empty() {
            let rows = if missing.len() == 1 { "row" } else { "rows" };
            let note = format!(
                "{} {rows} with {} missing: grey ticks on the left edge",
                missing.len(),
                self.feature
            );
            legend_above(&area, &chart, &[(note, Mark::Line { colour: GREY, width: 2, dot: false })])?;
        }
        Ok(())
    }
}
