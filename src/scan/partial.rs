//! The summarise and merge stages: the scores of one part of a scan (some of its inputs) become
//! a [`Partial`], and partials merge into the partial of all inputs.
//!
//! A partial keeps, per input in input order, what reading it gave, where its pairs are in the
//! part's frame table, each pair's scores and which frames may enter a subset, and the
//! ground-truth labels of its frames; and for the whole part the histogram counts over bins fixed
//! by the model. Merging sorts the inputs by their index in the whole run's input list and adds
//! the counts, so merging the partials of any split of the inputs gives exactly the partial of
//! one run over all of them: every later figure is computed from the merged partial in the same
//! order as in a single run.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::histogram::HistogramSet;
use crate::intensity::table::PairScores;
use crate::intensity::{Scorer, Which};
use crate::model::GmrModel;
use crate::pairs::FrameTable;
use crate::pairs::quality::{self, Flag};
use crate::sample::has_next;
use crate::{Error, Result};

use crate::features::WindowSpec;
use crate::ingest::Input;
use crate::pairs::{FrameWriter, Pair};

use super::groundtruth::{self, FrameTruth, GroundTruth};
use super::read::{BadInput, InputRead, Outcome, read_inputs};
use super::score::score_pairs;
use super::{Progress, Quiet, ScanOptions, make_bins};

/// One scored pair.
#[derive(Debug, Clone)]
pub struct Scored {
    pub scores: PairScores,
    /// Whether each scored frame has a next sample one period later (needed by the subsets).
    pub eligible: Vec<bool>,
    /// The pair's data-quality flags (under the default bounds).
    pub flags: Vec<Flag>,
    /// Ground truth of each scored frame (synthetic recordings only; empty otherwise).
    pub truth: Vec<FrameTruth>,
}

/// One input of a partial.
#[derive(Debug, Clone)]
pub struct InputPart {
    pub read: InputRead,
    /// Where its pairs are: (index into [`Partial::frame_tables`], row group).
    pub group: Option<(usize, usize)>,
    /// Its pairs, in frame-table order.
    pub scored: Vec<Scored>,
}

/// The mergeable result of scoring some inputs of a scan.
#[derive(Debug, Clone)]
pub struct Partial {
    /// Frame tables holding the pairs (one for a single part).
    pub frame_tables: Vec<PathBuf>,
    /// In increasing input index.
    pub inputs: Vec<InputPart>,
    /// js and w2 counts over the bins of [`make_bins`].
    pub hist: HistogramSet,
}

impl Partial {
    /// The scored pairs of every input, in input order.
    pub fn scored(&self) -> impl Iterator<Item = &Scored> {
        self.inputs.iter().flat_map(|i| &i.scored)
    }

    /// Scored pairs.
    pub fn pair_count(&self) -> usize {
        self.inputs.iter().map(|i| i.scored.len()).sum()
    }

    /// Pairs and frame-table rows read.
    pub fn counts(&self) -> (usize, usize) {
        self.inputs
            .iter()
            .map(|i| match i.read.outcome {
                Outcome::Read { pairs, rows, .. } => (pairs, rows),
                Outcome::Failed(_) => (0, 0),
            })
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
    }
}

/// Scores the pairs of `reads` (in the frame table `frames`, one row group per input with
/// pairs, as the read stage wrote it) under `model` and summarises them into a partial.
pub fn summarise(
    reads: Vec<InputRead>,
    frames: &Path,
    model: &GmrModel,
    scorer: &Scorer,
    bins: &super::BinOptions,
    progress: &dyn Progress,
) -> Result<Partial> {
    let mut sum = Summariser::new(model, scorer, bins)?;
    let table = FrameTable::open(frames)?;
    let groups = table.groups();
    let with_pairs = reads.iter().filter(|r| r.pairs() > 0).count();
    if groups != with_pairs {
        return Err(Error::input(
            frames,
            format!("{groups} row groups for {with_pairs} inputs with pairs"),
        ));
    }
    progress.start("score", reads.iter().map(|r| r.pairs() as u64).sum());
    let mut scored = Vec::with_capacity(with_pairs);
    for gi in 0..groups {
        scored.push(sum.input(&table.group(gi)?, progress)?);
    }
    progress.finish();
    sum.into_partial(reads, scored, frames)
}

/// Reads `inputs` (each with its index in the whole run's input list) into the frame table
/// `frames` and scores them under `model` as they are read: the pipeline of a scan whose model
/// is known before the first input (a model file, a shard), reading input i + 1 while input i
/// is written and scored ([`read_inputs`]). The same partial as [`read_inputs`] into a frame
/// table followed by [`summarise`]; and the seconds spent scoring (in the sink, beside the
/// reading of the next input).
pub fn summarise_while_reading(
    inputs: &[(usize, &Input)],
    frames: &Path,
    model: &GmrModel,
    scorer: &Scorer,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<(Partial, f64)> {
    let mut sum = Summariser::new(model, scorer, &opts.bins)?;
    let mut fw = FrameWriter::create(frames)?;
    let mut scored = Vec::new();
    let mut secs = 0.0;
    let reads = read_inputs(
        inputs,
        &opts.ingest,
        BadInput::SkipFleetLogs,
        progress,
        |pairs| {
            if pairs.is_empty() {
                return Ok(());
            }
            fw.write(pairs)?;
            let t = Instant::now();
            scored.push(sum.input(pairs, &Quiet)?);
            secs += t.elapsed().as_secs_f64();
            Ok(())
        },
    )?;
    fw.finish()?;
    Ok((sum.into_partial(reads, scored, frames)?, secs))
}

/// The per-input part of the summarise stage: scores, eligibility, flags and ground truth of
/// one input's pairs, and the histogram counts of all inputs so far.
struct Summariser<'a> {
    model: &'a GmrModel,
    scorer: &'a Scorer,
    spec: WindowSpec,
    hist: HistogramSet,
    /// The sidecar's influence is over the next 0.6 s: the scores estimate it only under a
    /// model whose future window is that long.
    horizon_matches: bool,
}

impl<'a> Summariser<'a> {
    fn new(model: &'a GmrModel, scorer: &'a Scorer, bins: &super::BinOptions) -> Result<Self> {
        let spec = model.spec();
        let (js_bins, w2_bins) = make_bins(bins, model)?;
        let hist = HistogramSet::new(vec![
            ("js".into(), js_bins, "nats".into()),
            ("w2".into(), w2_bins, "m/s²".into()),
        ]);
        let horizon_matches =
            (spec.future as f64 * model.dt_s - crate::synth::sim::INFLUENCE_HORIZON_S).abs() < 1e-6;
        Ok(Summariser {
            model,
            scorer,
            spec,
            hist,
            horizon_matches,
        })
    }

    /// Scores the pairs of one input (in frame-table order) and counts them.
    fn input(&mut self, pairs: &[Pair], progress: &dyn Progress) -> Result<Vec<Scored>> {
        let (model, spec) = (self.model, &self.spec);
        let which = Which { js: true, w2: true };
        // The ground truth of the current source only (pairs come grouped by source): a
        // recording's sidecar in memory is ~40 B per vehicle and frame at 25 Hz (~110 MB for a
        // 16-minute recording), so keeping every source's to the end of the scan grew with the
        // dataset (8.9 GB peak for 60 generated recordings), and one input (a frame table) can
        // hold many sources.
        let mut gt: Option<(&str, Option<GroundTruth>)> = None;
        let res = score_pairs(self.scorer, pairs, spec, model.dt_s, which, false, progress);
        let mut out = Vec::with_capacity(pairs.len());
        for (p, s) in pairs.iter().zip(res) {
            self.hist.add_many(&p.source, &p.recording, &[&s.js, &s.w2]);
            if gt.as_ref().is_none_or(|(src, _)| *src != p.source) {
                // The last source's sidecar leaves memory before the next one is read.
                drop(gt.take());
                // A sidecar that is there but unreadable is an error naming it, not a scan
                // silently without labels.
                let read = groundtruth::sidecar(Path::new(&p.source))
                    .map(|f| GroundTruth::read(&f))
                    .transpose()?;
                gt = Some((p.source.as_str(), read));
            }
            let truth = match gt.as_ref().and_then(|(_, g)| g.as_ref()) {
                Some(gt) => s
                    .sample
                    .iter()
                    .map(|&i| {
                        let mut t = gt.frame(p, i, spec.future);
                        if !self.horizon_matches {
                            t.influence = f64::NAN;
                        }
                        t
                    })
                    .collect(),
                None => Vec::new(),
            };
            let eligible = s
                .sample
                .iter()
                .map(|&i| has_next(p, i, model.dt_s))
                .collect();
            out.push(Scored {
                scores: s,
                eligible,
                flags: quality::flags(p, &quality::Bounds::default()),
                truth,
            });
        }
        Ok(out)
    }

    /// The partial of `reads`, whose inputs with pairs are, in order, the row groups of
    /// `frames` and were scored into `scored`.
    fn into_partial(
        self,
        reads: Vec<InputRead>,
        scored: Vec<Vec<Scored>>,
        frames: &Path,
    ) -> Result<Partial> {
        let with_pairs = reads.iter().filter(|r| r.pairs() > 0).count();
        if scored.len() != with_pairs
            || reads
                .iter()
                .filter(|r| r.pairs() > 0)
                .zip(&scored)
                .any(|(r, s)| r.pairs() != s.len())
        {
            return Err(Error::input(
                frames,
                format!(
                    "{} scored inputs for {with_pairs} inputs with pairs, or their pair counts differ",
                    scored.len()
                ),
            ));
        }
        let mut scored = scored.into_iter();
        let mut gi = 0usize;
        let inputs = reads
            .into_iter()
            .map(|read| {
                let mut part = InputPart {
                    read,
                    group: None,
                    scored: Vec::new(),
                };
                if part.read.pairs() > 0 {
                    part.scored = scored.next().unwrap_or_default();
                    part.group = Some((0, gi));
                    gi += 1;
                }
                part
            })
            .collect();
        Ok(Partial {
            frame_tables: vec![frames.to_path_buf()],
            inputs,
            hist: self.hist,
        })
    }
}

/// Merges the partials of disjoint parts of one run (scored under one model with the same bin
/// options) into the partial of all their inputs.
pub fn merge(parts: Vec<Partial>) -> Result<Partial> {
    let mut parts = parts.into_iter();
    let mut out = parts
        .next()
        .ok_or_else(|| Error::Data("no partial to merge".into()))?;
    for p in parts {
        if p.hist.scores != out.hist.scores {
            return Err(Error::Data(
                "partials with different histogram bins (scored under different models or bin options) cannot be merged".into(),
            ));
        }
        out.hist.absorb(p.hist);
        let off = out.frame_tables.len();
        out.frame_tables.extend(p.frame_tables);
        out.inputs.extend(p.inputs.into_iter().map(|mut i| {
            i.group = i.group.map(|(t, g)| (t + off, g));
            i
        }));
    }
    out.inputs.sort_by_key(|i| i.read.index);
    if let Some(w) = out
        .inputs
        .windows(2)
        .find(|w| w[0].read.index == w[1].read.index)
    {
        return Err(Error::Data(format!(
            "input {} ({}) is in two partials",
            w[0].read.index, w[0].read.path
        )));
    }
    Ok(out)
}
