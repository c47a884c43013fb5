//! Small dense linear algebra for the conditional mixtures: Cholesky factors, regression matrices,
//! Gauss–Hermite nodes and the Bures distance.

use nalgebra::{DMatrix, SymmetricEigen};

/// Row-major sub-matrix of a d×d matrix.
pub fn sub(m: &[f64], d: usize, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |r, c| m[rows[r] * d + cols[c]])
}

/// Lower Cholesky factor, row-major, and log-determinant (the one factorisation of the crate).
pub use crate::linalg::chol;

/// Symmetric square root of a symmetric positive semi-definite matrix.
pub fn sqrtm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let e = SymmetricEigen::new(m.clone());
    let s = e.eigenvalues.map(|x| x.max(0.0).sqrt());
    &e.eigenvectors * DMatrix::from_diagonal(&s) * e.eigenvectors.transpose()
}

/// Squared Bures–Wasserstein distance between the covariance parts:
/// tr(A + B − 2 (A^½ B A^½)^½), clamped at 0 (as POT does).
pub fn bures2(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let ra = sqrtm(a);
    let mid = &ra * b * &ra;
    let mid = (&mid + mid.transpose()) * 0.5;
    let e = SymmetricEigen::new(mid);
    let cross: f64 = e.eigenvalues.iter().map(|x| x.max(0.0).sqrt()).sum();
    (a.trace() + b.trace() - 2.0 * cross).max(0.0)
}

/// Gauss–Hermite nodes and weights for the standard normal (probabilists'), n points, by
/// Golub–Welsch: eigen-decomposition of the Jacobi matrix with off-diagonal √k.
pub fn gauss_hermite(n: usize) -> (Vec<f64>, Vec<f64>) {
    let j = DMatrix::from_fn(n, n, |r, c| {
        if r + 1 == c || c + 1 == r {
            (r.max(c) as f64).sqrt()
        } else {
            0.0
        }
    });
    let e = SymmetricEigen::new(j);
    let mut pts: Vec<(f64, f64)> = (0..n)
        .map(|k| (e.eigenvalues[k], e.eigenvectors[(0, k)].powi(2)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let s: f64 = pts.iter().map(|p| p.1).sum();
    (
        pts.iter().map(|p| p.0).collect(),
        pts.iter().map(|p| p.1 / s).collect(),
    )
}

/// The first `n` points (n ≤ 2^16) of the Owen-scrambled Sobol sequence in `dim` dimensions
/// (scramble `seed`), mapped through the standard normal quantile: quasi-Monte Carlo nodes
/// for E[φ(z)], z ~ N(0, I), each of weight 1/n, row-major n × dim. Deterministic: the same
/// nodes for the same arguments on every machine.
pub fn sobol_normal(n: usize, dim: usize, seed: u32) -> Vec<f64> {
    let mut out = Vec::with_capacity(n * dim);
    for i in 0..n {
        for d in 0..dim {
            // The sequence is f32 on the grid k·2^-24, k < 2^24: the cell centres are in (0, 1).
            let u =
                sobol_burley::sample(i as u32, d as u32, seed) as f64 + 0.5 / (1u64 << 24) as f64;
            out.push(normal_quantile(u));
        }
    }
    out
}

/// The standard normal quantile Φ⁻¹(u) for u in (0, 1): Acklam's rational approximation
/// (relative error below 1.2e-9) polished by one Halley step on Φ(z) = ½ erfc(−z/√2) (libm's
/// erfc, accurate to an ulp in the tails), which leaves it within a few ulp of the true
/// quantile (the step is cubically convergent). Written here because no crate in the build
/// offers it; it runs when a model's nodes are laid out (some 12,000 values per scorer), where
/// the bisection it replaced (64 erfc per value) was 5 % of a `cf-scan score` run on 11,000
/// frames.
pub fn normal_quantile(u: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const LOW: f64 = 0.024_25;
    if !(u > 0.0 && u < 1.0) {
        return if u == 0.0 {
            f64::NEG_INFINITY
        } else if u == 1.0 {
            f64::INFINITY
        } else {
            f64::NAN
        };
    }
    let poly = |c: &[f64], x: f64| c.iter().fold(0.0, |acc, &k| acc * x + k);
    let tail = |p: f64| {
        let q = (-2.0 * p.ln()).sqrt();
        poly(&C, q) / (poly(&D, q) * q + 1.0)
    };
    let z = if u < LOW {
        tail(u)
    } else if u > 1.0 - LOW {
        -tail(1.0 - u)
    } else {
        let q = u - 0.5;
        let r = q * q;
        poly(&A, r) * q / (poly(&B, r) * r + 1.0)
    };
    // Halley: e = Φ(z) − u, t = e / φ(z); z − t / (1 + z·t/2). For z > 0 as (1 − u) − Φ(−z),
    // where Φ(z) itself would round towards 1.
    let e = if z > 0.0 {
        (1.0 - u) - 0.5 * libm::erfc(z * std::f64::consts::FRAC_1_SQRT_2)
    } else {
        0.5 * libm::erfc(-z * std::f64::consts::FRAC_1_SQRT_2) - u
    };
    let t = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * z * z).exp();
    z - t / (1.0 + 0.5 * z * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_moments() {
        for n in 1..=12 {
            let (x, w) = gauss_hermite(n);
            // Exact for polynomials up to degree 2n − 1: E[z^2] = 1, E[z^4] = 3.
            let m2: f64 = x.iter().zip(&w).map(|(x, w)| w * x * x).sum();
            let m4: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(4)).sum();
            if n >= 2 {
                assert!((m2 - 1.0).abs() < 1e-12, "{n}");
            }
            if n >= 3 {
                assert!((m4 - 3.0).abs() < 1e-11, "{n}");
            }
        }
        let (x, w) = gauss_hermite(3);
        assert!((x[2] - 3f64.sqrt()).abs() < 1e-12 && (w[1] - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn normal_quantile_matches_scipy() {
        // scipy.stats.norm.ppf
        for (u, z) in [
            (2.980_232_238_769_531_2e-8, -5.419_983_174_916_869),
            (0.001, -3.090_232_306_167_813_5),
            (0.025, -1.959_963_984_540_054),
            (0.3, -0.524_400_512_708_041),
            (0.5, 0.0),
            (0.8, 0.841_621_233_572_914_3),
            (0.975, 1.959_963_984_540_054),
            (0.999999, 4.753_424_308_817_087),
        ] {
            let got = normal_quantile(u);
            assert!(
                (got - z).abs() < 1e-9 * (1.0 + z.abs()),
                "{u}: {got} against {z}"
            );
        }
    }

    #[test]
    fn normal_quantile_agrees_with_bisection_on_erfc() {
        // The bisection it replaced (64 steps on ½ erfc(−z/√2)) as the reference on the lower
        // half of the grid the Sobol points use (cell centres of 2^-24); the upper half by
        // symmetry, Φ⁻¹(u) = −Φ⁻¹(1 − u) (1 − u exact on the grid), where the bisection
        // itself is off by up to 1e-9: Φ rounds near 1.
        let bisect = |u: f64| {
            let phi = |z: f64| 0.5 * libm::erfc(-z * std::f64::consts::FRAC_1_SQRT_2);
            let (mut lo, mut hi) = (-40.0f64, 40.0f64);
            for _ in 0..64 {
                let mid = 0.5 * (lo + hi);
                if phi(mid) < u {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let cell = 1.0 / (1u64 << 24) as f64;
        let mut worst = 0.0f64;
        for k in (0..1u64 << 24)
            .step_by(4099)
            .chain([0, 1, 2, (1 << 24) - 2, (1 << 24) - 1])
        {
            let u = k as f64 * cell + 0.5 * cell;
            let want = if u < 0.5 { bisect(u) } else { -bisect(1.0 - u) };
            let got = normal_quantile(u);
            worst = worst.max((got - want).abs() / (1.0 + want.abs()));
        }
        assert!(worst < 1e-14, "{worst}");
        assert_eq!(normal_quantile(0.5), 0.0);
        assert_eq!(normal_quantile(0.0), f64::NEG_INFINITY);
        assert!(normal_quantile(1.5).is_nan());
    }

    #[test]
    fn sobol_normal_moments() {
        // 2048 points in 3-D: the means, variances and covariances of the normal to well
        // under a plain Monte Carlo error (1/√2048 = 0.022), all nodes finite and inside ±6.
        let (n, d) = (2048, 3);
        let z = sobol_normal(n, d, 7);
        assert_eq!(z.len(), n * d);
        assert!(z.iter().all(|v| v.is_finite() && v.abs() < 6.0));
        for a in 0..d {
            let mean: f64 = (0..n).map(|i| z[i * d + a]).sum::<f64>() / n as f64;
            assert!(mean.abs() < 2e-3, "mean {a}: {mean}");
            for b in 0..d {
                let c: f64 = (0..n).map(|i| z[i * d + a] * z[i * d + b]).sum::<f64>() / n as f64;
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((c - want).abs() < 5e-3, "cov {a} {b}: {c}");
            }
        }
        assert_eq!(z, sobol_normal(n, d, 7));
        assert_ne!(z, sobol_normal(n, d, 8));
    }

    #[test]
    fn bures_closed_forms() {
        // 1-D: (s1 − s2)².
        let a = DMatrix::from_element(1, 1, 4.0);
        let b = DMatrix::from_element(1, 1, 9.0);
        assert!((bures2(&a, &b) - 1.0).abs() < 1e-12);
        // Commuting: ‖A^½ − B^½‖_F².
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 4.0, 9.0]));
        let b = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 4.0, 1.0]));
        assert!((bures2(&a, &b) - (1.0 + 0.0 + 4.0)).abs() < 1e-12);
        assert!(bures2(&a, &a).abs() < 1e-12);
    }
}
