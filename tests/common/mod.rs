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
    synth_recordings(dir, 1, minutes, seed)
}

/// `dir/data`: `recordings` synthetic highD recordings of `minutes` each, three lanes.
pub fn synth_recordings(dir: &Path, recordings: usize, minutes: f64, seed: u64) -> PathBuf {
    let data = dir.join("data");
    let opts = cf_scan::synth::SynthOptions {
        recordings,
        minutes,
        seed,
        lanes: 3,
        ..Default::default()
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

/// The rows of a scores table: (pair_id, frame, js, w2).
pub fn read_scores(path: &Path) -> Vec<(String, i64, f64, f64)> {
    use arrow::array::{Array, Float64Array, Int64Array, StringArray};
    let mut rows = Vec::new();
    for b in cf_scan::io::read_batches(path).unwrap() {
        let col = |n: &str| {
            b.column_by_name(n)
                .unwrap_or_else(|| panic!("no column {n}"))
        };
        let id = col("pair_id")
            .as_any()
            .downcast_ref::<StringArray>()
            .unwrap();
        let fr = col("frame").as_any().downcast_ref::<Int64Array>().unwrap();
        let js = col("js").as_any().downcast_ref::<Float64Array>().unwrap();
        let w2 = col("w2").as_any().downcast_ref::<Float64Array>().unwrap();
        for i in 0..b.num_rows() {
            rows.push((
                id.value(i).to_string(),
                fr.value(i),
                js.value(i),
                w2.value(i),
            ));
        }
    }
    rows
}

/// Fits a small model (`k` components, one k-means++ run) on `data` into `model`.
pub fn fit_small_model(data: &Path, model: &Path, k: usize) {
    let k = k.to_string();
    let o = cf_scan(&[
        "fit",
        data.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--components",
        &k,
        "--n-init",
        "1",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Files under `dir`, relative, sorted.
pub fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// The summary without what depends on time and place.
pub fn summary(dir: &Path) -> serde_json::Value {
    let mut s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let o = s.as_object_mut().unwrap();
    o.remove("stages_seconds");
    o.remove("output_dir");
    o["scoring"]
        .as_object_mut()
        .unwrap()
        .remove("frames_per_second");
    // The recording's bytes hold its id and the time it was written.
    for f in o["files"].as_array_mut().unwrap() {
        if f["file"] == "review.rrd" {
            f.as_object_mut().unwrap().remove("bytes");
        }
    }
    s
}

pub fn same_outputs(single: &Path, merged: &Path, what: &str) {
    let names = files(single);
    assert_eq!(names, files(merged), "{what}: file lists");
    for n in &names {
        let n = n.to_str().unwrap();
        match n {
            "summary.json" => assert_eq!(summary(single), summary(merged), "{what}: {n}"),
            // The recording holds its id and write time; its pairs are in the summary.
            "review.rrd" => {}
            _ => assert!(
                std::fs::read(single.join(n)).unwrap() == std::fs::read(merged.join(n)).unwrap(),
                "{what}: {n} differs"
            ),
        }
    }
}
