//! CSV reading through polars with an explicit schema, and column extraction with errors that
//! name the file, the column and the row.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use polars::prelude::{CsvReadOptions, DataFrame, DataType, Field, Schema, SerReader};

use crate::{Error, Result};

/// The type a column is read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    F64,
    I64,
    Str,
}

/// Reads the header line of a CSV file (names trimmed, quotes and a UTF-8 BOM removed).
pub(crate) fn read_header(path: &Path) -> Result<Vec<String>> {
    use std::io::Read as _;
    // A longer first line (a binary file, a file without line breaks) is refused without
    // reading it whole.
    const MAX_HEADER: u64 = MAX_LINE as u64;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut line = String::new();
    let n = BufReader::new(file)
        .take(MAX_HEADER + 1)
        .read_line(&mut line)
        .map_err(|e| Error::input(path, format!("the header line cannot be read: {e}")))?;
    if n == 0 || line.trim().is_empty() {
        return Err(Error::input(path, "the file is empty (no header line)"));
    }
    if n as u64 > MAX_HEADER && !line.ends_with('\n') {
        return Err(Error::input(
            path,
            format!(
                "the first line is longer than {} MiB: not a CSV header",
                MAX_HEADER >> 20
            ),
        ));
    }
    let line = line
        .trim_start_matches('\u{feff}')
        .trim_end_matches(['\r', '\n']);
    Ok(line
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect())
}

/// Checks that `header` is exactly `expected` (names and order) and says what differs if not.
pub(crate) fn expect_header(path: &Path, header: &[String], expected: &[&str]) -> Result<()> {
    if header
        .iter()
        .map(String::as_str)
        .eq(expected.iter().copied())
    {
        return Ok(());
    }
    let missing: Vec<&str> = expected
        .iter()
        .copied()
        .filter(|e| !header.iter().any(|h| h == e))
        .collect();
    let extra: Vec<&str> = header
        .iter()
        .map(String::as_str)
        .filter(|h| !expected.contains(h))
        .collect();
    let msg = if !missing.is_empty() {
        format!(
            "missing column(s) {}; expected the official columns {}",
            quote_list(&missing),
            expected.join(",")
        )
    } else if !extra.is_empty() {
        format!("unexpected column(s) {}", quote_list(&extra))
    } else {
        format!(
            "columns are not in the official order; expected {}",
            expected.join(",")
        )
    };
    Err(Error::input(path, msg))
}

/// The names quoted, the first 20 of a longer list and how many more (a header of a million
/// columns gives a line, not megabytes).
pub(crate) fn quote_list(names: &[&str]) -> String {
    const SHOWN: usize = 20;
    let mut s = names
        .iter()
        .take(SHOWN)
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        s.push_str(&format!(" and {} more", names.len() - SHOWN));
    }
    s
}

/// A CSV file read into memory with known column types.
pub(crate) struct CsvTable {
    pub path: PathBuf,
    pub df: DataFrame,
}

impl CsvTable {
    /// Reads `path`, whose header is `header`, with the given type per column. Columns not in
    /// `kinds` are read as strings; `project` limits which columns are materialised.
    pub fn read(
        path: &Path,
        header: &[String],
        kind_of: impl Fn(&str) -> Kind,
        project: Option<&[String]>,
    ) -> Result<CsvTable> {
        let schema: Schema = header
            .iter()
            .map(|name| {
                let dt = match kind_of(name) {
                    Kind::F64 => DataType::Float64,
                    Kind::I64 => DataType::Int64,
                    Kind::Str => DataType::String,
                };
                Field::new(name.as_str().into(), dt)
            })
            .collect();
        let bytes = read_checked(path)?;
        let mut opts = CsvReadOptions::default()
            .with_has_header(true)
            .with_schema(Some(Arc::new(schema)));
        if let Some(cols) = project {
            opts = opts.with_columns(Some(cols.iter().map(|c| c.as_str().into()).collect()));
        }
        // polars panics on some malformed numbers (found by the `pair_table` fuzz target).
        let df = crate::error::panic::catch_quietly(|| {
            opts.into_reader_with_file_handle(std::io::Cursor::new(bytes))
                .finish()
                .map_err(|e| polars_message(&e))
        })
        .unwrap_or_else(|why| Err(format!("the CSV reader failed: {why}")))
        .map_err(|e| Error::input(path, format!("cannot parse CSV: {e}")))?;
        Ok(CsvTable {
            path: path.to_path_buf(),
            df,
        })
    }

    pub fn rows(&self) -> usize {
        self.df.height()
    }

    fn column(&self, name: &str) -> Result<&polars::prelude::Column> {
        self.df
            .column(name)
            .map_err(|_| Error::input(&self.path, format!("missing column `{name}`")))
    }

    fn null_error(&self, name: &str, row: usize) -> Error {
        // Row numbers as a user sees them in an editor: the header is line 1.
        if row + 1 == self.rows() {
            return Error::input(
                &self.path,
                format!(
                    "the last line ({}) is incomplete: no value for `{name}` (is the file truncated?)",
                    row + 2
                ),
            );
        }
        Error::input(
            &self.path,
            format!(
                "empty or missing value in column `{name}` at line {}",
                row + 2
            ),
        )
    }

    /// A float column without nulls.
    pub fn f64(&self, name: &str) -> Result<Vec<f64>> {
        let ca = self
            .column(name)?
            .f64()
            .map_err(|e| Error::input(&self.path, format!("column `{name}`: {e}")))?;
        ca.iter()
            .enumerate()
            .map(|(i, v)| v.ok_or_else(|| self.null_error(name, i)))
            .collect()
    }

    /// An integer column without nulls.
    pub fn i64(&self, name: &str) -> Result<Vec<i64>> {
        let ca = self
            .column(name)?
            .i64()
            .map_err(|e| Error::input(&self.path, format!("column `{name}`: {e}")))?;
        ca.iter()
            .enumerate()
            .map(|(i, v)| v.ok_or_else(|| self.null_error(name, i)))
            .collect()
    }

    /// A string column; empty cells become empty strings.
    pub fn str(&self, name: &str) -> Result<Vec<String>> {
        let ca = self
            .column(name)?
            .str()
            .map_err(|e| Error::input(&self.path, format!("column `{name}`: {e}")))?;
        Ok(ca
            .iter()
            .map(|v| v.unwrap_or_default().to_string())
            .collect())
    }
}

/// The useful part of a polars error: its first paragraph and the file offset, without the hints
/// meant for Python users.
fn polars_message(e: &polars::prelude::PolarsError) -> String {
    let text = e.to_string();
    let mut parts: Vec<&str> = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with("You might want to try") || l.starts_with("Original error") {
            break;
        }
        // polars' advice names its own reader options, which cf-scan does not expose.
        let l = l
            .split("; Consider setting")
            .next()
            .unwrap_or(l)
            .split(" Consider setting")
            .next()
            .unwrap_or(l)
            .trim();
        if !l.is_empty() {
            parts.push(l);
        }
    }
    // polars quotes the value it could not parse; a line of a gigabyte is not repeated.
    let msg = parts.join("; ");
    match msg.char_indices().nth(500) {
        Some((i, _)) => format!("{} [... {} more bytes]", &msg[..i], msg.len() - i),
        None => msg,
    }
}

/// Longest CSV line read, bytes: a row of a million numbers. A longer line (a corrupt file, a
/// binary one) is refused before the file is parsed, which would hold it several times over.
const MAX_LINE: usize = 16 << 20;

/// Reads `path` into memory, checking in the same pass that no line is longer than
/// [`MAX_LINE`].
///
/// The parser gets these bytes rather than the path: polars would map the file into memory,
/// and a file truncated while it is mapped and parsed (a log being rotated, an input rewritten
/// during a scan, which reads one input ahead of the scoring) kills the process with SIGBUS.
/// Read this way, a changed file is a short read, which the run's check of its inputs' sizes
/// and times reports as an error naming it.
fn read_checked(path: &Path) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map(|m| m.len() as usize).unwrap_or(0);
    let mut out = Vec::with_capacity(size);
    let mut r = BufReader::with_capacity(1 << 20, file);
    let (mut line, mut len) = (1usize, 0usize);
    loop {
        let buf = r.fill_buf().map_err(|e| Error::io(path, e))?;
        if buf.is_empty() {
            return Ok(out);
        }
        out.extend_from_slice(buf);
        let n = buf.len();
        let mut start = 0;
        while let Some(i) = buf[start..].iter().position(|&b| b == b'\n') {
            if len + i > MAX_LINE {
                break;
            }
            line += 1;
            len = 0;
            start += i + 1;
        }
        len += n - start;
        if len > MAX_LINE {
            return Err(Error::input(
                path,
                format!(
                    "line {line} is longer than {} MiB: not a CSV table",
                    MAX_LINE >> 20
                ),
            ));
        }
        r.consume(n);
    }
}

#[cfg(test)]
mod tests {
    /// A million unexpected columns are named in one short line.
    #[test]
    fn long_column_lists_are_cut() {
        let names: Vec<String> = (0..1_000_000).map(|i| format!("c{i}")).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let s = super::quote_list(&refs);
        assert!(
            s.starts_with("`c0`, `c1`") && s.ends_with("and 999980 more"),
            "{s}"
        );
        assert!(s.len() < 300);
        assert_eq!(super::quote_list(&["a", "b"]), "`a`, `b`");
    }
}
