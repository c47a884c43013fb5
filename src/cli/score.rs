//! `cf-scan score`

use std::path::PathBuf;
use std::time::Instant;

use cf_scan::ingest::{Input, resolve};
use cf_scan::intensity::table::{scores_batch, scores_schema};
use cf_scan::intensity::{Scorer, Which};
use cf_scan::io::BatchWriter;
use cf_scan::model::GmrModel;
use cf_scan::scan::{BadInput, read_inputs, score_pairs};
use cf_scan::{Error, Result};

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
    js: super::flags::JsArgs,
    #[command(flatten)]
    seed: super::flags::SeedArg,
    /// Scores to compute, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "js,w2")]
    scores: Vec<String>,
    /// Also write the conditioning vector of every frame (`cond`).
    #[arg(long)]
    emit_features: bool,
    #[command(flatten)]
    ingest: super::flags::IngestArgs,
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
    let method = a.js.method(a.seed.seed);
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
