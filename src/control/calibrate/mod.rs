//! Bayesian IDM calibration with NUTS (nuts-rs): the authors' i.i.d. model (method.md §2).
//!
//! Parameters `[v0, s0, T, a_max, b] = SCALE · θ` with `log θ_i ~ Normal(μ_i, σ_i)` (default
//! μ = 0, σ = 1: prior medians 33 m/s, 2 m, 1.6 s, 1.5 m/s², 1.67 m/s²), acceleration noise
//! `log σ_a ~ Normal(ln 0.3, 1)` (median 0.3 m/s²; the notebooks' Exponential(1e4) on a
//! different scale is not reproduced), and per sampled row
//! `v_next ~ Normal(v + a_IDM(v, dv, gap)·dt, (σ_a·dt)²)`. Rows need not be contiguous. The
//! sampler works on `z = (log θ, log σ_a)` with the analytic gradient of the IDM.

use std::collections::HashMap;

use nuts_rs::{Chain, CpuLogpFunc, CpuMath, DiagNutsSettings, HasDims, LogpError, Settings};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use super::idm::Idm;
use crate::error::ControlError;
use crate::{Error, Result};

/// One calibration sample: the state at t and the follower speed one step later.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Follower speed, m/s.
    pub v: f64,
    /// Closing speed v − v_lead, m/s.
    pub dv: f64,
    /// Net gap, m.
    pub gap: f64,
    /// Follower speed `dt` later, m/s.
    pub v_next: f64,
}

/// Prior of the calibration (written into the policy file).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Prior {
    /// Scale of the parameters: `[v0, s0, T, a_max, b] = scale · θ`.
    pub scale: [f64; 5],
    /// Mean and sd of `log θ`.
    pub log_theta_mean: [f64; 5],
    pub log_theta_sd: [f64; 5],
    /// Mean and sd of `log σ_a` (σ_a in m/s²).
    pub log_sigma_mean: f64,
    pub log_sigma_sd: f64,
}

impl Default for Prior {
    fn default() -> Self {
        Prior {
            scale: Idm::SCALE,
            log_theta_mean: [0.0; 5],
            log_theta_sd: [1.0; 5],
            log_sigma_mean: 0.3f64.ln(),
            log_sigma_sd: 1.0,
        }
    }
}

/// Sampler settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NutsOptions {
    pub chains: usize,
    pub tune: u64,
    pub draws: u64,
    pub seed: u64,
    pub target_accept: f64,
    /// Time step between a row and its next speed, s.
    pub dt: f64,
}

impl Default for NutsOptions {
    fn default() -> Self {
        NutsOptions {
            chains: 4,
            tune: 1000,
            draws: 1000,
            seed: 0,
            target_accept: 0.9,
            dt: 0.2,
        }
    }
}

#[derive(Debug, thiserror::Error)]
enum DensityError {
    #[error("the log density is not finite here")]
    NonFinite,
}

impl LogpError for DensityError {
    fn is_recoverable(&self) -> bool {
        true
    }
}

#[derive(Debug, Clone)]
struct Posterior {
    rows: std::sync::Arc<Vec<Row>>,
    prior: Prior,
    dt: f64,
}

impl HasDims for Posterior {
    fn dim_sizes(&self) -> HashMap<String, u64> {
        [("unconstrained_parameter".to_string(), 6u64)]
            .into_iter()
            .collect()
    }
}

impl Posterior {
    /// Log density and gradient in z = (log θ, log σ_a).
    fn eval(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let p = &self.prior;
        let mut phys = [0.0; 5];
        for i in 0..5 {
            phys[i] = p.scale[i] * z[i].exp();
        }
        let m = Idm::new(phys);
        let sigma = z[5].exp();
        let inv_s2 = 1.0 / (sigma * sigma);
        let mut g_phys = [0.0; 5];
        let mut ss = 0.0;
        for r in self.rows.iter() {
            let (a, g) = m.accel_grad(r.v, r.dv, r.gap);
            let res = (r.v_next - r.v) / self.dt - a;
            ss += res * res;
            for i in 0..5 {
                g_phys[i] += res * inv_s2 * g[i];
            }
        }
        let n = self.rows.len() as f64;
        let mut lp = -n * z[5] - 0.5 * ss * inv_s2;
        for i in 0..5 {
            let d = (z[i] - p.log_theta_mean[i]) / p.log_theta_sd[i];
            lp -= 0.5 * d * d;
            grad[i] = g_phys[i] * phys[i] - d / p.log_theta_sd[i];
        }
        let d = (z[5] - p.log_sigma_mean) / p.log_sigma_sd;
        lp -= 0.5 * d * d;
        grad[5] = -n + ss * inv_s2 - d / p.log_sigma_sd;
        lp
    }
}

impl CpuLogpFunc for Posterior {
    type LogpError = DensityError;
    type ExpandedVector = Vec<f64>;
    type FlowParameters = ();

    fn dim(&self) -> usize {
        6
    }

    fn logp(
        &mut self,
        position: &[f64],
        grad: &mut [f64],
    ) -> std::result::Result<f64, DensityError> {
        let lp = self.eval(position, grad);
        if lp.is_finite() && grad.iter().all(|g| g.is_finite()) {
            Ok(lp)
        } else {
            Err(DensityError::NonFinite)
        }
    }

    fn expand_vector<R: rand::Rng + ?Sized>(
        &mut self,
        _rng: &mut R,
        position: &[f64],
    ) -> std::result::Result<Vec<f64>, nuts_rs::CpuMathError> {
        Ok(position.to_vec())
    }
}

/// Names of the sampled quantities, in draw order.
pub const NAMES: [&str; 6] = ["v0", "s0", "T", "a_max", "b", "sigma"];

/// Diagnostics of one quantity over all chains.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Diagnostic {
    pub mean: f64,
    pub sd: f64,
    pub q05: f64,
    pub q50: f64,
    pub q95: f64,
    /// Rank-normalised split R-hat (Vehtari et al. 2021).
    pub rhat: f64,
    /// Bulk effective sample size.
    pub ess_bulk: f64,
}

/// A calibrated policy: posterior draws in physical units and diagnostics.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Calibration {
    /// Per quantity (NAMES), draws of all chains concatenated (chain-major).
    pub draws: Vec<Vec<f64>>,
    pub diagnostics: Vec<Diagnostic>,
    pub divergences: u64,
    /// Final step size of each chain.
    pub step_size: Vec<f64>,
    pub seconds: f64,
}

/// Samples the posterior of `rows` under `prior`.
pub fn calibrate(rows: &[Row], prior: &Prior, o: &NutsOptions) -> Result<Calibration> {
    if rows.is_empty() {
        return Err(ControlError::NoRows.into());
    }
    if rows.iter().any(|r| {
        !(r.v.is_finite() && r.dv.is_finite() && r.gap.is_finite() && r.v_next.is_finite())
    }) {
        return Err(ControlError::NonFiniteRows.into());
    }
    let t0 = std::time::Instant::now();
    let post = Posterior {
        rows: std::sync::Arc::new(rows.to_vec()),
        prior: prior.clone(),
        dt: o.dt,
    };
    let chains: Vec<Result<ChainOut>> = {
        use rayon::prelude::*;
        (0..o.chains.max(1))
            .into_par_iter()
            .map(|c| run_chain(post.clone(), o, c as u64))
            .collect()
    };
    let mut per_chain = Vec::new();
    let (mut div, mut steps) = (0, Vec::new());
    for c in chains {
        let (d, dv, st) = c?;
        per_chain.push(d);
        div += dv;
        steps.push(st);
    }
    // per_chain[c][draw] = z (6); to physical units per quantity.
    let mut draws = vec![Vec::new(); 6];
    let mut by_chain: Vec<Vec<Vec<f64>>> = vec![Vec::new(); 6];
    for chain in &per_chain {
        for q in 0..6 {
            let vals: Vec<f64> = chain
                .iter()
                .map(|z| {
                    if q < 5 {
                        prior.scale[q] * z[q].exp()
                    } else {
                        z[5].exp()
                    }
                })
                .collect();
            draws[q].extend_from_slice(&vals);
            by_chain[q].push(vals);
        }
    }
    let diagnostics = by_chain
        .iter()
        .zip(&draws)
        .map(|(c, all)| diagnose(c, all))
        .collect();
    Ok(Calibration {
        draws,
        diagnostics,
        divergences: div,
        step_size: steps,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Kept draws (z), divergences and the final step size of one chain.
type ChainOut = (Vec<Vec<f64>>, u64, f64);

fn run_chain(post: Posterior, o: &NutsOptions, chain: u64) -> Result<ChainOut> {
    let mut settings = DiagNutsSettings {
        num_tune: o.tune,
        num_draws: o.draws,
        ..Default::default()
    };
    settings.adapt_options.step_size_settings.target_accept = o.target_accept;
    let mut rng =
        Xoshiro256PlusPlus::seed_from_u64(o.seed.wrapping_mul(0x9E37_79B9).wrapping_add(chain));
    let math = CpuMath::new(post);
    fn err<E: std::fmt::Display>(chain: u64) -> impl Fn(E) -> Error {
        move |e| {
            ControlError::Sampler {
                chain,
                msg: e.to_string(),
            }
            .into()
        }
    }
    let mut sampler = settings
        .new_chain(chain, math, &mut rng)
        .map_err(err(chain))?;
    // Start near the prior medians, jittered per chain.
    let jitter = |k: u64| ((chain * 7 + k) as f64 * 0.618_034).fract() - 0.5;
    let start: Vec<f64> = (0..6).map(|k| 0.2 * jitter(k as u64)).collect();
    sampler.set_position(&start).map_err(err(chain))?;
    let mut out = Vec::with_capacity(o.draws as usize);
    let mut div = 0;
    let mut step = f64::NAN;
    for _ in 0..(o.tune + o.draws) {
        let (draw, info) = sampler.draw().map_err(err(chain))?;
        if !info.tuning {
            out.push(draw.to_vec());
            div += u64::from(info.diverging);
            step = info.step_size;
        }
    }
    Ok((out, div, step))
}

/// Inverse standard normal CDF (Acklam's rational approximation, relative error < 1.2e-9; a
/// dozen lines, so not worth a statistics crate).
fn norm_ppf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let pl = 0.02425;
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -norm_ppf(1.0 - p)
    }
}

/// Split chains into halves.
fn split(chains: &[Vec<f64>]) -> Vec<Vec<f64>> {
    chains
        .iter()
        .flat_map(|c| {
            let h = c.len() / 2;
            [c[..h].to_vec(), c[c.len() - h..].to_vec()]
        })
        .collect()
}

/// Classic R-hat of equal-length chains.
fn rhat_of(chains: &[Vec<f64>]) -> f64 {
    let m = chains.len() as f64;
    let n = chains[0].len() as f64;
    let means: Vec<f64> = chains.iter().map(|c| c.iter().sum::<f64>() / n).collect();
    let grand = means.iter().sum::<f64>() / m;
    let b = n / (m - 1.0) * means.iter().map(|x| (x - grand).powi(2)).sum::<f64>();
    let w = chains
        .iter()
        .zip(&means)
        .map(|(c, mu)| c.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0))
        .sum::<f64>()
        / m;
    (((n - 1.0) / n * w + b / n) / w).sqrt()
}

/// ESS of equal-length chains (Geyer's initial monotone sequence, as Stan / ArviZ).
fn ess_of(chains: &[Vec<f64>]) -> f64 {
    let m = chains.len();
    let n = chains[0].len();
    let means: Vec<f64> = chains
        .iter()
        .map(|c| c.iter().sum::<f64>() / n as f64)
        .collect();
    let acov = |c: &Vec<f64>, mu: f64, lag: usize| {
        (0..n - lag)
            .map(|i| (c[i] - mu) * (c[i + lag] - mu))
            .sum::<f64>()
            / n as f64
    };
    let w = chains
        .iter()
        .zip(&means)
        .map(|(c, &mu)| acov(c, mu, 0) * n as f64 / (n as f64 - 1.0))
        .sum::<f64>()
        / m as f64;
    let grand = means.iter().sum::<f64>() / m as f64;
    let b_over_n = if m > 1 {
        means.iter().map(|x| (x - grand).powi(2)).sum::<f64>() / (m as f64 - 1.0)
    } else {
        0.0
    };
    let var_plus = w * (n as f64 - 1.0) / n as f64 + b_over_n;
    if var_plus.is_nan() || var_plus <= 0.0 {
        return f64::NAN;
    }
    let rho = |lag: usize| {
        let mean_acov = chains
            .iter()
            .zip(&means)
            .map(|(c, &mu)| acov(c, mu, lag))
            .sum::<f64>()
            / m as f64;
        1.0 - (w - mean_acov) / var_plus
    };
    let mut tau = -1.0;
    let mut prev_pair = f64::INFINITY;
    let mut t = 0;
    while t + 1 < n {
        let pair = rho(t) + rho(t + 1);
        if pair < 0.0 {
            break;
        }
        let pair = pair.min(prev_pair);
        tau += 2.0 * pair;
        prev_pair = pair;
        t += 2;
    }
    (m * n) as f64 / tau.max(1.0 / (m * n) as f64)
}

fn diagnose(chains: &[Vec<f64>], all: &[f64]) -> Diagnostic {
    let mut sorted = all.to_vec();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| crate::stats::quantile_sorted(&sorted, p);
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let sd = (all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    // Rank-normalise the pooled draws, then split.
    let ranks = crate::stats::average_ranks(all);
    let s = all.len() as f64;
    let z: Vec<f64> = ranks
        .iter()
        .map(|r| norm_ppf((r - 0.375) / (s + 0.25)))
        .collect();
    let len = chains[0].len();
    let zc: Vec<Vec<f64>> = z.chunks(len).map(|c| c.to_vec()).collect();
    let sp = split(&zc);
    let ok = sp.len() >= 2 && sp[0].len() >= 4;
    Diagnostic {
        mean,
        sd,
        q05: q(0.05),
        q50: q(0.5),
        q95: q(0.95),
        rhat: if ok { rhat_of(&sp) } else { f64::NAN },
        ess_bulk: if ok { ess_of(&sp) } else { f64::NAN },
    }
}

/// Rows simulated from a known IDM plus Gaussian acceleration noise of sd `sigma` (m/s²), over
/// realistic states: speeds 3–30 m/s, gaps 0.5–1.8 × the equilibrium gap, closing speeds
/// Normal(0, 1.5 m/s); `dt` = 0.2 s. For recovery tests and benchmarks.
pub fn simulate_rows(truth: &Idm, sigma: f64, n: usize, seed: u64) -> Vec<Row> {
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma).expect("sigma >= 0");
    let dvs = Normal::new(0.0, 1.5).expect("valid");
    (0..n)
        .map(|_| {
            let v: f64 = rng.random_range(3.0..30.0);
            let gap = truth.equilibrium_gap(v) * rng.random_range(0.5..1.8);
            let dv = dvs.sample(&mut rng);
            let a = truth.accel(v, dv, gap) + noise.sample(&mut rng);
            Row {
                v,
                dv,
                gap,
                v_next: v + a * 0.2,
            }
        })
        .collect()
}

/// How the rows of a subset were chosen, as far as the file shows it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sampling {
    /// The sampling score (`js` or `w2`) the thresholds are on, recognised from the rows: in
    /// an interactive subset each group's threshold is its smallest chosen score, in a
    /// non-interactive one its largest. `None` if neither score matches.
    pub score: Option<String>,
    /// Median of the per-group thresholds of the rows used (one group per pair, or the
    /// population), in the unit of the score.
    pub threshold: f64,
    /// Distinct thresholds (groups) the median is over.
    pub groups: usize,
}

/// Calibration rows of a subset dataset and, when its rows carry thresholds, how it was sampled.
#[derive(Debug, Clone)]
pub struct Subset {
    pub rows: Vec<Row>,
    pub sampling: Option<Sampling>,
    /// The time from a row to its next speed, s (column `dt_s`); `None` for a subset without
    /// the column (written by other tools, or before cf-scan recorded it).
    pub dt_s: Option<f64>,
}

impl Subset {
    /// The time step to calibrate with: the subset's own, which `given` (`--dt`, s) must equal
    /// when both are there; `given` for a subset that does not record it.
    pub fn time_step(&self, path: &std::path::Path, given: Option<f64>) -> Result<f64> {
        match (self.dt_s, given) {
            (Some(d), Some(g)) if (d - g).abs() > 1e-9 * d.abs().max(1.0) => Err(Error::input(
                path,
                format!(
                    "the subset's rows are {d} s apart (column dt_s), --dt says {g} s: drop --dt \
                     or give the subset's"
                ),
            )),
            (Some(d), _) => Ok(d),
            (None, Some(g)) => Ok(g),
            (None, None) => Err(Error::input(
                path,
                "no dt_s column (the time from a row to v_foll_next): give it with --dt SECONDS",
            )),
        }
    }
}

/// Reads calibration rows from a subset dataset (`schemas/subsets.md`): `v_foll`, `dv`, `gap`,
/// `v_foll_next`, optionally only the rows of `pair`; `js`, `w2` and `threshold`, when present,
/// give [`Sampling`].
pub fn read_subset(path: &std::path::Path, pair: Option<&str>) -> Result<Subset> {
    use arrow::array::{Array, Float64Array};
    let mut rows = Vec::new();
    // Per group (threshold bits): (threshold, min js, max js, min w2, max w2).
    let mut groups: std::collections::BTreeMap<u64, [f64; 5]> = Default::default();
    // Rows of the batches before this one, so that errors give the row in the file.
    let mut before = 0;
    let mut dt_s = None;
    for b in crate::io::read_batches(path)? {
        let c = crate::io::Columns::new(&b, path, "subset", before);
        let (v, dv, gap, vn) = (
            c.f64("v_foll")?,
            c.f64("dv")?,
            c.f64("gap")?,
            c.f64("v_foll_next")?,
        );
        let (js, w2, th) = (c.f64_opt("js")?, c.f64_opt("w2")?, c.f64_opt("threshold")?);
        let (js, w2, th) = (js.as_ref(), w2.as_ref(), th.as_ref());
        let ids = c.utf8_opt("pair_id")?;
        let ids = ids.as_ref();
        if let Some(d) = c.f64_opt("dt_s")? {
            for (i, x) in d.iter().enumerate() {
                let ok = x.filter(|x| x.is_finite() && *x > 0.0);
                match (ok, dt_s) {
                    (None, _) => {
                        return Err(Error::input(
                            path,
                            format!(
                                "row {}: dt_s is null, non-finite or not positive",
                                before + i
                            ),
                        ));
                    }
                    (Some(x), Some(d0)) if x != d0 => {
                        return Err(Error::input(
                            path,
                            format!(
                                "row {}: dt_s {x} s differs from the rows before ({d0} s); a \
                                 subset has one time step",
                                before + i
                            ),
                        ));
                    }
                    (Some(x), _) => dt_s = Some(x),
                }
            }
        }
        for i in 0..b.num_rows() {
            if let Some(p) = pair
                && ids.is_none_or(|ids| ids.value(i) != p)
            {
                continue;
            }
            // A null reads as NaN, refused with the non-finite values.
            let at = |c: &Float64Array| if c.is_valid(i) { c.value(i) } else { f64::NAN };
            let r = Row {
                v: at(&v),
                dv: at(&dv),
                gap: at(&gap),
                v_next: at(&vn),
            };
            if [r.v, r.dv, r.gap, r.v_next].iter().any(|x| !x.is_finite()) || r.gap <= 0.0 {
                return Err(Error::input(
                    path,
                    format!(
                        "row {}: a null or non-finite v_foll, dv, gap or v_foll_next, or a \
                         non-positive gap",
                        before + i
                    ),
                ));
            }
            rows.push(r);
            if let Some(th) = th.filter(|t| t.is_valid(i)).map(|t| t.value(i))
                && th.is_finite()
            {
                // A null score (another tool's subset) is NaN, not the value under the null.
                let val = |c: Option<&Float64Array>| {
                    c.filter(|c| c.is_valid(i)).map_or(f64::NAN, |c| c.value(i))
                };
                let (j, w) = (val(js), val(w2));
                let g = groups.entry(th.to_bits()).or_insert([
                    th,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ]);
                g[1] = g[1].min(j);
                g[2] = g[2].max(j);
                g[3] = g[3].min(w);
                g[4] = g[4].max(w);
            }
        }
        before += b.num_rows();
    }
    if rows.is_empty() {
        return Err(Error::input(
            path,
            match pair {
                Some(p) => format!("no rows of pair `{p}`"),
                None => "no rows".to_string(),
            },
        ));
    }
    let sampling = (!groups.is_empty()).then(|| {
        let g: Vec<[f64; 5]> = groups.into_values().collect();
        // A group's threshold is its min (interactive) or max (non-interactive) chosen score.
        let on = |lo: usize, hi: usize| g.iter().all(|x| x[0] == x[lo] || x[0] == x[hi]);
        let score = if on(1, 2) {
            Some("js".to_string())
        } else if on(3, 4) {
            Some("w2".to_string())
        } else {
            None
        };
        let mut th: Vec<f64> = g.iter().map(|x| x[0]).collect();
        th.sort_by(f64::total_cmp);
        Sampling {
            score,
            threshold: crate::stats::quantile_sorted(&th, 0.5),
            groups: th.len(),
        }
    });
    Ok(Subset {
        rows,
        sampling,
        dt_s,
    })
}

impl Calibration {
    /// The policy file (`schemas/idm-policy.md`).
    pub fn to_json(
        &self,
        prior: &Prior,
        o: &NutsOptions,
        source: &str,
        rows: usize,
        sampling: Option<&Sampling>,
    ) -> serde_json::Value {
        let mut draws = serde_json::Map::new();
        let mut diag = serde_json::Map::new();
        for (q, name) in NAMES.iter().enumerate() {
            draws.insert(name.to_string(), serde_json::json!(self.draws[q]));
            diag.insert(name.to_string(), serde_json::json!(self.diagnostics[q]));
        }
        let min_ess = self
            .diagnostics
            .iter()
            .map(|d| d.ess_bulk)
            .fold(f64::INFINITY, f64::min);
        serde_json::json!({
            "format": "cf-scan/idm-policy",
            "version": 1,
            "model": "IDM, i.i.d. Gaussian acceleration noise (method.md §2); desired gap clamped at s0 (control::idm)",
            "delta": 4.0,
            "source": source,
            "rows": rows,
            "sampling": sampling,
            "prior": prior,
            "sampler": o,
            "draws": draws,
            "diagnostics": diag,
            "divergences": self.divergences,
            "step_size": self.step_size,
            "seconds": self.seconds,
            "min_ess_bulk_per_second": min_ess / self.seconds.max(1e-9),
        })
    }

    /// Warnings an expert wants to see: R-hat above 1.01, divergences.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        for (q, d) in self.diagnostics.iter().enumerate() {
            if d.rhat.is_nan() || d.rhat > 1.01 {
                w.push(format!(
                    "R-hat of {} is {:.3} (> 1.01): run longer chains",
                    NAMES[q], d.rhat
                ));
            }
        }
        if self.divergences > 0 {
            w.push(format!(
                "{} divergent transitions: raise --target-accept",
                self.divergences
            ));
        }
        w
    }
}

#[cfg(test)]
mod tests;
