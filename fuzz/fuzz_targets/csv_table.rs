//! `Table::parse`: CSV bytes to a dense table; an accepted table is rectangular.
#![no_main]
use embex_io::table::Table;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = Table::parse(Path::new("fuzz.csv"), data) {
        assert!(t.width() > 0);
        assert_eq!(t.values.len(), t.rows() * t.width());
        for i in 0..t.rows() {
            assert_eq!(t.row(i).len(), t.width());
        }
        let _ = t.expect_finite();
        let _ = t.column_means();
    }
});
