//! Benchmark: reading and decoding a large fleet log (MCAP, protobuf).
//!
//! `cargo run --release --example bench_fleet [-- MEGABYTES]` (default 1100) writes a synthetic
//! drive of the given size (ego state and 8 tracked objects at 25 Hz, protobuf, uncompressed
//! 1 MiB chunks, as a recorder without compression writes it) to a temporary file, then, each in
//! a fresh process so that peak memory (VmHWM) belongs to that phase alone:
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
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
    let dir = std::env::temp_dir().join(format!("cf-scan-bench-fleet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let me = std::env::current_exe().unwrap();
    for size in [mb / 4, mb] {
        let path = dir.join(format!("drive-{size}.mcap"));
        let (msgs, s) = write_log(&path, size);
        println!(
            "wrote {} ({:.0} MB, {msgs} messages, {:.1} h of driving) in {s:.1} s",
            path.display(),
            std::fs::metadata(&path).unwrap().len() as f64 / 1e6,
            msgs as f64 / 2.0 / 25.0 / 3600.0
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
    let _ = std::fs::remove_dir_all(&dir);
}
