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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pairs::{Samples, pairs_to_batch};
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{BrotliLevel, Compression, GzipLevel, ZstdLevel};
    use parquet::file::properties::{WriterProperties, WriterVersion};

    /// Frame tables in every codec that pandas, polars, pyarrow, DuckDB and Spark write, in
    /// both data page versions, read back to the same pairs.
    #[test]
    fn every_codec_and_page_version() {
        let mut s = Samples::default();
        for i in 0..50 {
            s.frame.push(i);
            s.t_s.push(i as f64 * 0.2);
            s.v_foll.push(20.0 + (i as f64).sin());
            s.a_foll.push(0.1);
            s.v_lead.push(19.0);
            s.a_lead.push((i % 3 != 0).then_some(0.2));
            s.dv.push(1.0);
            s.gap.push(25.0);
            s.lane.push((i % 5 != 0).then_some(2));
        }
        let pairs = vec![Pair {
            pair_id: "r1:7->8".into(),
            source: "x.csv".into(),
            recording: "1".into(),
            follower_id: Some(7),
            leader_id: Some(8),
            len_foll: Some(4.5),
            len_lead: None,
            samples: s,
        }];
        let batch = pairs_to_batch(&pairs);
        let dir = tempfile::tempdir().unwrap();
        for codec in [
            Compression::UNCOMPRESSED,
            Compression::SNAPPY,
            Compression::GZIP(GzipLevel::default()),
            Compression::BROTLI(BrotliLevel::default()),
            Compression::LZ4,
            Compression::LZ4_RAW,
            Compression::ZSTD(ZstdLevel::default()),
        ] {
            for version in [WriterVersion::PARQUET_1_0, WriterVersion::PARQUET_2_0] {
                let p = dir.path().join(format!("{codec:?}-{version:?}.parquet"));
                let props = WriterProperties::builder()
                    .set_compression(codec)
                    .set_writer_version(version)
                    .build();
                let f = std::fs::File::create(&p).unwrap();
                let mut w = ArrowWriter::try_new(f, batch.schema(), Some(props)).unwrap();
                w.write(&batch).unwrap();
                w.close().unwrap();
                assert_eq!(read_frames(&p).unwrap(), pairs, "{codec:?} {version:?}");
            }
        }
    }
}
