//! Attribution: how much each input feature moved each output away from a reference.
//!
//! Every method writes into an [`Attribution`] for all outputs of the model at once, in the
//! model's raw output space (logits, Q-values, margins):
//!
//! - [`deep`]: DeepSHAP (DeepLIFT rescale multipliers averaged over a reference buffer);
//!   `base + sum(phi) == prediction` up to f32 rounding.
//! - [`gradient`]: integrated gradients (Gauss-Legendre), plain gradients, gradient x input.
//! - [`exact`]: interventional Shapley values by enumerating all coalitions (up to
//!   [`exact::MAX_FEATURES`] features), exactly efficient.
//!
//! Buffers are the caller's: `phi` is `outputs x features` row-major, scratch sizes are given by
//! each method's `scratch_len`. Nothing allocates; errors are values.

pub mod deep;
pub mod exact;
pub mod gradient;
mod rescale;
mod shared;

use crate::mlp::MlpError;
use core::fmt;

/// Why an attribution could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ShapError {
    /// The model rejected an input or buffer.
    Model(MlpError),
    /// The reference (background) set is empty.
    EmptyBackground,
    /// The reference values are not a whole number of rows of the model's width.
    BackgroundShape {
        /// The model's inputs.
        features: usize,
        /// Values given.
        found: usize,
    },
    /// A reference value is NaN or infinite.
    NonFiniteBackground {
        /// Row of the reference set.
        row: usize,
        /// Feature index.
        feature: usize,
    },
    /// The cached reference traces do not belong to this model and reference set.
    StaleCache,
    /// More features than exact enumeration supports.
    TooManyFeatures {
        /// The model's inputs.
        features: usize,
        /// The supported maximum.
        max: usize,
    },
    /// An output buffer has the wrong length.
    OutputLength {
        /// Values required.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// A scratch buffer is too small.
    ScratchTooSmall {
        /// Values required.
        needed: usize,
        /// Values given.
        found: usize,
    },
    /// The quadrature step count is 0 or above [`crate::quadrature::MAX_POINTS`].
    InvalidSteps {
        /// Steps asked for.
        steps: usize,
    },
    /// An output index past the model's last output.
    NoSuchOutput {
        /// The index asked for.
        output: usize,
        /// The model's outputs.
        outputs: usize,
    },
}

impl From<MlpError> for ShapError {
    fn from(e: MlpError) -> Self {
        ShapError::Model(e)
    }
}

impl fmt::Display for ShapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ShapError::Model(e) => e.fmt(f),
            ShapError::EmptyBackground => write!(f, "the background (reference) set is empty"),
            ShapError::BackgroundShape { features, found } => {
                write!(f, "background has {found} values, not a whole number of rows of {features} features")
            }
            ShapError::NonFiniteBackground { row, feature } => {
                write!(f, "background row {row}, feature {feature} is NaN or infinite")
            }
            ShapError::StaleCache => {
                write!(f, "reference cache was built for another model or background")
            }
            ShapError::TooManyFeatures { features, max } => write!(
                f,
                "exact Shapley enumerates 2^features coalitions: {features} features, at most {max}"
            ),
            ShapError::OutputLength { expected, found } => {
                write!(f, "attribution buffer has {found} values, expected {expected}")
            }
            ShapError::ScratchTooSmall { needed, found } => {
                write!(f, "scratch buffer has {found} values, needs {needed}")
            }
            ShapError::InvalidSteps { steps } => {
                write!(f, "{steps} quadrature steps: expected 1 to {}", crate::quadrature::MAX_POINTS)
            }
            ShapError::NoSuchOutput { output, outputs } => {
                write!(f, "output {output} asked for, the model has {outputs}")
            }
        }
    }
}

impl core::error::Error for ShapError {}

/// Where a method writes its result for every output of the model.
#[derive(Debug)]
pub struct Attribution<'a> {
    phi: &'a mut [f32],
    base: &'a mut [f32],
    prediction: &'a mut [f32],
    features: usize,
}

impl<'a> Attribution<'a> {
    /// Wraps caller buffers: `phi` of `outputs * features` (row-major by output), `base` and
    /// `prediction` of `outputs`.
    pub fn new(
        outputs: usize,
        features: usize,
        phi: &'a mut [f32],
        base: &'a mut [f32],
        prediction: &'a mut [f32],
    ) -> Result<Self, ShapError> {
        let expected = outputs.saturating_mul(features);
        if phi.len() != expected {
            return Err(ShapError::OutputLength { expected, found: phi.len() });
        }
        for buf in [&*base, &*prediction] {
            if buf.len() != outputs {
                return Err(ShapError::OutputLength { expected: outputs, found: buf.len() });
            }
        }
        Ok(Attribution { phi, base, prediction, features })
    }

    /// Attributions of output `output` (one per feature; empty past the last output).
    pub fn phi(&self, output: usize) -> &[f32] {
        crate::slices::rows(self.phi, self.features).nth(output).unwrap_or(&[])
    }

    /// All attributions, row-major `outputs x features`.
    pub fn phi_all(&self) -> &[f32] {
        self.phi
    }

    /// The base value (expected output under the reference) of every output.
    pub fn base(&self) -> &[f32] {
        self.base
    }

    /// The model's output at the explained input.
    pub fn prediction(&self) -> &[f32] {
        self.prediction
    }

    /// Checks the buffers fit a model of this shape.
    pub(crate) fn check(&self, outputs: usize, features: usize) -> Result<(), ShapError> {
        let expected = outputs.saturating_mul(features);
        if self.features != features || self.phi.len() != expected {
            return Err(ShapError::OutputLength { expected, found: self.phi.len() });
        }
        if self.base.len() != outputs {
            return Err(ShapError::OutputLength { expected: outputs, found: self.base.len() });
        }
        Ok(())
    }

    pub(crate) fn parts(&mut self) -> (&mut [f32], &mut [f32], &mut [f32]) {
        (self.phi, self.base, self.prediction)
    }
}

/// A scratch buffer checked once for its total size, then split into parts.
pub(crate) struct Scratch<'s> {
    rest: &'s mut [f32],
}

impl<'s> Scratch<'s> {
    /// Checks that `buf` holds at least `needed` values.
    pub(crate) fn new(buf: &'s mut [f32], needed: usize) -> Result<Self, ShapError> {
        if buf.len() < needed {
            return Err(ShapError::ScratchTooSmall { needed, found: buf.len() });
        }
        Ok(Scratch { rest: buf })
    }

    /// The next `n` values (callers asked for their total in `new`).
    pub(crate) fn take(&mut self, n: usize) -> &'s mut [f32] {
        let buf = core::mem::take(&mut self.rest);
        debug_assert!(
            n <= buf.len(),
            "taking {n} of the {} values left: `new` was asked for less",
            buf.len()
        );
        let (head, tail) = buf.split_at_mut(n.min(buf.len()));
        self.rest = tail;
        head
    }

    /// Every value not taken yet.
    pub(crate) fn rest(self) -> &'s mut [f32] {
        self.rest
    }
}

/// Checks a reference set: whole rows of `features`, at least one, all finite.
pub(crate) fn check_background(background: &[f32], features: usize) -> Result<usize, ShapError> {
    if features == 0 || !background.len().is_multiple_of(features) {
        return Err(ShapError::BackgroundShape { features, found: background.len() });
    }
    let rows = background.len() / features;
    if rows == 0 {
        return Err(ShapError::EmptyBackground);
    }
    if let Some(i) = background.iter().position(|v| !v.is_finite()) {
        return Err(ShapError::NonFiniteBackground { row: i / features, feature: i % features });
    }
    Ok(rows)
}
