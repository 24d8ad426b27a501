//! `embex decode`: record frames (from the firmware or `embex demo`) to JSON lines, or to a
//! Parquet table of [`RecordColumns`] (one row per record, with fault flags).

use clap::Args;
use embex_io::error::{Error, Result};
use embex_io::frames::{Decoded, RecordColumns, decode_stream, record_json};
use embex_io::table::write_atomic;
use std::path::PathBuf;

/// Arguments of `embex decode`.
#[derive(Debug, Clone, Args)]
pub struct DecodeArgs {
    /// A file of COBS-framed records.
    pub file: PathBuf,
    /// Write the records here instead of standard output: Parquet when the path ends in
    /// `.parquet` (columns seq, step, method, action, output_<j>, base_value, prediction,
    /// phi_<j>, top_<i>_feature, top_<i>_value, missing_before, duplicate), JSON lines otherwise.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `embex decode`. The intact records are written whatever was lost; damaged frames and
/// missing sequence numbers are reported on standard error, and the exit status is non-zero if
/// any were found.
pub fn run(args: &DecodeArgs) -> Result<()> {
    let bytes = embex_io::limits::read_file(&args.file, embex_io::limits::MAX_FILE_BYTES)?;
    let d = decode_stream(&bytes);
    match &args.out {
        Some(p) if embex_io::parquet::is_parquet(p) => {
            let columns = RecordColumns::new(&d, None).map_err(|e| Error::file(p, e.message))?;
            embex_io::parquet::write_records(p, &columns)?
        }
        Some(p) => write_atomic(p, json_lines(&d).as_bytes())?,
        None => print!("{}", json_lines(&d)),
    }
    eprintln!(
        "{} records, {} damaged frames, {} missing, {} duplicates, {} trailing bytes",
        d.records.len(),
        d.damaged.len(),
        d.missing_total,
        d.duplicates.len(),
        d.trailing
    );
    for f in d.damaged.iter().take(20) {
        let after = f.after.map_or("the start".to_string(), |s| format!("record {s}"));
        eprintln!("damaged frame at byte {} ({} bytes, after {after}): {}", f.offset, f.len, f.error);
    }
    if !d.is_clean() {
        let shown: Vec<String> = d.missing.iter().take(20).map(u32::to_string).collect();
        let more = if d.missing_total > 20 { ", ..." } else { "" };
        return Err(Error::file(
            &args.file,
            format!(
                "{} damaged frames, {} trailing bytes; missing sequence numbers: [{}{more}]",
                d.damaged.len(),
                d.trailing,
                shown.join(", ")
            ),
        ));
    }
    Ok(())
}

fn json_lines(d: &Decoded) -> String {
    let mut text = String::new();
    for (seq, r) in &d.records {
        text.push_str(&record_json(*seq, r).to_string());
        text.push('\n');
    }
    text
}
