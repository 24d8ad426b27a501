//! Reading a stream of record frames (see `embex_core::explain::frame`), with an account of
//! what was lost: every intact record is recovered, damaged frames are skipped (never
//! returned) and reported with their byte position and the last intact record before them, and
//! gaps in the sequence numbers are reported.
//!
//! A damaged frame's own sequence number cannot be trusted (its checksum failed), so "which
//! records were lost" is [`Decoded::missing`]: every number between the first and the last
//! intact record that no intact frame carried, whether its frame was damaged or never arrived.

use embex_core::explain::{Record, frame};

/// One frame that did not decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Damaged {
    /// Byte offset of the frame's first byte in the stream.
    pub offset: usize,
    /// Its length, terminator excluded.
    pub len: usize,
    /// Why it was rejected.
    pub error: frame::FrameError,
    /// Sequence number of the last intact record before it in the stream, if any.
    pub after: Option<u32>,
}

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// Intact records with their sequence numbers, in stream order (first copy of each).
    pub records: Vec<(u32, Record)>,
    /// Frames whose framing, checksum or body was broken, in stream order.
    pub damaged: Vec<Damaged>,
    /// Sequence numbers absent between the first and the last intact record, ascending.
    pub missing: Vec<u32>,
    /// Sequence numbers seen more than once (the repeats were dropped), in stream order.
    pub duplicates: Vec<u32>,
    /// Bytes after the last frame terminator (a frame cut short).
    pub trailing: usize,
}

impl Decoded {
    /// True when nothing was damaged, missing or cut short.
    pub fn is_clean(&self) -> bool {
        self.damaged.is_empty() && self.missing.is_empty() && self.trailing == 0
    }
}

/// Decodes every frame in `bytes`.
pub fn decode_stream(bytes: &[u8]) -> Decoded {
    let mut out = Decoded::default();
    let mut scratch = [0u8; frame::MAX_FRAME];
    let mut seen = std::collections::BTreeSet::new();
    let mut last_intact = None;
    let mut offset = 0usize;
    let mut parts = bytes.split(|b| *b == 0).peekable();
    while let Some(part) = parts.next() {
        let start = offset;
        offset += part.len() + 1;
        if parts.peek().is_none() {
            out.trailing = part.len();
            break;
        }
        if part.is_empty() {
            continue;
        }
        match frame::decode(part, &mut scratch) {
            Ok((seq, record)) => {
                last_intact = Some(seq);
                if seen.insert(seq) {
                    out.records.push((seq, record));
                } else {
                    out.duplicates.push(seq);
                }
            }
            Err(error) => {
                out.damaged.push(Damaged { offset: start, len: part.len(), error, after: last_intact })
            }
        }
    }
    if let (Some(&lo), Some(&hi)) = (seen.first(), seen.last()) {
        out.missing = (lo..=hi).filter(|s| !seen.contains(s)).collect();
    }
    out
}

/// One record as a JSON object (the `embex decode` line format).
pub fn record_json(seq: u32, r: &Record) -> serde_json::Value {
    serde_json::json!({
        "seq": seq,
        "step": r.step,
        "method": r.method.name(),
        "action": r.action,
        "outputs": r.outputs.as_slice(),
        "base_value": r.base_value,
        "prediction": r.prediction(),
        "attributions": r.attributions.as_slice(),
        "top": r.top.iter().map(|c| serde_json::json!({"feature": c.feature, "value": c.value})).collect::<Vec<_>>(),
    })
}
