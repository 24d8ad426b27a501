//! Sentences for people from the navigation records: why the agent goes where it goes.
//!
//! Each writer takes one decision's record and writes one line, with integer formatting only
//! ([`write_value`] for the few real numbers), so the device says exactly what the host says:
//!
//! - [`write_nfbe`]: the nearest frontier, its path and reveal count, the runner-up, and how
//!   many frontiers no path reached;
//! - [`write_search`]: Algorithm 2's choice: the object most like the query, its similarity, the
//!   runner-up's, and how much of the plan is executed now; or the frontier it falls back to;
//! - [`write_goal`]: the goal rule's closest matching object, or its frontier;
//! - [`write_learned`]: a learned frontier score, by its DeepSHAP attributions over
//!   [`FEATURE_NAMES`](super::explore::FEATURE_NAMES) (what counted for the chosen frontier most,
//!   and what counted against it most), with [`FRONTIER_SENTENCES`].
//!
//! Names of object classes and colours come from the caller's tables; an id past a table's end
//! is written as `class 7` / `colour 3`.
//!
//! ```
//! use embex_tasks::nav::explain::write_nfbe;
//! use embex_tasks::nav::frontier::Frontier;
//! use embex_tasks::nav::nfbe::{FrontierChoice, NfbeRecord};
//! use embex_tasks::nav::Cell;
//! let near = FrontierChoice { frontier: Frontier { cell: Cell::new(3, 4), size: 5, reveal: 12 }, path_len: 7 };
//! let far = FrontierChoice { frontier: Frontier { cell: Cell::new(9, 1), size: 2, reveal: 30 }, path_len: 11 };
//! let record = NfbeRecord { chosen: near, runner_up: Some(far), considered: 3, unreachable: 1 };
//! let mut s: heapless::String<192> = heapless::String::new();
//! write_nfbe(&record, &mut s)?;
//! assert_eq!(
//!     s.as_str(),
//!     "to the frontier at (3, 4), the nearest: 7 moves, up to 12 unknown cells to see; \
//!      next nearest (9, 1) at 11 moves; 1 of 3 frontiers unreachable"
//! );
//! # Ok::<(), core::fmt::Error>(())
//! ```

use super::Cell;
use super::explore::FEATURES;
use super::goal::{GoalRecord, ObjectTarget};
use super::nfbe::{FrontierChoice, NfbeRecord};
use super::search::{ObjectChoice, SearchRecord};
use core::fmt::{self, Write};
use embex_core::explain::sentence::{Sentence, SentenceTable, write_value};

/// What a learned frontier score's features say, for and against the chosen frontier (index as
/// in [`FEATURE_NAMES`](super::explore::FEATURE_NAMES)).
pub static FRONTIER_SENTENCES: [Sentence<'static>; FEATURES] = [
    Sentence {
        up: "its path of {value} moves counts for it",
        down: "its path of {value} moves counts against it",
    },
    Sentence {
        up: "the {value} unknown cells it would show count for it",
        down: "the {value} unknown cells it would show count against it",
    },
    Sentence {
        up: "its size ({value} cells) counts for it",
        down: "its size ({value} cells) counts against it",
    },
    Sentence {
        up: "its direction from the heading (cosine {value}) counts for it",
        down: "its direction from the heading (cosine {value}) counts against it",
    },
];

fn cell<W: Write>(c: Cell, out: &mut W) -> fmt::Result {
    write!(out, "({}, {})", c.x, c.y)
}

fn name<W: Write>(names: &[&str], kind: &str, id: u16, out: &mut W) -> fmt::Result {
    match names.get(usize::from(id)) {
        Some(n) => out.write_str(n),
        None => write!(out, "{kind} {id}"),
    }
}

fn plural(n: u16) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// Writes why NFBE goes to its frontier (see the module's example).
pub fn write_nfbe<W: Write>(record: &NfbeRecord, out: &mut W) -> fmt::Result {
    let FrontierChoice { frontier, path_len } = record.chosen;
    out.write_str("to the frontier at ")?;
    cell(frontier.cell, out)?;
    write!(
        out,
        ", the nearest: {path_len} move{}, up to {} unknown cell{} to see",
        plural(path_len),
        frontier.reveal,
        plural(frontier.reveal)
    )?;
    match record.runner_up {
        Some(r) => {
            out.write_str("; next nearest ")?;
            cell(r.frontier.cell, out)?;
            write!(out, " at {} move{}", r.path_len, plural(r.path_len))?;
        }
        None => out.write_str("; the only one reachable")?,
    }
    if record.unreachable > 0 {
        write!(out, "; {} of {} frontiers unreachable", record.unreachable, record.considered)?;
    }
    Ok(())
}

fn object<W: Write>(c: &ObjectChoice, names: &[&str], out: &mut W) -> fmt::Result {
    out.write_str("the ")?;
    name(names, "class", c.object.class, out)?;
    out.write_str(" at ")?;
    cell(c.object.cell, out)
}

/// Writes why Algorithm 2 goes where it goes: `names` names the object classes, `query` is the
/// class searched for.
///
/// ```
/// use embex_tasks::nav::explain::write_search;
/// use embex_tasks::nav::search::{Object, ObjectChoice, SearchRecord};
/// use embex_tasks::nav::Cell;
/// let kettle = ObjectChoice { index: 1, object: Object { cell: Cell::new(5, 0), class: 1 }, similarity: 0.8944, path_len: 4 };
/// let sofa = ObjectChoice { index: 0, object: Object { cell: Cell::new(0, 0), class: 2 }, similarity: 0.0, path_len: 1 };
/// let r = SearchRecord {
///     found: false, chosen: Some(kettle), runner_up: Some(sofa), frontier: None,
///     path_len: 4, steps: 2, candidates: 2, unreachable: 0,
/// };
/// let mut s: heapless::String<192> = heapless::String::new();
/// write_search(&r, &["mug", "kettle", "sofa"], 0, &mut s)?;
/// assert_eq!(
///     s.as_str(),
///     "to the kettle at (5, 0): of 2 objects in view the most like the mug (similarity 0.894); \
///      next the sofa at (0, 0) (0); 2 of the 4 moves now"
/// );
/// # Ok::<(), core::fmt::Error>(())
/// ```
pub fn write_search<W: Write>(record: &SearchRecord, names: &[&str], query: u16, out: &mut W) -> fmt::Result {
    if let Some(f) = &record.frontier {
        out.write_str("no unvisited object in view: ")?;
        return write_nfbe(f, out);
    }
    let Some(c) = &record.chosen else { return out.write_str("no decision") };
    if record.found {
        out.write_str("found ")?;
        object(c, names, out)?;
        return write!(out, ", {} move{} away", c.path_len, plural(c.path_len));
    }
    out.write_str("to ")?;
    object(c, names, out)?;
    if c.object.class == query {
        out.write_str(": the object searched for, in view")?;
    } else {
        write!(
            out,
            ": of {} object{} in view the most like the ",
            record.candidates,
            plural(record.candidates)
        )?;
        name(names, "class", query, out)?;
        out.write_str(" (similarity ")?;
        write_value(c.similarity, out)?;
        out.write_str(")")?;
        if let Some(r) = &record.runner_up {
            out.write_str("; next ")?;
            object(r, names, out)?;
            out.write_str(" (")?;
            write_value(r.similarity, out)?;
            out.write_str(")")?;
        }
    }
    write!(out, "; {} of the {} move{} now", record.steps, record.path_len, plural(record.path_len))?;
    if record.unreachable > 0 {
        write!(out, "; {} object{} unreachable", record.unreachable, plural(record.unreachable))?;
    }
    Ok(())
}

fn target<W: Write>(t: &ObjectTarget, classes: &[&str], colours: &[&str], out: &mut W) -> fmt::Result {
    out.write_str("the ")?;
    name(colours, "colour", u16::from(t.object.colour), out)?;
    out.write_str(" ")?;
    name(classes, "class", t.object.class, out)?;
    write!(out, " in room {} at ", t.object.room)?;
    cell(t.object.cell, out)
}

/// Writes why the goal rule goes where it goes, naming classes and colours from the tables.
///
/// ```
/// use embex_tasks::nav::explain::write_goal;
/// use embex_tasks::nav::goal::{GoalObject, GoalRecord, ObjectTarget};
/// use embex_tasks::nav::Cell;
/// let red_key = ObjectTarget { index: 1, object: GoalObject { cell: Cell::new(5, 0), class: 1, colour: 0, room: 2 }, path_len: 3 };
/// let r = GoalRecord { chosen: Some(red_key), runner_up: None, frontier: None, path_len: 3, matching: 1, unreachable: 0 };
/// let mut s: heapless::String<128> = heapless::String::new();
/// write_goal(&r, &["ball", "key"], &["red", "green"], &mut s)?;
/// assert_eq!(s.as_str(), "to the red key in room 2 at (5, 0), the closest unvisited match: 3 moves");
/// # Ok::<(), core::fmt::Error>(())
/// ```
pub fn write_goal<W: Write>(
    record: &GoalRecord,
    classes: &[&str],
    colours: &[&str],
    out: &mut W,
) -> fmt::Result {
    if let Some(f) = &record.frontier {
        out.write_str("no unvisited match in view: ")?;
        return write_nfbe(f, out);
    }
    let Some(t) = &record.chosen else { return out.write_str("no decision") };
    out.write_str("to ")?;
    target(t, classes, colours, out)?;
    if record.matching > 1 {
        write!(out, ", the closest of {} unvisited matches", record.matching)?;
    } else {
        out.write_str(", the closest unvisited match")?;
    }
    write!(out, ": {} move{}", t.path_len, plural(t.path_len))?;
    if let Some(r) = &record.runner_up {
        out.write_str("; next ")?;
        target(r, classes, colours, out)?;
        write!(out, " at {} move{}", r.path_len, plural(r.path_len))?;
    }
    if record.unreachable > 0 {
        write!(out, "; {} unreachable", record.unreachable)?;
    }
    Ok(())
}

/// Writes why a learned scorer chose `choice`: its score, then the feature that counted for it
/// most and the one that counted against it most (DeepSHAP attributions `phi` against the
/// reference buffer, feature values `x`, both in
/// [`FEATURE_NAMES`](super::explore::FEATURE_NAMES) order).
///
/// ```
/// use embex_tasks::nav::explain::write_learned;
/// use embex_tasks::nav::frontier::Frontier;
/// use embex_tasks::nav::nfbe::FrontierChoice;
/// use embex_tasks::nav::Cell;
/// let c = FrontierChoice { frontier: Frontier { cell: Cell::new(3, 4), size: 5, reveal: 12 }, path_len: 7 };
/// let mut s: heapless::String<256> = heapless::String::new();
/// write_learned(&c, 0.42, &[0.3, 0.05, 0.0, -0.1], &[7.0, 12.0, 5.0, -0.5], &mut s)?;
/// assert_eq!(
///     s.as_str(),
///     "to the frontier at (3, 4) (score 0.42): its path of 7 moves counts for it; \
///      although its direction from the heading (cosine -0.5) counts against it"
/// );
/// # Ok::<(), core::fmt::Error>(())
/// ```
pub fn write_learned<W: Write>(
    choice: &FrontierChoice,
    score: f32,
    phi: &[f32],
    x: &[f32],
    out: &mut W,
) -> fmt::Result {
    out.write_str("to the frontier at ")?;
    cell(choice.frontier.cell, out)?;
    out.write_str(" (score ")?;
    write_value(score, out)?;
    out.write_str(")")?;
    let mut body: heapless::String<224> = heapless::String::new();
    let written = SentenceTable::new(&FRONTIER_SENTENCES).write_because(phi, x, &mut body)?;
    if written == 0 {
        return out.write_str(": no feature moved its score from the references' mean");
    }
    out.write_str(": ")?;
    out.write_str(&body)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::frontier::Frontier;
    use crate::nav::goal::GoalObject;
    use crate::nav::search::Object;

    fn choice(x: u16, y: u16, len: u16, reveal: u16) -> FrontierChoice {
        FrontierChoice { frontier: Frontier { cell: Cell::new(x, y), size: 1, reveal }, path_len: len }
    }

    fn text(f: impl FnOnce(&mut heapless::String<256>) -> fmt::Result) -> heapless::String<256> {
        let mut s = heapless::String::new();
        f(&mut s).unwrap();
        s
    }

    #[test]
    fn nfbe_alone_and_singular() {
        let r = NfbeRecord { chosen: choice(1, 2, 1, 1), runner_up: None, considered: 1, unreachable: 0 };
        assert_eq!(
            text(|s| write_nfbe(&r, s)).as_str(),
            "to the frontier at (1, 2), the nearest: 1 move, up to 1 unknown cell to see; the only one reachable"
        );
    }

    #[test]
    fn search_found_target_and_fallback() {
        let mug = ObjectChoice {
            index: 0,
            object: Object { cell: Cell::new(2, 3), class: 0 },
            similarity: 1.0,
            path_len: 1,
        };
        let found = SearchRecord {
            found: true,
            chosen: Some(mug),
            runner_up: None,
            frontier: None,
            path_len: 1,
            steps: 0,
            candidates: 1,
            unreachable: 0,
        };
        assert_eq!(
            text(|s| write_search(&found, &["mug"], 0, s)).as_str(),
            "found the mug at (2, 3), 1 move away"
        );
        let toward = SearchRecord { found: false, path_len: 9, steps: 5, unreachable: 2, ..found };
        assert_eq!(
            text(|s| write_search(&toward, &[], 0, s)).as_str(),
            "to the class 0 at (2, 3): the object searched for, in view; 5 of the 9 moves now; 2 objects unreachable"
        );
        let nf = NfbeRecord { chosen: choice(0, 0, 2, 3), runner_up: None, considered: 1, unreachable: 0 };
        let fallback = SearchRecord { chosen: None, frontier: Some(nf), ..toward };
        assert!(
            text(|s| write_search(&fallback, &[], 0, s))
                .starts_with("no unvisited object in view: to the frontier at (0, 0)")
        );
    }

    #[test]
    fn goal_runner_up_and_unknown_names() {
        let t = |x, len| ObjectTarget {
            index: 0,
            object: GoalObject { cell: Cell::new(x, 0), class: 4, colour: 9, room: 1 },
            path_len: len,
        };
        let r = GoalRecord {
            chosen: Some(t(2, 2)),
            runner_up: Some(t(6, 6)),
            frontier: None,
            path_len: 2,
            matching: 2,
            unreachable: 1,
        };
        assert_eq!(
            text(|s| write_goal(&r, &[], &[], s)).as_str(),
            "to the colour 9 class 4 in room 1 at (2, 0), the closest of 2 unvisited matches: 2 moves; \
             next the colour 9 class 4 in room 1 at (6, 0) at 6 moves; 1 unreachable"
        );
    }

    #[test]
    fn learned_without_attribution_says_so() {
        let c = choice(1, 1, 3, 2);
        assert_eq!(
            text(|s| write_learned(&c, -0.25, &[0.0; FEATURES], &[3.0, 2.0, 1.0, 1.0], s)).as_str(),
            "to the frontier at (1, 1) (score -0.25): no feature moved its score from the references' mean"
        );
        // Only a positive attribution: no "although".
        assert_eq!(
            text(|s| write_learned(&c, 1.0, &[0.0, 0.5, 0.0, 0.0], &[3.0, 2.0, 1.0, 1.0], s)).as_str(),
            "to the frontier at (1, 1) (score 1): the 2 unknown cells it would show count for it"
        );
    }

    #[test]
    fn a_full_buffer_is_an_error_not_a_panic() {
        let r = NfbeRecord { chosen: choice(1, 2, 1, 1), runner_up: None, considered: 1, unreachable: 0 };
        let mut s: heapless::String<8> = heapless::String::new();
        assert!(write_nfbe(&r, &mut s).is_err());
    }
}
