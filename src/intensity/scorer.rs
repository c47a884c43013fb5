//! The scorer's front: what to estimate ([`JsMethod`], [`Which`]), what comes out
//! ([`FrameScore`]), the per-thread [`Scratch`], and [`Scorer`], which conditions the model on a
//! frame and hands the two mixtures to [`MixtureScorer`].

use super::conditional::Conditional;
use super::mixture::MixtureScorer;
use super::ot;
use crate::error::IntensityError;
use crate::model::Gmm;

/// How the Jensen–Shannon divergence is estimated (the default's levels and special paths:
/// `docs/js-estimator.md`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum JsMethod {
    /// Tensor Gauss–Hermite quadrature of the bounded form JS = ln 2 − E_m[H(f / (f + g))]
    /// with `nodes` points per dimension per component (default 4). With `adaptive`, each
    /// frame is refined through the levels of `refine` until the bounded and the
    /// Hershey–Olsen form at the same nodes agree (or two levels do), and the sources whose
    /// integrand the tensor rules do not resolve are integrated by randomised quasi-Monte
    /// Carlo to an error estimate of its own (`rqmc`). Without it, every component is
    /// integrated at its own nodes once (the plain tensor rule, the accuracy audit's
    /// reference).
    Quadrature { nodes: usize, adaptive: bool },
    /// Monte Carlo as in the study (Hershey & Olsen): `samples` draws from each of f and g,
    /// seeded per frame.
    MonteCarlo { samples: usize, seed: u64 },
    /// Monte Carlo of the bounded form JS = ln 2 − E_m[H(f / (f + g))] with `samples` draws
    /// from m = (f + g) / 2: the integrand lies in [0, ln 2], so the error is at most
    /// 0.35 / sqrt(samples) standard deviations (a reference estimator).
    MonteCarloEntropy { samples: usize, seed: u64 },
    /// The bounded form by quasi-Monte Carlo at every component: the first `points`
    /// Owen-scrambled Sobol points (scramble `seed`) per component, no refinement (a reference
    /// estimator: the accuracy audit's second rule, whose errors lie elsewhere than the tensor
    /// rules', see `audit::audit_js`).
    QuasiMonteCarlo { points: usize, seed: u32 },
}

impl Default for JsMethod {
    fn default() -> Self {
        JsMethod::Quadrature {
            nodes: 4,
            adaptive: true,
        }
    }
}

/// Which scores to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Which {
    pub js: bool,
    pub w2: bool,
}

/// One frame's scores (NaN for a score not computed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameScore {
    /// Jensen–Shannon divergence of f and g, nats, in [0, ln 2].
    pub js: f64,
    /// Mixture 2-Wasserstein distance MW2 of f and g, m/s².
    pub w2: f64,
}

/// Per-thread scratch space of [`Scorer::score`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    pub(super) xg: Vec<f64>,
    pub(super) z: Vec<f64>,
    /// The frame's component weights and means, [f; g] (2K and 2K × dy).
    pub(super) w: Vec<f64>,
    pub(super) m: Vec<f64>,
    pub(super) terms: Vec<f32>,
    pub(super) lf: Vec<f32>,
    pub(super) lg: Vec<f32>,
    pub(super) acc: Vec<f32>,
    pub(super) acc2: Vec<f32>,
    pub(super) head: Vec<f64>,
    /// Per source (component of [f; g]), its share of the bounded and Hershey–Olsen sums at
    /// the last level that integrated it.
    pub(super) src: Vec<(f64, f64)>,
    /// The sources integrated at this level (all when empty).
    pub(super) refine: Vec<bool>,
    /// The targets kept at the source being integrated (`quadrature::PRUNE`).
    pub(super) kept: Vec<bool>,
    /// Per target, the whitened offset of the source's mean from its own and its squared
    /// norm (`quadrature::fill_terms`).
    pub(super) offsets: Vec<([f32; 4], f64)>,
    /// The sources left out of every level this frame (`quadrature::LIGHT_SHARE`).
    pub(super) light: Vec<bool>,
    /// Sources in order of weight (`rqmc`, `quadrature::light_sources`).
    pub(super) order: Vec<usize>,
    /// The sources the randomised level integrates together (`rqmc`).
    pub(super) marked: Vec<usize>,
    /// Per source, its run through the randomised level (`rqmc`).
    pub(super) rq_state: Vec<super::rqmc::SourceRun>,
    /// The sources the randomised level has integrated this frame (`rqmc`).
    pub(super) randomised: Vec<bool>,
    /// Per source, the smallest variance of the targets that shape its integrand
    /// (`rqmc::thinnest_targets`).
    pub(super) thinnest: Vec<f64>,
    /// Per source, the weight of the heaviest target that leaves it marginal; per target,
    /// whether it leaves some source marginal (`rqmc::thinnest_targets`).
    pub(super) marginal_w: Vec<f64>,
    pub(super) marginal_t: Vec<bool>,
    pub(super) cost: Vec<f64>,
    pub(super) emd: ot::Emd,
    pub(super) samples: Vec<f64>,
    pub(super) zbuf: Vec<f64>,
}

/// Scores frames under one model.
#[derive(Debug, Clone)]
pub struct Scorer {
    pub f: Conditional,
    pub g: Conditional,
    /// Positions, within the conditioning vector of f, of g's conditioning dimensions.
    g_from_f: Vec<usize>,
    /// The divergences between mixtures with these fixed component covariances.
    pub mix: MixtureScorer,
}

impl Scorer {
    /// Prepares everything that does not depend on the frame. `s_lead` is the half-open range
    /// of the leader block, `y` that of the future block, in the joint vector.
    pub fn new(
        g: &Gmm,
        cond_dim: usize,
        s_lead: [usize; 2],
        y: [usize; 2],
        js: JsMethod,
    ) -> Result<Scorer, IntensityError> {
        let x_f: Vec<usize> = (0..cond_dim).collect();
        let x_g: Vec<usize> = (0..cond_dim)
            .filter(|i| *i < s_lead[0] || *i >= s_lead[1])
            .collect();
        let y_idx: Vec<usize> = (y[0]..y[1]).collect();
        let fc = Conditional::new(g, &x_f, &y_idx)?;
        let gc = Conditional::new(g, &x_g, &y_idx)?;
        let k = g.weights.len();
        let dy = y_idx.len();
        let covs = |c: &Conditional| -> Vec<Vec<f64>> {
            (0..k)
                .map(|i| c.cov_y[i * dy * dy..(i + 1) * dy * dy].to_vec())
                .collect()
        };
        let mix = MixtureScorer::new(&covs(&fc), &covs(&gc), dy, js)?;
        Ok(Scorer {
            f: fc,
            g: gc,
            g_from_f: x_g,
            mix,
        })
    }

    /// The scorer of a model file's mixture (shapes checked); errors name what is wrong.
    pub fn for_model(
        model: &crate::model::GmrModel,
        js: JsMethod,
    ) -> Result<Scorer, IntensityError> {
        let g = model.gmm().map_err(IntensityError::Model)?;
        Scorer::new(
            &g,
            model.spec().cond_dim(),
            model.blocks.s_lead,
            model.blocks.a_future,
            js,
        )
    }

    /// Scores the frame whose conditioning vector (s_foll, s_lead, a_hist in model order) is
    /// `x`. `key` seeds Monte Carlo (ignored by quadrature).
    pub fn score(&self, x: &[f64], which: Which, key: u64, sc: &mut Scratch) -> FrameScore {
        let (k, dy) = (self.mix.k, self.mix.dy);
        sc.w.resize(2 * k, 0.0);
        sc.m.resize(2 * k * dy, 0.0);
        sc.z.resize(self.f.dx, 0.0);
        sc.xg.clear();
        sc.xg.extend(self.g_from_f.iter().map(|&i| x[i]));
        {
            let (wf, wg) = sc.w.split_at_mut(k);
            let (mf, mg) = sc.m.split_at_mut(k * dy);
            self.f.condition(x, wf, mf, &mut sc.z);
            self.g.condition(&sc.xg, wg, mg, &mut sc.z);
        }
        self.mix.score_loaded(which, key, sc)
    }
}
