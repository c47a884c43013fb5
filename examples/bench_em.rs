//! Benchmark: the EM fit against scikit-learn's `GaussianMixture`, side by side.
//!
//! `cargo run --release --example bench_em [-- INPUTS... | --seeds 1,5] [--minutes M]
//!  [--train-pairs N] [--repeats R] [--python PY]`
//!
//! The windows are those `cf-scan fit` and `cf-scan scan` train on: the study's windows (h = 5,
//! f = 3 at 5 Hz, D = 23) of `--train-pairs` (default 200, as the CLI) pairs drawn with seed 0.
//! Without inputs it generates one recording of `--minutes` (default 15, the demo's) per seed
//! of `--seeds` (default 1,5). For each set of windows it fits the default model (K = 6,
//! 3 restarts, tolerance 1e-4 nats per window, `reg_covar` 1e-6, at most 300 iterations) on
//! all rayon threads, then runs `tests/py/bench_em.py` (scikit-learn, full covariances, the
//! same K, restarts, tolerance, `reg_covar` and iteration limit, BLAS limited to the same
//! number of threads) on the same windows, `--repeats` times each (default 1), taking turns.
//! Prints the best time of each, the mean log-likelihood per window (physical units) of each
//! fitted model and the ratios. `--python` (default `python3`) must have scikit-learn,
//! threadpoolctl and NumPy; the bench fails when it cannot run the baseline.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use cf_scan::features::{WindowSpec, training_windows};
use cf_scan::ingest::{IngestOptions, read_input, resolve};
use cf_scan::model::{FitOptions, PairReservoir, fit};
use cf_scan::pairs::Pair;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut take = |flag: &str| {
        args.iter().position(|a| a == flag).map(|i| {
            let v = args
                .get(i + 1)
                .unwrap_or_else(|| panic!("{flag} needs a value"))
                .clone();
            args.drain(i..i + 2);
            v
        })
    };
    let seeds: Vec<u64> = take("--seeds")
        .unwrap_or_else(|| "1,5".into())
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("--seeds: numbers separated by commas")
        })
        .collect();
    let minutes: f64 = take("--minutes").map_or(15.0, |v| v.parse().expect("--minutes"));
    let train_pairs: usize =
        take("--train-pairs").map_or(200, |v| v.parse().expect("--train-pairs"));
    let repeats: usize = take("--repeats").map_or(1, |v| v.parse().expect("--repeats"));
    let python = take("--python").unwrap_or_else(|| "python3".into());
    // Removed when dropped, also when the bench fails (a recording is 250 MB).
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-em-")
        .tempdir()
        .expect("temp dir");
    let tmp = scratch.path().to_path_buf();

    // (name, input directories or files)
    let sets: Vec<(String, Vec<PathBuf>)> = if args.is_empty() {
        seeds
            .iter()
            .map(|&seed| {
                let dir = tmp.join(format!("synth-{seed}"));
                let o = cf_scan::synth::SynthOptions {
                    minutes,
                    seed,
                    ..Default::default()
                };
                cf_scan::synth::generate(&dir, &o, |_| {}).expect("synth");
                (format!("generated, seed {seed}, {minutes} min"), vec![dir])
            })
            .collect()
    } else {
        vec![(args.join(" "), args.iter().map(PathBuf::from).collect())]
    };

    let spec = WindowSpec::default();
    let dt = 0.2;
    let opts = FitOptions::default();
    let threads = rayon::current_num_threads();
    println!(
        "EM fit, K = {}, {} restarts, tol {:e}, reg_covar {:e}, max_iter {}, {threads} threads, best of {repeats}",
        opts.components, opts.n_init, opts.tol, opts.reg_covar, opts.max_iter
    );
    println!(
        "| windows | data | cf-scan s | cf-scan mean ll | cf-scan iters | sklearn s | sklearn mean ll | sklearn iters | sklearn / cf-scan |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, inputs) in &sets {
        let resolved = resolve(inputs).expect("inputs");
        let mut reservoir = PairReservoir::new(train_pairs, spec, dt, 0);
        for i in &resolved.inputs {
            let read = read_input(i, &IngestOptions::default()).expect("read");
            for p in &read.pairs {
                reservoir.offer(p);
            }
        }
        let pairs: Vec<Pair> = reservoir.into_pairs();
        let refs: Vec<&Pair> = pairs.iter().collect();
        let data = training_windows(&refs, &spec, dt);
        let d = spec.dim();
        let n = data.len() / d;
        let npy = tmp.join("windows.npy");
        write_npy(&npy, &data, n, d);

        let mut ours: Option<(f64, f64, usize)> = None;
        let mut theirs: Option<(f64, f64, usize)> = None;
        for _ in 0..repeats {
            let t = Instant::now();
            let (_, rep) = fit(&data, d, &opts).expect("fit");
            let s = t.elapsed().as_secs_f64();
            if ours.is_none_or(|o| s < o.0) {
                ours = Some((s, rep.mean_log_likelihood, rep.iterations));
            }
            let sk = sklearn(&python, &npy, &opts, threads);
            if theirs.is_none_or(|o| sk.0 < o.0) {
                theirs = Some(sk);
            }
        }
        let (o, s) = (ours.expect("ran"), theirs.expect("ran"));
        println!(
            "| {n} | {name} | {:.2} | {:.4} | {} | {:.2} | {:.4} | {} | {:.1}x |",
            o.0,
            o.1,
            o.2,
            s.0,
            s.1,
            s.2,
            s.0 / o.0
        );
    }
    drop(scratch);
}

/// Times scikit-learn on the windows in `npy`: (seconds, mean log-likelihood, iterations).
fn sklearn(python: &str, npy: &Path, opts: &FitOptions, threads: usize) -> (f64, f64, usize) {
    let root = std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| ".".into());
    let script = Path::new(&root).join("tests/py/bench_em.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(npy)
        .args(["--k", &opts.components.to_string()])
        .args(["--n-init", &opts.n_init.to_string()])
        .args(["--tol", &opts.tol.to_string()])
        .args(["--reg-covar", &opts.reg_covar.to_string()])
        .args(["--max-iter", &opts.max_iter.to_string()])
        .args(["--threads", &threads.to_string()])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    assert!(
        out.status.success(),
        "the scikit-learn baseline failed ({python} {}): {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("bench_em.py prints one JSON line");
    (
        v["seconds"].as_f64().expect("seconds"),
        v["mean_log_likelihood"]
            .as_f64()
            .expect("mean_log_likelihood"),
        v["n_iter"].as_u64().expect("n_iter") as usize,
    )
}

/// A NumPy `.npy` file (format 1.0, little-endian f64, C order) of `n` × `d` values.
fn write_npy(path: &Path, data: &[f64], n: usize, d: usize) {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n}, {d}), }}");
    // Magic (6) + version (2) + length (2) + header + newline, padded to a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("npy"));
    f.write_all(b"\x93NUMPY\x01\x00").expect("npy");
    f.write_all(&(header.len() as u16).to_le_bytes())
        .expect("npy");
    f.write_all(header.as_bytes()).expect("npy");
    for v in data {
        f.write_all(&v.to_le_bytes()).expect("npy");
    }
    f.flush().expect("npy");
}
