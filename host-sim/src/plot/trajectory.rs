//! One feature over an episode: its attribution and its value at every step.

use super::*;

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

/// The words of a [`Trajectory`]: its title and what its x axis counts.
struct Words<'w> {
    title: &'w str,
    x: &'w str,
}

impl Trajectory<'_> {
    /// Draws the plot as SVG and PNG in memory (see [`render`]) under `title`, its x axis
    /// counting `x` (`step` for an episode; `row` for the rows of a table).
    pub fn render_titled(&self, dir: &Path, stem: &str, title: &str, x: &str) -> Result<Vec<Rendered>> {
        render(&Titled { trajectory: self, words: Words { title, x } }, dir, stem)
    }

    /// Clears the canvas, draws the title; returns the attribution panel and the value panel.
    fn layout<DB: DrawingBackend>(
        &self,
        root: &Area<DB>,
        title: &str,
    ) -> std::result::Result<(Area<DB>, Area<DB>), String> {
        root.fill(&WHITE).map_err(err)?;
        let root_t = root.titled(title, font(24)).map_err(err)?;
        Ok(root_t.split_vertically(400))
    }

    /// Draws the whole figure in `words`.
    fn draw_in<DB: DrawingBackend>(&self, root: &Area<DB>, words: &Words<'_>) -> DrawResult {
        let (top, bottom) = self.layout(root, words.title)?;
        self.attribution_panel(&top, words.x)?;
        self.value_panel(&bottom, words.x)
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
        (x_desc, y_desc): (&str, &str),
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
            .x_desc(x_desc)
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
    fn attribution_panel<DB: DrawingBackend>(&self, area: &Area<DB>, x: &str) -> DrawResult {
        let name = self.names.features[self.feature];
        let steps = self.values.len().max(1) as f64;
        let all = self.phi.iter().flat_map(|p| p.1.iter().map(|v| v.1));
        let lo = all.clone().fold(0.0, f64::min);
        let hi = all.fold(0.0, f64::max);
        let below = Self::caption(area, &format!("attribution of {name} to {}", self.quantity))?;
        let mut chart = self.panel(&below, padded(lo, hi), (x, "phi"))?;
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

    /// Bottom panel: the feature's value per step, with a dot per step coloured by the action
    /// (when there are actions); the line breaks where a value is missing (NaN or infinite).
    fn value_panel<DB: DrawingBackend>(&self, area: &Area<DB>, x: &str) -> DrawResult {
        let name = self.names.features[self.feature];
        let finite = || self.values.iter().copied().filter(|v| v.is_finite());
        let lo = finite().fold(f64::INFINITY, f64::min);
        let hi = finite().fold(f64::NEG_INFINITY, f64::max);
        let caption = match self.names.actions {
            [] => format!("value of {name}"),
            _ => format!("value of {name} (dots: action taken)"),
        };
        let below = Self::caption(area, &caption)?;
        let mut chart = self.panel(&below, padded(lo, hi), (x, name))?;
        let points: Vec<(f64, f64)> = self.values.iter().enumerate().map(|(s, v)| (s as f64, *v)).collect();
        for run in points.split(|p| !p.1.is_finite()).filter(|run| !run.is_empty()) {
            chart.draw_series(LineSeries::new(run.iter().copied(), BLACK.stroke_width(2))).map_err(err)?;
        }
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

impl Figure for Trajectory<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        let name = self.names.features[self.feature];
        let title = format!("{}: {name} over the explained episode", self.names.env);
        self.draw_in(root, &Words { title: &title, x: "step" })
    }
}

/// A [`Trajectory`] in words of the caller's.
struct Titled<'t, 'a> {
    trajectory: &'t Trajectory<'a>,
    words: Words<'t>,
}

impl Figure for Titled<'_, '_> {
    fn size(&self) -> (u32, u32) {
        self.trajectory.size()
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        self.trajectory.draw_in(root, &self.words)
    }
}
