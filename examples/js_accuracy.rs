//! Accuracy audit of the default JS estimator on real frames: every scored frame (or every
//! `--every`-th) against the 16-node tensor Gauss–Hermite rule and a quasi-Monte Carlo rule
//! (8,192 Sobol points per component), and against bounded Monte Carlo with `--mc` draws
//! (default 10⁶) where the three do not all agree to half the bound max(0.002 nats, 2 %)
//! (`intensity::audit`). Exits with status 1 when a frame is off by more than the bound.
//!
//! `cargo run --release --example js_accuracy -- INPUTS... --model MODEL.json [--every N] [--mc N] [--show N]`
//! (`--show`: how many of the worst frames over the bound to list, default 10)
//! (INPUTS: anything `cf-scan score` reads, e.g. a frame table written by `cf-scan pairs`).

use cf_scan::features::{window_ends, write_cond};
use cf_scan::ingest::{IngestOptions, read_input, resolve};
use cf_scan::intensity::JsMethod;
use cf_scan::intensity::audit::audit_js;
use cf_scan::model::GmrModel;

fn main() {
    if let Err(e) = run() {
        eprintln!("js_accuracy: {e}");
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
    let model_path = take("--model")?.ok_or("--model MODEL.json is required")?;
    let every: usize = take("--every")?
        .map(|v| v.parse().map_err(|_| format!("--every: not a count: {v}")))
        .transpose()?
        .unwrap_or(1)
        .max(1);
    let mc: usize = take("--mc")?
        .map(|v| v.parse().map_err(|_| format!("--mc: not a count: {v}")))
        .transpose()?
        .unwrap_or(1_000_000);
    let show: usize = take("--show")?
        .map(|v| v.parse().map_err(|_| format!("--show: not a count: {v}")))
        .transpose()?
        .unwrap_or(10);
    if args.is_empty() {
        return Err("no inputs (frame tables, pair tables or highD recordings)".into());
    }
    let model = GmrModel::read(std::path::Path::new(&model_path)).map_err(|e| e.to_string())?;
    let spec = model.spec();
    let g = model.gmm().map_err(|e| e.to_string())?;
    let inputs: Vec<std::path::PathBuf> = args.iter().map(Into::into).collect();
    let resolved = resolve(&inputs).map_err(|e| e.to_string())?;
    let mut conds = Vec::new();
    let mut n = 0usize;
    for input in &resolved.inputs {
        let read = read_input(input, &IngestOptions::default()).map_err(|e| e.to_string())?;
        for p in &read.pairs {
            let mut x = vec![0.0; spec.cond_dim()];
            for i in window_ends(p, &spec, model.dt_s, false) {
                write_cond(p, &spec, i, &mut x);
                if x.iter().all(|v| v.is_finite()) {
                    if n.is_multiple_of(every) {
                        conds.extend_from_slice(&x);
                    }
                    n += 1;
                }
            }
        }
    }
    if conds.is_empty() {
        return Err("the inputs have no frame with a full history".into());
    }
    let t = std::time::Instant::now();
    let a = audit_js(
        &g,
        spec.cond_dim(),
        model.blocks.s_lead,
        model.blocks.a_future,
        JsMethod::default(),
        &conds,
        mc,
    )
    .map_err(|e| e.to_string())?;
    let which = if every == 1 {
        "every frame".to_string()
    } else {
        format!("1 in {every} of {n}")
    };
    println!(
        "JS accuracy of the default estimator: {} frames ({which}), {} checked by Monte Carlo \
         ({mc} draws); largest JS {:.4} nats",
        a.frames, a.checked_by_mc, a.max_js
    );
    println!(
        "  error / max(0.002, 2 %): worst {:.3}, mean {:.4}; {} frames over the bound ({:.2} s)",
        a.worst_ratio,
        a.mean_ratio,
        a.misses.len(),
        t.elapsed().as_secs_f64()
    );
    for m in a.misses.iter().take(show) {
        println!(
            "  frame {:6}: default {:.5}, 16-node {:.5}, quasi-MC {:.5}, reference {:.5} ({:.2} x the bound)",
            m.frame,
            m.estimate,
            m.high_order,
            m.qmc,
            m.reference,
            m.ratio()
        );
    }
    if !a.misses.is_empty() {
        std::process::exit(1);
    }
    Ok(())
}
