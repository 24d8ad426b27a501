//! What every reader may take: files are read whole only up to a size, and each format's caps
//! (objects, nesting, declared counts) are checked before anything is sized by them.
//!
//! The table of readers, their memory bounds and the errors past them is `docs/limits.md`;
//! the caps themselves live beside the code they guard (`pickle::MAX_OBJECTS`,
//! `mlp::onnx::MAX_EXPANSION`, ...). This module holds what they share: [`read_file`], the
//! one way a model, a pickle or a frame log comes into memory, refused with one line before
//! it is read when it is larger than its format allows.
//!
//! ```
//! # let dir = std::env::temp_dir().join(format!("embex-io-limits-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("model.json");
//! std::fs::write(&path, [b' '; 100])?;
//! assert_eq!(embex_io::limits::read_file(&path, 100)?.len(), 100);
//! let err = embex_io::limits::read_file(&path, 99).unwrap_err();
//! assert!(err.to_string().ends_with("model.json: 100 bytes is larger than the 99 accepted"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{Error, Result};
use std::io::Read;
use std::path::Path;

/// Largest model file read (networks, tree ensembles, checkpoints, frame logs): 1 GiB. The
/// models embex explains are kilobytes to a few hundred megabytes; a larger file is refused
/// before it is read rather than read into memory it may not fit.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// The bytes of the file at `path`, if it holds at most `max` bytes (checked on its length
/// before reading, and again while reading, for files that grow or have no length such as
/// pipes).
pub fn read_file(path: &Path, max: u64) -> Result<Vec<u8>> {
    let cannot = |e: std::io::Error| Error::file(path, format!("cannot read: {e}"));
    let file = std::fs::File::open(path).map_err(cannot)?;
    let len = file.metadata().map_err(cannot)?.len();
    let too_large = |n: u64| Error::file(path, format!("{n} bytes is larger than the {max} accepted"));
    if len > max {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    file.take(max.saturating_add(1)).read_to_end(&mut bytes).map_err(cannot)?;
    if bytes.len() as u64 > max {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}
