//! Special path: narrow components. A component much narrower than another one it lies in
//! puts a thin shell into the broad source's integrand (where w_q N_q meets the rest of the
//! mixtures), which no tensor rule of a practical order resolves. With H̄ the integrand of the
//! mixtures without the narrow components, ∫ N_c H = ∫ N_c H̄ + ∫ N_c (H − H̄) for every other
//! source c: the first is smooth and integrated at c's own nodes, the second vanishes away
//! from the narrow components and is integrated over a ball around each of them (radial
//! Gauss–Legendre × Lebedev's 14 directions), shared between overlapping balls by
//! N_q / Σ_narrow N_n. The split is exact, only the rules approximate it. The narrow
//! components' own integrals use the whole H at their own nodes. 3-sample futures only.

use super::gauss::{gauss_legendre, lebedev14};
use super::mixture::MixtureScorer;
use super::quadrature::SKIP_SOURCE;
use super::rules::Quad;
use super::scorer::Scratch;
use super::{LN_2PI, kernels};

/// A component q is *narrow* when its log-normaliser exceeds that of another component s it
/// lies in (NARROW_COVER) by more than this many nats (q's volume under e^-2.5 = 1/12 of s's).
const NARROW_MARGIN: f64 = 2.5;

/// Squared Mahalanobis distance (under the broad component s) within which a narrow
/// component's mean counts as lying in s (6 standard deviations).
pub(super) const NARROW_COVER: f64 = 36.0;

/// Narrow components whose standard deviations agree within this factor in every direction
/// (`MixtureScorer::compare_covariances`) and whose means lie within MERGE_D2 of each other
/// share one ball (f's and g's versions of one joint component usually do).
pub(super) const MERGE_SD: f64 = 1.5;

/// Squared Mahalanobis distance (under the ball's owner) within which narrow components of
/// alike covariances share a ball.
const MERGE_D2: f64 = 1.0;

/// Radius of the ball around a narrow component, in its standard deviations: at 7 its density
/// is e^-24.5 of its peak, far below the rest of the mixtures for any narrow component.
const BALL_RADIUS: f64 = 7.0;

/// Gauss–Legendre points in the ball's radius: 6 × 14 = 84 nodes, the fewest whose errors
/// matched a rule of 8 × 26 (4 radial points or 6 directions did not).
const BALL_RADIAL: usize = 6;

impl MixtureScorer {
    /// The ball rule in 3-D: Lebedev's 14 directions times Gauss–Legendre
    /// in the radius on [0, BALL_RADIUS] (whitened units of the narrow component), weights
    /// r² dr dΩ, so that Σ_j qw_j φ(u_j) ≈ ∫_{|u| < R} φ(u) du.
    pub(super) fn layout_ball(&self) -> Quad {
        let (x, w) = gauss_legendre(BALL_RADIAL);
        let dirs = lebedev14();
        let n_rule = BALL_RADIAL * dirs.len();
        let nq = kernels::padded(n_rule);
        let mut zs = vec![0.0; nq * 3];
        let mut qw = vec![0.0; nq];
        let half = 0.5 * BALL_RADIUS;
        for (i, (xi, wi)) in x.iter().zip(&w).enumerate() {
            let r = half * (xi + 1.0);
            let wr = wi * half * r * r * 4.0 * std::f64::consts::PI;
            for (a, (p, wa)) in dirs.iter().enumerate() {
                let j = i * dirs.len() + a;
                for t in 0..3 {
                    zs[j * 3 + t] = r * p[t];
                }
                qw[j] = wr * wa;
            }
        }
        let mut q = self.layout_nodes(&zs, &qw);
        q.lqw = qw
            .iter()
            .map(|&v| {
                if v > 0.0 {
                    v.ln() as f32
                } else {
                    f32::NEG_INFINITY
                }
            })
            .collect();
        q
    }

    /// Marks in `narrow` the components q (weight ≥ SKIP_SOURCE) whose log-normaliser exceeds
    /// that of another component s (weight ≥ SKIP_SOURCE, either mixture) by NARROW_MARGIN
    /// while q's mean lies within NARROW_COVER (squared Mahalanobis) of s: the components
    /// whose shell (where w_q N_q meets the rest) s's nodes would under-resolve.
    pub(super) fn find_narrow(&self, sc: &mut Scratch) {
        let n2 = 2 * self.k;
        for q in 0..n2 {
            sc.narrow[q] = sc.w[q] >= SKIP_SOURCE
                && (0..n2).any(|s| {
                    if s == q
                        || sc.w[s] < SKIP_SOURCE
                        || self.lognorm[q] - self.lognorm[s] <= NARROW_MARGIN
                    {
                        return false;
                    }
                    self.mahalanobis2(s, q, &sc.m) < NARROW_COVER
                });
        }
        // Narrow components alike in covariance whose means are close share one ball (the
        // first one's): f's and g's versions of one joint component usually are.
        sc.owner.clear();
        sc.owner.resize(n2, usize::MAX);
        for q in 0..n2 {
            if !sc.narrow[q] {
                continue;
            }
            sc.owner[q] = q;
            for p in 0..q {
                if sc.owner[p] != p || !self.alike[p * n2 + q] {
                    continue;
                }
                if self.mahalanobis2(p, q, &sc.m) < MERGE_D2 {
                    sc.owner[q] = p;
                    break;
                }
            }
        }
    }

    /// The narrow components' correction to the other sources' sums (H and Hershey–Olsen),
    /// the same at every level: computed at the first and kept in `sc.ball_sums`.
    #[inline(always)]
    pub(super) fn narrow_correction(
        &self,
        ball: &Quad,
        narrow: &[bool],
        sc: &mut Scratch,
    ) -> (f64, f64) {
        if let Some(v) = sc.ball_sums {
            return v;
        }
        let mut v = (0.0, 0.0);
        for q in 0..2 * self.k {
            if narrow[q] && sc.owner[q] == q {
                let (h, o) = self.ball_sums(ball, q, narrow, sc);
                v.0 += 0.5 * h;
                v.1 += 0.5 * o;
            }
        }
        sc.ball_sums = Some(v);
        v
    }

    /// The correction that narrow component q brings to the other sources (see
    /// the module doc): Σ_{c not narrow} w_c ∫ N_c (H − H̄) · N_q / Σ_narrow N_n over q's ball,
    /// and the same for the Hershey–Olsen integrand, H̄ being H of the mixtures without the
    /// narrow components. The sum over c of w_c N_c is the reduced mixture itself
    /// (f̄ for f's sources, ḡ for g's).
    #[inline(always)]
    fn ball_sums(&self, ball: &Quad, q: usize, narrow: &[bool], sc: &mut Scratch) -> (f64, f64) {
        self.fill_terms(ball, q, &[], sc);
        sc.acc.resize(8 * ball.nq, 0.0);
        // The components sharing q's ball.
        let mut group = std::mem::take(&mut sc.group);
        group.clear();
        group.extend(sc.owner.iter().map(|&o| o == q));
        // ln det L_q: the ball is in q's whitened coordinates.
        let ljac = (-self.lognorm[q] - 0.5 * self.dy as f64 * LN_2PI) as f32;
        let r = kernels::ball_sums(
            &sc.terms,
            ball.nq,
            self.k,
            narrow,
            &group,
            &ball.lqw,
            ljac,
            &mut sc.acc,
        );
        sc.group = group;
        r
    }
}

#[cfg(test)]
mod tests {
    use crate::intensity::testing::{REFERENCE_MC, js_3d};
    use crate::intensity::{JsMethod, audit};

    #[test]
    fn narrow_component_split_out_of_a_broad_one() {
        // f one narrow component; g the same narrow one (slightly moved) and a broad one, as on
        // models of generated traffic: the broad source's own nodes miss the shell that the
        // narrow components put into H; split out (NARROW_MARGIN), the ball around them does
        // not.
        let diag = |s: f64| vec![s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, s * s];
        let cf = vec![diag(0.06), diag(0.4)];
        let cg = vec![diag(0.065), diag(0.4)];
        let (wf, wg) = ([1.0, 0.0], [0.72, 0.28]);
        let mf = [0.0, 0.0, 0.0, 0.5, 0.5, 0.5];
        let mg = [0.02, 0.01, 0.0, 0.05, 0.0, -0.05];
        let mut js = js_3d(&cf, &cg, &wf, &mf, &wg, &mg);
        let reference = js(REFERENCE_MC);
        let default = js(JsMethod::default());
        let own_nodes = js(JsMethod::Quadrature {
            nodes: 4,
            adaptive: false,
        });
        let bound = audit::js_bound(reference);
        eprintln!("reference {reference:.5}, default {default:.5}, own nodes {own_nodes:.5}");
        assert!(
            (default - reference).abs() < bound,
            "{default} vs {reference}"
        );
        assert!(
            (own_nodes - reference).abs() > bound,
            "{own_nodes} vs {reference}"
        );
    }
}
