//! Bad input gets a clear error naming the file and the problem, and no output file.

mod common;

use std::path::{Path, PathBuf};

use common::{cf_scan, listing, synth_dir};

/// Runs `cf-scan pairs` on `inputs` into a fresh output directory; asserts failure, that stderr
/// names `file` and contains `what`, and that nothing was written.
fn fails(inputs: &[&Path], file: &str, what: &str) {
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("frames.parquet");
    let mut args: Vec<String> = vec!["pairs".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend(["--out".into(), out.display().to_string()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = cf_scan(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure for {what}");
    assert!(err.contains(file), "stderr does not name {file}: {err}");
    assert!(err.contains(what), "stderr does not say `{what}`: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        listing(out_dir.path()),
        Vec::<String>::new(),
        "output left behind"
    );
}

fn copy_dir(from: &Path, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to.to_path_buf()
}

fn edit(path: &Path, f: impl FnOnce(String) -> String) {
    let s = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, f(s)).unwrap();
}

#[test]
fn bad_highd_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 3);

    // A missing column.
    let d = copy_dir(&data, &tmp.path().join("missing_col"));
    edit(&d.join("01_tracks.csv"), |s| {
        s.replacen(",dhw,", ",dhx,", 1)
    });
    fails(&[&d], "01_tracks.csv", "missing column(s) `dhw`");

    // A non-numeric cell in the third data row.
    let d = copy_dir(&data, &tmp.path().join("non_numeric"));
    edit(&d.join("01_tracks.csv"), |s| {
        let mut lines: Vec<String> = s.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
        cells[6] = "fast".into();
        lines[3] = cells.join(",");
        lines.join("\n") + "\n"
    });
    fails(&[&d], "01_tracks.csv", "fast");

    // A tracks file without its meta files.
    let d = copy_dir(&data, &tmp.path().join("no_meta"));
    std::fs::remove_file(d.join("01_tracksMeta.csv")).unwrap();
    fails(
        &[&d.join("01_tracks.csv")],
        "01_tracks.csv",
        "01_tracksMeta.csv is missing",
    );

    // A frame rate that the output rate does not divide.
    let d = copy_dir(&data, &tmp.path().join("rate"));
    edit(&d.join("01_recordingMeta.csv"), |s| {
        let (h, row) = s.split_once('\n').unwrap();
        format!("{h}\n{}", row.replacen(",25,", ",24,", 1))
    });
    fails(&[&d], "01_recordingMeta.csv", "not an integer multiple");

    // A tracks file with a header but truncated rows.
    let d = copy_dir(&data, &tmp.path().join("truncated"));
    edit(&d.join("01_tracks.csv"), |s| {
        let cut = s.len() / 2;
        let mut t = s[..cut].to_string();
        t.truncate(t.rfind(',').unwrap());
        t
    });
    fails(&[&d], "01_tracks.csv", "is incomplete");

    // An empty directory.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    fails(
        &[&empty],
        "empty",
        "no highD recordings, pair tables, frame tables or MCAP logs",
    );

    // A meta file given instead of a tracks file.
    fails(
        &[&data.join("01_tracksMeta.csv")],
        "01_tracksMeta.csv",
        "holds no trajectories",
    );
}

#[test]
fn bad_pair_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let header =
        "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n";
    let row = |t: f64| format!("{t},0,10,0,20,10,0,4,16,0\n");

    let p = tmp.path().join("backwards.csv");
    std::fs::write(&p, format!("{header}{}{}{}", row(0.0), row(0.1), row(0.05))).unwrap();
    fails(
        &[&p],
        "backwards.csv",
        "time column is not increasing at line 4",
    );

    let p = tmp.path().join("unknown.csv");
    std::fs::write(&p, "time,speed\n0,1\n").unwrap();
    fails(&[&p], "unknown.csv", "unrecognised pair-table layout");

    let p = tmp.path().join("empty.csv");
    std::fs::write(&p, "").unwrap();
    fails(&[&p], "empty.csv", "the file is empty");

    let p = tmp.path().join("nan_cell.csv");
    std::fs::write(
        &p,
        format!("{header}{}0.1,0,ten,0,20,10,0,4,16,0\n", row(0.0)),
    )
    .unwrap();
    fails(&[&p], "nan_cell.csv", "ten");

    let p = tmp.path().join("missing.csv");
    std::fs::write(&p, "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,dv\n0,0,1,0,5,1,0,4,0\n").unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("f.parquet");
    let o = cf_scan(&[
        "pairs",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--map",
        "t=t",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("needs `v_follower`"), "{err}");
    assert_eq!(listing(out_dir.path()), Vec::<String>::new());
}

/// A ground-truth sidecar that is there but unreadable fails the scan naming it (it used to be
/// dropped, and the scan ran on without labels), and leaves no output.
#[test]
fn corrupt_ground_truth_sidecar() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 4);
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 2);
    let gt = data.join("01_groundtruth.parquet");
    let bytes = std::fs::read(&gt).unwrap();
    std::fs::write(&gt, &bytes[..bytes.len() / 2]).unwrap();
    let out = tmp.path().join("scan");
    let o = cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("01_groundtruth.parquet"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "output left behind");
}

/// A model whose covariance is not symmetric is refused naming the file (only one triangle was
/// read, so the other could hold anything).
#[test]
fn asymmetric_model_covariance() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 6);
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 2);
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    m["covariances"][0][0][22] = serde_json::json!(1e6);
    let bad = tmp.path().join("asym.json");
    std::fs::write(&bad, m.to_string()).unwrap();
    let out = tmp.path().join("scores.parquet");
    let o = cf_scan(&[
        "score",
        data.to_str().unwrap(),
        "--model",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("asym.json") && err.contains("not symmetric"),
        "{err}"
    );
    assert!(!out.exists());
}
