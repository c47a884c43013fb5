//! The builds of the quadrature's node loops (`kernels`, `quadrature`) and the choice
//! between them at run time.

use super::mixture::MixtureScorer;
use super::rules::Quad;
use super::scorer::Scratch;

pub use crate::simd::Simd;

impl MixtureScorer {
    /// One level's JS: the rule `quad` over every component of f and g, in the widest build
    /// of the node loops that the CPU runs (`quadrature`). Returns the bounded estimate
    /// (clamped to [0, ln 2]) and the Hershey–Olsen estimate at the same nodes (unclamped; −∞
    /// where a density underflows). Every build gives the same bits (see [`Simd`]).
    pub(super) fn js_quadrature(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        js_quadrature_in(self.simd, self, quad, sc)
    }
}

crate::simd::simd_builds! {
    fn js_quadrature_in(m: &MixtureScorer, quad: &Quad, sc: &mut Scratch) -> (f64, f64) = MixtureScorer::js_quadrature_body;
}

#[cfg(test)]
mod tests {
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    use super::Simd;
    use crate::intensity::{JsMethod, MixtureScorer, Scratch, Which};

    #[test]
    fn vector_and_baseline_builds_agree_bit_for_bit() {
        // Random 3-D mixtures (K = 4) with fixed covariances, one of f's components narrow
        // (sources it lies in go to the randomised level, `rqmc`); the AVX2 and AVX-512 builds
        // (where the CPU has them) against the baseline build of the same code.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut cov = |s: f64| {
            let a: Vec<f64> = (0..9).map(|_| rng.random::<f64>() - 0.5).collect();
            let mut c = vec![0.0; 9];
            for i in 0..3 {
                for j in 0..3 {
                    c[i * 3 + j] = (0..3).map(|k| a[i * 3 + k] * a[j * 3 + k]).sum::<f64>()
                        + if i == j { s } else { 0.0 };
                }
            }
            c
        };
        let mut cf: Vec<Vec<f64>> = (0..4).map(|i| cov(0.05 * (i + 1) as f64)).collect();
        cf[0].iter_mut().for_each(|v| *v *= 0.004);
        let cg: Vec<Vec<f64>> = (0..4).map(|i| cov(0.2 / (i + 1) as f64)).collect();
        let mut base = MixtureScorer::new(&cf, &cg, 3, JsMethod::default()).unwrap();
        base.simd = Simd::Baseline;
        let builds: Vec<MixtureScorer> = Simd::supported()
            .into_iter()
            .skip(1)
            .map(|simd| MixtureScorer {
                simd,
                ..base.clone()
            })
            .collect();
        eprintln!(
            "builds checked against the baseline: {:?}",
            Simd::supported()
        );
        let mut sc = Scratch::default();
        let which = Which {
            js: true,
            w2: false,
        };
        let mut randomised = 0;
        for _ in 0..200 {
            let w = |rng: &mut Xoshiro256PlusPlus| {
                let v: Vec<f64> = (0..4).map(|_| rng.random::<f64>().powi(3) + 1e-9).collect();
                let t: f64 = v.iter().sum();
                v.into_iter().map(|x| x / t).collect::<Vec<f64>>()
            };
            let (wf, wg) = (w(&mut rng), w(&mut rng));
            let mf: Vec<f64> = (0..12).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            let mg: Vec<f64> = (0..12).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            let b = base.score(&wf, &mf, &wg, &mg, which, 0, &mut sc).js;
            randomised += sc.randomised.contains(&true) as usize;
            for fast in &builds {
                let a = fast.score(&wf, &mf, &wg, &mg, which, 0, &mut sc).js;
                assert_eq!(a.to_bits(), b.to_bits(), "{:?}: {a} vs {b}", fast.simd);
            }
            assert!((0.0..=std::f64::consts::LN_2).contains(&b));
        }
        assert!(
            randomised > 50,
            "{randomised} of 200 frames went to the randomised level"
        );
    }
}
