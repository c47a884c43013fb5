//! Columns of Parquet tables that other tools wrote, read as the types cf-scan computes with.
//!
//! pandas, polars, pyarrow, DuckDB and Spark store the same column with different Arrow types:
//! strings as `utf8`, `large_utf8`, `utf8_view` or dictionary-encoded; ids and lanes as int32,
//! int64 or (pandas, once a null appears) float64; times as float seconds, durations or
//! timestamps. A column is accepted when its value is unambiguous in the type cf-scan wants
//! (every integer type as int64 when it fits, a float id only when each value is whole, a
//! duration or timestamp as seconds), and refused with an error that names the file, the column,
//! its type and, for a value that does not convert, the row.

use arrow::array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::compute::{CastOptions, cast_with_options};
use arrow::datatypes::{DataType, TimeUnit};
use std::path::Path;

use crate::{Error, Result};

/// The columns of one record batch of `path`, read by name.
pub struct Columns<'a> {
    batch: &'a RecordBatch,
    path: &'a Path,
    /// What the table is, for errors ("frame table", "subset").
    table: &'a str,
    /// Rows of the file before this batch, so that errors give the row in the file.
    first_row: usize,
}

impl<'a> Columns<'a> {
    /// The columns of `batch`, whose first row is row `first_row` of the file.
    pub fn new(batch: &'a RecordBatch, path: &'a Path, table: &'a str, first_row: usize) -> Self {
        Columns {
            batch,
            path,
            table,
            first_row,
        }
    }

    fn get(&self, name: &str) -> Result<&'a ArrayRef> {
        self.batch.column_by_name(name).ok_or_else(|| {
            Error::input(self.path, format!("{} has no column `{name}`", self.table))
        })
    }

    fn err(&self, name: &str, why: impl std::fmt::Display) -> Error {
        Error::input(self.path, format!("{} column `{name}`: {why}", self.table))
    }

    /// Column `name` as float64 (floats, integers, decimals; durations and timestamps in
    /// seconds).
    pub fn f64(&self, name: &str) -> Result<Float64Array> {
        self.f64_of(name, self.get(name)?)
    }

    /// Like [`Columns::f64`], `None` when the table has no such column.
    pub fn f64_opt(&self, name: &str) -> Result<Option<Float64Array>> {
        match self.batch.column_by_name(name) {
            Some(c) => self.f64_of(name, c).map(Some),
            None => Ok(None),
        }
    }

    fn f64_of(&self, name: &str, c: &ArrayRef) -> Result<Float64Array> {
        // Units per second: a division rounds correctly (200000 µs is 0.2 s, not 0.19999…).
        let per_second = |unit: &TimeUnit| match unit {
            TimeUnit::Second => 1.0,
            TimeUnit::Millisecond => 1e3,
            TimeUnit::Microsecond => 1e6,
            TimeUnit::Nanosecond => 1e9,
        };
        let scale = match c.data_type() {
            DataType::Float64 => return Ok(downcast::<Float64Array>(c).clone()),
            DataType::Float16
            | DataType::Float32
            | DataType::Int8
            | DataType::Int16
            | DataType::Int32
            | DataType::Int64
            | DataType::UInt8
            | DataType::UInt16
            | DataType::UInt32
            | DataType::UInt64
            | DataType::Decimal32(..)
            | DataType::Decimal64(..)
            | DataType::Decimal128(..)
            | DataType::Decimal256(..) => None,
            DataType::Duration(u) | DataType::Timestamp(u, _) => Some(per_second(u)),
            DataType::Dictionary(_, v) if is_number(v) => None,
            other => return Err(self.err(name, format!("{other} where numbers are expected"))),
        };
        let c = match scale {
            // Durations and timestamps: their integer count of units, then seconds.
            Some(s) => {
                let n = self.cast(name, c, &DataType::Int64)?;
                let n = downcast::<Int64Array>(&n);
                n.iter().map(|x| x.map(|x| x as f64 / s)).collect()
            }
            None => downcast::<Float64Array>(&self.cast(name, c, &DataType::Float64)?).clone(),
        };
        Ok(c)
    }

    /// Column `name` as int64: every integer type whose values fit, and floats whose every
    /// value is whole (pandas stores an integer column with nulls as float64).
    pub fn i64(&self, name: &str) -> Result<Int64Array> {
        let c = self.get(name)?;
        match c.data_type() {
            DataType::Int64 => Ok(downcast::<Int64Array>(c).clone()),
            DataType::Int8
            | DataType::Int16
            | DataType::Int32
            | DataType::UInt8
            | DataType::UInt16
            | DataType::UInt32
            | DataType::UInt64 => {
                Ok(downcast::<Int64Array>(&self.cast(name, c, &DataType::Int64)?).clone())
            }
            DataType::Dictionary(_, v) if is_number(v) && !is_float(v) => {
                Ok(downcast::<Int64Array>(&self.cast(name, c, &DataType::Int64)?).clone())
            }
            t if is_float(t) || matches!(t, DataType::Dictionary(_, v) if is_float(v)) => {
                let f = self.f64_of(name, c)?;
                // 2^53: every integer up to it is exact in float64.
                const EXACT: f64 = 9_007_199_254_740_992.0;
                f.iter()
                    .enumerate()
                    .map(|(row, x)| match x {
                        None => Ok(None),
                        Some(x) if x.fract() == 0.0 && x.abs() <= EXACT => Ok(Some(x as i64)),
                        Some(x) => Err(self.err(
                            name,
                            format!(
                                "{x} at row {} is not a whole number (an integer column)",
                                self.first_row + row
                            ),
                        )),
                    })
                    .collect()
            }
            other => Err(self.err(name, format!("{other} where integers are expected"))),
        }
    }

    /// Column `name` as utf8 (`utf8`, `large_utf8`, `utf8_view`, dictionary-encoded strings).
    pub fn utf8(&self, name: &str) -> Result<StringArray> {
        self.utf8_of(name, self.get(name)?)
    }

    /// Like [`Columns::utf8`], `None` when the table has no such column.
    pub fn utf8_opt(&self, name: &str) -> Result<Option<StringArray>> {
        match self.batch.column_by_name(name) {
            Some(c) => self.utf8_of(name, c).map(Some),
            None => Ok(None),
        }
    }

    fn utf8_of(&self, name: &str, c: &ArrayRef) -> Result<StringArray> {
        let string =
            |t: &DataType| matches!(t, DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View);
        match c.data_type() {
            DataType::Utf8 => Ok(downcast::<StringArray>(c).clone()),
            t if string(t) || matches!(t, DataType::Dictionary(_, v) if string(v)) => {
                Ok(downcast::<StringArray>(&self.cast(name, c, &DataType::Utf8)?).clone())
            }
            other => Err(self.err(name, format!("{other} where strings are expected"))),
        }
    }

    /// An exact cast: a value that does not fit is an error, never a null.
    fn cast(&self, name: &str, c: &ArrayRef, to: &DataType) -> Result<ArrayRef> {
        let opts = CastOptions {
            safe: false,
            ..Default::default()
        };
        cast_with_options(c, to, &opts)
            .map_err(|e| self.err(name, format!("{} as {to}: {e}", c.data_type())))
    }
}

fn is_float(t: &DataType) -> bool {
    matches!(t, DataType::Float16 | DataType::Float32 | DataType::Float64)
}

fn is_number(t: &DataType) -> bool {
    is_float(t) || t.is_integer()
}

fn downcast<T: 'static>(c: &ArrayRef) -> &T {
    c.as_any()
        .downcast_ref::<T>()
        .expect("the array has the type just matched or cast to")
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{
        DictionaryArray, Float32Array, Int32Array, LargeStringArray, StringViewArray,
        TimestampMillisecondArray, UInt64Array,
    };
    use arrow::datatypes::Int8Type;
    use std::sync::Arc;

    fn batch(cols: Vec<(&str, ArrayRef)>) -> RecordBatch {
        RecordBatch::try_from_iter(cols).unwrap()
    }

    #[test]
    fn unambiguous_types_are_read_and_the_rest_named() {
        let p = Path::new("t.parquet");
        let b = batch(vec![
            (
                "large",
                Arc::new(LargeStringArray::from(vec!["a", "b"])) as ArrayRef,
            ),
            ("view", Arc::new(StringViewArray::from(vec!["a", "b"]))),
            (
                "dict",
                Arc::new(DictionaryArray::<Int8Type>::from_iter(["a", "b"])),
            ),
            ("i32", Arc::new(Int32Array::from(vec![Some(3), None]))),
            ("whole", Arc::new(Float64Array::from(vec![Some(3.0), None]))),
            ("half", Arc::new(Float64Array::from(vec![3.0, 2.5]))),
            ("big", Arc::new(UInt64Array::from(vec![1, u64::MAX]))),
            ("f32", Arc::new(Float32Array::from(vec![0.5, 1.5]))),
            (
                "ts",
                Arc::new(TimestampMillisecondArray::from(vec![1_500, 200])),
            ),
        ]);
        let c = Columns::new(&b, p, "frame table", 100);
        for n in ["large", "view", "dict"] {
            let s = c.utf8(n).unwrap();
            assert_eq!((s.value(0), s.value(1)), ("a", "b"), "{n}");
        }
        assert_eq!(c.i64("i32").unwrap(), Int64Array::from(vec![Some(3), None]));
        assert_eq!(
            c.i64("whole").unwrap(),
            Int64Array::from(vec![Some(3), None])
        );
        let e = c.i64("half").unwrap_err().to_string();
        assert!(
            e.contains("t.parquet") && e.contains("`half`") && e.contains("row 101"),
            "{e}"
        );
        let e = c.i64("big").unwrap_err().to_string();
        assert!(e.contains("`big`"), "{e}");
        assert_eq!(c.f64("f32").unwrap(), Float64Array::from(vec![0.5, 1.5]));
        assert_eq!(c.f64("ts").unwrap(), Float64Array::from(vec![1.5, 0.2]));
        assert_eq!(c.f64("i32").unwrap().value(0), 3.0);
        let e = c.f64("large").unwrap_err().to_string();
        assert!(e.contains("`large`") && e.contains("numbers"), "{e}");
        let e = c.utf8("i32").unwrap_err().to_string();
        assert!(e.contains("strings"), "{e}");
        let e = c.f64("nope").unwrap_err().to_string();
        assert!(e.contains("frame table has no column `nope`"), "{e}");
        assert!(c.f64_opt("nope").unwrap().is_none());
    }
}
