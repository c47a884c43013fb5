//! Special path: crossing slabs. A component thin in one direction only (a slab, which the
//! volume test of `narrow` does not take out) puts a thin feature into the integrand of a
//! source it crosses at another orientation; the tensor rules converge on it slowly and not
//! monotonically, and both forms can agree on a wrong value there. Such frames go from the
//! first level straight to the quasi-Monte Carlo one (`refine`). 3-sample futures only.

use super::mixture::MixtureScorer;
use super::narrow::NARROW_COVER;
use super::scorer::Scratch;

/// A component e is *thin* in a component c's frame when one of its standard deviations there
/// (the generalised eigenvalues of Σ_e against Σ_c) is under this fraction of c's.
pub(super) const SLAB_RATIO: f64 = 0.4;

/// Lightest thin component whose crossing counts (lighter slabs move the result too little).
const SLAB_WEIGHT: f64 = 0.004;

/// Lightest source whose integrand is checked for crossing slabs.
const SLAB_SOURCE: f64 = 0.01;

impl MixtureScorer {
    /// Whether a source c of weight ≥ SLAB_SOURCE that is not narrow has in its integrand the
    /// feature of a component e (weight ≥ SLAB_WEIGHT, not narrow either) that is thin in c's
    /// frame (`thin`, SLAB_RATIO) and whose mean lies within NARROW_COVER of c's.
    pub(super) fn crossing_slabs(&self, sc: &Scratch) -> bool {
        let n2 = 2 * self.k;
        (0..n2).any(|c| {
            sc.w[c] >= SLAB_SOURCE
                && !sc.narrow[c]
                && (0..n2).any(|e| {
                    self.thin[c * n2 + e]
                        && sc.w[e] >= SLAB_WEIGHT
                        && !sc.narrow[e]
                        && self.mahalanobis2(c, e, &sc.m) < NARROW_COVER
                })
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::intensity::testing::{REFERENCE_MC, js_3d};
    use crate::intensity::{JsMethod, audit};

    #[test]
    fn crossing_slabs_go_to_the_quasi_monte_carlo_level() {
        // Two slabs at different orientations (sd 0.09, 0.34, 0.8 along the axes; sd 0.08,
        // 0.16, 0.9 rotated by Euler xyz 60°, 30°, 45°), as the broad components of the K = 6
        // model of generated traffic, in both mixtures with other weights and means; neither
        // is narrow. The tensor rules agree with themselves on a wrong value, the Sobol points
        // do not (the figures: `docs/js-estimator.md`).
        let a = vec![0.0081, 0.0, 0.0, 0.0, 0.1156, 0.0, 0.0, 0.0, 0.64];
        let b = vec![
            0.506_890_081_682_128_3,
            -0.276_837_5,
            0.273_917_352_388_675_2,
            -0.276_837_5,
            0.167_234_918_317_871_46,
            -0.142_073_566_983_370_6,
            0.273_917_352_388_675_2,
            -0.142_073_566_983_370_6,
            0.167_875,
        ];
        let (cf, cg) = (vec![a.clone(), b.clone()], vec![a, b]);
        let (wf, wg) = ([0.6, 0.4], [0.3, 0.7]);
        let mf = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
        let mg = [0.05, 0.1, 0.0, 0.0, 0.05, 0.1];
        let mut js = js_3d(&cf, &cg, &wf, &mf, &wg, &mg);
        let reference = js(REFERENCE_MC);
        let default = js(JsMethod::default());
        let bound = audit::js_bound(reference);
        assert!(
            (reference - 0.12716).abs() < 1.5e-3,
            "reference {reference}"
        );
        for nodes in [6, 16] {
            let tensor = js(JsMethod::Quadrature {
                nodes,
                adaptive: false,
            });
            eprintln!("{nodes} nodes: {tensor:.5}");
            assert!(
                (tensor - reference).abs() > bound,
                "{tensor} vs {reference}"
            );
        }
        // The audit's second rule (`audit::AUDIT_QMC_POINTS`) sees the crossing too.
        let qmc = js(JsMethod::QuasiMonteCarlo {
            points: audit::AUDIT_QMC_POINTS,
            seed: 11,
        });
        assert!(
            (qmc - reference).abs() < 0.25 * bound,
            "{qmc} vs {reference}"
        );
        eprintln!("reference {reference:.5}, default {default:.5}, quasi-MC {qmc:.5}");
        assert!(
            (default - reference).abs() < 0.25 * bound,
            "{default} vs {reference}"
        );
    }
}
