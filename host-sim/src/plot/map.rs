//! A grid world's belief map with the agent's trajectory and one decision's frontiers.

use super::*;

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
