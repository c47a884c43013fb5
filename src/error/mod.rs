//! The errors of the library: one enum per area ([`ModelError`], [`IntensityError`],
//! [`ControlError`]) with variants a caller can match, wrapped by [`Error`] beside the errors of
//! files (input contents, I/O, outputs), of settings and of data.
//!
//! Every error that comes from a file names it, so that a user scanning hundreds of files knows
//! which one to look at. The library never names a command-line flag: a setting out of range is
//! [`Error::Setting`] with the name of the option's field, and the CLI says which flag that is.

mod control;
mod intensity;
mod model;
pub mod panic;

use std::path::{Path, PathBuf};

pub use control::ControlError;
pub use intensity::IntensityError;
pub use model::ModelError;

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
    /// Writing Arrow or Parquet data failed.
    #[error("{}: {msg}", path.display())]
    Output { path: PathBuf, msg: String },
    /// An output directory that holds other files (replace cf-scan's outputs there with the
    /// option `force`), or an output path that is not a directory.
    #[error("{}: {why}", path.display())]
    OutputDir { path: PathBuf, why: &'static str },
    /// A path that names no file where a file is to be written (e.g. `/` or `..`).
    #[error("{}: not a file path", path.display())]
    NotAFilePath { path: PathBuf },
    /// An option's value is out of its range: `setting` is the option's name in the library's
    /// options (e.g. `fractions` of [`crate::scan::ScanOptions`]).
    #[error("{setting}: {msg}")]
    Setting { setting: &'static str, msg: String },
    /// No input gave a pair that passed the extraction rules (the message lists the inputs that
    /// could not be read).
    #[error("{0}")]
    NoPairs(String),
    /// The inputs do not hold what the job needs (no pair passed the rules, too few pairs, the
    /// same pair twice, ...).
    #[error("{0}")]
    Data(String),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Intensity(#[from] IntensityError),
    #[error(transparent)]
    Control(#[from] ControlError),
    /// A front end's own usage error (the command line's); the library does not return it.
    #[error("{0}")]
    Usage(String),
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

    /// A setting out of range.
    pub fn setting(setting: &'static str, msg: impl Into<String>) -> Self {
        Error::Setting {
            setting,
            msg: msg.into(),
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
