//! The refinement policy of the default JS estimator: its levels ([`LEVELS`]) and, per frame,
//! the decision which level comes next and when to stop. Everything the policy decides is in
//! this file (what the levels compute is in `quadrature`), so that another mechanism can
//! replace it here. The levels, the special paths and the cases that need them:
//! `docs/js-estimator.md`.

use super::audit::js_bound;
use super::mixture::MixtureScorer;
use super::rules::{MAX_FUTURE, MAX_NODES, MAX_POINTS, Quad, Rule};
use super::scorer::{JsMethod, Scratch};
use crate::error::IntensityError;

/// A level of the refinement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Level {
    /// Tensor Gauss–Hermite with the method's nodes per dimension (4 by default, 64 nodes per
    /// component in 3-D): where every frame starts, and where most stop.
    GaussHermite,
    /// Tensor Gauss–Hermite with `FINER_STEP` more nodes per dimension (6 by default).
    FinerGaussHermite,
    /// `QMC_POINTS` scrambled Sobol points for the sources of weight ≥ `REFINE_WEIGHT`.
    QuasiMonteCarlo,
}

/// The levels of the adaptive estimator, coarsest first (without `adaptive`, only the first).
pub(super) const LEVELS: [Level; 3] = [
    Level::GaussHermite,
    Level::FinerGaussHermite,
    Level::QuasiMonteCarlo,
];

/// Nodes per dimension that the finer tensor level adds. Even, so that an even start (the
/// default 4) stays even: an odd rule puts a heavy node on each component's mean, which
/// lands on or misses the narrow features in a broad component's integrand.
const FINER_STEP: usize = 2;

/// Points of the quasi-Monte Carlo level, the last one: enough to put every heavy source's
/// weighted integral within 6e-4 nats of Monte Carlo where tensor rules settle on wrong values.
const QMC_POINTS: usize = 2048;

/// The Owen scramble of the quasi-Monte Carlo level's Sobol points (any fixed value: the
/// nodes are part of the model's layout, the same on every run).
const QMC_SEED: u32 = 0x5eed;

/// Sources lighter than this keep their values of the level before at the quasi-Monte Carlo
/// level: each moves the result by at most ½·w times its error there, and the large rule costs
/// a fraction of what it would over every source.
const REFINE_WEIGHT: f64 = 1e-3;

/// The forms (bounded and Hershey–Olsen), or two successive levels, agree when they are
/// within this fraction of the accuracy bound `audit::js_bound` of each other.
const TOLERANCE: f64 = 0.25;

/// Two successive levels that agree end the refinement only if the forms at the finer one
/// are within this many tolerances of each other.
const CONVERGED_FORMS: f64 = 4.0;

/// Above this JS (nats: nearly disjoint f and g, the integrand on a thin layer between them
/// where both forms can miss alike) the first level is always checked against the next.
const HIGH_JS: f64 = std::f64::consts::LN_2 / 2.0;

impl Level {
    /// This level's rule for a method that starts at `nodes` per dimension; `None` where it
    /// would repeat the level before (a start at `MAX_NODES` has no finer tensor rule).
    fn rule(self, nodes: usize) -> Option<Rule> {
        match self {
            Level::GaussHermite => Some(Rule::GaussHermite { nodes }),
            Level::FinerGaussHermite => {
                let finer = (nodes + FINER_STEP).min(MAX_NODES);
                (finer != nodes).then_some(Rule::GaussHermite { nodes: finer })
            }
            Level::QuasiMonteCarlo => Some(Rule::Sobol {
                points: QMC_POINTS,
                seed: QMC_SEED,
            }),
        }
    }
}

/// One scorer's levels, laid out, and the state its decisions depend on.
#[derive(Debug, Clone, Default)]
pub(super) struct Refinement {
    /// The levels laid out, coarsest first (one rule for the methods that do not refine).
    levels: Vec<(Level, Quad)>,
    /// Whether the finer tensor level was laid out. Without it (one rule, or a start at
    /// `MAX_NODES`) the quasi-Monte Carlo level integrates every source and crossing slabs
    /// are not looked for.
    has_finer: bool,
}

impl Refinement {
    /// The rules of `js` laid out for `mix` (nothing for Monte Carlo); an error where the
    /// method's node or point count, or the future's length, is outside what the rules take.
    pub(super) fn new(mix: &MixtureScorer, js: JsMethod) -> Result<Refinement, IntensityError> {
        let mut r = Refinement::default();
        match js {
            JsMethod::Quadrature { nodes, adaptive } => {
                check("quadrature", "nodes", nodes, MAX_NODES, mix.dy)?;
                let levels = if adaptive { &LEVELS[..] } else { &LEVELS[..1] };
                for &level in levels {
                    if let Some(rule) = level.rule(nodes) {
                        r.levels.push((level, mix.lay_out(rule)));
                        r.has_finer |= level == Level::FinerGaussHermite;
                    }
                }
            }
            JsMethod::QuasiMonteCarlo { points, seed } => {
                check("quasi-Monte Carlo", "points", points, MAX_POINTS, mix.dy)?;
                let q = mix.lay_out(Rule::Sobol { points, seed });
                r.levels.push((Level::QuasiMonteCarlo, q));
            }
            JsMethod::MonteCarlo { .. } | JsMethod::MonteCarloEntropy { .. } => {}
        }
        Ok(r)
    }

    /// Whether a frame skips `level`: the finer tensor level where slabs cross (`slab`),
    /// which tensor rules do not resolve.
    fn skips(&self, level: Level, slab: bool) -> bool {
        slab && level == Level::FinerGaussHermite
    }

    /// Whether `level` integrates only the sources of weight ≥ REFINE_WEIGHT (the others
    /// keep their values of the level before).
    fn heavy_sources_only(&self, level: Level) -> bool {
        self.has_finer && level == Level::QuasiMonteCarlo
    }

    /// Whether the frame stops at `level` with the bounded estimate `bounded`, the
    /// Hershey–Olsen one `ho` and the bounded estimate `prev` of the level before (NaN at the
    /// first).
    fn settled(&self, level: Level, slab: bool, bounded: f64, ho: f64, prev: f64) -> bool {
        let tol = TOLERANCE * js_bound(bounded);
        let forms_agree = (bounded - ho).abs() <= tol;
        let converged = (bounded - prev).abs() <= tol;
        if (level == Level::GaussHermite && bounded > HIGH_JS)
            || (slab && level != Level::QuasiMonteCarlo)
        {
            false
        } else {
            forms_agree || (converged && (bounded - ho).abs() <= CONVERGED_FORMS * tol)
        }
    }
}

/// Checks a `rule` of `count` nodes or points (`unit`): an error unless 1..=max and a future
/// of at most MAX_FUTURE samples.
fn check(
    rule: &'static str,
    unit: &'static str,
    count: usize,
    max: usize,
    dy: usize,
) -> Result<(), IntensityError> {
    if !(1..=max).contains(&count) || dy > MAX_FUTURE {
        return Err(IntensityError::BadMethod {
            rule,
            unit,
            count,
            max,
            dy,
            max_dy: MAX_FUTURE,
        });
    }
    Ok(())
}

impl MixtureScorer {
    /// JS of the frame in `sc` by the quadrature levels: each frame starts at the first and
    /// goes on until the policy settles (see [`Refinement`]).
    pub(super) fn js_refined(&self, sc: &mut Scratch) -> f64 {
        let n2 = 2 * self.k;
        let policy = &self.refinement;
        self.prepare_frame(sc);
        // Crossing slabs: no tensor level is trusted, the frame goes from the first level
        // (which the light sources keep) straight to the quasi-Monte Carlo one.
        let slab = policy.has_finer && self.ball.is_some() && self.crossing_slabs(sc);
        let mut js = 0.0;
        let mut prev = f64::NAN;
        for (i, (level, quad)) in policy.levels.iter().enumerate() {
            if policy.skips(*level, slab) {
                continue;
            }
            if policy.heavy_sources_only(*level) {
                sc.refine.clear();
                sc.refine.extend((0..n2).map(|c| sc.w[c] >= REFINE_WEIGHT));
            }
            let (bounded, ho) = self.js_quadrature(quad, sc);
            js = bounded;
            let settled = policy.settled(*level, slab, bounded, ho, prev);
            prev = bounded;
            if settled || i + 1 == policy.levels.len() {
                break;
            }
        }
        js
    }
}
