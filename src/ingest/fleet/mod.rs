//! Fleet logs (MCAP): the ego-state and tracked-object messages of `schemas/fleet.md`, decoded
//! from protobuf (dynamically, from the schema record's FileDescriptorSet) or JSON, and turned
//! into car-following pairs: the leader is the in-lane object directly ahead of the ego; a pair
//! is a maximal stretch with the same leader track, resampled by time to the output rate.

mod builder;
mod decode;
pub mod geometry;
mod proto;
pub mod ros;
pub mod ros2_writer;
mod schema;
pub mod vehicle;
pub mod writer;

use builder::{Ahead, Builder, Ego, Event, Geo};
pub use decode::FieldMap;
use decode::{EgoFields, ObjectFields, Own, OwnReader};
pub use schema::{EGO_JSON_SCHEMA, OBJECTS_JSON_SCHEMA, PACKAGE, file_descriptor_set};

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use super::mcap_file::{FileInfo, MessageRef, read_mcap};
use crate::pairs::{Pair, SourceSummary};
use crate::{Error, Result};
use ros::layout::{Extracted, Role};

/// Topics of cf-scan's own fleet format when none are given.
pub const OWN_EGO_TOPIC: &str = "/ego/state";
pub const OWN_OBJECTS_TOPIC: &str = "/perception/objects";

/// Options for reading fleet logs.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetOptions {
    /// Ego topic; `None`: `/ego/state` in cf-scan's format, found by message type in ROS logs.
    pub ego_topic: Option<String>,
    /// Object topic; `None`: `/perception/objects`, or found by message type in ROS logs.
    pub objects_topic: Option<String>,
    /// ROS logs: the ego-acceleration topic; `None`: found by message type (else the speed is
    /// differentiated).
    pub accel_topic: Option<String>,
    /// A chunk whose CRC does not match is an error rather than skipped with a warning.
    pub strict: bool,
    /// Longest hole in time inside a pair, s; longer holes split it.
    pub max_hole_s: f64,
    /// Field names of logs with other schemas.
    pub fields: FieldMap,
    /// How far out of time order messages may come, s of log time (messages are merged by time
    /// in a buffer this long; later ones are counted and dropped).
    pub reorder_window_s: f64,
    /// ROS logs: the lane corridor and leader classes.
    pub corridor: geometry::Corridor,
    /// ROS logs: the ego's dimensions when the log has no `vehicle_info` metadata.
    pub vehicle: Option<vehicle::VehicleInfo>,
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions {
            ego_topic: None,
            objects_topic: None,
            accel_topic: None,
            strict: false,
            max_hole_s: 0.5,
            fields: FieldMap::default(),
            reorder_window_s: 60.0,
            corridor: Default::default(),
            vehicle: None,
        }
    }
}

impl FleetOptions {
    fn own_ego(&self) -> &str {
        self.ego_topic.as_deref().unwrap_or(OWN_EGO_TOPIC)
    }
    fn own_objects(&self) -> &str {
        self.objects_topic.as_deref().unwrap_or(OWN_OBJECTS_TOPIC)
    }
    fn wanted(&self, role: Role) -> Option<&str> {
        match role {
            Role::Ego => self.ego_topic.as_deref(),
            Role::Accel => self.accel_topic.as_deref(),
            Role::Objects => self.objects_topic.as_deref(),
        }
    }
}

/// What one fleet log gives.
#[derive(Debug, Clone)]
pub struct FleetRead {
    pub pairs: Vec<Pair>,
    pub summary: SourceSummary,
    pub info: FileInfo,
    pub ego_messages: usize,
    pub object_messages: usize,
}

/// How one channel is read.
enum Chan {
    Own(Box<OwnReader>),
    Ros(Box<ros::RosChannel>),
    Skip,
}

/// The ROS channels chosen per role, and what else was seen.
#[derive(Default)]
struct RosRoles {
    chosen: BTreeMap<Role, (u16, String, String)>,
    /// Channels that were chosen and then replaced by a better one (an Imu by an Accel*).
    replaced: Vec<u16>,
    others: Vec<String>,
    unreadable: Vec<String>,
}

/// Reads one fleet log and extracts its pairs.
pub fn read_fleet(
    path: &Path,
    opts: &FleetOptions,
    extract: &crate::pairs::ExtractOptions,
) -> Result<FleetRead> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut summary = SourceSummary {
        source: path.display().to_string(),
        layout: "mcap-fleet".into(),
        ..Default::default()
    };
    summary.declare(&["non_finite", "too_short"]);
    let mut b = Builder::new(path, &stem, opts, extract);
    let mut vehicle: Option<String> = None;
    let mut chans: HashMap<u16, Chan> = Default::default();
    let mut roles = RosRoles::default();
    let mut ros_wire: Option<&'static str> = None;
    let mut metadata_seen = 0usize;
    let mut bad: (usize, Option<String>) = (0, None);
    let mut note_bad = |why: String, t: u64| {
        bad.0 += 1;
        if bad.1.is_none() {
            bad.1 = Some(format!("message at log time {t} ns: {why}"));
        }
    };
    let info = read_mcap(path, opts.strict, &mut |m: &MessageRef| {
        let ch = chans
            .entry(m.channel.id)
            .or_insert_with(|| open_channel(m, opts, &mut roles));
        match ch {
            Chan::Skip => Ok(()),
            Chan::Ros(rc) => {
                if ros_wire.is_none() {
                    ros_wire = Some(if m.channel.message_encoding == "ros1" {
                        "mcap-ros1"
                    } else {
                        "mcap-ros2"
                    });
                    b.geo = Some(Geo {
                        corridor: opts.corridor.clone(),
                        list_frame: opts.fields.objects_frame.map(|f| match f {
                            decode::ObjectsFrame::World => geometry::ListFrame::World,
                            decode::ObjectsFrame::Ego => geometry::ListFrame::Ego,
                        }),
                        front: opts
                            .vehicle
                            .clone()
                            .unwrap_or_else(vehicle::VehicleInfo::fallback)
                            .front(),
                        ..Default::default()
                    });
                }
                if roles.replaced.contains(&m.channel.id) {
                    return Ok(());
                }
                // The log's vehicle_info as soon as it has been read.
                if m.metadata.len() != metadata_seen {
                    metadata_seen = m.metadata.len();
                    if let Some(g) = &mut b.geo
                        && let Some((_, p)) = m.metadata.iter().find(|(n, _)| n == "vehicle_info")
                        && let Ok(v) = vehicle::VehicleInfo::from_params(p, "log")
                    {
                        g.front = v.front();
                    }
                }
                let x = match rc.read(m.data) {
                    Ok(x) => x,
                    Err(why) => {
                        note_bad(
                            format!("{} on `{}`: {why}", rc.type_name, m.channel.topic),
                            m.log_time,
                        );
                        return Ok(());
                    }
                };
                let t_of = |s: Option<i64>| s.map_or(m.log_time as f64 * 1e-9, |s| s as f64 * 1e-9);
                match x {
                    Extracted::Ego(e) => {
                        if let Some(g) = &mut b.geo
                            && g.ego_frames.is_none()
                        {
                            g.ego_frames = Some((e.frame.clone(), e.child_frame.clone()));
                        }
                        b.push(
                            Event::Ego(Ego {
                                t: t_of(e.stamp_ns),
                                v: e.v,
                                a: f64::NAN,
                                lane: 0,
                                len: f64::NAN,
                                pose: Some(geometry::Pose {
                                    x: e.x,
                                    y: e.y,
                                    yaw: e.yaw,
                                    yaw_rate: e.yaw_rate,
                                }),
                            }),
                            &mut summary,
                        );
                    }
                    Extracted::Accel(stamp, a) => {
                        b.push(Event::Accel(t_of(stamp), a), &mut summary)
                    }
                    Extracted::Objects(o) => {
                        let t = t_of(o.stamp_ns);
                        b.push(Event::Scene(t, o), &mut summary);
                    }
                }
                Ok(())
            }
            Chan::Own(reader) => {
                if ros_wire.is_some() {
                    return Ok(());
                }
                let fm = &opts.fields;
                let fields = match reader.read(m.data, vehicle.is_none()) {
                    Ok(x) => x,
                    Err(why) => {
                        note_bad(why, m.log_time);
                        return Ok(());
                    }
                };
                let t_of = |s: Option<i64>| {
                    s.filter(|s| *s != 0)
                        .map_or(m.log_time as f64 * 1e-9, |s| s as f64 * 1e-9)
                };
                match fields {
                    Own::Ego(e) => {
                        let ego = match ego_state(&e, &fm.ego, t_of(e.stamp_ns)) {
                            Ok(x) => x,
                            Err(why) => {
                                note_bad(why, m.log_time);
                                return Ok(());
                            }
                        };
                        if vehicle.is_none() {
                            vehicle = e.vehicle_id.filter(|s| !s.is_empty());
                            if let Some(v) = &vehicle {
                                b.name = v.clone();
                            }
                        }
                        b.push(Event::Ego(ego), &mut summary);
                    }
                    Own::List { stamp_ns, objects } => {
                        let (ahead, bad_objects) = objects_ahead(objects, &fm.object);
                        for why in bad_objects {
                            note_bad(why, m.log_time);
                        }
                        b.push(Event::List(t_of(stamp_ns), ahead), &mut summary);
                    }
                }
                Ok(())
            }
        }
    })?;
    let (ego_messages, object_messages) = (b.ego_messages, b.object_messages);
    let is_ros = ros_wire.is_some();
    if !is_ros {
        check_topics(path, &info, opts, &roles)?;
    } else {
        check_ros_roles(path, &roles)?;
    }
    if ego_messages == 0 && bad.0 > 0 {
        return Err(Error::input(
            path,
            format!(
                "no ego state could be decoded ({} bad messages; first: {})",
                bad.0,
                bad.1.unwrap_or_default()
            ),
        ));
    }
    let name = vehicle.clone().unwrap_or(stem);
    summary.recording = name.clone();
    for w in &info.warnings {
        summary.notes.push(w.clone());
    }
    if bad.0 > 0 {
        summary.notes.push(format!(
            "{} messages could not be used; first: {}",
            bad.0,
            bad.1.clone().unwrap_or_default()
        ));
    }
    let (mut pairs, geo) = b.finish(&mut summary);
    if let (Some(layout), Some(g)) = (ros_wire, geo) {
        summary.layout = layout.into();
        let v = ros_vehicle(path, &info, opts, &mut summary);
        for p in &mut pairs {
            for x in &mut p.samples.gap {
                *x -= v.front();
            }
            p.len_foll = Some(v.length());
        }
        ros_notes(&mut summary, &roles, &g, &v);
    }
    summary.pairs = pairs.len();
    summary.frames = pairs.iter().map(|p| p.samples.len()).sum();
    Ok(FleetRead {
        pairs,
        summary,
        info,
        ego_messages,
        object_messages,
    })
}

/// Reads cf-scan's fields from every message of the log's own ego and object channels twice,
/// through the channel's projection ([`OwnReader::new`]) and decoded whole by prost-reflect
/// ([`OwnReader::dynamic`]), and returns the first message where the two disagree (messages
/// the whole decoding rejects are not compared: the projection does not look inside fields it
/// skips). For the tests and the `fleet` fuzz target.
pub(crate) fn projection_mismatch(path: &Path, opts: &FleetOptions) -> Result<Option<String>> {
    let mut readers: HashMap<u16, Option<(OwnReader, OwnReader)>> = HashMap::new();
    let mut first = None;
    read_mcap(path, false, &mut |m: &MessageRef| {
        let r = readers.entry(m.channel.id).or_insert_with(|| {
            let topic = &m.channel.topic;
            let ego = *topic == opts.own_ego();
            (!ros::is_ros(&m.channel.message_encoding) && (ego || *topic == opts.own_objects()))
                .then(|| {
                    (
                        OwnReader::new(m, ego, &opts.fields),
                        OwnReader::dynamic(m, ego, &opts.fields),
                    )
                })
        });
        if let Some((proj, dynamic)) = r
            && first.is_none()
            && let Ok(want) = dynamic.read(m.data, true)
        {
            let got = proj.read(m.data, true);
            // Debug strings compare NaN equal to NaN.
            let (want, got) = (format!("{want:?}"), format!("{got:?}"));
            if got != format!("Ok({want})") {
                first = Some(format!(
                    "message at log time {} on `{}`: projection {got}, whole message {want}",
                    m.log_time, m.channel.topic
                ));
            }
        }
        Ok(())
    })?;
    Ok(first)
}

/// Decides how a channel is read when its first message arrives.
fn open_channel(m: &MessageRef, opts: &FleetOptions, roles: &mut RosRoles) -> Chan {
    let topic = &m.channel.topic;
    if ros::is_ros(&m.channel.message_encoding) {
        return match ros::channel_for(m, &opts.fields.ros_types) {
            Ok(Some(rc)) => {
                let role = rc.role;
                let wanted = opts.wanted(role);
                let is_imu = |t: &str| ros::schema::normalise(t) == "sensor_msgs/Imu";
                let take = match (wanted, roles.chosen.get(&role)) {
                    (Some(w), _) => w == topic,
                    (None, None) => true,
                    // An acceleration message beats an IMU (whose x axis is the IMU's, gravity
                    // included): the IMU channel is dropped from here on.
                    (None, Some((id, old, ty)))
                        if role == Role::Accel && is_imu(ty) && !is_imu(&rc.type_name) =>
                    {
                        roles.replaced.push(*id);
                        roles.others.push(format!("`{old}` ({ty})"));
                        true
                    }
                    (None, Some(_)) => false,
                };
                if take {
                    roles
                        .chosen
                        .insert(role, (m.channel.id, topic.clone(), rc.type_name.clone()));
                    Chan::Ros(Box::new(rc))
                } else {
                    roles.others.push(format!("`{topic}` ({})", rc.type_name));
                    Chan::Skip
                }
            }
            Ok(None) => Chan::Skip,
            Err(why) => {
                roles.unreadable.push(format!("`{topic}`: {why}"));
                Chan::Skip
            }
        };
    }
    let ego = topic == opts.own_ego();
    if ego || topic == opts.own_objects() {
        Chan::Own(Box::new(OwnReader::new(m, ego, &opts.fields)))
    } else {
        Chan::Skip
    }
}

/// An error unless a ROS log has an ego and an object channel.
fn check_ros_roles(path: &Path, roles: &RosRoles) -> Result<()> {
    let mut missing = Vec::new();
    for (role, types) in [
        (Role::Ego, "nav_msgs/msg/Odometry"),
        (
            Role::Objects,
            "autoware_perception_msgs/msg/TrackedObjects or PredictedObjects, derived_object_msgs/msg/ObjectArray, vision_msgs/msg/Detection3DArray",
        ),
    ] {
        if !roles.chosen.contains_key(&role) {
            missing.push(format!(
                "no {} topic (known types: {types}; others through `ros_types` in --fleet-mapping)",
                role.name()
            ));
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    let mut why = missing.join("; ");
    if !roles.unreadable.is_empty() {
        why.push_str(&format!("; unreadable: {}", roles.unreadable.join("; ")));
    }
    Err(Error::input(
        path,
        format!("no car-following topics: {why}"),
    ))
}

/// The ego's dimensions of a ROS log: the log's `vehicle_info` metadata, else the options,
/// else Autoware's sample vehicle; the summary says which.
fn ros_vehicle(
    path: &Path,
    info: &FileInfo,
    opts: &FleetOptions,
    summary: &mut SourceSummary,
) -> vehicle::VehicleInfo {
    let from_log = info
        .metadata_records
        .iter()
        .find(|(n, _)| n == "vehicle_info")
        .map(|(_, p)| vehicle::VehicleInfo::from_params(p, "log"));
    match from_log {
        Some(Ok(v)) => return v,
        Some(Err(e)) => summary.notes.push(format!(
            "{}: the `vehicle_info` metadata record is not usable ({e}); using the given dimensions",
            path.display()
        )),
        None => {}
    }
    opts.vehicle
        .clone()
        .unwrap_or_else(vehicle::VehicleInfo::fallback)
}

fn ros_notes(summary: &mut SourceSummary, roles: &RosRoles, g: &Geo, v: &vehicle::VehicleInfo) {
    let n = &mut summary.notes;
    for (role, (_, topic, ty)) in &roles.chosen {
        n.push(format!("{}: `{topic}` ({ty})", role.name()));
    }
    if !roles.others.is_empty() {
        n.push(format!(
            "also present, not used (choose with --ego-topic / --objects-topic / --accel-topic): {}",
            roles.others.join(", ")
        ));
    }
    for u in &roles.unreadable {
        n.push(format!("unreadable channel {u}"));
    }
    n.push(format!(
        "ego dimensions from {}: base_link to front bumper {:.3} m, length {:.3} m",
        v.source,
        v.front(),
        v.length()
    ));
    if let Some((world, own)) = &g.ego_frames {
        n.push(format!(
            "frames: ego pose in `{world}`, ego frame `{own}`; object lists in the world frame: {}, in the ego frame: {}",
            g.lists[0], g.lists[1]
        ));
    }
    if g.unknown_frame.0 > 0 {
        n.push(format!(
            "{} object lists in frame `{}`, neither the ego's world nor its own frame: not used (set `objects_frame` in the mapping)",
            g.unknown_frame.0, g.unknown_frame.1
        ));
    }
    let t = &g.tally;
    n.push(format!(
        "objects: {} seen; {} without a track id, {} not a leader class, {} behind or beyond {} m, {} outside the {} m corridor, {} beside or overlapping the ego, {} oncoming; {} candidates",
        t.objects,
        t.untracked,
        t.class,
        t.behind_or_out_of_range,
        g.corridor.range,
        t.outside_corridor,
        g.corridor.lane_width,
        t.overlapping,
        t.oncoming,
        t.candidates
    ));
    let [ea, vl, al] = g.derived;
    n.push(if g.accel_measured > 0 && ea == 0 {
        "ego acceleration: from the acceleration topic (latest value at or before each pose)".to_string()
    } else {
        format!(
            "ego acceleration: {ea} pair frames differentiated from the speed (local linear fit over ±{} s, Savitzky-Golay order 1); {} poses had a measured one",
            builder::DERIVATIVE_HALF_WINDOW_S,
            g.accel_measured
        )
    });
    if vl + al > 0 {
        n.push(format!(
            "leader: {vl} speeds from the ego speed and the gap's rate, {al} accelerations differentiated from the leader speed (the same filter)"
        ));
    }
}

type Fields = std::collections::BTreeMap<String, String>;

/// An ego state at time `t` (s) from its fields (named by `e`, for the message), or why it is
/// not usable.
fn ego_state(f: &EgoFields, e: &Fields, t: f64) -> std::result::Result<Ego, String> {
    let n = FieldMap::name;
    let (Some(v), Some(a)) = (f.speed, f.accel) else {
        return Err(format!(
            "ego state without `{}` or `{}`",
            n(e, "speed"),
            n(e, "accel")
        ));
    };
    Ok(Ego {
        t,
        v,
        a,
        lane: f.lane_id.unwrap_or(0),
        len: f.length.unwrap_or(f64::NAN),
        pose: None,
    })
}

/// The objects ahead (gap > 0) of an object list (fields named by `ob`, for the messages), and
/// why each unusable object is not usable. An empty repeated field is absent in JSON written by
/// some tools: no objects.
fn objects_ahead(objects: &[ObjectFields], ob: &Fields) -> (Vec<Ahead>, Vec<String>) {
    let n = FieldMap::name;
    let (mut ahead, mut bad) = (Vec::new(), Vec::new());
    for o in objects {
        let (Some(track), Some(gap)) = (o.track_id, o.gap) else {
            bad.push(format!(
                "object without `{}` or `{}`",
                n(ob, "track_id"),
                n(ob, "gap")
            ));
            continue;
        };
        if gap <= 0.0 {
            continue;
        }
        ahead.push(Ahead {
            track,
            lane: o.lane_id.unwrap_or(0),
            in_lane: o.in_ego_lane.unwrap_or(false),
            gap,
            v: o.speed.unwrap_or(f64::NAN),
            a: o.accel.unwrap_or(f64::NAN),
            len: o.length.unwrap_or(f64::NAN),
        });
    }
    (ahead, bad)
}

/// An error unless the log has both car-following topics.
fn check_topics(path: &Path, info: &FileInfo, opts: &FleetOptions, roles: &RosRoles) -> Result<()> {
    let has_ego = info.channels.values().any(|c| c.topic == opts.own_ego());
    let has_obj = info
        .channels
        .values()
        .any(|c| c.topic == opts.own_objects());
    if !has_ego || !has_obj {
        return Err(Error::input(
            path,
            format!(
                "no car-following topics: needs `{}` and `{}`, or ROS messages of known types{}; the file has {}{}",
                opts.own_ego(),
                opts.own_objects(),
                if roles.unreadable.is_empty() {
                    String::new()
                } else {
                    format!(" (unreadable: {})", roles.unreadable.join("; "))
                },
                if info.channels.is_empty() {
                    "no channels".to_string()
                } else {
                    info.channels
                        .values()
                        .map(|c| format!("`{}`", c.topic))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
                // Why there may be none: the file is cut short or corrupt.
                if info.truncated {
                    format!(" ({})", info.warnings.join("; "))
                } else {
                    String::new()
                }
            ),
        ));
    }
    Ok(())
}

/// The number a vehicle name ends with (`highd-26-94` → 94), if any.
fn trailing_number(name: &str) -> Option<i64> {
    let digits: String = name
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_digit())
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    digits.parse().ok()
}

/// Describes an MCAP file for `cf-scan inspect`: one JSON object with `file`, `message_count`,
/// `start_time_ns`, `end_time_ns`, `channels` (each with the `role` cf-scan gives it, if any),
/// `attachments`, `metadata`, `car_following`, `ros` (the ROS topics recognised per role, their
/// types and frame ids) and `error` (null, or why the file could not be read), plus `chunks`,
/// `compressions`, `has_summary`, `truncated` and `warnings`.
pub fn inspect_mcap(path: &Path, opts: &FleetOptions) -> serde_json::Value {
    let mut roles = RosRoles::default();
    let mut seen: HashMap<u16, Option<Role>> = HashMap::new();
    let mut frames: BTreeMap<u16, serde_json::Value> = BTreeMap::new();
    let res = read_mcap(path, opts.strict, &mut |m: &MessageRef| {
        if seen.contains_key(&m.channel.id) {
            return Ok(());
        }
        let ch = open_channel(m, opts, &mut roles);
        let role = match &ch {
            Chan::Ros(rc) => {
                let f = match rc.read(m.data) {
                    Ok(Extracted::Ego(e)) => {
                        serde_json::json!({"frame_id": e.frame, "child_frame_id": e.child_frame})
                    }
                    Ok(Extracted::Objects(o)) => {
                        serde_json::json!({"frame_id": o.frame, "objects_in_first_message": o.objects.len()})
                    }
                    Ok(Extracted::Accel(..)) => serde_json::json!({}),
                    Err(e) => serde_json::json!({"error": e}),
                };
                frames.insert(m.channel.id, f);
                Some(rc.role)
            }
            _ => None,
        };
        seen.insert(m.channel.id, role);
        Ok(())
    });
    match res {
        Ok(info) => {
            let has = |t: &str| info.channels.values().any(|c| c.topic == t);
            let own = has(opts.own_ego()) && has(opts.own_objects());
            let ros_ok =
                roles.chosen.contains_key(&Role::Ego) && roles.chosen.contains_key(&Role::Objects);
            let ros: serde_json::Map<String, serde_json::Value> = roles
                .chosen
                .iter()
                .map(|(role, (id, topic, ty))| {
                    let mut o = serde_json::json!({"topic": topic, "type": ty});
                    if let Some(serde_json::Value::Object(f)) = frames.get(id) {
                        for (k, v) in f {
                            o[k] = v.clone();
                        }
                    }
                    (role.name().replace(' ', "_"), o)
                })
                .collect();
            serde_json::json!({
                "file": path,
                "message_count": info.message_count,
                "start_time_ns": info.start_time_ns,
                "end_time_ns": info.end_time_ns,
                "channels": info.channels.values().map(|c| serde_json::json!({
                    "id": c.id,
                    "topic": c.topic,
                    "message_encoding": c.message_encoding,
                    "schema_name": c.schema_name,
                    "schema_encoding": c.schema_encoding,
                    "message_count": c.message_count,
                    "role": match seen.get(&c.id) {
                        Some(Some(r)) if roles.chosen.get(r).is_some_and(|x| x.0 == c.id) => serde_json::json!(r.name()),
                        _ if own && c.topic == opts.own_ego() => serde_json::json!("ego"),
                        _ if own && c.topic == opts.own_objects() => serde_json::json!("objects"),
                        _ => serde_json::Value::Null,
                    },
                })).collect::<Vec<_>>(),
                "schemas": info.schemas.values().map(|s| serde_json::json!({
                    "id": s.id, "name": s.name, "encoding": s.encoding, "bytes": s.data.len(),
                })).collect::<Vec<_>>(),
                "attachments": info.attachments,
                "metadata": info.metadata,
                "chunks": info.chunks,
                "compressions": info.compressions,
                "has_summary": info.has_summary,
                "truncated": info.truncated,
                "warnings": info.warnings,
                "car_following": own || ros_ok,
                "ros": ros,
                "ros_not_used": roles.others,
                "ros_unreadable": roles.unreadable,
                "vehicle_info": info.metadata_records.iter().find(|(n, _)| n == "vehicle_info").map(|(_, p)| p),
                "error": serde_json::Value::Null,
            })
        }
        Err(e) => serde_json::json!({
            "file": path,
            "message_count": 0,
            "start_time_ns": null,
            "end_time_ns": null,
            "channels": [],
            "attachments": [],
            "metadata": [],
            "car_following": false,
            "error": e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost_reflect::{DescriptorPool, MessageDescriptor};

    /// The descriptor built in code has exactly the messages, field names, numbers and types of
    /// `schemas/fleet.proto`.
    #[test]
    fn descriptor_matches_the_proto_file() {
        let proto = include_str!("../../../schemas/fleet.proto");
        let pool = DescriptorPool::decode(file_descriptor_set().as_slice()).unwrap();
        let mut current: Option<MessageDescriptor> = None;
        let mut seen = 0;
        for line in proto.lines().map(|l| l.split("//").next().unwrap().trim()) {
            if let Some(name) = line.strip_prefix("message ") {
                let name = name.trim_end_matches('{').trim();
                current = Some(
                    pool.get_message_by_name(&format!("{PACKAGE}.{name}"))
                        .unwrap_or_else(|| panic!("{name} not built")),
                );
                continue;
            }
            let Some(m) = &current else { continue };
            let Some((lhs, num)) = line.strip_suffix(';').and_then(|l| l.split_once('=')) else {
                continue;
            };
            let parts: Vec<&str> = lhs.split_whitespace().collect();
            let (ty, name) = (parts[parts.len() - 2], parts[parts.len() - 1]);
            let f = m
                .get_field_by_name(name)
                .unwrap_or_else(|| panic!("{}.{name} not built", m.name()));
            assert_eq!(f.number(), num.trim().parse::<u32>().unwrap(), "{name}");
            let kind = format!("{:?}", f.kind()).to_ascii_lowercase();
            assert!(
                kind.starts_with(ty)
                    || (ty == "TrackedObject" && kind == "cf_scan.fleet.trackedobject"),
                "{name}: {ty} vs {kind}"
            );
            assert_eq!(f.is_list(), parts[0] == "repeated", "{name}");
            seen += 1;
        }
        let built: usize = pool.all_messages().map(|m| m.fields().len()).sum();
        assert_eq!(seen, built);
        assert_eq!(seen, 16);
    }
}
