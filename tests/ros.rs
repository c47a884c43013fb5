//! ROS fleet logs (ROS 2 CDR and ROS 1 in MCAP): the leader found from geometry on curved
//! roads, through cut-ins and cut-outs, never an oncoming or parallel car; the standard object
//! types; what the log lacks differentiated; malformed CDR counted, never a panic; highD drives
//! written as ROS 2 bags read back as the same pairs as cf-scan's own format.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use cf_scan::ingest::fleet::ros::schema::{Schema, Wire};
use cf_scan::ingest::fleet::ros::wire::{Need, Val, decode_named, decode_need};
use cf_scan::ingest::fleet::ros::write::encode;
use cf_scan::ingest::fleet::ros2_writer::{self, convert_recording_ros2};
use cf_scan::ingest::fleet::vehicle::VehicleInfo;
use cf_scan::ingest::fleet::writer::{LogLayout, convert_recording};
use cf_scan::ingest::fleet::{FleetOptions, read_fleet};
use cf_scan::ingest::highd::{Recording, RecordingFiles};
use cf_scan::pairs::{ExtractOptions, Pair};
use serde_json::{Value as J, json};

/// ROS 1 definitions (as a ROS 1 bag converted to MCAP carries them).
const ROS1_ODOMETRY: &str = "Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
================================================================================
MSG: geometry_msgs/PoseWithCovariance
Pose pose
float64[36] covariance
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/TwistWithCovariance
Twist twist
float64[36] covariance
================================================================================
MSG: geometry_msgs/Twist
Vector3  linear
Vector3  angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// derived_object_msgs/ObjectArray (the CARLA ROS bridge's objects), ROS 1.
const ROS1_OBJECT_ARRAY: &str = "Header header
Object[] objects
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
================================================================================
MSG: derived_object_msgs/Object
uint8 CLASSIFICATION_UNKNOWN=0
uint8 CLASSIFICATION_PEDESTRIAN=4
uint8 CLASSIFICATION_CAR=6
Header header
uint32 id
uint32 detection_level
bool object_classified
geometry_msgs/Pose pose
geometry_msgs/Twist twist
geometry_msgs/Accel accel
geometry_msgs/Polygon polygon
shape_msgs/SolidPrimitive shape
uint8 classification
uint8 classification_certainty
uint32 classification_age
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Twist
Vector3  linear
Vector3  angular
================================================================================
MSG: geometry_msgs/Accel
Vector3  linear
Vector3  angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Polygon
Point32[] points
================================================================================
MSG: geometry_msgs/Point32
float32 x
float32 y
float32 z
================================================================================
MSG: shape_msgs/SolidPrimitive
uint8 BOX=1
uint8 type
float64[] dimensions
";

/// vision_msgs/Detection3DArray (ROS 2, vision_msgs 4): boxes, no velocities.
const DETECTION3D_ARRAY: &str = "std_msgs/Header header
Detection3D[] detections
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: vision_msgs/Detection3D
std_msgs/Header header
ObjectHypothesisWithPose[] results
BoundingBox3D bbox
string id
================================================================================
MSG: vision_msgs/ObjectHypothesisWithPose
ObjectHypothesis hypothesis
geometry_msgs/PoseWithCovariance pose
================================================================================
MSG: vision_msgs/ObjectHypothesis
string class_id
float64 score
================================================================================
MSG: geometry_msgs/PoseWithCovariance
Pose pose
float64[36] covariance
================================================================================
MSG: vision_msgs/BoundingBox3D
geometry_msgs/Pose center
geometry_msgs/Vector3 size
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// One channel of a test log.
struct Chan<'a> {
    topic: &'a str,
    ty: &'a str,
    text: &'a str,
    wire: Wire,
}

/// Writes an MCAP with `chans` and `msgs` (channel index, time ns, message), plus a
/// `vehicle_info` record when given.
fn write_log(path: &Path, chans: &[Chan], msgs: &[(usize, i64, J)], info: Option<&[(&str, f64)]>) {
    let f = std::fs::File::create(path).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(f))
        .unwrap();
    if let Some(info) = info {
        w.write_metadata(&mcap::records::Metadata {
            name: "vehicle_info".into(),
            metadata: info
                .iter()
                .map(|(k, v)| (k.to_string(), format!("{v:?}")))
                .collect(),
        })
        .unwrap();
    }
    let mut ids = Vec::new();
    let mut schemas = Vec::new();
    for c in chans {
        let (se, me) = match c.wire {
            Wire::Cdr => ("ros2msg", "cdr"),
            Wire::Ros1 => ("ros1msg", "ros1"),
        };
        let s = w.add_schema(c.ty, se, c.text.as_bytes()).unwrap();
        ids.push(w.add_channel(s, c.topic, me, &BTreeMap::new()).unwrap());
        schemas.push(Schema::compile(c.ty, c.text, c.wire).unwrap());
    }
    for (seq, (ch, ns, m)) in msgs.iter().enumerate() {
        let data = encode(&schemas[*ch], m).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ids[*ch],
                sequence: seq as u32,
                log_time: *ns as u64,
                publish_time: *ns as u64,
            },
            &data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

fn stamp(ns: i64, wire: Wire) -> J {
    match wire {
        Wire::Cdr => json!({"sec": ns / 1_000_000_000, "nanosec": ns % 1_000_000_000}),
        Wire::Ros1 => json!({"secs": ns / 1_000_000_000, "nsecs": ns % 1_000_000_000}),
    }
}

fn quat(yaw: f64) -> J {
    json!({"z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos()})
}

fn odom(ns: i64, wire: Wire, (x, y, yaw): (f64, f64, f64), v: f64, yaw_rate: f64) -> J {
    json!({
        "header": {"stamp": stamp(ns, wire), "frame_id": "map"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": x, "y": y}, "orientation": quat(yaw)}},
        "twist": {"twist": {"linear": {"x": v}, "angular": {"z": yaw_rate}}},
    })
}

/// An Autoware tracked object at a world pose, speed along its heading.
fn autoware_obj(id: u64, label: u8, (x, y, yaw): (f64, f64, f64), v: f64, a: f64, len: f64) -> J {
    let mut uuid = [0u8; 16];
    uuid[..8].copy_from_slice(&id.to_le_bytes());
    json!({
        "object_id": {"uuid": uuid.to_vec()},
        "existence_probability": 1.0,
        "classification": [{"label": 0, "probability": 0.2}, {"label": label, "probability": 0.8}],
        "kinematics": {
            "pose_with_covariance": {"pose": {"position": {"x": x, "y": y}, "orientation": quat(yaw)}},
            "twist_with_covariance": {"twist": {"linear": {"x": v}}},
            "acceleration_with_covariance": {"accel": {"linear": {"x": a}}},
            "orientation_availability": 2,
        },
        "shape": {"type": 0, "dimensions": {"x": len, "y": 1.8, "z": 1.5}},
    })
}

const AUTOWARE_INFO: [(&str, f64); 3] = [
    ("wheel_base", 2.8),
    ("front_overhang", 1.0),
    ("rear_overhang", 1.2),
];

fn ros2_chans() -> Vec<Chan<'static>> {
    vec![
        Chan {
            topic: "/localization/kinematic_state",
            ty: "nav_msgs/msg/Odometry",
            text: ros2_writer::ODOMETRY,
            wire: Wire::Cdr,
        },
        Chan {
            topic: "/perception/object_recognition/tracking/objects",
            ty: "autoware_perception_msgs/msg/TrackedObjects",
            text: ros2_writer::TRACKED_OBJECTS,
            wire: Wire::Cdr,
        },
    ]
}

fn read(path: &Path, opts: &FleetOptions) -> (Vec<Pair>, Vec<String>) {
    let r = read_fleet(path, opts, &ExtractOptions::default()).unwrap();
    (r.pairs, r.summary.notes)
}

/// A drive on a left curve of radius 250 m at 20 m/s with a leader 25 m ahead along the arc:
/// the curved corridor keeps the leader all the way, with the exact arc gap; with the yaw rate
/// left out of the odometry (a straight corridor) the leader drifts out of it.
#[test]
fn curved_road_keeps_the_leader() {
    let dir = tempfile::tempdir().unwrap();
    let (r, v, gap, len_l) = (250.0f64, 20.0, 25.0, 4.6);
    let front = 2.8 + 1.0;
    for with_yaw_rate in [true, false] {
        let mut msgs = Vec::new();
        for k in 0..=600 {
            let ns = k as i64 * 100_000_000;
            let t = k as f64 * 0.1;
            let s = v * t;
            let on_arc = |s: f64| {
                let th = s / r;
                (r * th.sin(), r * (1.0 - th.cos()), th)
            };
            let ego = on_arc(s);
            msgs.push((
                0,
                ns,
                odom(
                    ns,
                    Wire::Cdr,
                    ego,
                    v,
                    if with_yaw_rate { v / r } else { 0.0 },
                ),
            ));
            let lead = on_arc(s + front + gap + len_l / 2.0);
            let objs = vec![autoware_obj(7, 1, lead, v, 0.0, len_l)];
            msgs.push((1, ns, json!({"header": {"stamp": stamp(ns, Wire::Cdr), "frame_id": "map"}, "objects": objs})));
        }
        let path = dir.path().join(format!("curve-{with_yaw_rate}.mcap"));
        write_log(&path, &ros2_chans(), &msgs, Some(&AUTOWARE_INFO));
        let (pairs, notes) = read(&path, &FleetOptions::default());
        let frames: usize = pairs.iter().map(|p| p.samples.len()).sum();
        if with_yaw_rate {
            assert_eq!(pairs.len(), 1, "{notes:?}");
            assert_eq!(frames, 301, "{notes:?}");
            let p = &pairs[0];
            assert_eq!(p.leader_id, Some(7));
            for i in 0..p.samples.len() {
                assert!(
                    (p.samples.gap[i] - gap).abs() < 1e-6,
                    "{}",
                    p.samples.gap[i]
                );
                assert!(p.samples.dv[i].abs() < 1e-6, "{}", p.samples.dv[i]);
            }
            assert!((p.len_foll.unwrap() - 5.0).abs() < 1e-12);
            assert!(
                notes
                    .iter()
                    .any(|n| n.starts_with("ego dimensions from log")),
                "{notes:?}"
            );
            assert!(
                notes
                    .iter()
                    .any(|n| n.contains("differentiated from the speed")),
                "{notes:?}"
            );
        } else {
            // 30 m ahead on a 250 m radius the arc is 1.8 m off the straight line.
            assert!(frames < 200, "a straight corridor kept {frames} frames");
        }
    }
}

/// Straight road, objects in base_link, ROS 1 (derived_object_msgs): a car cuts in between the
/// ego and its leader and cuts out again; the pairs switch leader within one output period of
/// the moments its centre crosses the corridor edge. A parallel-lane car just ahead, an
/// oncoming car in the corridor and a pedestrian in the corridor are never leaders.
#[test]
fn cut_in_cut_out_and_never_oncoming_or_parallel() {
    let dir = tempfile::tempdir().unwrap();
    let chans = [
        Chan {
            topic: "/carla/ego/odometry",
            ty: "nav_msgs/Odometry",
            text: ROS1_ODOMETRY,
            wire: Wire::Ros1,
        },
        Chan {
            topic: "/carla/objects",
            ty: "derived_object_msgs/ObjectArray",
            text: ROS1_OBJECT_ARRAY,
            wire: Wire::Ros1,
        },
    ];
    let v = 25.0;
    let (t_in, t_out) = (20.0, 40.0);
    // Lateral offset of the cutting car: 3.5 m, moving to 0 over 2 s from t_in − 1, back later.
    let lateral = |t: f64| {
        let ramp = |u: f64| (u.clamp(0.0, 2.0)) / 2.0;
        3.5 * (1.0 - ramp(t - (t_in - 1.0)) + ramp(t - (t_out - 1.0)))
    };
    let obj = |id: u32, class: u8, x: f64, y: f64, yaw: f64, vx: f64| {
        json!({
            "id": id,
            "pose": {"position": {"x": x, "y": y}, "orientation": quat(yaw)},
            "twist": {"linear": {"x": vx}},
            "shape": {"type": 1, "dimensions": [4.5, 1.8, 1.5]},
            "classification": class,
        })
    };
    let mut msgs = Vec::new();
    for k in 0..=600 {
        let ns = k as i64 * 100_000_000;
        let t = k as f64 * 0.1;
        msgs.push((0, ns, odom(ns, Wire::Ros1, (v * t, 0.0, 0.0), v, 0.0)));
        let objs = vec![
            obj(1, 6, 45.0, 0.0, 0.0, v),
            obj(2, 6, 20.0, lateral(t), 0.0, v),
            obj(3, 6, 8.0, 3.6, 0.0, v),
            // Oncoming: heading back, 80 m ahead in the corridor (its own frame's speed is in
            // the header frame for derived_object_msgs, so negative along x).
            obj(4, 6, 80.0 - 2.0 * v * t, 0.2, std::f64::consts::PI, -v),
            obj(5, 4, 10.0, 0.0, 0.0, 1.0),
        ];
        msgs.push((1, ns, json!({"header": {"stamp": stamp(ns, Wire::Ros1), "frame_id": "base_link"}, "objects": objs})));
    }
    let path = dir.path().join("cut.mcap");
    write_log(&path, &chans, &msgs, None);
    let opts = FleetOptions {
        vehicle: Some(VehicleInfo::from_flags(4.8, 3.8).unwrap()),
        ..Default::default()
    };
    let (pairs, notes) = read(&path, &opts);
    let leaders: Vec<(i64, f64, f64)> = pairs
        .iter()
        .map(|p| {
            (
                p.leader_id.unwrap(),
                p.samples.t_s[0],
                *p.samples.t_s.last().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        leaders.iter().map(|l| l.0).collect::<Vec<_>>(),
        [1, 2, 1],
        "{leaders:?} {notes:?}"
    );
    // The centre crosses |y| = 1.75 m half-way through each 2-s ramp.
    assert!((leaders[1].1 - t_in).abs() <= 0.2 + 1e-9, "{leaders:?}");
    assert!((leaders[1].2 - t_out).abs() <= 0.2 + 1e-9, "{leaders:?}");
    let p = &pairs[1];
    assert!(
        (p.samples.gap[5] - (20.0 - 2.25 - 3.8)).abs() < 1e-9,
        "{}",
        p.samples.gap[5]
    );
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("ego dimensions from flags")),
        "{notes:?}"
    );
    assert!(notes.iter().any(|n| n.contains("oncoming")), "{notes:?}");
}

/// vision_msgs boxes carry no velocity and the log has no acceleration topic: the leader's
/// speed comes from the ego's speed and the gap's rate, the accelerations from the speeds; on
/// smooth motion they match the truth closely.
#[test]
fn detections_without_velocity_are_differentiated() {
    let dir = tempfile::tempdir().unwrap();
    let chans = [
        Chan {
            topic: "/odom",
            ty: "nav_msgs/msg/Odometry",
            text: ros2_writer::ODOMETRY,
            wire: Wire::Cdr,
        },
        Chan {
            topic: "/detections",
            ty: "vision_msgs/msg/Detection3DArray",
            text: DETECTION3D_ARRAY,
            wire: Wire::Cdr,
        },
    ];
    let w = std::f64::consts::TAU / 20.0;
    let ego_v = |t: f64| 20.0 + (w * t).sin();
    let ego_x = |t: f64| 20.0 * t + (1.0 - (w * t).cos()) / w;
    let lead_v = |t: f64| 21.0 + 0.5 * (w * t).cos();
    let lead_x = |t: f64| 30.0 + 21.0 * t + 0.5 * (w * t).sin() / w;
    let mut msgs = Vec::new();
    for k in 0..=1200 {
        let ns = k as i64 * 50_000_000;
        let t = k as f64 * 0.05;
        msgs.push((
            0,
            ns,
            odom(ns, Wire::Cdr, (ego_x(t), 0.0, 0.0), ego_v(t), 0.0),
        ));
        let det = json!({
            "results": [{"hypothesis": {"class_id": "pedestrian", "score": 0.1}}, {"hypothesis": {"class_id": "car", "score": 0.9}}],
            "bbox": {"center": {"position": {"x": lead_x(t), "y": 0.3}, "orientation": quat(0.0)}, "size": {"x": 4.0, "y": 1.8, "z": 1.5}},
            "id": "17",
        });
        msgs.push((1, ns, json!({"header": {"stamp": stamp(ns, Wire::Cdr), "frame_id": "map"}, "detections": [det]})));
    }
    let path = dir.path().join("vision.mcap");
    write_log(&path, &chans, &msgs, Some(&AUTOWARE_INFO));
    let (pairs, notes) = read(&path, &FleetOptions::default());
    assert_eq!(pairs.len(), 1, "{notes:?}");
    let s = &pairs[0].samples;
    assert_eq!(pairs[0].leader_id, Some(17));
    // Inside the pair the centred fits are within 2e-3; at its two ends the one-sided ones
    // (the leader's acceleration a second derivative of the gap there) within 1e-2.
    let n = s.len();
    for (range, tol) in [(2..n - 2, 2e-3), (0..n, 1e-2)] {
        let (mut ev, mut ea, mut eal) = (0.0f64, 0.0f64, 0.0f64);
        for i in range {
            let t = s.t_s[i];
            ev = ev.max((s.v_lead[i] - lead_v(t)).abs());
            ea = ea.max((s.a_foll[i] - w * (w * t).cos()).abs());
            eal = eal.max((s.a_lead[i].unwrap() + 0.5 * w * (w * t).sin()).abs());
        }
        assert!(ev < tol && ea < tol && eal < tol, "{ev} {ea} {eal} > {tol}");
    }
    assert!(notes.iter().any(|n| n.starts_with("leader:")), "{notes:?}");
}

/// Every truncation of a valid message, and lengths that claim more than the message has, give
/// an error naming the field; a log with bad messages among good ones reads the good ones and
/// counts the bad.
#[test]
fn malformed_cdr_is_an_error_never_a_panic() {
    let s = Schema::compile(
        "autoware_perception_msgs/msg/TrackedObjects",
        ros2_writer::TRACKED_OBJECTS,
        Wire::Cdr,
    )
    .unwrap();
    let m = json!({"header": {"frame_id": "map"}, "objects": [autoware_obj(3, 1, (10.0, 0.0, 0.0), 20.0, 0.0, 4.5)]});
    let good = encode(&s, &m).unwrap();
    assert!(decode_named(&s, &good).is_ok());
    // The decoder skips what the layout does not read, with the same length checks: every
    // truncation fails in the projected decode too, and it extracts what a full decode does.
    let layout =
        cf_scan::ingest::fleet::ros::layout::builtin("autoware_perception_msgs/msg/TrackedObjects")
            .unwrap();
    let compiled = cf_scan::ingest::fleet::ros::layout::Compiled::new(&layout, &s).unwrap();
    let need = compiled.need(&s);
    assert_ne!(need, Need::All);
    let projected = decode_need(&s, &good, &need, 0).unwrap();
    assert!(projected.vals.contains(&Val::Skip));
    assert_eq!(
        compiled.extract(&projected).unwrap(),
        compiled.extract(&decode_named(&s, &good).unwrap()).unwrap()
    );
    for (ty, text, m) in [
        (
            "nav_msgs/msg/Odometry",
            ros2_writer::ODOMETRY,
            json!({"header": {"stamp": {"sec": 3, "nanosec": 5}, "frame_id": "map"},
                "child_frame_id": "base_link",
                "pose": {"pose": {"position": {"x": 3.0, "y": -1.0}, "orientation": {"z": 0.1, "w": 0.99}}},
                "twist": {"twist": {"linear": {"x": 20.0}, "angular": {"z": 0.02}}}}),
        ),
        (
            "geometry_msgs/msg/AccelWithCovarianceStamped",
            ros2_writer::ACCEL,
            json!({"header": {"stamp": {"sec": 3}, "frame_id": "base_link"},
                "accel": {"accel": {"linear": {"x": 0.3}}}}),
        ),
    ] {
        let s = Schema::compile(ty, text, Wire::Cdr).unwrap();
        let c = cf_scan::ingest::fleet::ros::layout::Compiled::new(
            &cf_scan::ingest::fleet::ros::layout::builtin(ty).unwrap(),
            &s,
        )
        .unwrap();
        let b = encode(&s, &m).unwrap();
        let full = c.extract(&decode_named(&s, &b).unwrap()).unwrap();
        assert_eq!(
            c.extract(&decode_need(&s, &b, &c.need(&s), 0).unwrap())
                .unwrap(),
            full,
            "{ty}"
        );
    }
    for n in 0..good.len() {
        let e = decode_named(&s, &good[..n]).unwrap_err();
        assert!(!e.is_empty());
        assert!(decode_need(&s, &good[..n], &need, 0).is_err(), "{n}");
    }
    // The frame id's length (offset 4 + 8 of the stamp) claims 2^31 bytes.
    let mut bad = good.clone();
    bad[12..16].copy_from_slice(&0x8000_0000u32.to_le_bytes());
    let e = decode_named(&s, &bad).unwrap_err();
    assert!(e.contains("header.frame_id") && e.contains("bytes"), "{e}");
    // The object count claims a billion objects.
    let mut bad = good.clone();
    let at = 4 + 8 + 4 + 4; // header: stamp, string length, "map\0"
    bad[at..at + 4].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    let e = decode_named(&s, &bad).unwrap_err();
    assert!(e.contains("objects") && e.contains("1000000000"), "{e}");
    // A string without its NUL, and an unknown encapsulation.
    let mut bad = good.clone();
    bad[19] = b'x';
    assert!(decode_named(&s, &bad).unwrap_err().contains("NUL"));
    let mut bad = good.clone();
    bad[1] = 0x0a;
    assert!(
        decode_named(&s, &bad)
            .unwrap_err()
            .contains("encapsulation")
    );

    // In a log: every third object list is cut short.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let mut msgs = Vec::new();
    for k in 0..=300 {
        let ns = k as i64 * 100_000_000;
        let t = k as f64 * 0.1;
        msgs.push((0, ns, odom(ns, Wire::Cdr, (20.0 * t, 0.0, 0.0), 20.0, 0.0)));
        let objs = vec![autoware_obj(
            3,
            1,
            (20.0 * t + 30.0, 0.0, 0.0),
            20.0,
            0.0,
            4.5,
        )];
        msgs.push((
            1,
            ns,
            json!({"header": {"stamp": stamp(ns, Wire::Cdr), "frame_id": "map"}, "objects": objs}),
        ));
    }
    write_log(&path, &ros2_chans(), &msgs, Some(&AUTOWARE_INFO));
    // Re-write with every third object message truncated.
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let f = std::fs::File::create(&path).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(f)).unwrap();
    let mut k = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let mut data = m.data.to_vec();
        if m.channel.topic.contains("objects") {
            k += 1;
            if k % 3 == 0 {
                data.truncate(data.len() / 2);
            }
        }
        w.write(&mcap::Message {
            data: data.into(),
            ..m
        })
        .unwrap();
    }
    w.finish().unwrap();
    drop(summary);
    let (pairs, notes) = read(&path, &FleetOptions::default());
    assert!(!pairs.is_empty());
    assert!(
        notes.iter().any(
            |n| n.starts_with("100 messages could not be used") && n.contains("TrackedObjects")
        ),
        "{notes:?}"
    );
}

fn recording(data: &Path) -> Recording {
    let tracks = std::fs::read_dir(data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_tracks.csv"))
        .unwrap();
    Recording::read(&RecordingFiles::from_tracks(&tracks).unwrap()).unwrap()
}

/// highD drives written by `convert --format ros2` (Odometry, AccelWithCovarianceStamped,
/// TrackedObjects in the map frame) give the pairs of the same drives in cf-scan's own format:
/// the leader from geometry is highD's preceding vehicle except while a car changes lanes.
#[test]
fn highd_as_ros2_gives_the_own_format_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::synth_dir(dir.path(), 1.0, 11);
    let rec = recording(&data);
    let (own, ros) = (dir.path().join("own"), dir.path().join("ros"));
    let a = convert_recording(&rec, &own, LogLayout::default()).unwrap();
    let b = convert_recording_ros2(&rec, &ros, LogLayout::default()).unwrap();
    assert_eq!(a.len(), b.len());
    // Keyed by drive, leader and time: where the two leader rules disagree for a moment, a
    // pair splits and the pair ids' run numbers shift.
    let mut own_frames: BTreeMap<(String, Option<i64>, i64), [f64; 6]> = BTreeMap::new();
    let key = |p: &Pair, i: usize| (p.recording.clone(), p.leader_id, p.samples.frame[i]);
    let vals = |p: &Pair, i: usize| {
        let s = &p.samples;
        [
            s.v_foll[i],
            s.a_foll[i],
            s.v_lead[i],
            s.a_lead[i].unwrap(),
            s.dv[i],
            s.gap[i],
        ]
    };
    for f in &a {
        for p in read(f, &FleetOptions::default()).0 {
            for i in 0..p.samples.len() {
                own_frames.insert(key(&p, i), vals(&p, i));
            }
        }
    }
    let (mut same, mut common, mut ros_frames) = (0usize, 0usize, 0usize);
    let mut leaders = (
        std::collections::BTreeSet::new(),
        std::collections::BTreeSet::new(),
    );
    for k in own_frames.keys() {
        leaders.0.insert((k.0.clone(), k.1));
    }
    for f in &b {
        let (pairs, notes) = read(f, &FleetOptions::default());
        assert!(
            pairs.is_empty()
                || notes
                    .iter()
                    .any(|n| n.contains("ego acceleration: from the acceleration topic")),
            "{notes:?}"
        );
        for p in pairs {
            leaders.1.insert((p.recording.clone(), p.leader_id));
            for i in 0..p.samples.len() {
                ros_frames += 1;
                if let Some(o) = own_frames.get(&key(&p, i)) {
                    common += 1;
                    if o.iter().zip(vals(&p, i)).all(|(x, y)| (x - y).abs() < 1e-6) {
                        same += 1;
                    }
                }
            }
        }
    }
    let n = own_frames.len();
    assert!(n > 1000, "{n}");
    // Where a leader enters or leaves the corridor at another 25-Hz frame than highD's lane
    // change, the 5-Hz grid of that pair is shifted and its times are not shared; wherever
    // they are, the values are the same.
    assert!(common as f64 >= 0.7 * n as f64, "{common} of {n}");
    assert!(same as f64 >= 0.999 * common as f64, "{same} of {common}");
    assert!(
        (ros_frames as f64 / n as f64 - 1.0).abs() < 0.02,
        "{ros_frames} vs {n}"
    );
    let both = leaders.0.intersection(&leaders.1).count();
    assert!(
        both as f64 >= 0.95 * leaders.0.len() as f64,
        "{both} of {}",
        leaders.0.len()
    );
}

/// A message type cf-scan does not know, read through the mapping file's `ros_types`; a path
/// the schema lacks is an error that names it.
#[test]
fn other_types_through_the_mapping_file() {
    let dir = tempfile::tempdir().unwrap();
    let tracks = "std_msgs/Header header
Track[] tracks
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: my_msgs/Track
int64 track_id
uint8 kind
geometry_msgs/Point center
geometry_msgs/Vector3 vel
geometry_msgs/Vector3 size
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";
    let chans = [
        Chan {
            topic: "/odom",
            ty: "nav_msgs/msg/Odometry",
            text: ros2_writer::ODOMETRY,
            wire: Wire::Cdr,
        },
        Chan {
            topic: "/tracks",
            ty: "my_msgs/msg/Tracks",
            text: tracks,
            wire: Wire::Cdr,
        },
    ];
    let mut msgs = Vec::new();
    for k in 0..=200 {
        let ns = k as i64 * 100_000_000;
        let t = k as f64 * 0.1;
        msgs.push((0, ns, odom(ns, Wire::Cdr, (15.0 * t, 0.0, 0.0), 15.0, 0.0)));
        let tr = json!({"track_id": 42, "kind": 3, "center": {"x": 15.0 * t + 20.0}, "vel": {"x": 15.0}, "size": {"x": 4.0}});
        msgs.push((
            1,
            ns,
            json!({"header": {"stamp": stamp(ns, Wire::Cdr), "frame_id": "map"}, "tracks": [tr]}),
        ));
    }
    let log = dir.path().join("custom.mcap");
    write_log(&log, &chans, &msgs, Some(&AUTOWARE_INFO));
    let e = read_fleet(&log, &FleetOptions::default(), &ExtractOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no objects topic") && e.contains("ros_types"),
        "{e}"
    );
    let mapping = |length: &str| {
        json!({"ros_types": {"my_msgs/msg/Tracks": {"objects": {
            "stamp": "header.stamp", "frame_id": "header.frame_id", "list": "tracks",
            "id": "track_id", "class": "kind", "classes": {"map": {"3": "vehicle"}},
            "position": "center", "velocity": "vel", "velocity_frame": "header", "length": length
        }}}})
    };
    let m = dir.path().join("mapping.json");
    std::fs::write(&m, mapping("size.x").to_string()).unwrap();
    let opts = FleetOptions {
        fields: cf_scan::ingest::fleet::FieldMap::from_file(&m).unwrap(),
        ..Default::default()
    };
    let (pairs, notes) = read(&log, &opts);
    assert_eq!(pairs.len(), 1, "{notes:?}");
    assert_eq!(pairs[0].leader_id, Some(42));
    assert!(
        pairs[0]
            .samples
            .gap
            .iter()
            .all(|g| (g - (20.0 - 2.0 - 3.8)).abs() < 1e-9)
    );
    std::fs::write(&m, mapping("size.length").to_string()).unwrap();
    let opts = FleetOptions {
        fields: cf_scan::ingest::fleet::FieldMap::from_file(&m).unwrap(),
        ..Default::default()
    };
    let e = read_fleet(&log, &opts, &ExtractOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("size.length") && e.contains("`/tracks`"), "{e}");
}

/// Wire details checked against bytes laid out by hand (not by cf-scan's encoder): ROS 1
/// constants-only messages are empty, a CDR empty string may have length 0 or 1, XCDR2 is
/// refused, and elements of no size cannot expand a message.
#[test]
fn wire_details_against_hand_laid_bytes() {
    // ROS 1: Header (seq, time, empty frame id), a constants-only `Kind` (0 bytes), float64 x.
    let text = "Header header\nKind kind\nfloat64 x\n================================================================================\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n================================================================================\nMSG: my/Kind\nuint8 CAR=1\n";
    let s = Schema::compile("my/Thing", text, Wire::Ros1).unwrap();
    let mut b = Vec::new();
    b.extend_from_slice(&7u32.to_le_bytes());
    b.extend_from_slice(&3u32.to_le_bytes());
    b.extend_from_slice(&5u32.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&2.5f64.to_le_bytes());
    let d = decode_named(&s, &b).unwrap();
    assert_eq!(d.field(d.root, 2).unwrap().as_f64(), Some(2.5));
    // CDR: `string s` then `float64 x` (aligned to 8 from the end of the 4-byte header).
    let s = Schema::compile("a/msg/S", "string s\nfloat64 x\n", Wire::Cdr).unwrap();
    for (len, body) in [(0u32, vec![]), (1, vec![0u8])] {
        let mut b = vec![0, 1, 0, 0];
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&body);
        while (b.len() - 4) % 8 != 0 {
            b.push(0);
        }
        b.extend_from_slice(&(-1.25f64).to_le_bytes());
        let d = decode_named(&s, &b).unwrap();
        assert_eq!(
            (
                d.field(d.root, 0).unwrap(),
                d.field(d.root, 1).unwrap().as_f64()
            ),
            (Val::S(""), Some(-1.25))
        );
        let mut x2 = b.clone();
        x2[1] = 7;
        assert!(
            decode_named(&s, &x2)
                .unwrap_err()
                .contains("encapsulation 0x0007")
        );
    }
    // Empty types nested three deep under fixed arrays: 10^6 values from 200 bytes, which the
    // per-message budget stops (decoded or skipped).
    let sep =
        "\n================================================================================\n";
    let text = format!(
        "B[100] b\nuint8 x{sep}MSG: a/B\nC[100] c{sep}MSG: a/C\nD[100] d{sep}MSG: a/D\nuint8 K=1\n"
    );
    let s = Schema::compile("a/A", &text, Wire::Ros1).unwrap();
    let e = decode_named(&s, &[0u8; 200]).unwrap_err();
    assert!(e.contains("expands into more than"), "{e}");
    let skip_b = Need::Fields(vec![None, Some(Need::All)]);
    let e = decode_need(&s, &[0u8; 200], &skip_b, 0).unwrap_err();
    assert!(e.contains("expands into more than"), "{e}");
    // Four billion empty structs claimed by a fixed array: an error, at once.
    let text = "Z[4000000000] pad\n================================================================================\nMSG: a/Z\nuint8[0] z\n";
    let s = Schema::compile("a/msg/Y", text, Wire::Cdr).unwrap();
    let e = decode_named(&s, &[0, 1, 0, 0, 0, 0, 0, 0]).unwrap_err();
    assert!(e.contains("4000000000"), "{e}");
}
