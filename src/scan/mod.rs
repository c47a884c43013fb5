//! The main job end to end (`cf-scan scan`) as stages: read the inputs into the frame table
//! ([`read`]), fit or load the model, score every frame ([`score`]) and summarise the scores into
//! a mergeable [`Partial`] ([`partial`]), merge partials, sample the subsets and compute the
//! statistics ([`findings`]), and write the datasets, review recording, histograms and summary
//! ([`write`], [`summary`]) — all into one output directory that appears complete or not at
//! all. [`scan_part`], [`merge`] and [`write_outputs`] run the same stages over parts of the
//! inputs (`docs/architecture.md`).
//!
//! Memory holds the input being read and the one being consumed, about 190 MB that do not grow
//! with the inputs, about 7 KB per input and 48 B per scored frame (README, "Memory"): pairs
//! are written to `frames.parquet` one input (one row group) at a time while a reservoir keeps
//! the training pairs, and later stages read the frame table back one row group at a time
//! through its footer, parsed once. With a model file, reading and scoring are one pipeline
//! ([`summarise_while_reading`]).

pub mod findings;
pub mod groundtruth;
pub mod partial;
pub mod read;
pub mod score;
pub mod shard;
pub mod summary;
pub mod write;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::Value;

use crate::features::WindowSpec;
use crate::histogram::{Bins, Scale};
use crate::ingest::{IngestOptions, Input, resolve};
use crate::intensity::{JsMethod, Scorer};
use crate::io::{AtomicFile, Staging};
use crate::model::{FitOptions, GmrModel, PairReservoir, Trial, train};
use crate::pairs::FrameWriter;
use crate::sample::Per;
use crate::{Error, Result};

pub use findings::{Findings, sample, statistics, subset_specs};
pub use partial::{Partial, Scored, merge, summarise, summarise_while_reading};
pub use read::{BadInput, InputRead, Outcome, read_inputs};
pub use score::score_pairs;
pub use shard::{Shard, ShardReport, merge_histograms, merge_parts, scan_shard};
pub use summary::summary_text;
use write::{
    finish_review, write_frames, write_histograms, write_scores, write_subsets_and_review,
};

/// Where the model comes from.
#[derive(Debug, Clone)]
pub enum ModelSource {
    /// Fit on `train_pairs` randomly chosen pairs (0: all), trying every K in `ks`.
    Fit {
        spec: WindowSpec,
        options: FitOptions,
        ks: Vec<usize>,
        train_pairs: usize,
    },
    /// A model file written by `cf-scan fit`.
    File(PathBuf),
}

/// The score subsets are sampled by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum By {
    Js,
    W2,
}

impl By {
    pub fn name(self) -> &'static str {
        match self {
            By::Js => "js",
            By::W2 => "w2",
        }
    }
}

/// Which pairs go into the review recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ReviewChoice {
    /// The `n` pairs with the highest mean sampling score and `n` others drawn at random.
    TopAndRandom(usize),
    All,
}

/// Histogram bins; `None` ranges come from the model (w2) or the score's bounds (js).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BinOptions {
    pub bins: usize,
    pub scale: Scale,
    pub js_range: Option<(f64, f64)>,
    pub w2_range: Option<(f64, f64)>,
    /// Log-scale count axis in the PNGs.
    pub log_count: bool,
}

impl Default for BinOptions {
    fn default() -> Self {
        BinOptions {
            bins: 100,
            scale: Scale::Linear,
            js_range: None,
            w2_range: None,
            log_count: false,
        }
    }
}

/// Everything a scan needs besides inputs and output directory.
#[derive(Debug, Clone)]
pub struct ScanOptions {
    pub ingest: IngestOptions,
    pub model: ModelSource,
    pub js: JsMethod,
    /// Subset sizes, percent.
    pub fractions: Vec<f64>,
    pub per: Per,
    pub by: By,
    /// Seed of the random subsets and of the random review pairs.
    pub seed: u64,
    pub bins: BinOptions,
    pub review: ReviewChoice,
    /// Leave pairs with data-quality flags out of the review recording.
    pub review_exclude_flagged: bool,
    /// Write into a non-empty directory, replacing cf-scan's files there.
    pub force: bool,
}

/// Progress reporting, one stage at a time.
pub trait Progress: Sync {
    fn start(&self, stage: &str, len: u64);
    fn inc(&self, n: u64);
    fn finish(&self);
}

/// No progress reporting.
pub struct Quiet;

impl Progress for Quiet {
    fn start(&self, _: &str, _: u64) {}
    fn inc(&self, _: u64) {}
    fn finish(&self) {}
}

/// What a scan wrote and found.
#[derive(Debug, Clone)]
pub struct ScanReport {
    /// The content of `summary.json`.
    pub summary: Value,
    /// A short human-readable summary.
    pub text: String,
    /// Inputs that could not be read (fleet logs only; the scan went on without them).
    pub failed: usize,
}

/// Files every scan writes (besides `subsets/`).
const OUTPUTS: [&str; 8] = [
    "frames.parquet",
    "scores.parquet",
    "model.json",
    "histograms.csv",
    "histogram_js.png",
    "histogram_w2.png",
    "review.rrd",
    "summary.json",
];

/// The paths a scan reads: its inputs and its model file.
pub(crate) fn reads_of<'a>(inputs: &'a [PathBuf], opts: &'a ScanOptions) -> Vec<&'a Path> {
    let mut v: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    if let ModelSource::File(m) = &opts.model {
        v.push(m);
    }
    v
}

/// Runs a scan of `inputs` into `out`: read → train → score and summarise → merge → sample
/// and statistics → write, each stage a function of this module's submodules.
pub fn scan(
    inputs: &[PathBuf],
    out: &Path,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<ScanReport> {
    check_fractions(&opts.fractions)?;
    let staging = Staging::new(out, opts.force, &reads_of(inputs, opts))?;
    let dir = staging.dir.clone();
    let t_all = Instant::now();
    let mut stages: Vec<(String, f64)> = Vec::new();
    let mut lap = |name: &str, t: Instant| stages.push((name.into(), t.elapsed().as_secs_f64()));

    let resolved = resolve(inputs)?;
    let frames_path = dir.join("frames.parquet");
    let indexed: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    let (part, model, trials, model_from, score_secs) = match &opts.model {
        // The model is known before the first input: read and score as one pipeline.
        ModelSource::File(_) => {
            let t = Instant::now();
            let (model, trials, model_from) =
                obtain_model(&opts.model, None, inputs, opts, progress)?;
            let scorer = model_scorer(&model, opts, &dir)?;
            lap("model", t);
            let t = Instant::now();
            let (part, score_secs) =
                summarise_while_reading(&indexed, &frames_path, &model, &scorer, opts, progress)?;
            let part = merge(vec![part])?;
            check_some_pairs(part.inputs.iter().map(|i| &i.read))?;
            lap("read and score", t);
            (part, model, trials, model_from, score_secs)
        }
        // The model is fitted on a reservoir over all inputs: read them all first.
        ModelSource::Fit {
            spec,
            train_pairs,
            options,
            ..
        } => {
            let t = Instant::now();
            let mut reservoir = PairReservoir::new(
                *train_pairs,
                *spec,
                1.0 / opts.ingest.extract.rate_hz,
                options.seed,
            );
            let mut fw = FrameWriter::create(&frames_path)?;
            let reads = read_inputs(
                &indexed,
                &opts.ingest,
                BadInput::SkipFleetLogs,
                progress,
                |pairs| {
                    pairs.iter().for_each(|p| reservoir.offer(p));
                    fw.write(pairs)
                },
            )?;
            fw.finish()?;
            check_some_pairs(&reads)?;
            lap("pairs", t);

            let t = Instant::now();
            let (model, trials, model_from) =
                obtain_model(&opts.model, Some(reservoir), inputs, opts, progress)?;
            let scorer = model_scorer(&model, opts, &dir)?;
            lap("model", t);

            // Score and summarise; one part, so the merge is the identity.
            let t = Instant::now();
            let part = summarise(reads, &frames_path, &model, &scorer, &opts.bins, progress)?;
            let score_secs = t.elapsed().as_secs_f64();
            let part = merge(vec![part])?;
            lap("score", t);
            (part, model, trials, model_from, score_secs)
        }
    };
    let run = summary::RunInfo {
        inputs,
        skipped: &resolved.skipped,
        model: &model,
        trials: &trials,
        model_from: &model_from,
        score_secs,
    };
    let report = write_outputs(&dir, out, &part, &run, opts, progress, stages, t_all)?;
    staging.commit()?;
    Ok(report)
}

/// One part of a scan split by inputs: reads `inputs` (each with its index in the whole run's
/// input list) into the frame table `frames`, scores them under `model` and summarises them.
/// [`merge`] the parts' partials and [`write_outputs`] them for the outputs of one scan.
pub fn scan_part(
    inputs: &[(usize, &Input)],
    frames: &Path,
    model: &GmrModel,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<Partial> {
    let scorer = Scorer::for_model(model, opts.js)?;
    Ok(summarise_while_reading(inputs, frames, model, &scorer, opts, progress)?.0)
}

/// The stages after the merge, into `dir` (the staging directory of `out`): model, scores,
/// subsets, review, histograms and `summary.json` (`stages` so far, and the run's start).
#[allow(clippy::too_many_arguments)]
pub fn write_outputs(
    dir: &Path,
    out: &Path,
    part: &Partial,
    run: &summary::RunInfo,
    opts: &ScanOptions,
    progress: &dyn Progress,
    mut stages: Vec<(String, f64)>,
    t_all: Instant,
) -> Result<ScanReport> {
    run.model.write(&dir.join("model.json"))?;
    write_scores(dir, part, run.model)?;
    let mut lap = |name: &str, t: Instant| stages.push((name.into(), t.elapsed().as_secs_f64()));
    let (mut summary, _) = finish(dir, part, run, opts, progress, &mut lap)?;
    lap("total", t_all);
    summary::complete(
        &mut summary,
        &stages,
        dir,
        out,
        &subset_specs(&opts.fractions),
    );
    write_summary(dir, &summary)?;
    let text = summary_text(&summary);
    let failed = summary::failed(part).len();
    Ok(ScanReport {
        summary,
        text,
        failed,
    })
}

/// Subset sizes must be percentages in (0, 50].
fn check_fractions(fractions: &[f64]) -> Result<()> {
    if fractions.is_empty()
        || fractions
            .iter()
            .any(|p| !(p.is_finite() && *p > 0.0 && *p <= 50.0))
    {
        return Err(Error::setting(
            "fractions",
            "takes percentages in (0, 50], e.g. 3,10,30",
        ));
    }
    Ok(())
}

/// The model of a scan checked against the frame rate, and its scorer.
fn model_scorer(model: &GmrModel, opts: &ScanOptions, dir: &Path) -> Result<Scorer> {
    model.check_rate(opts.ingest.extract.rate_hz)?;
    Scorer::for_model(model, opts.js)
        .map_err(|e| Error::input(dir.join("model.json"), e.to_string()))
}

/// An error when no input gave a pair, listing the inputs that could not be read.
fn check_some_pairs<'a>(reads: impl IntoIterator<Item = &'a InputRead>) -> Result<()> {
    let reads: Vec<&InputRead> = reads.into_iter().collect();
    if reads.iter().any(|r| r.pairs() > 0) {
        return Ok(());
    }
    let failed: Vec<(&str, &str)> = reads
        .iter()
        .filter_map(|r| match &r.outcome {
            Outcome::Failed(e) => Some((r.path.as_str(), e.as_str())),
            Outcome::Read { .. } => None,
        })
        .collect();
    let mut msg = format!(
        "no car-following pair in the inputs passed the rules ({} inputs",
        reads.len()
    );
    if failed.is_empty() {
        msg.push(')');
        // Why each input gave none: the rules that removed its candidates, and its rows
        // dropped for non-finite values.
        for r in reads.iter().take(20) {
            if let Outcome::Read { summary, .. } = &r.outcome {
                let removed: Vec<String> = summary
                    .removed
                    .iter()
                    .filter(|(_, n)| *n > 0)
                    .map(|(rule, n)| format!("{rule} {n}"))
                    .collect();
                msg.push_str(&format!(
                    "\n  {}: {} candidates{}",
                    r.path,
                    summary.candidates,
                    if removed.is_empty() {
                        String::new()
                    } else {
                        format!(", removed by rule: {}", removed.join(", "))
                    }
                ));
                for n in summary.notes.iter().filter(|n| n.contains("dropped")) {
                    msg.push_str(&format!("; {n}"));
                }
            }
        }
        if reads.len() > 20 {
            msg.push_str(&format!("\n  ... and {} more", reads.len() - 20));
        }
    } else {
        msg.push_str(&format!(", {} could not be read)", failed.len()));
        for (p, e) in failed.iter().take(20) {
            msg.push_str(&format!("\n  {p}: {e}"));
        }
        if failed.len() > 20 {
            msg.push_str(&format!("\n  ... and {} more", failed.len() - 20));
        }
    }
    Err(Error::NoPairs(msg))
}

/// The train stage: fits the model on the reservoir's pairs, or reads it; with the EM trials
/// and where the model came from, in words.
fn obtain_model(
    source: &ModelSource,
    reservoir: Option<PairReservoir>,
    inputs: &[PathBuf],
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<(GmrModel, Vec<Trial>, String)> {
    match (source, reservoir) {
        (
            ModelSource::Fit {
                spec, options, ks, ..
            },
            Some(reservoir),
        ) => {
            progress.start("fit", ks.len() as u64);
            let seen = reservoir.seen();
            let train_pairs = reservoir.into_pairs();
            if train_pairs.is_empty() {
                return Err(Error::Data(format!(
                    "no pair is long enough for one training window ({} + {} samples)",
                    spec.history, spec.future
                )));
            }
            let names: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
            let dt = 1.0 / opts.ingest.extract.rate_hz;
            let (m, trials) = train(&train_pairs, *spec, dt, options, ks, &names)?;
            progress.finish();
            let from = format!("fitted on {} of {seen} pairs", train_pairs.len());
            Ok((m, trials, from))
        }
        (ModelSource::File(p), _) => {
            let m = GmrModel::read(p)?;
            Ok((m, Vec::new(), format!("read from {}", p.display())))
        }
        (ModelSource::Fit { .. }, None) => Err(Error::Data(
            "a model to fit needs the reservoir of training pairs".into(),
        )),
    }
}

/// The stages after the merge: sample, statistics and write, into `dir`. Returns the summary
/// (without timings and file list) and its printed form.
pub fn finish(
    dir: &Path,
    part: &Partial,
    run: &summary::RunInfo,
    opts: &ScanOptions,
    progress: &dyn Progress,
    lap: &mut dyn FnMut(&str, Instant),
) -> Result<(Value, String)> {
    check_fractions(&opts.fractions)?;
    let t = Instant::now();
    let scored: Vec<&Scored> = part.scored().collect();
    let specs = subset_specs(&opts.fractions);
    let selections = sample(&scored, &specs, opts);
    lap("sample", t);
    let t = Instant::now();
    let f = statistics(&scored, specs, selections, opts);
    lap("statistics", t);
    let t = Instant::now();
    write_frames(dir, part)?;
    let (subset_rows, review) =
        write_subsets_and_review(dir, part, &f, run.model.dt_s, opts, progress)?;
    write_histograms(dir, &part.hist, &f, scored.len(), opts)?;
    lap("write", t);
    let summary = summary::summary_json(part, &f, &subset_rows, run, opts);
    let text = summary_text(&summary);
    finish_review(review, &part.hist, &text)?;
    Ok((summary, text))
}

/// Writes `summary.json` into `dir`.
pub fn write_summary(dir: &Path, summary: &Value) -> Result<()> {
    let sp = dir.join("summary.json");
    let (f, mut h) = AtomicFile::create(&sp)?;
    serde_json::to_writer_pretty(&mut h, summary).map_err(|e| Error::output(&sp, e))?;
    drop(h);
    f.commit()
}

/// js bins over [0, ln 2] (its whole range); w2 bins up to a round number above the model's
/// marginal standard deviation of the next acceleration, so runs with the same model share
/// bins. Log bins start at 1e-4 of the upper end.
pub fn make_bins(o: &BinOptions, model: &GmrModel) -> Result<(Bins, Bins)> {
    let js_hi = std::f64::consts::LN_2;
    let a0 = model.blocks.a_future[0];
    let var: f64 = {
        let w = &model.weights;
        let mean: f64 = w.iter().zip(&model.means).map(|(w, m)| w * m[a0]).sum();
        w.iter()
            .zip(&model.means)
            .zip(&model.covariances)
            .map(|((w, m), c)| w * (c[a0][a0] + (m[a0] - mean).powi(2)))
            .sum()
    };
    let w2_hi = nice_ceil(var.sqrt().max(1e-3));
    let (js_r, w2_r) = match o.scale {
        Scale::Linear => (
            o.js_range.unwrap_or((0.0, js_hi)),
            o.w2_range.unwrap_or((0.0, w2_hi)),
        ),
        Scale::Log => (
            o.js_range.unwrap_or((1e-4 * js_hi, js_hi)),
            o.w2_range.unwrap_or((1e-4 * w2_hi, w2_hi)),
        ),
    };
    Ok((
        Bins::new(o.scale, js_r.0, js_r.1, o.bins)?,
        Bins::new(o.scale, w2_r.0, w2_r.1, o.bins)?,
    ))
}

/// The smallest of 1, 2, 2.5, 5 × 10^k at or above `x`.
fn nice_ceil(x: f64) -> f64 {
    let e = x.log10().floor();
    let base = 10f64.powf(e);
    for m in [1.0, 2.0, 2.5, 5.0, 10.0] {
        if m * base >= x * (1.0 - 1e-12) {
            return m * base;
        }
    }
    10.0 * base
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_numbers() {
        assert_eq!(nice_ceil(0.37), 0.5);
        assert_eq!(nice_ceil(0.5), 0.5);
        assert_eq!(nice_ceil(1.2), 2.0);
        assert_eq!(nice_ceil(2.1), 2.5);
        assert!((nice_ceil(0.051) - 0.1).abs() < 1e-15);
    }
}
