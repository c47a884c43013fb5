//! Turning the simulated carriageways into highD tracks: ids as vehicles enter the recorded
//! section, each visible vehicle's row (positions, speeds, headways, neighbours) per frame, the
//! tracks meta accumulated over the frames, and the ground truth of every row.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;
use std::io::Write;

use super::sim::{Carriageway, DT};
use super::{LANE_W, LOWER_Y0, MetaAcc, Truth, UPPER_Y0, f2};

/// What the frames of a recording accumulate.
pub(super) struct Tracker {
    /// Track id of every (direction, generator key) seen in the section.
    ids: HashMap<(i64, usize), i64>,
    next_id: i64,
    pub(super) meta: BTreeMap<i64, MetaAcc>,
    /// Track lines of vehicles still visible, written once their track is complete and all
    /// earlier ids are written (highD files are sorted by id, then frame).
    pending: BTreeMap<i64, String>,
    finished: BTreeSet<i64>,
    flushed: i64,
    pub(super) rows: usize,
    pub(super) truth: Truth,
    pub(super) mode_counts: BTreeMap<&'static str, usize>,
}

/// One visible vehicle's place: its road, lane, the visible vehicles of every lane by position,
/// and where in its lane it is.
struct Place<'a> {
    dir: i64,
    road: &'a Carriageway,
    lane: i64,
    list: &'a [usize],
    pos: usize,
    by_lane: &'a BTreeMap<i64, Vec<usize>>,
    index_of: &'a HashMap<usize, usize>,
}

impl Tracker {
    pub(super) fn new() -> Tracker {
        Tracker {
            ids: HashMap::new(),
            next_id: 1,
            meta: BTreeMap::new(),
            pending: BTreeMap::new(),
            finished: BTreeSet::new(),
            flushed: 1,
            rows: 0,
            truth: Truth::default(),
            mode_counts: BTreeMap::new(),
        }
    }

    /// Records frame `frame` of carriageway `dir`: every vehicle inside the recorded section;
    /// their ids go to `visible_now`.
    pub(super) fn record_road(
        &mut self,
        dir: i64,
        road: &Carriageway,
        frame: i64,
        visible_now: &mut Vec<i64>,
    ) {
        let geo = road.geo;
        // Visible: the whole vehicle inside the recorded section.
        let vis: Vec<usize> = (0..road.vehicles.len())
            .filter(|&i| {
                let v = &road.vehicles[i];
                v.s - v.length >= geo.section_start && v.s <= geo.section_start + geo.section_len
            })
            .collect();
        for &i in &vis {
            let key = road.vehicles[i].key;
            self.ids.entry((dir, key)).or_insert_with(|| {
                let id = self.next_id;
                self.next_id += 1;
                id
            });
        }
        // Recorded lane from the lateral position, as the drone sees it.
        let lane_of = |lat: f64| -> i64 {
            let idx = (lat + 0.5).floor().clamp(0.0, (geo.lanes - 1) as f64) as i64;
            if dir == 1 {
                2 + idx
            } else {
                (geo.lanes as i64 + 4) - idx + 1
            }
        };
        let mut by_lane: BTreeMap<i64, Vec<usize>> = BTreeMap::new();
        for &i in &vis {
            by_lane
                .entry(lane_of(road.vehicles[i].lat))
                .or_default()
                .push(i);
        }
        for l in by_lane.values_mut() {
            l.sort_by(|&a, &b| road.vehicles[a].s.total_cmp(&road.vehicles[b].s));
        }
        let index_of: HashMap<usize, usize> = road
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| (v.key, i))
            .collect();
        for (&lane, list) in &by_lane {
            for pos in 0..list.len() {
                let place = Place {
                    dir,
                    road,
                    lane,
                    list,
                    pos,
                    by_lane: &by_lane,
                    index_of: &index_of,
                };
                visible_now.push(self.record_vehicle(&place, frame));
            }
        }
    }

    /// Records one visible vehicle's row, meta and ground truth; returns its id.
    fn record_vehicle(&mut self, p: &Place, frame: i64) -> i64 {
        let Place {
            dir,
            road,
            lane,
            list,
            pos,
            by_lane,
            index_of,
        } = *p;
        let geo = road.geo;
        let i = list[pos];
        let id_of = |i: usize| self.ids[&(dir, road.vehicles[i].key)];
        let left_lane = |l: i64| if dir == 1 { l + 1 } else { l - 1 };
        let right_lane = |l: i64| if dir == 1 { l - 1 } else { l + 1 };
        let neighbours = |lane: i64, me: usize| neighbours(&self.ids, dir, road, by_lane, lane, me);
        let v = &road.vehicles[i];
        let id = id_of(i);
        let lead = list.get(pos + 1).copied();
        let follow = pos.checked_sub(1).map(|p| list[p]);
        let sign = if dir == 1 { -1.0 } else { 1.0 };
        let x = if dir == 1 {
            geo.section_len - (v.s - geo.section_start)
        } else {
            v.s - v.length - geo.section_start
        };
        let y_center = if dir == 1 {
            UPPER_Y0 + (v.lat + 0.5) * LANE_W
        } else {
            LOWER_Y0 + geo.lanes as f64 * LANE_W - (v.lat + 0.5) * LANE_W
        };
        let y = y_center - v.width / 2.0;
        let (dhw, thw, ttc, pxv, pid) = match lead {
            Some(j) => {
                let l = &road.vehicles[j];
                let dhw = l.s - v.s;
                let gap = l.s - l.length - v.s;
                let thw = if v.v > 0.0 { dhw / v.v } else { 0.0 };
                let ttc = if v.v > l.v { gap / (v.v - l.v) } else { 0.0 };
                (dhw, thw, ttc, sign * l.v, id_of(j))
            }
            None => (0.0, 0.0, 0.0, 0.0, 0),
        };
        let (lp, la, lf) = neighbours(left_lane(lane), i);
        let (rp, ra, rf) = neighbours(right_lane(lane), i);
        let m = self.meta.entry(id).or_insert_with(|| MetaAcc {
            id,
            length: v.length,
            width: v.width,
            truck: v.truck,
            direction: dir,
            first: frame,
            last: frame,
            x_first: x,
            x_last: x,
            v_min: f64::INFINITY,
            v_max: f64::NEG_INFINITY,
            v_sum: 0.0,
            dhw_min: f64::INFINITY,
            thw_min: f64::INFINITY,
            ttc_min: f64::INFINITY,
            lane_last: lane,
            lane_changes: 0,
            prev_y: y,
            prev_vy: 0.0,
        });
        let vy = if m.first == frame {
            0.0
        } else {
            (y - m.prev_y) / DT
        };
        let ay = if m.first == frame {
            0.0
        } else {
            (vy - m.prev_vy) / DT
        };
        m.prev_y = y;
        m.prev_vy = vy;
        m.last = frame;
        m.x_last = x;
        m.v_min = m.v_min.min(v.v);
        m.v_max = m.v_max.max(v.v);
        m.v_sum += v.v;
        if pid != 0 {
            m.dhw_min = m.dhw_min.min(dhw);
            if thw > 0.0 {
                m.thw_min = m.thw_min.min(thw);
            }
            if ttc > 0.0 {
                m.ttc_min = m.ttc_min.min(ttc);
            }
        }
        if lane != m.lane_last {
            m.lane_changes += 1;
            m.lane_last = lane;
        }
        let fid = follow.map_or(0, id_of);
        let line = self.pending.entry(id).or_default();
        let _ = writeln!(
            line,
            "{frame},{id},{},{},{:.2},{:.2},{},{},{},{},{},{},{},{},{},{},{pid},{fid},{lp},{la},{lf},{rp},{ra},{rf},{lane}",
            f2(x),
            f2(y),
            v.length,
            v.width,
            f2(sign * v.v),
            f2(-sign * vy),
            f2(sign * v.a),
            f2(-sign * ay),
            f2(geo.section_start + geo.section_len - v.s),
            f2(v.s - v.length - geo.section_start),
            f2(dhw),
            f2(thw),
            f2(ttc),
            f2(pxv),
        );
        self.rows += 1;
        // The generator's own leader (visible or not) and the gap to it now.
        let leader = v.leader.and_then(|(key, _)| {
            let l = &road.vehicles[*index_of.get(&key)?];
            self.ids
                .get(&(dir, key))
                .map(|&lid| (lid, l.s - l.length - v.s))
        });
        self.truth.id.push(id);
        self.truth.frame.push(frame);
        self.truth.mode.push(v.mode.name());
        self.truth.leader.push(leader.map(|l| l.0));
        self.truth.gap.push(leader.map(|l| l.1));
        self.truth.v.push(v.v);
        self.truth.a.push(v.a);
        self.truth.lane.push(lane);
        self.truth
            .influence
            .push(road.influence(i, road.leader_of(i)));
        self.truth.emergency.push(v.emergency);
        *self.mode_counts.entry(v.mode.name()).or_default() += 1;
        id
    }

    /// After frame `frame`: vehicles that were visible and are not any more have complete
    /// tracks; writes the tracks that are complete, in id order.
    pub(super) fn flush_finished(
        &mut self,
        frame: i64,
        visible_now: &[i64],
        w: &mut impl Write,
    ) -> std::io::Result<()> {
        for (&id, m) in &self.meta {
            if m.last == frame - 1 && !self.finished.contains(&id) && !visible_now.contains(&id) {
                self.finished.insert(id);
            }
        }
        while self.finished.contains(&self.flushed) {
            if let Some(text) = self.pending.remove(&self.flushed) {
                w.write_all(text.as_bytes())?;
            }
            self.flushed += 1;
        }
        Ok(())
    }

    /// Writes the tracks still pending (vehicles visible at the end), in id order.
    pub(super) fn flush_all(&mut self, w: &mut impl Write) -> std::io::Result<()> {
        for (_, text) in std::mem::take(&mut self.pending) {
            w.write_all(text.as_bytes())?;
        }
        Ok(())
    }
}

/// The (preceding, alongside, following) track ids in `lane` around vehicle `me` (0: none).
fn neighbours(
    ids: &HashMap<(i64, usize), i64>,
    dir: i64,
    road: &Carriageway,
    by_lane: &BTreeMap<i64, Vec<usize>>,
    lane: i64,
    me: usize,
) -> (i64, i64, i64) {
    let id_of = |i: usize| ids[&(dir, road.vehicles[i].key)];
    let Some(list) = by_lane.get(&lane) else {
        return (0, 0, 0);
    };
    let m = &road.vehicles[me];
    let (front, rear) = (m.s, m.s - m.length);
    let mut pre = (f64::INFINITY, 0);
    let mut fol = (f64::NEG_INFINITY, 0);
    let mut along = 0;
    for &j in list {
        let o = &road.vehicles[j];
        let (of, or) = (o.s, o.s - o.length);
        if or >= front {
            if or < pre.0 {
                pre = (or, id_of(j));
            }
        } else if of <= rear {
            if of > fol.0 {
                fol = (of, id_of(j));
            }
        } else if along == 0 {
            along = id_of(j);
        }
    }
    (pre.1, along, fol.1)
}
