//! Benchmark: NUTS draws per second for a pooled IDM calibration on 10,000 samples.
//!
//! `cargo run --release --example bench_calibrate [-- ROWS]`: simulates rows from a known IDM
//! with Gaussian acceleration noise (σ = 0.2 m/s²), runs 4 chains × (1000 tune + 1000 draws) on
//! all cores, and prints draws/s, gradient evaluations are inside; also bulk ESS per second.

use cf_scan::control::calibrate::{NAMES, NutsOptions, Prior, calibrate, simulate_rows};
use cf_scan::control::idm::Idm;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10_000);
    let truth = [30.0, 2.5, 1.3, 1.2, 2.0];
    let rows = simulate_rows(&Idm::new(truth), 0.2, n, 3);
    let o = NutsOptions::default();
    let cal = calibrate(&rows, &Prior::default(), &o).expect("calibration");
    let total = (o.chains as u64 * (o.tune + o.draws)) as f64;
    println!(
        "{n} rows, {} chains × ({} tune + {} draws) on {} threads: {:.2} s, {:.0} draws/s (all chains, tuning included), {} divergences",
        o.chains,
        o.tune,
        o.draws,
        rayon::current_num_threads(),
        cal.seconds,
        total / cal.seconds,
        cal.divergences
    );
    for (q, d) in cal.diagnostics.iter().enumerate() {
        println!(
            "  {:>6}: median {:8.3} (true {:6.3}), R-hat {:.4}, bulk ESS {:6.0} ({:.0}/s)",
            NAMES[q],
            d.q50,
            if q < 5 { truth[q] } else { 0.2 },
            d.rhat,
            d.ess_bulk,
            d.ess_bulk / cal.seconds
        );
    }
}
