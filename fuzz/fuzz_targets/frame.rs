//! `frame::decode`: one frame body. A decoded record is consistent (its action names an output,
//! its top-k is that of its attributions), re-encodes, and the re-encoding decodes to itself.
//! (The input need not be the canonical encoding: a CRC-valid overlong varint is the same record.)
#![no_main]
use embex_core::explain::frame;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut scratch = [0u8; frame::MAX_FRAME];
    if let Ok((seq, record)) = frame::decode(data, &mut scratch) {
        assert!(record.is_consistent(), "decoded an inconsistent record: {record:?}");
        let mut buf = [0u8; frame::MAX_FRAME];
        let bytes = frame::encode(seq, &record, &mut buf).expect("a decoded record re-encodes");
        let body = &bytes[..bytes.len() - 1];
        let (seq2, record2) = frame::decode(body, &mut scratch).expect("a re-encoded record decodes");
        let mut buf2 = [0u8; frame::MAX_FRAME];
        assert_eq!(seq, seq2);
        assert_eq!(frame::encode(seq2, &record2, &mut buf2).ok(), Some(bytes), "encoding is not a fixpoint");
    }
});
