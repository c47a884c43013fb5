//! `cf-scan pairs`

use std::path::PathBuf;

use cf_scan::ingest::pair_table::{ColumnMap, LengthUnit, PositionRef};
use cf_scan::ingest::{IngestOptions, Input, resolve};
use cf_scan::io::AtomicFile;
use cf_scan::pairs::FrameWriter;
use cf_scan::pairs::{ExtractOptions, ExtractionSummary, Rules};
use cf_scan::scan::{BadInput, Outcome, read_inputs};
use cf_scan::{Error, Result};

/// Ingest options shared by every command that reads trajectory inputs.
#[derive(Debug, Clone, clap::Args)]
pub struct IngestArgs {
    /// Pair-extraction rules for highD.
    #[arg(long, value_enum, default_value_t = RulesArg::Corrected)]
    rules: RulesArg,
    /// Shortest pair kept, s (the study used 50).
    #[arg(long, default_value_t = 20.0)]
    min_duration: f64,
    /// Follower vehicle classes to keep, comma-separated (highD: car, truck); default all.
    #[arg(long, value_delimiter = ',')]
    classes: Vec<String>,
    /// Output sample rate, Hz.
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Length unit of pair tables (positions, lengths, speeds, accelerations).
    #[arg(long, value_enum)]
    length_unit: Option<UnitArg>,
    /// Column mapping for pair tables of other layouts: FIELD=COLUMN, repeatable
    /// (fields in schemas/pair-table-mapping.md).
    #[arg(long = "map", value_name = "FIELD=COLUMN")]
    map: Vec<String>,
    /// Column mapping file (JSON, schemas/pair-table-mapping.md); --map entries override it.
    #[arg(long)]
    mapping: Option<PathBuf>,
    /// Rate of a mapped `frame` column when the table has no time column, Hz.
    #[arg(long)]
    frame_rate_hz: Option<f64>,
    /// Where mapped positions sit on the vehicles.
    #[arg(long, value_enum)]
    position_ref: Option<PosArg>,
    /// Fleet logs (MCAP): topic of the ego state.
    #[arg(long, default_value = "/ego/state")]
    ego_topic: String,
    /// Fleet logs (MCAP): topic of the tracked objects.
    #[arg(long, default_value = "/perception/objects")]
    objects_topic: String,
    /// Fleet logs (MCAP): a chunk with a bad CRC is an error instead of skipped with a warning.
    #[arg(long)]
    strict: bool,
    /// Fleet logs (MCAP): longest hole in time inside a pair, s.
    #[arg(long, default_value_t = 0.5)]
    max_hole: f64,
    /// Fleet logs (MCAP): how far out of time order messages may come, s of log time.
    #[arg(long, default_value_t = 60.0)]
    reorder_window: f64,
    /// Fleet logs (MCAP): field names of logs with other schemas (JSON, schemas/fleet.md).
    #[arg(long)]
    fleet_mapping: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum RulesArg {
    Corrected,
    Historical,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum UnitArg {
    M,
    Ft,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PosArg {
    Front,
    Rear,
}

impl IngestArgs {
    pub fn options(&self) -> Result<IngestOptions> {
        let extract = ExtractOptions {
            rules: match self.rules {
                RulesArg::Corrected => Rules::Corrected,
                RulesArg::Historical => Rules::Historical,
            },
            min_duration_s: self.min_duration,
            classes: self
                .classes
                .iter()
                .map(|c| c.trim().to_ascii_lowercase())
                .filter(|c| !c.is_empty())
                .collect(),
            rate_hz: self.rate,
        };
        if extract.min_duration_s.is_nan() || extract.min_duration_s < 0.0 {
            return Err(Error::Usage("--min-duration must be >= 0".into()));
        }
        if !(extract.rate_hz.is_finite() && extract.rate_hz > 0.0) {
            return Err(Error::Usage("--rate must be positive".into()));
        }
        let mut map = match &self.mapping {
            Some(p) => Some(ColumnMap::from_file(p)?),
            None => None,
        };
        if !self.map.is_empty() || self.frame_rate_hz.is_some() || self.position_ref.is_some() {
            let m = map.get_or_insert_with(ColumnMap::default);
            for kv in &self.map {
                let (k, v) = kv.split_once('=').ok_or_else(|| {
                    Error::Usage(format!("--map expects FIELD=COLUMN, got `{kv}`"))
                })?;
                m.columns.insert(k.trim().to_string(), v.trim().to_string());
            }
            if let Some(fr) = self.frame_rate_hz {
                m.frame_rate_hz = Some(fr);
            }
            if let Some(p) = self.position_ref {
                m.position_ref = match p {
                    PosArg::Front => PositionRef::Front,
                    PosArg::Rear => PositionRef::Rear,
                };
            }
            m.validate().map_err(Error::Usage)?;
        }
        if !(self.reorder_window.is_finite() && self.reorder_window >= 0.0) {
            return Err(Error::Usage("--reorder-window must be >= 0".into()));
        }
        if !(self.max_hole.is_finite() && self.max_hole > 0.0) {
            return Err(Error::Usage("--max-hole must be positive".into()));
        }
        Ok(IngestOptions {
            fleet: cf_scan::ingest::fleet::FleetOptions {
                ego_topic: self.ego_topic.clone(),
                objects_topic: self.objects_topic.clone(),
                strict: self.strict,
                max_hole_s: self.max_hole,
                reorder_window_s: self.reorder_window,
                fields: match &self.fleet_mapping {
                    Some(p) => cf_scan::ingest::fleet::FieldMap::from_file(p)?,
                    None => Default::default(),
                },
            },
            extract,
            map,
            length_unit: self.length_unit.map(|u| match u {
                UnitArg::M => LengthUnit::M,
                UnitArg::Ft => LengthUnit::Ft,
            }),
        })
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs: highD data/ directories or NN_tracks.csv files, pair tables (.csv), frame
    /// tables (.parquet), or directories of pair tables.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output frame table (Parquet).
    #[arg(long)]
    out: PathBuf,
    /// Also write the extraction summary as JSON.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    #[command(flatten)]
    ingest: IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.ingest.options()?;
    let resolved = resolve(&a.inputs)?;
    let mut summary = ExtractionSummary {
        rules: opts.extract.rules.name().into(),
        rate_hz: opts.extract.rate_hz,
        min_duration_s: opts.extract.min_duration_s,
        sources: Vec::new(),
    };
    let mut writer = FrameWriter::create(&a.out)?;
    let bars = super::Bars::new(quiet);
    let indexed: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    let reads = read_inputs(&indexed, &opts, BadInput::SkipFleetLogs, &bars, |pairs| {
        writer.write(pairs)
    })?;
    let mut checks = Vec::new();
    let mut failed = 0usize;
    for r in reads {
        match r.outcome {
            Outcome::Read {
                summary: s,
                checks: c,
                ..
            } => {
                summary.sources.push(s);
                checks.push((r.path, c));
            }
            // A fleet holds the odd broken or unrelated log: say which and go on.
            Outcome::Failed(e) => {
                eprintln!("cf-scan: error: {e}");
                failed += 1;
            }
        }
    }
    let (pairs, frames) = writer.counts();
    writer.finish()?;
    println!("{summary}");
    for (p, why) in &resolved.skipped {
        println!("  skipped {}: {why}", p.display());
    }
    if pairs == 0 {
        println!("warning: no pair passed the rules (try a shorter --min-duration)");
    }
    println!("wrote {} ({pairs} pairs, {frames} frames)", a.out.display());
    if let Some(path) = &a.summary_json {
        let json = serde_json::json!({
            "extraction": summary,
            "column_checks": checks.iter().map(|(p, c)| serde_json::json!({"source": p, "checks": c})).collect::<Vec<_>>(),
            "skipped": resolved.skipped.iter().map(|(p, w)| serde_json::json!({"path": p, "reason": w})).collect::<Vec<_>>(),
            "output": {"path": a.out, "pairs": pairs, "frames": frames},
        });
        let (file, mut handle) = AtomicFile::create(path)?;
        serde_json::to_writer_pretty(&mut handle, &json).map_err(|e| Error::output(path, e))?;
        drop(handle);
        file.commit()?;
    }
    if failed > 0 {
        return Err(Error::Usage(format!(
            "{failed} input(s) could not be read (above); the frame table holds the others"
        )));
    }
    Ok(())
}
