//! Per test pair: its interactive, non-interactive and random subsets, the three policies
//! calibrated on them (NUTS), and the closed-loop simulation of the study's strategies.

use std::path::Path;

use crate::control::calibrate::{NAMES, NutsOptions, Row, Sampling, calibrate};
use crate::control::policy::Policy;
use crate::control::simulate::{
    PairSimulation, Policies, Score, SimOptions, simulate_pair, switch_params,
};
use crate::intensity::Scorer;
use crate::intensity::table::PairScores;
use crate::io::{AtomicFile, BatchWriter};
use crate::pairs::Pair;
use crate::report::review::path_safe;
use crate::sample::{SubsetRows, SubsetSpec, fmt_pct, group_seed, has_next, select, subset_schema};
use crate::scan::Progress;
use crate::{Error, Result};

use super::{POLICY_KINDS, StudyOptions};

/// The calibrated policies of the test pairs.
pub struct Calibrated {
    /// π_int, π_non, π_rand of every test pair, as their files hold them.
    pub policies: Vec<[Policy; 3]>,
    /// Per pair: rows, threshold and posterior summary of each policy.
    pub summary: Vec<serde_json::Value>,
    /// R-hat and divergence warnings.
    pub warnings: Vec<String>,
}

/// Samples the subsets of every test pair (`pairs[test_idx[k]]`, scored in `scored[k]`),
/// calibrates its three policies and writes them (`policies/`) and the subsets (`subsets/`)
/// into `dir`.
pub fn calibrate_test_pairs(
    dir: &Path,
    pairs: &[Pair],
    test_idx: &[usize],
    scored: &[PairScores],
    o: &StudyOptions,
    dt: f64,
    progress: &dyn Progress,
) -> Result<Calibrated> {
    std::fs::create_dir_all(dir.join("subsets")).map_err(|e| Error::io(dir.join("subsets"), e))?;
    let mut subset_rows: Vec<SubsetRows> = (0..3).map(|_| SubsetRows::new(dt)).collect();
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
        for (kx, (_, short)) in POLICY_KINDS.iter().enumerate() {
            let (policy, summary) = calibrate_one(
                p,
                s,
                &elig,
                &vals,
                kx,
                &pdir,
                o,
                &mut subset_rows[kx],
                &mut warnings,
            )?;
            per_pair.insert(short.to_string(), summary);
            pol.push(policy);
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
    Ok(Calibrated {
        policies,
        summary: cal_summary,
        warnings,
    })
}

/// Simulates the study's strategies on every test pair; returns the simulations and the steps
/// simulated.
pub fn simulate_test_pairs(
    pairs: &[Pair],
    test_idx: &[usize],
    policies: &[[Policy; 3]],
    scorer: &Scorer,
    o: &StudyOptions,
    dt: f64,
    progress: &dyn Progress,
) -> Result<(Vec<PairSimulation>, usize)> {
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
        let s = simulate_pair(&pairs[pi], &pols, scorer, &o.spec, dt, &o.strategies, &so)?;
        steps += s.total_steps();
        sims.push(s);
        progress.inc(1);
    }
    progress.finish();
    Ok((sims, steps))
}

/// Selects the subset of policy `kx` (of [`POLICY_KINDS`]) from the eligible frames `elig` of
/// test pair `p` (their sampling scores `vals`), adds it to `subset_rows`, calibrates the policy
/// on it, writes it into `pdir` and returns it as its file holds it, with its summary.
#[allow(clippy::too_many_arguments)]
fn calibrate_one(
    p: &Pair,
    s: &PairScores,
    elig: &[usize],
    vals: &[f64],
    kx: usize,
    pdir: &Path,
    o: &StudyOptions,
    subset_rows: &mut SubsetRows,
    warnings: &mut Vec<String>,
) -> Result<(Policy, serde_json::Value)> {
    let (kind, short) = &POLICY_KINDS[kx];
    let spec = SubsetSpec {
        kind: *kind,
        pct: o.pct,
    };
    let sel = select(vals, &spec, group_seed(o.seed, &p.pair_id, o.pct));
    if sel.rows.is_empty() {
        return Err(Error::setting(
            "pct",
            format!(
                "pair `{}`: {} % of its {} eligible frames is no frame; a larger percentage or a longer shortest test stretch (min_test_s) is needed",
                p.pair_id,
                fmt_pct(o.pct),
                elig.len()
            ),
        ));
    }
    let mut rows = Vec::with_capacity(sel.rows.len());
    for &j in &sel.rows {
        let k = elig[j as usize];
        let i = s.sample[k];
        subset_rows.push(p, i, s.js[k], s.w2[k], sel.threshold);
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
    let summary = serde_json::json!({
        "rows": rows.len(),
        "threshold": sel.threshold,
        "median": NAMES.iter().zip(&cal.diagnostics)
            .map(|(n, d)| (n.to_string(), serde_json::json!(d.q50)))
            .collect::<serde_json::Map<_, _>>(),
        "max_rhat": cal.diagnostics.iter().map(|d| d.rhat).fold(f64::NEG_INFINITY, f64::max),
        "min_ess_bulk": cal.diagnostics.iter().map(|d| d.ess_bulk).fold(f64::INFINITY, f64::min),
        "divergences": cal.divergences,
    });
    // Simulate what the policy file holds, so that `cf-scan simulate --policy-dir`
    // on the study's files reproduces its table exactly.
    let mut read = Policy::read(&path)?;
    read.source = source;
    Ok((read, summary))
}
