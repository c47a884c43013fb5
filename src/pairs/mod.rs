//! Car-following pairs: the canonical frame table (in memory and on disk) and the options of
//! pair extraction shared by every input format. The extraction rules of each format live with
//! its reader in [`crate::ingest`].

mod extract;
mod frames;
pub mod quality;
mod summary;
mod table;

pub use extract::{ExtractOptions, Rules};
pub use frames::{FrameTable, FrameWriter, read_frames};
pub use summary::{ExtractionSummary, SourceSummary};
pub use table::{Pair, Samples, batches_to_pairs, frame_schema, pairs_to_batch};
