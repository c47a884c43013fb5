//! Fleet logs (MCAP): the ego-state and tracked-object messages of `schemas/fleet.md`, decoded
//! from protobuf (dynamically, from the schema record's FileDescriptorSet) or JSON, and turned
//! into car-following pairs: the leader is the in-lane object directly ahead of the ego; a pair
//! is a maximal stretch with the same leader track, resampled by time to the output rate.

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
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions {
            ego_topic: "/ego/state".into(),
            objects_topic: "/perception/objects".into(),
            strict: false,
            max_hole_s: 0.5,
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
pub const EGO_JSON_SCHEMA: &str = include_str!("../../schemas/fleet-ego-state.schema.json");
pub const OBJECTS_JSON_SCHEMA: &str = include_str!("../../schemas/fleet-object-list.schema.json");

/// One decoded message, whatever its encoding.
enum Msg {
    Json(serde_json::Value),
    Proto(DynamicMessage),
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
    fn f64(&self, name: &str) -> Option<f64> {
        match self {
            Msg::Json(v) => v.get(name).and_then(|x| x.as_f64()),
            Msg::Proto(m) => m.get_field_by_name(name).and_then(|v| pv_f64(&v)),
        }
    }
    fn i64(&self, name: &str) -> Option<i64> {
        match self {
            Msg::Json(v) => v
                .get(name)
                .and_then(|x| x.as_i64().or_else(|| x.as_f64().map(|f| f as i64))),
            Msg::Proto(m) => m.get_field_by_name(name).and_then(|v| match v.as_ref() {
                Value::I64(x) => Some(*x),
                Value::I32(x) => Some(*x as i64),
                Value::U32(x) => Some(*x as i64),
                Value::U64(x) => i64::try_from(*x).ok(),
                _ => None,
            }),
        }
    }
    fn bool(&self, name: &str) -> Option<bool> {
        match self {
            Msg::Json(v) => v.get(name).and_then(|x| x.as_bool()),
            Msg::Proto(m) => m.get_field_by_name(name).and_then(|v| v.as_bool()),
        }
    }
    fn string(&self, name: &str) -> Option<String> {
        match self {
            Msg::Json(v) => v.get(name).map(|x| match x {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            }),
            Msg::Proto(m) => m
                .get_field_by_name(name)
                .and_then(|v| v.as_str().map(|s| s.to_string())),
        }
    }
    fn list(&self, name: &str) -> Option<Vec<Msg>> {
        match self {
            Msg::Json(v) => v
                .get(name)
                .and_then(|x| x.as_array())
                .map(|a| a.iter().cloned().map(Msg::Json).collect()),
            Msg::Proto(m) => m.get_field_by_name(name).and_then(|v| {
                v.as_list().map(|l| {
                    l.iter()
                        .filter_map(|x| x.as_message().cloned().map(Msg::Proto))
                        .collect()
                })
            }),
        }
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
    let mut egos: Vec<Ego> = Vec::new();
    let mut lists: Vec<(f64, Vec<Ahead>)> = Vec::new();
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
        let stamp = msg.i64("stamp_ns").filter(|s| *s != 0);
        let t = stamp.map_or(m.log_time as f64 * 1e-9, |s| s as f64 * 1e-9);
        if is_ego {
            let (Some(v), Some(a)) = (msg.f64("speed"), msg.f64("accel")) else {
                note_bad("ego state without `speed` or `accel`".into(), m.log_time);
                return Ok(());
            };
            if vehicle.is_none() {
                vehicle = msg.string("vehicle_id").filter(|s| !s.is_empty());
            }
            egos.push(Ego {
                t,
                v,
                a,
                lane: msg.i64("lane_id").unwrap_or(0),
                len: msg.f64("length").unwrap_or(f64::NAN),
            });
        } else {
            let Some(objs) = msg.list("objects") else {
                // An empty repeated field is absent in JSON written by some tools.
                lists.push((t, Vec::new()));
                return Ok(());
            };
            let mut ahead = Vec::new();
            for o in objs {
                let (Some(track), Some(gap)) = (o.i64("track_id"), o.f64("gap")) else {
                    note_bad("object without `track_id` or `gap`".into(), m.log_time);
                    continue;
                };
                if gap <= 0.0 {
                    continue;
                }
                ahead.push(Ahead {
                    track,
                    lane: o.i64("lane_id").unwrap_or(0),
                    in_lane: o.bool("in_ego_lane").unwrap_or(false),
                    gap,
                    v: o.f64("speed").unwrap_or(f64::NAN),
                    a: o.f64("accel").unwrap_or(f64::NAN),
                    len: o.f64("length").unwrap_or(f64::NAN),
                });
            }
            lists.push((t, ahead));
        }
        Ok(())
    })?;
    let ego_messages = egos.len();
    let object_messages = lists.len();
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
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let name = vehicle.clone().unwrap_or(stem);
    let mut summary = SourceSummary {
        source: path.display().to_string(),
        recording: name.clone(),
        layout: "mcap-fleet".into(),
        ..Default::default()
    };
    summary.declare(&["non_finite", "too_short"]);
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
    // Merge by time: messages may come out of log-time order across chunks.
    egos.sort_by(|a, b| a.t.total_cmp(&b.t));
    egos.dedup_by(|a, b| a.t == b.t);
    lists.sort_by(|a, b| a.0.total_cmp(&b.0));
    lists.dedup_by(|a, b| a.0 == b.0);
    summary.source_rate_hz = median_rate(egos.iter().map(|e| e.t));
    let pairs = build_pairs(&egos, &lists, &name, path, opts, extract, &mut summary);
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

fn median_rate(t: impl Iterator<Item = f64>) -> f64 {
    let t: Vec<f64> = t.collect();
    let mut d: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        return f64::NAN;
    }
    d.sort_by(f64::total_cmp);
    1.0 / d[d.len() / 2]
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

fn build_pairs(
    egos: &[Ego],
    lists: &[(f64, Vec<Ahead>)],
    name: &str,
    path: &Path,
    opts: &FleetOptions,
    extract: &crate::pairs::ExtractOptions,
    summary: &mut SourceSummary,
) -> Vec<Pair> {
    let hole = opts.max_hole_s;
    // Leader observations.
    let mut obs: Vec<Obs> = Vec::new();
    let mut j = 0usize;
    for (t, ahead) in lists {
        while j + 1 < egos.len() && egos[j + 1].t <= *t {
            j += 1;
        }
        if egos.is_empty() || egos[j].t > *t {
            continue;
        }
        let e0 = &egos[j];
        let (v, a, lane) = if e0.t == *t {
            (e0.v, e0.a, e0.lane)
        } else if j + 1 < egos.len() && egos[j + 1].t - e0.t <= hole {
            let e1 = &egos[j + 1];
            let w = (t - e0.t) / (e1.t - e0.t);
            let lane = if w < 0.5 { e0.lane } else { e1.lane };
            (lerp(e0.v, e1.v, w), lerp(e0.a, e1.a, w), lane)
        } else {
            continue;
        };
        let leader = ahead
            .iter()
            .filter(|o| o.in_lane || (o.lane != 0 && o.lane == lane))
            .min_by(|x, y| x.gap.total_cmp(&y.gap));
        if let Some(l) = leader {
            obs.push(Obs {
                t: *t,
                track: l.track,
                gap: l.gap,
                v_lead: l.v,
                a_lead: l.a,
                len_lead: l.len,
                v,
                a,
                lane,
                len: e0.len,
            });
        }
    }
    // Runs: same leader, no hole longer than `hole`.
    let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
    let mut s = 0;
    for i in 1..=obs.len() {
        if i == obs.len() || obs[i].track != obs[i - 1].track || obs[i].t - obs[i - 1].t > hole {
            if i > s {
                runs.push(s..i);
            }
            s = i;
        }
    }
    let dt = 1.0 / extract.rate_hz;
    let mut count: std::collections::HashMap<i64, usize> = Default::default();
    let mut pairs = Vec::new();
    for r in runs {
        summary.candidates += 1;
        let o = &obs[r.clone()];
        let k = {
            let c = count.entry(o[0].track).or_default();
            *c += 1;
            *c - 1
        };
        let finite = o.iter().all(|x| {
            [x.gap, x.v_lead, x.a_lead, x.v, x.a]
                .iter()
                .all(|v| v.is_finite())
        });
        if !finite {
            summary.remove("non_finite");
            continue;
        }
        let src_period = if o.len() > 1 {
            (o[o.len() - 1].t - o[0].t) / (o.len() - 1) as f64
        } else {
            0.0
        };
        let duration = o[o.len() - 1].t - o[0].t + src_period;
        if duration < extract.min_duration_s - 1e-9 || o.len() < 2 {
            summary.remove("too_short");
            continue;
        }
        // Resample by time from the run's first observation.
        let mut smp = Samples::default();
        let t0 = o[0].t;
        let tn = o[o.len() - 1].t;
        let mut q = 0usize;
        let mut kk = 0i64;
        loop {
            let t = t0 + kk as f64 * dt;
            if t > tn + 1e-9 {
                break;
            }
            while q + 1 < o.len() && o[q + 1].t <= t + 1e-9 {
                q += 1;
            }
            let (x0, x1) = (&o[q], &o[(q + 1).min(o.len() - 1)]);
            let w = if x1.t > x0.t && (t - x0.t).abs() > 1e-9 {
                ((t - x0.t) / (x1.t - x0.t)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let f = |a: f64, b: f64| lerp(a, b, w);
            let v = f(x0.v, x1.v);
            let vl = f(x0.v_lead, x1.v_lead);
            smp.frame.push((t * 1000.0).round() as i64);
            smp.t_s.push(t);
            smp.v_foll.push(v);
            smp.a_foll.push(f(x0.a, x1.a));
            smp.v_lead.push(vl);
            smp.a_lead.push(Some(f(x0.a_lead, x1.a_lead)));
            smp.dv.push(v - vl);
            smp.gap.push(f(x0.gap, x1.gap));
            smp.lane.push(Some(if w < 0.5 { x0.lane } else { x1.lane }));
            kk += 1;
        }
        let len_lead = o[0].len_lead;
        pairs.push(Pair {
            pair_id: format!("fleet:{name}:l{}:{k}", o[0].track),
            source: path.display().to_string(),
            recording: name.to_string(),
            follower_id: trailing_number(name),
            leader_id: Some(o[0].track),
            len_foll: o[0].len.is_finite().then_some(o[0].len),
            len_lead: len_lead.is_finite().then_some(len_lead),
            samples: smp,
        });
    }
    pairs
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
        let proto = include_str!("../../schemas/fleet.proto");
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
