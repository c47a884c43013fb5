//! [`MixtureScorer`]: the divergences between two mixtures whose component covariances are
//! fixed, with everything that depends only on those covariances precomputed, and the dispatch
//! of a frame to the estimator asked for.

use super::refine::Refinement;
use super::scorer::{FrameScore, JsMethod, Scratch, Which};
use super::simd::Simd;
use super::{LN_2PI, w2};
use crate::error::IntensityError;

/// Divergences between two mixtures f (weights w_f, means m_f) and g whose component
/// covariances are fixed: everything that depends only on the covariances is precomputed.
#[derive(Debug, Clone)]
pub struct MixtureScorer {
    pub(super) js: JsMethod,
    pub(super) k: usize,
    pub(super) dy: usize,
    /// Per component c of [f; g] (2K): inverse Cholesky P_c of its covariance (dy×dy),
    /// Cholesky factor, and log normaliser.
    pub(super) p_inv: Vec<f64>,
    pub(super) l_y: Vec<f64>,
    pub(super) lognorm: Vec<f64>,
    /// The quadrature levels and the policy that moves a frame through them.
    pub(super) refinement: Refinement,
    /// Bures terms between f's and g's components, K×K.
    pub(super) bures: Vec<f64>,
    /// Which build of the quadrature's loops runs (the widest the CPU has).
    pub(super) simd: Simd,
    /// The smallest variance of every target e in every source c's whitened frame, 2K×2K
    /// (`rqmc`).
    pub(super) finest: Vec<f64>,
    /// The smallest variance of every target e along an axis of every source c's whitened
    /// frame, the axes of the tensor rules' nodes, 2K×2K: at least `finest` (`rqmc`).
    pub(super) finest_on_axes: Vec<f64>,
    /// σ_max(P_e L_c) for every source c and target e, 2K×2K: how far c's nodes reach in e's
    /// whitened frame per unit of their radius (the reciprocal square root of `finest`).
    pub(super) stretch: Vec<f64>,
}

impl MixtureScorer {
    /// Precomputes for mixtures with component covariances `cov_f` and `cov_g` (K each,
    /// row-major dy×dy).
    pub fn new(
        cov_f: &[Vec<f64>],
        cov_g: &[Vec<f64>],
        dy: usize,
        js: JsMethod,
    ) -> Result<MixtureScorer, IntensityError> {
        let k = cov_f.len();
        if cov_g.len() != k || k == 0 {
            return Err(IntensityError::Components {
                f: k,
                g: cov_g.len(),
            });
        }
        let mut s = MixtureScorer {
            js,
            k,
            dy,
            p_inv: Vec::new(),
            l_y: Vec::new(),
            lognorm: Vec::new(),
            refinement: Refinement::default(),
            bures: Vec::new(),
            simd: Simd::detect(),
            finest: Vec::new(),
            finest_on_axes: Vec::new(),
            stretch: Vec::new(),
        };
        let covs: Vec<nalgebra::DMatrix<f64>> = cov_f
            .iter()
            .chain(cov_g)
            .map(|c| nalgebra::DMatrix::from_row_slice(dy, dy, c))
            .collect();
        s.factor(&covs)?;
        s.bures = w2::bures_terms(&covs, k);
        (s.finest, s.finest_on_axes) = s.finest_variances();
        s.stretch = s.finest.iter().map(|v| 1.0 / v.sqrt()).collect();
        s.refinement = Refinement::new(&s, js)?;
        Ok(s)
    }

    /// The Cholesky factor, its inverse and the log normaliser of every component of [f; g].
    fn factor(&mut self, covs: &[nalgebra::DMatrix<f64>]) -> Result<(), IntensityError> {
        let (k, dy) = (self.k, self.dy);
        for (i, c) in covs.iter().enumerate() {
            let what = || {
                let side = if i < k { "f" } else { "g" };
                format!("the conditional covariance of {side}'s component {}", i % k)
            };
            let ch = nalgebra::Cholesky::new(c.clone())
                .ok_or_else(|| IntensityError::NotPositiveDefinite { what: what() })?;
            let l = ch.l();
            let p = l
                .clone()
                .try_inverse()
                .ok_or_else(|| IntensityError::Singular { what: what() })?;
            self.l_y.extend(l.transpose().iter().copied()); // row-major
            self.p_inv.extend(p.transpose().iter().copied());
            let logdet: f64 = (0..dy).map(|i| 2.0 * l[(i, i)].ln()).sum();
            self.lognorm.push(-0.5 * (dy as f64 * LN_2PI + logdet));
        }
        Ok(())
    }

    /// Scores f (weights `wf`, means `mf`, row-major K×dy) against g.
    #[allow(clippy::too_many_arguments)]
    pub fn score(
        &self,
        wf: &[f64],
        mf: &[f64],
        wg: &[f64],
        mg: &[f64],
        which: Which,
        key: u64,
        sc: &mut Scratch,
    ) -> FrameScore {
        sc.w.clear();
        sc.w.extend_from_slice(wf);
        sc.w.extend_from_slice(wg);
        sc.m.clear();
        sc.m.extend_from_slice(mf);
        sc.m.extend_from_slice(mg);
        self.score_loaded(which, key, sc)
    }

    /// Scores the mixtures already in `sc.w` and `sc.m` ([f; g]).
    pub(super) fn score_loaded(&self, which: Which, key: u64, sc: &mut Scratch) -> FrameScore {
        let js = if which.js {
            match self.js {
                JsMethod::Quadrature { .. } | JsMethod::QuasiMonteCarlo { .. } => {
                    self.js_refined(sc)
                }
                JsMethod::MonteCarlo { samples, seed } => self.js_mc(sc, samples, seed ^ key),
                JsMethod::MonteCarloEntropy { samples, seed } => {
                    self.js_mc_entropy(sc, samples, seed ^ key)
                }
            }
        } else {
            f64::NAN
        };
        let w2 = if which.w2 { self.mw2(sc) } else { f64::NAN };
        FrameScore { js, w2 }
    }

    /// Component c's dy×dy block of `blocks` (`p_inv` or `l_y`, row-major) as a matrix.
    pub(super) fn matrix(&self, blocks: &[f64], c: usize) -> nalgebra::DMatrix<f64> {
        let n = self.dy * self.dy;
        nalgebra::DMatrix::from_row_slice(self.dy, self.dy, &blocks[c * n..(c + 1) * n])
    }

    /// Squared Mahalanobis distance of component q's mean from component s's, under s's
    /// covariance (`m`: the means, 2K × dy).
    pub(super) fn mahalanobis2(&self, s: usize, q: usize, m: &[f64]) -> f64 {
        let dy = self.dy;
        let p = &self.p_inv[s * dy * dy..(s + 1) * dy * dy];
        let mut d2 = 0.0;
        for t in 0..dy {
            let mut v = 0.0;
            for r in 0..dy {
                v += p[t * dy + r] * (m[q * dy + r] - m[s * dy + r]);
            }
            d2 += v * v;
        }
        d2
    }
}
