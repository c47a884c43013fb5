//! `cf-scan fit`

use std::path::PathBuf;

use cf_scan::Result;
use cf_scan::ingest::{read_input, resolve};
use cf_scan::model::{PairReservoir, choose_inputs, train};

use super::flags::FitArgs;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs (anything `cf-scan pairs` reads, or frame tables).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output model file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Read only M of the inputs, drawn (seeded) with probability proportional to their file
    /// size, and draw the training pairs from theirs: a model for a fleet's logs without
    /// reading them all (0: read every input). The inputs read are listed in the model's
    /// provenance.
    #[arg(long, default_value_t = 0, value_name = "M")]
    sample_inputs: usize,
    #[command(flatten)]
    fit: FitArgs,
    #[command(flatten)]
    ingest: super::flags::IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.ingest.options()?;
    let (spec, base, ks) = a.fit.options()?;
    let dt = 1.0 / opts.extract.rate_hz;
    let resolved = resolve(&a.inputs)?;
    let chosen = choose_inputs(&resolved.inputs, a.sample_inputs, a.fit.seed.seed)?;
    if chosen.len() < resolved.inputs.len() {
        println!(
            "reading {} of {} inputs, drawn in proportion to their size (seed {})",
            chosen.len(),
            resolved.inputs.len(),
            a.fit.seed.seed
        );
    }
    let mut reservoir = PairReservoir::new(a.fit.train_pairs, spec, dt, a.fit.seed.seed);
    let pb = super::progress(quiet, chosen.len() as u64, "reading");
    for &i in &chosen {
        let r = read_input(&resolved.inputs[i], &opts)?;
        r.pairs.iter().for_each(|p| reservoir.offer(p));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let seen = reservoir.seen();
    let pairs = reservoir.into_pairs();
    let windows: usize = pairs
        .iter()
        .map(|p| cf_scan::features::window_ends(p, &spec, dt, true).len())
        .sum();
    println!(
        "training: {} of {seen} pairs, {windows} windows of dimension {}",
        pairs.len(),
        spec.dim()
    );
    // The provenance lists what the pairs came from: the command's inputs, or the inputs read.
    let inputs: Vec<String> = if chosen.len() < resolved.inputs.len() {
        chosen
            .iter()
            .map(|&i| resolved.inputs[i].path().display().to_string())
            .collect()
    } else {
        a.inputs.iter().map(|p| p.display().to_string()).collect()
    };
    let (model, trials) = train(&pairs, spec, dt, &base, &ks, &inputs)?;
    for t in &trials {
        print_trial(t);
    }
    if ks.len() > 1 {
        println!(
            "chosen by BIC: K = {}",
            model.fit.as_ref().map_or(0, |f| f.components)
        );
    }
    model.write(&a.out)?;
    println!("wrote {}", a.out.display());
    Ok(())
}

/// One line per K tried.
pub fn print_trial(t: &cf_scan::model::Trial) {
    let rep = &t.report;
    println!(
        "K = {:2}: mean log-likelihood {:.4} nats/window, BIC {:.1}, {} EM iterations{} ({:.2} s)",
        rep.components,
        rep.mean_log_likelihood,
        rep.bic,
        rep.iterations,
        if rep.converged {
            ""
        } else {
            " (not converged)"
        },
        t.seconds
    );
}
