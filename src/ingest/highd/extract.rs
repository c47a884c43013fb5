//! Car-following pairs from a highD recording, by one of two rule sets (see `schemas/frames.md`
//! and the README):
//!
//! * [`Rules::Corrected`] — the authors' 2026 pipeline: drop followers with lane changes; split the
//!   frames with a leader into maximal runs with contiguous frames, one leader and one lane; reject a
//!   run that is too short, whose leader is missing frames or does not name the follower as its
//!   `followingId` on every frame, whose travel directions are undefined or differ, with
//!   non-finite values, a non-positive length, or a non-positive gap anywhere.
//! * [`Rules::Historical`] — the loader behind the published papers, quirks included, so that
//!   the study's pairs can be reproduced: lane changers are skipped through row indices of the
//!   `numLaneChanges == 1` group (so the vehicle *before* a lane changer is skipped), the leader is
//!   the most frequent `precedingId` after the smallest value (0, or the smallest leader id when the
//!   follower always has one), contiguity is not checked, reciprocity is tested on the smallest
//!   `followingId` only, and frames are strided as `[:-(s+1):s]`.
//!
//! Both flip vehicles driving towards −x (`x ← −x − width`, `v ← −v`, `a ← −a`) so that every
//! vehicle drives towards +x and x is its rear bumper; `gap = x_L − x_F − len_F`,
//! `dv = v_F − v_L`, and the accelerations are highD's own.

use std::collections::HashSet;

use super::{Recording, Tracks};
use crate::pairs::{ExtractOptions, Pair, Rules, Samples, SourceSummary};
use crate::{Error, Result};

/// Removal rules of the corrected pipeline, in the order they are applied.
pub const CORRECTED_RULES: [&str; 9] = [
    "class",
    "lane_change",
    "too_short",
    "missing_leader_frames",
    "not_reciprocal",
    "direction",
    "non_finite",
    "bad_length",
    "non_positive_gap",
];

/// Removal rules of the historical loader, in the order they are applied.
pub const HISTORICAL_RULES: [&str; 5] = [
    "class",
    "lane_change_by_row_index",
    "too_short",
    "missing_leader_frames",
    "not_reciprocal",
];

/// The stride from `frame_rate` to `rate_hz`, or an error naming `what` if it does not divide.
pub fn stride(frame_rate: f64, rate_hz: f64, what: &std::path::Path) -> Result<usize> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(Error::setting(
            "rate_hz",
            format!("must be positive, got {rate_hz}"),
        ));
    }
    let r = frame_rate / rate_hz;
    let k = r.round();
    if k < 1.0 || (r - k).abs() > 1e-9 * r.max(1.0) {
        return Err(Error::input(
            what,
            format!(
                "frameRate {frame_rate} Hz is not an integer multiple of the output rate {rate_hz} Hz"
            ),
        ));
    }
    Ok(k as usize)
}

/// Differences between highD's `dhw` and the extracted gap, collected while extracting.
#[derive(Debug, Default, Clone)]
pub struct DhwCheck {
    /// dhw − gap per kept sample where dhw > 0, m.
    pub dhw_minus_gap: Vec<f64>,
    /// dhw − gap − len_lead per kept sample where dhw > 0, m.
    pub dhw_minus_gap_minus_len_lead: Vec<f64>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl DhwCheck {
    /// A one-line description of how dhw relates to the gap.
    pub fn note(&mut self) -> Option<String> {
        let n = self.dhw_minus_gap.len();
        let a = median(&mut self.dhw_minus_gap)?;
        let b = median(&mut self.dhw_minus_gap_minus_len_lead)?;
        let spread = self
            .dhw_minus_gap_minus_len_lead
            .iter()
            .map(|x| (x - b).abs())
            .fold(0.0, f64::max);
        Some(format!(
            "highD dhw vs gap over {n} samples: median(dhw - gap) = {a:.3} m, \
             median(dhw - gap - len_lead) = {b:.3} m (max deviation {spread:.3} m)"
        ))
    }
}

/// A vehicle's sign convention: +1 drives towards +x, −1 towards −x, 0 undefined.
pub(crate) fn direction_median(t: &Tracks, rows: std::ops::Range<usize>) -> i32 {
    let mut v: Vec<f64> = t.x_velocity[rows]
        .iter()
        .copied()
        .filter(|v| *v != 0.0 && v.is_finite())
        .collect();
    match median(&mut v) {
        Some(m) if m > 0.0 => 1,
        Some(m) if m < 0.0 => -1,
        _ => 0,
    }
}

/// Flipped (x_rear, v, a) of row `i` for a vehicle of direction `sign`.
pub(crate) fn flipped(t: &Tracks, i: usize, sign: i32) -> (f64, f64, f64) {
    if sign < 0 {
        // `+ 0.0` turns −0.0 into 0.0.
        (
            -t.x[i] - t.width[i],
            -t.x_velocity[i] + 0.0,
            -t.x_acceleration[i] + 0.0,
        )
    } else {
        (t.x[i], t.x_velocity[i], t.x_acceleration[i])
    }
}

/// Pairs of one recording, with the summary of what each rule removed.
pub fn extract(rec: &Recording, opts: &ExtractOptions) -> Result<(Vec<Pair>, SourceSummary)> {
    let step = stride(rec.meta.frame_rate, opts.rate_hz, &rec.files.recording_meta)?;
    let mut summary = SourceSummary {
        source: rec.files.tracks.display().to_string(),
        recording: rec.meta.id.to_string(),
        layout: "highd".into(),
        source_rate_hz: rec.meta.frame_rate,
        ..Default::default()
    };
    let mut dhw = DhwCheck::default();
    let pairs = match opts.rules {
        Rules::Corrected => {
            summary.declare(&CORRECTED_RULES);
            corrected(rec, opts, step, &mut summary, &mut dhw)
        }
        Rules::Historical => {
            summary.declare(&HISTORICAL_RULES);
            historical(rec, opts, step, &mut summary, &mut dhw)
        }
    };
    summary.pairs = pairs.len();
    summary.frames = pairs.iter().map(|p| p.samples.len()).sum();
    if let Some(n) = dhw.note() {
        summary.notes.push(n);
    }
    Ok((pairs, summary))
}

fn class_ok(opts: &ExtractOptions, class: &str) -> bool {
    opts.classes.is_empty() || opts.classes.iter().any(|c| c.eq_ignore_ascii_case(class))
}

fn min_frames(opts: &ExtractOptions, frame_rate: f64) -> usize {
    (opts.min_duration_s * frame_rate).round().max(1.0) as usize
}

/// Builds the samples of a pair from follower rows and the matching leader rows.
#[allow(clippy::too_many_arguments)]
fn build_pair(
    rec: &Recording,
    follower: i64,
    leader: i64,
    k: usize,
    f_rows: &[usize],
    l_rows: &[usize],
    f_sign: i32,
    l_sign: i32,
    dhw: &mut DhwCheck,
) -> Pair {
    let t = &rec.tracks;
    let fr = rec.meta.frame_rate;
    let mut s = Samples::default();
    let (len_f, len_l) = (t.width[f_rows[0]], t.width[l_rows[0]]);
    for (&fi, &li) in f_rows.iter().zip(l_rows) {
        let (xf, vf, af) = flipped(t, fi, f_sign);
        let (xl, vl, al) = flipped(t, li, l_sign);
        let gap = xl - xf - t.width[fi];
        s.frame.push(t.frame[fi]);
        s.t_s.push(t.frame[fi] as f64 / fr);
        s.v_foll.push(vf);
        s.a_foll.push(af);
        s.v_lead.push(vl);
        s.a_lead.push(Some(al));
        s.dv.push(vf - vl);
        s.gap.push(gap);
        s.lane.push(Some(t.lane_id[fi]));
        if t.dhw[fi] > 0.0 {
            dhw.dhw_minus_gap.push(t.dhw[fi] - gap);
            dhw.dhw_minus_gap_minus_len_lead
                .push(t.dhw[fi] - gap - t.width[li]);
        }
    }
    Pair {
        pair_id: format!("highd:{}:f{follower}-l{leader}:{k}", rec.meta.id),
        source: rec.files.tracks.display().to_string(),
        recording: rec.meta.id.to_string(),
        follower_id: Some(follower),
        leader_id: Some(leader),
        len_foll: Some(len_f),
        len_lead: Some(len_l),
        samples: s,
    }
}

fn corrected(
    rec: &Recording,
    opts: &ExtractOptions,
    step: usize,
    summary: &mut SourceSummary,
    dhw: &mut DhwCheck,
) -> Vec<Pair> {
    let t = &rec.tracks;
    let min_n = min_frames(opts, rec.meta.frame_rate);
    let mut out = Vec::new();
    for tm in &rec.tracks_meta {
        let Some(rows) = t.rows(tm.id) else { continue };
        // Maximal runs with a leader, contiguous frames, one leader and one lane.
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut start: Option<usize> = None;
        for i in rows.clone() {
            let continues = start.is_some_and(|s| {
                t.preceding_id[i] == t.preceding_id[s]
                    && t.lane_id[i] == t.lane_id[s]
                    && t.frame[i] == t.frame[i - 1] + 1
            });
            if !continues {
                if let Some(s) = start.take() {
                    runs.push((s, i));
                }
                if t.preceding_id[i] > 0 {
                    start = Some(i);
                }
            }
        }
        if let Some(s) = start {
            runs.push((s, rows.end));
        }
        if runs.is_empty() {
            continue;
        }
        let f_sign = direction_median(t, rows.clone());
        let mut seen_with: Vec<(i64, usize)> = Vec::new();
        for (a, b) in runs {
            summary.candidates += 1;
            let leader = t.preceding_id[a];
            let k = match seen_with.iter_mut().find(|(l, _)| *l == leader) {
                Some((_, n)) => {
                    *n += 1;
                    *n - 1
                }
                None => {
                    seen_with.push((leader, 1));
                    0
                }
            };
            if !class_ok(opts, &tm.class) {
                summary.remove("class");
                continue;
            }
            if tm.num_lane_changes > 0 {
                summary.remove("lane_change");
                continue;
            }
            if b - a < min_n {
                summary.remove("too_short");
                continue;
            }
            let f_rows: Vec<usize> = (a..b).collect();
            let l_rows: Option<Vec<usize>> = f_rows
                .iter()
                .map(|&i| t.row_at(leader, t.frame[i]))
                .collect();
            let Some(l_rows) = l_rows else {
                summary.remove("missing_leader_frames");
                continue;
            };
            if l_rows.iter().any(|&j| t.following_id[j] != tm.id) {
                summary.remove("not_reciprocal");
                continue;
            }
            let l_sign = t.rows(leader).map_or(0, |r| direction_median(t, r));
            if f_sign == 0 || l_sign != f_sign {
                summary.remove("direction");
                continue;
            }
            let finite = |i: usize| {
                t.x[i].is_finite()
                    && t.width[i].is_finite()
                    && t.x_velocity[i].is_finite()
                    && t.x_acceleration[i].is_finite()
            };
            if !f_rows.iter().chain(&l_rows).all(|&i| finite(i)) {
                summary.remove("non_finite");
                continue;
            }
            if f_rows.iter().chain(&l_rows).any(|&i| t.width[i] <= 0.0) {
                summary.remove("bad_length");
                continue;
            }
            let gap_ok = f_rows.iter().zip(&l_rows).all(|(&fi, &li)| {
                let (xf, _, _) = flipped(t, fi, f_sign);
                let (xl, _, _) = flipped(t, li, l_sign);
                xl - xf - t.width[fi] > 0.0
            });
            if !gap_ok {
                summary.remove("non_positive_gap");
                continue;
            }
            let f_kept: Vec<usize> = f_rows.iter().copied().step_by(step).collect();
            let l_kept: Vec<usize> = l_rows.iter().copied().step_by(step).collect();
            out.push(build_pair(
                rec, tm.id, leader, k, &f_kept, &l_kept, f_sign, l_sign, dhw,
            ));
        }
    }
    out
}

fn historical(
    rec: &Recording,
    opts: &ExtractOptions,
    step: usize,
    summary: &mut SourceSummary,
    dhw: &mut DhwCheck,
) -> Vec<Pair> {
    let t = &rec.tracks;
    let min_n = min_frames(opts, rec.meta.frame_rate);
    // The published loader took the *row indices* (0-based positions) of the vehicles with
    // exactly one lane change and compared them with vehicle ids.
    let skip: HashSet<i64> = rec
        .tracks_meta
        .iter()
        .enumerate()
        .filter(|(_, m)| m.num_lane_changes == 1)
        .map(|(pos, _)| pos as i64)
        .collect();
    let first_sign = |rows: &std::ops::Range<usize>| {
        if t.x_velocity[rows.start] < 0.0 {
            -1
        } else {
            1
        }
    };
    let class_of: std::collections::HashMap<i64, &str> = rec
        .tracks_meta
        .iter()
        .map(|m| (m.id, m.class.as_str()))
        .collect();
    let mut out = Vec::new();
    for id in t.vehicle_ids() {
        let rows = t.rows(id).expect("id from the index");
        let pid = &t.preceding_id[rows.clone()];
        if pid.iter().all(|&p| p == 0) {
            continue; // never had a leader: not a candidate
        }
        summary.candidates += 1;
        let class = class_of.get(&id).copied().unwrap_or("");
        if !class_ok(opts, class) {
            summary.remove("class");
            continue;
        }
        if skip.contains(&id) {
            summary.remove("lane_change_by_row_index");
            continue;
        }
        let mut uniq: Vec<(i64, usize)> = Vec::new();
        {
            let mut sorted = pid.to_vec();
            sorted.sort_unstable();
            for p in sorted {
                match uniq.last_mut() {
                    Some((v, n)) if *v == p => *n += 1,
                    _ => uniq.push((p, 1)),
                }
            }
        }
        let (leader, valid): (i64, Vec<usize>) = if uniq.len() > 1 {
            // np.argmax returns the first maximum.
            let mut best = 1;
            for j in 2..uniq.len() {
                if uniq[j].1 > uniq[best].1 {
                    best = j;
                }
            }
            let l = uniq[best].0;
            (
                l,
                rows.clone().filter(|&i| t.preceding_id[i] == l).collect(),
            )
        } else {
            let l = uniq[0].0;
            (
                l,
                rows.clone().filter(|&i| t.preceding_id[i] != 0).collect(),
            )
        };
        if valid.len() < min_n {
            summary.remove("too_short");
            continue;
        }
        let l_rows: Option<Vec<usize>> = valid
            .iter()
            .map(|&i| t.row_at(leader, t.frame[i]))
            .collect();
        let Some(l_rows) = l_rows else {
            summary.remove("missing_leader_frames");
            continue;
        };
        let min_following = l_rows.iter().map(|&j| t.following_id[j]).min();
        if min_following != Some(id) {
            summary.remove("not_reciprocal");
            continue;
        }
        // Python's arr[:-(s+1):s]: positions 0, s, 2s, ... below n - s - 1.
        let n = valid.len();
        let keep: Vec<usize> = (0..n.saturating_sub(step + 1)).step_by(step).collect();
        let f_kept: Vec<usize> = keep.iter().map(|&j| valid[j]).collect();
        let l_kept: Vec<usize> = keep.iter().map(|&j| l_rows[j]).collect();
        let f_sign = first_sign(&rows);
        let l_sign = first_sign(&t.rows(leader).expect("leader rows exist"));
        out.push(build_pair(
            rec, id, leader, 0, &f_kept, &l_kept, f_sign, l_sign, dhw,
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::highd::{
        RECORDING_META_COLUMNS, Recording, RecordingFiles, TRACKS_COLUMNS, TRACKS_META_COLUMNS,
    };

    /// (id, direction, x at frame 1, x per frame, width, preceding, following, lane, lane changes)
    type Veh = (
        i64,
        i64,
        f64,
        f64,
        f64,
        fn(i64) -> i64,
        fn(i64) -> i64,
        i64,
        i64,
    );

    fn write_recording(dir: &std::path::Path, vehicles: &[Veh]) -> Recording {
        let mut tracks = TRACKS_COLUMNS.join(",") + "\n";
        let mut meta = TRACKS_META_COLUMNS.join(",") + "\n";
        for &(id, dir_, x0, dx, w, pre, fol, lane, lc) in vehicles {
            let v = dx * 25.0;
            for f in 1..=100i64 {
                let x = x0 + dx * (f - 1) as f64;
                tracks += &format!(
                    "{f},{id},{x},10,{w},2,{v},0,0,0,0,0,0,0,0,0,{},{},0,0,0,0,0,0,{lane}\n",
                    pre(f),
                    fol(f)
                );
            }
            meta += &format!(
                "{id},{w},2,1,100,100,Car,{dir_},40,{a},{a},{a},-1,-1,-1,{lc}\n",
                a = v.abs()
            );
        }
        let rm = RECORDING_META_COLUMNS.join(",")
            + "\n1,25,1,-1,01.2020,Mon,10:00,4.0,0,0,4,4,0,1;2;3,4;5;6\n";
        std::fs::write(dir.join("01_tracks.csv"), tracks).unwrap();
        std::fs::write(dir.join("01_tracksMeta.csv"), meta).unwrap();
        std::fs::write(dir.join("01_recordingMeta.csv"), rm).unwrap();
        let files = RecordingFiles::from_tracks(&dir.join("01_tracks.csv")).unwrap();
        Recording::read(&files).unwrap()
    }

    fn recording(dir: &std::path::Path) -> Recording {
        write_recording(
            dir,
            &[
                // Leader towards +x at 10 m/s, followed by 2.
                (1, 2, 50.0, 0.4, 4.0, |_| 0, |_| 2, 6, 0),
                // Follower of 1, 15 m net gap.
                (2, 2, 30.0, 0.4, 5.0, |_| 1, |_| 0, 6, 0),
                // Leader towards -x; it has one lane change (numLaneChanges = 1) and sits at row
                // index 2 of tracksMeta.
                (
                    3,
                    1,
                    300.0,
                    -0.4,
                    4.0,
                    |_| 0,
                    |f| if (41..=45).contains(&f) { 0 } else { 4 },
                    2,
                    1,
                ),
                // Follower of 3 towards -x, 16 m net gap, loses its leader for frames 41..45.
                (
                    4,
                    1,
                    320.0,
                    -0.4,
                    5.0,
                    |f| if (41..=45).contains(&f) { 0 } else { 3 },
                    |_| 0,
                    2,
                    0,
                ),
            ],
        )
    }

    fn opts(rules: Rules) -> ExtractOptions {
        ExtractOptions {
            rules,
            min_duration_s: 1.0,
            classes: vec![],
            rate_hz: 5.0,
        }
    }

    #[test]
    fn corrected_rules_split_runs_and_flip() {
        let tmp = tempfile::tempdir().unwrap();
        let rec = recording(tmp.path());
        let (pairs, summary) = extract(&rec, &opts(Rules::Corrected)).unwrap();
        let ids: Vec<&str> = pairs.iter().map(|p| p.pair_id.as_str()).collect();
        assert_eq!(
            ids,
            ["highd:1:f2-l1:0", "highd:1:f4-l3:0", "highd:1:f4-l3:1"]
        );
        assert_eq!(summary.candidates, 3);
        // Runs of 100, 40 and 55 frames, every 5th kept.
        let lens: Vec<usize> = pairs.iter().map(|p| p.samples.len()).collect();
        assert_eq!(lens, [20, 8, 11]);
        assert_eq!(pairs[2].samples.frame[0], 46);
        for p in &pairs[..1] {
            assert!(p.samples.gap.iter().all(|g| (g - 15.0).abs() < 1e-9));
        }
        // Towards -x: flipped, so speeds are positive and the gap is the net 16 m.
        for p in &pairs[1..] {
            assert!(
                p.samples.gap.iter().all(|g| (g - 16.0).abs() < 1e-9),
                "{:?}",
                p.samples.gap
            );
            assert!(p.samples.v_foll.iter().all(|v| (v - 10.0).abs() < 1e-9));
            assert!(p.samples.dv.iter().all(|d| d.abs() < 1e-9));
        }
        assert!((pairs[0].samples.t_s[1] - pairs[0].samples.t_s[0] - 0.2).abs() < 1e-12);
    }

    #[test]
    fn historical_rules_keep_the_published_quirks() {
        let tmp = tempfile::tempdir().unwrap();
        let rec = recording(tmp.path());
        let (pairs, summary) = extract(&rec, &opts(Rules::Historical)).unwrap();
        // Vehicle 3 (row index 2) has one lane change, so the loader skips vehicle *id* 2.
        let ids: Vec<&str> = pairs.iter().map(|p| p.pair_id.as_str()).collect();
        assert_eq!(ids, ["highd:1:f4-l3:0"]);
        assert!(
            summary
                .removed
                .contains(&("lane_change_by_row_index".to_string(), 1))
        );
        // No contiguity check: 95 frames with leader 3, strided [:-6:5] -> 18 samples that jump
        // over the gap.
        let p = &pairs[0];
        assert_eq!(p.samples.len(), 18);
        assert!(p.samples.frame.windows(2).any(|w| w[1] - w[0] > 5));
        assert!(p.samples.gap.iter().all(|g| (g - 16.0).abs() < 1e-9));
    }

    #[test]
    fn stride_must_divide() {
        let p = std::path::Path::new("m.csv");
        assert_eq!(stride(25.0, 5.0, p).unwrap(), 5);
        assert_eq!(stride(30.0, 5.0, p).unwrap(), 6);
        assert!(stride(25.0, 4.0, p).is_err());
        assert!(stride(24.0, 5.0, p).is_err());
    }
}
