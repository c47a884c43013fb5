//! The study's claims, counted: for each claim of the paper, on how many test pairs the
//! simulation supports it, with the pairs listed (`claims.json`, `schemas/claims.md`).
//!
//! Every count is computed from the same per-run metrics as `table.csv` (mean or sd over the
//! runs of one pair and policy), so a reader can recompute it from that file.

use std::io::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use crate::control::simulate::{METRICS, PairSimulation, Strategy, mean_sd};
use crate::io::AtomicFile;
use crate::{Error, Result};

/// Which statistic over a pair's runs a claim compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stat {
    Mean,
    /// Standard deviation over the runs (population sd, as `table.csv`).
    Sd,
}

impl Stat {
    fn name(self) -> &'static str {
        match self {
            Stat::Mean => "mean over runs",
            Stat::Sd => "sd over runs",
        }
    }
}

/// One claim: it holds on a pair when `stat(metric)` of policy `a` is above (`a_above`) or
/// below that of policy `b`.
#[derive(Debug, Clone, Copy)]
pub struct Claim {
    pub id: &'static str,
    pub text: &'static str,
    pub metric: &'static str,
    pub stat: Stat,
    pub a: Strategy,
    pub b: Strategy,
    pub a_above: bool,
}

/// The paper's claims that its Table I supports (Zhang et al. 2023, Sec. V).
pub const CLAIMS: [Claim; 5] = [
    Claim {
        id: "int_keeps_larger_gaps_than_non",
        text: "π_int keeps larger gaps than π_non (mean gap difference to the human)",
        metric: "gap_bias",
        stat: Stat::Mean,
        a: Strategy::Int,
        b: Strategy::Non,
        a_above: true,
    },
    Claim {
        id: "soft_beats_rand_on_gap_rmse",
        text: "π_soft beats π_rand on RMSE(gap)",
        metric: "gap_rmse",
        stat: Stat::Mean,
        a: Strategy::Soft,
        b: Strategy::Rand,
        a_above: false,
    },
    Claim {
        id: "soft_beats_non_on_safety_rmse",
        text: "π_soft beats π_non on RMSE(safe)",
        metric: "safety_rmse",
        stat: Stat::Mean,
        a: Strategy::Soft,
        b: Strategy::Non,
        a_above: false,
    },
    Claim {
        id: "hard_less_stable_than_soft_over_runs",
        text: "hard switching is less stable than soft: larger sd of RMSE(gap) over runs",
        metric: "gap_rmse",
        stat: Stat::Sd,
        a: Strategy::Hard,
        b: Strategy::Soft,
        a_above: true,
    },
    Claim {
        id: "hard_jerkier_than_soft",
        text: "hard switching is less stable than soft: larger RMS jerk",
        metric: "jerk_rms",
        stat: Stat::Mean,
        a: Strategy::Hard,
        b: Strategy::Soft,
        a_above: true,
    },
];

/// `stat` of metric `metric` over the runs of policy `s` on one pair (None: not simulated).
fn value(sim: &PairSimulation, s: Strategy, metric: &str, stat: Stat) -> Option<f64> {
    let m = METRICS.iter().find(|m| m.name == metric)?;
    let runs = &sim.results.iter().find(|(x, _)| *x == s)?.1;
    let vals: Vec<f64> = runs.iter().map(m.get).collect();
    let (mean, sd) = mean_sd(&vals);
    Some(match stat {
        Stat::Mean => mean,
        Stat::Sd => sd,
    })
}

/// The claims file's JSON: per claim the pairs that support it, the pairs that do not, and the
/// pairs where it cannot be compared (a policy not simulated, or a value not finite).
pub fn claims_json(sims: &[PairSimulation]) -> Value {
    let claims: Vec<Value> = CLAIMS
        .iter()
        .map(|c| {
            let (mut yes, mut no, mut skipped, mut per) = (vec![], vec![], vec![], vec![]);
            for sim in sims {
                let (a, b) = (
                    value(sim, c.a, c.metric, c.stat),
                    value(sim, c.b, c.metric, c.stat),
                );
                match (a, b) {
                    (Some(a), Some(b)) if a.is_finite() && b.is_finite() => {
                        let holds = if c.a_above { a > b } else { a < b };
                        if holds {
                            yes.push(sim.pair_id.clone());
                        } else {
                            no.push(sim.pair_id.clone());
                        }
                        per.push(
                            json!({"pair_id": sim.pair_id, "a": a, "b": b, "supports": holds}),
                        );
                    }
                    _ => skipped.push(sim.pair_id.clone()),
                }
            }
            json!({
                "id": c.id,
                "claim": c.text,
                "metric": c.metric,
                "statistic": c.stat.name(),
                "a": c.a.name(),
                "b": c.b.name(),
                "holds_when": if c.a_above { "a > b" } else { "a < b" },
                "supporting": yes.len(),
                "compared": yes.len() + no.len(),
                "supporting_pairs": yes,
                "other_pairs": no,
                "not_compared_pairs": skipped,
                "per_pair": per,
            })
        })
        .collect();
    json!({
        "format": "cf-scan/claims",
        "version": 1,
        "pairs": sims.len(),
        "claims": claims,
    })
}

/// One line per claim: `supporting of compared pairs: claim`.
pub fn claims_text(v: &Value) -> String {
    let mut out = String::new();
    for c in v["claims"].as_array().into_iter().flatten() {
        out.push_str(&format!(
            "claim: {} of {} pairs: {}\n",
            c["supporting"],
            c["compared"],
            c["claim"].as_str().unwrap_or("")
        ));
    }
    out
}

/// Writes `claims.json` atomically.
pub fn write_claims(path: &Path, sims: &[PairSimulation]) -> Result<Value> {
    let v = claims_json(sims);
    let (file, mut h) = AtomicFile::create(path)?;
    let text = serde_json::to_string_pretty(&v).map_err(|e| Error::output(path, e))?;
    h.write_all(text.as_bytes())
        .map_err(|e| Error::io(path, e))?;
    drop(h);
    file.commit()?;
    Ok(v)
}
