//! Explanation records and the sentences shown to people.
//!
//! A [`Record`] is what the device logs for one decision: the step, which method explained it,
//! the action taken, the raw outputs, and for the explained output its base value, every
//! feature's attribution and the top contributions by magnitude. It has fixed capacity
//! ([`MAX_FEATURES`], [`MAX_OUTPUTS`], [`TOP_K`]), so it lives on the stack.
//!
//! With the `serde` feature it serializes with postcard (the firmware's frames and the host's
//! logs carry the same bytes); with `defmt` it formats for defmt logs.
//!
//! ```
//! use embex_core::explain::{Method, Record};
//! let r = Record::new(7, Method::DeepShap, 1, &[0.2, 0.9], 0.1, &[0.5, -0.05, 0.3, 0.05])?;
//! assert_eq!(r.top[0].feature, 0);
//! assert_eq!(r.top[1].feature, 2);
//! assert!((r.prediction() - 0.9).abs() < 1e-6);
//! # Ok::<(), embex_core::explain::ExplainError>(())
//! ```

#[cfg(feature = "serde")]
pub mod frame;
pub mod sentence;

use core::fmt;
use heapless::Vec;

/// Most features a record holds.
pub const MAX_FEATURES: usize = 32;
/// Most outputs a record holds.
pub const MAX_OUTPUTS: usize = 8;
/// Contributions kept in [`Record::top`].
pub const TOP_K: usize = 3;

/// The attribution method behind a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Method {
    /// DeepSHAP over a reference buffer.
    DeepShap,
    /// Exact interventional Shapley values.
    ExactShapley,
    /// Integrated gradients.
    IntegratedGradients,
    /// Plain gradient.
    Gradient,
    /// Gradient times input.
    GradientXInput,
    /// Path-dependent TreeSHAP.
    TreeShap,
    /// Interventional TreeSHAP over a reference buffer.
    InterventionalTreeShap,
}

impl Method {
    /// The name used on the command line and in logs.
    pub fn name(self) -> &'static str {
        match self {
            Method::DeepShap => "deepshap",
            Method::ExactShapley => "exact",
            Method::IntegratedGradients => "ig",
            Method::Gradient => "grad",
            Method::GradientXInput => "gradxinput",
            Method::TreeShap => "treeshap",
            Method::InterventionalTreeShap => "interventional-treeshap",
        }
    }
}

/// One feature's contribution.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Contribution {
    /// Feature index.
    pub feature: u8,
    /// Its attribution.
    pub value: f32,
}

/// Why a record could not be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ExplainError {
    /// More features than [`MAX_FEATURES`].
    TooManyFeatures {
        /// Features given.
        found: usize,
    },
    /// More outputs than [`MAX_OUTPUTS`].
    TooManyOutputs {
        /// Outputs given.
        found: usize,
    },
    /// The action is not one of the outputs.
    ActionOutOfRange {
        /// The action.
        action: u16,
        /// Number of outputs.
        outputs: usize,
    },
}

impl fmt::Display for ExplainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ExplainError::TooManyFeatures { found } => {
                write!(f, "{found} features, a record holds at most {MAX_FEATURES}")
            }
            ExplainError::TooManyOutputs { found } => {
                write!(f, "{found} outputs, a record holds at most {MAX_OUTPUTS}")
            }
            ExplainError::ActionOutOfRange { action, outputs } => {
                write!(f, "action {action} is not one of the {outputs} outputs")
            }
        }
    }
}

impl core::error::Error for ExplainError {}

/// The explanation of one decision.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Record {
    /// Control step (or row) number.
    pub step: u32,
    /// How the attributions were computed.
    pub method: Method,
    /// The action taken: index of the explained output.
    pub action: u16,
    /// Every raw output of the model (logits, Q-values, margins).
    pub outputs: Vec<f32, MAX_OUTPUTS>,
    /// Base value of the explained output.
    pub base_value: f32,
    /// Attribution of every feature to the explained output.
    pub attributions: Vec<f32, MAX_FEATURES>,
    /// The [`TOP_K`] largest attributions by magnitude, largest first.
    pub top: Vec<Contribution, TOP_K>,
}

impl Record {
    /// Builds a record, choosing the top contributions (ties go to the lower feature index).
    pub fn new(
        step: u32,
        method: Method,
        action: u16,
        outputs: &[f32],
        base_value: f32,
        attributions: &[f32],
    ) -> Result<Self, ExplainError> {
        if usize::from(action) >= outputs.len() {
            return Err(ExplainError::ActionOutOfRange { action, outputs: outputs.len() });
        }
        let outputs =
            Vec::from_slice(outputs).map_err(|_| ExplainError::TooManyOutputs { found: outputs.len() })?;
        let attributions_vec = Vec::from_slice(attributions)
            .map_err(|_| ExplainError::TooManyFeatures { found: attributions.len() })?;
        let mut top = [Contribution { feature: 0, value: 0.0 }; TOP_K];
        let n = top_k(attributions, &mut top);
        // `top_k` writes at most `TOP_K`, which `top` holds.
        let top = Vec::from_slice(crate::slices::proven(&top, ..n)).unwrap_or_default();
        Ok(Record { step, method, action, outputs, base_value, attributions: attributions_vec, top })
    }

    /// True when the record is one [`Record::new`] builds: the action names an output and `top`
    /// holds the [`TOP_K`] largest attributions (compared bit for bit, so NaN values count).
    /// A decoder checks this, since a checksum only proves the bytes are those that were sent.
    pub fn is_consistent(&self) -> bool {
        if usize::from(self.action) >= self.outputs.len() {
            return false;
        }
        let mut top = [Contribution { feature: 0, value: 0.0 }; TOP_K];
        let n = top_k(&self.attributions, &mut top);
        n == self.top.len()
            && top
                .iter()
                .zip(&self.top)
                .all(|(a, b)| a.feature == b.feature && a.value.to_bits() == b.value.to_bits())
    }

    /// The explained output's value.
    pub fn prediction(&self) -> f32 {
        self.outputs.get(usize::from(self.action)).copied().unwrap_or(f32::NAN)
    }
}

/// Writes the `out.len()` largest attributions by magnitude into `out`, largest first (ties to
/// the lower index; NaN ranks last). Returns how many were written.
pub fn top_k(attributions: &[f32], out: &mut [Contribution]) -> usize {
    let mut n = 0;
    for (i, &v) in attributions.iter().enumerate().take(usize::from(u8::MAX) + 1) {
        let c = Contribution { feature: i as u8, value: v };
        // Insertion into the sorted prefix: out is tiny (TOP_K).
        let pos = out.iter().take(n).position(|o| ranks_above(&c, o)).unwrap_or(n);
        if pos >= out.len() {
            continue;
        }
        let end = (n + 1).min(out.len());
        // Shift the tail right by one and insert (by hand: `rotate_right` has a panic path).
        let mut i = end;
        while i > pos + 1 {
            i -= 1;
            if let Some(prev) = out.get(i - 1).copied()
                && let Some(slot) = out.get_mut(i)
            {
                *slot = prev;
            }
        }
        if let Some(slot) = out.get_mut(pos) {
            *slot = c;
        }
        n = end;
    }
    n
}

fn ranks_above(a: &Contribution, b: &Contribution) -> bool {
    let (x, y) = (crate::math::abs(a.value), crate::math::abs(b.value));
    match (x.is_nan(), y.is_nan()) {
        (false, true) => true,
        (true, _) => false,
        _ => x > y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_orders_by_magnitude_with_stable_ties() {
        let mut out = [Contribution { feature: 0, value: 0.0 }; 3];
        let n = top_k(&[0.1, -0.5, 0.5, f32::NAN, 0.2], &mut out);
        assert_eq!(n, 3);
        let f: Vec<u8, 3> = out.iter().map(|c| c.feature).collect();
        assert_eq!(f.as_slice(), &[1, 2, 4]);
        let mut two = [Contribution { feature: 0, value: 0.0 }; 3];
        assert_eq!(top_k(&[1.0, 2.0], &mut two), 2);
        assert_eq!(two[0].feature, 1);
    }

    #[test]
    fn record_rejects_bad_shapes() {
        assert_eq!(
            Record::new(0, Method::DeepShap, 2, &[0.0, 1.0], 0.0, &[0.0]),
            Err(ExplainError::ActionOutOfRange { action: 2, outputs: 2 })
        );
        assert_eq!(
            Record::new(0, Method::DeepShap, 0, &[0.0], 0.0, &[0.0; 33]),
            Err(ExplainError::TooManyFeatures { found: 33 })
        );
    }
}
