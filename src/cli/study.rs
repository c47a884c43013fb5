//! `cf-scan study`: the study end to end (fit, hold out, sample, calibrate, simulate, Table I).

use std::path::PathBuf;

use cf_scan::Result;
use cf_scan::control::simulate::Strategy;
use cf_scan::study::{StudyOptions, study};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs (anything `cf-scan pairs` reads, or frame tables).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output directory (schemas/study.md).
    #[arg(long)]
    out: PathBuf,
    /// Replace cf-scan's outputs in a non-empty --out.
    #[arg(long)]
    force: bool,
    /// Held-out test pairs (with fewer than --train-pairs + --test-pairs pairs, the split keeps
    /// this proportion).
    #[arg(long, default_value_t = 20)]
    test_pairs: usize,
    /// Shortest evenly spaced stretch of a test pair, s.
    #[arg(long, default_value_t = 20.0)]
    min_test_s: f64,
    /// Interactive and non-interactive frames per test pair, percent (random: twice this).
    #[arg(long, default_value_t = 3.0)]
    pct: f64,
    #[command(flatten)]
    nuts: super::flags::NutsArgs,
    #[command(flatten)]
    switch: super::simulate::SwitchArgs,
    #[command(flatten)]
    fit: super::flags::FitArgs,
    #[command(flatten)]
    js: super::flags::JsArgs,
    #[command(flatten)]
    ingest: super::flags::IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let ingest = a.ingest.options()?;
    let (spec, fit, ks) = a.fit.options()?;
    let (prior, nuts) = a
        .nuts
        .options(0.99, a.fit.seed.seed, 1.0 / ingest.extract.rate_hz)?;
    let o = StudyOptions {
        train_pairs: if a.fit.train_pairs == 0 {
            usize::MAX / 4
        } else {
            a.fit.train_pairs
        },
        test_pairs: a.test_pairs,
        min_test_s: a.min_test_s,
        spec,
        fit,
        ks,
        js: a.js.method(a.fit.seed.seed),
        score: a.switch.switch_by.into(),
        pct: a.pct,
        prior,
        nuts,
        strategies: Strategy::parse_list(&a.switch.policies)?,
        runs: a.switch.runs,
        i0: a.switch.i0,
        beta: a.switch.beta,
        keep_runs: a.switch.review_runs,
        seed: a.fit.seed.seed,
        force: a.force,
        ingest,
    };
    let bars = super::Bars::new(quiet);
    let r = study(&a.inputs, &o, &a.out, &bars)?;
    print!("{}", r.text);
    println!(
        "wrote {0}/table.md, table.csv, simulation.rrd (rerun {0}/simulation.rrd), trajectories.parquet, policies/, subsets/",
        a.out.display()
    );
    Ok(())
}
