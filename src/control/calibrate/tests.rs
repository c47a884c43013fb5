//! Unit tests of `control::calibrate`.

use super::*;

#[test]
fn normal_quantiles() {
    assert!(norm_ppf(0.5).abs() < 1e-12);
    assert!((norm_ppf(0.975) - 1.959_963_984_540_054).abs() < 1e-8);
    assert!((norm_ppf(0.001) + 3.090_232_306_167_813_5).abs() < 1e-8);
}

#[test]
fn diagnostics_of_independent_chains() {
    // Four chains of i.i.d. normals: R-hat ≈ 1, ESS ≈ the number of draws.
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let chains: Vec<Vec<f64>> = (0..4)
        .map(|_| (0..1000).map(|_| StandardNormal.sample(&mut rng)).collect())
        .collect();
    let all: Vec<f64> = chains.concat();
    let d = diagnose(&chains, &all);
    assert!((d.rhat - 1.0).abs() < 0.01, "{}", d.rhat);
    assert!(d.ess_bulk > 3000.0 && d.ess_bulk < 5000.0, "{}", d.ess_bulk);
    // A chain stuck elsewhere shows in R-hat.
    let mut bad = chains.clone();
    bad[0].iter_mut().for_each(|x| *x += 3.0);
    let d = diagnose(&bad, &bad.concat());
    assert!(d.rhat > 1.1, "{}", d.rhat);
}

#[test]
fn gradient_of_the_log_density() {
    let rows: Vec<Row> = (0..50)
        .map(|i| {
            let v = 10.0 + 0.3 * i as f64;
            Row {
                v,
                dv: (i % 7) as f64 - 3.0,
                gap: 15.0 + i as f64,
                v_next: v + 0.05 * ((i % 5) as f64 - 2.0),
            }
        })
        .collect();
    let post = Posterior {
        rows: std::sync::Arc::new(rows),
        prior: Prior::default(),
        dt: 0.2,
    };
    let z = [0.1, -0.2, 0.05, 0.2, -0.1, (0.4f64).ln()];
    let mut g = [0.0; 6];
    post.eval(&z, &mut g);
    for i in 0..6 {
        let mut zp = z;
        zp[i] += 1e-6;
        let mut zm = z;
        zm[i] -= 1e-6;
        let mut tmp = [0.0; 6];
        let fd = (post.eval(&zp, &mut tmp) - post.eval(&zm, &mut tmp)) / 2e-6;
        assert!(
            (g[i] - fd).abs() < 1e-4 * fd.abs().max(1.0),
            "{i}: {} vs {fd}",
            g[i]
        );
    }
}
