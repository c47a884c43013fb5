//! Writes the seed corpora of the fuzz targets (`src/fuzzing.rs`) from data the project makes
//! itself: a short generated highD recording, its pairs, its fleet logs in the three message
//! layouts, and settings files; plus the official MCAP conformance files when given their
//! directory (MIT, small ones only).
//!
//! `cargo run --release --example fuzz_seeds -- OUT_DIR [MCAP_CONFORMANCE_DIR]`
//! writes `OUT_DIR/<target>/seed-*`. `fuzz/run.sh` runs it into a fresh directory and fuzzes
//! from there; the minimised corpus it keeps is what `tests/fuzz_corpus.rs` replays.

use std::path::{Path, PathBuf};

use cf_scan::fuzzing::{FleetMessage, PART_SEPARATOR, fleet_mcap, pack_fleet};
use cf_scan::ingest::fleet::ros2_writer::convert_recording_ros2;
use cf_scan::ingest::fleet::writer::{Encoding, LogLayout, convert_recording};
use cf_scan::ingest::highd::{Recording, RecordingFiles};
use cf_scan::ingest::{IngestOptions, Input, read_input};
use cf_scan::model::{Gmm, GmrModel};
use cf_scan::pairs::Pair;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first().map(PathBuf::from) else {
        return Err("usage: fuzz_seeds OUT_DIR [MCAP_CONFORMANCE_DIR]".into());
    };
    let tmp = tempfile::tempdir()?;
    let data = tmp.path().join("data");
    let opts = cf_scan::synth::SynthOptions {
        minutes: 0.5,
        seed: 7,
        ..Default::default()
    };
    let recs = cf_scan::synth::generate(&data, &opts, |_| {})?;
    let files = RecordingFiles::from_tracks(&recs[0].tracks)?;
    let mut ingest = IngestOptions::default();
    ingest.extract.min_duration_s = 1.0;
    let pairs = read_input(&Input::Highd(files.clone()), &ingest)?.pairs;
    if pairs.len() < 2 {
        return Err(format!("only {} pairs in the generated recording", pairs.len()).into());
    }
    let mut n = 0;
    n += highd_seeds(&out.join("highd"), &files, &pairs[..2])?;
    n += pair_table_seeds(&out.join("pair_table"), &pairs[..2])?;
    n += parquet_seeds(&out.join("parquet"), &pairs[..2])?;
    n += config_seeds(&out.join("config"))?;
    let fleet = fleet_seeds(&out.join("fleet"), &files, &pairs[0], tmp.path())?;
    n += fleet.len();
    n += mcap_seeds(&out.join("mcap"), &fleet, args.get(1).map(Path::new))?;
    println!("{n} seeds written to {}", out.display());
    Ok(())
}

fn put(dir: &Path, name: &str, data: &[u8]) -> Res<usize> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(name), data)?;
    Ok(1)
}

/// The rows of a CSV text whose column `col` is in `keep`, with the header.
fn rows_where(text: &str, col: &str, keep: &dyn Fn(&str, &[&str]) -> bool) -> Res<String> {
    let mut lines = text.lines();
    let header = lines.next().ok_or("empty CSV")?;
    let names: Vec<&str> = header.split(',').collect();
    let i = names
        .iter()
        .position(|n| *n == col)
        .ok_or("column missing")?;
    let mut out = format!("{header}\n");
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        if cells.get(i).is_some_and(|c| keep(c, &cells)) {
            out.push_str(l);
            out.push('\n');
        }
    }
    Ok(out)
}

/// The recording cut down to the vehicles of two pairs over one second.
fn highd_seeds(dir: &Path, files: &RecordingFiles, pairs: &[Pair]) -> Res<usize> {
    let meta = std::fs::read_to_string(&files.recording_meta)?;
    let tmeta = std::fs::read_to_string(&files.tracks_meta)?;
    let tracks = std::fs::read_to_string(&files.tracks)?;
    let mut n = 0;
    for (k, p) in pairs.iter().enumerate() {
        let ids: Vec<String> = [p.follower_id, p.leader_id]
            .iter()
            .flatten()
            .map(|i| i.to_string())
            .collect();
        let f0 = p.samples.frame[0];
        let header: Vec<&str> = tracks.lines().next().unwrap_or("").split(',').collect();
        let fcol = header
            .iter()
            .position(|c| *c == "frame")
            .ok_or("no frame")?;
        let cut_tracks = rows_where(&tracks, "id", &|c, cells| {
            let f: i64 = cells[fcol].parse().unwrap_or(-1);
            ids.iter().any(|i| i == c) && (f0..f0 + 25).contains(&f)
        })?;
        let cut_meta = rows_where(&tmeta, "id", &|c, _| ids.iter().any(|i| i == c))?;
        let mut seed = meta.clone().into_bytes();
        seed.extend_from_slice(PART_SEPARATOR);
        seed.extend_from_slice(cut_meta.as_bytes());
        seed.extend_from_slice(PART_SEPARATOR);
        seed.extend_from_slice(cut_tracks.as_bytes());
        n += put(dir, &format!("seed-{k}"), &seed)?;
    }
    Ok(n)
}

/// The two pairs in the two known pair-table layouts (2 s of each).
fn pair_table_seeds(dir: &Path, pairs: &[Pair]) -> Res<usize> {
    let mut long = String::from(
        "recording,pair_No,id_Foll,frame,precedingId,xFoll,vFoll,aFoll,lenFoll,xLeader,\
         vLeader,aLeader,dv,s\n",
    );
    let mut n = 0;
    for (k, p) in pairs.iter().enumerate() {
        let s = &p.samples;
        let len_f = p.len_foll.unwrap_or(4.5);
        let len_l = p.len_lead.unwrap_or(4.5);
        let mut per_file = String::from(
            "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,\
             spacing,dv\n",
        );
        let mut x = 100.0;
        for i in (0..s.len().min(50)).step_by(5) {
            let xl = x + s.gap[i] + len_l;
            let al = s.a_lead[i].unwrap_or(0.0);
            long.push_str(&format!(
                "26,{k},{},{},{},{x:.3},{:.3},{:.3},{len_f},{xl:.3},{:.3},{al:.3},{:.3},{:.3}\n",
                p.follower_id.unwrap_or(1),
                s.frame[i],
                p.leader_id.unwrap_or(2),
                s.v_foll[i],
                s.a_foll[i],
                s.v_lead[i],
                s.dv[i],
                s.gap[i],
            ));
            per_file.push_str(&format!(
                "{:.2},{x:.3},{:.3},{:.3},{xl:.3},{:.3},{al:.3},{len_l},{:.3},{:.3}\n",
                s.t_s[i] - s.t_s[0],
                s.v_foll[i],
                s.a_foll[i],
                s.v_lead[i],
                s.gap[i],
                s.dv[i],
            ));
            x += s.v_foll[i] * 0.2;
        }
        n += put(dir, &format!("seed-per-file-{k}"), per_file.as_bytes())?;
    }
    n += put(dir, "seed-long", long.as_bytes())?;
    Ok(n)
}

/// The two pairs as a frame table (cf-scan's own writer: zstd, page v1), 1 s each.
fn parquet_seeds(dir: &Path, pairs: &[Pair]) -> Res<usize> {
    let cut: Vec<Pair> = pairs
        .iter()
        .map(|p| {
            let mut q = p.clone();
            q.samples = p
                .samples
                .select(&(0..p.samples.len().min(25)).collect::<Vec<_>>());
            q
        })
        .collect();
    let batch = cf_scan::pairs::pairs_to_batch(&cut);
    std::fs::create_dir_all(dir)?;
    let path = dir.join("seed-frames");
    let mut w = cf_scan::io::BatchWriter::create(&path, batch.schema())?;
    w.write(&batch)?;
    w.finish()?;
    Ok(1)
}

/// A model file (K = 2, the default windows), a policy, and both mapping files.
fn config_seeds(dir: &Path) -> Res<usize> {
    let spec = cf_scan::features::WindowSpec::default();
    let d = 4 * spec.history + spec.future;
    let cov = |s: f64| -> Vec<f64> {
        (0..d * d)
            .map(|k| {
                let (i, j) = (k / d, k % d);
                if i == j {
                    s
                } else {
                    0.3 * s / (1.0 + (i as f64 - j as f64).abs())
                }
            })
            .collect()
    };
    let gmm = Gmm {
        dim: d,
        weights: vec![0.6, 0.4],
        means: vec![vec![0.2; d], vec![-0.5; d]],
        covs: vec![cov(1.0), cov(0.5)],
    };
    let model = GmrModel::new(&gmm, spec, 0.2);
    let mut n = put(
        dir,
        "seed-model",
        &[&[0u8][..], serde_json::to_string(&model)?.as_bytes()].concat(),
    )?;
    let draws = |v: f64| serde_json::json!([v, v * 1.1, v * 0.9]);
    let policy = serde_json::json!({
        "format": "cf-scan/idm-policy", "version": 1, "delta": 4.0,
        "draws": {"v0": draws(30.0), "s0": draws(2.0), "T": draws(1.2), "a_max": draws(1.0),
                  "b": draws(1.5), "sigma": draws(0.3)},
        "sampling": {"score": "js", "threshold": 0.2, "groups": 3},
    });
    n += put(
        dir,
        "seed-policy",
        &[&[1u8][..], policy.to_string().as_bytes()].concat(),
    )?;
    let mapping = serde_json::json!({
        "columns": {"pair": "Vehicle_ID", "t": "Time_s", "v_follower": "Spd_F",
                    "a_follower": "Acc_F", "v_leader": "Spd_L", "spacing": "Gap"},
        "frame_rate_hz": null, "position_ref": "front", "length_unit": "ft"
    });
    n += put(
        dir,
        "seed-mapping",
        &[&[2u8][..], mapping.to_string().as_bytes()].concat(),
    )?;
    let fields = serde_json::json!({
        "ego": {"speed": "v", "accel": "a"},
        "object_list": {"objects": "tracks"},
        "object": {"track_id": "id", "gap": "distance"}
    });
    n += put(
        dir,
        "seed-fields",
        &[&[3u8][..], fields.to_string().as_bytes()].concat(),
    )?;
    Ok(n)
}

/// Three seconds of the first pair's follower drive, from logs in each layout as
/// `cf-scan convert` writes them, repacked as fuzz input (layout byte, messages).
fn fleet_seeds(dir: &Path, files: &RecordingFiles, pair: &Pair, tmp: &Path) -> Res<Vec<Vec<u8>>> {
    let rec = Recording::read(files)?;
    let id = pair.follower_id.ok_or("pair without follower id")?;
    let t0 = pair.samples.t_s[0];
    let json = LogLayout {
        encoding: Encoding::Json,
        ..Default::default()
    };
    let logs = [
        (
            0u8,
            convert_recording(&rec, &tmp.join("pb"), LogLayout::default())?,
        ),
        (1, convert_recording(&rec, &tmp.join("json"), json)?),
        (
            2,
            convert_recording_ros2(&rec, &tmp.join("ros2"), LogLayout::default())?,
        ),
    ];
    let mut seeds = Vec::new();
    for (layout, written) in logs {
        let suffix = format!("-{id}.mcap");
        let log = written
            .iter()
            .find(|p| p.to_string_lossy().ends_with(&suffix))
            .ok_or("no log of the follower")?;
        let mut topics: Vec<String> = Vec::new();
        let mut msgs = Vec::new();
        let mut last = None;
        cf_scan::ingest::mcap_file::read_mcap(log, true, &mut |m| {
            let t = m.log_time as f64 / 1e9;
            if t < t0 || t > t0 + 3.0 {
                return Ok(());
            }
            let ch = match topics.iter().position(|x| *x == m.channel.topic) {
                Some(i) => i,
                None => {
                    topics.push(m.channel.topic.clone());
                    topics.len() - 1
                }
            };
            let dt = last.map_or(0, |l: u64| ((m.log_time - l) / 1_000_000) as i16);
            last = Some(m.log_time);
            msgs.push((m.channel.topic.clone(), dt, m.data.to_vec(), ch));
            Ok(())
        })?;
        // Channel index in the order of `fuzzing::fleet_channels` (ego, objects, accel).
        let order = |topic: &str| -> u8 {
            if topic.contains("object") {
                1
            } else if topic.contains("acceleration") {
                2
            } else {
                0
            }
        };
        // At most 48 KiB of messages (the fuzzer's inputs are at most 64 KiB).
        let mut size = 0;
        let packed: Vec<FleetMessage> = msgs
            .into_iter()
            .map(|(topic, dt_ms, data, _)| FleetMessage {
                channel: order(&topic),
                dt_ms,
                data,
            })
            .take_while(|m| {
                size += m.data.len() + 5;
                size <= 48 * 1024
            })
            .collect();
        for (k, l) in [layout, layout + 3].into_iter().enumerate() {
            let seed = pack_fleet(l, &packed);
            put(dir, &format!("seed-{layout}-{k}"), &seed)?;
            seeds.push(seed);
        }
    }
    Ok(seeds)
}

/// The MCAP files of the fleet seeds, and the conformance files of at most 64 KiB.
fn mcap_seeds(dir: &Path, fleet: &[Vec<u8>], conformance: Option<&Path>) -> Res<usize> {
    std::fs::create_dir_all(dir)?;
    let mut n = 0;
    for (k, seed) in fleet.iter().enumerate() {
        let path = dir.join(format!("seed-fleet-{k}"));
        fleet_mcap(seed, &path);
        n += 1;
    }
    if let Some(conf) = conformance {
        let mut found = Vec::new();
        let mut stack = vec![conf.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d)? {
                let p = e?.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "mcap")
                    && p.metadata()?.len() <= 64 * 1024
                {
                    found.push(p);
                }
            }
        }
        found.sort();
        for p in found {
            let name = p.file_name().unwrap_or_default().to_string_lossy();
            n += put(dir, &format!("conformance-{name}"), &std::fs::read(&p)?)?;
        }
    }
    Ok(n)
}
