//! The explanation record's wire format: postcard bytes, pinned field by field.
//!
//! The firmware writes these bytes and the host decodes them, possibly built from different
//! versions; a change of field order or type must show up here. The expected bytes are composed
//! from postcard's wire specification (varint integers, u8 as one byte, f32 little-endian,
//! sequences as varint length then elements, enums as varint discriminant).

use embex_core::explain::{Method, Record};

#[test]
fn record_postcard_bytes_follow_the_wire_spec() {
    let record =
        Record::new(300, Method::ExactShapley, 1, &[0.5, -1.25], 0.25, &[0.75, -0.5, 0.0, 0.125]).unwrap();
    let bytes = postcard::to_allocvec(&record).unwrap();

    let mut expected = vec![0xAC, 0x02]; // step 300 as varint: 0b10_0101100
    expected.push(1); // Method::ExactShapley, discriminant 1
    expected.push(1); // action 1 (u16 varint)
    expected.push(2); // outputs: length 2
    expected.extend(0.5f32.to_le_bytes());
    expected.extend((-1.25f32).to_le_bytes());
    expected.extend(0.25f32.to_le_bytes()); // base value
    expected.push(4); // attributions: length 4
    for v in [0.75f32, -0.5, 0.0, 0.125] {
        expected.extend(v.to_le_bytes());
    }
    expected.push(3); // top: length 3, (feature u8, value f32) by |value|
    for (f, v) in [(0u8, 0.75f32), (1, -0.5), (3, 0.125)] {
        expected.push(f);
        expected.extend(v.to_le_bytes());
    }
    assert_eq!(bytes, expected);

    let back: Record = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(back, record);
}

#[test]
fn truncated_record_bytes_are_an_error_not_a_record() {
    let record = Record::new(7, Method::DeepShap, 0, &[1.0, 2.0], 0.5, &[0.1, 0.2]).unwrap();
    let bytes = postcard::to_allocvec(&record).unwrap();
    for cut in 0..bytes.len() {
        assert!(postcard::from_bytes::<Record>(&bytes[..cut]).is_err(), "cut at {cut}");
    }
}
