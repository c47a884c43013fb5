//! The outputs of a closed-loop simulation (`cf-scan simulate`, and the study's last step):
//! `table.md`, `table.csv`, `simulation.rrd` and `simulation.json` (`schemas/simulation.md`).

use std::io::Write as _;
use std::path::Path;

use super::sim_review::SimReviewWriter;
use super::table::{beats, markdown, wins, write_csv};
use crate::control::simulate::{METRICS, PairSimulation, Score, Strategy};
use crate::io::AtomicFile;
use crate::pairs::Pair;
use crate::{Error, Result};

/// Writes `table.md`, `table.csv`, `simulation.rrd`, `trajectories.parquet` and
/// `simulation.json` into `dir`.
/// `pairs` must hold every simulated pair; `appendix` (Markdown) follows the tables; `extra`
/// is merged into `simulation.json`.
pub fn write_simulation(
    dir: &Path,
    pairs: &[&Pair],
    sims: &[PairSimulation],
    score: Score,
    title: &str,
    appendix: &str,
    extra: serde_json::Value,
) -> Result<()> {
    let md = format!(
        "{}
{appendix}",
        markdown(sims, title)
    );
    {
        let path = dir.join("table.md");
        let (file, mut h) = AtomicFile::create(&path)?;
        h.write_all(md.as_bytes())
            .map_err(|e| Error::io(&path, e))?;
        drop(h);
        file.commit()?;
    }
    write_csv(&dir.join("table.csv"), sims)?;
    let mut rr = SimReviewWriter::create(&dir.join("simulation.rrd"), score)?;
    for s in sims {
        let p = pairs
            .iter()
            .find(|p| p.pair_id == s.pair_id)
            .ok_or_else(|| Error::Data(format!("pair `{}` is not loaded", s.pair_id)))?;
        rr.add_pair(p, s)?;
    }
    rr.finish(&md)?;
    write_trajectories(&dir.join("trajectories.parquet"), pairs, sims)?;
    let below_rand: serde_json::Map<String, serde_json::Value> = [Strategy::Hard, Strategy::Soft]
        .iter()
        .map(|&a| {
            let (w, n) = beats(sims, a, Strategy::Rand);
            (
                a.name().to_string(),
                serde_json::json!({"pairs": w, "of": n}),
            )
        })
        .collect();
    let mut summary = serde_json::json!({
        "format": "cf-scan/simulation",
        "version": 1,
        "score": score,
        "pairs": sims.iter().map(|s| serde_json::json!({
            "pair_id": s.pair_id,
            "stretch": s.stretch,
            "warmup_samples": s.warmup,
            "simulated_s": s.simulated_s(),
            "i0": s.i0,
            "beta": s.beta,
            "human_jerk_rms": s.human_jerk_rms,
        })).collect::<Vec<_>>(),
        "gap_rmse_below_rand": below_rand,
        "best_on": METRICS.iter().filter(|m| m.lower_is_better.is_some()).map(|m| {
            (m.name.to_string(), serde_json::json!(wins(sims, m).into_iter()
                .map(|(s, n)| (s.name().to_string(), serde_json::json!(n))).collect::<serde_json::Map<_, _>>()))
        }).collect::<serde_json::Map<_, _>>(),
    });
    if let (Some(o), serde_json::Value::Object(e)) = (summary.as_object_mut(), extra) {
        o.extend(e);
    }
    let path = dir.join("simulation.json");
    let (file, mut h) = AtomicFile::create(&path)?;
    serde_json::to_writer_pretty(&mut h, &summary).map_err(|e| Error::output(&path, e))?;
    drop(h);
    file.commit()
}

/// Schema of `trajectories.parquet`: the frame table's columns, then the run's policy, run
/// number, human pair, online intensity and ψ (`schemas/simulation.md`).
pub fn trajectories_schema() -> arrow::datatypes::SchemaRef {
    use arrow::datatypes::{DataType, Field, Schema};
    let mut fields: Vec<Field> = crate::pairs::frame_schema()
        .fields()
        .iter()
        .map(|f| f.as_ref().clone())
        .collect();
    fields.extend([
        Field::new("policy", DataType::Utf8, false),
        Field::new("run", DataType::Int64, false),
        Field::new("human_pair_id", DataType::Utf8, false),
        Field::new("online_intensity", DataType::Float64, true),
        Field::new("psi", DataType::Float64, true),
    ]);
    std::sync::Arc::new(Schema::new(fields))
}

/// Writes the kept runs (`--review-runs` per policy and pair) as a frame table, one pair per
/// policy and run (`<pair>/<policy>/run<r>`): the simulated follower's speed, acceleration, gap
/// and closing speed against the replayed leader, over the stretch but its last sample (whose
/// acceleration is not simulated), so that `cf-scan score` can score what the policies did.
pub fn write_trajectories(path: &Path, pairs: &[&Pair], sims: &[PairSimulation]) -> Result<()> {
    use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
    use std::sync::Arc;
    let mut w = crate::io::BatchWriter::create(path, trajectories_schema())?;
    for s in sims {
        let p = pairs
            .iter()
            .find(|p| p.pair_id == s.pair_id)
            .ok_or_else(|| Error::Data(format!("pair `{}` is not loaded", s.pair_id)))?;
        let [r0, r1] = s.stretch;
        let n = r1 - r0 - 1;
        let mut runs = Vec::with_capacity(s.traces.len());
        let (mut policy, mut run, mut human, mut online, mut psi) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (strategy, tr) in &s.traces {
            let h = &p.samples;
            let mut q = crate::pairs::Samples::default();
            for k in 0..n {
                let i = r0 + k;
                q.frame.push(h.frame[i]);
                q.t_s.push(h.t_s[i]);
                q.v_foll.push(tr.v[k]);
                q.a_foll.push(tr.a[k]);
                q.v_lead.push(h.v_lead[i]);
                q.a_lead.push(h.a_lead[i]);
                // As the online intensity sees it: simulated speed against the replayed leader.
                q.dv.push(tr.v[k] - h.v_lead[i]);
                q.gap.push(tr.gap[k]);
                q.lane.push(h.lane[i]);
                policy.push(strategy.name());
                run.push(tr.run as i64);
                human.push(p.pair_id.as_str());
                let opt = |x: f64| x.is_finite().then_some(x);
                online.push(opt(tr.intensity[k]));
                psi.push(opt(tr.psi[k]));
            }
            runs.push(Pair {
                pair_id: format!("{}/{}/run{}", p.pair_id, strategy.name(), tr.run),
                source: p.source.clone(),
                recording: p.recording.clone(),
                follower_id: p.follower_id,
                leader_id: p.leader_id,
                len_foll: p.len_foll,
                len_lead: p.len_lead,
                samples: q,
            });
        }
        if runs.is_empty() {
            continue;
        }
        let b = crate::pairs::pairs_to_batch(&runs);
        let mut cols: Vec<ArrayRef> = b.columns().to_vec();
        cols.push(Arc::new(StringArray::from(policy)));
        cols.push(Arc::new(Int64Array::from(run)));
        cols.push(Arc::new(StringArray::from(human)));
        cols.push(Arc::new(Float64Array::from(online)));
        cols.push(Arc::new(Float64Array::from(psi)));
        let batch = RecordBatch::try_new(trajectories_schema(), cols)
            .map_err(|e| Error::output(path, e))?;
        w.write(&batch)?;
    }
    w.finish()
}
