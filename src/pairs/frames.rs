//! The frame table on disk (`schemas/frames.md`): one Parquet row group per group of pairs
//! written, so that later stages can read it back one input at a time.

use std::path::{Path, PathBuf};

use super::{Pair, batches_to_pairs, frame_schema, pairs_to_batch};
use crate::Result;
use crate::io::{BatchWriter, ParquetFile, read_batches};

/// Writes the frame table (see `schemas/frames.md`) one group of pairs at a time, e.g. one
/// recording at a time: each [`FrameWriter::write`] is one Parquet row group, which
/// [`FrameTable::group`] reads back.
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

/// A frame table opened once (its footer parsed once) and read one row group (one group of
/// pairs written by [`FrameWriter::write`]) at a time.
#[derive(Debug, Clone)]
pub struct FrameTable {
    file: ParquetFile,
    path: PathBuf,
}

impl FrameTable {
    /// Opens the frame table at `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Ok(FrameTable {
            file: ParquetFile::open(path)?,
            path: path.to_path_buf(),
        })
    }

    /// Row groups (groups of pairs) in the table.
    pub fn groups(&self) -> usize {
        self.file.row_groups()
    }

    /// The pairs of row group `i`.
    pub fn group(&self, i: usize) -> Result<Vec<Pair>> {
        batches_to_pairs(&self.file.row_group(i)?, &self.path)
    }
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

    /// A table of many groups opened once reads every group back as written, and a group
    /// that is not there is an error naming the file.
    #[test]
    fn frame_table_reads_each_group() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.parquet");
        let mut fw = FrameWriter::create(&path).unwrap();
        let mut written = Vec::new();
        for g in 0..40 {
            let mut s = Samples::default();
            for i in 0..(g % 7 + 1) {
                s.frame.push(i);
                s.t_s.push(i as f64 * 0.2);
                s.v_foll.push(g as f64);
                s.a_foll.push(0.0);
                s.v_lead.push(1.0);
                s.a_lead.push(None);
                s.dv.push(0.5);
                s.gap.push(10.0 + g as f64);
                s.lane.push(None);
            }
            let pairs = vec![Pair {
                pair_id: format!("g{g}"),
                source: "x".into(),
                recording: "1".into(),
                follower_id: None,
                leader_id: None,
                len_foll: None,
                len_lead: None,
                samples: s,
            }];
            fw.write(&pairs).unwrap();
            written.push(pairs);
        }
        fw.finish().unwrap();
        let table = FrameTable::open(&path).unwrap();
        assert_eq!(table.groups(), 40);
        for (g, pairs) in written.iter().enumerate().rev() {
            assert_eq!(&table.group(g).unwrap(), pairs, "group {g}");
        }
        let err = table.group(40).unwrap_err().to_string();
        assert!(
            err.contains("frames.parquet") && err.contains("no row group 40"),
            "{err}"
        );
    }
}
