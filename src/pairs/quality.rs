//! Data-quality flags of a pair: samples whose motion is beyond what a car can do, or
//! inconsistent with itself (tracking artefacts), and emergency-level braking (real or not, it
//! is rare and inflates the interaction scores, so a reviewer should see it next to them).
//!
//! Every bound is physical, not fitted to data (see `docs/review.md` for the reasoning and for
//! what real data show):
//! - **Friction limit**: a tyre on dry asphalt has a friction coefficient μ ≤ ~1, so a car
//!   cannot brake or accelerate harder than μ·g ≈ 9.81 m/s². An acceleration column, a speed
//!   change over one second, or a speed step between two samples beyond that is `implausible`.
//! - **Kinematics**: the gap changes at the closing speed, d gap/dt = v_lead − v_foll, whatever
//!   the sensor. Over a one-second window the change of the gap and the integral of
//!   v_lead − v_foll differ by more than [`Bounds::kinematic_mps`] (2 m/s on average) only when a
//!   position or a speed is wrong (an id switch, a leader that jumps): `implausible`.
//! - **Overlap**: a gap ≤ 0 m means the two vehicles overlap: `implausible`.
//! - **Emergency braking**: decelerations beyond 5 m/s² exceed what ACC systems may command
//!   (ISO 15622: 3.5 m/s² averaged over 2 s; ISO 22179 FSRA: 5 m/s² at low speed) and what
//!   drivers use outside emergencies: `emergency`, from the acceleration column or from the
//!   speed drop over one second.

use serde::Serialize;

use super::Pair;

/// Standard gravity, m/s².
pub const G: f64 = 9.806_65;

/// The bounds of the flags, all positive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Bounds {
    /// Largest magnitude of acceleration a car can reach (friction limit μ·g, μ = 1), m/s².
    pub friction_mps2: f64,
    /// Deceleration beyond which braking is an emergency, m/s² (positive).
    pub emergency_decel_mps2: f64,
    /// Largest mean disagreement over a window between d gap/dt and v_lead − v_foll, m/s.
    pub kinematic_mps: f64,
    /// Window of the speed-change and kinematic checks, s.
    pub window_s: f64,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds {
            friction_mps2: G,
            emergency_decel_mps2: 5.0,
            kinematic_mps: 2.0,
            window_s: 1.0,
        }
    }
}

/// How bad a flag is.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Beyond physics or inconsistent: a tracking or processing artefact.
    Implausible,
    /// Physically possible but emergency-level.
    Emergency,
}

/// What a flag checks.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    /// The acceleration column, m/s².
    Accel,
    /// The mean acceleration over the window from the speeds, m/s².
    SpeedChange,
    /// The acceleration between two consecutive samples from the speeds, m/s².
    SpeedStep,
    /// Mean |d gap/dt − (v_lead − v_foll)| over the window, m/s.
    Kinematics,
    /// The gap, m.
    Gap,
}

/// Whose motion a flag is about.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Who {
    Follower,
    Leader,
    /// Both (the gap and its rate).
    Pair,
}

/// One flag of a pair: every sample that broke one bound of one check for one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Flag {
    pub severity: Severity,
    pub check: Check,
    pub who: Who,
    /// Samples that broke the bound (for window checks: windows, counted at their start).
    pub samples: usize,
    /// Sample index of the worst value.
    pub worst_sample: usize,
    /// Time of the worst value, s (the pair's `t_s`).
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub worst_t_s: f64,
    /// The worst value, in the check's unit (see [`Check`]).
    #[serde(deserialize_with = "crate::io::f64_or_nan")]
    pub worst: f64,
}

impl Severity {
    pub fn name(self) -> &'static str {
        match self {
            Severity::Implausible => "implausible",
            Severity::Emergency => "emergency",
        }
    }
}

impl Check {
    pub fn name(self) -> &'static str {
        match self {
            Check::Accel => "accel",
            Check::SpeedChange => "speed_change",
            Check::SpeedStep => "speed_step",
            Check::Kinematics => "kinematics",
            Check::Gap => "gap",
        }
    }
}

impl Who {
    pub fn name(self) -> &'static str {
        match self {
            Who::Follower => "follower",
            Who::Leader => "leader",
            Who::Pair => "pair",
        }
    }
}

impl Flag {
    /// `severity/check/who`, e.g. `emergency/accel/leader`.
    pub fn key(&self) -> String {
        format!(
            "{}/{}/{}",
            self.severity.name(),
            self.check.name(),
            self.who.name()
        )
    }

    /// A short human-readable form, e.g.
    /// `emergency: leader acceleration -5.45 m/s² at 60.0 s (12 samples)`.
    pub fn describe(&self) -> String {
        let (sev, who) = (self.severity.name(), self.who.name());
        let (what, unit) = match self.check {
            Check::Accel => ("acceleration", "m/s²"),
            Check::SpeedChange => ("speed change", "m/s²"),
            Check::SpeedStep => ("speed step", "m/s²"),
            Check::Kinematics => ("gap rate vs speeds", "m/s"),
            Check::Gap => ("gap", "m"),
        };
        format!(
            "{sev}: {who} {what} {:.2} {unit} at {:.1} s ({} samples)",
            self.worst, self.worst_t_s, self.samples
        )
    }
}

/// The breaches of one (severity, check, who), with the worst.
struct Tally {
    severity: Severity,
    check: Check,
    who: Who,
    samples: usize,
    worst: (usize, f64),
}

/// How far beyond the bound a value is, for ordering the values of one check.
fn badness_of(check: Check, v: f64) -> f64 {
    match check {
        Check::Gap => -v,
        _ => v.abs(),
    }
}

/// Every breach found so far.
#[derive(Default)]
struct Tallies(Vec<Tally>);

impl Tallies {
    /// Counts sample `i` with `value` as a breach of (`severity`, `check`, `who`).
    fn hit(&mut self, severity: Severity, check: Check, who: Who, i: usize, value: f64) {
        let t = self
            .0
            .iter_mut()
            .find(|t| t.severity == severity && t.check == check && t.who == who);
        match t {
            Some(t) => {
                t.samples += 1;
                if badness_of(check, value) > badness_of(check, t.worst.1) {
                    t.worst = (i, value);
                }
            }
            None => self.0.push(Tally {
                severity,
                check,
                who,
                samples: 1,
                worst: (i, value),
            }),
        }
    }

    /// Judges an acceleration (m/s²) against the friction limit and the emergency bound.
    fn accel(&mut self, b: &Bounds, check: Check, who: Who, i: usize, a: f64) {
        if a.abs() > b.friction_mps2 {
            self.hit(Severity::Implausible, check, who, i, a);
        } else if a < -b.emergency_decel_mps2 && check != Check::SpeedStep {
            // A single step is too noisy to call an emergency; the window check covers it.
            self.hit(Severity::Emergency, check, who, i, a);
        }
    }
}

/// The flags of `p` under `b`, in a fixed order (severity, check, who). Non-finite values are
/// not judged here (the frame table refuses them).
pub fn flags(p: &Pair, b: &Bounds) -> Vec<Flag> {
    let s = &p.samples;
    let n = s.len();
    let mut t = Tallies::default();
    for i in 0..n {
        t.accel(b, Check::Accel, Who::Follower, i, s.a_foll[i]);
        if let Some(a) = s.a_lead[i] {
            t.accel(b, Check::Accel, Who::Leader, i, a);
        }
        if i + 1 < n {
            let dt = s.t_s[i + 1] - s.t_s[i];
            if dt > 0.0 {
                let af = (s.v_foll[i + 1] - s.v_foll[i]) / dt;
                let al = (s.v_lead[i + 1] - s.v_lead[i]) / dt;
                t.accel(b, Check::SpeedStep, Who::Follower, i, af);
                t.accel(b, Check::SpeedStep, Who::Leader, i, al);
            }
        }
        if s.gap[i] <= 0.0 {
            t.hit(Severity::Implausible, Check::Gap, Who::Pair, i, s.gap[i]);
        }
    }
    // ∫ (v_lead − v_foll) dt from the first sample (trapezoid), m.
    let mut closing = vec![0.0f64; n];
    for i in 1..n {
        let r0 = s.v_lead[i - 1] - s.v_foll[i - 1];
        let r1 = s.v_lead[i] - s.v_foll[i];
        closing[i] = closing[i - 1] + 0.5 * (r0 + r1) * (s.t_s[i] - s.t_s[i - 1]);
    }
    // Window checks: from sample i to the first sample at least window_s later.
    let mut j = 0usize;
    for i in 0..n {
        j = j.max(i);
        while j < n && s.t_s[j] - s.t_s[i] < b.window_s - 1e-9 {
            j += 1;
        }
        if j >= n {
            break;
        }
        let w = s.t_s[j] - s.t_s[i];
        // A window much longer than asked spans missing samples: not judged.
        if w > 2.0 * b.window_s {
            continue;
        }
        let af = (s.v_foll[j] - s.v_foll[i]) / w;
        let al = (s.v_lead[j] - s.v_lead[i]) / w;
        t.accel(b, Check::SpeedChange, Who::Follower, i, af);
        t.accel(b, Check::SpeedChange, Who::Leader, i, al);
        let mismatch = ((s.gap[j] - s.gap[i]) - (closing[j] - closing[i])) / w;
        if mismatch.abs() > b.kinematic_mps {
            t.hit(
                Severity::Implausible,
                Check::Kinematics,
                Who::Pair,
                i,
                mismatch,
            );
        }
    }
    let mut flags: Vec<Flag> =
        t.0.into_iter()
            .map(|t| Flag {
                severity: t.severity,
                check: t.check,
                who: t.who,
                samples: t.samples,
                worst_sample: t.worst.0,
                worst_t_s: s.t_s[t.worst.0],
                worst: t.worst.1,
            })
            .collect();
    flags.sort_by_key(|f| (f.severity, f.check, f.who));
    flags
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pairs::Samples;

    /// A pair at 5 Hz following at constant speeds with a consistent gap.
    fn steady(n: usize) -> Pair {
        let dt = 0.2;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let (vf, vl) = (20.0, 21.0);
        Pair {
            pair_id: "p".into(),
            source: "test".into(),
            recording: "r".into(),
            follower_id: Some(1),
            leader_id: Some(2),
            len_foll: Some(4.5),
            len_lead: Some(4.5),
            samples: Samples {
                frame: (0..n as i64).collect(),
                v_foll: vec![vf; n],
                a_foll: vec![0.0; n],
                v_lead: vec![vl; n],
                a_lead: vec![Some(0.0); n],
                dv: vec![vf - vl; n],
                gap: t.iter().map(|&t| 150.0 + (vl - vf) * t).collect(),
                lane: vec![Some(1); n],
                t_s: t,
            },
        }
    }

    /// Makes the leader brake at `a` (m/s², negative) from sample `from` for `k` samples, with
    /// speeds, acceleration column and gap kept consistent.
    fn brake(p: &mut Pair, from: usize, k: usize, a: f64) {
        let s = &mut p.samples;
        for i in from + 1..s.len() {
            let dt = s.t_s[i] - s.t_s[i - 1];
            let acc = if i <= from + k { a } else { 0.0 };
            s.v_lead[i] = (s.v_lead[i - 1] + acc * dt).max(0.0);
            s.a_lead[i] = Some(acc);
            s.dv[i] = s.v_foll[i] - s.v_lead[i];
            let closing = 0.5 * (s.v_lead[i] + s.v_lead[i - 1] - s.v_foll[i] - s.v_foll[i - 1]);
            s.gap[i] = s.gap[i - 1] + closing * dt;
        }
    }

    #[test]
    fn steady_following_has_no_flags() {
        assert!(flags(&steady(100), &Bounds::default()).is_empty());
    }

    #[test]
    fn consistent_hard_braking_is_emergency_only() {
        let mut p = steady(60);
        brake(&mut p, 20, 10, -6.0);
        let f = flags(&p, &Bounds::default());
        assert!(!f.is_empty());
        assert!(
            f.iter()
                .all(|f| f.severity == Severity::Emergency && f.who == Who::Leader),
            "{f:?}"
        );
        let acc = f.iter().find(|f| f.check == Check::Accel).unwrap();
        assert_eq!(acc.samples, 10);
        assert_eq!(acc.worst, -6.0);
        assert!(f.iter().any(|f| f.check == Check::SpeedChange));
        // Braking within the bound is not flagged.
        let mut q = steady(60);
        brake(&mut q, 20, 10, -4.0);
        assert!(flags(&q, &Bounds::default()).is_empty());
    }

    #[test]
    fn a_speed_jump_without_a_gap_change_is_implausible() {
        // The leader's speed drops from 21 to 7 m/s between two samples and stays there, while
        // the gap keeps growing as before: a tracking artefact.
        let mut p = steady(100);
        for i in 50..100 {
            p.samples.v_lead[i] = 7.0;
            p.samples.dv[i] = p.samples.v_foll[i] - 7.0;
        }
        let f = flags(&p, &Bounds::default());
        let step = f
            .iter()
            .find(|f| f.check == Check::SpeedStep && f.who == Who::Leader)
            .expect("speed step flagged");
        assert_eq!(step.severity, Severity::Implausible);
        assert_eq!(step.worst_sample, 49);
        assert!((step.worst - (-70.0)).abs() < 1e-9);
        let kin = f
            .iter()
            .find(|f| f.check == Check::Kinematics)
            .expect("kinematics flagged");
        assert_eq!(kin.who, Who::Pair);
        assert!(kin.worst > 2.0);
    }

    #[test]
    fn overlap_and_column_beyond_friction_are_implausible() {
        let mut p = steady(50);
        p.samples.gap[10] = -0.5;
        p.samples.a_foll[30] = 12.0;
        let f = flags(&p, &Bounds::default());
        let gap = f.iter().find(|f| f.check == Check::Gap).unwrap();
        assert_eq!((gap.samples, gap.worst_sample, gap.worst), (1, 10, -0.5));
        let acc = f.iter().find(|f| f.check == Check::Accel).unwrap();
        assert_eq!(
            (acc.severity, acc.who, acc.worst),
            (Severity::Implausible, Who::Follower, 12.0)
        );
        assert!(
            acc.describe()
                .contains("implausible: follower acceleration 12.00 m/s²")
        );
    }

    #[test]
    fn windows_across_missing_samples_are_not_judged() {
        // Two steady stretches 30 s apart with different speeds: no window spans the hole.
        let mut p = steady(20);
        let s = &mut p.samples;
        for i in 10..20 {
            s.t_s[i] += 30.0;
            s.v_lead[i] = 25.0;
            s.dv[i] = s.v_foll[i] - 25.0;
            s.gap[i] = 150.0 + 5.0 * (s.t_s[i] - s.t_s[10]);
        }
        let f = flags(&p, &Bounds::default());
        assert!(
            f.iter()
                .all(|f| f.check != Check::SpeedChange && f.check != Check::Kinematics),
            "{f:?}"
        );
    }
}
