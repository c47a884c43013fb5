//! The fuzz targets: every reader of untrusted bytes, driven from one byte string, with the
//! property that each must hold on any input. `fuzz/` runs them under libFuzzer (coverage
//! guided, `fuzz/run.sh`); `tests/fuzz_corpus.rs` replays the kept corpus and every input that
//! ever failed through the same functions, so a regression fails `cargo test`.
//!
//! The property, for every target: the reader returns (`Ok`, or an error) without panicking,
//! and an error about the contents of a file names that file. Bounded time and memory are the
//! fuzzer's to check (`-timeout`, `-rss_limit_mb` in `fuzz/run.sh`).
//!
//! Each target writes its input to files in a directory of its own (the readers take paths, as
//! the tool does) and reads them with the options a user gets by default, except that pairs
//! as short as 0.2 s are kept so that short inputs reach pair extraction.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::ingest::fleet::file_descriptor_set;
use crate::ingest::fleet::ros2_writer::{ACCEL, ODOMETRY, TRACKED_OBJECTS};
use crate::ingest::fleet::writer::{Encoding, add_channels};
use crate::ingest::{IngestOptions, Input, read_input};
use crate::{Error, Result};

/// The targets, by name (the names of `fuzz/fuzz_targets/*.rs` and of the corpus folders).
pub const TARGETS: [&str; 6] = ["mcap", "fleet", "highd", "pair_table", "parquet", "config"];

/// Runs target `name` on `data`; panics where the property fails (that is the finding).
pub fn run(name: &str, data: &[u8]) {
    match name {
        "mcap" => mcap(data),
        "fleet" => fleet(data),
        "highd" => highd(data),
        "pair_table" => pair_table(data),
        "parquet" => parquet(data),
        "config" => config(data),
        _ => panic!("no fuzz target `{name}` (targets: {TARGETS:?})"),
    }
}

/// Where the scratch directories are: /dev/shm (memory) where there is one.
fn scratch_base() -> PathBuf {
    if Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    }
}

const SCRATCH_PREFIX: &str = "cf-scan-fuzz-";

/// The digits of this thread's id.
fn thread_digits() -> String {
    let thread = format!("{:?}", std::thread::current().id());
    thread.chars().filter(char::is_ascii_digit).collect()
}

/// A directory of this process and thread for the target's files, reused by every run of the
/// target in this thread (one directory per execution would cost the fuzzer its speed). The
/// first call in a process removes the scratch directories of processes that have ended: a
/// fuzzer in fork mode starts a process per job, and one that finds a crash aborts before it
/// can clean up, so each would otherwise leave its directories behind.
fn scratch(target: &str) -> PathBuf {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    let base = scratch_base();
    SWEPT.call_once(|| sweep_ended(&base));
    let dir = scratch_dir(target);
    std::fs::create_dir_all(&dir).expect("scratch directory for fuzzing");
    dir
}

/// The scratch directory of `target` in this process and thread (not created).
fn scratch_dir(target: &str) -> PathBuf {
    scratch_base().join(format!(
        "{SCRATCH_PREFIX}{}-{}-{target}",
        std::process::id(),
        thread_digits()
    ))
}

/// Removes the scratch directories in `base` whose process is no longer running (Linux:
/// `/proc/<pid>` is gone; elsewhere nothing is removed).
fn sweep_ended(base: &Path) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(rd) = std::fs::read_dir(base) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(SCRATCH_PREFIX)) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().filter(|p| p.parse::<u32>().is_ok()) else {
            continue;
        };
        if !Path::new("/proc").join(pid).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Removes the scratch directories of this process and thread (every target): for a caller
/// that runs the targets in-process and goes on, such as the corpus replay of `cargo test`.
pub fn remove_scratch() {
    for t in TARGETS {
        let _ = std::fs::remove_dir_all(scratch_dir(t));
    }
}

fn write(path: &Path, data: &[u8]) {
    std::fs::write(path, data).expect("scratch file for fuzzing");
}

fn options() -> IngestOptions {
    let mut o = IngestOptions::default();
    o.extract.min_duration_s = 0.2;
    o
}

/// The property: an error about a file's contents names one of `files`.
fn check<T>(what: &str, r: Result<T>, files: &[&Path]) {
    let Err(e) = r else { return };
    let named = |p: &Path| {
        let msg = e.to_string();
        msg.contains(&p.display().to_string())
    };
    let about_contents = !matches!(e, Error::Setting { .. });
    if about_contents && !files.iter().any(|p| named(p)) {
        panic!("{what}: an error that names no input file: {e}");
    }
}

/// Raw bytes as an MCAP file: the record reader (strict and lenient) and the fleet reader.
pub fn mcap(data: &[u8]) {
    let dir = scratch("mcap");
    let path = dir.join("log.mcap");
    write(&path, data);
    for strict in [false, true] {
        let r = crate::ingest::mcap_file::read_mcap(&path, strict, &mut |m| {
            // Touch what a consumer reads.
            std::hint::black_box((m.channel.topic.len(), m.data.len(), m.log_time));
            Ok(())
        });
        check("read_mcap", r, &[&path]);
    }
    let r = read_input(&Input::Mcap(path.clone()), &options());
    check("read_input(mcap)", r, &[&path]);
}

/// The message layouts of [`fleet`]: schemas and channels as the writers of each format add
/// them (cf-scan protobuf, cf-scan JSON, ROS 2 CDR in Autoware's topics).
fn fleet_channels(
    layout: u8,
    w: &mut mcap::Writer<BufWriter<std::fs::File>>,
) -> std::result::Result<Vec<u16>, mcap::McapError> {
    let none = BTreeMap::new();
    Ok(match layout % 3 {
        // cf-scan's own layouts exactly as `convert` writes them.
        0 => {
            let (ego, objects) = add_channels(w, Encoding::Protobuf, &file_descriptor_set())?;
            vec![ego, objects]
        }
        1 => {
            let (ego, objects) = add_channels(w, Encoding::Json, &[])?;
            vec![ego, objects]
        }
        _ => {
            let mut chan = |topic: &str, ty: &str, text: &str| {
                let s = w.add_schema(ty, "ros2msg", text.as_bytes())?;
                w.add_channel(s, topic, "cdr", &none)
            };
            vec![
                chan(
                    "/localization/kinematic_state",
                    "nav_msgs/msg/Odometry",
                    ODOMETRY,
                )?,
                chan(
                    "/perception/object_recognition/tracking/objects",
                    "autoware_perception_msgs/msg/TrackedObjects",
                    TRACKED_OBJECTS,
                )?,
                chan(
                    "/localization/acceleration",
                    "geometry_msgs/msg/AccelWithCovarianceStamped",
                    ACCEL,
                )?,
            ]
        }
    })
}

/// One message of a [`fleet`] input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetMessage {
    /// Index into the layout's channels (taken modulo their number).
    pub channel: u8,
    /// Log time step from the previous message, ms (negative: back in time).
    pub dt_ms: i16,
    pub data: Vec<u8>,
}

/// Splits a [`fleet`] input: byte 0 the layout, then per message the channel (1 byte), the
/// time step (i16 LE), the length (u16 LE) and the payload (cut short at the end).
pub fn parse_fleet(data: &[u8]) -> (u8, Vec<FleetMessage>) {
    let Some((&layout, mut rest)) = data.split_first() else {
        return (0, Vec::new());
    };
    let mut msgs = Vec::new();
    while rest.len() >= 5 {
        let channel = rest[0];
        let dt_ms = i16::from_le_bytes([rest[1], rest[2]]);
        let len = u16::from_le_bytes([rest[3], rest[4]]) as usize;
        rest = &rest[5..];
        let n = len.min(rest.len());
        msgs.push(FleetMessage {
            channel,
            dt_ms,
            data: rest[..n].to_vec(),
        });
        rest = &rest[n..];
    }
    (layout, msgs)
}

/// The inverse of [`parse_fleet`] (seed corpora are written with it).
pub fn pack_fleet(layout: u8, msgs: &[FleetMessage]) -> Vec<u8> {
    let mut out = vec![layout];
    for m in msgs {
        let n = m.data.len().min(u16::MAX as usize);
        out.push(m.channel);
        out.extend_from_slice(&m.dt_ms.to_le_bytes());
        out.extend_from_slice(&(n as u16).to_le_bytes());
        out.extend_from_slice(&m.data[..n]);
    }
    out
}

/// Writes the MCAP file of a [`fleet`] input (layout byte 3 and 4 of each 6: chunked, zstd).
pub fn fleet_mcap(data: &[u8], path: &Path) {
    let (layout, msgs) = parse_fleet(data);
    let file = std::fs::File::create(path).expect("scratch file for fuzzing");
    let compression = if layout / 3 % 2 == 1 {
        Some(mcap::Compression::Zstd)
    } else {
        None
    };
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .use_chunks(compression.is_some())
        .create(BufWriter::new(file))
        .expect("mcap writer");
    let chans = fleet_channels(layout, &mut w).expect("fuzz channels");
    let mut t: i64 = 1_000_000_000_000;
    for (seq, m) in msgs.iter().enumerate() {
        t = (t + m.dt_ms as i64 * 1_000_000).max(0);
        let ch = chans[m.channel as usize % chans.len()];
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq as u32,
                log_time: t as u64,
                publish_time: t as u64,
            },
            &m.data,
        )
        .expect("mcap message");
    }
    w.finish().expect("mcap finish");
}

/// Messages of the three fleet layouts (protobuf, JSON, ROS 2 CDR) in a well-formed MCAP file:
/// the message decoders, leader choice and pair building.
pub fn fleet(data: &[u8]) {
    let dir = scratch("fleet");
    let path = dir.join("drive.mcap");
    fleet_mcap(data, &path);
    let r = read_input(&Input::Mcap(path.clone()), &options());
    check("read_input(fleet)", r, &[&path]);
    // The projection reads what the whole decoding reads, wherever the latter decodes.
    if let Ok(Some(why)) = crate::ingest::fleet::projection_mismatch(&path, &Default::default()) {
        panic!("protobuf projection disagrees with DynamicMessage: {why}");
    }
}

/// Splits `data` into `n` parts at the separator line `#--\n` (missing parts empty).
fn split_parts(data: &[u8], n: usize) -> Vec<&[u8]> {
    let sep = PART_SEPARATOR;
    let mut parts = Vec::new();
    let mut rest = data;
    while parts.len() + 1 < n {
        match rest.windows(sep.len()).position(|w| w == sep) {
            Some(i) => {
                parts.push(&rest[..i]);
                rest = &rest[i + sep.len()..];
            }
            None => break,
        }
    }
    parts.push(rest);
    parts.resize(n, &[][..]);
    parts
}

/// The separator of the parts of a [`highd`] input.
pub const PART_SEPARATOR: &[u8] = b"#--\n";

/// A highD recording: recordingMeta, tracksMeta and tracks CSV, separated by `#--` lines.
pub fn highd(data: &[u8]) {
    let dir = scratch("highd");
    let parts = split_parts(data, 3);
    let files = crate::ingest::highd::RecordingFiles {
        number: "01".into(),
        recording_meta: dir.join("01_recordingMeta.csv"),
        tracks_meta: dir.join("01_tracksMeta.csv"),
        tracks: dir.join("01_tracks.csv"),
    };
    write(&files.recording_meta, parts[0]);
    write(&files.tracks_meta, parts[1]);
    write(&files.tracks, parts[2]);
    let r = read_input(&Input::Highd(files.clone()), &options());
    check(
        "read_input(highd)",
        r,
        &[&files.recording_meta, &files.tracks_meta, &files.tracks],
    );
}

/// A pair table (CSV) of any of the known layouts.
pub fn pair_table(data: &[u8]) {
    let dir = scratch("pair_table");
    let path = dir.join("pairs.csv");
    write(&path, data);
    let r = read_input(&Input::PairTable(path.clone()), &options());
    check("read_input(pair table)", r, &[&path]);
}

/// A Parquet file as a frame table and as a subset for calibration.
pub fn parquet(data: &[u8]) {
    let dir = scratch("parquet");
    let path = dir.join("frames.parquet");
    write(&path, data);
    let r = read_input(&Input::FrameTable(path.clone()), &options());
    check("read_input(frame table)", r, &[&path]);
    let r = crate::control::calibrate::read_subset(&path, None);
    check("read_subset", r, &[&path]);
}

/// A JSON settings file; byte 0 says which: a model file (read, then one frame scored), a
/// policy file, a pair-table mapping or a fleet field mapping.
pub fn config(data: &[u8]) {
    let Some((&which, text)) = data.split_first() else {
        return;
    };
    let dir = scratch("config");
    let path = dir.join("settings.json");
    write(&path, text);
    match which % 4 {
        0 => {
            let r = crate::model::GmrModel::read(&path).and_then(|m| {
                let s = crate::intensity::Scorer::for_model(&m, Default::default())
                    .map_err(|e| Error::input(&path, e.to_string()))?;
                let x = vec![0.5; s.f.dx];
                let both = crate::intensity::Which { js: true, w2: true };
                let mut sc = crate::intensity::Scratch::default();
                std::hint::black_box(s.score(&x, both, 1, &mut sc));
                Ok(())
            });
            check("model", r, &[&path]);
        }
        1 => check(
            "policy",
            crate::control::policy::Policy::read(&path),
            &[&path],
        ),
        2 => check(
            "pair-table mapping",
            crate::ingest::pair_table::ColumnMap::from_file(&path),
            &[&path],
        ),
        _ => check(
            "fleet field mapping",
            crate::ingest::fleet::FieldMap::from_file(&path),
            &[&path],
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_removes_the_scratch_of_ended_processes_only() {
        if !Path::new("/proc/self").exists() {
            return; // Not Linux: the sweep removes nothing, by its doc.
        }
        let base = tempfile::tempdir().unwrap();
        let live = base
            .path()
            .join(format!("{SCRATCH_PREFIX}{}-1-mcap", std::process::id()));
        // Above Linux's largest pid (2^22), so no process has it.
        let ended = base
            .path()
            .join(format!("{SCRATCH_PREFIX}4294967295-1-mcap"));
        let other = base.path().join("cf-scan-fuzz-notapid-1-mcap");
        for d in [&live, &ended, &other] {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join("log.mcap"), b"x").unwrap();
        }
        sweep_ended(base.path());
        assert!(live.is_dir() && other.is_dir());
        assert!(!ended.exists());
    }

    #[test]
    fn remove_scratch_removes_this_threads_directories() {
        run("config", b"{}");
        let dir = scratch_dir("config");
        assert!(dir.is_dir());
        remove_scratch();
        assert!(!dir.exists());
    }
}
