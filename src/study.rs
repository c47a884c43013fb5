//! The study in one run (`cf-scan study`) and the outputs of a simulation (`cf-scan simulate`):
//! fit the intensity model on training pairs, score held-out test pairs, sample interactive,
//! non-interactive and random frames of each test pair, calibrate π_int, π_non and π_rand per
//! test pair (NUTS), simulate the five policies and write the study's Table I and a recording.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::control::calibrate::{NAMES, NutsOptions, Prior, Row, Sampling, calibrate};
use crate::control::policy::Policy;
use crate::control::simulate::{
    PairSimulation, Policies, Score, SimOptions, Strategy, longest_stretch, simulate_pair,
    switch_params,
};
use crate::features::WindowSpec;
use crate::ingest::{IngestOptions, Input, resolve};
use crate::intensity::table::{PairScores, scores_batch, scores_schema};
use crate::intensity::{JsMethod, Scorer, Which};
use crate::io::{AtomicFile, BatchWriter, Staging};
use crate::model::{FitOptions, GmrModel, train as train_model};
use crate::pairs::FrameWriter;
use crate::pairs::Pair;
use crate::report::review::path_safe;
use crate::report::simulation::write_simulation;
use crate::report::table::summary_text;
use crate::sample::{
    Kind, SubsetRows, SubsetSpec, fmt_pct, group_seed, has_next, select, subset_schema,
};
use crate::scan::{BadInput, Progress, Quiet, read_inputs, score_pairs};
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

/// A pair's role in the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Train,
    Test,
    Unused,
}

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
        return Err(Error::Usage("--pct must be in (0, 50]".into()));
    }
    if o.test_pairs == 0 {
        return Err(Error::Usage("--test-pairs must be at least 1".into()));
    }
    let staging = Staging::new(out, o.force)?;
    let dir = staging.dir.clone();
    let dt = 1.0 / o.ingest.extract.rate_hz;

    // 1. Pairs, in a fixed order whatever the order of the files.
    let resolved = resolve(inputs)?;
    let mut pairs: Vec<Pair> = Vec::new();
    let indexed: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    read_inputs(&indexed, &o.ingest, BadInput::Fail, progress, |p| {
        pairs.extend_from_slice(p);
        Ok(())
    })?;
    pairs.sort_by(|a, b| a.pair_id.cmp(&b.pair_id));
    if let Some(w) = pairs.windows(2).find(|w| w[0].pair_id == w[1].pair_id) {
        return Err(Error::Usage(format!(
            "pair id `{}` occurs twice in the inputs: give each source once",
            w[0].pair_id
        )));
    }
    let n = pairs.len();
    if n < 2 {
        return Err(Error::Usage(format!(
            "the study needs at least 2 pairs (one to train on, one to test); the inputs hold {n}"
        )));
    }

    // 2. Split: a seeded permutation; test pairs are the first that are long enough.
    let (n_train, n_test, scaled) = if n >= o.train_pairs + o.test_pairs {
        (o.train_pairs, o.test_pairs, false)
    } else {
        let t = ((n as f64 * o.test_pairs as f64 / (o.train_pairs + o.test_pairs) as f64).round()
            as usize)
            .clamp(1, n - 1);
        (n - t, t, true)
    };
    let mut order: Vec<usize> = (0..n).collect();
    {
        use rand::RngExt;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(o.seed ^ 0x5354_5544_5953_504c);
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            order.swap(i, j);
        }
    }
    let long_enough = |p: &Pair| {
        let r = longest_stretch(&p.samples.t_s, dt);
        let dur = (r[1] - r[0]).saturating_sub(1) as f64 * dt;
        dur + 1e-9 >= o.min_test_s && r[1] - r[0] >= o.spec.history + 3
    };
    let mut role = vec![Role::Unused; n];
    let mut got_test = 0;
    for &i in &order {
        if got_test < n_test && long_enough(&pairs[i]) {
            role[i] = Role::Test;
            got_test += 1;
        }
    }
    let mut got_train = 0;
    for &i in &order {
        if role[i] == Role::Unused && got_train < n_train {
            role[i] = Role::Train;
            got_train += 1;
        }
    }
    if got_test == 0 {
        return Err(Error::Usage(format!(
            "no pair has an evenly spaced stretch of {} s or more to test on (--min-test-s)",
            o.min_test_s
        )));
    }
    if got_train == 0 {
        return Err(Error::Usage(
            "no pairs left to fit the intensity model on".into(),
        ));
    }
    let mut notes = Vec::new();
    if scaled {
        notes.push(format!(
            "{n} pairs are fewer than the study's {} + {}: split in the same proportion into {n_train} training and {n_test} test pairs",
            o.train_pairs, o.test_pairs
        ));
    }
    if got_test < n_test {
        notes.push(format!(
            "only {got_test} pairs have a stretch of {} s or more: {got_test} test pairs instead of {n_test}",
            o.min_test_s
        ));
    }
    let test_idx: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&i| role[i] == Role::Test)
        .collect();
    let train: Vec<Pair> = (0..n)
        .filter(|&i| role[i] == Role::Train)
        .map(|i| pairs[i].clone())
        .collect();

    // 3. The intensity model.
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

    // 4. Score the test pairs (both scores: the subsets carry both).
    let t = Instant::now();
    let both = Which { js: true, w2: true };
    let test_pairs: Vec<Pair> = test_idx.iter().map(|&i| pairs[i].clone()).collect();
    let scored: Vec<PairScores> =
        score_pairs(&scorer, &test_pairs, &o.spec, dt, both, false, &Quiet);
    let score_s = t.elapsed().as_secs_f64();
    // The test pairs' frames, so that `simulate` and `score` can be run on them alone.
    let mut fw = FrameWriter::create(dir.join("frames.parquet"))?;
    fw.write(&test_pairs)?;
    fw.finish()?;
    let mut sw = BatchWriter::create(dir.join("scores.parquet"), scores_schema(false))?;
    sw.write(&scores_batch(&scored, o.spec.cond_dim(), false))?;
    sw.finish()?;

    // 5. Subsets of each test pair, 6. calibration of its three policies.
    let t = Instant::now();
    std::fs::create_dir_all(dir.join("subsets")).map_err(|e| Error::io(dir.join("subsets"), e))?;
    let mut subset_rows: Vec<SubsetRows> = (0..3).map(|_| SubsetRows::default()).collect();
    let mut policies: Vec<[Policy; 3]> = Vec::new();
    let mut cal_summary = Vec::new();
    let mut warnings = Vec::new();
    progress.start("calibrating", (3 * test_idx.len()) as u64);
    for (ti, &pi) in test_idx.iter().enumerate() {
        let p = &pairs[pi];
        let s = &scored[ti];
        let elig: Vec<usize> = (0..s.sample.len())
            .filter(|&k| has_next(p, s.sample[k], dt))
            .collect();
        let vals: Vec<f64> = elig
            .iter()
            .map(|&k| match o.score {
                Score::Js => s.js[k],
                Score::W2 => s.w2[k],
            })
            .collect();
        let safe = path_safe(&p.pair_id);
        let pdir = dir.join("policies").join(&safe);
        std::fs::create_dir_all(&pdir).map_err(|e| Error::io(&pdir, e))?;
        let mut pol: Vec<Policy> = Vec::new();
        let mut per_pair = serde_json::Map::new();
        for (kx, (kind, short)) in POLICY_KINDS.iter().enumerate() {
            let spec = SubsetSpec {
                kind: *kind,
                pct: o.pct,
            };
            let sel = select(&vals, &spec, group_seed(o.seed, &p.pair_id, o.pct));
            if sel.rows.is_empty() {
                return Err(Error::Usage(format!(
                    "pair `{}`: {} % of its {} eligible frames is no frame; raise --pct or --min-test-s",
                    p.pair_id,
                    fmt_pct(o.pct),
                    elig.len()
                )));
            }
            let mut rows = Vec::with_capacity(sel.rows.len());
            for &j in &sel.rows {
                let k = elig[j];
                let i = s.sample[k];
                subset_rows[kx].push(p, i, s.js[k], s.w2[k], sel.threshold);
                rows.push(Row {
                    v: p.samples.v_foll[i],
                    dv: p.samples.dv[i],
                    gap: p.samples.gap[i],
                    v_next: p.samples.v_foll[i + 1],
                });
            }
            let sampling = sel.threshold.map(|th| Sampling {
                score: Some(o.score.name().to_string()),
                threshold: th,
                groups: 1,
            });
            let nuts = NutsOptions {
                seed: group_seed(o.seed, &p.pair_id, kx as f64),
                ..o.nuts.clone()
            };
            let cal = calibrate(&rows, &o.prior, &nuts)?;
            for w in cal.warnings() {
                warnings.push(format!("{} π_{short}: {w}", p.pair_id));
            }
            let source = format!("study: {} of pair {}", spec.stem(), p.pair_id);
            let json = cal.to_json(&o.prior, &nuts, &source, rows.len(), sampling.as_ref());
            let path = pdir.join(format!("{short}.json"));
            let (file, mut h) = AtomicFile::create(&path)?;
            serde_json::to_writer_pretty(&mut h, &json).map_err(|e| Error::output(&path, e))?;
            drop(h);
            file.commit()?;
            per_pair.insert(
                short.to_string(),
                serde_json::json!({
                    "rows": rows.len(),
                    "threshold": sel.threshold,
                    "median": NAMES.iter().zip(&cal.diagnostics)
                        .map(|(n, d)| (n.to_string(), serde_json::json!(d.q50)))
                        .collect::<serde_json::Map<_, _>>(),
                    "max_rhat": cal.diagnostics.iter().map(|d| d.rhat).fold(f64::NEG_INFINITY, f64::max),
                    "min_ess_bulk": cal.diagnostics.iter().map(|d| d.ess_bulk).fold(f64::INFINITY, f64::min),
                    "divergences": cal.divergences,
                }),
            );
            // Simulate what the policy file holds, so that `cf-scan simulate --policy-dir`
            // on the study's files reproduces its table exactly.
            let mut read = Policy::read(&path)?;
            read.source = source;
            pol.push(read);
            progress.inc(1);
        }
        cal_summary.push(serde_json::json!({"pair_id": p.pair_id, "policies": per_pair}));
        let mut it = pol.into_iter();
        policies.push([
            it.next().expect("3"),
            it.next().expect("3"),
            it.next().expect("3"),
        ]);
    }
    progress.finish();
    for (kx, (kind, _)) in POLICY_KINDS.iter().enumerate() {
        let stem = SubsetSpec {
            kind: *kind,
            pct: o.pct,
        }
        .stem();
        let path = dir.join("subsets").join(format!("{stem}.parquet"));
        let mut w = BatchWriter::create(&path, subset_schema())?;
        w.write(&subset_rows[kx].take_batch())?;
        w.finish()?;
    }
    let cal_s = t.elapsed().as_secs_f64();

    // 7. Closed-loop simulation.
    let t = Instant::now();
    progress.start("simulating", test_idx.len() as u64);
    let mut sims = Vec::new();
    let mut steps = 0usize;
    for (ti, &pi) in test_idx.iter().enumerate() {
        let [int, non, rand] = &policies[ti];
        let (i0, beta) = switch_params(o.i0, o.beta, int, o.score)?;
        let so = SimOptions {
            runs: o.runs,
            seed: o.seed,
            i0,
            beta,
            score: o.score,
            keep_runs: o.keep_runs,
        };
        let pols = Policies { int, non, rand };
        let s = simulate_pair(&pairs[pi], &pols, &scorer, &o.spec, dt, &o.strategies, &so)?;
        steps += s.total_steps();
        sims.push(s);
        progress.inc(1);
    }
    progress.finish();
    let sim_s = t.elapsed().as_secs_f64();

    // 8. Split table, Table I, recording, summary.
    let split_path = dir.join("split.csv");
    {
        let (file, mut h) = AtomicFile::create(&split_path)?;
        let mut txt = String::from("pair_id,role,samples,duration_s\n");
        for &i in &order {
            let r = match role[i] {
                Role::Train => "train",
                Role::Test => "test",
                Role::Unused => "unused",
            };
            let p = &pairs[i];
            txt.push_str(&format!(
                "{},{r},{},{:.1}\n",
                crate::io::csv_field(&p.pair_id),
                p.samples.len(),
                p.samples.duration_s()
            ));
        }
        h.write_all(txt.as_bytes())
            .map_err(|e| Error::io(&split_path, e))?;
        drop(h);
        file.commit()?;
    }
    let appendix = parameter_table(&sims, &policies);
    let mut notes_md = String::new();
    for nt in &notes {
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
    staging.commit()?;
    let mut text = String::new();
    for nt in &notes {
        text.push_str(&format!("note: {nt}\n"));
    }
    text.push_str(&format!(
        "{n} pairs: {got_train} to fit the intensity model (K = {}), {got_test} to test\n",
        model.weights.len()
    ));
    text.push_str(&summary_text(&sims, &o.strategies));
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

/// Posterior medians of the three policies of every test pair (Markdown).
fn parameter_table(sims: &[PairSimulation], policies: &[[Policy; 3]]) -> String {
    let mut s = String::from(
        "## Posterior medians of the calibrated policies\n\n| pair | policy | v0 [m/s] | s0 [m] | T [s] | a_max [m/s²] | b [m/s²] | s_e(15 m/s) [m] |\n|---|---|---|---|---|---|---|---|\n",
    );
    for (i, (sim, pol)) in sims.iter().zip(policies).enumerate() {
        for (p, (_, short)) in pol.iter().zip(POLICY_KINDS) {
            let m = p.medians();
            let idm = crate::control::idm::Idm::new(m);
            let se = if 15.0 < idm.v0 {
                format!("{:.1}", idm.equilibrium_gap(15.0))
            } else {
                "—".into()
            };
            s.push_str(&format!(
                "| P{} `{}` | π_{short} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {se} |\n",
                i + 1,
                sim.pair_id,
                m[0],
                m[1],
                m[2],
                m[3],
                m[4]
            ));
        }
    }
    s.push('\n');
    s
}
