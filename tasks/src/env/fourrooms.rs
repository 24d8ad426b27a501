//! Minigrid's FourRooms map, cell for cell: a seed gives the map
//! `minigrid.envs.FourRoomsEnv(agent_pos=None, goal_pos=None).reset(seed=seed)` builds.
//!
//! Minigrid 3.2's `FourRoomsEnv._gen_grid` on a 19 x 19 grid, with every draw from Gymnasium's
//! `np.random.default_rng(seed)` ([`Generator::integers`]; `reset` draws nothing before
//! `_gen_grid`):
//!
//! 1. outer walls, then for the rooms `(i, j)` in order `(0, 0), (1, 0), (0, 1), (1, 1)`
//!    (each `9 x 9` including its walls): if `i == 0`, the wall `x = 9` down the room and a
//!    door at `(9, integers(yT + 1, yT + 9))`; if `j == 0`, the wall `y = 9` across it and a
//!    door at `(integers(xL + 1, xL + 9), 9)`. Four draws in all: east door of the top-left
//!    room, south door of the top-left, south door of the top-right, east door of the
//!    bottom-left.
//! 2. the agent (`place_agent`): draw `x = integers(0, 19)`, then `y = integers(0, 19)`, until
//!    the cell is empty; then its direction `integers(0, 4)`.
//! 3. the goal (`place_obj`): the same rejection sampling, also refusing the agent's cell.
//!
//! Draws 1-3 are 32-bit draws that share numpy's buffered half word, so each 64-bit PCG64
//! output serves two of them.
//!
//! [`FourRoomsLayout::clutter`] is embex's own extension (thesis Ch. 7), not Minigrid's.
//!
//! ```
//! use embex_tasks::env::fourrooms::{Cell, Direction, FourRooms, Position};
//! // FourRoomsEnv().reset(seed=0), as tools/fourrooms_layouts.py recorded it.
//! let layout = FourRooms::generate(0);
//! assert_eq!(layout.agent(), Position { x: 3, y: 15 });
//! assert_eq!(layout.agent_dir(), Direction::Left);
//! assert_eq!(layout.goal(), Position { x: 13, y: 12 });
//! assert_eq!(layout.cell(Position { x: 13, y: 12 }), Some(Cell::Goal));
//! assert_eq!(layout.cell(Position { x: 9, y: 7 }), Some(Cell::Empty)); // a door
//! assert_eq!(layout.cell(Position { x: 9, y: 6 }), Some(Cell::Wall));
//! ```

use super::np_random::Generator;

/// The grid's width and height (Minigrid's `FourRoomsEnv.size`).
pub const SIZE: usize = 19;

/// A room's width and height, its walls included (`size // 2`).
const ROOM: usize = SIZE / 2;

/// What a cell holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Cell {
    /// Nothing (Minigrid's `None`): the agent can stand here.
    Empty,
    /// A Minigrid `Wall`.
    Wall,
    /// The Minigrid `Goal`.
    Goal,
    /// A cell blocked by [`FourRoomsLayout::clutter`] (embex's extension).
    Clutter,
}

impl Cell {
    /// The character the fixtures use: `'.'` empty, `'#'` wall, `'G'` goal, `'X'` clutter.
    pub fn symbol(self) -> char {
        match self {
            Cell::Empty => '.',
            Cell::Wall => '#',
            Cell::Goal => 'G',
            Cell::Clutter => 'X',
        }
    }
}

/// Where the agent faces (Minigrid's `agent_dir`: 0 right, 1 down, 2 left, 3 up).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Direction {
    /// `+x` (0).
    Right,
    /// `+y` (1).
    Down,
    /// `-x` (2).
    Left,
    /// `-y` (3).
    Up,
}

impl Direction {
    /// Minigrid's index, `0..4`.
    pub fn index(self) -> u8 {
        match self {
            Direction::Right => 0,
            Direction::Down => 1,
            Direction::Left => 2,
            Direction::Up => 3,
        }
    }

    /// The direction of a Minigrid index; `None` outside `0..4`.
    pub fn from_index(index: u8) -> Option<Self> {
        match index {
            0 => Some(Direction::Right),
            1 => Some(Direction::Down),
            2 => Some(Direction::Left),
            3 => Some(Direction::Up),
            _ => None,
        }
    }
}

/// A cell's column `x` and row `y`, both in `0..SIZE` (Minigrid's `(x, y)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Position {
    /// Column, from the left.
    pub x: usize,
    /// Row, from the top.
    pub y: usize,
}

/// One generated map: cells, agent and goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FourRoomsLayout {
    cells: [[Cell; SIZE]; SIZE],
    agent: Position,
    agent_dir: Direction,
    goal: Position,
}

impl FourRoomsLayout {
    /// The cells, row-major: `cells()[y][x]`. The agent is not a cell (as in Minigrid); the
    /// goal's cell is [`Cell::Goal`].
    pub fn cells(&self) -> &[[Cell; SIZE]; SIZE] {
        &self.cells
    }

    /// The cell at `pos`; `None` outside the grid.
    pub fn cell(&self, pos: Position) -> Option<Cell> {
        self.cells.get(pos.y).and_then(|row| row.get(pos.x)).copied()
    }

    /// The agent's start cell (always [`Cell::Empty`]).
    pub fn agent(&self) -> Position {
        self.agent
    }

    /// The agent's start direction.
    pub fn agent_dir(&self) -> Direction {
        self.agent_dir
    }

    /// The goal's cell.
    pub fn goal(&self) -> Position {
        self.goal
    }

    /// Blocks empty cells at random (embex's clutter, thesis Ch. 7; not part of Minigrid), and
    /// returns how many it blocked.
    ///
    /// The cells are visited in row-major order (`y` outer, `x` inner); each [`Cell::Empty`]
    /// cell other than the agent's draws one `rng.random()` and becomes [`Cell::Clutter`] when
    /// the draw is below `gamma`. Walls, the goal, the agent's cell and cells already
    /// cluttered draw nothing, so the number of draws is the number of candidate cells.
    /// `gamma <= 0` (or NaN) blocks nothing and `gamma >= 1` every candidate, with the same
    /// draws. Nothing checks that the goal stays reachable.
    pub fn clutter(&mut self, gamma: f64, rng: &mut Generator) -> usize {
        let agent = self.agent;
        let mut blocked = 0;
        for (y, row) in self.cells.iter_mut().enumerate() {
            for (x, cell) in row.iter_mut().enumerate() {
                if *cell != Cell::Empty || (Position { x, y }) == agent {
                    continue;
                }
                if rng.random() < gamma {
                    *cell = Cell::Clutter;
                    blocked += 1;
                }
            }
        }
        blocked
    }

    fn set(&mut self, x: usize, y: usize, cell: Cell) {
        if let Some(slot) = self.cells.get_mut(y).and_then(|row| row.get_mut(x)) {
            *slot = cell;
        }
    }

    /// Minigrid's `Grid.horz_wall(x, y, length)`.
    fn horz_wall(&mut self, x: usize, y: usize, length: usize) {
        for i in 0..length {
            self.set(x + i, y, Cell::Wall);
        }
    }

    /// Minigrid's `Grid.vert_wall(x, y, length)`.
    fn vert_wall(&mut self, x: usize, y: usize, length: usize) {
        for j in 0..length {
            self.set(x, y + j, Cell::Wall);
        }
    }
}

/// The FourRooms generator (Minigrid's `MiniGrid-FourRooms-v0` map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FourRooms;

impl FourRooms {
    /// The map of `FourRoomsEnv(agent_pos=None, goal_pos=None).reset(seed=seed)`.
    pub fn generate(seed: u64) -> FourRoomsLayout {
        Self::generate_with(&mut Generator::default_rng(u128::from(seed)))
    }

    /// The map `_gen_grid` builds drawing from `rng` (as `reset()` without a seed does, from
    /// the generator's current state); `rng` is left where Minigrid leaves `np_random`.
    pub fn generate_with(rng: &mut Generator) -> FourRoomsLayout {
        let mut layout = FourRoomsLayout {
            cells: [[Cell::Empty; SIZE]; SIZE],
            agent: Position { x: 0, y: 0 },
            agent_dir: Direction::Right,
            goal: Position { x: 0, y: 0 },
        };
        layout.horz_wall(0, 0, SIZE);
        layout.horz_wall(0, SIZE - 1, SIZE);
        layout.vert_wall(0, 0, SIZE);
        layout.vert_wall(SIZE - 1, 0, SIZE);
        for j in 0..2 {
            for i in 0..2 {
                let (x_left, y_top) = (i * ROOM, j * ROOM);
                let (x_right, y_bottom) = (x_left + ROOM, y_top + ROOM);
                if i + 1 < 2 {
                    layout.vert_wall(x_right, y_top, ROOM);
                    let y = rand_index(rng, y_top + 1, y_bottom);
                    layout.set(x_right, y, Cell::Empty);
                }
                if j + 1 < 2 {
                    layout.horz_wall(x_left, y_bottom, ROOM);
                    let x = rand_index(rng, x_left + 1, x_right);
                    layout.set(x, y_bottom, Cell::Empty);
                }
            }
        }
        // place_agent: place_obj(None) while agent_pos is (-1, -1), so only occupied cells
        // are refused; then the direction.
        layout.agent = place(&layout, rng, None);
        layout.agent_dir = match rand_index(rng, 0, 4) {
            0 => Direction::Right,
            1 => Direction::Down,
            2 => Direction::Left,
            _ => Direction::Up, // 3: integers(0, 4) is below 4
        };
        layout.goal = place(&layout, rng, Some(layout.agent));
        layout.set(layout.goal.x, layout.goal.y, Cell::Goal);
        layout
    }
}

/// `_rand_int(low, high)` for grid coordinates: `rng.integers(low, high)`.
fn rand_index(rng: &mut Generator, low: usize, high: usize) -> usize {
    // Grid coordinates are below SIZE, so they convert both ways without loss.
    let as_i64 = |v: usize| i64::try_from(v).unwrap_or(i64::MAX);
    usize::try_from(rng.integers(as_i64(low), as_i64(high))).unwrap_or(low)
}

/// `place_obj` over the whole grid: draw `x` then `y` in `0..SIZE` until the cell is empty and
/// not `agent`. The rooms always hold empty cells, so this ends with probability one (Minigrid
/// also retries without limit).
fn place(layout: &FourRoomsLayout, rng: &mut Generator, agent: Option<Position>) -> Position {
    loop {
        let x = rand_index(rng, 0, SIZE);
        let y = rand_index(rng, 0, SIZE);
        let pos = Position { x, y };
        if layout.cell(pos) == Some(Cell::Empty) && Some(pos) != agent {
            return pos;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_indices_round_trip() {
        for i in 0..4 {
            assert_eq!(Direction::from_index(i).map(Direction::index), Some(i));
        }
        assert_eq!(Direction::from_index(4), None);
    }

    #[test]
    fn clutter_draws_once_per_candidate_cell() {
        let base = FourRooms::generate(5);
        let candidates = base.cells().iter().flatten().filter(|&&c| c == Cell::Empty).count() - 1; // the agent's cell
        let mut all = base;
        let mut rng = Generator::default_rng(9);
        assert_eq!(all.clutter(1.0, &mut rng), candidates);
        let mut expected = Generator::default_rng(9);
        for _ in 0..candidates {
            expected.random();
        }
        assert_eq!(rng, expected);
        assert_eq!(all.cell(all.agent()), Some(Cell::Empty));
        assert_eq!(all.cell(all.goal()), Some(Cell::Goal));

        let mut none = base;
        assert_eq!(none.clutter(0.0, &mut Generator::default_rng(9)), 0);
        assert_eq!(none, base);
    }
}
