//! `Attributions::parse_csv` and `parquet::parse_attributions`: an attribution table (what
//! `embex explain-*` writes, `embex plot` reads) as CSV or Parquet; an accepted table has one
//! attribution per feature on every line and no (row, output) twice.
#![no_main]
use embex_io::table::Attributions;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fn check(t: &Attributions) {
    let mut seen = std::collections::HashSet::new();
    for r in &t.rows {
        assert_eq!(r.phi.len(), t.features.len());
        assert!(seen.insert((r.row, r.output)));
    }
    assert!(t.rows.iter().all(|r| r.output < t.outputs()));
}

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = Attributions::parse_csv(Path::new("fuzz.csv"), data) {
        check(&t);
    }
    if let Ok(t) = embex_io::parquet::parse_attributions(Path::new("fuzz.parquet"), data.to_vec()) {
        check(&t);
    }
});
