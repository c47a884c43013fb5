//! Turning time-ordered ego states and object lists into pairs in bounded memory: a reorder
//! buffer, the leader of each instant, and the current pair resampled to the output rate.

use std::path::Path;

use super::geometry::{self, ListFrame, Pose, Tally};
use super::ros::layout::RawObjects;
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
    /// World pose (ROS logs), for objects given with poses.
    pub(super) pose: Option<Pose>,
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
    /// Ego longitudinal acceleration (m/s²) at a time (s): ROS logs with a separate topic.
    Accel(f64, f64),
    Ego(Ego),
    List(f64, Vec<Ahead>),
    /// Objects with poses (ROS logs), matched to the ego's path when the ego pose is known.
    Scene(f64, RawObjects),
}

impl Event {
    pub(super) fn t(&self) -> f64 {
        match self {
            Event::Accel(t, _) => *t,
            Event::Ego(e) => e.t,
            Event::List(t, _) | Event::Scene(t, _) => *t,
        }
    }
    fn kind(&self) -> u8 {
        match self {
            Event::Accel(..) => 0,
            Event::Ego(_) => 1,
            Event::List(..) | Event::Scene(..) => 2,
        }
    }
}

/// An object list waiting for the ego state at its time.
#[derive(Debug)]
pub(super) enum Waiting {
    Ahead(Vec<Ahead>),
    Scene(RawObjects),
}

/// The geometry of ROS logs: how object lists are matched to the ego's path.
#[derive(Debug, Default)]
pub(super) struct Geo {
    pub(super) corridor: geometry::Corridor,
    /// The frame object lists are in, when the mapping says (else from the frame ids).
    pub(super) list_frame: Option<ListFrame>,
    /// World and ego frame ids of the odometry.
    pub(super) ego_frames: Option<(String, String)>,
    pub(super) tally: Tally,
    /// base_link to the ego's front bumper as known while reading (the log's vehicle_info once
    /// seen, else the options'), m: keeps objects beside the ego out of the candidates.
    pub(super) front: f64,
    /// Object lists whose frame is neither the ego's world frame nor its own: (count, frame).
    pub(super) unknown_frame: (usize, String),
    /// Object lists in each frame kind (world, ego).
    pub(super) lists: [usize; 2],
    /// Accelerations and leader speeds filled by differentiation: ego accel, leader speed, leader accel.
    pub(super) derived: [usize; 3],
    /// Frames whose ego acceleration came from the acceleration topic.
    pub(super) accel_measured: usize,
}

/// Heap entry: earliest time first; at equal times accelerations, then ego states, then object
/// lists, then arrival order.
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

/// The reorder buffer: events taken out earliest first by (time, kind, arrival), as one heap
/// would give them (arrival makes every key unique). Fleet logs come mostly in time order, so
/// an event at or after the last one queued joins a queue in arrival order (O(1), and the queue
/// stays sorted); only events that come out of order go to a heap. The earlier of the two
/// fronts comes out first. (One heap of every event took an eighth of a protobuf log's read.)
#[derive(Default)]
pub(super) struct Reorder {
    run: std::collections::VecDeque<Queued>,
    heap: std::collections::BinaryHeap<Queued>,
}

impl Reorder {
    /// Queues `q`. (`Queued`'s order is reversed: greater is earlier.)
    pub(super) fn push(&mut self, q: Queued) {
        match self.run.back() {
            Some(last) if q > *last => self.heap.push(q),
            _ => self.run.push_back(q),
        }
    }

    /// Whether the front of the queue or of the heap is the earliest event.
    fn run_first(&self) -> Option<bool> {
        match (self.run.front(), self.heap.peek()) {
            (None, None) => None,
            (Some(_), None) => Some(true),
            (None, Some(_)) => Some(false),
            (Some(a), Some(b)) => Some(a > b),
        }
    }

    /// The time of the earliest event.
    pub(super) fn earliest(&self) -> Option<f64> {
        match self.run_first()? {
            true => self.run.front().map(|q| q.0),
            false => self.heap.peek().map(|q| q.0),
        }
    }

    /// Takes out the earliest event.
    pub(super) fn pop(&mut self) -> Option<Queued> {
        match self.run_first()? {
            true => self.run.pop_front(),
            false => self.heap.pop(),
        }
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
    /// Fill missing accelerations and leader speeds by differentiation (ROS logs).
    pub(super) derive: bool,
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
    pub(super) heap: Reorder,
    pub(super) seq: u64,
    pub(super) max_t: f64,
    /// Time of the last event taken out of the buffer.
    pub(super) watermark: f64,
    pub(super) late: usize,
    pub(super) prev_ego: Option<Ego>,
    pub(super) last_list_t: f64,
    pub(super) pending: std::collections::VecDeque<(f64, Waiting)>,
    /// The latest ego acceleration (time s, m/s²) of a separate acceleration topic.
    pub(super) accel: Option<(f64, f64)>,
    /// ROS logs: leaders from geometry; missing accelerations and leader speeds differentiated.
    pub(super) geo: Option<Geo>,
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
            accel: None,
            geo: None,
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
            Event::List(..) | Event::Scene(..) => self.object_messages += 1,
            Event::Accel(..) => {}
        }
        let kind = ev.kind();
        self.heap.push(Queued(t, kind, self.seq, ev));
        self.seq += 1;
        self.max_t = self.max_t.max(t);
        while self
            .heap
            .earliest()
            .is_some_and(|t| t < self.max_t - self.opts.reorder_window_s)
        {
            let q = self.heap.pop().expect("peeked");
            self.watermark = q.0;
            self.process(q.3, summary);
        }
    }

    pub(super) fn process(&mut self, ev: Event, summary: &mut SourceSummary) {
        match ev {
            Event::Accel(t, a) => self.accel = Some((t, a)),
            Event::Ego(mut e) => {
                // Zero-order hold of the acceleration topic: its latest value at or before the
                // pose, if not older than --max-hole.
                if e.a.is_nan()
                    && let Some((ta, a)) = self.accel
                    && e.t - ta <= self.opts.max_hole_s
                {
                    e.a = a;
                    if let Some(g) = &mut self.geo {
                        g.accel_measured += 1;
                    }
                }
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
                        _ if t == e.t => Some((e.v, e.a, e.lane, e.len, e.pose)),
                        Some(p) if t == p.t => Some((p.v, p.a, p.lane, p.len, p.pose)),
                        Some(p) if p.t < t && e.t - p.t <= self.opts.max_hole_s => {
                            let w = (t - p.t) / (e.t - p.t);
                            let lane = if w < 0.5 { p.lane } else { e.lane };
                            let pose = match (&p.pose, &e.pose) {
                                (Some(a), Some(b)) => Some(geometry::lerp_pose(a, b, w)),
                                _ => None,
                            };
                            Some((lerp(p.v, e.v, w), lerp(p.a, e.a, w), lane, p.len, pose))
                        }
                        _ => None,
                    };
                    if let Some((v, a, lane, len, pose)) = state {
                        self.observe_waiting(t, ahead, (v, a, lane, len), pose, summary);
                    }
                }
                self.prev_ego = Some(e);
            }
            Event::List(t, ahead) => {
                if t == self.last_list_t {
                    return;
                }
                self.last_list_t = t;
                self.drop_unusable(t);
                self.pending.push_back((t, Waiting::Ahead(ahead)));
            }
            Event::Scene(t, objects) => {
                if t == self.last_list_t {
                    return;
                }
                self.last_list_t = t;
                self.drop_unusable(t);
                self.pending.push_back((t, Waiting::Scene(objects)));
            }
        }
    }

    /// Lists waiting since before `t − max_hole` can no longer get an ego state (events come in
    /// time order, so the next ego state is after `t` and more than a hole from the last one
    /// before them): dropped, so that a log whose ego stream stops does not fill memory.
    fn drop_unusable(&mut self, t: f64) {
        while self
            .pending
            .front()
            .is_some_and(|(tp, _)| *tp < t - self.opts.max_hole_s)
        {
            self.pending.pop_front();
        }
    }

    /// An object list with the ego state at its time: objects with poses are matched to the
    /// ego's path first.
    fn observe_waiting(
        &mut self,
        t: f64,
        w: Waiting,
        st: (f64, f64, i64, f64),
        pose: Option<Pose>,
        summary: &mut SourceSummary,
    ) {
        match w {
            Waiting::Ahead(a) => self.observe(t, &a, st, summary),
            Waiting::Scene(objects) => {
                let Some(g) = &mut self.geo else { return };
                let frame = g.list_frame.or_else(|| {
                    let (world, own) = g.ego_frames.as_ref()?;
                    // ROS 1 writes `/map`, ROS 2 `map`; an empty id says nothing.
                    let id = |s: &str| s.trim_start_matches('/').to_string();
                    let f = id(&objects.frame);
                    if f.is_empty() {
                        None
                    } else if f == id(own) || f == "base_link" {
                        Some(ListFrame::Ego)
                    } else if f == id(world) {
                        Some(ListFrame::World)
                    } else {
                        None
                    }
                });
                let (Some(frame), Some(pose)) = (frame, pose) else {
                    g.unknown_frame.0 += 1;
                    if g.unknown_frame.1.is_empty() {
                        g.unknown_frame.1 = objects.frame.clone();
                    }
                    return;
                };
                g.lists[usize::from(frame == ListFrame::Ego)] += 1;
                let ahead = geometry::candidates(
                    &objects,
                    frame,
                    &pose,
                    (st.0, g.front),
                    &g.corridor,
                    &mut g.tally,
                );
                self.observe(t, &ahead, st, summary);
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
                derive: self.geo.is_some(),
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
        // ROS logs: missing accelerations and leader speeds are differentiated when the pair
        // ends; the speed and the gap must be there.
        let complete = vals.iter().all(|x| x.is_finite());
        if !(complete || r.derive && v.is_finite() && vals[4].is_finite()) {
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
        let Some(mut r) = self.run.take() else {
            return;
        };
        if r.derive
            && !r.bad
            && let Some(g) = &mut self.geo
        {
            let d = derive_missing(&mut r.smp, self.dt);
            for (x, y) in g.derived.iter_mut().zip(d) {
                *x += y;
            }
            if !r
                .smp
                .a_foll
                .iter()
                .chain(&r.smp.v_lead)
                .all(|x| x.is_finite())
                || !r.smp.a_lead.iter().all(|x| x.is_some_and(f64::is_finite))
            {
                r.bad = true;
            }
        }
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
    pub(super) fn finish(mut self, summary: &mut SourceSummary) -> (Vec<Pair>, Option<Geo>) {
        while let Some(q) = self.heap.pop() {
            self.process(q.3, summary);
        }
        // Object lists at the time of the last ego state still have their ego state.
        if let Some(p) = self.prev_ego.clone() {
            while let Some((t, w)) = self.pending.pop_front() {
                if t == p.t {
                    self.observe_waiting(t, w, (p.v, p.a, p.lane, p.len), p.pose, summary);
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
        (self.pairs, self.geo)
    }
}

/// Half-width of the differentiation window, s: a local linear fit over ±0.25 s of samples
/// (a first-order Savitzky–Golay derivative; one sample either side at 5 Hz).
pub(super) const DERIVATIVE_HALF_WINDOW_S: f64 = 0.25;

/// The slope of `y` (sampled every `dt`) at every sample: least squares over the centred
/// window of ±[`DERIVATIVE_HALF_WINDOW_S`], narrowed symmetrically at the ends, and a one-sided
/// second-order difference at the first and last sample.
pub(super) fn slope(y: &[f64], dt: f64) -> Vec<f64> {
    let n = y.len();
    let h = ((DERIVATIVE_HALF_WINDOW_S / dt).round() as usize).max(1);
    (0..n)
        .map(|i| {
            if n < 2 {
                return f64::NAN;
            }
            let m = h.min(i).min(n - 1 - i);
            if m == 0 {
                // One-sided, second order where three samples exist.
                return match (i == 0, n) {
                    (true, 2) => (y[1] - y[0]) / dt,
                    (false, 2) => (y[1] - y[0]) / dt,
                    (true, _) => (-3.0 * y[0] + 4.0 * y[1] - y[2]) / (2.0 * dt),
                    (false, _) => (3.0 * y[n - 1] - 4.0 * y[n - 2] + y[n - 3]) / (2.0 * dt),
                };
            }
            let (mut num, mut den) = (0.0, 0.0);
            for k in 1..=m {
                num += k as f64 * (y[i + k] - y[i - k]);
                den += 2.0 * (k * k) as f64;
            }
            num / (den * dt)
        })
        .collect()
}

/// Fills what a ROS log did not carry: the ego's acceleration from its speed, the leader's
/// speed from the ego's speed and the gap's rate (v_lead = v_foll + d gap/dt), the leader's
/// acceleration from its speed. Returns how many samples of each were filled.
pub(super) fn derive_missing(s: &mut Samples, dt: f64) -> [usize; 3] {
    let mut filled = [0; 3];
    if s.a_foll.iter().any(|x| !x.is_finite()) {
        let d = slope(&s.v_foll, dt);
        for (a, d) in s.a_foll.iter_mut().zip(d) {
            if !a.is_finite() {
                *a = d;
                filled[0] += 1;
            }
        }
    }
    if s.v_lead.iter().any(|x| !x.is_finite()) {
        let d = slope(&s.gap, dt);
        for ((vl, v), d) in s.v_lead.iter_mut().zip(&s.v_foll).zip(d) {
            if !vl.is_finite() {
                *vl = v + d;
                filled[1] += 1;
            }
        }
    }
    if s.a_lead.iter().any(|x| !x.is_some_and(f64::is_finite)) {
        let d = slope(&s.v_lead, dt);
        for (al, d) in s.a_lead.iter_mut().zip(d) {
            if !al.is_some_and(f64::is_finite) {
                *al = Some(d);
                filled[2] += 1;
            }
        }
    }
    for ((dv, v), vl) in s.dv.iter_mut().zip(&s.v_foll).zip(&s.v_lead) {
        *dv = v - vl;
    }
    filled
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// The queue-and-heap buffer gives events in the order of one heap, for streams in order,
    /// slightly out of order, with equal times, and shuffled, pushes and pops interleaved.
    #[test]
    fn reorder_gives_the_order_of_one_heap() {
        let mut rng = StdRng::seed_from_u64(3);
        for case in 0..200 {
            let mut mine = Reorder::default();
            let mut heap = std::collections::BinaryHeap::new();
            let disorder = [0.0, 0.05, 0.5, 1.0][case % 4];
            let mut t = 0.0f64;
            for seq in 0..500u64 {
                t += 0.04;
                let te = if rng.random_bool(disorder) {
                    t - rng.random_range(0.0..2.0)
                } else {
                    (t * 10.0).round() / 10.0 // equal times happen
                };
                let kind = rng.random_range(0..3u8);
                mine.push(Queued(te, kind, seq, Event::Accel(te, 0.0)));
                heap.push(Queued(te, kind, seq, Event::Accel(te, 0.0)));
                while rng.random_bool(0.4) {
                    let (a, b) = (mine.pop(), heap.pop());
                    assert_eq!(a.map(|q| q.2), b.map(|q| q.2), "case {case}");
                }
                assert_eq!(mine.earliest(), heap.peek().map(|q| q.0));
            }
            while let Some(b) = heap.pop() {
                assert_eq!(mine.pop().map(|q| q.2), Some(b.2), "case {case}");
            }
            assert!(mine.pop().is_none());
        }
    }
}
