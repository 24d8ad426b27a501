//! `embex decode`: record frames (from the firmware or `embex demo`) to JSON lines.

use clap::Args;
use embex_io::error::{Error, Result};
use embex_io::frames::{decode_stream, record_json};
use embex_io::table::write_atomic;
use std::path::PathBuf;

/// Arguments of `embex decode`.
#[derive(Debug, Clone, Args)]
pub struct DecodeArgs {
    /// A file of COBS-framed records.
    pub file: PathBuf,
    /// Write the JSON lines here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `embex decode`. Damaged frames and missing sequence numbers are reported on standard
/// error; the exit status is non-zero if any were found.
pub fn run(args: &DecodeArgs) -> Result<()> {
    let bytes =
        std::fs::read(&args.file).map_err(|e| Error::file(&args.file, format!("cannot read: {e}")))?;
    let d = decode_stream(&bytes);
    let mut text = String::new();
    for (seq, r) in &d.records {
        text.push_str(&record_json(*seq, r).to_string());
        text.push('\n');
    }
    match &args.out {
        Some(p) => write_atomic(p, text.as_bytes())?,
        None => print!("{text}"),
    }
    eprintln!(
        "{} records, {} damaged frames, {} missing, {} duplicates, {} trailing bytes",
        d.records.len(),
        d.damaged.len(),
        d.missing.len(),
        d.duplicates.len(),
        d.trailing
    );
    for f in d.damaged.iter().take(20) {
        let after = f.after.map_or("the start".to_string(), |s| format!("record {s}"));
        eprintln!("damaged frame at byte {} ({} bytes, after {after}): {}", f.offset, f.len, f.error);
    }
    if !d.is_clean() {
        let shown: Vec<String> = d.missing.iter().take(20).map(u32::to_string).collect();
        let more = if d.missing.len() > 20 { ", ..." } else { "" };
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
