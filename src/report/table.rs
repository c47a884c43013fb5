//! The study's Table I: simulation metrics per pair and policy, as Markdown (policies as rows,
//! pairs as columns, the best per column in bold) and as a long CSV
//! (`pair_id,policy,metric,mean,sd,runs`); `schemas/simulation.md`.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use crate::control::simulate::{METRICS, MetricInfo, PairSimulation, Strategy, mean_sd};
use crate::io::AtomicFile;
use crate::{Error, Result};

/// Mean and sd of a metric of one policy on one pair, with the number of runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    pub mean: f64,
    pub sd: f64,
    pub runs: usize,
}

fn cell(sim: &PairSimulation, s: Strategy, m: &MetricInfo) -> Option<Cell> {
    let runs = &sim.results.iter().find(|(x, _)| *x == s)?.1;
    let vals: Vec<f64> = runs.iter().map(m.get).collect();
    let (mean, sd) = mean_sd(&vals);
    Some(Cell {
        mean,
        sd,
        runs: vals.len(),
    })
}

/// The policies present in any pair, in canonical order.
fn strategies(sims: &[PairSimulation]) -> Vec<Strategy> {
    let mut s: Vec<Strategy> = sims
        .iter()
        .flat_map(|p| p.results.iter().map(|(s, _)| *s))
        .collect();
    s.sort();
    s.dedup();
    s
}

/// Whether `s` is best (or tied best) in its column for metric `m`.
fn is_best(sim: &PairSimulation, s: Strategy, m: &MetricInfo, all: &[Strategy]) -> bool {
    let Some(lower) = m.lower_is_better else {
        return false;
    };
    let Some(me) = cell(sim, s, m) else {
        return false;
    };
    let others: Vec<f64> = all
        .iter()
        .filter_map(|&o| cell(sim, o, m))
        .map(|c| c.mean)
        .collect();
    let best = if lower {
        others.iter().copied().fold(f64::INFINITY, f64::min)
    } else {
        others.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    };
    me.mean == best
}

fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.1e}")
    }
}

/// Counts, per policy and metric with a "best", the pairs where the policy is best.
pub fn wins(sims: &[PairSimulation], m: &MetricInfo) -> Vec<(Strategy, usize)> {
    let all = strategies(sims);
    all.iter()
        .map(|&s| (s, sims.iter().filter(|p| is_best(p, s, m, &all)).count()))
        .collect()
}

/// The Markdown tables, one per metric, and the key of the pair columns.
pub fn markdown(sims: &[PairSimulation], title: &str) -> String {
    let all = strategies(sims);
    let mut out = String::new();
    let _ = writeln!(out, "# {title}\n");
    let _ = writeln!(
        out,
        "Mean ± sd over runs (one posterior draw per run); **bold**: best in the column (lowest). \
         Columns are pairs, `P1`… as listed at the end.\n"
    );
    for m in &METRICS {
        let unit = if m.unit.is_empty() {
            String::new()
        } else {
            format!(" [{}]", m.unit)
        };
        let _ = writeln!(out, "## {}{unit}\n", m.heading);
        let mut head = "| policy |".to_string();
        let mut rule = "|---|".to_string();
        for i in 0..sims.len() {
            let _ = write!(head, " P{} |", i + 1);
            rule.push_str("---|");
        }
        if m.lower_is_better.is_some() {
            head.push_str(" best on |");
            rule.push_str("---|");
        }
        let _ = writeln!(out, "{head}\n{rule}");
        let w = wins(sims, m);
        for &s in &all {
            let mut row = format!("| {} |", s.label());
            for p in sims {
                match cell(p, s, m) {
                    Some(c) if m.name == "time_psi" && !s.switches() => {
                        let _ = write!(row, " {} |", fmt_num(c.mean));
                    }
                    Some(c) => {
                        let txt = format!("{} ± {}", fmt_num(c.mean), fmt_num(c.sd));
                        if is_best(p, s, m, &all) {
                            let _ = write!(row, " **{txt}** |");
                        } else {
                            let _ = write!(row, " {txt} |");
                        }
                    }
                    None => row.push_str(" — |"),
                }
            }
            if m.lower_is_better.is_some() {
                let n = w.iter().find(|x| x.0 == s).map_or(0, |x| x.1);
                let _ = write!(row, " {n}/{} |", sims.len());
            }
            let _ = writeln!(out, "{row}");
        }
        if m.name == "jerk_rms" {
            let mut row = "| human |".to_string();
            for p in sims {
                let _ = write!(row, " {} |", fmt_num(p.human_jerk_rms));
            }
            row.push_str(" |");
            let _ = writeln!(out, "{row}");
        }
        out.push('\n');
    }
    let _ = writeln!(out, "## Pairs\n");
    let _ = writeln!(
        out,
        "| column | pair | simulated | I0 | β |\n|---|---|---|---|---|"
    );
    for (i, p) in sims.iter().enumerate() {
        let _ = writeln!(
            out,
            "| P{} | `{}` | {:.1} s | {} | {} |",
            i + 1,
            p.pair_id,
            p.simulated_s(),
            fmt_num(p.i0),
            fmt_num(p.beta)
        );
    }
    out
}

/// Pairs where policy `a` has a lower mean gap RMSE than `b`, and pairs where both ran.
pub fn beats(sims: &[PairSimulation], a: Strategy, b: Strategy) -> (usize, usize) {
    let m = &METRICS[0];
    let mut both = 0;
    let mut wins = 0;
    for p in sims {
        if let (Some(x), Some(y)) = (cell(p, a, m), cell(p, b, m)) {
            both += 1;
            wins += usize::from(x.mean < y.mean);
        }
    }
    (wins, both)
}

/// Writes the Markdown table atomically.
pub fn write_markdown(path: &Path, sims: &[PairSimulation], title: &str) -> Result<()> {
    let (file, mut h) = AtomicFile::create(path)?;
    h.write_all(markdown(sims, title).as_bytes())
        .map_err(|e| Error::io(path, e))?;
    drop(h);
    file.commit()
}

/// Writes the long CSV `pair_id,policy,metric,mean,sd,runs` atomically (plus `human` rows
/// for the human follower's jerk, with sd 0 and runs 1).
pub fn write_csv(path: &Path, sims: &[PairSimulation]) -> Result<()> {
    let (file, mut h) = AtomicFile::create(path)?;
    let mut out = String::from("pair_id,policy,metric,mean,sd,runs\n");
    let q = crate::io::csv_field;
    for p in sims {
        for (s, _) in &p.results {
            for m in &METRICS {
                let c = cell(p, *s, m).expect("present");
                let _ = writeln!(
                    out,
                    "{},{},{},{},{},{}",
                    q(&p.pair_id),
                    s.name(),
                    m.name,
                    c.mean,
                    c.sd,
                    c.runs
                );
            }
        }
        let _ = writeln!(
            out,
            "{},human,jerk_rms,{},0,1",
            q(&p.pair_id),
            p.human_jerk_rms
        );
    }
    h.write_all(out.as_bytes())
        .map_err(|e| Error::io(path, e))?;
    drop(h);
    file.commit()
}

/// A few printed lines: per policy, the mean over pairs of the gap and safety RMSE, the share
/// of runs with a collision, and on how many pairs the policy has the best gap RMSE.
pub fn summary_text(sims: &[PairSimulation], strategies: &[Strategy]) -> String {
    let mut out = format!(
        "{:<8} {:>14} {:>17} {:>11} {:>16}\n",
        "policy", "gap RMSE [m]", "safety RMSE [m]", "collisions", "best gap RMSE on"
    );
    let gap = &METRICS[0];
    let w = wins(sims, gap);
    for &s in strategies {
        let avg = |m: &MetricInfo| {
            let v: Vec<f64> = sims
                .iter()
                .filter_map(|p| cell(p, s, m))
                .map(|c| c.mean)
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let coll = METRICS
            .iter()
            .find(|m| m.name == "collision")
            .expect("listed");
        let safe = METRICS
            .iter()
            .find(|m| m.name == "safety_rmse")
            .expect("listed");
        let _ = writeln!(
            out,
            "{:<8} {:>14.2} {:>17.2} {:>10.0}% {:>10}/{}",
            s.label(),
            avg(gap),
            avg(safe),
            100.0 * avg(coll),
            w.iter().find(|x| x.0 == s).map_or(0, |x| x.1),
            sims.len()
        );
    }
    // The study's claims, checked pair by pair.
    for a in [Strategy::Hard, Strategy::Soft] {
        if strategies.contains(&a) && strategies.contains(&Strategy::Rand) {
            let (w, n) = beats(sims, a, Strategy::Rand);
            let _ = writeln!(
                out,
                "{} has a lower gap RMSE than π_rand on {w} of {n} pairs",
                a.label()
            );
        }
    }
    if strategies.contains(&Strategy::Int) && strategies.contains(&Strategy::Non) {
        let bias = METRICS
            .iter()
            .find(|m| m.name == "gap_bias")
            .expect("listed");
        let larger = sims
            .iter()
            .filter(|p| {
                matches!((cell(p, Strategy::Int, bias), cell(p, Strategy::Non, bias)),
                    (Some(i), Some(n)) if i.mean > n.mean)
            })
            .count();
        let _ = writeln!(
            out,
            "π_int keeps larger gaps than π_non (mean gap difference to the human) on {larger} of {} pairs",
            sims.len()
        );
    }
    out
}
