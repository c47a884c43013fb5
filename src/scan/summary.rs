//! `summary.json` of a scan (`schemas/scan-summary.md`) and the short printed summary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::model::{GmrModel, Trial};
use crate::pairs::ExtractionSummary;
use crate::pairs::quality::{Bounds, Severity};
use crate::report::review::{Why, path_safe};
use crate::sample::{Kind, Per};
use crate::stats;

use super::findings::{Distribution, Findings, JS_THRESHOLDS, W2_THRESHOLDS};
use super::partial::{Partial, Scored};
use super::read::Outcome;
use super::{BinOptions, ScanOptions};

/// What the summary says about the run besides the partial and findings.
pub struct RunInfo<'a> {
    /// The inputs as given.
    pub inputs: &'a [PathBuf],
    /// Files of named directories that were passed over, with the reason.
    pub skipped: &'a [(PathBuf, String)],
    pub model: &'a GmrModel,
    /// EM trials (empty for a model read from a file).
    pub trials: &'a [Trial],
    /// Where the model came from, in words.
    pub model_from: &'a str,
    /// Seconds spent scoring.
    pub score_secs: f64,
}

/// The extraction summary of the inputs that were read, in input order.
pub fn extraction(part: &Partial, opts: &ScanOptions) -> ExtractionSummary {
    ExtractionSummary {
        rules: opts.ingest.extract.rules.name().into(),
        rate_hz: opts.ingest.extract.rate_hz,
        min_duration_s: opts.ingest.extract.min_duration_s,
        sources: part
            .inputs
            .iter()
            .filter_map(|i| match &i.read.outcome {
                Outcome::Read { summary, .. } => Some(summary.clone()),
                Outcome::Failed(_) => None,
            })
            .collect(),
    }
}

/// The inputs that could not be read: (path, error).
pub fn failed(part: &Partial) -> Vec<(&str, &str)> {
    part.inputs
        .iter()
        .filter_map(|i| match &i.read.outcome {
            Outcome::Failed(e) => Some((i.read.path.as_str(), e.as_str())),
            Outcome::Read { .. } => None,
        })
        .collect()
}

fn quant(d: &Distribution) -> Value {
    let mut m = serde_json::Map::new();
    for &(q, v) in &d.quantiles {
        m.insert(format!("p{}", (q * 100.0).round() as u32), json!(v));
    }
    m.insert("max".into(), json!(d.max));
    m.insert("mean".into(), json!(d.mean));
    Value::Object(m)
}

fn auc(f: &Findings) -> Value {
    let Some(t) = &f.truth else {
        return Value::Null;
    };
    if t.js_reacting.is_empty() && t.js_drifting.is_empty() {
        return Value::Null;
    }
    json!({
        "what": "how well each score separates ground-truth reacting frames (positive) from drifting frames, by the follower's mode over the future window",
        "reacting_frames": t.js_reacting.len(),
        "drifting_frames": t.js_drifting.len(),
        "js": stats::roc_auc(&t.js_reacting, &t.js_drifting),
        "w2": stats::roc_auc(&t.w2_reacting, &t.w2_drifting),
    })
}

fn influence_json(f: &Findings) -> Value {
    let Some(t) = &f.truth else {
        return Value::Null;
    };
    let Some(i) = &t.influence else {
        return Value::Null;
    };
    json!({
        "what": "the scores against the generator's counterfactual influence of the leader on the follower's next 0.6 s (schemas/groundtruth.md)",
        "frames": i.frames,
        "influence_m_s2": {"mean": i.mean, "p50": i.quantiles[0], "p90": i.quantiles[1], "p99": i.quantiles[2], "zero_fraction": i.zero_fraction},
        "spearman_js": i.spearman_js,
        "spearman_w2": i.spearman_w2,
        "top_percent": 100.0 * super::findings::TOP_INFLUENCE,
        "top_threshold_m_s2": i.top_threshold,
        "top_frames": i.top_frames,
        "top_fraction": i.top_frames as f64 / i.frames.max(1) as f64,
        "auc_top_js": i.auc_js,
        "auc_top_w2": i.auc_w2,
        "eligible_mean_influence_m_s2": t.eligible_influence,
    })
}

fn subsets_json(f: &Findings, rows: &[usize], opts: &ScanOptions) -> Vec<Value> {
    let mut out = Vec::new();
    for (k, ((sp, n), sel)) in f.specs.iter().zip(rows).zip(&f.selections).enumerate() {
        let ths: Vec<f64> = sel.iter().filter_map(|s| s.threshold).collect();
        let infl = f.truth.as_ref().map(|t| t.subset_influence[k]);
        out.push(json!({
            "file": format!("subsets/{}.parquet", sp.stem()),
            "kind": sp.kind,
            "percent": if sp.kind == Kind::Random { 2.0 * sp.pct } else { sp.pct },
            "rows": n,
            "of_eligible_frames": f.eligible_frames,
            "threshold": match (opts.per, sp.kind) {
                (_, Kind::Random) => Value::Null,
                (Per::Population, _) => json!(ths.first()),
                (Per::Pair, _) => {
                    let mut t = ths.clone();
                    t.sort_by(f64::total_cmp);
                    json!({"per_pair_min": t.first(), "per_pair_median": stats::quantile_sorted(&t, 0.5), "per_pair_max": t.last()})
                }
            },
            "mean_influence_m_s2": infl,
        }));
    }
    out
}

fn histograms_json(part: &Partial, b: &BinOptions) -> Value {
    let (js, w2) = (&part.hist.scores[0].1, &part.hist.scores[1].1);
    json!({
        "bins": b.bins,
        "scale": js.scale,
        "js_range": [js.edges[0], js.edges[js.len()]],
        "w2_range": [w2.edges[0], w2.edges[w2.len()]],
    })
}

/// The data-quality flags of every pair: the bounds, counts by severity and check, and the
/// flagged pairs with their flags.
fn quality_json(scored: &[&Scored]) -> Value {
    let mut by_kind: BTreeMap<String, usize> = BTreeMap::new();
    let (mut implausible, mut emergency) = (0usize, 0usize);
    let mut pairs = Vec::new();
    for s in scored.iter().filter(|s| !s.flags.is_empty()) {
        for fl in &s.flags {
            *by_kind.entry(fl.key()).or_default() += 1;
        }
        match s.flags.iter().map(|f| f.severity).min() {
            Some(Severity::Implausible) => implausible += 1,
            Some(Severity::Emergency) => emergency += 1,
            None => {}
        }
        pairs.push(json!({"pair_id": s.scores.pair_id, "flags": s.flags}));
    }
    json!({
        "bounds": Bounds::default(),
        "pairs_flagged": pairs.len(),
        "pairs_implausible": implausible,
        "pairs_emergency_only": emergency,
        "flags_by_severity_check_who": by_kind,
        "flagged_pairs": pairs,
    })
}

/// The summary of a scan, up to the review (stage timings and the file list come last).
pub fn summary_json(
    part: &Partial,
    f: &Findings,
    subset_rows: &[usize],
    run: &RunInfo,
    opts: &ScanOptions,
) -> Value {
    let scored: Vec<_> = part.scored().collect();
    // In the recording's tab order.
    let mut review_ids: Vec<(usize, &Why)> = f.review.iter().map(|(i, r)| (*i, r)).collect();
    review_ids.sort_unstable_by_key(|(i, r)| (r.order(), *i));
    let review_ids: Vec<Value> = review_ids
        .iter()
        .map(|(i, r)| {
            let s = scored[*i];
            let id = &s.scores.pair_id;
            json!({
                "pair_id": id,
                "entity": format!("pairs/{}", path_safe(id)),
                "tab": r.tag(),
                "reason": r.describe(),
                "mean_score": r.mean(),
                "flags": s.flags,
            })
        })
        .collect();
    let (n_pairs, n_frames) = part.counts();
    let scored_frames: usize = scored.iter().map(|s| s.scores.frame.len()).sum();
    let model = run.model;
    let lines = |l: &[(f64, f64, f64)], d: &Distribution| -> Vec<Value> {
        l.iter()
            .map(|&(p, top, bot)| json!({"percent": p, "top": top, "fraction_at_least_top": d.fraction_at_least(top), "bottom": bot}))
            .collect()
    };
    let fractions = |ths: &[f64], d: &Distribution| -> Vec<Value> {
        ths.iter()
            .map(|&t| json!({"threshold": t, "fraction": d.fraction_at_least(t)}))
            .collect()
    };
    json!({
        "cf_scan_version": env!("CARGO_PKG_VERSION"),
        "inputs": run.inputs,
        "resolved_inputs": part.inputs.iter().map(|i| i.read.path.clone()).collect::<Vec<_>>(),
        "skipped": run.skipped.iter().map(|(p, w)| json!({"path": p, "reason": w})).collect::<Vec<_>>(),
        "failed_inputs": failed(part).iter().map(|(p, e)| json!({"path": p, "error": e})).collect::<Vec<_>>(),
        "extraction": extraction(part, opts),
        "column_checks": part.inputs.iter().filter_map(|i| match &i.read.outcome {
            Outcome::Read { checks, .. } => Some(json!({"source": i.read.path, "checks": checks})),
            Outcome::Failed(_) => None,
        }).collect::<Vec<_>>(),
        "pairs": n_pairs,
        "frames": n_frames,
        "model": {
            "source": run.model_from,
            "components": model.weights.len(),
            "dim": model.spec().dim(),
            "fit": model.fit,
            "trials": run.trials.iter().map(|t| json!({"components": t.report.components, "mean_log_likelihood": t.report.mean_log_likelihood, "bic": t.report.bic, "iterations": t.report.iterations, "converged": t.report.converged, "seconds": t.seconds})).collect::<Vec<_>>(),
        },
        "scoring": {
            "js_estimator": format!("{:?}", opts.js),
            "scored_frames": scored_frames,
            "frames_per_second": scored_frames as f64 / run.score_secs.max(1e-9),
            "threads": rayon::current_num_threads(),
        },
        "intensity": {
            "js_nats": quant(&f.js),
            "w2_m_s2": quant(&f.w2),
            "spearman_js_w2": f.rho,
            "fraction_at_least": {
                "js": fractions(&JS_THRESHOLDS, &f.js),
                "w2": fractions(&W2_THRESHOLDS, &f.w2),
            },
            "population_thresholds": {
                "js": lines(&f.js_lines, &f.js),
                "w2": lines(&f.w2_lines, &f.w2),
            },
        },
        "histograms": histograms_json(part, &opts.bins),
        "sampling": {
            "per": opts.per,
            "by": opts.by.name(),
            "seed": opts.seed,
            "fractions_percent": opts.fractions,
            "eligible_frames": f.eligible_frames,
            "subsets": subsets_json(f, subset_rows, opts),
        },
        "groundtruth_auc": auc(f),
        "groundtruth_influence": influence_json(f),
        "quality": quality_json(&scored),
        "review": {
            "pairs": f.review.len(),
            "excluded_flagged": f.review_excluded,
            "entity_root": "pairs/<pair id with characters other than letters, digits, - and _ as _>",
            "pair_ids": review_ids,
        },
    })
}

/// Adds the stage timings, the file list (with sizes) and the output directory.
pub fn complete(
    summary: &mut Value,
    stages: &[(String, f64)],
    dir: &Path,
    out: &Path,
    specs: &[crate::sample::SubsetSpec],
) {
    summary["stages_seconds"] = json!(
        stages
            .iter()
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect::<serde_json::Map<_, _>>()
    );
    let size = |name: &str| {
        std::fs::metadata(dir.join(name))
            .map(|m| m.len())
            .unwrap_or(0)
    };
    let mut files = Vec::new();
    for name in super::OUTPUTS.iter().filter(|n| **n != "summary.json") {
        files.push(json!({"file": name, "bytes": size(name)}));
    }
    for sp in specs {
        let name = format!("subsets/{}.parquet", sp.stem());
        files.push(json!({"file": name, "bytes": size(&name)}));
    }
    files.push(json!({"file": "summary.json"}));
    summary["files"] = json!(files);
    summary["output_dir"] = json!(out);
}

/// The short printed summary.
pub fn summary_text(s: &Value) -> String {
    let mut t = String::new();
    inputs_text(s, &mut t);
    model_and_scores_text(s, &mut t);
    subsets_text(s, &mut t);
    tail_text(s, &mut t);
    t
}

/// Inputs, the sources with most pairs, and what the rules removed.
fn inputs_text(s: &Value, t: &mut String) {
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
}

/// The model, the scoring speed and the score distribution.
fn model_and_scores_text(s: &Value, t: &mut String) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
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
}

/// The subsets with their sizes and thresholds.
fn subsets_text(s: &Value, t: &mut String) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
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
            let infl = match x["mean_influence_m_s2"].as_f64() {
                Some(m) => format!(", mean influence {m:.3} m/s²"),
                None => String::new(),
            };
            t.push_str(&format!(
                "  {:<36} {:>8} rows{ths}{infl}\n",
                x["file"].as_str().unwrap_or(""),
                x["rows"]
            ));
        }
    }
}

/// Ground truth, stage timings and the files written.
fn tail_text(s: &Value, t: &mut String) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let a = &s["groundtruth_auc"];
    if !a.is_null() && (a["reacting_frames"] == 0 || a["drifting_frames"] == 0) {
        t.push_str(&format!(
            "ground truth: {} reacting and {} drifting frames: no ROC AUC between the modes\n",
            a["reacting_frames"], a["drifting_frames"]
        ));
    } else if !a.is_null() {
        t.push_str(&format!(
            "ground truth: ROC AUC reacting vs drifting frames: js {:.3}, w2 {:.3} ({} reacting, {} drifting frames)\n",
            f(&a["js"]),
            f(&a["w2"]),
            a["reacting_frames"],
            a["drifting_frames"]
        ));
    }
    if !s["groundtruth_influence"].is_null()
        && s["groundtruth_influence"]["influence_m_s2"]["zero_fraction"].as_f64() == Some(1.0)
    {
        let g = &s["groundtruth_influence"];
        t.push_str(&format!(
            "ground truth: the leader's influence is 0 on all {} frames (a world without interaction): nothing to rank\n",
            g["frames"]
        ));
    } else if !s["groundtruth_influence"].is_null() {
        let g = &s["groundtruth_influence"];
        t.push_str(&format!(
            "ground truth: js and w2 against the leader's influence ({} frames): Spearman {:.3}, {:.3}; ROC AUC top {}% influence vs rest {:.3}, {:.3}\n",
            g["frames"],
            f(&g["spearman_js"]),
            f(&g["spearman_w2"]),
            g["top_percent"],
            f(&g["auc_top_js"]),
            f(&g["auc_top_w2"]),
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
}
