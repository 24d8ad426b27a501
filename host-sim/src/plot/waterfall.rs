//! shap's waterfall plot of one row: from the base value E[f(X)] at the bottom to the output
//! f(x) at the top, one arrow per feature, largest |phi| on top.

use super::*;

/// shap's waterfall plot of one row: each feature's attribution as an arrow from where the
/// features below it brought the output, starting at the base value; red raises the output,
/// blue lowers it. Features beyond the `max_display - 1` of largest |phi| are summed into one
/// arrow, "N other features", at the bottom (all are shown when they fit in `max_display`).
pub struct Waterfall<'a> {
    /// The figure's title.
    pub title: String,
    /// Feature names, in input order.
    pub features: &'a [&'a str],
    /// The row's feature values (NaN where missing), for the `name = value` labels.
    pub state: Vec<f64>,
    /// The base value E[f(X)].
    pub base: f64,
    /// One attribution per feature.
    pub phi: Vec<f64>,
    /// The output f(x).
    pub value: f64,
    /// What the x axis measures (`output 0`).
    pub quantity: String,
    /// Most rows drawn, the "other features" row included (at least 1).
    pub max_display: usize,
}

/// One arrow: its label, its attribution, and where it starts.
#[derive(Debug, Clone, PartialEq)]
struct Arrow {
    label: String,
    phi: f64,
    from: f64,
}

impl Arrow {
    fn to(&self) -> f64 {
        self.from + self.phi
    }
}

impl Waterfall<'_> {
    /// Draws the plot as SVG and PNG in memory (see [`render`]).
    pub fn render(&self, dir: &Path, stem: &str) -> Result<Vec<Rendered>> {
        render(self, dir, stem)
    }

    /// The row labels top to bottom, `name = value` (and `N other features`), as drawn.
    pub fn labels(&self) -> Vec<String> {
        self.arrows().into_iter().map(|a| a.label).collect()
    }

    /// The arrows top to bottom: the largest |phi| first; the bottom one starts at the base
    /// value and each above starts where the one below ends, so the top one ends at the base
    /// plus every attribution (the output, for an additive method).
    fn arrows(&self) -> Vec<Arrow> {
        let mut order: Vec<usize> = (0..self.phi.len()).collect();
        order.sort_by(|a, b| self.phi[*b].abs().total_cmp(&self.phi[*a].abs()).then(a.cmp(b)));
        let max = self.max_display.max(1);
        let (shown, rest) = if order.len() > max { order.split_at(max - 1) } else { (&order[..], &[][..]) };
        let mut arrows: Vec<Arrow> = shown
            .iter()
            .map(|&i| Arrow {
                label: format!("{} = {}", self.features[i], value_label(self.state[i])),
                phi: self.phi[i],
                from: 0.0,
            })
            .collect();
        if !rest.is_empty() {
            let phi = rest.iter().map(|&i| self.phi[i]).sum();
            arrows.push(Arrow { label: format!("{} other features", rest.len()), phi, from: 0.0 });
        }
        let mut at = self.base;
        for a in arrows.iter_mut().rev() {
            a.from = at;
            at += a.phi;
        }
        arrows
    }

    /// The x range: every arrow's ends, the base and the output, with room for outside labels.
    fn x_range(&self, arrows: &[Arrow]) -> std::ops::Range<f64> {
        bar_range(arrows.iter().flat_map(|a| [a.from, a.to()]).chain([self.base, self.value]), 0.1)
    }

    /// The chart over `x` with `rows` rows below the title, its grid and its x axis.
    fn axes<'p, DB: DrawingBackend>(
        &self,
        plot: &'p Area<DB>,
        x: std::ops::Range<f64>,
        rows: usize,
    ) -> std::result::Result<Chart<'p, DB>, String> {
        bar_axes(plot, x, rows, &self.quantity, (330, 75))
    }

    /// shap's reference lines: f(x) from the top arrow up, labelled above the plot, and
    /// E[f(X)] from the bottom arrow down, labelled below the x axis.
    fn reference_lines<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        chart: &mut Chart<'_, DB>,
        rows: usize,
    ) -> DrawResult {
        let n = rows as f64;
        let dashed = |x: f64, (y0, y1): (f64, f64), colour: RGBColor| {
            PathElement::new(vec![(x, y0), (x, y1)], colour.mix(0.7).stroke_width(1))
        };
        chart
            .draw_series([
                dashed(self.value, (-0.5, 0.0), BLACK),
                dashed(self.base, (n - 1.0, n - 0.5), GREY),
            ])
            .map_err(err)?;
        let (px, py) = chart.backend_coord(&(self.value, -0.5));
        let top = format!("f(x) = {}", fixed(self.value, 3));
        root.draw(&Text::new(top, (px, py - 6), anchored(16, HPos::Center, VPos::Bottom))).map_err(err)?;
        let (px, py) = chart.backend_coord(&(self.base, n - 0.5));
        let bottom = format!("E[f(X)] = {}", fixed(self.base, 3));
        // Below the tick labels, above the axis's own description.
        root.draw(&Text::new(bottom, (px, py + 30), anchored(15, HPos::Center, VPos::Top).color(&GREY)))
            .map_err(err)
    }

    /// Each arrow, a bar with a pointed end in the direction of its phi, labelled with its phi.
    fn arrows_drawn<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        chart: &Chart<'_, DB>,
        arrows: &[Arrow],
    ) -> DrawResult {
        for (row, a) in arrows.iter().enumerate() {
            let y = row as f64;
            let colour = if a.phi >= 0.0 { RED } else { BLUE };
            let (x0, top) = chart.backend_coord(&(a.from, y - 0.32));
            let (x1, bottom) = chart.backend_coord(&(a.to(), y + 0.32));
            let mid = (top + bottom) / 2;
            // The head is at most 12 pixels long and never longer than the arrow.
            let sign = if x1 >= x0 { 1 } else { -1 };
            let head = (x1 - x0).abs().min(12) * sign;
            let shape = vec![(x0, top), (x1 - head, top), (x1, mid), (x1 - head, bottom), (x0, bottom)];
            root.draw(&Polygon::new(shape, colour.filled())).map_err(err)?;
            bar_label(root, ((x0, mid), (x1, mid)), signed(a.phi, 3), colour)?;
        }
        Ok(())
    }
}

impl Figure for Waterfall<'_> {
    fn size(&self) -> (u32, u32) {
        let rows = self.phi.len().min(self.max_display.max(1)) as u32;
        (1200, 260 + 50 * rows)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let plot = root.titled(&self.title, font(24)).map_err(err)?;
        let arrows = self.arrows();
        let x = self.x_range(&arrows);
        let mut chart = self.axes(&plot, x.clone(), arrows.len())?;
        self.reference_lines(root, &mut chart, arrows.len())?;
        self.arrows_drawn(root, &chart, &arrows)?;
        let labels: Vec<String> = arrows.iter().map(|a| a.label.clone()).collect();
        row_labels(root, &chart, x.start, &labels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waterfall(phi: Vec<f64>, max_display: usize) -> Waterfall<'static> {
        const NAMES: [&str; 4] = ["a", "b", "c", "d"];
        Waterfall {
            title: String::new(),
            features: &NAMES,
            state: vec![1.0, f64::NAN, 3.0, 4.0],
            base: 0.5,
            value: 0.5 + phi.iter().sum::<f64>(),
            phi,
            quantity: "output 0".into(),
            max_display,
        }
    }

    #[test]
    fn arrows_run_from_the_base_at_the_bottom_to_the_output_at_the_top() {
        let w = waterfall(vec![0.1, -0.4, 0.2, 0.05], 10);
        let arrows = w.arrows();
        let labels: Vec<&str> = arrows.iter().map(|a| a.label.as_str()).collect();
        assert_eq!(labels, ["b = missing", "c = 3.000", "a = 1.000", "d = 4.000"]);
        assert_eq!(arrows.last().map(|a| a.from), Some(0.5));
        for pair in arrows.windows(2) {
            assert!((pair[1].to() - pair[0].from).abs() < 1e-12, "{pair:?}");
        }
        assert!((arrows[0].to() - w.value).abs() < 1e-12);
    }

    #[test]
    fn features_beyond_max_display_are_one_arrow_of_their_sum() {
        let w = waterfall(vec![0.1, -0.4, 0.2, 0.05], 3);
        let arrows = w.arrows();
        let labels: Vec<&str> = arrows.iter().map(|a| a.label.as_str()).collect();
        assert_eq!(labels, ["b = missing", "c = 3.000", "2 other features"]);
        assert!((arrows[2].phi - 0.15).abs() < 1e-12);
        assert!((arrows[0].to() - w.value).abs() < 1e-12);
        // Four features in four rows need no "other" row.
        assert_eq!(waterfall(vec![0.1, -0.4, 0.2, 0.05], 4).arrows().len(), 4);
    }
}
