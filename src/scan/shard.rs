//! Sharded scans: shard `I` of `N` reads, scores and summarises its share of the inputs into a
//! partial directory ([`scan_shard`]); [`merge_parts`] reads the `N` partial directories back and
//! writes the outputs of one scan of all inputs (`docs/sharding.md`).
//!
//! **Assignment.** The inputs are resolved as a single scan resolves them (command-line order,
//! the files of a named directory sorted by name); input `i` of that list belongs to shard
//! `i mod N`. Every shard resolves the same arguments, so every shard sees the same list; a
//! digest of it goes into each partial and the merge refuses shards that saw different lists.
//!
//! **A partial directory** (`schemas/partial.md`) holds `frames.parquet` (the shard's pairs,
//! one row group per input with pairs, the frame-table schema), `scores.parquet` (the scores
//! table plus each frame's sample index, whether it may enter a subset and, for synthetic
//! recordings, its ground truth), `model.json` (the model it was
//! scored under) and `partial.json` (the manifest: shard, the run's input list digest, the
//! settings the later stages need, what reading each input gave, each pair's data-quality
//! flags and the histogram counts). Numbers are written so that they parse back to the same
//! bits (Parquet, and JSON with shortest round-trip floats), so the merge computes every figure
//! from the same values as a single run, in the same order: subsets and thresholds, including
//! population sampling, are exact, not approximated from histograms.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use arrow::array::{Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch};
use arrow::array::{StringArray, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use serde::{Deserialize, Serialize};

use crate::histogram::{Group, Histogram, HistogramSet};
use crate::ingest::pair_table::ColumnCheck;
use crate::ingest::{IngestOptions, resolve};
use crate::intensity::JsMethod;
use crate::intensity::table::PairScores;
use crate::io::{AtomicFile, BatchWriter, Staging, read_batches};
use crate::model::GmrModel;
use crate::pairs::quality::Flag;
use crate::pairs::{ExtractOptions, FrameTable, SourceSummary};
use crate::sample::Per;
use crate::{Error, Result};

use super::groundtruth::{FrameTruth, Mode};
use super::partial::{InputPart, Partial, Scored};
use super::read::{InputRead, Outcome};
use super::{
    BinOptions, By, ModelSource, Progress, ReviewChoice, ScanOptions, ScanReport, check_fractions,
    check_some_pairs, make_bins, merge, scan_part, summary, write_outputs,
};

/// The format of a partial directory's manifest.
pub const FORMAT: &str = "cf-scan-partial/2";
/// The manifest's file name in a partial directory.
pub const MANIFEST: &str = "partial.json";
/// What `{shard}` in an output path is replaced with: the shard's index.
pub const SHARD_PLACEHOLDER: &str = "{shard}";

/// One shard of a run split into `count` shards: inputs `i` with `i mod count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based, below `count`.
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(Error::setting(
                "shard",
                format!("shard {index} of {count}: takes I/N with 0 <= I < N"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// `I/N`, or `auto` / `auto/N` from the scheduler's environment (`env` looks a variable
    /// up): a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` (its count is the Job's
    /// `completions`, which the pod is not told: give it as `auto/N`), or a Slurm job array's
    /// `SLURM_ARRAY_TASK_ID` (the count from `auto/N`, or `SLURM_ARRAY_TASK_COUNT` when the
    /// array is `0-(N-1)`: MIN 0, MAX N-1, step 1).
    pub fn parse(spec: &str, env: impl Fn(&str) -> Option<String>) -> Result<Shard> {
        let bad = |msg: String| Error::setting("shard", msg);
        let num = |s: &str, what: &str| -> Result<usize> {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad(format!("{what} `{s}` is not a whole number")))
        };
        let (head, count) = match spec.split_once('/') {
            Some((h, n)) => (h.trim(), Some(num(n, "shard count")?)),
            None => (spec.trim(), None),
        };
        if head != "auto" {
            let count = count.ok_or_else(|| {
                bad(format!(
                    "`{spec}`: takes I/N (shard I of N, from 0), auto or auto/N"
                ))
            })?;
            return Shard::new(num(head, "shard index")?, count);
        }
        if let Some(i) = env("JOB_COMPLETION_INDEX") {
            let index = num(&i, "JOB_COMPLETION_INDEX")?;
            let count = count.ok_or_else(|| {
                bad("JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) gives the index only: give the shard count as auto/N, N the Job's completions".into())
            })?;
            return Shard::new(index, count);
        }
        if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
            // The task id is the shard: a failed task resubmitted alone (`--array=3`) is still
            // shard 3. The count comes from auto/N, or from an array 0..COUNT-1 in steps of 1.
            let index = num(&id, "SLURM_ARRAY_TASK_ID")?;
            let var = |k: &str| env(k).map(|v| num(&v, k)).transpose();
            let (min, max, step, n) = (
                var("SLURM_ARRAY_TASK_MIN")?,
                var("SLURM_ARRAY_TASK_MAX")?,
                var("SLURM_ARRAY_TASK_STEP")?,
                var("SLURM_ARRAY_TASK_COUNT")?,
            );
            let count = match (count, min, max, step, n) {
                (Some(c), ..) => c,
                (None, Some(0), Some(max), Some(1) | None, Some(n)) if max + 1 == n => n,
                _ => {
                    return Err(bad(
                        "a Slurm array task is shard SLURM_ARRAY_TASK_ID: give the shard count as auto/N (it is taken from the array only for --array=0-(N-1))".into(),
                    ));
                }
            };
            return Shard::new(index, count);
        }
        Err(bad(
            "auto: neither JOB_COMPLETION_INDEX (Kubernetes Indexed Job) nor SLURM_ARRAY_TASK_ID (Slurm job array) is set".into(),
        ))
    }

    /// Whether input `i` (its index in the run's resolved input list) belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// `out` with every `{shard}` replaced by the shard's index.
    pub fn dir(&self, out: &Path) -> PathBuf {
        let s = out.to_string_lossy();
        if s.contains(SHARD_PLACEHOLDER) {
            PathBuf::from(s.replace(SHARD_PLACEHOLDER, &self.index.to_string()))
        } else {
            out.to_path_buf()
        }
    }
}

/// The settings of a scan that the stages after the merge use; every shard of one run has the
/// same, and the merge takes them from the partials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Settings {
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
    fn of(o: &ScanOptions) -> Settings {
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

    fn options(&self, model: PathBuf, force: bool) -> ScanOptions {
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
struct Manifest {
    format: String,
    /// The cf-scan that wrote it (every shard of a run must be the same).
    cf_scan_version: String,
    shard: Shard,
    /// Inputs of the whole run (resolved) and the digest of their paths.
    run_inputs: usize,
    run_inputs_digest: String,
    /// The inputs as given to the run (as a single scan's summary lists them).
    command_inputs: Vec<PathBuf>,
    skipped: Vec<(PathBuf, String)>,
    model_from: String,
    settings: Settings,
    score_seconds: f64,
    inputs: Vec<InputEntry>,
    /// Histogram counts per group, over the bins the model and `settings.bins` fix.
    histograms: Vec<(Group, Vec<Histogram>)>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct InputEntry {
    index: usize,
    path: String,
    read: Option<ReadEntry>,
    failed: Option<String>,
    /// Its row group in the shard's `frames.parquet` (inputs with pairs).
    row_group: Option<usize>,
    pairs: Vec<PairEntry>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct ReadEntry {
    summary: SourceSummary,
    checks: Vec<ColumnCheck>,
    pairs: usize,
    rows: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct PairEntry {
    id: String,
    /// Scored frames (rows of `scores.parquet`).
    frames: usize,
    flags: Vec<Flag>,
}

/// FNV-1a over the paths, one per line: the identity of a run's input list.
fn digest(paths: &[String]) -> String {
    let h = paths.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, p| {
        p.bytes()
            .chain(std::iter::once(b'\n'))
            .fold(h, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
    });
    format!("{h:016x}")
}

/// What one shard did.
#[derive(Debug, Clone)]
pub struct ShardReport {
    pub shard: Shard,
    /// The partial directory written.
    pub dir: PathBuf,
    /// Inputs of the shard, and of the whole run.
    pub inputs: usize,
    pub run_inputs: usize,
    pub pairs: usize,
    pub frames: usize,
    /// Inputs that could not be read (fleet logs; the merge reports them as a scan does).
    pub failed: Vec<(String, String)>,
}

/// Shard `shard` of a scan of `inputs`: reads its inputs, scores them under the model file of
/// `opts.model` (a shard never fits: every shard must score under the same model) and writes
/// its partial directory to `shard.dir(out)`, complete or not at all.
pub fn scan_shard(
    inputs: &[PathBuf],
    shard: Shard,
    out: &Path,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<ShardReport> {
    check_fractions(&opts.fractions)?;
    let ModelSource::File(model_path) = &opts.model else {
        return Err(Error::setting(
            "model",
            "a shard scores under a model file fitted beforehand, the same for every shard",
        ));
    };
    let model = GmrModel::read(model_path)?;
    model.check_rate(opts.ingest.extract.rate_hz)?;
    let out = shard.dir(out);
    let resolved = resolve(inputs)?;
    let paths: Vec<String> = resolved
        .inputs
        .iter()
        .map(|i| i.path().display().to_string())
        .collect();
    let staging = Staging::new(&out, opts.force, &super::reads_of(inputs, opts))?;
    let dir = staging.dir.clone();
    let mine: Vec<_> = resolved
        .inputs
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .collect();
    let t = Instant::now();
    let part = scan_part(&mine, &dir.join("frames.parquet"), &model, opts, progress)?;
    let score_seconds = t.elapsed().as_secs_f64();
    model.write(&dir.join("model.json"))?;
    let manifest = Manifest {
        format: FORMAT.into(),
        cf_scan_version: env!("CARGO_PKG_VERSION").into(),
        shard,
        run_inputs: paths.len(),
        run_inputs_digest: digest(&paths),
        command_inputs: inputs.to_vec(),
        skipped: resolved.skipped.clone(),
        model_from: format!("read from {}", model_path.display()),
        settings: Settings::of(opts),
        score_seconds,
        inputs: Vec::new(),
        histograms: part
            .hist
            .groups
            .iter()
            .map(|(g, h)| (g.clone(), h.clone()))
            .collect(),
    };
    let report = write_partial(&dir, &part, manifest, &out)?;
    staging.commit()?;
    Ok(report)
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

fn write_partial(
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

fn read_manifest(dir: &Path) -> Result<Manifest> {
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
fn histograms(m: &Manifest, model: &GmrModel, mp: &Path) -> Result<HistogramSet> {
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
fn read_partial(dir: &Path, model: &GmrModel) -> Result<(Manifest, Partial)> {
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

/// Merges the partial directories of all `N` shards of one run into `out` (complete or not at
/// all): the outputs of a single scan of all the run's inputs. Every shard must be there once,
/// scored under the same model with the same settings over the same input list.
pub fn merge_parts(
    parts: &[PathBuf],
    out: &Path,
    force: bool,
    progress: &dyn Progress,
) -> Result<ScanReport> {
    let t_all = Instant::now();
    let first = parts
        .first()
        .ok_or_else(|| Error::Data("no shard's partial to merge".into()))?;
    // The output directory is checked before the partials are read.
    let staging = Staging::new(
        out,
        force,
        &parts.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    )?;
    let model_path = first.join("model.json");
    let model_bytes = std::fs::read(&model_path).map_err(|e| Error::io(&model_path, e))?;
    let model = GmrModel::read(&model_path)?;
    let mut manifests: Vec<Manifest> = Vec::with_capacity(parts.len());
    let mut partials = Vec::with_capacity(parts.len());
    let mut by_index: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    let mut score_seconds = 0.0;
    for dir in parts {
        let mp = dir.join("model.json");
        let bytes = std::fs::read(&mp).map_err(|e| Error::io(&mp, e))?;
        if bytes != model_bytes {
            return Err(Error::input(
                &mp,
                format!(
                    "scored under another model than {} (every shard must use the same model file)",
                    model_path.display()
                ),
            ));
        }
        let (m, p) = read_partial(dir, &model)?;
        if let Some(m0) = manifests.first() {
            let differs = if m.shard.count != m0.shard.count {
                Some(format!(
                    "is shard {} of {}, {} is of {}",
                    m.shard.index,
                    m.shard.count,
                    first.display(),
                    m0.shard.count
                ))
            } else if m.run_inputs_digest != m0.run_inputs_digest
                || m.command_inputs != m0.command_inputs
            {
                Some(format!(
                    "saw another input list ({} inputs) than {} ({} inputs)",
                    m.run_inputs,
                    first.display(),
                    m0.run_inputs
                ))
            } else if m.cf_scan_version != m0.cf_scan_version {
                Some(format!(
                    "was written by cf-scan {}, {} by {}",
                    m.cf_scan_version,
                    first.display(),
                    m0.cf_scan_version
                ))
            } else if m.settings != m0.settings {
                Some(format!(
                    "was scanned with other settings (fractions, sampling, seed, bins, review, rules or rate) than {}",
                    first.display()
                ))
            } else {
                None
            };
            if let Some(why) = differs {
                return Err(Error::input(dir, why));
            }
        }
        if let Some(other) = by_index.insert(m.shard.index, dir) {
            return Err(Error::Data(format!(
                "shard {} of {} is given twice: {} and {}",
                m.shard.index,
                m.shard.count,
                other.display(),
                dir.display()
            )));
        }
        if let Some(e) = m.inputs.iter().find(|e| !m.shard.owns(e.index)) {
            return Err(Error::input(
                dir,
                format!(
                    "holds input {} ({}), which is not shard {}'s",
                    e.index, e.path, m.shard.index
                ),
            ));
        }
        score_seconds += m.score_seconds;
        manifests.push(m);
        partials.push(p);
    }
    let m0 = &manifests[0];
    let missing: Vec<String> = (0..m0.shard.count)
        .filter(|i| !by_index.contains_key(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Error::Data(format!(
            "shard{} {} of {} missing (given: {})",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            m0.shard.count,
            parts
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let settings = m0.settings.clone();
    let command_inputs = m0.command_inputs.clone();
    let skipped = m0.skipped.clone();
    let model_from = m0.model_from.clone();
    let t = Instant::now();
    let part = merge(partials)?;
    let seen = part.inputs.len();
    if seen != m0.run_inputs
        || part
            .inputs
            .iter()
            .enumerate()
            .any(|(k, i)| i.read.index != k)
    {
        return Err(Error::Data(format!(
            "the shards hold {seen} of the run's {} inputs",
            m0.run_inputs
        )));
    }
    let reads: Vec<InputRead> = part.inputs.iter().map(|i| i.read.clone()).collect();
    check_some_pairs(&reads)?;
    let opts = settings.options(model_path.clone(), force);
    let stages = vec![("merge".to_string(), t.elapsed().as_secs_f64())];
    let run = summary::RunInfo {
        inputs: &command_inputs,
        skipped: &skipped,
        model: &model,
        trials: &[],
        model_from: &model_from,
        score_secs: score_seconds,
    };
    let report = write_outputs(
        &staging.dir,
        out,
        &part,
        &run,
        &opts,
        progress,
        stages,
        t_all,
    )?;
    staging.commit()?;
    Ok(report)
}

/// The histogram counts of partial directories (any subset of a run's shards) added up, over
/// the bins of their model: the population histograms of the inputs they hold, without reading
/// their scores. All must be scored under the same model with the same bins.
pub fn merge_histograms(parts: &[PathBuf]) -> Result<HistogramSet> {
    let first = parts
        .first()
        .ok_or_else(|| Error::Data("no shard's partial to merge".into()))?;
    let model = GmrModel::read(&first.join("model.json"))?;
    let mut out: Option<HistogramSet> = None;
    for dir in parts {
        let m = read_manifest(dir)?;
        let mp = dir.join(MANIFEST);
        let mine = GmrModel::read(&dir.join("model.json"))?;
        if mine != model {
            return Err(Error::input(
                dir.join("model.json"),
                format!("another model than {}", first.join("model.json").display()),
            ));
        }
        let h = histograms(&m, &model, &mp)?;
        match out.as_mut() {
            None => out = Some(h),
            Some(o) => {
                if o.scores != h.scores {
                    return Err(Error::input(
                        &mp,
                        "other histogram bins than the first partial's",
                    ));
                }
                o.absorb(h);
            }
        }
    }
    Ok(out.expect("at least one partial"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shard_specs_and_scheduler_variables() {
        let none = env(&[]);
        assert_eq!(
            Shard::parse("2/5", &none).unwrap(),
            Shard { index: 2, count: 5 }
        );
        assert!(Shard::parse("5/5", &none).is_err());
        assert!(Shard::parse("0/0", &none).is_err());
        assert!(Shard::parse("3", &none).is_err());
        assert!(
            Shard::parse("auto", &none)
                .unwrap_err()
                .to_string()
                .contains("JOB_COMPLETION_INDEX")
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(
            Shard::parse("auto/4", &k8s).unwrap(),
            Shard { index: 3, count: 4 }
        );
        assert!(Shard::parse("auto", &k8s).is_err());
        assert!(Shard::parse("auto/3", &k8s).is_err());
        // --array=0-4: the count from the array.
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert_eq!(
            Shard::parse("auto", &slurm).unwrap(),
            Shard { index: 3, count: 5 }
        );
        assert_eq!(
            Shard::parse("auto/5", &slurm).unwrap(),
            Shard { index: 3, count: 5 }
        );
        // Task 3 resubmitted alone (--array=3): still shard 3, of the N given.
        let again = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
        ]);
        assert_eq!(
            Shard::parse("auto/5", &again).unwrap(),
            Shard { index: 3, count: 5 }
        );
        assert!(
            Shard::parse("auto", &again)
                .unwrap_err()
                .to_string()
                .contains("auto/N")
        );
        assert!(Shard::parse("auto/3", &again).is_err());
        let s = Shard { index: 1, count: 3 };
        assert_eq!(
            (0..7).filter(|&i| s.owns(i)).collect::<Vec<_>>(),
            vec![1, 4]
        );
        assert_eq!(s.dir(Path::new("parts/{shard}")), PathBuf::from("parts/1"));
        assert_eq!(s.dir(Path::new("parts/x")), PathBuf::from("parts/x"));
    }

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
