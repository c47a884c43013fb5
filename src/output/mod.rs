//! Writing outputs: every file appears complete or not at all.

mod atomic;
mod parquet_io;

pub use atomic::AtomicFile;
pub use parquet_io::{BatchWriter, FrameWriter, read_batches, read_frames};
