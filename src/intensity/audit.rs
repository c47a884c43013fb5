//! Accuracy audit of a JS estimator against an exact reference, frame by frame: the check of
//! the accuracy bound max(0.002 nats, 2 %) that `examples/js_accuracy.rs` runs on any frame
//! table and model, and that the tests run on synthetic models.

use super::{IntensityError, JsMethod, Scorer, Scratch, Which};
use crate::model::Gmm;

/// The accuracy bound of the default estimator at a reference value `js` (nats).
pub fn js_bound(js: f64) -> f64 {
    0.002f64.max(0.02 * js)
}

/// Sobol points per component of the audit's quasi-Monte Carlo rule (twice the nodes of the
/// 16-node tensor rule).
pub const AUDIT_QMC_POINTS: usize = 8192;

/// Its scramble (not that of the default estimator's last level, `refine::QMC_SEED`).
const AUDIT_QMC_SEED: u32 = 0xa0d17;

/// One frame whose estimate is off by more than the bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JsMiss {
    /// Index of the frame in the audited list.
    pub frame: usize,
    /// The audited estimate (nats).
    pub estimate: f64,
    /// The 16-node tensor Gauss–Hermite value (nats).
    pub high_order: f64,
    /// The quasi-Monte Carlo value (AUDIT_QMC_POINTS Sobol points per component, nats).
    pub qmc: f64,
    /// The reference used (nats): the 16-node value, or Monte Carlo where the estimate and
    /// the two rules do not all agree.
    pub reference: f64,
}

impl JsMiss {
    /// |estimate − reference| in units of the bound.
    pub fn ratio(&self) -> f64 {
        (self.estimate - self.reference).abs() / js_bound(self.reference)
    }
}

/// What an audit found.
#[derive(Debug, Clone, Default)]
pub struct JsAudit {
    /// Frames audited.
    pub frames: usize,
    /// Frames whose reference is bounded Monte Carlo (the estimate, the 16-node rule and the
    /// quasi-Monte Carlo rule not all within half the bound of each other).
    pub checked_by_mc: usize,
    /// Frames off by more than the bound, worst first.
    pub misses: Vec<JsMiss>,
    /// Largest error in units of the bound (≤ 1 when the bound holds on every frame).
    pub worst_ratio: f64,
    /// Mean error in units of the bound.
    pub mean_ratio: f64,
    /// Largest reference JS seen (nats).
    pub max_js: f64,
}

/// Audits `method` on frames with conditioning vectors `conds` (rows of `cond_dim`, model
/// order) under the mixture `g` (leader block `s_lead`, future block `y`): the reference is
/// the 16-node tensor Gauss–Hermite rule (4,096 nodes per component in 3-D) where it and a
/// quasi-Monte Carlo rule (AUDIT_QMC_POINTS) both agree with the estimate to half the bound,
/// else the bounded Monte Carlo form with `mc_samples` draws from m (standard deviation
/// ≤ 0.35/√n nats: 3.5e-4 at 10⁶), seeded per frame. Two rules, because each can agree with
/// the estimate on a wrong value where the estimate used the same kind of rule: the tensor
/// rules where slabs cross (see `cases`), quasi-Monte Carlo on thin features
/// that few of its points fall on; its scramble differs from the default's last level.
pub fn audit_js(
    g: &Gmm,
    cond_dim: usize,
    s_lead: [usize; 2],
    y: [usize; 2],
    method: JsMethod,
    conds: &[f64],
    mc_samples: usize,
) -> Result<JsAudit, IntensityError> {
    let js_only = Which {
        js: true,
        w2: false,
    };
    let scorer = |m: JsMethod| Scorer::new(g, cond_dim, s_lead, y, m);
    let under = scorer(method)?;
    let high = scorer(JsMethod::Quadrature {
        nodes: 16,
        adaptive: false,
    })?;
    let qmc = scorer(JsMethod::QuasiMonteCarlo {
        points: AUDIT_QMC_POINTS,
        seed: AUDIT_QMC_SEED,
    })?;
    let mc = scorer(JsMethod::MonteCarloEntropy {
        samples: mc_samples,
        seed: 1,
    })?;
    let mut sc = Scratch::default();
    let mut a = JsAudit::default();
    let mut sum_ratio = 0.0;
    for (i, x) in conds.chunks_exact(cond_dim).enumerate() {
        let est = under.score(x, js_only, 0, &mut sc).js;
        let hi = high.score(x, js_only, 0, &mut sc).js;
        let qm = qmc.score(x, js_only, 0, &mut sc).js;
        let mut reference = hi;
        let half = 0.5 * js_bound(hi);
        if (est - hi).abs() > half || (est - qm).abs() > half || (hi - qm).abs() > half {
            reference = mc.score(x, js_only, i as u64, &mut sc).js;
            a.checked_by_mc += 1;
        }
        let miss = JsMiss {
            frame: i,
            estimate: est,
            high_order: hi,
            qmc: qm,
            reference,
        };
        let r = miss.ratio();
        if r > 1.0 {
            a.misses.push(miss);
        }
        a.worst_ratio = a.worst_ratio.max(r);
        sum_ratio += r;
        a.max_js = a.max_js.max(reference);
        a.frames += 1;
    }
    a.mean_ratio = sum_ratio / a.frames.max(1) as f64;
    a.misses.sort_by(|p, q| q.ratio().total_cmp(&p.ratio()));
    Ok(a)
}
