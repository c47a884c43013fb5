//! Low-level I/O below every stage: files that appear complete or not at all ([`AtomicFile`],
//! [`Staging`] for output directories), Parquet record batches, and rerun recording files.

mod atomic;
pub(crate) mod blueprint;
mod parquet;
pub(crate) mod rrd;
mod staging;

pub use atomic::AtomicFile;
pub use parquet::{BatchWriter, open_parquet, read_batches, read_row_group};
pub use staging::{NOT_EMPTY, Staging};

/// A CSV field, quoted (RFC 4180) when it holds a comma, a quote or a newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
