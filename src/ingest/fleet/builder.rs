//! Turning time-ordered ego states and object lists into pairs in bounded memory: a reorder
//! buffer, the leader of each instant, and the current pair resampled to the output rate.

use std::path::Path;

use super::{FleetOptions, trailing_number};
use crate::pairs::{Pair, Samples, SourceSummary};

/// Ego state at one instant.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ego {
    pub(super) t: f64,
    pub(super) v: f64,
    pub(super) a: f64,
    pub(super) lane: i64,
    pub(super) len: f64,
}

/// An object ahead, as seen at one instant.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ahead {
    pub(super) track: i64,
    pub(super) lane: i64,
    pub(super) in_lane: bool,
    pub(super) gap: f64,
    pub(super) v: f64,
    pub(super) a: f64,
    pub(super) len: f64,
}

/// One leader observation with the ego state interpolated to its time.
#[derive(Debug, Clone)]
pub(super) struct Obs {
    pub(super) t: f64,
    pub(super) track: i64,
    pub(super) gap: f64,
    pub(super) v_lead: f64,
    pub(super) a_lead: f64,
    pub(super) len_lead: f64,
    pub(super) v: f64,
    pub(super) a: f64,
    pub(super) lane: i64,
    pub(super) len: f64,
}

pub(super) fn lerp(a: f64, b: f64, w: f64) -> f64 {
    if w == 0.0 {
        a
    } else if w == 1.0 {
        b
    } else {
        a + (b - a) * w
    }
}

/// A decoded message waiting in the reorder buffer.
#[derive(Debug)]
pub(super) enum Event {
    Ego(Ego),
    List(f64, Vec<Ahead>),
}

impl Event {
    pub(super) fn t(&self) -> f64 {
        match self {
            Event::Ego(e) => e.t,
            Event::List(t, _) => *t,
        }
    }
}

/// Heap entry: earliest time first; at equal times ego states before object lists, then
/// arrival order.
pub(super) struct Queued(f64, u8, u64, Event);

impl PartialEq for Queued {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // Reversed: BinaryHeap is a max-heap.
        o.0.total_cmp(&self.0)
            .then(o.1.cmp(&self.1))
            .then(o.2.cmp(&self.2))
    }
}

/// The pair being built: one leader, resampled to the output rate as observations arrive.
pub(super) struct Run {
    pub(super) track: i64,
    pub(super) t0: f64,
    pub(super) len: f64,
    pub(super) len_lead: f64,
    pub(super) last: Obs,
    pub(super) n: usize,
    pub(super) bad: bool,
    pub(super) k: i64,
    pub(super) smp: Samples,
}

/// Builds pairs from time-ordered messages in bounded memory: a reorder buffer of
/// `reorder_window_s`, the last ego state, object lists waiting for the next ego state, and the
/// current run (already resampled).
pub(super) struct Builder<'a> {
    pub(super) path: &'a Path,
    pub(super) opts: &'a FleetOptions,
    pub(super) dt: f64,
    pub(super) min_duration: f64,
    /// The ego's name (vehicle id, else the file stem).
    pub(super) name: String,
    pub(super) heap: std::collections::BinaryHeap<Queued>,
    pub(super) seq: u64,
    pub(super) max_t: f64,
    /// Time of the last event taken out of the buffer.
    pub(super) watermark: f64,
    pub(super) late: usize,
    pub(super) prev_ego: Option<Ego>,
    pub(super) last_list_t: f64,
    pub(super) pending: std::collections::VecDeque<(f64, Vec<Ahead>)>,
    pub(super) run: Option<Run>,
    pub(super) count: std::collections::HashMap<i64, usize>,
    pub(super) pairs: Vec<Pair>,
    pub(super) ego_dts: Vec<f64>,
    pub(super) ego_messages: usize,
    pub(super) object_messages: usize,
}

impl<'a> Builder<'a> {
    pub(super) fn new(
        path: &'a Path,
        stem: &str,
        opts: &'a FleetOptions,
        extract: &crate::pairs::ExtractOptions,
    ) -> Self {
        Builder {
            path,
            opts,
            dt: 1.0 / extract.rate_hz,
            min_duration: extract.min_duration_s,
            name: stem.to_string(),
            heap: Default::default(),
            seq: 0,
            max_t: f64::NEG_INFINITY,
            watermark: f64::NEG_INFINITY,
            late: 0,
            prev_ego: None,
            last_list_t: f64::NAN,
            pending: Default::default(),
            run: None,
            count: Default::default(),
            pairs: Vec::new(),
            ego_dts: Vec::new(),
            ego_messages: 0,
            object_messages: 0,
        }
    }

    pub(super) fn push(&mut self, ev: Event, summary: &mut SourceSummary) {
        let t = ev.t();
        if !t.is_finite() || t < self.watermark {
            self.late += 1;
            return;
        }
        match &ev {
            Event::Ego(_) => self.ego_messages += 1,
            Event::List(..) => self.object_messages += 1,
        }
        let kind = u8::from(matches!(ev, Event::List(..)));
        self.heap.push(Queued(t, kind, self.seq, ev));
        self.seq += 1;
        self.max_t = self.max_t.max(t);
        while self
            .heap
            .peek()
            .is_some_and(|q| q.0 < self.max_t - self.opts.reorder_window_s)
        {
            let q = self.heap.pop().expect("peeked");
            self.watermark = q.0;
            self.process(q.3, summary);
        }
    }

    pub(super) fn process(&mut self, ev: Event, summary: &mut SourceSummary) {
        match ev {
            Event::Ego(e) => {
                if let Some(p) = &self.prev_ego {
                    if e.t == p.t {
                        return;
                    }
                    if self.ego_dts.len() < 10_000 {
                        self.ego_dts.push(e.t - p.t);
                    }
                }
                while let Some((t, _)) = self.pending.front() {
                    if *t > e.t {
                        break;
                    }
                    let (t, ahead) = self.pending.pop_front().expect("front");
                    let state = match &self.prev_ego {
                        _ if t == e.t => Some((e.v, e.a, e.lane, e.len)),
                        Some(p) if t == p.t => Some((p.v, p.a, p.lane, p.len)),
                        Some(p) if p.t < t && e.t - p.t <= self.opts.max_hole_s => {
                            let w = (t - p.t) / (e.t - p.t);
                            let lane = if w < 0.5 { p.lane } else { e.lane };
                            Some((lerp(p.v, e.v, w), lerp(p.a, e.a, w), lane, p.len))
                        }
                        _ => None,
                    };
                    if let Some(st) = state {
                        self.observe(t, &ahead, st, summary);
                    }
                }
                self.prev_ego = Some(e);
            }
            Event::List(t, ahead) => {
                if t == self.last_list_t {
                    return;
                }
                self.last_list_t = t;
                self.pending.push_back((t, ahead));
            }
        }
    }

    /// One object list with the ego state (v, a, lane, length) at its time.
    pub(super) fn observe(
        &mut self,
        t: f64,
        ahead: &[Ahead],
        (v, a, lane, len): (f64, f64, i64, f64),
        summary: &mut SourceSummary,
    ) {
        let leader = ahead
            .iter()
            .filter(|o| o.in_lane || (o.lane != 0 && o.lane == lane))
            .min_by(|x, y| x.gap.total_cmp(&y.gap));
        let Some(l) = leader else {
            // No leader at this instant: the run goes on if one returns within --max-hole.
            return;
        };
        let o = Obs {
            t,
            track: l.track,
            gap: l.gap,
            v_lead: l.v,
            a_lead: l.a,
            len_lead: l.len,
            v,
            a,
            lane,
            len,
        };
        let same = self
            .run
            .as_ref()
            .is_some_and(|r| r.track == o.track && o.t - r.last.t <= self.opts.max_hole_s);
        if !same {
            self.end_run(summary);
            summary.candidates += 1;
            *self.count.entry(o.track).or_default() += 1;
            let mut r = Run {
                track: o.track,
                t0: o.t,
                len: o.len,
                len_lead: o.len_lead,
                last: o.clone(),
                n: 1,
                bad: false,
                k: 1,
                smp: Samples::default(),
            };
            Self::emit(&mut r, o.t, &o, &o, 0.0);
            self.run = Some(r);
            return;
        }
        let dt = self.dt;
        let r = self.run.as_mut().expect("same run");
        loop {
            let tk = r.t0 + r.k as f64 * dt;
            if tk > o.t + 1e-9 {
                break;
            }
            if (tk - o.t).abs() <= 1e-9 {
                Self::emit(r, tk, &o, &o, 0.0);
            } else {
                let last = r.last.clone();
                let w = ((tk - last.t) / (o.t - last.t)).clamp(0.0, 1.0);
                Self::emit(r, tk, &last, &o, w);
            }
            r.k += 1;
        }
        r.last = o;
        r.n += 1;
    }

    /// Appends the sample at grid time `t`, `w` of the way from `x0` to `x1`.
    pub(super) fn emit(r: &mut Run, t: f64, x0: &Obs, x1: &Obs, w: f64) {
        let f = |a: f64, b: f64| lerp(a, b, w);
        let v = f(x0.v, x1.v);
        let vl = f(x0.v_lead, x1.v_lead);
        let vals = [
            v,
            f(x0.a, x1.a),
            vl,
            f(x0.a_lead, x1.a_lead),
            f(x0.gap, x1.gap),
        ];
        if !vals.iter().all(|x| x.is_finite()) {
            r.bad = true;
        }
        let s = &mut r.smp;
        s.frame.push((t * 1000.0).round() as i64);
        s.t_s.push(t);
        s.v_foll.push(v);
        s.a_foll.push(vals[1]);
        s.v_lead.push(vl);
        s.a_lead.push(Some(vals[3]));
        s.dv.push(v - vl);
        s.gap.push(vals[4]);
        s.lane.push(Some(if w < 0.5 { x0.lane } else { x1.lane }));
    }

    pub(super) fn end_run(&mut self, summary: &mut SourceSummary) {
        let Some(r) = self.run.take() else {
            return;
        };
        let span = r.last.t - r.t0;
        let period = if r.n > 1 {
            span / (r.n - 1) as f64
        } else {
            0.0
        };
        if r.bad {
            summary.remove("non_finite");
            return;
        }
        if r.n < 2 || span + period < self.min_duration - 1e-9 {
            summary.remove("too_short");
            return;
        }
        let k = self.count[&r.track] - 1;
        self.pairs.push(Pair {
            pair_id: format!("fleet:{}:l{}:{k}", self.name, r.track),
            source: self.path.display().to_string(),
            recording: self.name.clone(),
            follower_id: trailing_number(&self.name),
            leader_id: Some(r.track),
            len_foll: r.len.is_finite().then_some(r.len),
            len_lead: r.len_lead.is_finite().then_some(r.len_lead),
            samples: r.smp,
        });
    }

    /// Drains the buffer, closes the last run and returns the pairs.
    pub(super) fn finish(mut self, summary: &mut SourceSummary) -> Vec<Pair> {
        while let Some(q) = self.heap.pop() {
            self.process(q.3, summary);
        }
        // Object lists at the time of the last ego state still have their ego state.
        if let Some(p) = self.prev_ego.clone() {
            while let Some((t, ahead)) = self.pending.pop_front() {
                if t == p.t {
                    self.observe(t, &ahead, (p.v, p.a, p.lane, p.len), summary);
                }
            }
        }
        self.end_run(summary);
        let mut d = std::mem::take(&mut self.ego_dts);
        d.retain(|x| *x > 0.0);
        d.sort_by(f64::total_cmp);
        summary.source_rate_hz = d.get(d.len() / 2).map_or(f64::NAN, |m| 1.0 / m);
        if self.late > 0 {
            summary.notes.push(format!(
                "{} messages came more than {} s of log time out of order and were dropped (--reorder-window)",
                self.late, self.opts.reorder_window_s
            ));
        }
        self.pairs
    }
}
