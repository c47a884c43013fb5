//! The canonical frame table: one row per 5 Hz sample of one follower behind one leader.
//!
//! The field list, types and units are documented in `schemas/frames.md`. In memory a table is a
//! list of [`Pair`]s (one car-following pair each, samples in time order); on disk and towards
//! other tools it is Arrow ([`pairs_to_batch`]) and Parquet ([`crate::pairs::FrameWriter`]).

use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringBuilder};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};

/// One car-following pair: a follower behind one leader over a contiguous stretch of time.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// Stable, readable identifier, e.g. `highd:26:f94-l86:0`.
    pub pair_id: String,
    /// The file the pair was read from.
    pub source: String,
    /// Recording (highD recording number, drive or run name).
    pub recording: String,
    /// Follower vehicle id in the source, if it has one.
    pub follower_id: Option<i64>,
    /// Leader vehicle id in the source, if it has one.
    pub leader_id: Option<i64>,
    /// Follower length along the lane, m.
    pub len_foll: Option<f64>,
    /// Leader length along the lane, m.
    pub len_lead: Option<f64>,
    /// The samples, in time order.
    pub samples: Samples,
}

/// Per-sample columns of a [`Pair`]; all vectors have the same length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// Source frame number (highD frame, or row index of the source table at its own rate).
    pub frame: Vec<i64>,
    /// Time, s (recording time for highD: frame / frameRate).
    pub t_s: Vec<f64>,
    /// Follower speed, m/s.
    pub v_foll: Vec<f64>,
    /// Follower longitudinal acceleration, m/s².
    pub a_foll: Vec<f64>,
    /// Leader speed, m/s.
    pub v_lead: Vec<f64>,
    /// Leader longitudinal acceleration, m/s² (`None` where the source has none).
    pub a_lead: Vec<Option<f64>>,
    /// Closing speed v_foll − v_lead, m/s (positive when the follower closes in).
    pub dv: Vec<f64>,
    /// Net bumper-to-bumper gap, m.
    pub gap: Vec<f64>,
    /// Lane id in the source (`None` where unknown).
    pub lane: Vec<Option<i64>>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// A copy of the samples at the given row indices.
    pub fn select(&self, rows: &[usize]) -> Samples {
        fn pick<T: Clone>(v: &[T], rows: &[usize]) -> Vec<T> {
            rows.iter().map(|&i| v[i].clone()).collect()
        }
        Samples {
            frame: pick(&self.frame, rows),
            t_s: pick(&self.t_s, rows),
            v_foll: pick(&self.v_foll, rows),
            a_foll: pick(&self.a_foll, rows),
            v_lead: pick(&self.v_lead, rows),
            a_lead: pick(&self.a_lead, rows),
            dv: pick(&self.dv, rows),
            gap: pick(&self.gap, rows),
            lane: pick(&self.lane, rows),
        }
    }

    /// Duration from the first to the last sample, s.
    pub fn duration_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

/// The Arrow schema of the frame table (see `schemas/frames.md`).
pub fn frame_schema() -> SchemaRef {
    let f = |name: &str, dt: DataType, nullable: bool| Field::new(name, dt, nullable);
    Arc::new(Schema::new(vec![
        f("pair_id", DataType::Utf8, false),
        f("source", DataType::Utf8, false),
        f("recording", DataType::Utf8, false),
        f("follower_id", DataType::Int64, true),
        f("leader_id", DataType::Int64, true),
        f("frame", DataType::Int64, false),
        f("t_s", DataType::Float64, false),
        f("v_foll", DataType::Float64, false),
        f("a_foll", DataType::Float64, false),
        f("v_lead", DataType::Float64, false),
        f("a_lead", DataType::Float64, true),
        f("dv", DataType::Float64, false),
        f("gap", DataType::Float64, false),
        f("len_foll", DataType::Float64, true),
        f("len_lead", DataType::Float64, true),
        f("lane", DataType::Int64, true),
    ]))
}

/// Builds one Arrow record batch holding every sample of `pairs`, in order.
pub fn pairs_to_batch(pairs: &[Pair]) -> RecordBatch {
    let n: usize = pairs.iter().map(|p| p.samples.len()).sum();
    let repeat_str = |get: &dyn Fn(&Pair) -> &str| -> ArrayRef {
        let mut b = StringBuilder::with_capacity(n, n * 16);
        for p in pairs {
            let s = get(p);
            for _ in 0..p.samples.len() {
                b.append_value(s);
            }
        }
        Arc::new(b.finish())
    };
    let repeat_opt_i64 = |get: &dyn Fn(&Pair) -> Option<i64>| -> ArrayRef {
        let it = pairs
            .iter()
            .flat_map(|p| std::iter::repeat_n(get(p), p.samples.len()));
        Arc::new(Int64Array::from_iter(it))
    };
    let repeat_opt_f64 = |get: &dyn Fn(&Pair) -> Option<f64>| -> ArrayRef {
        let it = pairs
            .iter()
            .flat_map(|p| std::iter::repeat_n(get(p), p.samples.len()));
        Arc::new(Float64Array::from_iter(it))
    };
    let f64s = |get: &dyn Fn(&Samples) -> &[f64]| -> ArrayRef {
        let v: Vec<f64> = pairs
            .iter()
            .flat_map(|p| get(&p.samples).iter().copied())
            .collect();
        Arc::new(Float64Array::from(v))
    };
    let columns: Vec<ArrayRef> = vec![
        repeat_str(&|p| &p.pair_id),
        repeat_str(&|p| &p.source),
        repeat_str(&|p| &p.recording),
        repeat_opt_i64(&|p| p.follower_id),
        repeat_opt_i64(&|p| p.leader_id),
        Arc::new(Int64Array::from_iter_values(
            pairs.iter().flat_map(|p| p.samples.frame.iter().copied()),
        )),
        f64s(&|s| &s.t_s),
        f64s(&|s| &s.v_foll),
        f64s(&|s| &s.a_foll),
        f64s(&|s| &s.v_lead),
        Arc::new(Float64Array::from_iter(
            pairs.iter().flat_map(|p| p.samples.a_lead.iter().copied()),
        )),
        f64s(&|s| &s.dv),
        f64s(&|s| &s.gap),
        repeat_opt_f64(&|p| p.len_foll),
        repeat_opt_f64(&|p| p.len_lead),
        Arc::new(Int64Array::from_iter(
            pairs.iter().flat_map(|p| p.samples.lane.iter().copied()),
        )),
    ];
    RecordBatch::try_new(frame_schema(), columns).expect("columns match the frame schema")
}

/// Splits record batches of the frame table back into [`Pair`]s.
///
/// Rows of one pair must be adjacent (as [`pairs_to_batch`] writes them). `what` names the input
/// in error messages.
pub fn batches_to_pairs(
    batches: &[RecordBatch],
    what: &std::path::Path,
) -> crate::Result<Vec<Pair>> {
    let mut pairs: Vec<Pair> = Vec::new();
    // Rows of the batches before this one, so that errors give the row in the file.
    let mut before = 0;
    for batch in batches {
        let c = crate::io::Columns::new(batch, what, "frame table", before);
        let utf8 = |name: &str| c.utf8(name);
        let i64s = |name: &str| c.i64(name);
        let f64s = |name: &str| c.f64(name);
        let (pid, src, rec) = (utf8("pair_id")?, utf8("source")?, utf8("recording")?);
        let (pid, src, rec) = (&pid, &src, &rec);

        let (fid, lid, frame, lane) = (
            i64s("follower_id")?,
            i64s("leader_id")?,
            i64s("frame")?,
            i64s("lane")?,
        );
        let names = [
            "t_s", "v_foll", "a_foll", "v_lead", "a_lead", "dv", "gap", "len_foll", "len_lead",
        ];
        let mut fc = Vec::with_capacity(names.len());
        for n in names {
            fc.push(f64s(n)?);
        }
        let opt_i = |a: &Int64Array, i: usize| a.is_valid(i).then(|| a.value(i));
        let opt_f = |a: &Float64Array, i: usize| a.is_valid(i).then(|| a.value(i));
        for i in 0..batch.num_rows() {
            for (n, null) in [
                ("pair_id", pid.is_null(i)),
                ("source", src.is_null(i)),
                ("recording", rec.is_null(i)),
                ("frame", frame.is_null(i)),
            ] {
                if null {
                    return Err(crate::Error::input(
                        what,
                        format!("column `{n}` has a null at row {}", before + i),
                    ));
                }
            }
            for (k, n) in names.iter().enumerate() {
                let nullable = matches!(*n, "a_lead" | "len_foll" | "len_lead");
                if !nullable && fc[k].is_null(i) {
                    return Err(crate::Error::input(
                        what,
                        format!("column `{n}` has a null at row {}", before + i),
                    ));
                }
            }
            let id = pid.value(i);
            if pairs.last().is_none_or(|p| p.pair_id != id) {
                pairs.push(Pair {
                    pair_id: id.to_string(),
                    source: src.value(i).to_string(),
                    recording: rec.value(i).to_string(),
                    follower_id: opt_i(&fid, i),
                    leader_id: opt_i(&lid, i),
                    len_foll: opt_f(&fc[7], i),
                    len_lead: opt_f(&fc[8], i),
                    samples: Samples::default(),
                });
            }
            let s = &mut pairs.last_mut().expect("pushed above").samples;
            s.frame.push(frame.value(i));
            s.t_s.push(fc[0].value(i));
            s.v_foll.push(fc[1].value(i));
            s.a_foll.push(fc[2].value(i));
            s.v_lead.push(fc[3].value(i));
            s.a_lead.push(opt_f(&fc[4], i));
            s.dv.push(fc[5].value(i));
            s.gap.push(fc[6].value(i));
            s.lane.push(opt_i(&lane, i));
        }
        before += batch.num_rows();
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(id: &str, n: usize) -> Pair {
        let mut s = Samples::default();
        for i in 0..n {
            s.frame.push(i as i64 * 5);
            s.t_s.push(i as f64 * 0.2);
            s.v_foll.push(10.0 + i as f64);
            s.a_foll.push(0.1);
            s.v_lead.push(9.0);
            s.a_lead.push(if i % 2 == 0 { Some(0.2) } else { None });
            s.dv.push(1.0 + i as f64);
            s.gap.push(20.0 - i as f64);
            s.lane.push(Some(3));
        }
        Pair {
            pair_id: id.into(),
            source: "x.csv".into(),
            recording: "1".into(),
            follower_id: Some(7),
            leader_id: None,
            len_foll: Some(4.5),
            len_lead: None,
            samples: s,
        }
    }

    #[test]
    fn batch_round_trip() {
        let pairs = vec![pair("a", 3), pair("b", 2)];
        let batch = pairs_to_batch(&pairs);
        assert_eq!(batch.num_rows(), 5);
        assert_eq!(batch.schema(), frame_schema());
        let back = batches_to_pairs(&[batch], std::path::Path::new("mem")).unwrap();
        assert_eq!(back, pairs);
    }
}
