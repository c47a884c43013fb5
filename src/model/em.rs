//! Gaussian mixture with full covariances fitted by EM, k-means++ initialisation with restarts,
//! a covariance floor (`reg_covar`, as scikit-learn's) and standardisation inside EM.
//!
//! Written here rather than taken from linfa-clustering: the fit must be deterministic for a seed
//! whatever the thread count (sufficient statistics are summed per fixed block, in block order:
//! `estep`), and it works in standardised space and returns the model in physical units, which that crate
//! does not do.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::Gmm;
use super::estep::{Blocks, Stats, e_step, nearest, prepare};
use crate::error::ModelError;
use crate::{Error, Result};

/// EM options.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Number of components K.
    pub components: usize,
    /// Independent k-means++ + EM runs; the best log-likelihood is kept.
    pub n_init: usize,
    /// EM iteration limit per run.
    pub max_iter: usize,
    /// Convergence: change of mean log-likelihood per window below this (nats).
    pub tol: f64,
    /// Added to the diagonal of every covariance in physical units (as scikit-learn's
    /// `reg_covar`: m², (m/s)², (m/s²)²).
    pub reg_covar: f64,
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            components: 6,
            n_init: 3,
            max_iter: 300,
            tol: 1e-4,
            reg_covar: 1e-6,
            seed: 0,
        }
    }
}

/// How a fit went.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FitReport {
    pub windows: usize,
    pub components: usize,
    /// Mean log-likelihood per window of the returned model, physical units (nats).
    pub mean_log_likelihood: f64,
    /// Bayesian information criterion, physical units.
    pub bic: f64,
    /// EM iterations of the kept run.
    pub iterations: usize,
    pub converged: bool,
    /// Mean log-likelihood of each run (standardised units).
    pub runs: Vec<f64>,
}

fn m_step(st: &Stats, d: usize, n: usize, reg: &[f64]) -> Gmm {
    let k = st.nk.len();
    let mut g = Gmm {
        dim: d,
        weights: Vec::with_capacity(k),
        means: Vec::with_capacity(k),
        covs: Vec::with_capacity(k),
    };
    for c in 0..k {
        let nk = st.nk[c] + 10.0 * f64::EPSILON;
        g.weights.push(nk / n as f64);
        let mu: Vec<f64> = st.sx[c * d..(c + 1) * d].iter().map(|s| s / nk).collect();
        let mut cov = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..=i {
                let v = st.sxx[c * d * d + i * d + j] / nk - mu[i] * mu[j];
                cov[i * d + j] = v;
                cov[j * d + i] = v;
            }
            cov[i * d + i] += reg[i];
        }
        g.means.push(mu);
        g.covs.push(cov);
    }
    let s: f64 = g.weights.iter().sum();
    for w in &mut g.weights {
        *w /= s;
    }
    g
}

/// k-means++ seeding followed by Lloyd iterations; returns a first mixture. Distances weigh
/// dimension i by `metric[i]` (1: standardised units; sd²: physical units, as scikit-learn's
/// k-means initialisation sees the data).
fn kmeans_init(
    x: &[f64],
    blocks: &Blocks,
    k: usize,
    reg: &[f64],
    metric: &[f64],
    rng: &mut Xoshiro256PlusPlus,
) -> Gmm {
    let d = blocks.dim();
    let n = x.len() / d;
    let row = |i: usize| &x[i * d..(i + 1) * d];
    let dist2 = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .zip(metric)
            .map(|((p, q), w)| w * (p - q) * (p - q))
            .sum::<f64>()
    };
    let mut centers: Vec<Vec<f64>> = vec![row(rng.random_range(0..n)).to_vec()];
    let mut best: Vec<f64> = (0..n).map(|i| dist2(row(i), &centers[0])).collect();
    while centers.len() < k {
        let total: f64 = best.iter().sum();
        let mut u = rng.random::<f64>() * total;
        let mut pick = n - 1;
        for (i, b) in best.iter().enumerate() {
            if u < *b {
                pick = i;
                break;
            }
            u -= b;
        }
        centers.push(row(pick).to_vec());
        let c = centers.last().expect("pushed");
        for (i, b) in best.iter_mut().enumerate() {
            *b = b.min(dist2(row(i), c));
        }
    }
    let mut labels = vec![0usize; n];
    for _ in 0..30 {
        let new = nearest(blocks, &centers, metric);
        let changed = new != labels;
        labels = new;
        let mut sums = vec![vec![0.0; d]; k];
        let mut counts = vec![0usize; k];
        for i in 0..n {
            counts[labels[i]] += 1;
            for (s, v) in sums[labels[i]].iter_mut().zip(row(i)) {
                *s += v;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                centers[c] = sums[c].iter().map(|s| s / counts[c] as f64).collect();
            }
        }
        if !changed {
            break;
        }
    }
    // Hard responsibilities -> first parameters.
    let mut st = Stats::zero(k, d);
    for i in 0..n {
        let c = labels[i];
        let r = row(i);
        st.nk[c] += 1.0;
        for a in 0..d {
            st.sx[c * d + a] += r[a];
            for b in 0..=a {
                st.sxx[c * d * d + a * d + b] += r[a] * r[b];
            }
        }
    }
    let mut g = m_step(&st, d, n, reg);
    // An empty cluster gets the data's own spread around its centre.
    for c in 0..k {
        if st.nk[c] < 2.0 {
            g.means[c] = centers[c].clone();
            g.covs[c] = (0..d * d)
                .map(|i| {
                    if i % (d + 1) == 0 {
                        1.0 + reg[i / d]
                    } else {
                        0.0
                    }
                })
                .collect();
        }
    }
    g
}

/// Fits a K-component mixture to `data` (row-major, `d` columns, physical units).
pub fn fit(data: &[f64], d: usize, opts: &FitOptions) -> Result<(Gmm, FitReport)> {
    let n = data.len() / d;
    let k = opts.components;
    if k == 0 {
        return Err(Error::setting("components", "must be at least 1"));
    }
    if n < k * (d + 1) {
        return Err(ModelError::TooFewWindows {
            windows: n,
            components: k,
            dim: d,
            needed: k * (d + 1),
        }
        .into());
    }
    // Standardise.
    let mut mean = vec![0.0; d];
    for r in data.chunks_exact(d) {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let mut sd = vec![0.0; d];
    for r in data.chunks_exact(d) {
        for i in 0..d {
            sd[i] += (r[i] - mean[i]).powi(2);
        }
    }
    for (i, s) in sd.iter_mut().enumerate() {
        *s = (*s / n as f64).sqrt();
        if s.is_nan() || *s <= 1e-12 {
            return Err(ModelError::ConstantDimension { dim: i }.into());
        }
    }
    let z: Vec<f64> = data
        .chunks_exact(d)
        .flat_map(|r| (0..d).map(|i| (r[i] - mean[i]) / sd[i]).collect::<Vec<_>>())
        .collect();

    let blocks = Blocks::new(&z, d);
    // The physical-units floor, seen in standardised units.
    let reg_z: Vec<f64> = sd.iter().map(|s| opts.reg_covar / (s * s)).collect();
    let mut best: Option<(Gmm, f64, usize, bool)> = None;
    let mut runs = Vec::new();
    for run in 0..opts.n_init.max(1) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(
            opts.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (run as u64 + 1),
        );
        // Run 0 clusters in physical units (as scikit-learn does), the others in standardised
        // units: the two find different optima and the better one is kept.
        let ones = vec![1.0; d];
        let sd2: Vec<f64> = sd.iter().map(|s| s * s).collect();
        let metric = if run == 0 { &sd2 } else { &ones };
        let mut g = kmeans_init(&z, &blocks, k, &reg_z, metric, &mut rng);
        let mut prev = f64::NEG_INFINITY;
        let mut converged = false;
        let mut iters = 0;
        let mut ll = f64::NEG_INFINITY;
        for it in 0..opts.max_iter {
            let Some(comps) = prepare(&g) else {
                return Err(ModelError::LostPositiveDefiniteness {
                    reg_covar: opts.reg_covar,
                }
                .into());
            };
            let st = e_step(&blocks, &comps, true);
            ll = st.ll / n as f64;
            iters = it + 1;
            if (ll - prev).abs() < opts.tol {
                converged = true;
                break;
            }
            prev = ll;
            g = m_step(&st, d, n, &reg_z);
        }
        runs.push(ll);
        if best.as_ref().is_none_or(|b| ll > b.1) {
            best = Some((g, ll, iters, converged));
        }
    }
    let (gz, ll_z, iterations, converged) = best.expect("at least one run");
    // Back to physical units: x = mean + sd * z.
    let log_jac: f64 = sd.iter().map(|s| s.ln()).sum();
    let phys = Gmm {
        dim: d,
        weights: gz.weights.clone(),
        means: gz
            .means
            .iter()
            .map(|m| (0..d).map(|i| mean[i] + sd[i] * m[i]).collect())
            .collect(),
        covs: gz
            .covs
            .iter()
            .map(|c| {
                (0..d * d)
                    .map(|ij| c[ij] * sd[ij / d] * sd[ij % d])
                    .collect()
            })
            .collect(),
    };
    let mean_ll = ll_z - log_jac;
    let params = (k - 1) + k * d + k * d * (d + 1) / 2;
    let bic = -2.0 * mean_ll * n as f64 + params as f64 * (n as f64).ln();
    Ok((
        phys,
        FitReport {
            windows: n,
            components: k,
            mean_log_likelihood: mean_ll,
            bic,
            iterations,
            converged,
            runs,
        },
    ))
}

/// Mean log-likelihood per row of `data` under `g` (physical units).
pub fn mean_log_likelihood(g: &Gmm, data: &[f64]) -> Result<f64> {
    let comps = prepare(g).ok_or_else(|| ModelError::NotPositiveDefinite {
        what: "a covariance of the model".into(),
    })?;
    let blocks = Blocks::new(data, g.dim);
    let st = e_step(&blocks, &comps, false);
    Ok(st.ll / blocks.rows() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::StandardNormal;

    #[test]
    fn the_fit_does_not_depend_on_the_thread_count() {
        // Several blocks of windows (estep::BLOCK rows each), three components in 5-D.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let mut data = Vec::new();
        for i in 0..3000 {
            let m = [0.0, 4.0, -3.0][i % 3];
            for j in 0..5 {
                let e: f64 = rng.sample(StandardNormal);
                data.push(m * (j as f64 - 2.0) + (1.0 + 0.3 * j as f64) * e);
            }
        }
        let opts = FitOptions {
            components: 3,
            n_init: 2,
            ..Default::default()
        };
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| fit(&data, 5, &opts).unwrap())
        };
        let ((a, ra), (b, rb)) = (on(1), on(2));
        assert_eq!(ra, rb);
        let bits = |g: &Gmm| -> Vec<u64> {
            g.weights
                .iter()
                .chain(g.means.iter().flatten())
                .chain(g.covs.iter().flatten())
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
    }

    #[test]
    fn recovers_two_separated_gaussians() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut data = Vec::new();
        for i in 0..4000 {
            let (m, s) = if i % 4 == 0 { (10.0, 0.5) } else { (-2.0, 2.0) };
            let a: f64 = rng.sample(StandardNormal);
            let b: f64 = rng.sample(StandardNormal);
            data.extend_from_slice(&[m + s * a, 3.0 + 0.1 * b + 0.5 * s * a]);
        }
        let (g, rep) = fit(
            &data,
            2,
            &FitOptions {
                components: 2,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rep.converged);
        let (small, big) = if g.weights[0] < g.weights[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        assert!((g.weights[small] - 0.25).abs() < 0.02, "{:?}", g.weights);
        assert!((g.means[small][0] - 10.0).abs() < 0.05);
        assert!((g.means[big][0] + 2.0).abs() < 0.15);
        assert!((g.covs[big][0] - 4.0).abs() < 0.3, "{:?}", g.covs[big]);
        // The reported likelihood is the model's own, in physical units.
        let ll = mean_log_likelihood(&g, &data).unwrap();
        assert!(
            (ll - rep.mean_log_likelihood).abs() < 1e-3,
            "{ll} vs {}",
            rep.mean_log_likelihood
        );
    }
}
