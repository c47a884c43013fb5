//! Parquet writing and reading of Arrow record batches (zstd-compressed, readable by pandas,
//! polars and DuckDB).

use std::fs::File;
use std::path::Path;

use arrow::array::RecordBatch;
use arrow::datatypes::{DataType, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use crate::io::AtomicFile;
use crate::{Error, Result};

/// Rows per row group of a [`BatchWriter`] without `group_per_flush`. A writer holds its row
/// group in memory until the group is complete, and a scan writes its nine subsets at once, so
/// parquet's default of 1 Mi rows would let them hold up to 9 Mi rows; 64 Ki rows of a subset
/// are about 8 MB, and still large enough for readers to scan efficiently.
pub const ROWS_PER_GROUP: usize = 64 * 1024;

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
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(3).expect("valid level"),
            ))
            // Dictionaries for text columns only (pair ids repeat on every row of a pair). A
            // dictionary of float columns, where nearly every value is new, is dropped for
            // plain encoding at its size limit, but not before the writer holds it and its hash
            // table for each column of the row group: 200 MB over a scan's nine subset writers.
            .set_dictionary_enabled(false);
        for field in schema.fields() {
            if matches!(
                field.data_type(),
                DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View
            ) {
                props = props
                    .set_column_dictionary_enabled(ColumnPath::from(field.name().as_str()), true);
            }
        }
        props = if group_per_flush {
            // A row group per flush (per input of a scan) can mean tens of thousands of small
            // groups, whose metadata the writer holds until the footer is written: statistics
            // per group (min/max, for readers' predicate pushdown) but no page indexes, which
            // a group of a few pages does not need.
            props
                .set_max_row_group_row_count(None)
                .set_statistics_enabled(EnabledStatistics::Chunk)
                .set_offset_index_disabled(true)
        } else {
            props.set_max_row_group_row_count(Some(ROWS_PER_GROUP))
        };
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
    let reader = open_parquet(path)?;
    caught(path, || {
        reader
            .build()
            .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))?
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| Error::input(path, format!("corrupt Parquet data: {e}")))
    })
}

/// Opens a Parquet file for reading (row groups, metadata).
pub fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    caught(path, || {
        ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))
    })
}

/// A Parquet file whose footer has been parsed once, read one row group at a time.
///
/// The footer holds every row group's metadata, so it grows with the row groups: a frame table
/// of 30,000 inputs has a footer of several MB. Parsing it again for every row group made
/// reading such a table back quadratic (700 reads of the whole file's worth of footers in a
/// 10 GB fleet scan); here it is parsed once and shared by every read.
#[derive(Debug, Clone)]
pub struct ParquetFile {
    path: std::path::PathBuf,
    meta: ArrowReaderMetadata,
}

impl ParquetFile {
    /// Opens `path` and parses its footer.
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let meta = caught(path, || {
            ArrowReaderMetadata::load(&file, ArrowReaderOptions::default())
                .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))
        })?;
        Ok(ParquetFile {
            path: path.to_path_buf(),
            meta,
        })
    }

    /// Row groups in the file.
    pub fn row_groups(&self) -> usize {
        self.meta.metadata().num_row_groups()
    }

    /// The record batches of row group `i`.
    pub fn row_group(&self, i: usize) -> Result<Vec<RecordBatch>> {
        let path = self.path.as_path();
        if i >= self.row_groups() {
            return Err(Error::input(
                path,
                format!("no row group {i}: the file has {}", self.row_groups()),
            ));
        }
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        caught(path, || {
            ParquetRecordBatchReaderBuilder::new_with_metadata(file, self.meta.clone())
                .with_row_groups(vec![i])
                .build()
                .map_err(|e| Error::input(path, format!("not a readable Parquet file: {e}")))?
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(|e| Error::input(path, format!("corrupt Parquet data: {e}")))
        })
    }
}

/// Runs `f`, turning a panic into an error that names `path` (see
/// [`crate::error::panic::catch_quietly`]).
fn caught<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    crate::error::panic::catch_quietly(f)
        .unwrap_or_else(|why| Err(Error::input(path, format!("corrupt Parquet file: {why}"))))
}
