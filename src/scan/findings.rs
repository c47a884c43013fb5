//! The sample and statistics stages, on the merged partial: the training subsets (per pair or
//! over the population), the score distribution's figures, and the pairs of the review.

use std::collections::HashMap;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use crate::report::review::Why;
use crate::sample::{Kind, Per, Selection, SubsetSpec, group_seed, select};
use crate::stats;

use super::partial::{Labels, Partial, Scored};
use super::{By, ReviewChoice, ScanOptions};

/// What the scores say, computed from the merged partial.
#[derive(Debug, Clone)]
pub struct Findings {
    /// The subsets, in output order.
    pub specs: Vec<SubsetSpec>,
    /// `selections[spec][pair]`: rows into the pair's scored frames, and the threshold.
    pub selections: Vec<Vec<Selection>>,
    /// The sampling score of every eligible frame, sorted.
    pub eligible_sorted: Vec<f64>,
    pub sorted_js: Vec<f64>,
    pub sorted_w2: Vec<f64>,
    /// Spearman rank correlation of js and w2 over all frames.
    pub rho: f64,
    /// Population quantile thresholds (percent, top, bottom) of js and w2, one per fraction.
    pub js_lines: Vec<(f64, f64, f64)>,
    pub w2_lines: Vec<(f64, f64, f64)>,
    pub labels: Labels,
    /// Review pairs by pair index, with the reason.
    pub review: HashMap<usize, Why>,
    /// Pairs with data-quality flags left out of the review.
    pub review_excluded: usize,
}

/// The sampling score of frame `k` of `s`.
pub fn pick(by: By, s: &Scored, k: usize) -> f64 {
    match by {
        By::Js => s.scores.js[k],
        By::W2 => s.scores.w2[k],
    }
}

/// The subsets of every spec: `[spec][pair]`.
pub fn sample(scored: &[&Scored], specs: &[SubsetSpec], opts: &ScanOptions) -> Vec<Vec<Selection>> {
    let by = opts.by;
    // Eligible rows of every pair, as indices into its scored frames.
    let elig_rows: Vec<Vec<usize>> = eligible_rows(scored);
    let mut selections: Vec<Vec<Selection>> = Vec::with_capacity(specs.len());
    for sp in specs {
        let sel: Vec<Selection> = match opts.per {
            Per::Pair => scored
                .par_iter()
                .zip(&elig_rows)
                .map(|(s, rows)| {
                    let vals: Vec<f64> = rows.iter().map(|&k| pick(by, s, k)).collect();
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
                        vals.push(pick(by, s, k));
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
    selections
}

fn eligible_rows(scored: &[&Scored]) -> Vec<Vec<usize>> {
    scored
        .iter()
        .map(|s| (0..s.eligible.len()).filter(|&k| s.eligible[k]).collect())
        .collect()
}

/// The subsets of `opts.fractions` × every kind, in output order.
pub fn subset_specs(fractions: &[f64]) -> Vec<SubsetSpec> {
    fractions
        .iter()
        .flat_map(|&pct| Kind::ALL.map(|kind| SubsetSpec { kind, pct }))
        .collect()
}

/// Everything but the subsets: distributions, correlation, thresholds, review pairs.
pub fn statistics(
    part: &Partial,
    scored: &[&Scored],
    specs: Vec<SubsetSpec>,
    selections: Vec<Vec<Selection>>,
    opts: &ScanOptions,
) -> Findings {
    let by = opts.by;
    let n: usize = scored.iter().map(|s| s.scores.frame.len()).sum();
    let mut all_js: Vec<f64> = Vec::with_capacity(n);
    let mut all_w2: Vec<f64> = Vec::with_capacity(n);
    for s in scored {
        all_js.extend_from_slice(&s.scores.js);
        all_w2.extend_from_slice(&s.scores.w2);
    }
    let rho = stats::spearman(&all_js, &all_w2);
    let elig_rows = eligible_rows(scored);
    let mut eligible_sorted: Vec<f64> = scored
        .iter()
        .zip(&elig_rows)
        .flat_map(|(s, rows)| rows.iter().map(move |&k| pick(by, s, k)))
        .collect();
    eligible_sorted.sort_by(f64::total_cmp);
    let mut sorted_js = all_js;
    sorted_js.sort_by(f64::total_cmp);
    let mut sorted_w2 = all_w2;
    sorted_w2.sort_by(f64::total_cmp);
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
    let (review, review_excluded) = choose_review(
        scored,
        opts.review,
        opts.review_exclude_flagged,
        opts.seed,
        by,
    );
    Findings {
        specs,
        selections,
        eligible_sorted,
        sorted_js,
        sorted_w2,
        rho,
        js_lines,
        w2_lines,
        labels: part.labels(),
        review,
        review_excluded,
    }
}

/// Review pairs by pair index, with the reason; and how many pairs were left out for their
/// flags. Pairs are ranked by their mean sampling score (the first of equals in pair order).
fn choose_review(
    scored: &[&Scored],
    choice: ReviewChoice,
    exclude_flagged: bool,
    seed: u64,
    by: By,
) -> (HashMap<usize, Why>, usize) {
    let mut out = HashMap::new();
    let with_scores: Vec<usize> = (0..scored.len())
        .filter(|&i| !scored[i].scores.frame.is_empty())
        .collect();
    let candidates: Vec<usize> = with_scores
        .iter()
        .copied()
        .filter(|&i| !exclude_flagged || scored[i].flags.is_empty())
        .collect();
    let excluded = with_scores.len() - candidates.len();
    let mean = |i: usize| {
        let s = scored[i];
        let k = s.scores.frame.len();
        (0..k).map(|j| pick(by, s, j)).sum::<f64>() / k as f64
    };
    let mut ranked: Vec<(f64, usize)> = candidates.iter().map(|&i| (mean(i), i)).collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    match choice {
        ReviewChoice::All => {
            for (r, &(mean, i)) in ranked.iter().enumerate() {
                out.insert(i, Why::All { rank: r + 1, mean });
            }
        }
        ReviewChoice::TopAndRandom(n) => {
            for (r, &(mean, i)) in ranked.iter().take(n).enumerate() {
                out.insert(i, Why::MostInteractive { rank: r + 1, mean });
            }
            let mut rest: Vec<(usize, f64)> = ranked.iter().skip(n).map(|&(m, i)| (i, m)).collect();
            rest.sort_by_key(|&(i, _)| i);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5EED_0F2E_71E3);
            let k = n.min(rest.len());
            for j in 0..k {
                let r = rng.random_range(j..rest.len());
                rest.swap(j, r);
            }
            let mut chosen = rest[..k].to_vec();
            chosen.sort_unstable_by_key(|&(i, _)| i);
            for (r, (i, mean)) in chosen.into_iter().enumerate() {
                out.insert(i, Why::Random { rank: r + 1, mean });
            }
        }
    }
    (out, excluded)
}
