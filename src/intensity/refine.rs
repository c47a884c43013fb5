//! The refinement policy of the default JS estimator: its levels and, per frame, the decision
//! which level comes next and when to stop. Everything the policy decides is in this file
//! (what the levels compute is in `quadrature` and `rqmc`), so that another mechanism can
//! replace it here. The levels, why they keep the bound, and the cases that need them:
//! `docs/js-estimator.md`.

use super::audit::js_bound;
use super::mixture::MixtureScorer;
use super::quadrature::LIGHT_SHARE;
use super::rqmc::Rqmc;
use super::rules::{MAX_FUTURE, MAX_NODES, MAX_POINTS, Quad, Rule};
use super::scorer::{JsMethod, Scratch};
use crate::error::IntensityError;

/// Nodes per dimension that the finer tensor level adds. Even, so that an even start (the
/// default 4) stays even: an odd rule puts a heavy node on each component's mean, which
/// lands on or misses the narrow features in a broad component's integrand.
const FINER_STEP: usize = 2;

/// The forms (bounded and Hershey–Olsen), or two successive levels, agree when they are
/// within this fraction of the accuracy bound `audit::js_bound` of each other.
const TOLERANCE: f64 = 0.25;

/// The share of the accuracy bound left to the randomised level's error estimate (`rqmc`):
/// with the forms' tolerance (a quarter), the unresolved light sources it keeps (an eighth)
/// and the sources left out of every level (a sixteenth, `LIGHT_SHARE`) the estimate stays
/// within the bound.
const RANDOMISED_SHARE: f64 = 0.5;

/// Two successive levels that agree end the refinement only if the forms at the finer one
/// are within this many tolerances of each other.
const CONVERGED_FORMS: f64 = 4.0;

/// Above this JS (nats: nearly disjoint f and g, the integrand on a thin layer between them
/// where both forms can miss alike) the first level is always checked against the next.
const HIGH_JS: f64 = std::f64::consts::LN_2 / 2.0;

/// One scorer's levels, laid out.
#[derive(Debug, Clone, Default)]
pub(super) struct Refinement {
    /// The tensor levels laid out, coarsest first: the method's nodes and, when adaptive and
    /// below `MAX_NODES`, `FINER_STEP` more (or the one Sobol rule of the quasi-Monte Carlo
    /// method).
    levels: Vec<Quad>,
    /// The randomised level (adaptive only): for the sources the tensor rules do not
    /// resolve, after the first level, and for every source left unsettled after the last.
    rqmc: Option<Rqmc>,
    /// Nats the light sources may take (`quadrature::light_sources`): `LIGHT_SHARE` of the
    /// bound's floor when adaptive; 0 for the plain rules (the audit's references), which
    /// leave out only the sources under `SKIP_SOURCE`.
    pub(super) light_budget: f64,
}

impl Refinement {
    /// The rules of `js` laid out for `mix` (nothing for Monte Carlo); an error where the
    /// method's node or point count, or the future's length, is outside what the rules take.
    pub(super) fn new(mix: &MixtureScorer, js: JsMethod) -> Result<Refinement, IntensityError> {
        let mut r = Refinement::default();
        match js {
            JsMethod::Quadrature { nodes, adaptive } => {
                check("quadrature", "nodes", nodes, MAX_NODES, mix.dy)?;
                r.levels.push(mix.lay_out(Rule::GaussHermite { nodes }));
                if adaptive {
                    let finer = (nodes + FINER_STEP).min(MAX_NODES);
                    if finer != nodes {
                        r.levels
                            .push(mix.lay_out(Rule::GaussHermite { nodes: finer }));
                    }
                    r.rqmc = Some(mix.layout_rqmc());
                    r.light_budget = LIGHT_SHARE * js_bound(0.0);
                }
            }
            JsMethod::QuasiMonteCarlo { points, seed } => {
                check("quasi-Monte Carlo", "points", points, MAX_POINTS, mix.dy)?;
                r.levels.push(mix.lay_out(Rule::Sobol { points, seed }));
            }
            JsMethod::MonteCarlo { .. } | JsMethod::MonteCarloEntropy { .. } => {}
        }
        Ok(r)
    }
}

/// Whether a frame stops at tensor level `level` with the bounded estimate `bounded`, the
/// Hershey–Olsen one `ho` and the bounded estimate `prev` of the level before (NaN at the
/// first): the forms agree, or the levels do and the forms nearly.
fn settled(level: usize, bounded: f64, ho: f64, prev: f64) -> bool {
    let tol = TOLERANCE * js_bound(bounded);
    let forms = (bounded - ho).abs();
    if level == 0 && bounded > HIGH_JS {
        return false;
    }
    forms <= tol || ((bounded - prev).abs() <= tol && forms <= CONVERGED_FORMS * tol)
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
    /// JS of the frame in `sc` by the levels: the first tensor level over every source; the
    /// randomised level over the sources it does not resolve (`rqmc`); the finer tensor level
    /// over the others where the forms disagree; the randomised level over those still
    /// unsettled. A source the randomised level has integrated keeps that value.
    pub(super) fn js_refined(&self, sc: &mut Scratch) -> f64 {
        let n2 = 2 * self.k;
        let policy = &self.refinement;
        self.prepare_frame(sc);
        sc.randomised.clear();
        sc.randomised.resize(n2, false);
        let mut js = f64::NAN;
        let mut prev = f64::NAN;
        for (i, quad) in policy.levels.iter().enumerate() {
            // Every source the randomised level has not integrated.
            sc.refine.clear();
            sc.refine.extend(sc.randomised.iter().map(|r| !r));
            let (mut bounded, mut ho) = self.js_quadrature(quad, sc);
            if i == 0
                && let Some(rq) = &policy.rqmc
                && self.randomise(rq, bounded, true, sc)
            {
                (bounded, ho) = self.js_totals(quad, sc);
            }
            js = bounded;
            if settled(i, bounded, ho, prev) {
                return js;
            }
            prev = bounded;
        }
        if let Some(rq) = &policy.rqmc
            && self.randomise(rq, js, false, sc)
        {
            js = self.js_totals(&policy.levels[0], sc).0;
        }
        js
    }

    /// The randomised level over the sources not yet randomised: only the unresolved ones
    /// (`unresolved_only`) or all. Whether it integrated any.
    fn randomise(&self, rq: &Rqmc, estimate: f64, unresolved_only: bool, sc: &mut Scratch) -> bool {
        let tol = RANDOMISED_SHARE * js_bound(estimate);
        if !self.mark_randomised(tol, unresolved_only, sc) {
            return false;
        }
        self.rqmc_sources(rq, tol, sc);
        for c in 0..2 * self.k {
            sc.randomised[c] |= sc.refine[c];
        }
        true
    }

    /// The totals of the sources' values as they stand (no source integrated).
    fn js_totals(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        sc.refine.clear();
        sc.refine.resize(2 * self.k, false);
        self.js_quadrature(quad, sc)
    }
}
