//! Hostile inputs: each gets a clear error naming the file (or, where the data are only
//! unusable, a clear account), within 1 GB of resident memory and seconds, never a panic.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a bounded run gave: exit success, stderr + stdout, peak RSS (bytes), wall time.
struct Run {
    ok: bool,
    text: String,
    max_rss: u64,
    wall: Duration,
}

/// Runs cf-scan and reads the child's own peak RSS from wait4(2) (which reaps it, so
/// `Child::wait` is not called).
#[allow(clippy::zombie_processes)]
fn run(args: &[&str]) -> Run {
    let t0 = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_cf-scan"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let mut out = child.stdout.unwrap();
    let mut err = child.stderr.unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut out, &mut s).unwrap();
        s
    });
    let mut text = String::new();
    std::io::Read::read_to_string(&mut err, &mut text).unwrap();
    text.push_str(&reader.join().unwrap());
    let mut status = 0;
    // SAFETY: rusage is plain data, filled by the kernel; pid is our own child, not yet reaped.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    Run {
        ok: libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        text,
        max_rss: usage.ru_maxrss as u64 * 1024,
        wall: t0.elapsed(),
    }
}

/// `args` fail with a message that names `file` and says `what`, in bounded memory and time.
fn refused(args: &[&str], file: &str, what: &str) {
    let r = run(args);
    assert!(!r.ok, "{args:?} succeeded:\n{}", r.text);
    check(&r, args, file, what);
}

fn check(r: &Run, args: &[&str], file: &str, what: &str) {
    assert!(!r.text.contains("panicked"), "{args:?}: {}", r.text);
    assert!(
        r.text.contains(file),
        "{args:?} does not name {file}: {}",
        r.text
    );
    assert!(
        r.text.contains(what),
        "{args:?} does not say `{what}`: {}",
        r.text
    );
    assert!(
        r.max_rss < 1 << 30,
        "{args:?}: peak RSS {} MB",
        r.max_rss >> 20
    );
    assert!(r.wall < Duration::from_secs(20), "{args:?}: {:?}", r.wall);
    assert!(
        r.text.len() < 20_000,
        "{args:?}: {} bytes of messages",
        r.text.len()
    );
}

fn mcap_with(record: &[u8]) -> Vec<u8> {
    let mut v = b"\x89MCAP0\r\n".to_vec();
    // Header record: profile "" and library "".
    v.push(0x01);
    v.extend_from_slice(&8u64.to_le_bytes());
    v.extend_from_slice(&[0; 8]);
    v.extend_from_slice(record);
    v
}

#[test]
fn hostile_files_get_clear_errors_in_bounded_memory() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n);
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let out = s(&p("frames.parquet"));

    // An MCAP record that claims 2^60 bytes.
    let mut rec = vec![0x03];
    rec.extend_from_slice(&(1u64 << 60).to_le_bytes());
    rec.extend_from_slice(b"\x01\x00abc");
    std::fs::write(p("huge_record.mcap"), mcap_with(&rec)).unwrap();
    refused(
        &["pairs", &s(&p("huge_record.mcap")), "--out", &out],
        "huge_record.mcap",
        "truncated in the record at byte 25 (opcode 0x03, 1152921504606846976 bytes declared",
    );
    // A chunk that claims 2^60 bytes uncompressed.
    let mut chunk = vec![0x06];
    chunk.extend_from_slice(&48u64.to_le_bytes());
    for v in [0u64, 0, 1 << 60] {
        chunk.extend_from_slice(&v.to_le_bytes());
    }
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend_from_slice(&4u32.to_le_bytes());
    chunk.extend_from_slice(b"zstd");
    chunk.extend_from_slice(&4u64.to_le_bytes());
    chunk.extend_from_slice(b"\x28\xb5\x2f\xfd");
    std::fs::write(p("huge_chunk.mcap"), mcap_with(&chunk)).unwrap();
    refused(
        &[
            "pairs",
            &s(&p("huge_chunk.mcap")),
            "--out",
            &out,
            "--strict",
        ],
        "huge_chunk.mcap",
        "more than the 256 MiB",
    );

    // A CSV whose first line is 1 GiB long (a sparse file of zero bytes, no line break).
    let f = std::fs::File::create(p("one_line.csv")).unwrap();
    f.set_len(1 << 30).unwrap();
    drop(f);
    refused(
        &["pairs", &s(&p("one_line.csv")), "--out", &out],
        "one_line.csv",
        "longer than 16 MiB",
    );

    // A 1 GiB data line after a good header and row.
    let mut f = std::fs::File::create(p("long_line.csv")).unwrap();
    std::io::Write::write_all(
        &mut f,
        b"t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n\
          0,0,10,0,20,10,0,4,16,0\n",
    )
    .unwrap();
    f.set_len(1 << 30).unwrap();
    drop(f);
    refused(
        &["pairs", &s(&p("long_line.csv")), "--out", &out],
        "long_line.csv",
        "line 3 is longer than 16 MiB",
    );

    // A million columns.
    let wide: String = (0..1_000_000).map(|i| format!("c{i},")).collect();
    std::fs::write(p("wide.csv"), format!("{}\n", wide.trim_end_matches(','))).unwrap();
    refused(
        &["pairs", &s(&p("wide.csv")), "--out", &out],
        "wide.csv",
        "and 999980 more",
    );

    // NaN and ±inf in every numeric field: the rows are dropped and counted, and a scan says
    // that no pair is left.
    let header =
        "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n";
    let vals = ["nan", "inf", "-inf", "NaN", "-Infinity"];
    let rows: String = (0..400)
        .map(|i| {
            let cells: Vec<&str> = (0..9).map(|j| vals[(i + j) % 5]).collect();
            format!("{:.1},{}\n", i as f64 * 0.1, cells.join(","))
        })
        .collect();
    std::fs::write(p("nan.csv"), format!("{header}{rows}")).unwrap();
    let r = run(&["pairs", &s(&p("nan.csv")), "--out", &out]);
    check(
        &r,
        &["pairs"],
        "nan.csv",
        "400 samples with non-finite values dropped",
    );
    refused(
        &["scan", &s(&p("nan.csv")), "--out", &s(&p("scan"))],
        "nan.csv",
        "non-finite",
    );
    // Timestamps that repeat, and that go backwards.
    let row = |t: f64| format!("{t},0,10,0,20,10,0,4,16,0\n");
    std::fs::write(p("repeat.csv"), format!("{header}{}{}", row(0.0), row(0.0))).unwrap();
    refused(
        &["pairs", &s(&p("repeat.csv")), "--out", &out],
        "repeat.csv",
        "time column is not increasing at line 3",
    );

    // A model file with absurd dimensions, and one whose covariance is symmetric but not
    // positive definite.
    let data = common::synth_dir(tmp.path(), 0.5, 3);
    let model = p("model.json");
    common::fit_small_model(&data, &model, 2);
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&model).unwrap()).unwrap();
    let mut absurd = m.clone();
    absurd["history_steps"] = serde_json::json!(1u64 << 62);
    std::fs::write(p("absurd.json"), absurd.to_string()).unwrap();
    let frames = p("frames_ok.parquet");
    let r = run(&["pairs", &s(&data), "--out", &s(&frames), "--quiet"]);
    assert!(r.ok, "{}", r.text);
    refused(
        &[
            "score",
            &s(&frames),
            "--model",
            &s(&p("absurd.json")),
            "--out",
            &s(&p("sc.parquet")),
        ],
        "absurd.json",
        "history_steps",
    );
    let mut indefinite = m.clone();
    let d = indefinite["covariances"][0].as_array().unwrap().len();
    for i in 0..d {
        for j in 0..d {
            indefinite["covariances"][0][i][j] = serde_json::json!(if i == j { 1.0 } else { 2.0 });
        }
    }
    std::fs::write(p("indefinite.json"), indefinite.to_string()).unwrap();
    refused(
        &[
            "score",
            &s(&frames),
            "--model",
            &s(&p("indefinite.json")),
            "--out",
            &s(&p("sc.parquet")),
        ],
        "indefinite.json",
        "positive definite",
    );
    // Nothing written by any of the refused runs.
    for f in ["sc.parquet", "scan"] {
        assert!(!p(f).exists(), "{f} written");
    }
}

/// A fleet log whose protobuf messages are hostile: an object list of 8 million empty objects
/// (2 bytes each on the wire), an ego state of 4 million repeated unknown fields, and messages
/// of a million nested groups. The log is read in bounded memory and time; the messages that
/// cannot be used are counted and the first reason is given.
#[test]
fn hostile_protobuf_messages_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hostile.mcap");
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
    let fds = cf_scan::ingest::fleet::file_descriptor_set();
    let none = std::collections::BTreeMap::new();
    let s1 = w
        .add_schema("cf_scan.fleet.EgoState", "protobuf", &fds)
        .unwrap();
    let s2 = w
        .add_schema("cf_scan.fleet.ObjectList", "protobuf", &fds)
        .unwrap();
    let ego = w.add_channel(s1, "/ego/state", "protobuf", &none).unwrap();
    let objects = w
        .add_channel(s2, "/perception/objects", "protobuf", &none)
        .unwrap();
    let varint = |out: &mut Vec<u8>, mut v: u64| {
        while v >= 0x80 {
            out.push(v as u8 | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    };
    let double = |out: &mut Vec<u8>, key: u8, x: f64| {
        out.push(key);
        out.extend_from_slice(&x.to_le_bytes());
    };
    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, t_ns: u64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            data,
        )
        .unwrap();
    };
    let t0 = 1_000_000_000_000u64;
    // Field 2 (objects), length 0: an empty object, 8 million times.
    put(&mut w, objects, t0, &[0x12, 0x00].repeat(8_000_000));
    // Field 15 (unknown), varint 1, 4 million times: stepped over.
    put(&mut w, ego, t0, &[0x78, 0x01].repeat(4_000_000));
    // Field 15 as a start group, a million times nested.
    put(&mut w, ego, t0 + 1, &[0x7b].repeat(1_000_000));
    let mut deep_object = vec![0x12];
    varint(&mut deep_object, 1_000_000);
    deep_object.extend_from_slice(&[0x7b].repeat(1_000_000));
    put(&mut w, objects, t0 + 1, &deep_object);
    // Then 30 s of an ordinary drive behind one leader at 25 Hz.
    for i in 0..750u64 {
        let t = t0 + 40_000_000 * (i + 1);
        let mut e = vec![0x08];
        varint(&mut e, t);
        double(&mut e, 0x19, 20.0);
        double(&mut e, 0x21, 0.1);
        e.extend_from_slice(&[0x28, 0x02]);
        put(&mut w, ego, t, &e);
        let mut o = vec![0x08, 0x01, 0x18, 0x02, 0x20, 0x01];
        double(&mut o, 0x29, 25.0 + 0.01 * i as f64);
        double(&mut o, 0x31, 20.5);
        double(&mut o, 0x39, 0.0);
        double(&mut o, 0x41, 4.5);
        let mut l = vec![0x08];
        varint(&mut l, t);
        l.push(0x12);
        varint(&mut l, o.len() as u64);
        l.extend_from_slice(&o);
        put(&mut w, objects, t, &l);
    }
    w.finish().unwrap();
    drop(w);
    let out = dir.path().join("frames.parquet");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let args = ["pairs", &s(&path), "--out", &s(&out)];
    let r = run(&args);
    assert!(r.ok, "{}", r.text);
    check(
        &r,
        &args,
        "hostile.mcap",
        "more than 65536 objects in one message",
    );
    assert!(
        r.text.contains("3 messages could not be used"),
        "{}",
        r.text
    );
    assert!(out.exists());
}
