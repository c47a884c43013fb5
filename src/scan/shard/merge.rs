//! The merge of a run's shards: [`merge_parts`] (every output of one scan) and
//! [`merge_histograms`] (the population histograms alone).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::histogram::HistogramSet;
use crate::io::Staging;
use crate::model::GmrModel;
use crate::{Error, Result};

use super::format::{MANIFEST, Manifest, histograms, read_manifest, read_partial};
use crate::scan::read::InputRead;
use crate::scan::{Progress, ScanReport, check_some_pairs, merge, summary, write_outputs};

/// Merges the partial directories of all `N` shards of one run into `out` (complete or not at
/// all): the outputs of a single scan of all the run's inputs. Every shard must be there once,
/// scored under the same model with the same settings over the same input list.
pub fn merge_parts(
    parts: &[PathBuf],
    out: &Path,
    force: bool,
    progress: &dyn Progress,
) -> Result<ScanReport> {
    let t_all = Instant::now();
    let first = parts
        .first()
        .ok_or_else(|| Error::Data("no shard's partial to merge".into()))?;
    // The output directory is checked before the partials are read.
    let staging = Staging::new(
        out,
        force,
        &parts.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    )?;
    let model_path = first.join("model.json");
    let model_bytes = std::fs::read(&model_path).map_err(|e| Error::io(&model_path, e))?;
    let model = GmrModel::read(&model_path)?;
    let mut manifests: Vec<Manifest> = Vec::with_capacity(parts.len());
    let mut partials = Vec::with_capacity(parts.len());
    let mut by_index: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    let mut score_seconds = 0.0;
    for dir in parts {
        let mp = dir.join("model.json");
        let bytes = std::fs::read(&mp).map_err(|e| Error::io(&mp, e))?;
        if bytes != model_bytes {
            return Err(Error::input(
                &mp,
                format!(
                    "scored under another model than {} (every shard must use the same model file)",
                    model_path.display()
                ),
            ));
        }
        let (m, p) = read_partial(dir, &model)?;
        if let Some(m0) = manifests.first() {
            let differs = if m.shard.count != m0.shard.count {
                Some(format!(
                    "is shard {} of {}, {} is of {}",
                    m.shard.index,
                    m.shard.count,
                    first.display(),
                    m0.shard.count
                ))
            } else if m.run_inputs_digest != m0.run_inputs_digest
                || m.command_inputs != m0.command_inputs
            {
                Some(format!(
                    "saw another input list ({} inputs) than {} ({} inputs)",
                    m.run_inputs,
                    first.display(),
                    m0.run_inputs
                ))
            } else if m.cf_scan_version != m0.cf_scan_version {
                Some(format!(
                    "was written by cf-scan {}, {} by {}",
                    m.cf_scan_version,
                    first.display(),
                    m0.cf_scan_version
                ))
            } else if m.settings != m0.settings {
                Some(format!(
                    "was scanned with other settings (fractions, sampling, seed, bins, review, rules or rate) than {}",
                    first.display()
                ))
            } else {
                None
            };
            if let Some(why) = differs {
                return Err(Error::input(dir, why));
            }
        }
        if let Some(other) = by_index.insert(m.shard.index, dir) {
            return Err(Error::Data(format!(
                "shard {} of {} is given twice: {} and {}",
                m.shard.index,
                m.shard.count,
                other.display(),
                dir.display()
            )));
        }
        if let Some(e) = m.inputs.iter().find(|e| !m.shard.owns(e.index)) {
            return Err(Error::input(
                dir,
                format!(
                    "holds input {} ({}), which is not shard {}'s",
                    e.index, e.path, m.shard.index
                ),
            ));
        }
        score_seconds += m.score_seconds;
        manifests.push(m);
        partials.push(p);
    }
    let m0 = &manifests[0];
    let missing: Vec<String> = (0..m0.shard.count)
        .filter(|i| !by_index.contains_key(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Error::Data(format!(
            "shard{} {} of {} missing (given: {})",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            m0.shard.count,
            parts
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let settings = m0.settings.clone();
    let command_inputs = m0.command_inputs.clone();
    let skipped = m0.skipped.clone();
    let model_from = m0.model_from.clone();
    let t = Instant::now();
    let part = merge(partials)?;
    let seen = part.inputs.len();
    if seen != m0.run_inputs
        || part
            .inputs
            .iter()
            .enumerate()
            .any(|(k, i)| i.read.index != k)
    {
        return Err(Error::Data(format!(
            "the shards hold {seen} of the run's {} inputs",
            m0.run_inputs
        )));
    }
    let reads: Vec<InputRead> = part.inputs.iter().map(|i| i.read.clone()).collect();
    check_some_pairs(&reads)?;
    let opts = settings.options(model_path.clone(), force);
    let stages = vec![("merge".to_string(), t.elapsed().as_secs_f64())];
    let run = summary::RunInfo {
        inputs: &command_inputs,
        skipped: &skipped,
        model: &model,
        trials: &[],
        model_from: &model_from,
        score_secs: score_seconds,
    };
    let report = write_outputs(
        &staging.dir,
        out,
        &part,
        &run,
        &opts,
        progress,
        stages,
        t_all,
    )?;
    staging.commit()?;
    Ok(report)
}

/// The histogram counts of partial directories (any subset of a run's shards) added up, over
/// the bins of their model: the population histograms of the inputs they hold, without reading
/// their scores. All must be scored under the same model with the same bins.
pub fn merge_histograms(parts: &[PathBuf]) -> Result<HistogramSet> {
    let first = parts
        .first()
        .ok_or_else(|| Error::Data("no shard's partial to merge".into()))?;
    let model = GmrModel::read(&first.join("model.json"))?;
    let mut out: Option<HistogramSet> = None;
    for dir in parts {
        let m = read_manifest(dir)?;
        let mp = dir.join(MANIFEST);
        let mine = GmrModel::read(&dir.join("model.json"))?;
        if mine != model {
            return Err(Error::input(
                dir.join("model.json"),
                format!("another model than {}", first.join("model.json").display()),
            ));
        }
        let h = histograms(&m, &model, &mp)?;
        match out.as_mut() {
            None => out = Some(h),
            Some(o) => {
                if o.scores != h.scores {
                    return Err(Error::input(
                        &mp,
                        "other histogram bins than the first partial's",
                    ));
                }
                o.absorb(h);
            }
        }
    }
    Ok(out.expect("at least one partial"))
}
