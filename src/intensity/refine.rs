//! The refinement policy of the default JS estimator: its levels and, per frame, the decision
//! which level comes next and when to stop. Everything the policy decides is in this file
//! (what the levels compute is in `quadrature` and `rqmc`), so that another mechanism can
//! replace it here. The levels, why they keep the bound, and the cases that need them:
//! `docs/js-estimator.md`.

use super::audit::js_bound;
use super::mixture::MixtureScorer;
use super::quadrature::{LIGHT_SHARE, lightest_within};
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
/// with the forms' tolerance (a quarter), the unresolved light sources it keeps (an eighth),
/// the marginal ones not refined (a sixteenth, `KEPT_MARGINAL`) and the sources left out of
/// every level (a sixteenth of the bound's floor, `LIGHT_SHARE`) the estimate stays within
/// the bound.
const RANDOMISED_SHARE: f64 = 0.5;

/// Two successive levels that agree end the refinement only if the forms at the finer one
/// are within this many tolerances of each other.
const CONVERGED_FORMS: f64 = 4.0;

/// Above this JS (nats: nearly disjoint f and g, the integrand on a thin layer between them
/// where both forms can miss alike) the first level is always checked against the next.
const HIGH_JS: f64 = std::f64::consts::LN_2 / 2.0;

/// The share of the accuracy bound left to the features of the lightest targets that leave
/// sources marginal (`rqmc::marginal`), which do not make them refined (`mark_marginal`).
const KEPT_MARGINAL: f64 = 0.0625;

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
    /// over the others where the forms disagree, or over the marginal sources only where the
    /// forms agree but some are left (`rqmc::marginal`: there only two levels' agreement,
    /// with the forms within `CONVERGED_FORMS` tolerances, settles the frame); the randomised
    /// level over the sources still unsettled. A source the
    /// randomised level has integrated keeps that value.
    pub(super) fn js_refined(&self, sc: &mut Scratch) -> f64 {
        let n2 = 2 * self.k;
        let policy = &self.refinement;
        self.prepare_frame(sc);
        // Marginal sources matter only where a finer level and the randomised one can follow
        // (the plain rules, the audit's references, stop at their one level).
        let refinable = policy.rqmc.is_some() && policy.levels.len() > 1;
        if policy.rqmc.is_some() {
            self.thinnest_targets(sc);
        }
        sc.randomised.clear();
        sc.randomised.resize(n2, false);
        let mut js = f64::NAN;
        let mut prev = f64::NAN;
        // Whether the finer level refines only the marginal sources (marked in `sc.refine`).
        let mut only_marginal = false;
        for (i, quad) in policy.levels.iter().enumerate() {
            if !only_marginal {
                // Every source the randomised level has not integrated.
                sc.refine.clear();
                sc.refine.extend(sc.randomised.iter().map(|r| !r));
            }
            let (mut bounded, mut ho) = self.js_quadrature(quad, sc);
            if i == 0
                && let Some(rq) = &policy.rqmc
                && self.randomise(rq, bounded, true, sc)
            {
                (bounded, ho) = self.js_totals(quad, sc);
            }
            js = bounded;
            let tol = TOLERANCE * js_bound(bounded);
            let forms = (bounded - ho).abs();
            let levels = (bounded - prev).abs() <= tol && forms <= CONVERGED_FORMS * tol;
            if i == 0 {
                if bounded <= HIGH_JS && forms <= tol {
                    if !refinable || !self.mark_marginal(js_bound(bounded), sc) {
                        return js;
                    }
                    only_marginal = true;
                }
            } else if levels
                || (!only_marginal && forms <= tol && !self.mark_marginal(js_bound(bounded), sc))
            {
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

    /// Marks in `sc.refine` the marginal sources not randomised and not light (`rqmc::marginal`)
    /// but for those left marginal only by the lightest such targets, while the most those
    /// targets' features can carry (½·w·ln 2 each: the share of E_m[H] where a target changes
    /// π is at most about its weight under m times ln 2) adds up to at most `KEPT_MARGINAL`
    /// of `bound`. Whether it marked any.
    fn mark_marginal(&self, bound: f64, sc: &mut Scratch) -> bool {
        let n2 = 2 * self.k;
        sc.order.clear();
        sc.order.extend((0..n2).filter(|&e| sc.marginal_t[e]));
        let kept = lightest_within(&mut sc.order, &sc.w, 0.5, KEPT_MARGINAL * bound);
        let w_min = sc.order.get(kept).map_or(f64::INFINITY, |&e| sc.w[e]);
        sc.refine.clear();
        sc.refine.resize(n2, false);
        let mut any = false;
        for c in 0..n2 {
            if !sc.randomised[c] && !sc.light[c] && self.marginal(c, w_min, sc) {
                sc.refine[c] = true;
                any = true;
            }
        }
        any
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

#[cfg(test)]
mod tests {
    use super::super::{JsMethod, MixtureScorer, Scratch};
    use super::js_bound;

    /// A source of sd 1 in 3-D beside targets of sd `s_f` (f's second component, weight
    /// `w_f1`) and `s_g` (g's second, weight `w_g1`), all means within a standard deviation
    /// of each other but `far` (g's second moved 10 sd away).
    fn frame(s_f: f64, w_f1: f64, s_g: f64, w_g1: f64, far: bool) -> (MixtureScorer, Scratch) {
        frame_by(JsMethod::default(), s_f, w_f1, s_g, w_g1, far)
    }

    /// [`frame`] under the estimator `js`.
    fn frame_by(
        js: JsMethod,
        s_f: f64,
        w_f1: f64,
        s_g: f64,
        w_g1: f64,
        far: bool,
    ) -> (MixtureScorer, Scratch) {
        let diag = |s: f64| vec![s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, s * s];
        let mix =
            MixtureScorer::new(&[diag(1.0), diag(s_f)], &[diag(1.0), diag(s_g)], 3, js).unwrap();
        let g1 = if far { 10.0 } else { -0.3 };
        let sc = Scratch {
            w: vec![1.0 - w_f1, w_f1, 1.0 - w_g1, w_g1],
            m: vec![0.0, 0.0, 0.0, 0.2, 0.1, 0.0, 0.1, 0.0, 0.0, g1, 0.2, 0.1],
            randomised: vec![false; 4],
            light: vec![false; 4],
            ..Scratch::default()
        };
        (mix, sc)
    }

    #[test]
    fn sources_are_resolved_marginal_or_unresolved_by_their_thinnest_target() {
        // f's component of sd 0.5 leaves the broad sources marginal (0.4 ≤ 0.5 < 0.7), g's of
        // sd 0.3 unresolved, one of sd 0.8 neither; a target out of reach or too light
        // does not count.
        // Per case: (unresolved, marginal) for f's broad source and for f's second.
        let cases = [
            ((0.5, 0.3, 0.8, 0.3, false), [(false, true), (false, false)]),
            // g's component of sd 0.3 is 0.6 of f's second's sd: marginal there.
            ((0.5, 0.3, 0.3, 0.3, false), [(true, false), (false, true)]),
            ((0.5, 0.3, 0.3, 0.3, true), [(false, true), (false, false)]),
            (
                (0.8, 0.3, 0.9, 0.3, false),
                [(false, false), (false, false)],
            ),
            (
                (0.5, 1e-5, 0.9, 0.3, false),
                [(false, false), (false, false)],
            ),
        ];
        for ((s_f, w_f1, s_g, w_g1, far), want) in cases {
            let (mix, mut sc) = frame(s_f, w_f1, s_g, w_g1, far);
            mix.thinnest_targets(&mut sc);
            for (c, (unresolved, marginal)) in want.into_iter().enumerate() {
                let case = format!("source {c}, sd {s_f}/{s_g}, far {far}, w_f1 {w_f1}");
                assert_eq!(mix.unresolved(c, &sc), unresolved, "{case}");
                assert_eq!(mix.marginal(c, 0.0, &sc), marginal, "{case}");
            }
        }
    }

    #[test]
    fn a_target_thin_across_the_axes_does_not_leave_a_source_marginal() {
        // f's second component of sd 0.55 along one direction and 1 across it, beside sd-1
        // components: along the first axis it leaves the broad sources marginal; along the
        // diagonal (1, 1, 1)/√3 the rules' axes see it 0.75 wide (1 / sqrt(1 + (1/0.55² − 1)/3))
        // and they are resolved, and the estimate, which then stops at the first level, is
        // within the bound of the 16-node rule.
        let thin = |v: [f64; 3]| {
            let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let u = v.map(|x| x / n);
            let mut c = vec![0.0; 9];
            for a in 0..3 {
                for b in 0..3 {
                    c[a * 3 + b] =
                        f64::from(u8::from(a == b)) + (0.55f64.powi(2) - 1.0) * u[a] * u[b];
                }
            }
            c
        };
        let unit = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        for (dir, marginal) in [([1.0, 0.0, 0.0], true), ([1.0, 1.0, 1.0], false)] {
            let score = |js: JsMethod| {
                let mix = MixtureScorer::new(
                    &[unit.clone(), thin(dir)],
                    &[unit.clone(), unit.clone()],
                    3,
                    js,
                )
                .unwrap();
                let mut sc = Scratch {
                    w: vec![0.7, 0.3, 0.6, 0.4],
                    m: vec![0.0, 0.0, 0.0, 0.4, 0.3, -0.2, 0.3, 0.0, 0.1, -0.5, 0.4, 0.2],
                    randomised: vec![false; 4],
                    light: vec![false; 4],
                    ..Scratch::default()
                };
                mix.thinnest_targets(&mut sc);
                let flags: Vec<bool> = (0..4).map(|c| mix.marginal(c, 0.0, &sc)).collect();
                (mix.js_refined(&mut sc), flags)
            };
            let (js, flags) = score(JsMethod::default());
            assert_eq!(flags, [marginal, false, marginal, marginal], "{dir:?}");
            let (reference, _) = score(JsMethod::Quadrature {
                nodes: 16,
                adaptive: false,
            });
            assert!(
                (js - reference).abs() <= 0.5 * js_bound(reference),
                "{dir:?}: {js} against {reference}"
            );
        }
    }

    #[test]
    fn marginal_sources_are_refined_unless_their_targets_are_light() {
        // The target of sd 0.5 carries weight 0.3: the broad sources and g's second (sd 0.9,
        // to which it is 0.56 sd) are marked. At weight 3e-4 (½·w·ln 2 = 1.0e-4 nats, within
        // 1/16 of the bound's floor 0.002) none is.
        let (mix, mut sc) = frame(0.5, 0.3, 0.9, 0.3, false);
        mix.thinnest_targets(&mut sc);
        assert!(mix.mark_marginal(0.002, &mut sc));
        assert_eq!(sc.refine, [true, false, true, true]);
        let (mix, mut sc) = frame(0.5, 3e-4, 0.9, 0.3, false);
        mix.thinnest_targets(&mut sc);
        assert!(!mix.mark_marginal(0.002, &mut sc));
        assert_eq!(sc.refine, [false; 4]);
    }

    #[test]
    fn marginal_sources_take_the_finer_rule_where_the_forms_agree() {
        // Frames of `frame` whose broad sources and g's second are marginal (f's second of sd
        // 0.5, to which g's second of sd 0.9 or 1.2 is 0.56 or 0.42 sd). Per frame the path
        // the policy takes, as it leaves `sc`: the sources the last tensor level integrated,
        // and whether the randomised level took them all.
        let cases = [
            // The forms agree at the first level; the 6-node rule on the marginal sources
            // only, which agrees with the first level: settled.
            ((0.5, 0.01, 0.9, 0.3), [true, false, true, true], false),
            // The forms disagree: the 6-node rule on every source, the levels agree.
            ((0.5, 0.05, 1.2, 0.3), [true; 4], false),
            // Heavy thin features (the 4-, 6- and 16-node rules give 0.0119, 0.0144 and
            // 0.0192): the levels never agree, every source is randomised.
            ((0.5, 0.3, 0.9, 0.3), [false; 4], true),
        ];
        for ((s_f, w_f1, s_g, w_g1), refined, randomised) in cases {
            let case = format!("sd {s_f}/{s_g}, weights {w_f1}/{w_g1}");
            let (mix, mut sc) = frame(s_f, w_f1, s_g, w_g1, false);
            let js = mix.js_refined(&mut sc);
            assert_eq!(sc.randomised, [randomised; 4], "{case}");
            if !randomised {
                assert_eq!(sc.refine, refined, "{case}");
            }
            let plain = JsMethod::Quadrature {
                nodes: 16,
                adaptive: false,
            };
            let (mix, mut sc) = frame_by(plain, s_f, w_f1, s_g, w_g1, false);
            let reference = mix.js_refined(&mut sc);
            assert!(
                (js - reference).abs() <= 0.5 * js_bound(reference),
                "{case}: {js} against {reference}"
            );
        }
    }

    #[test]
    fn the_lightest_marginal_targets_are_left_out_in_order_of_weight() {
        // Two broad sources 20 sd apart (f's first at 0, g's first at 20), targets of sd 0.5
        // beside them: f's fourth (weight 2e-4) beside f's first, f's second and third (1e-4,
        // 1.5e-4) beside g's first. Their most likely shares, ½·w·ln 2 = 3.5e-5, 5.2e-5,
        // 6.9e-5, exceed 1/16 of the bound (1.25e-4 at 0.002) only with the third (2e-4):
        // the source it leaves marginal is refined, the one that only the two lighter ones
        // leave marginal is not.
        let diag = |s: f64| vec![s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, s * s];
        let narrow = diag(0.5);
        let mix = MixtureScorer::new(
            &[diag(1.0), narrow.clone(), narrow.clone(), narrow],
            &[diag(1.0), diag(1.0), diag(1.0), diag(1.0)],
            3,
            JsMethod::default(),
        )
        .unwrap();
        let far = [50.0, 50.0, 50.0];
        let mut m = vec![0.0, 0.0, 0.0, 20.2, 0.0, 0.0, 19.8, 0.1, 0.0, 0.2, 0.0, 0.0];
        m.extend([20.0, 0.0, 0.0]);
        for _ in 0..3 {
            m.extend(far);
        }
        let mut sc = Scratch {
            w: vec![0.5, 1e-4, 1.5e-4, 2e-4, 1.0, 0.0, 0.0, 0.0],
            m,
            randomised: vec![false; 8],
            light: vec![false, false, false, false, false, true, true, true],
            ..Scratch::default()
        };
        mix.thinnest_targets(&mut sc);
        assert!(mix.mark_marginal(0.002, &mut sc));
        assert_eq!(
            sc.refine,
            [true, false, false, false, false, false, false, false]
        );
    }
}
