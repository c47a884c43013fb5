//! Windows of car-following features for the interaction-intensity model.
//!
//! At a frame t of a pair, the history holds `h` samples (t−h+1..t) of follower speed `v_foll`,
//! closing speed `dv`, `gap` and follower acceleration `a_foll`, and the future holds `f` samples
//! (t+1..t+f) of `a_foll`. The joint vector is, in this order: v_foll (h), dv (h), gap (h),
//! a_foll history (h), a_foll future (f); D = 4h + f (23 for the study's h = 5, f = 3 at 5 Hz).
//! Blocks: `s_foll` = v_foll, `s_lead` = dv then gap, `a_hist`, `a_future`.

use crate::pairs::Pair;

/// Window lengths, in samples of the frame table's rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct WindowSpec {
    /// History samples (t−h+1..t), including the current frame.
    pub history: usize,
    /// Future samples (t+1..t+f) of follower acceleration.
    pub future: usize,
}

impl Default for WindowSpec {
    fn default() -> Self {
        WindowSpec {
            history: 5,
            future: 3,
        }
    }
}

/// Half-open ranges of the blocks in the joint vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Blocks {
    pub s_foll: [usize; 2],
    pub s_lead: [usize; 2],
    pub a_hist: [usize; 2],
    pub a_future: [usize; 2],
}

impl WindowSpec {
    /// Joint dimension D.
    pub fn dim(&self) -> usize {
        4 * self.history + self.future
    }

    /// Dimension of the conditioning part (everything but the future).
    pub fn cond_dim(&self) -> usize {
        4 * self.history
    }

    pub fn blocks(&self) -> Blocks {
        let h = self.history;
        Blocks {
            s_foll: [0, h],
            s_lead: [h, 3 * h],
            a_hist: [3 * h, 4 * h],
            a_future: [4 * h, 4 * h + self.future],
        }
    }

    /// Names of the joint dimensions, e.g. `v_foll[t-4]`, `a_foll[t+1]`.
    pub fn dim_names(&self) -> Vec<String> {
        let h = self.history as i64;
        let lag = |k: i64| {
            if k == 0 {
                "t".to_string()
            } else if k < 0 {
                format!("t{k}")
            } else {
                format!("t+{k}")
            }
        };
        let mut names = Vec::with_capacity(self.dim());
        for var in ["v_foll", "dv", "gap", "a_foll"] {
            for k in (1 - h)..=0 {
                names.push(format!("{var}[{}]", lag(k)));
            }
        }
        for k in 1..=self.future as i64 {
            names.push(format!("a_foll[{}]", lag(k)));
        }
        names
    }
}

/// Whether samples `a..=b` of a pair are evenly spaced at `dt` s (no holes).
fn contiguous(t: &[f64], a: usize, b: usize, dt: f64) -> bool {
    (a..b).all(|i| ((t[i + 1] - t[i]) - dt).abs() <= 1e-6 * dt.max(1.0) + 1e-9)
}

/// Writes the conditioning part (4h values) of the window ending at sample `i` into `out`.
pub fn write_cond(p: &Pair, spec: &WindowSpec, i: usize, out: &mut [f64]) {
    let h = spec.history;
    let s = &p.samples;
    let start = i + 1 - h;
    for k in 0..h {
        out[k] = s.v_foll[start + k];
        out[h + k] = s.dv[start + k];
        out[2 * h + k] = s.gap[start + k];
        out[3 * h + k] = s.a_foll[start + k];
    }
}

/// Indices of the samples of `p` that have a full, evenly spaced history (and, with
/// `need_future`, a full future) at spacing `dt` s.
pub fn window_ends(p: &Pair, spec: &WindowSpec, dt: f64, need_future: bool) -> Vec<usize> {
    let n = p.samples.len();
    let h = spec.history;
    let f = if need_future { spec.future } else { 0 };
    if n < h + f || h == 0 {
        return Vec::new();
    }
    (h - 1..n - f)
        .filter(|&i| contiguous(&p.samples.t_s, i + 1 - h, i + f, dt))
        .collect()
}

/// All full training windows (history and future) of `pairs`, row-major (one D-vector per row).
pub fn training_windows(pairs: &[&Pair], spec: &WindowSpec, dt: f64) -> Vec<f64> {
    let d = spec.dim();
    let c = spec.cond_dim();
    let mut out = Vec::new();
    let mut row = vec![0.0; d];
    for p in pairs {
        for i in window_ends(p, spec, dt, true) {
            write_cond(p, spec, i, &mut row[..c]);
            for k in 0..spec.future {
                row[c + k] = p.samples.a_foll[i + 1 + k];
            }
            if row.iter().all(|v| v.is_finite()) {
                out.extend_from_slice(&row);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pairs::Samples;

    fn pair(n: usize) -> Pair {
        let mut s = Samples::default();
        for i in 0..n {
            s.frame.push(i as i64);
            s.t_s.push(if i < 10 {
                i as f64 * 0.2
            } else {
                i as f64 * 0.2 + 1.0
            });
            s.v_foll.push(i as f64);
            s.a_foll.push(100.0 + i as f64);
            s.v_lead.push(0.0);
            s.a_lead.push(None);
            s.dv.push(10.0 + i as f64);
            s.gap.push(20.0 + i as f64);
            s.lane.push(None);
        }
        Pair {
            pair_id: "p".into(),
            source: String::new(),
            recording: String::new(),
            follower_id: None,
            leader_id: None,
            len_foll: None,
            len_lead: None,
            samples: s,
        }
    }

    #[test]
    fn layout_and_holes() {
        let spec = WindowSpec::default();
        assert_eq!(spec.dim(), 23);
        assert_eq!(spec.dim_names()[0], "v_foll[t-4]");
        assert_eq!(spec.dim_names()[4], "v_foll[t]");
        assert_eq!(spec.dim_names()[20], "a_foll[t+1]");
        let b = spec.blocks();
        assert_eq!((b.s_lead, b.a_future), ([5, 15], [20, 23]));
        let p = pair(20);
        // A 1.2 s hole between samples 9 and 10: windows may not straddle it.
        let ends = window_ends(&p, &spec, 0.2, true);
        assert_eq!(ends, vec![4, 5, 6, 14, 15, 16]);
        let ends = window_ends(&p, &spec, 0.2, false);
        assert_eq!(ends, vec![4, 5, 6, 7, 8, 9, 14, 15, 16, 17, 18, 19]);
        let w = training_windows(&[&p], &spec, 0.2);
        assert_eq!(w.len(), 6 * 23);
        assert_eq!(&w[..5], &[0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(&w[5..10], &[10.0, 11.0, 12.0, 13.0, 14.0]);
        assert_eq!(&w[20..23], &[105.0, 106.0, 107.0]);
    }
}
