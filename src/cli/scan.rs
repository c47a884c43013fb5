//! `cf-scan scan` (also `cf-scan <inputs...>`)

use std::path::PathBuf;

use cf_scan::Error;
use cf_scan::Result;
use cf_scan::histogram::Scale;
use cf_scan::sample::Per;
use cf_scan::scan::{
    BinOptions, By, ModelSource, ReviewChoice, ScanOptions, ScanReport, Shard, scan, scan_shard,
};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PerArg {
    /// Within each pair (trajectory), as the study samples.
    Pair,
    /// Over all frames of all pairs.
    Population,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ByArg {
    Js,
    W2,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ScaleArg {
    Linear,
    Log,
}

/// Options of a scan besides inputs and output (shared with `demo`).
#[derive(Debug, Clone, clap::Args)]
pub struct ScanArgs {
    /// Use this model (from `cf-scan fit`) instead of fitting one.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Subset sizes, percent: interactive = top p %, non-interactive = bottom p %,
    /// random = 2p % drawn uniformly.
    #[arg(long, value_delimiter = ',', default_value = "3,10,30")]
    fractions: Vec<f64>,
    /// Sample within each pair or over the whole population.
    #[arg(long, value_enum, default_value_t = PerArg::Pair)]
    per: PerArg,
    /// Score the subsets are sampled by.
    #[arg(long, value_enum, default_value_t = ByArg::Js)]
    by: ByArg,
    /// Histogram bins per score.
    #[arg(long, default_value_t = 100)]
    bins: usize,
    /// Bin spacing: linear, or log (log bins start at 1e-4 of the upper end).
    #[arg(long, value_enum, default_value_t = ScaleArg::Linear)]
    hist_scale: ScaleArg,
    /// Logarithmic count axis in the histogram PNGs.
    #[arg(long)]
    log_count: bool,
    /// js bin range LO,HI in nats (default 0,ln 2).
    #[arg(long, value_delimiter = ',', num_args = 2)]
    js_range: Option<Vec<f64>>,
    /// w2 bin range LO,HI in m/s² (default 0 to a round number above the model's standard
    /// deviation of acceleration).
    #[arg(long, value_delimiter = ',', num_args = 2)]
    w2_range: Option<Vec<f64>>,
    /// Pairs in review.rrd: N most interactive plus N random ones, or `all`.
    #[arg(long, default_value = "20")]
    review: String,
    /// Leave pairs with data-quality flags (implausible or emergency-level motion, see
    /// docs/review.md) out of review.rrd.
    #[arg(long)]
    review_exclude_flagged: bool,
    /// Write into a non-empty output directory, replacing cf-scan's outputs there.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    js: super::flags::JsArgs,
    #[command(flatten)]
    fit: super::flags::FitArgs,
    #[command(flatten)]
    ingest: super::flags::IngestArgs,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs: highD data/ directories or NN_tracks.csv files, pair tables, frame tables.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output directory (created; must be empty unless --force).
    #[arg(long, default_value = "cf-scan-out")]
    out: PathBuf,
    /// Also print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Score only shard I of N (I from 0) of the inputs: input i of the resolved list belongs
    /// to shard i mod N. `auto` takes it from a Kubernetes Indexed Job (JOB_COMPLETION_INDEX;
    /// give N as auto/N) or a Slurm job array (SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT).
    /// Needs --model; writes the shard's partial to --out (`{shard}` in it becomes I), which
    /// `cf-scan merge` turns into the outputs of one scan (docs/sharding.md).
    #[arg(long, value_name = "I/N|auto|auto/N")]
    shard: Option<String>,
    #[command(flatten)]
    scan: ScanArgs,
}

fn range(v: &Option<Vec<f64>>, what: &str) -> Result<Option<(f64, f64)>> {
    match v {
        None => Ok(None),
        Some(v) if v.len() == 2 => Ok(Some((v[0], v[1]))),
        Some(_) => Err(Error::Usage(format!("--{what} takes LO,HI"))),
    }
}

impl ScanArgs {
    pub fn options(&self) -> Result<ScanOptions> {
        let ingest = self.ingest.options()?;
        let model = match &self.model {
            Some(p) => ModelSource::File(p.clone()),
            None => {
                let (spec, options, ks) = self.fit.options()?;
                ModelSource::Fit {
                    spec,
                    options,
                    ks,
                    train_pairs: self.fit.train_pairs,
                }
            }
        };
        let review = match self.review.trim() {
            "all" => ReviewChoice::All,
            n => ReviewChoice::TopAndRandom(n.parse().map_err(|_| {
                Error::Usage(format!("--review takes a number or `all`, got `{n}`"))
            })?),
        };
        Ok(ScanOptions {
            ingest,
            model,
            js: self.js.method(self.fit.seed.seed),
            fractions: self.fractions.clone(),
            per: match self.per {
                PerArg::Pair => Per::Pair,
                PerArg::Population => Per::Population,
            },
            by: match self.by {
                ByArg::Js => By::Js,
                ByArg::W2 => By::W2,
            },
            seed: self.fit.seed.seed,
            bins: BinOptions {
                bins: self.bins,
                scale: match self.hist_scale {
                    ScaleArg::Linear => Scale::Linear,
                    ScaleArg::Log => Scale::Log,
                },
                js_range: range(&self.js_range, "js-range")?,
                w2_range: range(&self.w2_range, "w2-range")?,
                log_count: self.log_count,
            },
            review,
            review_exclude_flagged: self.review_exclude_flagged,
            force: self.force,
        })
    }
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let opts = a.scan.options()?;
    let bars = super::Bars::new(quiet);
    if let Some(spec) = &a.shard {
        let shard = Shard::parse(spec, |k| std::env::var(k).ok())?;
        let r = scan_shard(&a.inputs, shard, &a.out, &opts, &bars)?;
        println!(
            "shard {} of {}: {} of {} inputs, {} pairs, {} frames scored; partial written to {}",
            r.shard.index,
            r.shard.count,
            r.inputs,
            r.run_inputs,
            r.pairs,
            r.frames,
            r.dir.display()
        );
        for (p, e) in &r.failed {
            eprintln!("cf-scan: warning: {p} could not be read: {e}");
        }
        if !r.failed.is_empty() {
            eprintln!(
                "cf-scan: warning: {} input(s) of this shard could not be read; the merge lists them and fails as a scan would",
                r.failed.len()
            );
        }
        println!(
            "merge all {} shards with: cf-scan merge PARTS... --out DIR",
            r.shard.count
        );
        return Ok(());
    }
    let report = scan(&a.inputs, &a.out, &opts, &bars)?;
    finish(&report, &a.out, a.json)
}

/// Prints a scan's report and where its recording is; an error when inputs could not be read
/// (`scan` and `merge`).
pub fn finish(report: &ScanReport, out: &std::path::Path, json: bool) -> Result<()> {
    print_report(report, json);
    println!(
        "open the review recording with the rerun viewer 0.36: rerun {}",
        out.join("review.rrd").display()
    );
    if report.failed > 0 {
        return Err(cf_scan::Error::Usage(format!(
            "{} input(s) could not be read (listed above and in summary.json); the scan used the others",
            report.failed
        )));
    }
    Ok(())
}

pub fn print_report(r: &ScanReport, json: bool) {
    print!("{}", r.text);
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&r.summary).unwrap_or_default()
        );
    }
}
