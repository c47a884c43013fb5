//! Benchmark: the rank statistics of a scan's statistics stage on columns of a whole-highD
//! size.
//!
//! `cargo run --release --example bench_stats [-- --frames N]`
//!
//! Makes three columns of `--frames` values (default 16,000,000, about the frames of a scan of
//! 60 recordings of 16.5 minutes): js-like scores with ties at 0, w2-like scores and a
//! ground-truth influence with a fifth of zeros, and times what `scan::findings::statistics`
//! runs on them: the doubled ranks of js and w2 and their Spearman correlation, the sorts of
//! both columns, the Spearman correlations of each with the influence (its ranks once) and
//! the ROC AUC of js for the top influence decile. Prints the time of each step and the total.

use std::time::Instant;

use cf_scan::stats;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::slice::ParallelSliceMut;

fn main() {
    let mut args = std::env::args().skip(1);
    let mut frames = 16_000_000usize;
    while let Some(a) = args.next() {
        match (a.as_str(), args.next()) {
            ("--frames", Some(v)) => match v.parse() {
                Ok(n) => frames = n,
                Err(_) => fail(&format!("--frames: not a count: {v}")),
            },
            _ => fail(&format!("unknown argument `{a}`")),
        }
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let infl: Vec<f64> = (0..frames)
        .map(|_| {
            let u: f64 = rng.random();
            if u < 0.2 { 0.0 } else { u * u }
        })
        .collect();
    let js: Vec<f64> = infl
        .iter()
        .map(|&x| {
            let n: f64 = rng.random();
            if x == 0.0 && n < 0.5 {
                0.0
            } else {
                0.3 * x + 0.05 * n
            }
        })
        .collect();
    let w2: Vec<f64> = js
        .iter()
        .map(|&j| j.sqrt() + 0.01 * rng.random::<f64>())
        .collect();
    println!(
        "{frames} frames, {} rayon threads",
        rayon::current_num_threads()
    );
    let total = Instant::now();
    let step =
        |what: &str, t: Instant| println!("  {what:<34} {:>7.2} s", t.elapsed().as_secs_f64());

    let t = Instant::now();
    let rho = match (stats::doubled_ranks(&js), stats::doubled_ranks(&w2)) {
        (Some(a), Some(b)) => stats::spearman_doubled(&a, &b),
        _ => fail("columns too long for doubled ranks"),
    };
    step("ranks of js and w2, Spearman", t);
    let t = Instant::now();
    for col in [&js, &w2] {
        let mut v = col.clone();
        v.par_sort_unstable_by(f64::total_cmp);
        std::hint::black_box(stats::quantile_sorted(&v, 0.9));
    }
    step("sorts of js and w2", t);
    let t = Instant::now();
    let Some(rank_infl) = stats::doubled_ranks(&infl) else {
        fail("columns too long for doubled ranks")
    };
    let with_infl = |x: &[f64]| match stats::doubled_ranks(x) {
        Some(r) => stats::spearman_doubled(&r, &rank_infl),
        None => fail("columns too long for doubled ranks"),
    };
    let (s_js, s_w2) = (with_infl(&js), with_infl(&w2));
    step("Spearman of js and w2 with influence", t);
    let t = Instant::now();
    let mut sorted = infl.clone();
    sorted.par_sort_unstable_by(f64::total_cmp);
    let top = stats::quantile_sorted(&sorted, 0.9);
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    for (&x, &j) in infl.iter().zip(&js) {
        if x >= top && x > 0.0 {
            pos.push(j)
        } else {
            neg.push(j)
        }
    }
    let auc_js = stats::roc_auc(&pos, &neg);
    step("ROC AUC of js (top influence decile)", t);
    println!(
        "total {:.2} s (rho {rho:.4}, Spearman with influence {s_js:.4} / {s_w2:.4}, AUC {auc_js:.4})",
        total.elapsed().as_secs_f64()
    );
}

fn fail(msg: &str) -> ! {
    eprintln!("bench_stats: {msg}");
    std::process::exit(2);
}
