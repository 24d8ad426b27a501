//! `nav::grid::Grid::parse`: a map as text (`?` unknown, `.` free, `#` blocked, one row per
//! line). An accepted map reads back cell for cell, its counts partition it, and the navigation
//! built on it holds: A* between its first and last free cells gives a path of unit moves over
//! passable cells whose length `distance` agrees with, and nearest-frontier exploration from
//! the first free cell plans to the frontier it names and says why in a sentence.
#![no_main]
use embex_tasks::nav::astar::{Planner, UnknownCells};
use embex_tasks::nav::grid::{CellKind, Grid, words};
use embex_tasks::nav::{Cell, explain, nfbe};
use libfuzzer_sys::fuzz_target;

const W: usize = 24;
const H: usize = 24;
const N: usize = words(W, H);
const C: usize = W * H;
const Q: usize = 4 * C + 1;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = core::str::from_utf8(data) else { return };
    let rows: Vec<&str> = text.lines().collect();
    let Ok(grid) = Grid::<W, H, N>::parse(&rows) else { return };
    assert_eq!((grid.width(), grid.height()), (rows[0].len(), rows.len()));
    for (y, row) in rows.iter().enumerate() {
        for (x, c) in row.bytes().enumerate() {
            let kind = match c {
                b'?' => CellKind::Unknown,
                b'.' => CellKind::Free,
                b'#' => CellKind::Blocked,
                _ => panic!("parse accepted {c:#x}"),
            };
            assert_eq!(grid.get(Cell::new(x as u16, y as u16)), Some(kind));
        }
    }
    let counts: usize =
        [CellKind::Unknown, CellKind::Free, CellKind::Blocked].map(|k| grid.count(k)).iter().sum();
    assert_eq!(counts, grid.len());

    let free: Vec<Cell> = (0..grid.len())
        .filter_map(|i| grid.cell(i))
        .filter(|&c| grid.get(c) == Some(CellKind::Free))
        .collect();
    let (Some(&a), Some(&b)) = (free.first(), free.last()) else { return };
    let mut planner = Box::new(Planner::<C, Q>::new(UnknownCells::Blocked));
    let mut path = vec![Cell::default(); C];
    if let Ok(len) = planner.plan(&grid, a, b, &mut path) {
        let p = &path[..=usize::from(len)];
        assert_eq!((p[0], p[p.len() - 1]), (a, b));
        for w in p.windows(2) {
            assert_eq!(w[0].manhattan(w[1]), 1, "not a unit move: {w:?}");
            assert_eq!(grid.get(w[1]), Some(CellKind::Free), "through a cell that is not free: {:?}", w[1]);
        }
        assert_eq!(planner.distance(&grid, a, b), Ok(len));
    }
    if let Ok(Some(r)) = nfbe::nearest_frontier::<W, H, N, C, Q, 16>(&mut planner, &grid, a, 2, &mut path) {
        assert_eq!(path[usize::from(r.chosen.path_len)], r.chosen.frontier.cell);
        let mut s = String::new();
        explain::write_nfbe(&r, &mut s).expect("a String takes any sentence");
        assert!(s.starts_with("to the frontier at "), "{s}");
    }
});
