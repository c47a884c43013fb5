//! Conditioning: the joint mixture turned into `p(y | x)` for a fixed split of its dimensions,
//! with everything that does not depend on x precomputed.

use super::LN_2PI;
use super::gauss::{chol, sub};
use crate::error::IntensityError;
use crate::model::Gmm;

/// A joint mixture conditioned on a fixed set of dimensions: `p(y | x) = Σ w_k(x) N(y; m_k(x), C_k)`.
#[derive(Debug, Clone)]
pub struct Conditional {
    pub k: usize,
    /// Conditioning dimension.
    pub dx: usize,
    /// Target dimension.
    pub dy: usize,
    log_pi: Vec<f64>,
    mu_x: Vec<f64>,
    /// Cholesky factors of S_xx, row-major, k × dx × dx.
    l_x: Vec<f64>,
    /// −½ (dx ln 2π + ln det S_xx) per component.
    norm_x: Vec<f64>,
    mu_y: Vec<f64>,
    /// Regression matrices S_yx S_xx⁻¹, row-major k × dy × dx.
    reg: Vec<f64>,
    /// Conditional covariances S_yy − S_yx S_xx⁻¹ S_xy, row-major k × dy × dy.
    pub cov_y: Vec<f64>,
}

impl Conditional {
    /// Conditions `g` on dimensions `x_idx`; the target is `y_idx`. Fails if a component's
    /// covariance block over `x_idx` is not positive definite.
    pub fn new(g: &Gmm, x_idx: &[usize], y_idx: &[usize]) -> Result<Conditional, IntensityError> {
        let d = g.dim;
        let (dx, dy) = (x_idx.len(), y_idx.len());
        let k = g.weights.len();
        let mut c = Conditional {
            k,
            dx,
            dy,
            log_pi: g.weights.iter().map(|w| w.ln()).collect(),
            mu_x: Vec::with_capacity(k * dx),
            l_x: Vec::with_capacity(k * dx * dx),
            norm_x: Vec::with_capacity(k),
            mu_y: Vec::with_capacity(k * dy),
            reg: Vec::with_capacity(k * dy * dx),
            cov_y: Vec::with_capacity(k * dy * dy),
        };
        for comp in 0..k {
            let not_pd = || IntensityError::NotPositiveDefinite {
                what: format!(
                    "the covariance of the model's component {comp} over the conditioning dimensions {x_idx:?}"
                ),
            };
            let s = &g.covs[comp];
            let mu = &g.means[comp];
            let sxx = sub(s, d, x_idx, x_idx);
            let syx = sub(s, d, y_idx, x_idx);
            let syy = sub(s, d, y_idx, y_idx);
            let (l, logdet) = chol(&sxx).ok_or_else(not_pd)?;
            let ch = nalgebra::Cholesky::new(sxx).ok_or_else(not_pd)?;
            // A = S_yx S_xx⁻¹  <=>  S_xx Aᵀ = S_xy.
            let a = ch.solve(&syx.transpose()).transpose();
            let cy = &syy - &a * syx.transpose();
            let cy = (&cy + cy.transpose()) * 0.5;
            c.mu_x.extend(x_idx.iter().map(|&i| mu[i]));
            c.mu_y.extend(y_idx.iter().map(|&i| mu[i]));
            c.l_x.extend_from_slice(&l);
            c.norm_x.push(-0.5 * (dx as f64 * LN_2PI + logdet));
            for r in 0..dy {
                for q in 0..dx {
                    c.reg.push(a[(r, q)]);
                }
            }
            for r in 0..dy {
                for q in 0..dy {
                    c.cov_y.push(cy[(r, q)]);
                }
            }
        }
        Ok(c)
    }

    /// Conditional weights (normalised, from log space) and means at `x`; `z` is scratch (dx).
    pub fn condition(&self, x: &[f64], w: &mut [f64], m: &mut [f64], z: &mut [f64]) {
        let (dx, dy) = (self.dx, self.dy);
        let mut maxl = f64::NEG_INFINITY;
        for c in 0..self.k {
            let mu = &self.mu_x[c * dx..(c + 1) * dx];
            let l = &self.l_x[c * dx * dx..(c + 1) * dx * dx];
            let q = crate::linalg::forward_mahalanobis(&x[..dx], mu, l, z);
            let lw = self.log_pi[c] + self.norm_x[c] - 0.5 * q;
            w[c] = lw;
            maxl = maxl.max(lw);
            // m_c = mu_y + A (x − mu_x)
            let reg = &self.reg[c * dy * dx..(c + 1) * dy * dx];
            for r in 0..dy {
                let mut s = self.mu_y[c * dy + r];
                for i in 0..dx {
                    s += reg[r * dx + i] * (x[i] - mu[i]);
                }
                m[c * dy + r] = s;
            }
        }
        let mut sum = 0.0;
        for v in w.iter_mut() {
            *v = (*v - maxl).exp();
            sum += *v;
        }
        for v in w.iter_mut() {
            *v /= sum;
        }
    }
}
