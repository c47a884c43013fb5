//! `cf-scan convert --to mcap --format ros2`: each highD vehicle's drive as a ROS 2 bag in MCAP
//! (CDR): `nav_msgs/msg/Odometry` of its `base_link` in the `map` frame, its acceleration as
//! `geometry_msgs/msg/AccelWithCovarianceStamped`, and its neighbours as Autoware
//! `autoware_perception_msgs/msg/TrackedObjects` in the `map` frame, with a `vehicle_info`
//! metadata record, the way Autoware records them.
//!
//! The map frame is the road's: x along the driving direction of the ego's carriageway, y to
//! its left (REP-103), so headings are 0 and the speeds along them are highD's longitudinal
//! speeds. base_link is the rear axle (REP-105): wheel base 0.6, front overhang 0.2 and rear
//! overhang 0.2 of the vehicle's length.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::json;

use super::ros::schema::{Schema, Wire};
use super::ros::write::encode;
use super::writer::{LogLayout, McapWriter, with_sources};
use crate::ingest::csv::{CsvTable, Kind};
use crate::ingest::highd::extract::{direction_median, flipped};
use crate::ingest::highd::{Recording, TRACKS_COLUMNS};
use crate::io::AtomicFile;
use crate::{Error, Result};

pub const ODOMETRY: &str = include_str!("../../../schemas/ros2/nav_msgs__msg__Odometry.msg");
pub const ACCEL: &str =
    include_str!("../../../schemas/ros2/geometry_msgs__msg__AccelWithCovarianceStamped.msg");
pub const TRACKED_OBJECTS: &str =
    include_str!("../../../schemas/ros2/autoware_perception_msgs__msg__TrackedObjects.msg");

/// Topics written (Autoware's).
pub const EGO_TOPIC: &str = "/localization/kinematic_state";
pub const ACCEL_TOPIC: &str = "/localization/acceleration";
pub const OBJECTS_TOPIC: &str = "/perception/object_recognition/tracking/objects";

/// Fractions of a vehicle's length: wheel base, front overhang (rear overhang: the rest).
const WHEEL_BASE: f64 = 0.6;
const FRONT_OVERHANG: f64 = 0.2;

/// The lateral columns of a highD tracks file (which pair extraction does not read), in the
/// (id, frame) order of [`crate::ingest::highd::Tracks`].
struct Lateral {
    y: Vec<f64>,
    height: Vec<f64>,
    y_velocity: Vec<f64>,
    neighbours: [Vec<i64>; 6],
}

const NEIGHBOURS: [&str; 6] = [
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
];

fn read_lateral(rec: &Recording) -> Result<Lateral> {
    let path = &rec.files.tracks;
    let header: Vec<String> = TRACKS_COLUMNS.iter().map(|s| s.to_string()).collect();
    let mut cols: Vec<String> = ["frame", "id", "y", "height", "yVelocity"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    cols.extend(NEIGHBOURS.iter().map(|s| s.to_string()));
    let t = CsvTable::read(
        path,
        &header,
        |c| match c {
            "frame" | "id" | "laneId" => Kind::I64,
            c if c.ends_with("Id") => Kind::I64,
            _ => Kind::F64,
        },
        Some(&cols),
    )?;
    let (frame, id) = (t.i64("frame")?, t.i64("id")?);
    let mut order: Vec<usize> = (0..frame.len()).collect();
    order.sort_by_key(|&i| (id[i], frame[i]));
    let pick_f = |v: Vec<f64>| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let pick_i = |v: Vec<i64>| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let l = Lateral {
        y: pick_f(t.f64("y")?),
        height: pick_f(t.f64("height")?),
        y_velocity: pick_f(t.f64("yVelocity")?),
        neighbours: [
            pick_i(t.i64(NEIGHBOURS[0])?),
            pick_i(t.i64(NEIGHBOURS[1])?),
            pick_i(t.i64(NEIGHBOURS[2])?),
            pick_i(t.i64(NEIGHBOURS[3])?),
            pick_i(t.i64(NEIGHBOURS[4])?),
            pick_i(t.i64(NEIGHBOURS[5])?),
        ],
    };
    if l.y.len() != rec.tracks.len() {
        return Err(Error::input(
            path,
            "the lateral columns have another row count",
        ));
    }
    Ok(l)
}

fn stamp(ns: i64) -> serde_json::Value {
    json!({"sec": ns.div_euclid(1_000_000_000), "nanosec": ns.rem_euclid(1_000_000_000)})
}

/// Writes one ROS 2 MCAP per vehicle of `rec` into `dir`; returns the files written.
pub fn convert_recording_ros2(
    rec: &Recording,
    dir: &Path,
    layout: LogLayout,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let t = &rec.tracks;
    let lat = read_lateral(rec)?;
    let compile = |name: &str, text: &str| {
        Schema::compile(name, text, Wire::Cdr).expect("the built-in ROS 2 schemas compile")
    };
    let s_odom = compile("nav_msgs/msg/Odometry", ODOMETRY);
    let s_acc = compile("geometry_msgs/msg/AccelWithCovarianceStamped", ACCEL);
    let s_obj = compile(
        "autoware_perception_msgs/msg/TrackedObjects",
        TRACKED_OBJECTS,
    );
    let ns_per_frame = 1e9 / rec.meta.frame_rate;
    // Autoware labels: CAR 1, TRUCK 2, else UNKNOWN 0.
    let label: BTreeMap<i64, u8> = rec
        .tracks_meta
        .iter()
        .map(|m| {
            let c = m.class.to_ascii_lowercase();
            (
                m.id,
                if c == "car" {
                    1
                } else if c == "truck" {
                    2
                } else {
                    0
                },
            )
        })
        .collect();
    let signs: BTreeMap<i64, i32> = t
        .vehicle_ids()
        .into_iter()
        .map(|id| (id, t.rows(id).map_or(0, |r| direction_median(t, r))))
        .collect();
    // Road frame of a row: rear-bumper x along the driving direction, centre y to the left.
    let road = |i: usize, sign: i32| {
        let (x, v, a) = flipped(t, i, sign);
        let s = if sign < 0 { 1.0 } else { -1.0 };
        let y = s * (lat.y[i] + lat.height[i] / 2.0);
        (x, y, v, a, s * lat.y_velocity[i] + 0.0)
    };
    let mut written = Vec::new();
    for id in t.vehicle_ids() {
        let rows = t.rows(id).expect("listed vehicle");
        let sign = signs[&id];
        let name = format!("highd-{}-{id}", rec.files.number);
        let path = dir.join(format!("{name}.mcap"));
        let len = t.width[rows.start];
        let (wb, fo) = (WHEEL_BASE * len, FRONT_OVERHANG * len);
        let ro = len - wb - fo;
        let (file, handle) = AtomicFile::create(&path)?;
        let e = |e: mcap::McapError| Error::output(&path, with_sources(&e));
        let mut opts = mcap::WriteOptions::new()
            .compression(layout.compression)
            .use_chunks(layout.chunked)
            .profile("ros2")
            .library(format!("cf-scan {}", env!("CARGO_PKG_VERSION")));
        if layout.chunked {
            opts = opts.chunk_size(Some(layout.chunk_size));
        }
        let mut w = McapWriter::new(opts.create(BufWriter::new(handle)).map_err(e)?);
        let info: BTreeMap<String, String> = [
            ("wheel_base", wb),
            ("front_overhang", fo),
            ("rear_overhang", ro),
            ("vehicle_width", lat.height[rows.start]),
            ("left_overhang", 0.1),
            ("right_overhang", 0.1),
            ("vehicle_height", 1.5),
            ("wheel_tread", (lat.height[rows.start] - 0.2).max(0.5)),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), format!("{v:?}")))
        .collect();
        w.write_metadata(&mcap::records::Metadata {
            name: "vehicle_info".into(),
            metadata: info,
        })
        .map_err(e)?;
        let mut chan =
            |topic: &str, ty: &str, text: &str| -> std::result::Result<u16, mcap::McapError> {
                let s = w.add_schema(ty, "ros2msg", text.as_bytes())?;
                w.add_channel(s, topic, "cdr", &BTreeMap::new())
            };
        let c_odom = chan(EGO_TOPIC, "nav_msgs/msg/Odometry", ODOMETRY).map_err(e)?;
        let c_acc = chan(
            ACCEL_TOPIC,
            "geometry_msgs/msg/AccelWithCovarianceStamped",
            ACCEL,
        )
        .map_err(e)?;
        let c_obj = chan(
            OBJECTS_TOPIC,
            "autoware_perception_msgs/msg/TrackedObjects",
            TRACKED_OBJECTS,
        )
        .map_err(e)?;
        let mut seq = 0u32;
        for i in rows {
            let frame = t.frame[i];
            let ns = (frame as f64 * ns_per_frame).round() as i64;
            let (x, y, v, a, vy) = road(i, sign);
            let header = |f: &str| json!({"stamp": stamp(ns), "frame_id": f});
            let odom = json!({
                "header": header("map"),
                "child_frame_id": "base_link",
                "pose": {"pose": {"position": {"x": x + ro, "y": y}, "orientation": {"w": 1.0}}},
                "twist": {"twist": {"linear": {"x": v, "y": vy}}},
            });
            let acc =
                json!({"header": header("base_link"), "accel": {"accel": {"linear": {"x": a}}}});
            let mut objects = Vec::new();
            let mut others: Vec<i64> = vec![t.preceding_id[i], t.following_id[i]];
            others.extend(lat.neighbours.iter().map(|n| n[i]));
            others.retain(|o| *o > 0);
            others.sort_unstable();
            others.dedup();
            for o in others {
                let Some(j) = t.row_at(o, frame) else {
                    continue;
                };
                let so = signs.get(&o).copied().unwrap_or(0);
                if so != sign {
                    continue;
                }
                let (xo, yo, vo, ao, vyo) = road(j, so);
                let lo = t.width[j];
                let mut uuid = [0u8; 16];
                uuid[..8].copy_from_slice(&(o as u64).to_le_bytes());
                objects.push(json!({
                    "object_id": {"uuid": uuid.to_vec()},
                    "existence_probability": 1.0,
                    "classification": [{"label": label.get(&o).copied().unwrap_or(0), "probability": 1.0}],
                    "kinematics": {
                        "pose_with_covariance": {"pose": {"position": {"x": xo + lo / 2.0, "y": yo}, "orientation": {"w": 1.0}}},
                        "twist_with_covariance": {"twist": {"linear": {"x": vo, "y": vyo}}},
                        "acceleration_with_covariance": {"accel": {"linear": {"x": ao}}},
                        "orientation_availability": 2,
                        "is_stationary": false,
                    },
                    "shape": {"type": 0, "dimensions": {"x": lo, "y": lat.height[j], "z": 1.5}},
                }));
            }
            let objs = json!({"header": header("map"), "objects": objects});
            for (ch, schema, msg) in [
                (c_odom, &s_odom, &odom),
                (c_acc, &s_acc, &acc),
                (c_obj, &s_obj, &objs),
            ] {
                let data = encode(schema, msg).map_err(|why| Error::output(&path, why))?;
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ch,
                        sequence: seq,
                        log_time: ns as u64,
                        publish_time: ns as u64,
                    },
                    &data,
                )
                .map_err(e)?;
                seq += 1;
            }
        }
        w.finish().map_err(e)?;
        file.commit()?;
        written.push(path);
    }
    Ok(written)
}
