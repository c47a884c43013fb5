//! `cf-scan study`: the study end to end (fit, hold out, sample, calibrate, simulate, Table I).

use std::path::PathBuf;

use cf_scan::control::calibrate::{NutsOptions, Prior};
use cf_scan::control::simulate::Strategy;
use cf_scan::study::{StudyOptions, study};
use cf_scan::{Error, Result};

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
    /// NUTS chains per calibration.
    #[arg(long, default_value_t = 4)]
    chains: usize,
    /// NUTS tuning iterations per chain.
    #[arg(long, default_value_t = 1000)]
    tune: u64,
    /// NUTS kept draws per chain.
    #[arg(long, default_value_t = 1000)]
    draws: u64,
    /// NUTS target acceptance. Higher than `calibrate`'s 0.9: per-pair posteriors from a few
    /// rows (3 % of a 50 s pair is 8) have funnel-shaped tails in σ where 0.9 diverges on
    /// most pairs; 0.99 removes nearly all divergences at about twice the cost.
    #[arg(long, default_value_t = 0.99)]
    target_accept: f64,
    /// Prior sd of log θ (all five IDM parameters).
    #[arg(long, default_value_t = 1.0)]
    prior_sd: f64,
    #[command(flatten)]
    switch: super::simulate::SwitchArgs,
    #[command(flatten)]
    fit: super::fit::FitArgs,
    #[command(flatten)]
    js: super::score::JsArgs,
    #[command(flatten)]
    ingest: super::pairs::IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let ingest = a.ingest.options()?;
    let (spec, fit, ks) = a.fit.options()?;
    if !(a.prior_sd > 0.0 && a.target_accept > 0.0 && a.target_accept < 1.0) {
        return Err(Error::Usage(
            "--prior-sd must be positive, --target-accept in (0, 1)".into(),
        ));
    }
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
        js: a.js.method(a.fit.seed),
        score: a.switch.switch_by.into(),
        pct: a.pct,
        prior: Prior {
            log_theta_sd: [a.prior_sd; 5],
            ..Prior::default()
        },
        nuts: NutsOptions {
            chains: a.chains.max(1),
            tune: a.tune,
            draws: a.draws.max(4),
            seed: a.fit.seed,
            target_accept: a.target_accept,
            dt: 1.0 / ingest.extract.rate_hz,
        },
        strategies: Strategy::parse_list(&a.switch.policies)?,
        runs: a.switch.runs,
        i0: a.switch.i0,
        beta: a.switch.beta,
        keep_runs: a.switch.review_runs,
        seed: a.fit.seed,
        force: a.force,
        ingest,
    };
    let bars = super::Bars::new(quiet);
    let r = study(&a.inputs, &o, &a.out, &bars)?;
    print!("{}", r.text);
    println!(
        "wrote {0}/table.md, table.csv, simulation.rrd (rerun {0}/simulation.rrd), policies/, subsets/",
        a.out.display()
    );
    Ok(())
}
