//! The synthetic generator's ground truth, used to check that the intensity means what it
//! claims: frames where the follower reacts to its leader should score higher than frames where
//! it drifts at its own pace.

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

/// Modes of one recording by (vehicle id, frame).
#[derive(Debug, Default)]
pub struct GroundTruth {
    modes: HashMap<(i64, i64), Mode>,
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
        let mut modes = HashMap::new();
        let mut before = 0;
        for b in read_batches(path)? {
            let c = crate::io::Columns::new(&b, path, "ground truth", before);
            before += b.num_rows();
            let (id, frame, mode) = (c.i64("id")?, c.i64("frame")?, c.utf8("mode")?);
            for i in 0..b.num_rows() {
                if id.is_null(i) || frame.is_null(i) || mode.is_null(i) {
                    continue;
                }
                let m = match mode.value(i) {
                    "reacting" => Mode::Reacting,
                    "drifting" => Mode::Drifting,
                    _ => Mode::Other,
                };
                modes.insert((id.value(i), frame.value(i)), m);
            }
        }
        Ok(GroundTruth { modes })
    }

    /// The follower's mode over the future window of sample `i` (samples i+1..=i+future):
    /// `Some` when every future sample has the same known mode.
    pub fn future_mode(&self, p: &Pair, i: usize, future: usize) -> Option<Mode> {
        let id = p.follower_id?;
        let s = &p.samples;
        if i + future >= s.len() {
            return None;
        }
        let first = *self.modes.get(&(id, s.frame[i + 1]))?;
        for k in 2..=future {
            if *self.modes.get(&(id, s.frame[i + k]))? != first {
                return None;
            }
        }
        Some(first)
    }
}
