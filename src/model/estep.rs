//! The E-step of EM and the M-step's sufficient statistics, over blocks of windows.
//!
//! Layout: the windows in blocks of [`BLOCK`] rows, each block column-major (one contiguous run
//! of `BLOCK` values per dimension, the last block padded with zero rows of weight zero). The
//! log-densities run across rows, every row one vector lane: a hand-written loop rather than
//! a matrix product, because the inverse Cholesky factor is triangular (half of a general
//! product's work) and every row's sum then runs in the same order whichever SIMD build runs
//! (see [`Simd`]); sums over rows keep [`LANES`] partial sums, added in a fixed order. The
//! second moments Σ r x xᵀ are one product (r ∘ X)ᵀ X per block, by `matrixmultiply` (the
//! crate nalgebra uses): its kernel is chosen for the CPU (with FMA or without), so fits on
//! CPUs of different features can differ in the last bits. On one machine, a fit gives the same
//! bits whatever the number of threads: blocks are summed in block order.

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::Gmm;
use crate::simd::Simd;

/// Partial sums kept per sum over rows (and rows per step of the loops).
const LANES: usize = 8;
/// A block whose responsibilities for a component are all below this leaves that component's
/// sums alone: most windows belong to one component, and the sums lose at most 1e-12 per
/// window and dimension, far below EM's tolerance (1e-4 nats).
const R_SKIP: f64 = 1e-12;
/// Rows per step of the log-density loop.
const ROWS: usize = 4 * LANES;
/// Rows per step of the log-density loop that runs two components at once.
const PAIR_ROWS: usize = 2 * LANES;
/// Rows per block (a multiple of `ROWS`): the unit of parallel work and of the summation order.
pub(super) const BLOCK: usize = 256;

/// Windows in column-major blocks (see the module's doc).
pub(super) struct Blocks {
    d: usize,
    n: usize,
    data: Vec<f64>,
    /// The build of the loops that runs over them (the widest the CPU has).
    simd: Simd,
}

impl Blocks {
    /// `x` row-major, `d` columns.
    pub(super) fn new(x: &[f64], d: usize) -> Blocks {
        let n = x.len() / d;
        let nb = n.div_ceil(BLOCK);
        let mut data = vec![0.0; nb * d * BLOCK];
        for (i, row) in x.chunks_exact(d).enumerate() {
            let (b, r) = (i / BLOCK, i % BLOCK);
            let blk = &mut data[b * d * BLOCK..(b + 1) * d * BLOCK];
            for (j, v) in row.iter().enumerate() {
                blk[j * BLOCK + r] = *v;
            }
        }
        Blocks {
            d,
            n,
            data,
            simd: Simd::detect(),
        }
    }

    pub(super) fn rows(&self) -> usize {
        self.n
    }

    pub(super) fn dim(&self) -> usize {
        self.d
    }

    /// The same blocks, run by another build of the loops (tests).
    #[cfg(test)]
    fn with_simd(mut self, simd: Simd) -> Blocks {
        self.simd = simd;
        self
    }
}

/// For every window, the index of the nearest of `centers` under Σ_j metric_j (x_j − c_j)²
/// (the first on ties): the assignment step of k-means, with the same sums as a row-by-row loop.
pub(super) fn nearest(x: &Blocks, centers: &[Vec<f64>], metric: &[f64]) -> Vec<usize> {
    let d = x.d;
    let parts: Vec<Vec<usize>> = x
        .data
        .par_chunks(d * BLOCK)
        .enumerate()
        .map(|(b, blk)| {
            let rows = (x.n - b * BLOCK).min(BLOCK);
            let mut v = nearest_block(x.simd, blk, d, centers, metric);
            v.truncate(rows);
            v
        })
        .collect();
    parts.concat()
}

crate::simd::simd_builds! {
    fn nearest_block(blk: &[f64], d: usize, centers: &[Vec<f64>], metric: &[f64]) -> Vec<usize> = nearest_body;
}

#[inline(always)]
fn nearest_body(blk: &[f64], d: usize, centers: &[Vec<f64>], metric: &[f64]) -> Vec<usize> {
    let mut best = vec![f64::INFINITY; BLOCK];
    let mut label = vec![0usize; BLOCK];
    for g in (0..BLOCK).step_by(ROWS) {
        for (c, centre) in centers.iter().enumerate() {
            let mut s = [0.0f64; ROWS];
            for j in 0..d {
                let xj: &[f64; ROWS] = blk[j * BLOCK + g..j * BLOCK + g + ROWS]
                    .try_into()
                    .expect("rows");
                let (w, cj) = (metric[j], centre[j]);
                for t in 0..ROWS {
                    s[t] += w * (xj[t] - cj) * (xj[t] - cj);
                }
            }
            for t in 0..ROWS {
                if s[t] < best[g + t] {
                    best[g + t] = s[t];
                    label[g + t] = c;
                }
            }
        }
    }
    label
}

/// One component ready for the E-step: log(w N(x; μ, Σ)) = `c` − ½ |P x − b|², with P = L⁻¹
/// the inverse of Σ's lower Cholesky factor (row-major, lower triangle) and b = P μ.
pub(super) struct Prepared {
    p: Vec<f64>,
    b: Vec<f64>,
    c: f64,
}

/// The components of `g` prepared for [`e_step`]; `None` if a covariance is not positive
/// definite.
pub(super) fn prepare(g: &Gmm) -> Option<Vec<Prepared>> {
    let d = g.dim;
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    (0..g.weights.len())
        .map(|c| {
            let chol = nalgebra::Cholesky::new(DMatrix::from_row_slice(d, d, &g.covs[c]))?;
            let l = chol.l();
            let logdet: f64 = (0..d).map(|i| 2.0 * l[(i, i)].ln()).sum();
            let inv = l.solve_lower_triangular(&DMatrix::identity(d, d))?;
            let mut p = vec![0.0; d * d];
            for i in 0..d {
                for j in 0..=i {
                    p[i * d + j] = inv[(i, j)];
                }
            }
            let b = (0..d)
                .map(|i| (0..=i).map(|j| p[i * d + j] * g.means[c][j]).sum())
                .collect();
            let c = g.weights[c].ln() - 0.5 * (logdet + d as f64 * ln2pi);
            c.is_finite().then_some(Prepared { p, b, c })
        })
        .collect()
}

/// Sums over the windows: log-likelihood, and per component Σ r, Σ r x and the lower triangle
/// of Σ r x xᵀ (row-major d×d, upper part zero), r the responsibilities.
pub(super) struct Stats {
    pub(super) ll: f64,
    pub(super) nk: Vec<f64>,
    pub(super) sx: Vec<f64>,
    pub(super) sxx: Vec<f64>,
}

impl Stats {
    pub(super) fn zero(k: usize, d: usize) -> Stats {
        Stats {
            ll: 0.0,
            nk: vec![0.0; k],
            sx: vec![0.0; k * d],
            sxx: vec![0.0; k * d * d],
        }
    }

    fn add(&mut self, o: &Stats) {
        self.ll += o.ll;
        for (a, b) in self.nk.iter_mut().zip(&o.nk) {
            *a += b;
        }
        for (a, b) in self.sx.iter_mut().zip(&o.sx) {
            *a += b;
        }
        for (a, b) in self.sxx.iter_mut().zip(&o.sxx) {
            *a += b;
        }
    }
}

/// E-step and sufficient statistics over all windows, in parallel over blocks, summed in block
/// order: the same bits for any number of threads and any SIMD build. `with_moments` false
/// computes the log-likelihood only.
pub(super) fn e_step(x: &Blocks, comps: &[Prepared], with_moments: bool) -> Stats {
    let (d, k) = (x.d, comps.len());
    let parts: Vec<Stats> = x
        .data
        .par_chunks(d * BLOCK)
        .enumerate()
        .map(|(b, blk)| {
            let rows = (x.n - b * BLOCK).min(BLOCK);
            block_stats(x.simd, blk, rows, d, comps, with_moments)
        })
        .collect();
    let mut total = Stats::zero(k, d);
    for p in &parts {
        total.add(p);
    }
    total
}

crate::simd::simd_builds! {
    fn block_stats(blk: &[f64], rows: usize, d: usize, comps: &[Prepared], with_moments: bool) -> Stats = block_body;
}

/// One block: log-densities, responsibilities and their sums.
#[inline(always)]
fn block_body(blk: &[f64], rows: usize, d: usize, comps: &[Prepared], with_moments: bool) -> Stats {
    let k = comps.len();
    let col = |j: usize| &blk[j * BLOCK..(j + 1) * BLOCK];
    // lp[c * BLOCK + i] = log(w_c N_c(x_i)).
    let mut lp = vec![0.0; k * BLOCK];
    // Two components at a time share each load of x (the loop is bound by loads and adds);
    // PAIR_ROWS rows at a time keep enough independent chains of additions in flight. Each
    // row's sums run in the same order as one component at a time would run them.
    let mut c = 0;
    while c + 2 <= k {
        let (lo, hi) = lp[c * BLOCK..(c + 2) * BLOCK].split_at_mut(BLOCK);
        let (e0, e1) = (&comps[c], &comps[c + 1]);
        for g in (0..BLOCK).step_by(PAIR_ROWS) {
            let (mut q0, mut q1) = ([0.0f64; PAIR_ROWS], [0.0f64; PAIR_ROWS]);
            for j in 0..d {
                let (mut y0, mut y1) = ([-e0.b[j]; PAIR_ROWS], [-e1.b[j]; PAIR_ROWS]);
                let rows0 = &e0.p[j * d..j * d + j + 1];
                let rows1 = &e1.p[j * d..j * d + j + 1];
                for (m, (p0, p1)) in rows0.iter().zip(rows1).enumerate() {
                    let xm: &[f64; PAIR_ROWS] = col(m)[g..g + PAIR_ROWS].try_into().expect("rows");
                    for t in 0..PAIR_ROWS {
                        y0[t] += p0 * xm[t];
                        y1[t] += p1 * xm[t];
                    }
                }
                for t in 0..PAIR_ROWS {
                    q0[t] += y0[t] * y0[t];
                    q1[t] += y1[t] * y1[t];
                }
            }
            for t in 0..PAIR_ROWS {
                lo[g + t] = e0.c - 0.5 * q0[t];
                hi[g + t] = e1.c - 0.5 * q1[t];
            }
        }
        c += 2;
    }
    for (c, comp) in comps.iter().enumerate().skip(c) {
        let out = &mut lp[c * BLOCK..(c + 1) * BLOCK];
        // ROWS rows at a time: each row's sum over m is one chain of dependent additions, and
        // ROWS independent chains keep the adder busy (8 rows were latency-bound).
        for g in (0..BLOCK).step_by(ROWS) {
            let mut q = [0.0f64; ROWS];
            for j in 0..d {
                let mut y = [-comp.b[j]; ROWS];
                let prow = &comp.p[j * d..j * d + j + 1];
                for (m, pjm) in prow.iter().enumerate() {
                    let xm: &[f64; ROWS] = col(m)[g..g + ROWS].try_into().expect("rows");
                    for t in 0..ROWS {
                        y[t] += pjm * xm[t];
                    }
                }
                for t in 0..ROWS {
                    q[t] += y[t] * y[t];
                }
            }
            for t in 0..ROWS {
                out[g + t] = comp.c - 0.5 * q[t];
            }
        }
    }
    // Log-likelihood per row; lp becomes the responsibilities (zero on padding rows).
    let mut st = Stats::zero(if with_moments { k } else { 0 }, d);
    for i in 0..BLOCK {
        if i >= rows {
            for c in 0..k {
                lp[c * BLOCK + i] = 0.0;
            }
            continue;
        }
        let m = (0..k)
            .map(|c| lp[c * BLOCK + i])
            .fold(f64::NEG_INFINITY, f64::max);
        if !m.is_finite() {
            st.ll += m;
            for c in 0..k {
                lp[c * BLOCK + i] = 0.0;
            }
            continue;
        }
        let mut s = 0.0;
        for c in 0..k {
            let e = (lp[c * BLOCK + i] - m).exp();
            lp[c * BLOCK + i] = e;
            s += e;
        }
        st.ll += m + s.ln();
        for c in 0..k {
            lp[c * BLOCK + i] /= s;
        }
    }
    if !with_moments {
        return st;
    }
    // Σ r and Σ r x_j per component (LANES partial sums each), and Σ r x xᵀ of every component
    // with a responsibility of at least R_SKIP somewhere in the block as one product
    // [r_1 ∘ X; r_2 ∘ X; ...]ᵀ X of the block's columns (one packing of X for them all).
    let live: Vec<usize> = (0..k)
        .filter(|&c| lp[c * BLOCK..(c + 1) * BLOCK].iter().any(|v| *v >= R_SKIP))
        .collect();
    let mut w = vec![0.0; live.len() * d * BLOCK];
    for (u, &c) in live.iter().enumerate() {
        let r = &lp[c * BLOCK..(c + 1) * BLOCK];
        st.nk[c] = lanes_sum(&lane_dot(r, &ONES));
        for j in 0..d {
            let wj = &mut w[(u * d + j) * BLOCK..(u * d + j + 1) * BLOCK];
            for ((wi, ri), xi) in wj.iter_mut().zip(r).zip(col(j)) {
                *wi = ri * xi;
            }
            st.sx[c * d + j] = lanes_sum(&lane_dot(wj, &ONES));
        }
    }
    let rows_w = live.len() * d;
    let mut prod = vec![0.0; rows_w * d];
    // SAFETY: `w` holds rows_w rows of BLOCK values (row stride BLOCK), `blk` d columns of
    // BLOCK values (column stride BLOCK) and `prod` rows_w × d values (row-major): every index
    // dgemm touches is inside them, and `prod` aliases neither.
    unsafe {
        matrixmultiply::dgemm(
            rows_w,
            BLOCK,
            d,
            1.0,
            w.as_ptr(),
            BLOCK as isize,
            1,
            blk.as_ptr(),
            1,
            BLOCK as isize,
            0.0,
            prod.as_mut_ptr(),
            d as isize,
            1,
        );
    }
    for (u, &c) in live.iter().enumerate() {
        for j in 0..d {
            let (at, from) = (c * d * d + j * d, (u * d + j) * d);
            st.sxx[at..at + j + 1].copy_from_slice(&prod[from..from + j + 1]);
        }
    }
    st
}

/// Σ_i a_i b_i in LANES partial sums.
#[inline(always)]
fn lane_dot(a: &[f64], b: &[f64]) -> [f64; LANES] {
    let mut s = [0.0f64; LANES];
    for (ag, bg) in a.chunks_exact(LANES).zip(b.chunks_exact(LANES)) {
        for t in 0..LANES {
            s[t] += ag[t] * bg[t];
        }
    }
    s
}

/// Multiplying by one is exact: Σ r and Σ r x as dot products with this column.
const ONES: [f64; BLOCK] = [1.0; BLOCK];

/// The partial sums added in a fixed order.
#[inline(always)]
fn lanes_sum(a: &[f64; LANES]) -> f64 {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    fn random_model(d: usize, k: usize, rng: &mut Xoshiro256PlusPlus) -> Gmm {
        let mut covs = Vec::new();
        for _ in 0..k {
            let a: Vec<f64> = (0..d * d).map(|_| rng.random::<f64>() - 0.5).collect();
            let mut c = vec![0.0; d * d];
            for i in 0..d {
                for j in 0..d {
                    c[i * d + j] = (0..d).map(|m| a[i * d + m] * a[j * d + m]).sum::<f64>()
                        + if i == j { 0.1 } else { 0.0 };
                }
            }
            covs.push(c);
        }
        let w: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.1).collect();
        let s: f64 = w.iter().sum();
        Gmm {
            dim: d,
            weights: w.iter().map(|v| v / s).collect(),
            means: (0..k)
                .map(|_| (0..d).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect())
                .collect(),
            covs,
        }
    }

    #[test]
    fn blocked_sums_match_the_direct_formulas() {
        // 23 dimensions as the study's windows; a row count that leaves a partial last block.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let (d, k, n) = (23, 4, 2 * BLOCK + 37);
        let g = random_model(d, k, &mut rng);
        let x: Vec<f64> = (0..n * d)
            .map(|_| rng.random::<f64>() * 2.0 - 1.0)
            .collect();
        let comps = prepare(&g).unwrap();
        let st = e_step(&Blocks::new(&x, d).with_simd(Simd::Baseline), &comps, true);
        // Direct: Cholesky, forward substitution, log-sum-exp, per row.
        let chol: Vec<(Vec<f64>, f64)> = g
            .covs
            .iter()
            .map(|c| crate::linalg::chol(&DMatrix::from_row_slice(d, d, c)).unwrap())
            .collect();
        let mut want = Stats::zero(k, d);
        let mut z = vec![0.0; d];
        for row in x.chunks_exact(d) {
            let lp: Vec<f64> = (0..k)
                .map(|c| {
                    let q =
                        crate::linalg::forward_mahalanobis(row, &g.means[c], &chol[c].0, &mut z);
                    g.weights[c].ln()
                        - 0.5 * (q + chol[c].1 + d as f64 * (2.0 * std::f64::consts::PI).ln())
                })
                .collect();
            let m = lp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = m + lp.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
            want.ll += lse;
            for c in 0..k {
                let r = (lp[c] - lse).exp();
                want.nk[c] += r;
                for i in 0..d {
                    want.sx[c * d + i] += r * row[i];
                    for j in 0..=i {
                        want.sxx[c * d * d + i * d + j] += r * row[i] * row[j];
                    }
                }
            }
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
        assert!(close(st.ll, want.ll), "{} vs {}", st.ll, want.ll);
        for (a, b) in st
            .nk
            .iter()
            .chain(&st.sx)
            .chain(&st.sxx)
            .zip(want.nk.iter().chain(&want.sx).chain(&want.sxx))
        {
            assert!(close(*a, *b), "{a} vs {b}");
        }
        let ll_only = e_step(&Blocks::new(&x, d).with_simd(Simd::Baseline), &comps, false);
        assert_eq!(ll_only.ll.to_bits(), st.ll.to_bits());
    }

    #[test]
    fn nearest_centres_match_a_row_by_row_loop_in_every_build() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
        let (d, n) = (23, 2 * BLOCK + 11);
        let x: Vec<f64> = (0..n * d)
            .map(|_| rng.random::<f64>() * 2.0 - 1.0)
            .collect();
        let centers: Vec<Vec<f64>> = (0..6)
            .map(|_| (0..d).map(|_| rng.random::<f64>() - 0.5).collect())
            .collect();
        let metric: Vec<f64> = (0..d).map(|_| rng.random::<f64>() + 0.5).collect();
        let want: Vec<usize> = x
            .chunks_exact(d)
            .map(|r| {
                let dist = |c: &Vec<f64>| {
                    (0..d)
                        .map(|j| metric[j] * (r[j] - c[j]) * (r[j] - c[j]))
                        .sum::<f64>()
                };
                (0..centers.len())
                    .min_by(|a, b| dist(&centers[*a]).total_cmp(&dist(&centers[*b])))
                    .unwrap()
            })
            .collect();
        for simd in Simd::supported() {
            let got = nearest(&Blocks::new(&x, d).with_simd(simd), &centers, &metric);
            assert_eq!(got, want, "{simd:?}");
        }
    }

    #[test]
    fn vector_and_baseline_builds_agree_bit_for_bit() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (d, k, n) = (23, 6, 3 * BLOCK + 5);
        let g = random_model(d, k, &mut rng);
        let x: Vec<f64> = (0..n * d)
            .map(|_| rng.random::<f64>() * 2.0 - 1.0)
            .collect();
        let comps = prepare(&g).unwrap();
        let base = e_step(&Blocks::new(&x, d).with_simd(Simd::Baseline), &comps, true);
        eprintln!(
            "builds checked against the baseline: {:?}",
            Simd::supported()
        );
        for simd in Simd::supported() {
            let st = e_step(&Blocks::new(&x, d).with_simd(simd), &comps, true);
            assert_eq!(st.ll.to_bits(), base.ll.to_bits(), "{simd:?}");
            for (a, b) in st
                .nk
                .iter()
                .chain(&st.sxx)
                .zip(base.nk.iter().chain(&base.sxx))
            {
                assert_eq!(a.to_bits(), b.to_bits(), "{simd:?}");
            }
        }
    }
}
