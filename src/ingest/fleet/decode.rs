//! Decoding one message of a fleet log (protobuf from the schema's FileDescriptorSet, or JSON)
//! and finding cf-scan's fields in it ([`FieldMap`]).

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};

use super::super::mcap_file::MessageRef;
use crate::{Error, Result};
use std::path::Path;

/// One decoded message, whatever its encoding.
pub(super) enum Msg {
    Json(serde_json::Value),
    Proto(DynamicMessage),
}

/// One field value, whatever its encoding.
pub(super) enum Field {
    Json(serde_json::Value),
    Proto(Value),
}

pub(super) fn pv_f64(v: &Value) -> Option<f64> {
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
    pub(super) fn field(&self, path: &str) -> Option<Field> {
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
    pub(super) fn f64(&self, name: &str) -> Option<f64> {
        match self.field(name)? {
            Field::Json(v) => v.as_f64(),
            Field::Proto(v) => pv_f64(&v),
        }
    }
    pub(super) fn i64(&self, name: &str) -> Option<i64> {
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
    pub(super) fn bool(&self, name: &str) -> Option<bool> {
        match self.field(name)? {
            Field::Json(v) => v.as_bool(),
            Field::Proto(v) => v.as_bool(),
        }
    }
    pub(super) fn string(&self, name: &str) -> Option<String> {
        match self.field(name)? {
            Field::Json(serde_json::Value::String(s)) => Some(s),
            Field::Json(other) => Some(other.to_string()),
            Field::Proto(v) => match v {
                Value::String(s) => Some(s),
                other => pv_f64(&other).map(|x| x.to_string()),
            },
        }
    }
    pub(super) fn list(&self, name: &str) -> Option<Vec<Msg>> {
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
    /// ROS logs: layouts of message types that are not built in, by type name
    /// (`{"my_msgs/msg/Tracks": {"objects": {...field paths...}}}`, schemas/fleet.md).
    #[serde(default)]
    pub ros_types: std::collections::BTreeMap<String, super::ros::MappedLayout>,
    /// ROS logs: the frame object lists are in, when their frame ids do not say
    /// (`world`: the ego pose's frame; `ego`: the ego's own frame).
    #[serde(default)]
    pub objects_frame: Option<ObjectsFrame>,
}

/// The frame of a ROS log's object lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectsFrame {
    World,
    Ego,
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

    pub(super) fn name<'a>(
        map: &'a std::collections::BTreeMap<String, String>,
        field: &'a str,
    ) -> &'a str {
        map.get(field).map_or(field, |s| s.as_str())
    }
}

/// Decodes messages of one channel.
pub(super) enum Decoder {
    Json,
    Proto(MessageDescriptor),
    Unsupported(String),
}

pub(super) fn decoder_for(m: &MessageRef) -> Decoder {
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

pub(super) fn decode(d: &Decoder, data: &[u8]) -> std::result::Result<Msg, String> {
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
