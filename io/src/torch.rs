//! PyTorch checkpoints (`torch.save` of a state dict, the zip format of torch >= 1.6), read
//! without running any of their code.
//!
//! The archive holds `<name>/data.pkl` (a pickle of the state dict, read by
//! [`crate::pickle`]), `<name>/byteorder` and one raw storage per tensor, `<name>/data/<key>`.
//! Each tensor is pickled as `torch._utils._rebuild_tensor_v2(storage, offset, size, stride,
//! ...)`, its storage a persistent id `('storage', torch.FloatStorage, key, location, numel)`.
//! [`read_state_dict`] returns every tensor as f32 (float32 as is; float64, float16 and bfloat16
//! converted), honouring the storage offset; only contiguous (row-major) strides are accepted.
//! Integer tensors (e.g. a batch-norm counter) are skipped by [`read_state_dict`]'s caller's
//! choice: they are returned in [`StateDict::skipped`] by name.

use crate::dtype::StoredFloat;
use crate::error::{Error, Result};
use crate::pickle::{self, Value};
use std::collections::BTreeMap;
use std::io::{Cursor, Read};
use std::path::Path;

/// Largest zip entry read into memory (bytes). Entries are stored, not compressed, so an entry
/// is also never larger than its archive: a declared size beyond that is refused before
/// anything is reserved for it.
pub const MAX_ENTRY: u64 = 1 << 30;

/// A tensor's shape and values as f32, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// The shape.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values, row-major.
    pub data: Vec<f32>,
}

/// The float tensors of a checkpoint by name, and the names of non-float tensors left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StateDict {
    /// Float tensors by name.
    pub tensors: BTreeMap<String, Tensor>,
    /// Names of integer or bool tensors, not read.
    pub skipped: Vec<String>,
}

/// A zip archive held in memory; errors name `path` (with the member, for nested archives).
pub struct Zip<'a> {
    path: &'a Path,
    archive: zip::ZipArchive<Cursor<&'a [u8]>>,
    /// The archive's length in bytes.
    len: u64,
}

impl<'a> Zip<'a> {
    /// Opens `bytes` as a zip archive (stored entries only are readable).
    pub fn open(path: &'a Path, bytes: &'a [u8]) -> Result<Self> {
        // The end-of-central-directory record sits in the last 64 KiB + 22 bytes; without it
        // the archive was cut short (the zip crate would otherwise guess from local headers).
        // A record counts only if its comment ends exactly at the end of the file (a nested
        // archive's record does not).
        let start = bytes.len().saturating_sub((1 << 16) + 22);
        let found = (start..bytes.len().saturating_sub(21)).rev().any(|p| {
            bytes[p..p + 4] == *b"PK\x05\x06"
                && p + 22 + usize::from(u16::from_le_bytes([bytes[p + 20], bytes[p + 21]])) == bytes.len()
        });
        if !found {
            return Err(Error::file(
                path,
                "not a readable zip archive (truncated?): no end of central directory record",
            ));
        }
        let archive = zip::ZipArchive::new(Cursor::new(bytes))
            .map_err(|e| Error::file(path, format!("not a readable zip archive (truncated?): {e}")))?;
        Ok(Zip { path, archive, len: bytes.len() as u64 })
    }

    /// The entry names, in archive order.
    pub fn names(&self) -> Vec<String> {
        self.archive.file_names().filter_map(|n| n.ok()).map(|n| n.into_owned()).collect()
    }

    /// Whether the archive has an entry `name`.
    pub fn has(&self, name: &str) -> bool {
        self.archive.index_for_name(name).is_some()
    }

    /// The bytes of entry `name`.
    pub fn read(&mut self, name: &str) -> Result<Vec<u8>> {
        self.read_at_most(name, MAX_ENTRY)
    }

    /// The bytes of entry `name`, refused before it is read if it is larger than `limit` bytes.
    pub fn read_at_most(&mut self, name: &str, limit: u64) -> Result<Vec<u8>> {
        let path = self.path;
        let mut f = self.archive.by_name(name).map_err(|e| match e {
            zip::result::ZipError::FileNotFound => Error::file(path, format!("zip entry '{name}' is missing")),
            zip::result::ZipError::UnsupportedArchive(m) => Error::file(
                path,
                format!("zip entry '{name}': {m} (only stored, uncompressed entries are read, as stable-baselines3 and torch write them)"),
            ),
            other => Error::file(path, format!("zip entry '{name}': {other}")),
        })?;
        if f.size() > limit {
            return Err(Error::file(
                path,
                format!("zip entry '{name}' is {} bytes, larger than the {limit} accepted", f.size()),
            ));
        }
        if f.size() > self.len {
            return Err(Error::file(
                path,
                format!(
                    "zip entry '{name}' declares {} bytes, more than the {}-byte archive holds (corrupt?)",
                    f.size(),
                    self.len
                ),
            ));
        }
        let mut out = Vec::with_capacity(usize::try_from(f.size()).unwrap_or(0));
        f.read_to_end(&mut out).map_err(|e| {
            Error::file(path, format!("zip entry '{name}' cannot be read (truncated or corrupt?): {e}"))
        })?;
        Ok(out)
    }
}

/// Reads a `torch.save` zip checkpoint of a state dict; `path` names it in errors.
pub fn read_state_dict(path: &Path, bytes: &[u8]) -> Result<StateDict> {
    let mut zip = Zip::open(path, bytes)?;
    let pkl_names: Vec<String> =
        zip.names().into_iter().filter(|n| n.ends_with("/data.pkl") || n == "data.pkl").collect();
    let [pkl_name] = &pkl_names[..] else {
        return Err(Error::file(
            path,
            format!(
                "not a torch checkpoint: expected one '<name>/data.pkl' entry, found {}",
                pkl_names.len()
            ),
        ));
    };
    let prefix = pkl_name.strip_suffix("data.pkl").unwrap_or("").to_string();
    if zip.has(&format!("{prefix}byteorder")) {
        let order = zip.read(&format!("{prefix}byteorder"))?;
        if order != b"little" {
            return Err(Error::file(
                path,
                format!(
                    "torch checkpoint byte order '{}' is not supported (little only)",
                    String::from_utf8_lossy(&order)
                ),
            ));
        }
    }
    let pkl = zip.read(pkl_name)?;
    let pkl_label = path.join(pkl_name);
    let root = pickle::parse(&pkl_label, &pkl)?;
    let entries = root.as_dict().ok_or_else(|| {
        Error::file(&pkl_label, format!("expected a state dict (OrderedDict), found {}", root.kind()))
    })?;
    let mut out = StateDict::default();
    let mut storages: BTreeMap<String, (String, Vec<u8>)> = BTreeMap::new();
    // Tensors may view one storage many times; their f32 copies together may hold at most as
    // many values as the checkpoint has bytes (4 bytes of f32 per byte of file).
    let mut values_left = bytes.len();
    for (k, v) in entries {
        let name = k.as_str().ok_or_else(|| {
            Error::file(&pkl_label, format!("state dict key is a {}, expected str", k.kind()))
        })?;
        let t = tensor_ref(&pkl_label, name, v)?;
        let Some(kind) = stored_float(&t.storage_type) else {
            out.skipped.push(name.to_string());
            continue;
        };
        if !storages.contains_key(&t.key) {
            let data = zip.read(&format!("{prefix}data/{}", t.key))?;
            storages.insert(t.key.clone(), (t.storage_type.clone(), data));
        }
        let (stype, data) = &storages[&t.key];
        if *stype != t.storage_type {
            return Err(Error::file(
                &pkl_label,
                format!("tensor {name}: storage {} is used with two types", t.key),
            ));
        }
        let tensor = t.decode(path, name, kind, data, &mut values_left)?;
        out.tensors.insert(name.to_string(), tensor);
    }
    Ok(out)
}

/// A tensor as the pickle describes it.
struct TensorRef {
    storage_type: String,
    key: String,
    numel: usize,
    offset: usize,
    shape: Vec<usize>,
    stride: Vec<usize>,
}

/// How a float storage type stores its values; `None` for integer and bool storages.
fn stored_float(storage_type: &str) -> Option<StoredFloat> {
    match storage_type {
        "FloatStorage" => Some(StoredFloat::F32),
        "DoubleStorage" => Some(StoredFloat::F64),
        "HalfStorage" => Some(StoredFloat::F16),
        "BFloat16Storage" => Some(StoredFloat::Bf16),
        _ => None,
    }
}

fn usizes(path: &Path, name: &str, what: &str, v: &Value) -> Result<Vec<usize>> {
    v.as_seq()
        .and_then(|s| {
            s.iter().map(|d| d.as_i64().and_then(|d| usize::try_from(d).ok())).collect::<Option<Vec<_>>>()
        })
        .ok_or_else(|| {
            Error::file(path, format!("tensor {name}: {what} is not a tuple of non-negative integers"))
        })
}

/// Reads `_rebuild_tensor_v2(storage, offset, size, stride, ...)` (possibly wrapped in
/// `_rebuild_parameter`).
fn tensor_ref(path: &Path, name: &str, v: &Value) -> Result<TensorRef> {
    let bad = |what: String| Error::file(path, format!("tensor {name}: {what}"));
    let o = v.as_object().ok_or_else(|| bad(format!("expected a tensor, found {}", v.kind())))?;
    match o.class() {
        Some(("torch._utils", "_rebuild_tensor_v2")) => {}
        Some(("torch._utils", "_rebuild_parameter" | "_rebuild_parameter_with_state")) => {
            let inner = o.arg_list().first().ok_or_else(|| bad("parameter without its tensor".into()))?;
            return tensor_ref(path, name, inner);
        }
        _ => return Err(bad(format!("expected torch._utils._rebuild_tensor_v2, found {}", v.kind()))),
    }
    let args = o.arg_list();
    let [Value::Persistent(pid), offset, size, stride, ..] = args else {
        return Err(bad("_rebuild_tensor_v2 arguments are not (storage, offset, size, stride, ...)".into()));
    };
    let pid = pid.as_seq().unwrap_or(&[]);
    let [tag, stype, key, _location, numel] = pid else {
        return Err(bad("storage id is not ('storage', type, key, location, numel)".into()));
    };
    let storage_type = match stype {
        Value::Global { module, name } if module == "torch" && tag.as_str() == Some("storage") => {
            name.clone()
        }
        other => {
            return Err(bad(format!("storage type is {}, expected a torch storage class", other.kind())));
        }
    };
    let key = key.as_str().ok_or_else(|| bad("storage key is not a str".into()))?.to_string();
    if key.is_empty() || key.contains(['/', '\\']) || key.contains("..") {
        return Err(bad(format!("storage key '{key}' is not a plain name")));
    }
    let numel = numel
        .as_i64()
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| bad("storage size is not a count".into()))?;
    let offset = offset
        .as_i64()
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| bad("storage offset is not a count".into()))?;
    let shape = usizes(path, name, "size", size)?;
    let stride = usizes(path, name, "stride", stride)?;
    Ok(TensorRef { storage_type, key, numel, offset, shape, stride })
}

impl TensorRef {
    /// The values, checked against the storage's bytes; they are taken from `values_left`.
    fn decode(
        &self,
        path: &Path,
        name: &str,
        kind: StoredFloat,
        data: &[u8],
        values_left: &mut usize,
    ) -> Result<Tensor> {
        let size = kind.size();
        let bad = |what: String| Error::file(path, format!("tensor {name}: {what}"));
        if self.stride.len() != self.shape.len() {
            return Err(bad(format!("size {:?} and stride {:?} differ in length", self.shape, self.stride)));
        }
        let count = self
            .shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| bad("too large".into()))?;
        // Row-major strides; dimensions of size 1 may carry any stride.
        let mut expect = 1usize;
        for (&d, &s) in self.shape.iter().zip(&self.stride).rev() {
            if d != 1 && s != expect {
                return Err(bad(format!(
                    "stride {:?} of size {:?} is not contiguous (only contiguous tensors are read)",
                    self.stride, self.shape
                )));
            }
            expect = expect.saturating_mul(d);
        }
        if data.len() != self.numel.saturating_mul(size) {
            return Err(bad(format!(
                "storage {} holds {} bytes, expected {} x {} = {}",
                self.key,
                data.len(),
                self.numel,
                size,
                self.numel.saturating_mul(size)
            )));
        }
        if self.offset.checked_add(count).is_none_or(|end| end > self.numel) {
            return Err(bad(format!(
                "offset {} + {count} values runs past the storage's {} values",
                self.offset, self.numel
            )));
        }
        *values_left = values_left.checked_sub(count).ok_or_else(|| {
            bad("the tensors hold more values than the checkpoint has bytes (one storage viewed many times?)".into())
        })?;
        let bytes = &data[self.offset * size..(self.offset + count) * size];
        let values = kind.to_f32(bytes);
        Ok(Tensor { shape: self.shape.clone(), data: values })
    }
}
