//! The quadrature's node loops, in single precision so that a 256-bit vector holds eight
//! nodes and a 512-bit one sixteen (the f64 build held four and ran at two thirds of the
//! speed). They are compiled three times, for the baseline target, AVX2 and AVX-512
//! (`intensity::Simd`).
//!
//! Why single precision is enough: the values handled here are log densities at the nodes of
//! one source component, where the source's own term is log w_c + log N_c ≥ −11 − 0.5·|z|²
//! (w_c ≥ 2e-5), so the terms that matter are below ~40 in magnitude and carry an absolute
//! rounding error below 1e-5. The JS integrand H(σ(d)), d = log f − log g, has slope at most
//! 0.224 in d, so each node's error is below 3e-6 nats, and the weighted node sums are
//! accumulated in f64: the quadrature's rounding error stays below 1e-5 nats, 0.5 % of the
//! accuracy bound (0.002 nats). The offsets and regression terms of each (source, target)
//! pair are computed in f64 before they are rounded once.
//!
//! Hand-written because `libm`/`std` exp and ln are calls that stop a loop from vectorising
//! and no vetted crate offers branch-free f32 versions usable inside
//! `#[target_feature]` code; each function states its accuracy and is tested against `std`.

/// exp(x) for x ≤ 0 in f32, relative error below 3e-7 (4 ulp): round-to-nearest by the
/// 1.5·2²³ trick, the degree-6 Taylor polynomial on |r| ≤ ln2/2 (truncation
/// (ln2/2)⁷/7! = 1.2e-7) and the exponent assembled from bits. Inputs below −87 give ~1.6e-38
/// (the smallest normal range) instead of a denormal or 0, which no sum here can tell apart
/// from 0. Branch-free and without float-to-int conversion, so loops over it vectorise.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    exp_in(x.clamp(-87.0, 0.0))
}

#[inline(always)]
fn exp_in(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that k·LN2_HI is exact for |k| < 2⁹ (Cody–Waite).
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const SHIFT: f32 = 12_582_912.0; // 1.5 · 2^23
    let t = x * LOG2E + SHIFT;
    let kf = t - SHIFT;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let mut p = 1.0 / 720.0;
    for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = p * r + c;
    }
    // k = round(x·log2 e) sits in the low bits of t.
    let k = t.to_bits().wrapping_sub(SHIFT.to_bits());
    p * f32::from_bits(k.wrapping_add(127) << 23)
}

/// ln(x) for finite x > 0 in f32 (used on sums of exponentials in [1, 2K] and on 1 + e,
/// e in (0, 1]), absolute error below 2e-7 there: the exponent from the bits, the mantissa
/// folded into [√½, √2), and ln m = 2 atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.172, by its odd
/// series to s⁹ (next term 2·s¹¹/11 < 7e-10).
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    // The biased exponent as a float by the 2^23 trick (no int-to-float conversion).
    let mut e = f32::from_bits(0x4b00_0000 | (bits >> 23)) - 8_388_735.0; // 2^23 + 127
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    e += if big { 1.0 } else { 0.0 };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut p = 1.0 / 9.0;
    for c in [1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0] {
        p = p * s2 + c;
    }
    e * std::f32::consts::LN_2 + 2.0 * s * p
}

/// ln(1 + e) for e in [0, 1], absolute error below 2e-7: the series for e < 1e-2, else
/// [`ln`]; branch-free.
#[inline(always)]
pub fn ln1p(e: f32) -> f32 {
    let series = e * (1.0 - e * (0.5 - e * (1.0 / 3.0 - e * 0.25)));
    let direct = ln(1.0 + e);
    if e < 1e-2 { series } else { direct }
}

/// out[j] = log Σ_{e in rows} exp(terms[e][j]) for every node j (−∞ when all are −∞),
/// `terms` holding rows of `nq` nodes, `rows` any order-stable list of row indices.
#[inline(always)]
pub fn lse_of(
    terms: &[f32],
    nq: usize,
    rows: impl Iterator<Item = usize> + Clone,
    out: &mut [f32],
    sum: &mut [f32],
) {
    let out = &mut out[..nq];
    let sum = &mut sum[..nq];
    out.fill(f32::NEG_INFINITY);
    for e in rows.clone() {
        let row = &terms[e * nq..(e + 1) * nq];
        for (o, t) in out.iter_mut().zip(row) {
            *o = o.max(*t);
        }
    }
    sum.fill(0.0);
    for e in rows {
        let row = &terms[e * nq..(e + 1) * nq];
        for ((s, t), m) in sum.iter_mut().zip(row).zip(out.iter()) {
            *s += exp(t - m);
        }
    }
    for (o, s) in out.iter_mut().zip(sum.iter()) {
        // s >= 1 (the largest term is exp(0)) unless every term is −∞ (then s is NaN and o
        // stays −∞).
        let l = ln(s.max(1.0));
        *o = if *o == f32::NEG_INFINITY { *o } else { *o + l };
    }
}

/// Lanes of the node sums: eight f32 nodes per step, their sums kept in f64.
const L: usize = 8;

/// Σ_j qw_j H(σ(d_j)) and Σ_j qw_j log(own/m) at the nodes of one source, d = log f − log g,
/// with `own_is_f` telling which mixture the source belongs to (log(own/m) = ln 2 −
/// softplus(other − own)); `h` and `o` are scratch of the node count. NaN or ±∞ in the inputs
/// give a non-finite sum (the caller then takes the scalar path). The node count is a multiple
/// of 8 (rules are padded with zero-weight nodes).
///
/// Two passes: the per-node values in one flat loop, which the loop vectoriser turns into
/// 8-lane code (written as 8-lane blocks of fixed arrays, the same code stayed scalar: the
/// selects in `ln` and `ln1p` stopped the block vectoriser), then the sums in f64.
#[inline(always)]
pub fn node_sums(
    lf: &[f32],
    lg: &[f32],
    qw: &[f32],
    own_is_f: bool,
    h: &mut [f32],
    o: &mut [f32],
) -> (f64, f64) {
    let n = lf.len();
    debug_assert_eq!(n % L, 0);
    let sign = if own_is_f { -1.0f32 } else { 1.0 };
    let (lg, qw, h, o) = (&lg[..n], &qw[..n], &mut h[..n], &mut o[..n]);
    for j in 0..n {
        let d = lf[j] - lg[j];
        let (ent, sp_small) = entropy_softplus(d);
        h[j] = qw[j] * ent;
        // softplus(sign·d) = max(sign·d, 0) + softplus(−|d|)
        o[j] = qw[j] * (std::f32::consts::LN_2 - ((sign * d).max(0.0) + sp_small));
    }
    lane_sums(h, o)
}

/// The binary entropy H(σ(d)) (nats) and softplus(−|d|), in single precision.
#[inline(always)]
fn entropy_softplus(d: f32) -> (f32, f32) {
    let ad = d.abs();
    let e = exp(-ad);
    let sp_small = ln1p(e); // softplus(−|d|)
    let q = e / (1.0 + e); // σ(−|d|)
    (q * (ad + sp_small) + (1.0 - q) * sp_small, sp_small)
}

/// Σ a and Σ b (equal lengths, a multiple of L) in f64, in a fixed order of L partial sums:
/// the same bits whatever build of the loops runs.
#[inline(always)]
fn lane_sums(a: &[f32], b: &[f32]) -> (f64, f64) {
    let (mut sa, mut sb) = ([0.0f64; L], [0.0f64; L]);
    for (xs, ys) in a.chunks_exact(L).zip(b.chunks_exact(L)) {
        for i in 0..L {
            sa[i] += xs[i] as f64;
            sb[i] += ys[i] as f64;
        }
    }
    let fold = |a: [f64; L]| ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
    (fold(sa), fold(sb))
}

/// Rounds a node count up to a whole number of lanes.
pub fn padded(nq: usize) -> usize {
    nq.div_ceil(L) * L
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate() {
        let mut worst = 0.0f64;
        for i in 0..400_000 {
            let x = -(i as f32) * 87.0 / 400_000.0;
            let (a, b) = (exp(x) as f64, (x as f64).exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 3e-7, "{worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(f32::NEG_INFINITY) < 1e-37 && exp(f32::NEG_INFINITY) > 0.0);
    }

    #[test]
    fn ln_is_accurate() {
        let mut worst = 0.0f64;
        for i in 0..400_000 {
            let x = 1.0 + 23.0 * i as f32 / 400_000.0;
            worst = worst.max((ln(x) as f64 - (x as f64).ln()).abs());
        }
        assert!(worst < 2e-7, "{worst}");
        for x in [1e-30f32, 1e-5, 0.3, 0.707, 1.415, 1e7, 1e30] {
            let r = (x as f64).ln();
            assert!((ln(x) as f64 - r).abs() < 1e-6 * r.abs().max(1.0), "{x}");
        }
        let mut worst = 0.0f64;
        for i in 0..=100_000 {
            let e = if i < 50_000 {
                1e-12 * 1e10f32.powf(i as f32 / 50_000.0)
            } else {
                (i - 50_000) as f32 / 50_000.0
            };
            worst = worst.max((ln1p(e) as f64 - (e as f64).ln_1p()).abs());
        }
        assert!(worst < 2e-7, "{worst}");
    }

    #[test]
    fn node_sums_match_f64() {
        let lf: Vec<f32> = (0..64)
            .map(|i| -3.0 + 0.37 * i as f32 - 0.004 * (i * i) as f32)
            .collect();
        let lg: Vec<f32> = (0..64)
            .map(|i| -1.0 - 0.21 * i as f32 + 0.02 * ((i * 7) % 5) as f32)
            .collect();
        let qw: Vec<f32> = (0..64).map(|i| 1.0 / (64.0 + i as f32)).collect();
        for own_f in [true, false] {
            let (mut h, mut o) = (vec![0.0; 64], vec![0.0; 64]);
            let (a, b) = node_sums(&lf, &lg, &qw, own_f, &mut h, &mut o);
            let (mut ra, mut rb) = (0.0, 0.0);
            for j in 0..64 {
                let d = lf[j] as f64 - lg[j] as f64;
                let p = 1.0 / (1.0 + (-d).exp());
                let h = -(p * p.ln() + (1.0 - p) * (1.0 - p).ln());
                let own = if own_f { d } else { -d }; // log own − log other
                ra += qw[j] as f64 * h;
                rb += qw[j] as f64 * (std::f64::consts::LN_2 - (1.0 + (-own).exp()).ln());
            }
            assert!(
                (a - ra).abs() < 2e-6 && (b - rb).abs() < 2e-6,
                "{a} {ra} {b} {rb}"
            );
        }
    }

    #[test]
    fn lse_of_matches_f64() {
        let nq = 16;
        let terms: Vec<f32> = (0..3 * nq)
            .map(|i| -0.5 * ((i * 37) % 23) as f32 - if i < nq { 200.0 } else { 0.0 })
            .collect();
        let (mut out, mut sum) = (vec![0.0; nq], vec![0.0; nq]);
        lse_of(&terms, nq, 0..3, &mut out, &mut sum);
        for j in 0..nq {
            let r = (0..3)
                .map(|e| (terms[e * nq + j] as f64).exp())
                .sum::<f64>()
                .ln();
            assert!((out[j] as f64 - r).abs() < 2e-6, "{j}: {} vs {r}", out[j]);
        }
    }
}
