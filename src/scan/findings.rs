//! The sample and statistics stages, on the merged partial: the training subsets (per pair or
//! over the population), the score distribution's figures, and the pairs of the review.

use std::collections::HashMap;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use crate::report::review::Why;
use crate::sample::{Kind, Per, Selection, SubsetSpec, group_seed, select};
use crate::stats;

use super::groundtruth::Mode;
use super::partial::Scored;
use super::{By, ReviewChoice, ScanOptions};

/// What the scores say, computed from the merged partial.
#[derive(Debug, Clone)]
pub struct Findings {
    /// The subsets, in output order.
    pub specs: Vec<SubsetSpec>,
    /// `selections[spec][pair]`: rows into the pair's scored frames, and the threshold.
    pub selections: Vec<Vec<Selection>>,
    /// Frames eligible for the subsets (with a next sample one period later).
    pub eligible_frames: usize,
    /// The distributions of js (nats) and w2 (m/s²) over all scored frames.
    pub js: Distribution,
    pub w2: Distribution,
    /// Spearman rank correlation of js and w2 over all frames.
    pub rho: f64,
    /// Population quantile thresholds (percent, top, bottom) of js and w2, one per fraction.
    pub js_lines: Vec<(f64, f64, f64)>,
    pub w2_lines: Vec<(f64, f64, f64)>,
    /// What the ground truth says (synthetic recordings only).
    pub truth: Option<TruthFigures>,
    /// Review pairs by pair index, with the reason.
    pub review: HashMap<usize, Why>,
    /// Pairs with data-quality flags left out of the review.
    pub review_excluded: usize,
}

/// A score's distribution over all scored frames, reduced to what the summary reports (the
/// sorted scores themselves are not kept: 8 bytes per frame and score).
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    /// (q, quantile q) for q in [`QUANTILES`].
    pub quantiles: Vec<(f64, f64)>,
    pub max: f64,
    pub mean: f64,
    /// (threshold, fraction of the frames at or above it), for the thresholds asked for.
    pub at_least: Vec<(f64, f64)>,
}

/// The quantiles a [`Distribution`] keeps.
pub const QUANTILES: [f64; 7] = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99];
/// Fixed js thresholds (nats) of the summary's `fraction_at_least`.
pub const JS_THRESHOLDS: [f64; 6] = [0.01, 0.05, 0.1, 0.2, 0.3, 0.5];
/// Fixed w2 thresholds (m/s²) of the summary's `fraction_at_least`.
pub const W2_THRESHOLDS: [f64; 6] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5];

impl Distribution {
    /// Of `sorted` (ascending); `thresholds` gets a fraction each. NaN figures for no values.
    pub fn of_sorted(sorted: &[f64], thresholds: impl IntoIterator<Item = f64>) -> Distribution {
        let n = sorted.len().max(1) as f64;
        Distribution {
            quantiles: QUANTILES
                .iter()
                .map(|&q| (q, stats::quantile_sorted(sorted, q)))
                .collect(),
            max: sorted.last().copied().unwrap_or(f64::NAN),
            mean: sorted.iter().sum::<f64>() / n,
            at_least: thresholds
                .into_iter()
                .map(|th| {
                    (
                        th,
                        (sorted.len() - sorted.partition_point(|&x| x < th)) as f64 / n,
                    )
                })
                .collect(),
        }
    }

    /// The fraction at or above `th`, if it was asked for.
    pub fn fraction_at_least(&self, th: f64) -> Option<f64> {
        self.at_least
            .iter()
            .find(|(t, _)| t.to_bits() == th.to_bits())
            .map(|&(_, f)| f)
    }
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
    let elig_rows: Vec<Vec<u32>> = eligible_rows(scored);
    let mut selections: Vec<Vec<Selection>> = Vec::with_capacity(specs.len());
    for sp in specs {
        let sel: Vec<Selection> = match opts.per {
            Per::Pair => scored
                .par_iter()
                .zip(&elig_rows)
                .map(|(s, rows)| {
                    let vals: Vec<f64> = rows.iter().map(|&k| pick(by, s, k as usize)).collect();
                    let seed = group_seed(opts.seed, &s.scores.pair_id, sp.pct);
                    let mut r = select(&vals, sp, seed);
                    r.rows.iter_mut().for_each(|j| *j = rows[*j as usize]);
                    r
                })
                .collect(),
            Per::Population => {
                // The population's frames are the pairs' eligible rows one pair after another;
                // the chosen indices come sorted, so one walk maps them back to (pair, row).
                let vals: Vec<f64> = scored
                    .iter()
                    .zip(&elig_rows)
                    .flat_map(|(s, rows)| rows.iter().map(move |&k| pick(by, s, k as usize)))
                    .collect();
                let r = select(&vals, sp, group_seed(opts.seed, "population", sp.pct));
                drop(vals);
                let mut per: Vec<Selection> = (0..scored.len())
                    .map(|_| Selection {
                        rows: Vec::new(),
                        threshold: r.threshold,
                    })
                    .collect();
                let (mut pi, mut start) = (0usize, 0usize);
                for j in r.rows {
                    let j = j as usize;
                    while j >= start + elig_rows[pi].len() {
                        start += elig_rows[pi].len();
                        pi += 1;
                    }
                    per[pi].rows.push(elig_rows[pi][j - start]);
                }
                per
            }
        };
        selections.push(sel);
    }
    selections
}

fn eligible_rows(scored: &[&Scored]) -> Vec<Vec<u32>> {
    scored
        .iter()
        .map(|s| {
            (0..s.eligible.len())
                .filter(|&k| s.eligible[k])
                .map(|k| u32::try_from(k).expect("fewer than 2^32 frames in a pair"))
                .collect()
        })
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
    scored: &[&Scored],
    specs: Vec<SubsetSpec>,
    selections: Vec<Vec<Selection>>,
    opts: &ScanOptions,
) -> Findings {
    let by = opts.by;
    let n: usize = scored.iter().map(|s| s.scores.frame.len()).sum();
    let truth = truth_figures(scored, &selections);
    let eligible_frames = scored
        .iter()
        .map(|s| s.eligible.iter().filter(|e| **e).count())
        .sum();
    // Population quantile thresholds of a sorted score: the lines in the histograms.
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
    let tops = |lines: &[(f64, f64, f64)]| lines.iter().map(|l| l.1).collect::<Vec<f64>>();
    // One score column at a time (8 bytes per frame), only js's ranks (4) kept for the
    // correlation while w2's column is out.
    let column = |get: fn(&Scored) -> &[f64]| {
        let mut v: Vec<f64> = Vec::with_capacity(n);
        for s in scored {
            v.extend_from_slice(get(s));
        }
        v
    };
    let mut all_js = column(|s| &s.scores.js);
    let rank_js = stats::doubled_ranks(&all_js);
    all_js.par_sort_unstable_by(f64::total_cmp);
    let js_lines = pop_thresholds(&all_js);
    let js = Distribution::of_sorted(&all_js, JS_THRESHOLDS.into_iter().chain(tops(&js_lines)));
    drop(all_js);
    let mut all_w2 = column(|s| &s.scores.w2);
    let rho = match (rank_js, stats::doubled_ranks(&all_w2)) {
        (Some(rx), Some(ry)) => stats::spearman_doubled(&rx, &ry),
        _ => stats::spearman(&column(|s| &s.scores.js), &all_w2),
    };
    all_w2.par_sort_unstable_by(f64::total_cmp);
    let w2_lines = pop_thresholds(&all_w2);
    let w2 = Distribution::of_sorted(&all_w2, W2_THRESHOLDS.into_iter().chain(tops(&w2_lines)));
    drop(all_w2);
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
        eligible_frames,
        js,
        w2,
        rho,
        js_lines,
        w2_lines,
        truth,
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

/// How the scores meet the ground truth of synthetic recordings.
#[derive(Debug, Clone)]
pub struct TruthFigures {
    /// js and w2 of frames whose follower reacts over the whole future window.
    pub js_reacting: Vec<f64>,
    pub w2_reacting: Vec<f64>,
    /// js and w2 of frames whose follower drifts over the whole future window.
    pub js_drifting: Vec<f64>,
    pub w2_drifting: Vec<f64>,
    /// The counterfactual influence against the scores (`None`: no frame has one).
    pub influence: Option<InfluenceFigures>,
    /// Mean influence (m/s²) of each subset's frames, in the findings' spec order (NaN: none
    /// known), and of all eligible frames.
    pub subset_influence: Vec<f64>,
    pub eligible_influence: f64,
}

/// The scores against the leader's counterfactual influence, over the frames that have one.
#[derive(Debug, Clone)]
pub struct InfluenceFigures {
    pub frames: usize,
    /// Mean and quantiles (p50, p90, p99) of the influence, m/s², and the fraction of frames
    /// where it is exactly 0 (no leader effect at all in the driver model).
    pub mean: f64,
    pub quantiles: [f64; 3],
    pub zero_fraction: f64,
    /// Spearman rank correlation of js and of w2 with the influence.
    pub spearman_js: f64,
    pub spearman_w2: f64,
    /// The top-decile threshold of the influence (m/s²), the frames at or above it (and above
    /// 0), and the ROC AUC of js and w2 for those frames against the rest (NaN: no such frames,
    /// or no others).
    pub top_threshold: f64,
    pub top_frames: usize,
    pub auc_js: f64,
    pub auc_w2: f64,
}

/// Fraction of frames counted as high influence.
pub const TOP_INFLUENCE: f64 = 0.10;

/// Spearman's correlation of `x` with `y`, whose doubled ranks are `rank_y` where they fit.
fn spearman_with(x: &[f64], rank_y: Option<&[u32]>, y: &[f64]) -> f64 {
    match (stats::doubled_ranks(x), rank_y) {
        (Some(rx), Some(ry)) if rx.len() >= 2 => stats::spearman_doubled(&rx, ry),
        _ => stats::spearman(x, y),
    }
}

fn truth_figures(scored: &[&Scored], selections: &[Vec<Selection>]) -> Option<TruthFigures> {
    if scored.iter().all(|s| s.truth.is_empty()) {
        return None;
    }
    let mut t = TruthFigures {
        js_reacting: Vec::new(),
        w2_reacting: Vec::new(),
        js_drifting: Vec::new(),
        w2_drifting: Vec::new(),
        influence: None,
        subset_influence: Vec::new(),
        eligible_influence: f64::NAN,
    };
    let (mut infl, mut js, mut w2) = (Vec::new(), Vec::new(), Vec::new());
    let (mut elig_sum, mut elig_n) = (0.0, 0usize);
    for s in scored {
        for (k, ft) in s.truth.iter().enumerate() {
            let by_mode = match ft.mode {
                Some(Mode::Reacting) => Some((&mut t.js_reacting, &mut t.w2_reacting)),
                Some(Mode::Drifting) => Some((&mut t.js_drifting, &mut t.w2_drifting)),
                _ => None,
            };
            if let Some((a, b)) = by_mode {
                a.push(s.scores.js[k]);
                b.push(s.scores.w2[k]);
            }
            if ft.influence.is_finite() {
                infl.push(ft.influence);
                js.push(s.scores.js[k]);
                w2.push(s.scores.w2[k]);
                if s.eligible[k] {
                    elig_sum += ft.influence;
                    elig_n += 1;
                }
            }
        }
    }
    t.eligible_influence = elig_sum / elig_n as f64;
    t.subset_influence = selections
        .iter()
        .map(|sel| {
            let (mut sum, mut n) = (0.0, 0usize);
            for (s, r) in scored.iter().zip(sel) {
                for &k in &r.rows {
                    if let Some(x) = s.truth.get(k as usize).map(|t| t.influence)
                        && x.is_finite()
                    {
                        sum += x;
                        n += 1;
                    }
                }
            }
            sum / n as f64
        })
        .collect();
    if !infl.is_empty() {
        let mut sorted = infl.clone();
        sorted.par_sort_unstable_by(f64::total_cmp);
        let q = |p: f64| stats::quantile_sorted(&sorted, p);
        let top_threshold = q(1.0 - TOP_INFLUENCE);
        let (mut pos_js, mut neg_js, mut pos_w2, mut neg_w2) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for ((&x, &j), &w) in infl.iter().zip(&js).zip(&w2) {
            if x >= top_threshold && x > 0.0 {
                pos_js.push(j);
                pos_w2.push(w);
            } else {
                neg_js.push(j);
                neg_w2.push(w);
            }
        }
        // The influence's ranks once for both correlations.
        let rank_infl = stats::doubled_ranks(&infl);
        t.influence = Some(InfluenceFigures {
            frames: infl.len(),
            mean: infl.iter().sum::<f64>() / infl.len() as f64,
            quantiles: [q(0.5), q(0.9), q(0.99)],
            zero_fraction: infl.iter().filter(|&&x| x == 0.0).count() as f64 / infl.len() as f64,
            spearman_js: spearman_with(&js, rank_infl.as_deref(), &infl),
            spearman_w2: spearman_with(&w2, rank_infl.as_deref(), &infl),
            top_threshold,
            top_frames: pos_js.len(),
            auc_js: stats::roc_auc(&pos_js, &neg_js),
            auc_w2: stats::roc_auc(&pos_w2, &neg_w2),
        });
    }
    Some(t)
}
