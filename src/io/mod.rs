//! Low-level I/O below every stage: files that appear complete or not at all ([`AtomicFile`],
//! [`Staging`] for output directories), Parquet record batches, and rerun recording files.

mod atomic;
pub(crate) mod blueprint;
pub(crate) mod columns;
mod parquet;
pub(crate) mod rrd;
mod staging;

pub use atomic::AtomicFile;
pub use columns::Columns;
pub use parquet::{BatchWriter, ParquetFile, open_parquet, read_batches};
pub use staging::{MARKER, NOT_EMPTY, NOT_OURS, Staging};

/// A CSV field, quoted (RFC 4180) when it holds a comma, a quote or a newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A suffix for temporary names that no other process or call uses at the same time: process
/// id, time and a counter (processes of different machines writing to one shared file system,
/// e.g. the pods of a Kubernetes job that all run as pid 1, differ in the time).
pub(crate) fn unique_suffix() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!(
        "{}-{nanos:x}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// Deserializes a number that JSON may hold as `null` (serde_json writes NaN and ±inf as
/// `null`) as NaN, so that figures written by cf-scan read back (`#[serde(deserialize_with)]`).
pub fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    use serde::Deserialize;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}
