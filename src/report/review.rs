//! The review recording (`review.rrd`) for the rerun viewer (rerun 0.36).
//!
//! Entity layout (pair ids are made path-safe: characters other than letters, digits, `-` and
//! `_` become `_`; the original id is in `pairs/<id>/info`):
//! - `summary` (text), `population/histogram_js`, `population/histogram_w2` (bar charts, one bar
//!   per bin at the bin centre, bar width = bin width);
//! - `pairs/<id>/speed/{v_foll,v_lead}` m/s, `pairs/<id>/gap/gap` m,
//!   `pairs/<id>/accel/{a_foll,a_lead}` m/s², `pairs/<id>/js/js` nats, `pairs/<id>/w2/w2` m/s²,
//!   each sampled subset's frames as points on the sampling score (`pairs/<id>/<score>/<subset>`)
//!   and its threshold as a line (`pairs/<id>/<score>/threshold_<subset>`);
//! - `pairs/<id>/topdown/{lane,marks,follower,leader}`: a top-down view in metres in the
//!   follower's frame (follower front bumper at x = 0, leader ahead at the gap); lane marks move
//!   backwards at the follower's speed, so the view shows both the gap and the motion;
//! - `pairs/<id>/info`: the pair id, source, why it is reviewed.
//!
//! Time lines: `pair_time` (s since the pair's first sample, the blueprint's default) and
//! `recording_time` (s, the source's own clock). A blueprint is sent: one tab of population
//! figures and one tab per reviewed pair, so the recording opens readable.

use std::path::Path;

use rerun::blueprint::{
    BarChartView, Blueprint, ContainerLike, Horizontal, Spatial2DView, Tabs, TextDocumentView,
    TimePanel, TimeSeriesView, Vertical,
};

use crate::io::rrd::RrdFile;

use crate::Result;
use crate::histogram::{Bins, Histogram};
use crate::pairs::Pair;
use crate::sample::Kind;

/// The frames of one subset in one reviewed pair.
#[derive(Debug, Clone)]
pub struct Marks {
    /// Subset file stem, e.g. `interactive_3pct`.
    pub subset: String,
    pub kind: Kind,
    /// Sample indices into the pair.
    pub samples: Vec<usize>,
    /// Threshold on the sampling score (interactive / non-interactive only).
    pub threshold: Option<f64>,
}

/// One pair to review.
#[derive(Debug, Clone)]
pub struct ReviewPair<'a> {
    pub pair: &'a Pair,
    /// Sample index of every scored frame, and its scores.
    pub scored: &'a [usize],
    pub js: &'a [f64],
    pub w2: &'a [f64],
    /// Why the pair is reviewed, e.g. `most interactive #1`.
    pub reason: String,
    /// Name of the sampling score (`js` or `w2`).
    pub by: &'a str,
    pub marks: Vec<Marks>,
}

/// A population histogram to show.
#[derive(Debug, Clone)]
pub struct ReviewHistogram<'a> {
    pub score: &'a str,
    pub unit: &'a str,
    pub bins: &'a Bins,
    pub hist: &'a Histogram,
}

/// Writes `review.rrd` pair by pair; the file appears on [`ReviewWriter::finish`].
pub struct ReviewWriter {
    file: RrdFile,
    tabs: Vec<ContainerLike>,
    pairs: usize,
}

/// Makes a pair id usable as one entity-path part.
pub fn path_safe(id: &str) -> String {
    id.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn kind_color(k: Kind, shade: usize) -> [u8; 3] {
    let s = (shade.min(3) * 40) as u8;
    match k {
        Kind::Interactive => [230 - s, 40 + s / 2, 40 + s / 2],
        Kind::NonInteractive => [40 + s / 2, 90 + s / 2, 230 - s],
        Kind::Random => [120 + s, 120 + s, 120 + s],
    }
}

impl ReviewWriter {
    /// Starts the recording for `dest`.
    pub fn create(dest: &Path) -> Result<Self> {
        Ok(ReviewWriter {
            file: RrdFile::create(dest)?,
            tabs: Vec::new(),
            pairs: 0,
        })
    }

    /// Logs one pair: the series' styles, the static scene, every frame, and its tab.
    pub fn add_pair(&mut self, r: &ReviewPair) -> Result<()> {
        let base = format!("pairs/{}", path_safe(&r.pair.pair_id));
        let geo = TopDown::of(r.pair);
        self.log_styles(r, &base)?;
        self.log_scene(r, &base, &geo)?;
        self.log_frames(r, &base, &geo)?;
        self.file.rec().reset_time();
        self.tabs.push(pair_tab(r, &base));
        self.pairs += 1;
        Ok(())
    }

    /// The static styles of the pair's series: names, colours, subset markers.
    fn log_styles(&self, r: &ReviewPair, base: &str) -> Result<()> {
        let rec = self.file.rec();
        let s = &r.pair.samples;
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let line = |path: &str, name: &str, color: [u8; 3]| -> Result<()> {
            rec.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_widths([2.0]),
            )
            .map_err(e)
        };
        line(
            &format!("{base}/speed/v_foll"),
            "v_foll [m/s]",
            [20, 90, 200],
        )?;
        line(
            &format!("{base}/speed/v_lead"),
            "v_lead [m/s]",
            [230, 120, 20],
        )?;
        line(&format!("{base}/gap/gap"), "gap [m]", [30, 140, 60])?;
        line(
            &format!("{base}/accel/a_foll"),
            "a_foll [m/s²]",
            [20, 90, 200],
        )?;
        let has_a_lead = s.a_lead.iter().any(|a| a.is_some());
        if has_a_lead {
            line(
                &format!("{base}/accel/a_lead"),
                "a_lead [m/s²]",
                [230, 120, 20],
            )?;
        }
        line(&format!("{base}/js/js"), "js [nats]", [120, 40, 160])?;
        line(&format!("{base}/w2/w2"), "w2 [m/s²]", [120, 40, 160])?;
        let by = r.by;
        for (i, m) in r.marks.iter().enumerate() {
            let color = kind_color(m.kind, i / 3);
            rec.log_static(
                format!("{base}/{by}/{}", m.subset),
                &rerun::SeriesPoints::new()
                    .with_names([m.subset.as_str()])
                    .with_colors([color])
                    .with_markers([match m.kind {
                        Kind::Interactive => rerun::components::MarkerShape::Up,
                        Kind::NonInteractive => rerun::components::MarkerShape::Down,
                        Kind::Random => rerun::components::MarkerShape::Circle,
                    }])
                    .with_marker_sizes([4.0]),
            )
            .map_err(e)?;
            if m.threshold.is_some() {
                line(
                    &format!("{base}/{by}/threshold_{}", m.subset),
                    &format!("threshold {}", m.subset),
                    color,
                )?;
            }
        }
        Ok(())
    }

    /// The lane lines and the pair's info document.
    fn log_scene(&self, r: &ReviewPair, base: &str, geo: &TopDown) -> Result<()> {
        let rec = self.file.rec();
        let s = &r.pair.samples;
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let TopDown { x_start, x_end, .. } = *geo;
        let lane_w = 3.75f32;
        rec.log_static(
            format!("{base}/topdown/lane"),
            &rerun::LineStrips2D::new([
                [
                    (x_start as f32, -lane_w / 2.0),
                    (x_end as f32, -lane_w / 2.0),
                ],
                [(x_start as f32, lane_w / 2.0), (x_end as f32, lane_w / 2.0)],
            ])
            .with_colors([[160, 160, 160]])
            .with_radii([0.08]),
        )
        .map_err(e)?;
        let info = format!(
            "# {}\n\n- reviewed: {}\n- source: `{}`\n- recording: {}\n- follower id: {}, leader id: {}\n- {} samples, {:.1} s; {} scored frames\n- `pair_time` is s since the first sample ({:.2} s on `recording_time`)\n",
            r.pair.pair_id,
            r.reason,
            r.pair.source,
            r.pair.recording,
            r.pair.follower_id.map_or("-".into(), |v| v.to_string()),
            r.pair.leader_id.map_or("-".into(), |v| v.to_string()),
            s.len(),
            s.duration_s(),
            r.scored.len(),
            s.t_s.first().copied().unwrap_or(0.0),
        );
        rec.log_static(
            format!("{base}/info"),
            &rerun::TextDocument::from_markdown(info),
        )
        .map_err(e)?;

        Ok(())
    }

    /// Every sample of the pair on `pair_time` and `recording_time`: the series, the scores,
    /// the subset markers and the top-down view.
    fn log_frames(&self, r: &ReviewPair, base: &str, geo: &TopDown) -> Result<()> {
        let rec = self.file.rec();
        let s = &r.pair.samples;
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let TopDown {
            len_f,
            len_l,
            x_start,
            x_end,
        } = *geo;
        let by = r.by;
        let t0 = s.t_s.first().copied().unwrap_or(0.0);
        let mut x_f = 0.0f64; // distance the follower has driven, m
        let mut score_row = 0usize;
        let marks_at: Vec<(usize, usize)> = r
            .marks
            .iter()
            .enumerate()
            .flat_map(|(mi, m)| m.samples.iter().map(move |&i| (i, mi)))
            .collect();
        let mut marks_at = marks_at;
        marks_at.sort_unstable();
        let mut mk = 0usize;
        for i in 0..s.len() {
            if i > 0 {
                x_f += 0.5 * (s.v_foll[i] + s.v_foll[i - 1]) * (s.t_s[i] - s.t_s[i - 1]);
            }
            rec.set_duration_secs("pair_time", s.t_s[i] - t0);
            rec.set_duration_secs("recording_time", s.t_s[i]);
            let sc = |v: f64| rerun::Scalars::single(v);
            rec.log(format!("{base}/speed/v_foll"), &sc(s.v_foll[i]))
                .map_err(e)?;
            rec.log(format!("{base}/speed/v_lead"), &sc(s.v_lead[i]))
                .map_err(e)?;
            rec.log(format!("{base}/gap/gap"), &sc(s.gap[i]))
                .map_err(e)?;
            rec.log(format!("{base}/accel/a_foll"), &sc(s.a_foll[i]))
                .map_err(e)?;
            if let Some(a) = s.a_lead[i] {
                rec.log(format!("{base}/accel/a_lead"), &sc(a)).map_err(e)?;
            }
            let mut by_value = None;
            if score_row < r.scored.len() && r.scored[score_row] == i {
                let (js, w2) = (r.js[score_row], r.w2[score_row]);
                if js.is_finite() {
                    rec.log(format!("{base}/js/js"), &sc(js)).map_err(e)?;
                }
                if w2.is_finite() {
                    rec.log(format!("{base}/w2/w2"), &sc(w2)).map_err(e)?;
                }
                by_value = Some(if by == "w2" { w2 } else { js });
                score_row += 1;
            }
            while mk < marks_at.len() && marks_at[mk].0 == i {
                if let Some(v) = by_value {
                    let m = &r.marks[marks_at[mk].1];
                    rec.log(format!("{base}/{by}/{}", m.subset), &sc(v))
                        .map_err(e)?;
                }
                mk += 1;
            }
            if i == 0 || i + 1 == s.len() {
                for m in &r.marks {
                    if let Some(th) = m.threshold {
                        rec.log(format!("{base}/{by}/threshold_{}", m.subset), &sc(th))
                            .map_err(e)?;
                    }
                }
            }
            // Top-down view in the follower's frame.
            let gap = s.gap[i];
            rec.log(
                format!("{base}/topdown/follower"),
                &rerun::Boxes2D::from_mins_and_sizes(
                    [(-len_f as f32, -0.9)],
                    [(len_f as f32, 1.8)],
                )
                .with_colors([[20, 90, 200]])
                .with_labels([format!("follower {:.1} m/s", s.v_foll[i])]),
            )
            .map_err(e)?;
            rec.log(
                format!("{base}/topdown/leader"),
                &rerun::Boxes2D::from_mins_and_sizes([(gap as f32, -0.9)], [(len_l as f32, 1.8)])
                    .with_colors([[230, 120, 20]])
                    .with_labels([format!("leader {:.1} m/s, gap {:.1} m", s.v_lead[i], gap)]),
            )
            .map_err(e)?;
            let period = 12.0; // 3 m dash, 9 m space, as on a German motorway
            let phase = -(x_f % period);
            let mut strips = Vec::new();
            let mut x = x_start + (phase - x_start).rem_euclid(period);
            while x < x_end {
                strips.push([(x as f32, 0.0f32), ((x + 3.0).min(x_end) as f32, 0.0)]);
                x += period;
            }
            rec.log(
                format!("{base}/topdown/marks"),
                &rerun::LineStrips2D::new(strips)
                    .with_colors([[200, 200, 200]])
                    .with_radii([0.1]),
            )
            .map_err(e)?;
        }
        Ok(())
    }
    /// Logs the population histograms and the summary, sends the blueprint and moves the file
    /// into place.
    pub fn finish(mut self, hists: &[ReviewHistogram], summary_md: &str) -> Result<usize> {
        let rec = self.file.rec();
        rec.log_static("summary", &rerun::TextDocument::from_markdown(summary_md))
            .map_err(|e| self.file.err(e))?;
        let mut views: Vec<ContainerLike> = Vec::new();
        for h in hists {
            let n = h.bins.len();
            let centers: Vec<f64> = (0..n)
                .map(|i| 0.5 * (h.bins.edges[i] + h.bins.edges[i + 1]))
                .collect();
            let widths: Vec<f32> = (0..n)
                .map(|i| (h.bins.edges[i + 1] - h.bins.edges[i]) as f32)
                .collect();
            let counts: Vec<f64> = h.hist.counts.iter().map(|&c| c as f64).collect();
            let path = format!("population/histogram_{}", h.score);
            rec.log_static(
                path.as_str(),
                &rerun::BarChart::new(counts)
                    .with_abscissa(centers)
                    .with_widths(widths)
                    .with_color([70, 110, 160]),
            )
            .map_err(|e| self.file.err(e))?;
            views.push(
                BarChartView::new(format!("frames per bin of {} [{}]", h.score, h.unit))
                    .with_origin(format!("/{path}").as_str())
                    .into(),
            );
        }
        let overview = Vertical::new([
            Horizontal::new(views).into(),
            TextDocumentView::new("summary")
                .with_origin("/summary")
                .into(),
        ])
        .with_name("population")
        .into();
        let mut tabs = vec![overview];
        tabs.append(&mut self.tabs);
        let blueprint = Blueprint::new(Tabs::new(tabs))
            .with_time_panel(TimePanel::new().with_timeline("pair_time"))
            .with_auto_views(false);
        let pairs = self.pairs;
        self.file.finish(blueprint)?;
        Ok(pairs)
    }
}

/// The pair's tab of the blueprint.
fn pair_tab(r: &ReviewPair, base: &str) -> ContainerLike {
    let ts = |name: &str, path: String| -> ContainerLike {
        TimeSeriesView::new(name).with_origin(path.as_str()).into()
    };
    Vertical::new([
        Horizontal::new([
            ts("speed [m/s]", format!("/{base}/speed")),
            ts("gap [m]", format!("/{base}/gap")),
            ts("acceleration [m/s²]", format!("/{base}/accel")),
        ])
        .into(),
        Horizontal::new([
            ts("js [nats]", format!("/{base}/js")),
            ts("w2 [m/s²]", format!("/{base}/w2")),
            TextDocumentView::new("pair")
                .with_origin(format!("/{base}/info").as_str())
                .into(),
        ])
        .into(),
        Spatial2DView::new("top-down, follower frame [m]")
            .with_origin(format!("/{base}/topdown").as_str())
            .into(),
    ])
    .with_name(format!("{} ({})", r.pair.pair_id, r.reason))
    .into()
}

/// Where the top-down view draws the two vehicles and the lane, m (follower frame).
#[derive(Debug, Clone, Copy)]
struct TopDown {
    len_f: f64,
    len_l: f64,
    x_start: f64,
    x_end: f64,
}

impl TopDown {
    fn of(p: &Pair) -> TopDown {
        let s = &p.samples;
        let len_f = p.len_foll.unwrap_or(4.5);
        let len_l = p.len_lead.unwrap_or(4.5);
        let max_gap = s.gap.iter().copied().fold(0.0f64, f64::max);
        let x_end = max_gap + len_l + 10.0;
        let x_start = -len_f - 15.0;
        TopDown {
            len_f,
            len_l,
            x_start,
            x_end,
        }
    }
}
