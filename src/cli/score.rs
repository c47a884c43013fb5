//! `cf-scan score`

use std::path::PathBuf;
use std::time::Instant;

use cf_scan::ingest::{Input, resolve};
use cf_scan::intensity::table::{scores_batch, scores_schema};
use cf_scan::intensity::{JsMethod, Scorer, Which};
use cf_scan::io::BatchWriter;
use cf_scan::model::GmrModel;
use cf_scan::scan::{BadInput, read_inputs, score_pairs};
use cf_scan::{Error, Result};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum JsArg {
    /// Tensor Gauss–Hermite quadrature (deterministic).
    Quad,
    /// Monte Carlo as in the study (seeded).
    Mc,
}

/// Options of the Jensen–Shannon estimator, shared by `score` and `scan`.
#[derive(Debug, Clone, clap::Args)]
pub struct JsArgs {
    /// JS estimator.
    #[arg(long, value_enum, default_value_t = JsArg::Quad)]
    js: JsArg,
    /// Quadrature nodes per dimension per component (refined per frame unless --no-refine).
    #[arg(long, default_value_t = 4)]
    js_nodes: usize,
    /// Quadrature without the per-frame accuracy check and refinement.
    #[arg(long)]
    no_refine: bool,
    /// Monte Carlo draws per distribution per frame.
    #[arg(long, default_value_t = 256)]
    js_samples: usize,
}

impl JsArgs {
    /// The estimator; `seed` seeds Monte Carlo.
    pub fn method(&self, seed: u64) -> JsMethod {
        match self.js {
            JsArg::Quad => JsMethod::Quadrature {
                nodes: self.js_nodes.max(1),
                adaptive: !self.no_refine,
            },
            JsArg::Mc => JsMethod::MonteCarlo {
                samples: self.js_samples.max(1),
                seed,
            },
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs (anything `cf-scan pairs` reads, or frame tables).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Model file written by `cf-scan fit`.
    #[arg(long)]
    model: PathBuf,
    /// Output scores table (Parquet).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    js: JsArgs,
    /// Seed of the Monte Carlo estimator.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scores to compute, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "js,w2")]
    scores: Vec<String>,
    /// Also write the conditioning vector of every frame (`cond`).
    #[arg(long)]
    emit_features: bool,
    #[command(flatten)]
    ingest: super::pairs::IngestArgs,
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.ingest.options()?;
    let model = GmrModel::read(&a.model)?;
    let spec = model.spec();
    model.check_rate(opts.extract.rate_hz)?;
    let which = Which {
        js: a.scores.iter().any(|s| s == "js"),
        w2: a.scores.iter().any(|s| s == "w2"),
    };
    if !which.js && !which.w2 || a.scores.iter().any(|s| s != "js" && s != "w2") {
        return Err(Error::Usage("--scores takes js, w2 or js,w2".into()));
    }
    let method = a.js.method(a.seed);
    let scorer =
        Scorer::for_model(&model, method).map_err(|e| Error::input(&a.model, e.to_string()))?;
    let resolved = resolve(&a.inputs)?;
    let mut writer = BatchWriter::create(&a.out, scores_schema(a.emit_features))?;
    let bars = super::Bars::new(quiet);
    let none = cf_scan::scan::Quiet;
    let t0 = Instant::now();
    let (mut frames, mut pairs) = (0usize, 0usize);
    let indexed: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    read_inputs(&indexed, &opts, BadInput::Fail, &bars, |input_pairs| {
        let scored = score_pairs(
            &scorer,
            input_pairs,
            &spec,
            model.dt_s,
            which,
            a.emit_features,
            &none,
        );
        frames += scored.iter().map(|s| s.frame.len()).sum::<usize>();
        pairs += scored.len();
        writer.write(&scores_batch(&scored, spec.cond_dim(), a.emit_features))
    })?;
    writer.finish()?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "scored {frames} frames of {pairs} pairs in {secs:.2} s ({:.0} frames/s, {} thread{}) -> {}",
        frames as f64 / secs,
        rayon::current_num_threads(),
        if rayon::current_num_threads() == 1 {
            ""
        } else {
            "s"
        },
        a.out.display()
    );
    Ok(())
}
