//! One level of the JS quadrature: the bounded form JS = ln 2 − E_m[H(π)], π = f / (f + g),
//! H the binary entropy (nats), E_m = ½ E_f + ½ E_g, integrated by one rule at the nodes of
//! every source component of [f; g], and the Hershey–Olsen form ½E_f[log f/m] + ½E_g[log g/m]
//! at the same nodes (the refinement's check, `refine`). The bounded integrand is smooth and
//! lies in [0, ln 2], so a few nodes suffice and a narrow component cannot drive the estimate
//! out of [0, ln 2] (as it can the Hershey–Olsen form, unbounded below). The node loops run
//! in single precision with f64 offsets and sums (`kernels`).

use super::kernels;
use super::mixture::MixtureScorer;
use super::rules::Quad;
use super::scorer::Scratch;

/// Sources (components of f or g) lighter than this are never integrated (`light_sources`),
/// so that the node loops see only sources whose own term is above −11 (`kernels`).
pub(super) const SKIP_SOURCE: f64 = 2e-5;

/// The share of the accuracy bound's floor (`audit::js_bound(0)`, 0.002 nats) that the light
/// sources may take in the adaptive estimator: the lightest sources of a frame are not
/// integrated while their most possible errors, w·(ln 2)/4 each (E_c[H] ∈ [0, ln 2] taken as
/// ln 2 / 2), add up to at most this share (1.25e-4 nats: a total weight of 7.2e-4), so the
/// error they make is within it by construction.
pub(super) const LIGHT_SHARE: f64 = 0.0625;

/// A target e is left out of a source c's node sums where w_e·N_e is below e^-PRUNE of
/// w_c·N_c at every node of c, by a bound from the distance of the means and the nodes'
/// radius: then π = f / (f + g) moves by less than e^-30 at every node, and H by less than
/// 30·e^-30 (f32 sums cannot tell such a term from 0). One target of each mixture is always
/// kept, so that neither density is left empty.
const PRUNE: f64 = 30.0;

/// Sorts the sources in `order` by weight (lightest first, ties in their order) and returns
/// how many of the lightest fit in `budget` (nats): the most possible error of a source left
/// to a cruder value is taken as `share`·w·ln 2, and the count ends at the first source whose
/// running total exceeds the budget. The one rule of the light sources (`light_sources`), the
/// randomised level's kept sources (`rqmc::mark_randomised`) and the marginal targets left
/// out (`refine::mark_marginal`).
pub(super) fn lightest_within(order: &mut [usize], w: &[f64], share: f64, budget: f64) -> usize {
    order.sort_by(|&a, &b| w[a].total_cmp(&w[b]));
    let mut spent = 0.0;
    for (i, &c) in order.iter().enumerate() {
        spent += share * w[c] * std::f64::consts::LN_2;
        if spent > budget {
            return i;
        }
    }
    order.len()
}

impl MixtureScorer {
    /// Resets the per-frame state of the levels: the targets' log weight + log normaliser and
    /// the sources' sums.
    pub(super) fn prepare_frame(&self, sc: &mut Scratch) {
        let n2 = 2 * self.k;
        // log w_e + log-normaliser of every target, once per frame (not once per source).
        sc.head.clear();
        sc.head
            .extend((0..n2).map(|e| sc.w[e].ln() + self.lognorm[e]));
        sc.refine.clear();
        sc.src.clear();
        sc.src.resize(n2, (0.0, 0.0));
        self.light_sources(sc);
    }

    /// Marks in `sc.light` the sources left out of every level: the lightest, in order of
    /// weight, while the sum of their most possible errors w·(ln 2)/4 is within the policy's
    /// budget (`refine`), and always those under `SKIP_SOURCE` (12 of them add up to 4e-5
    /// nats, within the adaptive budget).
    fn light_sources(&self, sc: &mut Scratch) {
        let n2 = 2 * self.k;
        sc.light.clear();
        sc.light.resize(n2, false);
        sc.order.clear();
        sc.order.extend(0..n2);
        let fit = lightest_within(&mut sc.order, &sc.w, 0.25, self.refinement.light_budget);
        // Sorted by weight, the sources under SKIP_SOURCE come first.
        let skipped = sc.w[..n2].iter().filter(|&&w| w < SKIP_SOURCE).count();
        for &c in &sc.order[..fit.max(skipped)] {
            sc.light[c] = true;
        }
    }

    /// The body of `js_quadrature` (compiled once per build, `simd`): the sum over sources,
    /// each from its integral at this level, or its value of the level before where the level
    /// does not refine it (`sc.refine`), or the light-source value (`light_sources`).
    #[inline(always)]
    pub(super) fn js_quadrature_body(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        let n2 = 2 * self.k;
        sc.terms.resize(n2 * quad.nq, 0.0);
        let mut total = 0.0;
        let mut total_ho = 0.0;
        for c in 0..n2 {
            let wc = sc.w[c];
            let (v, v_ho) = if !sc.refine.is_empty() && !sc.refine[c] {
                // Not refined at this level: its value from the level before.
                sc.src[c]
            } else {
                let s = if sc.light[c] {
                    // E_c[H] as ln 2 / 2, and E_c[log own/m] as the rest of ln 2, so that
                    // the refinement check is not disturbed.
                    let v = 0.5 * wc * 0.5 * std::f64::consts::LN_2;
                    (v, v)
                } else {
                    self.source_sums(quad, c, sc)
                };
                sc.src[c] = s;
                s
            };
            total += v;
            total_ho += v_ho;
        }
        (
            (std::f64::consts::LN_2 - total).clamp(0.0, std::f64::consts::LN_2),
            total_ho,
        )
    }

    /// Source c's weighted shares ½·w_c·E_c[H] and ½·w_c·E_c[log own/m] at the nodes of
    /// `quad` (`sc.terms` holds 2K × its nodes).
    #[inline(always)]
    pub(super) fn source_sums(&self, quad: &Quad, c: usize, sc: &mut Scratch) -> (f64, f64) {
        let (k, nq, n2) = (self.k, quad.nq, 2 * self.k);
        let wc = sc.w[c];
        self.fill_terms(quad, c, sc);
        // log f and log g at every node, column-wise so that the loops vectorise.
        sc.lf.resize(nq, 0.0);
        sc.lg.resize(nq, 0.0);
        sc.acc.resize(nq, 0.0);
        sc.acc2.resize(nq, 0.0);
        let kept = &sc.kept;
        let rows = |r: std::ops::Range<usize>| r.filter(|&e| kept[e]);
        kernels::lse_of(&sc.terms, nq, rows(0..k), &mut sc.lf, &mut sc.acc);
        kernels::lse_of(&sc.terms, nq, rows(k..n2), &mut sc.lg, &mut sc.acc);
        let (mut acc, mut acc_ho) = kernels::node_sums(
            &sc.lf[..nq],
            &sc.lg[..nq],
            &quad.qw,
            c < k,
            &mut sc.acc,
            &mut sc.acc2,
        );
        if !(acc.is_finite() && acc_ho.is_finite()) {
            // Both densities underflowed at some node: the scalar path, which flags it.
            (acc, acc_ho) = scalar_node_sums(&sc.lf[..nq], &sc.lg[..nq], &quad.qw, c < k);
        }
        (0.5 * wc * acc, 0.5 * wc * acc_ho)
    }

    /// terms[e][j] = log w_e + log N_e(y_cj) at the nodes y_cj = m_c + L_c z_j of source c
    /// under `quad`, for every target e kept (`sc.kept`, PRUNE).
    #[inline(always)]
    fn fill_terms(&self, quad: &Quad, c: usize, sc: &mut Scratch) {
        let (dy, nq, n2, k) = (self.dy, quad.nq, 2 * self.k, self.k);
        sc.kept.clear();
        sc.kept.resize(n2, false);
        sc.offsets.clear();
        sc.offsets.resize(n2, ([0.0; 4], 0.0));
        // Whitened offsets of c's mean from every target's, and which targets reach c's nodes.
        let floor = sc.head[c] - 0.5 * quad.radius * quad.radius - PRUNE;
        let mut best = [(f64::NEG_INFINITY, usize::MAX); 2];
        for e in 0..n2 {
            if sc.w[e] <= 0.0 {
                continue;
            }
            let p = &self.p_inv[e * dy * dy..(e + 1) * dy * dy];
            let mut s2 = 0.0;
            for t in 0..dy {
                let mut s = 0.0;
                for q in 0..dy {
                    s += p[t * dy + q] * (sc.m[c * dy + q] - sc.m[e * dy + q]);
                }
                sc.offsets[e].0[t] = s as f32;
                s2 += s * s;
            }
            sc.offsets[e].1 = s2;
            // Largest log w_e N_e at a node of c: the node nearest e's mean lies at least
            // |b| − radius·σ_max(P_e L_c) from it in e's whitened frame.
            let reach = (s2.sqrt() - quad.radius * self.stretch[c * n2 + e]).max(0.0);
            let top = sc.head[e] - 0.5 * reach * reach;
            sc.kept[e] = e == c || top >= floor;
            let side = usize::from(e >= k);
            if top > best[side].0 {
                best[side] = (top, e);
            }
        }
        for (_, e) in best {
            if e != usize::MAX {
                sc.kept[e] = true;
            }
        }
        for e in 0..n2 {
            let row = &mut sc.terms[e * nq..(e + 1) * nq];
            if !sc.kept[e] {
                continue;
            }
            let (b, bb) = sc.offsets[e];
            let base = (c * n2 + e) * dy * nq;
            let cz2 = &quad.cz2[(c * n2 + e) * nq..(c * n2 + e + 1) * nq];
            let off = (sc.head[e] - 0.5 * bb) as f32;
            if dy == 3 {
                // The study's future (3 samples): one fused pass.
                let cz = &quad.cz[base..base + 3 * nq];
                let (z0, rest) = cz.split_at(nq);
                let (z1, z2) = rest.split_at(nq);
                for ((((t, q2), a0), a1), a2) in row.iter_mut().zip(cz2).zip(z0).zip(z1).zip(z2) {
                    *t = off - 0.5 * q2 - b[0] * a0 - b[1] * a1 - b[2] * a2;
                }
            } else {
                for (j, t) in row.iter_mut().enumerate() {
                    *t = off - 0.5 * cz2[j];
                }
                for (tdim, &bt) in b.iter().enumerate().take(dy) {
                    let cz = &quad.cz[base + tdim * nq..base + (tdim + 1) * nq];
                    for (t, z) in row.iter_mut().zip(cz) {
                        *t -= bt * z;
                    }
                }
            }
        }
    }
}

/// The node sums of `kernels::node_sums` in f64, node by node, for a source at whose nodes a
/// density underflowed: such a node gives H = 0 and an infinite softplus, which flags the
/// source to the refinement check.
fn scalar_node_sums(lf: &[f32], lg: &[f32], qw: &[f32], own_is_f: bool) -> (f64, f64) {
    let (mut acc, mut acc_ho) = (0.0, 0.0);
    for j in 0..lf.len() {
        let d = lf[j] as f64 - lg[j] as f64;
        let (h, sp_pos, sp_neg) = entropy_and_softplus(d);
        let w = qw[j] as f64;
        acc += w * h;
        // log(own / m) = ln 2 − softplus(other − own)
        let sp = if own_is_f { sp_neg } else { sp_pos };
        acc_ho += w * (std::f64::consts::LN_2 - sp);
    }
    (acc, acc_ho)
}

/// For d = log f − log g at a node: the binary entropy H(σ(d)) (nats), softplus(d) and
/// softplus(−d), sharing one exp and one log1p. d = ±∞ gives H = 0; NaN (both −∞) gives 0 and
/// infinite softplus, which flags the node to the refinement check.
#[inline(always)]
fn entropy_and_softplus(d: f64) -> (f64, f64, f64) {
    if d.is_nan() {
        return (0.0, f64::INFINITY, f64::INFINITY);
    }
    let a = d.abs();
    let e = (-a).exp();
    let sp_small = e.ln_1p(); // softplus(−|d|)
    let q = e / (1.0 + e); // σ(−|d|)
    let h = q * (a + sp_small) + (1.0 - q) * sp_small;
    let (sp_pos, sp_neg) = if d >= 0.0 {
        (d + sp_small, sp_small)
    } else {
        (sp_small, a + sp_small)
    };
    if a == f64::INFINITY {
        return (0.0, sp_pos, sp_neg);
    }
    (h, sp_pos, sp_neg)
}

#[cfg(test)]
mod tests {
    use super::entropy_and_softplus;
    use crate::intensity::mc::binary_entropy_logit;

    #[test]
    fn entropy_and_softplus_limits() {
        let (h, sp, sn) = entropy_and_softplus(0.0);
        assert!((h - std::f64::consts::LN_2).abs() < 1e-15);
        assert!((sp - std::f64::consts::LN_2).abs() < 1e-15 && (sn - sp).abs() < 1e-15);
        for d in [-3.0f64, -0.5, 0.7, 5.0] {
            let p = 1.0 / (1.0 + (-d).exp());
            let h_ref = -(p * p.ln() + (1.0 - p) * (1.0 - p).ln().max(-1e300));
            let (h, sp, sn) = entropy_and_softplus(d);
            if p < 1.0 {
                assert!(
                    (h - h_ref).abs() < 1e-9 * h_ref.max(1e-300) + 1e-300,
                    "{d}: {h} vs {h_ref}"
                );
            }
            assert!((sp - (1.0 + d.exp()).ln()).abs() < 1e-9 * sp.max(1.0));
            assert!((sn - (1.0 + (-d).exp()).ln()).abs() < 1e-9 * sn.max(1.0));
            assert!((h - binary_entropy_logit(d)).abs() < 1e-9);
        }
        for d in [-40.0, 50.0] {
            assert!(
                (entropy_and_softplus(d).0 - binary_entropy_logit(d)).abs()
                    < 1e-9 * binary_entropy_logit(d)
            );
        }
        assert_eq!(entropy_and_softplus(f64::INFINITY).0, 0.0);
        assert_eq!(entropy_and_softplus(f64::NEG_INFINITY).0, 0.0);
    }
}
