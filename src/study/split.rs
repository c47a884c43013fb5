//! The study's pairs and their split into training and test pairs.

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::control::simulate::longest_stretch;
use crate::ingest::{Input, resolve};
use crate::pairs::Pair;
use crate::scan::{BadInput, Progress, read_inputs};
use crate::{Error, Result};

use super::StudyOptions;

/// A pair's role in the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Train,
    Test,
    Unused,
}

/// Which pairs train the model and which are tested, in the seeded order of `split.csv`.
#[derive(Debug, Clone)]
pub struct Split {
    /// A seeded permutation of the pairs.
    pub order: Vec<usize>,
    pub role: Vec<Role>,
    pub train: usize,
    pub test: usize,
    /// Why the split differs from the one asked for, in words.
    pub notes: Vec<String>,
}

impl Split {
    /// The test pairs, in split order.
    pub fn test_indices(&self) -> Vec<usize> {
        self.order
            .iter()
            .copied()
            .filter(|&i| self.role[i] == Role::Test)
            .collect()
    }
}

/// Every pair of `inputs`, sorted by pair id (a fixed order whatever the order of the files).
pub fn read_pairs(
    inputs: &[std::path::PathBuf],
    o: &StudyOptions,
    progress: &dyn Progress,
) -> Result<Vec<Pair>> {
    let resolved = resolve(inputs)?;
    let mut pairs: Vec<Pair> = Vec::new();
    let indexed: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    read_inputs(&indexed, &o.ingest, BadInput::Fail, progress, |p| {
        pairs.extend_from_slice(p);
        Ok(())
    })?;
    pairs.sort_by(|a, b| a.pair_id.cmp(&b.pair_id));
    if let Some(w) = pairs.windows(2).find(|w| w[0].pair_id == w[1].pair_id) {
        return Err(Error::Data(format!(
            "pair id `{}` occurs twice in the inputs: give each source once",
            w[0].pair_id
        )));
    }
    let n = pairs.len();
    if n < 2 {
        return Err(Error::Data(format!(
            "the study needs at least 2 pairs (one to train on, one to test); the inputs hold {n}"
        )));
    }

    Ok(pairs)
}

/// Splits `pairs`: a seeded permutation; the test pairs are the first that are long enough
/// (`dt`: the sample period, s).
pub fn split(pairs: &[Pair], o: &StudyOptions, dt: f64) -> Result<Split> {
    let n = pairs.len();
    let (n_train, n_test, scaled) = if n >= o.train_pairs + o.test_pairs {
        (o.train_pairs, o.test_pairs, false)
    } else {
        let t = ((n as f64 * o.test_pairs as f64 / (o.train_pairs + o.test_pairs) as f64).round()
            as usize)
            .clamp(1, n - 1);
        (n - t, t, true)
    };
    let mut order: Vec<usize> = (0..n).collect();
    {
        use rand::RngExt;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(o.seed ^ 0x5354_5544_5953_504c);
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            order.swap(i, j);
        }
    }
    let long_enough = |p: &Pair| {
        let r = longest_stretch(&p.samples.t_s, dt);
        let dur = (r[1] - r[0]).saturating_sub(1) as f64 * dt;
        dur + 1e-9 >= o.min_test_s && r[1] - r[0] >= o.spec.history + 3
    };
    let mut role = vec![Role::Unused; n];
    let mut got_test = 0;
    for &i in &order {
        if got_test < n_test && long_enough(&pairs[i]) {
            role[i] = Role::Test;
            got_test += 1;
        }
    }
    let mut got_train = 0;
    for &i in &order {
        if role[i] == Role::Unused && got_train < n_train {
            role[i] = Role::Train;
            got_train += 1;
        }
    }
    if got_test == 0 {
        return Err(Error::setting(
            "min_test_s",
            format!(
                "no pair has an evenly spaced stretch of {} s or more to test on",
                o.min_test_s
            ),
        ));
    }
    if got_train == 0 {
        return Err(Error::Data(
            "no pairs left to fit the intensity model on".into(),
        ));
    }
    let mut notes = Vec::new();
    if scaled {
        notes.push(format!(
            "{n} pairs are fewer than the study's {} + {}: split in the same proportion into {n_train} training and {n_test} test pairs",
            o.train_pairs, o.test_pairs
        ));
    }
    if got_test < n_test {
        notes.push(format!(
            "only {got_test} pairs have a stretch of {} s or more: {got_test} test pairs instead of {n_test}",
            o.min_test_s
        ));
    }
    Ok(Split {
        order,
        role,
        train: got_train,
        test: got_test,
        notes,
    })
}
