//! `cf-scan fit`

use std::path::PathBuf;

use cf_scan::features::WindowSpec;
use cf_scan::ingest::{read_input, resolve};
use cf_scan::model::{FitOptions, PairReservoir, parse_components, train};
use cf_scan::{Error, Result};

/// Model-fitting options shared by `fit` and `scan`.
#[derive(Debug, Clone, clap::Args)]
pub struct FitArgs {
    /// Mixture components K, or `auto` to choose K by BIC over --k-range.
    #[arg(long, default_value = "6")]
    pub components: String,
    /// Range of K tried by `--components auto`.
    #[arg(long, default_value = "2..=10")]
    pub k_range: String,
    /// Randomly chosen training pairs (seeded); 0 = all.
    #[arg(long, default_value_t = 200)]
    pub train_pairs: usize,
    /// Seed of the training-pair choice and of k-means++.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// k-means++ + EM restarts; the best log-likelihood is kept.
    #[arg(long, default_value_t = 3)]
    pub n_init: usize,
    #[arg(long, default_value_t = 300)]
    pub max_iter: usize,
    /// Convergence tolerance on the mean log-likelihood per window, nats.
    #[arg(long, default_value_t = 1e-4)]
    pub tol: f64,
    /// Covariance floor added to the diagonal, physical units (scikit-learn's reg_covar).
    #[arg(long, default_value_t = 1e-6)]
    pub reg_covar: f64,
    /// History samples (t−h+1..t).
    #[arg(long, default_value_t = 5)]
    pub history: usize,
    /// Future samples (t+1..t+f) of follower acceleration.
    #[arg(long, default_value_t = 3)]
    pub future: usize,
}

impl FitArgs {
    /// The window layout, EM options and the K values to try.
    pub fn options(&self) -> Result<(WindowSpec, FitOptions, Vec<usize>)> {
        let spec = WindowSpec {
            history: self.history,
            future: self.future,
        };
        if spec.history == 0 || spec.future == 0 {
            return Err(Error::Usage(
                "--history and --future must be at least 1".into(),
            ));
        }
        let base = FitOptions {
            components: 1,
            n_init: self.n_init.max(1),
            max_iter: self.max_iter,
            tol: self.tol,
            reg_covar: self.reg_covar,
            seed: self.seed,
        };
        Ok((
            spec,
            base,
            parse_components(&self.components, &self.k_range)?,
        ))
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs (anything `cf-scan pairs` reads, or frame tables).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output model file (JSON).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    fit: FitArgs,
    #[command(flatten)]
    ingest: super::pairs::IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.ingest.options()?;
    let (spec, base, ks) = a.fit.options()?;
    let dt = 1.0 / opts.extract.rate_hz;
    let resolved = resolve(&a.inputs)?;
    let mut reservoir = PairReservoir::new(a.fit.train_pairs, spec, dt, a.fit.seed);
    let pb = super::progress(quiet, resolved.inputs.len() as u64, "reading");
    for input in &resolved.inputs {
        let r = read_input(input, &opts)?;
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
    let inputs: Vec<String> = a.inputs.iter().map(|p| p.display().to_string()).collect();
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
