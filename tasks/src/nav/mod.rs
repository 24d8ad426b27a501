//! Navigation on occupancy grids, bounded and heap-free: the navigation chapters of the thesis
//! (chapter 5, embedding-guided object search; chapter 6, the goal rule; chapter 7, frontier
//! exploration in Minigrid's FourRooms with clutter).
//!
//! - [`grid`]: a bit-packed occupancy grid (Unknown / Free / Blocked), capacity in the type.
//! - [`fov`]: field-of-view ray casting from the agent's cell into its belief grid.
//! - [`frontier`]: frontier cells and their 8-connected clusters.
//! - [`astar`]: A* over 4-connected unit moves with deterministic tie-breaking.
//! - [`nfbe`]: nearest-frontier exploration, with the record of why that frontier.
//! - [`search`]: embedding-guided object search (thesis Algorithm 2).
//! - [`goal`]: go to the closest unvisited object matching a goal's attributes.
//! - [`explain`]: a sentence for a person from each of those decisions' records.
//! - [`instruction`]: an instruction in words (`go to the red ball in room 4`) to a goal.
//!
//! Every decision returns a plain record (chosen target, its path length, the runner-up, how
//! many candidates were weighed) beside the path, so the agent can say why it went there.
//! Nothing recurses, every loop is bounded by the grid's capacity, and all arithmetic is
//! integer except the field of view's cone test and cosine similarities (IEEE single
//! precision, correctly rounded operations only: the same bits on every target).
//!
//! Coordinates: `x` grows to the east (column), `y` to the south (row), as in Minigrid; the
//! row-major index of a cell is `y * width + x` and breaks every tie.
//!
//!
//! ```
//! use embex_tasks::nav::astar::{Planner, UnknownCells};
//! use embex_tasks::nav::grid::{words, Grid};
//! use embex_tasks::nav::{fov, nfbe, Cell};
//!
//! let truth: Grid<5, 3, { words(5, 3) }> = Grid::parse(&[
//!     ".....",
//!     ".#.#.",
//!     ".....",
//! ])?;
//! let mut belief: Grid<5, 3, { words(5, 3) }> = Grid::new(5, 3)?;
//! let agent = Cell::new(0, 0);
//! let seen = fov::observe(&fov::Fov::around(2), &truth, &mut belief, agent)?;
//! assert!(seen > 0);
//!
//! let mut planner: Planner<15, 15> = Planner::new(UnknownCells::Blocked);
//! let mut path = [Cell::new(0, 0); 15];
//! let record = nfbe::nearest_frontier::<5, 3, { words(5, 3) }, 15, 15, 4>(
//!     &mut planner, &belief, agent, 2, &mut path,
//! )?
//! .expect("the east half is still unknown");
//! assert_eq!(path[record.chosen.path_len as usize], record.chosen.frontier.cell);
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

pub mod astar;
mod error;
pub mod explain;
pub mod explore;
pub mod fov;
pub mod frontier;
pub mod goal;
pub mod grid;
pub mod instruction;
pub mod nfbe;
pub mod search;

pub use error::NavError;

/// A grid cell: column `x` (east) and row `y` (south).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Cell {
    /// Column, from the west edge.
    pub x: u16,
    /// Row, from the north edge.
    pub y: u16,
}

impl Cell {
    /// The cell at column `x`, row `y`.
    pub const fn new(x: u16, y: u16) -> Self {
        Cell { x, y }
    }

    /// The key that orders cells row-major (`y`, then `x`): the tie-breaker everywhere.
    pub const fn row_major_key(self) -> (u16, u16) {
        (self.y, self.x)
    }

    /// Manhattan distance to `other`.
    pub const fn manhattan(self, other: Cell) -> u32 {
        self.x.abs_diff(other.x) as u32 + self.y.abs_diff(other.y) as u32
    }
}
