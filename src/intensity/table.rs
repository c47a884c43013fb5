//! The scores table (`schemas/scores.md`) and per-pair scoring.

use std::sync::Arc;

use arrow::array::{
    ArrayRef, Float64Array, Float64Builder, Int64Array, ListBuilder, RecordBatch, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};

use super::{Scorer, Scratch, Which};
use crate::features::{WindowSpec, window_ends, write_cond};
use crate::pairs::Pair;

/// Scores of every scored frame of one pair.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairScores {
    pub pair_id: String,
    /// Index of each scored frame among the pair's samples (not written to the table).
    pub sample: Vec<usize>,
    pub frame: Vec<i64>,
    pub t_s: Vec<f64>,
    pub js: Vec<f64>,
    pub w2: Vec<f64>,
    /// Conditioning vectors (s_foll, s_lead, a_hist), row-major, when requested.
    pub cond: Vec<f64>,
}

fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Scores every frame of `p` with a full, evenly spaced history.
pub fn score_pair(
    scorer: &Scorer,
    p: &Pair,
    spec: &WindowSpec,
    dt: f64,
    which: Which,
    emit_features: bool,
    sc: &mut Scratch,
) -> PairScores {
    let c = spec.cond_dim();
    let ends = window_ends(p, spec, dt, false);
    // Every column at its final length from the start: a scan keeps these columns of every
    // pair until it ends, and columns grown by pushing would hold up to twice their length
    // (1.5x on average: 75 B per frame held instead of 40 B, heaptrack on a fleet scan).
    let n = ends.len();
    let mut out = PairScores {
        pair_id: p.pair_id.clone(),
        sample: Vec::with_capacity(n),
        frame: Vec::with_capacity(n),
        t_s: Vec::with_capacity(n),
        js: Vec::with_capacity(n),
        w2: Vec::with_capacity(n),
        cond: Vec::with_capacity(if emit_features { n * c } else { 0 }),
    };
    let key = fnv(&p.pair_id);
    // Each pair's transport problems start cold: its scores do not depend on which pair this
    // thread scored before (`ot::Emd`'s warm start runs along the pair's frames).
    sc.emd.forget();
    let mut x = vec![0.0; c];
    for i in ends {
        write_cond(p, spec, i, &mut x);
        if !x.iter().all(|v| v.is_finite()) {
            continue;
        }
        let frame = p.samples.frame[i];
        let s = scorer.score(
            &x,
            which,
            key ^ (frame as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            sc,
        );
        out.sample.push(i);
        out.frame.push(frame);
        out.t_s.push(p.samples.t_s[i]);
        out.js.push(s.js);
        out.w2.push(s.w2);
        if emit_features {
            out.cond.extend_from_slice(&x);
        }
    }
    if out.sample.len() < n {
        // Frames skipped for a non-finite window (rare): give back what they reserved.
        for v in [&mut out.js, &mut out.w2, &mut out.t_s, &mut out.cond] {
            v.shrink_to_fit();
        }
        out.sample.shrink_to_fit();
        out.frame.shrink_to_fit();
    }
    out
}

/// Arrow schema of the scores table.
pub fn scores_schema(emit_features: bool) -> SchemaRef {
    let mut fields = vec![
        Field::new("pair_id", DataType::Utf8, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("t_s", DataType::Float64, false),
        Field::new("js", DataType::Float64, true),
        Field::new("w2", DataType::Float64, true),
    ];
    if emit_features {
        fields.push(Field::new(
            "cond",
            DataType::List(Arc::new(Field::new("item", DataType::Float64, true))),
            false,
        ));
    }
    Arc::new(Schema::new(fields))
}

/// One record batch of scores, pairs in the given order.
pub fn scores_batch(scores: &[PairScores], cond_dim: usize, emit_features: bool) -> RecordBatch {
    let n: usize = scores.iter().map(|s| s.frame.len()).sum();
    let mut ids = StringBuilder::with_capacity(n, n * 16);
    for s in scores {
        for _ in 0..s.frame.len() {
            ids.append_value(&s.pair_id);
        }
    }
    let nan_null = |v: f64| (!v.is_nan()).then_some(v);
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(ids.finish()),
        Arc::new(Int64Array::from_iter_values(
            scores.iter().flat_map(|s| s.frame.iter().copied()),
        )),
        Arc::new(Float64Array::from_iter_values(
            scores.iter().flat_map(|s| s.t_s.iter().copied()),
        )),
        Arc::new(Float64Array::from_iter(
            scores
                .iter()
                .flat_map(|s| s.js.iter().map(|v| nan_null(*v))),
        )),
        Arc::new(Float64Array::from_iter(
            scores
                .iter()
                .flat_map(|s| s.w2.iter().map(|v| nan_null(*v))),
        )),
    ];
    if emit_features {
        let mut lb = ListBuilder::new(Float64Builder::with_capacity(n * cond_dim));
        for s in scores {
            for row in s.cond.chunks_exact(cond_dim) {
                lb.values().append_slice(row);
                lb.append(true);
            }
        }
        cols.push(Arc::new(lb.finish()));
    }
    RecordBatch::try_new(scores_schema(emit_features), cols).expect("columns match the schema")
}
