//! Embedding-guided object search (thesis chapter 5, Algorithm 2).
//!
//! The agent looks for an object of a query class. Objects it has seen are `(cell, class)`
//! pairs; each class has a row in an embedding table (checked once by [`Embeddings::new`]:
//! shape, finite values, non-zero norms). One [`Search::step`]:
//!
//! 1. If an object of the query class is visible and its A* path is at most `reach` moves,
//!    the search is done (`found`, no steps). If every visible query object is unreachable,
//!    [`NavError::UnreachableQuery`].
//! 2. Otherwise the candidates are the visible objects not yet visited (a query object is
//!    always a candidate) that a path reaches. The chosen one is a query object if any, else
//!    the one of largest cosine similarity to the query's embedding; ties to the shorter path,
//!    then the lower index in the object list.
//! 3. With no candidate, the nearest frontier ([`super::nfbe`]) instead; with no frontier
//!    either, [`NavError::NoTarget`].
//!
//! The agent executes the first `steps = ceil(beta * path_len)` moves of the plan (`0 < beta
//! <= 1`, at least one move on a non-empty path), then observes and decides again; the path
//! buffer receives those `steps + 1` cells, agent first. Cosine similarity is
//! `a·b / (sqrt(a·a) sqrt(b·b))` summed in index order in f32, clamped to `[-1, 1]`; the square
//! root is [`sqrt`], correctly rounded in integer arithmetic (the same bits everywhere, and no
//! inline assembly, so Miri runs it).
//!
//! ```
//! use embex_tasks::nav::astar::{Planner, UnknownCells};
//! use embex_tasks::nav::grid::{words, Grid};
//! use embex_tasks::nav::search::{Embeddings, Object, Search};
//! use embex_tasks::nav::Cell;
//! // Classes: 0 mug, 1 kettle, 2 sofa; the mug's embedding is near the kettle's.
//! let table = [1.0, 0.0, 0.9, 0.1, 0.0, 1.0];
//! let search = Search::new(Embeddings::new(&table, 2)?, 0, 1, 0.5)?;
//! let belief: Grid<6, 1, { words(6, 1) }> = Grid::parse(&["......"])?;
//! let objects = [Object { cell: Cell::new(0, 0), class: 2 }, Object { cell: Cell::new(5, 0), class: 1 }];
//! let mut planner: Planner<6, 12> = Planner::new(UnknownCells::Blocked);
//! let mut path = [Cell::default(); 6];
//! let r = search.step::<6, 1, { words(6, 1) }, 6, 12, 4>(
//!     &mut planner, &belief, Cell::new(1, 0), &objects, &[false, false], 2, &mut path,
//! )?;
//! assert_eq!(r.chosen.map(|c| c.index), Some(1)); // toward the kettle
//! assert_eq!((r.path_len, r.steps), (4, 2));
//! assert_eq!(&path[..3], &[Cell::new(1, 0), Cell::new(2, 0), Cell::new(3, 0)]);
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::astar::Planner;
use super::grid::Grid;
use super::nfbe::{self, NfbeRecord, rank};
use super::{Cell, NavError};
use core::cmp::{Ordering, Reverse};

/// An object the agent has seen: where, and of which class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Object {
    /// Its cell (passable in the belief: the agent plans onto it).
    pub cell: Cell,
    /// Its class: a row of the embedding table.
    pub class: u16,
}

/// A row-major table of class embeddings, one row of `dim` values per class, checked once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Embeddings<'a> {
    table: &'a [f32],
    dim: usize,
}

impl<'a> Embeddings<'a> {
    /// Checks the shape (non-empty, whole rows of `dim > 0`), that every value is finite and
    /// that every row has a finite, non-zero squared norm.
    pub fn new(table: &'a [f32], dim: usize) -> Result<Self, NavError> {
        if dim == 0 || table.is_empty() || !table.len().is_multiple_of(dim) {
            return Err(NavError::EmbeddingShape { len: table.len(), dim });
        }
        for (class, row) in table.chunks_exact(dim).enumerate() {
            if let Some(component) = row.iter().position(|v| !v.is_finite()) {
                return Err(NavError::NonFiniteEmbedding { class, component });
            }
            let norm2 = dot(row, row);
            if !(norm2.is_finite() && norm2 > 0.0) {
                return Err(NavError::DegenerateEmbedding { class });
            }
        }
        Ok(Embeddings { table, dim })
    }

    /// Rows (classes) in the table.
    pub fn classes(&self) -> usize {
        self.table.len() / self.dim
    }

    /// Values per row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The embedding of `class`, or `None` past the last row.
    pub fn row(&self, class: u16) -> Option<&'a [f32]> {
        let start = usize::from(class).checked_mul(self.dim)?;
        self.table.get(start..start.checked_add(self.dim)?)
    }

    /// Cosine similarity of two classes' embeddings in `[-1, 1]`, or `None` for an unknown class.
    pub fn cosine(&self, a: u16, b: u16) -> Option<f32> {
        let (ra, rb) = (self.row(a)?, self.row(b)?);
        let c = dot(ra, rb) / (sqrt(dot(ra, ra)) * sqrt(dot(rb, rb)));
        // + 0.0 turns -0.0 into +0.0, so equal similarities compare equal bit for bit.
        Some(c.clamp(-1.0, 1.0) + 0.0)
    }
}

/// The square root of `x`, correctly rounded (equal to IEEE `sqrt`), in integer arithmetic.
/// `sqrt(±0) = ±0`, `sqrt(inf) = inf`, NaN for NaN and negative `x`.
pub fn sqrt(x: f32) -> f32 {
    if x.is_nan() || x < 0.0 {
        return f32::NAN;
    }
    if x == 0.0 || x.is_infinite() {
        return x;
    }
    // x = m * 2^e with m the integer significand (subnormals included).
    let bits = x.to_bits();
    let (exp, frac) = ((bits >> 23) & 0xff, u64::from(bits & 0x7f_ffff));
    let (mut m, mut e) = if exp == 0 { (frac, -149i32) } else { (frac | 0x80_0000, exp as i32 - 150) };
    if e & 1 != 0 {
        m <<= 1;
        e -= 1;
    }
    // Shift m by an even amount so its top bit lands at 50 or 51: isqrt then has 26 bits.
    let top = 63 - m.leading_zeros() as i32;
    let shift = (50 - top + 1) & !1;
    let big = m << shift;
    let r = big.isqrt();
    // Append a sticky bit (the root is inexact): the u64 -> f32 cast then rounds to nearest
    // exactly as the true root would.
    let r2 = (r << 1) | u64::from(r * r != big);
    // sqrt(x) = r2 / 2 * 2^((e - shift) / 2); the result is a normal f32 (k in -101..=38).
    let k = (e - shift) / 2 - 1;
    (r2 as f32) * f32::from_bits(((k + 127) as u32) << 23)
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}

/// The search's fixed parameters, checked once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search<'a> {
    embeddings: Embeddings<'a>,
    query: u16,
    reach: u16,
    beta: f32,
}

/// A candidate object with its similarity and path length.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ObjectChoice {
    /// Index in the object list.
    pub index: u16,
    /// The object.
    pub object: Object,
    /// Cosine similarity of its class's embedding to the query's.
    pub similarity: f32,
    /// A* path length (moves) from the agent.
    pub path_len: u16,
}

/// Why the searching agent goes where it does.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SearchRecord {
    /// A query object is within reach: the search is over.
    pub found: bool,
    /// The object gone to (or found); `None` when exploring.
    pub chosen: Option<ObjectChoice>,
    /// The next-best candidate object.
    pub runner_up: Option<ObjectChoice>,
    /// The frontier gone to when no object is a candidate (the fallback).
    pub frontier: Option<NfbeRecord>,
    /// Length (moves) of the plan to the target.
    pub path_len: u16,
    /// Moves of the plan to execute now: `ceil(beta * path_len)`, 0 when found.
    pub steps: u16,
    /// Reachable candidate objects weighed.
    pub candidates: u16,
    /// Candidate objects no path reaches.
    pub unreachable: u16,
}

impl SearchRecord {
    /// True when no object was a candidate and the agent explores a frontier instead.
    pub fn fallback(&self) -> bool {
        self.frontier.is_some()
    }
}

impl<'a> Search<'a> {
    /// A search for class `query`, done within `reach` moves, executing a fraction `beta` of
    /// each plan (`0 < beta <= 1`).
    pub fn new(embeddings: Embeddings<'a>, query: u16, reach: u16, beta: f32) -> Result<Self, NavError> {
        if embeddings.row(query).is_none() {
            return Err(NavError::UnknownClass { class: query, classes: embeddings.classes() });
        }
        if !(beta > 0.0 && beta <= 1.0) {
            return Err(NavError::BetaOutOfRange);
        }
        Ok(Search { embeddings, query, reach, beta })
    }

    /// Moves to execute of a `len`-move plan: `ceil(beta * len)`, within `1..=len` for `len > 0`.
    pub fn steps(&self, len: u16) -> u16 {
        execute_steps(self.beta, len)
    }

    /// One decision (see the module doc): `objects` are the visible objects, `visited[i]` tells
    /// whether object `i` was visited; frontiers (at most `F`) count Unknown cells within
    /// `reveal_radius`. Writes the first `steps + 1` cells of the plan into `path`.
    #[allow(clippy::too_many_arguments)]
    pub fn step<
        const W: usize,
        const H: usize,
        const N: usize,
        const C: usize,
        const Q: usize,
        const F: usize,
    >(
        &self,
        planner: &mut Planner<C, Q>,
        belief: &Grid<W, H, N>,
        agent: Cell,
        objects: &[Object],
        visited: &[bool],
        reveal_radius: u16,
        path: &mut [Cell],
    ) -> Result<SearchRecord, NavError> {
        check_objects(objects.len(), visited.len())?;
        if let Some(o) = objects.iter().find(|o| self.embeddings.row(o.class).is_none()) {
            return Err(NavError::UnknownClass { class: o.class, classes: self.embeddings.classes() });
        }
        if !belief.contains(agent) {
            return Err(NavError::OutOfBounds { cell: agent });
        }
        let mut best: Option<ObjectChoice> = None;
        let mut second: Option<ObjectChoice> = None;
        let (mut candidates, mut unreachable) = (0u16, 0u16);
        let (mut query_seen, mut query_reached) = (false, false);
        for (i, (o, &seen)) in objects.iter().zip(visited).enumerate() {
            let is_query = o.class == self.query;
            query_seen |= is_query;
            if seen && !is_query {
                continue;
            }
            let Some(path_len) = reachable(planner, belief, agent, o.cell)? else {
                unreachable += 1;
                continue;
            };
            query_reached |= is_query;
            candidates += 1;
            let similarity = self.embeddings.cosine(o.class, self.query).unwrap_or(-1.0);
            // i < u16::MAX: checked by check_objects.
            let c = ObjectChoice { index: i as u16, object: *o, similarity, path_len };
            rank(&mut best, &mut second, c, |c| self.key(c));
        }
        if query_seen && !query_reached {
            return Err(NavError::UnreachableQuery);
        }
        let mut record = SearchRecord {
            found: false,
            chosen: best,
            runner_up: second,
            frontier: None,
            path_len: 0,
            steps: 0,
            candidates,
            unreachable,
        };
        let target = if let Some(b) = best {
            record.found = b.object.class == self.query && b.path_len <= self.reach;
            record.path_len = b.path_len;
            record.steps = if record.found { 0 } else { self.steps(b.path_len) };
            b.object.cell
        } else {
            let f = match nfbe::choose::<W, H, N, C, Q, F>(planner, belief, agent, reveal_radius) {
                Ok(Some(f)) => f,
                Ok(None) | Err(NavError::NoReachableFrontier { .. }) => return Err(NavError::NoTarget),
                Err(e) => return Err(e),
            };
            record.frontier = Some(f);
            record.path_len = f.chosen.path_len;
            record.steps = self.steps(f.chosen.path_len);
            f.chosen.frontier.cell
        };
        planner.plan_prefix(belief, agent, target, record.steps, path)?;
        Ok(record)
    }

    /// The ranking key, lowest first: query objects, then larger similarity, then shorter path,
    /// then lower index.
    fn key(&self, c: &ObjectChoice) -> (bool, Reverse<Similarity>, u16, u16) {
        (c.object.class != self.query, Reverse(Similarity(c.similarity)), c.path_len, c.index)
    }
}

/// A similarity ordered by `f32::total_cmp` (similarities are finite: checked tables).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Similarity(f32);

impl Eq for Similarity {}

impl PartialOrd for Similarity {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Similarity {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// `ceil(beta * len)` clamped to `1..=len` (0 for `len == 0`).
pub(super) fn execute_steps(beta: f32, len: u16) -> u16 {
    if len == 0 {
        return 0;
    }
    let s = libm::ceilf(beta * f32::from(len));
    // s is in [0, len] for beta in (0, 1]: the cast cannot truncate.
    (s as u16).clamp(1, len)
}

/// The object list fits a record's `u16` index and matches its visited flags.
pub(super) fn check_objects(objects: usize, visited: usize) -> Result<(), NavError> {
    if objects >= usize::from(u16::MAX) {
        return Err(NavError::TooManyObjects { found: objects });
    }
    if objects != visited {
        return Err(NavError::VisitedLength { expected: objects, found: visited });
    }
    Ok(())
}

/// The path length to `goal`, `None` when unreachable or its cell is not passable.
pub(super) fn reachable<const W: usize, const H: usize, const N: usize, const C: usize, const Q: usize>(
    planner: &mut Planner<C, Q>,
    belief: &Grid<W, H, N>,
    agent: Cell,
    goal: Cell,
) -> Result<Option<u16>, NavError> {
    match planner.distance(belief, agent, goal) {
        Ok(len) => Ok(Some(len)),
        Err(NavError::Unreachable | NavError::GoalBlocked { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::astar::UnknownCells;
    use crate::nav::grid::words;

    type G = Grid<8, 3, { words(8, 3) }>;
    type P = Planner<24, 48>;

    /// 0 query, 1 close to it, 2 far from it, 3 orthogonal.
    const TABLE: [f32; 8] = [1.0, 0.0, 0.8, 0.2, 0.2, 0.8, 0.0, 1.0];

    fn step(
        s: &Search<'_>,
        g: &G,
        agent: Cell,
        objects: &[Object],
        visited: &[bool],
        path: &mut [Cell],
    ) -> Result<SearchRecord, NavError> {
        s.step::<8, 3, { words(8, 3) }, 24, 48, 4>(
            &mut P::new(UnknownCells::Blocked),
            g,
            agent,
            objects,
            visited,
            2,
            path,
        )
    }

    fn obj(x: u16, y: u16, class: u16) -> Object {
        Object { cell: Cell::new(x, y), class }
    }

    #[test]
    fn table_and_parameters_are_checked() {
        assert_eq!(Embeddings::new(&TABLE, 3), Err(NavError::EmbeddingShape { len: 8, dim: 3 }));
        assert_eq!(Embeddings::new(&TABLE, 0), Err(NavError::EmbeddingShape { len: 8, dim: 0 }));
        assert_eq!(Embeddings::new(&[], 2), Err(NavError::EmbeddingShape { len: 0, dim: 2 }));
        let nan = [1.0, 0.0, 0.5, f32::NAN];
        assert_eq!(Embeddings::new(&nan, 2), Err(NavError::NonFiniteEmbedding { class: 1, component: 1 }));
        let inf = [f32::INFINITY, 0.0];
        assert_eq!(Embeddings::new(&inf, 2), Err(NavError::NonFiniteEmbedding { class: 0, component: 0 }));
        assert_eq!(
            Embeddings::new(&[1.0, 0.0, 0.0, 0.0], 2),
            Err(NavError::DegenerateEmbedding { class: 1 })
        );
        assert_eq!(Embeddings::new(&[3e30, 3e30], 2), Err(NavError::DegenerateEmbedding { class: 0 }));
        let e = Embeddings::new(&TABLE, 2).unwrap();
        assert_eq!(e.classes(), 4);
        assert_eq!(Search::new(e, 4, 1, 0.5), Err(NavError::UnknownClass { class: 4, classes: 4 }));
        for beta in [0.0, -0.5, 1.01, f32::NAN] {
            assert_eq!(Search::new(e, 0, 1, beta), Err(NavError::BetaOutOfRange));
        }
        assert!(Search::new(e, 0, 1, 1.0).is_ok());
        assert_eq!(e.cosine(0, 3), Some(0.0));
        assert!((e.cosine(2, 2).unwrap() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn sqrt_is_correctly_rounded() {
        let mut rng = embex_core::background::SplitMix64::new(7);
        let n = if cfg!(miri) { 200 } else { 200_000 };
        let specials = [0.0, -0.0, 1.0, 2.0, 4.0, 0.68, f32::MIN_POSITIVE, 1e-45, f32::MAX, 3.0e-39];
        let random = (0..n).map(|_| f32::from_bits((rng.next_u64() >> 33) as u32));
        for x in specials.into_iter().chain(random).filter(|x| !x.is_nan()) {
            assert_eq!(sqrt(x).to_bits(), x.sqrt().to_bits(), "{x:e}");
        }
        assert!(sqrt(-1.0).is_nan() && sqrt(f32::NAN).is_nan());
        assert_eq!(sqrt(f32::INFINITY), f32::INFINITY);
    }

    #[test]
    fn steps_are_the_ceiling_of_beta_times_the_length() {
        assert_eq!(execute_steps(0.5, 4), 2);
        assert_eq!(execute_steps(0.5, 5), 3);
        assert_eq!(execute_steps(1e-6, 5), 1);
        assert_eq!(execute_steps(1.0, 7), 7);
        assert_eq!(execute_steps(0.3, 0), 0);
    }

    #[test]
    fn goes_toward_the_most_similar_object_and_finds_the_query() {
        let e = Embeddings::new(&TABLE, 2).unwrap();
        let s = Search::new(e, 0, 1, 0.5).unwrap();
        let g = G::parse(&["........"]).unwrap();
        let mut path = [Cell::default(); 24];
        let objects = [obj(1, 0, 2), obj(7, 0, 1), obj(0, 0, 3)];
        let r = step(&s, &g, Cell::new(3, 0), &objects, &[false; 3], &mut path).unwrap();
        assert!(!r.found && !r.fallback());
        let chosen = r.chosen.unwrap();
        assert_eq!(chosen.index, 1);
        assert_eq!(r.runner_up.unwrap().index, 0);
        assert!(chosen.similarity > r.runner_up.unwrap().similarity);
        assert_eq!((r.path_len, r.steps, r.candidates, r.unreachable), (4, 2, 3, 0));
        assert_eq!(&path[..3], &[Cell::new(3, 0), Cell::new(4, 0), Cell::new(5, 0)]);
        // Visited objects are skipped.
        let r = step(&s, &g, Cell::new(3, 0), &objects, &[false, true, false], &mut path).unwrap();
        assert_eq!(r.chosen.unwrap().index, 0);
        // The query object beyond reach is the target, within reach the search is over.
        let with_query = [obj(1, 0, 2), obj(7, 0, 0)];
        let r = step(&s, &g, Cell::new(3, 0), &with_query, &[false; 2], &mut path).unwrap();
        assert!(!r.found);
        assert_eq!(r.chosen.unwrap().index, 1);
        let r = step(&s, &g, Cell::new(6, 0), &with_query, &[false; 2], &mut path).unwrap();
        assert!(r.found);
        assert_eq!((r.path_len, r.steps), (1, 0));
        assert_eq!(path[0], Cell::new(6, 0));
    }

    #[test]
    fn equal_similarity_goes_to_the_nearer_then_the_lower_index() {
        let e = Embeddings::new(&TABLE, 2).unwrap();
        let s = Search::new(e, 0, 0, 1.0).unwrap();
        let g = G::parse(&["........"]).unwrap();
        let mut path = [Cell::default(); 24];
        let r = step(&s, &g, Cell::new(3, 0), &[obj(0, 0, 1), obj(5, 0, 1)], &[false; 2], &mut path).unwrap();
        assert_eq!(r.chosen.unwrap().index, 1);
        let r = step(&s, &g, Cell::new(3, 0), &[obj(1, 0, 1), obj(5, 0, 1)], &[false; 2], &mut path).unwrap();
        assert_eq!(r.chosen.unwrap().index, 0);
        assert_eq!(r.steps, 2);
    }

    #[test]
    fn falls_back_to_the_nearest_frontier() {
        let e = Embeddings::new(&TABLE, 2).unwrap();
        let s = Search::new(e, 0, 0, 0.5).unwrap();
        let g = G::parse(&["......??"]).unwrap();
        let mut path = [Cell::default(); 24];
        let r = step(&s, &g, Cell::new(1, 0), &[obj(0, 0, 2)], &[true], &mut path).unwrap();
        assert!(r.fallback());
        assert_eq!(r.chosen, None);
        assert_eq!(r.frontier.unwrap().chosen.frontier.cell, Cell::new(5, 0));
        assert_eq!((r.path_len, r.steps), (4, 2));
        let explored = G::parse(&["........"]).unwrap();
        assert_eq!(step(&s, &explored, Cell::new(1, 0), &[], &[], &mut path), Err(NavError::NoTarget));
    }

    #[test]
    fn bad_input_is_an_error() {
        let e = Embeddings::new(&TABLE, 2).unwrap();
        let s = Search::new(e, 0, 0, 0.5).unwrap();
        let walled = G::parse(&["...#...."]).unwrap();
        let mut path = [Cell::default(); 24];
        let a = Cell::new(0, 0);
        assert_eq!(
            step(&s, &walled, a, &[obj(6, 0, 0), obj(1, 0, 1)], &[false; 2], &mut path),
            Err(NavError::UnreachableQuery)
        );
        assert_eq!(
            step(&s, &walled, a, &[obj(1, 0, 1)], &[], &mut path),
            Err(NavError::VisitedLength { expected: 1, found: 0 })
        );
        assert_eq!(
            step(&s, &walled, a, &[obj(1, 0, 9)], &[false], &mut path),
            Err(NavError::UnknownClass { class: 9, classes: 4 })
        );
        assert_eq!(
            step(&s, &walled, a, &[obj(2, 0, 1)], &[false], &mut path[..1]),
            Err(NavError::PathBufferTooSmall { needed: 2, found: 1 })
        );
        assert_eq!(
            step(&s, &walled, a, &[obj(9, 0, 1)], &[false], &mut path),
            Err(NavError::OutOfBounds { cell: Cell::new(9, 0) })
        );
    }
}
