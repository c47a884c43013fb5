//! `cf-scan study` and `cf-scan simulate` end to end on synthetic data.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{cf_scan, listing, synth_dir};

/// Reads `table.csv`: (pair_id, policy, metric) -> (mean, sd, runs).
fn read_table(path: &Path) -> BTreeMap<(String, String, String), (f64, f64, usize)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("pair_id,policy,metric,mean,sd,runs"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 6, "{l}");
            (
                (f[0].into(), f[1].into(), f[2].into()),
                (
                    f[3].parse().unwrap(),
                    f[4].parse().unwrap(),
                    f[5].parse().unwrap(),
                ),
            )
        })
        .collect()
}

fn run_ok(args: &[&str]) -> String {
    let o = cf_scan(args);
    assert!(
        o.status.success(),
        "{args:?}\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn study_writes_table_i_and_simulate_reproduces_it_from_the_policy_files() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 3.0, 5);
    let out = tmp.path().join("study");
    let s = out.to_str().unwrap();
    let args = [
        "study",
        data.to_str().unwrap(),
        "--out",
        s,
        "--components",
        "3",
        "--n-init",
        "1",
        "--runs",
        "4",
        "--tune",
        "200",
        "--draws",
        "200",
        "--chains",
        "2",
        "--test-pairs",
        "3",
        "--train-pairs",
        "40",
        "--quiet",
    ];
    let text = run_ok(&args);
    assert!(text.contains("to test"), "{text}");
    for f in [
        "frames.parquet",
        "model.json",
        "policies",
        "scores.parquet",
        "simulation.json",
        "simulation.rrd",
        "split.csv",
        "subsets",
        "table.csv",
        "table.md",
        "trajectories.parquet",
        "claims.json",
    ] {
        assert!(listing(&out).contains(&f.to_string()), "{f} missing");
    }
    // The split: 3 test pairs, 40 training pairs, disjoint.
    let split = std::fs::read_to_string(out.join("split.csv")).unwrap();
    let role = |r: &str| -> Vec<String> {
        split
            .lines()
            .skip(1)
            .filter(|l| l.split(',').nth(1) == Some(r))
            .map(|l| l.split(',').next().unwrap().to_string())
            .collect()
    };
    let (test, train) = (role("test"), role("train"));
    assert_eq!((test.len(), train.len()), (3, 40));
    assert!(test.iter().all(|t| !train.contains(t)));
    let model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("model.json")).unwrap()).unwrap();
    let trained: Vec<&str> = model["provenance"]["training_pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(trained.len(), 40);
    assert!(test.iter().all(|t| !trained.contains(&t.as_str())));

    // Table I in long form: every pair × policy × metric, `runs` runs each.
    let table = read_table(&out.join("table.csv"));
    for t in &test {
        for p in ["int", "non", "rand", "hard", "soft"] {
            for m in [
                "gap_rmse",
                "gap_bias",
                "safety_rmse",
                "speed_rmse",
                "collision",
                "min_gap",
                "time_psi",
                "jerk_rms",
            ] {
                let (mean, sd, runs) = table[&(t.clone(), p.to_string(), m.to_string())];
                assert_eq!(runs, 4);
                assert!(mean.is_finite() && sd >= 0.0, "{t} {p} {m}");
            }
            let g = table[&(t.clone(), p.to_string(), "gap_rmse".to_string())].0;
            let safe = table[&(t.clone(), p.to_string(), "safety_rmse".to_string())].0;
            assert!(safe <= g + 1e-12, "safety RMSE is part of the gap RMSE");
        }
        // ψ is 1 for π_int all along and 0 for π_non.
        let int = table[&(t.clone(), "int".into(), "time_psi".into())];
        let non = table[&(t.clone(), "non".into(), "time_psi".into())];
        assert!(int.0 > 0.0 && int.1 == 0.0 && non.0 == 0.0);
    }
    // claims.json: every claim counted over the test pairs, each count and each pair's verdict
    // the same as table.csv's means and sds give (recomputed here from the CSV, which writes
    // the values exactly). None of the paper's claims follows per pair from the generator's
    // construction: the policies are NUTS posteriors of a few frames each, and whether π_int
    // keeps larger gaps than π_non depends on the parameters they get; so what is asserted is
    // that the counts are what the simulation says, not what they are.
    let claims: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("claims.json")).unwrap()).unwrap();
    assert_eq!(claims["format"], "cf-scan/claims");
    assert_eq!(claims["pairs"], 3);
    let cl = claims["claims"].as_array().unwrap();
    assert_eq!(cl.len(), 5);
    for c in cl {
        let (a, b, metric) = (
            c["a"].as_str().unwrap(),
            c["b"].as_str().unwrap(),
            c["metric"].as_str().unwrap(),
        );
        let sd = match c["statistic"].as_str().unwrap() {
            "mean over runs" => false,
            "sd over runs" => true,
            s => panic!("statistic {s}"),
        };
        let above = match c["holds_when"].as_str().unwrap() {
            "a > b" => true,
            "a < b" => false,
            s => panic!("holds_when {s}"),
        };
        let mut supporting = Vec::new();
        for t in &test {
            let get = |p: &str| {
                let x = table[&(t.clone(), p.to_string(), metric.to_string())];
                if sd { x.1 } else { x.0 }
            };
            let (va, vb) = (get(a), get(b));
            if if above { va > vb } else { va < vb } {
                supporting.push(serde_json::Value::from(t.as_str()));
            }
        }
        assert_eq!(
            c["supporting_pairs"].as_array().unwrap(),
            &supporting,
            "{c}"
        );
        assert_eq!(c["supporting"], supporting.len(), "{c}");
        assert_eq!(c["compared"], 3, "{c}");
        assert_eq!(
            c["supporting_pairs"].as_array().unwrap().len()
                + c["other_pairs"].as_array().unwrap().len(),
            3
        );
    }
    assert!(text.contains("claim: "), "{text}");
    // Each test pair's subsets: 3 % / 3 % / 6 % of its eligible frames.
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("## RMSE of the gap [m]") && md.contains("**"));
    assert!(md.contains("| π_soft |") && md.contains("Posterior medians"));
    for t in &test {
        let safe = cf_scan::report::review::path_safe(t);
        for k in ["int", "non", "rand"] {
            let p = out.join("policies").join(&safe).join(format!("{k}.json"));
            let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
            assert_eq!(j["format"], "cf-scan/idm-policy");
            assert_eq!(j["draws"]["v0"].as_array().unwrap().len(), 400);
            if k == "rand" {
                assert!(j["sampling"].is_null());
            } else {
                assert_eq!(j["sampling"]["score"], "js");
            }
        }
    }

    // The same command gives the same table.
    let again = tmp.path().join("again");
    let mut a2 = args.to_vec();
    a2[3] = again.to_str().unwrap();
    run_ok(&a2);
    assert_eq!(
        std::fs::read(out.join("table.csv")).unwrap(),
        std::fs::read(again.join("table.csv")).unwrap()
    );

    // `simulate` from the study's files, the pairs in the study's order: the same table.
    let sim = tmp.path().join("sim");
    let frames = out.join("frames.parquet");
    let mut sa = vec![
        "simulate",
        frames.to_str().unwrap(),
        "--model",
        out.join("model.json").to_str().unwrap().to_string().leak(),
        "--policy-dir",
        out.join("policies").to_str().unwrap().to_string().leak(),
        "--runs",
        "4",
        "--out",
        sim.to_str().unwrap(),
        "--quiet",
    ];
    for t in &test {
        sa.push("--pair");
        sa.push(t.as_str());
    }
    let text = run_ok(&sa);
    assert!(text.contains("steps/s"), "{text}");
    // Bit for bit: the study simulates what its files hold.
    assert_eq!(
        std::fs::read_to_string(out.join("table.csv")).unwrap(),
        std::fs::read_to_string(sim.join("table.csv")).unwrap()
    );
    online_intensity_is_the_offline_score_of_the_simulated_trajectory(
        &sim,
        &out.join("model.json"),
        &out.join("frames.parquet"),
        &out.join("scores.parquet"),
        tmp.path(),
    );
    // Switching on w2 with π_int's threshold on js is refused without --i0.
    let o = cf_scan(&[
        "simulate",
        data.to_str().unwrap(),
        "--model",
        out.join("model.json").to_str().unwrap(),
        "--policy-dir",
        out.join("policies").to_str().unwrap(),
        "--pair",
        &test[0],
        "--switch-by",
        "w2",
        "--out",
        tmp.path().join("w2").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("sampled by js"), "{err}");
    assert!(!tmp.path().join("w2").exists(), "nothing written on error");
}

#[test]
fn small_inputs_are_split_in_proportion_and_bad_inputs_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.5, 9);
    let out = tmp.path().join("study");
    let text = run_ok(&[
        "study",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--components",
        "2",
        "--n-init",
        "1",
        "--runs",
        "2",
        "--tune",
        "100",
        "--draws",
        "100",
        "--chains",
        "1",
        "--policies",
        "rand,soft",
        "--quiet",
    ]);
    // Fewer than 220 pairs: the split keeps 200 : 20 and says so.
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("simulation.json")).unwrap()).unwrap();
    let st = &j["study"];
    let n = st["pairs"].as_u64().unwrap();
    assert!(n < 220);
    let want = ((n as f64 * 20.0 / 220.0).round() as u64).max(1);
    assert_eq!(st["test_pairs"].as_u64().unwrap(), want, "{st}");
    assert_eq!(st["train_pairs"].as_u64().unwrap(), n - want);
    assert!(text.contains("same proportion"), "{text}");
    assert!(st["notes"][0].as_str().unwrap().contains("same proportion"));
    let table = read_table(&out.join("table.csv"));
    assert!(
        table
            .keys()
            .all(|(_, p, _)| ["rand", "soft", "human"].contains(&p.as_str()))
    );

    // A missing policy file is named; an unknown pair is named; a corrupt policy is named.
    let model = out.join("model.json");
    let o = cf_scan(&[
        "simulate",
        data.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--int",
        tmp.path().join("nope.json").to_str().unwrap(),
        "--non",
        tmp.path().join("nope.json").to_str().unwrap(),
        "--rand",
        tmp.path().join("nope.json").to_str().unwrap(),
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.json"));
    let bad = tmp.path().join("bad.json");
    std::fs::write(
        &bad,
        "{\"format\": \"cf-scan/idm-policy\", \"draws\": {\"v0\": [1]}}",
    )
    .unwrap();
    let o = cf_scan(&[
        "simulate",
        data.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--int",
        bad.to_str().unwrap(),
        "--non",
        bad.to_str().unwrap(),
        "--rand",
        bad.to_str().unwrap(),
        "--i0",
        "0.1",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("bad.json") && err.contains("s0"),
        "{err}"
    );
    let o = cf_scan(&[
        "simulate",
        data.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--policy-dir",
        out.join("policies").to_str().unwrap(),
        "--pair",
        "no-such-pair",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no-such-pair"), "{err}");
    assert!(!tmp.path().join("x").exists());
}

/// `trajectories.parquet` scored by `cf-scan score`: the online intensity of every controlled
/// step equals the offline js of the simulated sample before it (whose history it saw), and it
/// differs from the human's js wherever the simulated history differs from the human's.
fn online_intensity_is_the_offline_score_of_the_simulated_trajectory(
    sim: &Path,
    model: &Path,
    human_frames: &Path,
    human_scores: &Path,
    tmp: &Path,
) {
    use arrow::array::{Array, Float64Array, Int64Array, StringArray};
    let traj = sim.join("trajectories.parquet");
    let scored = tmp.join("traj-scores.parquet");
    run_ok(&[
        "score",
        traj.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--out",
        scored.to_str().unwrap(),
        "--quiet",
    ]);
    let offline: BTreeMap<(String, i64), f64> = common::read_scores(&scored)
        .into_iter()
        .map(|(id, f, js, _)| ((id, f), js))
        .collect();
    let human: BTreeMap<(String, i64), f64> = common::read_scores(human_scores)
        .into_iter()
        .map(|(id, f, js, _)| ((id, f), js))
        .collect();
    // Per trajectory: (human pair, frames, v, gap, a, online intensity).
    type Run = (String, Vec<i64>, Vec<[f64; 3]>, Vec<Option<f64>>);
    let mut runs: BTreeMap<String, Run> = BTreeMap::new();
    let human_pairs = cf_scan::pairs::read_frames(human_frames).unwrap();
    for b in cf_scan::io::read_batches(&traj).unwrap() {
        let s = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_any()
                .downcast_ref::<StringArray>()
                .unwrap()
                .clone()
        };
        let i = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_any()
                .downcast_ref::<Int64Array>()
                .unwrap()
                .clone()
        };
        let f = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_any()
                .downcast_ref::<Float64Array>()
                .unwrap()
                .clone()
        };
        let (id, hp, fr) = (s("pair_id"), s("human_pair_id"), i("frame"));
        let (v, gap, a, on) = (f("v_foll"), f("gap"), f("a_foll"), f("online_intensity"));
        for r in 0..b.num_rows() {
            let e = runs
                .entry(id.value(r).to_string())
                .or_insert_with(|| (hp.value(r).to_string(), vec![], vec![], vec![]));
            e.1.push(fr.value(r));
            e.2.push([v.value(r), gap.value(r), a.value(r)]);
            e.3.push(on.is_valid(r).then(|| on.value(r)));
        }
    }
    assert!(!runs.is_empty());
    // The model's history window (samples before the step that the online intensity saw).
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model).unwrap()).unwrap();
    let h = m["history_steps"].as_u64().unwrap() as usize;
    let (mut equal, mut differing) = (0, 0);
    for (id, (hp, frames, xs, online)) in &runs {
        let hpair = human_pairs.iter().find(|p| &p.pair_id == hp).unwrap();
        let start = hpair
            .samples
            .frame
            .iter()
            .position(|f| *f == frames[0])
            .unwrap();
        for k in h..frames.len() {
            let Some(on) = online[k] else {
                panic!("{id}: no online intensity at step {k}");
            };
            // Step k chose a[k] after seeing samples k-h..k-1: the offline window ending at k-1.
            let off = offline[&(id.clone(), frames[k - 1])];
            assert_eq!(
                on.to_bits(),
                off.to_bits(),
                "{id} step {k}: online {on}, offline {off}"
            );
            equal += 1;
            let hs = &hpair.samples;
            let same_history = (k - h..k).all(|j| {
                let q = start + j;
                xs[j] == [hs.v_foll[q], hs.gap[q], hs.a_foll[q]]
            });
            if !same_history {
                let hj = human[&(hp.clone(), frames[k - 1])];
                assert_ne!(on, hj, "{id} step {k}: the human's js for another history");
                differing += 1;
            }
        }
    }
    assert!(
        differing > equal / 2,
        "{differing} of {equal} steps with a history of their own"
    );
}
