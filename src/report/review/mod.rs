//! The review recording (`review.rrd`) for the rerun viewer (rerun 0.36).
//!
//! Entity layout (pair ids are made path-safe: characters other than letters, digits, `-` and
//! `_` become `_`; the original id is in `pairs/<id>/info`):
//! - `review/index` (markdown: the reviewed pairs in tab order with rank, score, duration,
//!   speed range, flags and entity path), `summary` (text), `population/histogram_js`,
//!   `population/histogram_w2` (bar charts, one bar per bin at the bin centre, bar width = bin
//!   width);
//! - `pairs/<id>/speed/{v_foll,v_lead}` m/s, `pairs/<id>/gap/gap` m,
//!   `pairs/<id>/accel/{a_foll,a_lead}` m/s², `pairs/<id>/js/js` nats, `pairs/<id>/w2/w2` m/s²;
//! - on the sampling score (`pairs/<id>/<score>/...`): the frames of the smallest subset of each
//!   kind as points (`interactive`, `non_interactive`, `random`), and the thresholds of those
//!   subsets as lines (`threshold_interactive`, `threshold_non_interactive`);
//! - data-quality flags ([`crate::pairs::quality`]) as crosses at their worst sample, on the
//!   acceleration plot (`pairs/<id>/accel/flagged`, m/s²) or the gap plot
//!   (`pairs/<id>/gap/flagged`, m);
//! - `pairs/<id>/topdown/{lane,marks,follower,leader}`: a top-down view in metres in the
//!   follower's frame (follower front bumper at x = 0, leader ahead at the gap); lane marks move
//!   backwards at the follower's speed, so the view shows both the gap and the motion;
//! - `pairs/<id>/info`: the pair id, source, why it is reviewed, its subsets and flags.
//!
//! Time lines: `pair_time` (s from the pair's most intense frame — the frame with the highest
//! sampling score — so every pair's intense moment is at 0; the blueprint's default) and
//! `recording_time` (s, the source's own clock). A blueprint is sent: an overview tab (index and
//! histograms), the summary, then one tab per reviewed pair in the order of [`Why`]: the most
//! interactive by rank, then the random ones. The pair tabs' plots show the pair's own time
//! range on `pair_time`.

mod layout;
mod text;
mod why;

use std::path::Path;

use rerun::components::MarkerShape;

use crate::io::blueprint::{Container, Layout, Part, TimePanel, View};
use crate::io::rrd::RrdFile;

use crate::Result;
use crate::histogram::{Bins, Histogram};
use crate::pairs::Pair;
use crate::pairs::quality::{Check, Flag};
use crate::sample::{Kind, fmt_pct};

use layout::pair_tab;
use text::{index_line, index_markdown, info_markdown};
pub use why::Why;

/// The frames of one subset in one reviewed pair.
#[derive(Debug, Clone)]
pub struct Marks {
    /// Subset file stem, e.g. `interactive_3pct`.
    pub subset: String,
    pub kind: Kind,
    /// Subset size, percent (see [`crate::sample::SubsetSpec`]).
    pub pct: f64,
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
    pub why: Why,
    /// Name of the sampling score (`js` or `w2`).
    pub by: &'a str,
    pub marks: Vec<Marks>,
    /// The pair's data-quality flags.
    pub flags: &'a [Flag],
}

impl ReviewPair<'_> {
    /// The sampling score of scored frame `k`.
    fn by_value(&self, k: usize) -> f64 {
        if self.by == "w2" {
            self.w2[k]
        } else {
            self.js[k]
        }
    }

    /// The scored frame with the highest finite sampling score (the first of equals), as
    /// (sample index, score).
    pub fn peak(&self) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for k in 0..self.scored.len() {
            let v = self.by_value(k);
            if v.is_finite() && best.is_none_or(|(_, b)| v > b) {
                best = Some((self.scored[k], v));
            }
        }
        best
    }

    /// The smallest subset of `kind`.
    fn tightest(&self, kind: Kind) -> Option<&Marks> {
        self.marks
            .iter()
            .filter(|m| m.kind == kind)
            .min_by(|a, b| a.pct.total_cmp(&b.pct))
    }

    /// The tab name: tag, mean score, a warning sign when flagged, the pair id.
    fn tab_name(&self) -> String {
        let warn = if self.flags.is_empty() { "" } else { " ⚠" };
        format!(
            "{} {} {:.3}{warn} · {}",
            self.why.tag(),
            self.by,
            self.why.mean(),
            self.pair.pair_id
        )
    }
}

/// A population histogram to show.
#[derive(Debug, Clone)]
pub struct ReviewHistogram<'a> {
    pub score: &'a str,
    pub unit: &'a str,
    pub bins: &'a Bins,
    pub hist: &'a Histogram,
}

/// One line of the review index, and the pair's tab.
struct Reviewed {
    why: Why,
    line: String,
    tab: Container,
}

/// Writes `review.rrd` pair by pair; the file appears on [`ReviewWriter::finish`].
pub struct ReviewWriter {
    file: RrdFile,
    reviewed: Vec<Reviewed>,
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

fn kind_color(k: Kind) -> [u8; 3] {
    match k {
        Kind::Interactive => [220, 40, 40],
        Kind::NonInteractive => [40, 90, 230],
        Kind::Random => [110, 110, 110],
    }
}

fn kind_marker(k: Kind) -> MarkerShape {
    match k {
        Kind::Interactive => MarkerShape::Up,
        Kind::NonInteractive => MarkerShape::Down,
        Kind::Random => MarkerShape::Circle,
    }
}

/// Where a flag is drawn: the acceleration plot for accelerations and speed changes, the gap
/// plot for the gap and its rate.
fn flag_plot(f: &Flag) -> &'static str {
    match f.check {
        Check::Accel | Check::SpeedChange | Check::SpeedStep => "accel",
        Check::Kinematics | Check::Gap => "gap",
    }
}

/// The value a flag's cross is drawn at, in its plot's unit (m/s², m).
fn flag_value(p: &Pair, f: &Flag) -> f64 {
    match f.check {
        Check::Kinematics => p.samples.gap[f.worst_sample],
        _ => f.worst,
    }
}

impl ReviewWriter {
    /// Starts the recording for `dest`.
    pub fn create(dest: &Path) -> Result<Self> {
        Ok(ReviewWriter {
            file: RrdFile::create(dest)?,
            reviewed: Vec::new(),
        })
    }

    /// Logs one pair: the series' styles, the static scene, every frame, and its tab.
    pub fn add_pair(&mut self, r: &ReviewPair) -> Result<()> {
        let base = format!("pairs/{}", path_safe(&r.pair.pair_id));
        let geo = TopDown::of(r.pair);
        let peak = r.peak();
        let t0 = match peak {
            Some((i, _)) => r.pair.samples.t_s[i],
            None => r.pair.samples.t_s.first().copied().unwrap_or(0.0),
        };
        self.log_styles(r, &base)?;
        self.log_scene(r, &base, &geo, peak)?;
        self.log_frames(r, &base, &geo, t0)?;
        self.file.rec().reset_time();
        self.reviewed.push(Reviewed {
            why: r.why,
            line: index_line(r, &base, peak),
            tab: pair_tab(r, &base, t0),
        });
        Ok(())
    }

    /// The static styles of the pair's series: names, colours, subset markers.
    fn log_styles(&self, r: &ReviewPair, base: &str) -> Result<()> {
        let rec = self.file.rec();
        let s = &r.pair.samples;
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let line = |path: &str, name: &str, color: [u8; 3], width: f32| -> Result<()> {
            rec.log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_widths([width]),
            )
            .map_err(e)
        };
        let points = |path: &str, name: &str, color: [u8; 3], m: MarkerShape, size: f32| {
            rec.log_static(
                path,
                &rerun::SeriesPoints::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_markers([m])
                    .with_marker_sizes([size]),
            )
            .map_err(e)
        };
        let (follower, leader) = ([20, 90, 200], [230, 120, 20]);
        line(
            &format!("{base}/speed/v_foll"),
            "v_foll [m/s]",
            follower,
            2.0,
        )?;
        line(&format!("{base}/speed/v_lead"), "v_lead [m/s]", leader, 2.0)?;
        line(&format!("{base}/gap/gap"), "gap [m]", [30, 140, 60], 2.0)?;
        line(
            &format!("{base}/accel/a_foll"),
            "a_foll [m/s²]",
            follower,
            2.0,
        )?;
        if s.a_lead.iter().any(|a| a.is_some()) {
            line(
                &format!("{base}/accel/a_lead"),
                "a_lead [m/s²]",
                leader,
                2.0,
            )?;
        }
        line(&format!("{base}/js/js"), "js [nats]", [120, 40, 160], 2.0)?;
        line(&format!("{base}/w2/w2"), "w2 [m/s²]", [120, 40, 160], 2.0)?;
        let by = r.by;
        for kind in Kind::ALL {
            let Some(m) = r.tightest(kind) else { continue };
            let what = match kind {
                Kind::Interactive => format!("top {} %", fmt_pct(m.pct)),
                Kind::NonInteractive => format!("bottom {} %", fmt_pct(m.pct)),
                Kind::Random => format!("random {} %", fmt_pct(2.0 * m.pct)),
            };
            points(
                &format!("{base}/{by}/{}", kind.name()),
                &format!("{} ({what})", kind.name().replace('_', "-")),
                kind_color(kind),
                kind_marker(kind),
                4.0,
            )?;
            if let Some(th) = m.threshold {
                let op = if kind == Kind::Interactive {
                    "≥"
                } else {
                    "≤"
                };
                line(
                    &format!("{base}/{by}/threshold_{}", kind.name()),
                    &format!("{what}: {by} {op} {th:.4}"),
                    kind_color(kind),
                    1.0,
                )?;
            }
        }
        for plot in ["accel", "gap"] {
            if r.flags.iter().any(|f| flag_plot(f) == plot) {
                points(
                    &format!("{base}/{plot}/flagged"),
                    "data-quality flag",
                    [0, 0, 0],
                    MarkerShape::Cross,
                    7.0,
                )?;
            }
        }
        Ok(())
    }

    /// The lane lines and the pair's info document.
    fn log_scene(
        &self,
        r: &ReviewPair,
        base: &str,
        geo: &TopDown,
        peak: Option<(usize, f64)>,
    ) -> Result<()> {
        let rec = self.file.rec();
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
        rec.log_static(
            format!("{base}/info"),
            &rerun::TextDocument::from_markdown(info_markdown(r, peak)),
        )
        .map_err(e)?;
        Ok(())
    }

    /// Every sample of the pair on `pair_time` (s from `t0`) and `recording_time`: the series,
    /// the scores, the subset markers, the flags and the top-down view.
    fn log_frames(&self, r: &ReviewPair, base: &str, geo: &TopDown, t0: f64) -> Result<()> {
        let rec = self.file.rec();
        let s = &r.pair.samples;
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let by = r.by;
        let tight: Vec<(Kind, &Marks)> = Kind::ALL
            .iter()
            .filter_map(|&k| r.tightest(k).map(|m| (k, m)))
            .collect();
        // (sample, kind) of every marked frame, in sample order.
        let mut marks_at: Vec<(usize, Kind)> = tight
            .iter()
            .flat_map(|&(k, m)| m.samples.iter().map(move |&i| (i, k)))
            .collect();
        marks_at.sort_unstable();
        let mut flags_at: Vec<(usize, &Flag)> =
            r.flags.iter().map(|f| (f.worst_sample, f)).collect();
        flags_at.sort_by_key(|&(i, f)| (i, f.severity, f.check, f.who));
        let (mut mk, mut fk, mut score_row) = (0usize, 0usize, 0usize);
        let mut x_f = 0.0f64; // distance the follower has driven, m
        let sc = |v: f64| rerun::Scalars::single(v);
        for i in 0..s.len() {
            if i > 0 {
                x_f += 0.5 * (s.v_foll[i] + s.v_foll[i - 1]) * (s.t_s[i] - s.t_s[i - 1]);
            }
            set_secs(rec, "pair_time", s.t_s[i] - t0);
            set_secs(rec, "recording_time", s.t_s[i]);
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
                by_value = Some(r.by_value(score_row));
                score_row += 1;
            }
            while mk < marks_at.len() && marks_at[mk].0 == i {
                if let Some(v) = by_value {
                    let kind = marks_at[mk].1;
                    rec.log(format!("{base}/{by}/{}", kind.name()), &sc(v))
                        .map_err(e)?;
                }
                mk += 1;
            }
            while fk < flags_at.len() && flags_at[fk].0 == i {
                let f = flags_at[fk].1;
                let plot = flag_plot(f);
                rec.log(format!("{base}/{plot}/flagged"), &sc(flag_value(r.pair, f)))
                    .map_err(e)?;
                fk += 1;
            }
            if i == 0 || i + 1 == s.len() {
                for &(k, m) in &tight {
                    if let Some(th) = m.threshold {
                        rec.log(format!("{base}/{by}/threshold_{}", k.name()), &sc(th))
                            .map_err(e)?;
                    }
                }
            }
            self.log_topdown(base, geo, s, i, x_f)?;
        }
        Ok(())
    }

    /// The top-down view of sample `i` in the follower's frame (`x_f`: distance the follower
    /// has driven, m).
    fn log_topdown(
        &self,
        base: &str,
        geo: &TopDown,
        s: &crate::pairs::Samples,
        i: usize,
        x_f: f64,
    ) -> Result<()> {
        let rec = self.file.rec();
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        let TopDown {
            len_f,
            len_l,
            x_start,
            x_end,
        } = *geo;
        let gap = s.gap[i];
        rec.log(
            format!("{base}/topdown/follower"),
            &rerun::Boxes2D::from_mins_and_sizes([(-len_f as f32, -0.9)], [(len_f as f32, 1.8)])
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
        .map_err(e)
    }

    /// Logs the index, the population histograms and the summary, sends the blueprint and
    /// moves the file into place. Returns the number of reviewed pairs.
    pub fn finish(mut self, hists: &[ReviewHistogram], summary_md: &str) -> Result<usize> {
        let rec = self.file.rec();
        let e = |e: rerun::RecordingStreamError| self.file.err(e);
        self.reviewed.sort_by_key(|r| r.why.order());
        rec.log_static("summary", &rerun::TextDocument::from_markdown(summary_md))
            .map_err(e)?;
        rec.log_static(
            "review/index",
            &rerun::TextDocument::from_markdown(index_markdown(&self.reviewed)),
        )
        .map_err(e)?;
        let mut views: Vec<Part> = Vec::new();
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
            .map_err(e)?;
            views.push(
                View::bar_chart(
                    format!("frames per bin of {} [{}]", h.score, h.unit),
                    format!("/{path}"),
                )
                .no_legend()
                .into(),
            );
        }
        let overview = Container::new(
            Layout::Horizontal,
            vec![
                View::text_document("reviewed pairs, in tab order", "/review/index").into(),
                Container::new(Layout::Vertical, views).into(),
            ],
        )
        .shares(vec![3.0, 2.0])
        .named("overview");
        let summary = Container::new(
            Layout::Vertical,
            vec![View::text_document("summary", "/summary").into()],
        )
        .named("summary");
        let mut tabs: Vec<Part> = vec![overview.into(), summary.into()];
        let pairs = self.reviewed.len();
        tabs.extend(self.reviewed.drain(..).map(|r| r.tab.into()));
        let root = Container::new(Layout::Tabs, tabs).active(0);
        let time = TimePanel {
            timeline: Some("pair_time".into()),
            paused: true,
        };
        self.file.finish_with(&root, &time)?;
        Ok(pairs)
    }
}

/// Sets a duration timeline to `secs`, which may be negative (`set_duration_secs` goes through
/// `std::time::Duration` and drops negative times).
fn set_secs(rec: &rerun::RecordingStream, timeline: &'static str, secs: f64) {
    rec.set_time(
        timeline,
        rerun::TimeCell::from_duration_nanos((secs * 1e9).round() as i64),
    );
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
