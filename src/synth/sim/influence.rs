//! The generator's counterfactual ground truth: the leader's influence on a driver's next
//! [`INFLUENCE_HORIZON_S`], from two deterministic rollouts of the driver model
//! (`schemas/groundtruth.md`).

use std::collections::VecDeque;

use super::{
    Carriageway, DT, INFLUENCE_HORIZON_S, Interaction, Lead, Seen, Vehicle, drift_pull,
    finish_accel,
};

impl Lead {
    /// This leader `dt` s later if it kept its acceleration (until it stops).
    fn ahead(self, dt: f64) -> Lead {
        let t_stop = if self.a < 0.0 {
            self.v / -self.a
        } else {
            f64::INFINITY
        };
        let t = dt.min(t_stop);
        Lead {
            rear: self.rear + self.v * t + 0.5 * self.a * t * t,
            v: (self.v + self.a * t).max(0.0),
            a: if dt < t_stop { self.a } else { 0.0 },
        }
    }
}

impl Vehicle {
    /// The accelerations (m/s², one per step) of this driver's deterministic model over the
    /// next [`INFLUENCE_HORIZON_S`] from time `now`, having seen `seen` and then seeing the
    /// leader `track(t)` at time t. Deterministic: no noise, no
    /// random mode switches or braking onsets, the desired speed of the last step; delayed
    /// perception, forced reactions, running braking manoeuvres and the emergency rule act as
    /// in [`Carriageway::step`].
    fn rollout(
        &self,
        world: Interaction,
        now: f64,
        seen: VecDeque<Seen>,
        track: impl Fn(f64) -> Option<Lead>,
    ) -> [f64; INFLUENCE_STEPS] {
        let mut me = self.clone();
        me.seen = seen;
        let v0 = self.v0_used;
        let mut out = [0.0; INFLUENCE_STEPS];
        for (k, a_out) in out.iter_mut().enumerate() {
            let at = now + k as f64 * DT;
            let lead = track(at);
            let actual = lead.map(|l| (l.rear - me.s, me.v - l.v));
            let gd = me.see(Seen { at, s: me.s, lead });
            let a_idm = me.idm(v0, gd);
            if me.drifting && me.forced(world, gd, a_idm) {
                me.drifting = false;
            }
            let a = if me.drifting {
                me.drift_a += drift_pull(me.drift_a, me.drift_v, v0, me.v, world.drift().0);
                me.drift_a
            } else {
                a_idm
            };
            let a = finish_accel(a, &mut me.brake_left, me.brake_a, actual);
            let v_new = (me.v + a * DT).max(0.0);
            *a_out = (v_new - me.v) / DT;
            me.s += 0.5 * (me.v + v_new) * DT;
            me.v = v_new;
        }
        out
    }
}

/// Steps of the counterfactual influence's horizon.
const INFLUENCE_STEPS: usize = 15;
const _: () = assert!((INFLUENCE_STEPS as f64 * DT - INFLUENCE_HORIZON_S).abs() < 1e-9);

impl Carriageway {
    /// The leader's influence on vehicle `i`'s next [`INFLUENCE_HORIZON_S`], m/s²
    /// (`schemas/groundtruth.md`): the RMS over that horizon of the difference between the
    /// driver model's deterministic accelerations behind its actual leader (vehicle `leader`:
    /// what the driver has seen of it and not yet responded to, then the leader keeping its
    /// current acceleration) and behind the neutral leader: the look the driver last responded
    /// to, continued at its speed and acceleration, which tells nothing that the driver's own
    /// motion does not already reflect. What differs is what the leader did since.
    pub fn influence(&self, i: usize, leader: Option<usize>) -> f64 {
        let me = &self.vehicles[i];
        let now = self.now;
        if !now.is_finite() || me.seen.is_empty() {
            // Not stepped yet: nothing seen, nothing to respond to.
            return 0.0;
        }
        let current = leader.map(|j| {
            let l = &self.vehicles[j];
            Lead {
                rear: l.s - l.length,
                v: l.v,
                a: l.a,
            }
        });
        let actual = me.rollout(self.interaction, now, me.seen.clone(), |t| {
            current.map(|l| l.ahead(t - now))
        });
        let last = me.seen.front().copied();
        let neutral_at = |t: f64| last.and_then(|o| o.lead.map(|l| l.ahead(t - o.at)));
        let seen = me
            .seen
            .iter()
            .map(|o| Seen {
                lead: neutral_at(o.at),
                ..*o
            })
            .collect();
        let neutral = me.rollout(self.interaction, now, seen, neutral_at);
        let ss: f64 = actual
            .iter()
            .zip(&neutral)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        (ss / INFLUENCE_STEPS as f64).sqrt()
    }
}
