//! The part of `onnx.proto` the dense-network reader needs, as prost messages.
//!
//! Field numbers and types are those of the ONNX IR specification's `onnx/onnx.proto`
//! (<https://github.com/onnx/onnx/blob/main/onnx/onnx.proto>, IR version 10; the numbers have
//! not changed since IR version 3). Fields not declared here are skipped by the decoder without
//! being parsed. No message declared here contains itself (sub-graphs of attributes, sequence and
//! map types are left out), so decoding nests at most six messages deep whatever the input.
//! Messages kept only to detect that they are present are declared as `bytes`: a length-delimited
//! field has the same wire format whatever it holds.

/// `ModelProto`: the file's top-level message.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ModelProto {
    /// `ir_version = 1`.
    #[prost(int64, optional, tag = "1")]
    pub ir_version: Option<i64>,
    /// `producer_name = 2`.
    #[prost(string, optional, tag = "2")]
    pub producer_name: Option<String>,
    /// `producer_version = 3`.
    #[prost(string, optional, tag = "3")]
    pub producer_version: Option<String>,
    /// `graph = 7`.
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
}

/// `GraphProto`: nodes in topological order, constant tensors, inputs and outputs.
#[derive(Clone, PartialEq, prost::Message)]
pub struct GraphProto {
    /// `node = 1`.
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    /// `initializer = 5`.
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    /// `sparse_initializer = 15` (`SparseTensorProto`, kept as bytes: only its presence matters).
    #[prost(bytes = "vec", repeated, tag = "15")]
    pub sparse_initializer: Vec<Vec<u8>>,
    /// `input = 11`.
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    /// `output = 12`.
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

/// `NodeProto`: one operator call.
#[derive(Clone, PartialEq, prost::Message)]
pub struct NodeProto {
    /// `input = 1` (value names; an empty name is an omitted optional input).
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    /// `output = 2`.
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    /// `name = 3`.
    #[prost(string, optional, tag = "3")]
    pub name: Option<String>,
    /// `op_type = 4`.
    #[prost(string, optional, tag = "4")]
    pub op_type: Option<String>,
    /// `attribute = 5`.
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
    /// `domain = 7` (empty or `ai.onnx` for the standard operators).
    #[prost(string, optional, tag = "7")]
    pub domain: Option<String>,
}

/// `AttributeProto`: a named operator parameter (only the scalar kinds are declared).
#[derive(Clone, PartialEq, prost::Message)]
pub struct AttributeProto {
    /// `name = 1`.
    #[prost(string, optional, tag = "1")]
    pub name: Option<String>,
    /// `f = 2`.
    #[prost(float, optional, tag = "2")]
    pub f: Option<f32>,
    /// `i = 3`.
    #[prost(int64, optional, tag = "3")]
    pub i: Option<i64>,
    /// `s = 4` (a string attribute, e.g. `Gelu`'s `approximate`).
    #[prost(bytes = "vec", optional, tag = "4")]
    pub s: Option<Vec<u8>>,
    /// `type = 20` (`AttributeType`: 1 FLOAT, 2 INT, ...).
    #[prost(int32, optional, tag = "20")]
    pub r#type: Option<i32>,
    /// `ref_attr_name = 21` (only inside functions; set means "not a value").
    #[prost(string, optional, tag = "21")]
    pub ref_attr_name: Option<String>,
}

/// `AttributeProto.AttributeType.FLOAT`.
pub const ATTRIBUTE_FLOAT: i32 = 1;
/// `AttributeProto.AttributeType.INT`.
pub const ATTRIBUTE_INT: i32 = 2;
/// `AttributeProto.AttributeType.STRING`.
pub const ATTRIBUTE_STRING: i32 = 3;

/// `TensorProto`: a constant tensor (an initializer).
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorProto {
    /// `dims = 1`.
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    /// `data_type = 2` (`TensorProto.DataType`).
    #[prost(int32, optional, tag = "2")]
    pub data_type: Option<i32>,
    /// `segment = 3` (kept as bytes: a segmented tensor is rejected).
    #[prost(bytes = "vec", optional, tag = "3")]
    pub segment: Option<Vec<u8>>,
    /// `float_data = 4` (FLOAT when `raw_data` is absent).
    #[prost(float, repeated, tag = "4")]
    pub float_data: Vec<f32>,
    /// `int32_data = 5` (FLOAT16 and BFLOAT16 bit patterns when `raw_data` is absent).
    #[prost(int32, repeated, tag = "5")]
    pub int32_data: Vec<i32>,
    /// `name = 8`.
    #[prost(string, optional, tag = "8")]
    pub name: Option<String>,
    /// `raw_data = 9`: little-endian values, row-major.
    #[prost(bytes = "vec", optional, tag = "9")]
    pub raw_data: Option<Vec<u8>>,
    /// `double_data = 10` (DOUBLE when `raw_data` is absent).
    #[prost(double, repeated, tag = "10")]
    pub double_data: Vec<f64>,
    /// `external_data = 13` (`StringStringEntryProto`, kept as bytes: only presence matters).
    #[prost(bytes = "vec", repeated, tag = "13")]
    pub external_data: Vec<Vec<u8>>,
    /// `data_location = 14` (0 DEFAULT, 1 EXTERNAL).
    #[prost(int32, optional, tag = "14")]
    pub data_location: Option<i32>,
}

/// `TensorProto.DataType` values the reader names or converts.
pub mod data_type {
    /// `FLOAT`.
    pub const FLOAT: i32 = 1;
    /// `FLOAT16`.
    pub const FLOAT16: i32 = 10;
    /// `DOUBLE`.
    pub const DOUBLE: i32 = 11;
    /// `BFLOAT16`.
    pub const BFLOAT16: i32 = 16;

    /// The spec's name of a data type, for messages.
    pub fn name(t: i32) -> &'static str {
        const NAMES: [&str; 29] = [
            "UNDEFINED",
            "FLOAT",
            "UINT8",
            "INT8",
            "UINT16",
            "INT16",
            "INT32",
            "INT64",
            "STRING",
            "BOOL",
            "FLOAT16",
            "DOUBLE",
            "UINT32",
            "UINT64",
            "COMPLEX64",
            "COMPLEX128",
            "BFLOAT16",
            "FLOAT8E4M3FN",
            "FLOAT8E4M3FNUZ",
            "FLOAT8E5M2",
            "FLOAT8E5M2FNUZ",
            "UINT4",
            "INT4",
            "FLOAT4E2M1",
            "FLOAT8E8M0",
            "UINT2",
            "INT2",
            "FLOAT6E2M3",
            "FLOAT6E3M2",
        ];
        usize::try_from(t).ok().and_then(|i| NAMES.get(i)).copied().unwrap_or("unknown")
    }
}

/// `ValueInfoProto`: a graph input's or output's name and type.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ValueInfoProto {
    /// `name = 1`.
    #[prost(string, optional, tag = "1")]
    pub name: Option<String>,
    /// `type = 2`.
    #[prost(message, optional, tag = "2")]
    pub r#type: Option<TypeProto>,
}

/// `TypeProto`: only its `tensor_type = 1` member of the `value` oneof.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TypeProto {
    /// `tensor_type = 1`.
    #[prost(message, optional, tag = "1")]
    pub tensor_type: Option<TensorTypeProto>,
}

/// `TypeProto.Tensor`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorTypeProto {
    /// `elem_type = 1` (`TensorProto.DataType`).
    #[prost(int32, optional, tag = "1")]
    pub elem_type: Option<i32>,
    /// `shape = 2`.
    #[prost(message, optional, tag = "2")]
    pub shape: Option<TensorShapeProto>,
}

/// `TensorShapeProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorShapeProto {
    /// `dim = 1`.
    #[prost(message, repeated, tag = "1")]
    pub dim: Vec<Dimension>,
}

/// `TensorShapeProto.Dimension`: a size, a symbolic name, or neither (unknown).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Dimension {
    /// `dim_value = 1`.
    #[prost(int64, optional, tag = "1")]
    pub dim_value: Option<i64>,
    /// `dim_param = 2`.
    #[prost(string, optional, tag = "2")]
    pub dim_param: Option<String>,
}

/// The messages declared above, for [`decoded_size`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Msg {
    Model,
    Graph,
    Node,
    Attribute,
    Tensor,
    ValueInfo,
    Type,
    TensorType,
    Shape,
    Dimension,
}

/// How a declared field is held once decoded.
#[derive(Debug, Clone, Copy)]
enum Held {
    /// An optional message, inline in its parent.
    Message(Msg),
    /// A repeated message: one element of its `Vec` per occurrence.
    Messages(Msg),
    /// An optional string or bytes: its length on the heap.
    Text,
    /// A repeated string or bytes: a `Vec` element and its length.
    Texts,
    /// A repeated varint-encoded number of this many bytes per element (packed or not).
    Varints(usize),
    /// A repeated fixed-width number (float, double) of this many bytes, in the file as in memory.
    Fixed(usize),
    /// An optional number, or a field the decoder skips: nothing beyond its parent.
    Nothing,
}

impl Msg {
    /// Bytes of one decoded message (what a `Vec` element of it takes).
    fn size(self) -> usize {
        use std::mem::size_of;
        match self {
            Msg::Model => size_of::<ModelProto>(),
            Msg::Graph => size_of::<GraphProto>(),
            Msg::Node => size_of::<NodeProto>(),
            Msg::Attribute => size_of::<AttributeProto>(),
            Msg::Tensor => size_of::<TensorProto>(),
            Msg::ValueInfo => size_of::<ValueInfoProto>(),
            Msg::Type => size_of::<TypeProto>(),
            Msg::TensorType => size_of::<TensorTypeProto>(),
            Msg::Shape => size_of::<TensorShapeProto>(),
            Msg::Dimension => size_of::<Dimension>(),
        }
    }

    /// Field `tag` of this message as the declarations above hold it.
    fn field(self, tag: u64) -> Held {
        use Held::*;
        match (self, tag) {
            (Msg::Model, 2 | 3) => Text,
            (Msg::Model, 7) => Message(Msg::Graph),
            (Msg::Graph, 1) => Messages(Msg::Node),
            (Msg::Graph, 5) => Messages(Msg::Tensor),
            (Msg::Graph, 15) => Texts,
            (Msg::Graph, 11 | 12) => Messages(Msg::ValueInfo),
            (Msg::Node, 1 | 2) => Texts,
            (Msg::Node, 3 | 4 | 7) => Text,
            (Msg::Node, 5) => Messages(Msg::Attribute),
            (Msg::Attribute, 1 | 21) => Text,
            (Msg::Tensor, 1) => Varints(8),
            (Msg::Tensor, 5) => Varints(4),
            (Msg::Tensor, 4) => Fixed(4),
            (Msg::Tensor, 10) => Fixed(8),
            (Msg::Tensor, 3 | 8 | 9) => Text,
            (Msg::Tensor, 13) => Texts,
            (Msg::ValueInfo, 1) => Text,
            (Msg::ValueInfo, 2) => Message(Msg::Type),
            (Msg::Type, 1) => Message(Msg::TensorType),
            (Msg::TensorType, 2) => Message(Msg::Shape),
            (Msg::Shape, 1) => Messages(Msg::Dimension),
            (Msg::Dimension, 2) => Text,
            _ => Nothing,
        }
    }
}

/// Bytes the decoded [`ModelProto`] of `bytes` would take, at most (each repeated field's `Vec`
/// counted twice over, for the room it grows into), found by walking the wire format without
/// allocating. Protobuf lets two bytes stand for a message of a hundred (an empty `NodeProto`),
/// so a file of empty messages is found out here, before it is decoded. A malformed file
/// counts up to where it breaks (the decoder then says what is wrong).
pub fn decoded_size(bytes: &[u8]) -> usize {
    let mut total = Msg::Model.size();
    walk(bytes, Msg::Model, &mut total);
    total
}

/// Adds what the fields of one `msg` in `bytes` take to `total`; `None` where the wire format
/// breaks.
fn walk(mut bytes: &[u8], msg: Msg, total: &mut usize) -> Option<()> {
    let add = |total: &mut usize, n: usize| *total = total.saturating_add(n);
    while !bytes.is_empty() {
        let key = varint(&mut bytes)?;
        let (tag, wire) = (key >> 3, key & 7);
        let held = msg.field(tag);
        match wire {
            0 => {
                varint(&mut bytes)?;
                if let Held::Varints(n) = held {
                    add(total, 2 * n);
                }
            }
            1 | 5 => {
                bytes = bytes.get(if wire == 1 { 8 } else { 4 }..)?;
                if let Held::Fixed(n) = held {
                    add(total, 2 * n);
                }
            }
            2 => {
                let len = usize::try_from(varint(&mut bytes)?).ok()?;
                let (body, rest) = bytes.split_at_checked(len)?;
                bytes = rest;
                match held {
                    Held::Message(m) => walk(body, m, total)?,
                    Held::Messages(m) => {
                        add(total, 2 * m.size());
                        walk(body, m, total)?;
                    }
                    Held::Text => add(total, len),
                    Held::Texts => add(total, 2 * std::mem::size_of::<Vec<u8>>() + len),
                    // Packed: one number per varint (a byte without its high bit ends one).
                    Held::Varints(n) => add(total, 2 * n * body.iter().filter(|&&b| b < 0x80).count()),
                    Held::Fixed(_) => add(total, 2 * len),
                    Held::Nothing => {}
                }
            }
            // Groups (deprecated, never in ONNX): stop counting and leave them to the decoder.
            _ => return None,
        }
    }
    Some(())
}

/// Reads a base-128 varint from the front of `bytes`.
fn varint(bytes: &mut &[u8]) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let (&b, rest) = bytes.split_first()?;
        *bytes = rest;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}
