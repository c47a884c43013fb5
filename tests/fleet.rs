//! Fleet logs (MCAP): highD → MCAP → pairs round trip, and logs as they come from the field
//! (truncated at every record boundary and at random offsets, flipped bytes, wrong magic, empty
//! files, schemas that do not decode, missing fields).

mod common;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use cf_scan::ingest::fleet::writer::{Encoding, LogLayout, convert_recording};
use cf_scan::ingest::fleet::{FleetOptions, read_fleet};
use cf_scan::ingest::highd::{Recording, RecordingFiles};
use cf_scan::ingest::mcap_file::read_mcap;
use cf_scan::pairs::{ExtractOptions, Pair};
use common::{cf_scan, synth_dir};

fn recording(data: &Path) -> Recording {
    let tracks = std::fs::read_dir(data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_tracks.csv"))
        .unwrap();
    Recording::read(&RecordingFiles::from_tracks(&tracks).unwrap()).unwrap()
}

/// (follower, leader, first frame in ms) -> pair
fn by_key(pairs: Vec<Pair>, ms_per_frame: i64) -> HashMap<(i64, i64, i64), Pair> {
    pairs
        .into_iter()
        .map(|p| {
            (
                (
                    p.follower_id.unwrap(),
                    p.leader_id.unwrap(),
                    p.samples.frame[0] * ms_per_frame,
                ),
                p,
            )
        })
        .collect()
}

fn fleet_pairs(dir: &Path) -> Vec<Pair> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .iter()
        .flat_map(|f| {
            read_fleet(f, &FleetOptions::default(), &ExtractOptions::default())
                .unwrap()
                .pairs
        })
        .collect()
}

#[test]
fn highd_round_trip_through_mcap_gives_the_same_pairs_and_scores() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 1.5, 11);
    let rec = recording(&data);
    let (highd, _) =
        cf_scan::ingest::highd::extract::extract(&rec, &ExtractOptions::default()).unwrap();
    assert!(highd.len() > 10);
    let layouts = [
        LogLayout::default(),
        LogLayout {
            encoding: Encoding::Json,
            compression: Some(mcap::Compression::Lz4),
            chunked: true,
            chunk_size: 4096,
        },
        LogLayout {
            encoding: Encoding::Protobuf,
            compression: None,
            chunked: false,
            chunk_size: 0,
        },
    ];
    for (li, layout) in layouts.iter().enumerate() {
        let dir = tmp.path().join(format!("logs{li}"));
        let files = convert_recording(&rec, &dir, *layout).unwrap();
        assert_eq!(files.len(), rec.tracks_meta.len(), "one log per vehicle");
        let fleet = by_key(fleet_pairs(&dir), 1);
        let mut matched = 0;
        for p in &highd {
            // highD frames are 25 Hz (40 ms); fleet frames are ms on the log clock.
            let key = (
                p.follower_id.unwrap(),
                p.leader_id.unwrap(),
                p.samples.frame[0] * 40,
            );
            let q = fleet
                .get(&key)
                .unwrap_or_else(|| panic!("layout {li}: {} has no fleet pair", p.pair_id));
            let (a, b) = (&p.samples, &q.samples);
            assert_eq!(a.len(), b.len(), "{}", p.pair_id);
            for i in 0..a.len() {
                assert_eq!(a.frame[i] * 40, b.frame[i]);
                assert!((a.t_s[i] - b.t_s[i]).abs() < 1e-9);
                for (x, y) in [
                    (a.v_foll[i], b.v_foll[i]),
                    (a.a_foll[i], b.a_foll[i]),
                    (a.v_lead[i], b.v_lead[i]),
                    (a.dv[i], b.dv[i]),
                    (a.gap[i], b.gap[i]),
                ] {
                    assert!((x - y).abs() <= 1e-9 * x.abs().max(1.0), "{x} vs {y}");
                }
            }
            assert_eq!(p.len_lead, q.len_lead);
            matched += 1;
        }
        assert_eq!(matched, highd.len());
    }

    // The same model scores both inputs identically: scan the CSVs and the logs.
    let model = tmp.path().join("model.json");
    common::fit_small_model(&data, &model, 2);
    let mut scores: Vec<HashMap<(String, i64), (f64, f64)>> = Vec::new();
    for (name, input) in [("a", data.clone()), ("b", tmp.path().join("logs0"))] {
        let out = tmp.path().join(format!("scores-{name}.parquet"));
        let o = cf_scan(&[
            "score",
            input.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let m: HashMap<(String, i64), (f64, f64)> = common::read_scores(&out)
            .into_iter()
            .map(|(id, f, js, w2)| ((id, f), (js, w2)))
            .collect();
        scores.push(m);
    }
    // Map highD pair ids to fleet pair ids through the pairs themselves.
    let fleet = by_key(fleet_pairs(&tmp.path().join("logs0")), 1);
    let mut compared = 0;
    for p in &highd {
        let q = &fleet[&(
            p.follower_id.unwrap(),
            p.leader_id.unwrap(),
            p.samples.frame[0] * 40,
        )];
        for &f in &p.samples.frame {
            if let Some(a) = scores[0].get(&(p.pair_id.clone(), f)) {
                let b = scores[1][&(q.pair_id.clone(), f * 40)];
                assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
                compared += 1;
            }
        }
    }
    assert_eq!(compared, scores[0].len());
}

/// Byte offsets where records start (after the magic), from the outer framing.
fn record_starts(bytes: &[u8]) -> Vec<usize> {
    let mut v = Vec::new();
    let mut o = 8;
    while o + 9 <= bytes.len() {
        v.push(o);
        let len = u64::from_le_bytes(bytes[o + 1..o + 9].try_into().unwrap()) as usize;
        o += 9 + len;
    }
    v.push(o);
    v
}

#[test]
fn truncated_logs_yield_every_message_before_the_cut() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 3);
    let rec = recording(&data);
    let dir = tmp.path().join("logs");
    let layout = LogLayout {
        encoding: Encoding::Protobuf,
        compression: None,
        chunked: false,
        chunk_size: 0,
    };
    let files = convert_recording(&rec, &dir, layout).unwrap();
    // The longest log, unchunked: every message is its own record.
    let file = files
        .iter()
        .max_by_key(|f| std::fs::metadata(f).unwrap().len())
        .unwrap();
    let bytes = std::fs::read(file).unwrap();
    let full = read_mcap(file, false, &mut |_| Ok(())).unwrap();
    assert!(!full.truncated && full.warnings.is_empty());
    let starts = record_starts(&bytes);
    // Message records (opcode 0x05) before each boundary.
    let mut msgs_before = vec![0u64];
    for w in starts.windows(2) {
        let m = msgs_before.last().unwrap() + u64::from(bytes[w[0]] == 0x05);
        msgs_before.push(m);
    }
    let cut = tmp.path().join("cut.mcap");
    let check = |n: usize, expect: Option<u64>| {
        std::fs::write(&cut, &bytes[..n]).unwrap();
        match read_mcap(&cut, false, &mut |_| Ok(())) {
            Ok(info) => {
                if let Some(e) = expect {
                    assert_eq!(info.message_count, e, "cut at {n}");
                }
                assert!(info.message_count <= full.message_count);
                if n < bytes.len() {
                    assert!(info.truncated, "cut at {n} not reported");
                    assert!(info.warnings.iter().any(|w| w.contains("truncated")));
                }
            }
            Err(e) => {
                // Only a cut inside the magic is not an MCAP file at all.
                assert!(n < 8, "cut at {n}: {e}");
                assert!(e.to_string().contains("cut.mcap"));
            }
        }
    };
    for (k, &s) in starts.iter().enumerate() {
        check(s, Some(msgs_before[k]));
    }
    let mut x = 12345u64;
    for _ in 0..300 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        check((x >> 33) as usize % bytes.len(), None);
    }
    for n in 0..8 {
        check(n, None);
    }
    // The pairs of a cut log are a prefix-consistent subset: reading never fails.
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let r = read_fleet(&cut, &FleetOptions::default(), &ExtractOptions::default()).unwrap();
    assert!(r.summary.notes.iter().any(|n| n.contains("truncated")));
}

#[test]
fn bad_chunks_and_bad_files_get_clear_messages() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 4);
    let rec = recording(&data);
    let dir = tmp.path().join("logs");
    let layout = LogLayout {
        encoding: Encoding::Protobuf,
        compression: None,
        chunked: true,
        chunk_size: 2048,
    };
    let files = convert_recording(&rec, &dir, layout).unwrap();
    let file = files
        .iter()
        .max_by_key(|f| std::fs::metadata(f).unwrap().len())
        .unwrap();
    let full = read_mcap(file, false, &mut |_| Ok(())).unwrap();
    assert!(full.chunks >= 3, "{} chunks", full.chunks);
    // Flip a byte inside the second chunk's records (uncompressed: the CRC catches it).
    let mut bytes = std::fs::read(file).unwrap();
    let chunks: Vec<usize> = record_starts(&bytes)
        .into_iter()
        .filter(|&o| o < bytes.len() && bytes[o] == 0x06)
        .collect();
    let at = chunks[1] + 9 + 60;
    bytes[at] ^= 0x5A;
    let bad = tmp.path().join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let info = read_mcap(&bad, false, &mut |_| Ok(())).unwrap();
    assert!(info.message_count < full.message_count && info.message_count > 0);
    assert!(
        info.warnings
            .iter()
            .any(|w| w.contains(&format!("chunk at byte {}", chunks[1])) && w.contains("skipped")),
        "{:?}",
        info.warnings
    );
    let strict = read_mcap(&bad, true, &mut |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(
        strict.contains("flipped.mcap") && strict.contains("chunk at byte"),
        "{strict}"
    );

    // Not MCAP, empty, wrong magic.
    let cases: [(&str, &[u8], &str); 3] = [
        ("empty.mcap", b"", "empty file"),
        ("text.mcap", b"this is not a log at all", "not an MCAP file"),
        (
            "magic.mcap",
            b"\x89MCAP1\r\n\x01\x00\x00",
            "not an MCAP file",
        ),
    ];
    for (name, content, want) in cases {
        let p = tmp.path().join(name);
        std::fs::write(&p, content).unwrap();
        let e = read_mcap(&p, false, &mut |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains(name) && e.contains(want), "{e}");
    }

    // A protobuf schema that does not decode, and JSON messages without required fields.
    let write = |name: &str, schema: (&str, &[u8]), enc: &str, ego: &[u8]| -> PathBuf {
        let p = tmp.path().join(name);
        let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let s = w
            .add_schema("cf_scan.fleet.EgoState", schema.0, schema.1)
            .unwrap();
        let c1 = w
            .add_channel(s, "/ego/state", enc, &BTreeMap::new())
            .unwrap();
        let c2 = w
            .add_channel(0, "/perception/objects", "json", &BTreeMap::new())
            .unwrap();
        for k in 0..10u64 {
            let h = |ch| mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: k * 100_000_000,
                publish_time: k * 100_000_000,
            };
            w.write_to_known_channel(&h(c1), ego).unwrap();
            w.write_to_known_channel(&h(c2), br#"{"objects": []}"#)
                .unwrap();
        }
        w.finish().unwrap();
        p
    };
    let p = write(
        "garbage-schema.mcap",
        ("protobuf", b"\xff\xff\xff garbage"),
        "protobuf",
        b"\x19\x00\x00\x00\x00\x00\x00\x24\x40",
    );
    let e = read_fleet(&p, &FleetOptions::default(), &ExtractOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("garbage-schema.mcap") && e.contains("FileDescriptorSet"),
        "{e}"
    );
    let p = write(
        "missing-fields.mcap",
        ("jsonschema", b"{}"),
        "json",
        br#"{"stamp_ns": 5, "lane_id": 2}"#,
    );
    let e = read_fleet(&p, &FleetOptions::default(), &ExtractOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing-fields.mcap") && e.contains("`speed`"),
        "{e}"
    );

    // A scan over good and bad logs goes on with the good ones and says which failed.
    let mut args: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    args.push(tmp.path().join("text.mcap").display().to_string());
    let out = tmp.path().join("scan");
    args.extend(
        [
            "--out",
            out.to_str().unwrap(),
            "--components",
            "2",
            "--n-init",
            "1",
            "--min-duration",
            "5",
            "--review",
            "1",
            "--quiet",
        ]
        .map(String::from),
    );
    let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    let o = cf_scan(&refs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "a failed input must show in the exit status"
    );
    assert!(err.contains("1 input(s) could not be read"), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("text.mcap: not an MCAP file"));
    assert!(
        out.join("summary.json").is_file(),
        "the scan of the good logs completes"
    );
}

#[test]
fn logs_with_other_field_names_read_through_a_mapping() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("other.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let c1 = w
            .add_channel(0, "/car/state", "json", &BTreeMap::new())
            .unwrap();
        let c2 = w
            .add_channel(0, "/car/tracks", "json", &BTreeMap::new())
            .unwrap();
        // 20 Hz with jitter, 30 s behind one leader closing in from 40 m.
        for k in 0..600u64 {
            let t = k as f64 * 0.05 + if k % 3 == 1 { 0.004 } else { 0.0 };
            let ns = (t * 1e9).round() as u64;
            let v = 20.0 + 0.1 * t;
            let ego = format!(
                r#"{{"header": {{"stamp": {ns}}}, "name": "car-7", "v_mps": {v}, "ax": 0.1, "lane": 2}}"#
            );
            let gap = 40.0 - 0.5 * t;
            let tracks = format!(
                r#"{{"header": {{"stamp": {ns}}}, "tracks": [{{"id": 5, "dx": {gap}, "vel": {}, "acc": 0.0, "lane": 2}}, {{"id": 6, "dx": 10.0, "vel": 30.0, "lane": 3}}]}}"#,
                v - 0.5
            );
            for (ch, d) in [(c1, ego), (c2, tracks)] {
                let h = mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: k as u32,
                    log_time: ns,
                    publish_time: ns,
                };
                w.write_to_known_channel(&h, d.as_bytes()).unwrap();
            }
        }
        w.finish().unwrap();
    }
    let map = tmp.path().join("map.json");
    std::fs::write(
        &map,
        r#"{"ego": {"stamp_ns": "header.stamp", "vehicle_id": "name", "speed": "v_mps", "accel": "ax", "lane_id": "lane"},
            "object_list": {"stamp_ns": "header.stamp", "objects": "tracks"},
            "object": {"track_id": "id", "gap": "dx", "speed": "vel", "accel": "acc", "lane_id": "lane"}}"#,
    )
    .unwrap();
    let opts = FleetOptions {
        ego_topic: Some("/car/state".into()),
        objects_topic: Some("/car/tracks".into()),
        fields: cf_scan::ingest::fleet::FieldMap::from_file(&map).unwrap(),
        ..Default::default()
    };
    let r = read_fleet(&p, &opts, &ExtractOptions::default()).unwrap();
    assert_eq!(r.pairs.len(), 1, "{:?}", r.summary);
    let q = &r.pairs[0];
    assert_eq!(q.pair_id, "fleet:car-7:l5:0");
    assert_eq!((q.follower_id, q.leader_id), (Some(7), Some(5)));
    let s = &q.samples;
    // 5 Hz by time, whatever the jitter: 0, 0.2, ..., 29.8 s; values linear in t.
    assert_eq!(s.len(), 150);
    for i in 0..s.len() {
        let t = i as f64 * 0.2;
        assert!((s.t_s[i] - t).abs() < 1e-9);
        assert!((s.v_foll[i] - (20.0 + 0.1 * t)).abs() < 1e-9);
        assert!((s.gap[i] - (40.0 - 0.5 * t)).abs() < 1e-9);
        assert!((s.dv[i] - 0.5).abs() < 1e-9);
    }
    // A mapping naming a field cf-scan does not have is refused with the file named.
    std::fs::write(&map, r#"{"ego": {"velocity": "v"}}"#).unwrap();
    let e = cf_scan::ingest::fleet::FieldMap::from_file(&map)
        .unwrap_err()
        .to_string();
    assert!(e.contains("map.json") && e.contains("ego.velocity"), "{e}");
}

#[test]
fn messages_out_of_time_order_are_merged_by_time() {
    let tmp = tempfile::tempdir().unwrap();
    let data = synth_dir(tmp.path(), 0.5, 6);
    let rec = recording(&data);
    let dir = tmp.path().join("logs");
    let files = convert_recording(&rec, &dir, LogLayout::default()).unwrap();
    let file = files
        .iter()
        .max_by_key(|f| std::fs::metadata(f).unwrap().len())
        .unwrap();
    // Every message with its topic, time and bytes, and the schema records.
    let mut msgs: Vec<(String, u64, Vec<u8>)> = Vec::new();
    let info = read_mcap(file, false, &mut |m| {
        msgs.push((m.channel.topic.clone(), m.log_time, m.data.to_vec()));
        Ok(())
    })
    .unwrap();
    // Reverse the order inside blocks of 3 s, as a recorder with per-topic buffers may write.
    let mut shuffled = msgs.clone();
    shuffled.sort_by_key(|(topic, t, _)| (t / 3_000_000_000, std::cmp::Reverse(*t), topic.clone()));
    let out = tmp.path().join("shuffled.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&out).unwrap());
        let mut w = mcap::WriteOptions::new()
            .chunk_size(Some(8192))
            .create(f)
            .unwrap();
        let mut ids = HashMap::new();
        for c in info.channels.values() {
            let s = &info.schemas[&c.schema_id];
            let sid = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
            let cid = w
                .add_channel(sid, &c.topic, &c.message_encoding, &BTreeMap::new())
                .unwrap();
            ids.insert(c.topic.clone(), cid);
        }
        for (k, (topic, t, d)) in shuffled.iter().enumerate() {
            let h = mcap::records::MessageHeader {
                channel_id: ids[topic],
                sequence: k as u32,
                log_time: *t,
                publish_time: *t,
            };
            w.write_to_known_channel(&h, d).unwrap();
        }
        w.finish().unwrap();
    }
    let ex = ExtractOptions {
        min_duration_s: 5.0,
        ..Default::default()
    };
    let a = read_fleet(file, &FleetOptions::default(), &ex).unwrap();
    let mut b = read_fleet(&out, &FleetOptions::default(), &ex).unwrap();
    assert!(!a.pairs.is_empty());
    assert_eq!(a.pairs.len(), b.pairs.len());
    for (p, q) in a.pairs.iter().zip(b.pairs.iter_mut()) {
        q.source = p.source.clone();
        assert!(p == q, "{} differs after shuffling", p.pair_id);
    }
    // A reorder window shorter than the disorder drops the late messages and says so.
    let narrow = FleetOptions {
        reorder_window_s: 0.5,
        ..Default::default()
    };
    let c = read_fleet(&out, &narrow, &ex).unwrap();
    assert!(
        c.summary.notes.iter().any(|n| n.contains("out of order")),
        "{:?}",
        c.summary.notes
    );
}
