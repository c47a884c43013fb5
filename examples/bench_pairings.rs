//! Benchmark: scoring speed and JS accuracy for every pairing of model and data.
//!
//! `cargo run --release --example bench_pairings [-- [--seeds 1,2,3,4,5] [--minutes M]
//!  [--real DIR] [--every N] [--mc N] [--passes P]]`
//!
//! Datasets: one generated recording of `--minutes` (default 5) per seed of `--seeds`
//! (default 1–5), and with `--real DIR` (for example `../shared/data/real`) the authors' highD
//! pairs (`DIR/highd-bayes-idm-pairs/pairs_long.csv`) and the OpenACC AstaZero pairs
//! (`DIR/openacc-astazero-pairs`); a `--real` directory without them is an error. A model is
//! fitted on each dataset as `cf-scan fit` fits it by default (200 training pairs drawn with
//! seed 0, K = 6, 3 restarts), and each model is applied to each dataset:
//!
//! - speed: js + w2 for every frame with a full history, on one thread, the best of
//!   `--passes` (default 3) passes, in frames/s (scoring alone: no reading or writing);
//! - accuracy: the default JS estimator on every `--every`-th frame (default 8) against the
//!   audit's reference (`intensity::audit`: the 16-node rule and quasi-Monte Carlo where they
//!   agree, bounded Monte Carlo with `--mc` draws, default 10⁶, where they do not), as the
//!   worst error in units of the bound max(0.002 nats, 2 %) and the frames over it;
//!   `--every 0` skips the audit (speed only).
//!
//! Prints one row per pairing and exits with status 1 when a frame of any pairing is over the
//! bound (after printing every row).

use std::path::PathBuf;
use std::time::Instant;

use cf_scan::features::{WindowSpec, window_ends, write_cond};
use cf_scan::ingest::{IngestOptions, read_input, resolve};
use cf_scan::intensity::audit::audit_js;
use cf_scan::intensity::{JsMethod, Scorer, Which};
use cf_scan::model::{FitOptions, GmrModel, PairReservoir, train};
use cf_scan::pairs::Pair;

struct Dataset {
    name: String,
    pairs: Vec<Pair>,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("bench_pairings: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut take = |flag: &str| -> Result<Option<String>, String> {
        match args.iter().position(|a| a == flag) {
            Some(i) if i + 1 < args.len() => {
                let v = args.remove(i + 1);
                args.remove(i);
                Ok(Some(v))
            }
            Some(_) => Err(format!("{flag} needs a value")),
            None => Ok(None),
        }
    };
    let num = |v: Option<String>, flag: &str, default: usize| -> Result<usize, String> {
        v.map_or(Ok(default), |v| {
            v.parse().map_err(|_| format!("{flag}: not a count: {v}"))
        })
    };
    let seeds: Vec<u64> = take("--seeds")?
        .unwrap_or_else(|| "1,2,3,4,5".into())
        .split(',')
        .map(|s| s.trim().parse().map_err(|_| format!("--seeds: `{s}`")))
        .collect::<Result<_, _>>()?;
    let minutes: f64 = take("--minutes")?.map_or(Ok(5.0), |v| {
        v.parse().map_err(|_| format!("--minutes: `{v}`"))
    })?;
    let real = take("--real")?.map(PathBuf::from);
    let every = num(take("--every")?, "--every", 8)?;
    let mc = num(take("--mc")?, "--mc", 1_000_000)?;
    let passes = num(take("--passes")?, "--passes", 3)?.max(1);
    if let Some(a) = args.first() {
        return Err(format!("unknown argument `{a}`"));
    }

    // Removed when dropped, also when the bench fails.
    let scratch = tempfile::Builder::new()
        .prefix("cf-scan-bench-pairings-")
        .tempdir()
        .map_err(|e| format!("temporary directory: {e}"))?;
    let mut data: Vec<Dataset> = Vec::new();
    for &seed in &seeds {
        let dir = scratch.path().join(format!("synth-{seed}"));
        let o = cf_scan::synth::SynthOptions {
            minutes,
            seed,
            ..Default::default()
        };
        cf_scan::synth::generate(&dir, &o, |_| {}).map_err(|e| e.to_string())?;
        data.push(Dataset {
            name: format!("gen{seed}"),
            pairs: read(&[dir])?,
        });
    }
    if let Some(r) = &real {
        for (name, path) in [
            (
                "highD",
                r.join("highd-bayes-idm-pairs").join("pairs_long.csv"),
            ),
            ("OpenACC", r.join("openacc-astazero-pairs")),
        ] {
            if !path.exists() {
                return Err(format!("--real: {} is missing", path.display()));
            }
            data.push(Dataset {
                name: name.into(),
                pairs: read(&[path])?,
            });
        }
    }

    // One model per dataset, fitted as `cf-scan fit` fits by default.
    let spec = WindowSpec::default();
    let dt = 0.2;
    let mut models: Vec<(String, GmrModel)> = Vec::new();
    for d in &data {
        let mut reservoir = PairReservoir::new(200, spec, dt, 0);
        d.pairs.iter().for_each(|p| reservoir.offer(p));
        let train_pairs = reservoir.into_pairs();
        let t = Instant::now();
        let (m, _) = train(
            &train_pairs,
            spec,
            dt,
            &FitOptions::default(),
            &[6],
            std::slice::from_ref(&d.name),
        )
        .map_err(|e| format!("fit on {}: {e}", d.name))?;
        eprintln!("model of {}: {:.1} s", d.name, t.elapsed().as_secs_f64());
        models.push((d.name.clone(), m));
    }

    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| e.to_string())?;
    let audit = if every == 0 {
        "no JS accuracy audit".to_string()
    } else {
        format!("JS accuracy (1 in {every} frames, bound max(0.002 nats, 2 %))")
    };
    println!(
        "scoring (js + w2, default estimator, one thread, best of {passes}) and {audit} for \
         each model × data"
    );
    println!("| model | data | frames | frames/s | audited | worst / bound | over the bound |");
    println!("|---|---|---|---|---|---|---|");
    let mut failed = 0usize;
    for (mname, m) in &models {
        let scorer = Scorer::for_model(m, JsMethod::default()).map_err(|e| e.to_string())?;
        let g = m.gmm().map_err(|e| e.to_string())?;
        for d in &data {
            let which = Which { js: true, w2: true };
            let mut best = f64::INFINITY;
            let mut frames = 0;
            for _ in 0..passes {
                let t = Instant::now();
                let s = one.install(|| {
                    cf_scan::scan::score_pairs(
                        &scorer,
                        &d.pairs,
                        &m.spec(),
                        m.dt_s,
                        which,
                        false,
                        &cf_scan::scan::Quiet,
                    )
                });
                best = best.min(t.elapsed().as_secs_f64());
                frames = s.iter().map(|p| p.js.len()).sum::<usize>();
            }
            if every == 0 {
                println!(
                    "| {mname} | {} | {frames} | {:.0} | - | - | - |",
                    d.name,
                    frames as f64 / best
                );
                continue;
            }
            let conds = conditioning(&d.pairs, m, every);
            let a = audit_js(
                &g,
                m.spec().cond_dim(),
                m.blocks.s_lead,
                m.blocks.a_future,
                JsMethod::default(),
                &conds,
                mc,
            )
            .map_err(|e| e.to_string())?;
            failed += a.misses.len();
            let worst = a.misses.first().map_or(String::new(), |w| {
                format!(" (worst: {:.4} against {:.4})", w.estimate, w.reference)
            });
            println!(
                "| {mname} | {} | {frames} | {:.0} | {} | {:.3} | {}{worst} |",
                d.name,
                frames as f64 / best,
                a.frames,
                a.worst_ratio,
                a.misses.len()
            );
        }
    }
    if failed > 0 {
        eprintln!("bench_pairings: {failed} audited frames over the bound");
        std::process::exit(1);
    }
    Ok(())
}

/// The pairs of `inputs`, read with the default options.
fn read(inputs: &[PathBuf]) -> Result<Vec<Pair>, String> {
    let resolved = resolve(inputs).map_err(|e| e.to_string())?;
    let mut pairs = Vec::new();
    for i in &resolved.inputs {
        let r = read_input(i, &IngestOptions::default()).map_err(|e| e.to_string())?;
        pairs.extend(r.pairs);
    }
    Ok(pairs)
}

/// The conditioning vectors of every `every`-th frame with a full history (model order).
fn conditioning(pairs: &[Pair], m: &GmrModel, every: usize) -> Vec<f64> {
    let spec = m.spec();
    let mut x = vec![0.0; spec.cond_dim()];
    let mut out = Vec::new();
    let mut n = 0usize;
    for p in pairs {
        for i in window_ends(p, &spec, m.dt_s, false) {
            write_cond(p, &spec, i, &mut x);
            if x.iter().all(|v| v.is_finite()) {
                if n.is_multiple_of(every) {
                    out.extend_from_slice(&x);
                }
                n += 1;
            }
        }
    }
    out
}
