//! Properties of `embex_tasks::nav` on random grids, against brute-force definitions (proptest).
//!
//! - A* path length equals the breadth-first distance (and both agree on unreachable), with
//!   Unknown cells passable or not; the path is a chain of 4-adjacent passable cells.
//! - Frontier cells equal the definition (Free, 4-adjacent to Unknown); clusters equal a
//!   brute-force 8-connected labelling (count, order, sizes, representatives, reveal counts).
//!
//! Two cases of at most 8 x 8 cells under Miri, 256 of up to 20 x 20 natively.

// Tests may panic: the core's no-panic lints are for library code (as in lib.rs under cfg(test)).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]

use embex_tasks::nav::astar::{Planner, UnknownCells};
use embex_tasks::nav::frontier::{self, Frontier};
use embex_tasks::nav::grid::{CellKind, Grid, words};
use embex_tasks::nav::{Cell, NavError};
use proptest::prelude::*;
use std::collections::VecDeque;

const S: usize = 20;
type G = Grid<S, S, { words(S, S) }>;
type P = Planner<{ S * S }, { 4 * S * S + 1 }>;

fn cases() -> ProptestConfig {
    // No failure-persistence file: Miri's isolation forbids the file system (getcwd).
    ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::with_cases(if cfg!(miri) { 2 } else { 256 })
    }
}

/// A random map: size, then a cell code per cell with the given weights (Unknown, Free, Blocked).
fn map(weights: (u32, u32, u32)) -> impl Strategy<Value = G> {
    // Small maps under Miri (it interprets every instruction), up to S x S natively.
    let max = if cfg!(miri) { 8 } else { S };
    (1..=max, 1..=max).prop_flat_map(move |(w, h)| {
        let kind = prop_oneof![
            weights.0 => Just(0u8),
            weights.1 => Just(1u8),
            weights.2 => Just(2u8),
        ];
        proptest::collection::vec(kind, w * h).prop_map(move |codes| G::from_codes(w, h, &codes).unwrap())
    })
}

fn cell_in(g: &G, i: usize) -> Cell {
    g.cell(i % g.len()).unwrap()
}

fn neighbours4(g: &G, c: Cell) -> impl Iterator<Item = Cell> + '_ {
    let (x, y) = (i32::from(c.x), i32::from(c.y));
    [(x, y - 1), (x - 1, y), (x + 1, y), (x, y + 1)].into_iter().filter_map(move |(x, y)| {
        let c = Cell::new(u16::try_from(x).ok()?, u16::try_from(y).ok()?);
        g.contains(c).then_some(c)
    })
}

fn bfs(g: &G, start: Cell, goal: Cell, passable: impl Fn(CellKind) -> bool) -> Option<u16> {
    if !passable(g.get(start)?) || !passable(g.get(goal)?) {
        return None;
    }
    let mut dist = vec![u16::MAX; g.len()];
    dist[g.index(start)?] = 0;
    let mut queue = VecDeque::from([start]);
    while let Some(c) = queue.pop_front() {
        let d = dist[g.index(c)?];
        if c == goal {
            return Some(d);
        }
        for n in neighbours4(g, c) {
            let j = g.index(n)?;
            if dist[j] == u16::MAX && passable(g.get(n)?) {
                dist[j] = d + 1;
                queue.push_back(n);
            }
        }
    }
    None
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn astar_length_is_the_bfs_distance(
        g in map((1, 6, 3)),
        s in any::<usize>(),
        t in any::<usize>(),
        optimistic in any::<bool>(),
    ) {
        let (start, goal) = (cell_in(&g, s), cell_in(&g, t));
        let unknown = if optimistic { UnknownCells::Passable } else { UnknownCells::Blocked };
        let mut planner = P::new(unknown);
        let passable = |k: CellKind| planner.passable(k);
        let expected = bfs(&g, start, goal, passable);
        let mut path = [Cell::default(); S * S];
        match planner.plan(&g, start, goal, &mut path) {
            Ok(len) => {
                prop_assert_eq!(Some(len), expected);
                let path = &path[..=usize::from(len)];
                prop_assert_eq!(path[0], start);
                prop_assert_eq!(path[path.len() - 1], goal);
                for pair in path.windows(2) {
                    prop_assert_eq!(pair[0].manhattan(pair[1]), 1);
                }
                for c in path {
                    prop_assert!(planner.passable(g.get(*c).unwrap()));
                }
            }
            Err(NavError::Unreachable | NavError::StartBlocked { .. } | NavError::GoalBlocked { .. }) => {
                prop_assert_eq!(expected, None);
            }
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
        }
    }

    #[test]
    fn frontiers_equal_the_brute_force_definition(g in map((3, 5, 2)), radius in 0u16..4) {
        // Frontier cells, by definition.
        let is_frontier = |c: Cell| {
            g.get(c) == Some(CellKind::Free)
                && neighbours4(&g, c).any(|n| g.get(n) == Some(CellKind::Unknown))
        };
        for i in 0..g.len() {
            let c = g.cell(i).unwrap();
            prop_assert_eq!(frontier::is_frontier(&g, c), is_frontier(c));
        }
        // Brute-force 8-connected labelling: repeat "take the minimum label of the 8
        // neighbourhood" until nothing changes; labels start as the row-major index.
        let mut label: Vec<Option<usize>> =
            (0..g.len()).map(|i| is_frontier(g.cell(i).unwrap()).then_some(i)).collect();
        loop {
            let mut changed = false;
            for i in 0..g.len() {
                let Some(l) = label[i] else { continue };
                let c = g.cell(i).unwrap();
                let mut m = l;
                for dy in -1i32..=1 {
                    for dx in -1i32..=1 {
                        let (x, y) = (i32::from(c.x) + dx, i32::from(c.y) + dy);
                        let (Ok(x), Ok(y)) = (u16::try_from(x), u16::try_from(y)) else { continue };
                        if let Some(j) = g.index(Cell::new(x, y)) && let Some(lj) = label[j] {
                            m = m.min(lj);
                        }
                    }
                }
                if m < l {
                    label[i] = Some(m);
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        // Clusters in row-major order of their first (= lowest) cell, which is the label.
        let mut roots: Vec<usize> = label.iter().flatten().copied().collect();
        roots.sort_unstable();
        roots.dedup();
        let expected: Vec<Frontier> = roots
            .iter()
            .map(|&root| {
                let members: Vec<Cell> =
                    (0..g.len()).filter(|&i| label[i] == Some(root)).map(|i| g.cell(i).unwrap()).collect();
                let n = members.len() as f64;
                let cx = members.iter().map(|c| f64::from(c.x)).sum::<f64>() / n;
                let cy = members.iter().map(|c| f64::from(c.y)).sum::<f64>() / n;
                // Nearest to the centroid; ties (equal in f64 up to rounding) to the lower index.
                let d = |c: &Cell| (f64::from(c.x) - cx).powi(2) + (f64::from(c.y) - cy).powi(2);
                let best = members.iter().map(d).fold(f64::INFINITY, f64::min);
                let cell = *members.iter().find(|c| d(c) <= best + 1e-9).unwrap();
                let r2 = i32::from(radius).pow(2);
                let reveal = (0..g.len())
                    .map(|i| g.cell(i).unwrap())
                    .filter(|u| {
                        let (dx, dy) = (i32::from(u.x) - i32::from(cell.x), i32::from(u.y) - i32::from(cell.y));
                        dx * dx + dy * dy <= r2 && g.get(*u) == Some(CellKind::Unknown)
                    })
                    .count();
                Frontier { cell, size: members.len() as u16, reveal: reveal as u16 }
            })
            .collect();
        let mut planner = P::new(UnknownCells::Blocked);
        let found = frontier::find::<S, S, { words(S, S) }, { S * S }, { 4 * S * S + 1 }, { S * S }>(
            &g, radius, &mut planner,
        )
        .unwrap();
        prop_assert_eq!(found.as_slice(), expected.as_slice());
    }
}

#[test]
fn too_many_frontiers_is_an_error_not_a_truncation() {
    let g = G::parse(&[".?.?.?", "??????"]).unwrap();
    let mut planner = P::new(UnknownCells::Blocked);
    let r = frontier::find::<S, S, { words(S, S) }, { S * S }, { 4 * S * S + 1 }, 2>(&g, 1, &mut planner);
    assert_eq!(r, Err(NavError::TooManyFrontiers { max: 2 }));
}

#[test]
fn sizes_for_a_19x19_grid() {
    use embex_tasks::nav::{goal::GoalRecord, nfbe::NfbeRecord, search::SearchRecord};
    use std::mem::size_of;
    type G19 = Grid<19, 19, { words(19, 19) }>;
    std::println!("Grid<19, 19, 23>: {} B", size_of::<G19>());
    std::println!("Planner<361, 361>: {} B", size_of::<Planner<361, 361>>());
    std::println!("heapless::Vec<Frontier, 16>: {} B", size_of::<heapless::Vec<Frontier, 16>>());
    std::println!("NfbeRecord: {} B", size_of::<NfbeRecord>());
    std::println!("SearchRecord: {} B", size_of::<SearchRecord>());
    std::println!("GoalRecord: {} B", size_of::<GoalRecord>());
    assert_eq!(size_of::<G19>(), 4 + 4 * 23);
}
