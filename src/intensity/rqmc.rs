//! The randomised level of the JS estimator: sources whose integrand the tensor rules cannot
//! resolve, integrated by randomised quasi-Monte Carlo with an error estimate of its own.
//!
//! Whether a tensor rule resolves a source c is known before a node is placed: the integrand
//! H(π(x)) changes where log f − log g does, and each target component e enters it through
//! log N_e, a quadratic whose curvature in c's whitened coordinates is that of Σ_e seen from
//! c. Where some target of the frame (of weight ≥ `FEATURE_WEIGHT`, its mean within
//! `COVER` of c's) has a standard deviation under `RESOLVED` in c's frame, c's integrand has a
//! feature thinner than the spacing of the rules' nodes (Gauss–Hermite with 4 and 6 nodes:
//! 1.1 and 0.8 between the central nodes), and no comparison of such rules can tell whether
//! they missed it. Such a source is *unresolved*.
//!
//! The unresolved sources are integrated together by `SCRAMBLES` independent Owen scrambles of
//! the Sobol sequence, in blocks (`BLOCKS`) until the standard error of the scrambles' mean of
//! their total, times `Z`, is within the tolerance (`rqmc_sources_body`). Each scramble's
//! estimate is unbiased, so the spread of the scrambles estimates the error whatever the
//! integrand's shape, except for a feature that no point hits: each source therefore takes
//! points enough that a feature carrying the whole tolerance is hit with 99 % before the
//! spread may stop it (`points_needed`). Sources so light that ½·w_c·ln 2 (the most a
//! source can be off by: both the rule's value and the true one lie in [0, ½·w_c·ln 2]) fits
//! into a quarter of the tolerance keep their tensor-rule value.

use super::mixture::MixtureScorer;
use super::quadrature::lightest_within;
use super::rules::Quad;
use super::scorer::Scratch;
use crate::intensity::gauss::sobol_normal;

/// Independent scrambles of the randomised level: the standard error of their mean has 7
/// degrees of freedom, so `Z` = 3 standard errors hold with 98 % (Student's t).
pub(super) const SCRAMBLES: usize = 8;

/// Points per scramble added at each step (cumulative 16, 32, 64, 128, 256, 512): the prefixes of
/// a scrambled Sobol sequence of length 2^m, each a (t, m, 3)-net.
const BLOCKS: [usize; 6] = [16, 16, 32, 64, 128, 256];

/// The error estimate of an unresolved source is `Z` standard errors of the scrambles' mean.
const Z: f64 = 3.0;

/// The most probability with which all the scrambles' points miss a feature of a source
/// that carries the whole tolerance (`points_needed`).
const MISS: f64 = 0.01;

/// A target whose smallest standard deviation in a source's whitened frame is under this
/// leaves the source unresolved by the tensor rules.
pub(super) const RESOLVED: f64 = 0.4;

/// A target not unresolved (`RESOLVED`) whose standard deviation along some axis of a
/// source's whitened frame (the axes of the tensor rules) is under this leaves the source
/// *marginal*: from here up the 4-node rule is off by at most 0.055 of the height of a
/// feature along an axis, below it by up to 0.21 (the tables of `docs/js-estimator.md`; a
/// feature across the axes is seen wider along each, and the rule's error is smaller still),
/// and the two forms at the 4-node rule were seen to agree on values off by more than the
/// bound (the OpenACC model's heavy sources), so a marginal source is settled only by the
/// comparison of two levels, else by the randomised level.
pub(super) const MARGINAL: f64 = 0.7;

/// Targets lighter than this do not make a source unresolved: the part of E_m[H] where such
/// a component changes π is at most about its weight times ln 2 (1.4e-5 nats).
const FEATURE_WEIGHT: f64 = 2e-5;

/// Squared Mahalanobis distance (in the source's frame) within which a target's mean makes
/// its feature part of the source's integrand (6 standard deviations; beyond it the source's
/// density is under e^-18 of its peak).
const COVER: f64 = 36.0;

/// The scrambles' seeds: any fixed values (the points are part of the model's layout, the
/// same on every run), none that of another rule.
const SEEDS: [u32; SCRAMBLES] = [
    0x5ca1_0001,
    0x5ca1_0002,
    0x5ca1_0003,
    0x5ca1_0004,
    0x5ca1_0005,
    0x5ca1_0006,
    0x5ca1_0007,
    0x5ca1_0008,
];

/// The randomised level laid out: `blocks[b][r]` the b-th block of points of scramble r.
#[derive(Debug, Clone)]
pub(super) struct Rqmc {
    blocks: Vec<Vec<Quad>>,
}

impl MixtureScorer {
    /// Lays out the randomised level for every (source, target) pair.
    pub(super) fn layout_rqmc(&self) -> Rqmc {
        let dy = self.dy;
        let total: usize = BLOCKS.iter().sum();
        let points: Vec<Vec<f64>> = SEEDS.iter().map(|&s| sobol_normal(total, dy, s)).collect();
        let mut blocks = Vec::new();
        let mut start = 0;
        for &n in &BLOCKS {
            let row = points
                .iter()
                .map(|p| {
                    let nq = super::kernels::padded(n);
                    let mut zs = p[start * dy..(start + n) * dy].to_vec();
                    zs.resize(nq * dy, 0.0);
                    let mut qw = vec![1.0 / n as f64; n];
                    qw.resize(nq, 0.0);
                    self.layout_nodes(&zs, &qw)
                })
                .collect();
            blocks.push(row);
            start += n;
        }
        Rqmc { blocks }
    }

    /// The smallest variance of every target e in every source c's whitened frame (the
    /// smallest eigenvalue of P_c Σ_e P_cᵀ), and the smallest along an axis of that frame
    /// (along axis k, where the tensor rules place their nodes, e's density on lines has the
    /// variance 1 / |P_e L_c e_k|²), 2K×2K each.
    pub(super) fn finest_variances(&self) -> (Vec<f64>, Vec<f64>) {
        let n2 = 2 * self.k;
        let mut v = vec![0.0; n2 * n2];
        let mut on_axes = vec![0.0; n2 * n2];
        for c in 0..n2 {
            let pc = self.matrix(&self.p_inv, c);
            let lc = self.matrix(&self.l_y, c);
            for e in 0..n2 {
                let a = &pc * self.matrix(&self.l_y, e);
                let ev = nalgebra::SymmetricEigen::new(&a * a.transpose()).eigenvalues;
                v[c * n2 + e] = ev.iter().copied().fold(f64::INFINITY, f64::min);
                let b = self.matrix(&self.p_inv, e) * &lc;
                on_axes[c * n2 + e] = b
                    .column_iter()
                    .map(|col| 1.0 / col.norm_squared())
                    .fold(f64::INFINITY, f64::min);
            }
        }
        (v, on_axes)
    }

    /// Per source c, into `sc.thinnest`, the smallest variance in c's whitened frame of the
    /// frame's targets that shape c's integrand (weight ≥ `FEATURE_WEIGHT`, mean within
    /// `COVER`) and are thinner than `RESOLVED` in some direction or than `MARGINAL` along
    /// some axis, ∞ where none is: what `unresolved` and `marginal` compare. Into
    /// `sc.marginal_w[c]` the largest weight of those between `RESOLVED` and `MARGINAL`, and
    /// into `sc.marginal_t[e]` whether target e is one of those for some source.
    pub(super) fn thinnest_targets(&self, sc: &mut Scratch) {
        let n2 = 2 * self.k;
        let (r2, m2) = (RESOLVED * RESOLVED, MARGINAL * MARGINAL);
        sc.thinnest.clear();
        sc.thinnest.resize(n2, f64::INFINITY);
        sc.marginal_w.clear();
        sc.marginal_w.resize(n2, 0.0);
        sc.marginal_t.clear();
        sc.marginal_t.resize(n2, false);
        for c in 0..n2 {
            for e in 0..n2 {
                let v = self.finest[c * n2 + e];
                // Unresolved by its narrowest direction, marginal by its narrowest along an
                // axis of the rules (`MARGINAL`).
                let shapes = v < r2 || self.finest_on_axes[c * n2 + e] < m2;
                if e == c
                    || sc.w[e] < FEATURE_WEIGHT
                    || !shapes
                    || self.mahalanobis2(c, e, &sc.m) >= COVER
                {
                    continue;
                }
                sc.thinnest[c] = sc.thinnest[c].min(v);
                if v >= r2 {
                    sc.marginal_w[c] = sc.marginal_w[c].max(sc.w[e]);
                    sc.marginal_t[e] = true;
                }
            }
        }
    }

    /// Whether source c's integrand has, this frame, a feature the tensor rules cannot resolve
    /// (see the module doc; `sc.thinnest` filled).
    pub(super) fn unresolved(&self, c: usize, sc: &Scratch) -> bool {
        sc.thinnest[c] < RESOLVED * RESOLVED
    }

    /// Whether source c is resolved but only just, by a target of weight at least `w_min`
    /// (between `RESOLVED` and `MARGINAL`): the tensor rules converge on it, but the two
    /// forms at one rule can agree on a value off by more than the bound (`refine`).
    pub(super) fn marginal(&self, c: usize, w_min: f64, sc: &Scratch) -> bool {
        let w = sc.marginal_w[c];
        sc.thinnest[c] >= RESOLVED * RESOLVED && w > 0.0 && w >= w_min
    }

    /// Marks in `sc.refine` the sources that the randomised level integrates now: those not
    /// yet randomised (`sc.randomised`), not light (`quadrature::LIGHT_SHARE`), unresolved where
    /// `unresolved_only`, but for the lightest whose most possible errors (½·w·ln 2 each) add
    /// up to at most a quarter of `tol`. Whether it marked any.
    pub(super) fn mark_randomised(
        &self,
        tol: f64,
        unresolved_only: bool,
        sc: &mut Scratch,
    ) -> bool {
        let n2 = 2 * self.k;
        sc.refine.clear();
        sc.refine.resize(n2, false);
        sc.order.clear();
        for c in 0..n2 {
            if !sc.randomised[c] && !sc.light[c] && (!unresolved_only || self.unresolved(c, sc)) {
                sc.order.push(c);
            }
        }
        let kept = lightest_within(&mut sc.order, &sc.w, 0.5, 0.25 * tol);
        for &c in &sc.order[kept..] {
            sc.refine[c] = true;
        }
        kept < sc.order.len()
    }

    /// The shares ½·w_c·E_c[H] and ½·w_c·E_c[log own/m] of the sources marked in `sc.refine`
    /// by the randomised level, into `sc.src`, integrated together until Z standard errors of
    /// their total are within `tol` (nats), or the blocks run out.
    ///
    /// Every source uses the same scrambles, so scramble r's estimates of all the sources add
    /// up to an unbiased estimate of the total, independent of the other scrambles': the
    /// spread of those totals is the error estimate, correlations between the sources
    /// included. Each step adds the next block to the source whose own variance is largest
    /// per point it costs (the greedy order of the most error removed per point), so that a
    /// light or smooth source is not refined for the sake of a share of the tolerance it does
    /// not need.
    #[inline(always)]
    pub(super) fn rqmc_sources_body(&self, rq: &Rqmc, tol: f64, sc: &mut Scratch) {
        let n2 = 2 * self.k;
        sc.rq_state.clear();
        sc.rq_state.resize(n2, SourceRun::default());
        // Taken out of the scratch while the blocks borrow it (no allocation per frame).
        let mut marked = std::mem::take(&mut sc.marked);
        marked.clear();
        marked.extend((0..n2).filter(|&c| sc.refine[c]));
        for &c in &marked {
            let need = points_needed(sc.w[c], tol);
            self.rqmc_block(rq, c, sc);
            while sc.rq_state[c].n < need && sc.rq_state[c].blocks < BLOCKS.len() {
                self.rqmc_block(rq, c, sc);
            }
        }
        loop {
            let mut total = [0.0f64; SCRAMBLES];
            for &c in &marked {
                let st = &sc.rq_state[c];
                for (t, s) in total.iter_mut().zip(&st.sum) {
                    *t += s / st.n as f64;
                }
            }
            if Z * Z * spread2(&total) <= tol * tol {
                break;
            }
            // The source whose variance falls most per point of its next block.
            let next = marked
                .iter()
                .copied()
                .filter(|&c| sc.rq_state[c].blocks < BLOCKS.len())
                .map(|c| {
                    let st = &sc.rq_state[c];
                    let est = st.sum.map(|s| s / st.n as f64);
                    (c, spread2(&est) / BLOCKS[st.blocks] as f64)
                })
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match next {
                Some((c, _)) => self.rqmc_block(rq, c, sc),
                None => break,
            }
        }
        for &c in &marked {
            let st = &sc.rq_state[c];
            let den = (st.n * SCRAMBLES) as f64;
            sc.src[c] = (
                st.sum.iter().sum::<f64>() / den,
                st.sum_ho.iter().sum::<f64>() / den,
            );
        }
        sc.marked = marked;
    }

    /// Adds source c's next block of points to its sums (`sc.rq_state[c]`).
    #[inline(always)]
    fn rqmc_block(&self, rq: &Rqmc, c: usize, sc: &mut Scratch) {
        let b = sc.rq_state[c].blocks;
        let (row, size) = (&rq.blocks[b], BLOCKS[b]);
        sc.terms.resize(2 * self.k * row[0].nq, 0.0);
        for (r, quad) in row.iter().enumerate() {
            let (v, v_ho) = self.source_sums(quad, c, sc);
            let st = &mut sc.rq_state[c];
            st.sum[r] += size as f64 * v;
            st.sum_ho[r] += size as f64 * v_ho;
        }
        let st = &mut sc.rq_state[c];
        st.n += size;
        st.blocks += 1;
    }

    /// `rqmc_sources_body` in the widest build of the node loops the CPU runs.
    pub(super) fn rqmc_sources(&self, rq: &Rqmc, tol: f64, sc: &mut Scratch) {
        rqmc_sources_in(self.simd, self, rq, tol, sc)
    }
}

/// One source's run through the randomised level: per scramble, the sums of its shares over
/// its points so far (each point's value times the block's size, so that sum / n is the
/// scramble's estimate), the points per scramble and the blocks taken.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SourceRun {
    sum: [f64; SCRAMBLES],
    sum_ho: [f64; SCRAMBLES],
    n: usize,
    blocks: usize,
}

/// Points per scramble that a source of weight `w` takes before its spread may stop the
/// level (tolerance `tol`, nats): a feature of its integrand that carries the whole tolerance
/// has mass p ≥ tol / (½·w·ln 2) under the source (H ≤ ln 2), and all `SCRAMBLES` × n points
/// miss it with probability (1 − p)^(8n) ≤ e^(−8np) ≤ `MISS`. A feature no point hits leaves
/// the scrambles' spread small and the estimate short of it (seen: 16 and 32 points per
/// scramble, 3 standard errors of 0.0009 nats, 0.0023 off).
fn points_needed(w: f64, tol: f64) -> usize {
    let p = tol / (0.5 * w * std::f64::consts::LN_2);
    (MISS.ln().abs() / (SCRAMBLES as f64 * p)).ceil() as usize
}

/// The squared standard error of the mean of the scrambles' estimates `est`.
fn spread2(est: &[f64; SCRAMBLES]) -> f64 {
    let mean = est.iter().sum::<f64>() / SCRAMBLES as f64;
    est.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / ((SCRAMBLES - 1) * SCRAMBLES) as f64
}

crate::simd::simd_builds! {
    fn rqmc_sources_in(m: &MixtureScorer, rq: &Rqmc, tol: f64, sc: &mut Scratch) -> () = MixtureScorer::rqmc_sources_body;
}

#[cfg(test)]
mod tests {
    use super::{BLOCKS, MISS, SCRAMBLES, points_needed};
    use crate::intensity::{JsMethod, MixtureScorer, Scratch};

    #[test]
    fn randomised_sources_take_the_points_they_need_before_the_spread_stops_them() {
        // A smooth integrand (f and g unit Gaussians 0.3 apart, f with a light second
        // component): the scrambles' spread alone would stop at the first block. The heavy
        // sources take the 200 points per scramble a feature worth the tolerance needs (the
        // blocks to 256), the light one its first block.
        let id = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let mix = MixtureScorer::new(
            &[id.clone(), id.clone()],
            &[id.clone(), id],
            3,
            JsMethod::default(),
        )
        .unwrap();
        let mut sc = Scratch {
            w: vec![0.99, 0.01, 1.0, 0.0],
            m: vec![0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.3, 0.0, 0.0, 0.3, 0.0, 0.0],
            ..Scratch::default()
        };
        mix.prepare_frame(&mut sc);
        sc.refine = vec![true, true, true, false];
        let rq = mix.layout_rqmc();
        let tol = 0.001;
        mix.rqmc_sources(&rq, tol, &mut sc);
        for c in 0..3 {
            let (n, need) = (sc.rq_state[c].n, points_needed(sc.w[c], tol));
            assert!(
                n >= need,
                "source {c}: {n} points per scramble, needs {need}"
            );
        }
        assert_eq!(sc.rq_state[0].n, 256);
        assert_eq!(sc.rq_state[2].n, 256);
        assert_eq!(sc.rq_state[1].n, BLOCKS[0]);
    }

    #[test]
    fn points_needed_hit_a_feature_worth_the_tolerance() {
        let ln2 = std::f64::consts::LN_2;
        for (w, tol) in [(1.0, 0.001), (1.0, 0.0015), (0.25, 0.001), (0.003, 0.001)] {
            let n = points_needed(w, tol);
            // The lightest feature that carries tol, and the chance that every point misses it.
            let p = tol / (0.5 * w * ln2);
            let miss = |n: usize| (1.0 - p.min(1.0)).powi((SCRAMBLES * n) as i32);
            assert!(
                miss(n) <= MISS,
                "w {w}, tol {tol}: {n} points miss with {}",
                miss(n)
            );
            assert!(
                n == 1 || miss(n - 1) > 0.9 * MISS,
                "w {w}, tol {tol}: {n} is more than needed"
            );
        }
        // A heavy source at the bound's floor: 200 points per scramble, within the blocks.
        assert_eq!(points_needed(1.0, 0.001), 200);
        assert!(points_needed(1.0, 0.001) <= BLOCKS.iter().sum::<usize>());
    }
}
