//! Instructions in words to a [`Goal`]: the parser the goal rule (thesis chapter 6) reads.
//!
//! The thesis parses instructions with DistilBERT, out of reach of a microcontroller; embex
//! parses a fixed template grammar instead, heap-free and in one pass:
//!
//! ```text
//! instruction := [verb] ["the" | "a" | "an"] [colour] class ["in" "room" number] ["."]
//! verb        := "go to" | "walk to" | "move to" | "navigate to" | "find" | "reach"
//!              | "get" | "fetch" | "pick up"
//! ```
//!
//! Words are separated by whitespace and compared without regard to ASCII case; class and
//! colour names come from the caller's tables (the same ones [`super::explain::write_goal`]
//! names objects with), a class name may take a plural `s`. Anything else is an
//! [`InstructionError`] naming the word (its index) and what was expected.
//!
//! ```
//! use embex_tasks::nav::goal::Goal;
//! use embex_tasks::nav::instruction::parse;
//! let classes = ["key", "ball", "box"];
//! let colours = ["red", "green", "blue"];
//! let g = parse("Go to the red ball in room 4.", &classes, &colours)?;
//! assert_eq!(g, Goal { class: Some(1), colour: Some(0), room: Some(4) });
//! assert_eq!(parse("find a box", &classes, &colours)?, Goal { class: Some(2), colour: None, room: None });
//! assert!(parse("go to the red chair", &classes, &colours).is_err());
//! # Ok::<(), embex_tasks::nav::instruction::InstructionError>(())
//! ```

use super::goal::Goal;
use core::fmt;

/// Why an instruction does not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct InstructionError {
    /// Index of the offending word (0-based; the word count when the instruction ended early).
    pub word: usize,
    /// What the parser expected there.
    pub expected: Expected,
}

/// What the parser expected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Expected {
    /// An object class (after an optional colour).
    Class,
    /// "room" after "in".
    Room,
    /// A room number (0-255).
    RoomNumber,
    /// "in room N" or the end.
    End,
}

impl fmt::Display for InstructionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.expected {
            Expected::Class => "an object class",
            Expected::Room => "\"room\" after \"in\"",
            Expected::RoomNumber => "a room number (0-255)",
            Expected::End => "\"in room N\" or the end",
        };
        write!(f, "instruction word {}: expected {what}", self.word + 1)
    }
}

impl core::error::Error for InstructionError {}

const VERBS: [&[&str]; 9] = [
    &["go", "to"],
    &["walk", "to"],
    &["move", "to"],
    &["navigate", "to"],
    &["pick", "up"],
    &["find"],
    &["reach"],
    &["get"],
    &["fetch"],
];
const ARTICLES: [&str; 3] = ["the", "a", "an"];

fn eq(a: &str, b: &str) -> bool {
    a.eq_ignore_ascii_case(b)
}

/// The index of `word` in `table`, or of its singular (`balls` for `ball`).
fn lookup(word: &str, table: &[&str], plural: bool) -> Option<usize> {
    table.iter().position(|t| eq(word, t)).or_else(|| {
        let stem = word.strip_suffix('s').or_else(|| word.strip_suffix('S')).filter(|_| plural)?;
        table.iter().position(|t| eq(stem, t))
    })
}

/// Parses one instruction (see the module doc) against the class and colour names.
pub fn parse(text: &str, classes: &[&str], colours: &[&str]) -> Result<Goal, InstructionError> {
    let text = text.trim_end().strip_suffix('.').unwrap_or(text);
    let words = text.split_whitespace().enumerate().peekable();
    let err = |word: usize, expected| InstructionError { word, expected };
    // The verb: every word of one of the verbs, or none.
    let mut rest = words.clone();
    for verb in VERBS {
        let mut probe = words.clone();
        if verb.iter().all(|v| probe.next().is_some_and(|(_, w)| eq(w, v))) {
            rest = probe;
            break;
        }
    }
    let mut words = rest;
    if words.peek().is_some_and(|(_, w)| ARTICLES.iter().any(|a| eq(w, a))) {
        words.next();
    }
    let mut goal = Goal::default();
    let Some((i, mut word)) = words.next() else {
        return Err(err(text.split_whitespace().count(), Expected::Class));
    };
    let mut at = i;
    if let Some(c) = lookup(word, colours, false) {
        goal.colour = u8::try_from(c).ok();
        let Some((j, w)) = words.next() else { return Err(err(i + 1, Expected::Class)) };
        (at, word) = (j, w);
    }
    goal.class = Some(
        lookup(word, classes, true).and_then(|c| u16::try_from(c).ok()).ok_or(err(at, Expected::Class))?,
    );
    match words.next() {
        None => Ok(goal),
        Some((j, w)) if eq(w, "in") => {
            match words.next() {
                Some((_, w)) if eq(w, "room") => {}
                other => return Err(err(other.map_or(j + 1, |(k, _)| k), Expected::Room)),
            }
            let Some((k, n)) = words.next() else { return Err(err(j + 2, Expected::RoomNumber)) };
            goal.room = Some(n.parse::<u8>().map_err(|_| err(k, Expected::RoomNumber))?);
            match words.next() {
                None => Ok(goal),
                Some((l, _)) => Err(err(l, Expected::End)),
            }
        }
        Some((j, _)) => Err(err(j, Expected::End)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLASSES: [&str; 3] = ["key", "ball", "box"];
    const COLOURS: [&str; 2] = ["red", "blue"];

    fn p(s: &str) -> Result<Goal, InstructionError> {
        parse(s, &CLASSES, &COLOURS)
    }

    #[test]
    fn every_verb_article_and_case() {
        let want = Goal { class: Some(0), colour: Some(1), room: None };
        for s in [
            "go to the blue key",
            "PICK UP the Blue Key.",
            "fetch a blue key",
            "blue key",
            "reach  the blue   keys",
        ] {
            assert_eq!(p(s), Ok(want), "{s}");
        }
        assert_eq!(
            p("navigate to the box in room 12"),
            Ok(Goal { class: Some(2), colour: None, room: Some(12) })
        );
    }

    #[test]
    fn errors_name_the_word_and_what_was_expected() {
        let e = |word, expected| Err(InstructionError { word, expected });
        assert_eq!(p(""), e(0, Expected::Class));
        assert_eq!(p("go to the"), e(3, Expected::Class));
        assert_eq!(p("go to the red"), e(4, Expected::Class));
        assert_eq!(p("go to the red chair"), e(4, Expected::Class));
        assert_eq!(p("go to the ball in kitchen"), e(5, Expected::Room));
        assert_eq!(p("go to the ball in"), e(5, Expected::Room));
        assert_eq!(p("go to the ball in room"), e(6, Expected::RoomNumber));
        assert_eq!(p("go to the ball in room 300"), e(6, Expected::RoomNumber));
        assert_eq!(p("go to the ball in room 3 now"), e(7, Expected::End));
        assert_eq!(p("go to the ball quickly"), e(4, Expected::End));
        let mut s: heapless::String<64> = heapless::String::new();
        core::fmt::write(&mut s, format_args!("{}", InstructionError { word: 4, expected: Expected::Class }))
            .unwrap();
        assert_eq!(s.as_str(), "instruction word 5: expected an object class");
    }
}
