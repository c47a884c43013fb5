//! Parquet writing and reading of Arrow record batches (zstd-compressed, readable by pandas,
//! polars and DuckDB).

use std::fs::File;
use std::path::Path;

use arrow::array::RecordBatch;
use arrow::datatypes::SchemaRef;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use super::AtomicFile;
use crate::pairs::{Pair, batches_to_pairs, frame_schema, pairs_to_batch};
use crate::{Error, Result};

/// Streams record batches of one schema into a Parquet file that appears only on
/// [`BatchWriter::finish`].
pub struct BatchWriter {
    file: AtomicFile,
    writer: ArrowWriter<File>,
    rows: usize,
}

impl BatchWriter {
    /// Starts writing `dest` with `schema`.
    pub fn create(dest: impl AsRef<Path>, schema: SchemaRef) -> Result<Self> {
        Self::create_with(dest, schema, false)
    }

    /// As [`BatchWriter::create`]; with `group_per_flush`, row groups have no size limit and end
    /// only at [`BatchWriter::flush`], so a reader can take back exactly what was written
    /// between two flushes.
    pub fn create_with(
        dest: impl AsRef<Path>,
        schema: SchemaRef,
        group_per_flush: bool,
    ) -> Result<Self> {
        let (file, handle) = AtomicFile::create(dest)?;
        let mut props = WriterProperties::builder().set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).expect("valid level"),
        ));
        if group_per_flush {
            props = props.set_max_row_group_row_count(None);
        }
        let props = props.build();
        let writer = ArrowWriter::try_new(handle, schema, Some(props))
            .map_err(|e| Error::output(file.dest(), e))?;
        Ok(BatchWriter {
            file,
            writer,
            rows: 0,
        })
    }

    /// Appends one batch.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        self.rows += batch.num_rows();
        self.writer
            .write(batch)
            .map_err(|e| Error::output(self.file.dest(), e))
    }

    /// Ends the current row group.
    pub fn flush(&mut self) -> Result<()> {
        self.writer
            .flush()
            .map_err(|e| Error::output(self.file.dest(), e))
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Finishes the file and moves it into place.
    pub fn finish(self) -> Result<()> {
        let BatchWriter { file, writer, .. } = self;
        writer.close().map_err(|e| Error::output(file.dest(), e))?;
        file.commit()
    }
}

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

/// Reads every record batch of a Parquet file.
pub fn read_batches(path: impl AsRef<Path>) -> Result<Vec<RecordBatch>> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))?;
    reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| Error::input(path, format!("corrupt Parquet data: {e}")))
}

/// Reads a frame table written by `cf-scan pairs`.
pub fn read_frames(path: impl AsRef<Path>) -> Result<Vec<Pair>> {
    let path = path.as_ref();
    batches_to_pairs(&read_batches(path)?, path)
}

fn open_frames(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))
}

/// Row groups of a frame table (one per [`FrameWriter::write`]).
pub fn frame_groups(path: impl AsRef<Path>) -> Result<usize> {
    Ok(open_frames(path.as_ref())?.metadata().num_row_groups())
}

/// The pairs of row group `i` of a frame table written by [`FrameWriter`].
pub fn read_frame_group(path: impl AsRef<Path>, i: usize) -> Result<Vec<Pair>> {
    let path = path.as_ref();
    let reader = open_frames(path)?
        .with_row_groups(vec![i])
        .build()
        .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))?;
    let batches = reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| Error::input(path, format!("corrupt Parquet data: {e}")))?;
    batches_to_pairs(&batches, path)
}
