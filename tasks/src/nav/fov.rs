//! Field-of-view ray casting: what the agent sees from its cell, written into its belief.
//!
//! The rule, exactly. From the agent's cell `a`, a target cell `t = a + (dx, dy)` of the map is
//! seen when all three hold:
//!
//! 1. **Range**: `dx² + dy² <= range²` (a disc of radius `range` cells, centre to centre).
//! 2. **Cone**: `t == a`, or the view is all-around (half-angle >= π), or
//!    the angle between `(dx, dy)` and the heading's unit vector `(hx, hy)` is at most the
//!    half-angle: with `d = dx * hx + dy * hy`, `c = cos(half_angle)` and `r² = dx² + dy²`,
//!    `d >= 0 && d² >= c² r²` when `c >= 0`, and `d >= 0 || d² <= c² r²` when `c < 0` (in f32,
//!    no square root: products and sums only, exact for cardinal headings within range 2048).
//! 3. **Line of sight**: the segment from the centre of `a` to the centre of `t` is not
//!    stopped. Walk the cells the segment passes through (the supercover line, in exact integer
//!    arithmetic); every cell strictly between `a` and `t` that is Blocked in the ground truth
//!    stops it. Where the segment passes exactly through a cell corner, it touches the two
//!    cells beside that corner only at a point: it is stopped only when both are Blocked (two
//!    walls meeting diagonally are closed; grazing one wall's corner is not).
//!
//! A Blocked target is itself seen (the wall face); the cells behind it are not. Nothing about
//! the belief matters: occlusion reads the ground truth only. The rule is symmetric under the
//! 8 symmetries of the square for an all-around view (the tests check it).
//!
//! Headings follow Minigrid: 0 rad faces east (+x), π/2 faces south (+y, rows grow down).
//!
//! ```
//! use embex_tasks::nav::fov::{observe, Direction, Fov};
//! use embex_tasks::nav::grid::{words, CellKind, Grid};
//! use embex_tasks::nav::Cell;
//! let truth: Grid<5, 1, { words(5, 1) }> = Grid::parse(&["..#.."])?;
//! let mut belief: Grid<5, 1, { words(5, 1) }> = Grid::new(5, 1)?;
//! let fov = Fov::facing(Direction::East, 0.5, 4)?;
//! assert_eq!(observe(&fov, &truth, &mut belief, Cell::new(0, 0))?, 3);
//! assert_eq!(belief.get(Cell::new(2, 0)), Some(CellKind::Blocked)); // the wall is seen
//! assert_eq!(belief.get(Cell::new(3, 0)), Some(CellKind::Unknown)); // behind it is not
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::grid::{CellKind, Grid};
use super::{Cell, NavError};
use core::f32::consts::PI;

/// One of Minigrid's four agent directions (its `agent_dir` 0..=3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Direction {
    /// +x (Minigrid 0).
    East,
    /// +y (Minigrid 1).
    South,
    /// -x (Minigrid 2).
    West,
    /// -y (Minigrid 3).
    North,
}

impl Direction {
    /// The exact unit vector `(hx, hy)`.
    pub const fn unit(self) -> (f32, f32) {
        match self {
            Direction::East => (1.0, 0.0),
            Direction::South => (0.0, 1.0),
            Direction::West => (-1.0, 0.0),
            Direction::North => (0.0, -1.0),
        }
    }
}

/// A view cone: heading, half-angle and range, checked once.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fov {
    hx: f32,
    hy: f32,
    cos_half: f32,
    all_around: bool,
    range: u16,
}

impl Fov {
    /// A 360-degree view of `range` cells (thesis chapter 5).
    pub const fn around(range: u16) -> Self {
        Fov { hx: 1.0, hy: 0.0, cos_half: -1.0, all_around: true, range }
    }

    /// A cone about one of the four directions, exact unit heading.
    pub fn facing(direction: Direction, half_angle: f32, range: u16) -> Result<Self, NavError> {
        let (hx, hy) = direction.unit();
        Self::cone(hx, hy, half_angle, range)
    }

    /// A cone about `heading` radians (0 east, π/2 south); heading's sine and cosine by libm.
    pub fn heading(heading: f32, half_angle: f32, range: u16) -> Result<Self, NavError> {
        if !heading.is_finite() {
            return Err(NavError::BadAngle);
        }
        Self::cone(libm::cosf(heading), libm::sinf(heading), half_angle, range)
    }

    fn cone(hx: f32, hy: f32, half_angle: f32, range: u16) -> Result<Self, NavError> {
        if !half_angle.is_finite() || half_angle < 0.0 {
            return Err(NavError::BadAngle);
        }
        let all_around = half_angle >= PI;
        let cos_half = if all_around { -1.0 } else { libm::cosf(half_angle) };
        Ok(Fov { hx, hy, cos_half, all_around, range })
    }

    /// The range in cells.
    pub fn range(&self) -> u16 {
        self.range
    }

    /// True when the offset `(dx, dy)` passes the range and cone tests (rules 1 and 2).
    pub fn in_cone(&self, dx: i32, dy: i32) -> bool {
        let (dx, dy) = (i64::from(dx), i64::from(dy));
        let r = i64::from(self.range);
        if dx * dx + dy * dy > r * r {
            return false;
        }
        if (dx == 0 && dy == 0) || self.all_around {
            return true;
        }
        let (fx, fy) = (dx as f32, dy as f32);
        let d = fx * self.hx + fy * self.hy;
        let c2d2 = self.cos_half * self.cos_half * (fx * fx + fy * fy);
        if self.cos_half >= 0.0 { d >= 0.0 && d * d >= c2d2 } else { d >= 0.0 || d * d <= c2d2 }
    }

    /// True when `agent` sees `target` in `truth` (all three rules); false off the map.
    pub fn sees<const W: usize, const H: usize, const N: usize>(
        &self,
        truth: &Grid<W, H, N>,
        agent: Cell,
        target: Cell,
    ) -> bool {
        if !truth.contains(agent) || !truth.contains(target) {
            return false;
        }
        let dx = i32::from(target.x) - i32::from(agent.x);
        let dy = i32::from(target.y) - i32::from(agent.y);
        self.in_cone(dx, dy) && line_of_sight(truth, agent, dx, dy)
    }
}

/// Reveals in `belief` every cell `agent` sees in `truth` (copying its ground-truth kind) and
/// returns how many of them were Unknown in `belief` before. A cell Unknown in the truth
/// stays as it is. `Err` when the maps differ in size or the agent is off the map.
pub fn observe<const W: usize, const H: usize, const N: usize>(
    fov: &Fov,
    truth: &Grid<W, H, N>,
    belief: &mut Grid<W, H, N>,
    agent: Cell,
) -> Result<usize, NavError> {
    if !truth.same_size(belief) {
        return Err(NavError::SizeMismatch);
    }
    if !truth.contains(agent) {
        return Err(NavError::OutOfBounds { cell: agent });
    }
    let r = usize::from(fov.range);
    let (ax, ay) = (usize::from(agent.x), usize::from(agent.y));
    let mut revealed = 0;
    // The window of the disc, clipped to the map: coordinates fit u16 (the map does).
    for y in ay.saturating_sub(r)..=(ay.saturating_add(r)).min(truth.height() - 1) {
        for x in ax.saturating_sub(r)..=(ax.saturating_add(r)).min(truth.width() - 1) {
            let target = Cell::new(x as u16, y as u16);
            let Some(kind) = truth.get(target) else { continue };
            if kind == CellKind::Unknown || !fov.sees(truth, agent, target) {
                continue;
            }
            if belief.get(target) == Some(CellKind::Unknown) {
                revealed += 1;
            }
            belief.set(target, kind)?;
        }
    }
    Ok(revealed)
}

/// Rule 3: walks the supercover line from `agent` by `(dx, dy)`; false when a Blocked cell
/// strictly between the ends (or two Blocked cells beside a corner crossing) stops it.
///
/// After `ix` of `|dx|` column steps and `iy` of `|dy|` row steps, the segment next leaves the
/// current cell through a vertical side when `(1 + 2 ix) |dy| < (1 + 2 iy) |dx|` (it reaches
/// the side at parameter `(ix + 1/2) / |dx|`, sooner than the row side at `(iy + 1/2) / |dy|`),
/// through a horizontal side when greater, and through the corner when equal.
fn line_of_sight<const W: usize, const H: usize, const N: usize>(
    truth: &Grid<W, H, N>,
    agent: Cell,
    dx: i32,
    dy: i32,
) -> bool {
    let (nx, ny) = (i64::from(dx.unsigned_abs()), i64::from(dy.unsigned_abs()));
    let (sx, sy) = (dx.signum(), dy.signum());
    let blocked = |x: i32, y: i32| {
        let (Ok(x), Ok(y)) = (u16::try_from(x), u16::try_from(y)) else { return false };
        truth.get(Cell::new(x, y)) == Some(CellKind::Blocked)
    };
    let (mut x, mut y) = (i32::from(agent.x), i32::from(agent.y));
    let (mut ix, mut iy) = (0i64, 0i64);
    // At most |dx| + |dy| steps; the last one lands on the target, which is never tested.
    while ix < nx || iy < ny {
        let decision = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx;
        if decision == 0 {
            if blocked(x + sx, y) && blocked(x, y + sy) {
                return false;
            }
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if decision < 0 {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        if (ix < nx || iy < ny) && blocked(x, y) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::grid::words;
    use core::f32::consts::FRAC_PI_2;

    type G = Grid<9, 9, { words(9, 9) }>;

    fn seen_set(fov: &Fov, truth: &G, agent: Cell) -> G {
        let mut belief = G::new(truth.width(), truth.height()).unwrap();
        observe(fov, truth, &mut belief, agent).unwrap();
        belief
    }

    /// The 8 symmetries of the square about the centre of a `n` x `n` map.
    fn transform(k: usize, n: u16, c: Cell) -> Cell {
        let (x, y) = (c.x, c.y);
        let m = n - 1;
        let (x, y) = if k & 4 != 0 { (y, x) } else { (x, y) };
        let x = if k & 1 != 0 { m - x } else { x };
        let y = if k & 2 != 0 { m - y } else { y };
        Cell::new(x, y)
    }

    #[test]
    fn an_empty_room_seen_from_the_centre_is_symmetric() {
        let mut truth = G::filled(9, 9, CellKind::Free).unwrap();
        // Walls around the edge and a symmetric pillar pattern, so occlusion matters.
        for i in 0..9 {
            for c in [Cell::new(i, 0), Cell::new(i, 8), Cell::new(0, i), Cell::new(8, i)] {
                truth.set(c, CellKind::Blocked).unwrap();
            }
        }
        for c in [Cell::new(2, 2), Cell::new(6, 2), Cell::new(2, 6), Cell::new(6, 6), Cell::new(4, 2)] {
            for k in 0..8 {
                truth.set(transform(k, 9, c), CellKind::Blocked).unwrap();
            }
        }
        let centre = Cell::new(4, 4);
        for range in [1, 3, 4, 6] {
            let belief = seen_set(&Fov::around(range), &truth, centre);
            for k in 0..8 {
                for i in 0..81 {
                    let c = belief.cell(i).unwrap();
                    assert_eq!(belief.get(c), belief.get(transform(k, 9, c)), "range {range} sym {k} {c:?}");
                }
            }
        }
        // The empty room without pillars: everything in the disc of radius 4 is seen.
        let room = G::filled(9, 9, CellKind::Free).unwrap();
        let belief = seen_set(&Fov::around(4), &room, centre);
        let disc = (0..81).filter(|&i| {
            let c = room.cell(i).unwrap();
            let (dx, dy) = (i32::from(c.x) - 4, i32::from(c.y) - 4);
            dx * dx + dy * dy <= 16
        });
        assert_eq!(belief.count(CellKind::Free), disc.count());
    }

    #[test]
    fn a_blocked_cell_hides_what_is_behind_it() {
        let truth = G::parse(&[".....", ".....", "..#..", ".....", "....."]).unwrap();
        let belief = seen_set(&Fov::around(4), &truth, Cell::new(2, 4));
        assert_eq!(belief.get(Cell::new(2, 2)), Some(CellKind::Blocked));
        assert_eq!(belief.get(Cell::new(2, 1)), Some(CellKind::Unknown));
        assert_eq!(belief.get(Cell::new(2, 0)), Some(CellKind::Unknown));
        assert_eq!(belief.get(Cell::new(1, 1)), Some(CellKind::Free));
        assert_eq!(belief.get(Cell::new(3, 1)), Some(CellKind::Free));
    }

    #[test]
    fn diagonal_walls_close_a_corner_and_one_wall_does_not() {
        let f = Fov::around(3);
        // (0, 2) -> (2, 0) crosses the corner between (0, 1) and (1, 2), then (1, 1), then the
        // corner between (1, 0) and (2, 1).
        let both = G::parse(&["...", "#..", ".#."]).unwrap();
        assert!(!f.sees(&both, Cell::new(0, 2), Cell::new(2, 0)));
        let one = G::parse(&["...", "#..", "..."]).unwrap();
        assert!(f.sees(&one, Cell::new(0, 2), Cell::new(2, 0)));
        let centre = G::parse(&["...", ".#.", "..."]).unwrap();
        assert!(!f.sees(&centre, Cell::new(0, 2), Cell::new(2, 0)));
    }

    #[test]
    fn range_limits() {
        let truth = G::filled(9, 1, CellKind::Free).unwrap();
        let belief = seen_set(&Fov::around(3), &truth, Cell::new(0, 0));
        assert_eq!(belief.count(CellKind::Free), 4);
        let belief = seen_set(&Fov::around(0), &truth, Cell::new(4, 0));
        assert_eq!(belief.count(CellKind::Free), 1);
        // The disc is Euclidean: (2, 2) is at sqrt(8) > 2.
        let square = G::filled(5, 5, CellKind::Free).unwrap();
        let belief = seen_set(&Fov::around(2), &square, Cell::new(0, 0));
        assert_eq!(belief.get(Cell::new(2, 0)), Some(CellKind::Free));
        assert_eq!(belief.get(Cell::new(1, 1)), Some(CellKind::Free));
        assert_eq!(belief.get(Cell::new(2, 1)), Some(CellKind::Unknown));
    }

    #[test]
    fn cone_limits() {
        let truth = G::filled(9, 9, CellKind::Free).unwrap();
        let agent = Cell::new(4, 4);
        // 30 degrees either side of east: (3, 1) is at 18.4 degrees, (3, 2) at 33.7.
        let f = Fov::facing(Direction::East, 30f32.to_radians(), 5).unwrap();
        assert!(f.sees(&truth, agent, Cell::new(7, 5)));
        assert!(!f.sees(&truth, agent, Cell::new(7, 6)));
        assert!(!f.sees(&truth, agent, Cell::new(7, 2)));
        assert!(!f.sees(&truth, agent, Cell::new(1, 4))); // behind
        assert!(f.sees(&truth, agent, agent));
        // The same cone by radians, facing south (+y).
        let s = Fov::heading(FRAC_PI_2, 30f32.to_radians(), 5).unwrap();
        assert!(s.sees(&truth, agent, Cell::new(5, 7)));
        assert!(!s.sees(&truth, agent, Cell::new(6, 7)));
        // A half-plane: 90 degrees either side of north sees row 4 (dot = 0 >= 0) and above.
        let n = Fov::facing(Direction::North, FRAC_PI_2, 3).unwrap();
        assert!(n.sees(&truth, agent, Cell::new(7, 4)));
        assert!(!n.sees(&truth, agent, Cell::new(4, 5)));
    }

    #[test]
    fn bad_input() {
        assert_eq!(Fov::facing(Direction::East, f32::NAN, 3), Err(NavError::BadAngle));
        assert_eq!(Fov::facing(Direction::East, -0.1, 3), Err(NavError::BadAngle));
        assert_eq!(Fov::heading(f32::INFINITY, 0.5, 3), Err(NavError::BadAngle));
        let truth = G::new(3, 3).unwrap();
        let mut belief = G::new(3, 4).unwrap();
        assert_eq!(
            observe(&Fov::around(2), &truth, &mut belief, Cell::new(0, 0)),
            Err(NavError::SizeMismatch)
        );
        let mut belief = G::new(3, 3).unwrap();
        assert_eq!(
            observe(&Fov::around(2), &truth, &mut belief, Cell::new(3, 0)),
            Err(NavError::OutOfBounds { cell: Cell::new(3, 0) })
        );
    }

    #[test]
    fn revealed_counts_only_new_cells() {
        let truth = G::filled(5, 5, CellKind::Free).unwrap();
        let mut belief = G::new(5, 5).unwrap();
        let f = Fov::around(1);
        assert_eq!(observe(&f, &truth, &mut belief, Cell::new(2, 2)).unwrap(), 5);
        assert_eq!(observe(&f, &truth, &mut belief, Cell::new(2, 2)).unwrap(), 0);
        assert_eq!(observe(&f, &truth, &mut belief, Cell::new(3, 2)).unwrap(), 3);
    }
}
