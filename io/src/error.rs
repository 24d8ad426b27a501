//! Errors of the host tools: one line, naming the file and what is wrong with it.

use std::fmt;
use std::path::{Path, PathBuf};

/// An error in a file or a command-line argument.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    /// The file concerned, if any.
    pub path: Option<PathBuf>,
    /// What is wrong (one line, no trailing period).
    pub message: String,
}

impl Error {
    /// An error about `path`.
    pub fn file(path: impl AsRef<Path>, message: impl fmt::Display) -> Self {
        Error { path: Some(path.as_ref().to_path_buf()), message: one_line(message) }
    }

    /// An error not tied to a file (a bad argument).
    pub fn usage(message: impl fmt::Display) -> Self {
        Error { path: None, message: one_line(message) }
    }
}

fn one_line(message: impl fmt::Display) -> String {
    message.to_string().replace(['\n', '\r'], " ")
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}: {}", p.display(), self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for Error {}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
