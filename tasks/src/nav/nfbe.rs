//! Nearest-frontier-based exploration (thesis chapter 7): go to the frontier with the shortest
//! A* path, and record why.
//!
//! Every frontier's representative is planned to from the agent's cell. The chosen frontier
//! has the shortest path; ties go to the larger reveal count, then to the lower row-major
//! index of the representative. The runner-up is the next in the same order.
//!
//! Outcomes: `Ok(Some(record))` with the path written; `Ok(None)` when no frontier is left
//! (exploration is done); `Err(NoFreeCell)` when the belief has no free cell;
//! `Err(NoReachableFrontier)` when frontiers exist but none can be reached.

use super::astar::Planner;
use super::frontier::{self, Frontier};
use super::grid::{CellKind, Grid};
use super::{Cell, NavError};
use core::cmp::Reverse;

/// A frontier with the length of the path to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FrontierChoice {
    /// The frontier.
    pub frontier: Frontier,
    /// A* path length (moves) from the agent to its representative.
    pub path_len: u16,
}

impl FrontierChoice {
    /// The ranking key: shorter path, then larger reveal count, then lower row-major index.
    pub(super) fn key(&self) -> (u16, Reverse<u16>, (u16, u16)) {
        (self.path_len, Reverse(self.frontier.reveal), self.frontier.cell.row_major_key())
    }
}

/// Why the agent explores where it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NfbeRecord {
    /// The chosen frontier and its path length.
    pub chosen: FrontierChoice,
    /// The next-best reachable frontier, if any.
    pub runner_up: Option<FrontierChoice>,
    /// Frontier clusters found.
    pub considered: u16,
    /// Of those, how many no path reaches.
    pub unreachable: u16,
}

/// Finds the frontiers of `belief` (at most `F`), plans to each from `agent`, and writes the
/// path to the chosen one into `path` (`path_len + 1` cells, agent first).
pub fn nearest_frontier<
    const W: usize,
    const H: usize,
    const N: usize,
    const C: usize,
    const Q: usize,
    const F: usize,
>(
    planner: &mut Planner<C, Q>,
    belief: &Grid<W, H, N>,
    agent: Cell,
    reveal_radius: u16,
    path: &mut [Cell],
) -> Result<Option<NfbeRecord>, NavError> {
    let Some(record) = choose::<W, H, N, C, Q, F>(planner, belief, agent, reveal_radius)? else {
        return Ok(None);
    };
    planner.plan(belief, agent, record.chosen.frontier.cell, path)?;
    Ok(Some(record))
}

/// The decision of [`nearest_frontier`] without writing a path.
pub fn choose<
    const W: usize,
    const H: usize,
    const N: usize,
    const C: usize,
    const Q: usize,
    const F: usize,
>(
    planner: &mut Planner<C, Q>,
    belief: &Grid<W, H, N>,
    agent: Cell,
    reveal_radius: u16,
) -> Result<Option<NfbeRecord>, NavError> {
    if !belief.contains(agent) {
        return Err(NavError::OutOfBounds { cell: agent });
    }
    if belief.count(CellKind::Free) == 0 {
        return Err(NavError::NoFreeCell);
    }
    let frontiers = frontier::find::<W, H, N, C, Q, F>(belief, reveal_radius, planner)?;
    if frontiers.is_empty() {
        return Ok(None);
    }
    let mut best: Option<FrontierChoice> = None;
    let mut second: Option<FrontierChoice> = None;
    let mut unreachable = 0u16;
    for &f in frontiers.iter() {
        let path_len = match planner.distance(belief, agent, f.cell) {
            Ok(len) => len,
            Err(NavError::Unreachable) => {
                unreachable += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        rank(&mut best, &mut second, FrontierChoice { frontier: f, path_len }, FrontierChoice::key);
    }
    // F <= frontier count <= MAX_CELLS, so the count fits u16.
    let considered = frontiers.len() as u16;
    let chosen = best.ok_or(NavError::NoReachableFrontier { frontiers: frontiers.len() })?;
    Ok(Some(NfbeRecord { chosen, runner_up: second, considered, unreachable }))
}

/// Keeps the best and second-best items by `key` (lowest first; on equal keys the earlier
/// item stays ahead).
pub(super) fn rank<T: Copy, K: Ord>(
    best: &mut Option<T>,
    second: &mut Option<T>,
    item: T,
    key: impl Fn(&T) -> K,
) {
    match *best {
        Some(b) if key(&item) >= key(&b) => {
            if second.is_none_or(|s| key(&item) < key(&s)) {
                *second = Some(item);
            }
        }
        _ => {
            *second = *best;
            *best = Some(item);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::astar::UnknownCells;
    use crate::nav::grid::words;

    type G = Grid<7, 5, { words(7, 5) }>;
    type P = Planner<35, 70>;

    fn decide(g: &G, agent: Cell, path: &mut [Cell]) -> Result<Option<NfbeRecord>, NavError> {
        nearest_frontier::<7, 5, { words(7, 5) }, 35, 70, 8>(
            &mut P::new(UnknownCells::Blocked),
            g,
            agent,
            2,
            path,
        )
    }

    #[test]
    fn goes_to_the_nearest_frontier() {
        let g = G::parse(&[
            "?......", //
            "......?", //
            ".......", //
        ])
        .unwrap();
        let mut path = [Cell::default(); 35];
        let r = decide(&g, Cell::new(4, 1), &mut path).unwrap().unwrap();
        assert_eq!(r.considered, 2);
        assert_eq!(r.unreachable, 0);
        // East cluster {(6,0), (5,1), (6,2)}: centroid (17/3, 1), nearest (5,1).
        assert_eq!(r.chosen.frontier.cell, Cell::new(5, 1));
        assert_eq!(r.chosen.path_len, 1);
        assert_eq!(&path[..2], &[Cell::new(4, 1), Cell::new(5, 1)]);
        let second = r.runner_up.unwrap();
        assert_eq!(second.frontier.cell, Cell::new(1, 0)); // the tie (1,0) vs (0,1) to the lower index
        assert_eq!(second.path_len, 4);
    }

    #[test]
    fn ties_go_to_the_larger_reveal_then_the_lower_index() {
        // Two frontiers 2 moves away; the west one has more unknown cells around it.
        let g = G::parse(&["?#...#.", "?.....?", "?#...#."]).unwrap();
        let mut path = [Cell::default(); 35];
        let r = decide(&g, Cell::new(3, 1), &mut path).unwrap().unwrap();
        assert_eq!(r.chosen.frontier.cell, Cell::new(1, 1));
        assert_eq!(r.runner_up.unwrap().frontier.cell, Cell::new(5, 1));
        assert_eq!(r.chosen.path_len, r.runner_up.unwrap().path_len);
        // Equal reveal: the lower row-major index.
        let h = G::parse(&["#.....#", "?.....?", "#.....#"]).unwrap();
        let r = decide(&h, Cell::new(3, 1), &mut path).unwrap().unwrap();
        assert_eq!(r.chosen.frontier.cell, Cell::new(1, 1));
    }

    #[test]
    fn done_is_none_and_failures_are_errors() {
        let mut path = [Cell::default(); 35];
        let explored = G::parse(&["...", ".#."]).unwrap();
        assert_eq!(decide(&explored, Cell::new(0, 0), &mut path), Ok(None));
        let nothing = G::parse(&["??", "##"]).unwrap();
        assert_eq!(decide(&nothing, Cell::new(0, 0), &mut path), Err(NavError::NoFreeCell));
        let walled = G::parse(&[".#.?"]).unwrap();
        assert_eq!(
            decide(&walled, Cell::new(0, 0), &mut path),
            Err(NavError::NoReachableFrontier { frontiers: 1 })
        );
        let g = G::parse(&["....?"]).unwrap();
        assert_eq!(
            decide(&g, Cell::new(5, 0), &mut path),
            Err(NavError::OutOfBounds { cell: Cell::new(5, 0) })
        );
        assert_eq!(
            decide(&g, Cell::new(0, 0), &mut path[..2]),
            Err(NavError::PathBufferTooSmall { needed: 4, found: 2 })
        );
    }

    #[test]
    fn rank_keeps_the_two_best_in_order() {
        let (mut b, mut s) = (None, None);
        for x in [5, 3, 9, 3, 4] {
            rank(&mut b, &mut s, x, |&v| v);
        }
        assert_eq!((b, s), (Some(3), Some(3)));
        let (mut b, mut s) = (None, None);
        for x in [5, 7, 6] {
            rank(&mut b, &mut s, x, |&v| v);
        }
        assert_eq!((b, s), (Some(5), Some(6)));
    }
}
