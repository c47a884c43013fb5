//! The study in one run (`cf-scan study`): fit the intensity model on training pairs, score
//! held-out test pairs, sample interactive, non-interactive and random frames of each test pair,
//! calibrate π_int, π_non and π_rand per test pair (NUTS), simulate the five policies and write
//! the study's Table I and a recording. Each step is a function of a submodule: [`split`]
//! (pairs and their split), [`policies`] (subsets, calibration, simulation), [`outputs`].

pub mod outputs;
pub mod policies;
pub mod split;

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::control::calibrate::{NutsOptions, Prior};
use crate::control::simulate::{Score, Strategy};
use crate::features::WindowSpec;
use crate::ingest::IngestOptions;
use crate::intensity::table::{PairScores, scores_batch, scores_schema};
use crate::intensity::{JsMethod, Scorer, Which};
use crate::io::{BatchWriter, Staging};
use crate::model::{FitOptions, GmrModel, train as train_model};
use crate::pairs::{FrameWriter, Pair};
use crate::report::claims::{claims_text, write_claims};
use crate::report::simulation::write_simulation;
use crate::report::table::summary_text;
use crate::sample::{Kind, fmt_pct};
use crate::scan::{Progress, Quiet, score_pairs};
use crate::{Error, Result};

/// Settings of [`study`].
#[derive(Debug, Clone)]
pub struct StudyOptions {
    pub ingest: IngestOptions,
    /// Training pairs of the intensity model (200 in the study).
    pub train_pairs: usize,
    /// Held-out test pairs (20 in the study).
    pub test_pairs: usize,
    /// Shortest evenly spaced stretch of a test pair, s.
    pub min_test_s: f64,
    pub spec: WindowSpec,
    /// EM settings (K is taken from `ks`).
    pub fit: FitOptions,
    /// K values tried (one, or a range chosen by BIC).
    pub ks: Vec<usize>,
    pub js: JsMethod,
    /// The intensity that samples the subsets and drives the switching.
    pub score: Score,
    /// Interactive and non-interactive share per test pair, percent (random: twice this).
    pub pct: f64,
    pub prior: Prior,
    /// NUTS settings (the seed is mixed per pair and policy).
    pub nuts: NutsOptions,
    pub strategies: Vec<Strategy>,
    pub runs: usize,
    /// Switching threshold; default each pair's interactive sampling threshold.
    pub i0: Option<f64>,
    /// Soft-switch width; default I0/4.
    pub beta: Option<f64>,
    pub keep_runs: usize,
    pub seed: u64,
    pub force: bool,
}

/// What a study found.
#[derive(Debug, Clone)]
pub struct StudyReport {
    /// The content of `study.json`.
    pub summary: serde_json::Value,
    /// The printed summary.
    pub text: String,
}

/// The three calibrated policies: the subset each is calibrated on, and its short name.
const POLICY_KINDS: [(Kind, &str); 3] = [
    (Kind::Interactive, "int"),
    (Kind::NonInteractive, "non"),
    (Kind::Random, "rand"),
];

/// Runs the whole study on `inputs` into the directory `out` (`schemas/study.md`).
pub fn study(
    inputs: &[PathBuf],
    o: &StudyOptions,
    out: &Path,
    progress: &dyn Progress,
) -> Result<StudyReport> {
    let t_all = Instant::now();
    if !(o.pct > 0.0 && o.pct <= 50.0) {
        return Err(Error::setting("pct", "must be in (0, 50]"));
    }
    if o.test_pairs == 0 {
        return Err(Error::setting("test_pairs", "must be at least 1"));
    }
    let staging = Staging::new(
        out,
        o.force,
        &inputs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    )?;
    let dir = staging.dir.clone();
    let dt = 1.0 / o.ingest.extract.rate_hz;

    let pairs = split::read_pairs(inputs, o, progress)?;
    let n = pairs.len();
    let sp = split::split(&pairs, o, dt)?;
    let (got_train, got_test, notes) = (sp.train, sp.test, &sp.notes);
    let test_idx = sp.test_indices();
    let train: Vec<Pair> = (0..n)
        .filter(|&i| sp.role[i] == split::Role::Train)
        .map(|i| pairs[i].clone())
        .collect();

    // The intensity model.
    let t = Instant::now();
    progress.start("fitting", 1);
    let names: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
    let (model, _trials) = train_model(&train, o.spec, dt, &o.fit, &o.ks, &names)?;
    progress.finish();
    let fit_s = t.elapsed().as_secs_f64();
    model.write(&dir.join("model.json"))?;
    // Score with the model as written (JSON), so that `cf-scan score`/`simulate --model` on
    // the study's files give the same numbers.
    let model = GmrModel::read(&dir.join("model.json"))?;
    let scorer = Scorer::for_model(&model, o.js)
        .map_err(|e| Error::input(dir.join("model.json"), e.to_string()))?;

    let test_pairs: Vec<Pair> = test_idx.iter().map(|&i| pairs[i].clone()).collect();
    let (scored, score_s) = score_test_pairs(&dir, &test_pairs, &scorer, o, dt)?;

    let t = Instant::now();
    let cal = policies::calibrate_test_pairs(&dir, &pairs, &test_idx, &scored, o, dt, progress)?;
    let cal_s = t.elapsed().as_secs_f64();
    let (policies, cal_summary, warnings) = (cal.policies, cal.summary, cal.warnings);

    let t = Instant::now();
    let (sims, steps) =
        policies::simulate_test_pairs(&pairs, &test_idx, &policies, &scorer, o, dt, progress)?;
    let sim_s = t.elapsed().as_secs_f64();

    // Split table, Table I, recording, summary.
    outputs::write_split(&dir, &pairs, &sp)?;
    let appendix = outputs::parameter_table(&sims, &policies);
    let mut notes_md = String::new();
    for nt in notes {
        notes_md.push_str(&format!("> {nt}\n\n"));
    }
    let title = format!(
        "Table I: {got_test} test pairs, {} runs each ({} % interactive / {} % non-interactive / {} % random frames per pair, switching on {})",
        o.runs,
        fmt_pct(o.pct),
        fmt_pct(o.pct),
        fmt_pct(2.0 * o.pct),
        o.score.name()
    );
    let test_refs: Vec<&Pair> = test_idx.iter().map(|&i| &pairs[i]).collect();
    let summary = serde_json::json!({
        "format": "cf-scan/study",
        "version": 1,
        "inputs": names,
        "pairs": n,
        "train_pairs": got_train,
        "test_pairs": got_test,
        "notes": notes,
        "seed": o.seed,
        "score": o.score,
        "pct": {"interactive": o.pct, "non_interactive": o.pct, "random": 2.0 * o.pct},
        "model": {
            "components": model.weights.len(),
            "mean_log_likelihood": model.fit.as_ref().map(|f| f.mean_log_likelihood),
        },
        "calibrations": cal_summary,
        "warnings": warnings,
        "steps": steps,
        "seconds": {
            "fit": fit_s,
            "score": score_s,
            "calibrate": cal_s,
            "simulate": sim_s,
            "total": t_all.elapsed().as_secs_f64(),
        },
        "steps_per_second": steps as f64 / sim_s.max(1e-9),
    });
    write_simulation(
        &dir,
        &test_refs,
        &sims,
        o.score,
        &title,
        &format!("{notes_md}{appendix}"),
        serde_json::json!({ "study": summary.clone() }),
    )?;
    let claims = write_claims(&dir.join("claims.json"), &sims)?;
    staging.commit()?;
    let mut text = String::new();
    for nt in notes {
        text.push_str(&format!("note: {nt}\n"));
    }
    text.push_str(&format!(
        "{n} pairs: {got_train} to fit the intensity model (K = {}), {got_test} to test\n",
        model.weights.len()
    ));
    text.push_str(&summary_text(&sims, &o.strategies));
    text.push_str(&claims_text(&claims));
    text.push_str(&format!(
        "fit {fit_s:.1} s, score {score_s:.1} s, calibrate {} × 3 policies {cal_s:.1} s, simulate {steps} steps {sim_s:.1} s ({:.0} steps/s)\n",
        got_test,
        steps as f64 / sim_s.max(1e-9)
    ));
    if !warnings.is_empty() {
        text.push_str(&format!(
            "{} calibration warnings (R-hat > 1.01 or divergences), listed in simulation.json\n",
            warnings.len()
        ));
    }
    Ok(StudyReport { summary, text })
}

/// Scores the test pairs (both scores: the subsets carry both) and writes their frames and
/// scores, so that `simulate` and `score` can be run on them alone; with the seconds spent
/// scoring.
fn score_test_pairs(
    dir: &Path,
    test_pairs: &[Pair],
    scorer: &Scorer,
    o: &StudyOptions,
    dt: f64,
) -> Result<(Vec<PairScores>, f64)> {
    let t = Instant::now();
    let both = Which { js: true, w2: true };
    let scored: Vec<PairScores> = score_pairs(scorer, test_pairs, &o.spec, dt, both, false, &Quiet);
    let score_s = t.elapsed().as_secs_f64();
    let mut fw = FrameWriter::create(dir.join("frames.parquet"))?;
    fw.write(test_pairs)?;
    fw.finish()?;
    let mut sw = BatchWriter::create(dir.join("scores.parquet"), scores_schema(false))?;
    sw.write(&scores_batch(&scored, o.spec.cond_dim(), false))?;
    sw.finish()?;
    Ok((scored, score_s))
}
