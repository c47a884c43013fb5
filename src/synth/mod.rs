//! Synthetic highD recordings with ground truth.
//!
//! [`generate`] simulates both carriageways of a long motorway and records a 420 m section of it
//! the way highD's drone does, writing the three official highD files per recording
//! (`NN_tracks.csv`, `NN_tracksMeta.csv`, `NN_recordingMeta.csv`, 25 Hz) and a ground-truth sidecar
//! `NN_groundtruth.parquet` (schema in `schemas/groundtruth.md`) saying, per vehicle and frame,
//! which mode the driver model was in, and its own speed, acceleration, leader and gap.

pub mod sim;

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};

use crate::ingest::highd::{RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS};
use crate::io::{AtomicFile, BatchWriter};
use crate::{Error, Result};
use sim::{Carriageway, DT, Geometry, Scenario};

/// Options of the generator.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Number of recordings.
    pub recordings: usize,
    /// Length of each recording, minutes.
    pub minutes: f64,
    /// Seed: the same seed gives byte-identical files.
    pub seed: u64,
    /// Lanes per carriageway.
    pub lanes: usize,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            recordings: 1,
            minutes: 15.0,
            seed: 1,
            lanes: 3,
        }
    }
}

/// What was written for one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthRecording {
    pub number: String,
    pub tracks: PathBuf,
    pub vehicles: usize,
    pub rows: usize,
    /// Frames per ground-truth mode (`reacting`, `drifting`, `braking`, `free`).
    pub mode_frames: Vec<(String, usize)>,
}

/// Lane width, m; markings of the upper (towards −x) and lower (towards +x) carriageways.
const LANE_W: f64 = 3.75;
const UPPER_Y0: f64 = 8.5;
const LOWER_Y0: f64 = 22.0;
const SECTION_LEN: f64 = 420.0;
const FRAME_RATE: f64 = 25.0;

/// The schema of the ground-truth sidecar.
pub fn groundtruth_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("recording", DataType::Int64, false),
        Field::new("id", DataType::Int64, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("mode", DataType::Utf8, false),
        Field::new("leader_id", DataType::Int64, true),
        Field::new("gap", DataType::Float64, true),
        Field::new("v", DataType::Float64, false),
        Field::new("a", DataType::Float64, false),
        Field::new("lane", DataType::Int64, false),
    ]))
}

#[derive(Default)]
struct Truth {
    id: Vec<i64>,
    frame: Vec<i64>,
    mode: Vec<&'static str>,
    leader: Vec<Option<i64>>,
    gap: Vec<Option<f64>>,
    v: Vec<f64>,
    a: Vec<f64>,
    lane: Vec<i64>,
}

#[derive(Debug, Clone)]
struct MetaAcc {
    id: i64,
    length: f64,
    width: f64,
    truck: bool,
    direction: i64,
    first: i64,
    last: i64,
    x_first: f64,
    x_last: f64,
    v_min: f64,
    v_max: f64,
    v_sum: f64,
    dhw_min: f64,
    thw_min: f64,
    ttc_min: f64,
    lane_last: i64,
    lane_changes: i64,
    prev_y: f64,
    prev_vy: f64,
}

/// Formats like highD's `%e` fields (`9.015600e+02`).
fn sci(v: f64) -> String {
    let s = format!("{v:.6e}");
    let (m, e) = s.split_once('e').expect("exponent");
    let e: i32 = e.parse().expect("integer exponent");
    format!("{m}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
}

/// Two decimals without a negative zero.
fn f2(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    format!("{:.2}", if r == 0.0 { 0.0 } else { r })
}

/// Generates `opts.recordings` recordings into `out_dir` (created if needed).
pub fn generate(
    out_dir: &Path,
    opts: &SynthOptions,
    mut progress: impl FnMut(usize),
) -> Result<Vec<SynthRecording>> {
    if opts.recordings == 0 || opts.recordings > 99 {
        return Err(Error::setting("recordings", "must be between 1 and 99"));
    }
    if !(opts.minutes.is_finite() && opts.minutes > 0.0 && opts.minutes <= 120.0) {
        return Err(Error::setting("minutes", "must be in (0, 120]"));
    }
    if !(2..=4).contains(&opts.lanes) {
        return Err(Error::setting("lanes", "must be 2, 3 or 4"));
    }
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut out = Vec::new();
    for r in 1..=opts.recordings {
        out.push(recording(out_dir, r, opts)?);
        progress(r);
    }
    Ok(out)
}

fn recording(out_dir: &Path, r: usize, opts: &SynthOptions) -> Result<SynthRecording> {
    let number = format!("{r:02}");
    let duration = opts.minutes * 60.0;
    let frames = (duration * FRAME_RATE).round() as i64;
    let seed = opts
        .seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((r as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    let geo = Geometry {
        road_len: 1700.0,
        section_start: 650.0,
        section_len: SECTION_LEN,
        zone_start: 1500.0,
        lanes: opts.lanes,
    };
    // One carriageway congested (stop-and-go from before the recording until late in it, then
    // recovery), the other in free flow; which one alternates between recordings.
    let congested = Scenario {
        congested: vec![(-600.0, 0.7 * duration)],
        inflow_free: 0.25,
        inflow_congested: 0.45,
        wave_period: 50.0 + 40.0 * ((seed >> 7) % 1000) as f64 / 1000.0,
    };
    let free = Scenario {
        congested: Vec::new(),
        inflow_free: 0.28,
        inflow_congested: 0.28,
        wave_period: 60.0,
    };
    let (s1, s2) = if r % 2 == 1 {
        (congested, free)
    } else {
        (free, congested)
    };
    let mut roads = [
        (1i64, Carriageway::new(geo, s1, seed ^ 0x1111)),
        (2i64, Carriageway::new(geo, s2, seed ^ 0x2222)),
    ];
    for (_, c) in &mut roads {
        c.warm_up(420.0);
    }

    let tracks_path = out_dir.join(format!("{number}_tracks.csv"));
    let (tracks_file, handle) = AtomicFile::create(&tracks_path)?;
    let mut w = BufWriter::new(handle);
    let io = |e| Error::io(&tracks_path, e);
    writeln!(w, "{}", TRACKS_COLUMNS.join(",")).map_err(io)?;

    let mut ids: HashMap<(i64, usize), i64> = HashMap::new();
    let mut next_id = 1i64;
    let mut meta: BTreeMap<i64, MetaAcc> = BTreeMap::new();
    let mut pending: BTreeMap<i64, String> = BTreeMap::new();
    let mut finished: std::collections::BTreeSet<i64> = Default::default();
    let mut flushed = 1i64;
    let mut rows = 0usize;
    let mut truth = Truth::default();
    let mut mode_counts: BTreeMap<&'static str, usize> = BTreeMap::new();

    for k in 0..frames {
        let t = k as f64 * DT;
        let frame = k + 1;
        let mut visible_now: Vec<i64> = Vec::new();
        for (dir, road) in &mut roads {
            road.step(t);
            let dir = *dir;
            let geo = road.geo;
            // Visible: the whole vehicle inside the recorded section.
            let vis: Vec<usize> = (0..road.vehicles.len())
                .filter(|&i| {
                    let v = &road.vehicles[i];
                    v.s - v.length >= geo.section_start
                        && v.s <= geo.section_start + geo.section_len
                })
                .collect();
            for &i in &vis {
                let key = road.vehicles[i].key;
                ids.entry((dir, key)).or_insert_with(|| {
                    let id = next_id;
                    next_id += 1;
                    id
                });
            }
            // Recorded lane from the lateral position, as the drone sees it.
            let lane_of = |lat: f64| -> i64 {
                let idx = (lat + 0.5).floor().clamp(0.0, (geo.lanes - 1) as f64) as i64;
                if dir == 1 {
                    2 + idx
                } else {
                    (geo.lanes as i64 + 4) - idx + 1
                }
            };
            let mut by_lane: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
            for &i in &vis {
                by_lane
                    .entry(lane_of(road.vehicles[i].lat))
                    .or_default()
                    .push(i);
            }
            for l in by_lane.values_mut() {
                l.sort_by(|&a, &b| road.vehicles[a].s.total_cmp(&road.vehicles[b].s));
            }
            let id_of = |i: usize| ids[&(dir, road.vehicles[i].key)];
            let index_of: HashMap<usize, usize> = road
                .vehicles
                .iter()
                .enumerate()
                .map(|(i, v)| (v.key, i))
                .collect();
            // Lane to the driver's left: towards the median.
            let left_lane = |l: i64| if dir == 1 { l + 1 } else { l - 1 };
            let right_lane = |l: i64| if dir == 1 { l - 1 } else { l + 1 };
            let neighbours = |lane: i64, me: usize| -> (i64, i64, i64) {
                let Some(list) = by_lane.get(&lane) else {
                    return (0, 0, 0);
                };
                let m = &road.vehicles[me];
                let (front, rear) = (m.s, m.s - m.length);
                let mut pre = (f64::INFINITY, 0);
                let mut fol = (f64::NEG_INFINITY, 0);
                let mut along = 0;
                for &j in list {
                    let o = &road.vehicles[j];
                    let (of, or) = (o.s, o.s - o.length);
                    if or >= front {
                        if or < pre.0 {
                            pre = (or, id_of(j));
                        }
                    } else if of <= rear {
                        if of > fol.0 {
                            fol = (of, id_of(j));
                        }
                    } else if along == 0 {
                        along = id_of(j);
                    }
                }
                (pre.1, along, fol.1)
            };
            for (&lane, list) in &by_lane {
                for (pos, &i) in list.iter().enumerate() {
                    let v = &road.vehicles[i];
                    let id = id_of(i);
                    visible_now.push(id);
                    let lead = list.get(pos + 1).copied();
                    let follow = pos.checked_sub(1).map(|p| list[p]);
                    let sign = if dir == 1 { -1.0 } else { 1.0 };
                    let x = if dir == 1 {
                        geo.section_len - (v.s - geo.section_start)
                    } else {
                        v.s - v.length - geo.section_start
                    };
                    let y_center = if dir == 1 {
                        UPPER_Y0 + (v.lat + 0.5) * LANE_W
                    } else {
                        LOWER_Y0 + geo.lanes as f64 * LANE_W - (v.lat + 0.5) * LANE_W
                    };
                    let y = y_center - v.width / 2.0;
                    let (dhw, thw, ttc, pxv, pid) = match lead {
                        Some(j) => {
                            let l = &road.vehicles[j];
                            let dhw = l.s - v.s;
                            let gap = l.s - l.length - v.s;
                            let thw = if v.v > 0.0 { dhw / v.v } else { 0.0 };
                            let ttc = if v.v > l.v { gap / (v.v - l.v) } else { 0.0 };
                            (dhw, thw, ttc, sign * l.v, id_of(j))
                        }
                        None => (0.0, 0.0, 0.0, 0.0, 0),
                    };
                    let (lp, la, lf) = neighbours(left_lane(lane), i);
                    let (rp, ra, rf) = neighbours(right_lane(lane), i);
                    let m = meta.entry(id).or_insert_with(|| MetaAcc {
                        id,
                        length: v.length,
                        width: v.width,
                        truck: v.truck,
                        direction: dir,
                        first: frame,
                        last: frame,
                        x_first: x,
                        x_last: x,
                        v_min: f64::INFINITY,
                        v_max: f64::NEG_INFINITY,
                        v_sum: 0.0,
                        dhw_min: f64::INFINITY,
                        thw_min: f64::INFINITY,
                        ttc_min: f64::INFINITY,
                        lane_last: lane,
                        lane_changes: 0,
                        prev_y: y,
                        prev_vy: 0.0,
                    });
                    let vy = if m.first == frame {
                        0.0
                    } else {
                        (y - m.prev_y) / DT
                    };
                    let ay = if m.first == frame {
                        0.0
                    } else {
                        (vy - m.prev_vy) / DT
                    };
                    m.prev_y = y;
                    m.prev_vy = vy;
                    m.last = frame;
                    m.x_last = x;
                    m.v_min = m.v_min.min(v.v);
                    m.v_max = m.v_max.max(v.v);
                    m.v_sum += v.v;
                    if pid != 0 {
                        m.dhw_min = m.dhw_min.min(dhw);
                        if thw > 0.0 {
                            m.thw_min = m.thw_min.min(thw);
                        }
                        if ttc > 0.0 {
                            m.ttc_min = m.ttc_min.min(ttc);
                        }
                    }
                    if lane != m.lane_last {
                        m.lane_changes += 1;
                        m.lane_last = lane;
                    }
                    let fid = follow.map_or(0, id_of);
                    let line = pending.entry(id).or_default();
                    let _ = writeln!(
                        line,
                        "{frame},{id},{},{},{:.2},{:.2},{},{},{},{},{},{},{},{},{},{},{pid},{fid},{lp},{la},{lf},{rp},{ra},{rf},{lane}",
                        f2(x),
                        f2(y),
                        v.length,
                        v.width,
                        f2(sign * v.v),
                        f2(-sign * vy),
                        f2(sign * v.a),
                        f2(-sign * ay),
                        f2(geo.section_start + geo.section_len - v.s),
                        f2(v.s - v.length - geo.section_start),
                        f2(dhw),
                        f2(thw),
                        f2(ttc),
                        f2(pxv),
                    );
                    rows += 1;
                    // The generator's own leader (visible or not) and the gap to it now.
                    let leader = v.leader.and_then(|(key, _)| {
                        let l = &road.vehicles[*index_of.get(&key)?];
                        ids.get(&(dir, key)).map(|&lid| (lid, l.s - l.length - v.s))
                    });
                    truth.id.push(id);
                    truth.frame.push(frame);
                    truth.mode.push(v.mode.name());
                    truth.leader.push(leader.map(|l| l.0));
                    truth.gap.push(leader.map(|l| l.1));
                    truth.v.push(v.v);
                    truth.a.push(v.a);
                    truth.lane.push(lane);
                    *mode_counts.entry(v.mode.name()).or_default() += 1;
                }
            }
        }
        // Vehicles that were visible and are not any more have complete tracks.
        for (&id, m) in &meta {
            if m.last == frame - 1 && !finished.contains(&id) && !visible_now.contains(&id) {
                finished.insert(id);
            }
        }
        while finished.contains(&flushed) {
            if let Some(text) = pending.remove(&flushed) {
                w.write_all(text.as_bytes()).map_err(io)?;
            }
            flushed += 1;
        }
    }
    for (_, text) in std::mem::take(&mut pending) {
        w.write_all(text.as_bytes()).map_err(io)?;
    }
    w.flush().map_err(io)?;
    drop(w);

    let meta_path = out_dir.join(format!("{number}_tracksMeta.csv"));
    let (meta_file, totals) = write_tracks_meta(&meta_path, &meta)?;
    let rec_path = out_dir.join(format!("{number}_recordingMeta.csv"));
    let rec_file = write_recording_meta(&rec_path, r, opts, frames, meta.len(), &totals)?;
    let gt_path = out_dir.join(format!("{number}_groundtruth.parquet"));
    write_groundtruth(&gt_path, r, truth)?;
    tracks_file.commit()?;
    meta_file.commit()?;
    rec_file.commit()?;
    Ok(SynthRecording {
        number,
        tracks: tracks_path,
        vehicles: meta.len(),
        rows,
        mode_frames: mode_counts
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
    })
}

/// Vehicle counts and totals over a recording's tracks meta, for its recording meta.
#[derive(Debug, Default)]
struct Totals {
    cars: usize,
    trucks: usize,
    /// Distance driven by all vehicles, m.
    dist_total: f64,
    /// Time driven by all vehicles, s.
    time_total: f64,
}

/// Writes `NN_tracksMeta.csv` (returned uncommitted: a recording's files commit together).
fn write_tracks_meta(
    meta_path: &Path,
    meta: &BTreeMap<i64, MetaAcc>,
) -> Result<(AtomicFile, Totals)> {
    let (meta_file, handle) = AtomicFile::create(meta_path)?;
    let mut mw = BufWriter::new(handle);
    let io2 = |e| Error::io(meta_path, e);
    writeln!(mw, "{}", TRACKS_META_COLUMNS.join(",")).map_err(io2)?;
    let mut t = Totals::default();
    let neg = |v: f64| if v.is_finite() { f2(v) } else { "-1.00".into() };
    for m in meta.values() {
        let n = m.last - m.first + 1;
        let dist = (m.x_last - m.x_first).abs();
        t.dist_total += dist;
        t.time_total += n as f64 / FRAME_RATE;
        if m.truck {
            t.trucks += 1;
        } else {
            t.cars += 1;
        }
        writeln!(
            mw,
            "{},{:.2},{:.2},{},{},{n},{},{},{},{},{},{},{},{},{},{}",
            m.id,
            m.length,
            m.width,
            m.first,
            m.last,
            if m.truck { "Truck" } else { "Car" },
            m.direction,
            f2(dist),
            f2(m.v_min),
            f2(m.v_max),
            f2(m.v_sum / n as f64),
            neg(m.dhw_min),
            neg(m.thw_min),
            neg(m.ttc_min),
            m.lane_changes
        )
        .map_err(io2)?;
    }
    mw.flush().map_err(io2)?;
    drop(mw);

    Ok((meta_file, t))
}

/// Writes `NN_recordingMeta.csv` (returned uncommitted).
fn write_recording_meta(
    rec_path: &Path,
    r: usize,
    opts: &SynthOptions,
    frames: i64,
    vehicles: usize,
    t: &Totals,
) -> Result<AtomicFile> {
    let (rec_file, handle) = AtomicFile::create(rec_path)?;
    let mut rw = BufWriter::new(handle);
    let io3 = |e| Error::io(rec_path, e);
    let marks = |y0: f64| {
        (0..=opts.lanes)
            .map(|i| format!("{:.2}", y0 + i as f64 * LANE_W))
            .collect::<Vec<_>>()
            .join(";")
    };
    writeln!(rw, "{}", RECORDING_META_COLUMNS.join(",")).map_err(io3)?;
    writeln!(
        rw,
        "{r},25,7,-1.00,12.2026,Tue,08:00,{},{},{},{},{},{},{},{}",
        sci(frames as f64 / FRAME_RATE),
        f2(t.dist_total),
        f2(t.time_total),
        vehicles,
        t.cars,
        t.trucks,
        marks(UPPER_Y0),
        marks(LOWER_Y0)
    )
    .map_err(io3)?;
    rw.flush().map_err(io3)?;
    drop(rw);

    Ok(rec_file)
}

/// Writes `NN_groundtruth.parquet`.
fn write_groundtruth(gt_path: &Path, r: usize, truth: Truth) -> Result<()> {
    let n = truth.id.len();
    let batch = RecordBatch::try_new(
        groundtruth_schema(),
        vec![
            Arc::new(Int64Array::from(vec![r as i64; n])) as ArrayRef,
            Arc::new(Int64Array::from(truth.id)),
            Arc::new(Int64Array::from(truth.frame)),
            Arc::new(StringArray::from(truth.mode)),
            Arc::new(Int64Array::from(truth.leader)),
            Arc::new(Float64Array::from(truth.gap)),
            Arc::new(Float64Array::from(truth.v)),
            Arc::new(Float64Array::from(truth.a)),
            Arc::new(Int64Array::from(truth.lane)),
        ],
    )
    .map_err(|e| Error::output(gt_path, e))?;
    let mut gw = BatchWriter::create(gt_path, groundtruth_schema())?;
    gw.write(&batch)?;
    gw.finish()?;
    Ok(())
}
