//! The write stage: from the merged partial and its findings, every output of a scan except
//! `summary.json` (written last by [`super::summary`]): the frame table (when the pairs are in
//! several parts' tables), scores, model, subsets, review recording, histograms and figures.

use std::path::Path;

use crate::histogram::HistogramSet;
use crate::intensity::table::{scores_batch, scores_schema};
use crate::io::BatchWriter;
use crate::model::GmrModel;
use crate::pairs::{FrameTable, FrameWriter, Pair};
use crate::report::plot::{HistogramPlot, Marker, write_histogram_png};
use crate::report::review::{Marks, ReviewHistogram, ReviewPair, ReviewWriter};
use crate::sample::{Per, SubsetRows, fmt_pct, subset_schema};
use crate::{Error, Result};

use super::findings::Findings;
use super::partial::Partial;
use super::{Progress, ScanOptions};

/// Rows of a subset buffered before they are written as one batch.
const SUBSET_BATCH_ROWS: usize = 16_384;

/// Calls `f` with the pairs of every input of `part` that has pairs, in input order.
pub fn for_each_group(
    part: &Partial,
    mut f: impl FnMut(usize, &[Pair]) -> Result<()>,
) -> Result<()> {
    // Each table opened (its footer parsed) once, when first needed.
    let mut tables: Vec<Option<FrameTable>> = vec![None; part.frame_tables.len()];
    for (ii, input) in part.inputs.iter().enumerate() {
        if let Some((t, g)) = input.group {
            let table = match &mut tables[t] {
                Some(table) => table,
                slot => slot.insert(FrameTable::open(&part.frame_tables[t])?),
            };
            let pairs = table.group(g)?;
            let mismatch = pairs.iter().zip(&input.scored).find(|(p, s)| {
                p.pair_id != s.scores.pair_id
                    || s.scores
                        .sample
                        .last()
                        .is_some_and(|&i| i >= p.samples.len())
            });
            if let Some((p, s)) = mismatch {
                return Err(Error::input(
                    &part.frame_tables[t],
                    format!(
                        "row group {g}: pair `{}` where its partial has `{}` with {} scored samples",
                        p.pair_id,
                        s.scores.pair_id,
                        s.scores.sample.len()
                    ),
                ));
            }
            if pairs.len() != input.scored.len() {
                return Err(Error::input(
                    &part.frame_tables[t],
                    format!(
                        "row group {g} holds {} pairs, its partial {}",
                        pairs.len(),
                        input.scored.len()
                    ),
                ));
            }
            f(ii, &pairs)?;
        }
    }
    Ok(())
}

/// `frames.parquet` in `dir`, unless it is already the one table the partial's pairs are in.
pub fn write_frames(dir: &Path, part: &Partial) -> Result<()> {
    let dest = dir.join("frames.parquet");
    if part.frame_tables.len() == 1 && part.frame_tables[0] == dest {
        return Ok(());
    }
    let mut fw = FrameWriter::create(&dest)?;
    for_each_group(part, |_, pairs| fw.write(pairs))?;
    fw.finish()
}

/// `scores.parquet`: one batch per input with pairs.
pub fn write_scores(dir: &Path, part: &Partial, model: &GmrModel) -> Result<()> {
    let mut sw = BatchWriter::create(dir.join("scores.parquet"), scores_schema(false))?;
    for input in part.inputs.iter().filter(|i| i.group.is_some()) {
        let scores: Vec<_> = input.scored.iter().map(|s| s.scores.clone()).collect();
        sw.write(&scores_batch(&scores, model.spec().cond_dim(), false))?;
    }
    sw.finish()
}

/// The subsets (`subsets/*.parquet`) and the review recording; returns the rows of every
/// subset. `dt_s`: the scan's sampling period, s.
pub fn write_subsets_and_review(
    dir: &Path,
    part: &Partial,
    f: &Findings,
    dt_s: f64,
    opts: &ScanOptions,
    progress: &dyn Progress,
) -> Result<(Vec<usize>, ReviewWriter)> {
    std::fs::create_dir_all(dir.join("subsets")).map_err(|e| Error::io(dir.join("subsets"), e))?;
    let mut writers: Vec<(BatchWriter, SubsetRows)> = Vec::with_capacity(f.specs.len());
    for sp in &f.specs {
        writers.push((
            BatchWriter::create(
                dir.join("subsets").join(format!("{}.parquet", sp.stem())),
                subset_schema(),
            )?,
            SubsetRows::new(dt_s),
        ));
    }
    let mut review = ReviewWriter::create(&dir.join("review.rrd"))?;
    progress.start("write", part.pair_count() as u64);
    let mut pi = 0usize;
    for_each_group(part, |ii, pairs| {
        for (p, s) in pairs.iter().zip(&part.inputs[ii].scored) {
            for (si, (w, rows)) in writers.iter_mut().enumerate() {
                let sel = &f.selections[si][pi];
                for &k in &sel.rows {
                    let k = k as usize;
                    rows.push(
                        p,
                        s.scores.sample[k],
                        s.scores.js[k],
                        s.scores.w2[k],
                        sel.threshold,
                    );
                }
                if rows.len() >= SUBSET_BATCH_ROWS {
                    w.write(&rows.take_batch())?;
                }
            }
            if let Some(why) = f.review.get(&pi) {
                let marks = f
                    .specs
                    .iter()
                    .enumerate()
                    .map(|(si, sp)| Marks {
                        subset: sp.stem(),
                        kind: sp.kind,
                        pct: sp.pct,
                        samples: f.selections[si][pi]
                            .rows
                            .iter()
                            .map(|&k| s.scores.sample[k as usize])
                            .collect(),
                        threshold: f.selections[si][pi].threshold,
                    })
                    .collect();
                review.add_pair(&ReviewPair {
                    pair: p,
                    scored: &s.scores.sample,
                    js: &s.scores.js,
                    w2: &s.scores.w2,
                    why: *why,
                    by: opts.by.name(),
                    marks,
                    flags: &s.flags,
                })?;
            }
            pi += 1;
            progress.inc(1);
        }
        Ok(())
    })?;
    progress.finish();
    let mut rows_out = Vec::with_capacity(writers.len());
    for (mut w, mut rows) in writers {
        if !rows.is_empty() {
            w.write(&rows.take_batch())?;
        }
        rows_out.push(w.rows());
        w.finish()?;
    }
    Ok((rows_out, review))
}

/// `histograms.csv` and the two histogram figures.
pub fn write_histograms(
    dir: &Path,
    hist: &HistogramSet,
    f: &Findings,
    pairs: usize,
    opts: &ScanOptions,
) -> Result<()> {
    hist.write_csv(&dir.join("histograms.csv"))?;
    let lines = |l: &[(f64, f64, f64)], name: &str| -> Vec<Marker> {
        l.iter()
            .enumerate()
            .flat_map(|(shade, &(p, top, bottom))| {
                let p = fmt_pct(p);
                [
                    Marker {
                        label: format!("top {p} %: {name} ≥ {top:.4}"),
                        x: top,
                        style: 0,
                        shade,
                    },
                    Marker {
                        label: format!("bottom {p} %: {name} ≤ {bottom:.4}"),
                        x: bottom,
                        style: 1,
                        shade,
                    },
                ]
            })
            .collect()
    };
    let per_note = match opts.per {
        Per::Pair => "subsets sampled per pair; lines: population quantiles",
        Per::Population => "lines: the subsets' thresholds",
    };
    for (i, (name, unit, long, l)) in [
        ("js", "nats", "Jensen–Shannon divergence", &f.js_lines),
        ("w2", "m/s²", "mixture 2-Wasserstein distance", &f.w2_lines),
    ]
    .into_iter()
    .enumerate()
    {
        let h = hist.overall(i);
        let b = &hist.scores[i].1;
        let mut title = format!("{name}: {long} — {} frames of {pairs} pairs", h.total());
        if h.underflow + h.overflow > 0 {
            title.push_str(&format!(
                " ({} below, {} above the range)",
                h.underflow, h.overflow
            ));
        }
        write_histogram_png(
            &dir.join(format!("histogram_{name}.png")),
            &HistogramPlot {
                title,
                x_label: format!("{name} [{unit}]   ({per_note})"),
                bins: b,
                hist: &h,
                markers: lines(l, name),
                log_count: opts.bins.log_count,
            },
        )?;
    }
    Ok(())
}

/// Ends the review recording with the overall histograms and the printed summary.
pub fn finish_review(review: ReviewWriter, hist: &HistogramSet, summary_text: &str) -> Result<()> {
    let (h_js, h_w2) = (hist.overall(0), hist.overall(1));
    let hists = [
        ReviewHistogram {
            score: "js",
            unit: "nats",
            bins: &hist.scores[0].1,
            hist: &h_js,
        },
        ReviewHistogram {
            score: "w2",
            unit: "m/s²",
            bins: &hist.scores[1].1,
            hist: &h_w2,
        },
    ];
    review.finish(
        &hists,
        &format!("# cf-scan summary\n\n```\n{summary_text}\n```\n"),
    )?;
    Ok(())
}
