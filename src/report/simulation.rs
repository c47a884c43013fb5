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

/// Writes `table.md`, `table.csv`, `simulation.rrd` and `simulation.json` into `dir`.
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
