//! Benchmark: reading and decoding a large fleet log (MCAP), cf-scan's protobuf format and ROS 2.
//!
//! `cargo run --release --example bench_fleet [-- MEGABYTES]` (default 1100) writes a synthetic
//! drive of the given size (ego state and 8 tracked objects at 25 Hz, uncompressed 1 MiB chunks,
//! as a recorder without compression writes it) to a temporary file, once in cf-scan's protobuf
//! format and once as a ROS 2 bag (CDR: Odometry, AccelWithCovarianceStamped and Autoware
//! TrackedObjects in the map frame, the leader found from geometry), then, each in a fresh
//! process so that peak memory (VmHWM) belongs to that phase alone:
//! - `scan`: the record pass alone (framing, chunk CRCs), MB/s and messages/s;
//! - `fleet`: the whole fleet read (decoding every message, leader choice, pairs at 5 Hz).
//!
//! Runs both at two file sizes (a quarter and the whole) so that growth of memory with file size
//! shows.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use prost::Message as _;
use prost_reflect::{DescriptorPool, DynamicMessage, Value};

fn peak_rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn write_log(path: &Path, megabytes: u64) -> (u64, f64) {
    let fds = cf_scan::ingest::fleet::file_descriptor_set();
    let pool = DescriptorPool::decode(fds.as_slice()).unwrap();
    let get = |n: &str| {
        pool.get_message_by_name(&format!("cf_scan.fleet.{n}"))
            .unwrap()
    };
    let (ego_d, list_d, obj_d) = (get("EgoState"), get("ObjectList"), get("TrackedObject"));
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(1 << 20))
        .create(f)
        .unwrap();
    let s1 = w
        .add_schema("cf_scan.fleet.EgoState", "protobuf", &fds)
        .unwrap();
    let s2 = w
        .add_schema("cf_scan.fleet.ObjectList", "protobuf", &fds)
        .unwrap();
    let c1 = w
        .add_channel(s1, "/ego/state", "protobuf", &BTreeMap::new())
        .unwrap();
    let c2 = w
        .add_channel(s2, "/perception/objects", "protobuf", &BTreeMap::new())
        .unwrap();
    let target = megabytes * 1_000_000;
    let t0 = Instant::now();
    let mut k = 0u64;
    let mut written = 0u64;
    while written < target {
        let t = k as f64 * 0.04;
        let ns = k * 40_000_000;
        let v = 25.0 + 5.0 * (t / 60.0).sin();
        let mut e = DynamicMessage::new(ego_d.clone());
        e.set_field_by_name("stamp_ns", Value::I64(ns as i64));
        e.set_field_by_name("vehicle_id", Value::String("bench-1".into()));
        e.set_field_by_name("speed", Value::F64(v));
        e.set_field_by_name("accel", Value::F64(5.0 / 60.0 * (t / 60.0).cos()));
        e.set_field_by_name("lane_id", Value::I64(2));
        e.set_field_by_name("length", Value::F64(4.6));
        let mut l = DynamicMessage::new(list_d.clone());
        l.set_field_by_name("stamp_ns", Value::I64(ns as i64));
        let objs: Vec<Value> = (0..8)
            .map(|j| {
                let mut o = DynamicMessage::new(obj_d.clone());
                // The leader changes every 90 s; others in the neighbouring lanes.
                let track = if j == 0 {
                    1 + (k / 2250) as i64
                } else {
                    1000 + j
                };
                o.set_field_by_name("track_id", Value::I64(track));
                o.set_field_by_name("class", Value::String("car".into()));
                o.set_field_by_name(
                    "lane_id",
                    Value::I64(if j == 0 { 2 } else { 1 + 2 * (j % 2) }),
                );
                o.set_field_by_name("in_ego_lane", Value::Bool(j == 0));
                o.set_field_by_name(
                    "gap",
                    Value::F64(if j == 0 {
                        30.0 + 5.0 * (t / 20.0).sin()
                    } else {
                        -40.0 + 12.0 * j as f64
                    }),
                );
                o.set_field_by_name("speed", Value::F64(v + 0.5 * (t / 20.0).cos()));
                o.set_field_by_name("accel", Value::F64(0.1));
                o.set_field_by_name("length", Value::F64(4.5));
                Value::Message(o)
            })
            .collect();
        l.set_field_by_name("objects", Value::List(objs));
        for (ch, data) in [(c1, e.encode_to_vec()), (c2, l.encode_to_vec())] {
            written += data.len() as u64 + 31;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: k as u32,
                    log_time: ns,
                    publish_time: ns,
                },
                &data,
            )
            .unwrap();
        }
        k += 1;
    }
    w.finish().unwrap();
    (2 * k, t0.elapsed().as_secs_f64())
}

/// The same drive as a ROS 2 bag: the ego on a straight road at x(t), its leader 30 ± 5 m
/// ahead in its lane, 7 cars in the lanes either side.
fn write_ros2_log(path: &Path, megabytes: u64) -> (u64, f64) {
    use cf_scan::ingest::fleet::ros::schema::{Schema, Wire};
    use cf_scan::ingest::fleet::ros::write::encode;
    use cf_scan::ingest::fleet::ros2_writer::{ACCEL, ODOMETRY, TRACKED_OBJECTS};
    use serde_json::json;
    let f = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(1 << 20))
        .create(f)
        .unwrap();
    let info: BTreeMap<String, String> = [
        ("wheel_base", "2.8"),
        ("front_overhang", "0.9"),
        ("rear_overhang", "0.9"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    w.write_metadata(&mcap::records::Metadata {
        name: "vehicle_info".into(),
        metadata: info,
    })
    .unwrap();
    let mut chans = Vec::new();
    let mut schemas = Vec::new();
    for (topic, ty, text) in [
        (
            "/localization/kinematic_state",
            "nav_msgs/msg/Odometry",
            ODOMETRY,
        ),
        (
            "/localization/acceleration",
            "geometry_msgs/msg/AccelWithCovarianceStamped",
            ACCEL,
        ),
        (
            "/perception/object_recognition/tracking/objects",
            "autoware_perception_msgs/msg/TrackedObjects",
            TRACKED_OBJECTS,
        ),
    ] {
        let sid = w.add_schema(ty, "ros2msg", text.as_bytes()).unwrap();
        chans.push(w.add_channel(sid, topic, "cdr", &BTreeMap::new()).unwrap());
        schemas.push(Schema::compile(ty, text, Wire::Cdr).unwrap());
    }
    let target = megabytes * 1_000_000;
    let t0 = Instant::now();
    let (mut k, mut written, mut x) = (0u64, 0u64, 0.0f64);
    while written < target {
        let t = k as f64 * 0.04;
        let ns = k * 40_000_000;
        let v = 25.0 + 5.0 * (t / 60.0).sin();
        x += v * 0.04;
        let header = |f: &str| json!({"stamp": {"sec": ns / 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": f});
        let odom = json!({"header": header("map"), "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": x}, "orientation": {"w": 1.0}}},
            "twist": {"twist": {"linear": {"x": v}}}});
        let acc = json!({"header": header("base_link"), "accel": {"accel": {"linear": {"x": 5.0 / 60.0 * (t / 60.0).cos()}}}});
        let objs: Vec<serde_json::Value> = (0..8u64)
            .map(|j| {
                let track = if j == 0 { 1 + k / 2250 } else { 1000 + j };
                let (dx, y) = if j == 0 {
                    (3.7 + 30.0 + 5.0 * (t / 20.0).sin() + 2.25, 0.0)
                } else {
                    (-40.0 + 12.0 * j as f64, if j % 2 == 0 { 3.5 } else { -3.5 })
                };
                let mut uuid = [0u8; 16];
                uuid[..8].copy_from_slice(&track.to_le_bytes());
                json!({"object_id": {"uuid": uuid.to_vec()}, "existence_probability": 1.0,
                    "classification": [{"label": 1, "probability": 1.0}],
                    "kinematics": {"pose_with_covariance": {"pose": {"position": {"x": x + dx, "y": y}, "orientation": {"w": 1.0}}},
                        "twist_with_covariance": {"twist": {"linear": {"x": v + 0.5 * (t / 20.0).cos()}}},
                        "acceleration_with_covariance": {"accel": {"linear": {"x": 0.1}}},
                        "orientation_availability": 2},
                    "shape": {"type": 0, "dimensions": {"x": 4.5, "y": 1.8, "z": 1.5}}})
            })
            .collect();
        let list = json!({"header": header("map"), "objects": objs});
        for (i, m) in [odom, acc, list].iter().enumerate() {
            let data = encode(&schemas[i], m).unwrap();
            written += data.len() as u64 + 31;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: chans[i],
                    sequence: k as u32,
                    log_time: ns,
                    publish_time: ns,
                },
                &data,
            )
            .unwrap();
        }
        k += 1;
    }
    w.finish().unwrap();
    (3 * k, t0.elapsed().as_secs_f64())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() >= 4 && args[1] == "write-ros2" {
        // A log to profile: `bench_fleet write-ros2 PATH MEGABYTES`.
        write_ros2_log(Path::new(&args[2]), args[3].parse().unwrap());
        return;
    }
    if args.len() >= 3 && (args[1] == "scan" || args[1] == "fleet") {
        let path = Path::new(&args[2]);
        let bytes = std::fs::metadata(path).unwrap().len() as f64;
        let t = Instant::now();
        let (msgs, extra) = if args[1] == "scan" {
            let info = cf_scan::ingest::mcap_file::read_mcap(path, false, &mut |_| Ok(())).unwrap();
            (info.message_count, String::new())
        } else {
            let r =
                cf_scan::ingest::fleet::read_fleet(path, &Default::default(), &Default::default())
                    .unwrap();
            (
                r.info.message_count,
                format!(
                    ", {} pairs, {} frames at 5 Hz",
                    r.pairs.len(),
                    r.summary.frames
                ),
            )
        };
        let s = t.elapsed().as_secs_f64();
        println!(
            "  {:<6} {:>7.0} MB: {:>6.2} s, {:>6.0} MB/s, {:>9.0} messages/s, peak memory {:>7.1} MB{extra}",
            args[1],
            bytes / 1e6,
            s,
            bytes / 1e6 / s,
            msgs as f64 / s,
            peak_rss_mb()
        );
        return;
    }
    let mb: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1100);
    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-fleet-")
        .tempdir()
        .expect("temp dir");
    let dir = scratch.path().to_path_buf();
    let me = std::env::current_exe().unwrap();
    for (size, format) in [
        (mb / 4, "protobuf"),
        (mb, "protobuf"),
        (mb / 4, "ros2"),
        (mb, "ros2"),
    ] {
        let path = dir.join(format!("drive-{format}-{size}.mcap"));
        let (msgs, s, per_instant) = if format == "ros2" {
            let (m, s) = write_ros2_log(&path, size);
            (m, s, 3.0)
        } else {
            let (m, s) = write_log(&path, size);
            (m, s, 2.0)
        };
        println!(
            "wrote {format} {} ({:.0} MB, {msgs} messages, {:.1} h of driving) in {s:.1} s",
            path.display(),
            std::fs::metadata(&path).unwrap().len() as f64 / 1e6,
            msgs as f64 / per_instant / 25.0 / 3600.0
        );
        for mode in ["scan", "fleet"] {
            let o = std::process::Command::new(&me)
                .args([mode, path.to_str().unwrap()])
                .output()
                .unwrap();
            print!("{}", String::from_utf8_lossy(&o.stdout));
            eprint!("{}", String::from_utf8_lossy(&o.stderr));
        }
        std::fs::remove_file(&path).unwrap();
    }
    drop(scratch);
}
