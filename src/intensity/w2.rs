//! The mixture 2-Wasserstein distance MW2: exact optimal transport between the component
//! weights of f and g, the cost of a pair being its closed-form squared Bures–Wasserstein
//! distance (Delon & Desolneux).

use super::gauss::bures2;
use super::mixture::MixtureScorer;
use super::scorer::Scratch;

/// Bures²(C_a, C_b) between f's components a and g's b (`covs`: [f; g], K each), K×K
/// row-major: the part of the cost that does not depend on the frame.
pub(super) fn bures_terms(covs: &[nalgebra::DMatrix<f64>], k: usize) -> Vec<f64> {
    let mut bures = vec![0.0; k * k];
    for a in 0..k {
        for b in 0..k {
            bures[a * k + b] = bures2(&covs[a], &covs[k + b]);
        }
    }
    bures
}

impl MixtureScorer {
    /// MW2 = sqrt(min over couplings of Σ P_kl (|m_k − m_l|² + Bures²(C_k, C_l))).
    pub(super) fn mw2(&self, sc: &mut Scratch) -> f64 {
        let (k, dy) = (self.k, self.dy);
        sc.cost.resize(k * k, 0.0);
        for a in 0..k {
            for b in 0..k {
                let mut d2 = 0.0;
                for t in 0..dy {
                    let diff = sc.m[a * dy + t] - sc.m[(k + b) * dy + t];
                    d2 += diff * diff;
                }
                sc.cost[a * k + b] = d2 + self.bures[a * k + b];
            }
        }
        let (wf, wg) = sc.w.split_at(k);
        sc.emd.solve(wf, wg, &sc.cost).max(0.0).sqrt()
    }
}
