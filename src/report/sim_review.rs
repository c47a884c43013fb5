//! The simulation recording (`simulation.rrd`) for the rerun viewer (rerun 0.36):
//! simulated against human trajectories, with the online intensity I and the switching weight ψ
//! over time. Layout in `schemas/simulation.md`.

use std::path::Path;

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Tabs, TextDocumentView, TimePanel, TimeSeriesView,
    Vertical,
};

use super::review::path_safe;
use crate::Result;
use crate::control::simulate::{PairSimulation, Score, Strategy};
use crate::io::rrd::RrdFile;
use crate::pairs::Pair;

fn color(s: Option<Strategy>) -> [u8; 3] {
    match s {
        None => [30, 30, 30],
        Some(Strategy::Int) => [220, 50, 40],
        Some(Strategy::Non) => [40, 100, 220],
        Some(Strategy::Rand) => [140, 140, 140],
        Some(Strategy::Hard) => [230, 150, 20],
        Some(Strategy::Soft) => [40, 160, 70],
    }
}

/// Writes `simulation.rrd` pair by pair; the file appears on [`SimReviewWriter::finish`].
pub struct SimReviewWriter {
    file: RrdFile,
    tabs: Vec<ContainerLike>,
    score: Score,
}

impl SimReviewWriter {
    /// Starts the recording for `dest`; `score` is the switching intensity.
    pub fn create(dest: &Path, score: Score) -> Result<Self> {
        Ok(SimReviewWriter {
            file: RrdFile::create(dest)?,
            tabs: Vec::new(),
            score,
        })
    }

    /// Logs one pair: the human and every kept run of every policy.
    pub fn add_pair(&mut self, pair: &Pair, sim: &PairSimulation) -> Result<()> {
        let base = format!("sim/{}", path_safe(&pair.pair_id));
        self.log_styles(sim, &base)?;
        self.log_frames(pair, sim, &base)?;
        let rec = self.file.rec();
        rec.reset_time();
        rec.log_static(
            format!("{base}/info"),
            &rerun::TextDocument::from_markdown(info_markdown(pair, sim, self.score)),
        )
        .map_err(|e| self.file.err(e))?;
        self.tabs.push(sim_tab(pair, &base, self.score));
        Ok(())
    }

    /// The static styles of the human's, the leader's and every traced run's series.
    fn log_styles(&self, sim: &PairSimulation, base: &str) -> Result<()> {
        let rec = self.file.rec();
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let series = |path: &str, name: &str, c: [u8; 3], w: f32| -> Result<()> {
            rec.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([c])
                    .with_widths([w]),
            )
            .map_err(e)
        };
        for q in ["speed", "gap", "accel"] {
            series(&format!("{base}/{q}/human"), "human", color(None), 2.5)?;
        }
        series(
            &format!("{base}/speed/leader"),
            "leader",
            [200, 120, 200],
            1.5,
        )?;
        series(&format!("{base}/intensity/threshold"), "I0", [0, 0, 0], 1.0)?;
        for (s, tr) in &sim.traces {
            let n = trace_name(*s, tr.run);
            for q in ["speed", "gap", "accel", "intensity"] {
                series(&format!("{base}/{q}/{n}"), &n, color(Some(*s)), 1.5)?;
            }
            if s.switches() {
                series(&format!("{base}/psi/{n}"), &n, color(Some(*s)), 1.5)?;
            }
        }
        Ok(())
    }

    /// Every simulated sample of the human, the leader and the traced runs.
    fn log_frames(&self, pair: &Pair, sim: &PairSimulation, base: &str) -> Result<()> {
        let rec = self.file.rec();
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let smp = &pair.samples;
        let [a, b] = sim.stretch;
        let t0 = smp.t_s[a];
        let sc = |v: f64| rerun::Scalars::single(v);
        for i in 0..b - a {
            let k = a + i;
            rec.set_duration_secs("pair_time", smp.t_s[k] - t0);
            rec.set_duration_secs("recording_time", smp.t_s[k]);
            rec.log(format!("{base}/speed/human"), &sc(smp.v_foll[k]))
                .map_err(e)?;
            rec.log(format!("{base}/speed/leader"), &sc(smp.v_lead[k]))
                .map_err(e)?;
            rec.log(format!("{base}/gap/human"), &sc(smp.gap[k]))
                .map_err(e)?;
            rec.log(format!("{base}/accel/human"), &sc(smp.a_foll[k]))
                .map_err(e)?;
            if i == sim.warmup || i + 1 == b - a {
                rec.log(format!("{base}/intensity/threshold"), &sc(sim.i0))
                    .map_err(e)?;
            }
            for (s, tr) in &sim.traces {
                let n = trace_name(*s, tr.run);
                if i >= sim.warmup {
                    rec.log(format!("{base}/speed/{n}"), &sc(tr.v[i]))
                        .map_err(e)?;
                    rec.log(format!("{base}/gap/{n}"), &sc(tr.gap[i]))
                        .map_err(e)?;
                }
                if tr.a[i].is_finite() && i >= sim.warmup {
                    rec.log(format!("{base}/accel/{n}"), &sc(tr.a[i]))
                        .map_err(e)?;
                }
                if tr.intensity[i].is_finite() {
                    rec.log(format!("{base}/intensity/{n}"), &sc(tr.intensity[i]))
                        .map_err(e)?;
                }
                if s.switches() && tr.psi[i].is_finite() {
                    rec.log(format!("{base}/psi/{n}"), &sc(tr.psi[i]))
                        .map_err(e)?;
                }
            }
        }
        Ok(())
    }

    /// Logs the table, sends the blueprint and moves the file into place.
    pub fn finish(mut self, table_md: &str) -> Result<()> {
        self.file
            .rec()
            .log_static("table", &rerun::TextDocument::from_markdown(table_md))
            .map_err(|e| self.file.err(e))?;
        let mut tabs: Vec<ContainerLike> = vec![
            TextDocumentView::new("Table I")
                .with_origin("/table")
                .into(),
        ];
        tabs.append(&mut self.tabs);
        self.file.finish(
            Blueprint::new(Tabs::new(tabs))
                .with_time_panel(TimePanel::new().with_timeline("pair_time"))
                .with_auto_views(false),
        )
    }
}

/// Names of the traced runs: `<policy>` for run 0, `<policy>_run<r>` for others.
fn trace_name(s: Strategy, run: usize) -> String {
    if run == 0 {
        s.name().to_string()
    } else {
        format!("{}_run{run}", s.name())
    }
}

/// The pair's info document: where the stretch is, the switching, and each policy's metrics.
fn info_markdown(pair: &Pair, sim: &PairSimulation, score_kind: Score) -> String {
    let score = score_kind.name();
    let [a, b] = sim.stretch;
    let mut info = format!(
        "# {}\n\n- source: `{}`\n- simulated samples {}..{} of the pair ({:.1} s after a {:.1} s warm-up on the human's history)\n- switching on `{score}`: I0 = {:.4}, β = {:.4} {}\n- runs shown: {}\n\n| policy | gap RMSE [m] | safety RMSE [m] | collisions |\n|---|---|---|---|\n",
        pair.pair_id,
        pair.source,
        a,
        b,
        sim.simulated_s(),
        sim.warmup as f64 * sim.dt,
        sim.i0,
        sim.beta,
        score_kind.unit(),
        sim.traces
            .iter()
            .filter(|(s, _)| *s == sim.traces[0].0)
            .count(),
    );
    for (s, runs) in &sim.results {
        let mean = |f: fn(&crate::control::simulate::Metrics) -> f64| {
            runs.iter().map(f).sum::<f64>() / runs.len() as f64
        };
        info.push_str(&format!(
            "| {} | {:.2} | {:.2} | {:.0} % |\n",
            s.label(),
            mean(|m| m.gap_rmse),
            mean(|m| m.safety_rmse),
            100.0 * mean(|m| m.collision)
        ));
    }
    info
}

/// The pair's tab of the blueprint.
fn sim_tab(pair: &Pair, base: &str, score_kind: Score) -> ContainerLike {
    let score = score_kind.name();
    let ts = |name: &str, q: &str| -> ContainerLike {
        TimeSeriesView::new(name)
            .with_origin(format!("/{base}/{q}").as_str())
            .into()
    };
    Vertical::new([
        Horizontal::new([
            ts("gap [m]", "gap"),
            ts("speed [m/s]", "speed"),
            ts("acceleration [m/s²]", "accel"),
        ])
        .into(),
        Horizontal::new([
            ts(
                &format!("intensity {score} [{}]", score_kind.unit()),
                "intensity",
            ),
            ts("ψ (weight of π_int)", "psi"),
            TextDocumentView::new("pair")
                .with_origin(format!("/{base}/info").as_str())
                .into(),
        ])
        .into(),
    ])
    .with_name(pair.pair_id.clone())
    .into()
}
