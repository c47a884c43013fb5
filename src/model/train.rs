//! Training a model from pairs: the seeded random choice of training pairs and the choice of K.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::{FitOptions, FitReport, Gmm, GmrModel, Provenance, fit};
use crate::features::{WindowSpec, training_windows, window_ends};
use crate::pairs::Pair;
use crate::{Error, Result};

/// A seeded uniform random choice of `n` pairs from a stream of pairs of unknown length
/// (reservoir sampling), in bounded memory. Pairs without a single training window are not
/// counted.
#[derive(Debug)]
pub struct PairReservoir {
    n: usize,
    spec: WindowSpec,
    dt: f64,
    rng: Xoshiro256PlusPlus,
    kept: Vec<Pair>,
    seen: usize,
}

impl PairReservoir {
    /// Keeps `n` pairs (0: all) with at least one window of `spec` at spacing `dt` s.
    pub fn new(n: usize, spec: WindowSpec, dt: f64, seed: u64) -> Self {
        PairReservoir {
            n,
            spec,
            dt,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xF17),
            kept: Vec::new(),
            seen: 0,
        }
    }

    /// Offers one pair.
    pub fn offer(&mut self, p: &Pair) {
        if window_ends(p, &self.spec, self.dt, true).is_empty() {
            return;
        }
        self.seen += 1;
        if self.n == 0 || self.kept.len() < self.n {
            self.kept.push(p.clone());
        } else {
            let j = self.rng.random_range(0..self.seen);
            if j < self.n {
                self.kept[j] = p.clone();
            }
        }
    }

    /// Pairs offered that had a training window.
    pub fn seen(&self) -> usize {
        self.seen
    }

    /// The chosen pairs, sorted by pair id (so the training data do not depend on input order
    /// beyond the choice itself).
    pub fn into_pairs(mut self) -> Vec<Pair> {
        self.kept.sort_by(|x, y| x.pair_id.cmp(&y.pair_id));
        self.kept
    }
}

/// One K tried by [`train`].
#[derive(Debug, Clone)]
pub struct Trial {
    pub report: FitReport,
    /// Wall time of the fit, s.
    pub seconds: f64,
}

/// Fits a mixture for every K in `ks` on the windows of `pairs` and keeps the lowest BIC.
///
/// Returns the model (physical units, with the fit report and provenance filled in) and every
/// trial in the order tried.
pub fn train(
    pairs: &[Pair],
    spec: WindowSpec,
    dt: f64,
    base: &FitOptions,
    ks: &[usize],
    inputs: &[String],
) -> Result<(GmrModel, Vec<Trial>)> {
    if ks.is_empty() {
        return Err(Error::setting(
            "components",
            "no number of components to try",
        ));
    }
    let refs: Vec<&Pair> = pairs.iter().collect();
    let data = training_windows(&refs, &spec, dt);
    let d = spec.dim();
    let mut trials = Vec::new();
    let mut best: Option<(Gmm, FitReport)> = None;
    for &k in ks {
        let t = std::time::Instant::now();
        let (g, rep) = fit(
            &data,
            d,
            &FitOptions {
                components: k,
                ..base.clone()
            },
        )?;
        trials.push(Trial {
            report: rep.clone(),
            seconds: t.elapsed().as_secs_f64(),
        });
        if best.as_ref().is_none_or(|(_, r)| rep.bic < r.bic) {
            best = Some((g, rep));
        }
    }
    let (g, rep) = best.expect("at least one K");
    let mut model = GmrModel::new(&g, spec, dt);
    model.fit = Some(rep);
    model.provenance = Some(Provenance {
        training_pairs: pairs.iter().map(|p| p.pair_id.clone()).collect(),
        seed: base.seed,
        inputs: inputs.to_vec(),
        cf_scan_version: env!("CARGO_PKG_VERSION").into(),
    });
    Ok((model, trials))
}

/// Parses the number of components: a number, or `auto` for every K of `range` (`A..=B`).
pub fn parse_components(components: &str, range: &str) -> Result<Vec<usize>> {
    if components.trim() == "auto" {
        let bad = || Error::setting("k_range", format!("expects A..=B, got `{range}`"));
        let (a, b) = range.split_once("..=").ok_or_else(bad)?;
        let (a, b): (usize, usize) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if a == 0 || b < a {
            return Err(bad());
        }
        Ok((a..=b).collect())
    } else {
        match components.trim().parse::<usize>() {
            Ok(k) if k > 0 => Ok(vec![k]),
            _ => Err(Error::setting(
                "components",
                format!("expects a positive number or `auto`, got `{components}`"),
            )),
        }
    }
}
