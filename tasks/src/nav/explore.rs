//! Frontier-exploration episodes on Minigrid's FourRooms with clutter (thesis chapter 7).
//!
//! The agent starts where Minigrid puts it, facing Minigrid's direction, and sees through a
//! cone ([`Config`]: half-angle and range; walls and clutter occlude). Each step it either
//! moves one cell along its plan, facing the way it moves, or turns: to face the next cell of its
//! plan when that cell is not seen yet, or, standing on its chosen frontier, to face the
//! frontier's unknown side; then it looks. It (re)decides
//! when it has no plan, reached its target, its target stopped being a frontier, or the next cell
//! of its plan turned out blocked: every
//! reachable frontier cluster of its belief is a candidate with its A* path length (unknown cells
//! count as passable: the plan is optimistic), and a [`Chooser`] picks one. [`Nearest`] is NFBE (the shortest path; ties to the
//! larger reveal count, then the lower row-major index); [`Scored`] is a learned scorer (a
//! network over [`features`], the highest score wins). The episode ends after
//! [`Config::steps`] steps or when no frontier is left.
//!
//! Coverage is the share of the free cells reachable from the start (walls and clutter
//! removed) that the agent has seen.
//!
//! ```
//! use embex_tasks::env::fourrooms::FourRooms;
//! use embex_tasks::nav::explore::{self, Config, Nearest};
//! let layout = FourRooms::generate(0);
//! let mut planner = explore::planner();
//! let config = Config { steps: 12, ..Config::HUMAN };
//! let episode = explore::run(&layout, &config, &mut Nearest, &mut planner, |_| {})?;
//! assert_eq!(episode.steps, 12);
//! assert!(episode.seen_free > 0 && episode.coverage() < 1.0);
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::astar::{Planner, UnknownCells};
use super::fov::{self, Direction, Fov};
use super::frontier;
use super::grid::{CellKind, Grid, words};
use super::nfbe::{FrontierChoice, NfbeRecord};
use super::{Cell, NavError};
use crate::env::fourrooms::{self as fr, FourRoomsLayout, SIZE};
use crate::env::np_random::Generator;
use embex_core::mlp::Mlp;
use heapless::Vec;

/// Cells of a FourRooms map.
pub const CELLS: usize = SIZE * SIZE;
/// Open-set capacity of the episode's planner: enough that it never fills (see [`Planner`]).
pub const OPEN: usize = super::astar::open_set_bound(CELLS);
/// Frontier clusters an episode handles at once.
pub const MAX_FRONTIERS: usize = 64;
/// A FourRooms occupancy grid.
pub type FourRoomsGrid = Grid<SIZE, SIZE, { words(SIZE, SIZE) }>;
/// The planner an episode uses (about 19 KiB: its open set).
pub type FourRoomsPlanner = Planner<CELLS, OPEN>;
/// The candidates of one decision.
pub type Candidates = Vec<FrontierChoice, MAX_FRONTIERS>;

/// A fresh planner for [`run`]: unknown cells are passable (optimistic planning), blocked ones
/// are not.
pub const fn planner() -> FourRoomsPlanner {
    Planner::new(UnknownCells::Passable)
}

/// How the agent sees and how long it explores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Half-angle of the view cone, radians.
    pub half_angle: f32,
    /// View range, cells.
    pub range: u16,
    /// Steps (moves or turns) per episode.
    pub steps: u16,
    /// Radius within which a frontier's unknown cells count as what it would reveal.
    pub reveal_radius: u16,
}

impl Config {
    /// A human-like view: a 120-degree cone of 6 cells; 60 steps; reveal radius 3.
    pub const HUMAN: Config =
        Config { half_angle: core::f32::consts::FRAC_PI_3, range: 6, steps: 60, reveal_radius: 3 };
}

/// The ground truth of a layout: walls and clutter blocked, everything else free.
pub fn truth(layout: &FourRoomsLayout) -> Result<FourRoomsGrid, NavError> {
    let mut g = FourRoomsGrid::new(SIZE, SIZE)?;
    for (y, row) in layout.cells().iter().enumerate() {
        for (x, c) in row.iter().enumerate() {
            let kind = match c {
                fr::Cell::Wall | fr::Cell::Clutter => CellKind::Blocked,
                fr::Cell::Empty | fr::Cell::Goal => CellKind::Free,
            };
            g.set(Cell::new(x as u16, y as u16), kind)?;
        }
    }
    Ok(g)
}

/// Number of [`features`].
pub const FEATURES: usize = 4;
/// What each feature is, for plots and sentences.
pub const FEATURE_NAMES: [&str; FEATURES] =
    ["path length", "cells to reveal", "frontier size", "heading alignment"];

/// The features a learned chooser scores a frontier by: the A* path length, the unknown cells
/// within the reveal radius, the cluster's size, and the cosine between the agent's heading and
/// the straight line to the frontier (0 when the agent stands on it).
pub fn features(choice: &FrontierChoice, agent: Cell, heading: Direction) -> [f32; FEATURES] {
    let dx = f32::from(choice.frontier.cell.x) - f32::from(agent.x);
    let dy = f32::from(choice.frontier.cell.y) - f32::from(agent.y);
    let norm = super::search::sqrt(dx * dx + dy * dy);
    let (hx, hy) = heading.unit();
    let align = if norm > 0.0 { (dx * hx + dy * hy) / norm } else { 0.0 };
    [f32::from(choice.path_len), f32::from(choice.frontier.reveal), f32::from(choice.frontier.size), align]
}

/// Picks one of a decision's candidates (never empty).
pub trait Chooser {
    /// Index into `candidates` of the frontier to go to (out of range: the last one).
    fn choose(&mut self, agent: Cell, heading: Direction, candidates: &[FrontierChoice]) -> usize;
}

/// NFBE: the shortest path, ties to the larger reveal count, then the lower row-major index.
#[derive(Debug, Clone, Copy, Default)]
pub struct Nearest;

impl Chooser for Nearest {
    fn choose(&mut self, _: Cell, _: Direction, candidates: &[FrontierChoice]) -> usize {
        let mut best = 0;
        for (i, c) in candidates.iter().enumerate() {
            if candidates.get(best).is_some_and(|b| c.key() < b.key()) {
                best = i;
            }
        }
        best
    }
}

/// A learned chooser: `net` maps [`features`] to one score; the highest wins (ties: the
/// earlier candidate). A candidate the network rejects scores lowest.
#[derive(Debug)]
pub struct Scored<'n, 's> {
    /// The scoring network (`FEATURES` inputs, one output).
    pub net: &'n Mlp<'n>,
    /// Forward-pass scratch ([`Mlp::trace_len`] values).
    pub scratch: &'s mut [f32],
}

impl Scored<'_, '_> {
    /// The network's score of one candidate.
    pub fn score(&mut self, agent: Cell, heading: Direction, c: &FrontierChoice) -> f32 {
        let mut out = [f32::NEG_INFINITY];
        match self.net.forward(&features(c, agent, heading), &mut out, self.scratch) {
            Ok(()) if !out[0].is_nan() => out[0],
            _ => f32::NEG_INFINITY,
        }
    }
}

impl Chooser for Scored<'_, '_> {
    fn choose(&mut self, agent: Cell, heading: Direction, candidates: &[FrontierChoice]) -> usize {
        let mut best = (0, f32::NEG_INFINITY);
        for (i, c) in candidates.iter().enumerate() {
            let s = self.score(agent, heading, c);
            if s > best.1 {
                best = (i, s);
            }
        }
        best.0
    }
}

/// One decision, as the episode hands it to its observer.
#[derive(Debug, Clone, Copy)]
pub struct Decision<'a> {
    /// Step at which it was taken.
    pub step: u16,
    /// Where the agent stood and faced.
    pub agent: Cell,
    /// Its heading.
    pub heading: Direction,
    /// Every reachable frontier with its path length.
    pub candidates: &'a [FrontierChoice],
    /// Index of the chosen one.
    pub chosen: usize,
    /// Frontier clusters no known path reaches.
    pub unreachable: u16,
    /// The belief the decision was taken on.
    pub belief: &'a FourRoomsGrid,
}

impl Decision<'_> {
    /// The decision as a record (heap-free, integers only: the device's and the host's compare
    /// with `==`): where the agent stood and faced, the chosen frontier, and the runner-up in
    /// NFBE's order (shortest path, then larger reveal count, then lower row-major index) among
    /// the other candidates.
    pub fn record(&self, episode: u16) -> Record {
        let chosen = self.candidates.get(self.chosen).copied().unwrap_or(FrontierChoice {
            frontier: super::frontier::Frontier { cell: self.agent, size: 0, reveal: 0 },
            path_len: 0,
        });
        let runner_up = self
            .candidates
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != self.chosen)
            .map(|(_, c)| *c)
            .min_by_key(|c| c.key());
        Record {
            episode,
            step: self.step,
            agent: self.agent,
            heading: self.heading,
            decision: NfbeRecord {
                chosen,
                runner_up,
                considered: (self.candidates.len() as u16).saturating_add(self.unreachable),
                unreachable: self.unreachable,
            },
        }
    }
}

/// One exploration decision as the device logs it and the host checks it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Record {
    /// Index of the episode in its run.
    pub episode: u16,
    /// Step at which it was taken.
    pub step: u16,
    /// Where the agent stood.
    pub agent: Cell,
    /// Where it faced.
    pub heading: Direction,
    /// The chosen frontier, the runner-up and how many were weighed (for a learned chooser the
    /// chosen one need not be the nearest).
    pub decision: NfbeRecord,
}

/// Words of [`Record::to_words`].
pub const RECORD_WORDS: usize = 18;

impl Record {
    /// The record as integers in a fixed order: `episode, step, agent x, agent y, heading
    /// (Minigrid's 0-3), chosen x, y, size, reveal, path length, 1 if a runner-up follows (else
    /// 0 and five zeros), its x, y, size, reveal, path length, considered, unreachable`: what the
    /// device frames ([`embex_core::explain::frame::encode_words`]).
    pub fn to_words(&self) -> [u32; RECORD_WORDS] {
        let f = |c: &FrontierChoice| {
            [c.frontier.cell.x, c.frontier.cell.y, c.frontier.size, c.frontier.reveal, c.path_len]
                .map(u32::from)
        };
        let heading = match self.heading {
            Direction::East => 0,
            Direction::South => 1,
            Direction::West => 2,
            Direction::North => 3,
        };
        let chosen = f(&self.decision.chosen);
        let (has, runner) = self.decision.runner_up.as_ref().map_or((0, [0; 5]), |r| (1, f(r)));
        [
            u32::from(self.episode),
            u32::from(self.step),
            u32::from(self.agent.x),
            u32::from(self.agent.y),
            heading,
            chosen[0],
            chosen[1],
            chosen[2],
            chosen[3],
            chosen[4],
            has,
            runner[0],
            runner[1],
            runner[2],
            runner[3],
            runner[4],
            u32::from(self.decision.considered),
            u32::from(self.decision.unreachable),
        ]
    }

    /// The record [`to_words`](Self::to_words) wrote; `None` for words no record gives (a
    /// value past `u16`, a heading past 3, a runner-up flag past 1 or zeros missing after 0).
    pub fn from_words(w: &[u32; RECORD_WORDS]) -> Option<Record> {
        let h = |i: usize| w.get(i).and_then(|&v| u16::try_from(v).ok());
        let f = |i: usize| -> Option<FrontierChoice> {
            Some(FrontierChoice {
                frontier: super::frontier::Frontier {
                    cell: Cell::new(h(i)?, h(i + 1)?),
                    size: h(i + 2)?,
                    reveal: h(i + 3)?,
                },
                path_len: h(i + 4)?,
            })
        };
        let heading = match w.get(4)? {
            0 => Direction::East,
            1 => Direction::South,
            2 => Direction::West,
            3 => Direction::North,
            _ => return None,
        };
        let runner_up = match w.get(10)? {
            0 if w.get(11..16)?.iter().all(|&v| v == 0) => None,
            1 => Some(f(11)?),
            _ => return None,
        };
        Some(Record {
            episode: h(0)?,
            step: h(1)?,
            agent: Cell::new(h(2)?, h(3)?),
            heading,
            decision: NfbeRecord { chosen: f(5)?, runner_up, considered: h(16)?, unreachable: h(17)? },
        })
    }
}

/// The FourRooms map of `seed` with clutter of density `gamma`, drawn from numpy's
/// `default_rng(2**64 + seed)` (the map itself from Minigrid's `seed`): the maps of `embex demo
/// fourrooms` and of the device's exploration check.
pub fn layout(seed: u64, gamma: f64) -> FourRoomsLayout {
    let mut l = fr::FourRooms::generate(seed);
    l.clutter(gamma, &mut Generator::default_rng((1u128 << 64) + u128::from(seed)));
    l
}

/// The episodes the firmware's exploration application runs and `embex firmware check` replays
/// on the host: (seed, clutter density), one per density of the thesis's Fig. 7.4.
pub const CHECK_EPISODES: [(u64, f64); 4] = [(0, 0.01), (1, 0.03), (2, 0.1), (3, 0.3)];

/// What an episode achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Episode {
    /// Steps taken.
    pub steps: u16,
    /// Decisions taken.
    pub decisions: u16,
    /// Free cells seen.
    pub seen_free: u16,
    /// Free cells reachable from the start.
    pub reachable_free: u16,
}

impl Episode {
    /// Seen share of the reachable free cells, in `[0, 1]`.
    pub fn coverage(&self) -> f32 {
        if self.reachable_free == 0 {
            0.0
        } else {
            f32::from(self.seen_free) / f32::from(self.reachable_free)
        }
    }
}

fn direction(d: fr::Direction) -> Direction {
    match d {
        fr::Direction::Right => Direction::East,
        fr::Direction::Down => Direction::South,
        fr::Direction::Left => Direction::West,
        fr::Direction::Up => Direction::North,
    }
}

/// The direction of the 4-neighbour move `from -> to`, if it is one.
fn move_direction(from: Cell, to: Cell) -> Option<Direction> {
    match (i32::from(to.x) - i32::from(from.x), i32::from(to.y) - i32::from(from.y)) {
        (1, 0) => Some(Direction::East),
        (-1, 0) => Some(Direction::West),
        (0, 1) => Some(Direction::South),
        (0, -1) => Some(Direction::North),
        _ => None,
    }
}

/// The neighbour of `cell` one step in `d`, if on the map.
fn neighbour(grid: &FourRoomsGrid, cell: Cell, d: Direction) -> Option<Cell> {
    let (dx, dy) = match d {
        Direction::East => (1i32, 0i32),
        Direction::West => (-1, 0),
        Direction::South => (0, 1),
        Direction::North => (0, -1),
    };
    let x = u16::try_from(i32::from(cell.x) + dx).ok()?;
    let y = u16::try_from(i32::from(cell.y) + dy).ok()?;
    let n = Cell::new(x, y);
    grid.contains(n).then_some(n)
}

/// Free cells of `truth` reachable from `start` (4-connected), by a flood over the planner's
/// per-cell arrays.
fn reachable_free(truth: &FourRoomsGrid, start: Cell) -> Result<u16, NavError> {
    let mut seen = [false; CELLS];
    let mut queue = [0u16; CELLS];
    let (mut head, mut tail) = (0usize, 0usize);
    let s = truth.index(start).ok_or(NavError::OutOfBounds { cell: start })?;
    if truth.get(start) != Some(CellKind::Free) {
        return Err(NavError::StartBlocked { cell: start });
    }
    if let (Some(q), Some(m)) = (queue.get_mut(tail), seen.get_mut(s)) {
        *q = s as u16;
        *m = true;
        tail += 1;
    }
    while let Some(&i) = queue.get(head).filter(|_| head < tail) {
        head += 1;
        let Some(c) = truth.cell(usize::from(i)) else { continue };
        for d in [Direction::North, Direction::West, Direction::East, Direction::South] {
            let Some(n) = neighbour(truth, c, d) else { continue };
            let Some(k) = truth.index(n) else { continue };
            if truth.get(n) == Some(CellKind::Free)
                && let (Some(m), Some(q)) = (seen.get_mut(k), queue.get_mut(tail))
                && !*m
            {
                *m = true;
                *q = k as u16;
                tail += 1;
            }
        }
    }
    Ok(tail as u16)
}

/// Runs one episode on `layout` (with whatever clutter it holds), calling `on_decision` at
/// every decision. `Err` when the agent's cell is blocked or a buffer bound is exceeded.
pub fn run<C: Chooser>(
    layout: &FourRoomsLayout,
    config: &Config,
    chooser: &mut C,
    planner: &mut FourRoomsPlanner,
    on_decision: impl FnMut(&Decision<'_>),
) -> Result<Episode, NavError> {
    run_traced(layout, config, chooser, planner, on_decision, |_, _| {})
}

/// [`run`], also calling `on_step` with the agent's cell and heading after every step (a move
/// or a turn), for trajectories.
pub fn run_traced<C: Chooser>(
    layout: &FourRoomsLayout,
    config: &Config,
    chooser: &mut C,
    planner: &mut FourRoomsPlanner,
    mut on_decision: impl FnMut(&Decision<'_>),
    mut on_step: impl FnMut(Cell, Direction),
) -> Result<Episode, NavError> {
    let truth = truth(layout)?;
    let start = layout.agent();
    let mut agent = Cell::new(start.x as u16, start.y as u16);
    let reachable = reachable_free(&truth, agent)?;
    let mut heading = direction(layout.agent_dir());
    let mut belief = FourRoomsGrid::new(SIZE, SIZE)?;
    fov::observe(&Fov::facing(heading, config.half_angle, config.range)?, &truth, &mut belief, agent)?;
    let mut path = [Cell::default(); CELLS];
    let (mut at, mut len, mut target) = (0usize, 0usize, None::<Cell>);
    let (mut steps, mut decisions) = (0u16, 0u16);
    while steps < config.steps {
        // Decide when there is no target or it stopped being a frontier; standing on a target
        // that still is one, turn to its unknown side instead.
        let blocked_ahead =
            at < len && path.get(at + 1).and_then(|&c| belief.get(c)) == Some(CellKind::Blocked);
        if blocked_ahead || target.is_none_or(|t| !frontier::is_frontier(&belief, t)) {
            let clusters = frontier::find::<SIZE, SIZE, { words(SIZE, SIZE) }, CELLS, OPEN, MAX_FRONTIERS>(
                &belief,
                config.reveal_radius,
                planner,
            )?;
            let mut candidates = Candidates::new();
            let mut unreachable = 0u16;
            for f in clusters.iter() {
                match planner.distance(&belief, agent, f.cell) {
                    Ok(path_len) => {
                        // clusters holds at most MAX_FRONTIERS, so this always fits.
                        let _ = candidates.push(FrontierChoice { frontier: *f, path_len });
                    }
                    Err(NavError::Unreachable) => unreachable += 1,
                    Err(e) => return Err(e),
                }
            }
            if candidates.is_empty() {
                break; // everything reachable is known
            }
            let chosen = chooser.choose(agent, heading, &candidates).min(candidates.len() - 1);
            on_decision(&Decision {
                step: steps,
                agent,
                heading,
                candidates: &candidates,
                chosen,
                unreachable,
                belief: &belief,
            });
            decisions = decisions.saturating_add(1);
            let goal = candidates.get(chosen).map_or(agent, |c| c.frontier.cell);
            len = usize::from(planner.plan(&belief, agent, goal, &mut path)?);
            at = 0;
            target = Some(goal);
        }
        if at < len {
            let Some(&next) = path.get(at + 1) else { break };
            let way = move_direction(agent, next).unwrap_or(heading);
            if belief.get(next) == Some(CellKind::Free) {
                heading = way;
                agent = next;
                at += 1;
            } else {
                // Not seen yet (the plan crosses unknown cells): turn to it and look first.
                // Facing it already, the cell ahead is seen, so this cannot repeat.
                heading = way;
            }
        } else {
            // On the target frontier: turn to its first unknown neighbour (north, west, east,
            // south); the next look reveals it and the next step decides again.
            let turn =
                [Direction::North, Direction::West, Direction::East, Direction::South].into_iter().find(
                    |&d| neighbour(&belief, agent, d).and_then(|n| belief.get(n)) == Some(CellKind::Unknown),
                );
            heading = turn.unwrap_or(heading);
            target = None;
        }
        steps += 1;
        on_step(agent, heading);
        fov::observe(&Fov::facing(heading, config.half_angle, config.range)?, &truth, &mut belief, agent)?;
    }
    let seen = (0..belief.len())
        .filter_map(|i| belief.cell(i))
        .filter(|&c| belief.get(c) == Some(CellKind::Free))
        .count();
    Ok(Episode {
        steps,
        decisions,
        seen_free: seen.min(usize::from(reachable)) as u16,
        reachable_free: reachable,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::fourrooms::FourRooms;

    #[test]
    fn nearest_explores_more_with_more_steps_and_every_decision_is_the_nearest() {
        // Miri interprets every instruction: one short pair of episodes there.
        let (seeds, long) = if cfg!(miri) { (1, 16) } else { (10, 200) };
        for seed in 0..seeds {
            let mut layout = FourRooms::generate(seed);
            layout.clutter(0.1, &mut Generator::default_rng(u128::from(seed) + 1000));
            let mut planner = planner();
            let short = Config { steps: 10, ..Config::HUMAN };
            let a = run(&layout, &short, &mut Nearest, &mut planner, |_| {}).unwrap();
            let mut checked = 0;
            let b = run(&layout, &Config { steps: long, ..Config::HUMAN }, &mut Nearest, &mut planner, |d| {
                let best = d.candidates.iter().map(|c| c.path_len).min().unwrap();
                assert_eq!(d.candidates[d.chosen].path_len, best, "seed {seed} step {}", d.step);
                // The record: NFBE's choice first in its order, the runner-up second.
                let r = d.record(7);
                let mut sorted: std::vec::Vec<FrontierChoice> = d.candidates.to_vec();
                sorted.sort_by_key(|c| {
                    (
                        c.path_len,
                        core::cmp::Reverse(c.frontier.reveal),
                        (c.frontier.cell.y, c.frontier.cell.x),
                    )
                });
                assert_eq!(r.decision.chosen, sorted[0]);
                assert_eq!(r.decision.runner_up, sorted.get(1).copied());
                assert_eq!((r.episode, r.step, r.agent, r.heading), (7, d.step, d.agent, d.heading));
                assert_eq!(r.decision.considered, d.candidates.len() as u16 + d.unreachable);
                assert_eq!(Record::from_words(&r.to_words()), Some(r));
                checked += 1;
            })
            .unwrap();
            assert!(checked > 0);
            assert!(a.coverage() <= b.coverage(), "seed {seed}");
            assert!(b.seen_free <= b.reachable_free);
            // 200 steps explore a 19 x 19 map completely: every reachable free cell seen.
            if long == 200 {
                assert_eq!(b.seen_free, b.reachable_free, "seed {seed}: {b:?}");
            }
        }
    }

    #[test]
    fn words_that_no_record_gives_are_refused() {
        let mut w = [0u32; RECORD_WORDS];
        assert!(Record::from_words(&w).is_some());
        w[4] = 4; // heading
        assert_eq!(Record::from_words(&w), None);
        w[4] = 0;
        w[12] = 3; // a runner-up field without the flag
        assert_eq!(Record::from_words(&w), None);
        w[10] = 1;
        assert!(Record::from_words(&w).is_some_and(|r| r.decision.runner_up.is_some()));
        w[0] = 1 << 16; // past u16
        assert_eq!(Record::from_words(&w), None);
    }

    #[test]
    fn a_scorer_of_minus_the_path_length_goes_to_a_nearest_frontier() {
        use embex_core::mlp::{Activation, Dense};
        let w = Dense::<FEATURES, 1>::new([[-1.0, 0.0, 0.0, 0.0]], [0.0]);
        let layers = [w.layer(Activation::Identity).unwrap()];
        let net = Mlp::new(&layers).unwrap();
        let mut scratch = [0.0; 2];
        let mut chooser = Scored { net: &net, scratch: &mut scratch };
        let layout = FourRooms::generate(3);
        let mut decisions = 0;
        let steps = if cfg!(miri) { 16 } else { 60 };
        run(&layout, &Config { steps, ..Config::HUMAN }, &mut chooser, &mut planner(), |d| {
            let best = d.candidates.iter().map(|c| c.path_len).min().unwrap();
            assert_eq!(d.candidates[d.chosen].path_len, best);
            // Ties go to the earlier candidate.
            assert_eq!(d.candidates.iter().position(|c| c.path_len == best), Some(d.chosen));
            decisions += 1;
        })
        .unwrap();
        assert!(decisions > 1);
    }

    #[test]
    fn reachable_cells_of_an_open_room_and_a_walled_cell() {
        let g = FourRoomsGrid::parse(&["...", ".#.", "..."]).unwrap();
        let g: FourRoomsGrid = {
            let mut full = FourRoomsGrid::filled(SIZE, SIZE, CellKind::Blocked).unwrap();
            for y in 0..3u16 {
                for x in 0..3u16 {
                    full.set(Cell::new(x, y), g.get(Cell::new(x, y)).unwrap()).unwrap();
                }
            }
            full
        };
        assert_eq!(reachable_free(&g, Cell::new(0, 0)), Ok(8));
        assert_eq!(
            reachable_free(&g, Cell::new(1, 1)),
            Err(NavError::StartBlocked { cell: Cell::new(1, 1) })
        );
    }
}
