//! The traffic simulation behind the synthetic highD recordings: one carriageway of a long road,
//! several lanes, cars and trucks, a downstream bottleneck that makes stop-and-go waves in
//! congested phases, lane changes, hard-braking leaders, and drivers who switch between
//! reacting to their leader (IDM, short headway) and drifting at their own pace until the gap
//! forces a reaction.
//!
//! Written by hand: no Rust crate simulates microscopic traffic with per-driver behaviour modes
//! and ground truth, which is the point of the generator.

use crate::control::idm::Idm;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use std::collections::VecDeque;

mod influence;

/// Simulation step, s (highD's 25 Hz).
pub const DT: f64 = 0.04;

/// What a driver is doing, as recorded in the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Car-following: the acceleration is the IDM response to the leader (short headway).
    Reacting,
    /// Own pace: the acceleration ignores the leader (until the gap forces a reaction).
    Drifting,
    /// A spontaneous hard-braking manoeuvre, not caused by the leader.
    Braking,
    /// No leader close enough to interact with.
    Free,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Reacting => "reacting",
            Mode::Drifting => "drifting",
            Mode::Braking => "braking",
            Mode::Free => "free",
        }
    }
}

/// How the drivers of a world respond to their leaders: the normal world and two controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Interaction {
    /// Drivers switch between reacting (IDM) and drifting spells at random (the normal world).
    #[default]
    Normal,
    /// The null control: every driver drifts at its lane's pace, never forced to react, without
    /// lane changes, spontaneous braking or congestion; the leader never enters a driver's
    /// acceleration (except the emergency rule below 1 m of gap, counted in the ground truth).
    None,
    /// The strong control: every driver reacts to its leader all the time (no drifting spells).
    Strong,
}

impl Interaction {
    /// A drifting driver's pull towards its drift speed (1/s) and acceleration noise
    /// (m/s² per √s). The null world's drivers hold their pace more tightly, so that gaps, which
    /// nobody corrects there, stay car-following gaps over the road (their spread grows to
    /// about 3 m over the 212 s a vehicle spends on the road at 8 m/s, against 40 m a minute).
    fn drift(self) -> (f64, f64) {
        match self {
            Interaction::None => (0.6, 0.04),
            _ => (0.08, 0.12),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Interaction::Normal => "normal",
            Interaction::None => "none",
            Interaction::Strong => "strong",
        }
    }
}

/// Horizon of the counterfactual influence, s: the study's future window (3 samples at 5 Hz).
pub const INFLUENCE_HORIZON_S: f64 = 0.6;

/// A driver-vehicle unit.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Simulation-wide key (not the highD id, which is given when it becomes visible).
    pub key: usize,
    pub truck: bool,
    /// Length, m (2 decimals, as highD writes it).
    pub length: f64,
    /// Width, m.
    pub width: f64,
    /// Front bumper position along the road, m.
    pub s: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Acceleration applied in the last step, m/s².
    pub a: f64,
    /// Lane index, 0 = rightmost.
    pub lane: usize,
    /// Lateral position in lane units (lane index + fraction during a change).
    pub lat: f64,
    // IDM parameters.
    v0: f64,
    t_headway: f64,
    s0: f64,
    a_max: f64,
    b: f64,
    // Mode state.
    pub mode: Mode,
    drifting: bool,
    mode_time: f64,
    drift_a: f64,
    drift_v: f64,
    brake_left: f64,
    brake_a: f64,
    lc_target: Option<usize>,
    lc_time: f64,
    lc_cooldown: f64,
    pub lane_changes: u32,
    /// Leader key and gap at the last step (dynamic leader, visible or not).
    pub leader: Option<(usize, f64)>,
    /// Desired speed used in the last step (its own, or the bottleneck's when lower), m/s.
    v0_used: f64,
    /// Reaction time in steps: the driver responds to what it saw this many steps ago.
    reaction: usize,
    /// What the driver saw over its last `reaction + 1` steps, oldest first; the oldest is
    /// what the last step responded to.
    seen: VecDeque<Seen>,
    /// Whether the emergency rule (gap below 1 m: −9 m/s²) or the no-overlap clamp acted on
    /// the last step.
    pub emergency: bool,
}

/// One look at the road ahead, taken at the start of a step.
#[derive(Debug, Clone, Copy)]
struct Seen {
    /// Simulation time, s.
    at: f64,
    /// The driver's own front bumper position then, m.
    s: f64,
    /// The leader then; `None`: no leader.
    lead: Option<Lead>,
}

/// A leader's state as a driver sees it.
#[derive(Debug, Clone, Copy)]
struct Lead {
    /// Rear bumper position, m.
    rear: f64,
    /// Speed, m/s.
    v: f64,
    /// Acceleration over its last step, m/s².
    a: f64,
}

/// Traffic state over time for one carriageway.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Congested phases as (start, end) in s of recording time.
    pub congested: Vec<(f64, f64)>,
    /// Inflow per lane in free flow and in congested phases, veh/s.
    pub inflow_free: f64,
    pub inflow_congested: f64,
    /// Period of the bottleneck's speed oscillation, s.
    pub wave_period: f64,
}

impl Scenario {
    fn congested_at(&self, t: f64) -> bool {
        self.congested.iter().any(|&(a, b)| t >= a && t < b)
    }
}

/// Road geometry, m along the road.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub road_len: f64,
    pub section_start: f64,
    pub section_len: f64,
    pub zone_start: f64,
    pub lanes: usize,
}

/// One carriageway being simulated.
pub struct Carriageway {
    pub geo: Geometry,
    pub scenario: Scenario,
    pub interaction: Interaction,
    /// Simulation time of the current state (after the last step), s.
    now: f64,
    pub vehicles: Vec<Vehicle>,
    rng: Xoshiro256PlusPlus,
    next_key: usize,
    next_arrival: Vec<f64>,
    /// Per lane, indices into `vehicles` sorted by position (rearmost first).
    order: Vec<Vec<usize>>,
}

/// The generated drivers' IDM: the desired gap of [`Idm`], with a free-road term bounded below so
/// that above the desired speed (a bottleneck's lower limit) a driver slows down comfortably, not
/// at the unbounded rate of the plain IDM free term, and without [`Idm`]'s deceleration floor.
fn idm(v: f64, v0: f64, gap: Option<(f64, f64)>, t: f64, s0: f64, a: f64, b: f64) -> f64 {
    let free = (a * (1.0 - (v / v0.max(0.1)).powi(4))).max(-1.5);
    match gap {
        None => free,
        Some((g, dv)) => {
            let s_star = Idm::new([v0, s0, t, a, b]).desired_gap(v, dv);
            free - a * (s_star / g.max(0.1)).powi(2)
        }
    }
}

/// The null world's common pace per lane (rightmost first), m/s.
/// Slow enough that pairs stay in the 420 m section for the pair rules' 20 s, as the normal
/// world's congested pairs do.
const NULL_LANE_SPEED: [f64; 4] = [8.0, 10.0, 12.0, 14.0];

/// The deterministic part of a drifting driver's acceleration change over one step: an
/// Ornstein-Uhlenbeck pull towards holding its drift speed (capped by the desired speed).
/// `gain` (1/s) is [`Interaction::drift`]'s.
fn drift_pull(drift_a: f64, drift_v: f64, v0: f64, v: f64, gain: f64) -> f64 {
    let target = (gain * (drift_v.min(v0) - v)).clamp(-0.4, 0.4);
    (target - drift_a) / 2.5 * DT
}

/// The acceleration applied: a running hard-braking manoeuvre caps it (and runs down), a gap
/// below 1 m is an emergency stop, and the vehicle's limits bound it.
fn finish_accel(a: f64, brake_left: &mut f64, brake_a: f64, gd: Option<(f64, f64)>) -> f64 {
    let mut a = a;
    if *brake_left > 0.0 {
        *brake_left -= DT;
        a = a.min(brake_a);
    }
    if gd.is_some_and(|(g, _)| g < 1.0) {
        a = -9.0;
    }
    a.clamp(-9.0, 3.0)
}

impl Vehicle {
    /// This driver's IDM response to `gd` = (gap m, closing speed m/s) under desired speed `v0`.
    fn idm(&self, v0: f64, gd: Option<(f64, f64)>) -> f64 {
        idm(self.v, v0, gd, self.t_headway, self.s0, self.a_max, self.b)
    }

    /// Whether the situation forces a drifting driver to react (never in the null world): a gap
    /// below `s0 + 0.6 v T`, a time to collision below 6 s, or an IDM response below −1 m/s².
    fn forced(&self, world: Interaction, gd: Option<(f64, f64)>, a_idm: f64) -> bool {
        let ttc = gd.and_then(|(g, dv)| (dv > 0.0).then(|| g / dv));
        world != Interaction::None
            && (gd.is_some_and(|(g, _)| g < self.s0 + 0.6 * self.v * self.t_headway)
                || ttc.is_some_and(|x| x < 6.0)
                || a_idm < -1.0)
    }

    /// Records what the driver sees now (`look.at`, its position `look.s`); returns what it
    /// responds to as (gap m, closing speed m/s): the leader of the look `reaction` steps ago
    /// (or its first, for a driver not on the road so long), extrapolated to now at the speed
    /// it had then (the driver anticipates, as in Treiber's human driver model; without it,
    /// delayed IDM drivers collide), against its own position and speed now.
    fn see(&mut self, look: Seen) -> Option<(f64, f64)> {
        let (now, s_now) = (look.at, look.s);
        self.seen.push_back(look);
        while self.seen.len() > self.reaction + 1 {
            self.seen.pop_front();
        }
        let old = self.seen.front().expect("just pushed");
        old.lead
            .map(|l| (l.rear + l.v * (now - old.at) - s_now, self.v - l.v))
    }
}

impl Carriageway {
    pub fn new(geo: Geometry, scenario: Scenario, interaction: Interaction, seed: u64) -> Self {
        let lanes = geo.lanes;
        Carriageway {
            geo,
            scenario,
            interaction,
            now: f64::NEG_INFINITY,
            vehicles: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            next_key: 0,
            next_arrival: vec![f64::NEG_INFINITY; lanes],
            order: vec![Vec::new(); lanes],
        }
    }

    fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    fn new_vehicle(&mut self, lane: usize, truck: bool) -> Vehicle {
        let r = &mut self.rng;
        let (length, width, v0, a_max) = if truck {
            (
                (r.random_range(11.0..18.5f64) * 100.0).round() / 100.0,
                (r.random_range(2.4..2.6f64) * 100.0).round() / 100.0,
                r.random_range(22.0..26.0),
                r.random_range(0.6..1.0),
            )
        } else {
            (
                (r.random_range(3.9..5.3f64) * 100.0).round() / 100.0,
                (r.random_range(1.75..2.05f64) * 100.0).round() / 100.0,
                r.random_range(27.0..34.0) + 3.0 * lane as f64,
                r.random_range(1.0..2.0),
            )
        };
        let key = self.next_key;
        self.next_key += 1;
        let drifting = r.random_bool(0.4);
        let t_headway = r.random_range(0.7..1.3);
        let reaction_s: f64 = match self.interaction {
            Interaction::Strong => r.random_range(0.2..0.4),
            _ => r.random_range(0.3..0.8),
        };
        // The null world's drivers all hold their lane's pace (their own desired speeds differ
        // by several m/s, which would close every gap within a minute).
        let (v0, drifting) = match self.interaction {
            Interaction::Normal => (v0, drifting),
            Interaction::Strong => (v0, false),
            Interaction::None => (NULL_LANE_SPEED[lane.min(3)], true),
        };
        Vehicle {
            key,
            truck,
            length,
            width,
            s: 0.0,
            v: 0.0,
            a: 0.0,
            lane,
            lat: lane as f64,
            v0,
            t_headway,
            s0: r.random_range(1.5..2.5),
            a_max,
            b: r.random_range(1.5..2.5),
            mode: Mode::Free,
            drifting,
            mode_time: 0.0,
            drift_a: 0.0,
            drift_v: v0,
            brake_left: 0.0,
            brake_a: 0.0,
            lc_target: None,
            lc_time: 0.0,
            lc_cooldown: 5.0,
            lane_changes: 0,
            leader: None,
            v0_used: v0,
            reaction: (reaction_s / DT).round() as usize,
            seen: VecDeque::new(),
            emergency: false,
        }
    }

    fn resort(&mut self) {
        for l in 0..self.geo.lanes {
            self.order[l].clear();
        }
        for (i, v) in self.vehicles.iter().enumerate() {
            self.order[v.lane].push(i);
        }
        let veh = &self.vehicles;
        for o in &mut self.order {
            o.sort_by(|&a, &b| veh[a].s.total_cmp(&veh[b].s));
        }
    }

    /// The leader of vehicle `i` now (after the last step's lane changes), by index.
    pub fn leader_of(&self, i: usize) -> Option<usize> {
        self.ahead_of(self.vehicles[i].lane, self.vehicles[i].s, Some(i))
    }

    /// The vehicle directly ahead of position `s` in `lane` (excluding `me`), by index.
    fn ahead_of(&self, lane: usize, s: f64, me: Option<usize>) -> Option<usize> {
        let o = &self.order[lane];
        let k = o.partition_point(|&i| self.vehicles[i].s <= s);
        o[k..].iter().copied().find(|&i| Some(i) != me)
    }

    /// The vehicle directly behind position `s` in `lane` (excluding `me`), by index.
    fn behind_of(&self, lane: usize, s: f64, me: Option<usize>) -> Option<usize> {
        let o = &self.order[lane];
        let k = o.partition_point(|&i| self.vehicles[i].s < s);
        o[..k].iter().rev().copied().find(|&i| Some(i) != me)
    }

    fn zone_speed(&self, t: f64) -> Option<f64> {
        self.scenario.congested_at(t).then(|| {
            let ph = 2.0 * std::f64::consts::PI * t / self.scenario.wave_period;
            (14.0 + 8.0 * ph.sin()).max(0.5)
        })
    }

    /// Advances the carriageway by one step at time `t` (s).
    pub fn step(&mut self, t: f64) {
        self.insert(t);
        self.resort();
        let zone_v = self.zone_speed(t);
        let n = self.vehicles.len();
        let mut accel = Vec::with_capacity(n);
        // Random numbers are drawn in vehicle order, so results depend only on the seed.
        for i in 0..n {
            let lead = self.ahead_of(self.vehicles[i].lane, self.vehicles[i].s, Some(i));
            let gap = lead.map(|j| {
                let (me, l) = (&self.vehicles[i], &self.vehicles[j]);
                (l.s - l.length - me.s, me.v - l.v, l.key)
            });
            let look = Seen {
                at: t,
                s: self.vehicles[i].s,
                lead: lead.map(|j| {
                    let l = &self.vehicles[j];
                    Lead {
                        rear: l.s - l.length,
                        v: l.v,
                        a: l.a,
                    }
                }),
            };
            let z1 = self.normal();
            let u: f64 = self.rng.random();
            let u2: f64 = self.rng.random();
            let world = self.interaction;
            let me = &mut self.vehicles[i];
            me.leader = gap.map(|(g, _, k)| (k, g));
            let v0 = match zone_v {
                Some(zv) if me.s > self.geo.zone_start => me.v0.min(zv),
                _ => me.v0,
            };
            me.v0_used = v0;
            // The driver responds to what it saw `reaction` steps ago; the mode label and the
            // emergency rule go by the actual gap.
            let actual = gap.map(|(g, dv, _)| (g, dv));
            let gd = me.see(look);
            let a_idm = me.idm(v0, gd);
            let interacting =
                actual.is_some_and(|(g, _)| g < 3.0 * (me.s0 + me.v * me.t_headway) + 10.0);
            let ttc = gd.and_then(|(g, dv)| (dv > 0.0).then(|| g / dv));
            me.mode_time += DT;
            // Spontaneous hard braking (the leaders that brake now and then); none in the null
            // world, whose followers could not avoid them.
            if world != Interaction::None && me.brake_left <= 0.0 && me.v > 8.0 && u < DT / 240.0 {
                me.brake_left = 1.0 + 1.5 * u2;
                me.brake_a = -(3.5 + 2.5 * u2);
            }
            // Mode switches of the driver model.
            if me.drifting {
                // The null world's drivers drift for good.
                if world != Interaction::None
                    && (me.forced(world, gd, a_idm) || (me.mode_time > 3.0 && u < DT / 12.0))
                {
                    me.drifting = false;
                    me.mode_time = 0.0;
                }
            } else if world == Interaction::Normal
                && me.mode_time > 4.0
                && !me.forced(world, gd, a_idm)
                && a_idm > -0.3
                && ttc.is_none_or(|x| x > 12.0)
                && u < DT / 9.0
            {
                me.drifting = true;
                me.mode_time = 0.0;
                me.drift_v = me.v.max(3.0);
                me.drift_a = me.a.clamp(-0.3, 0.3);
            }
            let a = if me.drifting {
                let (gain, noise) = world.drift();
                me.drift_a +=
                    drift_pull(me.drift_a, me.drift_v, v0, me.v, gain) + noise * DT.sqrt() * z1;
                me.drift_a
            } else {
                a_idm + 0.04 * z1
            };
            if me.brake_left > 0.0 {
                me.mode = Mode::Braking;
            } else if !interacting {
                me.mode = Mode::Free;
            } else if me.drifting {
                me.mode = Mode::Drifting;
            } else {
                me.mode = Mode::Reacting;
            }
            me.emergency = actual.is_some_and(|(g, _)| g < 1.0);
            accel.push(finish_accel(a, &mut me.brake_left, me.brake_a, actual));
        }
        for (i, &a) in accel.iter().enumerate() {
            let me = &mut self.vehicles[i];
            let v_new = (me.v + a * DT).max(0.0);
            me.a = (v_new - me.v) / DT;
            me.s += 0.5 * (me.v + v_new) * DT;
            me.v = v_new;
        }
        // Never overlap the leader (rare: an emergency the model could not brake for).
        self.resort();
        for l in 0..self.geo.lanes {
            for w in (1..self.order[l].len()).rev() {
                let (fi, li) = (self.order[l][w - 1], self.order[l][w]);
                let limit = self.vehicles[li].s - self.vehicles[li].length - 0.3;
                if self.vehicles[fi].s > limit {
                    let vl = self.vehicles[li].v;
                    let f = &mut self.vehicles[fi];
                    f.s = limit;
                    f.v = f.v.min(vl);
                    f.emergency = true;
                }
            }
        }
        // The null world has no lane changes: they are a response to the leader.
        if self.interaction != Interaction::None {
            self.lane_changes();
        }
        self.vehicles.retain(|v| v.s - v.length < self.geo.road_len);
        self.resort();
        self.now = t + DT;
    }

    fn insert(&mut self, t: f64) {
        let rate = if self.scenario.congested_at(t) {
            self.scenario.inflow_congested
        } else {
            self.scenario.inflow_free
        };
        for lane in 0..self.geo.lanes {
            if t < self.next_arrival[lane] {
                continue;
            }
            let truck_p = match lane {
                0 => 0.35,
                1 => 0.1,
                _ => 0.0,
            };
            let truck = self.rng.random_bool(truck_p);
            let mut v = self.new_vehicle(lane, truck);
            // Entry speed and space: behind the last vehicle of the lane (`order` is current:
            // `step` re-sorts after removing vehicles).
            let last = self.order[lane].first().copied();
            let (space, v_lead) = match last {
                Some(j) => (
                    self.vehicles[j].s - self.vehicles[j].length,
                    self.vehicles[j].v,
                ),
                None => (f64::INFINITY, v.v0),
            };
            let v_in = if self.interaction == Interaction::None {
                v.v0
            } else {
                v.v0.min(v_lead + 2.0).min(0.9 * v.v0)
            };
            // The null world's gaps wander by a few metres and nobody corrects them: room for it.
            let margin = if self.interaction == Interaction::None {
                14.0
            } else {
                2.0
            };
            let need = v.s0 + v_in * v.t_headway + margin;
            if space >= need {
                v.v = v_in.min(((space - v.s0) / v.t_headway.max(0.5)).max(0.0));
                v.s = 0.0_f64.min(space - need);
                v.drift_v = if self.interaction == Interaction::None {
                    v.v0
                } else {
                    v.v
                };
                self.vehicles.push(v);
                let u: f64 = self.rng.random();
                self.next_arrival[lane] = t + (-u.max(1e-12).ln()) / rate.max(1e-6);
            } else {
                // Queue at the entrance: try again shortly.
                self.next_arrival[lane] = t + 0.5;
                self.next_key -= 1;
            }
        }
    }

    fn lane_changes(&mut self) {
        self.resort();
        let n = self.vehicles.len();
        for i in 0..n {
            let (lane, s, v, t_h) = {
                let me = &self.vehicles[i];
                (me.lane, me.s, me.v, me.t_headway)
            };
            // A change in progress: move laterally over 3 s, switch lanes half-way.
            if let Some(target) = self.vehicles[i].lc_target {
                let me = &mut self.vehicles[i];
                me.lc_time += DT;
                let dir = target as f64 - lane as f64;
                let progress = (me.lc_time / 3.0).min(1.0);
                let from = target as f64 - dir;
                me.lat = if me.lane == target {
                    target as f64 - dir * (1.0 - progress)
                } else {
                    from + dir * progress
                };
                if me.lane != target && progress >= 0.5 {
                    let ok = self.gap_ok(i, target, 2.0);
                    let me = &mut self.vehicles[i];
                    if ok {
                        me.lane = target;
                        me.lane_changes += 1;
                        // It has been watching the new lane: from now on it responds to the
                        // new leader, not, for a reaction time, to the one it left.
                        me.seen.clear();
                        self.resort();
                    } else {
                        me.lc_target = None;
                        me.lat = lane as f64;
                        me.lc_cooldown = 5.0;
                    }
                } else if progress >= 1.0 {
                    me.lc_target = None;
                    me.lat = me.lane as f64;
                    me.lc_cooldown = 8.0;
                }
                continue;
            }
            self.vehicles[i].lc_cooldown -= DT;
            if self.vehicles[i].lc_cooldown > 0.0 || self.vehicles[i].truck && lane > 0 {
                continue;
            }
            // Evaluated about once every 6 s per vehicle; rarely worth it in a crawling queue.
            let u: f64 = self.rng.random();
            if u > DT / 6.0 {
                continue;
            }
            let lead = self.ahead_of(lane, s, Some(i));
            let me = &self.vehicles[i];
            let here = idm(
                v,
                me.v0,
                lead.map(|j| {
                    (
                        self.vehicles[j].s - self.vehicles[j].length - s,
                        v - self.vehicles[j].v,
                    )
                }),
                t_h,
                me.s0,
                me.a_max,
                me.b,
            );
            let mut best: Option<(usize, f64)> = None;
            for target in [lane.wrapping_sub(1), lane + 1] {
                if target >= self.geo.lanes || (me.truck && target > 1) {
                    continue;
                }
                let tl = self.ahead_of(target, s, None);
                let there = idm(
                    v,
                    me.v0,
                    tl.map(|j| {
                        (
                            self.vehicles[j].s - self.vehicles[j].length - s,
                            v - self.vehicles[j].v,
                        )
                    }),
                    t_h,
                    me.s0,
                    me.a_max,
                    me.b,
                );
                // Keep right unless overtaking pays.
                let bias = if target < lane { 0.15 } else { -0.25 };
                let gain = there - here + bias;
                if gain > if v > 6.0 { 0.5 } else { 1.2 }
                    && self.gap_ok(i, target, 6.0)
                    && best.is_none_or(|(_, g)| gain > g)
                {
                    best = Some((target, gain));
                }
            }
            if let Some((target, _)) = best {
                let me = &mut self.vehicles[i];
                me.lc_target = Some(target);
                me.lc_time = 0.0;
            }
        }
    }

    /// Whether vehicle `i` fits into `lane` with at least `margin` m ahead and a follower that
    /// need not brake harder than 2 m/s².
    fn gap_ok(&self, i: usize, lane: usize, margin: f64) -> bool {
        let me = &self.vehicles[i];
        if let Some(j) = self.ahead_of(lane, me.s, Some(i)) {
            let l = &self.vehicles[j];
            if l.s - l.length - me.s < margin + 0.3 * me.v {
                return false;
            }
        }
        if let Some(j) = self.behind_of(lane, me.s, Some(i)) {
            let f = &self.vehicles[j];
            let g = me.s - me.length - f.s;
            if g < margin + 0.3 * f.v {
                return false;
            }
            let a = idm(
                f.v,
                f.v0,
                Some((g, f.v - me.v)),
                f.t_headway,
                f.s0,
                f.a_max,
                f.b,
            );
            if a < -2.0 {
                return false;
            }
        }
        true
    }

    /// Fills the road with traffic before the recording starts.
    pub fn warm_up(&mut self, seconds: f64) {
        let steps = (seconds / DT).round() as i64;
        for k in 0..steps {
            self.step(-(seconds) + k as f64 * DT);
        }
    }
}
