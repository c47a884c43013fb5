//! `cf-scan inspect`

use std::path::{Path, PathBuf};

use cf_scan::ingest::highd::{RecordingMeta, read_tracks_meta};
use cf_scan::ingest::pair_table;
use cf_scan::{Error, Result};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// highD data/ directories or meta/tracks files, pair tables, frame tables, MCAP logs.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// MCAP logs: one JSON object per file (one per line) instead of text.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    topics: super::flags::TopicArgs,
}

/// Describes an MCAP log, as text or as one line of JSON; Err when it could not be read.
fn mcap_one(p: &Path, a: &Args) -> Result<()> {
    let opts = a.topics.fleet();
    let j = cf_scan::ingest::fleet::inspect_mcap(p, &opts);
    if a.json {
        println!("{}", serde_json::to_string(&j).unwrap_or_default());
    } else if j["error"].is_null() {
        let secs = match (j["start_time_ns"].as_u64(), j["end_time_ns"].as_u64()) {
            (Some(s), Some(e)) => format!("{:.3} s", (e - s) as f64 * 1e-9),
            _ => "no time range".into(),
        };
        println!(
            "MCAP {}: {} messages, {secs}, {} chunks {:?}, summary {}, attachments {}, metadata {}{}",
            p.display(),
            j["message_count"],
            j["chunks"],
            j["compressions"]
                .as_array()
                .map(|a| a
                    .iter()
                    .filter_map(|c| c.as_str())
                    .map(|c| if c.is_empty() { "none" } else { c })
                    .collect::<Vec<_>>())
                .unwrap_or_default(),
            if j["has_summary"].as_bool() == Some(true) {
                "yes"
            } else {
                "no"
            },
            j["attachments"].as_array().map_or(0, |a| a.len()),
            j["metadata"].as_array().map_or(0, |a| a.len()),
            if j["truncated"].as_bool() == Some(true) {
                ", TRUNCATED"
            } else {
                ""
            },
        );
        for c in j["channels"].as_array().into_iter().flatten() {
            println!(
                "  {:<24} {:>8} messages  {} / schema {} ({})",
                c["topic"].as_str().unwrap_or(""),
                c["message_count"],
                c["message_encoding"].as_str().unwrap_or(""),
                c["schema_name"].as_str().unwrap_or(""),
                c["schema_encoding"].as_str().unwrap_or("")
            );
        }
        for w in j["warnings"].as_array().into_iter().flatten() {
            println!("  warning: {}", w.as_str().unwrap_or(""));
        }
        let ros = j["ros"].as_object().filter(|r| !r.is_empty());
        match ros {
            Some(r) => {
                for (role, o) in r {
                    let frames = [("frame_id", "frame"), ("child_frame_id", "child frame")]
                        .iter()
                        .filter_map(|(k, n)| o[*k].as_str().map(|f| format!(", {n} `{f}`")))
                        .collect::<String>();
                    println!(
                        "  ROS {role}: {} ({}){frames}",
                        o["topic"].as_str().unwrap_or(""),
                        o["type"].as_str().unwrap_or("")
                    );
                }
                for u in j["ros_unreadable"].as_array().into_iter().flatten() {
                    println!("  unreadable: {}", u.as_str().unwrap_or(""));
                }
                println!(
                    "  car-following topics (ROS, by message type): {}",
                    if j["car_following"].as_bool() == Some(true) {
                        "found"
                    } else {
                        "not found (needs an ego and an objects topic)"
                    }
                );
            }
            None => println!(
                "  car-following topics ({} and {}): {}",
                opts.ego_topic
                    .as_deref()
                    .unwrap_or(cf_scan::ingest::fleet::OWN_EGO_TOPIC),
                opts.objects_topic
                    .as_deref()
                    .unwrap_or(cf_scan::ingest::fleet::OWN_OBJECTS_TOPIC),
                if j["car_following"].as_bool() == Some(true) {
                    "found"
                } else {
                    "not found"
                }
            ),
        }
    }
    match j["error"].as_str() {
        Some(e) => Err(Error::Usage(e.to_string())),
        None => Ok(()),
    }
}

/// Describes a highD recording from its meta files and checks them against each other.
fn highd_meta(dir: &Path, number: &str) -> Result<()> {
    let rm_path = dir.join(format!("{number}_recordingMeta.csv"));
    let tm_path = dir.join(format!("{number}_tracksMeta.csv"));
    let rm = RecordingMeta::read(&rm_path)?;
    let tm = read_tracks_meta(&tm_path)?;
    let cars = tm
        .iter()
        .filter(|m| m.class.eq_ignore_ascii_case("car"))
        .count();
    let trucks = tm
        .iter()
        .filter(|m| m.class.eq_ignore_ascii_case("truck"))
        .count();
    let lc = tm.iter().filter(|m| m.num_lane_changes > 0).count();
    let dir1 = tm.iter().filter(|m| m.driving_direction == 1).count();
    let frames: i64 = tm.iter().map(|m| m.num_frames).sum();
    let driven_time = frames as f64 / rm.frame_rate;
    println!(
        "highD recording {} ({}): {} Hz, {:.1} s, location {}, {} vehicles ({cars} cars, {trucks} trucks), \
         {dir1} towards -x / {} towards +x, {lc} with lane changes, lanes {} + {}",
        rm.id,
        dir.display(),
        rm.frame_rate,
        rm.duration,
        rm.location_id,
        tm.len(),
        tm.len() - dir1,
        rm.upper_lane_markings.len().saturating_sub(1),
        rm.lower_lane_markings.len().saturating_sub(1),
    );
    let mut problems = Vec::new();
    if rm.num_vehicles != tm.len() as i64 {
        problems.push(format!(
            "numVehicles {} but {} rows",
            rm.num_vehicles,
            tm.len()
        ));
    }
    if rm.num_cars != cars as i64 || rm.num_trucks != trucks as i64 {
        problems.push(format!(
            "numCars/numTrucks {}/{} but classes give {cars}/{trucks}",
            rm.num_cars, rm.num_trucks
        ));
    }
    if (driven_time - rm.total_driven_time).abs() > 0.01 * rm.total_driven_time.max(1.0) {
        problems.push(format!(
            "totalDrivenTime {} s but numFrames add up to {driven_time:.2} s",
            rm.total_driven_time
        ));
    }
    if problems.is_empty() {
        println!("  meta files agree (vehicle counts, classes, driven time)");
        Ok(())
    } else {
        Err(Error::input(&rm_path, problems.join("; ")))
    }
}

fn inspect_one(p: &Path, a: &Args) -> Result<()> {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if p.is_file() && name.to_ascii_lowercase().ends_with(".mcap") {
        return mcap_one(p, a);
    }
    if p.is_dir() {
        let (recs, meta_only) = cf_scan::ingest::highd::scan_dir(p)?;
        let mut numbers: Vec<String> = recs.iter().map(|r| r.number.clone()).collect();
        numbers.extend(meta_only);
        numbers.sort();
        if numbers.is_empty() {
            let resolved = cf_scan::ingest::resolve(&[p.to_path_buf()])?;
            // Describe every file even when some cannot be read; the count decides the status.
            let mut failed = 0;
            for i in &resolved.inputs {
                if let Err(e) = inspect_one(i.path(), a) {
                    if !a.json {
                        eprintln!("cf-scan: error: {e}");
                    }
                    failed += 1;
                }
            }
            if failed > 0 {
                return Err(Error::Usage(format!(
                    "{failed} of {} files in {} could not be read",
                    resolved.inputs.len(),
                    p.display()
                )));
            }
            return Ok(());
        }
        for n in numbers {
            highd_meta(p, &n)?;
            let tracks = p.join(format!("{n}_tracks.csv"));
            println!(
                "  tracks file: {}",
                if tracks.is_file() {
                    "present"
                } else {
                    "absent (meta only)"
                }
            );
        }
        return Ok(());
    }
    for suffix in ["_tracks.csv", "_tracksMeta.csv", "_recordingMeta.csv"] {
        if let Some(n) = name.strip_suffix(suffix) {
            return highd_meta(p.parent().unwrap_or(Path::new(".")), n);
        }
    }
    if name.ends_with(".parquet") {
        let pairs = cf_scan::pairs::read_frames(p)?;
        let frames: usize = pairs.iter().map(|q| q.samples.len()).sum();
        println!(
            "frame table {}: {} pairs, {frames} frames",
            p.display(),
            pairs.len()
        );
        return Ok(());
    }
    let r = pair_table::read(p, None, None, &Default::default())?;
    println!(
        "pair table {} [{}]: {} Hz, {} pairs of >= 20 s, {} frames at 5 Hz",
        p.display(),
        r.summary.layout,
        r.summary.source_rate_hz,
        r.summary.pairs,
        r.summary.frames
    );
    for n in &r.summary.notes {
        println!("  {n}");
    }
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    let mut failed = 0;
    for p in &a.inputs {
        if let Err(e) = inspect_one(p, &a) {
            if !a.json {
                eprintln!("cf-scan: error: {e}");
            }
            failed += 1;
        }
    }
    if failed > 0 {
        return Err(Error::Usage(format!(
            "{failed} of {} inputs failed",
            a.inputs.len()
        )));
    }
    Ok(())
}
