//! Replays the fuzzers' kept corpus (`fuzz/corpus.tar.zst`, `corpus/<target>/`) and every input
//! that ever made a target fail (`fuzz/regressions/<target>/`) through the same functions the fuzzers run
//! (`cf_scan::fuzzing`): each must return without panicking, with errors that name the file.

use std::path::{Path, PathBuf};

/// `fuzz/` of the checkout under test. Read when the test runs (cargo sets CARGO_MANIFEST_DIR
/// for it), not baked in when it is built: a test binary that a shared target directory reuses
/// from another clone would otherwise read that clone's files, or fail where it is gone.
fn fuzz_dir() -> PathBuf {
    PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| ".".into())).join("fuzz")
}

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.file_name().is_none_or(|n| n != "README.md"))
        .collect();
    v.sort();
    v
}

/// The kept corpus of `target`: the files `corpus/<target>/*` of fuzz/corpus.tar.zst.
fn corpus(target: &str) -> Vec<(String, Vec<u8>)> {
    let path = fuzz_dir().join("corpus.tar.zst");
    let file = std::fs::File::open(&path).expect("fuzz/corpus.tar.zst");
    let mut tar = tar::Archive::new(zstd::Decoder::new(file).unwrap());
    let prefix = format!("corpus/{target}/");
    let mut v = Vec::new();
    for e in tar.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().display().to_string();
        if name.starts_with(&prefix) && e.header().entry_type().is_file() {
            let mut data = Vec::new();
            std::io::Read::read_to_end(&mut e, &mut data).unwrap();
            v.push((name, data));
        }
    }
    v
}

fn replay(target: &str) {
    let root = fuzz_dir();
    let mut all = corpus(target);
    assert!(
        all.len() >= 10,
        "fuzz/corpus.tar.zst holds {} inputs of {target}: the corpus of every target is kept",
        all.len()
    );
    let n_corpus = all.len();
    for p in inputs(&root.join("regressions").join(target)) {
        all.push((p.display().to_string(), std::fs::read(&p).unwrap()));
    }
    let mut failed = Vec::new();
    for (name, data) in &all {
        let r = std::panic::catch_unwind(|| cf_scan::fuzzing::run(target, data));
        if r.is_err() {
            failed.push(name.clone());
        }
    }
    cf_scan::fuzzing::remove_scratch();
    assert!(
        failed.is_empty(),
        "{target}: {} of {} inputs fail (reproduce: fuzz/run.sh builds the target; run its binary on the file):\n{}",
        failed.len(),
        all.len(),
        failed.join("\n")
    );
    eprintln!(
        "{target}: {n_corpus} corpus inputs and {} regressions replayed",
        all.len() - n_corpus
    );
}

#[test]
fn every_target_has_a_replay() {
    let mut names: Vec<&str> = cf_scan::fuzzing::TARGETS.to_vec();
    names.sort();
    let mut bins: Vec<String> = inputs(&fuzz_dir().join("fuzz_targets"))
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .collect();
    bins.sort();
    assert_eq!(
        bins, names,
        "fuzz/fuzz_targets/ and cf_scan::fuzzing::TARGETS differ"
    );
}

#[test]
fn mcap() {
    replay("mcap");
}

#[test]
fn fleet() {
    replay("fleet");
}

#[test]
fn highd() {
    replay("highd");
}

#[test]
fn pair_table() {
    replay("pair_table");
}

#[test]
fn parquet() {
    replay("parquet");
}

#[test]
fn config() {
    replay("config");
}
