//! Command-line parsing and dispatch; one file per subcommand.

mod calibrate;
mod convert;
mod demo;
mod fit;
mod flags;
mod inspect;
mod merge;
mod pairs;
mod scan;
mod score;
mod simulate;
mod study;
mod synth;

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// cf-scan: finds out when a driver is really reacting to the car ahead.
#[derive(Debug, Parser)]
#[command(name = "cf-scan", version, about, long_about = None)]
struct Cli {
    /// No progress bars.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: pairs, model, scores, histograms, subsets, review recording, summary
    /// (also `cf-scan <inputs...>`).
    Scan(scan::Args),
    /// Merges the partials of a sharded scan into the outputs of one scan.
    Merge(merge::Args),
    /// Generate synthetic highD recordings and scan them: the first thing to run.
    Demo(demo::Args),
    /// Generate synthetic highD recordings (with a ground-truth sidecar).
    Synth(synth::Args),
    /// Extract car-following pairs into the canonical frame table (Parquet).
    Pairs(pairs::Args),
    /// Fit the joint Gaussian mixture of the intensity model.
    Fit(fit::Args),
    /// Score every frame: Jensen-Shannon and mixture-Wasserstein interaction intensity.
    Score(score::Args),
    /// Describe inputs: highD recordings and meta files, pair tables, frame tables, MCAP logs.
    Inspect(inspect::Args),
    /// Convert highD recordings into fleet logs (MCAP, one per vehicle).
    Convert(convert::Args),
    /// Calibrate an IDM policy on a subset dataset (Bayesian, NUTS).
    Calibrate(calibrate::Args),
    /// Simulate calibrated policies in closed loop, with online interaction-aware switching.
    Simulate(simulate::Args),
    /// The study end to end: fit, hold out test pairs, sample, calibrate π_int/π_non/π_rand,
    /// simulate with switching, write Table I.
    Study(study::Args),
}

/// A progress bar over `len` items, hidden with `--quiet` or when stderr is not a terminal.
pub(crate) fn progress(quiet: bool, len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    if quiet || !std::io::stderr().is_terminal() {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    pb.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Per-stage progress bars for the library's scan.
pub(crate) struct Bars {
    quiet: bool,
    bar: std::sync::Mutex<Option<ProgressBar>>,
}

impl Bars {
    pub(crate) fn new(quiet: bool) -> Self {
        Bars {
            quiet,
            bar: std::sync::Mutex::new(None),
        }
    }
}

impl cf_scan::scan::Progress for Bars {
    fn start(&self, stage: &str, len: u64) {
        let pb = progress(self.quiet, len, stage);
        if let Ok(mut b) = self.bar.lock()
            && let Some(old) = b.replace(pb)
        {
            old.finish_and_clear();
        }
    }
    fn inc(&self, n: u64) {
        if let Ok(b) = self.bar.lock()
            && let Some(pb) = b.as_ref()
        {
            pb.inc(n);
        }
    }
    fn finish(&self) {
        if let Ok(mut b) = self.bar.lock()
            && let Some(pb) = b.take()
        {
            pb.finish_and_clear();
        }
    }
}

/// `cf-scan <inputs...>` is `cf-scan scan <inputs...>`: insert `scan` when the first argument
/// that is not an option is not a subcommand.
fn with_default_subcommand(mut args: Vec<std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    let first = args.iter().skip(1).position(|a| {
        let s = a.to_string_lossy();
        !s.starts_with('-')
    });
    if let Some(i) = first {
        let s = args[i + 1].to_string_lossy().to_string();
        let known = <Cli as clap::CommandFactory>::command()
            .get_subcommands()
            .any(|c| c.get_name() == s || c.get_all_aliases().any(|a| a == s));
        if !known && s != "help" {
            args.insert(1, "scan".into());
        }
    }
    args
}

pub fn run() -> ExitCode {
    let cli = Cli::parse_from(with_default_subcommand(std::env::args_os().collect()));
    let result = match cli.command {
        Command::Scan(a) => scan::run(a, cli.quiet),
        Command::Merge(a) => merge::run(a, cli.quiet),
        Command::Demo(a) => demo::run(a, cli.quiet),
        Command::Synth(a) => synth::run(a, cli.quiet),
        Command::Pairs(a) => pairs::run(a, cli.quiet),
        Command::Inspect(a) => inspect::run(a),
        Command::Convert(a) => convert::run(a, cli.quiet),
        Command::Calibrate(a) => calibrate::run(a, cli.quiet),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Study(a) => study::run(a, cli.quiet),
        Command::Fit(a) => fit::run(a, cli.quiet),
        Command::Score(a) => score::run(a, cli.quiet),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cf-scan: error: {}", explain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The flag of a library option (the field name in the library's options).
fn flag(setting: &str) -> String {
    match setting {
        "rate_hz" => "--rate".into(),
        "min_duration_s" => "--min-duration".into(),
        "runs" => "--runs".into(),
        s => format!("--{}", s.replace('_', "-")),
    }
}

/// A library error in the command line's terms: settings by their flags, and the flag that
/// fixes an error where one does.
fn explain(e: &cf_scan::Error) -> String {
    use cf_scan::Error as E;
    use cf_scan::error::{ControlError as C, ModelError as M};
    match e {
        E::Setting { setting, msg } => format!("{}: {msg}", flag(setting)),
        E::OutputDir { why, .. } if *why == cf_scan::io::NOT_EMPTY => {
            format!("{e} (use --force to replace cf-scan's outputs there)")
        }
        E::NoPairs(_) if e.to_string().contains("too_short") => {
            format!("{e} (try a shorter --min-duration)")
        }
        E::Model(M::LostPositiveDefiniteness { .. }) => format!("{e}; raise --reg-covar"),
        E::Model(M::RateMismatch { .. }) => format!("{e} (--rate)"),
        E::Control(C::ThresholdOfOtherScore { sampled_by, .. }) => {
            format!("{e}: give --i0 or --switch-by {sampled_by}")
        }
        E::Control(C::NoThreshold { .. }) => format!("{e}: give --i0"),
        E::Control(C::BadSwitch { .. }) => format!("{e}; give --i0/--beta"),
        E::Control(C::NoPolicies) => format!("{e} (--policies is empty)"),
        _ => e.to_string(),
    }
}
