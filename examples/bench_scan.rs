//! Benchmark: a whole `cf-scan scan` of one synthetic highD recording, time per stage.
//!
//! Run with `cargo run --release --example bench_scan [-- MINUTES]` (default 15, about the size
//! of one real highD recording). It generates the recording in a temporary directory, scans it
//! with the defaults of `cf-scan scan` (K = 6 fitted on 200 pairs, adaptive-quadrature js and
//! w2, subsets 3/10/30 % per pair, 20 + 20 review pairs) and prints each stage's wall time and
//! share, and frames/s of the scoring stage on all threads and per thread.

use std::time::Instant;

use cf_scan::features::WindowSpec;
use cf_scan::ingest::IngestOptions;
use cf_scan::intensity::JsMethod;
use cf_scan::model::FitOptions;
use cf_scan::sample::Per;
use cf_scan::scan::{BinOptions, By, ModelSource, Quiet, ReviewChoice, ScanOptions, scan};
use cf_scan::synth::{SynthOptions, generate};

fn main() {
    let minutes: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(15.0);
    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-scan-")
        .tempdir()
        .expect("temp dir");
    let tmp = scratch.path().to_path_buf();
    let data = tmp.join("data");
    let t = Instant::now();
    generate(
        &data,
        &SynthOptions {
            minutes,
            ..Default::default()
        },
        |_| {},
    )
    .expect("synth");
    println!(
        "synthetic recording of {minutes} min generated in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let opts = ScanOptions {
        ingest: IngestOptions::default(),
        model: ModelSource::Fit {
            spec: WindowSpec::default(),
            options: FitOptions::default(),
            ks: vec![6],
            train_pairs: 200,
        },
        js: JsMethod::default(),
        fractions: vec![3.0, 10.0, 30.0],
        per: Per::Pair,
        by: By::Js,
        seed: 0,
        bins: BinOptions::default(),
        review: ReviewChoice::TopAndRandom(20),
        review_exclude_flagged: false,
        force: false,
    };
    let t = Instant::now();
    let r = scan(&[data], &tmp.join("scan"), &opts, &Quiet).expect("scan");
    let total = t.elapsed().as_secs_f64();
    let s = &r.summary;
    println!(
        "{} pairs, {} frames, {} scored, {} threads",
        s["pairs"], s["frames"], s["scoring"]["scored_frames"], s["scoring"]["threads"]
    );
    println!("{:<12} {:>9} {:>7}", "stage", "seconds", "share");
    if let Some(st) = s["stages_seconds"].as_object() {
        for (k, v) in st.iter().filter(|(k, _)| *k != "total") {
            let v = v.as_f64().unwrap_or(0.0);
            println!("{k:<12} {v:>9.3} {:>6.1}%", 100.0 * v / total);
        }
    }
    println!("{:<12} {total:>9.3}", "total");
    let fps = s["scoring"]["frames_per_second"].as_f64().unwrap_or(0.0);
    let threads = s["scoring"]["threads"].as_f64().unwrap_or(1.0);
    println!(
        "scoring: {fps:.0} frames/s ({:.0} per thread); whole scan: {:.0} frames/s",
        fps / threads,
        s["frames"].as_f64().unwrap_or(0.0) / total
    );
    drop(scratch);
}
