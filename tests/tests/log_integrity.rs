//! Log integrity: a stream of record frames is corrupted, cut, duplicated and reordered; the
//! decoder recovers every intact record, reports exactly the missing sequence numbers, reports
//! every damaged frame, and never returns a record that was not sent.

use embex_core::explain::{Contribution, MAX_FEATURES, MAX_OUTPUTS, Method, Record, frame};
use embex_io::frames::decode_stream;
use proptest::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

fn cases() -> u32 {
    embex_tests::proptest_cases(256)
}

fn record() -> impl Strategy<Value = Record> {
    (1..=MAX_OUTPUTS, 1..=MAX_FEATURES, any::<u32>(), 0..4u8).prop_flat_map(|(outs, feats, step, m)| {
        (
            prop::collection::vec(-1e3f32..1e3, outs),
            prop::collection::vec(-1e3f32..1e3, feats),
            0..outs as u16,
            -1e3f32..1e3,
        )
            .prop_map(move |(o, a, action, base)| {
                let method =
                    [Method::DeepShap, Method::ExactShapley, Method::IntegratedGradients, Method::Gradient]
                        [usize::from(m)];
                Record::new(step, method, action, &o, base, &a).unwrap()
            })
    })
}

/// What happens to one frame on its way to the log.
#[derive(Debug, Clone)]
enum Fate {
    Keep,
    /// XOR one body byte with a non-zero value (it may become a zero and split the frame).
    Flip {
        at: usize,
        xor: u8,
    },
    /// Lose `len` body bytes, keep the terminator.
    Drop {
        at: usize,
        len: usize,
    },
    /// Lose the end of the frame and its terminator: it runs into the next frame.
    Cut {
        at: usize,
    },
    Lose,
    Twice,
    /// Swap places with the next frame.
    Swap,
    /// Noise (ending in a zero) before the frame.
    Noise(Vec<u8>),
}

fn fate() -> impl Strategy<Value = Fate> {
    prop_oneof![
        6 => Just(Fate::Keep),
        1 => (any::<usize>(), 1..=255u8).prop_map(|(at, xor)| Fate::Flip { at, xor }),
        1 => (any::<usize>(), 1..8usize).prop_map(|(at, len)| Fate::Drop { at, len }),
        1 => any::<usize>().prop_map(|at| Fate::Cut { at }),
        1 => Just(Fate::Lose),
        1 => Just(Fate::Twice),
        1 => Just(Fate::Swap),
        1 => prop::collection::vec(any::<u8>(), 0..40).prop_map(Fate::Noise),
    ]
}

fn encode(seq: u32, r: &Record) -> Vec<u8> {
    let mut buf = [0u8; frame::MAX_FRAME];
    frame::encode(seq, r, &mut buf).unwrap().to_vec()
}

/// Builds the damaged stream; returns it with, for every emitted intact copy of a frame, its
/// sequence number and byte range (terminator included).
fn damage(frames: &[Vec<u8>], fates: &[Fate]) -> (Vec<u8>, Vec<(u32, std::ops::Range<usize>)>) {
    let mut order: Vec<usize> = (0..frames.len()).collect();
    for (i, f) in fates.iter().enumerate() {
        if matches!(f, Fate::Swap) && i + 1 < order.len() {
            order.swap(i, i + 1);
        }
    }
    let mut out = Vec::new();
    let mut copies = Vec::new();
    for (slot, &i) in order.iter().enumerate() {
        let f = &frames[i];
        let body = f.len() - 1;
        let mut emit = |out: &mut Vec<u8>, bytes: &[u8], intact: bool| {
            let start = out.len();
            out.extend_from_slice(bytes);
            if intact {
                copies.push((i as u32, start..out.len()));
            }
        };
        match &fates[slot] {
            Fate::Keep | Fate::Swap => emit(&mut out, f, true),
            Fate::Flip { at, xor } => {
                let mut g = f.clone();
                g[at % body] ^= xor;
                emit(&mut out, &g, false);
            }
            Fate::Drop { at, len } => {
                let at = at % body;
                let end = (at + len).min(body);
                let g: Vec<u8> = f[..at].iter().chain(&f[end..]).copied().collect();
                emit(&mut out, &g, false);
            }
            Fate::Cut { at } => emit(&mut out, &f[..at % body], false),
            Fate::Lose => {}
            Fate::Twice => {
                emit(&mut out, f, true);
                emit(&mut out, f, true);
            }
            Fate::Noise(n) => {
                out.extend_from_slice(n);
                out.push(0);
                emit(&mut out, f, true);
            }
        }
    }
    (out, copies)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn decoder_recovers_exactly_the_intact_records(
        records in prop::collection::vec(record(), 1..24),
        fates in prop::collection::vec(fate(), 24),
        cut in any::<usize>(),
        truncate in any::<bool>(),
    ) {
        let frames: Vec<Vec<u8>> = records.iter().enumerate().map(|(i, r)| encode(i as u32, r)).collect();
        let (mut stream, copies) = damage(&frames, &fates[..frames.len()]);
        if truncate && !stream.is_empty() {
            stream.truncate(cut % stream.len());
        }
        // A copy is intact if its bytes survived whole and the byte before it ends a frame.
        let intact: Vec<u32> = copies
            .iter()
            .filter(|(seq, r)| {
                r.end <= stream.len()
                    && stream[r.clone()] == frames[*seq as usize][..]
                    && (r.start == 0 || stream[r.start - 1] == 0)
            })
            .map(|(s, _)| *s)
            .collect();
        let expected: BTreeSet<u32> = intact.iter().copied().collect();
        let d = decode_stream(&stream);

        // Every returned record is one that was sent, under its own sequence number.
        for (seq, r) in &d.records {
            prop_assert!(records.get(*seq as usize) == Some(r), "seq {} came back changed", seq);
        }
        let got: BTreeSet<u32> = d.records.iter().map(|(s, _)| *s).collect();
        prop_assert_eq!(got.len(), d.records.len(), "a record returned twice");
        prop_assert_eq!(&got, &expected);

        let missing: Vec<u32> = match (expected.first(), expected.last()) {
            (Some(&lo), Some(&hi)) => (lo..=hi).filter(|s| !expected.contains(s)).collect(),
            _ => vec![],
        };
        prop_assert_eq!(&d.missing, &missing);

        let mut counts = BTreeMap::new();
        for s in &intact {
            *counts.entry(*s).or_insert(0usize) += 1;
        }
        let repeats: usize = counts.values().map(|c| c - 1).sum();
        prop_assert_eq!(d.duplicates.len(), repeats);

        // Every damaged frame is reported where it is.
        for f in &d.damaged {
            prop_assert!(f.offset + f.len < stream.len() && stream[f.offset + f.len] == 0);
            prop_assert!(f.offset == 0 || stream[f.offset - 1] == 0);
        }
        let damaged_any = fates[..frames.len()]
            .iter()
            .any(|f| matches!(f, Fate::Flip { .. } | Fate::Drop { .. } | Fate::Cut { .. } | Fate::Noise(_)));
        if !damaged_any && !truncate {
            prop_assert!(d.damaged.is_empty() && d.trailing == 0);
        }
    }
}

/// A frame whose checksum is right but whose record is not one `Record::new` makes (here, an
/// action past the outputs) is rejected, not returned. Found by the `frame` fuzz target.
#[test]
fn consistent_checksum_inconsistent_record_is_malformed() {
    let mut r = Record::new(7, Method::DeepShap, 1, &[0.5, 0.25], 0.1, &[0.3, -0.2]).unwrap();
    for bad in [
        {
            let mut b = r.clone();
            b.action = 2;
            b
        },
        {
            let mut b = r.clone();
            b.top.clear();
            b
        },
        {
            let mut b = r.clone();
            b.top[0] = Contribution { feature: 1, value: 9.0 };
            b
        },
    ] {
        assert!(!bad.is_consistent());
        let f = encode(3, &bad);
        let mut scratch = [0u8; frame::MAX_FRAME];
        assert_eq!(frame::decode(&f[..f.len() - 1], &mut scratch), Err(frame::FrameError::Malformed));
        let d = decode_stream(&f);
        assert!(d.records.is_empty() && d.damaged.len() == 1, "{d:?}");
    }
    r.step = 8;
    assert!(r.is_consistent());
}

/// The account names positions: a flipped byte in the second of three frames.
#[test]
fn damaged_frame_is_located() {
    let r = Record::new(1, Method::ExactShapley, 0, &[1.0], 0.0, &[0.5, 0.5]).unwrap();
    let frames: Vec<Vec<u8>> = (0..3).map(|s| encode(s, &r)).collect();
    let mut stream: Vec<u8> = frames.concat();
    let at = frames[0].len() + 2;
    stream[at] ^= 0x40;
    let d = decode_stream(&stream);
    assert_eq!(d.records.iter().map(|(s, _)| *s).collect::<Vec<_>>(), [0, 2]);
    assert_eq!(d.missing, [1]);
    assert_eq!(d.damaged.len(), 1);
    assert_eq!(d.damaged[0].offset, frames[0].len());
    assert_eq!(d.damaged[0].after, Some(0));
}
