//! The search-and-rescue triage models' features, classes and sentences, as static data the
//! firmware can print from (the host's `models/triage/explanations.csv` holds the same
//! sentences; a host test keeps the two equal).
//!
//! Two models read the same [`FEATURES`] (the thesis's Table A.7, one row per mission second):
//! which kind of victim the rescuer triages next ([`NEXT_TRIAGE`]) and what the rescuer was told
//! before the mission ([`KNOWLEDGE`]). [`write_line`] writes what a person is shown:
//!
//! ```
//! use embex_core::explain::triage::{write_line, NEXT_TRIAGE};
//! let mut phi = [0.0f32; 15];
//! phi[6] = 0.9; // critical victims seen
//! phi[0] = -0.4; // mission time
//! let mut x = [0.0f32; 15];
//! x[6] = 2.0;
//! x[0] = 95.0;
//! let mut s: heapless::String<200> = heapless::String::new();
//! write_line(&NEXT_TRIAGE, 1, 0.71, &phi, &x, &mut s)?;
//! assert_eq!(
//!     s.as_str(),
//!     "next victim: critical (p=0.71) because the number of critical victims seen (2) make it likelier; \
//!      the mission time (95 s) makes it less likely"
//!         .replace("make it likelier", "makes it likelier")
//! );
//! # Ok::<(), core::fmt::Error>(())
//! ```

use super::sentence::{Sentence, SentenceTable, write_value};
use core::fmt::{self, Write};

/// Feature names, in model input order.
pub const FEATURES: [&str; 15] = [
    "mission_timer",
    "pos_x",
    "pos_z",
    "area",
    "map_coverage",
    "green_seen",
    "yellow_seen",
    "doors_seen",
    "yellow_triaged",
    "green_triaged",
    "doors_opened",
    "saved_per_door",
    "beep",
    "beep_beep",
    "map_type",
];

/// One sentence pair per feature of [`FEATURES`] ("it" is the predicted class).
pub static SENTENCES: [Sentence<'static>; 15] = [
    Sentence {
        up: "the mission time ({value} s) makes it likelier",
        down: "the mission time ({value} s) makes it less likely",
    },
    Sentence {
        up: "the rescuer's position x ({value} m) makes it likelier",
        down: "the rescuer's position x ({value} m) makes it less likely",
    },
    Sentence {
        up: "the rescuer's position z ({value} m) makes it likelier",
        down: "the rescuer's position z ({value} m) makes it less likely",
    },
    Sentence {
        up: "the area the rescuer is in ({value}) makes it likelier",
        down: "the area the rescuer is in ({value}) makes it less likely",
    },
    Sentence {
        up: "the share of the building seen ({value}) makes it likelier",
        down: "the share of the building seen ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of regular victims seen ({value}) makes it likelier",
        down: "the number of regular victims seen ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of critical victims seen ({value}) makes it likelier",
        down: "the number of critical victims seen ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of doors seen ({value}) makes it likelier",
        down: "the number of doors seen ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of critical victims triaged ({value}) makes it likelier",
        down: "the number of critical victims triaged ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of regular victims triaged ({value}) makes it likelier",
        down: "the number of regular victims triaged ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of doors opened ({value}) makes it likelier",
        down: "the number of doors opened ({value}) makes it less likely",
    },
    Sentence {
        up: "the victims saved per door opened ({value}) makes it likelier",
        down: "the victims saved per door opened ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of Beeps heard ({value}) makes it likelier",
        down: "the number of Beeps heard ({value}) makes it less likely",
    },
    Sentence {
        up: "the number of Beep Beeps heard ({value}) makes it likelier",
        down: "the number of Beep Beeps heard ({value}) makes it less likely",
    },
    Sentence {
        up: "the map type ({value}; 0 easy to 2 hard) makes it likelier",
        down: "the map type ({value}; 0 easy to 2 hard) makes it less likely",
    },
];

/// The sentence table over [`SENTENCES`].
pub const TABLE: SentenceTable<'static> = SentenceTable::new(&SENTENCES);

/// Sentences shown per prediction, at most.
pub const MAX_SENTENCES: usize = 3;
/// A further sentence is shown when its attribution is at least this share of the strongest.
pub const MIN_SHARE: f32 = 0.3;

/// A predicted label: how to name it and its classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Label {
    /// Name in data files and logs.
    pub name: &'static str,
    /// What a person reads before the class.
    pub prompt: &'static str,
    /// Class names, by class index.
    pub classes: &'static [&'static str],
}

/// The kind of the next victim triaged (`none`: no further triage this mission).
pub const NEXT_TRIAGE: Label =
    Label { name: "next_triage", prompt: "next victim", classes: &["regular", "critical", "none"] };

/// The rescuer's knowledge condition.
pub const KNOWLEDGE: Label = Label {
    name: "knowledge",
    prompt: "knowledge",
    classes: &["NoTriageNoSignal", "TriageNoSignal", "TriageSignal"],
};

/// Writes `"<prompt>: <class> (p=<p>) because <sentences>"`: the sentences of the features
/// [`super::sentence::select`] picks from `attributions` (of the predicted class, margin
/// space), with `values` filled in; `p` is the class probability. Without a non-zero
/// attribution the line ends after the probability.
pub fn write_line<W: Write>(
    label: &Label,
    class: usize,
    p: f32,
    attributions: &[f32],
    values: &[f32],
    out: &mut W,
) -> fmt::Result {
    let name = label.classes.get(class).copied().unwrap_or("?");
    write!(out, "{}: {name} (p=", label.prompt)?;
    write_value((p * 100.0 + 0.5) as i32 as f32 / 100.0, out)?;
    out.write_str(")")?;
    // Said only if a sentence follows, so "because" is never left dangling.
    if attributions.iter().any(|a| *a != 0.0 && !a.is_nan()) {
        out.write_str(" because ")?;
        TABLE.write_selected(attributions, values, MAX_SENTENCES, MIN_SHARE, out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sentence_names_its_value_and_direction() {
        for s in &SENTENCES {
            assert!(s.up.contains("{value}") && s.down.contains("{value}"));
            assert!(s.up.ends_with("likelier") && s.down.ends_with("less likely"));
        }
    }

    #[test]
    fn line_without_attributions_stops_after_p() {
        let mut s: heapless::String<64> = heapless::String::new();
        write_line(&KNOWLEDGE, 2, 0.5, &[0.0; 15], &[0.0; 15], &mut s).unwrap();
        assert_eq!(s.as_str(), "knowledge: TriageSignal (p=0.5)");
    }
}
