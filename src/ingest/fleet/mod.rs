//! Fleet logs (MCAP): the ego-state and tracked-object messages of `schemas/fleet.md`, decoded
//! from protobuf (dynamically, from the schema record's FileDescriptorSet) or JSON, and turned
//! into car-following pairs: the leader is the in-lane object directly ahead of the ego; a pair
//! is a maximal stretch with the same leader track, resampled by time to the output rate.

mod builder;
mod decode;
mod schema;
pub mod writer;

use builder::{Ahead, Builder, Ego, Event};
pub use decode::FieldMap;
use decode::{Decoder, Msg, decode, decoder_for};
pub use schema::{EGO_JSON_SCHEMA, OBJECTS_JSON_SCHEMA, PACKAGE, file_descriptor_set};

use std::path::Path;

use super::mcap_file::{FileInfo, MessageRef, read_mcap};
use crate::pairs::{Pair, SourceSummary};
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
            let ego = match ego_state(&msg, e, t) {
                Ok(x) => x,
                Err(why) => {
                    note_bad(why, m.log_time);
                    return Ok(());
                }
            };
            if vehicle.is_none() {
                vehicle = msg.string(n(e, "vehicle_id")).filter(|s| !s.is_empty());
                if let Some(v) = &vehicle {
                    b.name = v.clone();
                }
            }
            b.push(Event::Ego(ego), &mut summary);
        } else {
            let (ahead, bad_objects) = objects_ahead(&msg, l, ob);
            for why in bad_objects {
                note_bad(why, m.log_time);
            }
            b.push(Event::List(t, ahead), &mut summary);
        }
        Ok(())
    })?;
    let (ego_messages, object_messages) = (b.ego_messages, b.object_messages);
    check_topics(path, &info, opts)?;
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

type Fields = std::collections::BTreeMap<String, String>;

/// An ego-state message (fields named by `e`) at time `t` (s), or why it is not usable.
fn ego_state(msg: &Msg, e: &Fields, t: f64) -> std::result::Result<Ego, String> {
    let n = FieldMap::name;
    let (Some(v), Some(a)) = (msg.f64(n(e, "speed")), msg.f64(n(e, "accel"))) else {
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
        lane: msg.i64(n(e, "lane_id")).unwrap_or(0),
        len: msg.f64(n(e, "length")).unwrap_or(f64::NAN),
    })
}

/// The objects ahead (gap > 0) of an object-list message (fields named by `l` and `ob`), and
/// why each unusable object is not usable. An empty repeated field is absent in JSON written by
/// some tools: no objects.
fn objects_ahead(msg: &Msg, l: &Fields, ob: &Fields) -> (Vec<Ahead>, Vec<String>) {
    let n = FieldMap::name;
    let (mut ahead, mut bad) = (Vec::new(), Vec::new());
    for o in msg.list(n(l, "objects")).unwrap_or_default() {
        let (Some(track), Some(gap)) = (o.i64(n(ob, "track_id")), o.f64(n(ob, "gap"))) else {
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
            lane: o.i64(n(ob, "lane_id")).unwrap_or(0),
            in_lane: o.bool(n(ob, "in_ego_lane")).unwrap_or(false),
            gap,
            v: o.f64(n(ob, "speed")).unwrap_or(f64::NAN),
            a: o.f64(n(ob, "accel")).unwrap_or(f64::NAN),
            len: o.f64(n(ob, "length")).unwrap_or(f64::NAN),
        });
    }
    (ahead, bad)
}

/// An error unless the log has both car-following topics.
fn check_topics(path: &Path, info: &FileInfo, opts: &FleetOptions) -> Result<()> {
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
