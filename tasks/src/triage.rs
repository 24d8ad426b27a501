//! The search-and-rescue triage models' features, classes and sentences, as static data the
//! firmware can print from (the host's `models/triage/explanations.csv` holds the same
//! sentences; a host test keeps the two equal).
//!
//! The models read one row per mission second: the sixteen [`FEATURES`] of the thesis's Table
//! A.7 ("Towards Explainable Embodied AI", chapter 4), with the categorical `area_present_in`
//! one-hot encoded as the thesis did, which gives the [`COLUMNS`] a model is trained on.
//! Explanations are reported per feature: [`group_attributions`] adds the one-hot columns'
//! attributions into `area_present_in` (Shapley values add over a partition of the columns in
//! this sense: the sum is what the columns jointly contribute), and [`feature_values`] gives the
//! area's index as its value. Two labels: which kind of victim the rescuer triages next
//! ([`NEXT_VICTIM`], binary as in the thesis) and what the rescuer was told before the mission
//! ([`KNOWLEDGE`], the thesis's class order). [`write_line`] writes what a person is shown,
//! with either [`Selection`]:
//!
//! ```
//! use embex_tasks::triage::{write_line, Selection, FEATURES, NEXT_VICTIM};
//! let mut phi = [0.0f32; FEATURES.len()];
//! phi[6] = 0.9; // critical victims seen
//! phi[0] = -0.4; // mission time
//! phi[9] = 0.05; // regular victims triaged
//! let mut x = [0.0f32; FEATURES.len()];
//! x[6] = 2.0;
//! x[0] = 95.0;
//! let mut s: heapless::String<400> = heapless::String::new();
//! write_line(&NEXT_VICTIM, 0, 0.71, &phi, &x, Selection::Concise, &mut s)?;
//! assert_eq!(
//!     s.as_str(),
//!     "next victim: critical (p=0.71) because the number of critical victims seen (2) makes it \
//!      likelier; the mission time (95 s) makes it less likely"
//! );
//! s.clear();
//! write_line(&NEXT_VICTIM, 0, 0.71, &phi, &x, Selection::Thesis, &mut s)?;
//! assert!(s.ends_with("the number of regular victims triaged (0) makes it likelier"));
//! # Ok::<(), core::fmt::Error>(())
//! ```

use core::fmt::{self, Write};
use embex_core::explain::sentence::{Sentence, SentenceTable, write_value};
use embex_core::explain::{ExplainError, Method, Record};
use embex_core::shap::Attribution;
use embex_core::trees::{Ensemble, TreeError};

/// Feature names (Table A.7), in the order explanations report them.
pub const FEATURES: [&str; 16] = [
    "mission_timer",
    "pos_x",
    "pos_z",
    "area_present_in",
    "map_coverage",
    "green_seen",
    "yellow_seen",
    "doors_seen",
    "yellow_triaged",
    "green_triaged",
    "doors_opened",
    "green_saved_per_door",
    "yellow_saved_per_door",
    "beep",
    "beep_beep",
    "map_type",
];

/// Index of `area_present_in` in [`FEATURES`], and of its first one-hot column in [`COLUMNS`].
pub const AREA: usize = 3;
/// Area segments of the building (28 rooms `a1`..`d7`, the west corridor, two halls): the
/// one-hot columns of `area_present_in`.
pub const AREAS: usize = 31;

/// The model input columns: [`FEATURES`] with `area_present_in` as one column per area
/// (`area_present_in_<area>`, 1.0 in the rescuer's area, else 0.0) in its place.
pub const COLUMNS: [&str; FEATURES.len() - 1 + AREAS] = [
    "mission_timer",
    "pos_x",
    "pos_z",
    "area_present_in_a1",
    "area_present_in_a2",
    "area_present_in_a3",
    "area_present_in_a4",
    "area_present_in_a5",
    "area_present_in_a6",
    "area_present_in_a7",
    "area_present_in_b1",
    "area_present_in_b2",
    "area_present_in_b3",
    "area_present_in_b4",
    "area_present_in_b5",
    "area_present_in_b6",
    "area_present_in_b7",
    "area_present_in_c1",
    "area_present_in_c2",
    "area_present_in_c3",
    "area_present_in_c4",
    "area_present_in_c5",
    "area_present_in_c6",
    "area_present_in_c7",
    "area_present_in_d1",
    "area_present_in_d2",
    "area_present_in_d3",
    "area_present_in_d4",
    "area_present_in_d5",
    "area_present_in_d6",
    "area_present_in_d7",
    "area_present_in_west",
    "area_present_in_hall1",
    "area_present_in_hall2",
    "map_coverage",
    "green_seen",
    "yellow_seen",
    "doors_seen",
    "yellow_triaged",
    "green_triaged",
    "doors_opened",
    "green_saved_per_door",
    "yellow_saved_per_door",
    "beep",
    "beep_beep",
    "map_type",
];

/// The feature a model column belongs to.
pub const fn feature_of(column: usize) -> usize {
    if column < AREA {
        column
    } else if column < AREA + AREAS {
        AREA
    } else {
        column - AREAS + 1
    }
}

/// Adds column attributions (one per [`COLUMNS`]) into feature attributions (one per
/// [`FEATURES`]); missing columns count as zero, extra ones are ignored.
pub fn group_attributions(columns: &[f32], features: &mut [f32; FEATURES.len()]) {
    features.fill(0.0);
    for (c, v) in columns.iter().enumerate().take(COLUMNS.len()) {
        if let Some(f) = features.get_mut(feature_of(c)) {
            *f += *v;
        }
    }
}

/// The feature values of a model row (one per [`COLUMNS`]): every column's own value, and
/// for `area_present_in` the index of its hot column (`NaN` if none is hot).
pub fn feature_values(columns: &[f32], features: &mut [f32; FEATURES.len()]) {
    features.fill(0.0);
    let mut area = f32::NAN;
    for (c, v) in columns.iter().enumerate().take(COLUMNS.len()) {
        let f = feature_of(c);
        if f == AREA {
            if *v != 0.0 {
                area = (c - AREA) as f32;
            }
        } else if let Some(slot) = features.get_mut(f) {
            *slot = *v;
        }
    }
    if let Some(slot) = features.get_mut(AREA) {
        *slot = area;
    }
}

/// Classes of a triage label, at most.
pub const MAX_CLASSES: usize = 3;

/// Class probabilities (`classes` of them, the rest 0) and the predicted class (ties to the
/// lower class) of a triage model's row; a binary model with one output gives class 1's
/// probability. The same code on the host and the device.
pub fn predict(
    model: &Ensemble<'_>,
    columns: &[f32],
    classes: usize,
) -> Result<([f32; MAX_CLASSES], usize), TreeError> {
    let mut out = [0.0f32; MAX_CLASSES];
    let groups = model.groups();
    let slot =
        out.get_mut(..groups).ok_or(TreeError::OutputLength { expected: groups, found: MAX_CLASSES })?;
    model.predict(columns, slot)?;
    let p = if groups == 1 && classes == 2 { [1.0 - out[0], out[0], 0.0] } else { out };
    let mut class = 0;
    for (c, v) in p.iter().enumerate().take(classes) {
        if *v > p.get(class).copied().unwrap_or(f32::INFINITY) {
            class = c;
        }
    }
    Ok((p, class))
}

/// The record of class `class` from a triage model's TreeSHAP output over [`COLUMNS`]:
/// attributions per [`FEATURES`] ([`group_attributions`]), the class's base value, and the
/// classes' margins as the outputs. A binary model's one margin `m` is class 1's log-odds;
/// class 0's attributions and base are their negation and the outputs are `(-m, m)`. The same
/// code on the host and the device, so their records are equal bit for bit.
pub fn record(step: u32, class: usize, out: &Attribution<'_>) -> Result<Record, ExplainError> {
    let groups = out.base().len();
    let (g, sign) = if groups == 1 { (0, if class == 1 { 1.0 } else { -1.0 }) } else { (class, 1.0) };
    let mut columns = [0.0f32; COLUMNS.len()];
    for (c, v) in columns.iter_mut().zip(out.phi(g)) {
        *c = sign * *v;
    }
    let mut grouped = [0.0f32; FEATURES.len()];
    group_attributions(&columns, &mut grouped);
    let mut outputs = [0.0f32; MAX_CLASSES];
    let n = if groups == 1 {
        let m = out.prediction().first().copied().unwrap_or(0.0);
        outputs[0] = -m;
        outputs[1] = m;
        2
    } else {
        for (o, m) in outputs.iter_mut().zip(out.prediction()) {
            *o = *m;
        }
        groups.min(MAX_CLASSES)
    };
    let base = sign * out.base().get(g).copied().unwrap_or(0.0);
    let action = u16::try_from(class).unwrap_or(u16::MAX);
    Record::new(step, Method::TreeShap, action, outputs.get(..n).unwrap_or(&[]), base, &grouped)
}

/// One sentence pair per feature of [`FEATURES`] ("it" is the explained class).
pub static SENTENCES: [Sentence<'static>; FEATURES.len()] = [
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
        up: "the area the rescuer is in (number {value}) makes it likelier",
        down: "the area the rescuer is in (number {value}) makes it less likely",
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
        up: "the regular victims saved per door opened ({value}) makes it likelier",
        down: "the regular victims saved per door opened ({value}) makes it less likely",
    },
    Sentence {
        up: "the critical victims saved per door opened ({value}) makes it likelier",
        down: "the critical victims saved per door opened ({value}) makes it less likely",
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
        up: "the map type ({value}: 0 easy to 2 hard) makes it likelier",
        down: "the map type ({value}: 0 easy to 2 hard) makes it less likely",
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

/// The kind of the next victim triaged, as the thesis's binary label (class 1, the margin a
/// binary model outputs, is the regular victim; seconds after a mission's last triage have no
/// label).
pub const NEXT_VICTIM: Label =
    Label { name: "next_victim", prompt: "next victim", classes: &["critical", "regular"] };

/// The rescuer's knowledge condition, in the thesis's order (1 TriageSignal, 2 TriageNoSignal,
/// 3 NoTriageNoSignal; here from 0).
pub const KNOWLEDGE: Label = Label {
    name: "knowledge",
    prompt: "knowledge",
    classes: &["TriageSignal", "TriageNoSignal", "NoTriageNoSignal"],
};

/// Which sentences a line says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Selection {
    /// The strongest feature, and up to [`MAX_SENTENCES`] in all whose |attribution| is at
    /// least [`MIN_SHARE`] of the strongest's ([`embex_core::explain::sentence::select`]).
    #[default]
    Concise,
    /// The thesis's: every feature with a sentence entry, ranked by |attribution|
    /// ([`SentenceTable::write_ranked`]).
    Thesis,
}

/// Writes `"<prompt>: <class> (p=<p>) because <sentences>"`: the sentences `selection` picks
/// from `attributions` (one per [`FEATURES`], of the class named, in any space whose sign says
/// towards or away from it), with `values` (one per feature) filled in; `p` is the class
/// probability. Without a non-zero attribution the line ends after the probability.
pub fn write_line<W: Write>(
    label: &Label,
    class: usize,
    p: f32,
    attributions: &[f32],
    values: &[f32],
    selection: Selection,
    out: &mut W,
) -> fmt::Result {
    let name = label.classes.get(class).copied().unwrap_or("?");
    write!(out, "{}: {name} (p=", label.prompt)?;
    write_value((p * 100.0 + 0.5) as i32 as f32 / 100.0, out)?;
    out.write_str(")")?;
    // Said only if a sentence follows, so "because" is never left dangling.
    if attributions.iter().any(|a| *a != 0.0 && !a.is_nan()) {
        out.write_str(" because ")?;
        match selection {
            Selection::Concise => {
                TABLE.write_selected(attributions, values, MAX_SENTENCES, MIN_SHARE, out)?
            }
            Selection::Thesis => TABLE.write_ranked(attributions, values, out)?,
        };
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
            // "; " joins the sentences of a line.
            assert!(!s.up.contains(';') && !s.down.contains(';'), "{}", s.up);
        }
    }

    #[test]
    fn line_without_attributions_stops_after_p() {
        let mut s: heapless::String<64> = heapless::String::new();
        write_line(&KNOWLEDGE, 0, 0.5, &[0.0; 16], &[0.0; 16], Selection::Thesis, &mut s).unwrap();
        assert_eq!(s.as_str(), "knowledge: TriageSignal (p=0.5)");
    }

    #[test]
    fn binary_record_negates_for_class_zero() {
        let mut phi = [0.0f32; COLUMNS.len()];
        phi[0] = 0.5; // mission_timer
        phi[AREA + 2] = 0.25; // area a3
        phi[AREA + 3] = -0.125; // area a4
        let (mut base, mut margin) = ([0.1f32], [0.725f32]);
        let out = Attribution::new(1, COLUMNS.len(), &mut phi, &mut base, &mut margin).unwrap();
        let one = record(7, 1, &out).unwrap();
        let zero = record(7, 0, &out).unwrap();
        assert_eq!(one.outputs.as_slice(), [-0.725, 0.725]);
        assert_eq!(zero.outputs, one.outputs);
        assert_eq!((one.base_value, zero.base_value), (0.1, -0.1));
        assert_eq!((one.attributions[0], one.attributions[AREA]), (0.5, 0.125));
        assert_eq!((zero.attributions[0], zero.attributions[AREA]), (-0.5, -0.125));
        assert_eq!((one.prediction(), zero.prediction()), (0.725, -0.725));
    }

    #[test]
    fn columns_group_into_features() {
        assert_eq!(COLUMNS.len(), 46);
        for (c, name) in COLUMNS.iter().enumerate() {
            let f = FEATURES[feature_of(c)];
            assert!(name.starts_with(f), "column {name} is not of feature {f}");
        }
        let mut row = [0.0f32; COLUMNS.len()];
        let mut phi = [0.0f32; COLUMNS.len()];
        for (c, (x, p)) in row.iter_mut().zip(phi.iter_mut()).enumerate() {
            *x = c as f32 + 0.5;
            *p = 1.0;
        }
        row[AREA..AREA + AREAS].fill(0.0);
        row[AREA + 29] = 1.0; // hall1
        let (mut fp, mut fx) = ([0.0; 16], [0.0; 16]);
        group_attributions(&phi, &mut fp);
        feature_values(&row, &mut fx);
        assert_eq!(fp[AREA], AREAS as f32);
        assert_eq!(fp.iter().sum::<f32>(), COLUMNS.len() as f32);
        assert_eq!(fx[AREA], 29.0);
        assert_eq!((fx[2], fx[4], fx[15]), (2.5, 34.5, 45.5));
    }
}
