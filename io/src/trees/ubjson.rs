//! UBJSON (Universal Binary JSON, draft 12), the subset XGBoost writes for `save_model("m.ubj")`,
//! decoded into a [`serde_json::Value`] so that the XGBoost reader has one code path for both
//! forms.
//!
//! Grammar read (all numbers big-endian): a value is a one-byte marker and its payload —
//! `Z` null, `T`/`F` booleans, `i` int8, `U` uint8, `I` int16, `l` int32, `L` int64, `d` float32,
//! `D` float64, `C` an ASCII char, `S` a string (a length, itself an integer value, then UTF-8
//! bytes), `H` a high-precision number (as `S`; kept as a string, which the XGBoost reader parses
//! like its number strings), `[` ... `]` an array, `{` ... `}` an object (keys are strings
//! without the `S` marker). A container may open with `$` type `#` count (every element of that
//! type, markers left out: XGBoost's `[$d#L...` float arrays) or `#` count alone, and then has no
//! closing marker. `N` (no-op) is skipped wherever a marker may stand.
//!
//! Numbers: integers become JSON integers; a float32 becomes the f64 with the same value (exact,
//! so it narrows back to the same f32), a float64 stays itself; NaN and infinities, which JSON
//! numbers cannot hold, become the strings `NaN`, `inf`, `-inf` (the tree checks then reject them
//! by name, as they would a NaN threshold).
//!
//! Limits, so that hostile input cannot exhaust memory or stack: nesting depth at most
//! [`MAX_DEPTH`]; a length or count must fit in the bytes left (count times the element's
//! smallest encoding), checked before anything is allocated; typed containers of payload-free
//! types (`$Z`, `$T`, ...) or of containers are rejected. Errors give the byte offset:
//!
//! ```
//! use embex_io::trees::ubjson;
//! use std::path::Path;
//! // {"a": [1.5f32, -2i8]}: an object with one key, an untyped array of a float32 and an int8.
//! let bytes = b"{i\x01a[d\x3f\xc0\x00\x00i\xfe]}";
//! assert!(ubjson::is_ubjson(bytes));
//! let v = ubjson::decode(Path::new("m.ubj"), bytes)?;
//! assert_eq!(v, serde_json::json!({"a": [1.5, -2]}));
//! let err = ubjson::decode(Path::new("m.ubj"), b"{i\x01a[$d#L\x00\x00\x00\x00\x00\x00\x10\x00").unwrap_err();
//! assert_eq!(err.to_string(), "m.ubj: invalid UBJSON at byte 8: 4096 elements of 4 bytes do not fit in the 0 bytes left");
//! # Ok::<(), embex_io::Error>(())
//! ```

use crate::error::{Error, Result};
use serde_json::{Map, Number, Value};
use std::path::Path;

/// The deepest nesting of arrays and objects accepted (XGBoost models nest 6 deep).
pub const MAX_DEPTH: usize = 128;

/// Whether `bytes` starts as a UBJSON object: `{` then a key's length marker or a `$`/`#`
/// header. JSON has whitespace, `"` or `}` after its `{`, so the two never collide.
pub fn is_ubjson(bytes: &[u8]) -> bool {
    matches!(bytes, [b'{', b'i' | b'U' | b'I' | b'l' | b'L' | b'$' | b'#', ..])
}

/// Decodes one UBJSON document (nothing but no-ops may follow it). Errors name `path` and the
/// byte offset of the problem.
pub fn decode(path: &Path, bytes: &[u8]) -> Result<Value> {
    let mut d = Decoder { bytes, pos: 0, depth: 0 };
    d.document().map_err(|p| Error::file(path, format!("invalid UBJSON at byte {}: {}", p.at, p.what)))
}

/// What is wrong, and where.
struct Problem {
    at: usize,
    what: String,
}

type Step<T> = std::result::Result<T, Problem>;

struct Decoder<'b> {
    bytes: &'b [u8],
    pos: usize,
    depth: usize,
}

impl<'b> Decoder<'b> {
    fn fail<T>(&self, at: usize, what: impl Into<String>) -> Step<T> {
        Err(Problem { at, what: what.into() })
    }

    fn left(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// The root value, then only no-ops to the end.
    fn document(&mut self) -> Step<Value> {
        let v = self.value()?;
        while self.bytes.get(self.pos) == Some(&b'N') {
            self.pos += 1;
        }
        if self.pos < self.bytes.len() {
            return self.fail(self.pos, format!("{} bytes after the document", self.left()));
        }
        Ok(v)
    }

    /// The next `n` bytes.
    fn take(&mut self, n: usize) -> Step<&'b [u8]> {
        match self.bytes.get(self.pos..self.pos.saturating_add(n)) {
            Some(s) => {
                self.pos += n;
                Ok(s)
            }
            None => {
                self.fail(self.pos, format!("file ends inside a {n}-byte value ({} bytes left)", self.left()))
            }
        }
    }

    fn array<const N: usize>(&mut self) -> Step<[u8; N]> {
        let s = self.take(N)?;
        let mut a = [0; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    /// The next marker, no-ops skipped, without consuming it.
    fn peek(&mut self) -> Step<u8> {
        while self.bytes.get(self.pos) == Some(&b'N') {
            self.pos += 1;
        }
        match self.bytes.get(self.pos) {
            Some(&m) => Ok(m),
            None => self.fail(self.pos, "file ends where a value should start"),
        }
    }

    /// A marker and its payload.
    fn value(&mut self) -> Step<Value> {
        let m = self.peek()?;
        self.pos += 1;
        self.payload(m, self.pos - 1)
    }

    /// The payload of a value with marker `m` (read at `at`).
    fn payload(&mut self, m: u8, at: usize) -> Step<Value> {
        Ok(match m {
            b'Z' => Value::Null,
            b'T' => Value::Bool(true),
            b'F' => Value::Bool(false),
            b'i' | b'U' | b'I' | b'l' | b'L' => Value::Number(self.int(m)?.into()),
            b'd' => float(f64::from(f32::from_be_bytes(self.array()?))),
            b'D' => float(f64::from_be_bytes(self.array()?)),
            b'C' => match self.array::<1>()? {
                [c] if c.is_ascii() => Value::String(char::from(c).to_string()),
                [c] => return self.fail(at + 1, format!("char 0x{c:02x} is not ASCII")),
            },
            b'S' | b'H' => Value::String(self.string()?),
            b'[' => self.container(false)?,
            b'{' => self.container(true)?,
            other => return self.fail(at, format!("unknown type marker {}", shown(other))),
        })
    }

    /// An integer payload of marker `m`.
    fn int(&mut self, m: u8) -> Step<i64> {
        Ok(match m {
            b'i' => i64::from(i8::from_be_bytes(self.array()?)),
            b'U' => i64::from(self.array::<1>()?[0]),
            b'I' => i64::from(i16::from_be_bytes(self.array()?)),
            b'l' => i64::from(i32::from_be_bytes(self.array()?)),
            _ => i64::from_be_bytes(self.array()?),
        })
    }

    /// A length or count: an integer value, not negative.
    fn length(&mut self) -> Step<usize> {
        let at = self.pos;
        let m = self.peek()?;
        if !matches!(m, b'i' | b'U' | b'I' | b'l' | b'L') {
            return self.fail(at, format!("expected an integer length, found marker {}", shown(m)));
        }
        self.pos += 1;
        let n = self.int(m)?;
        usize::try_from(n).or_else(|_| self.fail(at, format!("negative length {n}")))
    }

    /// A string payload (length, then UTF-8 bytes).
    fn string(&mut self) -> Step<String> {
        let n = self.length()?;
        let at = self.pos;
        let bytes = self.take(n)?;
        String::from_utf8(bytes.to_vec()).or_else(|_| self.fail(at, "string is not UTF-8"))
    }

    /// An array or object after its opening marker: the optional `$type` `#count` header, then
    /// the elements (object: key, value pairs) up to the count or the closing marker.
    fn container(&mut self, object: bool) -> Step<Value> {
        let start = self.pos - 1;
        if self.depth >= MAX_DEPTH {
            return self.fail(start, format!("nested deeper than {MAX_DEPTH}"));
        }
        self.depth += 1;
        let mut ty = None;
        if self.bytes.get(self.pos) == Some(&b'$') {
            self.pos += 1;
            let [t] = self.array::<1>()?;
            if element_size(t).is_none() {
                return self
                    .fail(self.pos - 1, format!("typed containers of {} are not supported", shown(t)));
            }
            ty = Some(t);
            if self.bytes.get(self.pos) != Some(&b'#') {
                return self.fail(self.pos, "a '$' type must be followed by a '#' count");
            }
        }
        let mut count = None;
        if self.bytes.get(self.pos) == Some(&b'#') {
            self.pos += 1;
            let at = self.pos;
            let n = self.length()?;
            // Each element takes at least this many bytes: a count cannot promise more elements
            // than the file has bytes for, so nothing is allocated for bytes that are not there.
            let least = ty.and_then(element_size).unwrap_or(1) + usize::from(object);
            if n.checked_mul(least).is_none_or(|b| b > self.left()) {
                return self.fail(
                    at,
                    format!("{n} elements of {least} bytes do not fit in the {} bytes left", self.left()),
                );
            }
            count = Some(n);
        }
        let (close, mut items, mut map) = (if object { b'}' } else { b']' }, Vec::new(), Map::new());
        items.reserve(if object { 0 } else { count.unwrap_or(0) });
        let mut i = 0;
        while count.is_none_or(|n| i < n) {
            if count.is_none() && self.peek()? == close {
                self.pos += 1;
                break;
            }
            let key = if object { Some(self.string()?) } else { None };
            let at = self.pos;
            let v = match ty {
                Some(t) => self.payload(t, at)?,
                None => self.value()?,
            };
            match key {
                Some(k) => {
                    map.insert(k, v);
                }
                None => items.push(v),
            }
            i += 1;
        }
        self.depth -= 1;
        Ok(if object { Value::Object(map) } else { Value::Array(items) })
    }
}

/// The fewest bytes a typed element's payload takes; `None` for types a typed container may
/// not hold here (payload-free ones, whose count no file size would bound, and containers).
fn element_size(t: u8) -> Option<usize> {
    match t {
        b'i' | b'U' | b'C' => Some(1),
        b'I' | b'S' | b'H' => Some(2),
        b'l' | b'd' => Some(4),
        b'L' | b'D' => Some(8),
        _ => None,
    }
}

/// A JSON number, or for NaN and infinities their name as a string.
fn float(f: f64) -> Value {
    Number::from_f64(f).map_or_else(|| Value::String(f.to_string()), Value::Number)
}

/// A marker byte for a message: `'x'` when printable, else hex.
fn shown(m: u8) -> String {
    if m.is_ascii_graphic() { format!("'{}'", char::from(m)) } else { format!("0x{m:02x}") }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn ok(bytes: &[u8]) -> Value {
        decode(Path::new("t.ubj"), bytes).unwrap_or_else(|e| panic!("{e}"))
    }

    fn err(bytes: &[u8]) -> String {
        decode(Path::new("t.ubj"), bytes).unwrap_err().to_string()
    }

    #[test]
    fn scalars_of_every_type() {
        let doc = b"[Zi\x80U\xffI\x80\x00l\x7f\xff\xff\xffL\xff\xff\xff\xff\xff\xff\xff\xfe\
                    TFCxSi\x03abcHU\x041e99D\x40\x09\x21\xfb\x54\x44\x2d\x18]";
        let want = json!([
            null,
            -128,
            255,
            -32768,
            2147483647,
            -2,
            true,
            false,
            "x",
            "abc",
            "1e99",
            std::f64::consts::PI
        ]);
        assert_eq!(ok(doc), want);
    }

    #[test]
    fn float32_is_exact_and_non_finite_become_names() {
        // 0.1f32 = 0x3dcccccd; its f64 is 0.10000000149011612, not 0.1.
        let v = ok(b"[$d#i\x04\x3d\xcc\xcc\xcd\x7f\xc0\x00\x00\xff\x80\x00\x00\x80\x00\x00\x00");
        let a = v.as_array().unwrap();
        assert_eq!(a[0].as_f64().unwrap().to_bits(), f64::from(0.1f32).to_bits());
        assert_eq!((a[1].as_str(), a[2].as_str()), (Some("NaN"), Some("-inf")));
        assert_eq!(a[3].as_f64().unwrap().to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn xgboost_layout_typed_counted_and_no_ops() {
        // As XGBoost writes: keys with int64 lengths, `[$l#L` int32 arrays, `[#L` counted
        // arrays, `{}`; no-ops between values.
        let doc = b"{L\x00\x00\x00\x00\x00\x00\x00\x04left[$l#L\x00\x00\x00\x00\x00\x00\x00\x02\
                    \xff\xff\xff\xff\x00\x00\x00\x05NL\x00\x00\x00\x00\x00\x00\x00\x01t[#i\x02i\x00U\x01\
                    i\x01e{}i\x01o{#i\x01i\x01kSi\x02ok}N";
        assert_eq!(ok(doc), json!({"left": [-1, 5], "t": [0, 1], "e": {}, "o": {"k": "ok"}}));
    }

    #[test]
    fn counts_beyond_the_file_are_errors_not_allocations() {
        assert_eq!(
            err(b"[#L\x7f\xff\xff\xff\xff\xff\xff\xff"),
            "t.ubj: invalid UBJSON at byte 2: 9223372036854775807 elements of 1 bytes do not fit in the 0 bytes left"
        );
        assert!(err(b"[$D#I\x00\x02\x00").contains("2 elements of 8 bytes do not fit in the 1 bytes left"));
        assert!(err(b"{#i\x02i\x01a").contains("2 elements of 2 bytes do not fit in the 3 bytes left"));
        assert_eq!(err(b"Si\xff"), "t.ubj: invalid UBJSON at byte 1: negative length -1");
        assert!(err(b"SU\x09abc").contains("byte 3: file ends inside a 9-byte value (3 bytes left)"));
        assert!(err(b"[$Z#L\x7f\xff\xff\xff\xff\xff\xff\xff").contains("byte 2: typed containers of 'Z'"));
    }

    #[test]
    fn truncated_unknown_and_trailing() {
        assert_eq!(
            err(b"{i\x01a[d\x3f"),
            "t.ubj: invalid UBJSON at byte 6: file ends inside a 4-byte value (1 bytes left)"
        );
        assert_eq!(
            err(b"{i\x01a[i\x01"),
            "t.ubj: invalid UBJSON at byte 7: file ends where a value should start"
        );
        assert_eq!(err(b"[i\x01q]"), "t.ubj: invalid UBJSON at byte 3: unknown type marker 'q'");
        assert_eq!(
            err(b"{S\x01a}"),
            "t.ubj: invalid UBJSON at byte 1: expected an integer length, found marker 'S'"
        );
        assert_eq!(err(b"[]]"), "t.ubj: invalid UBJSON at byte 2: 1 bytes after the document");
        assert_eq!(
            err(b"[$i]"),
            "t.ubj: invalid UBJSON at byte 3: a '$' type must be followed by a '#' count"
        );
        assert!(err(b"SU\x01\xff").contains("byte 3: string is not UTF-8"));
        assert!(err(b"C\x80").contains("byte 1: char 0x80 is not ASCII"));
    }

    #[test]
    fn depth_is_bounded() {
        let deep = vec![b'['; 100_000];
        assert!(err(&deep).contains(&format!("byte {MAX_DEPTH}: nested deeper than {MAX_DEPTH}")));
        let mut fine = vec![b'['; MAX_DEPTH];
        fine.extend(vec![b']'; MAX_DEPTH]);
        ok(&fine);
    }

    #[test]
    fn sniffing_tells_ubjson_from_json() {
        assert!(is_ubjson(b"{L\x00\x00\x00\x00\x00\x00\x00\x07learner{"));
        assert!(is_ubjson(b"{$U#i\x00"));
        for json in [&b"{\"learner\": {}}"[..], b"{ \"a\":1}", b"{\n", b"{}", b"", b"[i\x01]"] {
            assert!(!is_ubjson(json), "{json:?}");
        }
    }
}
