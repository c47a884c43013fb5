//! `cf-scan fit`

use std::path::PathBuf;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use cf_scan::features::{WindowSpec, training_windows, window_ends};
use cf_scan::ingest::{read_input, resolve};
use cf_scan::model::{FitOptions, GmrModel, Provenance, fit};
use cf_scan::pairs::Pair;
use cf_scan::{Error, Result};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs (anything `cf-scan pairs` reads, or frame tables).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output model file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Mixture components K, or `auto` to choose K by BIC over --k-range.
    #[arg(long, default_value = "6")]
    components: String,
    /// Range of K tried by `--components auto`.
    #[arg(long, default_value = "2..=10")]
    k_range: String,
    /// Randomly chosen training pairs (seeded); 0 = all.
    #[arg(long, default_value_t = 200)]
    train_pairs: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// k-means++ + EM restarts; the best log-likelihood is kept.
    #[arg(long, default_value_t = 3)]
    n_init: usize,
    #[arg(long, default_value_t = 300)]
    max_iter: usize,
    /// Convergence tolerance on the mean log-likelihood per window, nats.
    #[arg(long, default_value_t = 1e-4)]
    tol: f64,
    /// Covariance floor added to the diagonal, physical units (scikit-learn's reg_covar).
    #[arg(long, default_value_t = 1e-6)]
    reg_covar: f64,
    /// History samples (t−h+1..t).
    #[arg(long, default_value_t = 5)]
    history: usize,
    /// Future samples (t+1..t+f) of follower acceleration.
    #[arg(long, default_value_t = 3)]
    future: usize,
    #[command(flatten)]
    ingest: super::pairs::IngestArgs,
}

fn parse_range(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::Usage(format!("--k-range expects A..=B, got `{s}`"));
    let (a, b) = s.split_once("..=").ok_or_else(bad)?;
    let (a, b): (usize, usize) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a == 0 || b < a {
        return Err(bad());
    }
    Ok((a, b))
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.ingest.options()?;
    let spec = WindowSpec {
        history: a.history,
        future: a.future,
    };
    if spec.history == 0 || spec.future == 0 {
        return Err(Error::Usage(
            "--history and --future must be at least 1".into(),
        ));
    }
    let dt = 1.0 / opts.extract.rate_hz;
    let resolved = resolve(&a.inputs)?;
    // Reservoir sample of pairs with at least one training window: bounded memory, seeded.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(a.seed ^ 0xF17);
    let mut reservoir: Vec<Pair> = Vec::new();
    let mut seen = 0usize;
    let pb = super::progress(quiet, resolved.inputs.len() as u64, "reading");
    for input in &resolved.inputs {
        let r = read_input(input, &opts)?;
        for p in r.pairs {
            if window_ends(&p, &spec, dt, true).is_empty() {
                continue;
            }
            seen += 1;
            if a.train_pairs == 0 || reservoir.len() < a.train_pairs {
                reservoir.push(p);
            } else {
                let j = rng.random_range(0..seen);
                if j < a.train_pairs {
                    reservoir[j] = p;
                }
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    reservoir.sort_by(|x, y| x.pair_id.cmp(&y.pair_id));
    let refs: Vec<&Pair> = reservoir.iter().collect();
    let data = training_windows(&refs, &spec, dt);
    let d = spec.dim();
    let n = data.len() / d;
    println!(
        "training: {} of {seen} pairs, {n} windows of dimension {d}",
        reservoir.len()
    );
    let base = FitOptions {
        components: 1,
        n_init: a.n_init,
        max_iter: a.max_iter,
        tol: a.tol,
        reg_covar: a.reg_covar,
        seed: a.seed,
    };
    let ks: Vec<usize> = if a.components.trim() == "auto" {
        let (lo, hi) = parse_range(&a.k_range)?;
        (lo..=hi).collect()
    } else {
        vec![a.components.trim().parse().map_err(|_| {
            Error::Usage(format!(
                "--components expects a number or `auto`, got `{}`",
                a.components
            ))
        })?]
    };
    let mut best = None;
    for k in ks.iter().copied() {
        let t = std::time::Instant::now();
        let (g, rep) = fit(
            &data,
            d,
            &FitOptions {
                components: k,
                ..base.clone()
            },
        )?;
        println!(
            "K = {k:2}: mean log-likelihood {:.4} nats/window, BIC {:.1}, {} EM iterations{} ({:.2} s)",
            rep.mean_log_likelihood,
            rep.bic,
            rep.iterations,
            if rep.converged {
                ""
            } else {
                " (not converged)"
            },
            t.elapsed().as_secs_f64()
        );
        if best
            .as_ref()
            .is_none_or(|(_, r): &(_, cf_scan::model::FitReport)| rep.bic < r.bic)
        {
            best = Some((g, rep));
        }
    }
    let (g, rep) = best.expect("at least one K");
    if ks.len() > 1 {
        println!("chosen by BIC: K = {}", rep.components);
    }
    let mut model = GmrModel::new(&g, spec, dt);
    model.fit = Some(rep);
    model.provenance = Some(Provenance {
        training_pairs: reservoir.iter().map(|p| p.pair_id.clone()).collect(),
        seed: a.seed,
        inputs: a.inputs.iter().map(|p| p.display().to_string()).collect(),
        cf_scan_version: env!("CARGO_PKG_VERSION").into(),
    });
    model.write(&a.out)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
