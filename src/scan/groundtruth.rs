//! The synthetic generator's ground truth, used to check that the intensity means what it
//! claims: frames where the leader changes what the follower does next (the generator's
//! counterfactual influence) should score higher, and so should frames where the follower
//! reacts to its leader rather than drifts at its own pace.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use arrow::array::Array;

use crate::Result;
use crate::io::read_batches;
use crate::pairs::Pair;

/// Driver-model mode of one vehicle at one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Reacting,
    Drifting,
    Other,
}

/// Modes and influences of one recording by (vehicle id, frame).
#[derive(Debug, Default)]
pub struct GroundTruth {
    /// The mode and the counterfactual influence (m/s², NaN in a sidecar without the column).
    frames: HashMap<(i64, i64), (Mode, f64)>,
}

/// What the ground truth says about one scored frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTruth {
    /// The follower's mode over the future window, when one mode holds all of it.
    pub mode: Option<Mode>,
    /// The leader's counterfactual influence on the follower's next 0.6 s from this frame,
    /// m/s² (`schemas/groundtruth.md`); NaN where unknown.
    pub influence: f64,
}

/// The sidecar next to a highD tracks file: `NN_tracks.csv` → `NN_groundtruth.parquet`.
pub fn sidecar(tracks: &Path) -> Option<PathBuf> {
    let name = tracks.file_name()?.to_str()?;
    let stem = name.strip_suffix("_tracks.csv")?;
    let p = tracks.with_file_name(format!("{stem}_groundtruth.parquet"));
    p.is_file().then_some(p)
}

impl GroundTruth {
    /// Reads a `NN_groundtruth.parquet` written by `cf-scan synth` (`schemas/groundtruth.md`).
    pub fn read(path: &Path) -> Result<GroundTruth> {
        let mut frames = HashMap::new();
        let mut before = 0;
        for b in read_batches(path)? {
            let c = crate::io::Columns::new(&b, path, "ground truth", before);
            before += b.num_rows();
            let (id, frame, mode) = (c.i64("id")?, c.i64("frame")?, c.utf8("mode")?);
            // Sidecars written before the influence existed have no such column.
            let influence = c.f64_opt("influence")?;
            for i in 0..b.num_rows() {
                if id.is_null(i) || frame.is_null(i) || mode.is_null(i) {
                    continue;
                }
                let m = match mode.value(i) {
                    "reacting" => Mode::Reacting,
                    "drifting" => Mode::Drifting,
                    _ => Mode::Other,
                };
                let infl = match &influence {
                    Some(a) if a.is_valid(i) => a.value(i),
                    _ => f64::NAN,
                };
                frames.insert((id.value(i), frame.value(i)), (m, infl));
            }
        }
        Ok(GroundTruth { frames })
    }

    /// What the ground truth says about sample `i` of `p` (future window of `future` samples).
    pub fn frame(&self, p: &Pair, i: usize, future: usize) -> FrameTruth {
        let influence = p
            .follower_id
            .and_then(|id| self.frames.get(&(id, p.samples.frame[i])))
            .map_or(f64::NAN, |t| t.1);
        FrameTruth {
            mode: self.future_mode(p, i, future),
            influence,
        }
    }

    /// The follower's mode over the future window of sample `i` (samples i+1..=i+future):
    /// `Some` when every future sample has the same known mode.
    pub fn future_mode(&self, p: &Pair, i: usize, future: usize) -> Option<Mode> {
        let id = p.follower_id?;
        let s = &p.samples;
        if i + future >= s.len() {
            return None;
        }
        let first = self.frames.get(&(id, s.frame[i + 1]))?.0;
        for k in 2..=future {
            if self.frames.get(&(id, s.frame[i + k]))?.0 != first {
                return None;
            }
        }
        Some(first)
    }
}
