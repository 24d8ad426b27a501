//! Fixed-size dense networks (multi-layer perceptrons) with no heap.
//!
//! A network is a chain of 1 to [`MAX_LAYERS`] dense layers (so up to 4 hidden layers and an
//! output layer), each `z = W x + b`, `a = act(z)`, with `W` stored row-major (`outputs x inputs`,
//! PyTorch's `nn.Linear.weight` layout). All values are f32.
//!
//! Weights are borrowed, never owned, so they can live in flash (a `static` [`Dense`]) or in a
//! buffer read at run time (the host's model importers). Both paths build the same [`Mlp`] view
//! and run the same code: the firmware fixes sizes with const generics ([`Dense`]), the host
//! learns them from the model file.
//!
//! ```
//! use embex_core::mlp::{Activation, Dense, Mlp};
//! static HIDDEN: Dense<2, 3> = Dense::new([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [0.0, 0.0, -1.0]);
//! static OUTPUT: Dense<3, 1> = Dense::new([[1.0, 1.0, 1.0]], [0.5]);
//! let net = Mlp::new(&[HIDDEN.layer(Activation::Relu)?, OUTPUT.layer(Activation::Identity)?])?;
//! let mut out = [0.0f32; 1];
//! let mut scratch = [0.0f32; 16];
//! net.forward(&[2.0, -1.0], &mut out, &mut scratch)?;
//! assert_eq!(out, [2.5]); // relu(2) + relu(-1) + relu(0) + 0.5
//! # Ok::<(), embex_core::mlp::MlpError>(())
//! ```

use crate::isa::Isa;
use crate::slices::{proven, proven_mut};
use core::fmt;

mod panel;

use panel::{LEAN, Scale, Tiling, UNIT_CHUNK};

/// Most layers a network may have (4 hidden layers and the output layer).
pub const MAX_LAYERS: usize = 5;

/// An elementwise activation function.
///
/// The parameterized ones carry PyTorch's parameters (`nn.LeakyReLU(negative_slope)`,
/// `nn.ELU(alpha)`, `nn.Softplus(beta, threshold)`); they are checked finite (and `beta`
/// positive) when a [`Layer`] is built. Each is computed as PyTorch defines it, in f32 through
/// [`crate::math`], so the host and the device give the same bits.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Activation {
    /// `a = z` (output layers of policies and Q-networks).
    Identity,
    /// `a = max(z, 0)`; its derivative at 0 is taken as 0, as PyTorch does.
    Relu,
    /// `a = tanh(z)` (stable-baselines3's PPO default).
    Tanh,
    /// `a = 1 / (1 + e^-z)`.
    Sigmoid,
    /// `a = clamp(z, -1, 1)` (PyTorch's `nn.Hardtanh`); its derivative is 1 strictly inside
    /// (-1, 1) and 0 elsewhere, as PyTorch takes it. It clips a folded-in observation
    /// normalization (stable-baselines3's `VecNormalize` with `clip_obs`).
    HardTanh,
    #[cfg(feature = "more-activations")]
    /// `a = z` for `z > 0`, else `slope * z` (`nn.LeakyReLU`, default slope 0.01); the
    /// derivative at 0 is `slope`, as PyTorch takes it.
    LeakyRelu {
        /// The negative slope.
        slope: f32,
    },
    #[cfg(feature = "more-activations")]
    /// `a = z` for `z > 0`, else `alpha * (e^z - 1)` (`nn.ELU`, default alpha 1).
    Elu {
        /// The negative saturation value.
        alpha: f32,
    },
    #[cfg(feature = "more-activations")]
    /// `a = SCALE * elu(z, ALPHA)` with PyTorch's constants (`nn.SELU`).
    Selu,
    #[cfg(feature = "more-activations")]
    /// `a = z * sigmoid(z)` (`nn.SiLU`, also called swish).
    Silu,
    #[cfg(feature = "more-activations")]
    /// `a = z * Phi(z) = 0.5 z (1 + erf(z / sqrt 2))` (`nn.GELU()`, the exact form).
    Gelu,
    #[cfg(feature = "more-activations")]
    /// `a = 0.5 z (1 + tanh(sqrt(2 / pi) (z + 0.044715 z^3)))` (`nn.GELU(approximate="tanh")`).
    GeluTanh,
    #[cfg(feature = "more-activations")]
    /// `a = ln(1 + e^(beta z)) / beta`, or `z` where `beta z > threshold` (`nn.Softplus`,
    /// defaults 1 and 20).
    Softplus {
        /// The sharpness (positive).
        beta: f32,
        /// Above `beta * z` of this the function is taken as linear.
        threshold: f32,
    },
}

#[cfg(feature = "more-activations")]
/// `nn.SELU`'s scale (PyTorch's constant, rounded to f32).
pub const SELU_SCALE: f32 = 1.050_701;
#[cfg(feature = "more-activations")]
/// `nn.SELU`'s alpha (PyTorch's constant, rounded to f32).
pub const SELU_ALPHA: f32 = 1.673_263_2;
#[cfg(feature = "more-activations")]
/// `sqrt(2 / pi)`, GELU's tanh form.
const GELU_TANH_SCALE: f32 = 0.797_884_6;
#[cfg(feature = "more-activations")]
/// `1 / sqrt(2 pi)`, the standard normal density's factor.
const INV_SQRT_2PI: f32 = 0.398_942_3;

/// The spellings [`Activation::parse`] accepts, lower case without `_` or `-`, and what each
/// names before its parameters (PyTorch's class names included: `LeakyReLU`, `SiLU`, ...).
const NAMES: [(&str, Activation); 6] = [
    ("identity", Activation::Identity),
    ("linear", Activation::Identity),
    ("relu", Activation::Relu),
    ("tanh", Activation::Tanh),
    ("sigmoid", Activation::Sigmoid),
    ("hardtanh", Activation::HardTanh),
];
/// The spellings of the activations of the `more-activations` feature.
#[cfg(feature = "more-activations")]
const MORE_NAMES: [(&str, Activation); 8] = [
    ("leakyrelu", Activation::LeakyRelu { slope: 0.01 }),
    ("elu", Activation::Elu { alpha: 1.0 }),
    ("selu", Activation::Selu),
    ("silu", Activation::Silu),
    ("swish", Activation::Silu),
    ("gelu", Activation::Gelu),
    ("gelutanh", Activation::GeluTanh),
    ("softplus", Activation::Softplus { beta: 1.0, threshold: 20.0 }),
];

impl Activation {
    /// What [`Activation::from_name`] reads, for messages.
    pub const SPELLINGS: &'static str = "identity, relu, tanh, sigmoid, hardtanh, leaky_relu(slope), elu(alpha), \
        selu, silu, gelu, gelu_tanh, softplus(beta, threshold)";

    /// Applies the activation to a pre-activation value.
    #[inline]
    pub fn apply(self, z: f32) -> f32 {
        use crate::math;
        match self {
            Activation::Identity => z,
            Activation::Relu => {
                if z > 0.0 {
                    z
                } else {
                    0.0
                }
            }
            Activation::Tanh => math::tanh(z),
            Activation::Sigmoid => math::sigmoid(z),
            // NaN stays NaN (a fault the control loop reports), as in PyTorch.
            Activation::HardTanh => z.clamp(-1.0, 1.0),
            #[cfg(feature = "more-activations")]
            Activation::LeakyRelu { slope } => {
                if z > 0.0 {
                    z
                } else {
                    z * slope
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Elu { alpha } => {
                if z > 0.0 {
                    z
                } else {
                    alpha * math::expm1(z)
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Selu => {
                if z > 0.0 {
                    SELU_SCALE * z
                } else {
                    SELU_SCALE * (SELU_ALPHA * math::expm1(z))
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Silu => z * math::sigmoid(z),
            #[cfg(feature = "more-activations")]
            Activation::Gelu => 0.5 * z * (1.0 + math::erf(z * core::f32::consts::FRAC_1_SQRT_2)),
            #[cfg(feature = "more-activations")]
            Activation::GeluTanh => {
                let inner = GELU_TANH_SCALE * (z + 0.044_715 * z * z * z);
                0.5 * z * (1.0 + math::tanh(inner))
            }
            #[cfg(feature = "more-activations")]
            Activation::Softplus { beta, threshold } => {
                let bz = z * beta;
                if bz > threshold { z } else { math::log1p(math::exp(bz)) / beta }
            }
        }
    }

    /// Applies the activation to every value of `v` in place (one dispatch for the slice).
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn apply_all(self, v: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => v.iter_mut().for_each(|x| *x = Activation::Relu.apply(*x)),
            Activation::Tanh => {
                // Eight at a time: a fixed trip count unrolls (tanh is the exact Shapley
                // values' second cost after the products).
                let (blocks, rest) = v.as_chunks_mut::<8>();
                for b in blocks {
                    for x in b {
                        *x = crate::math::tanh(*x);
                    }
                }
                rest.iter_mut().for_each(|x| *x = crate::math::tanh(*x));
            }
            Activation::Sigmoid => v.iter_mut().for_each(|x| *x = crate::math::sigmoid(*x)),
            Activation::HardTanh => v.iter_mut().for_each(|x| *x = Activation::HardTanh.apply(*x)),
            #[cfg(feature = "more-activations")]
            other => v.iter_mut().for_each(|x| *x = other.apply(*x)),
        }
    }

    /// The derivative at `z`, given `a = apply(z)` (so tanh and sigmoid need no second call).
    #[inline]
    pub fn derivative(self, z: f32, a: f32) -> f32 {
        #[cfg(feature = "more-activations")]
        use crate::math;
        match self {
            Activation::Identity => 1.0,
            Activation::Relu => {
                if z > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Tanh => 1.0 - a * a,
            Activation::Sigmoid => a * (1.0 - a),
            Activation::HardTanh => hardtanh_slope(z),
            #[cfg(feature = "more-activations")]
            Activation::LeakyRelu { slope } => {
                if z > 0.0 {
                    1.0
                } else {
                    slope
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Elu { alpha } => {
                if z > 0.0 {
                    1.0
                } else {
                    alpha * math::exp(z)
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Selu => {
                if z > 0.0 {
                    SELU_SCALE
                } else {
                    SELU_SCALE * (SELU_ALPHA * math::exp(z))
                }
            }
            #[cfg(feature = "more-activations")]
            Activation::Silu => {
                let s = math::sigmoid(z);
                s * (1.0 + z * (1.0 - s))
            }
            #[cfg(feature = "more-activations")]
            Activation::Gelu => {
                let cdf = 0.5 * (1.0 + math::erf(z * core::f32::consts::FRAC_1_SQRT_2));
                cdf + z * (INV_SQRT_2PI * math::exp(-0.5 * z * z))
            }
            #[cfg(feature = "more-activations")]
            Activation::GeluTanh => {
                let z2 = z * z;
                let t = math::tanh(GELU_TANH_SCALE * (z + 0.044_715 * z2 * z));
                0.5 * (1.0 + t) + 0.5 * z * (1.0 - t * t) * (GELU_TANH_SCALE * (1.0 + 3.0 * 0.044_715 * z2))
            }
            #[cfg(feature = "more-activations")]
            Activation::Softplus { beta, threshold } => {
                if z * beta > threshold {
                    1.0
                } else {
                    math::sigmoid(z * beta)
                }
            }
        }
    }

    /// The family's name in model metadata and on the command line (`identity`, `relu`,
    /// `leaky_relu`, ...), without parameters: `Display` writes the full spelling.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
            Activation::Sigmoid => "sigmoid",
            Activation::HardTanh => "hardtanh",
            #[cfg(feature = "more-activations")]
            Activation::LeakyRelu { .. } => "leaky_relu",
            #[cfg(feature = "more-activations")]
            Activation::Elu { .. } => "elu",
            #[cfg(feature = "more-activations")]
            Activation::Selu => "selu",
            #[cfg(feature = "more-activations")]
            Activation::Silu => "silu",
            #[cfg(feature = "more-activations")]
            Activation::Gelu => "gelu",
            #[cfg(feature = "more-activations")]
            Activation::GeluTanh => "gelu_tanh",
            #[cfg(feature = "more-activations")]
            Activation::Softplus { .. } => "softplus",
        }
    }

    /// Parses a spelling as `Display` writes it (`tanh`, `leaky_relu(0.2)`, `elu(0.5)`,
    /// `softplus(2, 20)`) or as PyTorch names the module (`LeakyReLU`, `SiLU`, `GELU`):
    /// ASCII case, `_` and `-` are ignored, a missing parameter takes PyTorch's default, and
    /// `gelu(tanh)` is [`Activation::GeluTanh`]. Parameters must be finite (`beta` positive).
    pub fn from_name(spec: &str) -> Option<Self> {
        let spec = spec.trim();
        let (head, args) = match spec.split_once('(') {
            Some((h, rest)) => (h, Some(rest.strip_suffix(')')?)),
            None => (spec, None),
        };
        // Lower case without separators, in a fixed buffer (no allocation in the core).
        let mut key = [0u8; 16];
        let mut n = 0;
        for b in head.trim().bytes().filter(|b| !matches!(b, b'_' | b'-')) {
            *key.get_mut(n)? = b.to_ascii_lowercase();
            n += 1;
        }
        let key = core::str::from_utf8(key.get(..n)?).ok()?;
        #[cfg(feature = "more-activations")]
        let names = NAMES.iter().chain(&MORE_NAMES);
        #[cfg(not(feature = "more-activations"))]
        let names = NAMES.iter();
        let base = names.into_iter().find(|(k, _)| *k == key)?.1;
        match args {
            None => Some(base),
            Some(args) if args.trim().is_empty() => Some(base),
            Some(args) => base.with_parameters(args),
        }
    }

    /// `self` (a family with PyTorch's defaults) with the parameters `args` (`0.2`, `2, 20`,
    /// `tanh`) read as [`Activation::from_name`] does.
    #[cfg(feature = "more-activations")]
    fn with_parameters(self, args: &str) -> Option<Self> {
        let mut it = args.split(',').map(str::trim);
        let mut num = || -> Option<Option<f32>> {
            match it.next() {
                None => Some(None),
                Some(s) => s.parse::<f32>().ok().filter(|v| v.is_finite()).map(Some),
            }
        };
        let parsed = match self {
            Activation::LeakyRelu { slope } => Activation::LeakyRelu { slope: num()?.unwrap_or(slope) },
            Activation::Elu { alpha } => Activation::Elu { alpha: num()?.unwrap_or(alpha) },
            Activation::Softplus { beta, threshold } => {
                let beta = num()?.unwrap_or(beta);
                Activation::Softplus { beta, threshold: num()?.unwrap_or(threshold) }
            }
            Activation::Gelu => match args.trim() {
                a if a.eq_ignore_ascii_case("tanh") => return Some(Activation::GeluTanh),
                a if a.eq_ignore_ascii_case("none") => return Some(Activation::Gelu),
                _ => return None,
            },
            _ => return None,
        };
        (it.next().is_none() && parsed.parameters_valid()).then_some(parsed)
    }

    /// Without the `more-activations` feature no family takes parameters.
    #[cfg(not(feature = "more-activations"))]
    fn with_parameters(self, _args: &str) -> Option<Self> {
        None
    }

    /// Whether the parameters are usable: finite, and `beta` positive for softplus.
    pub fn parameters_valid(self) -> bool {
        match self {
            #[cfg(feature = "more-activations")]
            Activation::LeakyRelu { slope } => slope.is_finite(),
            #[cfg(feature = "more-activations")]
            Activation::Elu { alpha } => alpha.is_finite(),
            #[cfg(feature = "more-activations")]
            Activation::Softplus { beta, threshold } => {
                beta.is_finite() && beta > 0.0 && threshold.is_finite()
            }
            _ => true,
        }
    }

    /// Whether the function is piecewise linear with a slope of 0 somewhere (ReLU, HardTanh),
    /// so that DeepSHAP's multipliers are often exactly zero.
    pub(crate) fn has_dead_zone(self) -> bool {
        matches!(self, Activation::Relu | Activation::HardTanh)
    }
}

impl fmt::Display for Activation {
    /// The spelling [`Activation::from_name`] reads back to the same value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            #[cfg(feature = "more-activations")]
            Activation::LeakyRelu { slope } => write!(f, "leaky_relu({slope})"),
            #[cfg(feature = "more-activations")]
            Activation::Elu { alpha } => write!(f, "elu({alpha})"),
            #[cfg(feature = "more-activations")]
            Activation::Softplus { beta, threshold } => write!(f, "softplus({beta}, {threshold})"),
            other => f.write_str(other.name()),
        }
    }
}

/// The derivative of [`Activation::HardTanh`] at `z`: 1 strictly inside (-1, 1), else 0.
#[inline]
pub(crate) fn hardtanh_slope(z: f32) -> f32 {
    if z > -1.0 && z < 1.0 { 1.0 } else { 0.0 }
}

/// Why a network could not be built or run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MlpError {
    /// The network has no layers.
    NoLayers,
    /// The network has more than [`MAX_LAYERS`] layers.
    TooManyLayers {
        /// How many were given.
        count: usize,
    },
    /// A layer has zero inputs or zero outputs.
    EmptyLayer {
        /// Index of the layer.
        layer: usize,
    },
    /// A weight matrix does not have `inputs * outputs` entries.
    WeightLength {
        /// Index of the layer.
        layer: usize,
        /// `inputs * outputs`.
        expected: usize,
        /// Entries given.
        found: usize,
    },
    /// A bias vector does not have `outputs` entries.
    BiasLength {
        /// Index of the layer.
        layer: usize,
        /// The layer's outputs.
        expected: usize,
        /// Entries given.
        found: usize,
    },
    /// A layer's inputs differ from the previous layer's outputs.
    LayerMismatch {
        /// Index of the layer.
        layer: usize,
        /// The previous layer's outputs.
        expected: usize,
        /// This layer's inputs.
        found: usize,
    },
    /// A weight or bias is NaN or infinite.
    NonFiniteParameter {
        /// Index of the layer.
        layer: usize,
    },
    /// An input vector has the wrong length.
    InputLength {
        /// The network's inputs.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// An input value is NaN or infinite.
    NonFiniteInput {
        /// Index of the offending feature.
        feature: usize,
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
}

impl fmt::Display for MlpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            MlpError::NoLayers => write!(f, "network has no layers"),
            MlpError::TooManyLayers { count } => {
                write!(f, "network has {count} layers, at most {MAX_LAYERS} are supported")
            }
            MlpError::EmptyLayer { layer } => write!(f, "layer {layer} has no inputs or outputs"),
            MlpError::WeightLength { layer, expected, found } => {
                write!(f, "layer {layer}: weight has {found} values, expected {expected}")
            }
            MlpError::BiasLength { layer, expected, found } => {
                write!(f, "layer {layer}: bias has {found} values, expected {expected}")
            }
            MlpError::LayerMismatch { layer, expected, found } => {
                write!(f, "layer {layer} takes {found} inputs but the previous layer has {expected} outputs")
            }
            MlpError::NonFiniteParameter { layer } => {
                write!(f, "layer {layer} has a NaN or infinite weight, bias or activation parameter")
            }
            MlpError::InputLength { expected, found } => {
                write!(f, "input has {found} values, the network takes {expected}")
            }
            MlpError::NonFiniteInput { feature } => {
                write!(f, "input feature {feature} is NaN or infinite")
            }
            MlpError::OutputLength { expected, found } => {
                write!(f, "output buffer has {found} values, expected {expected}")
            }
            MlpError::ScratchTooSmall { needed, found } => {
                write!(f, "scratch buffer has {found} values, needs {needed}")
            }
        }
    }
}

impl core::error::Error for MlpError {}

/// One validated dense layer borrowing its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer<'a> {
    inputs: usize,
    outputs: usize,
    weights: &'a [f32],
    bias: &'a [f32],
    activation: Activation,
}

impl<'a> Layer<'a> {
    /// Filler for unused slots of an [`Mlp`].
    const EMPTY: Layer<'static> =
        Layer { inputs: 0, outputs: 0, weights: &[], bias: &[], activation: Activation::Identity };

    /// Checks and wraps a layer: `weights` row-major `outputs x inputs`, `bias` of `outputs`,
    /// every value finite.
    pub fn new(
        inputs: usize,
        outputs: usize,
        weights: &'a [f32],
        bias: &'a [f32],
        activation: Activation,
    ) -> Result<Self, MlpError> {
        Self::checked(0, inputs, outputs, weights, bias, activation)
    }

    fn checked(
        layer: usize,
        inputs: usize,
        outputs: usize,
        weights: &'a [f32],
        bias: &'a [f32],
        activation: Activation,
    ) -> Result<Self, MlpError> {
        if inputs == 0 || outputs == 0 {
            return Err(MlpError::EmptyLayer { layer });
        }
        let expected = inputs.checked_mul(outputs).ok_or(MlpError::EmptyLayer { layer })?;
        if weights.len() != expected {
            return Err(MlpError::WeightLength { layer, expected, found: weights.len() });
        }
        if bias.len() != outputs {
            return Err(MlpError::BiasLength { layer, expected: outputs, found: bias.len() });
        }
        if !weights.iter().chain(bias).all(|v| v.is_finite()) || !activation.parameters_valid() {
            return Err(MlpError::NonFiniteParameter { layer });
        }
        Ok(Layer { inputs, outputs, weights, bias, activation })
    }

    /// Number of inputs.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn inputs(&self) -> usize {
        self.inputs
    }
    /// Number of outputs (units).
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn outputs(&self) -> usize {
        self.outputs
    }
    /// Row-major `outputs x inputs` weights.
    pub fn weights(&self) -> &'a [f32] {
        self.weights
    }
    /// Bias, one per output.
    pub fn bias(&self) -> &'a [f32] {
        self.bias
    }
    /// The activation after the affine map.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// `z = W x + b`. `x` and `z` have the layer's sizes (checked by the callers in this crate).
    ///
    /// Each dot product runs in [`LANES`] interleaved partial sums, added pairwise at the end:
    /// a fixed order (so every target computes the same bits) that the compiler can keep in
    /// SIMD registers on the host and in FPU registers on a Cortex-M4F.
    #[cfg_attr(not(feature = "levels"), inline)]
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn affine(&self, x: &[f32], z: &mut [f32]) {
        for ((zu, row), b) in z.iter_mut().zip(crate::slices::rows(self.weights, self.inputs)).zip(self.bias)
        {
            *zu = b + dot(row, x);
        }
    }

    /// [`Layer::affine_block`] followed by the layer's activation, in a pass of its own (applied
    /// to the sums in registers, the activation's constants would push the sums out of them).
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn forward_block(&self, inputs: &[[f32; BLOCK]], outputs: &mut [[f32; BLOCK]]) {
        self.affine_block(inputs, outputs);
        // The callers' blocks hold `max_width * BLOCK` values.
        self.activation.apply_all(proven_mut(outputs.as_flattened_mut(), ..self.outputs * BLOCK));
    }

    /// `z = W a + b` for [`BLOCK`] points at once, unit-major (`inputs[k][p]`, `outputs[u][p]`);
    /// no activation. Every output of every point is `b + w_0 a_0 + w_1 a_1 + ...` summed in
    /// input order (one weight read serves the block's points, independent lanes), so the result
    /// does not depend on the target; it differs from [`Layer::affine`]'s lane-split dot products
    /// in the last bits only. Two units at a time: 16 sums, 8 inputs and 2 weights fill 26 of the
    /// Cortex-M4F's 32 single-precision registers.
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn affine_block(&self, inputs: &[[f32; BLOCK]], outputs: &mut [[f32; BLOCK]]) {
        let n = self.inputs;
        // The callers' blocks hold the network's widest layer.
        debug_assert!(inputs.len() >= n, "a block of {} inputs for {n}", inputs.len());
        let inputs = inputs.get(..n).unwrap_or(inputs);
        let outputs = proven_mut(outputs, ..self.outputs);
        let (bias2, bias1) = self.bias.as_chunks::<2>();
        let pairs = self.weights.chunks_exact((2 * n).max(1)).zip(bias2);
        let (o2, o1) = outputs.as_chunks_mut::<2>();
        for ([o0, o1], (w, &[b0, b1])) in o2.iter_mut().zip(pairs) {
            let Some((w0, w1)) = w.split_at_checked(n) else { continue };
            let (mut acc0, mut acc1) = ([b0; BLOCK], [b1; BLOCK]);
            for ((a0, a1), v) in w0.iter().zip(w1).zip(inputs) {
                for ((s0, s1), vp) in acc0.iter_mut().zip(acc1.iter_mut()).zip(v) {
                    *s0 += a0 * vp;
                    *s1 += a1 * vp;
                }
            }
            (*o0, *o1) = (acc0, acc1);
        }
        let last = self.weights.chunks_exact((2 * n).max(1)).remainder().get(..n);
        if let (Some(o), Some(row), Some(bias)) = (o1.first_mut(), last, bias1.first()) {
            let mut acc = [*bias; BLOCK];
            for (w, col) in row.iter().zip(inputs) {
                for (s, v) in acc.iter_mut().zip(col) {
                    *s += w * v;
                }
            }
            *o = acc;
        }
    }
}

/// `a += g * w`, lane by lane.
#[inline(always)]
pub(crate) fn axpy<const C: usize>(a: &mut [f32; C], g: f32, w: &[f32; C]) {
    for (x, y) in a.iter_mut().zip(w) {
        *x += g * y;
    }
}

/// The most gradient rows a panel holds on this target (what scratch buffers are sized for):
/// four on the Cortex-M4F (one tile of [`TILE_ROWS`]); on an x86-64 host, the 16 of a level
/// with 512-bit vectors ([`crate::isa::Isa::WIDE`]); elsewhere 8. More rows per panel let each
/// tile's weight loads serve more rows.
#[cfg(target_arch = "arm")]
pub const PANEL_ROWS: usize = 4;
/// The most gradient rows a panel holds on this target (what scratch buffers are sized for):
/// four on the Cortex-M4F (one tile of [`TILE_ROWS`]); on an x86-64 host, the 16 of a level
/// with 512-bit vectors ([`crate::isa::Isa::WIDE`]); elsewhere 8. More rows per panel let each
/// tile's weight loads serve more rows.
#[cfg(target_arch = "x86_64")]
pub const PANEL_ROWS: usize = WIDE_PANEL;
/// The most gradient rows a panel holds on this target (what scratch buffers are sized for):
/// four on the Cortex-M4F (one tile of [`TILE_ROWS`]); on an x86-64 host, the 16 of a level
/// with 512-bit vectors ([`crate::isa::Isa::WIDE`]); elsewhere 8. More rows per panel let each
/// tile's weight loads serve more rows.
#[cfg(not(any(target_arch = "arm", target_arch = "x86_64")))]
pub const PANEL_ROWS: usize = NARROW_PANEL;
/// Rows per tile of the backward product: each of a unit's weight loads serves four rows.
pub const TILE_ROWS: usize = 4;

/// Rows per panel on a level without 512-bit vectors: one tile on the Cortex-M4F, two
/// elsewhere.
#[cfg(target_arch = "arm")]
pub(crate) const NARROW_PANEL: usize = 4;
/// Rows per panel on a level without 512-bit vectors: one tile on the Cortex-M4F, two
/// elsewhere.
#[cfg(not(target_arch = "arm"))]
pub(crate) const NARROW_PANEL: usize = 8;
/// Inputs per tile of the backward product on a level without 512-bit vectors (one
/// accumulator of them per row of the tile): on the Cortex-M4F, 4 x 4 sums, four weights and
/// four row values take 24 of its 32 single-precision registers; with AVX2, two 8-lane vectors
/// per row (eight independent sums hide the adds' latency), two weights, one broadcast row
/// value and one product in 12 of its 16.
#[cfg(target_arch = "arm")]
pub(crate) const NARROW_COLS: usize = 4;
/// Inputs per tile of the backward product on a level without 512-bit vectors (one
/// accumulator of them per row of the tile): on the Cortex-M4F, 4 x 4 sums, four weights and
/// four row values take 24 of its 32 single-precision registers; with AVX2, two 8-lane vectors
/// per row (eight independent sums hide the adds' latency), two weights, one broadcast row
/// value and one product in 12 of its 16.
#[cfg(not(target_arch = "arm"))]
pub(crate) const NARROW_COLS: usize = 16;
/// Rows per panel on a level with 512-bit vectors.
pub(crate) const WIDE_PANEL: usize = 16;
/// Inputs per tile on a level with 512-bit vectors: two 16-lane vectors per row, the eight
/// sums and two weight vectors in its 32 registers.
pub(crate) const WIDE_COLS: usize = 32;

/// Rows per panel on the level `I` (at most [`PANEL_ROWS`]).
#[inline(always)]
pub(crate) const fn panel_rows<I: Isa>() -> usize {
    if I::WIDE { WIDE_PANEL } else { NARROW_PANEL }
}

/// Points the exact Shapley values' passes run at once ([`crate::shap::exact`]: independent
/// lanes; two units' sixteen sums and one input's eight values stay in the Cortex-M4F's
/// registers).
pub const BLOCK: usize = 8;

/// Partial sums per dot product in [`Layer`]'s affine map.
pub const LANES: usize = 8;

/// `sum_i a_i b_i` in [`LANES`] interleaved partial sums (fixed order, see `Layer::affine`).
#[cfg_attr(not(feature = "levels"), inline)]
#[cfg_attr(feature = "levels", inline(always))]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let (a8, b8) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (a8.remainder(), b8.remainder());
    for (ca, cb) in a8.zip(b8) {
        for ((s, x), y) in acc.iter_mut().zip(ca).zip(cb) {
            *s += x * y;
        }
    }
    for ((s, x), y) in acc.iter_mut().zip(ra).zip(rb) {
        *s += x * y;
    }
    let [a0, a1, a2, a3, a4, a5, a6, a7] = acc;
    ((a0 + a4) + (a2 + a6)) + ((a1 + a5) + (a3 + a7))
}

/// A dense layer whose sizes are part of its type, for weights compiled into flash.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense<const IN: usize, const OUT: usize> {
    /// Row-major weights: `weights[o][i]` connects input `i` to output `o`.
    pub weights: [[f32; IN]; OUT],
    /// One bias per output.
    pub bias: [f32; OUT],
}

impl<const IN: usize, const OUT: usize> Dense<IN, OUT> {
    /// Wraps weights and bias (usable in a `static`).
    pub const fn new(weights: [[f32; IN]; OUT], bias: [f32; OUT]) -> Self {
        Dense { weights, bias }
    }

    /// The checked layer view of these parameters with the given activation.
    pub fn layer(&self, activation: Activation) -> Result<Layer<'_>, MlpError> {
        Layer::new(IN, OUT, self.weights.as_flattened(), &self.bias, activation)
    }
}

/// A validated network: a chain of layers whose sizes match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mlp<'a> {
    layers: [Layer<'a>; MAX_LAYERS],
    len: usize,
}

/// The widest of the inputs and every layer (`Mlp::max_width` of a network of these sizes),
/// as a `const fn`.
pub const fn max_width(inputs: usize, layer_outputs: &[usize]) -> usize {
    let mut width = inputs;
    let mut rest = layer_outputs;
    while let [first, tail @ ..] = rest {
        if *first > width {
            width = *first;
        }
        rest = tail;
    }
    width
}

/// Values of one forward trace (`z` and `a` of every layer) for these layer sizes, as a
/// `const fn` ([`Mlp::trace_len`] of a network of these sizes).
pub const fn trace_len(layer_outputs: &[usize]) -> usize {
    let mut total = 0;
    let mut rest = layer_outputs;
    while let [first, tail @ ..] = rest {
        total += 2 * *first;
        rest = tail;
    }
    total
}

impl<'a> Mlp<'a> {
    /// Checks that `layers` form a chain (each layer's inputs equal the previous outputs).
    pub fn new(layers: &[Layer<'a>]) -> Result<Self, MlpError> {
        if layers.is_empty() {
            return Err(MlpError::NoLayers);
        }
        if layers.len() > MAX_LAYERS {
            return Err(MlpError::TooManyLayers { count: layers.len() });
        }
        let mut slots = [Layer::EMPTY; MAX_LAYERS];
        let mut prev: Option<usize> = None;
        for (index, (slot, layer)) in slots.iter_mut().zip(layers).enumerate() {
            // Re-check so that errors name the layer's position in this network.
            let layer = Layer::checked(
                index,
                layer.inputs,
                layer.outputs,
                layer.weights,
                layer.bias,
                layer.activation,
            )?;
            if let Some(expected) = prev
                && layer.inputs != expected
            {
                return Err(MlpError::LayerMismatch { layer: index, expected, found: layer.inputs });
            }
            prev = Some(layer.outputs);
            *slot = layer;
        }
        Ok(Mlp { layers: slots, len: layers.len() })
    }

    /// The layers, input side first.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn layers(&self) -> &[Layer<'a>] {
        // `Mlp::new` keeps `len <= MAX_LAYERS`.
        proven(&self.layers, ..self.len)
    }

    /// Number of layers.
    pub fn depth(&self) -> usize {
        self.len
    }

    /// Number of inputs.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn inputs(&self) -> usize {
        self.layers().iter().next().map_or(0, Layer::inputs)
    }

    /// Number of outputs.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn outputs(&self) -> usize {
        self.layers().iter().next_back().map_or(0, Layer::outputs)
    }

    /// The widest vector the network handles, inputs included.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn max_width(&self) -> usize {
        self.layers().iter().fold(self.inputs(), |w, l| w.max(l.outputs))
    }

    /// Number of parameters (weights and biases).
    pub fn parameters(&self) -> usize {
        self.layers().iter().map(|l| l.weights.len() + l.bias.len()).sum()
    }

    /// Scratch values a forward pass needs: pre- and post-activations of every layer.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn trace_len(&self) -> usize {
        self.layers().iter().map(|l| 2 * l.outputs).sum()
    }

    /// Checks that `x` has the network's width and finite values.
    #[cfg_attr(feature = "levels", inline(always))]
    pub fn check_input(&self, x: &[f32]) -> Result<(), MlpError> {
        if x.len() != self.inputs() {
            return Err(MlpError::InputLength { expected: self.inputs(), found: x.len() });
        }
        match x.iter().position(|v| !v.is_finite()) {
            Some(feature) => Err(MlpError::NonFiniteInput { feature }),
            None => Ok(()),
        }
    }

    /// Runs the network: `out` gets the raw outputs (logits, Q-values). `scratch` needs
    /// [`Mlp::trace_len`] values. NaN or infinite inputs are rejected.
    pub fn forward(&self, x: &[f32], out: &mut [f32], scratch: &mut [f32]) -> Result<(), MlpError> {
        self.check_input(x)?;
        if out.len() != self.outputs() {
            return Err(MlpError::OutputLength { expected: self.outputs(), found: out.len() });
        }
        let trace = self.trace_mut(scratch)?;
        self.trace(x, trace);
        crate::slices::copy(out, self.trace_output(trace));
        Ok(())
    }

    /// The first `trace_len` values of `scratch`, or an error if it is too short.
    pub(crate) fn trace_mut<'s>(&self, scratch: &'s mut [f32]) -> Result<&'s mut [f32], MlpError> {
        let needed = self.trace_len();
        let found = scratch.len();
        scratch.get_mut(..needed).ok_or(MlpError::ScratchTooSmall { needed, found })
    }

    /// Forward pass recording `[z_0, a_0, z_1, a_1, ...]` in `trace` (of [`Mlp::trace_len`]).
    /// `x` must have been checked.
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn trace(&self, x: &[f32], trace: &mut [f32]) {
        let mut rest = trace;
        let mut prev: Option<&[f32]> = None;
        for layer in self.layers() {
            let (z, tail) = rest.split_at_mut(layer.outputs.min(rest.len()));
            let (a, tail) = tail.split_at_mut(layer.outputs.min(tail.len()));
            layer.affine(prev.unwrap_or(x), z);
            for (ai, zi) in a.iter_mut().zip(z.iter()) {
                *ai = layer.activation.apply(*zi);
            }
            prev = Some(a);
            rest = tail;
        }
    }

    /// Runs layers `range` of the network on [`BLOCK`] points at once, for the exact Shapley
    /// values' many passes. `a` holds the first layer's inputs unit-major (`a[k * BLOCK + p]` is
    /// input `k` of point `p`); `a` and `b` each hold `max_width * BLOCK` values and take turns
    /// as a layer's input and output. Returns the buffer that holds the last layer's
    /// activations, in the same layout (`a` itself when no layer runs).
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn forward_block<'s>(
        &self,
        range: core::ops::Range<usize>,
        a: &'s mut [f32],
        b: &'s mut [f32],
    ) -> &'s [f32] {
        let (mut cur, mut next) = (a, b);
        for layer in proven(self.layers(), range) {
            let (inputs, _) = cur.as_chunks::<BLOCK>();
            let (outputs, _) = next.as_chunks_mut::<BLOCK>();
            layer.forward_block(inputs, outputs);
            core::mem::swap(&mut cur, &mut next);
        }
        cur
    }

    /// Row `r` of a panel [`Mlp::backprop`] returned: its multipliers of every input.
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn panel_row<'p>(&self, panel: &'p [f32], r: usize) -> &'p [f32] {
        let width = self.max_width();
        // A panel holds `max_width * PANEL_ROWS` values, `r` is one of its rows.
        proven(panel, r * width..r * width + self.inputs())
    }

    /// The output activations inside a trace.
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn trace_output<'t>(&self, trace: &'t [f32]) -> &'t [f32] {
        let n = self.outputs();
        // A trace of `trace_len` values ends with the outputs.
        debug_assert!(trace.len() >= n, "a trace of {} values holds {n} outputs", trace.len());
        proven(trace, trace.len().saturating_sub(n)..)
    }

    /// `(z, a)` of the layer whose `z` starts at `offset` in a trace, `n` units wide.
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn trace_at(trace: &[f32], offset: usize, n: usize) -> (&[f32], &[f32]) {
        // Callers take `offset` and `n` from the network the trace was made by.
        let z = proven(trace, offset..offset + n);
        let a = proven(trace, offset + n..offset + 2 * n);
        (z, a)
    }

    /// Back-propagates every output for a block of points at once.
    ///
    /// The rows are numbered over (point, output) pairs, point-major: row `k` is output
    /// `k % outputs` of point `k / outputs`; with `only = Some(o)`, one row per point, the
    /// point's output `o` (row `k` is point `k`; each row's values are the bits the
    /// all-outputs numbering gives that row). This call takes `rows` (1 to the level's panel rows, [`panel_rows`]) rows
    /// from row `first` on. On return row `r` of `panel` ([`Mlp::panel_row`]) holds the
    /// multipliers of every input for the `r`-th of those rows. Going
    /// down the layers, `fill(layer, offset, point, m)` writes into `m` (one value per unit of
    /// the layer) how the gradient of `point` scales through each unit's activation: the
    /// derivative for gradients, DeepLIFT's rescale ratio for DeepSHAP (a linear output layer
    /// is not asked: its multipliers are 1 in every method). `offset` is where the
    /// layer's `z` starts in a trace (its `a` follows). `panel`, `tmp` and `m` each hold
    /// `max_width * PANEL_ROWS` values.
    #[allow(clippy::too_many_arguments)]
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn backprop<I: Isa>(
        &self,
        first: usize,
        rows: usize,
        only: Option<usize>,
        panel: &mut [f32],
        tmp: &mut [f32],
        m: &mut [f32],
        fill: impl FnMut(&Layer<'a>, usize, usize, &mut [f32]),
    ) {
        if I::WIDE {
            self.backprop_tiled::<WIDE_PANEL, WIDE_COLS, UNIT_CHUNK, LEAN>(
                first, rows, only, panel, tmp, m, fill,
            );
        } else {
            self.backprop_tiled::<NARROW_PANEL, NARROW_COLS, UNIT_CHUNK, LEAN>(
                first, rows, only, panel, tmp, m, fill,
            );
        }
    }

    /// [`Mlp::backprop`] with the backward product cut as [`Tiling`]`<PANEL, COLS, CHUNK,
    /// LEAN>` (every tiling gives the same bits): up to `PANEL` rows, and `panel`, `tmp` and
    /// `m` each hold `max_width * PANEL` values.
    #[allow(clippy::too_many_arguments)]
    #[cfg_attr(feature = "levels", inline(always))]
    pub(crate) fn backprop_tiled<
        const PANEL: usize,
        const COLS: usize,
        const CHUNK: usize,
        const LEAN: bool,
    >(
        &self,
        first: usize,
        rows: usize,
        only: Option<usize>,
        panel: &mut [f32],
        tmp: &mut [f32],
        m: &mut [f32],
        mut fill: impl FnMut(&Layer<'a>, usize, usize, &mut [f32]),
    ) {
        // One output per point: rows are points, each seeded at that output.
        let outputs = if only.is_some() { 1 } else { self.outputs().max(1) };
        let rows = rows.min(PANEL);
        let width = self.max_width();
        let output = |r: usize| only.unwrap_or((first + r) % outputs);
        // The block's points, and which of them each row belongs to (past the block: none).
        let p0 = first / outputs;
        let points = (first + rows).div_ceil(outputs) - p0;
        let point: [Option<usize>; PANEL] =
            core::array::from_fn(|r| (r < rows).then(|| (first + r) / outputs - p0));
        let (mut cur, mut next) = (panel, tmp);
        let mut in_panel = true;
        let mut end = self.trace_len();
        let mut layers = self.layers().iter().rev().peekable();
        if let Some(last) = layers.next_if(|l| l.activation == Activation::Identity) {
            // A linear output layer (every method's multipliers there are 1) passes row r's
            // unit vector back as its output's weights: the ascending sum of the products
            // is 0.0 + w (every other product is +-0.0), the bits of the product without it.
            end = end.saturating_sub(2 * last.outputs);
            let n_in = last.inputs;
            // `tmp` holds `PANEL` rows of `width`; `output(r)` is one of the layer's units.
            for r in 0..PANEL {
                let dst = proven_mut(next, r * width..r * width + n_in);
                let src = (r < rows).then(|| proven(last.weights, output(r) * n_in..(output(r) + 1) * n_in));
                match src {
                    Some(src) => dst.iter_mut().zip(src).for_each(|(d, w)| *d = 0.0 + w),
                    // Past the block: a zero row.
                    None => dst.fill(0.0),
                }
            }
            core::mem::swap(&mut cur, &mut next);
            in_panel = false;
        } else {
            // Seed: row r is the unit vector of its output.
            cur.fill(0.0);
            for r in 0..rows {
                if let [v, ..] = proven_mut(cur, r * width + output(r)..) {
                    *v = 1.0;
                }
            }
        }
        for layer in layers {
            let n_out = layer.outputs;
            end = end.saturating_sub(2 * n_out);
            for (p, mp) in crate::slices::rows_mut(m, n_out).take(points).enumerate() {
                fill(layer, end, p0 + p, mp);
            }
            let m = &*m;
            // `m` holds a panel's points; a row past the block has no multipliers (0).
            let mut rows = [&[][..]; PANEL];
            for (row, p) in rows.iter_mut().zip(point) {
                if let Some(p) = p {
                    *row = proven(m, p * n_out..(p + 1) * n_out);
                }
            }
            Tiling::<PANEL, COLS, CHUNK, LEAN>::backward_panel(layer, cur, &Scale { rows }, width, next);
            core::mem::swap(&mut cur, &mut next);
            in_panel = !in_panel;
        }
        if !in_panel {
            // An odd number of layers left the result in `tmp`.
            crate::slices::copy(next, cur);
        }
    }
}

#[cfg(all(test, feature = "more-activations"))]
mod tests {
    use super::Activation;

    const ALL: [Activation; 14] = [
        Activation::Identity,
        Activation::Relu,
        Activation::Tanh,
        Activation::Sigmoid,
        Activation::HardTanh,
        Activation::LeakyRelu { slope: 0.01 },
        Activation::LeakyRelu { slope: -0.3 },
        Activation::Elu { alpha: 1.0 },
        Activation::Elu { alpha: 0.25 },
        Activation::Selu,
        Activation::Silu,
        Activation::Gelu,
        Activation::GeluTanh,
        Activation::Softplus { beta: 1.5, threshold: 4.0 },
    ];

    /// `Display` reads back to the same value, and PyTorch's class names parse to its defaults.
    #[test]
    fn names_read_back() {
        for a in ALL {
            let s = std::format!("{a}");
            assert_eq!(Activation::from_name(&s), Some(a), "{s}");
            assert_eq!(Activation::from_name(&s.to_uppercase()), Some(a), "{s}");
        }
        for (torch, want) in [
            ("LeakyReLU", Activation::LeakyRelu { slope: 0.01 }),
            ("ELU", Activation::Elu { alpha: 1.0 }),
            ("SELU", Activation::Selu),
            ("SiLU", Activation::Silu),
            ("GELU", Activation::Gelu),
            ("gelu(tanh)", Activation::GeluTanh),
            ("Softplus", Activation::Softplus { beta: 1.0, threshold: 20.0 }),
            ("softplus(2)", Activation::Softplus { beta: 2.0, threshold: 20.0 }),
            ("Hardtanh", Activation::HardTanh),
            ("leaky-relu( 0.2 )", Activation::LeakyRelu { slope: 0.2 }),
        ] {
            assert_eq!(Activation::from_name(torch), Some(want), "{torch}");
        }
        for bad in [
            "softplus(0)",
            "softplus(-1)",
            "leaky_relu(nan)",
            "elu(inf)",
            "elu(1,2)",
            "tanh(1)",
            "gelu(fast)",
            "relu(",
            "swish2",
            "averyveryverylongname",
        ] {
            assert_eq!(Activation::from_name(bad), None, "{bad}");
        }
    }

    /// Each derivative agrees with a central difference of the function in f64 steps (away from
    /// the kinks), and PyTorch's conventions hold at the kinks. Not with the micromath backend:
    /// its approximations (errors of 1e-3, `math`'s own test) make differences over a 0.02
    /// step meaningless.
    #[cfg(not(feature = "micromath"))]
    #[test]
    fn derivatives_match_differences() {
        for a in ALL {
            for i in -80..=80 {
                let z = i as f32 * 0.1 + 0.013;
                let h = 1e-2f32;
                let fd = (f64::from(a.apply(z + h)) - f64::from(a.apply(z - h))) / (2.0 * f64::from(h));
                let d = f64::from(a.derivative(z, a.apply(z)));
                let kink = matches!(a, Activation::HardTanh) && (z.abs() - 1.0).abs() < 0.02
                    || matches!(a, Activation::Softplus { .. }) && (z * 1.5 - 4.0).abs() < 0.05;
                if !kink && z.abs() > 0.02 {
                    assert!((fd - d).abs() < 2e-3 * (1.0 + d.abs()), "{a} at {z}: {d} vs {fd}");
                }
            }
        }
        assert_eq!(Activation::LeakyRelu { slope: 0.2 }.derivative(0.0, 0.0), 0.2);
        assert_eq!(Activation::Elu { alpha: 0.5 }.derivative(0.0, 0.0), 0.5);
        assert_eq!(Activation::Relu.derivative(0.0, 0.0), 0.0);
    }

    /// Values where they are known exactly, and NaN in, NaN out (but for ReLU).
    #[test]
    fn known_values() {
        assert_eq!(Activation::Gelu.apply(0.0), 0.0);
        assert_eq!(Activation::Silu.apply(0.0), 0.0);
        assert_eq!(Activation::Selu.apply(1.0), super::SELU_SCALE);
        assert_eq!(Activation::Softplus { beta: 1.0, threshold: 20.0 }.apply(30.0), 30.0);
        assert!(
            (Activation::Softplus { beta: 1.0, threshold: 20.0 }.apply(0.0) - core::f32::consts::LN_2).abs()
                < 1e-7
        );
        assert!((Activation::Elu { alpha: 1.0 }.apply(-50.0) + 1.0).abs() < 1e-7);
        // ReLU maps NaN to 0 (its comparison fails); inputs are checked finite before a pass.
        for a in ALL.into_iter().filter(|a| *a != Activation::Relu) {
            assert!(a.apply(f32::NAN).is_nan(), "{a}");
        }
    }
}
