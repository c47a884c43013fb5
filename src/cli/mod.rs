//! Command-line parsing and dispatch; one file per subcommand.

mod fit;
mod inspect;
mod pairs;
mod score;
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
    /// Generate synthetic highD recordings (with a ground-truth sidecar).
    Synth(synth::Args),
    /// Extract car-following pairs into the canonical frame table (Parquet).
    Pairs(pairs::Args),
    /// Fit the joint Gaussian mixture of the intensity model.
    Fit(fit::Args),
    /// Score every frame: Jensen-Shannon and mixture-Wasserstein interaction intensity.
    Score(score::Args),
    /// Describe inputs: highD recordings and meta files, pair tables, frame tables.
    Inspect(inspect::Args),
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

pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Synth(a) => synth::run(a, cli.quiet),
        Command::Pairs(a) => pairs::run(a, cli.quiet),
        Command::Inspect(a) => inspect::run(a),
        Command::Fit(a) => fit::run(a, cli.quiet),
        Command::Score(a) => score::run(a, cli.quiet),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cf-scan: error: {e}");
            ExitCode::FAILURE
        }
    }
}
