//! How much the scores' ranking depends on the model choices: fits the default model (K = 6,
//! 3 restarts, seed 0, 200 training pairs, as `cf-scan scan`) and one variant per choice, scores
//! every frame under each and prints, per variant, the Spearman correlation of its js with the
//! default's and the overlap of the population top-3 % frames by js (the share of the default's
//! top 3 % also in the variant's).
//!
//! Run with `cargo run --release --example sensitivity -- FRAMES.parquet` on a frame table from
//! `cf-scan pairs` (generated recordings, or the authors' highD pairs). Figures:
//! `docs/groundtruth.md`.

use std::collections::HashSet;
use std::time::Instant;

use cf_scan::features::WindowSpec;
use cf_scan::intensity::{JsMethod, Scorer, Which};
use cf_scan::model::{FitOptions, GmrModel, PairReservoir, train};
use cf_scan::pairs::{Pair, read_frames};
use cf_scan::scan::{Quiet, score_pairs};
use cf_scan::stats::spearman;

/// A frame: (pair index, frame number).
type Key = (usize, i64);
/// js of every scored frame.
type Scores = Vec<(Key, f64)>;

/// One way of fitting the model.
struct Variant {
    name: &'static str,
    /// Training pairs (None: all).
    train_pairs: Option<usize>,
    ks: Vec<usize>,
    n_init: usize,
    seed: u64,
}

fn fit(pairs: &[Pair], spec: WindowSpec, dt: f64, v: &Variant) -> GmrModel {
    let train_set: Vec<Pair> = match v.train_pairs {
        Some(n) => {
            let mut r = PairReservoir::new(n, spec, dt, v.seed);
            for p in pairs {
                r.offer(p);
            }
            r.into_pairs()
        }
        None => pairs.to_vec(),
    };
    let base = FitOptions {
        n_init: v.n_init,
        seed: v.seed,
        ..Default::default()
    };
    let (m, _) = train(&train_set, spec, dt, &base, &v.ks, &[]).expect("fit");
    m
}

/// js of every scored frame, keyed by (pair, frame), in pair order.
fn js_of(pairs: &[Pair], m: &GmrModel, dt: f64) -> Scores {
    let scorer = Scorer::for_model(m, JsMethod::default()).expect("scorer");
    let which = Which {
        js: true,
        w2: false,
    };
    let scored = score_pairs(&scorer, pairs, &m.spec(), dt, which, false, &Quiet);
    scored
        .iter()
        .enumerate()
        .flat_map(|(pi, s)| s.frame.iter().zip(&s.js).map(move |(&f, &j)| ((pi, f), j)))
        .collect()
}

/// The keys of the top `pct` % by score.
fn top(v: &[(Key, f64)], pct: f64) -> HashSet<Key> {
    let mut s: Vec<_> = v.iter().filter(|x| x.1.is_finite()).collect();
    s.sort_by(|a, b| b.1.total_cmp(&a.1));
    let n = ((pct / 100.0) * s.len() as f64).round() as usize;
    s[..n].iter().map(|x| x.0).collect()
}

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: sensitivity FRAMES.parquet");
    let pairs = read_frames(&path).expect("frame table");
    let dt = {
        let t = &pairs.first().expect("no pairs").samples.t_s;
        ((t[1] - t[0]) * 1e6).round() / 1e6
    };
    let spec = WindowSpec::default();
    let variants = [
        Variant {
            name: "default: K = 6, 3 restarts, seed 0, 200 pairs",
            train_pairs: Some(200),
            ks: vec![6],
            n_init: 3,
            seed: 0,
        },
        Variant {
            name: "K = 4",
            train_pairs: Some(200),
            ks: vec![4],
            n_init: 3,
            seed: 0,
        },
        Variant {
            name: "K = 8",
            train_pairs: Some(200),
            ks: vec![8],
            n_init: 3,
            seed: 0,
        },
        Variant {
            name: "K by BIC (2..=10)",
            train_pairs: Some(200),
            ks: (2..=10).collect(),
            n_init: 3,
            seed: 0,
        },
        Variant {
            name: "5 restarts",
            train_pairs: Some(200),
            ks: vec![6],
            n_init: 5,
            seed: 0,
        },
        Variant {
            name: "seed 1 (training pairs and EM)",
            train_pairs: Some(200),
            ks: vec![6],
            n_init: 3,
            seed: 1,
        },
        Variant {
            name: "all training pairs",
            train_pairs: None,
            ks: vec![6],
            n_init: 3,
            seed: 0,
        },
    ];
    println!("{path}: {} pairs, {:.2} s period", pairs.len(), dt);
    println!("\n| model | K | Spearman js vs default | top-3 % overlap | fit + score s |");
    println!("|---|---|---|---|---|");
    let mut base: Option<(Scores, HashSet<Key>)> = None;
    for v in &variants {
        let t = Instant::now();
        let m = fit(&pairs, spec, dt, v);
        let js = js_of(&pairs, &m, dt);
        let secs = t.elapsed().as_secs_f64();
        let k = m.weights.len();
        let t3 = top(&js, 3.0);
        match &base {
            None => {
                println!("| {} | {k} | 1 | 1 | {secs:.1} |", v.name);
                base = Some((js, t3));
            }
            Some((b, bt3)) => {
                assert_eq!(b.len(), js.len(), "the same frames are scored");
                let (x, y): (Vec<f64>, Vec<f64>) = b
                    .iter()
                    .zip(&js)
                    .filter(|(p, q)| p.1.is_finite() && q.1.is_finite())
                    .map(|(p, q)| (p.1, q.1))
                    .unzip();
                let overlap = bt3.intersection(&t3).count() as f64 / bt3.len().max(1) as f64;
                println!(
                    "| {} | {k} | {:.3} | {:.3} | {secs:.1} |",
                    v.name,
                    spearman(&x, &y),
                    overlap
                );
            }
        }
    }
}
