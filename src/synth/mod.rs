//! Synthetic highD recordings with ground truth.
//!
//! [`generate`] simulates both carriageways of a long motorway and records a 420 m section of it
//! the way highD's drone does, writing the three official highD files per recording
//! (`NN_tracks.csv`, `NN_tracksMeta.csv`, `NN_recordingMeta.csv`, 25 Hz) and a ground-truth sidecar
//! `NN_groundtruth.parquet` (schema in `schemas/groundtruth.md`) saying, per vehicle and frame,
//! which mode the driver model was in, and its own speed, acceleration, leader and gap.

pub mod sim;
mod tracks;

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};

use crate::ingest::highd::{RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS};
use crate::io::{AtomicFile, BatchWriter};
use crate::{Error, Result};
pub use sim::Interaction;
use sim::{Carriageway, DT, Geometry, Scenario};
use tracks::Tracker;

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
    /// How drivers respond to their leaders: the normal world or a control.
    pub interaction: Interaction,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            recordings: 1,
            minutes: 15.0,
            seed: 1,
            lanes: 3,
            interaction: Interaction::Normal,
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
        Field::new("influence", DataType::Float64, false),
        Field::new("emergency", DataType::Boolean, false),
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
    influence: Vec<f64>,
    emergency: Vec<bool>,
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
    let (s1, s2) = if opts.interaction == Interaction::None {
        // Congestion waves are made by drivers responding to their leaders.
        (free.clone(), free)
    } else if opts.interaction == Interaction::Strong {
        // Drivers who always react keep up a higher flow through the bottleneck than the
        // normal world's (whose drifting spells leave larger gaps): more inflow makes both
        // carriageways congest, so that pairs are as long.
        let dense = Scenario {
            inflow_congested: 0.65,
            ..congested
        };
        (dense.clone(), dense)
    } else if r % 2 == 1 {
        (congested, free)
    } else {
        (free, congested)
    };
    let w = opts.interaction;
    let mut roads = [
        (1i64, Carriageway::new(geo, s1, w, seed ^ 0x1111)),
        (2i64, Carriageway::new(geo, s2, w, seed ^ 0x2222)),
    ];
    for (_, c) in &mut roads {
        c.warm_up(420.0);
    }

    let tracks_path = out_dir.join(format!("{number}_tracks.csv"));
    let (tracks_file, handle) = AtomicFile::create(&tracks_path)?;
    let mut w = BufWriter::new(handle);
    let io = |e| Error::io(&tracks_path, e);
    writeln!(w, "{}", TRACKS_COLUMNS.join(",")).map_err(io)?;

    let mut tracker = Tracker::new();
    for k in 0..frames {
        let t = k as f64 * DT;
        let frame = k + 1;
        let mut visible_now: Vec<i64> = Vec::new();
        for (dir, road) in &mut roads {
            road.step(t);
            tracker.record_road(*dir, road, frame, &mut visible_now);
        }
        tracker
            .flush_finished(frame, &visible_now, &mut w)
            .map_err(io)?;
    }
    tracker.flush_all(&mut w).map_err(io)?;
    let Tracker {
        meta,
        rows,
        truth,
        mode_counts,
        ..
    } = tracker;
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
            Arc::new(Float64Array::from(truth.influence)),
            Arc::new(BooleanArray::from(truth.emergency)),
        ],
    )
    .map_err(|e| Error::output(gt_path, e))?;
    let mut gw = BatchWriter::create(gt_path, groundtruth_schema())?;
    gw.write(&batch)?;
    gw.finish()?;
    Ok(())
}
