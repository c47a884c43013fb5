//! Car-following pairs: the canonical frame table and the rules that extract pairs from
//! trajectory data.

pub mod highd;
mod summary;
mod table;

pub use highd::{ExtractOptions, Rules};
pub use summary::{ExtractionSummary, SourceSummary};
pub use table::{Pair, Samples, batches_to_pairs, frame_schema, pairs_to_batch};
