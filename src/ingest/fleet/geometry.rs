//! The leader from geometry: objects with poses (ROS logs) turned into net gaps and speeds
//! along the ego's path.
//!
//! Frames (REP-103/105): x forward, y left, yaw counter-clockwise; the ego's `base_link` is at
//! the rear axle. The path is the arc that starts at `base_link` along the ego's heading with
//! the ego's current curvature κ = yaw rate / speed, so a leader on a curve stays in the
//! corridor. An object is a candidate leader when its centre is ahead on the path, within
//! half the corridor width of it, of a leader class, and not coming towards the ego.

use super::builder::Ahead;
use super::ros::layout::{Class, RawObjects, VelocityFrame};

/// Ego pose and motion at one instant (the world frame of its odometry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    /// rad.
    pub yaw: f64,
    /// rad/s.
    pub yaw_rate: f64,
}

/// Interpolates poses, the yaw along the shorter way round.
pub fn lerp_pose(a: &Pose, b: &Pose, w: f64) -> Pose {
    let f = |x: f64, y: f64| super::builder::lerp(x, y, w);
    let mut d = b.yaw - a.yaw;
    d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    Pose {
        x: f(a.x, b.x),
        y: f(a.y, b.y),
        yaw: if w == 1.0 { b.yaw } else { a.yaw + d * w },
        yaw_rate: f(a.yaw_rate, b.yaw_rate),
    }
}

/// How objects are matched to the ego's path.
#[derive(Debug, Clone, PartialEq)]
pub struct Corridor {
    /// Width of the lane corridor, m: candidates are within half of it of the path.
    pub lane_width: f64,
    /// Objects further along the path are not considered, m.
    pub range: f64,
    /// Classes that can be leaders.
    pub classes: Vec<Class>,
}

impl Default for Corridor {
    fn default() -> Self {
        Corridor {
            lane_width: 3.5,
            range: 250.0,
            classes: vec![Class::Vehicle],
        }
    }
}

/// Which frame an object list is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ListFrame {
    /// The ego's world frame: objects are moved into the ego frame with the ego pose.
    World,
    /// The ego frame (`base_link`) at the list's time.
    Ego,
}

/// Why objects of one list were not candidates (counts).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    pub objects: usize,
    pub untracked: usize,
    pub class: usize,
    /// Rear not ahead of the ego's front bumper: beside or overlapping the ego (or the ego
    /// itself, which some object lists include).
    pub overlapping: usize,
    pub behind_or_out_of_range: usize,
    pub outside_corridor: usize,
    pub oncoming: usize,
    pub candidates: usize,
}

/// Smallest curvature treated as a curve, 1/m (below it the path is straight).
const STRAIGHT: f64 = 1e-7;
/// Largest curvature used, 1/m (a 20 m radius: tighter is a turn, not car following).
const MAX_CURVATURE: f64 = 0.05;
/// Below this speed, m/s, the yaw rate says nothing about the road ahead.
const MIN_SPEED_FOR_CURVATURE: f64 = 2.0;
/// Speed along the path below which an object comes towards the ego, m/s.
const ONCOMING: f64 = -0.5;
/// How far an object's rear may be behind the ego's front bumper and still lead, m (the
/// ego's dimensions may not be known exactly while the log is read).
const OVERLAP_TOLERANCE: f64 = 0.5;

/// Arc length along the path and lateral offset (left positive) of ego-frame point (px, py)
/// on the arc of curvature `k`; `None` when the point is not ahead within a quarter turn.
pub fn project(px: f64, py: f64, k: f64) -> Option<(f64, f64)> {
    if k.abs() < STRAIGHT {
        return (px > 0.0).then_some((px, py));
    }
    // Mirror right turns onto left ones.
    let (sgn, k) = (k.signum(), k.abs());
    let py = py * sgn;
    let r = 1.0 / k;
    let theta = px.atan2(r - py);
    if !(theta > 0.0 && theta < std::f64::consts::FRAC_PI_2) {
        return None;
    }
    let rho = px.hypot(r - py);
    Some((r * theta, (r - rho) * sgn))
}

/// The candidate leaders of one object list: gaps from `base_link` (the ego's front extent is
/// subtracted later, when the ego's dimensions are known), speeds and accelerations along the
/// path's tangent at each object. `front` (m, base_link to the front bumper, as far as known
/// now) keeps objects beside or overlapping the ego out.
pub(super) fn candidates(
    list: &RawObjects,
    frame: ListFrame,
    ego: &Pose,
    (v_ego, front): (f64, f64),
    c: &Corridor,
    tally: &mut Tally,
) -> Vec<Ahead> {
    let k = if v_ego.abs() >= MIN_SPEED_FOR_CURVATURE {
        (ego.yaw_rate / v_ego).clamp(-MAX_CURVATURE, MAX_CURVATURE)
    } else {
        0.0
    };
    let (sn, cs) = ego.yaw.sin_cos();
    // World → ego frame rotation (by −yaw).
    let to_ego = |x: f64, y: f64| (cs * x + sn * y, -sn * x + cs * y);
    let mut out = Vec::new();
    for o in &list.objects {
        tally.objects += 1;
        let Some(track) = o.track else {
            tally.untracked += 1;
            continue;
        };
        if !c.classes.contains(&o.class) {
            tally.class += 1;
            continue;
        }
        let (px, py, yaw) = match frame {
            ListFrame::World => {
                let (px, py) = to_ego(o.x - ego.x, o.y - ego.y);
                (px, py, o.yaw.map(|y| y - ego.yaw))
            }
            ListFrame::Ego => (o.x, o.y, o.yaw),
        };
        let Some((s, d)) = project(px, py, k).filter(|(s, _)| *s <= c.range) else {
            tally.behind_or_out_of_range += 1;
            continue;
        };
        if d.abs() > c.lane_width / 2.0 {
            tally.outside_corridor += 1;
            continue;
        }
        if s - o.length / 2.0 < front - OVERLAP_TOLERANCE {
            tally.overlapping += 1;
            continue;
        }
        // The path's heading at the object, ego frame.
        let tangent = k * s;
        let (ts, tc) = tangent.sin_cos();
        // A vector of the list's velocity frame, in the ego frame.
        let in_ego = |(vx, vy): (f64, f64)| -> (f64, f64) {
            match (list.velocity_frame, frame) {
                (VelocityFrame::Object, _) => {
                    let (s, c) = yaw.unwrap_or(tangent).sin_cos();
                    (c * vx - s * vy, s * vx + c * vy)
                }
                (VelocityFrame::Header, ListFrame::World) => to_ego(vx, vy),
                (VelocityFrame::Header, ListFrame::Ego) => (vx, vy),
            }
        };
        let along = |v: Option<(f64, f64)>| {
            v.map_or(f64::NAN, |v| {
                let (x, y) = in_ego(v);
                tc * x + ts * y
            })
        };
        let v = along(o.vel);
        let heading_back = yaw.is_some_and(|y| (y - tangent).cos() < 0.0);
        if v < ONCOMING || (v.is_nan() && heading_back) {
            tally.oncoming += 1;
            continue;
        }
        tally.candidates += 1;
        out.push(Ahead {
            track,
            lane: 0,
            in_lane: true,
            gap: s - o.length / 2.0,
            v,
            a: along(o.acc),
            len: o.length,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_on_straight_and_curved_paths() {
        assert_eq!(project(10.0, 1.0, 0.0), Some((10.0, 1.0)));
        assert_eq!(project(-1.0, 0.0, 0.0), None);
        // A point on a left arc of radius 200 m, 50 m along it: offset 0.
        let (r, s) = (200.0, 50.0);
        let th: f64 = s / r;
        let (px, py) = (r * th.sin(), r * (1.0 - th.cos()));
        let (s1, d1) = project(px, py, 1.0 / r).unwrap();
        assert!((s1 - s).abs() < 1e-9 && d1.abs() < 1e-9, "{s1} {d1}");
        // A right arc: 1 m to the left of it is 1 m further from its centre (0, −r).
        let (qx, qy) = ((r + 1.0) * th.sin(), (r + 1.0) * th.cos() - r);
        let (s2, d2) = project(qx, qy, -1.0 / r).unwrap();
        assert!(
            (s2 - s).abs() < 1e-9 && (d2 - 1.0).abs() < 1e-9,
            "{s2} {d2}"
        );
        // On a straight corridor the point of the left arc is 6 m off the path.
        assert!(project(px, py, 0.0).unwrap().1 > 6.0);
        // Behind, or more than a quarter turn round: not ahead.
        assert_eq!(project(-5.0, 0.1, 1.0 / r), None);
    }

    /// The ego itself (as simulators list it), a car beside it and an untracked detection are
    /// not candidates; the car ahead is, with its gap from base_link and its speed.
    #[test]
    fn candidates_leave_out_the_ego_neighbours_and_untracked() {
        use crate::ingest::fleet::ros::layout::{RawObject, RawObjects};
        let obj = |track: Option<i64>, x: f64, y: f64| RawObject {
            track,
            class: Class::Vehicle,
            x,
            y,
            yaw: Some(0.0),
            vel: Some((20.0, 0.0)),
            acc: Some((0.5, 0.0)),
            length: 4.5,
        };
        let list = RawObjects {
            stamp_ns: None,
            frame: "base_link".into(),
            velocity_frame: VelocityFrame::Object,
            objects: vec![
                obj(Some(1), 1.4, 0.0),
                obj(Some(2), 3.0, 1.0),
                obj(None, 20.0, 0.0),
                obj(Some(4), 30.0, 0.3),
            ],
        };
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
        };
        let mut t = Tally::default();
        let c = candidates(
            &list,
            ListFrame::Ego,
            &pose,
            (20.0, 3.8),
            &Corridor::default(),
            &mut t,
        );
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].track, c[0].gap, c[0].v, c[0].a),
            (4, 30.0 - 2.25, 20.0, 0.5)
        );
        assert_eq!((t.overlapping, t.untracked, t.candidates), (2, 1, 1));
    }
}
