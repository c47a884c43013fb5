//! Population histograms of intensity scores over bins fixed in advance, so that histograms of
//! separate runs (other recordings, other fleets) can be added bin by bin.
//!
//! Values below the first edge go to an underflow count and values above the last edge to an
//! overflow count, so the counts of a histogram always sum to the number of values offered.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use crate::io::{AtomicFile, csv_field};
use crate::{Error, Result};

/// How bin edges are spaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    Linear,
    Log,
}

/// Bin edges: `n + 1` increasing values. Bin `i` is `[edges[i], edges[i+1])`; the last bin also
/// holds its upper edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Bins {
    pub scale: Scale,
    pub edges: Vec<f64>,
}

/// Where a value falls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    Under,
    Bin(usize),
    Over,
}

impl Bins {
    /// `n` bins between `lo` and `hi` (for `Log`, `lo` must be positive).
    pub fn new(scale: Scale, lo: f64, hi: f64, n: usize) -> Result<Bins> {
        let ok = n > 0
            && lo.is_finite()
            && hi.is_finite()
            && hi > lo
            && (scale == Scale::Linear || lo > 0.0);
        if !ok {
            return Err(Error::setting(
                "bins",
                format!(
                    "need n > 0 and finite lo < hi (lo > 0 for log bins), got n = {n}, [{lo}, {hi}]"
                ),
            ));
        }
        let edges = (0..=n)
            .map(|i| {
                let u = i as f64 / n as f64;
                match scale {
                    Scale::Linear => lo + (hi - lo) * u,
                    Scale::Log => (lo.ln() + (hi.ln() - lo.ln()) * u).exp(),
                }
            })
            .collect::<Vec<_>>();
        let mut edges = edges;
        // Exact end points, whatever the rounding of exp/ln.
        edges[0] = lo;
        edges[n] = hi;
        Ok(Bins { scale, edges })
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.edges.len() - 1
    }

    /// Whether there are no bins (never, for bins made by [`Bins::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bin of `x` (NaN counts as underflow; callers do not offer NaN).
    pub fn slot(&self, x: f64) -> Slot {
        let n = self.len();
        let (lo, hi) = (self.edges[0], self.edges[n]);
        if x.is_nan() || x < lo {
            return Slot::Under;
        }
        if x > hi {
            return Slot::Over;
        }
        // First edge greater than x, minus one; the upper end point belongs to the last bin.
        let i = self.edges.partition_point(|&e| e <= x);
        Slot::Bin(i.saturating_sub(1).min(n - 1))
    }
}

/// Counts of one score over one group of frames.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Histogram {
    pub counts: Vec<u64>,
    pub underflow: u64,
    pub overflow: u64,
}

impl Histogram {
    pub fn new(bins: &Bins) -> Self {
        Histogram {
            counts: vec![0; bins.len()],
            underflow: 0,
            overflow: 0,
        }
    }

    pub fn add(&mut self, bins: &Bins, x: f64) {
        match bins.slot(x) {
            Slot::Under => self.underflow += 1,
            Slot::Over => self.overflow += 1,
            Slot::Bin(i) => self.counts[i] += 1,
        }
    }

    /// Adds another histogram over the same bins.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.underflow += other.underflow;
        self.overflow += other.overflow;
    }

    /// Values counted, including under- and overflow.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.underflow + self.overflow
    }
}

/// One row of the long-form histogram table (`schemas/histograms.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct LongRow<'a> {
    pub score: &'a str,
    pub unit: &'a str,
    /// `linear` or `log`.
    pub scale: &'static str,
    /// `all`, `source` or `recording`.
    pub level: &'static str,
    pub source: &'a str,
    pub recording: &'a str,
    /// `under`, the bin's index, or `over`.
    pub bin: String,
    /// Bin edges in the score's unit (±inf for under- and overflow).
    pub lo: f64,
    pub hi: f64,
    pub count: u64,
}

/// Which frames a histogram counts.
#[derive(
    Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum Group {
    All,
    Source(String),
    /// (source, recording)
    Recording(String, String),
}

impl Group {
    fn level(&self) -> &'static str {
        match self {
            Group::All => "all",
            Group::Source(_) => "source",
            Group::Recording(..) => "recording",
        }
    }
}

/// Histograms of several scores, overall and per source and per recording.
#[derive(Debug, Clone)]
pub struct HistogramSet {
    /// (score name, bins, unit), in output order.
    pub scores: Vec<(String, Bins, String)>,
    pub groups: BTreeMap<Group, Vec<Histogram>>,
}

impl HistogramSet {
    /// `scores`: (name, bins, unit).
    pub fn new(scores: Vec<(String, Bins, String)>) -> Self {
        HistogramSet {
            scores,
            groups: BTreeMap::new(),
        }
    }

    /// Counts one frame of `source`/`recording`; `values` in the order of `scores`.
    pub fn add(&mut self, source: &str, recording: &str, values: &[f64]) {
        let columns: Vec<&[f64]> = values.iter().map(std::slice::from_ref).collect();
        self.add_many(source, recording, &columns);
    }

    /// Adds many frames of one source/recording at once (avoids a key lookup per frame).
    pub fn add_many(&mut self, source: &str, recording: &str, columns: &[&[f64]]) {
        let mut local: Vec<Histogram> = self
            .scores
            .iter()
            .map(|(_, b, _)| Histogram::new(b))
            .collect();
        for ((h, (_, b, _)), col) in local.iter_mut().zip(&self.scores).zip(columns) {
            for &v in col.iter() {
                h.add(b, v);
            }
        }
        for g in [
            Group::All,
            Group::Source(source.to_string()),
            Group::Recording(source.to_string(), recording.to_string()),
        ] {
            let scores = &self.scores;
            let hs = self
                .groups
                .entry(g)
                .or_insert_with(|| scores.iter().map(|(_, b, _)| Histogram::new(b)).collect());
            for (h, l) in hs.iter_mut().zip(&local) {
                h.merge(l);
            }
        }
    }

    /// Adds the counts of `other` (over the same scores and bins) group by group.
    pub fn absorb(&mut self, other: HistogramSet) {
        for (g, hs) in other.groups {
            match self.groups.get_mut(&g) {
                Some(mine) => mine.iter_mut().zip(&hs).for_each(|(a, b)| a.merge(b)),
                None => {
                    self.groups.insert(g, hs);
                }
            }
        }
    }

    /// The overall histogram of score `i` (empty if nothing was counted).
    pub fn overall(&self, i: usize) -> Histogram {
        self.groups
            .get(&Group::All)
            .map(|h| h[i].clone())
            .unwrap_or_else(|| Histogram::new(&self.scores[i].1))
    }

    /// The long-form rows of `schemas/histograms.md`: per score, per group, the underflow, each
    /// bin and the overflow.
    pub fn long_rows(&self) -> Vec<LongRow<'_>> {
        self.rows().collect()
    }

    /// The rows of [`HistogramSet::long_rows`] one at a time: a scan of 30,000 fleet logs has
    /// 60,000 groups, whose 24 million rows took 2 GB when collected before writing.
    pub fn rows(&self) -> impl Iterator<Item = LongRow<'_>> {
        self.scores
            .iter()
            .enumerate()
            .flat_map(move |(i, (name, bins, unit))| {
                let scale = match bins.scale {
                    Scale::Linear => "linear",
                    Scale::Log => "log",
                };
                self.groups.iter().flat_map(move |(g, hs)| {
                    let (source, recording) = match g {
                        Group::All => ("", ""),
                        Group::Source(s) => (s.as_str(), ""),
                        Group::Recording(s, r) => (s.as_str(), r.as_str()),
                    };
                    let h = &hs[i];
                    let n = bins.len();
                    let row = move |bin: String, lo: f64, hi: f64, count: u64| LongRow {
                        score: name,
                        unit,
                        scale,
                        level: g.level(),
                        source,
                        recording,
                        bin,
                        lo,
                        hi,
                        count,
                    };
                    std::iter::once(row(
                        "under".into(),
                        f64::NEG_INFINITY,
                        bins.edges[0],
                        h.underflow,
                    ))
                    .chain((0..n).map(move |b| {
                        row(b.to_string(), bins.edges[b], bins.edges[b + 1], h.counts[b])
                    }))
                    .chain(std::iter::once(row(
                        "over".into(),
                        bins.edges[n],
                        f64::INFINITY,
                        h.overflow,
                    )))
                })
            })
    }

    /// Writes the long-form CSV described in `schemas/histograms.md`.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        let (file, handle) = AtomicFile::create(path)?;
        let mut w = std::io::BufWriter::new(handle);
        let io = |e| Error::io(path, e);
        writeln!(w, "score,unit,scale,level,source,recording,bin,lo,hi,count").map_err(io)?;
        for r in self.rows() {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{}",
                r.score,
                r.unit,
                r.scale,
                r.level,
                csv_field(r.source),
                csv_field(r.recording),
                r.bin,
                r.lo,
                r.hi,
                r.count
            )
            .map_err(io)?;
        }
        let handle = w
            .into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        drop(handle);
        file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_cover_the_range_and_end_points() {
        let b = Bins::new(Scale::Linear, 0.0, std::f64::consts::LN_2, 10).unwrap();
        assert_eq!(b.slot(0.0), Slot::Bin(0));
        assert_eq!(b.slot(std::f64::consts::LN_2), Slot::Bin(9));
        assert_eq!(b.slot(-1e-300), Slot::Under);
        assert_eq!(b.slot(0.7), Slot::Over);
        assert_eq!(b.slot(b.edges[3]), Slot::Bin(3));
        let l = Bins::new(Scale::Log, 1e-4, 1.0, 4).unwrap();
        assert!((l.edges[1] - 1e-3).abs() < 1e-15);
        assert_eq!(l.slot(0.0), Slot::Under);
        assert_eq!(l.slot(0.005), Slot::Bin(1));
        assert!(Bins::new(Scale::Log, 0.0, 1.0, 4).is_err());
        assert!(Bins::new(Scale::Linear, 1.0, 1.0, 4).is_err());
    }

    #[test]
    fn groups_sum_and_merge() {
        let b = Bins::new(Scale::Linear, 0.0, 1.0, 4).unwrap();
        let mut s = HistogramSet::new(vec![("x".into(), b, "u".into())]);
        s.add_many("a", "1", &[&[0.1, 0.3, 2.0]]);
        s.add("a", "2", &[0.9]);
        s.add_many("b", "1", &[&[-1.0]]);
        let all = s.overall(0);
        assert_eq!(all.total(), 5);
        assert_eq!((all.underflow, all.overflow), (1, 1));
        assert_eq!(all.counts, vec![1, 1, 0, 1]);
        assert_eq!(s.groups[&Group::Source("a".into())][0].total(), 4);
        assert_eq!(
            s.groups[&Group::Recording("a".into(), "1".into())][0].total(),
            3
        );
        let mut m = s.groups[&Group::Source("a".into())][0].clone();
        m.merge(&s.groups[&Group::Source("b".into())][0]);
        assert_eq!(m, all);
    }
}
