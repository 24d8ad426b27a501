//! A bit-packed occupancy grid: every cell Unknown, Free or Blocked, 2 bits a cell.
//!
//! The capacity is in the type: `Grid<W, H, N>` holds maps of up to `W` x `H` cells in
//! `N` words of 32 bits, with `N` at least [`words`]`(W, H)` (checked at compile time).
//! The map itself may be smaller than the capacity; its width and height are checked at run
//! time, and a map larger than the capacity is an `Err`.
//!
//! ```
//! use embex_tasks::nav::grid::{words, CellKind, Grid};
//! use embex_tasks::nav::Cell;
//! let mut g: Grid<8, 8, { words(8, 8) }> = Grid::parse(&["..#", "?.."])?;
//! assert_eq!((g.width(), g.height()), (3, 2));
//! assert_eq!(g.get(Cell::new(2, 0)), Some(CellKind::Blocked));
//! assert_eq!(g.get(Cell::new(3, 0)), None); // outside the 3x2 map
//! g.set(Cell::new(0, 1), CellKind::Free)?;
//! assert_eq!(g.count(CellKind::Free), 5);
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::{Cell, NavError};

/// Most cells a grid type may hold: every row-major index and path length fits a `u16`.
pub const MAX_CELLS: usize = u16::MAX as usize;

/// Cells per 32-bit word (2 bits each).
const CELLS_PER_WORD: usize = 16;

/// Words needed for `w` x `h` cells at 2 bits a cell.
pub const fn words(w: usize, h: usize) -> usize {
    (w * h).div_ceil(CELLS_PER_WORD)
}

/// What is known of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(u8)]
pub enum CellKind {
    /// Not observed yet (code 0, `?`).
    Unknown = 0,
    /// Observed and traversable (code 1, `.`).
    Free = 1,
    /// Observed wall or obstacle (code 2, `#`).
    Blocked = 2,
}

impl CellKind {
    /// The kind for a code 0, 1 or 2.
    pub const fn from_code(code: u8) -> Option<CellKind> {
        match code {
            0 => Some(CellKind::Unknown),
            1 => Some(CellKind::Free),
            2 => Some(CellKind::Blocked),
            _ => None,
        }
    }

    /// The kind for a map character `?`, `.` or `#`.
    pub const fn from_char(c: u8) -> Option<CellKind> {
        match c {
            b'?' => Some(CellKind::Unknown),
            b'.' => Some(CellKind::Free),
            b'#' => Some(CellKind::Blocked),
            _ => None,
        }
    }
}

/// An occupancy grid of at most `W` x `H` cells stored in `N` words (see [`words`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grid<const W: usize, const H: usize, const N: usize> {
    width: u16,
    height: u16,
    bits: [u32; N],
}

impl<const W: usize, const H: usize, const N: usize> Grid<W, H, N> {
    /// Fails the build when `N` words cannot hold `W` x `H` cells or the capacity is too large.
    const CAPACITY_OK: () = {
        assert!(N >= words(W, H), "Grid<W, H, N>: N must be at least nav::grid::words(W, H)");
        assert!(W * H <= MAX_CELLS, "Grid<W, H, N>: at most nav::grid::MAX_CELLS cells");
    };

    /// An all-Unknown map of `width` x `height` cells (1..=W by 1..=H).
    pub fn new(width: usize, height: usize) -> Result<Self, NavError> {
        Self::filled(width, height, CellKind::Unknown)
    }

    /// A map of `width` x `height` cells, all of `kind`.
    pub fn filled(width: usize, height: usize, kind: CellKind) -> Result<Self, NavError> {
        let () = Self::CAPACITY_OK;
        if width > W || height > H {
            return Err(NavError::GridTooLarge { width, height, max_width: W, max_height: H });
        }
        if width == 0 || height == 0 {
            return Err(NavError::EmptyGrid);
        }
        // W * H <= MAX_CELLS (checked at compile time), so both fit a u16.
        let mut g = Grid { width: width as u16, height: height as u16, bits: [0; N] };
        if kind != CellKind::Unknown {
            for i in 0..g.len() {
                g.set_index(i, kind);
            }
        }
        Ok(g)
    }

    /// A map from row-major cell codes (0 Unknown, 1 Free, 2 Blocked), `width * height` of them.
    pub fn from_codes(width: usize, height: usize, codes: &[u8]) -> Result<Self, NavError> {
        let mut g = Self::new(width, height)?;
        if codes.len() != g.len() {
            return Err(NavError::CodesLength { expected: g.len(), found: codes.len() });
        }
        for (i, &code) in codes.iter().enumerate() {
            let kind = CellKind::from_code(code).ok_or(NavError::BadCellCode { index: i, code })?;
            g.set_index(i, kind);
        }
        Ok(g)
    }

    /// A map from rows of `?` (Unknown), `.` (Free) and `#` (Blocked), north row first; every
    /// row as wide as the first.
    pub fn parse(rows: &[&str]) -> Result<Self, NavError> {
        let width = rows.first().map_or(0, |r| r.len());
        let mut g = Self::new(width, rows.len())?;
        for (y, row) in rows.iter().enumerate() {
            if row.len() != width {
                return Err(NavError::CodesLength { expected: width, found: row.len() });
            }
            for (x, &c) in row.as_bytes().iter().enumerate() {
                let index = y * width + x;
                let kind = CellKind::from_char(c).ok_or(NavError::BadCellCode { index, code: c })?;
                g.set_index(index, kind);
            }
        }
        Ok(g)
    }

    /// Map width in cells.
    pub fn width(&self) -> usize {
        usize::from(self.width)
    }

    /// Map height in cells.
    pub fn height(&self) -> usize {
        usize::from(self.height)
    }

    /// Cells in the map (`width * height`).
    pub fn len(&self) -> usize {
        self.width() * self.height()
    }

    /// Always false: a map has at least one cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when `cell` lies inside the map.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.x < self.width && cell.y < self.height
    }

    /// The row-major index of `cell`, or `None` outside the map.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        self.contains(cell).then(|| usize::from(cell.y) * self.width() + usize::from(cell.x))
    }

    /// The cell at row-major `index`, or `None` past the last cell.
    pub fn cell(&self, index: usize) -> Option<Cell> {
        // index < len <= MAX_CELLS, so both coordinates fit a u16; a non-empty grid has a
        // non-zero width (checked division: no panic path on the device).
        if index >= self.len() {
            return None;
        }
        let w = self.width();
        Some(Cell::new(index.checked_rem(w)? as u16, index.checked_div(w)? as u16))
    }

    /// The kind of `cell`, or `None` outside the map.
    pub fn get(&self, cell: Cell) -> Option<CellKind> {
        self.index(cell).map(|i| self.kind_at(i))
    }

    /// Sets the kind of `cell`; `Err` outside the map.
    pub fn set(&mut self, cell: Cell, kind: CellKind) -> Result<(), NavError> {
        let i = self.index(cell).ok_or(NavError::OutOfBounds { cell })?;
        self.set_index(i, kind);
        Ok(())
    }

    /// Cells of `kind` in the map.
    pub fn count(&self, kind: CellKind) -> usize {
        (0..self.len()).filter(|&i| self.kind_at(i) == kind).count()
    }

    /// True when both maps have the same width and height.
    pub fn same_size<const W2: usize, const H2: usize, const N2: usize>(
        &self,
        other: &Grid<W2, H2, N2>,
    ) -> bool {
        self.width() == other.width() && self.height() == other.height()
    }

    /// The kind at row-major `index` (Unknown past the map: callers pass in-map indices).
    pub(crate) fn kind_at(&self, index: usize) -> CellKind {
        let word = self.bits.get(index / CELLS_PER_WORD).copied().unwrap_or(0);
        let code = (word >> (2 * (index % CELLS_PER_WORD))) & 0b11;
        CellKind::from_code(code as u8).unwrap_or(CellKind::Unknown)
    }

    /// Sets the kind at row-major `index` (ignored past the capacity: callers pass in-map indices).
    fn set_index(&mut self, index: usize, kind: CellKind) {
        if let Some(word) = self.bits.get_mut(index / CELLS_PER_WORD) {
            let shift = 2 * (index % CELLS_PER_WORD);
            *word = (*word & !(0b11 << shift)) | (u32::from(kind as u8) << shift);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type G = Grid<5, 4, { words(5, 4) }>;

    #[test]
    fn words_rounds_up() {
        assert_eq!(words(1, 1), 1);
        assert_eq!(words(4, 4), 1);
        assert_eq!(words(17, 1), 2);
        assert_eq!(words(19, 19), 23);
    }

    #[test]
    fn maps_larger_than_the_capacity_are_errors() {
        assert_eq!(
            G::new(6, 4),
            Err(NavError::GridTooLarge { width: 6, height: 4, max_width: 5, max_height: 4 })
        );
        assert!(matches!(G::new(5, 5), Err(NavError::GridTooLarge { .. })));
        assert_eq!(G::new(0, 3), Err(NavError::EmptyGrid));
        assert!(G::new(5, 4).is_ok());
        assert!(matches!(G::parse(&["......"]), Err(NavError::GridTooLarge { .. })));
    }

    #[test]
    fn get_set_and_count() {
        let mut g = G::new(3, 2).unwrap();
        assert_eq!(g.count(CellKind::Unknown), 6);
        g.set(Cell::new(2, 1), CellKind::Blocked).unwrap();
        g.set(Cell::new(0, 0), CellKind::Free).unwrap();
        assert_eq!(g.get(Cell::new(2, 1)), Some(CellKind::Blocked));
        assert_eq!(g.get(Cell::new(0, 0)), Some(CellKind::Free));
        assert_eq!(g.get(Cell::new(3, 0)), None);
        assert_eq!(g.get(Cell::new(0, 2)), None);
        assert_eq!(
            g.set(Cell::new(3, 1), CellKind::Free),
            Err(NavError::OutOfBounds { cell: Cell::new(3, 1) })
        );
        assert_eq!(g.count(CellKind::Unknown), 4);
        assert_eq!(g.count(CellKind::Free), 1);
        assert_eq!(g.count(CellKind::Blocked), 1);
        g.set(Cell::new(2, 1), CellKind::Unknown).unwrap();
        assert_eq!(g.count(CellKind::Blocked), 0);
        assert_eq!(g.index(Cell::new(1, 1)), Some(4));
        assert_eq!(g.cell(4), Some(Cell::new(1, 1)));
        assert_eq!(g.cell(6), None);
    }

    #[test]
    fn codes_are_checked() {
        let g = G::from_codes(2, 2, &[0, 1, 2, 1]).unwrap();
        assert_eq!(g.get(Cell::new(0, 1)), Some(CellKind::Blocked));
        assert_eq!(G::from_codes(2, 2, &[0, 1, 2]), Err(NavError::CodesLength { expected: 4, found: 3 }));
        assert_eq!(G::from_codes(2, 2, &[0, 1, 3, 1]), Err(NavError::BadCellCode { index: 2, code: 3 }));
        assert_eq!(G::parse(&["..", "."]), Err(NavError::CodesLength { expected: 2, found: 1 }));
        assert_eq!(G::parse(&[".x"]), Err(NavError::BadCellCode { index: 1, code: b'x' }));
        assert_eq!(G::parse(&[]), Err(NavError::EmptyGrid));
    }

    #[test]
    fn every_cell_of_a_full_grid_round_trips() {
        // 20 cells span two words; neighbouring cells must not disturb each other.
        let mut g = G::new(5, 4).unwrap();
        for i in 0..20 {
            g.set(g.cell(i).unwrap(), CellKind::from_code((i % 3) as u8).unwrap()).unwrap();
        }
        for i in 0..20 {
            assert_eq!(g.kind_at(i), CellKind::from_code((i % 3) as u8).unwrap());
        }
        let f = G::filled(5, 4, CellKind::Blocked).unwrap();
        assert_eq!(f.count(CellKind::Blocked), 20);
    }
}
