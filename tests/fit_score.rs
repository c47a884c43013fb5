//! `cf-scan fit` then `cf-scan score` end to end: files well-formed, results independent of
//! the thread count, bad model files rejected.

mod common;

use std::process::Command;

use arrow::array::{Array, Float64Array, ListArray};
use common::{cf_scan, listing, synth_dir};

#[test]
fn fit_then_score_is_deterministic_across_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.5, 21);
    let frames = tmp.path().join("frames.parquet");
    let o = cf_scan(&[
        "pairs",
        data.to_str().unwrap(),
        "--out",
        frames.to_str().unwrap(),
        "--min-duration",
        "8",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let model = tmp.path().join("model.json");
    let o = cf_scan(&[
        "fit",
        frames.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--components",
        "3",
        "--n-init",
        "1",
        "--train-pairs",
        "30",
        "--seed",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(m["format"], "cf-scan/gmr-model");
    assert_eq!(m["dims"].as_array().unwrap().len(), 23);
    assert_eq!(m["blocks"]["s_lead"], serde_json::json!([5, 15]));
    assert_eq!(m["weights"].as_array().unwrap().len(), 3);
    assert!(m["provenance"]["training_pairs"].as_array().unwrap().len() <= 30);

    let run = |threads: &str, out: &std::path::Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "score",
                frames.to_str().unwrap(),
                "--model",
                model.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--emit-features",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (a, b) = (tmp.path().join("s1.parquet"), tmp.path().join("s2.parquet"));
    run("1", &a);
    run("2", &b);
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "scores depend on the thread count"
    );

    let batches = cf_scan::io::read_batches(&a).unwrap();
    let mut n = 0;
    for batch in &batches {
        let js = batch
            .column_by_name("js")
            .unwrap()
            .as_any()
            .downcast_ref::<Float64Array>()
            .unwrap()
            .clone();
        let w2 = batch
            .column_by_name("w2")
            .unwrap()
            .as_any()
            .downcast_ref::<Float64Array>()
            .unwrap()
            .clone();
        let cond = batch
            .column_by_name("cond")
            .unwrap()
            .as_any()
            .downcast_ref::<ListArray>()
            .unwrap()
            .clone();
        for i in 0..batch.num_rows() {
            assert!((0.0..=std::f64::consts::LN_2).contains(&js.value(i)));
            assert!(w2.value(i) >= 0.0 && w2.value(i).is_finite());
            assert_eq!(cond.value(i).len(), 20);
            n += 1;
        }
    }
    assert!(n > 500, "{n} frames scored");
}

#[test]
fn bad_model_files_are_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let table = tmp.path().join("t.csv");
    let mut s = String::from(
        "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n",
    );
    for k in 0..200 {
        s += &format!(
            "{},0,10,{},20,10,0,4,16,0\n",
            k as f64 * 0.2,
            (k % 7) as f64 * 0.1
        );
    }
    std::fs::write(&table, s).unwrap();
    for (name, text, what) in [
        ("empty.json", "", "not a model file"),
        (
            "wrong.json",
            r#"{"format":"other","version":1,"dt_s":0.2,"history_steps":5,"future_steps":3,"dims":[],"blocks":{"s_foll":[0,5],"s_lead":[5,15],"a_hist":[15,20],"a_future":[20,23]},"weights":[1],"means":[[0]],"covariances":[[[1]]]}"#,
            "not a cf-scan/gmr-model",
        ),
    ] {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        let out = out_dir.join("s.parquet");
        let o = cf_scan(&[
            "score",
            table.to_str().unwrap(),
            "--model",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains(name) && err.contains(what), "{err}");
        assert!(listing(&out_dir).is_empty());
    }
}

/// A scan keeps every pair's score columns until it ends: each holds its frames and no more
/// (a column grown by pushing holds up to twice its length).
#[test]
fn score_columns_hold_their_frames_and_no_more() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.0, 4);
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 2);
    let model = cf_scan::model::GmrModel::read(&model).unwrap();
    let scorer = cf_scan::intensity::Scorer::for_model(&model, Default::default()).unwrap();
    let resolved = cf_scan::ingest::resolve(&[data]).unwrap();
    let opts = cf_scan::ingest::IngestOptions::default();
    let mut frames = 0;
    for input in &resolved.inputs {
        let pairs = cf_scan::ingest::read_input(input, &opts).unwrap().pairs;
        let which = cf_scan::intensity::Which { js: true, w2: true };
        let scores = cf_scan::scan::score_pairs(
            &scorer,
            &pairs,
            &model.spec(),
            model.dt_s,
            which,
            false,
            &cf_scan::scan::Quiet,
        );
        for s in &scores {
            let n = s.sample.len();
            frames += n;
            assert_eq!(s.sample.capacity(), n, "{}", s.pair_id);
            for c in [&s.js, &s.w2, &s.t_s] {
                assert_eq!((c.len(), c.capacity()), (n, n), "{}", s.pair_id);
            }
            assert_eq!((s.frame.len(), s.frame.capacity()), (n, n));
            assert_eq!(s.cond.capacity(), 0);
        }
    }
    assert!(frames > 1000, "{frames} frames scored");
}
