//! Sentences for people, chosen by the largest attributions.
//!
//! A [`SentenceTable`] holds, per feature, one sentence for when the feature pushes the explained
//! output up and one for when it pushes it down (the thesis's `explanations.csv`). Sentences may
//! contain `{value}`, replaced by the feature's value (three decimals at most, see
//! [`write_value`]). [`SentenceTable::write`]
//! writes the sentences of the `k` strongest features, strongest first, joined by `"; "`.
//!
//! The table is `'static` data on the device (no heap); the host builds one from a CSV.
//!
//! ```
//! use embex_core::explain::sentence::{Sentence, SentenceTable};
//! static TABLE: [Sentence; 2] = [
//!     Sentence { up: "the cart is right of centre ({value} m)", down: "the cart is left of centre ({value} m)" },
//!     Sentence { up: "the pole leans right", down: "the pole leans left" },
//! ];
//! let table = SentenceTable::new(&TABLE);
//! let mut s: heapless::String<96> = heapless::String::new();
//! table.write(&[0.1, -0.8], &[0.25, -0.1], 2, &mut s)?;
//! assert_eq!(s.as_str(), "the pole leans left; the cart is right of centre (0.25 m)");
//! s.clear();
//! table.write_because(&[0.1, -0.8], &[0.25, -0.1], &mut s)?;
//! assert_eq!(s.as_str(), "the cart is right of centre (0.25 m); although the pole leans left");
//! # Ok::<(), core::fmt::Error>(())
//! ```

use super::{Contribution, TOP_K, top_k};
use core::fmt::{self, Write};

/// The two sentences of one feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sentence<'a> {
    /// Said when the feature raises the explained output.
    pub up: &'a str,
    /// Said when the feature lowers it.
    pub down: &'a str,
}

impl Sentence<'static> {
    /// A feature without sentences: it is never said, whatever its attribution.
    pub const NONE: Sentence<'static> = Sentence { up: "", down: "" };
}

/// One sentence pair per feature, indexed by feature.
#[derive(Debug, Clone, Copy)]
pub struct SentenceTable<'a> {
    entries: &'a [Sentence<'a>],
}

impl<'a> SentenceTable<'a> {
    /// Wraps a table (entry `i` describes feature `i`).
    pub const fn new(entries: &'a [Sentence<'a>]) -> Self {
        SentenceTable { entries }
    }

    /// The sentence for feature `feature` pushing in the direction of `attribution`
    /// (`None` for a zero or NaN attribution, or a feature without an entry: past the table's
    /// end, or [`Sentence::NONE`]).
    pub fn sentence(&self, feature: usize, attribution: f32) -> Option<&'a str> {
        let e = self.entries.get(feature)?;
        let text = if attribution > 0.0 {
            e.up
        } else if attribution < 0.0 {
            e.down
        } else {
            return None;
        };
        (!text.is_empty()).then_some(text)
    }

    /// Writes the sentence of every feature that has one, ranked by |attribution| (largest
    /// first; equal magnitudes in feature order), joined by `"; "`: the thesis's selection
    /// (chapter 4), which reads every entry of its `explanations.csv` for the explained class.
    /// Zero and NaN attributions say nothing. Returns how many sentences were written.
    ///
    /// No buffer: each pass takes the strongest feature ranked below the last one written, so
    /// the cost is `O(features^2)`, which the few features of a tabular model afford.
    pub fn write_ranked<W: Write>(
        &self,
        attributions: &[f32],
        values: &[f32],
        out: &mut W,
    ) -> Result<usize, fmt::Error> {
        // Rank key: larger magnitude first, then lower index; `last` is the key written last.
        let below = |m: f32, i: usize, last: Option<(f32, usize)>| match last {
            None => true,
            Some((lm, li)) => m < lm || (m == lm && i > li),
        };
        let mut last: Option<(f32, usize)> = None;
        let mut written = 0;
        loop {
            let mut next: Option<(f32, usize)> = None;
            for (i, a) in attributions.iter().enumerate() {
                let m = crate::math::abs(*a);
                if self.sentence(i, *a).is_none() || !below(m, i, last) {
                    continue;
                }
                if next.is_none_or(|(nm, _)| m > nm) {
                    next = Some((m, i));
                }
            }
            let Some((m, i)) = next else { break };
            let Some(text) = attributions.get(i).and_then(|a| self.sentence(i, *a)) else { break };
            if written > 0 {
                out.write_str("; ")?;
            }
            fill(text, values.get(i).copied(), out)?;
            written += 1;
            last = Some((m, i));
        }
        Ok(written)
    }

    /// Writes the sentences of the `k` (at most [`TOP_K`]) features with the largest
    /// |attribution|, strongest first, with `{value}` filled from `values`. Returns how many
    /// sentences were written; a full `out` gives `fmt::Error`.
    pub fn write<W: Write>(
        &self,
        attributions: &[f32],
        values: &[f32],
        k: usize,
        out: &mut W,
    ) -> Result<usize, fmt::Error> {
        let mut top = [Contribution { feature: 0, value: 0.0 }; TOP_K];
        let k = k.min(TOP_K);
        let n = top_k(attributions, crate::slices::proven_mut(&mut top, ..k));
        let mut written = 0;
        for c in top.iter().take(n) {
            let feature = usize::from(c.feature);
            let Some(text) = self.sentence(feature, c.value) else { continue };
            if written > 0 {
                out.write_str("; ")?;
            }
            fill(text, values.get(feature).copied(), out)?;
            written += 1;
        }
        Ok(written)
    }

    /// Writes why the explained output is where it is, for a person: the sentence of the
    /// feature that pushed it up most, then `"; although "` and the sentence of the one that
    /// pushed it down most (each only if there is one). Returns how many sentences were written.
    pub fn write_because<W: Write>(
        &self,
        attributions: &[f32],
        values: &[f32],
        out: &mut W,
    ) -> Result<usize, fmt::Error> {
        let strongest = |sign: f32| {
            attributions.iter().enumerate().filter(|(_, a)| **a * sign > 0.0).fold(
                None,
                |best: Option<(usize, f32)>, (i, a)| match best {
                    Some((_, b)) if crate::math::abs(b) >= crate::math::abs(*a) => best,
                    _ => Some((i, *a)),
                },
            )
        };
        let mut written = 0;
        for (sign, joint) in [(1.0f32, ""), (-1.0, "; although ")] {
            let Some((feature, a)) = strongest(sign) else { continue };
            let Some(text) = self.sentence(feature, a) else { continue };
            out.write_str(if written > 0 { joint } else { "" })?;
            fill(text, values.get(feature).copied(), out)?;
            written += 1;
        }
        Ok(written)
    }
}

/// Picks the features a person is shown for one prediction: the strongest attribution by
/// magnitude always (if any is non-zero), then, strongest first, up to `max - 1` more (`max` at
/// most [`TOP_K`]) whose magnitude is at least `min_share` times the strongest's, so a
/// prediction carried by one feature gets one sentence and a close call up to three. Zero and
/// NaN attributions are never picked. Returns how many were written to `out`.
pub fn select(attributions: &[f32], max: usize, min_share: f32, out: &mut [Contribution; TOP_K]) -> usize {
    let mut top = [Contribution { feature: 0, value: 0.0 }; TOP_K];
    let max = max.min(TOP_K);
    let n = top_k(attributions, crate::slices::proven_mut(&mut top, ..max));
    let strongest = top.first().map_or(0.0, |c| crate::math::abs(c.value));
    let mut picked = 0;
    for c in top.iter().take(n) {
        let m = crate::math::abs(c.value);
        // NaN ranks last in `top_k` and fails `m > 0`, like zero.
        if m.is_nan() || m <= 0.0 || (picked > 0 && m < min_share * strongest) {
            break;
        }
        if let Some(slot) = out.get_mut(picked) {
            *slot = *c;
            picked += 1;
        }
    }
    picked
}

impl SentenceTable<'_> {
    /// Writes the sentences of the features [`select`] picks, strongest first, joined by
    /// `"; "`, with `{value}` filled from `values`. Returns how many were written.
    pub fn write_selected<W: Write>(
        &self,
        attributions: &[f32],
        values: &[f32],
        max: usize,
        min_share: f32,
        out: &mut W,
    ) -> Result<usize, fmt::Error> {
        let mut picked = [Contribution { feature: 0, value: 0.0 }; TOP_K];
        let n = select(attributions, max, min_share, &mut picked);
        let mut written = 0;
        for c in picked.iter().take(n) {
            let feature = usize::from(c.feature);
            let Some(text) = self.sentence(feature, c.value) else { continue };
            if written > 0 {
                out.write_str("; ")?;
            }
            fill(text, values.get(feature).copied(), out)?;
            written += 1;
        }
        Ok(written)
    }
}

/// Writes `v` rounded to three decimals, trailing zeros dropped (`12`, `0.29`, `-0.004`), with
/// integer formatting only (no float formatting code on the device): rounded half away from
/// zero; NaN as `nan`, magnitudes past 2^31/1000 as `inf`.
pub fn write_value<W: Write>(v: f32, out: &mut W) -> fmt::Result {
    if v.is_nan() {
        return out.write_str("nan");
    }
    let scaled = v * 1000.0;
    if crate::math::abs(scaled) >= 2_147_483_000.0 {
        return out.write_str(if v > 0.0 { "inf" } else { "-inf" });
    }
    let r = if scaled >= 0.0 { (scaled + 0.5) as i64 } else { (scaled - 0.5) as i64 };
    let sign = if r < 0 { "-" } else { "" };
    let m = r.unsigned_abs();
    let (int, mut frac, mut digits) = (m / 1000, m % 1000, 3usize);
    while digits > 0 && frac % 10 == 0 {
        frac /= 10;
        digits -= 1;
    }
    match digits {
        0 => write!(out, "{sign}{int}"),
        1 => write!(out, "{sign}{int}.{frac}"),
        2 => write!(out, "{sign}{int}.{frac:02}"),
        _ => write!(out, "{sign}{int}.{frac:03}"),
    }
}

/// Writes `template` with every `{value}` replaced.
fn fill<W: Write>(template: &str, value: Option<f32>, out: &mut W) -> fmt::Result {
    let mut rest = template;
    // A byte scan rather than `str::find`, whose searcher has panicking paths on the device.
    const PLACEHOLDER: &[u8] = b"{value}";
    while let Some(pos) = rest.as_bytes().windows(PLACEHOLDER.len()).position(|w| w == PLACEHOLDER) {
        let Some((before, after)) = rest.split_at_checked(pos) else { break };
        out.write_str(before)?;
        match value {
            Some(v) => write_value(v, out)?,
            None => out.write_str("?")?,
        }
        rest = after.get(PLACEHOLDER.len()..).unwrap_or("");
    }
    out.write_str(rest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_point_values() {
        let cases = [
            (0.25, "0.25"),
            (-0.1, "-0.1"),
            (0.0005, "0.001"),
            (-0.0004, "0"),
            (12.0, "12"),
            (-3.5, "-3.5"),
            (0.29, "0.29"),
            (f32::NAN, "nan"),
            (1e30, "inf"),
        ];
        for (v, want) in cases {
            let mut s: heapless::String<16> = heapless::String::new();
            write_value(v, &mut s).unwrap();
            assert_eq!(s.as_str(), want, "{v}");
        }
    }

    static TABLE: [Sentence<'static>; 4] = [
        Sentence { up: "a up {value}", down: "a down {value}" },
        Sentence { up: "b up", down: "b down" },
        Sentence { up: "c up", down: "c down" },
        Sentence { up: "d up", down: "d down" },
    ];

    #[test]
    fn select_keeps_one_to_three_strong_features() {
        let mut out = [Contribution { feature: 0, value: 0.0 }; TOP_K];
        // One dominant feature: one sentence.
        assert_eq!(select(&[0.05, -1.0, 0.1, 0.0], 3, 0.3, &mut out), 1);
        assert_eq!(out[0].feature, 1);
        // A close call: three.
        assert_eq!(select(&[0.5, -0.6, 0.4, 0.1], 3, 0.3, &mut out), 3);
        assert_eq!([out[0].feature, out[1].feature, out[2].feature], [1, 0, 2]);
        // `max` caps, zeros and NaN are never picked.
        assert_eq!(select(&[0.5, -0.6, 0.4], 2, 0.0, &mut out), 2);
        assert_eq!(select(&[0.0, 0.0], 3, 0.0, &mut out), 0);
        assert_eq!(select(&[f32::NAN, 0.2], 3, 0.0, &mut out), 1);
        assert_eq!(out[0].feature, 1);
        assert_eq!(select(&[0.2, 0.1], 9, 0.0, &mut out), 2);
    }

    #[test]
    fn selected_sentences_follow_the_sign() {
        let t = SentenceTable::new(&TABLE);
        let mut s: heapless::String<64> = heapless::String::new();
        assert_eq!(t.write_selected(&[-0.5, 0.45, 0.01, 0.0], &[2.5, 0.0, 0.0, 0.0], 3, 0.3, &mut s), Ok(2));
        assert_eq!(s.as_str(), "a down 2.5; b up");
        s.clear();
        assert_eq!(t.write_selected(&[0.0; 4], &[0.0; 4], 3, 0.3, &mut s), Ok(0));
        assert_eq!(s.as_str(), "");
    }

    /// The thesis's procedure, written the plain way: keep the features that have a sentence
    /// entry and a non-zero attribution, sort them by |attribution| (descending, ties in
    /// feature order), say each one's sentence for its sign.
    fn thesis_procedure(table: &[Sentence<'static>], a: &[f32], x: &[f32]) -> heapless::String<512> {
        let mut keep: heapless::Vec<(f32, usize), 16> = heapless::Vec::new();
        for (i, v) in a.iter().enumerate() {
            let has_entry = table.get(i).is_some_and(|e| !e.up.is_empty());
            if has_entry && *v != 0.0 && !v.is_nan() {
                keep.push((v.abs(), i)).unwrap();
            }
        }
        keep.sort_unstable_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
        let mut s = heapless::String::new();
        for (k, &(_, i)) in keep.iter().enumerate() {
            if k > 0 {
                s.push_str("; ").unwrap();
            }
            let e = table[i];
            let text = if a[i] > 0.0 { e.up } else { e.down };
            fill(text, Some(x[i]), &mut s).unwrap();
        }
        s
    }

    #[test]
    fn ranked_sentences_follow_the_thesis_procedure() {
        static GAPPY: [Sentence<'static>; 6] = [
            Sentence { up: "a up {value}", down: "a down {value}" },
            Sentence::NONE,
            Sentence { up: "c up", down: "c down" },
            Sentence { up: "d up {value}", down: "d down {value}" },
            Sentence::NONE,
            Sentence { up: "f up", down: "f down" },
        ];
        let t = SentenceTable::new(&GAPPY);
        // Fixed attributions: a small LCG, quantised so that ties, zeros and sign changes occur,
        // with a NaN in some rows; a feature past the table's end (index 6) never speaks.
        let mut state = 0x2545_F491_u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            ((state >> 24) as i32 - 128) / 32
        };
        let mut checked = 0;
        for row in 0..200 {
            let mut a = [0.0f32; 7];
            for v in a.iter_mut() {
                *v = next() as f32 * 0.25;
            }
            if row % 7 == 0 {
                a[row % 6] = f32::NAN;
            }
            let x = [1.5, 2.0, 3.0, -4.25, 5.0, 6.0, 7.0];
            let want = thesis_procedure(&GAPPY, &a, &x);
            let mut got: heapless::String<512> = heapless::String::new();
            let n = t.write_ranked(&a, &x, &mut got).unwrap();
            assert_eq!(got, want, "attributions {a:?}");
            assert_eq!(n, if want.is_empty() { 0 } else { want.split("; ").count() });
            checked += n;
        }
        assert!(checked > 200, "too few sentences to test ranking: {checked}");
        // The worked case: ties in feature order, no entry for b and e, zero for f.
        let mut s: heapless::String<128> = heapless::String::new();
        t.write_ranked(&[-0.5, 9.0, 0.5, 0.75, -3.0, 0.0], &[2.0, 0.0, 0.0, 1.0, 0.0, 0.0], &mut s).unwrap();
        assert_eq!(s.as_str(), "d up 1; a down 2; c up");
    }
}
