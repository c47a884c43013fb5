//! What pair extraction did, per input: candidates, removals per rule, pairs and frames kept.

use std::fmt;

/// Extraction figures of one recording or one pair-table file.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SourceSummary {
    /// The input file (the tracks file for highD).
    pub source: String,
    /// Recording name.
    pub recording: String,
    /// Input layout (`highd`, `highd-pairs-long`, `pair-per-file`, `mapped`).
    pub layout: String,
    /// Candidate pairs before any rule.
    pub candidates: usize,
    /// Candidates removed by each rule, in the order the rules are applied.
    pub removed: Vec<(String, usize)>,
    /// Pairs kept.
    pub pairs: usize,
    /// Frames kept (at the output rate).
    pub frames: usize,
    /// Source sample rate, Hz.
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub source_rate_hz: f64,
    /// Notes: consistency checks of the file's own columns, resampling, conversions.
    pub notes: Vec<String>,
}

impl SourceSummary {
    /// Counts one removal by `rule`.
    pub fn remove(&mut self, rule: &str) {
        match self.removed.iter_mut().find(|(r, _)| r == rule) {
            Some((_, n)) => *n += 1,
            None => self.removed.push((rule.to_string(), 1)),
        }
    }

    /// Makes sure `rule` is listed, with zero removals if none happened.
    pub fn declare(&mut self, rules: &[&str]) {
        for r in rules {
            if !self.removed.iter().any(|(x, _)| x == r) {
                self.removed.push((r.to_string(), 0));
            }
        }
    }
}

/// Extraction figures of a whole run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ExtractionSummary {
    pub rules: String,
    pub rate_hz: f64,
    pub min_duration_s: f64,
    pub sources: Vec<SourceSummary>,
}

impl ExtractionSummary {
    /// Total pairs and frames kept.
    pub fn totals(&self) -> (usize, usize) {
        self.sources
            .iter()
            .fold((0, 0), |(p, f), s| (p + s.pairs, f + s.frames))
    }
}

impl fmt::Display for ExtractionSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "pair extraction: rules {}, min duration {} s, output rate {} Hz",
            self.rules, self.min_duration_s, self.rate_hz
        )?;
        for s in &self.sources {
            writeln!(
                f,
                "  {} [{}] recording {} ({} Hz): {} candidates -> {} pairs, {} frames",
                s.source, s.layout, s.recording, s.source_rate_hz, s.candidates, s.pairs, s.frames
            )?;
            let removed: Vec<String> = s.removed.iter().map(|(r, n)| format!("{r} {n}")).collect();
            if !removed.is_empty() {
                writeln!(f, "    removed: {}", removed.join(", "))?;
            }
            for n in &s.notes {
                writeln!(f, "    note: {n}")?;
            }
        }
        let (p, fr) = self.totals();
        write!(
            f,
            "total: {p} pairs, {fr} frames from {} inputs",
            self.sources.len()
        )
    }
}
