//! Faults lose nothing: `kill -9` at many moments of `scan`, `convert`, `study` and `pairs`
//! leaves the output as it was before or complete; a full disk and a read-only output give a
//! clear error and leave nothing behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// Every path under `dir`, relative, sorted (directories end in `/`), and each file's size.
fn tree(dir: &Path) -> Vec<(String, u64)> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<(String, u64)>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            if p.is_dir() {
                out.push((format!("{rel}/"), 0));
                walk(root, &p, out);
            } else {
                out.push((rel, std::fs::metadata(&p).unwrap().len()));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn names(v: &[(String, u64)]) -> Vec<&str> {
    v.iter().map(|(n, _)| n.as_str()).collect()
}

/// Runs `args` (with `{out}` replaced), killed with SIGKILL after `after` unless it ends first;
/// whether it was killed.
fn run_killed(args: &[String], after: Duration) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        if t0.elapsed() >= after {
            child.kill().unwrap();
            child.wait().unwrap();
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Kills `args` at `n` random moments of its run, over an earlier complete output and over
/// none, and checks that the output is each time as before (absent, or the earlier one) or
/// complete: the same files as a run that was not killed, the same sizes for those whose
/// contents do not depend on the time of the run (`stable`).
fn kill_at_random_moments(
    what: &str,
    args: &[&str],
    out: &Path,
    n: usize,
    stable: &dyn Fn(&str) -> bool,
) {
    let args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
    let forced: Vec<String> = args
        .iter()
        .cloned()
        .chain(["--force".to_string()])
        .collect();
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(&args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let full_time = t0.elapsed();
    let full = tree(out);
    assert!(!full.is_empty(), "{what} wrote nothing");
    let complete = |t: &[(String, u64)]| {
        names(t) == names(&full)
            && t.iter()
                .zip(&full)
                .all(|((name, a), (_, b))| !stable(name) || a == b)
    };
    let parent = out.parent().unwrap();
    let others = |p: &Path| -> Vec<String> {
        common::listing(p)
            .into_iter()
            .filter(|n| !n.contains("cf-scan-staging"))
            .collect()
    };
    let before_listing = others(parent);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(what.len() as u64);
    let mut killed = 0;
    for i in 0..n {
        // Half the runs over the complete output (--force), half into a fresh path.
        let over_old = i % 2 == 0;
        if !over_old && out.exists() {
            std::fs::remove_dir_all(out).unwrap();
        }
        let after = full_time.mul_f64(rng.random_range(0.05..1.1));
        // (An earlier killed run may have left no output to be forced over.)
        let existed = out.exists();
        killed += run_killed(if over_old { &forced } else { &args }, after) as usize;
        if out.exists() {
            let t = tree(out);
            assert!(
                complete(&t),
                "{what}: killed after {after:?} ({}), the output is neither as before nor complete:\n{t:?}\nexpected\n{full:?}",
                if over_old {
                    "over an earlier output"
                } else {
                    "into a new directory"
                }
            );
        } else {
            assert!(
                !existed,
                "{what}: killed after {after:?}, the earlier output is gone"
            );
        }
        // Nothing but staging directories of the killed run beside it.
        let mut now = others(parent);
        now.retain(|n| out.file_name().is_none_or(|o| n != o.to_str().unwrap()));
        let mut expect = before_listing.clone();
        expect.retain(|n| out.file_name().is_none_or(|o| n != o.to_str().unwrap()));
        assert_eq!(now, expect, "{what}: files left beside the output");
    }
    assert!(
        killed >= 1,
        "{what}: none of {n} runs was killed before it ended"
    );
    // The next complete run removes what the killed ones left.
    let o = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(&forced)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(complete(&tree(out)), "{what}: the last run is incomplete");
    let left: Vec<String> = common::listing(parent)
        .into_iter()
        .filter(|n| n.contains("cf-scan-staging"))
        .collect();
    assert!(
        left.is_empty(),
        "{what}: staging directories of killed runs left: {left:?}"
    );
}

/// Contents that do not depend on when the run was made (timings, the marker's time).
fn stable(name: &str) -> bool {
    !(name.ends_with("summary.json")
        || name.ends_with(cf_scan::io::MARKER)
        || name.ends_with(".rrd")
        || name.ends_with("claims.json")
        || name.ends_with(".md")
        || name.ends_with(".json"))
}

/// Half a minute of generated traffic and a directory for the outputs.
fn setup(seed: u64) -> (tempfile::TempDir, String, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_dir(tmp.path(), 0.5, seed);
    let root = tmp.path().join("outs");
    std::fs::create_dir(&root).unwrap();
    (tmp, data.to_str().unwrap().to_string(), root)
}

#[test]
fn kill_9_during_scan_and_convert_leaves_outputs_as_before_or_complete() {
    let (_tmp, d, root) = setup(5);
    let scan = root.join("scan");
    let s = scan.to_str().unwrap();
    kill_at_random_moments(
        "scan",
        &[
            "scan",
            &d,
            "--out",
            s,
            "--components",
            "3",
            "--n-init",
            "1",
            "--review",
            "1",
            "--quiet",
        ],
        &scan,
        8,
        &stable,
    );
    let logs = root.join("logs");
    let l = logs.to_str().unwrap();
    kill_at_random_moments(
        "convert",
        &["convert", &d, "--to", "mcap", "--out", l, "--quiet"],
        &logs,
        6,
        &stable,
    );
}

#[test]
fn kill_9_during_study_leaves_outputs_as_before_or_complete() {
    let (_tmp, d, root) = setup(6);
    let study = root.join("study");
    let s = study.to_str().unwrap();
    kill_at_random_moments(
        "study",
        &[
            "study",
            &d,
            "--out",
            s,
            "--runs",
            "1",
            "--tune",
            "30",
            "--draws",
            "30",
            "--components",
            "3",
            "--n-init",
            "1",
            "--quiet",
        ],
        &study,
        4,
        &stable,
    );
}

/// `pairs` writes one file: after a kill it is the earlier file or the complete new one.
#[test]
fn kill_9_during_pairs_leaves_the_file_as_before_or_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_dir(tmp.path(), 2.0, 6);
    let frames = tmp.path().join("frames.parquet");
    let args: Vec<String> = [
        "pairs",
        data.to_str().unwrap(),
        "--out",
        frames.to_str().unwrap(),
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(&args)
        .output()
        .unwrap();
    assert!(o.status.success());
    let full_time = t0.elapsed();
    let bytes = std::fs::read(&frames).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for i in 0..10 {
        if i % 2 == 1 && frames.exists() {
            std::fs::remove_file(&frames).unwrap();
        }
        let existed = frames.exists();
        run_killed(&args, full_time.mul_f64(rng.random_range(0.05..1.1)));
        if frames.exists() {
            assert_eq!(
                std::fs::read(&frames).unwrap(),
                bytes,
                "pairs: a partial frame table"
            );
        } else {
            assert!(!existed, "pairs: the earlier frame table is gone");
        }
        let extra: Vec<String> = common::listing(tmp.path())
            .into_iter()
            .filter(|n| n != "data" && n != "frames.parquet")
            .collect();
        // A killed write leaves at most its own temporary file, never a file by the output's name.
        assert!(extra.iter().all(|n| n.starts_with('.')), "{extra:?}");
    }
}

/// Mounts a tmpfs of `size` at `dir` (read-only with `ro`); `false` where the machine forbids it.
fn mount_tmpfs(dir: &Path, size: &str, ro: bool) -> bool {
    std::fs::create_dir_all(dir).unwrap();
    let opts = format!("size={size}{}", if ro { ",ro" } else { "" });
    Command::new("mount")
        .args(["-t", "tmpfs", "-o", &opts, "tmpfs", dir.to_str().unwrap()])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

struct Mount(PathBuf);
impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Set in the copy of this test that runs in a user and mount namespace of its own.
const IN_NAMESPACE: &str = "CF_SCAN_TEST_IN_MOUNT_NAMESPACE";

/// Where mounting needs privileges this user lacks, the test runs again in a user and mount
/// namespace of its own (`unshare --user --map-root-user --mount`), where it may mount; only
/// where that is forbidden too does it skip, with a message that `cargo test` shows (written to
/// the process's stderr, not the test's captured output). `CF_SCAN_REQUIRE_MOUNT=1` makes that
/// skip a failure, for a machine that is known to allow it.
#[test]
fn full_disk_and_read_only_outputs_fail_clearly_and_leave_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let small = tmp.path().join("small");
    if !mount_tmpfs(&small, "64k", false) {
        let name = "full_disk_and_read_only_outputs_fail_clearly_and_leave_nothing";
        let why = if std::env::var_os(IN_NAMESPACE).is_some() {
            "mount -t tmpfs failed in a user and mount namespace".to_string()
        } else {
            match Command::new("unshare")
                .args(["--user", "--map-root-user", "--mount", "--"])
                .arg(std::env::current_exe().unwrap())
                .args(["--exact", name, "--test-threads", "1", "--nocapture"])
                .env(IN_NAMESPACE, "1")
                .output()
            {
                Ok(o) if o.status.success() => return,
                Ok(o) if String::from_utf8_lossy(&o.stdout).contains("test result: FAILED") => {
                    panic!(
                        "in a user and mount namespace:\n{}{}",
                        String::from_utf8_lossy(&o.stdout),
                        String::from_utf8_lossy(&o.stderr)
                    )
                }
                Ok(o) => format!(
                    "mount -t tmpfs failed, and so did unshare: {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                ),
                Err(e) => format!("mount -t tmpfs failed, and unshare could not run: {e}"),
            }
        };
        if std::env::var_os("CF_SCAN_REQUIRE_MOUNT").is_some_and(|v| v == "1") {
            panic!("CF_SCAN_REQUIRE_MOUNT=1 and this machine forbids mounting: {why}");
        }
        // Past the test harness's capture, so that the skip shows in `cargo test`'s output.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {name}: this machine forbids mounting a tmpfs ({why}); no full-disk test"
        );
        return;
    }
    let _m = Mount(small.clone());
    let data = common::synth_dir(tmp.path(), 1.0, 7);
    let d = data.to_str().unwrap();
    let ro = tmp.path().join("ro");
    assert!(mount_tmpfs(&ro, "1m", true), "a read-only tmpfs");
    let _r = Mount(ro.clone());
    for (what, dir) in [("full disk", &small), ("read-only", &ro)] {
        for (cmd, out) in [
            ("scan", dir.join("scan")),
            ("pairs", dir.join("frames.parquet")),
            ("convert", dir.join("logs")),
        ] {
            let o = out.to_str().unwrap();
            let args: Vec<&str> = match cmd {
                "scan" => vec!["scan", d, "--out", o, "--components", "2", "--n-init", "1"],
                "pairs" => vec!["pairs", d, "--out", o],
                _ => vec!["convert", d, "--to", "mcap", "--out", o],
            };
            let r = common::cf_scan(&args);
            let err = String::from_utf8_lossy(&r.stderr);
            assert!(!r.status.success(), "{what}: {cmd} succeeded");
            assert!(!err.contains("panicked"), "{what}: {cmd}: {err}");
            let why = if what == "full disk" {
                "No space left on device"
            } else {
                "Read-only file system"
            };
            assert!(
                err.contains(why),
                "{what}: {cmd} does not say `{why}`: {err}"
            );
            assert!(
                err.contains(dir.to_str().unwrap()),
                "{what}: {cmd} names no file: {err}"
            );
            assert_eq!(
                common::listing(dir),
                Vec::<String>::new(),
                "{what}: {cmd} left files"
            );
        }
    }
}

/// A progress reporter that, once the read stage has read its first input, does `change` to
/// the inputs not yet read.
struct ChangeAfterFirst<F: Fn()> {
    stage: std::sync::Mutex<String>,
    done: std::sync::atomic::AtomicBool,
    change: F,
}

impl<F: Fn() + Sync> cf_scan::scan::Progress for ChangeAfterFirst<F> {
    fn start(&self, stage: &str, _: u64) {
        *self.stage.lock().unwrap() = stage.to_string();
    }
    fn inc(&self, _: u64) {
        if *self.stage.lock().unwrap() == "pairs"
            && !self.done.swap(true, std::sync::atomic::Ordering::SeqCst)
        {
            (self.change)();
        }
    }
    fn finish(&self) {}
}

/// An input removed, truncated (at a line end, so the file still parses) or rewritten after the
/// run has begun is an error naming it, and the scan writes nothing.
#[test]
fn an_input_that_changes_during_the_run_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let opts = cf_scan::synth::SynthOptions {
        recordings: 2,
        minutes: 0.5,
        seed: 3,
        lanes: 3,
        ..Default::default()
    };
    cf_scan::synth::generate(&data, &opts, |_| {}).unwrap();
    let second = data.join("02_tracks.csv");
    let meta = data.join("02_tracksMeta.csv");
    let original = std::fs::read(&second).unwrap();
    let truncate = || {
        let text = std::fs::read_to_string(&second).unwrap();
        let keep: Vec<&str> = text.lines().take(text.lines().count() / 2).collect();
        std::fs::write(&second, keep.join("\n") + "\n").unwrap();
    };
    let remove = || std::fs::remove_file(&meta).unwrap();
    let rewrite = || {
        // Same size, other contents, a later modification time.
        std::thread::sleep(Duration::from_millis(20));
        std::fs::write(&second, &original).unwrap();
    };
    let cases: [(&str, &(dyn Fn() + Sync), &Path, &str); 3] = [
        // The recording's own consistency check (rows against tracksMeta) or the size check
        // catches it, whichever comes first; either names the file.
        ("truncated", &truncate, &second, ""),
        ("removed", &remove, &meta, ""),
        ("rewritten", &rewrite, &second, "was modified"),
    ];
    for (what, change, file, says) in cases {
        std::fs::write(&second, &original).unwrap();
        if !meta.exists() {
            cf_scan::synth::generate(&data, &opts, |_| {}).unwrap();
        }
        let out = tmp.path().join(format!("scan-{what}"));
        let progress = ChangeAfterFirst {
            stage: Default::default(),
            done: Default::default(),
            change,
        };
        use cf_scan::scan::{BinOptions, By, ModelSource, ReviewChoice, ScanOptions};
        let o = ScanOptions {
            ingest: Default::default(),
            model: ModelSource::Fit {
                spec: Default::default(),
                options: cf_scan::model::FitOptions {
                    n_init: 1,
                    ..Default::default()
                },
                ks: vec![2],
                train_pairs: 50,
            },
            js: Default::default(),
            fractions: vec![3.0, 10.0, 30.0],
            per: cf_scan::sample::Per::Pair,
            by: By::Js,
            seed: 0,
            bins: BinOptions::default(),
            review: ReviewChoice::TopAndRandom(2),
            review_exclude_flagged: false,
            force: false,
        };
        let err = cf_scan::scan::scan(std::slice::from_ref(&data), &out, &o, &progress)
            .expect_err(what)
            .to_string();
        assert!(
            err.contains(&file.display().to_string()) && err.contains(says),
            "{what}: {err}"
        );
        assert!(!out.exists(), "{what}: the scan wrote {out:?}");
        let left: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains("staging"))
            .collect();
        assert!(left.is_empty(), "{what}: staging left behind");
    }
}
