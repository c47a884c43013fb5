//! Writing outputs: every file appears complete or not at all.

mod atomic;
pub mod fleet_mcap;
mod parquet_io;
pub mod plot;
pub mod review;
mod rrd;
pub mod sim_review;
mod staging;
pub mod table;

pub use atomic::AtomicFile;

/// A CSV field, quoted (RFC 4180) when it holds a comma, a quote or a newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
pub use parquet_io::{
    BatchWriter, FrameWriter, frame_groups, read_batches, read_frame_group, read_frames,
};
pub use staging::Staging;
