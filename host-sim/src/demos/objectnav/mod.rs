//! `embex demo objectnav`: embedding-guided object search (the thesis's chapter 5, Algorithm 2)
//! in household rooms, against the chapter-6 goal rule and a fully observing expert.
//!
//! The world comes from `models/objectnav/household.txt`: the four room types of the thesis's
//! Table 5.1 (kitchen, living room, bedroom, bathroom), the furniture of each and the objects
//! placed by a relation to a piece of it (on, in, near). An episode is one room, as each scene of
//! the thesis's is: 26 x 20 cells inside its walls, of the types in turn (seed mod 4), drawn with
//! numpy-compatible draws. Every piece of the type is placed (against a wall or free-standing, a
//! cell apart from the others) and every object with its probability: `on` a free cell beside
//! its piece, `in` the same but seen only from a cell next to it (a container is opened), `near`
//! a free cell 2-3 cells from it. The pieces are objects too: the agent sees a piece when it
//! sees one of its cells and goes to the free cell beside it nearest the room's centre.
//!
//! The query is the class of a drawn object at least two moves from a drawn start. The agent
//! sees all around within 6 cells (furniture occludes). Algorithm 2 (`embex_tasks::nav::search`):
//! among the objects in view that it has not visited, go to the one whose embedding is most
//! like the query's (the query itself when in view), else to the nearest frontier; execute the
//! first half of the plan (beta 0.5), look, decide again. It succeeds when a query object is in
//! view and one move away, within 300 moves. The goal rule (`embex_tasks::nav::goal`, chapter
//! 6) runs on the same episodes with the query as its goal: the closest query object in view,
//! else the nearest frontier, with no similarity. The expert sees the whole room: its path, the
//! shortest to one move from a query object, gives SPL = success * shortest / max(taken,
//! shortest).
//!
//! The embeddings are tables in `models/objectnav/` made by `tools/objectnav_embeddings.py`:
//! DeepWalk on the relation graph (the thesis's 20 walks of 8, window 3, 25 dimensions), a
//! text embedding (FastText trained on WordNet 3.0's glosses) and a random control.

use crate::demos::goal::{BUCKETS, mean};
use crate::plot::{MapCell, MapPlot};
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_tasks::env::np_random::Generator;
use embex_tasks::nav::astar::{Planner, UnknownCells};
use embex_tasks::nav::explain::{write_nfbe, write_search};
use embex_tasks::nav::fov::{self, Fov};
use embex_tasks::nav::goal::{self, Goal, GoalObject};
use embex_tasks::nav::grid::{CellKind, Grid, words};
use embex_tasks::nav::search::{Embeddings, Object, Search};
use embex_tasks::nav::{Cell, NavError};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// Map width: a room of 26 cells inside its walls.
pub const W: usize = 28;
/// Map height: a room of 20 cells inside its walls.
pub const H: usize = 22;
const CELLS: usize = W * H;
const OPEN: usize = embex_tasks::nav::astar::open_set_bound(CELLS);
const FRONTIERS: usize = 128;
type HouseGrid = Grid<W, H, { words(W, H) }>;
type HousePlanner = Planner<CELLS, OPEN>;

/// Step budget of an episode.
pub const MAX_STEPS: usize = 300;
/// View range (all around).
const VIEW: u16 = 6;
/// Reveal radius of frontier candidates.
const REVEAL: u16 = 3;
/// Moves from a query object that count as found.
const REACH: u16 = 1;
/// Part of each plan executed before looking again.
const BETA: f32 = 0.5;

/// The household world's definition, as shipped.
pub const HOUSEHOLD: &str = include_str!("../../../../models/objectnav/household.txt");
const HOUSEHOLD_LABEL: &str = "models/objectnav/household.txt";
/// The shipped embedding tables: name, file, contents.
pub const EMBEDDINGS: [(&str, &str, &str); 3] = [
    (
        "deepwalk",
        "models/objectnav/embeddings_deepwalk.tsv",
        include_str!("../../../../models/objectnav/embeddings_deepwalk.tsv"),
    ),
    (
        "text",
        "models/objectnav/embeddings_text.tsv",
        include_str!("../../../../models/objectnav/embeddings_text.tsv"),
    ),
    (
        "random",
        "models/objectnav/embeddings_random.tsv",
        include_str!("../../../../models/objectnav/embeddings_random.tsv"),
    ),
];

/// How an object stands to its piece of furniture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Relation {
    /// On a free cell beside the piece.
    On,
    /// Beside the piece, seen only from a cell next to it.
    In,
    /// On a free cell 2-3 cells from the piece.
    Near,
}

/// A piece of furniture of a room type.
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    /// Its class.
    pub class: u16,
    /// Width and height (cells) along a wall's direction: turned for a side wall.
    pub size: (usize, usize),
    /// Stands against a wall.
    pub wall: bool,
}

/// An object of a room type, placed by a relation to a piece.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Its class.
    pub class: u16,
    /// Its relation to the piece.
    pub relation: Relation,
    /// Index of the piece in its room's list.
    pub piece: usize,
    /// Probability that a room of its type has it.
    pub p: f64,
}

/// A room type with its furniture and objects.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomType {
    /// Its name (`kitchen`).
    pub name: String,
    /// Its furniture.
    pub pieces: Vec<Piece>,
    /// Its objects.
    pub objects: Vec<Placement>,
}

/// The household world: room types and the class names (furniture and objects, in the order
/// they first appear).
#[derive(Debug, Clone, PartialEq)]
pub struct Household {
    /// The room types.
    pub rooms: Vec<RoomType>,
    /// Class names; a class id indexes this list and the embedding tables' rows.
    pub classes: Vec<String>,
}

impl Household {
    /// Reads the definition (see the file's header); errors name `label` and the line.
    pub fn parse(text: &str, label: &str) -> Result<Household> {
        let mut h = Household { rooms: Vec::new(), classes: Vec::new() };
        for (n, line) in text.lines().enumerate() {
            let bad = |what: String| Error::usage(format!("{label}:{}: {what}", n + 1));
            let f: Vec<&str> = line.split_whitespace().collect();
            let Some(&kind) = f.first() else { continue };
            if kind.starts_with('#') {
                continue;
            }
            let want = match kind {
                "room" => 2,
                "furniture" => 4,
                "object" => 5,
                _ => return Err(bad(format!("unknown line kind '{kind}' (room, furniture or object)"))),
            };
            if f.len() != want {
                return Err(bad(format!("'{kind}' takes {} fields, found {}", want - 1, f.len() - 1)));
            }
            if kind == "room" {
                if h.rooms.iter().any(|r| r.name == f[1]) {
                    return Err(bad(format!("room type '{}' twice", f[1])));
                }
                h.rooms.push(RoomType { name: f[1].to_string(), pieces: Vec::new(), objects: Vec::new() });
                continue;
            }
            let class = match h.classes.iter().position(|c| c == f[1]) {
                Some(i) => i,
                None => {
                    h.classes.push(f[1].to_string());
                    h.classes.len() - 1
                }
            } as u16;
            let Some(room) = h.rooms.last_mut() else {
                return Err(bad(format!("'{kind}' before any room")));
            };
            if kind == "furniture" {
                let size = f[2]
                    .split_once('x')
                    .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
                    .filter(|&(w, h)| (1..=6).contains(&w) && (1..=6).contains(&h))
                    .ok_or_else(|| bad(format!("size '{}' is not <w>x<h> of 1 to 6 cells", f[2])))?;
                let wall = match f[3] {
                    "wall" => true,
                    "free" => false,
                    other => return Err(bad(format!("'{other}' is neither wall nor free"))),
                };
                if room.pieces.iter().any(|p| p.class == class) {
                    return Err(bad(format!("piece '{}' twice in {}", f[1], room.name)));
                }
                room.pieces.push(Piece { class, size, wall });
            } else {
                let relation = match f[2] {
                    "on" => Relation::On,
                    "in" => Relation::In,
                    "near" => Relation::Near,
                    other => return Err(bad(format!("relation '{other}' is not on, in or near"))),
                };
                let piece =
                    room.pieces.iter().position(|p| h.classes[usize::from(p.class)] == f[3]).ok_or_else(
                        || bad(format!("no piece '{}' in {} above this line", f[3], room.name)),
                    )?;
                let p = f[4]
                    .parse::<f64>()
                    .ok()
                    .filter(|p| *p > 0.0 && *p <= 1.0)
                    .ok_or_else(|| bad(format!("probability '{}' is not in (0, 1]", f[4])))?;
                room.objects.push(Placement { class, relation, piece, p });
            }
        }
        if h.rooms.len() != 4 {
            return Err(Error::usage(format!("{label}: {} room types; the household has 4", h.rooms.len())));
        }
        if let Some(r) = h.rooms.iter().find(|r| r.objects.is_empty()) {
            return Err(Error::usage(format!("{label}: room type {} has no objects", r.name)));
        }
        Ok(h)
    }

    /// The shipped household.
    pub fn shipped() -> Result<Household> {
        Household::parse(HOUSEHOLD, HOUSEHOLD_LABEL)
    }

    /// The relation graph's edges: a piece to its room type, an object to its piece (named
    /// `room:<type>` and by class; each edge once).
    pub fn relation_graph(&self) -> Vec<(String, String, &'static str)> {
        let mut edges = Vec::new();
        for r in &self.rooms {
            for p in &r.pieces {
                edges.push((format!("room:{}", r.name), self.classes[usize::from(p.class)].clone(), "has"));
            }
            for o in &r.objects {
                let rel = match o.relation {
                    Relation::On => "on",
                    Relation::In => "in",
                    Relation::Near => "near",
                };
                let piece = &self.classes[usize::from(r.pieces[o.piece].class)];
                edges.push((self.classes[usize::from(o.class)].clone(), piece.clone(), rel));
            }
        }
        edges.sort();
        edges.dedup();
        edges
    }
}

/// An embedding table: its rows in class order, checked against the household's classes.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Its name (`deepwalk`).
    pub name: String,
    /// Row-major values.
    pub values: Vec<f32>,
    /// Values per row.
    pub dim: usize,
}

impl Table {
    /// Reads a table (`#` comment lines, then `class<TAB>v0<TAB>v1...` per class in the
    /// household's class order); errors name `label` and the line.
    pub fn parse(name: &str, text: &str, label: &str, household: &Household) -> Result<Table> {
        let mut values = Vec::new();
        let mut dim = 0usize;
        let mut rows = 0usize;
        for (n, line) in text.lines().enumerate() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            let bad = |what: String| Error::usage(format!("{label}:{}: {what}", n + 1));
            let mut f = line.split('\t');
            let class = f.next().unwrap_or_default();
            match household.classes.get(rows) {
                Some(c) if c == class => {}
                Some(c) => {
                    return Err(bad(format!(
                        "row {rows} is '{class}', the household's class {rows} is '{c}'"
                    )));
                }
                None => {
                    return Err(bad(format!("'{class}': more rows than the household's {} classes", rows)));
                }
            }
            let before = values.len();
            for v in f {
                values.push(v.parse::<f32>().map_err(|_| bad(format!("'{v}' is not a number")))?);
            }
            let d = values.len() - before;
            if rows == 0 {
                dim = d;
            } else if d != dim {
                return Err(bad(format!("{d} values, the first row has {dim}")));
            }
            rows += 1;
        }
        if rows != household.classes.len() {
            return Err(Error::usage(format!(
                "{label}: {rows} rows, the household has {} classes",
                household.classes.len()
            )));
        }
        Embeddings::new(&values, dim).map_err(|e| Error::usage(format!("{label}: {e}")))?;
        Ok(Table { name: name.to_string(), values, dim })
    }

    /// The shipped tables.
    pub fn shipped(household: &Household) -> Result<Vec<Table>> {
        EMBEDDINGS.iter().map(|(name, label, text)| Table::parse(name, text, label, household)).collect()
    }
}

/// Something the agent can see and go to: a piece of furniture or an object.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The cell the agent goes to (free).
    pub cell: Cell,
    /// Its class.
    pub class: u16,
    /// Index of its room type in the household.
    pub room: usize,
    /// Furniture (a landmark), not an object one can search for.
    pub furniture: bool,
    /// The cells of the piece it is `in` (empty otherwise): it is seen only from a cell next to
    /// one of them or to it, where the agent opens the container.
    pub container: Vec<Cell>,
    /// The cells whose sight shows it: the piece's cells, or the object's cell.
    pub sight: Vec<Cell>,
}

/// An episode's room (a house of one room): walls and furniture, the items and its type.
pub struct House {
    /// Walls and furniture blocked, the rest free.
    pub truth: HouseGrid,
    /// Furniture and objects.
    pub items: Vec<Item>,
    /// The room type (index into the household).
    pub layout: [usize; 1],
}

fn draw(rng: &mut Generator, n: usize) -> usize {
    rng.integers(0, n as i64) as usize
}

const WALLS_X: [usize; 2] = [0, W - 1];
const WALLS_Y: [usize; 2] = [0, H - 1];

/// Interior bounds (inclusive) of room `k` (row-major over 2 x 2).
fn interior(k: usize) -> (usize, usize, usize, usize) {
    let (i, j) = (k, 0);
    (WALLS_X[i] + 1, WALLS_X[i + 1] - 1, WALLS_Y[j] + 1, WALLS_Y[j + 1] - 1)
}

/// Free cells reachable from `start` (4-connected).
fn reachable(g: &HouseGrid, start: Cell) -> Vec<bool> {
    let mut seen = vec![false; CELLS];
    let mut queue = vec![start];
    seen[usize::from(start.y) * W + usize::from(start.x)] = true;
    while let Some(c) = queue.pop() {
        for n in neighbours(c) {
            let k = usize::from(n.y) * W + usize::from(n.x);
            if !seen[k] && g.get(n) == Some(CellKind::Free) {
                seen[k] = true;
                queue.push(n);
            }
        }
    }
    seen
}

fn neighbours(c: Cell) -> impl Iterator<Item = Cell> {
    [(0i32, -1i32), (-1, 0), (1, 0), (0, 1)].into_iter().filter_map(move |(dx, dy)| {
        let (x, y) = (i32::from(c.x) + dx, i32::from(c.y) + dy);
        (x >= 0 && y >= 0 && x < W as i32 && y < H as i32).then(|| Cell::new(x as u16, y as u16))
    })
}

/// Chebyshev distance from a cell to a rectangle `(x0, y0, w, h)` (0 inside).
fn rect_distance(c: (usize, usize), r: (usize, usize, usize, usize)) -> usize {
    let gap = |v: usize, lo: usize, len: usize| {
        if v < lo {
            lo - v
        } else if v >= lo + len {
            v + 1 - lo - len
        } else {
            0
        }
    };
    gap(c.0, r.0, r.2).max(gap(c.1, r.1, r.3))
}

impl House {
    /// The room of `seed` with the agent's start (free; every item reachable from it).
    pub fn generate(household: &Household, seed: u64) -> Result<(House, Cell)> {
        let bad = |e: NavError| Error::usage(format!("household {seed}: {e}"));
        let mut rng = Generator::default_rng(u128::from(seed) + (5u128 << 64));
        let mut g = HouseGrid::filled(W, H, CellKind::Free).map_err(bad)?;
        let set =
            |g: &mut HouseGrid, x: usize, y: usize, k: CellKind| g.set(Cell::new(x as u16, y as u16), k);
        for x in 0..W {
            for &y in &WALLS_Y {
                set(&mut g, x, y, CellKind::Blocked).map_err(bad)?;
            }
        }
        for y in 0..H {
            for &x in &WALLS_X {
                set(&mut g, x, y, CellKind::Blocked).map_err(bad)?;
            }
        }
        // The room types in turn, so every type has a quarter of the episodes.
        let layout = [(seed % household.rooms.len() as u64) as usize];
        let mut items = Vec::new();
        for (k, &t) in layout.iter().enumerate() {
            let (x0, x1, y0, y1) = interior(k);
            let centre = ((x0 + x1) / 2, (y0 + y1) / 2);
            // Each piece: up to 60 drawn positions; the first clear one is taken.
            let mut rects: Vec<Option<(usize, usize, usize, usize)>> = Vec::new();
            for piece in &household.rooms[t].pieces {
                let mut placed = None;
                for _ in 0..60 {
                    let (w, h) = piece.size;
                    let (x, y, w, h) = if piece.wall {
                        match draw(&mut rng, 4) {
                            0 => (x0 + draw(&mut rng, x1 + 2 - x0 - w), y0, w, h),
                            1 => (x0 + draw(&mut rng, x1 + 2 - x0 - w), y1 + 1 - h, w, h),
                            2 => (x0, y0 + draw(&mut rng, y1 + 2 - y0 - w), h, w),
                            _ => (x1 + 1 - h, y0 + draw(&mut rng, y1 + 2 - y0 - w), h, w),
                        }
                    } else {
                        let (w, h) = if draw(&mut rng, 2) == 0 { (w, h) } else { (h, w) };
                        (
                            x0 + 2 + draw(&mut rng, x1 - x0 - 2 - w),
                            y0 + 2 + draw(&mut rng, y1 - y0 - 2 - h),
                            w,
                            h,
                        )
                    };
                    let r = (x, y, w, h);
                    let clear_of_pieces = rects.iter().flatten().all(|&o| {
                        // A free cell between any two pieces.
                        (x..x + w).all(|cx| (y..y + h).all(|cy| rect_distance((cx, cy), o) >= 2))
                    });
                    if clear_of_pieces {
                        placed = Some(r);
                        break;
                    }
                }
                if let Some((x, y, w, h)) = placed {
                    for cx in x..x + w {
                        for cy in y..y + h {
                            set(&mut g, cx, cy, CellKind::Blocked).map_err(bad)?;
                        }
                    }
                }
                rects.push(placed);
            }
            // The pieces as landmarks: the free cell beside each nearest the room's centre.
            for (piece, rect) in household.rooms[t].pieces.iter().zip(&rects) {
                let Some(r) = *rect else { continue };
                let beside = ring(&g, k, r, 1, 1);
                let Some(&cell) = beside.iter().min_by_key(|c| {
                    (usize::from(c.x).abs_diff(centre.0) + usize::from(c.y).abs_diff(centre.1), c.y, c.x)
                }) else {
                    continue;
                };
                let sight = cells_of(r);
                items.push(Item {
                    cell,
                    class: piece.class,
                    room: t,
                    furniture: true,
                    container: Vec::new(),
                    sight,
                });
            }
            // Objects, each with its probability, on distinct cells.
            for o in &household.rooms[t].objects {
                if rng.random() >= o.p {
                    continue;
                }
                let Some(r) = rects[o.piece] else { continue };
                let (lo, hi) = if o.relation == Relation::Near { (2, 3) } else { (1, 1) };
                let mut cells = ring(&g, k, r, lo, hi);
                cells.retain(|c| !items.iter().any(|i: &Item| !i.furniture && i.cell == *c));
                if cells.is_empty() {
                    continue;
                }
                let cell = cells[draw(&mut rng, cells.len())];
                let container = if o.relation == Relation::In { cells_of(r) } else { Vec::new() };
                items.push(Item {
                    cell,
                    class: o.class,
                    room: t,
                    furniture: false,
                    container,
                    sight: vec![cell],
                });
            }
        }
        // The start: a free cell of the largest region; items elsewhere are dropped.
        let free: Vec<Cell> =
            (0..g.len()).filter_map(|k| g.cell(k)).filter(|&c| g.get(c) == Some(CellKind::Free)).collect();
        let mut start = free[draw(&mut rng, free.len())];
        let mut reach = reachable(&g, start);
        if reach.iter().filter(|&&r| r).count() * 2 < free.len() {
            // A pocket: start from the first cell of the room's centre region instead.
            start = free[free.len() / 2];
            reach = reachable(&g, start);
        }
        items.retain(|i| reach[usize::from(i.cell.y) * W + usize::from(i.cell.x)]);
        Ok((House { truth: g, items, layout }, start))
    }

    /// Whether the agent at `agent` sees item `i` in `belief`.
    fn sees(&self, i: &Item, belief: &HouseGrid, agent: Cell) -> bool {
        let next_to = |c: &Cell| agent.x.abs_diff(c.x).max(agent.y.abs_diff(c.y)) <= 1;
        let open = i.container.is_empty() || next_to(&i.cell) || i.container.iter().any(next_to);
        open && i.sight.iter().any(|&c| belief.get(c) != Some(CellKind::Unknown))
    }
}

/// The cells of rectangle `(x0, y0, w, h)`.
fn cells_of(r: (usize, usize, usize, usize)) -> Vec<Cell> {
    (r.0..r.0 + r.2).flat_map(|x| (r.1..r.1 + r.3).map(move |y| Cell::new(x as u16, y as u16))).collect()
}

/// Free cells of room `k` at Chebyshev distance `lo..=hi` from rectangle `r`, in row order.
fn ring(g: &HouseGrid, k: usize, r: (usize, usize, usize, usize), lo: usize, hi: usize) -> Vec<Cell> {
    let (x0, x1, y0, y1) = interior(k);
    let mut out = Vec::new();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = rect_distance((x, y), r);
            // `on` and `in` are beside the piece: 4-adjacent, not at a corner.
            let beside = lo > 1 || (x >= r.0 && x < r.0 + r.2) || (y >= r.1 && y < r.1 + r.3);
            let c = Cell::new(x as u16, y as u16);
            if (lo..=hi).contains(&d) && beside && g.get(c) == Some(CellKind::Free) {
                out.push(c);
            }
        }
    }
    out
}

/// One episode's query: the class searched for, the expert's path and the room type of the
/// query object it goes to.
#[derive(Debug, Clone, Copy)]
pub struct Query {
    /// The class.
    pub class: u16,
    /// Moves of the shortest path to one move from a query object.
    pub shortest: usize,
    /// The room type (index into the household) of the object the expert goes to.
    pub room: usize,
}

/// The query of episode `seed`: a drawn object's class, at least two moves from the start
/// (redrawn up to 20 times; `None` when no object is).
pub fn draw_query(seed: u64, house: &House, start: Cell) -> Result<Option<Query>> {
    let bad = |e: NavError| Error::usage(format!("household episode {seed}: {e}"));
    let mut rng = Generator::default_rng(u128::from(seed) + (6u128 << 64));
    let objects: Vec<&Item> = house.items.iter().filter(|i| !i.furniture).collect();
    if objects.is_empty() {
        return Ok(None);
    }
    let mut planner: Box<HousePlanner> = Box::new(Planner::new(UnknownCells::Blocked));
    for _ in 0..20 {
        let class = objects[draw(&mut rng, objects.len())].class;
        let mut best: Option<(usize, usize)> = None;
        for i in objects.iter().filter(|i| i.class == class) {
            let d = usize::from(planner.distance(&house.truth, start, i.cell).map_err(bad)?);
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, i.room));
            }
        }
        if let Some((d, room)) = best.filter(|&(d, _)| d > usize::from(REACH)) {
            return Ok(Some(Query { class, shortest: d - usize::from(REACH), room }));
        }
    }
    Ok(None)
}

/// How the agent chooses.
#[derive(Debug, Clone, Copy)]
pub enum Method<'a> {
    /// Algorithm 2 with an embedding table.
    Search(&'a Table),
    /// The chapter-6 goal rule (no similarity).
    GoalRule,
}

/// What one episode gave.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// A query object in view within reach, within the budget.
    pub success: bool,
    /// Moves taken.
    pub steps: usize,
    /// Decisions and their sentences (kept when asked).
    pub sentences: Vec<(usize, String)>,
    /// The agent's cells.
    pub trail: Vec<(u16, u16)>,
}

impl Outcome {
    /// Success weighted by path length against `shortest`.
    pub fn spl(&self, shortest: usize) -> f64 {
        crate::demos::goal::spl(self.success, shortest, self.steps)
    }
}

/// Runs one episode of `method` on `house` from `start` for `query`.
pub fn run(
    household: &Household,
    house: &House,
    start: Cell,
    query: u16,
    method: Method<'_>,
    keep_sentences: bool,
) -> Result<Outcome> {
    let bad = |e: NavError| Error::usage(format!("objectnav episode: {e}"));
    let names: Vec<&str> = household.classes.iter().map(String::as_str).collect();
    let search = match method {
        Method::Search(t) => Some(
            Search::new(Embeddings::new(&t.values, t.dim).map_err(bad)?, query, REACH, BETA).map_err(bad)?,
        ),
        Method::GoalRule => None,
    };
    let goal = Goal { class: Some(query), colour: None, room: None };
    let mut planner: Box<HousePlanner> = Box::new(Planner::new(UnknownCells::Passable));
    let mut belief = HouseGrid::new(W, H).map_err(bad)?;
    let view = Fov::around(VIEW);
    let mut agent = start;
    fov::observe(&view, &house.truth, &mut belief, agent).map_err(bad)?;
    // Per item: visited (the agent stood on its cell).
    let mut visited_all = vec![false; house.items.len()];
    let mut path = vec![Cell::default(); CELLS];
    let mut out =
        Outcome { success: false, steps: 0, sentences: Vec::new(), trail: vec![(start.x, start.y)] };
    let mut idle = 0usize;
    while out.steps < MAX_STEPS && idle < 3 {
        // What is in view now (Algorithm 2 weighs the objects in the field of view).
        let mut now = HouseGrid::new(W, H).map_err(bad)?;
        fov::observe(&view, &house.truth, &mut now, agent).map_err(bad)?;
        for (k, it) in house.items.iter().enumerate() {
            visited_all[k] |= it.cell == agent;
        }
        let known: Vec<usize> =
            (0..house.items.len()).filter(|&k| house.sees(&house.items[k], &now, agent)).collect();
        let visited: Vec<bool> = known.iter().map(|&k| visited_all[k]).collect();
        let (len, found, sentence) = if let Some(s) = &search {
            let objects: Vec<Object> = known
                .iter()
                .map(|&k| Object { cell: house.items[k].cell, class: house.items[k].class })
                .collect();
            let r = match s.step::<W, H, { words(W, H) }, CELLS, OPEN, FRONTIERS>(
                &mut planner,
                &belief,
                agent,
                &objects,
                &visited,
                REVEAL,
                &mut path,
            ) {
                Ok(r) => r,
                Err(NavError::NoTarget | NavError::UnreachableQuery) => break,
                Err(e) => return Err(bad(e)),
            };
            let mut text = String::new();
            if keep_sentences {
                let _ = write_search(&r, &names, query, &mut text);
            }
            (usize::from(r.steps), r.found, text)
        } else {
            // The goal rule: found when a seen query object is one move away.
            let near = known.iter().any(|&k| {
                let i = &house.items[k];
                i.class == query && i.cell.x.abs_diff(agent.x) + i.cell.y.abs_diff(agent.y) <= REACH
            });
            let objects: Vec<GoalObject> = known
                .iter()
                .map(|&k| GoalObject {
                    cell: house.items[k].cell,
                    class: house.items[k].class,
                    colour: 0,
                    room: 0,
                })
                .collect();
            if near {
                (0, true, String::new())
            } else {
                let r = match goal::step::<W, H, { words(W, H) }, CELLS, OPEN, FRONTIERS>(
                    &mut planner,
                    &belief,
                    agent,
                    &goal,
                    &objects,
                    &visited,
                    REVEAL,
                    &mut path,
                ) {
                    Ok(r) => r,
                    Err(NavError::NoTarget) => break,
                    Err(e) => return Err(bad(e)),
                };
                let mut text = String::new();
                if keep_sentences {
                    goal_sentence(&r, &names, &mut text);
                }
                // The rule executes the same part of its plan as the search: ceil(beta * len).
                let len = usize::from(r.path_len);
                let steps = if len == 0 { 0 } else { ((BETA * len as f32).ceil() as usize).clamp(1, len) };
                (steps, false, text)
            }
        };
        if keep_sentences && !sentence.is_empty() {
            out.sentences.push((out.steps, sentence));
        }
        if found {
            out.success = true;
            break;
        }
        let mut moved = false;
        for &next in &path[1..=len] {
            if out.steps >= MAX_STEPS {
                break;
            }
            if house.truth.get(next) != Some(CellKind::Free) {
                // Planned through an unknown cell that is blocked: seen now (it is adjacent).
                break;
            }
            agent = next;
            moved = true;
            out.steps += 1;
            out.trail.push((agent.x, agent.y));
            fov::observe(&view, &house.truth, &mut belief, agent).map_err(bad)?;
        }
        idle = if moved { 0 } else { idle + 1 };
    }
    Ok(out)
}

/// The goal rule's decision in words (the chapter-6 writer names colours and rooms, which this
/// world's objects do not have).
fn goal_sentence(r: &goal::GoalRecord, names: &[&str], out: &mut String) {
    if let Some(f) = &r.frontier {
        out.push_str("no seen object of the class searched for: ");
        let _ = write_nfbe(f, out);
    } else if let Some(t) = &r.chosen {
        let name = names.get(usize::from(t.object.class)).copied().unwrap_or("object");
        let _ = write!(
            out,
            "to the {name} at ({}, {}), the closest seen: {} moves",
            t.object.cell.x, t.object.cell.y, t.path_len
        );
    }
}

/// One episode's outcome for every method: the tables' in order, then the goal rule's.
#[derive(Debug, Clone)]
pub struct Episode {
    /// The seed.
    pub seed: u64,
    /// The query.
    pub query: Query,
    /// Per method.
    pub outcomes: Vec<Outcome>,
}

/// Episode `seed` for every table and the goal rule (`None` when the house has no query).
pub fn episode(household: &Household, tables: &[Table], seed: u64, keep: bool) -> Result<Option<Episode>> {
    let (house, start) = House::generate(household, seed)?;
    let Some(query) = draw_query(seed, &house, start)? else { return Ok(None) };
    let mut outcomes = Vec::with_capacity(tables.len() + 1);
    for t in tables {
        outcomes.push(run(household, &house, start, query.class, Method::Search(t), keep)?);
    }
    outcomes.push(run(household, &house, start, query.class, Method::GoalRule, keep)?);
    Ok(Some(Episode { seed, query, outcomes }))
}

/// What one method gave over some episodes.
#[derive(Debug, Clone, Copy)]
struct Score {
    episodes: usize,
    sr: f64,
    spl: f64,
}

/// SR and SPL of method `m` over `runs`, overall and per path-length bucket.
fn score(runs: &[&Episode], m: usize) -> (Score, [Score; 3]) {
    let of = |runs: &mut dyn Iterator<Item = &&Episode>| {
        let runs: Vec<&&Episode> = runs.collect();
        Score {
            episodes: runs.len(),
            sr: mean(runs.iter().map(|e| f64::from(u8::from(e.outcomes[m].success)))),
            spl: mean(runs.iter().map(|e| e.outcomes[m].spl(e.query.shortest))),
        }
    };
    let buckets =
        BUCKETS.map(|(_, lo, hi)| of(&mut runs.iter().filter(|e| (lo..hi).contains(&e.query.shortest))));
    (of(&mut runs.iter()), buckets)
}

/// The per-bucket scores as `results.json` holds them.
fn bucket_json(b: &[Score; 3]) -> serde_json::Value {
    BUCKETS
        .iter()
        .zip(b)
        .map(|((name, ..), s)| serde_json::json!({"bucket": name, "episodes": s.episodes, "sr": s.sr, "spl": s.spl}))
        .collect()
}

/// `l<10=<spl> l10-20=<spl> l>=20=<spl>`, `-` for an empty bucket.
fn bucket_text(b: &[Score; 3]) -> String {
    let one = |s: &Score| if s.episodes == 0 { "-".to_string() } else { format!("{:.3}", s.spl) };
    format!("l<10={} l10-20={} l>=20={}", one(&b[0]), one(&b[1]), one(&b[2]))
}

/// `embex demo objectnav`: `episodes` seeded episodes; prints `objectnav <room> <embedding>:
/// SR=<x> SPL=<y> l<10=<a> l10-20=<b> l>=20=<c>` (a, b, c: the SPL in each path-length bucket)
/// per room type and overall (`all`), then `goal rule: SR=<x> SPL=<y>`; writes `episodes.csv`,
/// `results.json`, `relations.csv` (the relation graph), `decisions_<method>.txt` (the first
/// episode's sentences) and the first episode's map with each method's trail.
pub fn demo(out: &Path, episodes: usize, threads: Option<usize>) -> Result<()> {
    if episodes == 0 {
        return Err(Error::usage("demo objectnav: --episodes must be at least 1"));
    }
    let household = Household::shipped()?;
    let tables = Table::shipped(&household)?;
    let pool = crate::workers::thread_pool(threads)?;
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, format!("cannot create: {e}")))?;
    let progress = crate::workers::progress_bar(episodes, "episodes");
    let drawn: Vec<Option<Episode>> = pool.install(|| {
        (0..episodes as u64)
            .into_par_iter()
            .map(|s| {
                let e = episode(&household, &tables, s, s == 0);
                if let Some(p) = &progress {
                    p.inc(1);
                }
                e
            })
            .collect::<Result<_>>()
    })?;
    if let Some(p) = progress {
        p.finish_and_clear();
    }
    let runs: Vec<Episode> = drawn.into_iter().flatten().collect();
    if runs.is_empty() {
        return Err(Error::usage("demo objectnav: no episode had an object to search for"));
    }
    let mut methods: Vec<&str> = tables.iter().map(|t| t.name.as_str()).collect();
    methods.push("goal_rule");
    let mut rows = Vec::new();
    let rooms: Vec<(String, Option<usize>)> = household
        .rooms
        .iter()
        .enumerate()
        .map(|(k, r)| (r.name.clone(), Some(k)))
        .chain([("all".to_string(), None)])
        .collect();
    for (room, k) in &rooms {
        let subset: Vec<&Episode> = runs.iter().filter(|e| k.is_none_or(|k| e.query.room == k)).collect();
        for (m, name) in methods.iter().enumerate() {
            let (all, b) = score(&subset, m);
            if m < tables.len() {
                println!(
                    "objectnav {room} {name}: SR={:.3} SPL={:.3} {} ({} episodes)",
                    all.sr,
                    all.spl,
                    bucket_text(&b),
                    all.episodes
                );
            }
            rows.push(
                serde_json::json!({"room": room, "method": name, "episodes": all.episodes, "sr": all.sr,
                "spl": all.spl, "buckets": bucket_json(&b)}),
            );
        }
    }
    let (all, b) = score(&runs.iter().collect::<Vec<_>>(), tables.len());
    println!(
        "goal rule: SR={:.3} SPL={:.3} {} ({} episodes; expert SR=1 SPL=1)",
        all.sr,
        all.spl,
        bucket_text(&b),
        runs.len()
    );
    let mut csv = String::from("seed,query,room,shortest");
    for m in &methods {
        let _ = write!(csv, ",{m}_success,{m}_steps,{m}_spl");
    }
    csv.push('\n');
    for e in &runs {
        let _ = write!(
            csv,
            "{},{},{},{}",
            e.seed,
            household.classes[usize::from(e.query.class)],
            household.rooms[e.query.room].name,
            e.query.shortest
        );
        for o in &e.outcomes {
            let _ = write!(csv, ",{},{},{}", u8::from(o.success), o.steps, o.spl(e.query.shortest));
        }
        csv.push('\n');
    }
    write_atomic(&out.join("episodes.csv"), csv.as_bytes())?;
    let mut graph = String::from("source,target,relation\n");
    for (a, b, r) in household.relation_graph() {
        let _ = writeln!(graph, "{a},{b},{r}");
    }
    write_atomic(&out.join("relations.csv"), graph.as_bytes())?;
    // Each table against the random control, paired over the same episodes: the mean SPL
    // difference and the half-width of its 95% interval (normal approximation).
    let random = tables.iter().position(|t| t.name == "random");
    let mut paired = Vec::new();
    for (m, t) in tables.iter().enumerate() {
        let Some(r) = random.filter(|&r| r != m) else { continue };
        for (name, lo, hi) in [("all", 0, usize::MAX)].into_iter().chain(BUCKETS) {
            let d: Vec<f64> = runs
                .iter()
                .filter(|e| (lo..hi).contains(&e.query.shortest))
                .map(|e| e.outcomes[m].spl(e.query.shortest) - e.outcomes[r].spl(e.query.shortest))
                .collect();
            let n = d.len() as f64;
            let mu = mean(d.iter().copied());
            let sd = if d.len() > 1 {
                (d.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            paired.push(serde_json::json!({"method": t.name, "bucket": name, "episodes": d.len(),
                "spl_minus_random": mu, "ci95": 1.96 * sd / n.max(1.0).sqrt()}));
        }
    }
    let results = serde_json::json!({
        "config": {"width": W, "height": H, "view_range": VIEW, "beta": BETA, "reach": REACH,
                   "max_steps": MAX_STEPS, "episodes": episodes, "episodes_with_query": runs.len(),
                   "embeddings": tables.iter().map(|t| serde_json::json!({"name": t.name, "dim": t.dim}))
                       .collect::<Vec<_>>()},
        "results": rows,
        "paired_vs_random": paired,
        "expert": {"sr": 1.0, "spl": 1.0},
    });
    write_atomic(&out.join("results.json"), format!("{results:#}\n").as_bytes())?;
    // The first episode with a query: its sentences and its map per method.
    let first = &runs[0];
    let (house, _) = House::generate(&household, first.seed)?;
    let query = &household.classes[usize::from(first.query.class)];
    let cells = MapCell::of_truth(&house.truth);
    let targets: Vec<(u16, u16)> = house
        .items
        .iter()
        .filter(|i| !i.furniture && i.class == first.query.class)
        .map(|i| (i.cell.x, i.cell.y))
        .collect();
    for (m, o) in methods.iter().zip(&first.outcomes) {
        let mut text = format!(
            "episode {}: find the {query} ({} move{} for the expert), {m}: {} in {} moves\n",
            first.seed,
            first.query.shortest,
            if first.query.shortest == 1 { "" } else { "s" },
            if o.success { "found" } else { "not found" },
            o.steps
        );
        for (step, s) in &o.sentences {
            let _ = writeln!(text, "step {step}: {s}");
        }
        write_atomic(&out.join(format!("decisions_{m}.txt")), text.as_bytes())?;
        let end = *o.trail.last().unwrap_or(&(0, 0));
        MapPlot {
            title: &format!(
                "episode {}: find the {query}, {m} (dots: the {query}s, ring: where it stopped)",
                first.seed
            ),
            cells: &cells,
            width: W,
            trajectory: &o.trail,
            frontiers: &targets,
            chosen: end,
        }
        .save(out, &format!("map_episode{}_{m}", first.seed))?;
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room_index(c: Cell) -> usize {
        usize::from(c.x >= W as u16)
    }

    #[test]
    fn the_shipped_household_and_tables_agree() {
        let h = Household::shipped().unwrap();
        let names: Vec<&str> = h.rooms.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["kitchen", "living_room", "bedroom", "bathroom"]);
        let tables = Table::shipped(&h).unwrap();
        let dims: Vec<usize> = tables.iter().map(|t| t.dim).collect();
        assert_eq!(dims, [25, 50, 25]);
        for t in &tables {
            assert_eq!(t.values.len(), t.dim * h.classes.len());
        }
    }

    #[test]
    fn bad_definitions_name_the_line() {
        let e = Household::parse("room kitchen\nobject milk in fridge 0.5\n", "h.txt").unwrap_err();
        assert_eq!(e.to_string(), "h.txt:2: no piece 'fridge' in kitchen above this line");
        let e = Household::parse("furniture bed 3x2 wall\n", "h.txt").unwrap_err();
        assert_eq!(e.to_string(), "h.txt:1: 'furniture' before any room");
        let e = Household::parse("room a\nfurniture bed 3y2 wall\n", "h.txt").unwrap_err();
        assert_eq!(e.to_string(), "h.txt:2: size '3y2' is not <w>x<h> of 1 to 6 cells");
        let e = Household::parse("room a\nfurniture bed 3x2 wall\nobject pillow on bed 1.5\n", "h.txt")
            .unwrap_err();
        assert_eq!(e.to_string(), "h.txt:3: probability '1.5' is not in (0, 1]");
        let e = Household::parse("room a\nfurniture bed 3x2 wall\nobject pillow on bed 1\n", "h.txt")
            .unwrap_err();
        assert_eq!(e.to_string(), "h.txt: 1 room types; the household has 4");
        let h = Household::shipped().unwrap();
        let e = Table::parse("x", "refrigerator\t1\t0\ncounter\t1\n", "t.tsv", &h).unwrap_err();
        assert_eq!(e.to_string(), "t.tsv:2: 1 values, the first row has 2");
        let e = Table::parse("x", "counter\t1\n", "t.tsv", &h).unwrap_err();
        assert_eq!(e.to_string(), "t.tsv:1: row 0 is 'counter', the household's class 0 is 'refrigerator'");
    }

    #[test]
    fn houses_are_seeded_and_place_objects_by_their_relation() {
        let h = Household::shipped().unwrap();
        let mut objects = 0;
        for seed in 0..20 {
            let (a, s) = House::generate(&h, seed).unwrap();
            let (b, t) = House::generate(&h, seed).unwrap();
            assert_eq!((&a.items, s, a.layout), (&b.items, t, b.layout));
            assert_eq!(a.layout, [seed as usize % 4]);
            let reach = reachable(&a.truth, s);
            for i in &a.items {
                assert!(reach[usize::from(i.cell.y) * W + usize::from(i.cell.x)], "{seed}: {i:?}");
                assert_eq!(a.layout[room_index(i.cell)], i.room, "{seed}: {i:?}");
                if i.furniture {
                    continue;
                }
                // The object stands to a placed piece of its room type as the file says.
                let room = &h.rooms[i.room];
                let spec = room.objects.iter().find(|o| o.class == i.class).unwrap();
                let piece = room.pieces[spec.piece].class;
                let p = a.items.iter().find(|p| p.furniture && p.class == piece && p.room == i.room).unwrap();
                let d =
                    p.sight.iter().map(|c| c.x.abs_diff(i.cell.x).max(c.y.abs_diff(i.cell.y))).min().unwrap();
                match spec.relation {
                    Relation::On | Relation::In => assert_eq!(d, 1, "{seed}: {i:?}"),
                    Relation::Near => assert!((2..=3).contains(&d), "{seed}: {i:?}"),
                }
                assert_eq!(!i.container.is_empty(), spec.relation == Relation::In);
                if spec.relation == Relation::In {
                    assert_eq!(i.container, p.sight);
                }
            }
            objects += a.items.iter().filter(|i| !i.furniture).count();
        }
        // About 6 of a room type's 10-17 objects each time.
        assert!(objects >= 20 * 5, "{objects}");
    }

    #[test]
    fn searches_find_the_query_and_are_never_shorter_than_the_expert() {
        let h = Household::shipped().unwrap();
        let tables = Table::shipped(&h).unwrap();
        let runs: Vec<Episode> = (0..10).filter_map(|s| episode(&h, &tables, s, s == 0).unwrap()).collect();
        assert!(runs.len() >= 9);
        for e in &runs {
            assert_eq!(e.outcomes.len(), 4);
            for o in &e.outcomes {
                if o.success {
                    assert!(o.steps >= e.query.shortest, "{e:?}");
                }
                for w in o.trail.windows(2) {
                    assert_eq!(w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1), 1);
                }
            }
        }
        // DeepWalk's search finds most queries.
        assert!(runs.iter().filter(|e| e.outcomes[0].success).count() * 10 >= runs.len() * 7);
        assert!(!runs[0].outcomes[0].sentences.is_empty());
        assert!(runs[1].outcomes[0].sentences.is_empty());
    }
}
