//! Dense networks from ONNX files, as `torch.onnx.export` writes them.
//!
//! The graph must be one chain of nodes from its single input (`[batch, features]`, float32) to
//! its single output, made of:
//! - dense layers: `Gemm` (`alpha`, `beta` and `transB` honoured; `transA = 1` is rejected; `C`
//!   absent, a scalar, `[outputs]` or `[1, outputs]`), or `MatMul` by a `[inputs, outputs]`
//!   initializer, optionally followed by `Add` of a bias initializer (on either side);
//! - one activation after a dense layer (none means identity): `Relu`, `Tanh`, `Sigmoid`,
//!   `LeakyRelu`, `Elu`, `Selu` (PyTorch's constants), `Gelu` (opset 20, either `approximate`),
//!   `Softplus`, `Clip` to [-1, 1] (`nn.Hardtanh`), and `Sigmoid` then `Mul` of the value and
//!   the sigmoid (`nn.SiLU` as both of torch's exporters write it);
//! - `Identity` and `Flatten` (axis 1: a no-op on a `[batch, features]` value) anywhere;
//! - `Softmax` over the last axis, only as the last operator. The explained outputs are then the
//!   **softmax's inputs** (the logits): the network read is the graph without its final softmax,
//!   as DeepSHAP of a classifier is usually taken in logit space.
//!
//! Anything else is rejected with a one-line message naming the node and its operator. Weights
//! and biases are initializers stored in the file: float32 as they are, float16, bfloat16 and
//! float64 converted to float32 (to nearest); tensors kept in external data files, sparse
//! initializers and other data types are rejected. `alpha` and `beta` other than 1 are folded
//! into the weights and biases (exact when they are powers of two; otherwise one float32
//! rounding per parameter, so predictions may differ from onnxruntime's in the last bits).
//!
//! The protobuf is decoded by `prost` over a subset of `onnx.proto` (field numbers of the ONNX IR
//! spec; see the `proto` module): no message in that subset nests inside itself, so hostile input
//! cannot recurse deeply, and files over [`MAX_BYTES`] are refused before decoding, as are files
//! whose decoded messages would take more than [`MAX_EXPANSION`] times their size (counted on
//! the wire format first: a flood of empty two-byte messages).
//!
//! ```
//! use embex_io::mlp;
//! # let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
//! let net = mlp::load(&root.join("fixtures/onnx/cartpole_ppo/model.onnx"), None)?;
//! assert_eq!((net.inputs(), net.outputs(), net.layers.len()), (4, 2, 3));
//! assert_eq!(net.layers[0].activation, embex_core::mlp::Activation::Tanh);
//! let mlp = net.view()?;
//! let (mut logits, mut scratch) = ([0.0f32; 2], vec![0.0f32; mlp.trace_len()]);
//! mlp.forward(&[0.0, 0.1, 0.02, -0.1], &mut logits, &mut scratch)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod proto;

use super::{DenseParams, MlpModel};
use crate::dtype::StoredFloat;
use crate::error::{Error, Result};
use embex_core::mlp::{Activation, SELU_ALPHA, SELU_SCALE};
use prost::Message as _;
use proto::{AttributeProto, GraphProto, NodeProto, TensorProto, ValueInfoProto, data_type};
use std::collections::HashMap;
use std::path::Path;

/// Largest file accepted (policies are kilobytes; protobuf itself stops at 2 GiB).
pub const MAX_BYTES: usize = 256 << 20;

/// The decoded messages may take at most this many times the file's bytes, plus 1 MiB
/// (`proto::decoded_size`, checked before decoding): weights take about once their bytes,
/// while two bytes of protobuf can stand for an empty message of a hundred.
pub const MAX_EXPANSION: usize = 4;

/// The operators accepted.
const OPS: [&str; 15] = [
    "Gemm",
    "MatMul",
    "Add",
    "Relu",
    "Tanh",
    "Sigmoid",
    "LeakyRelu",
    "Elu",
    "Selu",
    "Gelu",
    "Softplus",
    "Clip",
    "Identity",
    "Flatten",
    "Softmax",
];

/// The activation operators (one input, one output, after a dense layer).
const ACTIVATIONS: [&str; 9] =
    ["Relu", "Tanh", "Sigmoid", "LeakyRelu", "Elu", "Selu", "Gelu", "Softplus", "Clip"];

/// The operators accepted, as the rejection message lists them.
const SUPPORTED: &str = "Gemm, MatMul+Add, Relu, Tanh, Sigmoid, LeakyRelu, Elu, Selu, Gelu, Softplus, Clip(-1, 1), Sigmoid+Mul (SiLU), Identity, Flatten, Softmax at the end";

/// Reads a network from the ONNX file `path`.
pub fn load_mlp(path: &Path, activation: Option<Activation>) -> Result<MlpModel> {
    let bytes = crate::limits::read_file(path, MAX_BYTES as u64)?;
    parse_mlp(path, &bytes, activation)
}

/// Parses ONNX bytes (see the module doc); `path` is used in messages. `activation` must be
/// `None`: an ONNX graph names its activations itself.
pub fn parse_mlp(path: &Path, bytes: &[u8], activation: Option<Activation>) -> Result<MlpModel> {
    if activation.is_some() {
        return Err(Error::file(
            path,
            "--activation does not apply to ONNX: the graph's nodes name the activations",
        ));
    }
    if bytes.len() > MAX_BYTES {
        return Err(Error::file(
            path,
            format!("{} bytes is larger than the {MAX_BYTES} accepted", bytes.len()),
        ));
    }
    let need = proto::decoded_size(bytes);
    let limit = MAX_EXPANSION.saturating_mul(bytes.len()).saturating_add(1 << 20);
    if need > limit {
        return Err(Error::file(
            path,
            format!(
                "decoding would take {need} bytes of memory, more than {MAX_EXPANSION} times the file's {} bytes (a flood of empty messages?)",
                bytes.len()
            ),
        ));
    }
    let model = proto::ModelProto::decode(bytes)
        .map_err(|e| Error::file(path, format!("not a valid ONNX file (truncated or not protobuf): {e}")))?;
    let Some(graph) = &model.graph else {
        return Err(Error::file(path, "no graph in the file (not an ONNX model?)"));
    };
    let (layers, softmax) = Chain::new(path, graph)?.walk()?;
    let producer = match (&model.producer_name, &model.producer_version) {
        (Some(n), Some(v)) if !n.is_empty() => format!(" from {n} {v}"),
        (Some(n), _) if !n.is_empty() => format!(" from {n}"),
        _ => String::new(),
    };
    let layout = if softmax {
        format!("ONNX{producer}, outputs are the logits before its Softmax")
    } else {
        format!("ONNX{producer}")
    };
    MlpModel::new(path, layout, layers)
}

/// Content sniffing for [`crate::mlp::load`]: a `.onnx` name, or (when the extension says
/// nothing) a first byte that opens a protobuf `ModelProto` (field 1 `ir_version`, a varint).
pub fn looks_like_onnx(path: &Path, bytes: &[u8]) -> bool {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("onnx") => true,
        Some(e) if e.eq_ignore_ascii_case("safetensors") => false,
        // A safetensors file opens with the header's u64 length and then `{`.
        _ => bytes.first() == Some(&0x08) && bytes.get(8) != Some(&b'{'),
    }
}

/// The graph being walked from its input to its output.
struct Chain<'g> {
    /// For messages.
    path: &'g Path,
    /// The graph.
    graph: &'g GraphProto,
    /// Initializers by name.
    inits: HashMap<&'g str, &'g TensorProto>,
    /// The one graph input that is not an initializer.
    input: &'g ValueInfoProto,
    /// The graph output.
    output: &'g ValueInfoProto,
}

/// What the last node left to the next one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum After {
    /// The graph input: no layer yet.
    Input,
    /// A `Gemm`: an activation may follow.
    Gemm,
    /// A `MatMul`: an `Add` (bias) or an activation may follow.
    MatMul,
    /// An activation: the next node must be a dense layer (or a no-op, or the final `Softmax`).
    Activation,
    /// The final `Softmax`: only `Identity` may follow.
    Softmax,
}

impl<'g> Chain<'g> {
    /// Finds the graph's single input and output.
    fn new(path: &'g Path, graph: &'g GraphProto) -> Result<Self> {
        if !graph.sparse_initializer.is_empty() {
            return Err(Error::file(path, "sparse initializers are not supported"));
        }
        let inits: HashMap<&str, &TensorProto> =
            graph.initializer.iter().map(|t| (t.name.as_deref().unwrap_or(""), t)).collect();
        // Before IR version 4 every initializer was also listed as a graph input.
        let inputs: Vec<&ValueInfoProto> =
            graph.input.iter().filter(|v| !inits.contains_key(value_name(v))).collect();
        let [input] = inputs[..] else {
            return Err(Error::file(
                path,
                format!(
                    "the graph has {} inputs ({}); expected one chain from one input",
                    inputs.len(),
                    names(inputs.iter().map(|v| value_name(v)))
                ),
            ));
        };
        let [output] = &graph.output[..] else {
            return Err(Error::file(
                path,
                format!(
                    "the graph has {} outputs ({}); expected one chain to one output",
                    graph.output.len(),
                    names(graph.output.iter().map(value_name))
                ),
            ));
        };
        Ok(Chain { path, graph, inits, input, output })
    }

    /// Walks the nodes in order, each reading the value the one before wrote; returns the
    /// layers and whether a final `Softmax` was dropped.
    fn walk(&self) -> Result<(Vec<DenseParams>, bool)> {
        let mut width = self.features("input", self.input)?;
        let mut value = value_name(self.input);
        let mut after = After::Input;
        let mut layers: Vec<DenseParams> = Vec::new();
        let mut skip = 0usize;
        for (k, node) in self.graph.node.iter().enumerate() {
            if skip > 0 {
                // The rest of a SiLU or a thresholded Softplus, read with its first node.
                skip -= 1;
                value = node.output.first().map_or("", String::as_str);
                continue;
            }
            let n = NodeRef { path: self.path, node, index: k };
            let op = n.op()?;
            if !OPS.contains(&op) {
                return Err(n.err(format!("op {op} is not supported ({SUPPORTED})")));
            }
            n.single_output()?;
            let data = n.data_input(op, value, &self.inits)?;
            if (matches!(op, "Identity" | "Flatten" | "Softmax") || ACTIVATIONS.contains(&op) && op != "Clip")
                && node.input.len() != 1
            {
                return Err(n.err(format!("op {op} has {} inputs; expected 1", node.input.len())));
            }
            if after == After::Softmax && op != "Identity" {
                return Err(n.err(format!("op {op} follows the Softmax, which is supported only at the end")));
            }
            match op {
                "Gemm" => {
                    n.attributes(&["alpha", "beta", "transA", "transB"])?;
                    if n.node.input.first().map(String::as_str) != Some(data) {
                        return Err(n.err("Gemm must take the running value as its first input (A)"));
                    }
                    let layer = self.gemm(&n, data, width)?;
                    width = Some(layer.outputs);
                    layers.push(layer);
                    after = After::Gemm;
                }
                "MatMul" => {
                    n.attributes(&[])?;
                    let layer = self.matmul(&n, data, width)?;
                    width = Some(layer.outputs);
                    layers.push(layer);
                    after = After::MatMul;
                }
                "Add" => {
                    n.attributes(&[])?;
                    let (Some(layer), After::MatMul) = (layers.last_mut(), after) else {
                        return Err(n.err("op Add is supported only right after a MatMul (its bias)"));
                    };
                    self.add_bias(&n, value, layer)?;
                    after = After::Gemm;
                }
                _ if ACTIVATIONS.contains(&op) => {
                    let mut act = self.activation(&n, op, data)?;
                    let out = node.output.first().map_or("", String::as_str);
                    let next = |i: usize| self.graph.node.get(k + i);
                    if op == "Sigmoid"
                        && let Some(mul) = next(1)
                        && silu_mul(mul, value, out)
                    {
                        NodeRef { path: self.path, node: mul, index: k + 1 }.attributes(&[])?;
                        act = Activation::Silu;
                        skip = 1;
                    } else if op == "Softplus"
                        && let (Some(greater), Some(pick)) = (next(1), next(2))
                        && let Some(threshold) = self.softplus_threshold(greater, pick, value, out)?
                    {
                        act = Activation::Softplus { beta: 1.0, threshold };
                        skip = 2;
                    }
                    match (layers.last_mut(), after) {
                        (Some(layer), After::Gemm | After::MatMul) => layer.activation = act,
                        (None, _) => {
                            return Err(n.err(format!(
                                "op {op} before the first dense layer (Gemm or MatMul) is not supported"
                            )));
                        }
                        _ => {
                            return Err(n.err(format!(
                                "op {op} right after another activation is not supported (one per layer)"
                            )));
                        }
                    }
                    after = After::Activation;
                }
                "Identity" => n.attributes(&[])?,
                "Flatten" => {
                    n.attributes(&["axis"])?;
                    if !matches!(n.int("axis", 1)?, 1 | -1) {
                        return Err(
                            n.err("Flatten is supported only with axis 1 (a no-op on [batch, features])")
                        );
                    }
                }
                "Softmax" => {
                    n.attributes(&["axis"])?;
                    // Before opset 13 the default axis is 1, from 13 on -1: the same on [batch, outputs].
                    if !matches!(n.int("axis", -1)?, 1 | -1) {
                        return Err(n.err("Softmax is supported only over the last axis"));
                    }
                    if layers.is_empty() {
                        return Err(n.err("Softmax before the first dense layer is not supported"));
                    }
                    after = After::Softmax;
                }
                other => {
                    return Err(n.err(format!("op {other} is not supported ({SUPPORTED})")));
                }
            }
            value = node.output.first().map_or("", String::as_str);
        }
        let out_name = value_name(self.output);
        if layers.is_empty() {
            return Err(Error::file(self.path, "no dense layer (Gemm or MatMul) in the graph"));
        }
        if value != out_name {
            return Err(Error::file(
                self.path,
                format!(
                    "the graph output '{out_name}' is not the end of the chain of nodes (which ends at '{value}')"
                ),
            ));
        }
        if let (Some(expected), Some(found)) = (self.features("output", self.output)?, width)
            && expected != found
        {
            return Err(Error::file(
                self.path,
                format!(
                    "the graph output '{out_name}' has {expected} features but the last layer gives {found}"
                ),
            ));
        }
        Ok((layers, after == After::Softmax))
    }

    /// The feature count of a graph input or output `[batch, features]` (None when not given);
    /// other ranks and element types are rejected.
    fn features(&self, what: &str, v: &ValueInfoProto) -> Result<Option<usize>> {
        let name = value_name(v);
        let Some(ty) = &v.r#type else { return Ok(None) };
        let Some(t) = &ty.tensor_type else {
            return Err(Error::file(self.path, format!("graph {what} '{name}' is not a tensor")));
        };
        if let Some(e) = t.elem_type
            && e != data_type::FLOAT
        {
            return Err(Error::file(
                self.path,
                format!(
                    "graph {what} '{name}' has element type {}; expected FLOAT (float32)",
                    data_type::name(e)
                ),
            ));
        }
        let Some(shape) = &t.shape else { return Ok(None) };
        let dims: Vec<String> = shape
            .dim
            .iter()
            .map(|d| match (&d.dim_value, &d.dim_param) {
                (Some(v), _) => v.to_string(),
                (None, Some(p)) => p.clone(),
                (None, None) => "?".to_string(),
            })
            .collect();
        let [_, last] = &shape.dim[..] else {
            return Err(Error::file(
                self.path,
                format!("graph {what} '{name}' has shape [{}]; expected [batch, features]", dims.join(", ")),
            ));
        };
        match last.dim_value {
            Some(f) if f > 0 => Ok(usize::try_from(f).ok()),
            Some(f) => Err(Error::file(self.path, format!("graph {what} '{name}' has {f} features"))),
            None => Ok(None),
        }
    }

    /// The initializer `name`, as a float32 tensor.
    fn init(&self, n: &NodeRef<'_>, name: &str, role: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let Some(t) = self.inits.get(name) else {
            return Err(n.err(format!(
                "{role} '{name}' is not an initializer (weights must be constants in the file)"
            )));
        };
        read_tensor(n, name, t)
    }

    /// `Gemm(A, B, C)`: `alpha * A B' + beta * C`, with `B' = B^T` when `transB = 1`.
    fn gemm(&self, n: &NodeRef<'_>, data: &str, width: Option<usize>) -> Result<DenseParams> {
        if n.int("transA", 0)? != 0 {
            return Err(n.err("Gemm with transA = 1 is not supported (the input must be [batch, features])"));
        }
        let trans_b = n.int("transB", 0)? != 0;
        let alpha = n.float("alpha", 1.0)?;
        let beta = n.float("beta", 1.0)?;
        let inputs = &n.node.input;
        let b_name = inputs.get(1).map_or("", String::as_str);
        let (shape, b) = self.init(n, b_name, "weight")?;
        let [r, c] = shape[..] else {
            return Err(n.err(format!("weight '{b_name}' has shape {shape:?}; expected a matrix")));
        };
        let (outputs, ins, mut weights) = if trans_b { (r, c, b) } else { (c, r, transpose(&b, r, c)) };
        check_width(n, b_name, ins, width, data)?;
        if alpha != 1.0 {
            weights.iter_mut().for_each(|w| *w *= alpha);
        }
        let mut bias = vec![0.0; outputs];
        if let Some(c_name) = inputs.get(2).filter(|s| !s.is_empty()) {
            let (shape, c) = self.init(n, c_name, "bias")?;
            broadcast_bias(n, c_name, &shape, &c, &mut bias)?;
            if beta != 1.0 {
                bias.iter_mut().for_each(|v| *v *= beta);
            }
        }
        Ok(DenseParams {
            name: display_name(b_name),
            inputs: ins,
            outputs,
            weights,
            bias,
            activation: Activation::Identity,
        })
    }

    /// `MatMul(A, B)` with `B` a `[inputs, outputs]` initializer; zero bias until an `Add`.
    fn matmul(&self, n: &NodeRef<'_>, data: &str, width: Option<usize>) -> Result<DenseParams> {
        let b_name = n.node.input.iter().find(|s| s.as_str() != data).map_or("", String::as_str);
        if n.node.input.first().map(String::as_str) != Some(data) {
            return Err(n.err("MatMul must take the running value as its first input"));
        }
        let (shape, b) = self.init(n, b_name, "weight")?;
        let [ins, outputs] = shape[..] else {
            return Err(n.err(format!("weight '{b_name}' has shape {shape:?}; expected [inputs, outputs]")));
        };
        check_width(n, b_name, ins, width, data)?;
        let weights = transpose(&b, ins, outputs);
        Ok(DenseParams {
            name: display_name(b_name),
            inputs: ins,
            outputs,
            weights,
            bias: vec![0.0; outputs],
            activation: Activation::Identity,
        })
    }

    /// `Add(Y, b)` or `Add(b, Y)` after a MatMul: `b` becomes the layer's bias.
    /// The activation of node `n` (op `op`, reading `data`), with its attributes checked.
    fn activation(&self, n: &NodeRef<'_>, op: &str, data: &str) -> Result<Activation> {
        let plain = |a| n.attributes(&[]).map(|()| a);
        match op {
            "Relu" => plain(Activation::Relu),
            "Tanh" => plain(Activation::Tanh),
            "Sigmoid" => plain(Activation::Sigmoid),
            // ONNX's Softplus has no threshold; past 20, ln(1 + e^z) is z to f32 precision.
            "Softplus" => plain(Activation::Softplus { beta: 1.0, threshold: 20.0 }),
            "LeakyRelu" => {
                n.attributes(&["alpha"])?;
                Ok(Activation::LeakyRelu { slope: n.float("alpha", 0.01)? })
            }
            "Elu" => {
                n.attributes(&["alpha"])?;
                Ok(Activation::Elu { alpha: n.float("alpha", 1.0)? })
            }
            "Selu" => {
                n.attributes(&["alpha", "gamma"])?;
                let (alpha, gamma) = (n.float("alpha", SELU_ALPHA)?, n.float("gamma", SELU_SCALE)?);
                let near = |a: f32, b: f32| (a - b).abs() <= 1e-6 * b;
                if !(near(alpha, SELU_ALPHA) && near(gamma, SELU_SCALE)) {
                    return Err(n.err(format!(
                        "Selu with alpha {alpha} and gamma {gamma} is not supported (PyTorch's constants only)"
                    )));
                }
                Ok(Activation::Selu)
            }
            "Gelu" => {
                n.attributes(&["approximate"])?;
                match n.string("approximate", "none")? {
                    "none" => Ok(Activation::Gelu),
                    "tanh" => Ok(Activation::GeluTanh),
                    other => {
                        Err(n.err(format!("Gelu approximate '{}' is not supported", other.escape_debug())))
                    }
                }
            }
            "Clip" => {
                // opset 11 on: min and max are inputs; before: attributes.
                n.attributes(&["min", "max"])?;
                let bound = |slot: usize, attr: &str, default: f32| -> Result<f32> {
                    match n.node.input.get(slot).filter(|s| !s.is_empty()) {
                        Some(name) => {
                            let t = self.inits.get(name.as_str()).ok_or_else(|| {
                                n.err(format!(
                                    "Clip's {attr} '{}' is not an initializer",
                                    name.escape_debug()
                                ))
                            })?;
                            match read_tensor(n, name, t)? {
                                (shape, v) if shape.iter().product::<usize>() == 1 => Ok(v[0]),
                                (shape, _) => {
                                    Err(n
                                        .err(format!("Clip's {attr} has shape {shape:?}, expected a scalar")))
                                }
                            }
                        }
                        None => n.float(attr, default),
                    }
                };
                if n.node.input.first().map(String::as_str) != Some(data) {
                    return Err(n.err("Clip must take the running value as its first input"));
                }
                let (lo, hi) = (bound(1, "min", f32::MIN)?, bound(2, "max", f32::MAX)?);
                if (lo, hi) != (-1.0, 1.0) {
                    return Err(
                        n.err(format!("Clip to [{lo}, {hi}] is not supported (only [-1, 1], nn.Hardtanh)"))
                    );
                }
                Ok(Activation::HardTanh)
            }
            other => Err(n.err(format!("op {other} is not supported ({SUPPORTED})"))),
        }
    }

    /// The threshold of a Softplus as torch's dynamo exporter writes it:
    /// `Where(Greater(z, threshold), z, Softplus(z))`, `softplus` the Softplus output; `None`
    /// when `greater` and `pick` are not that pattern.
    fn softplus_threshold(
        &self,
        greater: &NodeProto,
        pick: &NodeProto,
        z: &str,
        softplus: &str,
    ) -> Result<Option<f32>> {
        fn ins(n: &NodeProto) -> Vec<&str> {
            n.input.iter().map(String::as_str).collect()
        }
        let [gz, t] = ins(greater)[..] else { return Ok(None) };
        let [Some(g_out)] = [greater.output.first()] else { return Ok(None) };
        if greater.op_type.as_deref() != Some("Greater")
            || gz != z
            || pick.op_type.as_deref() != Some("Where")
            || ins(pick) != [g_out.as_str(), z, softplus]
            || pick.output.len() != 1
        {
            return Ok(None);
        }
        let Some(init) = self.inits.get(t) else { return Ok(None) };
        let n = NodeRef { path: self.path, node: greater, index: 0 };
        match read_tensor(&n, t, init)? {
            (shape, v) if shape.iter().product::<usize>() == 1 && v[0].is_finite() => Ok(Some(v[0])),
            _ => Ok(None),
        }
    }

    fn add_bias(&self, n: &NodeRef<'_>, data: &str, layer: &mut DenseParams) -> Result<()> {
        let [a, b] = &n.node.input[..] else {
            return Err(n.err(format!("Add has {} inputs; expected 2", n.node.input.len())));
        };
        let c_name = if a == data { b } else { a };
        if c_name == data {
            return Err(n.err("Add of the running value to itself is not a bias"));
        }
        let (shape, c) = self.init(n, c_name, "bias")?;
        let mut bias = vec![0.0; layer.outputs];
        broadcast_bias(n, c_name, &shape, &c, &mut bias)?;
        layer.bias = bias;
        Ok(())
    }
}

/// One node, for its checks and its messages.
struct NodeRef<'g> {
    /// For messages.
    path: &'g Path,
    /// The node.
    node: &'g NodeProto,
    /// Its position in the graph.
    index: usize,
}

impl NodeRef<'_> {
    /// An error naming this node.
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        match self.node.name.as_deref().filter(|s| !s.is_empty()) {
            Some(name) => Error::file(self.path, format!("node '{}': {msg}", name.escape_debug())),
            None => Error::file(self.path, format!("node {} (unnamed): {msg}", self.index)),
        }
    }

    /// The operator, checked to be in the standard domain.
    fn op(&self) -> Result<&str> {
        let op = self.node.op_type.as_deref().unwrap_or("");
        match self.node.domain.as_deref().unwrap_or("") {
            "" | "ai.onnx" => Ok(op),
            domain => Err(self.err(format!("op {domain}.{op} is not supported ({SUPPORTED})"))),
        }
    }

    /// The node writes exactly one value.
    fn single_output(&self) -> Result<()> {
        match &self.node.output[..] {
            [o] if !o.is_empty() => Ok(()),
            outs => Err(self.err(format!("has {} outputs; expected one (a single chain)", outs.len()))),
        }
    }

    /// The node reads `value` (the output of the node before it) and otherwise only initializers.
    fn data_input<'v>(
        &self,
        op: &str,
        value: &'v str,
        inits: &HashMap<&str, &TensorProto>,
    ) -> Result<&'v str> {
        let mut reads_value = false;
        for i in self.node.input.iter().filter(|i| !i.is_empty()) {
            if i == value {
                reads_value = true;
            } else if !inits.contains_key(i.as_str()) {
                return Err(self.err(format!(
                    "op {op} reads '{}', which is neither the value before it ('{}') nor an initializer: the graph is not a single chain",
                    i.escape_debug(),
                    value.escape_debug()
                )));
            }
        }
        if !reads_value {
            return Err(self.err(format!(
                "op {op} does not read '{}', the value before it: the graph is not a single chain",
                value.escape_debug()
            )));
        }
        Ok(value)
    }

    /// A string attribute, `default` when absent.
    fn string<'s>(&'s self, name: &str, default: &'s str) -> Result<&'s str> {
        let Some(a) = self.node.attribute.iter().find(|a| a.name.as_deref() == Some(name)) else {
            return Ok(default);
        };
        if a.ref_attr_name.is_some() || a.r#type.is_some_and(|t| t != proto::ATTRIBUTE_STRING) {
            return Err(self.err(format!("attribute '{name}' is not a string")));
        }
        std::str::from_utf8(a.s.as_deref().unwrap_or_default())
            .map_err(|_| self.err(format!("attribute '{name}' is not UTF-8")))
    }

    /// Rejects attributes other than `allowed`.
    fn attributes(&self, allowed: &[&str]) -> Result<()> {
        let op = self.node.op_type.as_deref().unwrap_or("");
        match self.node.attribute.iter().find(|a| !allowed.contains(&a.name.as_deref().unwrap_or(""))) {
            Some(a) => Err(self.err(format!(
                "attribute '{}' of {op} is not supported",
                a.name.as_deref().unwrap_or("").escape_debug()
            ))),
            None => Ok(()),
        }
    }

    /// The attribute `name`, checked to hold a value of kind `kind`.
    fn attribute(&self, name: &str, kind: i32) -> Result<Option<&AttributeProto>> {
        let Some(a) = self.node.attribute.iter().find(|a| a.name.as_deref() == Some(name)) else {
            return Ok(None);
        };
        if a.ref_attr_name.is_some() || a.r#type.is_some_and(|t| t != kind) {
            let want = if kind == proto::ATTRIBUTE_FLOAT { "a float" } else { "an int" };
            return Err(self.err(format!("attribute '{name}' is not {want}")));
        }
        Ok(Some(a))
    }

    /// An integer attribute, `default` when absent.
    fn int(&self, name: &str, default: i64) -> Result<i64> {
        Ok(self.attribute(name, proto::ATTRIBUTE_INT)?.map_or(default, |a| a.i.unwrap_or(0)))
    }

    /// A float attribute, `default` when absent.
    fn float(&self, name: &str, default: f32) -> Result<f32> {
        let v = self.attribute(name, proto::ATTRIBUTE_FLOAT)?.map_or(default, |a| a.f.unwrap_or(0.0));
        if !v.is_finite() {
            return Err(self.err(format!("attribute '{name}' is {v}")));
        }
        Ok(v)
    }
}

/// Whether `node` is the `Mul` of a SiLU: `value * sigmoid(value)`, `sigmoid` the output of
/// the `Sigmoid` before it.
fn silu_mul(node: &NodeProto, value: &str, sigmoid: &str) -> bool {
    let ins: Vec<&str> = node.input.iter().map(String::as_str).collect();
    node.op_type.as_deref() == Some("Mul")
        && node.output.len() == 1
        && (ins == [value, sigmoid] || ins == [sigmoid, value])
}

/// The dense layer's input count agrees with the value it reads.
fn check_width(n: &NodeRef<'_>, weight: &str, ins: usize, width: Option<usize>, data: &str) -> Result<()> {
    match width {
        Some(w) if w != ins => Err(n.err(format!(
            "weight '{}' takes {ins} inputs but '{}' has {w} features",
            weight.escape_debug(),
            data.escape_debug()
        ))),
        _ => Ok(()),
    }
}

/// Spreads a bias initializer of shape `[]`, `[1]`, `[outputs]`, `[1, 1]` or `[1, outputs]`
/// (ONNX's broadcasting to `[batch, outputs]`) over `bias`.
fn broadcast_bias(n: &NodeRef<'_>, name: &str, shape: &[usize], c: &[f32], bias: &mut [f32]) -> Result<()> {
    let out = bias.len();
    let fits = match shape {
        [] => true,
        [last] | [1, last] => *last == 1 || *last == out,
        _ => false,
    };
    if !fits {
        return Err(n.err(format!(
            "bias '{}' has shape {shape:?}, which does not broadcast to [batch, {out}]",
            name.escape_debug()
        )));
    }
    match c {
        [v] => bias.iter_mut().for_each(|b| *b = *v),
        _ => bias.copy_from_slice(c),
    }
    Ok(())
}

/// `rows x cols` row-major to `cols x rows` row-major.
fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = Vec::with_capacity(m.len());
    for c in 0..cols {
        t.extend(m.iter().skip(c).step_by(cols.max(1)).take(rows));
    }
    t
}

/// A tensor's shape and values as f32 (see the module doc for the data types accepted).
fn read_tensor(n: &NodeRef<'_>, name: &str, t: &TensorProto) -> Result<(Vec<usize>, Vec<f32>)> {
    let name_e = name.escape_debug();
    if t.data_location == Some(1) || !t.external_data.is_empty() {
        return Err(n.err(format!(
            "initializer '{name_e}' keeps its data in an external file, which is not supported (save with onnx.save(model, path, save_as_external_data=False))"
        )));
    }
    if t.segment.is_some() {
        return Err(n.err(format!("initializer '{name_e}' is segmented, which is not supported")));
    }
    let mut shape = Vec::with_capacity(t.dims.len());
    let mut count = 1usize;
    for &d in &t.dims {
        let d = usize::try_from(d)
            .map_err(|_| n.err(format!("initializer '{name_e}' has a negative dimension {d}")))?;
        count = count
            .checked_mul(d)
            .ok_or_else(|| n.err(format!("initializer '{name_e}' has dimensions {:?} too large", t.dims)))?;
        shape.push(d);
    }
    let dtype = t.data_type.unwrap_or(0);
    let raw = t.raw_data.as_deref();
    let values: Vec<f32> = match (dtype, raw) {
        (data_type::FLOAT, Some(r)) => whole(n, name, r, StoredFloat::F32)?,
        (data_type::FLOAT, None) => t.float_data.clone(),
        (data_type::DOUBLE, Some(r)) => whole(n, name, r, StoredFloat::F64)?,
        (data_type::DOUBLE, None) => t.double_data.iter().map(|&v| v as f32).collect(),
        (data_type::FLOAT16, Some(r)) => whole(n, name, r, StoredFloat::F16)?,
        (data_type::BFLOAT16, Some(r)) => whole(n, name, r, StoredFloat::Bf16)?,
        // Without raw_data, 16-bit floats are the low 16 bits of int32_data.
        (data_type::FLOAT16, None) => {
            t.int32_data.iter().map(|&v| half::f16::from_bits(v as u16).to_f32()).collect()
        }
        (data_type::BFLOAT16, None) => {
            t.int32_data.iter().map(|&v| half::bf16::from_bits(v as u16).to_f32()).collect()
        }
        (other, _) => {
            return Err(n.err(format!(
                "initializer '{name_e}' has data type {}; expected FLOAT (float32; FLOAT16, BFLOAT16 and DOUBLE are converted)",
                data_type::name(other)
            )));
        }
    };
    if values.len() != count {
        return Err(n.err(format!("initializer '{name_e}' has {} values for shape {shape:?}", values.len())));
    }
    Ok((shape, values))
}

/// The raw data of initializer `name` as f32, stored as `kind`: an error unless it is a whole
/// number of values.
fn whole(n: &NodeRef<'_>, name: &str, raw: &[u8], kind: StoredFloat) -> Result<Vec<f32>> {
    if !raw.len().is_multiple_of(kind.size()) {
        return Err(n.err(format!(
            "initializer '{}' has {} bytes of raw data, not a multiple of {}",
            name.escape_debug(),
            raw.len(),
            kind.size()
        )));
    }
    Ok(kind.to_f32(raw))
}

/// A value's name (empty when unset).
fn value_name(v: &ValueInfoProto) -> &str {
    v.name.as_deref().unwrap_or("")
}

/// Names for a message, quoted.
fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.map(|s| format!("'{}'", s.escape_debug())).collect::<Vec<_>>().join(", ")
}

/// A tensor name safe to print on one line (and in a generated Rust comment).
fn display_name(name: &str) -> String {
    name.escape_debug().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_swaps_rows_and_columns() {
        // [[1, 2, 3], [4, 5, 6]] -> [[1, 4], [2, 5], [3, 6]]
        assert_eq!(transpose(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 2, 3), [1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
        assert!(transpose(&[], 0, 0).is_empty());
    }

    #[test]
    fn sniffing_goes_by_extension_then_content() {
        let st = [&16u64.to_le_bytes()[..], b"{}"].concat();
        assert!(looks_like_onnx(Path::new("m.ONNX"), b""));
        assert!(!looks_like_onnx(Path::new("m.safetensors"), &[0x08, 0x08]));
        assert!(looks_like_onnx(Path::new("m.bin"), &[0x08, 0x08, 0x12]));
        assert!(!looks_like_onnx(Path::new("m.bin"), &st));
        let mut st8 = st.clone();
        st8[0] = 0x08;
        assert!(!looks_like_onnx(Path::new("m"), &st8));
    }

    #[test]
    fn an_activation_override_is_refused() {
        let e = parse_mlp(Path::new("m.onnx"), b"", Some(Activation::Relu)).unwrap_err();
        assert!(e.to_string().contains("--activation does not apply to ONNX"), "{e}");
    }

    /// Ten million empty nodes (two bytes each, 144 in memory) are counted before decoding.
    #[test]
    fn a_flood_of_empty_messages_is_refused_before_decoding() {
        let n = 10_000_000usize;
        let nodes = b"\x0a\x00".repeat(n);
        let mut graph = vec![0x3a];
        let mut len = nodes.len();
        while len >= 0x80 {
            graph.push((len as u8) | 0x80);
            len >>= 7;
        }
        graph.push(len as u8);
        graph.extend_from_slice(&nodes);
        assert!(proto::decoded_size(&graph) > 2 * n * std::mem::size_of::<proto::NodeProto>());
        let e = parse_mlp(Path::new("m.onnx"), &graph, None).unwrap_err();
        assert!(e.message.contains("times the file's"), "{e}");
        // A real export is far below the limit.
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let real = std::fs::read(root.join("fixtures/onnx/cartpole_ppo/model.onnx")).unwrap();
        assert!(proto::decoded_size(&real) < 2 * real.len(), "{}", proto::decoded_size(&real));
    }

    #[test]
    fn garbage_is_a_message_not_a_panic() {
        for bytes in [&b"\x0a\xff\xff\xff\xff\x0f"[..], b"\x3a\x05\x0a\x03\x0a\x01", b"\xff"] {
            assert!(parse_mlp(Path::new("m.onnx"), bytes, None).is_err());
        }
    }
}
