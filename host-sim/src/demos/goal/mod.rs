//! `embex demo goal`: the goal rule of the thesis's chapter 6 on 100 x 50 house maps, against a
//! fully observing expert.
//!
//! A map (seeded, numpy-compatible draws) is a house of 5 x 3 rooms inside an outer wall, each
//! wall between two rooms with one door two cells wide, furniture blocking about 6% of each
//! room's cells, and 40 objects of Minigrid's classes (key, ball, box) and colours on free cells
//! reachable from the start. An episode's instruction names one object by its class and colour,
//! and every other time its room; other objects may match what it names (about 2 per
//! instruction without the room). The agent sees everything within 5 cells (walls and furniture occlude) and follows the
//! rule (`embex_tasks::nav::goal`): go to the closest seen, not yet visited object that matches
//! the instruction, else to the nearest frontier; it re-decides when its plan is used up, its
//! frontier target stops being one, the next cell turns out blocked or a new match comes into
//! view, and stands on each match it goes to (a match that is not the object meant is marked
//! visited). It succeeds when it stands on the object meant within 1,000 moves. The expert sees
//! the whole map and knows the object: its A* path is the shortest, so its SR is 1 and its SPL
//! 1, and the agent's SPL is `success * shortest / max(taken, shortest)` (Anderson et al.'s
//! definition, as the thesis uses it).

use crate::plot::{MapCell, MapPlot};
use embex_io::error::{Error, Result};
use embex_io::table::write_atomic;
use embex_tasks::env::np_random::Generator;
use embex_tasks::nav::astar::{Planner, UnknownCells};
use embex_tasks::nav::explain::write_goal;
use embex_tasks::nav::fov::{self, Fov};
use embex_tasks::nav::goal::{self, Goal, GoalObject};
use embex_tasks::nav::grid::{CellKind, Grid, words};
use embex_tasks::nav::instruction::parse;
use embex_tasks::nav::{Cell, NavError, frontier};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// Map width.
pub const W: usize = 100;
/// Map height.
pub const H: usize = 50;
const CELLS: usize = W * H;
const OPEN: usize = embex_tasks::nav::astar::open_set_bound(CELLS);
/// Frontier clusters a decision handles.
const FRONTIERS: usize = 256;
type HouseGrid = Grid<W, H, { words(W, H) }>;
type HousePlanner = Planner<CELLS, OPEN>;

/// Rooms across and down.
const ROOMS: (usize, usize) = (5, 3);
/// Objects per map.
const OBJECTS: usize = 40;
/// Step budget of an episode.
pub const MAX_STEPS: usize = 1000;
/// View range (all around).
const VIEW: u16 = 5;
/// Reveal radius of frontier candidates.
const REVEAL: u16 = 3;
/// Object classes (Minigrid's), by id.
pub const CLASSES: [&str; 3] = ["key", "ball", "box"];
/// Colours (Minigrid's), by id.
pub const COLOURS: [&str; 6] = ["red", "green", "blue", "purple", "yellow", "grey"];

/// A house map with its objects.
pub struct House {
    /// Walls and furniture blocked, the rest free.
    pub truth: HouseGrid,
    /// The objects, on free cells.
    pub objects: Vec<GoalObject>,
}

fn draw(rng: &mut Generator, n: usize) -> usize {
    rng.integers(0, n as i64) as usize
}

/// Column of the wall west of room column `i` (0 is the outer wall), and likewise rows.
fn wall_x(i: usize) -> usize {
    i * (W - 1) / ROOMS.0
}

fn wall_y(j: usize) -> usize {
    j * (H - 1) / ROOMS.1
}

/// The room id of a cell inside the house (row-major over rooms).
fn room_of(c: Cell) -> u8 {
    let i = (1..ROOMS.0).filter(|&i| usize::from(c.x) > wall_x(i)).count();
    let j = (1..ROOMS.1).filter(|&j| usize::from(c.y) > wall_y(j)).count();
    (j * ROOMS.0 + i) as u8
}

/// Free cells reachable from `start` (4-connected), in BFS order.
fn reachable(g: &HouseGrid, start: Cell) -> Vec<Cell> {
    let mut seen = vec![false; CELLS];
    let mut out = vec![start];
    seen[usize::from(start.y) * W + usize::from(start.x)] = true;
    let mut head = 0;
    while let Some(&c) = out.get(head) {
        head += 1;
        for (dx, dy) in [(0i32, -1i32), (-1, 0), (1, 0), (0, 1)] {
            let (x, y) = (i32::from(c.x) + dx, i32::from(c.y) + dy);
            if x < 0 || y < 0 || x >= W as i32 || y >= H as i32 {
                continue;
            }
            let n = Cell::new(x as u16, y as u16);
            let k = y as usize * W + x as usize;
            if !seen[k] && g.get(n) == Some(CellKind::Free) {
                seen[k] = true;
                out.push(n);
            }
        }
    }
    out
}

impl House {
    /// The map of `seed`, with the agent's start (a free cell from which every object is
    /// reachable).
    pub fn generate(seed: u64) -> Result<(House, Cell)> {
        let bad = |e: NavError| Error::usage(format!("house map {seed}: {e}"));
        let mut rng = Generator::default_rng(u128::from(seed) + (3u128 << 64));
        let mut g = HouseGrid::filled(W, H, CellKind::Free).map_err(bad)?;
        let wall =
            |g: &mut HouseGrid, x: usize, y: usize| g.set(Cell::new(x as u16, y as u16), CellKind::Blocked);
        for x in 0..W {
            for j in 0..=ROOMS.1 {
                wall(&mut g, x, wall_y(j)).map_err(bad)?;
            }
        }
        for y in 0..H {
            for i in 0..=ROOMS.0 {
                wall(&mut g, wall_x(i), y).map_err(bad)?;
            }
        }
        // Doors: one two-cell opening in every wall between neighbouring rooms.
        let mut doors = Vec::new();
        for j in 0..ROOMS.1 {
            for i in 1..ROOMS.0 {
                let (lo, hi) = (wall_y(j) + 1, wall_y(j + 1) - 2);
                let y = lo + draw(&mut rng, hi - lo);
                doors.extend([(wall_x(i), y), (wall_x(i), y + 1)]);
            }
        }
        for i in 0..ROOMS.0 {
            for j in 1..ROOMS.1 {
                let (lo, hi) = (wall_x(i) + 1, wall_x(i + 1) - 2);
                let x = lo + draw(&mut rng, hi - lo);
                doors.extend([(x, wall_y(j)), (x + 1, wall_y(j))]);
            }
        }
        for &(x, y) in &doors {
            g.set(Cell::new(x as u16, y as u16), CellKind::Free).map_err(bad)?;
        }
        // Furniture: 1 x 2 to 3 x 2 pieces, none touching a door cell.
        let near_door =
            |x: usize, y: usize| doors.iter().any(|&(dx, dy)| dx.abs_diff(x) <= 1 && dy.abs_diff(y) <= 1);
        for j in 0..ROOMS.1 {
            for i in 0..ROOMS.0 {
                for _ in 0..6 {
                    let (w, h) = (1 + draw(&mut rng, 3), 2);
                    let x0 = wall_x(i) + 1 + draw(&mut rng, wall_x(i + 1) - wall_x(i) - 1 - w);
                    let y0 = wall_y(j) + 1 + draw(&mut rng, wall_y(j + 1) - wall_y(j) - 1 - h);
                    if (x0..x0 + w).any(|x| (y0..y0 + h).any(|y| near_door(x, y))) {
                        continue;
                    }
                    for x in x0..x0 + w {
                        for y in y0..y0 + h {
                            g.set(Cell::new(x as u16, y as u16), CellKind::Blocked).map_err(bad)?;
                        }
                    }
                }
            }
        }
        // The start, then objects on distinct cells of its component.
        let free: Vec<Cell> =
            (0..g.len()).filter_map(|k| g.cell(k)).filter(|&c| g.get(c) == Some(CellKind::Free)).collect();
        let start = free[draw(&mut rng, free.len())];
        let mut cells = reachable(&g, start);
        // Not on the start, and not in a doorway.
        let on_wall = |c: Cell| {
            (0..=ROOMS.0).any(|i| wall_x(i) == usize::from(c.x))
                || (0..=ROOMS.1).any(|j| wall_y(j) == usize::from(c.y))
        };
        cells.retain(|&c| c != start && !on_wall(c));
        let mut objects = Vec::with_capacity(OBJECTS);
        for _ in 0..OBJECTS.min(cells.len()) {
            let c = cells.swap_remove(draw(&mut rng, cells.len()));
            objects.push(GoalObject {
                cell: c,
                class: draw(&mut rng, CLASSES.len()) as u16,
                colour: draw(&mut rng, COLOURS.len()) as u8,
                room: room_of(c),
            });
        }
        Ok((House { truth: g, objects }, start))
    }
}

/// One episode's instruction: the object meant and what the instruction names of it.
#[derive(Debug, Clone, Copy)]
pub struct Instruction {
    /// Index of the object meant.
    pub target: usize,
    /// What the instruction names.
    pub goal: Goal,
}

impl Instruction {
    /// The instruction of episode `seed` on `house`.
    pub fn draw(seed: u64, house: &House) -> Instruction {
        let mut rng = Generator::default_rng(u128::from(seed) + (4u128 << 64));
        let target = draw(&mut rng, house.objects.len());
        let o = house.objects[target];
        let room = (rng.random() < 0.5).then_some(o.room);
        Instruction { target, goal: Goal { class: Some(o.class), colour: Some(o.colour), room } }
    }

    /// The instruction in words: `go to the red ball in room 4` (the verb varies with the
    /// object meant).
    pub fn text(&self) -> String {
        const VERBS: [&str; 4] = ["go to", "find", "pick up", "navigate to"];
        let mut s = format!("{} the ", VERBS[self.target % VERBS.len()]);
        if let Some(c) = self.goal.colour {
            let _ = write!(s, "{} ", COLOURS[usize::from(c)]);
        }
        s.push_str(self.goal.class.map_or("object", |c| CLASSES[usize::from(c)]));
        if let Some(r) = self.goal.room {
            let _ = write!(s, " in room {r}");
        }
        s
    }
}

/// What one episode gave.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The instruction, in words.
    pub instruction: String,
    /// Stood on the object meant within the budget.
    pub success: bool,
    /// Moves taken.
    pub steps: usize,
    /// The expert's (shortest) path length.
    pub shortest: usize,
    /// Objects the instruction matches.
    pub matches: usize,
    /// Decisions and their sentences (kept for the first episode only).
    pub sentences: Vec<(usize, String)>,
    /// The agent's cells.
    pub trail: Vec<(u16, u16)>,
}

impl Outcome {
    /// Success weighted by path length.
    pub fn spl(&self) -> f64 {
        spl(self.success, self.shortest, self.steps)
    }
}

/// Success weighted by path length: `success * shortest / max(taken, shortest)` (Anderson et
/// al.'s SPL, as the thesis uses it).
pub(crate) fn spl(success: bool, shortest: usize, steps: usize) -> f64 {
    if !success {
        return 0.0;
    }
    shortest as f64 / steps.max(shortest).max(1) as f64
}

/// Runs episode `seed`: the goal rule from the start, and the expert's shortest path.
pub fn episode(seed: u64, keep_sentences: bool) -> Result<Outcome> {
    let (house, start) = House::generate(seed)?;
    let ins = Instruction::draw(seed, &house);
    let bad = |e: NavError| Error::usage(format!("goal episode {seed}: {e}"));
    // The agent reads the instruction in words, as chapter 6's agent does.
    let text = ins.text();
    let goal = parse(&text, &CLASSES, &COLOURS)
        .map_err(|e| Error::usage(format!("goal episode {seed}: \"{text}\": {e}")))?;
    let target = house.objects[ins.target];
    let mut planner: Box<HousePlanner> = Box::new(Planner::new(UnknownCells::Blocked));
    let shortest = usize::from(planner.distance(&house.truth, start, target.cell).map_err(bad)?);
    let mut optimistic: Box<HousePlanner> = Box::new(Planner::new(UnknownCells::Passable));
    let matches = house.objects.iter().filter(|o| goal.matches(o)).count();

    let mut belief = HouseGrid::new(W, H).map_err(bad)?;
    let view = Fov::around(VIEW);
    let mut agent = start;
    fov::observe(&view, &house.truth, &mut belief, agent).map_err(bad)?;
    // Objects seen so far (indices into house.objects) and which of them were visited.
    let mut known: Vec<usize> = Vec::new();
    let mut visited: Vec<bool> = Vec::new();
    let mut path = vec![Cell::default(); CELLS];
    let (mut at, mut len) = (0usize, 0usize);
    let mut frontier_target: Option<Cell> = None;
    let mut need = true;
    let mut out = Outcome {
        instruction: text,
        success: false,
        steps: 0,
        shortest,
        matches,
        sentences: Vec::new(),
        trail: vec![(start.x, start.y)],
    };
    // Every pass moves, or decides, or looks; a pass that does none of these cannot repeat
    // more than a few times, and the guard makes sure of it.
    let mut passes = 0usize;
    while out.steps < MAX_STEPS && passes < 8 * MAX_STEPS {
        passes += 1;
        // Newly seen objects; a new match makes the agent decide again.
        for (k, o) in house.objects.iter().enumerate() {
            if !known.contains(&k) && belief.get(o.cell) == Some(CellKind::Free) {
                known.push(k);
                visited.push(false);
                need |= goal.matches(o);
            }
        }
        if agent == target.cell {
            out.success = true;
            break;
        }
        if let Some(i) =
            known.iter().position(|&k| house.objects[k].cell == agent && goal.matches(&house.objects[k]))
        {
            // On a match that is not the one meant: visited.
            if !visited[i] {
                visited[i] = true;
                need = true;
            }
        }
        let blocked_ahead = at < len && belief.get(path[at + 1]) == Some(CellKind::Blocked);
        let stale = frontier_target.is_some_and(|f| !frontier::is_frontier(&belief, f));
        if need || at >= len || blocked_ahead || stale {
            let objects: Vec<GoalObject> = known.iter().map(|&k| house.objects[k]).collect();
            let r = match goal::step::<W, H, { words(W, H) }, CELLS, OPEN, FRONTIERS>(
                &mut optimistic,
                &belief,
                agent,
                &goal,
                &objects,
                &visited,
                REVEAL,
                &mut path,
            ) {
                Ok(r) => r,
                Err(NavError::NoTarget) => break, // everything reachable seen, no match left
                Err(e) => return Err(bad(e)),
            };
            if keep_sentences {
                let mut s = String::new();
                let _ = write_goal(&r, &CLASSES, &COLOURS, &mut s);
                out.sentences.push((out.steps, s));
            }
            frontier_target = r.frontier.map(|f| f.chosen.frontier.cell);
            len = usize::from(r.path_len);
            at = 0;
            need = false;
            if len == 0 {
                // Standing on a frontier: look (already done) and decide again next step.
                need = true;
                if frontier_target.is_some() {
                    break; // a frontier under the agent that looking did not reveal: stuck
                }
                continue;
            }
        }
        let next = path[at + 1];
        if belief.get(next) == Some(CellKind::Blocked) {
            need = true;
            continue;
        }
        if house.truth.get(next) != Some(CellKind::Free) {
            // Planned through an unknown cell that is blocked: seen now (it is adjacent).
            fov::observe(&view, &house.truth, &mut belief, agent).map_err(bad)?;
            need = true;
            continue;
        }
        agent = next;
        at += 1;
        out.steps += 1;
        out.trail.push((agent.x, agent.y));
        fov::observe(&view, &house.truth, &mut belief, agent).map_err(bad)?;
    }
    Ok(out)
}

/// The mean of `v`, 0 when it is empty.
pub(crate) fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// Path-length buckets of the thesis's Table 5.1 form.
pub(crate) const BUCKETS: [(&str, usize, usize); 3] =
    [("l<10", 0, 10), ("l10-20", 10, 20), ("l>=20", 20, usize::MAX)];

/// `embex demo goal`: `episodes` seeded episodes; prints `goal rule: SR=<x> SPL=<y>` and the
/// same per path-length bucket, writes `episodes.csv`, `results.json`, `decisions.txt` (the first
/// episode's sentences) and the first episode's map with the trail.
pub fn demo(out: &Path, episodes: usize, threads: Option<usize>) -> Result<()> {
    if episodes == 0 {
        return Err(Error::usage("demo goal: --episodes must be at least 1"));
    }
    let pool = crate::workers::thread_pool(threads)?;
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, format!("cannot create: {e}")))?;
    let runs: Vec<Outcome> = pool.install(|| {
        (0..episodes as u64).into_par_iter().map(|s| episode(s, s == 0)).collect::<Result<_>>()
    })?;
    let sr = mean(runs.iter().map(|r| f64::from(u8::from(r.success))));
    let spl = mean(runs.iter().map(Outcome::spl));
    println!("goal rule: SR={sr:.4} SPL={spl:.4} ({episodes} episodes; expert SR=1 SPL=1)");
    let mut buckets = Vec::new();
    for (name, lo, hi) in BUCKETS {
        let b: Vec<&Outcome> = runs.iter().filter(|r| (lo..hi).contains(&r.shortest)).collect();
        let (bsr, bspl) =
            (mean(b.iter().map(|r| f64::from(u8::from(r.success)))), mean(b.iter().map(|r| r.spl())));
        let plural = if b.len() == 1 { "" } else { "s" };
        println!("goal rule {name}: SR={bsr:.4} SPL={bspl:.4} ({} episode{plural})", b.len());
        buckets.push(serde_json::json!({"bucket": name, "episodes": b.len(), "sr": bsr, "spl": bspl}));
    }
    let mut csv = String::from("seed,instruction,matches,success,steps,shortest,spl\n");
    for (s, r) in runs.iter().enumerate() {
        let _ = writeln!(
            csv,
            "{s},{},{},{},{},{},{}",
            r.instruction,
            r.matches,
            u8::from(r.success),
            r.steps,
            r.shortest,
            r.spl()
        );
    }
    write_atomic(&out.join("episodes.csv"), csv.as_bytes())?;
    let results = serde_json::json!({
        "config": {"width": W, "height": H, "rooms": [ROOMS.0, ROOMS.1], "objects": OBJECTS,
                   "view_range": VIEW, "max_steps": MAX_STEPS, "episodes": episodes},
        "goal_rule": {"sr": sr, "spl": spl, "buckets": buckets},
        "expert": {"sr": 1.0, "spl": 1.0},
    });
    write_atomic(&out.join("results.json"), format!("{results:#}\n").as_bytes())?;
    let first = &runs[0];
    let (house, _) = House::generate(0)?;
    let ins = Instruction::draw(0, &house);
    let mut text = format!("episode 0: {} ({} matching objects)\n", first.instruction, first.matches);
    for (step, s) in &first.sentences {
        let _ = writeln!(text, "step {step}: {s}");
    }
    write_atomic(&out.join("decisions.txt"), text.as_bytes())?;
    let cells = MapCell::of_truth(&house.truth);
    let objects: Vec<(u16, u16)> =
        house.objects.iter().filter(|o| ins.goal.matches(o)).map(|o| (o.cell.x, o.cell.y)).collect();
    let target = house.objects[ins.target].cell;
    MapPlot {
        title: &format!("episode 0: {} (dots: matching objects, ring: the one meant)", ins.text()),
        cells: &cells,
        width: W,
        trajectory: &first.trail,
        frontiers: &objects,
        chosen: (target.x, target.y),
    }
    .save(out, "map_episode0")?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn houses_are_seeded_and_every_object_is_reachable() {
        let (a, s) = House::generate(3).unwrap();
        let (b, t) = House::generate(3).unwrap();
        assert_eq!((a.objects.clone(), s), (b.objects.clone(), t));
        assert_eq!(a.objects.len(), OBJECTS);
        let reach = reachable(&a.truth, s);
        for o in &a.objects {
            assert!(reach.contains(&o.cell), "{o:?}");
            assert_eq!(o.room, room_of(o.cell));
        }
        // Every room is entered: the house is one component but for furniture pockets.
        let rooms: std::collections::BTreeSet<u8> = reach.iter().map(|&c| room_of(c)).collect();
        assert_eq!(rooms.len(), ROOMS.0 * ROOMS.1);
    }

    #[test]
    fn the_instruction_in_words_parses_to_its_goal() {
        for seed in 0..200 {
            let (house, _) = House::generate(seed % 5).unwrap();
            let ins = Instruction::draw(seed, &house);
            assert_eq!(parse(&ins.text(), &CLASSES, &COLOURS), Ok(ins.goal), "{}", ins.text());
        }
    }

    #[test]
    fn the_rule_reaches_the_object_meant_and_is_never_shorter_than_the_expert() {
        let runs: Vec<Outcome> = (0..8).map(|s| episode(s, s == 0).unwrap()).collect();
        for r in &runs {
            assert!(r.matches >= 1);
            if r.success {
                assert!(r.steps >= r.shortest, "{r:?}");
                assert!(r.spl() > 0.0 && r.spl() <= 1.0);
            }
            // The trail is a walk of unit moves.
            for w in r.trail.windows(2) {
                assert_eq!(w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1), 1);
            }
        }
        assert!(runs.iter().filter(|r| r.success).count() >= 4, "{runs:?}");
        assert!(!runs[0].sentences.is_empty() && runs[1].sentences.is_empty());
    }
}
