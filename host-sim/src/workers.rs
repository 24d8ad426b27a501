//! What every long-running part of the CLI shares, below all of them: the worker pool and the
//! progress bars. Bars are drawn on stderr only when it is a terminal, so logs and pipes get
//! none, and are cleared before anything else is printed.

use embex_io::error::{Error, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// A rayon pool of `threads` workers (all cores when `None`): `--threads` of every command.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::usage("--threads: at least 1"));
        }
        b = b.num_threads(n);
    }
    b.build().map_err(|e| Error::usage(format!("cannot start worker threads: {e}")))
}

/// A bar of `len` steps drawn by `template` (indicatif's syntax), on a terminal only.
pub fn bar(len: u64, template: &str) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar
    })
}

/// A bar counting `len` units named `unit` (`episodes 3/100`), on a terminal only.
pub fn progress_bar(len: usize, unit: &str) -> Option<ProgressBar> {
    bar(len as u64, &format!("{{elapsed_precise}} [{{bar:30}}] {unit} {{pos}}/{{len}} {{msg}}"))
}

/// The bytes of a long input read so far, for a run longer than one chunk; made on the first
/// [`ByteProgress::show`] and cleared when dropped, so an error message after it is still one
/// line.
#[derive(Debug, Default)]
pub struct ByteProgress {
    bar: Option<ProgressBar>,
}

impl ByteProgress {
    /// Shows `read` of `len` bytes.
    pub fn show(&mut self, read: u64, len: Option<u64>) {
        if self.bar.is_none() {
            self.bar = bar(
                len.unwrap_or(0),
                "{elapsed_precise} [{bar:30}] {binary_bytes}/{binary_total_bytes} of the input, eta {eta}",
            );
        }
        if let Some(bar) = &self.bar {
            bar.set_position(read);
        }
    }
}

impl Drop for ByteProgress {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}
