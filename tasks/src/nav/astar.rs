//! A* over 4-connected unit-cost moves with the Manhattan heuristic.
//!
//! Passable cells are Free cells, and Unknown cells when the planner is built with
//! [`UnknownCells::Passable`]; Blocked cells never are. The Manhattan distance is consistent
//! for unit moves, so the first time the goal leaves the open set its cost is the shortest
//! path length (a breadth-first distance; the tests check this on random grids).
//!
//! Deterministic tie-breaking: the open set pops the lowest `f = g + h`, ties to the lowest
//! `h` (the entry nearer the goal), then to the lowest row-major index. Neighbours are expanded
//! north, west, east, south; a cell's parent changes only on a strictly shorter path. So the
//! same map, start and goal give the same path on every target.
//!
//! [`Planner`] owns the bounded state: per-cell costs and parents for up to `C` cells (at least
//! `W * H` of the grid type, checked at compile time) and an open set of `Q` entries
//! (`heapless::BinaryHeap`). An open set that overflows is [`NavError::OpenSetFull`]. Each
//! cell is expanded at most once and pushed at most once per expanded neighbour, so
//! `Q >=` [`open_set_bound`]`(C)` (`4 * C + 1`) can never overflow; the open set is only the
//! band around the search front, so far smaller `Q` (about `C`) suffices on room-sized maps.
//!
//! ```
//! use embex_tasks::nav::astar::{Planner, UnknownCells};
//! use embex_tasks::nav::grid::{words, Grid};
//! use embex_tasks::nav::Cell;
//! let g: Grid<4, 3, { words(4, 3) }> = Grid::parse(&["....", ".##.", "...."])?;
//! let mut planner: Planner<12, 24> = Planner::new(UnknownCells::Blocked);
//! let mut path = [Cell::default(); 12];
//! let len = planner.plan(&g, Cell::new(0, 1), Cell::new(3, 1), &mut path)?;
//! assert_eq!(len, 5);
//! assert_eq!(&path[..6], &[
//!     Cell::new(0, 1), Cell::new(0, 0), Cell::new(1, 0), Cell::new(2, 0), Cell::new(3, 0),
//!     Cell::new(3, 1),
//! ]);
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::grid::{CellKind, Grid};
use super::{Cell, NavError};
use heapless::BinaryHeap;
use heapless::binary_heap::Min;

/// Whether the planner may cross cells not observed yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum UnknownCells {
    /// Unknown cells are passable (optimistic planning).
    Passable,
    /// Only Free cells are passable.
    Blocked,
}

/// Cost of a cell not reached yet.
const UNSEEN: u16 = u16::MAX;
/// Parent of a cell not reached yet (or of the start).
const NO_PARENT: u8 = u8::MAX;

/// The four moves in expansion order, as (dx, dy): north, west, east, south.
const MOVES: [(i32, i32); 4] = [(0, -1), (-1, 0), (1, 0), (0, 1)];

/// An open-set entry; the derived order is the tie-breaking rule (f, then h, then index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Node {
    f: u32,
    h: u16,
    index: u16,
    g: u16,
}

/// Fails the build when a planner of `C` cells is used on a grid type of more cells.
pub(super) struct Fits<const C: usize, const W: usize, const H: usize>;

impl<const C: usize, const W: usize, const H: usize> Fits<C, W, H> {
    pub(super) const OK: () = assert!(C >= W * H, "Planner<C, Q>: C must be at least the grid's W * H");
}

/// The open-set capacity with which a planner over `cells` cells can never fill: each cell is
/// expanded at most once and pushed at most once per expanded neighbour (see the module doc).
pub const fn open_set_bound(cells: usize) -> usize {
    4 * cells + 1
}

/// A* planner with per-cell state for `C` cells and an open set of `Q` entries.
#[derive(Debug, Clone)]
pub struct Planner<const C: usize, const Q: usize> {
    unknown: UnknownCells,
    /// Path cost from the start of the last plan; also the frontier search's queue.
    pub(super) g: [u16; C],
    /// Index into [`MOVES`] of the move that reached each cell; also the frontier search's marks.
    pub(super) parent: [u8; C],
    open: BinaryHeap<Node, Min, Q>,
}

impl<const C: usize, const Q: usize> Planner<C, Q> {
    /// A planner that treats Unknown cells as `unknown` says.
    pub const fn new(unknown: UnknownCells) -> Self {
        Planner { unknown, g: [UNSEEN; C], parent: [NO_PARENT; C], open: BinaryHeap::new() }
    }

    /// How this planner treats Unknown cells.
    pub fn unknown(&self) -> UnknownCells {
        self.unknown
    }

    /// True when the planner may enter a cell of `kind`.
    pub fn passable(&self, kind: CellKind) -> bool {
        match kind {
            CellKind::Free => true,
            CellKind::Unknown => self.unknown == UnknownCells::Passable,
            CellKind::Blocked => false,
        }
    }

    /// The shortest path length (moves) from `start` to `goal`, without the path.
    pub fn distance<const W: usize, const H: usize, const N: usize>(
        &mut self,
        grid: &Grid<W, H, N>,
        start: Cell,
        goal: Cell,
    ) -> Result<u16, NavError> {
        self.search(grid, start, goal)
    }

    /// Plans from `start` to `goal`, writes the path's cells (start first, goal last:
    /// `len + 1` of them) into `path` and returns its length `len` in moves.
    pub fn plan<const W: usize, const H: usize, const N: usize>(
        &mut self,
        grid: &Grid<W, H, N>,
        start: Cell,
        goal: Cell,
        path: &mut [Cell],
    ) -> Result<u16, NavError> {
        let len = self.search(grid, start, goal)?;
        self.trace(grid, goal, len, len, path)?;
        Ok(len)
    }

    /// Plans from `start` to `goal` and writes only the first `keep + 1` cells of the path
    /// (start first; `keep` is clamped to the path length). Returns the full path length.
    pub fn plan_prefix<const W: usize, const H: usize, const N: usize>(
        &mut self,
        grid: &Grid<W, H, N>,
        start: Cell,
        goal: Cell,
        keep: u16,
        path: &mut [Cell],
    ) -> Result<u16, NavError> {
        let len = self.search(grid, start, goal)?;
        self.trace(grid, goal, len, keep.min(len), path)?;
        Ok(len)
    }

    /// A* from `start` to `goal`: the path length, with costs and parents left in `g`/`parent`.
    fn search<const W: usize, const H: usize, const N: usize>(
        &mut self,
        grid: &Grid<W, H, N>,
        start: Cell,
        goal: Cell,
    ) -> Result<u16, NavError> {
        let () = Fits::<C, W, H>::OK;
        let s = grid.index(start).ok_or(NavError::OutOfBounds { cell: start })?;
        let t = grid.index(goal).ok_or(NavError::OutOfBounds { cell: goal })?;
        if !self.passable(grid.kind_at(s)) {
            return Err(NavError::StartBlocked { cell: start });
        }
        if !self.passable(grid.kind_at(t)) {
            return Err(NavError::GoalBlocked { cell: goal });
        }
        self.reset(grid.len());
        // Cell indices and heuristics fit u16: the grid has at most MAX_CELLS cells.
        let h0 = start.manhattan(goal) as u16;
        self.set_cost(s, 0, NO_PARENT);
        self.push(Node { f: u32::from(h0), h: h0, index: s as u16, g: 0 })?;
        while let Some(node) = self.open.pop() {
            let i = usize::from(node.index);
            if node.g > self.cost(i) {
                continue; // stale: the cell was reached more cheaply since
            }
            if i == t {
                return Ok(node.g);
            }
            let Some(here) = grid.cell(i) else { continue };
            for (m, &(dx, dy)) in MOVES.iter().enumerate() {
                let Some(next) = step(grid, here, dx, dy) else { continue };
                let Some(j) = grid.index(next) else { continue };
                if !self.passable(grid.kind_at(j)) {
                    continue;
                }
                let g = node.g.saturating_add(1);
                if g < self.cost(j) {
                    self.set_cost(j, g, m as u8);
                    let h = next.manhattan(goal) as u16;
                    self.push(Node { f: u32::from(g) + u32::from(h), h, index: j as u16, g })?;
                }
            }
        }
        Err(NavError::Unreachable)
    }

    /// Writes path cells `0..=keep` of the `len`-move path ending at `goal` into `path`,
    /// following parents back from the goal.
    fn trace<const W: usize, const H: usize, const N: usize>(
        &self,
        grid: &Grid<W, H, N>,
        goal: Cell,
        len: u16,
        keep: u16,
        path: &mut [Cell],
    ) -> Result<(), NavError> {
        let needed = usize::from(keep) + 1;
        if path.len() < needed {
            return Err(NavError::PathBufferTooSmall { needed, found: path.len() });
        }
        let mut here = goal;
        let mut pos = usize::from(len);
        loop {
            if pos <= usize::from(keep)
                && let Some(slot) = path.get_mut(pos)
            {
                *slot = here;
            }
            if pos == 0 {
                return Ok(());
            }
            let m = grid.index(here).and_then(|i| self.parent.get(i)).copied().unwrap_or(NO_PARENT);
            let &(dx, dy) = MOVES.get(usize::from(m)).ok_or(NavError::Unreachable)?;
            here = step(grid, here, -dx, -dy).ok_or(NavError::Unreachable)?;
            pos -= 1;
        }
    }

    fn reset(&mut self, cells: usize) {
        for g in self.g.iter_mut().take(cells) {
            *g = UNSEEN;
        }
        for p in self.parent.iter_mut().take(cells) {
            *p = NO_PARENT;
        }
        self.open.clear();
    }

    fn cost(&self, i: usize) -> u16 {
        self.g.get(i).copied().unwrap_or(0)
    }

    fn set_cost(&mut self, i: usize, g: u16, parent: u8) {
        if let (Some(c), Some(p)) = (self.g.get_mut(i), self.parent.get_mut(i)) {
            *c = g;
            *p = parent;
        }
    }

    fn push(&mut self, node: Node) -> Result<(), NavError> {
        self.open.push(node).map_err(|_| NavError::OpenSetFull { capacity: Q })
    }
}

/// The neighbour of `cell` by `(dx, dy)`, or `None` off the map.
pub(super) fn step<const W: usize, const H: usize, const N: usize>(
    grid: &Grid<W, H, N>,
    cell: Cell,
    dx: i32,
    dy: i32,
) -> Option<Cell> {
    let x = u16::try_from(i32::from(cell.x) + dx).ok()?;
    let y = u16::try_from(i32::from(cell.y) + dy).ok()?;
    let c = Cell::new(x, y);
    grid.contains(c).then_some(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::grid::words;

    type G = Grid<6, 5, { words(6, 5) }>;

    #[test]
    fn plans_around_a_wall() {
        let g = G::parse(&["......", ".####.", "......"]).unwrap();
        let mut p: Planner<30, 30> = Planner::new(UnknownCells::Blocked);
        let mut path = [Cell::default(); 30];
        let len = p.plan(&g, Cell::new(0, 1), Cell::new(5, 1), &mut path).unwrap();
        assert_eq!(len, 7);
        assert_eq!(path[0], Cell::new(0, 1));
        assert_eq!(path[7], Cell::new(5, 1));
        // Ties go north first: the path runs along row 0.
        assert!(path[1..7].iter().all(|c| c.y == 0));
        assert_eq!(p.distance(&g, Cell::new(0, 1), Cell::new(5, 1)), Ok(7));
    }

    #[test]
    fn errors() {
        let g = G::parse(&["..#..", "..#..", "..#.?"]).unwrap();
        let mut p: Planner<30, 30> = Planner::new(UnknownCells::Blocked);
        let mut path = [Cell::default(); 30];
        let a = Cell::new(0, 0);
        assert_eq!(p.plan(&g, a, Cell::new(4, 0), &mut path), Err(NavError::Unreachable));
        assert_eq!(
            p.plan(&g, a, Cell::new(2, 0), &mut path),
            Err(NavError::GoalBlocked { cell: Cell::new(2, 0) })
        );
        assert_eq!(
            p.plan(&g, Cell::new(2, 1), a, &mut path),
            Err(NavError::StartBlocked { cell: Cell::new(2, 1) })
        );
        assert_eq!(
            p.plan(&g, a, Cell::new(5, 0), &mut path),
            Err(NavError::OutOfBounds { cell: Cell::new(5, 0) })
        );
        assert_eq!(
            p.plan(&g, a, Cell::new(4, 2), &mut path),
            Err(NavError::GoalBlocked { cell: Cell::new(4, 2) })
        );
        assert_eq!(
            p.plan(&g, a, Cell::new(1, 2), &mut path[..2]),
            Err(NavError::PathBufferTooSmall { needed: 4, found: 2 })
        );
        let mut q: Planner<30, 1> = Planner::new(UnknownCells::Blocked);
        assert_eq!(q.distance(&g, a, Cell::new(1, 2)), Err(NavError::OpenSetFull { capacity: 1 }));
    }

    #[test]
    fn unknown_cells_are_passable_when_told() {
        let g = G::parse(&["..?..", "#####"]).unwrap();
        let mut blocked: Planner<30, 30> = Planner::new(UnknownCells::Blocked);
        let mut open: Planner<30, 30> = Planner::new(UnknownCells::Passable);
        assert_eq!(blocked.distance(&g, Cell::new(0, 0), Cell::new(4, 0)), Err(NavError::Unreachable));
        assert_eq!(open.distance(&g, Cell::new(0, 0), Cell::new(4, 0)), Ok(4));
    }

    #[test]
    fn start_equals_goal_and_prefixes() {
        let g = G::parse(&["....."]).unwrap();
        let mut p: Planner<30, 30> = Planner::new(UnknownCells::Blocked);
        let mut path = [Cell::new(9, 9); 3];
        assert_eq!(p.plan(&g, Cell::new(2, 0), Cell::new(2, 0), &mut path), Ok(0));
        assert_eq!(path[0], Cell::new(2, 0));
        assert_eq!(p.plan_prefix(&g, Cell::new(0, 0), Cell::new(4, 0), 2, &mut path), Ok(4));
        assert_eq!(path, [Cell::new(0, 0), Cell::new(1, 0), Cell::new(2, 0)]);
        assert_eq!(
            p.plan_prefix(&g, Cell::new(0, 0), Cell::new(4, 0), 3, &mut path),
            Err(NavError::PathBufferTooSmall { needed: 4, found: 3 })
        );
    }
}
