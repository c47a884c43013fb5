//! Writing fleet logs (MCAP): `cf-scan convert --to mcap` turns each highD vehicle into the log
//! of its own drive — ego state from its track, tracked objects from its neighbours — chunked
//! and compressed as a recorder writes them.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use prost::Message as _;
use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};

use super::{EGO_JSON_SCHEMA, OBJECTS_JSON_SCHEMA, file_descriptor_set};
use crate::ingest::highd::extract::{direction_median, flipped};
use crate::ingest::highd::{Recording, Tracks};
use crate::io::AtomicFile;
use crate::{Error, Result};

/// An MCAP writer that is never dropped unfinished. mcap 0.25's `Writer` finishes itself when
/// dropped and panics there ("self.writer should never be None") after a write failed, e.g. on
/// a full disk; so a writer that did not finish is forgotten instead (its file handle stays
/// open until the process ends; the [`AtomicFile`] beside it removes the file by name).
pub(crate) struct McapWriter(Option<mcap::Writer<BufWriter<std::fs::File>>>);

impl McapWriter {
    pub(crate) fn new(w: mcap::Writer<BufWriter<std::fs::File>>) -> McapWriter {
        McapWriter(Some(w))
    }

    /// Finishes the file (summary, footer) and closes it.
    pub(crate) fn finish(mut self) -> std::result::Result<(), mcap::McapError> {
        let mut w = self.0.take().expect("a writer until finished");
        let r = w.finish();
        if r.is_ok() {
            drop(w);
        } else {
            std::mem::forget(w);
        }
        r.map(|_| ())
    }
}

impl std::ops::Deref for McapWriter {
    type Target = mcap::Writer<BufWriter<std::fs::File>>;
    fn deref(&self) -> &Self::Target {
        self.0.as_ref().expect("a writer until finished")
    }
}

impl std::ops::DerefMut for McapWriter {
    fn deref_mut(&mut self) -> &mut Self::Target {
        self.0.as_mut().expect("a writer until finished")
    }
}

impl Drop for McapWriter {
    fn drop(&mut self) {
        if let Some(w) = self.0.take() {
            std::mem::forget(w);
        }
    }
}

/// An error's message with those of its sources (mcap's I/O errors say "I/O error from
/// writing" and keep the reason, e.g. a full disk, in the source).
pub(crate) fn with_sources(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        msg.push_str(&format!(": {s}"));
        src = s.source();
    }
    msg
}

/// Message encoding of the written logs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Protobuf,
    Json,
}

/// How the logs are written.
#[derive(Debug, Clone, Copy)]
pub struct LogLayout {
    pub encoding: Encoding,
    /// `None`: uncompressed chunks.
    pub compression: Option<mcap::Compression>,
    /// Chunked files (false: records written directly into the data section).
    pub chunked: bool,
    /// Uncompressed bytes per chunk.
    pub chunk_size: u64,
}

impl Default for LogLayout {
    fn default() -> Self {
        LogLayout {
            encoding: Encoding::Protobuf,
            compression: Some(mcap::Compression::Zstd),
            chunked: true,
            chunk_size: 256 * 1024,
        }
    }
}

struct Protos {
    ego: MessageDescriptor,
    list: MessageDescriptor,
    obj: MessageDescriptor,
}

fn protos() -> Protos {
    let pool = DescriptorPool::decode(file_descriptor_set().as_slice())
        .expect("the built-in descriptor set is valid");
    let get = |n: &str| {
        pool.get_message_by_name(&format!("cf_scan.fleet.{n}"))
            .expect("message in the built-in set")
    };
    Protos {
        ego: get("EgoState"),
        list: get("ObjectList"),
        obj: get("TrackedObject"),
    }
}

/// One tracked object as written.
struct Obj {
    track: i64,
    class: String,
    lane: i64,
    in_lane: bool,
    gap: f64,
    v: f64,
    a: f64,
    len: f64,
}

/// Writes one MCAP per vehicle of `rec` into `dir`; returns the files written.
pub fn convert_recording(rec: &Recording, dir: &Path, layout: LogLayout) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let t = &rec.tracks;
    let protos = protos();
    let fds = file_descriptor_set();
    let ns_per_frame = 1e9 / rec.meta.frame_rate;
    let class: BTreeMap<i64, String> = rec
        .tracks_meta
        .iter()
        .map(|m| (m.id, m.class.to_ascii_lowercase()))
        .collect();
    let signs: BTreeMap<i64, i32> = t
        .vehicle_ids()
        .into_iter()
        .map(|id| (id, t.rows(id).map_or(0, |r| direction_median(t, r))))
        .collect();
    let mut written = Vec::new();
    for id in t.vehicle_ids() {
        let rows = t.rows(id).expect("listed vehicle");
        let sign = signs[&id];
        let name = format!("highd-{}-{id}", rec.files.number);
        let path = dir.join(format!("{name}.mcap"));
        let (file, handle) = AtomicFile::create(&path)?;
        let e = |e: mcap::McapError| Error::output(&path, with_sources(&e));
        let mut opts = mcap::WriteOptions::new()
            .compression(layout.compression)
            .use_chunks(layout.chunked)
            .profile("cf-scan-fleet")
            .library(format!("cf-scan {}", env!("CARGO_PKG_VERSION")));
        if layout.chunked {
            opts = opts.chunk_size(Some(layout.chunk_size));
        }
        let mut w = McapWriter::new(opts.create(BufWriter::new(handle)).map_err(e)?);
        let (ego_ch, obj_ch) = add_channels(&mut w, layout.encoding, &fds).map_err(e)?;
        let enc = layout.encoding;
        let mut seq = 0u32;
        for i in rows {
            let frame = t.frame[i];
            let stamp = (frame as f64 * ns_per_frame).round() as i64;
            let (x, v, a) = flipped(t, i, sign);
            let len = t.width[i];
            let objs = objects_around(t, i, (x, len), &signs, &class);
            let ego = EgoFields {
                stamp,
                name: &name,
                v,
                a,
                lane: t.lane_id[i],
                len,
            };
            let (ego_data, obj_data) = encode(enc, &protos, &ego, &objs);
            for (ch, data) in [(ego_ch, ego_data), (obj_ch, obj_data)] {
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ch,
                        sequence: seq,
                        log_time: stamp as u64,
                        publish_time: stamp as u64,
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

/// Adds the two schemas and channels of `encoding`; returns the ego and object channel ids.
pub(crate) fn add_channels(
    w: &mut mcap::Writer<BufWriter<std::fs::File>>,
    encoding: Encoding,
    fds: &[u8],
) -> std::result::Result<(u16, u16), mcap::McapError> {
    let (_, ego_ch, obj_ch) = match encoding {
        Encoding::Protobuf => {
            let s1 = w.add_schema("cf_scan.fleet.EgoState", "protobuf", fds)?;
            let s2 = w.add_schema("cf_scan.fleet.ObjectList", "protobuf", fds)?;
            let c1 = w.add_channel(s1, "/ego/state", "protobuf", &BTreeMap::new())?;
            let c2 = w.add_channel(s2, "/perception/objects", "protobuf", &BTreeMap::new())?;
            (Encoding::Protobuf, c1, c2)
        }
        Encoding::Json => {
            let s1 = w.add_schema(
                "cf_scan.fleet.EgoState",
                "jsonschema",
                EGO_JSON_SCHEMA.as_bytes(),
            )?;
            let s2 = w.add_schema(
                "cf_scan.fleet.ObjectList",
                "jsonschema",
                OBJECTS_JSON_SCHEMA.as_bytes(),
            )?;
            let c1 = w.add_channel(s1, "/ego/state", "json", &BTreeMap::new())?;
            let c2 = w.add_channel(s2, "/perception/objects", "json", &BTreeMap::new())?;
            (Encoding::Json, c1, c2)
        }
    };
    Ok((ego_ch, obj_ch))
}

/// The vehicles ahead and behind row `i` (its flipped x and its length), as objects with net
/// gaps: positive ahead, negative behind.
fn objects_around(
    t: &Tracks,
    i: usize,
    (x, len): (f64, f64),
    signs: &BTreeMap<i64, i32>,
    class: &BTreeMap<i64, String>,
) -> Vec<Obj> {
    let frame = t.frame[i];
    let mut objs = Vec::new();
    for (other, ahead) in [(t.preceding_id[i], true), (t.following_id[i], false)] {
        if other <= 0 {
            continue;
        }
        let Some(j) = t.row_at(other, frame) else {
            continue;
        };
        let (xo, vo, ao) = flipped(t, j, signs.get(&other).copied().unwrap_or(0));
        // Net gaps: positive ahead, negative behind.
        let gap = if ahead {
            xo - x - len
        } else {
            -(x - xo - t.width[j])
        };
        objs.push(Obj {
            track: other,
            class: class.get(&other).cloned().unwrap_or_default(),
            lane: t.lane_id[j],
            in_lane: ahead,
            gap,
            v: vo,
            a: ao,
            len: t.width[j],
        });
    }
    objs
}

/// The ego state of one message.
struct EgoFields<'a> {
    stamp: i64,
    name: &'a str,
    v: f64,
    a: f64,
    lane: i64,
    len: f64,
}

/// The ego-state and object-list messages of one frame, encoded.
fn encode(enc: Encoding, protos: &Protos, ego: &EgoFields, objs: &[Obj]) -> (Vec<u8>, Vec<u8>) {
    let EgoFields {
        stamp,
        name,
        v,
        a,
        lane,
        len,
    } = *ego;
    match enc {
        Encoding::Protobuf => {
            let mut m = DynamicMessage::new(protos.ego.clone());
            m.set_field_by_name("stamp_ns", Value::I64(stamp));
            m.set_field_by_name("vehicle_id", Value::String(name.to_string()));
            m.set_field_by_name("speed", Value::F64(v));
            m.set_field_by_name("accel", Value::F64(a));
            m.set_field_by_name("lane_id", Value::I64(lane));
            m.set_field_by_name("length", Value::F64(len));
            let mut l = DynamicMessage::new(protos.list.clone());
            l.set_field_by_name("stamp_ns", Value::I64(stamp));
            let list: Vec<Value> = objs
                .iter()
                .map(|o| {
                    let mut m = DynamicMessage::new(protos.obj.clone());
                    m.set_field_by_name("track_id", Value::I64(o.track));
                    m.set_field_by_name("class", Value::String(o.class.clone()));
                    m.set_field_by_name("lane_id", Value::I64(o.lane));
                    m.set_field_by_name("in_ego_lane", Value::Bool(o.in_lane));
                    m.set_field_by_name("gap", Value::F64(o.gap));
                    m.set_field_by_name("speed", Value::F64(o.v));
                    m.set_field_by_name("accel", Value::F64(o.a));
                    m.set_field_by_name("length", Value::F64(o.len));
                    Value::Message(m)
                })
                .collect();
            l.set_field_by_name("objects", Value::List(list));
            (m.encode_to_vec(), l.encode_to_vec())
        }
        Encoding::Json => {
            let ego = serde_json::json!({
                "stamp_ns": stamp, "vehicle_id": name, "speed": v, "accel": a,
                "lane_id": lane, "length": len,
            });
            let list = serde_json::json!({
                "stamp_ns": stamp,
                "objects": objs.iter().map(|o| serde_json::json!({
                    "track_id": o.track, "class": o.class, "lane_id": o.lane,
                    "in_ego_lane": o.in_lane, "gap": o.gap, "speed": o.v,
                    "accel": o.a, "length": o.len,
                })).collect::<Vec<_>>(),
            });
            (
                serde_json::to_vec(&ego).expect("JSON"),
                serde_json::to_vec(&list).expect("JSON"),
            )
        }
    }
}
