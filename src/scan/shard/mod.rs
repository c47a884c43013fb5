//! Sharded scans: shard `I` of `N` reads, scores and summarises its share of the inputs into a
//! partial directory ([`scan_shard`]); [`merge_parts`] reads the `N` partial directories back and
//! writes the outputs of one scan of all inputs (`docs/sharding.md`).
//!
//! **Assignment.** The inputs are resolved as a single scan resolves them (command-line order,
//! the files of a named directory sorted by name); input `i` of that list belongs to shard
//! `i mod N`. Every shard resolves the same arguments, so every shard sees the same list; a
//! digest of it goes into each partial and the merge refuses shards that saw different lists.
//!
//! **A partial directory** (`schemas/partial.md`) holds `frames.parquet` (the shard's pairs,
//! one row group per input with pairs, the frame-table schema), `scores.parquet` (the scores
//! table plus each frame's sample index, whether it may enter a subset and, for synthetic
//! recordings, its ground truth), `model.json` (the model it was
//! scored under) and `partial.json` (the manifest: shard, the run's input list digest, the
//! settings the later stages need, what reading each input gave, each pair's data-quality
//! flags and the histogram counts). Numbers are written so that they parse back to the same
//! bits (Parquet, and JSON with shortest round-trip floats), so the merge computes every figure
//! from the same values as a single run, in the same order: subsets and thresholds, including
//! population sampling, are exact, not approximated from histograms.
//!
//! Three files: this one (the shard spec and the shard run), `format.rs` (the partial
//! directory: manifest, scores table, written and read back) and `merge.rs` (the merge of all
//! shards, and of their histograms alone).

mod format;
mod merge;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::ingest::resolve;
use crate::io::Staging;
use crate::model::GmrModel;
use crate::{Error, Result};

use crate::scan::{ModelSource, Progress, ScanOptions, check_fractions, scan_part};

pub use format::{FORMAT, MANIFEST};
use format::{Manifest, Settings, digest, write_partial};
pub use merge::{merge_histograms, merge_parts};

/// What `{shard}` in an output path is replaced with: the shard's index.
pub const SHARD_PLACEHOLDER: &str = "{shard}";

/// One shard of a run split into `count` shards: inputs `i` with `i mod count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based, below `count`.
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(Error::setting(
                "shard",
                format!("shard {index} of {count}: takes I/N with 0 <= I < N"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// `I/N`, or `auto` / `auto/N` from the scheduler's environment (`env` looks a variable
    /// up): a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` (its count is the Job's
    /// `completions`, which the pod is not told: give it as `auto/N`), or a Slurm job array's
    /// `SLURM_ARRAY_TASK_ID` (the count from `auto/N`, or `SLURM_ARRAY_TASK_COUNT` when the
    /// array is `0-(N-1)`: MIN 0, MAX N-1, step 1).
    pub fn parse(spec: &str, env: impl Fn(&str) -> Option<String>) -> Result<Shard> {
        let bad = |msg: String| Error::setting("shard", msg);
        let num = |s: &str, what: &str| -> Result<usize> {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad(format!("{what} `{s}` is not a whole number")))
        };
        let (head, count) = match spec.split_once('/') {
            Some((h, n)) => (h.trim(), Some(num(n, "shard count")?)),
            None => (spec.trim(), None),
        };
        if head != "auto" {
            let count = count.ok_or_else(|| {
                bad(format!(
                    "`{spec}`: takes I/N (shard I of N, from 0), auto or auto/N"
                ))
            })?;
            return Shard::new(num(head, "shard index")?, count);
        }
        if let Some(i) = env("JOB_COMPLETION_INDEX") {
            let index = num(&i, "JOB_COMPLETION_INDEX")?;
            let count = count.ok_or_else(|| {
                bad("JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) gives the index only: give the shard count as auto/N, N the Job's completions".into())
            })?;
            return Shard::new(index, count);
        }
        if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
            // The task id is the shard: a failed task resubmitted alone (`--array=3`) is still
            // shard 3. The count comes from auto/N, or from an array 0..COUNT-1 in steps of 1.
            let index = num(&id, "SLURM_ARRAY_TASK_ID")?;
            let var = |k: &str| env(k).map(|v| num(&v, k)).transpose();
            let (min, max, step, n) = (
                var("SLURM_ARRAY_TASK_MIN")?,
                var("SLURM_ARRAY_TASK_MAX")?,
                var("SLURM_ARRAY_TASK_STEP")?,
                var("SLURM_ARRAY_TASK_COUNT")?,
            );
            let count = match (count, min, max, step, n) {
                (Some(c), ..) => c,
                (None, Some(0), Some(max), Some(1) | None, Some(n)) if max + 1 == n => n,
                _ => {
                    return Err(bad(
                        "a Slurm array task is shard SLURM_ARRAY_TASK_ID: give the shard count as auto/N (it is taken from the array only for --array=0-(N-1))".into(),
                    ));
                }
            };
            return Shard::new(index, count);
        }
        Err(bad(
            "auto: neither JOB_COMPLETION_INDEX (Kubernetes Indexed Job) nor SLURM_ARRAY_TASK_ID (Slurm job array) is set".into(),
        ))
    }

    /// Whether input `i` (its index in the run's resolved input list) belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// `out` with every `{shard}` replaced by the shard's index.
    pub fn dir(&self, out: &Path) -> PathBuf {
        let s = out.to_string_lossy();
        if s.contains(SHARD_PLACEHOLDER) {
            PathBuf::from(s.replace(SHARD_PLACEHOLDER, &self.index.to_string()))
        } else {
            out.to_path_buf()
        }
    }
}

/// What one shard did.
#[derive(Debug, Clone)]
pub struct ShardReport {
    pub shard: Shard,
    /// The partial directory written.
    pub dir: PathBuf,
    /// Inputs of the shard, and of the whole run.
    pub inputs: usize,
    pub run_inputs: usize,
    pub pairs: usize,
    pub frames: usize,
    /// Inputs that could not be read (fleet logs; the merge reports them as a scan does).
    pub failed: Vec<(String, String)>,
}

/// Shard `shard` of a scan of `inputs`: reads its inputs, scores them under the model file of
/// `opts.model` (a shard never fits: every shard must score under the same model) and writes
/// its partial directory to `shard.dir(out)`, complete or not at all.
pub fn scan_shard(
    inputs: &[PathBuf],
    shard: Shard,
    out: &Path,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<ShardReport> {
    check_fractions(&opts.fractions)?;
    let ModelSource::File(model_path) = &opts.model else {
        return Err(Error::setting(
            "model",
            "a shard scores under a model file fitted beforehand, the same for every shard",
        ));
    };
    let model = GmrModel::read(model_path)?;
    model.check_rate(opts.ingest.extract.rate_hz)?;
    let out = shard.dir(out);
    let resolved = resolve(inputs)?;
    let paths: Vec<String> = resolved
        .inputs
        .iter()
        .map(|i| i.path().display().to_string())
        .collect();
    let staging = Staging::new(&out, opts.force, &crate::scan::reads_of(inputs, opts))?;
    let dir = staging.dir.clone();
    let mine: Vec<_> = resolved
        .inputs
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .collect();
    let t = Instant::now();
    let part = scan_part(&mine, &dir.join("frames.parquet"), &model, opts, progress)?;
    let score_seconds = t.elapsed().as_secs_f64();
    model.write(&dir.join("model.json"))?;
    let manifest = Manifest {
        format: FORMAT.into(),
        cf_scan_version: env!("CARGO_PKG_VERSION").into(),
        shard,
        run_inputs: paths.len(),
        run_inputs_digest: digest(&paths),
        command_inputs: inputs.to_vec(),
        skipped: resolved.skipped.clone(),
        model_from: format!("read from {}", model_path.display()),
        settings: Settings::of(opts),
        score_seconds,
        inputs: Vec::new(),
        histograms: part
            .hist
            .groups
            .iter()
            .map(|(g, h)| (g.clone(), h.clone()))
            .collect(),
    };
    let report = write_partial(&dir, &part, manifest, &out)?;
    staging.commit()?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shard_specs_and_scheduler_variables() {
        let none = env(&[]);
        assert_eq!(
            Shard::parse("2/5", &none).unwrap(),
            Shard { index: 2, count: 5 }
        );
        assert!(Shard::parse("5/5", &none).is_err());
        assert!(Shard::parse("0/0", &none).is_err());
        assert!(Shard::parse("3", &none).is_err());
        assert!(
            Shard::parse("auto", &none)
                .unwrap_err()
                .to_string()
                .contains("JOB_COMPLETION_INDEX")
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(
            Shard::parse("auto/4", &k8s).unwrap(),
            Shard { index: 3, count: 4 }
        );
        assert!(Shard::parse("auto", &k8s).is_err());
        assert!(Shard::parse("auto/3", &k8s).is_err());
        // --array=0-4: the count from the array.
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert_eq!(
            Shard::parse("auto", &slurm).unwrap(),
            Shard { index: 3, count: 5 }
        );
        assert_eq!(
            Shard::parse("auto/5", &slurm).unwrap(),
            Shard { index: 3, count: 5 }
        );
        // Task 3 resubmitted alone (--array=3): still shard 3, of the N given.
        let again = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
        ]);
        assert_eq!(
            Shard::parse("auto/5", &again).unwrap(),
            Shard { index: 3, count: 5 }
        );
        assert!(
            Shard::parse("auto", &again)
                .unwrap_err()
                .to_string()
                .contains("auto/N")
        );
        assert!(Shard::parse("auto/3", &again).is_err());
        let s = Shard { index: 1, count: 3 };
        assert_eq!(
            (0..7).filter(|&i| s.owns(i)).collect::<Vec<_>>(),
            vec![1, 4]
        );
        assert_eq!(s.dir(Path::new("parts/{shard}")), PathBuf::from("parts/1"));
        assert_eq!(s.dir(Path::new("parts/x")), PathBuf::from("parts/x"));
    }
}
