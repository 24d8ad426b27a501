//! A safe reader of Python pickles: the data, never the code.
//!
//! [`parse`] runs the pickle stack machine over the opcodes that `torch.save`, `cloudpickle`,
//! `pickle` (protocols 2 to 5) and numpy emit for state dicts and small objects, and returns an
//! inert [`Value`] tree. Nothing is ever imported or called: `GLOBAL`/`STACK_GLOBAL` become
//! [`Value::Global`] (a module and a name), `REDUCE`/`NEWOBJ` become a [`Value::Object`] holding
//! the callable and its arguments, `BUILD` stores the state in that object, and a persistent id
//! (`BINPERSID`) becomes [`Value::Persistent`]. The caller interprets objects by their class
//! name ([`Object::class`]); [`Value::ndarray`] decodes numpy arrays and scalars.
//!
//! Shared references (memo `GET`s) are resolved when the tree is built, so the same object may
//! appear more than once; a cycle or nesting deeper than [`MAX_DEPTH`] is rejected, as is a tree
//! of more than [`MAX_VALUES`] values or more than [`MAX_EXPANSION`] times the input's bytes in
//! strings. Every error names the file and the byte offset of the opcode.
//!
//! Memory is bounded whatever the input: the machine holds at most [`MAX_OBJECTS`] objects
//! (about 64 bytes each), [`MAX_REFERENCES`] references to them on its stack and in containers
//! (8 bytes each) and [`MAX_MEMO`] memo entries, each cap checked before the object is made, so
//! a flood of one-byte opcodes (30 million `EMPTY_LIST`s) fails at the cap, with tens of
//! megabytes in use, instead of 100 bytes per input byte. The pickles read here (state dicts,
//! `VecNormalize` statistics, stable-baselines3's spaces) use thousands of objects.
//!
//! ```
//! use embex_io::pickle::{self, Value};
//! use std::path::Path;
//! // pickle.dumps({"gamma": 0.99, "shape": (3,)}, protocol=4)
//! let bytes = b"\x80\x04\x95\x22\x00\x00\x00\x00\x00\x00\x00}\x94(\x8c\x05gamma\x94G?\xef\xae\x14z\xe1G\xae\x8c\x05shape\x94K\x03\x85\x94u.";
//! let v = pickle::parse(Path::new("x.pkl"), bytes)?;
//! assert_eq!(v.get("gamma").and_then(Value::as_f64), Some(0.99));
//! assert_eq!(v.get("shape"), Some(&Value::Tuple(vec![Value::Int(3)])));
//! # Ok::<(), embex_io::Error>(())
//! ```

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::Path;

/// Deepest nesting of containers and objects accepted.
pub const MAX_DEPTH: usize = 200;
/// The built tree may hold at most this many bytes of strings and bytes per input byte, plus
/// 4096 (memo references can repeat one string many times).
pub const MAX_EXPANSION: usize = 16;
/// Most memo entries accepted.
pub const MAX_MEMO: usize = 1 << 18;
/// Most objects (values, containers, calls) the stack machine makes.
pub const MAX_OBJECTS: usize = 1 << 20;
/// Most references the stack machine pushes (objects made, memo `GET`s, `DUP`s).
pub const MAX_REFERENCES: usize = 1 << 22;
/// Most values in the built tree (a value reached through several references counts each time).
pub const MAX_VALUES: usize = 1 << 20;

/// A pickled value, inert.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// An integer that fits in 64 bits.
    Int(i64),
    /// A longer integer: little-endian two's-complement bytes, as pickled.
    BigInt(Vec<u8>),
    /// A float.
    Float(f64),
    /// A `str` (also protocol-0/1 byte strings, read as Latin-1).
    Str(String),
    /// `bytes` or `bytearray`.
    Bytes(Vec<u8>),
    /// A list.
    List(Vec<Value>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A dict, in insertion order (keys may repeat if the pickle repeats them; the last wins).
    Dict(Vec<(Value, Value)>),
    /// A set or frozenset.
    Set(Vec<Value>),
    /// A global reference (`module.name`), never imported.
    Global {
        /// The module, e.g. `collections`.
        module: String,
        /// The name, e.g. `OrderedDict`.
        name: String,
    },
    /// The result of calling something (`REDUCE`, `NEWOBJ`), not computed.
    Object(Box<Object>),
    /// A persistent id (`BINPERSID`), e.g. torch's storage tuples.
    Persistent(Box<Value>),
}

/// A call the pickle asked for, recorded instead of made.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// What would be called: usually a [`Value::Global`].
    pub callable: Value,
    /// Its positional arguments (normally a tuple).
    pub args: Value,
    /// Keyword arguments (`NEWOBJ_EX`), if any.
    pub kwargs: Option<Value>,
    /// The state given by `BUILD`, if any (the last one).
    pub state: Option<Value>,
    /// Items appended to the object (`APPEND`/`APPENDS`).
    pub list_items: Vec<Value>,
    /// Items set on the object (`SETITEM`/`SETITEMS`), e.g. an `OrderedDict`'s entries.
    pub dict_items: Vec<(Value, Value)>,
}

impl Object {
    /// `(module, name)` of the callable when it is a global.
    pub fn class(&self) -> Option<(&str, &str)> {
        match &self.callable {
            Value::Global { module, name } => Some((module, name)),
            _ => None,
        }
    }

    /// The positional arguments as a slice (empty unless they are a tuple or list).
    pub fn arg_list(&self) -> &[Value] {
        match &self.args {
            Value::Tuple(v) | Value::List(v) => v,
            _ => &[],
        }
    }
}

/// A numpy array (or scalar, with an empty shape) decoded from a pickle.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// The numpy type string without byte order, e.g. `f4`, `f8`, `i8`, `u1`, `b1`.
    pub dtype: String,
    /// The shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// The values in C (row-major) order, converted to f64 (exact for every accepted dtype
    /// except 64-bit integers beyond 2^53).
    pub data: Vec<f64>,
}

impl NdArray {
    /// The values as f32 (exact for `f4`/`f2` data).
    pub fn to_f32(&self) -> Vec<f32> {
        self.data.iter().map(|&v| v as f32).collect()
    }
}

impl Value {
    /// A short name of the kind of value, for messages.
    pub fn kind(&self) -> String {
        match self {
            Value::None => "None".into(),
            Value::Bool(_) => "bool".into(),
            Value::Int(_) | Value::BigInt(_) => "int".into(),
            Value::Float(_) => "float".into(),
            Value::Str(_) => "str".into(),
            Value::Bytes(_) => "bytes".into(),
            Value::List(_) => "list".into(),
            Value::Tuple(_) => "tuple".into(),
            Value::Dict(_) => "dict".into(),
            Value::Set(_) => "set".into(),
            Value::Global { module, name } => format!("global {module}.{name}"),
            Value::Object(o) => match o.class() {
                Some((m, n)) => format!("{m}.{n} object"),
                None => "object".into(),
            },
            Value::Persistent(_) => "persistent id".into(),
        }
    }

    /// The entries of a dict, or of a dict-like object (`OrderedDict(...)` with set items).
    pub fn as_dict(&self) -> Option<&[(Value, Value)]> {
        match self {
            Value::Dict(d) => Some(d),
            Value::Object(o) if !o.dict_items.is_empty() || o.list_items.is_empty() => match o.class() {
                Some(("collections", "OrderedDict")) | Some(("builtins", "dict")) => Some(&o.dict_items),
                _ => None,
            },
            _ => None,
        }
    }

    /// The value under a string key of a dict (see [`Value::as_dict`]) or of an object's
    /// `BUILD` state dict (its attributes); the last occurrence wins.
    pub fn get(&self, key: &str) -> Option<&Value> {
        let entries = match self {
            Value::Object(o) => match self.as_dict() {
                Some(d) => d,
                None => o.state.as_ref().and_then(Value::as_dict)?,
            },
            other => other.as_dict()?,
        };
        entries.iter().rev().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v)
    }

    /// The string, if a `str`.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The integer, if an int (or bool).
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(i64::from(*b)),
            _ => None,
        }
    }

    /// The number, if a float or an int (or a numpy scalar of a numeric dtype).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            Value::Object(_) => match self.ndarray(Path::new("")) {
                Ok(a) if a.shape.is_empty() => a.data.first().copied(),
                _ => None,
            },
            _ => None,
        }
    }

    /// The items of a tuple or a list.
    pub fn as_seq(&self) -> Option<&[Value]> {
        match self {
            Value::Tuple(v) | Value::List(v) => Some(v),
            _ => None,
        }
    }

    /// The bytes of a `bytes` value, or of protocol 2's `_codecs.encode(str, "latin1")`.
    pub fn as_bytes(&self) -> Option<std::borrow::Cow<'_, [u8]>> {
        match self {
            Value::Bytes(b) => Some(std::borrow::Cow::Borrowed(b)),
            Value::Object(o) if o.class() == Some(("_codecs", "encode")) => match o.arg_list() {
                [Value::Str(s), Value::Str(enc)] if enc == "latin1" || enc == "latin-1" => s
                    .chars()
                    .map(|c| u8::try_from(u32::from(c)).ok())
                    .collect::<Option<Vec<u8>>>()
                    .map(std::borrow::Cow::Owned),
                _ => None,
            },
            _ => None,
        }
    }

    /// The object, if this is one.
    pub fn as_object(&self) -> Option<&Object> {
        match self {
            Value::Object(o) => Some(o),
            _ => None,
        }
    }

    /// Decodes a numpy array (`numpy[._]core.multiarray._reconstruct` + `BUILD` state) or a
    /// numpy scalar (`numpy[._]core.multiarray.scalar`) of a bool, integer or float dtype;
    /// `path` names the file in errors.
    pub fn ndarray(&self, path: &Path) -> Result<NdArray> {
        let err = |m: String| Error::file(path, m);
        let o =
            self.as_object().ok_or_else(|| err(format!("expected a numpy array, found {}", self.kind())))?;
        let (module, name) = o.class().unwrap_or(("", ""));
        let numpy_module = matches!(module, "numpy.core.multiarray" | "numpy._core.multiarray");
        if numpy_module && name == "scalar" {
            let [dtype, data] = o.arg_list() else {
                return Err(err("numpy scalar: expected (dtype, bytes) arguments".into()));
            };
            let (dtype, little) = numpy_dtype(path, dtype)?;
            let Some(bytes) = data.as_bytes() else {
                return Err(err(format!(
                    "numpy scalar of dtype {dtype}: data is {}, expected bytes",
                    data.kind()
                )));
            };
            let data = decode_numbers(path, &dtype, little, &bytes, 1)?;
            return Ok(NdArray { dtype, shape: Vec::new(), data });
        }
        let numeric_module = matches!(module, "numpy.core.numeric" | "numpy._core.numeric");
        if numeric_module && name == "_frombuffer" {
            // Protocol 5: _frombuffer(buffer, dtype, shape, order).
            let [data, dtype, shape, order] = o.arg_list() else {
                return Err(
                    err("numpy _frombuffer: expected (buffer, dtype, shape, order) arguments".into()),
                );
            };
            let fortran = order.as_str() == Some("F");
            return finish_array(path, shape, dtype, fortran, data);
        }
        if !(numpy_module && name == "_reconstruct") {
            return Err(err(format!("expected a numpy array, found {}", self.kind())));
        }
        let state = o
            .state
            .as_ref()
            .and_then(Value::as_seq)
            .ok_or_else(|| err("numpy array without its state".into()))?;
        // (version, shape, dtype, is_fortran, data); version 1 since numpy 1.0, absent before.
        let fields = match state {
            [_, rest @ ..] if rest.len() == 4 => rest,
            other if other.len() == 4 => other,
            _ => return Err(err(format!("numpy array state has {} fields, expected 5", state.len()))),
        };
        let [shape, dtype, fortran, data] = fields else { unreachable!("length checked above") };
        finish_array(path, shape, dtype, fortran.as_i64() == Some(1), data)
    }
}

/// An array from its pickled shape, dtype, order and data.
fn finish_array(path: &Path, shape: &Value, dtype: &Value, fortran: bool, data: &Value) -> Result<NdArray> {
    let err = |m: String| Error::file(path, m);
    let shape = shape
        .as_seq()
        .ok_or_else(|| err("numpy array shape is not a tuple".into()))?
        .iter()
        .map(|d| d.as_i64().and_then(|d| usize::try_from(d).ok()))
        .collect::<Option<Vec<usize>>>()
        .ok_or_else(|| err("numpy array shape has a negative or non-integer dimension".into()))?;
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| err(format!("numpy array shape {shape:?} is too large")))?;
    let (dtype, little) = numpy_dtype(path, dtype)?;
    let Some(bytes) = data.as_bytes() else {
        return Err(err(format!("numpy array of dtype {dtype}: data is {}, expected bytes", data.kind())));
    };
    let mut values = decode_numbers(path, &dtype, little, &bytes, count)?;
    if fortran && shape.len() > 1 {
        values = fortran_to_c(&shape, &values);
    }
    Ok(NdArray { dtype, shape, data: values })
}

/// `numpy.dtype(str, ...)` with its `BUILD` state: (type string such as `f4`, little-endian?).
fn numpy_dtype(path: &Path, v: &Value) -> Result<(String, bool)> {
    let o = v
        .as_object()
        .filter(|o| matches!(o.class(), Some(("numpy", "dtype"))))
        .ok_or_else(|| Error::file(path, format!("expected a numpy.dtype, found {}", v.kind())))?;
    let code = o.arg_list().first().and_then(Value::as_str).unwrap_or("");
    let order = o.state.as_ref().and_then(Value::as_seq).and_then(|s| s.get(1)).and_then(Value::as_str);
    let little = match order {
        Some(">") => false,
        Some("<" | "|" | "=") | None => true,
        Some(other) => return Err(Error::file(path, format!("numpy dtype {code}: byte order '{other}'"))),
    };
    Ok((code.to_string(), little))
}

/// `count` numbers of numpy type `dtype` from `bytes`.
fn decode_numbers(path: &Path, dtype: &str, little: bool, bytes: &[u8], count: usize) -> Result<Vec<f64>> {
    let size = match dtype {
        "b1" | "u1" | "i1" => 1,
        "f2" | "i2" | "u2" => 2,
        "f4" | "i4" | "u4" => 4,
        "f8" | "i8" | "u8" => 8,
        other => {
            return Err(Error::file(
                path,
                format!("numpy dtype '{other}' is not supported (bool, integer and float dtypes are)"),
            ));
        }
    };
    if count.checked_mul(size) != Some(bytes.len()) {
        return Err(Error::file(
            path,
            format!(
                "numpy array of {count} x {dtype} needs {} bytes, found {}",
                count.saturating_mul(size),
                bytes.len()
            ),
        ));
    }
    let word = |c: &[u8]| -> [u8; 8] {
        let mut w = [0u8; 8];
        if little {
            w[..c.len()].copy_from_slice(c);
        } else {
            for (i, b) in c.iter().rev().enumerate() {
                w[i] = *b;
            }
        }
        w
    };
    Ok(bytes
        .chunks_exact(size)
        .map(|c| {
            let w = word(c);
            match dtype {
                "b1" | "u1" => f64::from(w[0]),
                "i1" => f64::from(w[0] as i8),
                "f2" => f64::from(half::f16::from_le_bytes([w[0], w[1]]).to_f32()),
                "i2" => f64::from(i16::from_le_bytes([w[0], w[1]])),
                "u2" => f64::from(u16::from_le_bytes([w[0], w[1]])),
                "f4" => f64::from(f32::from_le_bytes([w[0], w[1], w[2], w[3]])),
                "i4" => f64::from(i32::from_le_bytes([w[0], w[1], w[2], w[3]])),
                "u4" => f64::from(u32::from_le_bytes([w[0], w[1], w[2], w[3]])),
                "f8" => f64::from_le_bytes(w),
                "i8" => i64::from_le_bytes(w) as f64,
                _ => u64::from_le_bytes(w) as f64,
            }
        })
        .collect())
}

/// Column-major values of `shape` reordered to row-major.
fn fortran_to_c(shape: &[usize], values: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; values.len()];
    let mut index = vec![0usize; shape.len()];
    for slot in out.iter_mut() {
        // Fortran offset of the current C-order index.
        let mut off = 0;
        let mut stride = 1;
        for (i, &d) in index.iter().zip(shape) {
            off += i * stride;
            stride *= d;
        }
        *slot = values[off];
        for (i, &d) in index.iter_mut().zip(shape).rev() {
            *i += 1;
            if *i < d {
                break;
            }
            *i = 0;
        }
    }
    out
}

/// One node of the machine's arena; containers refer to other nodes by index, so shared and
/// cyclic references cost nothing until the tree is built.
enum Node {
    Atom(Value),
    List(Vec<usize>),
    Tuple(Vec<usize>),
    Dict(Vec<(usize, usize)>),
    Set(Vec<usize>),
    /// Boxed: the rarest node is the largest, and the others stay half its size.
    Object(Box<ObjectNode>),
    Persistent(usize),
}

/// A call recorded by the machine (see [`Object`]), by node index.
struct ObjectNode {
    callable: usize,
    args: usize,
    kwargs: Option<usize>,
    state: Option<usize>,
    list: Vec<usize>,
    dict: Vec<(usize, usize)>,
}

/// Parses a pickle into a [`Value`] (see the module doc); `path` names the file in errors.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Value> {
    let mut m = Machine {
        path,
        bytes,
        pos: 0,
        op_at: 0,
        arena: Vec::new(),
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        references: 0,
    };
    let root = m.run()?;
    let mut budget =
        Budget { values: MAX_VALUES, bytes: bytes.len().saturating_mul(MAX_EXPANSION).saturating_add(4096) };
    m.build(root, 0, &mut budget)
}

/// What the built tree may still take: values, and bytes of strings and bytes.
struct Budget {
    values: usize,
    bytes: usize,
}

struct Machine<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    op_at: usize,
    arena: Vec<Node>,
    stack: Vec<usize>,
    marks: Vec<usize>,
    memo: HashMap<u64, usize>,
    /// References pushed so far (at most [`MAX_REFERENCES`]).
    references: usize,
}

impl Machine<'_> {
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::file(self.path, format!("pickle: {msg} (opcode at byte {})", self.op_at))
    }

    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| self.err("truncated"))?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    fn len_of(&mut self, n: u64) -> Result<usize> {
        usize::try_from(n).map_err(|_| self.err("length too large"))
    }

    fn line(&mut self) -> Result<String> {
        let rest = &self.bytes[self.pos..];
        let end =
            rest.iter().position(|&b| b == b'\n').ok_or_else(|| self.err("truncated (no end of line)"))?;
        let s = std::str::from_utf8(&rest[..end]).map_err(|_| self.err("line is not UTF-8"))?.to_string();
        self.pos += end + 1;
        Ok(s)
    }

    fn utf8(&self, b: &[u8]) -> Result<String> {
        String::from_utf8(b.to_vec()).map_err(|_| self.err("string is not valid UTF-8"))
    }

    fn node(&mut self, n: Node) -> Result<usize> {
        if self.arena.len() >= MAX_OBJECTS {
            return Err(self.err(format!("more than {MAX_OBJECTS} objects")));
        }
        self.arena.push(n);
        Ok(self.arena.len() - 1)
    }

    fn push(&mut self, n: Node) -> Result<()> {
        let i = self.node(n)?;
        self.push_ref(i)
    }

    /// Pushes a reference to node `i`, counted against [`MAX_REFERENCES`].
    fn push_ref(&mut self, i: usize) -> Result<()> {
        if self.references >= MAX_REFERENCES {
            return Err(self.err(format!("more than {MAX_REFERENCES} references")));
        }
        self.references += 1;
        self.stack.push(i);
        Ok(())
    }

    fn atom(&mut self, v: Value) -> Result<()> {
        self.push(Node::Atom(v))
    }

    fn pop(&mut self) -> Result<usize> {
        if self.marks.last().is_some_and(|&m| m >= self.stack.len()) {
            return Err(self.err("stack underflow (reached a MARK)"));
        }
        self.stack.pop().ok_or_else(|| self.err("stack underflow"))
    }

    fn top(&self) -> Result<usize> {
        match (self.stack.last(), self.marks.last()) {
            (Some(_), Some(&m)) if m >= self.stack.len() => Err(self.err("stack underflow (reached a MARK)")),
            (Some(&t), _) => Ok(t),
            (None, _) => Err(self.err("stack underflow")),
        }
    }

    fn pop_mark(&mut self) -> Result<Vec<usize>> {
        let m = self.marks.pop().ok_or_else(|| self.err("no MARK on the stack"))?;
        Ok(self.stack.split_off(m))
    }

    fn put(&mut self, key: u64) -> Result<()> {
        let top = self.top()?;
        if self.memo.len() >= MAX_MEMO && !self.memo.contains_key(&key) {
            return Err(self.err(format!("more than {MAX_MEMO} memo entries")));
        }
        self.memo.insert(key, top);
        Ok(())
    }

    fn get(&mut self, key: u64) -> Result<()> {
        let i = *self.memo.get(&key).ok_or_else(|| self.err(format!("memo key {key} was never stored")))?;
        self.push_ref(i)
    }

    fn global_str(&self, i: usize) -> Result<String> {
        match &self.arena[i] {
            Node::Atom(Value::Str(s)) => Ok(s.clone()),
            _ => Err(self.err("STACK_GLOBAL needs two strings")),
        }
    }

    fn append(&mut self, target: usize, items: Vec<usize>) -> Result<()> {
        match &mut self.arena[target] {
            Node::List(v) | Node::Set(v) => v.extend(items),
            Node::Object(o) => o.list.extend(items),
            _ => return Err(self.err("APPEND to something that is not a list")),
        }
        Ok(())
    }

    fn set_items(&mut self, target: usize, items: Vec<usize>) -> Result<()> {
        if !items.len().is_multiple_of(2) {
            return Err(self.err("SETITEMS with an odd number of items"));
        }
        let pairs = items.chunks_exact(2).map(|c| (c[0], c[1]));
        match &mut self.arena[target] {
            Node::Dict(d) => d.extend(pairs),
            Node::Object(o) => o.dict.extend(pairs),
            _ => return Err(self.err("SETITEM on something that is not a dict")),
        }
        Ok(())
    }

    fn object(&mut self, callable: usize, args: usize, kwargs: Option<usize>) -> Result<()> {
        let o = ObjectNode { callable, args, kwargs, state: None, list: Vec::new(), dict: Vec::new() };
        self.push(Node::Object(Box::new(o)))
    }

    /// Runs to `STOP` and returns the root node.
    fn run(&mut self) -> Result<usize> {
        loop {
            self.op_at = self.pos;
            let Some(&op) = self.bytes.get(self.pos) else {
                return Err(self.err("truncated (no STOP opcode)"));
            };
            self.pos += 1;
            match op {
                0x80 => {
                    let v = self.u8()?;
                    if v > 5 {
                        return Err(self.err(format!("unsupported protocol {v}")));
                    }
                }
                0x95 => {
                    self.u64()?;
                }
                b'.' => {
                    let root = self.pop()?;
                    return Ok(root);
                }
                b'(' => self.marks.push(self.stack.len()),
                b'0' => {
                    self.pop()?;
                }
                b'1' => {
                    self.pop_mark()?;
                }
                b'2' => {
                    let t = self.top()?;
                    self.push_ref(t)?;
                }
                b'N' => self.atom(Value::None)?,
                0x88 => self.atom(Value::Bool(true))?,
                0x89 => self.atom(Value::Bool(false))?,
                b'J' => {
                    let v = self.u32()? as i32;
                    self.atom(Value::Int(i64::from(v)))?;
                }
                b'K' => {
                    let v = self.u8()?;
                    self.atom(Value::Int(i64::from(v)))?;
                }
                b'M' => {
                    let b = self.take(2)?;
                    let v = u16::from_le_bytes([b[0], b[1]]);
                    self.atom(Value::Int(i64::from(v)))?;
                }
                b'I' => {
                    let line = self.line()?;
                    let v = match line.as_str() {
                        "00" => Value::Bool(false),
                        "01" => Value::Bool(true),
                        s => Value::Int(
                            s.parse().map_err(|_| self.err(format!("INT '{s}' is not an integer")))?,
                        ),
                    };
                    self.atom(v)?;
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a { u64::from(self.u8()?) } else { u64::from(self.u32()?) };
                    let n = self.len_of(n)?;
                    let b = self.take(n)?.to_vec();
                    self.atom(long_value(b))?;
                }
                b'G' => {
                    let b = self.take(8)?;
                    let v = f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
                    self.atom(Value::Float(v))?;
                }
                b'X' | 0x8c | 0x8d => {
                    let n = match op {
                        b'X' => u64::from(self.u32()?),
                        0x8c => u64::from(self.u8()?),
                        _ => self.u64()?,
                    };
                    let n = self.len_of(n)?;
                    let b = self.take(n)?.to_vec();
                    let s = self.utf8(&b)?;
                    self.atom(Value::Str(s))?;
                }
                b'T' | b'U' => {
                    let n = if op == b'T' { u64::from(self.u32()?) } else { u64::from(self.u8()?) };
                    let n = self.len_of(n)?;
                    let s = self.take(n)?.iter().map(|&b| char::from(b)).collect();
                    self.atom(Value::Str(s))?;
                }
                b'B' | b'C' | 0x8e | 0x96 => {
                    let n = match op {
                        b'B' => u64::from(self.u32()?),
                        b'C' => u64::from(self.u8()?),
                        _ => self.u64()?,
                    };
                    let n = self.len_of(n)?;
                    let b = self.take(n)?.to_vec();
                    self.atom(Value::Bytes(b))?;
                }
                b'}' => self.push(Node::Dict(Vec::new()))?,
                b']' => self.push(Node::List(Vec::new()))?,
                b')' => self.push(Node::Tuple(Vec::new()))?,
                0x8f => self.push(Node::Set(Vec::new()))?,
                b'd' => {
                    let items = self.pop_mark()?;
                    let d = self.node(Node::Dict(Vec::new()))?;
                    self.set_items(d, items)?;
                    self.push_ref(d)?;
                }
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Node::List(items))?;
                }
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Node::Tuple(items))?;
                }
                0x91 => {
                    let items = self.pop_mark()?;
                    self.push(Node::Set(items))?;
                }
                0x85..=0x87 => {
                    let n = usize::from(op - 0x84);
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop()?);
                    }
                    items.reverse();
                    self.push(Node::Tuple(items))?;
                }
                b'a' => {
                    let item = self.pop()?;
                    let target = self.top()?;
                    self.append(target, vec![item])?;
                }
                b'e' | 0x90 => {
                    let items = self.pop_mark()?;
                    let target = self.top()?;
                    self.append(target, items)?;
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let target = self.top()?;
                    self.set_items(target, vec![k, v])?;
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    let target = self.top()?;
                    self.set_items(target, items)?;
                }
                b'p' => {
                    let line = self.line()?;
                    let key = line.parse().map_err(|_| self.err(format!("PUT key '{line}'")))?;
                    self.put(key)?;
                }
                b'q' => {
                    let k = self.u8()?;
                    self.put(u64::from(k))?;
                }
                b'r' => {
                    let k = self.u32()?;
                    self.put(u64::from(k))?;
                }
                0x94 => {
                    let k = self.memo.len() as u64;
                    self.put(k)?;
                }
                b'g' => {
                    let line = self.line()?;
                    let key = line.parse().map_err(|_| self.err(format!("GET key '{line}'")))?;
                    self.get(key)?;
                }
                b'h' => {
                    let k = self.u8()?;
                    self.get(u64::from(k))?;
                }
                b'j' => {
                    let k = self.u32()?;
                    self.get(u64::from(k))?;
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    self.atom(Value::Global { module, name })?;
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (module, name) = (self.global_str(module)?, self.global_str(name)?);
                    self.atom(Value::Global { module, name })?;
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    self.object(callable, args, None)?;
                }
                0x92 => {
                    let kwargs = self.pop()?;
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    self.object(callable, args, Some(kwargs))?;
                }
                b'b' => {
                    let s = self.pop()?;
                    let target = self.top()?;
                    match &mut self.arena[target] {
                        Node::Object(o) => o.state = Some(s),
                        _ => return Err(self.err("BUILD on something that is not an object")),
                    }
                }
                b'Q' => {
                    let pid = self.pop()?;
                    self.push(Node::Persistent(pid))?;
                }
                other => return Err(self.err(format!("unsupported opcode 0x{other:02x}"))),
            }
        }
    }

    /// The value of node `i`, resolving shared references, within `budget`.
    fn build(&self, i: usize, depth: usize, budget: &mut Budget) -> Result<Value> {
        if depth > MAX_DEPTH {
            return Err(Error::file(
                self.path,
                format!("pickle: nested deeper than {MAX_DEPTH} levels (or cyclic)"),
            ));
        }
        let bytes = match &self.arena[i] {
            Node::Atom(Value::Str(s)) => s.len(),
            Node::Atom(Value::Bytes(b) | Value::BigInt(b)) => b.len(),
            _ => 0,
        };
        budget.values = budget.values.checked_sub(1).ok_or_else(|| {
            Error::file(self.path, format!("pickle: the value has more than {MAX_VALUES} parts"))
        })?;
        budget.bytes = budget.bytes.checked_sub(bytes).ok_or_else(|| {
            Error::file(
                self.path,
                format!(
                    "pickle: the value holds more than {MAX_EXPANSION} times the file's bytes in strings"
                ),
            )
        })?;
        let d = depth + 1;
        let seq = |v: &[usize], budget: &mut Budget| {
            v.iter().map(|&j| self.build(j, d, budget)).collect::<Result<Vec<_>>>()
        };
        let pairs = |v: &[(usize, usize)], budget: &mut Budget| {
            v.iter()
                .map(|&(k, x)| Ok((self.build(k, d, budget)?, self.build(x, d, budget)?)))
                .collect::<Result<Vec<_>>>()
        };
        Ok(match &self.arena[i] {
            Node::Atom(v) => v.clone(),
            Node::List(v) => Value::List(seq(v, budget)?),
            Node::Tuple(v) => Value::Tuple(seq(v, budget)?),
            Node::Set(v) => Value::Set(seq(v, budget)?),
            Node::Dict(v) => Value::Dict(pairs(v, budget)?),
            Node::Persistent(p) => Value::Persistent(Box::new(self.build(*p, d, budget)?)),
            Node::Object(o) => Value::Object(Box::new(Object {
                callable: self.build(o.callable, d, budget)?,
                args: self.build(o.args, d, budget)?,
                kwargs: o.kwargs.map(|k| self.build(k, d, budget)).transpose()?,
                state: o.state.map(|s| self.build(s, d, budget)).transpose()?,
                list_items: seq(&o.list, budget)?,
                dict_items: pairs(&o.dict, budget)?,
            })),
        })
    }
}

/// A `LONG1`/`LONG4` integer: an [`Value::Int`] when it fits in 64 bits.
fn long_value(b: Vec<u8>) -> Value {
    if b.len() <= 8 {
        let fill = if b.last().is_some_and(|&x| x & 0x80 != 0) { 0xff } else { 0 };
        let mut w = [fill; 8];
        w[..b.len()].copy_from_slice(&b);
        Value::Int(i64::from_le_bytes(w))
    } else {
        Value::BigInt(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(b: &[u8]) -> Result<Value> {
        parse(Path::new("t.pkl"), b)
    }

    #[test]
    fn shared_reference_sees_later_mutation() {
        // l = []; d = {"a": l, "b": l}; then l.append(1) after d was built
        let bytes = b"\x80\x02]q\x00}q\x01(X\x01\x00\x00\x00ah\x00X\x01\x00\x00\x00bh\x00uh\x00K\x01a0.";
        let v = p(bytes).unwrap();
        let l = Value::List(vec![Value::Int(1)]);
        assert_eq!(v, Value::Dict(vec![(Value::Str("a".into()), l.clone()), (Value::Str("b".into()), l)]));
    }

    #[test]
    fn long1_signs() {
        assert_eq!(long_value(vec![0xff]), Value::Int(-1));
        assert_eq!(long_value(vec![0x00, 0x01]), Value::Int(256));
        assert_eq!(long_value(vec![]), Value::Int(0));
    }

    #[test]
    fn unknown_opcode_names_offset() {
        let e = p(b"\x80\x02K\x01\xff.").unwrap_err();
        assert_eq!(e.to_string(), "t.pkl: pickle: unsupported opcode 0xff (opcode at byte 4)");
    }

    #[test]
    fn cycles_are_rejected() {
        // l = []; l.append(l)
        let e = p(b"\x80\x02]q\x00h\x00a.").unwrap_err();
        assert!(e.to_string().contains("nested deeper"), "{e}");
    }

    /// Floods of one-byte opcodes stop at the caps, before their objects are made; an object
    /// takes at most 64 bytes (the module doc's bound).
    #[test]
    fn floods_stop_at_the_caps() {
        assert!(std::mem::size_of::<Node>() <= 64, "{}", std::mem::size_of::<Node>());
        let flood = |head: &[u8], op: &[u8], n: usize| [head, &op.repeat(n), b"."].concat();
        let e = p(&flood(b"\x80\x04", b"]", MAX_OBJECTS + 1)).unwrap_err();
        assert!(e.message.contains(&format!("more than {MAX_OBJECTS} objects")), "{e}");
        let e = p(&flood(b"\x80\x04N", b"2", MAX_REFERENCES)).unwrap_err();
        assert!(e.message.contains(&format!("more than {MAX_REFERENCES} references")), "{e}");
        let e = p(&flood(b"\x80\x04N", b"\x94", MAX_MEMO + 1)).unwrap_err();
        assert!(e.message.contains(&format!("more than {MAX_MEMO} memo entries")), "{e}");
    }

    /// Shared references that would build a tree of billions of values (a list of 64 copies of
    /// a list of 64 copies of ...) fail at [`MAX_VALUES`].
    #[test]
    fn shared_reference_bombs_stop_at_max_values() {
        let mut b = b"\x80\x04N\x94".to_vec(); // memo 0 = None
        for level in 0..8u8 {
            b.push(b'(');
            b.extend(std::iter::repeat_n([b'h', level], 64).flatten());
            b.extend_from_slice(b"l\x94"); // memo level + 1 = [previous] * 64
        }
        b.push(b'.');
        let e = p(&b).unwrap_err();
        assert!(e.message.contains(&format!("more than {MAX_VALUES} parts")), "{e}");
        // One string of 64 KiB repeated 1024 times: more than 16 times the file in strings.
        let mut b = b"\x80\x04\x8d\x00\x00\x01\x00\x00\x00\x00\x00".to_vec();
        b.extend(std::iter::repeat_n(b'a', 1 << 16));
        b.extend_from_slice(b"\x94(");
        b.extend(std::iter::repeat_n(*b"h\x00", 1024).flatten());
        b.extend_from_slice(b"l.");
        let e = p(&b).unwrap_err();
        assert!(e.message.contains("times the file's bytes in strings"), "{e}");
    }

    #[test]
    fn truncated() {
        let e = p(b"\x80\x02X\x05\x00\x00\x00ab").unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        assert!(p(b"\x80\x02K\x01").unwrap_err().to_string().contains("no STOP"));
    }

    #[test]
    fn fortran_order() {
        // [[1, 2, 3], [4, 5, 6]] stored column-major: 1 4 2 5 3 6
        assert_eq!(fortran_to_c(&[2, 3], &[1., 4., 2., 5., 3., 6.]), vec![1., 2., 3., 4., 5., 6.]);
    }

    #[test]
    fn python_pickles_of_numpy_and_builtins() {
        // Made by tools/pickle_fixtures.py; the values are in fixtures/pickle/meta.json.
        for bytes in [
            &include_bytes!("../../fixtures/pickle/mixed_p2.pkl")[..],
            include_bytes!("../../fixtures/pickle/mixed_p4.pkl"),
            include_bytes!("../../fixtures/pickle/mixed_p5.pkl"),
        ] {
            let v = p(bytes).unwrap();
            let a = |k: &str| v.get(k).unwrap().ndarray(Path::new("t.pkl")).unwrap();
            assert_eq!(
                a("mean"),
                NdArray { dtype: "f8".into(), shape: vec![2, 2], data: vec![1.5, 2.0, 3.0, -4.25] }
            );
            assert_eq!(a("fortran").data, vec![0., 1., 2., 3., 4., 5.]);
            assert_eq!((a("fortran").shape, a("fortran").dtype), (vec![2, 3], "f4".to_string()));
            assert_eq!(a("big_endian").data, vec![1.0, -2.5]);
            assert_eq!(a("ints").data, vec![1.0, -2.0, 3.0]);
            assert_eq!(v.get("count").and_then(Value::as_f64), Some(3.25));
            let od = v.get("od").unwrap();
            assert_eq!(od.get("a"), Some(&Value::Int(1)));
            assert_eq!(
                od.get("b"),
                Some(&Value::List(vec![Value::Float(1.0), Value::None, Value::Bool(true)]))
            );
            assert!(matches!(v.get("huge"), Some(Value::BigInt(b)) if b.len() == 9));
            assert_eq!(v.get("neg"), Some(&Value::Int(-5)));
            assert_eq!(v.get("text").and_then(Value::as_str), Some("h\u{e9}llo"));
            assert_eq!(v.get("raw").and_then(Value::as_bytes).as_deref(), Some(&[0u8, 1][..]));
        }
    }
}
