//! The partial directory of a shard (`schemas/partial.md`): its manifest (`partial.json`) and
//! its scores table, written by [`write_partial`] and read back by [`read_partial`] with the
//! same bits.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch};
use arrow::array::{StringArray, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use serde::{Deserialize, Serialize};

use crate::histogram::{Group, Histogram, HistogramSet};
use crate::ingest::IngestOptions;
use crate::ingest::pair_table::ColumnCheck;
use crate::intensity::JsMethod;
use crate::intensity::table::PairScores;
use crate::io::{AtomicFile, BatchWriter, read_batches};
use crate::model::GmrModel;
use crate::pairs::quality::Flag;
use crate::pairs::{ExtractOptions, FrameTable, SourceSummary};
use crate::sample::Per;
use crate::{Error, Result};

use super::{Shard, ShardReport};
use crate::scan::groundtruth::{FrameTruth, Mode};
use crate::scan::partial::{InputPart, Partial, Scored};
use crate::scan::read::{InputRead, Outcome};
use crate::scan::{BinOptions, By, ModelSource, ReviewChoice, ScanOptions, make_bins};

/// The format of a partial directory's manifest.
pub const FORMAT: &str = "cf-scan-partial/2";
/// The manifest's file name in a partial directory.
pub const MANIFEST: &str = "partial.json";

/// The settings of a scan that the stages after the merge use; every shard of one run has the
/// same, and the merge takes them from the partials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Settings {
    extract: ExtractOptions,
    js: JsMethod,
    fractions: Vec<f64>,
    per: Per,
    by: By,
    seed: u64,
    bins: BinOptions,
    review: ReviewChoice,
    review_exclude_flagged: bool,
}

impl Settings {
    pub(super) fn of(o: &ScanOptions) -> Settings {
        Settings {
            extract: o.ingest.extract.clone(),
            js: o.js,
            fractions: o.fractions.clone(),
            per: o.per,
            by: o.by,
            seed: o.seed,
            bins: o.bins.clone(),
            review: o.review,
            review_exclude_flagged: o.review_exclude_flagged,
        }
    }

    pub(super) fn options(&self, model: PathBuf, force: bool) -> ScanOptions {
        ScanOptions {
            ingest: IngestOptions {
                extract: self.extract.clone(),
                ..IngestOptions::default()
            },
            model: ModelSource::File(model),
            js: self.js,
            fractions: self.fractions.clone(),
            per: self.per,
            by: self.by,
            seed: self.seed,
            bins: self.bins.clone(),
            review: self.review,
            review_exclude_flagged: self.review_exclude_flagged,
            force,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct Manifest {
    pub(super) format: String,
    /// The cf-scan that wrote it (every shard of a run must be the same).
    pub(super) cf_scan_version: String,
    pub(super) shard: Shard,
    /// Inputs of the whole run (resolved) and the digest of their paths.
    pub(super) run_inputs: usize,
    pub(super) run_inputs_digest: String,
    /// The inputs as given to the run (as a single scan's summary lists them).
    pub(super) command_inputs: Vec<PathBuf>,
    pub(super) skipped: Vec<(PathBuf, String)>,
    pub(super) model_from: String,
    pub(super) settings: Settings,
    pub(super) score_seconds: f64,
    pub(super) inputs: Vec<InputEntry>,
    /// Histogram counts per group, over the bins the model and `settings.bins` fix.
    pub(super) histograms: Vec<(Group, Vec<Histogram>)>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct InputEntry {
    pub(super) index: usize,
    pub(super) path: String,
    pub(super) read: Option<ReadEntry>,
    pub(super) failed: Option<String>,
    /// Its row group in the shard's `frames.parquet` (inputs with pairs).
    pub(super) row_group: Option<usize>,
    pub(super) pairs: Vec<PairEntry>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct ReadEntry {
    pub(super) summary: SourceSummary,
    pub(super) checks: Vec<ColumnCheck>,
    pub(super) pairs: usize,
    pub(super) rows: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct PairEntry {
    pub(super) id: String,
    /// Scored frames (rows of `scores.parquet`).
    pub(super) frames: usize,
    pub(super) flags: Vec<Flag>,
}

/// FNV-1a over the paths, one per line: the identity of a run's input list.
pub(super) fn digest(paths: &[String]) -> String {
    let h = paths.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, p| {
        p.bytes()
            .chain(std::iter::once(b'\n'))
            .fold(h, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
    });
    format!("{h:016x}")
}

/// A partial's `scores.parquet`: the scores table's columns, with `js` and `w2` as written by
/// the scorer (not null: a NaN keeps its bits), and each frame's sample index and eligibility.
fn partial_scores_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("pair_id", DataType::Utf8, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("t_s", DataType::Float64, false),
        Field::new("js", DataType::Float64, false),
        Field::new("w2", DataType::Float64, false),
        Field::new("sample", DataType::UInt64, false),
        Field::new("eligible", DataType::Boolean, false),
        Field::new("truth_mode", DataType::Utf8, true),
        Field::new("influence", DataType::Float64, true),
    ]))
}

/// The ground-truth mode of a scored frame as the partial writes it.
fn mode_name(m: Option<Mode>) -> &'static str {
    match m {
        Some(Mode::Reacting) => "reacting",
        Some(Mode::Drifting) => "drifting",
        Some(Mode::Other) => "other",
        None => "mixed",
    }
}

fn mode_of(name: &str) -> Option<Option<Mode>> {
    Some(match name {
        "reacting" => Some(Mode::Reacting),
        "drifting" => Some(Mode::Drifting),
        "other" => Some(Mode::Other),
        "mixed" => None,
        _ => return None,
    })
}

pub(super) fn write_partial(
    dir: &Path,
    part: &Partial,
    mut manifest: Manifest,
    out: &Path,
) -> Result<ShardReport> {
    let schema = partial_scores_schema();
    let mut sw = BatchWriter::create(dir.join("scores.parquet"), schema.clone())?;
    let (mut pairs, mut frames) = (0, 0);
    let mut failed = Vec::new();
    for input in &part.inputs {
        let (read, fail) = match &input.read.outcome {
            Outcome::Read {
                summary,
                checks,
                pairs,
                rows,
            } => (
                Some(ReadEntry {
                    summary: summary.clone(),
                    checks: checks.clone(),
                    pairs: *pairs,
                    rows: *rows,
                }),
                None,
            ),
            Outcome::Failed(e) => {
                failed.push((input.read.path.clone(), e.clone()));
                (None, Some(e.clone()))
            }
        };
        manifest.inputs.push(InputEntry {
            index: input.read.index,
            path: input.read.path.clone(),
            read,
            failed: fail,
            row_group: input.group.map(|(_, g)| g),
            pairs: input
                .scored
                .iter()
                .map(|s| PairEntry {
                    id: s.scores.pair_id.clone(),
                    frames: s.scores.frame.len(),
                    flags: s.flags.clone(),
                })
                .collect(),
        });
        if !input.scored.is_empty() {
            let sc = || input.scored.iter().map(|s| &s.scores);
            let cols: Vec<ArrayRef> = vec![
                Arc::new(StringArray::from(
                    sc().flat_map(|s| std::iter::repeat_n(s.pair_id.as_str(), s.frame.len()))
                        .collect::<Vec<&str>>(),
                )),
                Arc::new(Int64Array::from_iter_values(
                    sc().flat_map(|s| s.frame.iter().copied()),
                )),
                Arc::new(Float64Array::from_iter_values(
                    sc().flat_map(|s| s.t_s.iter().copied()),
                )),
                Arc::new(Float64Array::from_iter_values(
                    sc().flat_map(|s| s.js.iter().copied()),
                )),
                Arc::new(Float64Array::from_iter_values(
                    sc().flat_map(|s| s.w2.iter().copied()),
                )),
                Arc::new(UInt64Array::from_iter_values(
                    sc().flat_map(|s| s.sample.iter().map(|&i| i as u64)),
                )),
                Arc::new(BooleanArray::from_iter(
                    input
                        .scored
                        .iter()
                        .flat_map(|s| s.eligible.iter().map(|&e| Some(e))),
                )),
                // Ground truth: null for every frame of a pair without any.
                Arc::new(StringArray::from_iter(input.scored.iter().flat_map(|s| {
                    (0..s.scores.frame.len()).map(|k| s.truth.get(k).map(|t| mode_name(t.mode)))
                }))),
                Arc::new(Float64Array::from_iter(input.scored.iter().flat_map(|s| {
                    (0..s.scores.frame.len()).map(|k| s.truth.get(k).map(|t| t.influence))
                }))),
            ];
            let batch = RecordBatch::try_new(schema.clone(), cols)
                .map_err(|e| Error::output(dir.join("scores.parquet"), e))?;
            sw.write(&batch)?;
            pairs += input.scored.len();
            frames += batch.num_rows();
        }
    }
    sw.finish()?;
    let mp = dir.join(MANIFEST);
    let (f, mut h) = AtomicFile::create(&mp)?;
    serde_json::to_writer_pretty(&mut h, &manifest).map_err(|e| Error::output(&mp, e))?;
    drop(h);
    f.commit()?;
    Ok(ShardReport {
        shard: manifest.shard,
        dir: out.to_path_buf(),
        inputs: part.inputs.len(),
        run_inputs: manifest.run_inputs,
        pairs,
        frames,
        failed,
    })
}

fn column<'a, T: 'static>(b: &'a RecordBatch, name: &str, file: &Path) -> Result<&'a T> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| Error::input(file, format!("no column `{name}` of the partial's type")))
}

pub(super) fn read_manifest(dir: &Path) -> Result<Manifest> {
    let mp = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&mp).map_err(|e| Error::io(&mp, e))?;
    let m: Manifest = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            &mp,
            format!("not the manifest of a shard's partial ({FORMAT}): {e}"),
        )
    })?;
    if m.format != FORMAT {
        return Err(Error::input(
            &mp,
            format!("format `{}`, this cf-scan reads `{FORMAT}`", m.format),
        ));
    }
    Ok(m)
}

/// The histogram counts of a manifest over the bins of `model` and its settings.
pub(super) fn histograms(m: &Manifest, model: &GmrModel, mp: &Path) -> Result<HistogramSet> {
    let (js_bins, w2_bins) = make_bins(&m.settings.bins, model)?;
    let mut hist = HistogramSet::new(vec![
        ("js".into(), js_bins, "nats".into()),
        ("w2".into(), w2_bins, "m/s²".into()),
    ]);
    for (g, hs) in &m.histograms {
        if hs.len() != 2
            || hs
                .iter()
                .zip(&hist.scores)
                .any(|(h, (_, b, _))| h.counts.len() != b.len())
        {
            return Err(Error::input(
                mp,
                "histogram counts do not match the bins of its model and settings",
            ));
        }
        hist.groups.insert(g.clone(), hs.clone());
    }
    Ok(hist)
}

/// One row of a partial's scores: pair id, frame, t_s, js, w2, sample, eligible, ground truth.
type PartialRow = (String, i64, f64, f64, f64, usize, bool, Option<FrameTruth>);

/// Reads one partial directory back: its manifest and its partial.
pub(super) fn read_partial(dir: &Path, model: &GmrModel) -> Result<(Manifest, Partial)> {
    let mp = dir.join(MANIFEST);
    let m = read_manifest(dir)?;
    Shard::new(m.shard.index, m.shard.count).map_err(|e| Error::input(&mp, e.to_string()))?;
    if let Some(e) = m.inputs.iter().find(|e| {
        !m.shard.owns(e.index)
            || e.index >= m.run_inputs
            || e.read.as_ref().is_some_and(|r| r.pairs != e.pairs.len())
            || e.row_group.is_some() == e.pairs.is_empty()
    }) {
        return Err(Error::input(
            &mp,
            format!(
                "input {} ({}) does not fit shard {} of {} of a run of {} inputs, or its pairs do not match",
                e.index, e.path, m.shard.index, m.shard.count, m.run_inputs
            ),
        ));
    }
    if m.inputs.windows(2).any(|w| w[0].index >= w[1].index) {
        return Err(Error::input(&mp, "inputs not in increasing order"));
    }
    let sp = dir.join("scores.parquet");
    let mut rows: Vec<PartialRow> = Vec::new();
    for b in read_batches(&sp)? {
        let id = column::<StringArray>(&b, "pair_id", &sp)?;
        let frame = column::<Int64Array>(&b, "frame", &sp)?;
        let t = column::<Float64Array>(&b, "t_s", &sp)?;
        let js = column::<Float64Array>(&b, "js", &sp)?;
        let w2 = column::<Float64Array>(&b, "w2", &sp)?;
        let sample = column::<UInt64Array>(&b, "sample", &sp)?;
        let el = column::<BooleanArray>(&b, "eligible", &sp)?;
        let tm = column::<StringArray>(&b, "truth_mode", &sp)?;
        let ti = column::<Float64Array>(&b, "influence", &sp)?;
        let cols: [&dyn Array; 7] = [id, frame, t, js, w2, sample, el];
        if cols.iter().any(|c| c.null_count() > 0) {
            return Err(Error::input(&sp, "null values in a partial's scores"));
        }
        for i in 0..b.num_rows() {
            let truth = match (tm.is_valid(i), ti.is_valid(i)) {
                (false, false) => None,
                (true, true) => Some(FrameTruth {
                    mode: mode_of(tm.value(i)).ok_or_else(|| {
                        Error::input(&sp, format!("unknown ground-truth mode `{}`", tm.value(i)))
                    })?,
                    influence: ti.value(i),
                }),
                _ => {
                    return Err(Error::input(
                        &sp,
                        "a frame with a ground-truth mode but no influence, or the reverse",
                    ));
                }
            };
            rows.push((
                id.value(i).to_string(),
                frame.value(i),
                t.value(i),
                js.value(i),
                w2.value(i),
                sample.value(i) as usize,
                el.value(i),
                truth,
            ));
        }
    }
    let want: usize = m
        .inputs
        .iter()
        .flat_map(|i| &i.pairs)
        .map(|p| p.frames)
        .sum();
    if want != rows.len() {
        return Err(Error::input(
            &sp,
            format!(
                "{} rows, its manifest lists {want} scored frames",
                rows.len()
            ),
        ));
    }
    let mut rows = rows.into_iter();
    let mut inputs = Vec::with_capacity(m.inputs.len());
    for e in &m.inputs {
        let outcome = match (&e.read, &e.failed) {
            (Some(r), None) => Outcome::Read {
                summary: r.summary.clone(),
                checks: r.checks.clone(),
                pairs: r.pairs,
                rows: r.rows,
            },
            (None, Some(f)) => Outcome::Failed(f.clone()),
            _ => {
                return Err(Error::input(
                    &mp,
                    format!("input {} is neither read nor failed", e.path),
                ));
            }
        };
        let mut scored = Vec::with_capacity(e.pairs.len());
        for p in &e.pairs {
            let mut s = PairScores {
                pair_id: p.id.clone(),
                sample: Vec::with_capacity(p.frames),
                frame: Vec::with_capacity(p.frames),
                t_s: Vec::with_capacity(p.frames),
                js: Vec::with_capacity(p.frames),
                w2: Vec::with_capacity(p.frames),
                cond: Vec::new(),
            };
            let mut eligible = Vec::with_capacity(p.frames);
            let mut truth = Vec::new();
            for (id, frame, t, js, w2, sample, el, tr) in rows.by_ref().take(p.frames) {
                if id != p.id {
                    return Err(Error::input(
                        &sp,
                        format!("a row of pair `{id}` where the manifest has `{}`", p.id),
                    ));
                }
                if s.sample.last().is_some_and(|&l| sample <= l) {
                    return Err(Error::input(
                        &sp,
                        format!("pair `{id}`: sample indices not increasing"),
                    ));
                }
                s.frame.push(frame);
                s.t_s.push(t);
                s.js.push(js);
                s.w2.push(w2);
                s.sample.push(sample);
                eligible.push(el);
                truth.extend(tr);
            }
            if !truth.is_empty() && truth.len() != s.frame.len() {
                return Err(Error::input(
                    &sp,
                    format!("pair `{}`: ground truth for some of its frames only", p.id),
                ));
            }
            scored.push(Scored {
                scores: s,
                eligible,
                flags: p.flags.clone(),
                truth,
            });
        }
        inputs.push(InputPart {
            read: InputRead {
                index: e.index,
                path: e.path.clone(),
                outcome,
            },
            group: e.row_group.map(|g| (0, g)),
            scored,
        });
    }
    let frames = dir.join("frames.parquet");
    let groups: Vec<usize> = m.inputs.iter().filter_map(|e| e.row_group).collect();
    if groups != (0..groups.len()).collect::<Vec<_>>()
        || FrameTable::open(&frames)?.groups() != groups.len()
    {
        return Err(Error::input(
            &frames,
            format!(
                "its row groups do not match the {} inputs with pairs of {MANIFEST}",
                groups.len()
            ),
        ));
    }
    let hist = histograms(&m, model, &mp)?;
    let part = Partial {
        frame_tables: vec![frames],
        inputs,
        hist,
    };
    Ok((m, part))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde_json writes NaN as null; the figures of reading read back (a fleet log with a
    /// single ego message has no sample rate).
    #[test]
    fn figures_that_are_not_numbers_read_back() {
        let s = SourceSummary {
            source_rate_hz: f64::NAN,
            ..SourceSummary::default()
        };
        let e = ReadEntry {
            summary: s,
            checks: Vec::new(),
            pairs: 0,
            rows: 0,
        };
        let text = serde_json::to_string(&e).unwrap();
        assert!(text.contains("\"source_rate_hz\":null"), "{text}");
        let back: ReadEntry = serde_json::from_str(&text).unwrap();
        assert!(back.summary.source_rate_hz.is_nan());
    }

    #[test]
    fn digests_tell_lists_apart() {
        let a = digest(&["a".into(), "b".into()]);
        assert_eq!(a, digest(&["a".into(), "b".into()]));
        assert_ne!(a, digest(&["b".into(), "a".into()]));
        assert_ne!(a, digest(&["ab".into()]));
    }
}
