//! `cf-scan synth` then `cf-scan pairs`: the frame table agrees with the generator's own state.

mod common;

use std::collections::HashMap;

use arrow::array::{Array, Float64Array, Int64Array, StringArray};
use common::{cf_scan, synth_dir};

/// Generator state of one vehicle at one frame: v, a, leader, gap, mode.
type Truth = (f64, f64, Option<i64>, Option<f64>, String);

#[test]
fn frames_agree_with_generator_state() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 2.0, 7);
    let out = tmp.path().join("frames.parquet");
    let o = cf_scan(&[
        "pairs",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--min-duration",
        "10",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("removed: class 0, lane_change"), "{stdout}");

    let pairs = cf_scan::pairs::read_frames(&out).unwrap();
    assert!(pairs.len() >= 20, "only {} pairs", pairs.len());

    // Ground truth: (id, frame) -> (v, a, leader, gap, mode).
    let gt = cf_scan::io::read_batches(data.join("01_groundtruth.parquet")).unwrap();
    let mut truth: HashMap<(i64, i64), Truth> = HashMap::new();
    for b in &gt {
        let col = |n: &str| b.column_by_name(n).unwrap().clone();
        let id = col("id");
        let id = id.as_any().downcast_ref::<Int64Array>().unwrap();
        let fr = col("frame");
        let fr = fr.as_any().downcast_ref::<Int64Array>().unwrap();
        let v = col("v");
        let v = v.as_any().downcast_ref::<Float64Array>().unwrap();
        let a = col("a");
        let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
        let l = col("leader_id");
        let l = l.as_any().downcast_ref::<Int64Array>().unwrap();
        let g = col("gap");
        let g = g.as_any().downcast_ref::<Float64Array>().unwrap();
        let m = col("mode");
        let m = m.as_any().downcast_ref::<StringArray>().unwrap();
        for i in 0..b.num_rows() {
            truth.insert(
                (id.value(i), fr.value(i)),
                (
                    v.value(i),
                    a.value(i),
                    l.is_valid(i).then(|| l.value(i)),
                    g.is_valid(i).then(|| g.value(i)),
                    m.value(i).to_string(),
                ),
            );
        }
    }
    let (mut rows, mut same_leader) = (0usize, 0usize);
    let mut modes: HashMap<String, usize> = HashMap::new();
    for p in &pairs {
        let f = p.follower_id.unwrap();
        // 25 Hz -> 5 Hz by striding keeps source frame numbers 0.2 s apart.
        assert!(
            p.samples.frame.windows(2).all(|w| w[1] - w[0] == 5),
            "{}",
            p.pair_id
        );
        assert!(
            p.samples
                .t_s
                .windows(2)
                .all(|w| (w[1] - w[0] - 0.2).abs() < 1e-9)
        );
        for i in 0..p.samples.len() {
            let (v, a, leader, gap, mode) = &truth[&(f, p.samples.frame[i])];
            rows += 1;
            // highD writes two decimals.
            assert!((p.samples.v_foll[i] - v).abs() <= 0.0051, "{} v", p.pair_id);
            assert!((p.samples.a_foll[i] - a).abs() <= 0.0051, "{} a", p.pair_id);
            assert!((p.samples.dv[i] - (p.samples.v_foll[i] - p.samples.v_lead[i])).abs() < 1e-12);
            if *leader == p.leader_id {
                same_leader += 1;
                let g = gap.unwrap();
                // x, x and length rounded to 0.01 m each.
                assert!(
                    (p.samples.gap[i] - g).abs() <= 0.0151,
                    "{} frame {}: gap {} vs generator {g}",
                    p.pair_id,
                    p.samples.frame[i],
                    p.samples.gap[i]
                );
            }
            *modes.entry(mode.clone()).or_default() += 1;
        }
    }
    assert!(rows > 2000, "{rows} rows");
    assert!(
        same_leader as f64 >= 0.99 * rows as f64,
        "leader agrees on only {same_leader} of {rows} rows"
    );
    // The pairs hold both behaviours the intensity is meant to separate.
    assert!(
        modes.get("reacting").copied().unwrap_or(0) > 100,
        "{modes:?}"
    );
    assert!(
        modes.get("drifting").copied().unwrap_or(0) > 100,
        "{modes:?}"
    );
}

#[test]
fn synth_is_deterministic_and_highd_like() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let da = synth_dir(a.path(), 1.0, 11);
    let db = synth_dir(b.path(), 1.0, 11);
    for f in ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"] {
        assert_eq!(
            std::fs::read(da.join(f)).unwrap(),
            std::fs::read(db.join(f)).unwrap(),
            "{f} differs between runs with the same seed"
        );
    }
    let files =
        cf_scan::ingest::highd::RecordingFiles::from_tracks(&da.join("01_tracks.csv")).unwrap();
    let rec = cf_scan::ingest::highd::Recording::read(&files).unwrap();
    assert_eq!(rec.meta.frame_rate, 25.0);
    assert_eq!(rec.meta.num_vehicles as usize, rec.tracks_meta.len());
    let dirs: Vec<i64> = rec
        .tracks_meta
        .iter()
        .map(|m| m.driving_direction)
        .collect();
    assert!(dirs.contains(&1) && dirs.contains(&2));
    assert!(rec.tracks_meta.iter().any(|m| m.class == "Truck"));
    assert!(rec.tracks_meta.iter().any(|m| m.class == "Car"));
    assert!(rec.tracks_meta.iter().any(|m| m.num_lane_changes > 0));
    // Vehicles towards -x have negative xVelocity, towards +x positive.
    for m in &rec.tracks_meta {
        let r = rec.tracks.rows(m.id).unwrap();
        let v = rec.tracks.x_velocity[r.start];
        assert!(if m.driving_direction == 1 {
            v <= 0.0
        } else {
            v >= 0.0
        });
    }
    let c = tempfile::tempdir().unwrap();
    let dc = synth_dir(c.path(), 1.0, 12);
    assert_ne!(
        std::fs::read(da.join("01_tracks.csv")).unwrap(),
        std::fs::read(dc.join("01_tracks.csv")).unwrap()
    );
}
