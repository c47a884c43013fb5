//! `cf-scan calibrate`: Bayesian IDM calibration (NUTS) on a subset dataset.

use std::path::PathBuf;

use cf_scan::control::calibrate::{NAMES, calibrate, read_subset};
use cf_scan::io::AtomicFile;
use cf_scan::{Error, Result};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A subset dataset written by `cf-scan scan` (subsets/*.parquet).
    subset: PathBuf,
    /// Output policy file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Calibrate on the rows of this pair only (the study's per-pair setting).
    #[arg(long)]
    pair: Option<String>,
    #[command(flatten)]
    nuts: super::flags::NutsArgs,
    #[command(flatten)]
    seed: super::flags::SeedArg,
    /// Time step between a row and its next speed, s: read from the subset (column `dt_s`);
    /// needed only for a subset without it, and refused when it disagrees.
    #[arg(long)]
    dt: Option<f64>,
}

pub fn run(a: Args, _quiet: bool) -> Result<()> {
    if a.dt.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        return Err(Error::Usage("--dt must be positive".into()));
    }
    let subset = read_subset(&a.subset, a.pair.as_deref())?;
    let dt = subset.time_step(&a.subset, a.dt)?;
    let (prior, o) = a.nuts.options(0.9, a.seed.seed, dt)?;
    let rows = subset.rows;
    let cal = calibrate(&rows, &prior, &o)?;
    for (q, d) in cal.diagnostics.iter().enumerate() {
        println!(
            "{:>6}: median {:8.3}, 90 % [{:8.3}, {:8.3}], R-hat {:.3}, bulk ESS {:.0}",
            NAMES[q], d.q50, d.q05, d.q95, d.rhat, d.ess_bulk
        );
    }
    let min_ess = cal
        .diagnostics
        .iter()
        .map(|d| d.ess_bulk)
        .fold(f64::INFINITY, f64::min);
    println!(
        "{} rows, {} chains × {} draws in {:.2} s ({:.0} draws/s, min bulk ESS/s {:.0}), {} divergences",
        rows.len(),
        o.chains,
        o.draws,
        cal.seconds,
        (o.chains as u64 * (o.draws + o.tune)) as f64 / cal.seconds,
        min_ess / cal.seconds,
        cal.divergences
    );
    for w in cal.warnings() {
        eprintln!("cf-scan: warning: {w}");
    }
    let json = cal.to_json(
        &prior,
        &o,
        &a.subset.display().to_string(),
        rows.len(),
        subset.sampling.as_ref(),
    );
    let (file, mut h) = AtomicFile::create(&a.out)?;
    serde_json::to_writer_pretty(&mut h, &json).map_err(|e| Error::output(&a.out, e))?;
    drop(h);
    file.commit()?;
    println!("wrote {}", a.out.display());
    Ok(())
}
