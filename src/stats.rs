//! Summary statistics of score columns: quantiles, rank correlation, ROC AUC.

/// Quantile `q` in [0, 1] of sorted values, linear interpolation between order statistics
/// (NumPy's default, type 7). NaN for no values.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The positions of `x` in ascending `total_cmp` order (equal values by position), with the
/// values in that order. The sort runs on (key, position) pairs held together, the key the bits of
/// the value mapped to an integer of the same order: sorting positions by a comparison that
/// looks the values up reads them at random, which on a whole scan's columns (16 M frames,
/// 128 MB each) spent nearly all its time in cache misses (41 s for the statistics stage
/// against 6 s at 4 M frames). On rayon's pool (the stages that call it have the cores).
fn sorted_with_positions(x: &[f64]) -> Vec<(i64, u32)> {
    use rayon::slice::ParallelSliceMut;
    debug_assert!(x.len() <= u32::MAX as usize);
    let mut pairs: Vec<(i64, u32)> = x
        .iter()
        .enumerate()
        .map(|(i, v)| (total_key(v.to_bits() as i64), i as u32))
        .collect();
    // By (key, position): the order of a stable sort, so that values that are not equal to
    // themselves (NaN, each its own run) get the same ranks on every run.
    pairs.par_sort_unstable();
    pairs
}

/// The order-preserving integer of `f64::total_cmp` (the same map: the magnitude bits of a
/// negative value flipped); its own inverse.
fn total_key(bits: i64) -> i64 {
    bits ^ ((((bits >> 63) as u64) >> 1) as i64)
}

/// Walks the runs of equal values (`==`, as f64: ±0 tie, NaNs do not) of sorted `pairs`,
/// calling `rank(first, last, position)` (0-based positions in the order) for every member.
fn for_each_tie_run(pairs: &[(i64, u32)], mut rank: impl FnMut(usize, usize, u32)) {
    let value = |k: i64| f64::from_bits(total_key(k) as u64);
    let mut i = 0;
    while i < pairs.len() {
        let mut j = i;
        let vi = value(pairs[i].0);
        while j + 1 < pairs.len() && value(pairs[j + 1].0) == vi {
            j += 1;
        }
        for p in &pairs[i..=j] {
            rank(i, j, p.1);
        }
        i = j + 1;
    }
}

/// Ranks 1..n with ties given their average rank.
pub fn average_ranks(x: &[f64]) -> Vec<f64> {
    if x.len() > u32::MAX as usize {
        // Beyond the positions `sorted_with_positions` holds.
        return average_ranks_by_positions(x);
    }
    let mut r = vec![0.0; x.len()];
    let pairs = sorted_with_positions(x);
    for_each_tie_run(&pairs, |i, j, k| r[k as usize] = (i + j) as f64 / 2.0 + 1.0);
    r
}

/// [`average_ranks`] by sorting positions by their values (stable): slow on long columns
/// (a cache miss per comparison), for columns of more than 2^32 values.
fn average_ranks_by_positions(x: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; x.len()];
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        for &k in &idx[i..=j] {
            r[k] = (i + j) as f64 / 2.0 + 1.0;
        }
        i = j + 1;
    }
    r
}

/// Twice [`average_ranks`] (an integer: tied values share the mean of their ranks, a multiple
/// of ½): 4 bytes per value rather than 8. `None` from 2^31 values on.
pub fn doubled_ranks(x: &[f64]) -> Option<Vec<u32>> {
    if x.len() >= (u32::MAX / 2) as usize {
        return None;
    }
    let pairs = sorted_with_positions(x);
    let mut r = vec![0u32; x.len()];
    for_each_tie_run(&pairs, |i, j, k| r[k as usize] = (i + j + 2) as u32);
    Some(r)
}

/// Spearman rank correlation from [`doubled_ranks`] of the two columns (the first
/// min(len) of each). NaN for fewer than 2 values or a constant column.
pub fn spearman_doubled(rx: &[u32], ry: &[u32]) -> f64 {
    let n = rx.len().min(ry.len());
    if n < 2 {
        return f64::NAN;
    }
    let m = (n as f64 + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (a, b) = (rx[i] as f64 / 2.0 - m, ry[i] as f64 / 2.0 - m);
        sxy += a * b;
        sxx += a * a;
        syy += b * b;
    }
    sxy / (sxx * syy).sqrt()
}

/// Spearman rank correlation (Pearson correlation of average ranks). NaN for fewer than 2
/// values or a constant column.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 2 {
        return f64::NAN;
    }
    // The same ranks as `average_ranks`, held as exact integers of half the size.
    if let (Some(rx), Some(ry)) = (doubled_ranks(&x[..n]), doubled_ranks(&y[..n])) {
        return spearman_doubled(&rx, &ry);
    }
    let m = (n as f64 + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    let (rx, ry) = (average_ranks(&x[..n]), average_ranks(&y[..n]));
    for i in 0..n {
        let (a, b) = (rx[i] - m, ry[i] - m);
        sxy += a * b;
        sxx += a * a;
        syy += b * b;
    }
    sxy / (sxx * syy).sqrt()
}

/// ROC AUC of `score` for telling positives from negatives: the probability that a random
/// positive scores higher than a random negative, ties counting one half (Mann–Whitney U).
/// NaN when either class is empty.
pub fn roc_auc(positive: &[f64], negative: &[f64]) -> f64 {
    let (np, nn) = (positive.len(), negative.len());
    if np == 0 || nn == 0 {
        return f64::NAN;
    }
    let all: Vec<f64> = positive.iter().chain(negative).copied().collect();
    let r = average_ranks(&all);
    let rank_sum: f64 = r[..np].iter().sum();
    let u = rank_sum - (np * (np + 1)) as f64 / 2.0;
    u / (np as f64 * nn as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&s, 0.5), 2.5);
        assert_eq!(quantile_sorted(&s, 1.0), 4.0);
        assert!((quantile_sorted(&s, 0.1) - 1.3).abs() < 1e-12);
        assert_eq!(average_ranks(&[3.0, 1.0, 3.0]), vec![2.5, 1.0, 2.5]);
        assert!((spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // With ties (scipy.stats.spearmanr: 0.9486832980505138).
        let r = spearman(&[1.0, 2.0, 2.0, 3.0], &[1.0, 3.0, 2.0, 4.0]);
        assert!((r - 0.948_683_298_050_513_8).abs() < 1e-12, "{r}");
        assert_eq!(roc_auc(&[3.0, 4.0], &[1.0, 2.0]), 1.0);
        assert_eq!(roc_auc(&[1.0], &[1.0]), 0.5);
        // scikit-learn: roc_auc_score([1,1,0,0,1], [0.9,0.4,0.35,0.8,0.1]) = 0.5
        assert!((roc_auc(&[0.9, 0.4, 0.1], &[0.35, 0.8]) - 0.5).abs() < 1e-12);
    }

    /// The ranks of the sort on (key, position) pairs are those of sorting positions by
    /// `total_cmp` (the way they were computed before, kept for columns beyond 2^32), on
    /// values with many ties, both zeros, negatives, infinities and NaN.
    #[test]
    fn ranks_match_a_sort_of_positions() {
        use rand::rngs::Xoshiro256PlusPlus;
        use rand::{RngExt, SeedableRng};
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let pool = [
            -0.0,
            0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1.5,
            2.25,
        ];
        let x: Vec<f64> = (0..20_000)
            .map(|i| match i % 4 {
                0 => pool[rng.random_range(0..pool.len())],
                1 => (rng.random::<f64>() * 20.0).floor() - 10.0,
                _ => rng.random::<f64>() * 2.0 - 1.0,
            })
            .collect();
        let want = average_ranks_by_positions(&x);
        let got = average_ranks(&x);
        assert!(got.iter().zip(&want).all(|(a, b)| a == b));
        let doubled = doubled_ranks(&x).unwrap();
        assert!(doubled.iter().zip(&want).all(|(d, w)| *d as f64 == 2.0 * w));
    }

    /// The doubled integer ranks are exactly twice the average ranks, ties and NaN included.
    #[test]
    fn doubled_ranks_are_twice_the_average_ranks() {
        let x = [3.0, 1.0, 3.0, f64::NAN, -0.0, 0.0, 2.0, 3.0, 1.0];
        let a = average_ranks(&x);
        let d = doubled_ranks(&x).unwrap();
        for (a, d) in a.iter().zip(&d) {
            assert_eq!(*a * 2.0, *d as f64);
        }
    }
}
