//! Bayesian IDM calibration recovers known parameters from simulated data.

use cf_scan::control::calibrate::{NAMES, NutsOptions, Prior, Row, calibrate, simulate_rows};
use cf_scan::control::idm::Idm;

const TRUTH: [f64; 5] = [30.0, 2.5, 1.3, 1.2, 2.0];
const SIGMA: f64 = 0.2;

fn simulate(n: usize, seed: u64) -> Vec<Row> {
    simulate_rows(&Idm::new(TRUTH), SIGMA, n, seed)
}

fn truth(q: usize) -> f64 {
    if q < 5 { TRUTH[q] } else { SIGMA }
}

#[test]
fn posterior_intervals_cover_the_truth_and_chains_converge() {
    let rows = simulate(2000, 1);
    let cal = calibrate(&rows, &Prior::default(), &NutsOptions::default()).unwrap();
    // The noise actually drawn: the posterior of sigma should sit on it.
    let m = Idm::new(TRUTH);
    let realised = (rows
        .iter()
        .map(|r| ((r.v_next - r.v) / 0.2 - m.accel(r.v, r.dv, r.gap)).powi(2))
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    let s = &cal.diagnostics[5];
    assert!(
        s.q05 <= realised && realised <= s.q95,
        "sigma 90 % [{}, {}] vs realised {realised}",
        s.q05,
        s.q95
    );
    for (q, d) in cal.diagnostics.iter().enumerate().take(5) {
        assert!(d.rhat < 1.01, "{}: R-hat {}", NAMES[q], d.rhat);
        assert!(cal.diagnostics[5].rhat < 1.01);
        assert!(d.ess_bulk > 400.0, "{}: ESS {}", NAMES[q], d.ess_bulk);
        assert!(
            d.q05 <= truth(q) && truth(q) <= d.q95,
            "{}: 90 % [{}, {}] misses {}",
            NAMES[q],
            d.q05,
            d.q95,
            truth(q)
        );
    }
    assert_eq!(cal.draws[0].len(), 4 * 1000);
    assert_eq!(cal.divergences, 0);
}

#[test]
fn ninety_percent_intervals_cover_about_ninety_percent_of_the_time() {
    // 10 data sets × 6 quantities: coverage of the 90 % intervals is binomial(60, 0.9) if the
    // posterior is calibrated; fewer than 46 covered would be 4 standard deviations out.
    let o = NutsOptions {
        chains: 2,
        tune: 400,
        draws: 400,
        ..Default::default()
    };
    let mut covered = 0;
    for seed in 0..10 {
        let cal = calibrate(
            &simulate(300, 100 + seed),
            &Prior::default(),
            &NutsOptions { seed, ..o.clone() },
        )
        .unwrap();
        for (q, d) in cal.diagnostics.iter().enumerate() {
            covered += usize::from(d.q05 <= truth(q) && truth(q) <= d.q95);
        }
    }
    assert!(covered >= 46, "{covered} of 60 intervals cover the truth");
}
