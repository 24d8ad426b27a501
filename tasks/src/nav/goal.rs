//! The goal rule (thesis chapter 6): go to the closest unvisited object that matches every
//! attribute the goal gives, else explore the nearest frontier.
//!
//! Objects carry a class, a colour and a room id; a [`Goal`] gives any of the three (an absent
//! attribute matches everything). Among the visible, not yet visited matching objects a path
//! reaches, the chosen one has the shortest A* path, ties to the lower index in the object
//! list; the runner-up is the next in that order. With no such object, the nearest frontier
//! ([`super::nfbe`]); with no frontier either, [`NavError::NoTarget`]. The full path to the
//! target is written (`path_len + 1` cells, agent first).
//!
//! ```
//! use embex_tasks::nav::astar::{Planner, UnknownCells};
//! use embex_tasks::nav::goal::{self, Goal, GoalObject};
//! use embex_tasks::nav::grid::{words, Grid};
//! use embex_tasks::nav::Cell;
//! let belief: Grid<6, 1, { words(6, 1) }> = Grid::parse(&["......"])?;
//! let red_key = GoalObject { cell: Cell::new(5, 0), class: 1, colour: 0, room: 0 };
//! let blue_key = GoalObject { cell: Cell::new(1, 0), class: 1, colour: 2, room: 0 };
//! let goal = Goal { class: Some(1), colour: Some(0), room: None };
//! let mut planner: Planner<6, 12> = Planner::new(UnknownCells::Blocked);
//! let mut path = [Cell::default(); 6];
//! let r = goal::step::<6, 1, { words(6, 1) }, 6, 12, 4>(
//!     &mut planner, &belief, Cell::new(2, 0), &goal, &[blue_key, red_key], &[false, false], 2,
//!     &mut path,
//! )?;
//! assert_eq!(r.chosen.map(|c| c.index), Some(1)); // the red key, though the blue one is nearer
//! assert_eq!((r.path_len, r.matching), (3, 1));
//! # Ok::<(), embex_tasks::nav::NavError>(())
//! ```

use super::astar::Planner;
use super::grid::Grid;
use super::nfbe::{self, NfbeRecord, rank};
use super::search::{check_objects, reachable};
use super::{Cell, NavError};

/// An object with the attributes a goal may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GoalObject {
    /// Its cell (passable in the belief: the agent plans onto it).
    pub cell: Cell,
    /// Class id (key, ball, box...).
    pub class: u16,
    /// Colour id.
    pub colour: u8,
    /// Room id.
    pub room: u8,
}

/// The attributes a target must have; `None` matches any value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Goal {
    /// Required class.
    pub class: Option<u16>,
    /// Required colour.
    pub colour: Option<u8>,
    /// Required room.
    pub room: Option<u8>,
}

impl Goal {
    /// True when `o` has every attribute the goal gives.
    pub fn matches(&self, o: &GoalObject) -> bool {
        self.class.is_none_or(|c| c == o.class)
            && self.colour.is_none_or(|c| c == o.colour)
            && self.room.is_none_or(|r| r == o.room)
    }
}

/// A matching object with the length of the path to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ObjectTarget {
    /// Index in the object list.
    pub index: u16,
    /// The object.
    pub object: GoalObject,
    /// A* path length (moves) from the agent.
    pub path_len: u16,
}

/// Why the agent goes where it does under the goal rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GoalRecord {
    /// The matching object gone to; `None` when exploring.
    pub chosen: Option<ObjectTarget>,
    /// The next-closest matching object.
    pub runner_up: Option<ObjectTarget>,
    /// The frontier gone to when no matching object is reachable.
    pub frontier: Option<NfbeRecord>,
    /// Length (moves) of the plan to the target.
    pub path_len: u16,
    /// Unvisited matching objects a path reaches.
    pub matching: u16,
    /// Unvisited matching objects no path reaches.
    pub unreachable: u16,
}

/// One decision of the goal rule (see the module doc); frontiers (at most `F`) count Unknown
/// cells within `reveal_radius`.
#[allow(clippy::too_many_arguments)]
pub fn step<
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
    goal: &Goal,
    objects: &[GoalObject],
    visited: &[bool],
    reveal_radius: u16,
    path: &mut [Cell],
) -> Result<GoalRecord, NavError> {
    check_objects(objects.len(), visited.len())?;
    if !belief.contains(agent) {
        return Err(NavError::OutOfBounds { cell: agent });
    }
    let mut best: Option<ObjectTarget> = None;
    let mut second: Option<ObjectTarget> = None;
    let (mut matching, mut unreachable) = (0u16, 0u16);
    for (i, (o, &seen)) in objects.iter().zip(visited).enumerate() {
        if seen || !goal.matches(o) {
            continue;
        }
        let Some(path_len) = reachable(planner, belief, agent, o.cell)? else {
            unreachable += 1;
            continue;
        };
        matching += 1;
        // i < u16::MAX: checked by check_objects.
        let t = ObjectTarget { index: i as u16, object: *o, path_len };
        rank(&mut best, &mut second, t, |t| (t.path_len, t.index));
    }
    let mut record =
        GoalRecord { chosen: best, runner_up: second, frontier: None, path_len: 0, matching, unreachable };
    let target = if let Some(b) = best {
        record.path_len = b.path_len;
        b.object.cell
    } else {
        let f = match nfbe::choose::<W, H, N, C, Q, F>(planner, belief, agent, reveal_radius) {
            Ok(Some(f)) => f,
            Ok(None) | Err(NavError::NoReachableFrontier { .. }) => return Err(NavError::NoTarget),
            Err(e) => return Err(e),
        };
        record.frontier = Some(f);
        record.path_len = f.chosen.path_len;
        f.chosen.frontier.cell
    };
    planner.plan(belief, agent, target, path)?;
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::astar::UnknownCells;
    use crate::nav::grid::words;

    type G = Grid<8, 3, { words(8, 3) }>;

    fn run(
        g: &G,
        agent: Cell,
        goal: &Goal,
        objects: &[GoalObject],
        visited: &[bool],
    ) -> Result<GoalRecord, NavError> {
        let mut path = [Cell::default(); 24];
        let mut p: Planner<24, 48> = Planner::new(UnknownCells::Blocked);
        step::<8, 3, { words(8, 3) }, 24, 48, 4>(&mut p, g, agent, goal, objects, visited, 2, &mut path)
    }

    fn obj(x: u16, class: u16, colour: u8, room: u8) -> GoalObject {
        GoalObject { cell: Cell::new(x, 0), class, colour, room }
    }

    #[test]
    fn matching_is_on_every_given_attribute() {
        let o = obj(0, 1, 2, 3);
        assert!(Goal::default().matches(&o));
        assert!(Goal { class: Some(1), colour: Some(2), room: Some(3) }.matches(&o));
        assert!(!Goal { class: Some(1), colour: Some(2), room: Some(4) }.matches(&o));
        assert!(!Goal { class: Some(0), ..Goal::default() }.matches(&o));
        assert!(Goal { room: Some(3), ..Goal::default() }.matches(&o));
    }

    #[test]
    fn closest_unvisited_match_then_frontier() {
        let g = G::parse(&["......??"]).unwrap();
        let agent = Cell::new(2, 0);
        let objects = [obj(0, 1, 0, 0), obj(5, 1, 0, 0), obj(3, 2, 0, 0), obj(4, 1, 0, 1)];
        let any_key = Goal { class: Some(1), ..Goal::default() };
        let r = run(&g, agent, &any_key, &objects, &[false; 4]).unwrap();
        assert_eq!(r.chosen.unwrap().index, 0); // 2 moves; (4,0) also 2 moves but a higher index
        assert_eq!(r.runner_up.unwrap().index, 3);
        assert_eq!((r.path_len, r.matching, r.unreachable), (2, 3, 0));
        let r = run(&g, agent, &any_key, &objects, &[true, false, false, false]).unwrap();
        assert_eq!(r.chosen.unwrap().index, 3);
        let in_room_1 = Goal { room: Some(1), ..Goal::default() };
        let r = run(&g, agent, &in_room_1, &objects, &[false, false, false, true]).unwrap();
        assert_eq!(r.chosen, None);
        let f = r.frontier.unwrap();
        assert_eq!(f.chosen.frontier.cell, Cell::new(5, 0));
        assert_eq!(r.path_len, 3);
    }

    #[test]
    fn errors() {
        let explored = G::parse(&["...#...."]).unwrap();
        let agent = Cell::new(0, 0);
        let key = Goal { class: Some(1), ..Goal::default() };
        let behind_wall = [obj(6, 1, 0, 0)];
        let r = run(&explored, agent, &key, &behind_wall, &[false]);
        assert_eq!(r, Err(NavError::NoTarget));
        assert_eq!(
            run(&explored, agent, &key, &behind_wall, &[]),
            Err(NavError::VisitedLength { expected: 1, found: 0 })
        );
        assert_eq!(
            run(&explored, Cell::new(0, 3), &key, &[], &[]),
            Err(NavError::OutOfBounds { cell: Cell::new(0, 3) })
        );
    }
}
