//! Fleet logs (MCAP): the ego-state and tracked-object messages of `schemas/fleet.md`, decoded
//! from protobuf (dynamically, from the schema record's FileDescriptorSet) or JSON, and turned
//! into car-following pairs: the leader is the in-lane object directly ahead of the ego; a pair
//! is a maximal stretch with the same leader track, resampled by time to the output rate.

pub mod writer;

use std::path::Path;

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};

use super::mcap_file::{FileInfo, MessageRef, read_mcap};
use crate::pairs::{Pair, Samples, SourceSummary};
use crate::{Error, Result};

/// Options for reading fleet logs.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetOptions {
    pub ego_topic: String,
    pub objects_topic: String,
    /// A chunk whose CRC does not match is an error rather than skipped with a warning.
    pub strict: bool,
    /// Longest hole in time inside a pair, s; longer holes split it.
    pub max_hole_s: f64,
    /// Field names of logs with other schemas.
    pub fields: FieldMap,
    /// How far out of time order messages may come, s of log time (messages are merged by time
    /// in a buffer this long; later ones are counted and dropped).
    pub reorder_window_s: f64,
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions {
            ego_topic: "/ego/state".into(),
            objects_topic: "/perception/objects".into(),
            strict: false,
            max_hole_s: 0.5,
            fields: FieldMap::default(),
            reorder_window_s: 60.0,
        }
    }
}

/// The fleet message package (schemas/fleet.proto).
pub const PACKAGE: &str = "cf_scan.fleet";

/// The FileDescriptorSet of `schemas/fleet.proto`, built in code (no protoc at build time); a
/// test checks it against the .proto file.
pub fn file_descriptor_set() -> Vec<u8> {
    use prost::Message as _;
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet,
    };
    let field = |name: &str, number: i32, ty: Type, label: Label, type_name: Option<&str>| {
        FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(label as i32),
            r#type: Some(ty as i32),
            type_name: type_name.map(|s| s.to_string()),
            json_name: Some(name.into()),
            ..Default::default()
        }
    };
    let o = Label::Optional;
    let ego = DescriptorProto {
        name: Some("EgoState".into()),
        field: vec![
            field("stamp_ns", 1, Type::Int64, o, None),
            field("vehicle_id", 2, Type::String, o, None),
            field("speed", 3, Type::Double, o, None),
            field("accel", 4, Type::Double, o, None),
            field("lane_id", 5, Type::Int64, o, None),
            field("length", 6, Type::Double, o, None),
        ],
        ..Default::default()
    };
    let list = DescriptorProto {
        name: Some("ObjectList".into()),
        field: vec![
            field("stamp_ns", 1, Type::Int64, o, None),
            field(
                "objects",
                2,
                Type::Message,
                Label::Repeated,
                Some(".cf_scan.fleet.TrackedObject"),
            ),
        ],
        ..Default::default()
    };
    let obj = DescriptorProto {
        name: Some("TrackedObject".into()),
        field: vec![
            field("track_id", 1, Type::Int64, o, None),
            field("class", 2, Type::String, o, None),
            field("lane_id", 3, Type::Int64, o, None),
            field("in_ego_lane", 4, Type::Bool, o, None),
            field("gap", 5, Type::Double, o, None),
            field("speed", 6, Type::Double, o, None),
            field("accel", 7, Type::Double, o, None),
            field("length", 8, Type::Double, o, None),
        ],
        ..Default::default()
    };
    let file = FileDescriptorProto {
        name: Some("cf_scan/fleet.proto".into()),
        package: Some(PACKAGE.into()),
        message_type: vec![ego, list, obj],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

/// JSON Schemas of the two messages for the `json` encoding (schemas/fleet-*.schema.json).
pub const EGO_JSON_SCHEMA: &str = include_str!("../../../schemas/fleet-ego-state.schema.json");
pub const OBJECTS_JSON_SCHEMA: &str =
    include_str!("../../../schemas/fleet-object-list.schema.json");

/// One decoded message, whatever its encoding.
enum Msg {
    Json(serde_json::Value),
    Proto(DynamicMessage),
}

/// One field value, whatever its encoding.
enum Field {
    Json(serde_json::Value),
    Proto(Value),
}

fn pv_f64(v: &Value) -> Option<f64> {
    match v {
        Value::F64(x) => Some(*x),
        Value::F32(x) => Some(*x as f64),
        Value::I64(x) => Some(*x as f64),
        Value::I32(x) => Some(*x as f64),
        Value::U64(x) => Some(*x as f64),
        Value::U32(x) => Some(*x as f64),
        _ => None,
    }
}

impl Msg {
    /// The field at `path`: a name, or names joined by `.` into nested messages.
    fn field(&self, path: &str) -> Option<Field> {
        let mut parts = path.split('.');
        let first = parts.next()?;
        let mut cur = match self {
            Msg::Json(v) => Field::Json(v.get(first)?.clone()),
            Msg::Proto(m) => Field::Proto(m.get_field_by_name(first)?.into_owned()),
        };
        for p in parts {
            cur = match cur {
                Field::Json(v) => Field::Json(v.get(p)?.clone()),
                Field::Proto(Value::Message(m)) => {
                    Field::Proto(m.get_field_by_name(p)?.into_owned())
                }
                Field::Proto(_) => return None,
            };
        }
        Some(cur)
    }
    fn f64(&self, name: &str) -> Option<f64> {
        match self.field(name)? {
            Field::Json(v) => v.as_f64(),
            Field::Proto(v) => pv_f64(&v),
        }
    }
    fn i64(&self, name: &str) -> Option<i64> {
        match self.field(name)? {
            Field::Json(x) => x.as_i64().or_else(|| x.as_f64().map(|f| f as i64)),
            Field::Proto(v) => match v {
                Value::I64(x) => Some(x),
                Value::I32(x) => Some(x as i64),
                Value::U32(x) => Some(x as i64),
                Value::U64(x) => i64::try_from(x).ok(),
                Value::EnumNumber(x) => Some(x as i64),
                _ => None,
            },
        }
    }
    fn bool(&self, name: &str) -> Option<bool> {
        match self.field(name)? {
            Field::Json(v) => v.as_bool(),
            Field::Proto(v) => v.as_bool(),
        }
    }
    fn string(&self, name: &str) -> Option<String> {
        match self.field(name)? {
            Field::Json(serde_json::Value::String(s)) => Some(s),
            Field::Json(other) => Some(other.to_string()),
            Field::Proto(v) => match v {
                Value::String(s) => Some(s),
                other => pv_f64(&other).map(|x| x.to_string()),
            },
        }
    }
    fn list(&self, name: &str) -> Option<Vec<Msg>> {
        match self.field(name)? {
            Field::Json(v) => v
                .as_array()
                .map(|a| a.iter().cloned().map(Msg::Json).collect()),
            Field::Proto(v) => v.as_list().map(|l| {
                l.iter()
                    .filter_map(|x| x.as_message().cloned().map(Msg::Proto))
                    .collect()
            }),
        }
    }
}

/// Which field of a log's messages holds each of cf-scan's fields (`schemas/fleet.md`,
/// "Other schemas"): names, or dotted paths into nested messages. Fields not named keep their
/// cf-scan names.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldMap {
    /// EgoState fields: stamp_ns, vehicle_id, speed, accel, lane_id, length.
    #[serde(default)]
    pub ego: std::collections::BTreeMap<String, String>,
    /// ObjectList fields: stamp_ns, objects.
    #[serde(default)]
    pub object_list: std::collections::BTreeMap<String, String>,
    /// TrackedObject fields: track_id, class, lane_id, in_ego_lane, gap, speed, accel, length.
    #[serde(default)]
    pub object: std::collections::BTreeMap<String, String>,
}

impl FieldMap {
    const EGO: [&'static str; 6] = [
        "stamp_ns",
        "vehicle_id",
        "speed",
        "accel",
        "lane_id",
        "length",
    ];
    const LIST: [&'static str; 2] = ["stamp_ns", "objects"];
    const OBJECT: [&'static str; 8] = [
        "track_id",
        "class",
        "lane_id",
        "in_ego_lane",
        "gap",
        "speed",
        "accel",
        "length",
    ];

    /// Reads a mapping file (JSON).
    pub fn from_file(path: &Path) -> Result<FieldMap> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let m: FieldMap = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a fleet field mapping: {e}")))?;
        for (group, known, map) in [
            ("ego", &Self::EGO[..], &m.ego),
            ("object_list", &Self::LIST[..], &m.object_list),
            ("object", &Self::OBJECT[..], &m.object),
        ] {
            if let Some(k) = map.keys().find(|k| !known.contains(&k.as_str())) {
                return Err(Error::input(
                    path,
                    format!(
                        "`{group}.{k}` is not a cf-scan field (known: {})",
                        known.join(", ")
                    ),
                ));
            }
        }
        Ok(m)
    }

    fn name<'a>(map: &'a std::collections::BTreeMap<String, String>, field: &'a str) -> &'a str {
        map.get(field).map_or(field, |s| s.as_str())
    }
}

/// Decodes messages of one channel.
enum Decoder {
    Json,
    Proto(MessageDescriptor),
    Unsupported(String),
}

fn decoder_for(m: &MessageRef) -> Decoder {
    match m.channel.message_encoding.as_str() {
        "json" => Decoder::Json,
        "protobuf" => match m.schema {
            Some(s) if s.encoding == "protobuf" => {
                match DescriptorPool::decode(s.data.as_slice()) {
                    Ok(pool) => match pool.get_message_by_name(&s.name) {
                        Some(d) => Decoder::Proto(d),
                        None => Decoder::Unsupported(format!(
                            "schema `{}` is not in its own FileDescriptorSet",
                            s.name
                        )),
                    },
                    Err(e) => Decoder::Unsupported(format!(
                        "schema `{}` is not a valid FileDescriptorSet: {e}",
                        s.name
                    )),
                }
            }
            _ => Decoder::Unsupported("protobuf channel without a protobuf schema".into()),
        },
        other => Decoder::Unsupported(format!("message encoding `{other}` is not read")),
    }
}

fn decode(d: &Decoder, data: &[u8]) -> std::result::Result<Msg, String> {
    match d {
        Decoder::Json => serde_json::from_slice(data)
            .map(Msg::Json)
            .map_err(|e| format!("not JSON: {e}")),
        Decoder::Proto(desc) => DynamicMessage::decode(desc.clone(), data)
            .map(Msg::Proto)
            .map_err(|e| format!("does not decode as {}: {e}", desc.full_name())),
        Decoder::Unsupported(why) => Err(why.clone()),
    }
}

/// Ego state at one instant.
#[derive(Debug, Clone, PartialEq)]
struct Ego {
    t: f64,
    v: f64,
    a: f64,
    lane: i64,
    len: f64,
}

/// An object ahead, as seen at one instant.
#[derive(Debug, Clone, PartialEq)]
struct Ahead {
    track: i64,
    lane: i64,
    in_lane: bool,
    gap: f64,
    v: f64,
    a: f64,
    len: f64,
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
    let mut decoders: std::collections::HashMap<u16, Decoder> = Default::default();
    let mut bad: (usize, Option<String>) = (0, None);
    let mut note_bad = |why: String, t: u64| {
        bad.0 += 1;
        if bad.1.is_none() {
            bad.1 = Some(format!("message at log time {t} ns: {why}"));
        }
    };
    let info = read_mcap(path, opts.strict, &mut |m: &MessageRef| {
        let is_ego = m.channel.topic == opts.ego_topic;
        if !is_ego && m.channel.topic != opts.objects_topic {
            return Ok(());
        }
        let d = decoders
            .entry(m.channel.id)
            .or_insert_with(|| decoder_for(m));
        let msg = match decode(d, m.data) {
            Ok(x) => x,
            Err(why) => {
                note_bad(why, m.log_time);
                return Ok(());
            }
        };
        let fm = &opts.fields;
        let (e, l, ob) = (&fm.ego, &fm.object_list, &fm.object);
        let n = FieldMap::name;
        let stamp_field = if is_ego {
            n(e, "stamp_ns")
        } else {
            n(l, "stamp_ns")
        };
        let stamp = msg.i64(stamp_field).filter(|s| *s != 0);
        let t = stamp.map_or(m.log_time as f64 * 1e-9, |s| s as f64 * 1e-9);
        if is_ego {
            let (Some(v), Some(a)) = (msg.f64(n(e, "speed")), msg.f64(n(e, "accel"))) else {
                note_bad(
                    format!(
                        "ego state without `{}` or `{}`",
                        n(e, "speed"),
                        n(e, "accel")
                    ),
                    m.log_time,
                );
                return Ok(());
            };
            if vehicle.is_none() {
                vehicle = msg.string(n(e, "vehicle_id")).filter(|s| !s.is_empty());
                if let Some(v) = &vehicle {
                    b.name = v.clone();
                }
            }
            b.push(
                Event::Ego(Ego {
                    t,
                    v,
                    a,
                    lane: msg.i64(n(e, "lane_id")).unwrap_or(0),
                    len: msg.f64(n(e, "length")).unwrap_or(f64::NAN),
                }),
                &mut summary,
            );
        } else {
            let Some(objs) = msg.list(n(l, "objects")) else {
                // An empty repeated field is absent in JSON written by some tools.
                b.push(Event::List(t, Vec::new()), &mut summary);
                return Ok(());
            };
            let mut ahead = Vec::new();
            for o in objs {
                let (Some(track), Some(gap)) = (o.i64(n(ob, "track_id")), o.f64(n(ob, "gap")))
                else {
                    note_bad(
                        format!(
                            "object without `{}` or `{}`",
                            n(ob, "track_id"),
                            n(ob, "gap")
                        ),
                        m.log_time,
                    );
                    continue;
                };
                if gap <= 0.0 {
                    continue;
                }
                ahead.push(Ahead {
                    track,
                    lane: o.i64(n(ob, "lane_id")).unwrap_or(0),
                    in_lane: o.bool(n(ob, "in_ego_lane")).unwrap_or(false),
                    gap,
                    v: o.f64(n(ob, "speed")).unwrap_or(f64::NAN),
                    a: o.f64(n(ob, "accel")).unwrap_or(f64::NAN),
                    len: o.f64(n(ob, "length")).unwrap_or(f64::NAN),
                });
            }
            b.push(Event::List(t, ahead), &mut summary);
        }
        Ok(())
    })?;
    let (ego_messages, object_messages) = (b.ego_messages, b.object_messages);
    let has_ego = info.channels.values().any(|c| c.topic == opts.ego_topic);
    let has_obj = info
        .channels
        .values()
        .any(|c| c.topic == opts.objects_topic);
    if !has_ego || !has_obj {
        return Err(Error::input(
            path,
            format!(
                "no car-following topics: needs `{}` and `{}`, the file has {}",
                opts.ego_topic,
                opts.objects_topic,
                if info.channels.is_empty() {
                    "no channels".to_string()
                } else {
                    info.channels
                        .values()
                        .map(|c| format!("`{}`", c.topic))
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ),
        ));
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
    let pairs = b.finish(&mut summary);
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

/// One leader observation with the ego state interpolated to its time.
#[derive(Debug, Clone)]
struct Obs {
    t: f64,
    track: i64,
    gap: f64,
    v_lead: f64,
    a_lead: f64,
    len_lead: f64,
    v: f64,
    a: f64,
    lane: i64,
    len: f64,
}

fn lerp(a: f64, b: f64, w: f64) -> f64 {
    if w == 0.0 {
        a
    } else if w == 1.0 {
        b
    } else {
        a + (b - a) * w
    }
}

/// A decoded message waiting in the reorder buffer.
#[derive(Debug)]
enum Event {
    Ego(Ego),
    List(f64, Vec<Ahead>),
}

impl Event {
    fn t(&self) -> f64 {
        match self {
            Event::Ego(e) => e.t,
            Event::List(t, _) => *t,
        }
    }
}

/// Heap entry: earliest time first; at equal times ego states before object lists, then
/// arrival order.
struct Queued(f64, u8, u64, Event);

impl PartialEq for Queued {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // Reversed: BinaryHeap is a max-heap.
        o.0.total_cmp(&self.0)
            .then(o.1.cmp(&self.1))
            .then(o.2.cmp(&self.2))
    }
}

/// The pair being built: one leader, resampled to the output rate as observations arrive.
struct Run {
    track: i64,
    t0: f64,
    len: f64,
    len_lead: f64,
    last: Obs,
    n: usize,
    bad: bool,
    k: i64,
    smp: Samples,
}

/// Builds pairs from time-ordered messages in bounded memory: a reorder buffer of
/// `reorder_window_s`, the last ego state, object lists waiting for the next ego state, and the
/// current run (already resampled).
struct Builder<'a> {
    path: &'a Path,
    opts: &'a FleetOptions,
    dt: f64,
    min_duration: f64,
    /// The ego's name (vehicle id, else the file stem).
    name: String,
    heap: std::collections::BinaryHeap<Queued>,
    seq: u64,
    max_t: f64,
    /// Time of the last event taken out of the buffer.
    watermark: f64,
    late: usize,
    prev_ego: Option<Ego>,
    last_list_t: f64,
    pending: std::collections::VecDeque<(f64, Vec<Ahead>)>,
    run: Option<Run>,
    count: std::collections::HashMap<i64, usize>,
    pairs: Vec<Pair>,
    ego_dts: Vec<f64>,
    ego_messages: usize,
    object_messages: usize,
}

impl<'a> Builder<'a> {
    fn new(
        path: &'a Path,
        stem: &str,
        opts: &'a FleetOptions,
        extract: &crate::pairs::ExtractOptions,
    ) -> Self {
        Builder {
            path,
            opts,
            dt: 1.0 / extract.rate_hz,
            min_duration: extract.min_duration_s,
            name: stem.to_string(),
            heap: Default::default(),
            seq: 0,
            max_t: f64::NEG_INFINITY,
            watermark: f64::NEG_INFINITY,
            late: 0,
            prev_ego: None,
            last_list_t: f64::NAN,
            pending: Default::default(),
            run: None,
            count: Default::default(),
            pairs: Vec::new(),
            ego_dts: Vec::new(),
            ego_messages: 0,
            object_messages: 0,
        }
    }

    fn push(&mut self, ev: Event, summary: &mut SourceSummary) {
        let t = ev.t();
        if !t.is_finite() || t < self.watermark {
            self.late += 1;
            return;
        }
        match &ev {
            Event::Ego(_) => self.ego_messages += 1,
            Event::List(..) => self.object_messages += 1,
        }
        let kind = u8::from(matches!(ev, Event::List(..)));
        self.heap.push(Queued(t, kind, self.seq, ev));
        self.seq += 1;
        self.max_t = self.max_t.max(t);
        while self
            .heap
            .peek()
            .is_some_and(|q| q.0 < self.max_t - self.opts.reorder_window_s)
        {
            let q = self.heap.pop().expect("peeked");
            self.watermark = q.0;
            self.process(q.3, summary);
        }
    }

    fn process(&mut self, ev: Event, summary: &mut SourceSummary) {
        match ev {
            Event::Ego(e) => {
                if let Some(p) = &self.prev_ego {
                    if e.t == p.t {
                        return;
                    }
                    if self.ego_dts.len() < 10_000 {
                        self.ego_dts.push(e.t - p.t);
                    }
                }
                while let Some((t, _)) = self.pending.front() {
                    if *t > e.t {
                        break;
                    }
                    let (t, ahead) = self.pending.pop_front().expect("front");
                    let state = match &self.prev_ego {
                        _ if t == e.t => Some((e.v, e.a, e.lane, e.len)),
                        Some(p) if t == p.t => Some((p.v, p.a, p.lane, p.len)),
                        Some(p) if p.t < t && e.t - p.t <= self.opts.max_hole_s => {
                            let w = (t - p.t) / (e.t - p.t);
                            let lane = if w < 0.5 { p.lane } else { e.lane };
                            Some((lerp(p.v, e.v, w), lerp(p.a, e.a, w), lane, p.len))
                        }
                        _ => None,
                    };
                    if let Some(st) = state {
                        self.observe(t, &ahead, st, summary);
                    }
                }
                self.prev_ego = Some(e);
            }
            Event::List(t, ahead) => {
                if t == self.last_list_t {
                    return;
                }
                self.last_list_t = t;
                self.pending.push_back((t, ahead));
            }
        }
    }

    /// One object list with the ego state (v, a, lane, length) at its time.
    fn observe(
        &mut self,
        t: f64,
        ahead: &[Ahead],
        (v, a, lane, len): (f64, f64, i64, f64),
        summary: &mut SourceSummary,
    ) {
        let leader = ahead
            .iter()
            .filter(|o| o.in_lane || (o.lane != 0 && o.lane == lane))
            .min_by(|x, y| x.gap.total_cmp(&y.gap));
        let Some(l) = leader else {
            // No leader at this instant: the run goes on if one returns within --max-hole.
            return;
        };
        let o = Obs {
            t,
            track: l.track,
            gap: l.gap,
            v_lead: l.v,
            a_lead: l.a,
            len_lead: l.len,
            v,
            a,
            lane,
            len,
        };
        let same = self
            .run
            .as_ref()
            .is_some_and(|r| r.track == o.track && o.t - r.last.t <= self.opts.max_hole_s);
        if !same {
            self.end_run(summary);
            summary.candidates += 1;
            *self.count.entry(o.track).or_default() += 1;
            let mut r = Run {
                track: o.track,
                t0: o.t,
                len: o.len,
                len_lead: o.len_lead,
                last: o.clone(),
                n: 1,
                bad: false,
                k: 1,
                smp: Samples::default(),
            };
            Self::emit(&mut r, o.t, &o, &o, 0.0);
            self.run = Some(r);
            return;
        }
        let dt = self.dt;
        let r = self.run.as_mut().expect("same run");
        loop {
            let tk = r.t0 + r.k as f64 * dt;
            if tk > o.t + 1e-9 {
                break;
            }
            if (tk - o.t).abs() <= 1e-9 {
                Self::emit(r, tk, &o, &o, 0.0);
            } else {
                let last = r.last.clone();
                let w = ((tk - last.t) / (o.t - last.t)).clamp(0.0, 1.0);
                Self::emit(r, tk, &last, &o, w);
            }
            r.k += 1;
        }
        r.last = o;
        r.n += 1;
    }

    /// Appends the sample at grid time `t`, `w` of the way from `x0` to `x1`.
    fn emit(r: &mut Run, t: f64, x0: &Obs, x1: &Obs, w: f64) {
        let f = |a: f64, b: f64| lerp(a, b, w);
        let v = f(x0.v, x1.v);
        let vl = f(x0.v_lead, x1.v_lead);
        let vals = [
            v,
            f(x0.a, x1.a),
            vl,
            f(x0.a_lead, x1.a_lead),
            f(x0.gap, x1.gap),
        ];
        if !vals.iter().all(|x| x.is_finite()) {
            r.bad = true;
        }
        let s = &mut r.smp;
        s.frame.push((t * 1000.0).round() as i64);
        s.t_s.push(t);
        s.v_foll.push(v);
        s.a_foll.push(vals[1]);
        s.v_lead.push(vl);
        s.a_lead.push(Some(vals[3]));
        s.dv.push(v - vl);
        s.gap.push(vals[4]);
        s.lane.push(Some(if w < 0.5 { x0.lane } else { x1.lane }));
    }

    fn end_run(&mut self, summary: &mut SourceSummary) {
        let Some(r) = self.run.take() else {
            return;
        };
        let span = r.last.t - r.t0;
        let period = if r.n > 1 {
            span / (r.n - 1) as f64
        } else {
            0.0
        };
        if r.bad {
            summary.remove("non_finite");
            return;
        }
        if r.n < 2 || span + period < self.min_duration - 1e-9 {
            summary.remove("too_short");
            return;
        }
        let k = self.count[&r.track] - 1;
        self.pairs.push(Pair {
            pair_id: format!("fleet:{}:l{}:{k}", self.name, r.track),
            source: self.path.display().to_string(),
            recording: self.name.clone(),
            follower_id: trailing_number(&self.name),
            leader_id: Some(r.track),
            len_foll: r.len.is_finite().then_some(r.len),
            len_lead: r.len_lead.is_finite().then_some(r.len_lead),
            samples: r.smp,
        });
    }

    /// Drains the buffer, closes the last run and returns the pairs.
    fn finish(mut self, summary: &mut SourceSummary) -> Vec<Pair> {
        while let Some(q) = self.heap.pop() {
            self.process(q.3, summary);
        }
        // Object lists at the time of the last ego state still have their ego state.
        if let Some(p) = self.prev_ego.clone() {
            while let Some((t, ahead)) = self.pending.pop_front() {
                if t == p.t {
                    self.observe(t, &ahead, (p.v, p.a, p.lane, p.len), summary);
                }
            }
        }
        self.end_run(summary);
        let mut d = std::mem::take(&mut self.ego_dts);
        d.retain(|x| *x > 0.0);
        d.sort_by(f64::total_cmp);
        summary.source_rate_hz = d.get(d.len() / 2).map_or(f64::NAN, |m| 1.0 / m);
        if self.late > 0 {
            summary.notes.push(format!(
                "{} messages came more than {} s of log time out of order and were dropped (--reorder-window)",
                self.late, self.opts.reorder_window_s
            ));
        }
        self.pairs
    }
}

/// Describes an MCAP file for `cf-scan inspect`: one JSON object with `file`, `message_count`,
/// `start_time_ns`, `end_time_ns`, `channels`, `attachments`, `metadata`, `car_following` and
/// `error` (null, or why the file could not be read), plus `chunks`, `compressions`,
/// `has_summary`, `truncated` and `warnings`.
pub fn inspect_mcap(path: &Path, opts: &FleetOptions) -> serde_json::Value {
    match read_mcap(path, opts.strict, &mut |_| Ok(())) {
        Ok(info) => {
            let has = |t: &str| info.channels.values().any(|c| c.topic == t);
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
                "car_following": has(&opts.ego_topic) && has(&opts.objects_topic),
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
