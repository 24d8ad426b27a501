//! `decode_stream`: a byte stream of frames; every returned record is intact and the account
//! (records, damaged, missing, duplicates) is consistent.
#![no_main]
use embex_io::frames::decode_stream;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let d = decode_stream(data);
    let mut seqs: Vec<u32> = d.records.iter().map(|(s, _)| *s).collect();
    for (_, r) in &d.records {
        assert!(r.is_consistent());
    }
    seqs.sort_unstable();
    let before = seqs.len();
    seqs.dedup();
    assert_eq!(before, seqs.len(), "a sequence number returned twice");
    for m in &d.missing {
        assert!(seqs.binary_search(m).is_err(), "seq {m} both returned and missing");
    }
    assert!(d.damaged.len() <= data.iter().filter(|b| **b == 0).count());
});
