//! Benchmark: interaction-intensity scoring speed and EM fit time.
//!
//! `cargo run --release --example bench_intensity [-- FRAMES.parquet|pairs_long.csv ... [--model MODEL.json]]`
//! Without inputs it generates a synthetic highD recording. It fits the default model
//! (K = 6) on up to 50,000 windows and times the fit, then scores every frame on one thread
//! under that model, or under `--model` (a file of `cf-scan fit`) when given,
//! (frames/s per core) for w2 alone, js alone (default adaptive quadrature, fixed 3-node
//! quadrature, and the study's Monte Carlo with 256 draws) and both: the best of seven
//! passes, and the median, the cases taking turns. `CF_SCAN_BENCH_CASE=<text>` keeps only the
//! cases whose name contains the text.

use std::time::Instant;

use cf_scan::features::{WindowSpec, training_windows, window_ends, write_cond};
use cf_scan::ingest::{IngestOptions, read_input, resolve};
use cf_scan::intensity::{JsMethod, Scorer, Scratch, Which};
use cf_scan::model::{FitOptions, GmrModel, fit};
use cf_scan::pairs::Pair;

/// Passes over the frames per case.
const REPEATS: usize = 7;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let model = args.iter().position(|a| a == "--model").map(|i| {
        let path = args.get(i + 1).expect("--model needs a file").clone();
        args.drain(i..i + 2);
        GmrModel::read(std::path::Path::new(&path)).expect("model")
    });
    let args: Vec<std::path::PathBuf> = args.into_iter().map(Into::into).collect();
    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-int-")
        .tempdir()
        .expect("temp dir");
    let tmp = scratch.path().to_path_buf();
    let inputs = if args.is_empty() {
        let o = cf_scan::synth::SynthOptions {
            minutes: 10.0,
            ..Default::default()
        };
        cf_scan::synth::generate(&tmp, &o, |_| {}).expect("synth");
        vec![tmp.clone()]
    } else {
        args
    };
    let resolved = resolve(&inputs).expect("inputs");
    let opts = IngestOptions::default();
    let mut pairs: Vec<Pair> = Vec::new();
    for i in &resolved.inputs {
        pairs.extend(read_input(i, &opts).expect("read").pairs);
    }
    let spec = WindowSpec::default();
    let refs: Vec<&Pair> = pairs.iter().collect();
    let mut data = training_windows(&refs, &spec, 0.2);
    data.truncate(50_000 * spec.dim());
    let n = data.len() / spec.dim();
    let t = Instant::now();
    let (g, rep) = fit(&data, spec.dim(), &FitOptions::default()).expect("fit");
    println!(
        "EM fit: {n} windows, K = {}, {} restarts, {} iterations (kept run): {:.2} s on {} threads, mean log-likelihood {:.3}",
        rep.components,
        FitOptions::default().n_init,
        rep.iterations,
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        rep.mean_log_likelihood
    );
    // Scored under the model file when given (its window layout, and its time step).
    let (g, spec, dt) = match &model {
        Some(m) => (m.gmm().expect("model"), m.spec(), m.dt_s),
        None => (g, spec, 0.2),
    };
    if model.is_some() {
        println!("scoring under the given model (K = {})", g.weights.len());
    }
    let mut xs: Vec<f64> = Vec::new();
    for p in &pairs {
        for i in window_ends(p, &spec, dt, false) {
            let mut x = vec![0.0; spec.cond_dim()];
            write_cond(p, &spec, i, &mut x);
            xs.extend(x);
        }
    }
    let frames = xs.len() / spec.cond_dim();
    println!(
        "scoring {frames} frames on one core ({:?} build of the quadrature; CF_SCAN_SIMD=baseline|avx2|avx512 caps it):",
        cf_scan::intensity::Simd::detect()
    );
    let b = spec.blocks();
    let cases: [(&str, JsMethod, Which); 5] = [
        (
            "w2 alone",
            JsMethod::default(),
            Which {
                js: false,
                w2: true,
            },
        ),
        (
            "js alone (adaptive quadrature, default)",
            JsMethod::default(),
            Which {
                js: true,
                w2: false,
            },
        ),
        (
            "js alone (3-node quadrature, no refinement)",
            JsMethod::Quadrature {
                nodes: 3,
                adaptive: false,
            },
            Which {
                js: true,
                w2: false,
            },
        ),
        (
            "js alone (Monte Carlo, 256 draws)",
            JsMethod::MonteCarlo {
                samples: 256,
                seed: 1,
            },
            Which {
                js: true,
                w2: false,
            },
        ),
        (
            "both (default)",
            JsMethod::default(),
            Which { js: true, w2: true },
        ),
    ];
    // This machine is shared and its speed drifts by tens of percent within a minute: the
    // cases take turns, REPEATS rounds of one pass over all frames each, and each reports its
    // best and its median pass.
    // CF_SCAN_BENCH_CASE=<text> keeps only the cases whose name contains it (for profiling).
    let only = std::env::var("CF_SCAN_BENCH_CASE").unwrap_or_default();
    let cases: Vec<_> = cases
        .into_iter()
        .filter(|(name, _, _)| name.contains(only.as_str()))
        .collect();
    let scorers: Vec<Scorer> = cases
        .iter()
        .map(|(_, method, _)| {
            Scorer::new(&g, spec.cond_dim(), b.s_lead, b.a_future, *method).expect("scorer")
        })
        .collect();
    let mut rates = vec![Vec::with_capacity(REPEATS); cases.len()];
    let mut sums = vec![0.0; cases.len()];
    let mut sc = Scratch::default();
    for _ in 0..REPEATS {
        for (i, ((_, _, which), s)) in cases.iter().zip(&scorers).enumerate() {
            let t = Instant::now();
            let mut sum = 0.0;
            for (k, x) in xs.chunks_exact(spec.cond_dim()).enumerate() {
                let r = s.score(x, *which, k as u64, &mut sc);
                sum += if which.js { r.js } else { r.w2 };
            }
            rates[i].push(frames as f64 / t.elapsed().as_secs_f64());
            sums[i] = sum;
        }
    }
    for (i, (name, _, _)) in cases.iter().enumerate() {
        let r = &mut rates[i];
        r.sort_by(f64::total_cmp);
        println!(
            "  {name:45} {:>9.0} frames/s per core (median {:.0}; checksum {:.4})",
            r[REPEATS - 1],
            r[REPEATS / 2],
            sums[i]
        );
    }
    drop(scratch);
}
