//! Sentences for people, chosen by the largest attributions.
//!
//! A [`SentenceTable`] holds, per feature, one sentence for when the feature pushes the explained
//! output up and one for when it pushes it down (the seed's `explanations.csv`). Sentences may
//! contain `{value}`, replaced by the feature's value with two decimals. [`SentenceTable::write`]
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
    /// (`None` for a zero attribution or a feature without an entry).
    pub fn sentence(&self, feature: usize, attribution: f32) -> Option<&'a str> {
        let e = self.entries.get(feature)?;
        if attribution > 0.0 {
            Some(e.up)
        } else if attribution < 0.0 {
            Some(e.down)
        } else {
            None
        }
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
        let n = top_k(attributions, top.get_mut(..k).unwrap_or(&mut []));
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
}

/// Writes `v` with two decimals using integer formatting only (no float formatting code on the
/// device): rounded half away from zero; NaN as `nan`, magnitudes past 2^31/100 as `inf`.
pub fn write_fixed2<W: Write>(v: f32, out: &mut W) -> fmt::Result {
    if v.is_nan() {
        return out.write_str("nan");
    }
    let scaled = v * 100.0;
    if crate::math::abs(scaled) >= 2_147_483_000.0 {
        return out.write_str(if v > 0.0 { "inf" } else { "-inf" });
    }
    let r = if scaled >= 0.0 { (scaled + 0.5) as i64 } else { (scaled - 0.5) as i64 };
    let sign = if r < 0 { "-" } else { "" };
    let m = r.unsigned_abs();
    write!(out, "{sign}{}.{:02}", m / 100, m % 100)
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
            Some(v) => write_fixed2(v, out)?,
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
            (-0.1, "-0.10"),
            (0.005, "0.01"),
            (-0.004, "0.00"),
            (12.345, "12.35"),
            (-3.0, "-3.00"),
            (f32::NAN, "nan"),
            (1e30, "inf"),
        ];
        for (v, want) in cases {
            let mut s: heapless::String<16> = heapless::String::new();
            write_fixed2(v, &mut s).unwrap();
            assert_eq!(s.as_str(), want, "{v}");
        }
    }
}
