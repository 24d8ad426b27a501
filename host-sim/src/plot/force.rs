//! The force (waterfall) plot of one decision.

use super::*;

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

    /// Draws the plot as SVG and PNG in memory (see [`render`]) under `title`, with `footnote`
    /// below it in place of the policy's step, action and colour legend.
    pub fn render_titled(
        &self,
        dir: &Path,
        stem: &str,
        title: &str,
        footnote: &str,
    ) -> Result<Vec<Rendered>> {
        render(&Titled { force: self, title, footnote }, dir, stem)
    }

    /// The policy's title: the step, the action chosen and the method.
    fn title(&self) -> String {
        let action = self.names.actions.get(self.action).copied().unwrap_or("?");
        format!(
            "{} step {}: the policy chose {action} ({} attributions)",
            self.names.env, self.step, self.method
        )
    }

    /// Clears the canvas, draws the title; returns the plot area and the footnote strip below it.
    fn layout<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        title: &str,
    ) -> std::result::Result<(Area<DB>, Area<DB>), String> {
        root.fill(&WHITE).map_err(err)?;
        let root_t = root.titled(title, font(24)).map_err(err)?;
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
        bar_range(bars.iter().flat_map(|b| [b.1, b.2]).chain([self.base, self.value]), 0.08)
    }

    /// The chart over `x` with `rows` rows, its grid and its x axis.
    fn axes<'p, DB: DrawingBackend>(
        &self,
        plot: &'p Area<DB>,
        x: std::ops::Range<f64>,
        rows: usize,
    ) -> std::result::Result<Chart<'p, DB>, String> {
        bar_axes(plot, x, rows, &self.quantity, (300, 55))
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
    fn legend(&self) -> String {
        match self.names.actions {
            [a, b] => format!("red: pushes towards {b}; blue: pushes towards {a}"),
            _ => "red: raises the chosen action's output; blue: lowers it".to_string(),
        }
    }

    /// Draws the whole figure under `title`, with `footnote` below the plot.
    fn draw_titled<DB: DrawingBackend>(&self, root: &Area<DB>, title: &str, footnote: &str) -> DrawResult {
        let (plot, foot) = self.layout(root, title)?;
        let bars = self.waterfall();
        let x = self.x_range(&bars);
        let mut chart = self.axes(&plot, x.clone(), bars.len())?;
        self.reference_lines(root, &mut chart, bars.len())?;
        self.bars(root, &mut chart, &bars)?;
        let labels: Vec<String> = bars
            .iter()
            .map(|(i, _, _)| format!("{} = {}", self.names.features[*i], value_label(self.state[*i])))
            .collect();
        row_labels(root, &chart, x.start, &labels)?;
        foot.draw(&Text::new(footnote.to_string(), (300, 10), font(16))).map_err(err)?;
        Ok(())
    }
}

/// A [`Force`] under a title and footnote of the caller's.
struct Titled<'f, 'a> {
    force: &'f Force<'a>,
    title: &'f str,
    footnote: &'f str,
}

impl Figure for Titled<'_, '_> {
    fn size(&self) -> (u32, u32) {
        self.force.size()
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        self.force.draw_titled(root, self.title, self.footnote)
    }
}

impl Figure for Force<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 260 + 70 * self.phi.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        self.draw_titled(root, &self.title(), &self.legend())
    }
}
