//! Training subsets sampled from the scores: interactive (top p % by intensity),
//! non-interactive (bottom p %) and random (2p % drawn uniformly, seeded), within each pair (the
//! study's setting) or over the whole population.
//!
//! Sizes: a group of `n` eligible frames gives `round(p·n/100)` interactive and non-interactive
//! frames and `min(n, round(2p·n/100))` random ones (halves rounded away from zero), so with
//! `--per pair` the subset size is the sum of these over pairs and with `--per population` it is
//! the formula applied once. Ties at a threshold are broken by position (pair order, then time),
//! so the selection is deterministic; every interactive frame has intensity ≥ its threshold and
//! every non-interactive frame ≤ its threshold.

use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::pairs::Pair;

/// Which kind of subset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Interactive,
    NonInteractive,
    Random,
}

impl Kind {
    pub const ALL: [Kind; 3] = [Kind::Interactive, Kind::NonInteractive, Kind::Random];

    /// File-name stem, e.g. `interactive`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Interactive => "interactive",
            Kind::NonInteractive => "non_interactive",
            Kind::Random => "random",
        }
    }
}

/// Where the fractions apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Per {
    /// Within each pair (trajectory), as the study samples.
    Pair,
    /// Over all eligible frames of all pairs.
    Population,
}

/// One subset to draw: `kind` at `pct` percent (the random subset draws `2·pct` percent).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SubsetSpec {
    pub kind: Kind,
    pub pct: f64,
}

impl SubsetSpec {
    /// File stem, e.g. `interactive_3pct` (the random subset is named by its p, not 2p).
    pub fn stem(&self) -> String {
        format!("{}_{}pct", self.kind.name(), fmt_pct(self.pct))
    }

    /// Frames drawn from a group of `n` eligible frames.
    pub fn size(&self, n: usize) -> usize {
        let p = match self.kind {
            Kind::Random => 2.0 * self.pct,
            _ => self.pct,
        };
        ((p * n as f64 / 100.0).round() as usize).min(n)
    }
}

/// `3` for 3.0, `0.5` for 0.5.
pub fn fmt_pct(p: f64) -> String {
    if p.fract() == 0.0 {
        format!("{}", p as i64)
    } else {
        format!("{p}")
    }
}

/// The frames chosen from one group, as indices into the group's score slice, in increasing
/// order, with the threshold (None for random subsets and empty selections). Indices are 32-bit
/// (a scan keeps every subset's rows until it writes them: half the memory of `usize`).
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub rows: Vec<u32>,
    pub threshold: Option<f64>,
}

/// Selects `spec` from the scores of one group; `seed` drives the random subset only.
///
/// Scores must be finite (the scorer never returns anything else).
pub fn select(scores: &[f64], spec: &SubsetSpec, seed: u64) -> Selection {
    // A scan holds 40 bytes and more per frame in memory: 2^32 frames in one group are far
    // beyond any machine it runs on.
    let n = scores.len();
    let n32 = u32::try_from(n).expect("fewer than 2^32 frames in a group");
    let k = spec.size(n);
    if k == 0 {
        return Selection {
            rows: Vec::new(),
            threshold: None,
        };
    }
    match spec.kind {
        Kind::Interactive | Kind::NonInteractive => {
            let mut idx: Vec<u32> = (0..n32).collect();
            let desc = spec.kind == Kind::Interactive;
            let cmp = |a: &u32, b: &u32| {
                let o = scores[*a as usize].total_cmp(&scores[*b as usize]);
                (if desc { o.reverse() } else { o }).then(a.cmp(b))
            };
            // Partial selection: O(n) average, then only the chosen k are sorted.
            if k < n {
                idx.select_nth_unstable_by(k - 1, cmp);
                idx.truncate(k);
                // The selection is kept until the subsets are written: without this it would
                // keep the capacity of all n rows (4 B per eligible frame for each of a scan's
                // nine subsets).
                idx.shrink_to_fit();
            }
            let threshold = idx.iter().map(|&i| scores[i as usize]).reduce(if desc {
                f64::min
            } else {
                f64::max
            });
            idx.sort_unstable();
            Selection {
                rows: idx,
                threshold,
            }
        }
        Kind::Random => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            // Partial Fisher–Yates: the first k of a uniform random permutation.
            let mut idx: Vec<u32> = (0..n32).collect();
            for i in 0..k {
                let j = rng.random_range(i..n);
                idx.swap(i, j);
            }
            idx.truncate(k);
            idx.shrink_to_fit();
            idx.sort_unstable();
            Selection {
                rows: idx,
                threshold: None,
            }
        }
    }
}

/// A seed for the random subset of one group: mixes the run seed, the group key and the
/// fraction, so that a pair's draw does not depend on which other pairs were scanned.
pub fn group_seed(seed: u64, key: &str, pct: f64) -> u64 {
    let h = key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ h ^ pct.to_bits().rotate_left(17)
}

/// Whether sample `i` of `p` can be sampled into a subset: it has a next sample one period
/// `dt` later (within a quarter period), whose speed and gap the row carries
/// (`schemas/subsets.md`, eligible frames).
pub fn has_next(p: &Pair, i: usize, dt: f64) -> bool {
    i + 1 < p.samples.len() && ((p.samples.t_s[i + 1] - p.samples.t_s[i]) / dt - 1.0).abs() < 0.25
}

/// Schema of a subset dataset (`schemas/subsets.md`).
pub fn subset_schema() -> SchemaRef {
    let f = |n: &str, t: DataType, null: bool| Field::new(n, t, null);
    Arc::new(Schema::new(vec![
        f("pair_id", DataType::Utf8, false),
        f("frame", DataType::Int64, false),
        f("t_s", DataType::Float64, false),
        f("v_foll", DataType::Float64, false),
        f("v_lead", DataType::Float64, false),
        f("dv", DataType::Float64, false),
        f("gap", DataType::Float64, false),
        f("a_foll", DataType::Float64, false),
        f("v_foll_next", DataType::Float64, false),
        f("gap_next", DataType::Float64, false),
        f("dt_s", DataType::Float64, false),
        f("js", DataType::Float64, false),
        f("w2", DataType::Float64, false),
        f("threshold", DataType::Float64, true),
    ]))
}

/// Rows of one subset: sample `i` of `pair` with its scores, the next sample's speed and gap,
/// and the threshold the row was chosen against.
#[derive(Debug, Default)]
pub struct SubsetRows {
    /// The sampling period, s: the next sample is one period later (column `dt_s`).
    dt_s: f64,
    pair_id: Vec<String>,
    frame: Vec<i64>,
    cols: [Vec<f64>; 10],
    threshold: Vec<Option<f64>>,
}

impl SubsetRows {
    /// No rows yet, of a scan sampled every `dt_s` seconds.
    pub fn new(dt_s: f64) -> Self {
        SubsetRows {
            dt_s,
            ..Default::default()
        }
    }

    /// Appends sample `i` (which must have a next sample) of `pair`.
    pub fn push(&mut self, pair: &Pair, i: usize, js: f64, w2: f64, threshold: Option<f64>) {
        let s = &pair.samples;
        self.pair_id.push(pair.pair_id.clone());
        self.frame.push(s.frame[i]);
        let vals = [
            s.t_s[i],
            s.v_foll[i],
            s.v_lead[i],
            s.dv[i],
            s.gap[i],
            s.a_foll[i],
            s.v_foll[i + 1],
            s.gap[i + 1],
            js,
            w2,
        ];
        for (c, v) in self.cols.iter_mut().zip(vals) {
            c.push(v);
        }
        self.threshold.push(threshold);
    }

    pub fn len(&self) -> usize {
        self.frame.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// Takes the rows as a record batch of [`subset_schema`].
    pub fn take_batch(&mut self) -> RecordBatch {
        let t = std::mem::replace(self, SubsetRows::new(self.dt_s));
        let n = t.frame.len();
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(t.pair_id)),
            Arc::new(Int64Array::from(t.frame)),
        ];
        for (k, c) in t.cols.into_iter().enumerate() {
            if k == 8 {
                // After gap_next: the period.
                cols.push(Arc::new(Float64Array::from(vec![t.dt_s; n])));
            }
            cols.push(Arc::new(Float64Array::from(c)));
        }
        cols.push(Arc::new(Float64Array::from(t.threshold)));
        RecordBatch::try_new(subset_schema(), cols).expect("columns match the schema")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: Kind, pct: f64) -> SubsetSpec {
        SubsetSpec { kind, pct }
    }

    #[test]
    fn top_and_bottom_with_ties() {
        let s = [0.5, 0.1, 0.9, 0.5, 0.3, 0.5, 0.0, 0.7, 0.5, 0.2];
        let top = select(&s, &spec(Kind::Interactive, 30.0), 0);
        assert_eq!(top.rows, vec![0, 2, 7]); // 0.9, 0.7, then the first 0.5 (index 0)
        assert_eq!(top.threshold, Some(0.5));
        let bot = select(&s, &spec(Kind::NonInteractive, 30.0), 0);
        assert_eq!(bot.rows, vec![1, 6, 9]);
        assert_eq!(bot.threshold, Some(0.2));
        let r = select(&s, &spec(Kind::Random, 30.0), 7);
        assert_eq!(r.rows.len(), 6);
        assert!(r.rows.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(r.threshold, None);
        assert_eq!(select(&s, &spec(Kind::Random, 30.0), 7), r);
    }

    #[test]
    fn a_selection_holds_only_its_rows() {
        // Kept until the subsets are written, for every pair and subset of a scan: its memory
        // is its rows, not the rows it was chosen from.
        let s: Vec<f64> = (0..10_000).map(|i| ((i * 7919) % 10_007) as f64).collect();
        for kind in [Kind::Interactive, Kind::NonInteractive, Kind::Random] {
            let r = select(&s, &spec(kind, 3.0), 1);
            assert!(!r.rows.is_empty());
            assert_eq!(r.rows.capacity(), r.rows.len(), "{kind:?}");
        }
    }

    #[test]
    fn sizes_round_half_up_and_cap() {
        assert_eq!(spec(Kind::Interactive, 3.0).size(50), 2); // 1.5 -> 2
        assert_eq!(spec(Kind::Interactive, 3.0).size(16), 0); // 0.48 -> 0
        assert_eq!(spec(Kind::Random, 30.0).size(10), 6);
        assert_eq!(spec(Kind::Random, 60.0).size(10), 10);
        assert!(
            select(&[1.0; 10], &spec(Kind::Interactive, 1.0), 0)
                .rows
                .is_empty()
        );
        assert_eq!(spec(Kind::Random, 3.0).stem(), "random_3pct");
        assert_eq!(
            spec(Kind::NonInteractive, 0.5).stem(),
            "non_interactive_0.5pct"
        );
    }

    #[test]
    fn random_subset_is_uniform() {
        // Every frame is drawn with probability k/n: the count per position over many seeds
        // stays within 5 standard deviations of its mean.
        let n = 40;
        let s = vec![0.0; n];
        let sp = spec(Kind::Random, 10.0); // 8 of 40
        let mut hits = vec![0u32; n];
        let runs = 20_000;
        for seed in 0..runs {
            for i in select(&s, &sp, group_seed(seed, "p", 10.0)).rows {
                hits[i as usize] += 1;
            }
        }
        let p = 8.0 / 40.0;
        let mean = runs as f64 * p;
        let sd = (runs as f64 * p * (1.0 - p)).sqrt();
        for h in hits {
            assert!((h as f64 - mean).abs() < 5.0 * sd, "{h} vs {mean} ± {sd}");
        }
    }
}
