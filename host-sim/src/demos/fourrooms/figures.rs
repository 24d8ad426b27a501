//! The FourRooms demo's own figures: coverage against clutter density ([`CoveragePlot`]) and the
//! attribution of one frontier decision ([`FrontierAttribution`]), drawn with the
//! [`crate::plot`] kit (the belief map is the kit's [`crate::plot::MapPlot`]).

use crate::plot::*;
use crate::plot::{Area, BLUE, DrawResult, RED};
use embex_io::error::Result;
use plotters::prelude::*;
use std::path::Path;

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
