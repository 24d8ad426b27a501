//! The summary plot: mean |phi| per feature (bars) and every step's phi as a beeswarm coloured
//! by the feature's value.

use super::*;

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
        caption: Option<&str>,
    ) -> DrawResult {
        let n = order.len() as f64;
        let max = order.iter().map(|o| o.1).fold(0.0, f64::max).max(1e-9);
        let x = 0.0..max * 1.15;
        let x_ticks = tick_labels(&x);
        let mut builder = ChartBuilder::on(area);
        builder.margin(20).margin_left(210).x_label_area_size(55);
        if let Some(caption) = caption {
            builder.caption(caption, font(18));
        }
        let mut chart = builder.build_cartesian_2d(x, (n - 0.5)..-0.5).map_err(err)?;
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
        caption: Option<&str>,
    ) -> DrawResult {
        let n = order.len() as f64;
        let (lo, hi) = self.phi_range();
        let x_ticks = tick_labels(&padded(lo, hi));
        let mut builder = ChartBuilder::on(area);
        builder.margin(20).margin_left(210).x_label_area_size(55);
        if let Some(caption) = caption {
            builder.caption(caption, font(18));
        }
        let mut chart = builder.build_cartesian_2d(padded(lo, hi), (n - 0.5)..-0.5).map_err(err)?;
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

    /// Beeswarm row `row`: feature `i`'s phi per step, blue (its lowest value) to red (highest),
    /// grey where the value is missing (NaN or infinite), as shap draws it.
    fn swarm_row<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        row: usize,
        i: usize,
        lo: f64,
        span: f64,
    ) -> DrawResult {
        let vals: Vec<f64> = self.values.iter().map(|v| v[i]).collect();
        let (vmin, vmax) = vals
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        let offsets = swarm(&self.phi.iter().map(|p| p[i]).collect::<Vec<_>>(), lo, span);
        chart
            .draw_series(self.phi.iter().zip(&vals).zip(offsets).map(|((p, v), dy)| {
                let colour = if !v.is_finite() {
                    GREY
                } else if vmax > vmin {
                    value_colour((v - vmin) / (vmax - vmin))
                } else {
                    value_colour(0.5)
                };
                Circle::new((p[i], row as f64 + dy), 3, colour.mix(0.85).filled())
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
        self.bars(root, &bars, &order, &labels, Some("mean |attribution| per feature"))?;
        let caption = "attribution of every step, coloured by feature value";
        self.beeswarm(root, &swarm, &order, &labels, Some(caption))?;
        colour_bar(&legend)
    }
}

/// Which half of a [`Summary`] a [`Panel`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// Mean |phi| per feature as bars (shap's bar plot).
    Bars,
    /// Every row's phi as a beeswarm coloured by feature value, with the colour bar.
    Beeswarm,
}

/// One half of a [`Summary`] as a figure of its own, under a title of the caller's.
pub struct Panel<'s, 'a> {
    /// The summary whose half is drawn.
    pub summary: &'s Summary<'a>,
    /// Which half.
    pub half: Half,
    /// The figure's title.
    pub title: String,
}

impl Panel<'_, '_> {
    /// Draws the panel as SVG and PNG in memory (see [`render`]).
    pub fn render(&self, dir: &Path, stem: &str) -> Result<Vec<Rendered>> {
        render(self, dir, stem)
    }
}

impl Figure for Panel<'_, '_> {
    fn size(&self) -> (u32, u32) {
        let width = match self.half {
            Half::Bars => 900,
            Half::Beeswarm => 1100,
        };
        (width, 160 + 70 * self.summary.names.features.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> DrawResult {
        root.fill(&WHITE).map_err(err)?;
        let area = root.titled(&self.title, font(24)).map_err(err)?;
        let s = self.summary;
        let order = s.order();
        let labels: Vec<String> = order.iter().map(|(i, _)| s.names.features[*i].to_string()).collect();
        match self.half {
            Half::Bars => s.bars(root, &area, &order, &labels, None),
            Half::Beeswarm => {
                let width = area.dim_in_pixel().0;
                let (swarm, legend) = area.split_horizontally(width.saturating_sub(100));
                s.beeswarm(root, &swarm, &order, &labels, None)?;
                colour_bar(&legend)
            }
        }
    }
}
