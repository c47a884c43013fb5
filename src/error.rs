//! The error type of the library.
//!
//! Every error that comes from an input names the file and says what is wrong with it, so that a
//! user scanning hundreds of files knows which one to look at.

use std::path::{Path, PathBuf};

/// Errors returned by cf-scan.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Something is wrong with the contents of an input file (missing column, bad value, ...).
    #[error("{}: {msg}", path.display())]
    Input { path: PathBuf, msg: String },
    /// An input or output file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A command-line option or a combination of options is not usable.
    #[error("{0}")]
    Usage(String),
    /// Writing Arrow or Parquet data failed.
    #[error("{}: {msg}", path.display())]
    Output { path: PathBuf, msg: String },
}

impl Error {
    /// An error in the contents of `path`.
    pub fn input(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Error::Input {
            path: path.as_ref().to_path_buf(),
            msg: msg.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// An error while writing `path`.
    pub fn output(path: impl AsRef<Path>, msg: impl std::fmt::Display) -> Self {
        Error::Output {
            path: path.as_ref().to_path_buf(),
            msg: msg.to_string(),
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
