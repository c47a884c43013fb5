//! Benchmark: highD `tracks.csv` ingestion and pair extraction speed.
//!
//! Run with `cargo run --release --example bench_ingest [-- MINUTES]`. It generates one
//! synthetic highD recording (default 15 minutes, about the size of a real one) in a temporary
//! directory, then times, best of three runs: reading `NN_tracks.csv` with its meta files
//! (polars CSV with an explicit schema plus the per-vehicle index), and extracting pairs with
//! both rule sets. Prints MB/s and frames/s (a frame is one row of tracks.csv, one vehicle at one
//! 25 Hz instant).

use std::time::Instant;

use cf_scan::ingest::highd::extract::extract;
use cf_scan::ingest::highd::{Recording, RecordingFiles};
use cf_scan::pairs::{ExtractOptions, Rules};
use cf_scan::synth::{SynthOptions, generate};

fn main() {
    let minutes: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(15.0);
    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-")
        .tempdir()
        .expect("temp dir");
    let tmp = scratch.path().to_path_buf();
    let t0 = Instant::now();
    let recs = generate(
        &tmp,
        &SynthOptions {
            minutes,
            ..Default::default()
        },
        |_| {},
    )
    .expect("synth");
    let gen_s = t0.elapsed().as_secs_f64();
    let files = RecordingFiles::from_tracks(&recs[0].tracks).expect("files");
    let bytes = std::fs::metadata(&files.tracks).expect("size").len() as f64;
    println!(
        "synthetic recording: {minutes} min, {} vehicles, {} rows, {:.1} MB tracks.csv (generated in {gen_s:.2} s)",
        recs[0].vehicles,
        recs[0].rows,
        bytes / 1e6
    );
    let mut best_read = f64::INFINITY;
    let mut rec = None;
    for _ in 0..3 {
        let t = Instant::now();
        let r = Recording::read(&files).expect("read");
        best_read = best_read.min(t.elapsed().as_secs_f64());
        rec = Some(r);
    }
    let rec = rec.expect("read once");
    let rows = rec.tracks.len() as f64;
    println!(
        "read tracks.csv + meta: {:.3} s  ->  {:.1} MB/s, {:.2} M frames/s",
        best_read,
        bytes / 1e6 / best_read,
        rows / 1e6 / best_read
    );
    for rules in [Rules::Corrected, Rules::Historical] {
        let opts = ExtractOptions {
            rules,
            ..Default::default()
        };
        let mut best = f64::INFINITY;
        let mut pairs = 0;
        for _ in 0..3 {
            let t = Instant::now();
            let (p, _) = extract(&rec, &opts).expect("extract");
            best = best.min(t.elapsed().as_secs_f64());
            pairs = p.len();
        }
        println!(
            "extract pairs ({}): {:.3} s  ->  {:.2} M frames/s, {pairs} pairs",
            rules.name(),
            best,
            rows / 1e6 / best
        );
        let total = best_read + best;
        println!(
            "  read + extract: {:.1} MB/s, {:.2} M frames/s",
            bytes / 1e6 / total,
            rows / 1e6 / total
        );
    }
    drop(scratch);
}
