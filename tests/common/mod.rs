//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the cf-scan binary.
pub fn cf_scan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(args)
        .output()
        .expect("run cf-scan")
}

/// A small synthetic highD directory (one recording of `minutes`), generated once per call.
pub fn synth_dir(dir: &Path, minutes: f64, seed: u64) -> PathBuf {
    let data = dir.join("data");
    let opts = cf_scan::synth::SynthOptions {
        recordings: 1,
        minutes,
        seed,
        lanes: 3,
    };
    cf_scan::synth::generate(&data, &opts, |_| {}).expect("synth");
    data
}

/// Files in `dir` (names), sorted.
pub fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}
