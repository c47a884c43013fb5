//! Monte Carlo estimators of the JS divergence: the study's (Hershey & Olsen, draws from f
//! and from g) and the bounded form's reference estimator (draws from m).

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

use super::mixture::MixtureScorer;
use super::scorer::Scratch;
impl MixtureScorer {
    /// JS by plain Monte Carlo, as in the study.
    pub(super) fn js_mc(&self, sc: &mut Scratch, n: usize, seed: u64) -> f64 {
        let k = self.k;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut total = 0.0;
        for side in 0..2 {
            let comps = if side == 0 { 0..k } else { k..2 * k };
            let mut acc = 0.0;
            for _ in 0..n {
                self.draw(sc, &mut rng, comps.clone());
                let lf = self.mixture_logpdf(sc, 0..k);
                let lg = self.mixture_logpdf(sc, k..2 * k);
                let lm = logaddexp(lf, lg) - std::f64::consts::LN_2;
                acc += if side == 0 { lf - lm } else { lg - lm };
            }
            total += 0.5 * acc / n as f64;
        }
        total.clamp(0.0, std::f64::consts::LN_2)
    }

    /// JS = ln 2 − E_m[H(π)] by Monte Carlo from m.
    pub(super) fn js_mc_entropy(&self, sc: &mut Scratch, n: usize, seed: u64) -> f64 {
        let k = self.k;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut acc = 0.0;
        for _ in 0..n {
            // m: f or g with probability ½, then a component by weight.
            let side = if rng.random::<bool>() { 0 } else { k };
            self.draw(sc, &mut rng, side..side + k);
            let lf = self.mixture_logpdf(sc, 0..k);
            let lg = self.mixture_logpdf(sc, k..2 * k);
            acc += binary_entropy_logit(lf - lg);
        }
        (std::f64::consts::LN_2 - acc / n as f64).clamp(0.0, std::f64::consts::LN_2)
    }

    /// Draws one sample into `sc.samples` from the mixture of components `comps` (their
    /// weights in `sc.w` sum to 1): a component by weight, then y = m + L z.
    fn draw(&self, sc: &mut Scratch, rng: &mut Xoshiro256PlusPlus, comps: std::ops::Range<usize>) {
        let dy = self.dy;
        let mut u: f64 = rng.random();
        let mut c = comps.end - 1;
        for cc in comps {
            if u < sc.w[cc] {
                c = cc;
                break;
            }
            u -= sc.w[cc];
        }
        sc.zbuf.clear();
        sc.zbuf
            .extend((0..dy).map(|_| rng.sample::<f64, _>(StandardNormal)));
        let l = &self.l_y[c * dy * dy..(c + 1) * dy * dy];
        sc.samples.clear();
        for t in 0..dy {
            let mut v = sc.m[c * dy + t];
            for q in 0..=t {
                v += l[t * dy + q] * sc.zbuf[q];
            }
            sc.samples.push(v);
        }
    }

    /// log of the mixture density of components `comps` at `sc.samples` (streaming
    /// log-sum-exp, any K).
    fn mixture_logpdf(&self, sc: &Scratch, comps: std::ops::Range<usize>) -> f64 {
        let dy = self.dy;
        let y = &sc.samples;
        let (mut m, mut sum) = (f64::NEG_INFINITY, 0.0);
        for e in comps {
            let p = &self.p_inv[e * dy * dy..(e + 1) * dy * dy];
            let mut q = 0.0;
            for t in 0..dy {
                let mut s = 0.0;
                for r in 0..dy {
                    s += p[t * dy + r] * (y[r] - sc.m[e * dy + r]);
                }
                q += s * s;
            }
            let t = sc.w[e].ln() + self.lognorm[e] - 0.5 * q;
            if t == f64::NEG_INFINITY {
                continue;
            }
            if t > m {
                sum = sum * (m - t).exp() + 1.0;
                m = t;
            } else {
                sum += (t - m).exp();
            }
        }
        if m == f64::NEG_INFINITY {
            m
        } else {
            m + sum.ln()
        }
    }
}

#[inline]
fn logaddexp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// Binary entropy H(p) in nats of p = σ(d) = 1 / (1 + e^−d), stable for any d (±∞ give 0).
#[inline]
pub(super) fn binary_entropy_logit(d: f64) -> f64 {
    if d.is_nan() {
        return 0.0;
    }
    let a = d.abs();
    if a > 745.0 {
        return 0.0;
    }
    // With q = σ(−|d|) ≤ ½: H = q·softplus(|d|) + (1 − q)·softplus(−|d|).
    let e = (-a).exp();
    let q = e / (1.0 + e);
    let sp_neg = e.ln_1p(); // softplus(−|d|) = ln(1 + e^−|d|)
    q * (a + sp_neg) + (1.0 - q) * sp_neg
}
