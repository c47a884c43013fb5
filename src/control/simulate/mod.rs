//! Closed-loop simulation of calibrated IDM policies against the human follower, with
//! interaction-aware switching (the study's π_hard and π_soft).
//!
//! Conventions:
//! - The leader replays the human leader: its rear bumper is placed at the human follower's
//!   position (trapezoid integral of the recorded speed) plus the recorded net gap, so that the
//!   human gap is reproduced exactly and the simulated gap is `leader rear − simulated front`.
//! - The simulation runs over the pair's longest evenly spaced stretch. Its first `h` samples
//!   (the model's history, 1 s) are the human's; from sample `h` on the policy drives the
//!   follower with the ballistic update of [`super::idm`] at the frame period (0.2 s).
//! - Online intensity: before choosing the acceleration `a_i` applied over `[i, i+1]`, the
//!   intensity is computed from the simulated follower's own last `h` samples `i−h..i−1`
//!   (speed, closing speed, gap and the accelerations already applied), i.e. the most recent
//!   complete window, with the same model and estimator as scoring. The model's future block
//!   is then `a_i..a_{i+f−1}`: exactly the accelerations about to be chosen.
//! - Hard switching uses π_int when `I > I0`, else π_non; soft switching applies
//!   `a = ψ·a_int + (1 − ψ)·a_non` with `ψ = sigmoid((I − I0)/β)`. For the fixed policies ψ is
//!   1 (int) or 0 (non, rand) by definition.
//! - Each run draws one parameter set from each posterior (seeded per pair and run, the same
//!   draws for every policy that uses that posterior: common random numbers); the IDM is
//!   deterministic given the parameters (no acceleration noise is added).

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rayon::prelude::*;

use super::idm::{Idm, ballistic_step};
use super::policy::Policy;
use crate::error::ControlError;
use crate::features::WindowSpec;
use crate::intensity::{Scorer, Scratch, Which};
use crate::pairs::Pair;
use crate::{Error, Result};

/// The policies compared in the study's Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// π_int, calibrated on the interactive frames.
    Int,
    /// π_non, calibrated on the non-interactive frames.
    Non,
    /// π_rand, calibrated on random frames (the baseline).
    Rand,
    /// Hard switching between π_int and π_non at I0.
    Hard,
    /// Soft switching: ψ-weighted blend of π_int and π_non.
    Soft,
}

impl Strategy {
    pub const ALL: [Strategy; 5] = [
        Strategy::Int,
        Strategy::Non,
        Strategy::Rand,
        Strategy::Hard,
        Strategy::Soft,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Int => "int",
            Strategy::Non => "non",
            Strategy::Rand => "rand",
            Strategy::Hard => "hard",
            Strategy::Soft => "soft",
        }
    }

    /// The study's symbol, e.g. `π_int`.
    pub fn label(self) -> &'static str {
        match self {
            Strategy::Int => "π_int",
            Strategy::Non => "π_non",
            Strategy::Rand => "π_rand",
            Strategy::Hard => "π_hard",
            Strategy::Soft => "π_soft",
        }
    }

    /// Whether the policy needs the online intensity.
    pub fn switches(self) -> bool {
        matches!(self, Strategy::Hard | Strategy::Soft)
    }

    /// Parses `int,non,rand,hard,soft` (any subset, in any order; kept in the canonical order).
    pub fn parse_list(s: &str) -> Result<Vec<Strategy>> {
        let mut out = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let st = Strategy::ALL
                .into_iter()
                .find(|x| x.name() == part)
                .ok_or_else(|| ControlError::UnknownPolicy(part.to_string()))?;
            if !out.contains(&st) {
                out.push(st);
            }
        }
        if out.is_empty() {
            return Err(ControlError::NoPolicies.into());
        }
        out.sort();
        Ok(out)
    }
}

/// Which intensity drives the switching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Score {
    /// Jensen–Shannon divergence, nats.
    Js,
    /// Mixture 2-Wasserstein distance, m/s².
    W2,
}

impl Score {
    pub fn name(self) -> &'static str {
        match self {
            Score::Js => "js",
            Score::W2 => "w2",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Score::Js => "nats",
            Score::W2 => "m/s²",
        }
    }

    fn which(self) -> Which {
        Which {
            js: self == Score::Js,
            w2: self == Score::W2,
        }
    }
}

/// The three calibrated posteriors of one pair (or shared by all pairs).
#[derive(Debug, Clone, Copy)]
pub struct Policies<'a> {
    pub int: &'a Policy,
    pub non: &'a Policy,
    pub rand: &'a Policy,
}

/// Simulation settings.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SimOptions {
    /// Runs per pair and policy, each with one posterior draw.
    pub runs: usize,
    pub seed: u64,
    /// Switching threshold I0, unit of the score.
    pub i0: f64,
    /// Width β of the soft switch, unit of the score (> 0).
    pub beta: f64,
    pub score: Score,
    /// Runs of each pair whose trajectories are kept for the recording (from run 0).
    pub keep_runs: usize,
}

/// Default β for a threshold I0: `I0 / 4`, so that ψ(0) = sigmoid(−4) ≈ 0.018 (a frame without
/// any interaction is driven by π_non) and ψ(2·I0) ≈ 0.982.
pub fn default_beta(i0: f64) -> f64 {
    i0 / 4.0
}

/// The switching threshold I0 and width β: `i0`, else the interactive sampling threshold
/// recorded with π_int (which must be on `score`); `beta`, else [`default_beta`].
pub fn switch_params(
    i0: Option<f64>,
    beta: Option<f64>,
    int: &Policy,
    score: Score,
) -> Result<(f64, f64)> {
    let i0 = match (i0, &int.sampling) {
        (Some(i0), _) => i0,
        (None, Some(s)) => {
            if let Some(on) = &s.score
                && on != score.name()
            {
                return Err(ControlError::ThresholdOfOtherScore {
                    policy: int.source.clone(),
                    sampled_by: on.clone(),
                    switch_by: score.name().to_string(),
                }
                .into());
            }
            s.threshold
        }
        (None, None) => {
            return Err(ControlError::NoThreshold {
                policy: int.source.clone(),
            }
            .into());
        }
    };
    let beta = beta.unwrap_or_else(|| default_beta(i0));
    if !(i0.is_finite() && beta > 0.0 && beta.is_finite()) {
        return Err(ControlError::BadSwitch {
            policy: int.source.clone(),
            i0,
            beta,
        }
        .into());
    }
    Ok((i0, beta))
}

/// One simulated trajectory over a pair's stretch (index 0 = first sample of the stretch).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub run: usize,
    /// Simulated follower speed, m/s.
    pub v: Vec<f64>,
    /// Simulated net gap, m.
    pub gap: Vec<f64>,
    /// Acceleration applied over `[i, i+1]`, m/s² (the human's during the warm-up; NaN at the
    /// last sample).
    pub a: Vec<f64>,
    /// Online intensity before choosing `a[i]` (NaN where not computed).
    pub intensity: Vec<f64>,
    /// Weight ψ of π_int (NaN during the warm-up).
    pub psi: Vec<f64>,
}

/// Metrics of one run (`schemas/simulation.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// RMSE of the simulated against the human gap, m.
    pub gap_rmse: f64,
    /// Mean of `gap_sim − gap_human`, m: positive when the policy keeps larger gaps.
    pub gap_bias: f64,
    /// RMSE of the simulated against the human speed, m/s.
    pub speed_rmse: f64,
    /// sqrt(mean(max(0, gap_human − gap_sim)²)): how much closer than the human, m.
    pub safety_rmse: f64,
    /// 1 if the gap reached 0 or less, else 0.
    pub collision: f64,
    /// Smallest simulated gap, m.
    pub min_gap: f64,
    /// Time with ψ > 0.5, s.
    pub time_psi: f64,
    /// RMS jerk of the simulated follower, m/s³.
    pub jerk_rms: f64,
}

/// A metric: name in the CSV, heading, unit, whether lower is better (`None`: no best).
pub struct MetricInfo {
    pub name: &'static str,
    pub heading: &'static str,
    pub unit: &'static str,
    pub lower_is_better: Option<bool>,
    pub get: fn(&Metrics) -> f64,
}

/// The metrics in the order of the table.
pub const METRICS: [MetricInfo; 8] = [
    MetricInfo {
        name: "gap_rmse",
        heading: "RMSE of the gap",
        unit: "m",
        lower_is_better: Some(true),
        get: |m| m.gap_rmse,
    },
    MetricInfo {
        name: "safety_rmse",
        heading: "Safety RMSE (closer than the human)",
        unit: "m",
        lower_is_better: Some(true),
        get: |m| m.safety_rmse,
    },
    MetricInfo {
        name: "gap_bias",
        heading: "Mean gap difference, simulated − human",
        unit: "m",
        lower_is_better: None,
        get: |m| m.gap_bias,
    },
    MetricInfo {
        name: "speed_rmse",
        heading: "RMSE of the speed",
        unit: "m/s",
        lower_is_better: Some(true),
        get: |m| m.speed_rmse,
    },
    MetricInfo {
        name: "collision",
        heading: "Collisions (share of runs with gap ≤ 0)",
        unit: "",
        lower_is_better: Some(true),
        get: |m| m.collision,
    },
    MetricInfo {
        name: "min_gap",
        heading: "Smallest gap",
        unit: "m",
        lower_is_better: None,
        get: |m| m.min_gap,
    },
    MetricInfo {
        name: "time_psi",
        heading: "Time with ψ > 0.5",
        unit: "s",
        lower_is_better: None,
        get: |m| m.time_psi,
    },
    MetricInfo {
        name: "jerk_rms",
        heading: "RMS jerk",
        unit: "m/s³",
        lower_is_better: Some(true),
        get: |m| m.jerk_rms,
    },
];

/// Mean and sample sd (0 for one run) of a metric over runs.
pub fn mean_sd(vals: &[f64]) -> (f64, f64) {
    let n = vals.len() as f64;
    if vals.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    if vals.iter().all(|v| *v == vals[0]) {
        // Exactly: no rounding residue in the mean or a spurious 1e-16 sd.
        return (vals[0], 0.0);
    }
    let mean = vals.iter().sum::<f64>() / n;
    let sd = if vals.len() > 1 {
        (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (mean, sd)
}

/// The simulation of one pair under every requested policy.
#[derive(Debug, Clone)]
pub struct PairSimulation {
    pub pair_id: String,
    /// The simulated stretch, half-open sample range of the pair.
    pub stretch: [usize; 2],
    /// Samples at the start of the stretch taken from the human (the history window).
    pub warmup: usize,
    /// Frame period, s.
    pub dt: f64,
    /// The threshold I0 and width β used for this pair.
    pub i0: f64,
    pub beta: f64,
    /// RMS jerk of the human follower over the simulated part, m/s³ (for reference).
    pub human_jerk_rms: f64,
    /// Per policy, the metrics of every run.
    pub results: Vec<(Strategy, Vec<Metrics>)>,
    /// Kept trajectories (`keep_runs` per policy).
    pub traces: Vec<(Strategy, Trace)>,
}

impl PairSimulation {
    /// Controlled steps of one run (the stretch after the warm-up).
    pub fn controlled_steps(&self) -> usize {
        self.stretch[1] - self.stretch[0] - self.warmup - 1
    }

    /// Simulated time of one run, s.
    pub fn simulated_s(&self) -> f64 {
        self.controlled_steps() as f64 * self.dt
    }

    /// Steps simulated over every policy and run.
    pub fn total_steps(&self) -> usize {
        self.results.iter().map(|(_, r)| r.len()).sum::<usize>() * self.controlled_steps()
    }
}

/// The longest evenly spaced (at `dt`) stretch of a pair's samples.
pub fn longest_stretch(t: &[f64], dt: f64) -> [usize; 2] {
    let mut best = [0, t.len().min(1)];
    let mut start = 0;
    for i in 1..=t.len() {
        let breaks = i == t.len() || ((t[i] - t[i - 1]) - dt).abs() > 1e-6 * dt.max(1.0) + 1e-9;
        if breaks {
            if i - start > best[1] - best[0] {
                best = [start, i];
            }
            start = i;
        }
    }
    best
}

fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

fn pair_key(id: &str) -> u64 {
    id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The human data of a stretch, prepared once per pair.
struct Stretch {
    v_h: Vec<f64>,
    gap_h: Vec<f64>,
    a_h: Vec<f64>,
    v_lead: Vec<f64>,
    /// Leader rear bumper position, m (follower front at 0 at the first sample).
    x_lead: Vec<f64>,
}

impl Stretch {
    fn new(p: &Pair, r: [usize; 2]) -> Stretch {
        let s = &p.samples;
        let v_h = s.v_foll[r[0]..r[1]].to_vec();
        let gap_h = s.gap[r[0]..r[1]].to_vec();
        let t = &s.t_s[r[0]..r[1]];
        let mut x_f = 0.0;
        let mut x_lead = Vec::with_capacity(v_h.len());
        for i in 0..v_h.len() {
            if i > 0 {
                x_f += 0.5 * (v_h[i] + v_h[i - 1]) * (t[i] - t[i - 1]);
            }
            x_lead.push(x_f + gap_h[i]);
        }
        Stretch {
            v_h,
            gap_h,
            a_h: s.a_foll[r[0]..r[1]].to_vec(),
            v_lead: s.v_lead[r[0]..r[1]].to_vec(),
            x_lead,
        }
    }
}

/// Everything one run needs.
struct RunCtx<'a> {
    pair: &'a str,
    st: &'a Stretch,
    h: usize,
    dt: f64,
    scorer: &'a Scorer,
    o: &'a SimOptions,
    key: u64,
}

impl RunCtx<'_> {
    /// Simulates one run; `intensity_always` computes I also for the fixed policies.
    fn run(
        &self,
        strategy: Strategy,
        m: [&Idm; 3],
        run: usize,
        intensity_always: bool,
        sc: &mut Scratch,
        x: &mut Vec<f64>,
    ) -> Result<(Metrics, Trace)> {
        let st = self.st;
        let (n, h, dt) = (st.v_h.len(), self.h, self.dt);
        let mut tr = Trace {
            run,
            v: st.v_h[..h].to_vec(),
            gap: st.gap_h[..h].to_vec(),
            a: st.a_h[..h].to_vec(),
            intensity: vec![f64::NAN; h],
            psi: vec![f64::NAN; h],
        };
        tr.v.push(st.v_h[h]);
        tr.gap.push(st.gap_h[h]);
        // Front bumper position of the simulated follower, same origin as x_lead.
        let mut pos = st.x_lead[h] - st.gap_h[h];
        let mut v = st.v_h[h];
        let need_i = strategy.switches() || intensity_always;
        x.resize(4 * h, 0.0);
        for i in h..n - 1 {
            let gap = st.x_lead[i] - pos;
            let dv = v - st.v_lead[i];
            let intensity = if need_i {
                for k in 0..h {
                    let j = i - h + k;
                    x[k] = tr.v[j];
                    x[h + k] = tr.v[j] - st.v_lead[j];
                    x[2 * h + k] = tr.gap[j];
                    x[3 * h + k] = tr.a[j];
                }
                let s = self.scorer.score(
                    x,
                    self.o.score.which(),
                    self.key ^ ((run as u64) << 32) ^ i as u64,
                    sc,
                );
                let val = match self.o.score {
                    Score::Js => s.js,
                    Score::W2 => s.w2,
                };
                if !val.is_finite() {
                    // The inputs are finite (checked before the runs), so this is the model's
                    // failure: an error, not a step quietly given to one policy.
                    return Err(Error::Data(format!(
                        "pair `{}`: the online intensity of step {i} (run {run}, {strategy:?}) is \
                         {val}, not a number the switch can compare",
                        self.pair
                    )));
                }
                val
            } else {
                f64::NAN
            };
            let (a, psi) = match strategy {
                Strategy::Int => (m[0].accel(v, dv, gap), 1.0),
                Strategy::Non => (m[1].accel(v, dv, gap), 0.0),
                Strategy::Rand => (m[2].accel(v, dv, gap), 0.0),
                Strategy::Hard => {
                    if intensity > self.o.i0 {
                        (m[0].accel(v, dv, gap), 1.0)
                    } else {
                        (m[1].accel(v, dv, gap), 0.0)
                    }
                }
                Strategy::Soft => {
                    let psi = sigmoid((intensity - self.o.i0) / self.o.beta);
                    (
                        psi * m[0].accel(v, dv, gap) + (1.0 - psi) * m[1].accel(v, dv, gap),
                        psi,
                    )
                }
            };
            tr.a.push(a);
            tr.intensity.push(intensity);
            tr.psi.push(psi);
            let (v1, d) = ballistic_step(v, a, dt);
            v = v1;
            pos += d;
            tr.v.push(v);
            tr.gap.push(st.x_lead[i + 1] - pos);
        }
        tr.a.push(f64::NAN);
        tr.intensity.push(f64::NAN);
        tr.psi.push(f64::NAN);
        Ok((self.metrics(&tr), tr))
    }

    fn metrics(&self, tr: &Trace) -> Metrics {
        let st = self.st;
        let (n, h) = (st.v_h.len(), self.h);
        let sim = h + 1..n;
        let m = sim.len() as f64;
        let mut se_gap = 0.0;
        let mut bias = 0.0;
        let mut se_v = 0.0;
        let mut se_safe = 0.0;
        let mut min_gap = f64::INFINITY;
        for i in sim {
            se_gap += (tr.gap[i] - st.gap_h[i]).powi(2);
            bias += tr.gap[i] - st.gap_h[i];
            se_v += (tr.v[i] - st.v_h[i]).powi(2);
            se_safe += (st.gap_h[i] - tr.gap[i]).max(0.0).powi(2);
            min_gap = min_gap.min(tr.gap[i]);
        }
        let controlled = h..n - 1;
        let time_psi = controlled.clone().filter(|&i| tr.psi[i] > 0.5).count() as f64 * self.dt;
        let jerk = rms_jerk(&tr.a[h..n - 1], self.dt);
        Metrics {
            gap_rmse: (se_gap / m).sqrt(),
            gap_bias: bias / m,
            speed_rmse: (se_v / m).sqrt(),
            safety_rmse: (se_safe / m).sqrt(),
            collision: if min_gap <= 0.0 { 1.0 } else { 0.0 },
            min_gap,
            time_psi,
            jerk_rms: jerk,
        }
    }
}

/// RMS of the first differences of `a` over `dt`, m/s³ (0 for fewer than two values).
pub fn rms_jerk(a: &[f64], dt: f64) -> f64 {
    if a.len() < 2 {
        return 0.0;
    }
    let s: f64 = a.windows(2).map(|w| ((w[1] - w[0]) / dt).powi(2)).sum();
    (s / (a.len() - 1) as f64).sqrt()
}

/// Posterior draw indices of run `run` of a pair: one per posterior (int, non, rand).
fn draw_indices(seed: u64, key: u64, run: usize, p: &Policies) -> [usize; 3] {
    use rand::RngExt;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ key ^ (run as u64).rotate_left(40),
    );
    [
        rng.random_range(0..p.int.draws.len()),
        rng.random_range(0..p.non.draws.len()),
        rng.random_range(0..p.rand.draws.len()),
    ]
}

/// Simulates every policy of `strategies` for `o.runs` runs on pair `p`, whose frames are at
/// the model's period `dt`. Runs are independent and computed in parallel; results do not
/// depend on the thread count.
pub fn simulate_pair(
    p: &Pair,
    pols: &Policies,
    scorer: &Scorer,
    spec: &WindowSpec,
    dt: f64,
    strategies: &[Strategy],
    o: &SimOptions,
) -> Result<PairSimulation> {
    let h = spec.history;
    let r = longest_stretch(&p.samples.t_s, dt);
    let n = r[1] - r[0];
    if n < h + 3 {
        return Err(ControlError::PairTooShort {
            pair: p.pair_id.clone(),
            samples: n,
            needed: h + 3,
        }
        .into());
    }
    if !(o.beta > 0.0 && o.beta.is_finite() && o.i0.is_finite()) {
        return Err(ControlError::BadSwitch {
            policy: p.pair_id.clone(),
            i0: o.i0,
            beta: o.beta,
        }
        .into());
    }
    if o.runs == 0 {
        return Err(Error::setting("runs", "must be at least 1"));
    }
    let st = Stretch::new(p, r);
    if let Some(i) = (0..n).find(|&i| {
        ![st.v_h[i], st.gap_h[i], st.a_h[i], st.v_lead[i]]
            .iter()
            .all(|x| x.is_finite())
    }) {
        return Err(ControlError::NonFinitePair {
            pair: p.pair_id.clone(),
            sample: r[0] + i,
        }
        .into());
    }
    let key = pair_key(&p.pair_id);
    let ctx = RunCtx {
        pair: &p.pair_id,
        st: &st,
        h,
        dt,
        scorer,
        o,
        key,
    };
    let jobs: Vec<(Strategy, usize)> = strategies
        .iter()
        .flat_map(|&s| (0..o.runs).map(move |r| (s, r)))
        .collect();
    let out: Vec<(Strategy, usize, Metrics, Option<Trace>)> = jobs
        .par_iter()
        .map_init(
            || (Scratch::default(), Vec::new()),
            |(sc, x), &(s, run)| {
                let d = draw_indices(o.seed, key, run, pols);
                let m = [
                    &pols.int.draws[d[0]],
                    &pols.non.draws[d[1]],
                    &pols.rand.draws[d[2]],
                ];
                let keep = run < o.keep_runs;
                let (met, tr) = ctx.run(s, m, run, keep, sc, x)?;
                Ok((s, run, met, keep.then_some(tr)))
            },
        )
        .collect::<Result<_>>()?;
    let mut results: Vec<(Strategy, Vec<Metrics>)> =
        strategies.iter().map(|&s| (s, Vec::new())).collect();
    let mut traces = Vec::new();
    for (s, _run, met, tr) in out {
        results
            .iter_mut()
            .find(|(x, _)| *x == s)
            .expect("listed")
            .1
            .push(met);
        if let Some(tr) = tr {
            traces.push((s, tr));
        }
    }
    Ok(PairSimulation {
        pair_id: p.pair_id.clone(),
        stretch: r,
        warmup: h,
        dt,
        i0: o.i0,
        beta: o.beta,
        human_jerk_rms: rms_jerk(&st.a_h[h..n - 1], dt),
        results,
        traces,
    })
}

#[cfg(test)]
mod tests;
