//! `cf-scan simulate`: closed-loop simulation of calibrated policies with online switching.

use std::path::PathBuf;

use cf_scan::control::policy::Policy;
use cf_scan::control::simulate::{
    Policies, Score, SimOptions, Strategy, simulate_pair, switch_params,
};
use cf_scan::ingest::{read_input, resolve};
use cf_scan::intensity::Scorer;
use cf_scan::io::Staging;
use cf_scan::model::GmrModel;
use cf_scan::pairs::Pair;
use cf_scan::report::review::path_safe;
use cf_scan::{Error, Result};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ScoreArg {
    Js,
    W2,
}

impl From<ScoreArg> for Score {
    fn from(s: ScoreArg) -> Score {
        match s {
            ScoreArg::Js => Score::Js,
            ScoreArg::W2 => Score::W2,
        }
    }
}

/// Switching and run options shared by `simulate` and `study`.
#[derive(Debug, Clone, clap::Args)]
pub struct SwitchArgs {
    /// Policies to simulate (any of int, non, rand, hard, soft).
    #[arg(long, default_value = "int,non,rand,hard,soft")]
    pub policies: String,
    /// Runs per pair and policy, each with one posterior draw.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// Intensity that drives the switching (in `study` also the one the subsets are sampled by).
    #[arg(long = "switch-by", value_enum, default_value_t = ScoreArg::Js)]
    pub switch_by: ScoreArg,
    /// Switching threshold I0 [unit of the score]; default: the interactive sampling threshold
    /// of π_int's calibration rows (recorded in its policy file).
    #[arg(long)]
    pub i0: Option<f64>,
    /// Width β of the soft switch ψ = sigmoid((I − I0)/β) [unit of the score]; default I0/4.
    #[arg(long)]
    pub beta: Option<f64>,
    /// Runs per policy and pair written to the recording.
    #[arg(long, default_value_t = 1)]
    pub review_runs: usize,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inputs holding the pairs (a frame table from `cf-scan pairs`/`scan`, or anything
    /// `cf-scan pairs` reads).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Pairs to simulate (ids as in the frame table; repeat or separate by commas). Default:
    /// every pair, or with --policy-dir every pair that has policies there.
    #[arg(long = "pair", visible_alias = "pairs", value_delimiter = ',')]
    pairs: Vec<String>,
    /// The intensity model (model.json from `fit`, `scan` or `study`).
    #[arg(long)]
    model: PathBuf,
    /// Policy file of π_int (from `calibrate`), used for every pair.
    #[arg(long)]
    int: Option<PathBuf>,
    /// Policy file of π_non.
    #[arg(long)]
    non: Option<PathBuf>,
    /// Policy file of π_rand.
    #[arg(long)]
    rand: Option<PathBuf>,
    /// Per-pair policies as `study` writes them: DIR/<pair>/{int,non,rand}.json (pair ids
    /// made path-safe); --int/--non/--rand override.
    #[arg(long)]
    policy_dir: Option<PathBuf>,
    #[command(flatten)]
    switch: SwitchArgs,

    #[command(flatten)]
    seed: super::flags::SeedArg,
    /// Output directory: table.md, table.csv, simulation.rrd, simulation.json.
    #[arg(long)]
    out: PathBuf,
    /// Replace cf-scan's outputs in a non-empty --out.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    js: super::flags::JsArgs,
    #[command(flatten)]
    ingest: super::flags::IngestArgs,
}

struct PairPolicies {
    int: Policy,
    non: Policy,
    rand: Policy,
}

fn load_policies(a: &Args, pair: &str, needed: &[Strategy]) -> Result<PairPolicies> {
    let need = |k: &str| {
        needed.iter().any(|s| match k {
            "int" => matches!(s, Strategy::Int | Strategy::Hard | Strategy::Soft),
            "non" => matches!(s, Strategy::Non | Strategy::Hard | Strategy::Soft),
            _ => *s == Strategy::Rand,
        })
    };
    let file = |k: &str, explicit: &Option<PathBuf>| -> Option<PathBuf> {
        explicit.clone().or_else(|| {
            a.policy_dir
                .as_ref()
                .map(|d| d.join(path_safe(pair)).join(format!("{k}.json")))
        })
    };
    let mut got: Vec<Option<Policy>> = Vec::new();
    for (k, ex) in [("int", &a.int), ("non", &a.non), ("rand", &a.rand)] {
        match file(k, ex) {
            Some(p) if need(k) => got.push(Some(Policy::read(&p)?)),
            Some(p) if p.is_file() => got.push(Some(Policy::read(&p)?)),
            None if need(k) => {
                return Err(Error::Usage(format!(
                    "the policies asked for need π_{k}: give --{k} FILE or --policy-dir"
                )));
            }
            _ => got.push(None),
        }
    }
    // A posterior that no requested policy uses stands in for a missing one (never driven).
    let any = got.iter().flatten().next().cloned().expect("one is needed");
    let mut it = got.into_iter().map(|p| p.unwrap_or_else(|| any.clone()));
    Ok(PairPolicies {
        int: it.next().expect("3"),
        non: it.next().expect("3"),
        rand: it.next().expect("3"),
    })
}

pub fn run(a: Args, quiet: bool) -> Result<()> {
    let strategies = Strategy::parse_list(&a.switch.policies)?;
    if a.int.is_none() && a.non.is_none() && a.rand.is_none() && a.policy_dir.is_none() {
        return Err(Error::Usage(
            "give policy files (--int, --non, --rand) or --policy-dir".into(),
        ));
    }
    let model = GmrModel::read(&a.model)?;
    let opts = a.ingest.options()?;
    model.check_rate(opts.extract.rate_hz)?;
    let spec = model.spec();
    let scorer = Scorer::for_model(&model, a.js.method(a.seed.seed))
        .map_err(|e| Error::input(&a.model, e.to_string()))?;
    let mut reads: Vec<&std::path::Path> = a.inputs.iter().map(|p| p.as_path()).collect();
    reads.push(&a.model);
    reads.extend(
        [&a.int, &a.non, &a.rand, &a.policy_dir]
            .into_iter()
            .flatten()
            .map(|p| p.as_path()),
    );
    let staging = Staging::new(&a.out, a.force, &reads)?;

    // The pairs asked for, in the order asked (or input order).
    let resolved = resolve(&a.inputs)?;
    let mut pairs: Vec<Pair> = Vec::new();
    for input in &resolved.inputs {
        for p in read_input(input, &opts)?.pairs {
            let wanted = if a.pairs.is_empty() {
                a.policy_dir
                    .as_ref()
                    .is_none_or(|d| d.join(path_safe(&p.pair_id)).is_dir() || a.int.is_some())
            } else {
                a.pairs.contains(&p.pair_id)
            };
            if wanted {
                pairs.push(p);
            }
        }
    }
    if !a.pairs.is_empty() {
        if let Some(missing) = a
            .pairs
            .iter()
            .find(|id| !pairs.iter().any(|p| &&p.pair_id == id))
        {
            return Err(Error::Usage(format!(
                "pair `{missing}` is not in the inputs ({} pairs read)",
                pairs.len()
            )));
        }
        pairs.sort_by_key(|p| a.pairs.iter().position(|id| *id == p.pair_id));
    }
    if pairs.is_empty() {
        return Err(Error::Usage("no pairs to simulate".into()));
    }
    let score: Score = a.switch.switch_by.into();
    let pb = super::progress(quiet, pairs.len() as u64, "simulating");
    let t = std::time::Instant::now();
    let mut sims = Vec::new();
    let mut steps = 0usize;
    for p in &pairs {
        let pol = load_policies(&a, &p.pair_id, &strategies)?;
        let (i0, beta) = switch_params(a.switch.i0, a.switch.beta, &pol.int, score)?;
        let o = SimOptions {
            runs: a.switch.runs,
            seed: a.seed.seed,
            i0,
            beta,
            score,
            keep_runs: a.switch.review_runs,
        };
        let pols = Policies {
            int: &pol.int,
            non: &pol.non,
            rand: &pol.rand,
        };
        let s = simulate_pair(p, &pols, &scorer, &spec, model.dt_s, &strategies, &o)?;
        steps += s.total_steps();
        sims.push(s);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let secs = t.elapsed().as_secs_f64();
    let refs: Vec<&Pair> = pairs.iter().collect();
    cf_scan::report::simulation::write_simulation(
        &staging.dir,
        &refs,
        &sims,
        score,
        "Closed-loop simulation against the human follower",
        "",
        serde_json::json!({
            "model": a.model.display().to_string(),
            "runs": a.switch.runs,
            "seed": a.seed.seed,
            "policies": strategies,
        }),
    )?;
    staging.commit()?;
    print!(
        "{}",
        cf_scan::report::table::summary_text(&sims, &strategies)
    );
    println!(
        "{} pairs × {} policies × {} runs: {steps} steps in {secs:.2} s ({:.0} steps/s)",
        sims.len(),
        strategies.len(),
        a.switch.runs,
        steps as f64 / secs.max(1e-9)
    );
    println!("wrote {}", a.out.display());
    Ok(())
}
