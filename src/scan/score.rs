//! The score stage: pairs × model → per-frame scores, in parallel over pairs.

use rayon::prelude::*;

use crate::features::WindowSpec;
use crate::intensity::table::{PairScores, score_pair};
use crate::intensity::{Scorer, Scratch, Which};
use crate::pairs::Pair;

use super::Progress;

/// Scores every frame of `pairs` with a full history (`dt`: the frame table's period, s).
/// Pairs are scored in parallel and collected in their order, so the result does not depend on
/// the number of threads. `emit_features` keeps each frame's conditioning vector.
pub fn score_pairs(
    scorer: &Scorer,
    pairs: &[Pair],
    spec: &WindowSpec,
    dt: f64,
    which: Which,
    emit_features: bool,
    progress: &dyn Progress,
) -> Vec<PairScores> {
    pairs
        .par_iter()
        .map_init(Scratch::default, |sc, p| {
            let s = score_pair(scorer, p, spec, dt, which, emit_features, sc);
            progress.inc(1);
            s
        })
        .collect()
}
