//! Training a model from pairs: the seeded random choice of training pairs and the choice of K.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::{FitOptions, FitReport, Gmm, GmrModel, Provenance, fit};
use crate::features::{WindowSpec, training_windows, window_ends};
use crate::ingest::Input;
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

/// A seeded choice of `m` of `inputs` (0 or `m >= inputs.len()`: all) with probability
/// proportional to the size of each input's main file in bytes, without replacement
/// (Efraimidis & Spirakis 2006: the `m` largest keys `ln(u) / size`, `u` uniform, one draw per
/// input in list order). File sizes come from the file system alone, so a model can be fitted
/// from a sample of a fleet's logs without reading the others; with pairs roughly proportional
/// to bytes, the training pairs drawn uniformly from the chosen inputs' pairs are close to a
/// uniform draw from all pairs. Returns indices into `inputs`, increasing.
pub fn choose_inputs(inputs: &[Input], m: usize, seed: u64) -> Result<Vec<usize>> {
    if m == 0 || m >= inputs.len() {
        return Ok((0..inputs.len()).collect());
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x1A9F);
    let mut keys = Vec::with_capacity(inputs.len());
    for (i, input) in inputs.iter().enumerate() {
        let p = input.path();
        let size = std::fs::metadata(p).map_err(|e| Error::io(p, e))?.len() as f64;
        // u in (0, 1]: ln(u) <= 0, and an empty file ranks last.
        let u: f64 = 1.0 - rng.random::<f64>();
        let key = if size > 0.0 {
            u.ln() / size
        } else {
            f64::NEG_INFINITY
        };
        keys.push((key, i));
    }
    keys.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut chosen: Vec<usize> = keys[..m].iter().map(|&(_, i)| i).collect();
    chosen.sort_unstable();
    Ok(chosen)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// One input drawn: each with probability size / total (the first-order inclusion
    /// probability of the Efraimidis–Spirakis draw), within 4 standard errors over 20,000 seeds;
    /// several: distinct, increasing, the same for the same seed.
    #[test]
    fn inputs_are_chosen_in_proportion_to_their_size() {
        let tmp = tempfile::tempdir().unwrap();
        let sizes = [100usize, 200, 0, 700];
        let inputs: Vec<Input> = sizes
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                let p = tmp.path().join(format!("{i}.csv"));
                std::fs::write(&p, vec![b'x'; n]).unwrap();
                Input::PairTable(p)
            })
            .collect();
        let runs = 20_000;
        let mut hits = [0usize; 4];
        for seed in 0..runs {
            let c = choose_inputs(&inputs, 1, seed).unwrap();
            hits[c[0]] += 1;
        }
        for (i, &n) in sizes.iter().enumerate() {
            let p = n as f64 / 1000.0;
            let f = hits[i] as f64 / runs as f64;
            let se = (p * (1.0 - p) / runs as f64).sqrt();
            assert!((f - p).abs() <= 4.0 * se + 1e-12, "input {i}: {f} for {p}");
        }
        let two = choose_inputs(&inputs, 2, 9).unwrap();
        assert_eq!(two, choose_inputs(&inputs, 2, 9).unwrap());
        assert!(
            two.len() == 2 && two[0] < two[1] && !two.contains(&2),
            "{two:?}"
        );
        assert_eq!(choose_inputs(&inputs, 0, 1).unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(choose_inputs(&inputs, 9, 1).unwrap(), vec![0, 1, 2, 3]);
        let gone = vec![
            Input::PairTable(tmp.path().join("missing.csv")),
            inputs[0].clone(),
        ];
        assert!(
            choose_inputs(&gone, 1, 0)
                .unwrap_err()
                .to_string()
                .contains("missing.csv")
        );
    }
}
