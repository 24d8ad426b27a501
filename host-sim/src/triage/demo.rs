//! `embex triage demo` (also `embex demo triage`).

use crate::error::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `embex triage demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the demo.
pub fn run(_args: &DemoArgs) -> Result<()> {
    Ok(())
}
