//! The main job end to end (`cf-scan scan`): extract pairs, fit (or load) the model, score
//! every frame, build population histograms, sample the training subsets, write the datasets,
//! the review recording and a summary — all into one output directory that appears complete or
//! not at all.
//!
//! Memory stays bounded by the largest input plus the scores (a few tens of bytes per frame):
//! pairs are written to `frames.parquet` one input (one row group) at a time while a reservoir
//! keeps the training pairs, and later stages read the frame table back one row group at a time.

pub mod groundtruth;
pub mod stats;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde_json::{Value, json};

use crate::features::WindowSpec;
use crate::histogram::{Bins, HistogramSet, Scale};
use crate::ingest::{IngestOptions, read_input, resolve};
use crate::intensity::table::{PairScores, score_pair, scores_batch, scores_schema};
use crate::intensity::{JsMethod, Scorer, Scratch, Which};
use crate::model::{FitOptions, GmrModel, PairReservoir, Trial, train};
use crate::output::plot::{HistogramPlot, Marker, write_histogram_png};
use crate::output::review::{Marks, ReviewHistogram, ReviewPair, ReviewWriter};
use crate::output::{
    AtomicFile, BatchWriter, FrameWriter, Staging, frame_groups, read_frame_group,
};
use crate::pairs::ExtractionSummary;
use crate::sample::{
    Kind, Per, Selection, SubsetRows, SubsetSpec, group_seed, has_next, select, subset_schema,
};
use crate::{Error, Result};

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReviewChoice {
    /// The `n` pairs with the highest mean sampling score and `n` others drawn at random.
    TopAndRandom(usize),
    All,
}

/// Histogram bins; `None` ranges come from the model (w2) or the score's bounds (js).
#[derive(Debug, Clone)]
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

/// Per-pair scoring results kept between stages.
struct Scored {
    scores: PairScores,
    /// Whether each scored frame has a next sample one period later (needed by the subsets).
    eligible: Vec<bool>,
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

/// Runs a scan of `inputs` into `out`.
pub fn scan(
    inputs: &[PathBuf],
    out: &Path,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<ScanReport> {
    if opts.fractions.is_empty()
        || opts
            .fractions
            .iter()
            .any(|p| !(p.is_finite() && *p > 0.0 && *p <= 50.0))
    {
        return Err(Error::Usage(
            "--fractions takes percentages in (0, 50], e.g. 3,10,30".into(),
        ));
    }
    let staging = Staging::new(out, opts.force)?;
    let dir = staging.dir.clone();
    let t_all = Instant::now();
    let mut stages: Vec<(String, f64)> = Vec::new();
    let dt = 1.0 / opts.ingest.extract.rate_hz;

    // ---- 1. ingest and pairs
    let t = Instant::now();
    let resolved = resolve(inputs)?;
    let mut extraction = ExtractionSummary {
        rules: opts.ingest.extract.rules.name().into(),
        rate_hz: opts.ingest.extract.rate_hz,
        min_duration_s: opts.ingest.extract.min_duration_s,
        sources: Vec::new(),
    };
    let mut checks = Vec::new();
    let frames_path = dir.join("frames.parquet");
    let mut fw = FrameWriter::create(&frames_path)?;
    let (fit_spec, train_n, fit_seed) = match &opts.model {
        ModelSource::Fit {
            spec,
            train_pairs,
            options,
            ..
        } => (*spec, *train_pairs, options.seed),
        ModelSource::File(_) => (WindowSpec::default(), 0, 0),
    };
    let fitting = matches!(opts.model, ModelSource::Fit { .. });
    let mut reservoir = PairReservoir::new(train_n, fit_spec, dt, fit_seed);
    progress.start("pairs", resolved.inputs.len() as u64);
    let mut failed: Vec<(String, String)> = Vec::new();
    for input in &resolved.inputs {
        let r = match read_input(input, &opts.ingest) {
            Ok(r) => r,
            // A fleet of logs holds the odd broken or unrelated file: say which and go on.
            Err(e) if matches!(input, crate::ingest::Input::Mcap(_)) => {
                failed.push((input.path().display().to_string(), e.to_string()));
                progress.inc(1);
                continue;
            }
            Err(e) => return Err(e),
        };
        if fitting {
            r.pairs.iter().for_each(|p| reservoir.offer(p));
        }
        fw.write(&r.pairs)?;
        extraction.sources.push(r.summary);
        checks.push(json!({"source": input.path(), "checks": r.checks}));
        progress.inc(1);
    }
    progress.finish();
    let (n_pairs, n_frames) = fw.counts();
    fw.finish()?;
    if n_pairs == 0 {
        let mut msg = format!(
            "no car-following pair in the inputs passed the rules ({} inputs",
            resolved.inputs.len()
        );
        if failed.is_empty() {
            msg.push_str("; try a shorter --min-duration)");
        } else {
            msg.push_str(&format!(", {} could not be read)", failed.len()));
            for (p, e) in failed.iter().take(20) {
                msg.push_str(&format!("\n  {p}: {e}"));
            }
            if failed.len() > 20 {
                msg.push_str(&format!("\n  ... and {} more", failed.len() - 20));
            }
        }
        return Err(Error::Usage(msg));
    }
    stages.push(("pairs".into(), t.elapsed().as_secs_f64()));

    // ---- 2. model
    let t = Instant::now();
    let (model, trials, model_from): (GmrModel, Vec<Trial>, String) = match &opts.model {
        ModelSource::Fit {
            spec, options, ks, ..
        } => {
            progress.start("fit", ks.len() as u64);
            let seen = reservoir.seen();
            let train_pairs = reservoir.into_pairs();
            if train_pairs.is_empty() {
                return Err(Error::Usage(format!(
                    "no pair is long enough for one training window ({} + {} samples)",
                    spec.history, spec.future
                )));
            }
            let names: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
            let (m, trials) = train(&train_pairs, *spec, dt, options, ks, &names)?;
            progress.finish();
            (
                m,
                trials,
                format!("fitted on {} of {seen} pairs", train_pairs.len()),
            )
        }
        ModelSource::File(p) => {
            let m = GmrModel::read(p)?;
            (m, Vec::new(), format!("read from {}", p.display()))
        }
    };
    model.check_rate(opts.ingest.extract.rate_hz)?;
    model.write(&dir.join("model.json"))?;
    let spec = model.spec();
    let scorer = Scorer::for_model(&model, opts.js)
        .map_err(|e| Error::input(dir.join("model.json"), e.to_string()))?;
    stages.push(("model".into(), t.elapsed().as_secs_f64()));

    // ---- 3. score, histograms, ground truth
    let t = Instant::now();
    let bins = make_bins(&opts.bins, &model)?;
    let mut hist = HistogramSet::new(vec![
        ("js".into(), bins.0.clone(), "nats".into()),
        ("w2".into(), bins.1.clone(), "m/s²".into()),
    ]);
    let which = Which { js: true, w2: true };
    let groups = frame_groups(&frames_path)?;
    let mut sw = BatchWriter::create(dir.join("scores.parquet"), scores_schema(false))?;
    let mut scored: Vec<Scored> = Vec::with_capacity(n_pairs);
    let mut gt_cache: HashMap<String, Option<groundtruth::GroundTruth>> = HashMap::new();
    let mut gt_labels: [Vec<f64>; 4] = Default::default(); // js react, js drift, w2 react, w2 drift
    let mut scored_frames = 0usize;
    progress.start("score", n_pairs as u64);
    let t_score = Instant::now();
    for gi in 0..groups {
        let pairs = read_frame_group(&frames_path, gi)?;
        let res: Vec<PairScores> = pairs
            .par_iter()
            .map_init(Scratch::default, |sc, p| {
                let s = score_pair(&scorer, p, &spec, model.dt_s, which, false, sc);
                progress.inc(1);
                s
            })
            .collect();
        sw.write(&scores_batch(&res, spec.cond_dim(), false))?;
        for (p, s) in pairs.iter().zip(res) {
            scored_frames += s.frame.len();
            hist.add_many(&p.source, &p.recording, &[&s.js, &s.w2]);
            let gt = gt_cache
                .entry(p.source.clone())
                .or_insert_with(|| {
                    groundtruth::sidecar(Path::new(&p.source))
                        .and_then(|f| groundtruth::GroundTruth::read(&f).ok())
                })
                .as_ref();
            if let Some(gt) = gt {
                for (k, &i) in s.sample.iter().enumerate() {
                    let off = match gt.future_mode(p, i, spec.future) {
                        Some(groundtruth::Mode::Reacting) => 0,
                        Some(groundtruth::Mode::Drifting) => 1,
                        _ => continue,
                    };
                    gt_labels[off].push(s.js[k]);
                    gt_labels[2 + off].push(s.w2[k]);
                }
            }
            let eligible = s
                .sample
                .iter()
                .map(|&i| has_next(p, i, model.dt_s))
                .collect();
            scored.push(Scored {
                scores: s,
                eligible,
            });
        }
    }
    progress.finish();
    let score_secs = t_score.elapsed().as_secs_f64();
    sw.finish()?;
    stages.push(("score".into(), t.elapsed().as_secs_f64()));

    // ---- 4. sample the subsets
    let t = Instant::now();
    let by = opts.by;
    let pick = |s: &Scored, k: usize| match by {
        By::Js => s.scores.js[k],
        By::W2 => s.scores.w2[k],
    };
    let specs: Vec<SubsetSpec> = opts
        .fractions
        .iter()
        .flat_map(|&pct| Kind::ALL.map(|kind| SubsetSpec { kind, pct }))
        .collect();
    // Eligible rows of every pair, as indices into its scored frames.
    let elig_rows: Vec<Vec<usize>> = scored
        .iter()
        .map(|s| (0..s.eligible.len()).filter(|&k| s.eligible[k]).collect())
        .collect();
    // selections[spec][pair] = (rows into scored frames, threshold)
    let mut selections: Vec<Vec<Selection>> = Vec::with_capacity(specs.len());
    for sp in &specs {
        let sel: Vec<Selection> = match opts.per {
            Per::Pair => scored
                .par_iter()
                .zip(&elig_rows)
                .map(|(s, rows)| {
                    let vals: Vec<f64> = rows.iter().map(|&k| pick(s, k)).collect();
                    let seed = group_seed(opts.seed, &s.scores.pair_id, sp.pct);
                    let mut r = select(&vals, sp, seed);
                    r.rows = r.rows.iter().map(|&j| rows[j]).collect();
                    r
                })
                .collect(),
            Per::Population => {
                let mut owner = Vec::new();
                let mut vals = Vec::new();
                for (pi, (s, rows)) in scored.iter().zip(&elig_rows).enumerate() {
                    for &k in rows {
                        owner.push((pi, k));
                        vals.push(pick(s, k));
                    }
                }
                let r = select(&vals, sp, group_seed(opts.seed, "population", sp.pct));
                let mut per: Vec<Selection> = (0..scored.len())
                    .map(|_| Selection {
                        rows: Vec::new(),
                        threshold: r.threshold,
                    })
                    .collect();
                for j in r.rows {
                    let (pi, k) = owner[j];
                    per[pi].rows.push(k);
                }
                per
            }
        };
        selections.push(sel);
    }
    stages.push(("sample".into(), t.elapsed().as_secs_f64()));

    // ---- 5. statistics
    let t = Instant::now();
    let mut all_js: Vec<f64> = Vec::with_capacity(scored_frames);
    let mut all_w2: Vec<f64> = Vec::with_capacity(scored_frames);
    for s in &scored {
        all_js.extend_from_slice(&s.scores.js);
        all_w2.extend_from_slice(&s.scores.w2);
    }
    let rho = stats::spearman(&all_js, &all_w2);
    let mut eligible_by: Vec<f64> = scored
        .iter()
        .zip(&elig_rows)
        .flat_map(|(s, rows)| rows.iter().map(move |&k| pick(s, k)))
        .collect();
    eligible_by.sort_by(f64::total_cmp);
    let mut sorted_js = all_js.clone();
    sorted_js.sort_by(f64::total_cmp);
    let mut sorted_w2 = all_w2.clone();
    sorted_w2.sort_by(f64::total_cmp);
    let qs = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99];
    let quant = |v: &[f64]| -> Value {
        let mut m = serde_json::Map::new();
        for q in qs {
            m.insert(
                format!("p{}", (q * 100.0) as u32),
                json!(stats::quantile_sorted(v, q)),
            );
        }
        m.insert("max".into(), json!(v.last().copied().unwrap_or(f64::NAN)));
        m.insert(
            "mean".into(),
            json!(v.iter().sum::<f64>() / v.len().max(1) as f64),
        );
        Value::Object(m)
    };
    let frac_at_least = |v: &[f64], th: f64| -> f64 {
        let n = v.len() - v.partition_point(|&x| x < th);
        n as f64 / v.len().max(1) as f64
    };
    // Population quantile thresholds of each score: the lines in the histograms.
    let pop_thresholds = |v: &[f64]| -> Vec<(f64, f64, f64)> {
        opts.fractions
            .iter()
            .map(|&p| {
                (
                    p,
                    stats::quantile_sorted(v, 1.0 - p / 100.0),
                    stats::quantile_sorted(v, p / 100.0),
                )
            })
            .collect()
    };
    let js_lines = pop_thresholds(&sorted_js);
    let w2_lines = pop_thresholds(&sorted_w2);
    let auc = if gt_labels[0].is_empty() && gt_labels[1].is_empty() {
        Value::Null
    } else {
        json!({
            "what": "how well each score separates ground-truth reacting frames (positive) from drifting frames, by the follower's mode over the future window",
            "reacting_frames": gt_labels[0].len(),
            "drifting_frames": gt_labels[1].len(),
            "js": stats::roc_auc(&gt_labels[0], &gt_labels[1]),
            "w2": stats::roc_auc(&gt_labels[2], &gt_labels[3]),
        })
    };
    stages.push(("statistics".into(), t.elapsed().as_secs_f64()));

    // ---- 6. datasets, review recording, figures
    let t = Instant::now();
    std::fs::create_dir_all(dir.join("subsets")).map_err(|e| Error::io(dir.join("subsets"), e))?;
    let mut writers: Vec<(BatchWriter, SubsetRows)> = Vec::with_capacity(specs.len());
    for sp in &specs {
        writers.push((
            BatchWriter::create(
                dir.join("subsets").join(format!("{}.parquet", sp.stem())),
                subset_schema(),
            )?,
            SubsetRows::default(),
        ));
    }
    let review_set = choose_review(&scored, opts.review, opts.seed, &pick);
    let mut review = ReviewWriter::create(&dir.join("review.rrd"))?;
    progress.start("write", n_pairs as u64);
    let mut pi = 0usize;
    for gi in 0..groups {
        let pairs = read_frame_group(&frames_path, gi)?;
        for p in &pairs {
            let s = &scored[pi];
            debug_assert_eq!(s.scores.pair_id, p.pair_id);
            for (si, (w, rows)) in writers.iter_mut().enumerate() {
                let sel = &selections[si][pi];
                for &k in &sel.rows {
                    rows.push(
                        p,
                        s.scores.sample[k],
                        s.scores.js[k],
                        s.scores.w2[k],
                        sel.threshold,
                    );
                }
                if rows.len() >= 65_536 {
                    w.write(&rows.take_batch())?;
                }
            }
            if let Some(reason) = review_set.get(&pi) {
                let marks = specs
                    .iter()
                    .enumerate()
                    .map(|(si, sp)| Marks {
                        subset: sp.stem(),
                        kind: sp.kind,
                        samples: selections[si][pi]
                            .rows
                            .iter()
                            .map(|&k| s.scores.sample[k])
                            .collect(),
                        threshold: selections[si][pi].threshold,
                    })
                    .collect();
                review.add_pair(&ReviewPair {
                    pair: p,
                    scored: &s.scores.sample,
                    js: &s.scores.js,
                    w2: &s.scores.w2,
                    reason: reason.clone(),
                    by: by.name(),
                    marks,
                })?;
            }
            pi += 1;
            progress.inc(1);
        }
    }
    progress.finish();
    let mut subsets_json = Vec::new();
    for ((sp, (mut w, mut rows)), sel) in specs.iter().zip(writers).zip(&selections) {
        if !rows.is_empty() {
            w.write(&rows.take_batch())?;
        }
        let n = w.rows();
        w.finish()?;
        let ths: Vec<f64> = sel.iter().filter_map(|s| s.threshold).collect();
        let pop_n = eligible_by.len();
        subsets_json.push(json!({
            "file": format!("subsets/{}.parquet", sp.stem()),
            "kind": sp.kind,
            "percent": if sp.kind == Kind::Random { 2.0 * sp.pct } else { sp.pct },
            "rows": n,
            "of_eligible_frames": pop_n,
            "threshold": match (opts.per, sp.kind) {
                (_, Kind::Random) => Value::Null,
                (Per::Population, _) => json!(ths.first()),
                (Per::Pair, _) => {
                    let mut t = ths.clone();
                    t.sort_by(f64::total_cmp);
                    json!({"per_pair_min": t.first(), "per_pair_median": stats::quantile_sorted(&t, 0.5), "per_pair_max": t.last()})
                }
            },
        }));
    }
    hist.write_csv(&dir.join("histograms.csv"))?;
    let lines = |l: &[(f64, f64, f64)], name: &str| -> Vec<Marker> {
        l.iter()
            .enumerate()
            .flat_map(|(shade, &(p, top, bottom))| {
                let p = crate::sample::fmt_pct(p);
                [
                    Marker {
                        label: format!("top {p} %: {name} ≥ {top:.4}"),
                        x: top,
                        style: 0,
                        shade,
                    },
                    Marker {
                        label: format!("bottom {p} %: {name} ≤ {bottom:.4}"),
                        x: bottom,
                        style: 1,
                        shade,
                    },
                ]
            })
            .collect()
    };
    let per_note = match opts.per {
        Per::Pair => "subsets sampled per pair; lines: population quantiles",
        Per::Population => "lines: the subsets' thresholds",
    };
    for (i, (name, unit, long, l)) in [
        ("js", "nats", "Jensen–Shannon divergence", &js_lines),
        ("w2", "m/s²", "mixture 2-Wasserstein distance", &w2_lines),
    ]
    .into_iter()
    .enumerate()
    {
        let h = hist.overall(i);
        let b = &hist.scores[i].1;
        let mut title = format!(
            "{name}: {long} — {} frames of {} pairs",
            h.total(),
            scored.len()
        );
        if h.underflow + h.overflow > 0 {
            title.push_str(&format!(
                " ({} below, {} above the range)",
                h.underflow, h.overflow
            ));
        }
        write_histogram_png(
            &dir.join(format!("histogram_{name}.png")),
            &HistogramPlot {
                title,
                x_label: format!("{name} [{unit}]   ({per_note})"),
                bins: b,
                hist: &h,
                markers: lines(l, name),
                log_count: opts.bins.log_count,
            },
        )?;
    }
    stages.push(("write".into(), t.elapsed().as_secs_f64()));

    // ---- summary
    let mut review_ids: Vec<(usize, &String)> = review_set.iter().map(|(i, r)| (*i, r)).collect();
    review_ids.sort_unstable();
    let review_ids: Vec<Value> = review_ids
        .iter()
        .map(|(i, r)| json!({"pair_id": scored[*i].scores.pair_id, "entity": format!("pairs/{}", crate::output::review::path_safe(&scored[*i].scores.pair_id)), "reason": r}))
        .collect();
    let mut frames_per_source: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for s in &extraction.sources {
        let e = frames_per_source.entry(s.source.clone()).or_default();
        e.0 += s.pairs;
        e.1 += s.frames;
    }
    let fixed_js = [0.01, 0.05, 0.1, 0.2, 0.3, 0.5];
    let fixed_w2 = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5];
    let mut summary = json!({
        "cf_scan_version": env!("CARGO_PKG_VERSION"),
        "inputs": inputs,
        "resolved_inputs": resolved.inputs.iter().map(|i| i.path().display().to_string()).collect::<Vec<_>>(),
        "skipped": resolved.skipped.iter().map(|(p, w)| json!({"path": p, "reason": w})).collect::<Vec<_>>(),
        "failed_inputs": failed.iter().map(|(p, e)| json!({"path": p, "error": e})).collect::<Vec<_>>(),
        "extraction": extraction,
        "column_checks": checks,
        "pairs": n_pairs,
        "frames": n_frames,
        "model": {
            "source": model_from,
            "components": model.weights.len(),
            "dim": spec.dim(),
            "fit": model.fit,
            "trials": trials.iter().map(|t| json!({"components": t.report.components, "mean_log_likelihood": t.report.mean_log_likelihood, "bic": t.report.bic, "iterations": t.report.iterations, "converged": t.report.converged, "seconds": t.seconds})).collect::<Vec<_>>(),
        },
        "scoring": {
            "js_estimator": format!("{:?}", opts.js),
            "scored_frames": scored_frames,
            "frames_per_second": scored_frames as f64 / score_secs.max(1e-9),
            "threads": rayon::current_num_threads(),
        },
        "intensity": {
            "js_nats": quant(&sorted_js),
            "w2_m_s2": quant(&sorted_w2),
            "spearman_js_w2": rho,
            "fraction_at_least": {
                "js": fixed_js.iter().map(|&t| json!({"threshold": t, "fraction": frac_at_least(&sorted_js, t)})).collect::<Vec<_>>(),
                "w2": fixed_w2.iter().map(|&t| json!({"threshold": t, "fraction": frac_at_least(&sorted_w2, t)})).collect::<Vec<_>>(),
            },
            "population_thresholds": {
                "js": js_lines.iter().map(|&(p, top, bot)| json!({"percent": p, "top": top, "fraction_at_least_top": frac_at_least(&sorted_js, top), "bottom": bot})).collect::<Vec<_>>(),
                "w2": w2_lines.iter().map(|&(p, top, bot)| json!({"percent": p, "top": top, "fraction_at_least_top": frac_at_least(&sorted_w2, top), "bottom": bot})).collect::<Vec<_>>(),
            },
        },
        "histograms": {
            "bins": opts.bins.bins,
            "scale": bins.0.scale,
            "js_range": [bins.0.edges[0], bins.0.edges[bins.0.len()]],
            "w2_range": [bins.1.edges[0], bins.1.edges[bins.1.len()]],
        },
        "sampling": {
            "per": opts.per,
            "by": by.name(),
            "seed": opts.seed,
            "fractions_percent": opts.fractions,
            "eligible_frames": eligible_by.len(),
            "subsets": subsets_json,
        },
        "groundtruth_auc": auc,
        "review": {
            "pairs": review_set.len(),
            "entity_root": "pairs/<pair id with characters other than letters, digits, - and _ as _>",
            "pair_ids": review_ids,
        },
    });
    let text = summary_text(&summary);
    let (h_js, h_w2) = (hist.overall(0), hist.overall(1));
    let hists = [
        ReviewHistogram {
            score: "js",
            unit: "nats",
            bins: &hist.scores[0].1,
            hist: &h_js,
        },
        ReviewHistogram {
            score: "w2",
            unit: "m/s²",
            bins: &hist.scores[1].1,
            hist: &h_w2,
        },
    ];
    review.finish(&hists, &format!("# cf-scan summary\n\n```\n{text}\n```\n"))?;
    stages.push(("total".into(), t_all.elapsed().as_secs_f64()));
    summary["stages_seconds"] = json!(
        stages
            .iter()
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect::<serde_json::Map<_, _>>()
    );
    // The file list, with sizes, is part of the summary itself.
    let mut files = Vec::new();
    for name in OUTPUTS.iter().filter(|n| **n != "summary.json") {
        let p = dir.join(name);
        files.push(
            json!({"file": name, "bytes": std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0)}),
        );
    }
    for sp in &specs {
        let name = format!("subsets/{}.parquet", sp.stem());
        let p = dir.join(&name);
        files.push(
            json!({"file": name, "bytes": std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0)}),
        );
    }
    files.push(json!({"file": "summary.json"}));
    summary["files"] = json!(files);
    summary["output_dir"] = json!(out);
    let sp = dir.join("summary.json");
    let (f, mut h) = AtomicFile::create(&sp)?;
    serde_json::to_writer_pretty(&mut h, &summary).map_err(|e| Error::output(&sp, e))?;
    drop(h);
    f.commit()?;
    staging.commit()?;
    let text = summary_text(&summary);
    Ok(ScanReport {
        summary,
        text,
        failed: failed.len(),
    })
}

/// js bins over [0, ln 2] (its whole range); w2 bins up to a round number above the model's
/// marginal standard deviation of the next acceleration, so runs with the same model share
/// bins. Log bins start at 1e-4 of the upper end.
fn make_bins(o: &BinOptions, model: &GmrModel) -> Result<(Bins, Bins)> {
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

/// Review pairs by pair index, with the reason.
fn choose_review(
    scored: &[Scored],
    choice: ReviewChoice,
    seed: u64,
    pick: &dyn Fn(&Scored, usize) -> f64,
) -> HashMap<usize, String> {
    let mut out = HashMap::new();
    let with_scores: Vec<usize> = (0..scored.len())
        .filter(|&i| !scored[i].scores.frame.is_empty())
        .collect();
    match choice {
        ReviewChoice::All => {
            for i in with_scores {
                out.insert(i, "all pairs".to_string());
            }
        }
        ReviewChoice::TopAndRandom(n) => {
            let mean = |i: usize| {
                let s = &scored[i];
                let k = s.scores.frame.len();
                (0..k).map(|j| pick(s, j)).sum::<f64>() / k as f64
            };
            let mut ranked: Vec<(f64, usize)> = with_scores.iter().map(|&i| (mean(i), i)).collect();
            ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            for (r, &(m, i)) in ranked.iter().take(n).enumerate() {
                out.insert(i, format!("most interactive #{} (mean {m:.4})", r + 1));
            }
            let mut rest: Vec<usize> = ranked.iter().skip(n).map(|&(_, i)| i).collect();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5EED_0F2E_71E3);
            let k = n.min(rest.len());
            for j in 0..k {
                let r = rng.random_range(j..rest.len());
                rest.swap(j, r);
            }
            let mut chosen = rest[..k].to_vec();
            chosen.sort_unstable();
            for (r, i) in chosen.into_iter().enumerate() {
                out.insert(i, format!("random #{}", r + 1));
            }
        }
    }
    out
}

/// The short printed summary.
pub fn summary_text(s: &Value) -> String {
    let mut t = String::new();
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    t.push_str(&format!(
        "inputs: {} ({} skipped, {} failed)\n",
        s["resolved_inputs"].as_array().map_or(0, |a| a.len()),
        s["skipped"].as_array().map_or(0, |a| a.len()),
        s["failed_inputs"].as_array().map_or(0, |a| a.len())
    ));
    for f in s["failed_inputs"].as_array().into_iter().flatten().take(10) {
        t.push_str(&format!(
            "  failed: {}\n",
            f["error"].as_str().unwrap_or("")
        ));
    }
    if let Some(srcs) = s["extraction"]["sources"].as_array() {
        let mut rules: BTreeMap<String, u64> = BTreeMap::new();
        for src in srcs {
            if let Some(rm) = src["removed"].as_array() {
                for r in rm {
                    if let (Some(k), Some(n)) = (r[0].as_str(), r[1].as_u64()) {
                        *rules.entry(k.to_string()).or_default() += n;
                    }
                }
            }
        }
        // Many sources (a fleet of logs): the ones with most pairs first.
        let mut order: Vec<&Value> = srcs.iter().collect();
        order.sort_by_key(|x| std::cmp::Reverse(x["pairs"].as_u64().unwrap_or(0)));
        let shown = order.len().min(8);
        for src in &order[..shown] {
            t.push_str(&format!(
                "  {}{}: {} pairs, {} frames\n",
                src["source"].as_str().unwrap_or(""),
                match src["recording"].as_str() {
                    Some(r) if !r.is_empty() => format!(" (recording {r})"),
                    _ => String::new(),
                },
                src["pairs"],
                src["frames"]
            ));
        }
        if srcs.len() > shown {
            let empty = order[shown..]
                .iter()
                .filter(|x| x["pairs"].as_u64() == Some(0))
                .count();
            t.push_str(&format!(
                "  ... and {} more sources ({empty} without pairs)\n",
                srcs.len() - shown
            ));
        }
        let removed: Vec<String> = rules
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        t.push_str(&format!(
            "pairs: {} ({} frames at {} Hz); removed by rule: {}\n",
            s["pairs"],
            s["frames"],
            s["extraction"]["rate_hz"],
            if removed.is_empty() {
                "none".into()
            } else {
                removed.join(", ")
            }
        ));
    }
    let m = &s["model"];
    t.push_str(&format!(
        "model: K = {}, D = {}, {}",
        m["components"],
        m["dim"],
        m["source"].as_str().unwrap_or("")
    ));
    if !m["fit"].is_null() {
        t.push_str(&format!(
            "; {} windows, mean log-likelihood {:.3} nats/window, BIC {:.0}",
            m["fit"]["windows"],
            f(&m["fit"]["mean_log_likelihood"]),
            f(&m["fit"]["bic"])
        ));
    }
    t.push('\n');
    t.push_str(&format!(
        "scored: {} frames ({:.0} frames/s on {} threads)\n",
        s["scoring"]["scored_frames"],
        f(&s["scoring"]["frames_per_second"]),
        s["scoring"]["threads"]
    ));
    for (k, unit) in [("js_nats", "nats"), ("w2_m_s2", "m/s²")] {
        let q = &s["intensity"][k];
        t.push_str(&format!(
            "{:>2} [{unit}]: median {:.4}, 95 % {:.4}, 99 % {:.4}, max {:.4}\n",
            &k[..2],
            f(&q["p50"]),
            f(&q["p95"]),
            f(&q["p99"]),
            f(&q["max"])
        ));
    }
    t.push_str(&format!(
        "Spearman rank correlation js–w2: {:.3}\n",
        f(&s["intensity"]["spearman_js_w2"])
    ));
    if let Some(fr) = s["intensity"]["fraction_at_least"]["js"].as_array() {
        let parts: Vec<String> = fr
            .iter()
            .map(|x| format!("≥{}: {:.1} %", x["threshold"], 100.0 * f(&x["fraction"])))
            .collect();
        t.push_str(&format!("frames with js {}\n", parts.join(", ")));
    }
    let sm = &s["sampling"];
    t.push_str(&format!(
        "subsets (per {}, by {}, of {} eligible frames):\n",
        sm["per"].as_str().unwrap_or(""),
        sm["by"].as_str().unwrap_or(""),
        sm["eligible_frames"]
    ));
    if let Some(subs) = sm["subsets"].as_array() {
        for x in subs {
            let th = &x["threshold"];
            let ths = if th.is_null() {
                String::new()
            } else if th.is_object() {
                format!(
                    ", per-pair threshold median {:.4}",
                    f(&th["per_pair_median"])
                )
            } else {
                format!(", threshold {:.4}", f(th))
            };
            t.push_str(&format!(
                "  {:<36} {:>8} rows{ths}\n",
                x["file"].as_str().unwrap_or(""),
                x["rows"]
            ));
        }
    }
    if !s["groundtruth_auc"].is_null() {
        let a = &s["groundtruth_auc"];
        t.push_str(&format!(
            "ground truth: ROC AUC reacting vs drifting frames: js {:.3}, w2 {:.3} ({} reacting, {} drifting frames)\n",
            f(&a["js"]),
            f(&a["w2"]),
            a["reacting_frames"],
            a["drifting_frames"]
        ));
    }
    if let Some(st) = s["stages_seconds"].as_object() {
        let parts: Vec<String> = st
            .iter()
            .map(|(k, v)| format!("{k} {:.2} s", f(v)))
            .collect();
        t.push_str(&format!("time: {}\n", parts.join(", ")));
    }
    if let Some(files) = s["files"].as_array() {
        let dir = s["output_dir"].as_str().unwrap_or(".");
        t.push_str(&format!("wrote into {dir}:\n"));
        for x in files {
            t.push_str(&format!("  {}\n", x["file"].as_str().unwrap_or("")));
        }
    }
    t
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
