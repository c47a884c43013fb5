//! The frame table on disk (`schemas/frames.md`): one Parquet row group per group of pairs
//! written, so that later stages can read it back one input at a time.

use std::path::Path;

use super::{Pair, batches_to_pairs, frame_schema, pairs_to_batch};
use crate::Result;
use crate::io::{BatchWriter, open_parquet, read_batches, read_row_group};

/// Writes the frame table (see `schemas/frames.md`) one group of pairs at a time, e.g. one
/// recording at a time: each [`FrameWriter::write`] is one Parquet row group, which
/// [`read_frame_group`] reads back.
pub struct FrameWriter {
    inner: BatchWriter,
    pairs: usize,
}

impl FrameWriter {
    /// Starts writing the frame table to `dest`.
    pub fn create(dest: impl AsRef<Path>) -> Result<Self> {
        Ok(FrameWriter {
            inner: BatchWriter::create_with(dest, frame_schema(), true)?,
            pairs: 0,
        })
    }

    /// Appends the samples of `pairs`.
    pub fn write(&mut self, pairs: &[Pair]) -> Result<()> {
        if pairs.is_empty() {
            return Ok(());
        }
        self.pairs += pairs.len();
        self.inner.write(&pairs_to_batch(pairs))?;
        self.inner.flush()
    }

    /// Pairs and rows written so far.
    pub fn counts(&self) -> (usize, usize) {
        (self.pairs, self.inner.rows())
    }

    /// Finishes the file and moves it into place.
    pub fn finish(self) -> Result<()> {
        self.inner.finish()
    }
}

/// Reads a frame table written by `cf-scan pairs`.
pub fn read_frames(path: impl AsRef<Path>) -> Result<Vec<Pair>> {
    let path = path.as_ref();
    batches_to_pairs(&read_batches(path)?, path)
}

/// Row groups of a frame table (one per [`FrameWriter::write`]).
pub fn frame_groups(path: impl AsRef<Path>) -> Result<usize> {
    Ok(open_parquet(path.as_ref())?.metadata().num_row_groups())
}

/// The pairs of row group `i` of a frame table written by [`FrameWriter`].
pub fn read_frame_group(path: impl AsRef<Path>, i: usize) -> Result<Vec<Pair>> {
    let path = path.as_ref();
    batches_to_pairs(&read_row_group(path, i)?, path)
}
