//! Frontiers: known-Free cells 4-adjacent to an Unknown cell, grouped into 8-connected clusters.
//!
//! Clusters are found by a breadth-first flood over frontier cells (8-neighbourhood) with a
//! bounded queue: the [`Planner`]'s per-cell arrays, so no extra memory (each cell is queued at
//! most once, so the queue never overflows; finding frontiers discards the planner's last
//! plan). Clusters come out in row-major order of their first cell.
//!
//! Each [`Frontier`] carries:
//! - `cell`, its representative: the cluster cell nearest the cluster's centroid (squared
//!   Euclidean distance, exact in integers), ties to the lower row-major index;
//! - `size`, its cell count;
//! - `reveal`, the Unknown cells within `reveal_radius` of the representative
//!   (`dx² + dy² <= radius²`): what going there could reveal.
//!
//! ```
//! use embex_tasks::nav::astar::{Planner, UnknownCells};
//! use embex_tasks::nav::frontier::find;
//! use embex_tasks::nav::grid::{words, Grid};
//! use embex_tasks::nav::Cell;
//! let belief: Grid<4, 3, { words(4, 3) }> = Grid::parse(&["..??", "...?", "#..."])?;
//! let mut planner: Planner<12, 12> = Planner::new(UnknownCells::Blocked);
//! let frontiers = find::<4, 3, { words(4, 3) }, 12, 12, 4>(&belief, 1, &mut planner)?;
//! assert_eq!(frontiers.len(), 1); // (1,0), (2,1), (3,2) touch diagonally: one cluster
//! assert_eq!(frontiers[0].size, 3);
//! assert_eq!(frontiers[0].cell, Cell::new(2, 1));
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::astar::{Fits, Planner, step};
use super::grid::{CellKind, Grid};
use super::{Cell, NavError};
use heapless::Vec;

/// One cluster of frontier cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Frontier {
    /// The cluster cell nearest its centroid (ties to the lower row-major index).
    pub cell: Cell,
    /// Cells in the cluster.
    pub size: u16,
    /// Unknown cells within the reveal radius of `cell`.
    pub reveal: u16,
}

/// The 4-neighbourhood, as (dx, dy).
const NEIGHBOURS_4: [(i32, i32); 4] = [(0, -1), (-1, 0), (1, 0), (0, 1)];

/// The 8-neighbourhood, as (dx, dy), row-major.
const NEIGHBOURS_8: [(i32, i32); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];

/// Queue marks in the planner's `parent` array.
const UNMARKED: u8 = 0;
const MARKED: u8 = 1;

/// True when `cell` is Free and one of its 4 neighbours is Unknown.
pub fn is_frontier<const W: usize, const H: usize, const N: usize>(grid: &Grid<W, H, N>, cell: Cell) -> bool {
    grid.get(cell) == Some(CellKind::Free)
        && NEIGHBOURS_4
            .iter()
            .any(|&(dx, dy)| step(grid, cell, dx, dy).and_then(|n| grid.get(n)) == Some(CellKind::Unknown))
}

/// Unknown cells within `radius` of `centre` (`dx² + dy² <= radius²`).
pub fn unknown_within<const W: usize, const H: usize, const N: usize>(
    grid: &Grid<W, H, N>,
    centre: Cell,
    radius: u16,
) -> usize {
    let r = usize::from(radius);
    let (cx, cy) = (usize::from(centre.x), usize::from(centre.y));
    let r2 = r * r;
    let mut n = 0;
    for y in cy.saturating_sub(r)..=cy.saturating_add(r).min(grid.height().saturating_sub(1)) {
        for x in cx.saturating_sub(r)..=cx.saturating_add(r).min(grid.width().saturating_sub(1)) {
            let d2 = x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2);
            // The window is clipped to the map, so both coordinates fit u16.
            if d2 <= r2 && grid.get(Cell::new(x as u16, y as u16)) == Some(CellKind::Unknown) {
                n += 1;
            }
        }
    }
    n
}

/// Every frontier cluster of `grid`, at most `F` of them ([`NavError::TooManyFrontiers`]
/// beyond), using `scratch`'s arrays as the flood queue.
pub fn find<
    const W: usize,
    const H: usize,
    const N: usize,
    const C: usize,
    const Q: usize,
    const F: usize,
>(
    grid: &Grid<W, H, N>,
    reveal_radius: u16,
    scratch: &mut Planner<C, Q>,
) -> Result<Vec<Frontier, F>, NavError> {
    let () = Fits::<C, W, H>::OK;
    let cells = grid.len().min(C);
    for m in scratch.parent.iter_mut().take(cells) {
        *m = UNMARKED;
    }
    let mut out = Vec::new();
    let mut tail = 0usize;
    for seed in 0..cells {
        let Some(seed_cell) = grid.cell(seed) else { continue };
        if mark(scratch, seed) != UNMARKED || !is_frontier(grid, seed_cell) {
            continue;
        }
        let first = tail;
        enqueue(scratch, &mut tail, seed);
        let mut head = first;
        while head < tail {
            let here = scratch.g.get(head).copied().map(usize::from);
            head += 1;
            let Some(here) = here.and_then(|i| grid.cell(i)) else { continue };
            for &(dx, dy) in NEIGHBOURS_8.iter() {
                let Some(n) = step(grid, here, dx, dy) else { continue };
                let Some(j) = grid.index(n) else { continue };
                if mark(scratch, j) == UNMARKED && is_frontier(grid, n) {
                    enqueue(scratch, &mut tail, j);
                }
            }
        }
        let members = scratch.g.get(first..tail).unwrap_or(&[]);
        let cell = representative(grid, members);
        let reveal = unknown_within(grid, cell, reveal_radius);
        // Sizes and counts are at most MAX_CELLS, so they fit u16.
        let f = Frontier { cell, size: members.len() as u16, reveal: reveal as u16 };
        out.push(f).map_err(|_| NavError::TooManyFrontiers { max: F })?;
    }
    Ok(out)
}

fn mark<const C: usize, const Q: usize>(scratch: &Planner<C, Q>, i: usize) -> u8 {
    scratch.parent.get(i).copied().unwrap_or(MARKED)
}

/// Marks cell `i` and appends it to the queue (each cell at most once, so `tail < C`).
fn enqueue<const C: usize, const Q: usize>(scratch: &mut Planner<C, Q>, tail: &mut usize, i: usize) {
    if let (Some(m), Some(q)) = (scratch.parent.get_mut(i), scratch.g.get_mut(*tail)) {
        *m = MARKED;
        *q = i as u16; // i < C and cell indices fit u16 (MAX_CELLS)
        *tail += 1;
    }
}

/// The member (row-major indices) nearest the members' centroid, ties to the lower index.
///
/// With `n` members summing to `(sx, sy)`, the squared distance to the centroid times `n²` is
/// `(n x - sx)² + (n y - sy)²`, exact in integers.
fn representative<const W: usize, const H: usize, const N: usize>(
    grid: &Grid<W, H, N>,
    members: &[u16],
) -> Cell {
    let cells = || members.iter().filter_map(|&i| grid.cell(usize::from(i)));
    let n = members.len() as i64;
    let (sx, sy) = cells().fold((0i64, 0i64), |(sx, sy), c| (sx + i64::from(c.x), sy + i64::from(c.y)));
    cells()
        .min_by_key(|c| {
            let ex = n * i64::from(c.x) - sx;
            let ey = n * i64::from(c.y) - sy;
            (ex * ex + ey * ey, c.row_major_key())
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::astar::UnknownCells;
    use crate::nav::grid::words;

    type G = Grid<8, 6, { words(8, 6) }>;
    type P = Planner<48, 48>;

    fn frontiers(g: &G, radius: u16) -> Result<Vec<Frontier, 8>, NavError> {
        find::<8, 6, { words(8, 6) }, 48, 48, 8>(g, radius, &mut P::new(UnknownCells::Blocked))
    }

    #[test]
    fn clusters_and_representatives() {
        let g = G::parse(&[
            "....??", //
            "....??", //
            "######", //
            "?.....", //
        ])
        .unwrap();
        let f = frontiers(&g, 1).unwrap();
        assert_eq!(f.len(), 2);
        // Cluster 1: (3,0), (3,1); centroid (3, 0.5): tie, the lower index wins.
        assert_eq!(f[0], Frontier { cell: Cell::new(3, 0), size: 2, reveal: 1 });
        assert_eq!(f[1], Frontier { cell: Cell::new(1, 3), size: 1, reveal: 1 });
    }

    #[test]
    fn no_unknown_no_frontier_and_overflow_is_an_error() {
        let g = G::filled(8, 6, CellKind::Free).unwrap();
        assert!(frontiers(&g, 2).unwrap().is_empty());
        // Eight isolated free cells in rows 0 and 2, and two clusters in row 4.
        let many = G::parse(&[
            ".?.?.?.?", //
            "????????", //
            ".?.?.?.?", //
            "????????", //
            ".?......", //
        ])
        .unwrap();
        assert_eq!(frontiers(&many, 0), Err(NavError::TooManyFrontiers { max: 8 }));
        let few =
            find::<8, 6, { words(8, 6) }, 48, 48, 16>(&many, 0, &mut P::new(UnknownCells::Blocked)).unwrap();
        assert_eq!(few.len(), 10);
        assert_eq!(few[8], Frontier { cell: Cell::new(0, 4), size: 1, reveal: 0 });
        assert_eq!(few[9], Frontier { cell: Cell::new(4, 4), size: 6, reveal: 0 });
    }

    #[test]
    fn reveal_counts_unknown_cells_in_the_disc() {
        let g = G::parse(&["???", "?.?", "???"]).unwrap();
        assert_eq!(unknown_within(&g, Cell::new(1, 1), 1), 4);
        assert_eq!(unknown_within(&g, Cell::new(1, 1), 2), 8);
        assert_eq!(unknown_within(&g, Cell::new(0, 0), 0), 1);
    }
}
