//! Reading trajectory data: highD recordings, processed pair tables and frame tables, one input
//! at a time so that memory holds one recording, not a dataset.

pub(crate) mod csv;
pub mod fleet;
pub mod highd;
pub mod mcap_file;
pub mod pair_table;

use std::path::{Path, PathBuf};

use crate::pairs::ExtractOptions;
use crate::pairs::{Pair, SourceSummary};
use crate::{Error, Result};
use pair_table::{ColumnCheck, ColumnMap, LengthUnit};

/// One input the tool can read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A highD recording (three CSV files).
    Highd(highd::RecordingFiles),
    /// A processed pair table (CSV).
    PairTable(PathBuf),
    /// A frame table written by `cf-scan pairs` (Parquet).
    FrameTable(PathBuf),
    /// A fleet log (MCAP) of one vehicle's drive.
    Mcap(PathBuf),
}

impl Input {
    /// The main file of the input.
    pub fn path(&self) -> &Path {
        match self {
            Input::Highd(r) => &r.tracks,
            Input::PairTable(p) | Input::FrameTable(p) | Input::Mcap(p) => p,
        }
    }

    /// Every file the input is read from.
    pub fn files(&self) -> Vec<&Path> {
        match self {
            Input::Highd(r) => vec![&r.tracks, &r.tracks_meta, &r.recording_meta],
            Input::PairTable(p) | Input::FrameTable(p) | Input::Mcap(p) => vec![p],
        }
    }

    /// The size and modification time of each of the input's files (`None` where a file
    /// cannot be found), to tell later whether the input changed.
    pub fn stamp(&self) -> Stamp {
        Stamp(
            self.files()
                .into_iter()
                .map(|f| {
                    std::fs::metadata(f)
                        .ok()
                        .map(|m| (m.len(), m.modified().ok()))
                })
                .collect(),
        )
    }

    /// How the input differs from `then` (an earlier [`Input::stamp`]), in words; `None` if it
    /// does not.
    pub fn changed_since(&self, then: &Stamp) -> Option<String> {
        let now = self.stamp();
        self.files()
            .into_iter()
            .zip(then.0.iter().zip(&now.0))
            .find_map(|(f, (a, b))| {
                let what = match (a, b) {
                    (Some(_), None) => "was removed".to_string(),
                    (Some((la, _)), Some((lb, _))) if la != lb => {
                        format!("changed size from {la} to {lb} bytes")
                    }
                    (Some((_, ta)), Some((_, tb))) if ta != tb => "was modified".to_string(),
                    _ => return None,
                };
                Some(format!(
                    "{} {what} while the run was reading its inputs",
                    f.display()
                ))
            })
    }
}

/// The sizes and modification times of an input's files ([`Input::stamp`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stamp(Vec<Option<(u64, Option<std::time::SystemTime>)>>);

/// Inputs found on the command line, and files of named directories that were passed over.
#[derive(Debug, Clone, Default)]
pub struct Resolved {
    pub inputs: Vec<Input>,
    /// Files inside a directory that are not inputs, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
}

fn is_meta_file(name: &str) -> bool {
    name.ends_with("_tracksMeta.csv") || name.ends_with("_recordingMeta.csv")
}

/// Works out what each path on the command line is.
///
/// A directory holding highD `NN_tracks.csv` files is a highD `data/` directory; otherwise every
/// CSV in it with a known pair-table header and every Parquet file is an input. A directory
/// with nothing readable is an error.
pub fn resolve(paths: &[PathBuf]) -> Result<Resolved> {
    if paths.is_empty() {
        return Err(Error::Data("no inputs given".into()));
    }
    let mut out = Resolved::default();
    for p in paths {
        if p.is_dir() {
            resolve_dir(p, &mut out)?;
        } else if p.is_file() {
            out.inputs.push(resolve_file(p)?);
        } else {
            return Err(Error::io(
                p,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
    }
    Ok(out)
}

fn resolve_file(p: &Path) -> Result<Input> {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if name.ends_with("_tracks.csv") {
        return Ok(Input::Highd(highd::RecordingFiles::from_tracks(p)?));
    }
    if is_meta_file(name) {
        return Err(Error::input(
            p,
            "a highD meta file holds no trajectories: give the NN_tracks.csv file or the data/ \
             directory (cf-scan inspect describes meta files)",
        ));
    }
    if name.ends_with(".parquet") {
        return Ok(Input::FrameTable(p.to_path_buf()));
    }
    if name.to_ascii_lowercase().ends_with(".mcap") {
        return Ok(Input::Mcap(p.to_path_buf()));
    }
    if name.to_ascii_lowercase().ends_with(".csv") {
        return Ok(Input::PairTable(p.to_path_buf()));
    }
    Err(Error::input(
        p,
        "unknown input format (expected a highD directory or NN_tracks.csv, a pair table .csv, \
         a frame table .parquet, or a fleet log .mcap)",
    ))
}

fn resolve_dir(dir: &Path, out: &mut Resolved) -> Result<()> {
    let (recs, meta_only) = highd::scan_dir(dir)?;
    if !recs.is_empty() {
        out.inputs.extend(recs.into_iter().map(Input::Highd));
        for n in meta_only {
            out.skipped.push((
                dir.join(format!("{n}_recordingMeta.csv")),
                "highD meta files without NN_tracks.csv".into(),
            ));
        }
        return Ok(());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let before = out.inputs.len();
    for f in files {
        let name = f
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string();
        if name.ends_with(".parquet") {
            out.inputs.push(Input::FrameTable(f));
        } else if name.to_ascii_lowercase().ends_with(".mcap") {
            out.inputs.push(Input::Mcap(f));
        } else if name.to_ascii_lowercase().ends_with(".csv") && !is_meta_file(&name) {
            match csv::read_header(&f) {
                Ok(h) if pair_table::is_known_layout(&h) => out.inputs.push(Input::PairTable(f)),
                _ => out
                    .skipped
                    .push((f, "not a pair table with a known header".into())),
            }
        } else {
            out.skipped.push((f, "not an input format".into()));
        }
    }
    if out.inputs.len() == before {
        let why = if meta_only.is_empty() {
            "no highD recordings, pair tables, frame tables or MCAP logs in this directory"
                .to_string()
        } else {
            format!(
                "highD meta files for recording(s) {} but no NN_tracks.csv (nothing to extract; \
                 cf-scan inspect describes meta files)",
                meta_only.join(", ")
            )
        };
        return Err(Error::input(dir, why));
    }
    Ok(())
}

/// Options for reading every kind of input.
#[derive(Debug, Clone, Default)]
pub struct IngestOptions {
    pub extract: ExtractOptions,
    /// Column mapping for pair tables of unknown layout (overrides detection).
    pub map: Option<ColumnMap>,
    /// Length unit of pair tables (overrides the mapping's or the layout's).
    pub length_unit: Option<LengthUnit>,
    /// Topics and strictness for fleet logs (MCAP).
    pub fleet: fleet::FleetOptions,
}

/// What one input produced.
#[derive(Debug, Clone)]
pub struct InputResult {
    pub pairs: Vec<Pair>,
    pub summary: SourceSummary,
    /// Consistency checks of the file's own dv/spacing columns (pair tables).
    pub checks: Vec<ColumnCheck>,
}

/// Reads one input and extracts its pairs.
pub fn read_input(input: &Input, opts: &IngestOptions) -> Result<InputResult> {
    match input {
        Input::Highd(files) => {
            let rec = highd::Recording::read(files)?;
            let (pairs, summary) = crate::ingest::highd::extract::extract(&rec, &opts.extract)?;
            Ok(InputResult {
                pairs,
                summary,
                checks: Vec::new(),
            })
        }
        Input::PairTable(p) => {
            let r = pair_table::read(p, opts.map.as_ref(), opts.length_unit, &opts.extract)?;
            Ok(InputResult {
                pairs: r.pairs,
                summary: r.summary,
                checks: r.checks,
            })
        }
        Input::Mcap(p) => {
            let r = fleet::read_fleet(p, &opts.fleet, &opts.extract)?;
            Ok(InputResult {
                pairs: r.pairs,
                summary: r.summary,
                checks: Vec::new(),
            })
        }
        Input::FrameTable(p) => {
            let pairs = crate::pairs::read_frames(p)?;
            let summary = SourceSummary {
                source: p.display().to_string(),
                recording: String::new(),
                layout: "frame-table".into(),
                candidates: pairs.len(),
                pairs: pairs.len(),
                frames: pairs.iter().map(|q| q.samples.len()).sum(),
                source_rate_hz: opts.extract.rate_hz,
                ..Default::default()
            };
            Ok(InputResult {
                pairs,
                summary,
                checks: Vec::new(),
            })
        }
    }
}
