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

use crate::io::AtomicFile;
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

/// Opens a Parquet file for reading (row groups, metadata).
pub fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))
}

/// The record batches of row group `i` of a Parquet file.
pub fn read_row_group(path: &Path, i: usize) -> Result<Vec<RecordBatch>> {
    let reader = open_parquet(path)?
        .with_row_groups(vec![i])
        .build()
        .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))?;
    reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| Error::input(path, format!("corrupt Parquet data: {e}")))
}
