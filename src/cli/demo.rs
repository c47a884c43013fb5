//! `cf-scan demo`: synthetic highD recordings, scanned in one go.

use std::path::PathBuf;

use cf_scan::io::Staging;
use cf_scan::scan::scan;
use cf_scan::synth::{SynthOptions, generate};
use cf_scan::{Error, Result};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory: `data/` (the synthetic recordings) and `scan/` (the scan) go in it.
    #[arg(long, default_value = "demo")]
    out: PathBuf,
    /// Minutes of synthetic traffic (one highD recording is about 15).
    #[arg(long, default_value_t = 15.0)]
    minutes: f64,
    /// Number of recordings.
    #[arg(long, default_value_t = 1)]
    recordings: usize,
    #[command(flatten)]
    scan: super::scan::ScanArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let data = a.out.join("data");
    let out = a.out.join("scan");
    let opts = a.scan.options()?;
    if !opts.force && (data.exists() || out.exists()) {
        return Err(Error::Usage(format!(
            "{} already holds a demo (use --force to redo it)",
            a.out.display()
        )));
    }
    let synth = SynthOptions {
        recordings: a.recordings,
        minutes: a.minutes,
        seed: opts.seed.wrapping_add(1),
        ..SynthOptions::default()
    };
    let pb = super::progress(quiet, a.recordings as u64, "synth");
    let staging = Staging::new(&data, opts.force, &[])?;
    let recs = generate(&staging.dir, &synth, |i| pb.set_position(i as u64))?;
    staging.commit()?;
    pb.finish_and_clear();
    println!(
        "generated {} synthetic highD recording(s) of {} min in {}",
        recs.len(),
        a.minutes,
        data.display()
    );
    let bars = super::Bars::new(quiet);
    let report = scan(std::slice::from_ref(&data), &out, &opts, &bars)?;
    super::scan::print_report(&report, false);
    println!(
        "\nwhere to look:\n  {h}/histogram_js.png, {h}/histogram_w2.png   population histograms\n  {h}/subsets/*.parquet   interactive, non-interactive and random training subsets\n  {h}/summary.json   every figure above\n  {h}/review.rrd   open with the rerun viewer 0.36 (pip install rerun-sdk==0.36.3): rerun {h}/review.rrd",
        h = out.display()
    );
    Ok(())
}
