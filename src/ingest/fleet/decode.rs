//! Decoding one message of a fleet log (protobuf from the schema's FileDescriptorSet, or JSON)
//! and finding cf-scan's fields in it ([`FieldMap`]).

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};

use super::proto::{Plan, Projected};

use super::super::mcap_file::MessageRef;
use crate::{Error, Result};
use std::path::Path;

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

/// cf-scan's fields of one ego-state message (`None`: not in the message's schema, or not of
/// a usable type).
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct EgoFields {
    pub(super) stamp_ns: Option<i64>,
    /// Read only when asked for (it is a string).
    pub(super) vehicle_id: Option<String>,
    pub(super) speed: Option<f64>,
    pub(super) accel: Option<f64>,
    pub(super) lane_id: Option<i64>,
    pub(super) length: Option<f64>,
}

/// cf-scan's fields of one tracked object.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct ObjectFields {
    pub(super) track_id: Option<i64>,
    pub(super) lane_id: Option<i64>,
    pub(super) in_ego_lane: Option<bool>,
    pub(super) gap: Option<f64>,
    pub(super) speed: Option<f64>,
    pub(super) accel: Option<f64>,
    pub(super) length: Option<f64>,
}

/// cf-scan's fields of one message of its own channels.
#[derive(Debug, PartialEq)]
pub(super) enum Own<'a> {
    Ego(EgoFields),
    List {
        stamp_ns: Option<i64>,
        objects: &'a [ObjectFields],
    },
}

/// The object fields [`OwnReader`] reads, in slot order (`class` is not read).
const OBJECT_READ: [&str; 7] = [
    "track_id",
    "lane_id",
    "in_ego_lane",
    "gap",
    "speed",
    "accel",
    "length",
];

/// Reads cf-scan's fields from the messages of one ego or object channel: protobuf through a
/// [`Plan`] resolved once from the channel's descriptor (no allocation per message), JSON
/// through `serde_json`.
pub(super) struct OwnReader {
    decoder: Decoder,
    ego: bool,
    fields: FieldMap,
    projected: Projected,
    objects: Vec<ObjectFields>,
}

/// How an [`OwnReader`] decodes its channel.
enum Decoder {
    Json,
    Proto(Box<Plan>),
    /// Whole messages through prost-reflect's `DynamicMessage`: the reference the plan's
    /// projection is checked against (tests and the `fleet` fuzz target).
    Dynamic(MessageDescriptor),
    Unsupported(String),
}

impl OwnReader {
    /// The reader of the channel of `m` (its first message): ego states with `ego`, else
    /// object lists; field names from `fields`.
    pub(super) fn new(m: &MessageRef, ego: bool, fields: &FieldMap) -> OwnReader {
        Self::of(descriptor_for(m), ego, fields, false)
    }

    /// As [`OwnReader::new`], decoding protobuf messages whole with prost-reflect's
    /// `DynamicMessage` (slow; the reference for checking the projection).
    pub(super) fn dynamic(m: &MessageRef, ego: bool, fields: &FieldMap) -> OwnReader {
        Self::of(descriptor_for(m), ego, fields, true)
    }

    fn of(
        desc: std::result::Result<Option<MessageDescriptor>, String>,
        ego: bool,
        fields: &FieldMap,
        dynamic: bool,
    ) -> OwnReader {
        let decoder = match desc {
            Ok(None) => Decoder::Json,
            Ok(Some(desc)) if dynamic => Decoder::Dynamic(desc),
            Ok(Some(desc)) => Decoder::Proto(Box::new(plan_for(&desc, ego, fields))),
            Err(why) => Decoder::Unsupported(why),
        };
        OwnReader {
            decoder,
            ego,
            fields: fields.clone(),
            projected: Projected::default(),
            objects: Vec::new(),
        }
    }

    /// cf-scan's fields of one message (`vehicle`: read the vehicle id too), or why it does
    /// not decode.
    pub(super) fn read(
        &mut self,
        data: &[u8],
        vehicle: bool,
    ) -> std::result::Result<Own<'_>, String> {
        match &self.decoder {
            Decoder::Json => {
                let msg = serde_json::from_slice(data)
                    .map(Msg::Json)
                    .map_err(|e| format!("not JSON: {e}"))?;
                Ok(own_of(
                    &msg,
                    self.ego,
                    &self.fields,
                    vehicle,
                    &mut self.objects,
                ))
            }
            Decoder::Proto(plan) => {
                plan.decode(data, &mut self.projected)?;
                let t = &self.projected.top;
                if self.ego {
                    return Ok(Own::Ego(EgoFields {
                        stamp_ns: t[0].i64(),
                        vehicle_id: if vehicle {
                            t[1].string(data, plan)
                        } else {
                            None
                        },
                        speed: t[2].f64(),
                        accel: t[3].f64(),
                        lane_id: t[4].i64(),
                        length: t[5].f64(),
                    }));
                }
                self.objects.clear();
                self.objects
                    .extend(self.projected.objects().iter().map(|o| ObjectFields {
                        track_id: o[0].i64(),
                        lane_id: o[1].i64(),
                        in_ego_lane: o[2].bool(),
                        gap: o[3].f64(),
                        speed: o[4].f64(),
                        accel: o[5].f64(),
                        length: o[6].f64(),
                    }));
                Ok(Own::List {
                    stamp_ns: t[0].i64(),
                    objects: &self.objects,
                })
            }
            Decoder::Dynamic(desc) => {
                let msg = DynamicMessage::decode(desc.clone(), data)
                    .map(Msg::Proto)
                    .map_err(|e| format!("does not decode as {}: {e}", desc.full_name()))?;
                Ok(own_of(
                    &msg,
                    self.ego,
                    &self.fields,
                    vehicle,
                    &mut self.objects,
                ))
            }
            Decoder::Unsupported(why) => Err(why.clone()),
        }
    }
}

/// The plan of an ego or object-list message type under the field names of `fields`.
fn plan_for(desc: &MessageDescriptor, ego: bool, fields: &FieldMap) -> Plan {
    let n = FieldMap::name;
    if ego {
        let paths: Vec<&str> = FieldMap::EGO.iter().map(|f| n(&fields.ego, f)).collect();
        Plan::new(desc, &paths, None)
    } else {
        let obj: Vec<&str> = OBJECT_READ.iter().map(|f| n(&fields.object, f)).collect();
        Plan::new(
            desc,
            &[n(&fields.object_list, "stamp_ns")],
            Some((n(&fields.object_list, "objects"), &obj)),
        )
    }
}

/// cf-scan's fields of a whole decoded message (JSON, or a protobuf `DynamicMessage`).
fn own_of<'a>(
    msg: &Msg,
    ego: bool,
    fm: &FieldMap,
    vehicle: bool,
    objects: &'a mut Vec<ObjectFields>,
) -> Own<'a> {
    let n = FieldMap::name;
    if ego {
        let e = &fm.ego;
        return Own::Ego(EgoFields {
            stamp_ns: msg.i64(n(e, "stamp_ns")),
            vehicle_id: if vehicle {
                msg.string(n(e, "vehicle_id"))
            } else {
                None
            },
            speed: msg.f64(n(e, "speed")),
            accel: msg.f64(n(e, "accel")),
            lane_id: msg.i64(n(e, "lane_id")),
            length: msg.f64(n(e, "length")),
        });
    }
    let (l, ob) = (&fm.object_list, &fm.object);
    objects.clear();
    for o in msg.list(n(l, "objects")).unwrap_or_default() {
        objects.push(ObjectFields {
            track_id: o.i64(n(ob, "track_id")),
            lane_id: o.i64(n(ob, "lane_id")),
            in_ego_lane: o.bool(n(ob, "in_ego_lane")),
            gap: o.f64(n(ob, "gap")),
            speed: o.f64(n(ob, "speed")),
            accel: o.f64(n(ob, "accel")),
            length: o.f64(n(ob, "length")),
        });
    }
    Own::List {
        stamp_ns: msg.i64(n(l, "stamp_ns")),
        objects,
    }
}

/// The message descriptor of a protobuf channel (`None`: a JSON channel), or why its messages
/// cannot be read.
fn descriptor_for(m: &MessageRef) -> std::result::Result<Option<MessageDescriptor>, String> {
    match m.channel.message_encoding.as_str() {
        "json" => Ok(None),
        "protobuf" => match m.schema {
            Some(s) if s.encoding == "protobuf" => {
                let bad = |e: String| {
                    format!("schema `{}` is not a valid FileDescriptorSet: {e}", s.name)
                };
                // prost-reflect panics on some corrupt sets (found by the `mcap` fuzz target).
                let pool = crate::error::panic::catch_quietly(|| {
                    DescriptorPool::decode(s.data.as_slice()).map_err(|e| e.to_string())
                })
                .map_err(|why| bad(format!("the descriptor decoder failed: {why}")))?
                .map_err(bad)?;
                pool.get_message_by_name(&s.name).map(Some).ok_or_else(|| {
                    format!("schema `{}` is not in its own FileDescriptorSet", s.name)
                })
            }
            _ => Err("protobuf channel without a protobuf schema".into()),
        },
        other => Err(format!("message encoding `{other}` is not read")),
    }
}

#[cfg(test)]
mod tests {
    //! The projection against prost-reflect's whole decoding, on a schema of every scalar kind,
    //! nested paths, a group, proto2 defaults and a packed field nobody reads, over random
    //! messages: well-formed ones with repeated, unknown and merged fields, and damaged ones.
    use super::*;
    use prost::Message as _;
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet,
    };
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// A field of the generator: number, wire type, and the contents of a message field.
    type Known<'a> = (u32, u8, &'a dyn Fn(&mut StdRng) -> Vec<u8>);

    fn field(
        name: &str,
        number: i32,
        ty: Type,
        label: Label,
        tn: Option<&str>,
    ) -> FieldDescriptorProto {
        FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(label as i32),
            r#type: Some(ty as i32),
            type_name: tn.map(str::to_string),
            ..Default::default()
        }
    }

    /// Fields of `t.Ego` and `t.List` by number, with their types, for the generator.
    fn pool() -> DescriptorPool {
        let o = Label::Optional;
        let r = Label::Repeated;
        let msg = |name: &str, fields: Vec<FieldDescriptorProto>| DescriptorProto {
            name: Some(name.into()),
            field: fields,
            ..Default::default()
        };
        let mut vid = field("vid", 3, Type::String, o, None);
        vid.default_value = Some("car".into());
        let mut len = field("len", 5, Type::Fixed32, o, None);
        len.default_value = Some("4".into());
        let mut packed = field("junk", 9, Type::Int32, r, None);
        packed.options = Some(prost_types::FieldOptions {
            packed: Some(true),
            ..Default::default()
        });
        let file = FileDescriptorProto {
            name: Some("t.proto".into()),
            package: Some("t".into()),
            syntax: Some("proto2".into()),
            message_type: vec![
                msg(
                    "Kin",
                    vec![
                        field("v", 1, Type::Float, o, None),
                        field("a", 2, Type::Double, o, None),
                        field("lane", 3, Type::Enum, o, Some(".t.Lane")),
                    ],
                ),
                msg("G", vec![field("x", 1, Type::Sfixed64, o, None)]),
                msg(
                    "Ego",
                    vec![
                        field("stamp", 7, Type::Sint64, o, None),
                        vid,
                        field("kin", 4, Type::Message, o, Some(".t.Kin")),
                        len,
                        field("grp", 10, Type::Group, o, Some(".t.G")),
                        packed,
                    ],
                ),
                msg(
                    "Obj",
                    vec![
                        field("id", 1, Type::Int32, o, None),
                        field("g", 2, Type::Double, o, None),
                        field("sp", 3, Type::Float, o, None),
                        field("ac", 4, Type::Sint32, o, None),
                        field("ln", 5, Type::Uint64, o, None),
                        field("inl", 6, Type::Bool, o, None),
                        field("le", 7, Type::Fixed64, o, None),
                    ],
                ),
                msg(
                    "Wrap",
                    vec![field("objs", 2, Type::Message, r, Some(".t.Obj"))],
                ),
                msg(
                    "List",
                    vec![
                        field("stamp", 1, Type::Uint32, o, None),
                        field("w", 3, Type::Message, o, Some(".t.Wrap")),
                    ],
                ),
            ],
            enum_type: vec![prost_types::EnumDescriptorProto {
                name: Some("Lane".into()),
                value: vec![
                    prost_types::EnumValueDescriptorProto {
                        name: Some("L2".into()),
                        number: Some(2),
                        ..Default::default()
                    },
                    prost_types::EnumValueDescriptorProto {
                        name: Some("L5".into()),
                        number: Some(5),
                        ..Default::default()
                    },
                ],
                ..Default::default()
            }],
            ..Default::default()
        };
        // Oneofs: `len` with `alt`, `kin` with `other` (Ego); `g` with `g2` (Obj). A later
        // member clears an earlier one.
        let mut file = file;
        for m in &mut file.message_type {
            let pairs: &[(&str, i32, Type, Option<&str>, &str)] = match m.name() {
                "Ego" => &[
                    ("alt", 11, Type::Double, None, "len"),
                    ("other", 12, Type::Message, Some(".t.Kin"), "kin"),
                ],
                "Obj" => &[("g2", 8, Type::Double, None, "g")],
                _ => &[],
            };
            for (name, number, ty, tn, partner) in pairs {
                let index = m.oneof_decl.len() as i32;
                m.oneof_decl.push(prost_types::OneofDescriptorProto {
                    name: Some(format!("one_{name}")),
                    ..Default::default()
                });
                let mut f = field(name, *number, *ty, o, *tn);
                f.oneof_index = Some(index);
                m.field.push(f);
                for f in &mut m.field {
                    if f.name() == *partner {
                        f.oneof_index = Some(index);
                    }
                }
            }
        }
        let set = FileDescriptorSet { file: vec![file] };
        DescriptorPool::decode(set.encode_to_vec().as_slice()).unwrap()
    }

    fn mapping() -> FieldMap {
        let m = |kv: &[(&str, &str)]| {
            kv.iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        };
        FieldMap {
            ego: m(&[
                ("stamp_ns", "stamp"),
                ("vehicle_id", "vid"),
                ("speed", "kin.v"),
                ("accel", "grp.x"),
                ("lane_id", "kin.lane"),
                ("length", "len"),
            ]),
            object_list: m(&[("stamp_ns", "stamp"), ("objects", "w.objs")]),
            object: m(&[
                ("track_id", "id"),
                ("gap", "g"),
                ("speed", "sp"),
                ("accel", "ac"),
                ("lane_id", "ln"),
                ("in_ego_lane", "inl"),
                ("length", "le"),
            ]),
            ..Default::default()
        }
    }

    fn varint(out: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            out.push(v as u8 | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    /// A random value of wire type `w` for field `n` (a group's contents from `group`).
    fn value(
        rng: &mut StdRng,
        out: &mut Vec<u8>,
        n: u32,
        w: u8,
        group: &dyn Fn(&mut StdRng) -> Vec<u8>,
    ) {
        varint(out, ((n as u64) << 3) | w as u64);
        match w {
            0 => varint(
                out,
                if rng.random_bool(0.5) {
                    rng.random::<u64>()
                } else {
                    rng.random_range(0..300)
                },
            ),
            1 => out.extend_from_slice(&if rng.random_bool(0.8) {
                rng.random_range(-50.0..50.0f64).to_le_bytes()
            } else {
                rng.random::<u64>().to_le_bytes()
            }),
            5 => out.extend_from_slice(&if rng.random_bool(0.8) {
                rng.random_range(-50.0..50.0f32).to_le_bytes()
            } else {
                rng.random::<u32>().to_le_bytes()
            }),
            2 => {
                let body = group(rng);
                varint(out, body.len() as u64);
                out.extend_from_slice(&body);
            }
            3 => {
                out.extend_from_slice(&group(rng));
                varint(out, ((n as u64) << 3) | 4);
            }
            _ => unreachable!(),
        }
    }

    /// A random message with fields `known` (number, wire type, contents of messages), unknown
    /// fields, repeats; sometimes a wrong wire type.
    fn message(rng: &mut StdRng, known: &[Known<'_>]) -> Vec<u8> {
        let mut out = Vec::new();
        let text = |rng: &mut StdRng| -> Vec<u8> {
            let n = rng.random_range(0..6);
            (0..n).map(|_| rng.random_range(b'a'..=b'z')).collect()
        };
        for _ in 0..rng.random_range(0..12) {
            if rng.random_bool(0.8) {
                let (n, w, inner) = known[rng.random_range(0..known.len())];
                let w = if rng.random_bool(0.03) {
                    [0, 1, 2, 5][rng.random_range(0..4)]
                } else {
                    w
                };
                value(rng, &mut out, n, w, inner);
            } else {
                let w = [0, 1, 2, 5, 3][rng.random_range(0..5)];
                let n = rng.random_range(11..40);
                if w == 3 {
                    // An unknown group holds fields.
                    let inner = |rng: &mut StdRng| {
                        let f: [Known<'_>; 1] = [(1, 0, &|_| vec![])];
                        message(rng, &f)
                    };
                    value(rng, &mut out, n, w, &inner);
                } else {
                    value(rng, &mut out, n, w, &text);
                }
            }
        }
        out
    }

    fn damage(rng: &mut StdRng, mut m: Vec<u8>) -> Vec<u8> {
        match rng.random_range(0..10) {
            0 if !m.is_empty() => {
                m.truncate(rng.random_range(0..m.len()));
            }
            1 if !m.is_empty() => {
                let i = rng.random_range(0..m.len());
                m[i] = rng.random();
            }
            _ => {}
        }
        m
    }

    fn check(desc: &MessageDescriptor, ego: bool, msgs: &[Vec<u8>]) -> usize {
        let fm = mapping();
        let mut proj = OwnReader::of(Ok(Some(desc.clone())), ego, &fm, false);
        let mut whole = OwnReader::of(Ok(Some(desc.clone())), ego, &fm, true);
        let mut compared = 0;
        for m in msgs {
            if let Ok(want) = whole.read(m, true) {
                compared += 1;
                let want = format!("Ok({want:?})");
                let got = format!("{:?}", proj.read(m, true));
                assert_eq!(got, want, "message {m:?}");
            }
        }
        compared
    }

    /// 4000 random messages of `fields` (some damaged) read both ways; at least 1200 of them
    /// must decode whole, so that the comparison covers enough of them.
    fn compare(rng: &mut StdRng, desc: &MessageDescriptor, ego: bool, fields: &[Known<'_>]) {
        let msgs: Vec<Vec<u8>> = (0..4000)
            .map(|_| {
                let m = message(rng, fields);
                damage(rng, m)
            })
            .collect();
        let n = check(desc, ego, &msgs);
        assert!(
            n > 1200,
            "only {n} of 4000 messages of {} decoded whole",
            desc.full_name()
        );
    }

    #[test]
    fn projection_reads_what_the_whole_message_reads() {
        let pool = pool();
        let ego = pool.get_message_by_name("t.Ego").unwrap();
        let list = pool.get_message_by_name("t.List").unwrap();
        let mut rng = StdRng::seed_from_u64(7);
        let kin = |rng: &mut StdRng| {
            let f: [Known<'_>; 3] = [
                (1, 5, &|_| vec![]),
                (2, 1, &|_| vec![]),
                (3, 0, &|_| vec![]),
            ];
            message(rng, &f)
        };
        let grp = |rng: &mut StdRng| {
            let f: [Known<'_>; 1] = [(1, 1, &|_| vec![])];
            message(rng, &f)
        };
        let vid = |rng: &mut StdRng| -> Vec<u8> {
            let n = rng.random_range(0..6);
            (0..n).map(|_| rng.random_range(b'a'..=b'z')).collect()
        };
        let packed = |rng: &mut StdRng| {
            let mut v = Vec::new();
            for _ in 0..rng.random_range(0..5) {
                varint(&mut v, rng.random_range(0..1000));
            }
            v
        };
        let ego_fields: [Known<'_>; 8] = [
            (7, 0, &|_| vec![]),
            (3, 2, &vid),
            (4, 2, &kin),
            (5, 5, &|_| vec![]),
            (10, 3, &grp),
            (9, 2, &packed),
            (11, 1, &|_| vec![]),
            (12, 2, &kin),
        ];
        compare(&mut rng, &ego, true, &ego_fields);

        let obj = |rng: &mut StdRng| {
            let f: [Known<'_>; 8] = [
                (1, 0, &|_| vec![]),
                (2, 1, &|_| vec![]),
                (3, 5, &|_| vec![]),
                (4, 0, &|_| vec![]),
                (5, 0, &|_| vec![]),
                (6, 0, &|_| vec![]),
                (7, 1, &|_| vec![]),
                (8, 1, &|_| vec![]),
            ];
            message(rng, &f)
        };
        let wrap = |rng: &mut StdRng| {
            let f: [Known<'_>; 1] = [(2, 2, &obj)];
            message(rng, &f)
        };
        let list_fields: [Known<'_>; 2] = [(1, 0, &|_| vec![]), (3, 2, &wrap)];
        compare(&mut rng, &list, false, &list_fields);
    }

    /// Paths that are not in the schema or do not end at a singular scalar read as absent, as
    /// they do from the whole message; a proto2 default is the schema's.
    #[test]
    fn absent_paths_and_defaults() {
        let pool = pool();
        let ego = pool.get_message_by_name("t.Ego").unwrap();
        let mut fm = mapping();
        fm.ego.insert("speed".into(), "kin".into()); // a message, not a scalar
        fm.ego.insert("accel".into(), "junk".into()); // a repeated scalar
        fm.ego.insert("lane_id".into(), "nope.x".into()); // not in the schema
        let mut proj = OwnReader::of(Ok(Some(ego.clone())), true, &fm, false);
        let mut whole = OwnReader::of(Ok(Some(ego)), true, &fm, true);
        let got = format!("{:?}", proj.read(&[], true).unwrap());
        assert_eq!(got, format!("{:?}", whole.read(&[], true).unwrap()));
        let Own::Ego(e) = proj.read(&[], true).unwrap() else {
            panic!()
        };
        assert_eq!((e.speed, e.accel, e.lane_id), (None, None, None));
        assert_eq!(
            (e.vehicle_id.as_deref(), e.length),
            (Some("car"), Some(4.0))
        );
    }
}
