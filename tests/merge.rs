//! A scan split by inputs into parts (scored separately, as shards would) and merged gives the
//! outputs of one scan of all inputs: tested with 1, 2 and 3 parts, round-robin over the inputs
//! and merged in reverse order, per pair and over the population.

mod common;

use std::time::Instant;

use cf_scan::histogram::Scale;
use cf_scan::ingest::{IngestOptions, Input, resolve};
use cf_scan::intensity::JsMethod;
use cf_scan::io::Staging;
use cf_scan::model::GmrModel;
use cf_scan::sample::Per;
use cf_scan::scan::summary::RunInfo;
use cf_scan::scan::{
    BinOptions, By, ModelSource, Quiet, ReviewChoice, ScanOptions, merge, scan, scan_part,
    write_outputs,
};

#[test]
fn merged_partials_give_the_single_scan() {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_recordings(tmp.path(), 3, 1.0, 11);
    let model_path = tmp.path().join("model.json");
    common::fit_small_model(&data, &model_path, 3);
    let model = GmrModel::read(&model_path).unwrap();
    let inputs = vec![data.clone()];
    let resolved = resolve(&inputs).unwrap();
    assert_eq!(resolved.inputs.len(), 3);
    for per in [Per::Pair, Per::Population] {
        let opts = ScanOptions {
            ingest: IngestOptions::default(),
            model: ModelSource::File(model_path.clone()),
            js: JsMethod::default(),
            fractions: vec![3.0, 10.0],
            per,
            by: By::Js,
            seed: 5,
            bins: BinOptions {
                scale: Scale::Log,
                ..BinOptions::default()
            },
            review: ReviewChoice::TopAndRandom(2),
            review_exclude_flagged: false,
            force: false,
        };
        let single = tmp.path().join(format!("single-{per:?}"));
        scan(&inputs, &single, &opts, &Quiet).unwrap();
        for n in 1..=3 {
            let mut parts = Vec::new();
            for k in 0..n {
                let mine: Vec<(usize, &Input)> = resolved
                    .inputs
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| i % n == k)
                    .collect();
                let frames = tmp.path().join(format!("part-{per:?}-{n}-{k}.parquet"));
                parts.push(scan_part(&mine, &frames, &model, &opts, &Quiet).unwrap());
            }
            parts.reverse();
            let merged = merge(parts).unwrap();
            let out = tmp.path().join(format!("merged-{per:?}-{n}"));
            let staging = Staging::new(&out, false, &[]).unwrap();
            let run = RunInfo {
                inputs: &inputs,
                skipped: &resolved.skipped,
                model: &model,
                trials: &[],
                model_from: &format!("read from {}", model_path.display()),
                score_secs: 1.0,
            };
            write_outputs(
                &staging.dir,
                &out,
                &merged,
                &run,
                &opts,
                &Quiet,
                Vec::new(),
                Instant::now(),
            )
            .unwrap();
            staging.commit().unwrap();
            common::same_outputs(&single, &out, &format!("per {per:?}, {n} parts"));
        }
    }
}

#[test]
fn a_partial_cannot_be_merged_twice() {
    let tmp = tempfile::tempdir().unwrap();
    let data = common::synth_dir(tmp.path(), 0.5, 2);
    let model_path = tmp.path().join("model.json");
    common::fit_small_model(&data, &model_path, 2);
    let model = GmrModel::read(&model_path).unwrap();
    let resolved = resolve(&[data]).unwrap();
    let opts = ScanOptions {
        ingest: IngestOptions::default(),
        model: ModelSource::File(model_path),
        js: JsMethod::default(),
        fractions: vec![10.0],
        per: Per::Pair,
        by: By::Js,
        seed: 0,
        bins: BinOptions::default(),
        review: ReviewChoice::All,
        review_exclude_flagged: false,
        force: false,
    };
    let mine: Vec<(usize, &Input)> = resolved.inputs.iter().enumerate().collect();
    let p = scan_part(&mine, &tmp.path().join("f.parquet"), &model, &opts, &Quiet).unwrap();
    let e = merge(vec![p.clone(), p]).unwrap_err().to_string();
    assert!(e.contains("in two partials"), "{e}");
}
