//! highD recordings: `NN_tracks.csv`, `NN_tracksMeta.csv` and `NN_recordingMeta.csv`, read with
//! the official column set and order (highD format, version 1.0).

pub mod extract;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::csv::{CsvTable, Kind, expect_header, read_header};
use crate::{Error, Result};

/// Official columns of `NN_tracks.csv`, in order.
pub const TRACKS_COLUMNS: [&str; 25] = [
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "frontSightDistance",
    "backSightDistance",
    "dhw",
    "thw",
    "ttc",
    "precedingXVelocity",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
];

/// Official columns of `NN_tracksMeta.csv`, in order.
pub const TRACKS_META_COLUMNS: [&str; 16] = [
    "id",
    "width",
    "height",
    "initialFrame",
    "finalFrame",
    "numFrames",
    "class",
    "drivingDirection",
    "traveledDistance",
    "minXVelocity",
    "maxXVelocity",
    "meanXVelocity",
    "minDHW",
    "minTHW",
    "minTTC",
    "numLaneChanges",
];

/// Official columns of `NN_recordingMeta.csv`, in order.
pub const RECORDING_META_COLUMNS: [&str; 15] = [
    "id",
    "frameRate",
    "locationId",
    "speedLimit",
    "month",
    "weekDay",
    "startTime",
    "duration",
    "totalDrivenDistance",
    "totalDrivenTime",
    "numVehicles",
    "numCars",
    "numTrucks",
    "upperLaneMarkings",
    "lowerLaneMarkings",
];

/// The three files of one highD recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingFiles {
    /// The recording number as written in the file names (`"01"`).
    pub number: String,
    pub tracks: PathBuf,
    pub tracks_meta: PathBuf,
    pub recording_meta: PathBuf,
}

impl RecordingFiles {
    /// The files of the recording whose tracks file is `tracks` (meta files beside it).
    pub fn from_tracks(tracks: &Path) -> Result<RecordingFiles> {
        let name = tracks.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let number = name
            .strip_suffix("_tracks.csv")
            .filter(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
            .ok_or_else(|| {
                Error::input(
                    tracks,
                    "not a highD tracks file (expected a name like 01_tracks.csv)",
                )
            })?
            .to_string();
        let dir = tracks.parent().unwrap_or(Path::new("."));
        let files = RecordingFiles {
            tracks: tracks.to_path_buf(),
            tracks_meta: dir.join(format!("{number}_tracksMeta.csv")),
            recording_meta: dir.join(format!("{number}_recordingMeta.csv")),
            number,
        };
        for meta in [&files.tracks_meta, &files.recording_meta] {
            if !meta.is_file() {
                return Err(Error::input(
                    tracks,
                    format!(
                        "its meta file {} is missing (a highD recording needs all three files)",
                        meta.display()
                    ),
                ));
            }
        }
        Ok(files)
    }
}

/// The recordings of a highD `data/` directory, in recording-number order.
///
/// Meta files without a tracks file are listed in the second value (they can be inspected but
/// hold no trajectories).
pub fn scan_dir(dir: &Path) -> Result<(Vec<RecordingFiles>, Vec<String>)> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut tracks = Vec::new();
    let mut meta_only = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if let Some(n) = name.strip_suffix("_tracks.csv") {
            if n.chars().all(|c| c.is_ascii_digit()) && !n.is_empty() {
                tracks.push(path.clone());
            }
        } else if let Some(n) = name.strip_suffix("_recordingMeta.csv") {
            meta_only.push(n.to_string());
        }
    }
    tracks.sort();
    let recs = tracks
        .iter()
        .map(|t| RecordingFiles::from_tracks(t))
        .collect::<Result<Vec<_>>>()?;
    meta_only.retain(|n| !recs.iter().any(|r| &r.number == n));
    meta_only.sort();
    Ok((recs, meta_only))
}

/// `NN_recordingMeta.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordingMeta {
    pub id: i64,
    /// Frames per second of the tracks file.
    pub frame_rate: f64,
    pub location_id: i64,
    /// Speed limit, m/s (−1 when there is none).
    pub speed_limit: f64,
    pub month: String,
    pub week_day: String,
    pub start_time: String,
    /// Recording duration, s.
    pub duration: f64,
    /// Sum of the distances driven by all vehicles, m.
    pub total_driven_distance: f64,
    /// Sum of the times all vehicles were visible, s.
    pub total_driven_time: f64,
    pub num_vehicles: i64,
    pub num_cars: i64,
    pub num_trucks: i64,
    /// y of the lane markings of the upper carriageway (driving towards −x), m.
    pub upper_lane_markings: Vec<f64>,
    /// y of the lane markings of the lower carriageway (driving towards +x), m.
    pub lower_lane_markings: Vec<f64>,
}

impl RecordingMeta {
    pub fn read(path: &Path) -> Result<RecordingMeta> {
        let header = read_header(path)?;
        expect_header(path, &header, &RECORDING_META_COLUMNS)?;
        let t = CsvTable::read(
            path,
            &header,
            |c| match c {
                "id" | "locationId" | "numVehicles" | "numCars" | "numTrucks" => Kind::I64,
                "frameRate"
                | "speedLimit"
                | "duration"
                | "totalDrivenDistance"
                | "totalDrivenTime" => Kind::F64,
                _ => Kind::Str,
            },
            None,
        )?;
        if t.rows() != 1 {
            return Err(Error::input(
                path,
                format!("expected exactly one data row, found {}", t.rows()),
            ));
        }
        let markings = |col: &str| -> Result<Vec<f64>> {
            t.str(col)?[0]
                .split(';')
                .filter(|s| !s.trim().is_empty())
                .map(|s| {
                    s.trim()
                        .parse::<f64>()
                        .map_err(|_| Error::input(path, format!("`{col}`: `{s}` is not a number")))
                })
                .collect()
        };
        let meta = RecordingMeta {
            id: t.i64("id")?[0],
            frame_rate: t.f64("frameRate")?[0],
            location_id: t.i64("locationId")?[0],
            speed_limit: t.f64("speedLimit")?[0],
            month: t.str("month")?.remove(0),
            week_day: t.str("weekDay")?.remove(0),
            start_time: t.str("startTime")?.remove(0),
            duration: t.f64("duration")?[0],
            total_driven_distance: t.f64("totalDrivenDistance")?[0],
            total_driven_time: t.f64("totalDrivenTime")?[0],
            num_vehicles: t.i64("numVehicles")?[0],
            num_cars: t.i64("numCars")?[0],
            num_trucks: t.i64("numTrucks")?[0],
            upper_lane_markings: markings("upperLaneMarkings")?,
            lower_lane_markings: markings("lowerLaneMarkings")?,
        };
        if !(meta.frame_rate.is_finite() && meta.frame_rate > 0.0) {
            return Err(Error::input(
                path,
                format!("frameRate must be positive, found {}", meta.frame_rate),
            ));
        }
        Ok(meta)
    }
}

/// One row of `NN_tracksMeta.csv`: a vehicle's static description.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackMeta {
    pub id: i64,
    /// Bounding-box size along x: the vehicle length, m.
    pub width: f64,
    /// Bounding-box size along y: the vehicle width, m.
    pub height: f64,
    pub initial_frame: i64,
    pub final_frame: i64,
    pub num_frames: i64,
    /// `Car` or `Truck`.
    pub class: String,
    /// 1 = driving towards −x (upper carriageway), 2 = towards +x.
    pub driving_direction: i64,
    /// m.
    pub traveled_distance: f64,
    /// m/s.
    pub min_x_velocity: f64,
    pub max_x_velocity: f64,
    pub mean_x_velocity: f64,
    /// m (−1: none).
    pub min_dhw: f64,
    /// s (−1: none).
    pub min_thw: f64,
    /// s (−1: none).
    pub min_ttc: f64,
    pub num_lane_changes: i64,
}

/// `NN_tracksMeta.csv`, in file order.
pub fn read_tracks_meta(path: &Path) -> Result<Vec<TrackMeta>> {
    let header = read_header(path)?;
    expect_header(path, &header, &TRACKS_META_COLUMNS)?;
    let t = CsvTable::read(
        path,
        &header,
        |c| match c {
            "id" | "initialFrame" | "finalFrame" | "numFrames" | "drivingDirection"
            | "numLaneChanges" => Kind::I64,
            "class" => Kind::Str,
            _ => Kind::F64,
        },
        None,
    )?;
    let id = t.i64("id")?;
    let width = t.f64("width")?;
    let height = t.f64("height")?;
    let initial = t.i64("initialFrame")?;
    let fin = t.i64("finalFrame")?;
    let num = t.i64("numFrames")?;
    let class = t.str("class")?;
    let dir = t.i64("drivingDirection")?;
    let dist = t.f64("traveledDistance")?;
    let (minv, maxv, meanv) = (
        t.f64("minXVelocity")?,
        t.f64("maxXVelocity")?,
        t.f64("meanXVelocity")?,
    );
    let (dhw, thw, ttc) = (t.f64("minDHW")?, t.f64("minTHW")?, t.f64("minTTC")?);
    let lc = t.i64("numLaneChanges")?;
    let mut out = Vec::with_capacity(t.rows());
    for i in 0..t.rows() {
        if fin[i] - initial[i] + 1 != num[i] {
            return Err(Error::input(
                path,
                format!(
                    "vehicle {}: numFrames {} does not match initialFrame {}..finalFrame {}",
                    id[i], num[i], initial[i], fin[i]
                ),
            ));
        }
        if !matches!(dir[i], 1 | 2) {
            return Err(Error::input(
                path,
                format!(
                    "vehicle {}: drivingDirection must be 1 or 2, found {}",
                    id[i], dir[i]
                ),
            ));
        }
        out.push(TrackMeta {
            id: id[i],
            width: width[i],
            height: height[i],
            initial_frame: initial[i],
            final_frame: fin[i],
            num_frames: num[i],
            class: class[i].clone(),
            driving_direction: dir[i],
            traveled_distance: dist[i],
            min_x_velocity: minv[i],
            max_x_velocity: maxv[i],
            mean_x_velocity: meanv[i],
            min_dhw: dhw[i],
            min_thw: thw[i],
            min_ttc: ttc[i],
            num_lane_changes: lc[i],
        });
    }
    Ok(out)
}

/// The columns of `NN_tracks.csv` that pair extraction uses, sorted by (id, frame), with an
/// index from vehicle id to its rows.
#[derive(Debug, Clone, Default)]
pub struct Tracks {
    pub frame: Vec<i64>,
    pub id: Vec<i64>,
    /// Upper-left corner of the bounding box along x (image coordinates), m.
    pub x: Vec<f64>,
    /// Bounding-box size along x (vehicle length), m.
    pub width: Vec<f64>,
    /// m/s, signed along x.
    pub x_velocity: Vec<f64>,
    /// m/s², signed along x.
    pub x_acceleration: Vec<f64>,
    /// Distance headway, m (0: no preceding vehicle).
    pub dhw: Vec<f64>,
    pub preceding_id: Vec<i64>,
    pub following_id: Vec<i64>,
    pub lane_id: Vec<i64>,
    rows_of: HashMap<i64, std::ops::Range<usize>>,
}

impl Tracks {
    /// Reads `NN_tracks.csv` (official header required; every column is type-checked).
    pub fn read(path: &Path) -> Result<Tracks> {
        let header = read_header(path)?;
        expect_header(path, &header, &TRACKS_COLUMNS)?;
        let t = CsvTable::read(
            path,
            &header,
            |c| match c {
                "frame" | "id" | "laneId" => Kind::I64,
                c if c.ends_with("Id") => Kind::I64,
                _ => Kind::F64,
            },
            None,
        )?;
        if t.rows() == 0 {
            return Err(Error::input(
                path,
                "the tracks file has a header but no rows",
            ));
        }
        let mut tr = Tracks {
            frame: t.i64("frame")?,
            id: t.i64("id")?,
            x: t.f64("x")?,
            width: t.f64("width")?,
            x_velocity: t.f64("xVelocity")?,
            x_acceleration: t.f64("xAcceleration")?,
            dhw: t.f64("dhw")?,
            preceding_id: t.i64("precedingId")?,
            following_id: t.i64("followingId")?,
            lane_id: t.i64("laneId")?,
            rows_of: HashMap::new(),
        };
        drop(t);
        tr.sort_and_index(path)?;
        Ok(tr)
    }

    fn sort_and_index(&mut self, path: &Path) -> Result<()> {
        let n = self.frame.len();
        let sorted =
            (1..n).all(|i| (self.id[i - 1], self.frame[i - 1]) < (self.id[i], self.frame[i]));
        if !sorted {
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by_key(|&i| (self.id[i], self.frame[i]));
            if let Some(w) = order
                .windows(2)
                .find(|w| (self.id[w[0]], self.frame[w[0]]) == (self.id[w[1]], self.frame[w[1]]))
            {
                return Err(Error::input(
                    path,
                    format!(
                        "vehicle {} appears twice in frame {}",
                        self.id[w[0]], self.frame[w[0]]
                    ),
                ));
            }
            fn perm<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
                *v = order.iter().map(|&i| v[i]).collect();
            }
            perm(&mut self.frame, &order);
            perm(&mut self.id, &order);
            perm(&mut self.x, &order);
            perm(&mut self.width, &order);
            perm(&mut self.x_velocity, &order);
            perm(&mut self.x_acceleration, &order);
            perm(&mut self.dhw, &order);
            perm(&mut self.preceding_id, &order);
            perm(&mut self.following_id, &order);
            perm(&mut self.lane_id, &order);
        }
        self.rows_of.clear();
        let mut start = 0;
        for i in 1..=n {
            if i == n || self.id[i] != self.id[start] {
                self.rows_of.insert(self.id[start], start..i);
                start = i;
            }
        }
        Ok(())
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.frame.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// The rows of vehicle `id`, in frame order.
    pub fn rows(&self, id: i64) -> Option<std::ops::Range<usize>> {
        self.rows_of.get(&id).cloned()
    }

    /// The row of vehicle `id` at `frame`.
    pub fn row_at(&self, id: i64, frame: i64) -> Option<usize> {
        let r = self.rows_of.get(&id)?;
        let frames = &self.frame[r.clone()];
        // Frames of a highD vehicle are consecutive, so the direct offset almost always hits.
        let guess = frame - frames[0];
        if guess >= 0 && (guess as usize) < frames.len() && frames[guess as usize] == frame {
            return Some(r.start + guess as usize);
        }
        frames.binary_search(&frame).ok().map(|k| r.start + k)
    }

    /// Vehicle ids in ascending order.
    pub fn vehicle_ids(&self) -> Vec<i64> {
        let mut ids: Vec<i64> = self.rows_of.keys().copied().collect();
        ids.sort_unstable();
        ids
    }
}

/// One highD recording in memory.
#[derive(Debug, Clone)]
pub struct Recording {
    pub files: RecordingFiles,
    pub meta: RecordingMeta,
    pub tracks_meta: Vec<TrackMeta>,
    pub tracks: Tracks,
}

impl Recording {
    /// Reads the three files of a recording and checks that they agree with each other.
    pub fn read(files: &RecordingFiles) -> Result<Recording> {
        let meta = RecordingMeta::read(&files.recording_meta)?;
        let tracks_meta = read_tracks_meta(&files.tracks_meta)?;
        let tracks = Tracks::read(&files.tracks)?;
        for tm in &tracks_meta {
            match tracks.rows(tm.id) {
                Some(r) if r.len() as i64 == tm.num_frames => {}
                Some(r) => {
                    return Err(Error::input(
                        &files.tracks,
                        format!(
                            "vehicle {} has {} rows but {} says numFrames = {}",
                            tm.id,
                            r.len(),
                            files.tracks_meta.display(),
                            tm.num_frames
                        ),
                    ));
                }
                None => {
                    return Err(Error::input(
                        &files.tracks,
                        format!(
                            "vehicle {} of {} has no rows",
                            tm.id,
                            files.tracks_meta.display()
                        ),
                    ));
                }
            }
        }
        if tracks_meta.len() != tracks.vehicle_ids().len() {
            return Err(Error::input(
                &files.tracks,
                format!(
                    "{} vehicles in the tracks file but {} in {}",
                    tracks.vehicle_ids().len(),
                    tracks_meta.len(),
                    files.tracks_meta.display()
                ),
            ));
        }
        Ok(Recording {
            files: files.clone(),
            meta,
            tracks_meta,
            tracks,
        })
    }
}
