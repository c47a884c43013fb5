//! Benchmark: closed-loop simulation steps per second with online soft switching (the
//! intensity computed inside the loop at every step), in release.
//!
//! `cargo run --release --example bench_simulate [-- PAIRS RUNS]` (default 20 pairs × 20 runs,
//! the study's setting): generates a 5-minute synthetic highD recording, fits the default model
//! (K = 6) on it, and simulates π_soft (switching on js, then on w2) and, for reference, a fixed
//! policy without the intensity, on one thread and on all threads.

use std::time::Instant;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, LogNormal};

use cf_scan::control::idm::Idm;
use cf_scan::control::policy::Policy;
use cf_scan::control::simulate::{Policies, Score, SimOptions, Strategy, simulate_pair};
use cf_scan::features::WindowSpec;
use cf_scan::ingest::{IngestOptions, read_input, resolve};
use cf_scan::intensity::table::score_pair;
use cf_scan::intensity::{JsMethod, Scorer, Scratch, Which};
use cf_scan::model::{FitOptions, train};
use cf_scan::synth::{SynthOptions, generate};

/// A posterior stand-in: 1000 log-normal draws around `centre` (the loop's cost does not
/// depend on how the draws were made).
fn posterior(centre: [f64; 5], seed: u64) -> Policy {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let d = LogNormal::new(0.0, 0.1).expect("valid");
    Policy {
        source: "bench".into(),
        draws: (0..1000)
            .map(|_| Idm::new(centre.map(|c| c * d.sample(&mut rng))))
            .collect(),
        sigma: vec![0.2; 1000],
        sampling: None,
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n_pairs: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    let runs: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-sim-")
        .tempdir()
        .expect("temp dir");
    let tmp = scratch.path().to_path_buf();
    let data = tmp.join("data");
    generate(
        &data,
        &SynthOptions {
            minutes: 5.0,
            ..Default::default()
        },
        |_| {},
    )
    .expect("synth");
    let opts = IngestOptions::default();
    let mut pairs = Vec::new();
    for input in resolve(std::slice::from_ref(&data)).expect("inputs").inputs {
        pairs.extend(read_input(&input, &opts).expect("read").pairs);
    }
    drop(scratch);
    let spec = WindowSpec::default();
    let dt = 0.2;
    let (model, _) = train(
        &pairs,
        spec,
        dt,
        &FitOptions {
            components: 6,
            ..Default::default()
        },
        &[6],
        &[],
    )
    .expect("fit");
    let scorer = Scorer::for_model(&model, JsMethod::default()).expect("scorer");
    // The study's test pairs are 50 s or more: take the longest.
    pairs.sort_by_key(|p| std::cmp::Reverse(p.samples.len()));
    pairs.truncate(n_pairs);
    // I0: the 97th percentile of the human frames' js (the interactive 3 % threshold), and
    // likewise for w2.
    let mut sc = Scratch::default();
    let (mut js, mut w2) = (Vec::new(), Vec::new());
    for p in &pairs {
        let s = score_pair(
            &scorer,
            p,
            &spec,
            dt,
            Which { js: true, w2: true },
            false,
            &mut sc,
        );
        js.extend(s.js);
        w2.extend(s.w2);
    }
    let q97 = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[(0.97 * (v.len() - 1) as f64) as usize]
    };
    let (i0_js, i0_w2) = (q97(&mut js), q97(&mut w2));
    let int = posterior([30.0, 3.0, 1.6, 1.0, 2.0], 1);
    let non = posterior([33.0, 2.0, 1.2, 1.5, 1.7], 2);
    let pols = Policies {
        int: &int,
        non: &non,
        rand: &non,
    };
    let samples: usize = pairs.iter().map(|p| p.samples.len()).sum();
    println!(
        "{} pairs ({samples} samples, {:.0} s of driving), {runs} runs each, K = {}; I0 js {i0_js:.4} nats, w2 {i0_w2:.4} m/s²",
        pairs.len(),
        samples as f64 * dt,
        model.weights.len()
    );
    let bench = |strategy: Strategy, score: Score, i0: f64, threads: usize| -> f64 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let o = SimOptions {
            runs,
            seed: 0,
            i0,
            beta: i0 / 4.0,
            score,
            keep_runs: 0,
        };
        let t = Instant::now();
        let steps: usize = pool.install(|| {
            pairs
                .iter()
                .map(|p| {
                    let s = simulate_pair(p, &pols, &scorer, &spec, dt, &[strategy], &o)
                        .expect("simulate");
                    s.total_steps()
                })
                .sum()
        });
        steps as f64 / t.elapsed().as_secs_f64()
    };
    let all = rayon::current_num_threads();
    for (name, strategy, score, i0) in [
        ("π_soft, online js", Strategy::Soft, Score::Js, i0_js),
        ("π_soft, online w2", Strategy::Soft, Score::W2, i0_w2),
        ("π_non, no intensity", Strategy::Non, Score::Js, i0_js),
    ] {
        let one = bench(strategy, score, i0, 1);
        let many = bench(strategy, score, i0, all);
        println!(
            "{name:<22} {one:>10.0} steps/s on 1 thread, {many:>10.0} steps/s on {all} threads ({:.2} µs per step per thread)",
            1e6 / one
        );
    }
}
