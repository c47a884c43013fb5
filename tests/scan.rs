//! `cf-scan scan` end to end on a small synthetic dataset: every output exists and is
//! well-formed, subset sizes and thresholds hold to the row, histograms add up.

mod common;

use std::collections::HashMap;
use std::path::Path;

use arrow::array::{Array, Float64Array, Int64Array, StringArray};
use arrow::record_batch::RecordBatch;
use cf_scan::io::read_batches;
use cf_scan::pairs::Pair;
use cf_scan::pairs::read_frames;
use common::{cf_scan, synth_dir};

fn col_f64<'a>(b: &'a RecordBatch, n: &str) -> &'a Float64Array {
    b.column_by_name(n)
        .unwrap_or_else(|| panic!("column {n}"))
        .as_any()
        .downcast_ref()
        .unwrap()
}

fn col_i64<'a>(b: &'a RecordBatch, n: &str) -> &'a Int64Array {
    b.column_by_name(n)
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap()
}

fn col_str<'a>(b: &'a RecordBatch, n: &str) -> &'a StringArray {
    b.column_by_name(n)
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap()
}

/// A scores row: pair_id, frame, js, w2.
type ScoreRow = (String, i64, f64, f64);
/// An eligible frame: frame, js, w2, v_foll_next, gap_next.
type Eligible = (i64, f64, f64, f64, f64);

/// The rows of scores.parquet and its column names.
fn scores(dir: &Path) -> (Vec<ScoreRow>, Vec<String>) {
    let batches = read_batches(dir.join("scores.parquet")).unwrap();
    let names: Vec<String> = batches[0]
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    (common::read_scores(&dir.join("scores.parquet")), names)
}

struct SubsetRow {
    pair_id: String,
    frame: i64,
    v_foll_next: f64,
    gap_next: f64,
    js: f64,
    w2: f64,
    threshold: Option<f64>,
}

fn subset(dir: &Path, stem: &str) -> Vec<SubsetRow> {
    let mut out = Vec::new();
    for b in read_batches(dir.join("subsets").join(format!("{stem}.parquet"))).unwrap() {
        let schema = b.schema();
        let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(
            names,
            [
                "pair_id",
                "frame",
                "t_s",
                "v_foll",
                "v_lead",
                "dv",
                "gap",
                "a_foll",
                "v_foll_next",
                "gap_next",
                "dt_s",
                "js",
                "w2",
                "threshold"
            ]
        );
        // The scan's period (the default 5 Hz) on every row, for calibrate's time step.
        let dt = col_f64(&b, "dt_s");
        assert!(dt.iter().all(|x| x == Some(0.2)));
        let th = col_f64(&b, "threshold");
        for i in 0..b.num_rows() {
            out.push(SubsetRow {
                pair_id: col_str(&b, "pair_id").value(i).to_string(),
                frame: col_i64(&b, "frame").value(i),
                v_foll_next: col_f64(&b, "v_foll_next").value(i),
                gap_next: col_f64(&b, "gap_next").value(i),
                js: col_f64(&b, "js").value(i),
                w2: col_f64(&b, "w2").value(i),
                threshold: th.is_valid(i).then(|| th.value(i)),
            });
        }
    }
    out
}

/// Eligible frames per pair: scored, with a next sample one period (0.2 s) later. Values are
/// (frame, js, w2, v_foll_next, gap_next).
fn eligible(pairs: &[Pair], scores: &[ScoreRow]) -> HashMap<String, Vec<Eligible>> {
    let by_id: HashMap<&str, &Pair> = pairs.iter().map(|p| (p.pair_id.as_str(), p)).collect();
    let mut out: HashMap<String, Vec<_>> = HashMap::new();
    for (id, frame, js, w2) in scores {
        let p = by_id[id.as_str()];
        let s = &p.samples;
        let i = s.frame.iter().position(|f| f == frame).unwrap();
        if i + 1 < s.len() && ((s.t_s[i + 1] - s.t_s[i]) / 0.2 - 1.0).abs() < 0.25 {
            out.entry(id.clone()).or_default().push((
                *frame,
                *js,
                *w2,
                s.v_foll[i + 1],
                s.gap[i + 1],
            ));
        }
    }
    out
}

fn round_size(p: f64, n: usize) -> usize {
    ((p * n as f64 / 100.0).round() as usize).min(n)
}

#[test]
fn scan_per_pair_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 2.0, 5);
    let out = tmp.path().join("out");
    // The shorthand `cf-scan <inputs...>` is `cf-scan scan`.
    let o = cf_scan(&[
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--components",
        "3",
        "--n-init",
        "1",
        "--review",
        "3",
        "--quiet",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("ROC AUC"), "{stdout}");
    for f in [
        "frames.parquet",
        "scores.parquet",
        "model.json",
        "histograms.csv",
        "histogram_js.png",
        "histogram_w2.png",
        "review.rrd",
        "summary.json",
    ] {
        let m = std::fs::metadata(out.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(m.len() > 0, "{f} empty");
    }
    // No staging leftovers next to or inside the output.
    assert_eq!(common::listing(tmp.path()), vec!["data", "out"]);
    assert!(
        common::listing(&out)
            .iter()
            .all(|n| !n.starts_with('.') || n == cf_scan::io::MARKER)
    );
    let png = std::fs::read(out.join("histogram_js.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let pairs = read_frames(out.join("frames.parquet")).unwrap();
    let (sc, names) = scores(&out);
    assert_eq!(names, ["pair_id", "frame", "t_s", "js", "w2"]);
    assert_eq!(summary["scoring"]["scored_frames"], sc.len());
    assert_eq!(summary["pairs"], pairs.len());
    assert!(
        sc.iter()
            .all(|r| (0.0..=std::f64::consts::LN_2).contains(&r.2) && r.3 >= 0.0)
    );
    let auc = summary["groundtruth_auc"]["js"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&auc));

    // Histogram counts sum to the scored frames, overall and per source.
    let csv = std::fs::read_to_string(out.join("histograms.csv")).unwrap();
    let mut sums: HashMap<(String, String), u64> = HashMap::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        *sums.entry((f[0].into(), f[3].into())).or_default() += f[9].parse::<u64>().unwrap();
    }
    for score in ["js", "w2"] {
        for level in ["all", "source", "recording"] {
            assert_eq!(
                sums[&(score.into(), level.into())],
                sc.len() as u64,
                "{score} {level}"
            );
        }
    }

    // Subsets: sizes to the row, thresholds, next-sample values, uniform random subset.
    let elig = eligible(&pairs, &sc);
    let n_elig: usize = elig.values().map(|v| v.len()).sum();
    assert_eq!(summary["sampling"]["eligible_frames"], n_elig);
    for pct in [3.0, 10.0, 30.0] {
        let p = cf_scan::sample::fmt_pct(pct);
        let inter = subset(&out, &format!("interactive_{p}pct"));
        let non = subset(&out, &format!("non_interactive_{p}pct"));
        let rand = subset(&out, &format!("random_{p}pct"));
        let want = |q: f64| elig.values().map(|v| round_size(q, v.len())).sum::<usize>();
        assert_eq!(inter.len(), want(pct), "interactive {pct}");
        assert_eq!(non.len(), want(pct), "non-interactive {pct}");
        assert_eq!(rand.len(), want(2.0 * pct), "random {pct}");
        let mut chosen: HashMap<&str, Vec<&SubsetRow>> = HashMap::new();
        for r in &inter {
            assert!(r.js >= r.threshold.unwrap());
            chosen.entry(&r.pair_id).or_default().push(r);
        }
        for r in &non {
            assert!(r.js <= r.threshold.unwrap());
        }
        assert!(rand.iter().all(|r| r.threshold.is_none()));
        // Within each pair nothing left out scores above the pair's interactive threshold.
        for (id, rows) in &chosen {
            let th = rows[0].threshold.unwrap();
            let picked: Vec<i64> = rows.iter().map(|r| r.frame).collect();
            for e in &elig[*id] {
                if !picked.contains(&e.0) {
                    assert!(
                        e.1 <= th,
                        "{id} frame {} js {} above threshold {th}",
                        e.0,
                        e.1
                    );
                }
            }
        }
        for r in inter.iter().chain(&rand) {
            let e = elig[&r.pair_id].iter().find(|e| e.0 == r.frame).unwrap();
            assert_eq!(
                (e.1, e.2, e.3, e.4),
                (r.js, r.w2, r.v_foll_next, r.gap_next)
            );
        }
        // The random subset is a uniform draw: its mean js lies within 4 standard errors
        // (with the finite-population correction) of the eligible frames' mean.
        let all: Vec<f64> = elig.values().flatten().map(|e| e.1).collect();
        let mean = all.iter().sum::<f64>() / all.len() as f64;
        let var = all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / all.len() as f64;
        let k = rand.len() as f64;
        let se = (var / k * (1.0 - k / all.len() as f64)).sqrt();
        let rm = rand.iter().map(|r| r.js).sum::<f64>() / k;
        assert!(
            (rm - mean).abs() < 4.0 * se,
            "random mean {rm} vs {mean} ± {se}"
        );
        // Interactive frames score higher than non-interactive ones.
        let m = |v: &[SubsetRow]| v.iter().map(|r| r.js).sum::<f64>() / v.len() as f64;
        assert!(m(&inter) > m(&rand) && m(&rand) > m(&non));
    }

    // A second scan into the same directory refuses without --force, and replaces with it.
    let args = [
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--components",
        "3",
        "--n-init",
        "1",
        "--review",
        "1",
        "--fractions",
        "5",
        "--quiet",
    ];
    let o = cf_scan(&args);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let mut forced = args.to_vec();
    forced.push("--force");
    let o = cf_scan(&forced);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        common::listing(&out.join("subsets")),
        vec![
            "interactive_5pct.parquet",
            "non_interactive_5pct.parquet",
            "random_5pct.parquet"
        ]
    );
}

#[test]
fn scan_per_population_by_w2_with_a_given_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.5, 8);
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 2);
    let out = tmp.path().join("nested").join("scan");
    let o = cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--per",
        "population",
        "--by",
        "w2",
        "--fractions",
        "2.5,20",
        "--hist-scale",
        "log",
        "--log-count",
        "--review",
        "0",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pairs = read_frames(out.join("frames.parquet")).unwrap();
    let (sc, _) = scores(&out);
    let elig = eligible(&pairs, &sc);
    let mut w2: Vec<f64> = elig.values().flatten().map(|e| e.2).collect();
    w2.sort_by(f64::total_cmp);
    let n = w2.len();
    for pct in [2.5, 20.0] {
        let p = cf_scan::sample::fmt_pct(pct);
        let inter = subset(&out, &format!("interactive_{p}pct"));
        let non = subset(&out, &format!("non_interactive_{p}pct"));
        let k = round_size(pct, n);
        assert_eq!((inter.len(), non.len()), (k, k));
        assert_eq!(
            subset(&out, &format!("random_{p}pct")).len(),
            round_size(2.0 * pct, n)
        );
        // One population threshold: the k-th largest (smallest) eligible w2.
        assert!(inter.iter().all(|r| r.threshold == Some(w2[n - k])));
        assert!(non.iter().all(|r| r.threshold == Some(w2[k - 1])));
        assert!(inter.iter().all(|r| r.w2 >= w2[n - k]));
    }
    let csv = std::fs::read_to_string(out.join("histograms.csv")).unwrap();
    assert!(csv.lines().nth(1).unwrap().starts_with("js,nats,log,all"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["review"]["pairs"], 0);
    assert!(
        summary["model"]["source"]
            .as_str()
            .unwrap()
            .starts_with("read from")
    );
}

#[test]
fn a_failed_scan_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.0, 2);
    // Cut the tracks file in the middle of a line.
    let tracks = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_tracks.csv"))
        .unwrap();
    let bytes = std::fs::read(&tracks).unwrap();
    std::fs::write(&tracks, &bytes[..bytes.len() / 2 + 7]).unwrap();
    let out = tmp.path().join("out");
    let o = cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("_tracks.csv"), "{err}");
    assert_eq!(common::listing(tmp.path()), vec!["data"]);
    // Into an existing empty directory: it stays empty.
    std::fs::create_dir(&out).unwrap();
    let o = cf_scan(&[
        "scan",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(common::listing(&out).is_empty());
}

/// Data-quality flags reach `summary.json`, the review is in rank order, and
/// `--review-exclude-flagged` leaves the flagged pairs out: on generated pairs with two defects
/// put in by hand (a leader speed that jumps while the gap does not follow, and a leader
/// acceleration column at −6.5 m/s²).
#[test]
fn review_ranks_pairs_and_flags_defects() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 2.0, 11);
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 3);
    let frames = tmp.path().join("frames.parquet");
    let o = cf_scan(&[
        "pairs",
        data.to_str().unwrap(),
        "--out",
        frames.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut pairs = read_frames(&frames).unwrap();
    let clean = |p: &Pair| cf_scan::pairs::quality::flags(p, &Default::default()).is_empty();
    let mut picks = pairs
        .iter()
        .enumerate()
        .filter(|(_, p)| p.samples.len() > 150 && clean(p))
        .map(|(i, _)| i);
    let (jump, brake) = (picks.next().unwrap(), picks.next().unwrap());
    // From sample 100 on the leader's speed reads 10 m/s lower; gap and a_lead unchanged.
    let s = &mut pairs[jump].samples;
    for i in 100..s.len() {
        s.v_lead[i] -= 10.0;
        s.dv[i] += 10.0;
    }
    // Four samples of a_lead at −6.5 m/s².
    let s = &mut pairs[brake].samples;
    for i in 120..124 {
        s.a_lead[i] = Some(-6.5);
    }
    let (jump_id, brake_id) = (pairs[jump].pair_id.clone(), pairs[brake].pair_id.clone());
    let edited = tmp.path().join("edited.parquet");
    let mut fw = cf_scan::pairs::FrameWriter::create(&edited).unwrap();
    fw.write(&pairs).unwrap();
    fw.finish().unwrap();

    let scan = |out: &Path, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "scan",
            edited.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let o = cf_scan(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
    };
    let all = scan(&tmp.path().join("all"), &["--review", "all"]);
    let q = &all["quality"];
    assert_eq!(q["bounds"]["friction_mps2"], 9.80665);
    let flagged = q["flagged_pairs"].as_array().unwrap();
    let flags_of = |id: &str| -> Vec<String> {
        flagged
            .iter()
            .filter(|p| p["pair_id"] == id)
            .flat_map(|p| p["flags"].as_array().unwrap().clone())
            .map(|f| {
                format!(
                    "{}/{}/{}",
                    f["severity"].as_str().unwrap(),
                    f["check"].as_str().unwrap(),
                    f["who"].as_str().unwrap()
                )
            })
            .collect()
    };
    let j = flags_of(&jump_id);
    assert!(
        j.contains(&"implausible/speed_step/leader".to_string()),
        "{j:?}"
    );
    assert!(
        j.contains(&"implausible/kinematics/pair".to_string()),
        "{j:?}"
    );
    assert_eq!(
        flags_of(&brake_id),
        vec!["emergency/accel/leader".to_string()]
    );
    let brake_flag = flagged
        .iter()
        .find(|p| p["pair_id"] == brake_id.as_str())
        .unwrap()["flags"][0]
        .clone();
    assert_eq!(brake_flag["samples"], 4);
    assert_eq!(brake_flag["worst"], -6.5);
    assert_eq!(q["pairs_flagged"].as_u64().unwrap() as usize, flagged.len());

    // --review all: every scored pair, ranked by mean score, tags 1..n.
    let reviewed = all["review"]["pair_ids"].as_array().unwrap();
    assert!(reviewed.len() > 10);
    let means: Vec<f64> = reviewed
        .iter()
        .map(|r| r["mean_score"].as_f64().unwrap())
        .collect();
    assert!(means.windows(2).all(|w| w[0] >= w[1]), "{means:?}");
    for (i, r) in reviewed.iter().enumerate() {
        assert_eq!(r["tab"], format!("{}", i + 1));
    }
    let in_review = |v: &serde_json::Value, id: &str| {
        v["review"]["pair_ids"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["pair_id"] == id)
    };
    assert!(in_review(&all, &jump_id) && in_review(&all, &brake_id));
    assert_eq!(all["review"]["excluded_flagged"], 0);

    // Excluding flagged pairs: none of them is reviewed, and they are counted.
    let ex = scan(
        &tmp.path().join("ex"),
        &["--review", "all", "--review-exclude-flagged"],
    );
    for p in flagged {
        assert!(!in_review(&ex, p["pair_id"].as_str().unwrap()));
    }
    assert_eq!(
        ex["review"]["excluded_flagged"].as_u64().unwrap() as usize,
        flagged.len()
    );
    assert_eq!(
        ex["review"]["pairs"].as_u64().unwrap() as usize + flagged.len(),
        reviewed.len()
    );
    // Top and random: ranks first, then the random ones.
    let tr = scan(&tmp.path().join("tr"), &["--review", "3"]);
    let tags: Vec<&str> = tr["review"]["pair_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["tab"].as_str().unwrap())
        .collect();
    assert_eq!(tags, ["#1", "#2", "#3", "R1", "R2", "R3"]);
    assert_eq!(
        tr["review"]["pair_ids"][0]["pair_id"],
        reviewed[0]["pair_id"]
    );
}

/// A scan with a model file reads and scores as one pipeline (input i + 1 read while input i is
/// scored); a scan that fits reads every input first and scores them from the frame table. The
/// same model gives the same outputs either way, to the byte.
#[test]
fn the_read_and_score_pipeline_gives_the_outputs_of_reading_first() {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_recordings(tmp.path(), 3, 1.0, 17);
    let fitted = tmp.path().join("fitted");
    let common_args = ["--fractions", "5,20", "--review", "2", "--quiet", "--out"];
    let mut args = vec!["scan", data.to_str().unwrap(), "--components", "3"];
    args.extend(["--n-init", "1"]);
    args.extend(common_args);
    args.push(fitted.to_str().unwrap());
    let o = cf_scan(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let given = tmp.path().join("given");
    let model = fitted.join("model.json");
    let mut args = vec![
        "scan",
        data.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ];
    args.extend(common_args);
    args.push(given.to_str().unwrap());
    let o = cf_scan(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let names = common::files(&fitted);
    assert_eq!(names, common::files(&given));
    assert!(names.iter().any(|n| n.starts_with("subsets")), "{names:?}");
    for n in &names {
        let n = n.to_str().unwrap();
        match n {
            "summary.json" => {
                // Where the model came from and its EM trials differ, and the stages.
                let strip = |d: &Path| {
                    let mut s = common::summary(d);
                    s.as_object_mut().unwrap().remove("model");
                    s
                };
                assert_eq!(strip(&fitted), strip(&given));
                let stages = |d: &Path| -> Vec<String> {
                    let s: serde_json::Value =
                        serde_json::from_slice(&std::fs::read(d.join(n)).unwrap()).unwrap();
                    s["stages_seconds"]
                        .as_object()
                        .unwrap()
                        .keys()
                        .cloned()
                        .collect()
                };
                assert_eq!(&stages(&fitted)[..3], ["pairs", "model", "score"]);
                assert_eq!(&stages(&given)[..2], ["model", "read and score"]);
            }
            "review.rrd" => {}
            _ => assert!(
                std::fs::read(fitted.join(n)).unwrap() == std::fs::read(given.join(n)).unwrap(),
                "{n} differs"
            ),
        }
    }
}
