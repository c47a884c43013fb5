//! The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000) as cf-scan uses it for
//! calibration and closed-loop simulation.
//!
//! Convention (one for both calibration and simulation; `schemas/`-level choice documented here):
//! - desired gap `s* = s0 + max(0, v·T + v·dv / (2·sqrt(a_max·b)))` with `dv = v − v_lead`
//!   (closing speed, positive when closing in) — clamped as SUMO and Treiber's simulator do. The
//!   authors' calibration notebooks leave out the `max(0, ·)`; the two differ only when the
//!   leader pulls away fast at low speed (`v·dv/(2·sqrt(a_max·b)) < −v·T`), where the unclamped
//!   form lets the "desired gap" fall below `s0` and the leader pull the follower along;
//! - `a = a_max · (1 − (v/v0)^δ − (s*/s)²)`, δ = 4 by default, with the gap floored at
//!   [`MIN_GAP`] so that a collision in simulation gives a strong finite deceleration, and the
//!   result floored at `−b_max` (default 9 m/s², a physical braking limit);
//! - ballistic update at dt (0.2 s): `v' = max(0, v + a·dt)`, distance `v·dt + a·dt²/2`, or, if
//!   the vehicle stops inside the step, `−v²/(2a)`: speeds are never negative.

/// Smallest gap the model divides by, m.
pub const MIN_GAP: f64 = 1e-3;

/// IDM parameters, physical units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Idm {
    /// Desired speed v0, m/s.
    pub v0: f64,
    /// Jam distance s0, m.
    pub s0: f64,
    /// Safe time headway T, s.
    #[serde(rename = "T")]
    pub t: f64,
    /// Maximum acceleration a_max, m/s².
    pub a_max: f64,
    /// Comfortable deceleration b, m/s² (positive).
    pub b: f64,
    /// Acceleration exponent δ (fixed in calibration, default 4).
    pub delta: f64,
    /// Deceleration floor b_max, m/s² (positive); accelerations below −b_max are cut there.
    pub b_max: f64,
}

impl Idm {
    /// The study's population-level medians: v0 = 33 m/s, s0 = 2 m, T = 1.6 s,
    /// a_max = 1.5 m/s², b = 1.67 m/s² (the scale of the calibration parameters).
    pub const SCALE: [f64; 5] = [33.0, 2.0, 1.6, 1.5, 1.67];

    /// Parameters from `[v0, s0, T, a_max, b]` with δ = 4 and b_max = 9 m/s².
    pub fn new(p: [f64; 5]) -> Idm {
        Idm {
            v0: p[0],
            s0: p[1],
            t: p[2],
            a_max: p[3],
            b: p[4],
            delta: 4.0,
            b_max: 9.0,
        }
    }

    /// `[v0, s0, T, a_max, b]`.
    pub fn params(&self) -> [f64; 5] {
        [self.v0, self.s0, self.t, self.a_max, self.b]
    }

    /// Desired gap s*, m, at speed `v` (m/s) and closing speed `dv` (m/s).
    pub fn desired_gap(&self, v: f64, dv: f64) -> f64 {
        self.s0 + (v * self.t + v * dv / (2.0 * (self.a_max * self.b).sqrt())).max(0.0)
    }

    /// Acceleration, m/s², at speed `v`, closing speed `dv` and net gap `s` (m).
    pub fn accel(&self, v: f64, dv: f64, s: f64) -> f64 {
        let ss = self.desired_gap(v, dv);
        let s = s.max(MIN_GAP);
        let a = self.a_max * (1.0 - (v / self.v0).powf(self.delta) - (ss / s).powi(2));
        a.max(-self.b_max)
    }

    /// Acceleration and its gradient with respect to `[v0, s0, T, a_max, b]` (analytic; zero
    /// where the deceleration floor is active). Used by the NUTS sampler.
    pub fn accel_grad(&self, v: f64, dv: f64, s: f64) -> (f64, [f64; 5]) {
        let s = s.max(MIN_GAP);
        let sq = (self.a_max * self.b).sqrt();
        let dyn_part = v * self.t + v * dv / (2.0 * sq);
        let active = dyn_part > 0.0;
        let ss = self.s0 + dyn_part.max(0.0);
        let r = v / self.v0;
        let rd = r.powf(self.delta);
        let q = ss / s;
        let a = self.a_max * (1.0 - rd - q * q);
        if a < -self.b_max {
            return (-self.b_max, [0.0; 5]);
        }
        // d a / d s* = −2 a_max s* / s²
        let da_dss = -2.0 * self.a_max * ss / (s * s);
        let (dss_dt, dss_da, dss_db) = if active {
            // d/d a_max of v dv / (2 sqrt(a_max b)) = −v dv / (4 a_max sqrt(a_max b)), same for b.
            let k = -v * dv / (4.0 * sq);
            (v, k / self.a_max, k / self.b)
        } else {
            (0.0, 0.0, 0.0)
        };
        let g = [
            // d/d v0 of −a_max (v/v0)^δ = a_max δ (v/v0)^δ / v0
            self.a_max * self.delta * rd / self.v0,
            da_dss,
            da_dss * dss_dt,
            (1.0 - rd - q * q) + da_dss * dss_da,
            da_dss * dss_db,
        ];
        (a, g)
    }

    /// Equilibrium gap at speed `v` < v0: `s_e(v) = (s0 + v·T) / sqrt(1 − (v/v0)^δ)`, m.
    pub fn equilibrium_gap(&self, v: f64) -> f64 {
        (self.s0 + v * self.t) / (1.0 - (v / self.v0).powf(self.delta)).sqrt()
    }
}

/// One ballistic step of `dt` s with acceleration `a`: the new speed (never negative) and the
/// distance driven, m.
pub fn ballistic_step(v: f64, a: f64, dt: f64) -> (f64, f64) {
    let v1 = v + a * dt;
    if v1 >= 0.0 {
        (v1, v * dt + 0.5 * a * dt * dt)
    } else {
        // Stops inside the step.
        (0.0, if a < 0.0 { -v * v / (2.0 * a) } else { 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn typical() -> Idm {
        Idm::new([33.0, 2.0, 1.6, 1.5, 1.67])
    }

    #[test]
    fn hand_values() {
        let m = typical();
        // Free road far ahead, standing start: a = a_max.
        assert!((m.accel(0.0, 0.0, 1e9) - 1.5).abs() < 1e-12);
        // v = 20, dv = 2, s = 30: sqrt(a b) = sqrt(2.505) = 1.58272...
        let ss = 2.0 + 20.0 * 1.6 + 20.0 * 2.0 / (2.0 * (1.5f64 * 1.67).sqrt());
        assert!((m.desired_gap(20.0, 2.0) - ss).abs() < 1e-12);
        assert!((ss - 46.636_480).abs() < 1e-5);
        let a = 1.5 * (1.0 - (20.0f64 / 33.0).powi(4) - (ss / 30.0).powi(2));
        assert!((m.accel(20.0, 2.0, 30.0) - a).abs() < 1e-12);
        assert!((a - (-2.327_310)).abs() < 1e-5, "{a}");
        // Leader pulling away fast at low speed: s* clamps at s0.
        assert_eq!(m.desired_gap(2.0, -10.0), 2.0);
        // Collision: gap floored, deceleration floored at b_max.
        assert_eq!(m.accel(20.0, 5.0, -1.0), -9.0);
    }

    #[test]
    fn equilibrium_gap_is_a_fixed_point() {
        let m = typical();
        for v in [0.0, 5.0, 15.0, 25.0, 32.0] {
            let s = m.equilibrium_gap(v);
            assert!(m.accel(v, 0.0, s).abs() < 1e-12, "v = {v}");
        }
        assert!((m.equilibrium_gap(0.0) - 2.0).abs() < 1e-15);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        for (v, dv, s) in [
            (20.0, 2.0, 30.0),
            (8.0, -1.0, 12.0),
            (30.0, 0.5, 80.0),
            (1.0, -6.0, 5.0),
        ] {
            let m = Idm::new([30.0, 2.5, 1.2, 1.1, 1.9]);
            let (a, g) = m.accel_grad(v, dv, s);
            assert!((a - m.accel(v, dv, s)).abs() < 1e-12);
            for i in 0..5 {
                let h = 1e-6 * m.params()[i];
                let mut p = m.params();
                p[i] += h;
                let up = Idm::new(p).accel(v, dv, s);
                p[i] -= 2.0 * h;
                let dn = Idm::new(p).accel(v, dv, s);
                let fd = (up - dn) / (2.0 * h);
                assert!(
                    (g[i] - fd).abs() < 1e-6 * fd.abs().max(1.0),
                    "{i}: {} vs {fd}",
                    g[i]
                );
            }
        }
    }

    #[test]
    fn ballistic_steps_never_go_backwards() {
        assert_eq!(ballistic_step(10.0, 1.0, 0.2), (10.2, 2.02));
        let (v, d) = ballistic_step(1.0, -9.0, 0.2);
        assert_eq!(v, 0.0);
        assert!((d - 1.0 / 18.0).abs() < 1e-15);
        assert_eq!(ballistic_step(0.0, -3.0, 0.2), (0.0, 0.0));
    }
}
