//! Reading a stream of record frames (see `embex_core::explain::frame`), with an account of
//! what was lost: every intact record is recovered, damaged frames are counted and skipped
//! (never returned), and gaps in the sequence numbers are reported.

use embex_core::explain::{Record, frame};

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// Intact records with their sequence numbers, in stream order.
    pub records: Vec<(u32, Record)>,
    /// Frames whose framing, checksum or body was broken.
    pub damaged: usize,
    /// Sequence numbers absent between the first and the last intact record, ascending.
    pub missing: Vec<u32>,
    /// Sequence numbers seen more than once (the repeats were dropped).
    pub duplicates: Vec<u32>,
    /// Bytes after the last frame terminator (a frame cut short).
    pub trailing: usize,
}

/// Decodes every frame in `bytes`.
pub fn decode_stream(bytes: &[u8]) -> Decoded {
    let mut out = Decoded::default();
    let mut scratch = [0u8; frame::MAX_FRAME];
    let mut seen = std::collections::BTreeSet::new();
    let mut parts = bytes.split(|b| *b == 0).peekable();
    while let Some(part) = parts.next() {
        let last = parts.peek().is_none();
        if last {
            out.trailing = part.len();
            break;
        }
        if part.is_empty() {
            continue;
        }
        match frame::decode(part, &mut scratch) {
            Ok((seq, record)) => {
                if seen.insert(seq) {
                    out.records.push((seq, record));
                } else {
                    out.duplicates.push(seq);
                }
            }
            Err(_) => out.damaged += 1,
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
