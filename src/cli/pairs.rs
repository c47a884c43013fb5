//! `cf-scan pairs`

use std::path::PathBuf;

use cf_scan::ingest::{Input, resolve};
use cf_scan::io::AtomicFile;
use cf_scan::pairs::ExtractionSummary;
use cf_scan::pairs::FrameWriter;

use super::flags::IngestArgs;
use cf_scan::scan::{BadInput, Outcome, read_inputs};
use cf_scan::{Error, Result};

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
    if failed > 0 && failed == resolved.inputs.len() {
        // Nothing was read: no empty frame table that looks like a result.
        drop(writer);
        return Err(Error::Usage(format!(
            "none of the {failed} input(s) could be read (above); nothing written"
        )));
    }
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
