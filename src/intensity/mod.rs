//! Interaction intensity: per frame, the joint mixture is conditioned into
//! `f = p(a_future | s_foll, s_lead, a_hist)` and `g = p(a_future | s_foll, a_hist)` (the mixture
//! marginalised over s_lead, then conditioned), and the frame is scored by the Jensen–Shannon
//! divergence `js` (nats, in [0, ln 2]) and the mixture 2-Wasserstein distance `w2` (m/s²) of the
//! two. Everything that does not depend on the frame (conditional covariances, regression matrices,
//! quadrature points, Bures terms) is computed once per model in [`Scorer::new`].

pub mod audit;
pub mod gauss;
mod kernels;
pub mod ot;
pub mod table;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

use crate::model::Gmm;
use gauss::{bures2, chol, gauss_hermite, gauss_legendre, lebedev14, sobol_normal, sub};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A joint mixture conditioned on a fixed set of dimensions: `p(y | x) = Σ w_k(x) N(y; m_k(x), C_k)`.
#[derive(Debug, Clone)]
pub struct Conditional {
    pub k: usize,
    /// Conditioning dimension.
    pub dx: usize,
    /// Target dimension.
    pub dy: usize,
    log_pi: Vec<f64>,
    mu_x: Vec<f64>,
    /// Cholesky factors of S_xx, row-major, k × dx × dx.
    l_x: Vec<f64>,
    /// −½ (dx ln 2π + ln det S_xx) per component.
    norm_x: Vec<f64>,
    mu_y: Vec<f64>,
    /// Regression matrices S_yx S_xx⁻¹, row-major k × dy × dx.
    reg: Vec<f64>,
    /// Conditional covariances S_yy − S_yx S_xx⁻¹ S_xy, row-major k × dy × dy.
    pub cov_y: Vec<f64>,
}

impl Conditional {
    /// Conditions `g` on dimensions `x_idx`; the target is `y_idx`. `None` if a covariance block
    /// is not positive definite.
    pub fn new(g: &Gmm, x_idx: &[usize], y_idx: &[usize]) -> Option<Conditional> {
        let d = g.dim;
        let (dx, dy) = (x_idx.len(), y_idx.len());
        let k = g.weights.len();
        let mut c = Conditional {
            k,
            dx,
            dy,
            log_pi: g.weights.iter().map(|w| w.ln()).collect(),
            mu_x: Vec::with_capacity(k * dx),
            l_x: Vec::with_capacity(k * dx * dx),
            norm_x: Vec::with_capacity(k),
            mu_y: Vec::with_capacity(k * dy),
            reg: Vec::with_capacity(k * dy * dx),
            cov_y: Vec::with_capacity(k * dy * dy),
        };
        for comp in 0..k {
            let s = &g.covs[comp];
            let mu = &g.means[comp];
            let sxx = sub(s, d, x_idx, x_idx);
            let syx = sub(s, d, y_idx, x_idx);
            let syy = sub(s, d, y_idx, y_idx);
            let (l, logdet) = chol(&sxx)?;
            let ch = nalgebra::Cholesky::new(sxx)?;
            // A = S_yx S_xx⁻¹  <=>  S_xx Aᵀ = S_xy.
            let a = ch.solve(&syx.transpose()).transpose();
            let cy = &syy - &a * syx.transpose();
            let cy = (&cy + cy.transpose()) * 0.5;
            c.mu_x.extend(x_idx.iter().map(|&i| mu[i]));
            c.mu_y.extend(y_idx.iter().map(|&i| mu[i]));
            c.l_x.extend_from_slice(&l);
            c.norm_x.push(-0.5 * (dx as f64 * LN_2PI + logdet));
            for r in 0..dy {
                for q in 0..dx {
                    c.reg.push(a[(r, q)]);
                }
            }
            for r in 0..dy {
                for q in 0..dy {
                    c.cov_y.push(cy[(r, q)]);
                }
            }
        }
        Some(c)
    }

    /// Conditional weights (normalised, from log space) and means at `x`; `z` is scratch (dx).
    pub fn condition(&self, x: &[f64], w: &mut [f64], m: &mut [f64], z: &mut [f64]) {
        let (dx, dy) = (self.dx, self.dy);
        let mut maxl = f64::NEG_INFINITY;
        for c in 0..self.k {
            let mu = &self.mu_x[c * dx..(c + 1) * dx];
            let l = &self.l_x[c * dx * dx..(c + 1) * dx * dx];
            let mut q = 0.0;
            for i in 0..dx {
                let mut s = x[i] - mu[i];
                let row = &l[i * dx..i * dx + i];
                for (lij, zj) in row.iter().zip(z.iter()) {
                    s -= lij * zj;
                }
                let zi = s / l[i * dx + i];
                z[i] = zi;
                q += zi * zi;
            }
            let lw = self.log_pi[c] + self.norm_x[c] - 0.5 * q;
            w[c] = lw;
            maxl = maxl.max(lw);
            // m_c = mu_y + A (x − mu_x)
            let reg = &self.reg[c * dy * dx..(c + 1) * dy * dx];
            for r in 0..dy {
                let mut s = self.mu_y[c * dy + r];
                for i in 0..dx {
                    s += reg[r * dx + i] * (x[i] - mu[i]);
                }
                m[c * dy + r] = s;
            }
        }
        let mut sum = 0.0;
        for v in w.iter_mut() {
            *v = (*v - maxl).exp();
            sum += *v;
        }
        for v in w.iter_mut() {
            *v /= sum;
        }
    }
}

/// How the Jensen–Shannon divergence is estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JsMethod {
    /// Deterministic tensor Gauss–Hermite quadrature with `nodes` points per dimension per
    /// component (default 4: 64 points per component in 3-D; 3 nodes alone exceed the accuracy
    /// bound on about 1 % of real highD frames, 4 nodes do not). With `adaptive`, the same nodes
    /// also give the Hershey–Olsen form ½E_f[log f/m] + ½E_g[log g/m], which equals the bounded
    /// form ln 2 − E_m[H] exactly but reacts differently to an under-resolved integrand: where
    /// the two disagree by more than a quarter of the accuracy bound max(0.002, 2 %), the frame
    /// is recomputed at the next level (nodes + 2, then a quasi-Monte Carlo rule of `QMC_NODES`
    /// scrambled Sobol points) until they agree, or two successive levels agree to that
    /// tolerance with the forms within `CONVERGED_FORMS` tolerances of each other. Why not
    /// more tensor levels: on the K = 6 model of generated traffic the frames that 6 nodes did
    /// not settle (0.6 %) stopped at 8 or 12 nodes on values that both forms agreed on, or that
    /// agreed with the level before, and that were up to 4x the bound off; its broad components
    /// are slabs (thin in one direction, at different orientations), whose crossings the
    /// tensor rules of one component resolve slowly and not monotonically (one source's
    /// integral: 0.2845, 0.3203 at 16 and 24 nodes, 0.3315 by Monte Carlo), while 2,048 Sobol
    /// points put every heavy source's weighted integral within 6e-4 nats of Monte Carlo.
    /// Frames where such a crossing lies in a heavy source's integrand (see `SLAB_RATIO`) go
    /// from the first level straight to the quasi-Monte Carlo one, which integrates only the
    /// sources of weight ≥ `REFINE_WEIGHT`. Above js = ln 2 / 2 (nearly disjoint f and g) the
    /// first level is always checked against the next. Also with `adaptive` (and a future of 3
    /// samples), a component much narrower than another one it lies in is taken out of
    /// the integrands of the others and its effect on them integrated over a ball around it
    /// (see `NARROW_MARGIN`); without it every component is integrated at its own nodes (the
    /// plain tensor rule, which the accuracy audit uses as its reference). The node loops run in
    /// single precision with f64 offsets and sums (rounding below 1e-5 nats, see `kernels`).
    Quadrature { nodes: usize, adaptive: bool },
    /// Monte Carlo as in the study (Hershey & Olsen): `samples` draws from each of f and g,
    /// seeded per frame.
    MonteCarlo { samples: usize, seed: u64 },
    /// Monte Carlo of the bounded form JS = ln 2 − E_m[H(f / (f + g))] with `samples` draws
    /// from m = (f + g) / 2: the integrand lies in [0, ln 2], so the error is at most
    /// 0.35 / sqrt(samples) standard deviations (a reference estimator).
    MonteCarloEntropy { samples: usize, seed: u64 },
    /// The bounded form by quasi-Monte Carlo at every component: the first `points`
    /// Owen-scrambled Sobol points (scramble `seed`) per component, no refinement (a reference
    /// estimator: the accuracy audit's second rule, whose errors lie elsewhere than the tensor
    /// rules', see `audit::audit_js`).
    QuasiMonteCarlo { points: usize, seed: u32 },
}

impl Default for JsMethod {
    fn default() -> Self {
        JsMethod::Quadrature {
            nodes: 4,
            adaptive: true,
        }
    }
}

/// Which scores to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Which {
    pub js: bool,
    pub w2: bool,
}

/// One frame's scores (NaN for a score not computed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameScore {
    /// Jensen–Shannon divergence of f and g, nats, in [0, ln 2].
    pub js: f64,
    /// Mixture 2-Wasserstein distance MW2 of f and g, m/s².
    pub w2: f64,
}

/// Per-thread scratch space of [`Scorer::score`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    xg: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
    m: Vec<f64>,
    terms: Vec<f32>,
    lf: Vec<f32>,
    lg: Vec<f32>,
    acc: Vec<f32>,
    acc2: Vec<f32>,
    head: Vec<f64>,
    /// Components taken out as narrow, this frame (see `NARROW_MARGIN`).
    narrow: Vec<bool>,
    /// Per narrow component, the one whose ball it shares (itself for a ball's owner).
    owner: Vec<usize>,
    group: Vec<bool>,
    /// Their balls' correction (H and Hershey–Olsen sums), once computed this frame.
    ball_sums: Option<(f64, f64)>,
    /// Per source (component of [f; g]), its share of the bounded and Hershey–Olsen sums at
    /// the last level that integrated it.
    src: Vec<(f64, f64)>,
    /// The sources integrated at this level (all when empty).
    refine: Vec<bool>,
    cost: Vec<f64>,
    emd: ot::Emd,
    samples: Vec<f64>,
    zbuf: Vec<f64>,
}

/// Scores frames under one model.
#[derive(Debug, Clone)]
pub struct Scorer {
    pub f: Conditional,
    pub g: Conditional,
    /// Positions, within the conditioning vector of f, of g's conditioning dimensions.
    g_from_f: Vec<usize>,
    /// The divergences between mixtures with these fixed component covariances.
    pub mix: MixtureScorer,
}

/// Divergences between two mixtures f (weights w_f, means m_f) and g whose component
/// covariances are fixed: everything that depends only on the covariances is precomputed.
#[derive(Debug, Clone)]
pub struct MixtureScorer {
    js: JsMethod,
    k: usize,
    dy: usize,
    /// Per component c of [f; g] (2K): inverse Cholesky P_c of its covariance (dy×dy),
    /// Cholesky factor, and log normaliser.
    p_inv: Vec<f64>,
    l_y: Vec<f64>,
    lognorm: Vec<f64>,
    /// Quadrature rules, coarsest first (see [`JsMethod::Quadrature`]).
    levels: Vec<Quad>,
    /// Bures terms between f's and g's components, K×K.
    bures: Vec<f64>,
    /// Which build of the quadrature's loops runs (the widest the CPU has).
    simd: Simd,
    /// The ball rule around a narrow component (adaptive quadrature, 3-D future; see
    /// `NARROW_MARGIN`).
    ball: Option<Quad>,
    /// Pairs (p, q) of components whose covariances are alike (MERGE_SD), 2K×2K: q's ball
    /// may be merged into p's.
    alike: Vec<bool>,
    /// Pairs (c, e), 2K×2K, where e is thinner than c in some direction (SLAB_RATIO).
    thin: Vec<bool>,
}

impl Scorer {
    /// Prepares everything that does not depend on the frame. `s_lead` is the half-open range
    /// of the leader block, `y` that of the future block, in the joint vector.
    pub fn new(
        g: &Gmm,
        cond_dim: usize,
        s_lead: [usize; 2],
        y: [usize; 2],
        js: JsMethod,
    ) -> Result<Scorer, String> {
        let x_f: Vec<usize> = (0..cond_dim).collect();
        let x_g: Vec<usize> = (0..cond_dim)
            .filter(|i| *i < s_lead[0] || *i >= s_lead[1])
            .collect();
        let y_idx: Vec<usize> = (y[0]..y[1]).collect();
        let fc = Conditional::new(g, &x_f, &y_idx)
            .ok_or("a conditioning block of the model is not positive definite")?;
        let gc = Conditional::new(g, &x_g, &y_idx)
            .ok_or("a conditioning block of the model is not positive definite")?;
        let k = g.weights.len();
        let dy = y_idx.len();
        let covs = |c: &Conditional| -> Vec<Vec<f64>> {
            (0..k)
                .map(|i| c.cov_y[i * dy * dy..(i + 1) * dy * dy].to_vec())
                .collect()
        };
        let mix = MixtureScorer::new(&covs(&fc), &covs(&gc), dy, js)?;
        Ok(Scorer {
            f: fc,
            g: gc,
            g_from_f: x_g,
            mix,
        })
    }

    /// The scorer of a model file's mixture (shapes checked); errors name what is wrong.
    pub fn for_model(model: &crate::model::GmrModel, js: JsMethod) -> Result<Scorer, String> {
        let g = model.gmm()?;
        Scorer::new(
            &g,
            model.spec().cond_dim(),
            model.blocks.s_lead,
            model.blocks.a_future,
            js,
        )
    }

    /// Scores the frame whose conditioning vector (s_foll, s_lead, a_hist in model order) is
    /// `x`. `key` seeds Monte Carlo (ignored by quadrature).
    pub fn score(&self, x: &[f64], which: Which, key: u64, sc: &mut Scratch) -> FrameScore {
        let (k, dy) = (self.mix.k, self.mix.dy);
        sc.w.resize(2 * k, 0.0);
        sc.m.resize(2 * k * dy, 0.0);
        sc.z.resize(self.f.dx, 0.0);
        sc.xg.clear();
        sc.xg.extend(self.g_from_f.iter().map(|&i| x[i]));
        {
            let (wf, wg) = sc.w.split_at_mut(k);
            let (mf, mg) = sc.m.split_at_mut(k * dy);
            self.f.condition(x, wf, mf, &mut sc.z);
            self.g.condition(&sc.xg, wg, mg, &mut sc.z);
        }
        self.mix.score_loaded(which, key, sc)
    }
}

/// One tensor Gauss–Hermite rule laid out for every (source component c, target component e):
/// the offsets P_e L_c z_j of the nodes in e's whitened coordinates (SoA by coordinate) and their
/// squared norms, in single precision (see `kernels`), the node count padded to a whole number
/// of vector lanes with zero-weight nodes at the centre.
#[derive(Debug, Clone)]
struct Quad {
    nq: usize,
    qw: Vec<f32>,
    /// ln of the weights (the ball rule only; −∞ on padding).
    lqw: Vec<f32>,
    cz: Vec<f32>,
    cz2: Vec<f32>,
}

impl MixtureScorer {
    /// Precomputes for mixtures with component covariances `cov_f` and `cov_g` (K each,
    /// row-major dy×dy).
    pub fn new(
        cov_f: &[Vec<f64>],
        cov_g: &[Vec<f64>],
        dy: usize,
        js: JsMethod,
    ) -> Result<MixtureScorer, String> {
        let k = cov_f.len();
        if cov_g.len() != k || k == 0 {
            return Err("f and g need the same number K >= 1 of components".into());
        }
        let mut s = MixtureScorer {
            js,
            k,
            dy,
            p_inv: Vec::new(),
            l_y: Vec::new(),
            lognorm: Vec::new(),
            levels: Vec::new(),
            bures: vec![0.0; k * k],
            simd: Simd::detect(),
            ball: None,
            alike: Vec::new(),
            thin: Vec::new(),
        };
        let covs: Vec<nalgebra::DMatrix<f64>> = cov_f
            .iter()
            .chain(cov_g)
            .map(|c| nalgebra::DMatrix::from_row_slice(dy, dy, c))
            .collect();
        for c in &covs {
            let ch = nalgebra::Cholesky::new(c.clone())
                .ok_or("a conditional covariance of the model is not positive definite")?;
            let l = ch.l();
            let p = l
                .clone()
                .try_inverse()
                .ok_or("singular conditional covariance")?;
            s.l_y.extend(l.transpose().iter().copied()); // row-major
            s.p_inv.extend(p.transpose().iter().copied());
            let logdet: f64 = (0..dy).map(|i| 2.0 * l[(i, i)].ln()).sum();
            s.lognorm.push(-0.5 * (dy as f64 * LN_2PI + logdet));
        }
        for a in 0..k {
            for b in 0..k {
                s.bures[a * k + b] = bures2(&covs[a], &covs[k + b]);
            }
        }
        if let JsMethod::Quadrature { nodes, adaptive } = js {
            if !(1..=20).contains(&nodes) || dy > 4 {
                return Err(format!(
                    "quadrature needs 1..=20 nodes and a future of at most 4 samples (got {nodes}, {dy})"
                ));
            }
            let list: Vec<usize> = if adaptive {
                let mut v = vec![nodes];
                // Even steps, so that an even start (the default 4) stays even: an odd rule puts
                // a heavy node on each component's mean (3 nodes: 0.30 of the weight, 13 nodes:
                // 0.04), which lands on or misses the narrow feature that a narrow component
                // puts into a broad one's integrand. On the synthetic-traffic model the odd
                // levels of one frame ran 0.18, 0.12, 0.095, 0.082, 0.075, 0.070 (3 to 13
                // nodes) against 0.058 by Monte Carlo, the even ones 0.053–0.058.
                v.push((nodes + 2).min(20));
                v.dedup();
                v
            } else {
                vec![nodes]
            };
            for n in list {
                let q = s.layout(n);
                s.levels.push(q);
            }
            if adaptive {
                // Then the quasi-Monte Carlo level (see `JsMethod::Quadrature`).
                let q = s.layout_qmc(QMC_NODES, QMC_SEED);
                s.levels.push(q);
            }
            if adaptive && dy == 3 {
                s.ball = Some(s.layout_ball());
                (s.alike, s.thin) = s.compare_covariances();
            }
        }
        if let JsMethod::QuasiMonteCarlo { points, seed } = js {
            if !(1..=1 << 16).contains(&points) || dy > 4 {
                return Err(format!(
                    "quasi-Monte Carlo needs 1..=65536 points and a future of at most 4 samples (got {points}, {dy})"
                ));
            }
            let q = s.layout_qmc(points, seed);
            s.levels.push(q);
        }
        Ok(s)
    }

    /// The tensor Gauss–Hermite rule with `nodes` points per dimension.
    fn layout(&self, nodes: usize) -> Quad {
        let dy = self.dy;
        let (x, w) = gauss_hermite(nodes);
        let n_rule = nodes.pow(dy as u32);
        let nq = kernels::padded(n_rule);
        let mut zs = vec![0.0; nq * dy];
        let mut qw = vec![0.0; nq];
        for j in 0..n_rule {
            qw[j] = 1.0;
            let mut r = j;
            for t in 0..dy {
                zs[j * dy + t] = x[r % nodes];
                qw[j] *= w[r % nodes];
                r /= nodes;
            }
        }
        self.layout_nodes(&zs, &qw)
    }

    /// The quasi-Monte Carlo rule: the first `n` Owen-scrambled Sobol points mapped through
    /// the normal quantile (`gauss::sobol_normal`, scramble `seed`), weights 1/n.
    fn layout_qmc(&self, n: usize, seed: u32) -> Quad {
        let dy = self.dy;
        let nq = kernels::padded(n);
        let mut zs = sobol_normal(n, dy, seed);
        zs.resize(nq * dy, 0.0);
        let mut qw = vec![1.0 / n as f64; n];
        qw.resize(nq, 0.0);
        self.layout_nodes(&zs, &qw)
    }

    /// The ball rule of `NARROW_MARGIN` in 3-D: Lebedev's 14 directions times Gauss–Legendre
    /// in the radius on [0, BALL_RADIUS] (whitened units of the narrow component), weights
    /// r² dr dΩ, so that Σ_j qw_j φ(u_j) ≈ ∫_{|u| < R} φ(u) du.
    fn layout_ball(&self) -> Quad {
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

    /// Component c's dy×dy block of `blocks` (`p_inv` or `l_y`, row-major) as a matrix.
    fn matrix(&self, blocks: &[f64], c: usize) -> nalgebra::DMatrix<f64> {
        let n = self.dy * self.dy;
        nalgebra::DMatrix::from_row_slice(self.dy, self.dy, &blocks[c * n..(c + 1) * n])
    }

    /// How the components' covariances compare, from the standard deviations of q in p's
    /// principal frame (the generalised eigenvalues of Σ_q against Σ_p), 2K×2K each: *alike*,
    /// every one within a factor MERGE_SD of p's; *thin*, some one under SLAB_RATIO of p's.
    fn compare_covariances(&self) -> (Vec<bool>, Vec<bool>) {
        let n2 = 2 * self.k;
        let mut v = vec![false; n2 * n2];
        let mut thin = vec![false; n2 * n2];
        for p in 0..n2 {
            let pp = self.matrix(&self.p_inv, p);
            for q in 0..n2 {
                let lq = self.matrix(&self.l_y, q);
                let a = &pp * &lq; // P_p L_q: Σ_q in p's whitened frame is a aᵀ
                let e = nalgebra::SymmetricEigen::new(&a * a.transpose());
                let lim = MERGE_SD * MERGE_SD;
                v[p * n2 + q] = e.eigenvalues.iter().all(|&l| l <= lim && l * lim >= 1.0);
                thin[p * n2 + q] = e.eigenvalues.iter().any(|&l| l < SLAB_RATIO * SLAB_RATIO);
            }
        }
        (v, thin)
    }

    /// Lays out a rule with nodes `zs` (nq × dy, standard coordinates, padded) and weights
    /// `qw` (0 on padding) for every (source, target) pair.
    fn layout_nodes(&self, zs: &[f64], qw: &[f64]) -> Quad {
        let (k, dy) = (self.k, self.dy);
        let nq = qw.len();
        let n2 = 2 * k;
        let mut cz = vec![0.0; n2 * n2 * dy * nq];
        let mut cz2 = vec![0.0; n2 * n2 * nq];
        for c in 0..n2 {
            let lc = self.matrix(&self.l_y, c);
            for e in 0..n2 {
                let pe = self.matrix(&self.p_inv, e);
                let mce = &pe * &lc;
                let base = (c * n2 + e) * dy * nq;
                for j in 0..nq {
                    let mut n2sum = 0.0;
                    for t in 0..dy {
                        let v: f64 = (0..dy).map(|q| mce[(t, q)] * zs[j * dy + q]).sum();
                        cz[base + t * nq + j] = v as f32;
                        n2sum += v * v;
                    }
                    cz2[(c * n2 + e) * nq + j] = n2sum as f32;
                }
            }
        }
        Quad {
            nq,
            qw: qw.iter().map(|&w| w as f32).collect(),
            lqw: Vec::new(),
            cz,
            cz2,
        }
    }

    /// Quadrature JS with adaptive refinement (see [`JsMethod::Quadrature`]).
    fn js_adaptive(&self, sc: &mut Scratch) -> f64 {
        let bound = audit::js_bound;
        let mut js = 0.0;
        let mut prev = f64::NAN;
        let n2 = 2 * self.k;
        // log w_e + log-normaliser of every target, once per frame (not once per source).
        sc.head.clear();
        sc.head
            .extend((0..n2).map(|e| sc.w[e].ln() + self.lognorm[e]));
        // Narrow components taken out of the other sources' integrands (see NARROW_MARGIN),
        // and their balls' correction, once per frame for all levels.
        sc.narrow.clear();
        sc.narrow.resize(n2, false);
        if self.ball.is_some() {
            self.find_narrow(sc);
        }
        sc.ball_sums = None;
        sc.refine.clear();
        sc.src.clear();
        sc.src.resize(n2, (0.0, 0.0));
        // Crossing slabs (see SLAB_RATIO): no tensor level is trusted, the frame goes from the
        // first level (which the light sources keep) straight to the quasi-Monte Carlo one.
        let last = self.levels.len() - 1;
        let slab = last >= 2 && self.ball.is_some() && self.crossing_slabs(sc);
        for (i, q) in self.levels.iter().enumerate() {
            if slab && i > 0 && i < last {
                continue;
            }
            if i >= 2 {
                // The quasi-Monte Carlo rule integrates only the sources heavy enough to
                // matter; the others keep their values from the level before (see
                // REFINE_WEIGHT).
                sc.refine.clear();
                sc.refine.extend((0..n2).map(|c| sc.w[c] >= REFINE_WEIGHT));
            }
            let (bounded, ho) = self.js_quadrature(q, sc);
            js = bounded;
            let tol = 0.25 * bound(bounded);
            let forms_agree = (bounded - ho).abs() <= tol;
            // Near-disjoint f and g (js near ln 2) put the whole integrand on a thin layer
            // between them, where both forms can miss alike: there the first level is also
            // checked against the next (convergence), and so on.
            let converged = (bounded - prev).abs() <= tol;
            let agree = if (i == 0 && bounded > HIGH_JS) || (slab && i < last) {
                false
            } else {
                forms_agree || (converged && (bounded - ho).abs() <= CONVERGED_FORMS * tol)
            };
            prev = bounded;
            if agree || i + 1 == self.levels.len() {
                break;
            }
        }
        js
    }

    /// Scores f (weights `wf`, means `mf`, row-major K×dy) against g.
    #[allow(clippy::too_many_arguments)]
    pub fn score(
        &self,
        wf: &[f64],
        mf: &[f64],
        wg: &[f64],
        mg: &[f64],
        which: Which,
        key: u64,
        sc: &mut Scratch,
    ) -> FrameScore {
        sc.w.clear();
        sc.w.extend_from_slice(wf);
        sc.w.extend_from_slice(wg);
        sc.m.clear();
        sc.m.extend_from_slice(mf);
        sc.m.extend_from_slice(mg);
        self.score_loaded(which, key, sc)
    }

    /// Scores the mixtures already in `sc.w` and `sc.m` ([f; g]).
    fn score_loaded(&self, which: Which, key: u64, sc: &mut Scratch) -> FrameScore {
        let js = if which.js {
            match self.js {
                JsMethod::Quadrature { .. } | JsMethod::QuasiMonteCarlo { .. } => {
                    self.js_adaptive(sc)
                }
                JsMethod::MonteCarlo { samples, seed } => self.js_mc(sc, samples, seed ^ key),
                JsMethod::MonteCarloEntropy { samples, seed } => {
                    self.js_mc_entropy(sc, samples, seed ^ key)
                }
            }
        } else {
            f64::NAN
        };
        let w2 = if which.w2 { self.mw2(sc) } else { f64::NAN };
        FrameScore { js, w2 }
    }

    /// MW2 = sqrt(min over couplings of Σ P_kl (|m_k − m_l|² + Bures²(C_k, C_l))).
    fn mw2(&self, sc: &mut Scratch) -> f64 {
        let (k, dy) = (self.k, self.dy);
        sc.cost.resize(k * k, 0.0);
        for a in 0..k {
            for b in 0..k {
                let mut d2 = 0.0;
                for t in 0..dy {
                    let diff = sc.m[a * dy + t] - sc.m[(k + b) * dy + t];
                    d2 += diff * diff;
                }
                sc.cost[a * k + b] = d2 + self.bures[a * k + b];
            }
        }
        let (wf, wg) = sc.w.split_at(k);
        sc.emd.solve(wf, wg, &sc.cost).max(0.0).sqrt()
    }

    /// JS by tensor Gauss–Hermite quadrature over every component of f and g.
    /// Returns the bounded estimate (clamped to [0, ln 2]) and the Hershey–Olsen estimate at the
    /// same nodes (unclamped; −∞ where a density underflows).
    fn js_quadrature(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        {
            match self.simd {
                // SAFETY: the CPU has these features (checked by `Simd::detect`).
                Simd::Avx512 => return unsafe { self.js_quadrature_avx512(quad, sc) },
                Simd::Avx2 => return unsafe { self.js_quadrature_avx2(quad, sc) },
                Simd::Baseline => {}
            }
        }
        self.js_quadrature_body(quad, sc)
    }

    /// The same code compiled for 512-bit vectors (16 nodes per instruction); the same bits
    /// as the baseline build (see [`Simd`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
    unsafe fn js_quadrature_avx512(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        self.js_quadrature_body(quad, sc)
    }

    /// The same code compiled for 256-bit vectors (8 nodes per instruction).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn js_quadrature_avx2(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        self.js_quadrature_body(quad, sc)
    }

    #[inline(always)]
    fn js_quadrature_body(&self, quad: &Quad, sc: &mut Scratch) -> (f64, f64) {
        let (k, nq) = (self.k, quad.nq);
        let n2 = 2 * k;
        sc.terms.resize(
            n2 * quad.nq.max(self.ball.as_ref().map_or(0, |b| b.nq)),
            0.0,
        );
        let mut total = 0.0;
        let mut total_ho = 0.0;
        let narrow = std::mem::take(&mut sc.narrow);
        let any_narrow = narrow.contains(&true);
        for c in 0..n2 {
            let wc = sc.w[c];
            if !sc.refine.is_empty() && !sc.refine[c] {
                // Not refined at this level: its value from the level before.
                total += sc.src[c].0;
                total_ho += sc.src[c].1;
                continue;
            }
            if wc < SKIP_SOURCE {
                // A source this light changes the result by at most ½·w·(ln 2)/2 when its
                // integral E_c[H] ∈ [0, ln 2] is taken as ln 2 / 2 (and E_c[log own/m] as the
                // rest of ln 2, so the refinement check is not disturbed): at most
                // 12 · 0.17 · 2e-5 = 4e-5 nats over all sources, 2 % of the accuracy bound.
                let v = 0.5 * wc * 0.5 * std::f64::consts::LN_2;
                sc.src[c] = (v, v);
                total += v;
                total_ho += v;
                continue;
            }
            // The other sources see the mixtures without the narrow components (H̄); the
            // narrow ones see the whole mixtures.
            let masked = any_narrow && !narrow[c];
            self.fill_terms(quad, c, if masked { &narrow } else { &[] }, sc);
            // JS = ln 2 − E_m[H(π)], π = f / (f + g), H the binary entropy (nats), and
            // E_m = ½ E_f + ½ E_g: a bounded, smooth integrand, so a few nodes suffice and a
            // narrow component of one mixture cannot drive the estimate out of [0, ln 2] (as
            // it can for the Hershey–Olsen form E_f[log f − log m], unbounded below).
            // log f and log g at every node, column-wise so that the loops vectorise.
            sc.lf.resize(nq, 0.0);
            sc.lg.resize(nq, 0.0);
            sc.acc.resize(nq, 0.0);
            sc.acc2.resize(nq, 0.0);
            if masked {
                // Only the rows left in (the narrow ones are −∞ here).
                let kept = |r: std::ops::Range<usize>| r.filter(|&e| !narrow[e]);
                kernels::lse_of(&sc.terms, nq, kept(0..k), &mut sc.lf, &mut sc.acc);
                kernels::lse_of(&sc.terms, nq, kept(k..n2), &mut sc.lg, &mut sc.acc);
            } else {
                kernels::lse_rows(&sc.terms, nq, 0, k, &mut sc.lf, &mut sc.acc);
                kernels::lse_rows(&sc.terms, nq, k, n2, &mut sc.lg, &mut sc.acc);
            }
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
                (acc, acc_ho) = (0.0, 0.0);
                for j in 0..nq {
                    let d = sc.lf[j] as f64 - sc.lg[j] as f64;
                    let (h, sp_pos, sp_neg) = entropy_and_softplus(d);
                    let qw = quad.qw[j] as f64;
                    acc += qw * h;
                    // log(own / m) = ln 2 − softplus(other − own)
                    let sp = if c < k { sp_neg } else { sp_pos };
                    acc_ho += qw * (std::f64::consts::LN_2 - sp);
                }
            }
            sc.src[c] = (0.5 * wc * acc, 0.5 * wc * acc_ho);
            total += 0.5 * wc * acc;
            total_ho += 0.5 * wc * acc_ho;
        }
        if any_narrow && let Some(ball) = &self.ball {
            let (h, o) = match sc.ball_sums {
                Some(v) => v,
                None => {
                    let mut v = (0.0, 0.0);
                    for q in 0..n2 {
                        if narrow[q] && sc.owner[q] == q {
                            let (h, o) = self.ball_sums(ball, q, &narrow, sc);
                            v.0 += 0.5 * h;
                            v.1 += 0.5 * o;
                        }
                    }
                    sc.ball_sums = Some(v);
                    v
                }
            };
            total += h;
            total_ho += o;
        }
        sc.narrow = narrow;
        (
            (std::f64::consts::LN_2 - total).clamp(0.0, std::f64::consts::LN_2),
            total_ho,
        )
    }

    /// Marks in `narrow` the components q (weight ≥ SKIP_SOURCE) whose log-normaliser exceeds
    /// that of another component s (weight ≥ SKIP_SOURCE, either mixture) by NARROW_MARGIN
    /// while q's mean lies within NARROW_COVER (squared Mahalanobis) of s: the components
    /// whose shell (where w_q N_q meets the rest) s's nodes would under-resolve.
    fn find_narrow(&self, sc: &mut Scratch) {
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

    /// Whether a source c of weight ≥ SLAB_SOURCE that is not narrow has in its integrand the
    /// feature of a component e (weight ≥ SLAB_WEIGHT, not narrow either) that is thin in c's
    /// frame (`thin`, SLAB_RATIO) and whose mean lies within NARROW_COVER of c's.
    fn crossing_slabs(&self, sc: &Scratch) -> bool {
        let n2 = 2 * self.k;
        (0..n2).any(|c| {
            sc.w[c] >= SLAB_SOURCE
                && !sc.narrow[c]
                && (0..n2).any(|e| {
                    self.thin[c * n2 + e]
                        && sc.w[e] >= SLAB_WEIGHT
                        && !sc.narrow[e]
                        && self.mahalanobis2(c, e, &sc.m) < NARROW_COVER
                })
        })
    }

    /// Squared Mahalanobis distance of component q's mean from component s's, under s's
    /// covariance (`m`: the means, 2K × dy).
    fn mahalanobis2(&self, s: usize, q: usize, m: &[f64]) -> f64 {
        let dy = self.dy;
        let p = &self.p_inv[s * dy * dy..(s + 1) * dy * dy];
        let mut d2 = 0.0;
        for t in 0..dy {
            let mut v = 0.0;
            for r in 0..dy {
                v += p[t * dy + r] * (m[q * dy + r] - m[s * dy + r]);
            }
            d2 += v * v;
        }
        d2
    }

    /// terms[e][j] = log w_e + log N_e(y_cj) at the nodes y_cj = m_c + L_c z_j of source c
    /// under `quad`, for every target e (−∞ for the targets marked in `skip`, if given).
    #[inline(always)]
    fn fill_terms(&self, quad: &Quad, c: usize, skip: &[bool], sc: &mut Scratch) {
        let (dy, nq, n2) = (self.dy, quad.nq, 2 * self.k);
        let mut b = [0.0f32; 4];
        for e in 0..n2 {
            let we = sc.w[e];
            let row = &mut sc.terms[e * nq..(e + 1) * nq];
            if we <= 0.0 || skip.get(e) == Some(&true) {
                row.iter_mut().for_each(|t| *t = f32::NEG_INFINITY);
                continue;
            }
            let p = &self.p_inv[e * dy * dy..(e + 1) * dy * dy];
            let mut bb = 0.0;
            for t in 0..dy {
                let mut s = 0.0;
                for q in 0..dy {
                    s += p[t * dy + q] * (sc.m[c * dy + q] - sc.m[e * dy + q]);
                }
                b[t] = s as f32;
                bb += s * s;
            }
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

    /// The correction that narrow component q brings to the other sources (see
    /// NARROW_MARGIN): Σ_{c not narrow} w_c ∫ N_c (H − H̄) · N_q / Σ_narrow N_n over q's ball,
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

    /// JS by plain Monte Carlo, as in the study.
    fn js_mc(&self, sc: &mut Scratch, n: usize, seed: u64) -> f64 {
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
    fn js_mc_entropy(&self, sc: &mut Scratch, n: usize, seed: u64) -> f64 {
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
fn binary_entropy_logit(d: f64) -> f64 {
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

/// Sources lighter than this keep their values of the level before (6 nodes; 4 where a
/// crossing slab skips it, `SLAB_RATIO`) at the quasi-Monte Carlo level: each changes the
/// result by at most ½·w times its error there (a fraction of ln 2); against refining every
/// source, at most 8.3e-5 nats on the 98,119 frames of generated traffic (measured when the
/// last level was a 16-node tensor rule, with a 20-node level after it), and the large rule
/// costs a fraction of what it would over every source.
const REFINE_WEIGHT: f64 = 1e-3;

/// Points of the quasi-Monte Carlo level, the last of the refinement (only the sources of
/// weight ≥ REFINE_WEIGHT). See `JsMethod::Quadrature`.
const QMC_NODES: usize = 2048;

/// The Owen scramble of the quasi-Monte Carlo level's Sobol points (any fixed value: the
/// nodes are part of the model's layout, the same on every run).
const QMC_SEED: u32 = 0x5eed;

/// A component e is *thin* in a component c's frame when one of its standard deviations there
/// (the generalised eigenvalues of Σ_e against Σ_c) is under this fraction of c's. Where such
/// an e that is not narrow (NARROW_MARGIN: a slab, narrow in some directions only) weighs
/// SLAB_WEIGHT and lies within NARROW_COVER of a source c of weight SLAB_SOURCE, its thin
/// feature in c's integrand is under-resolved by the tensor rules, which converge on values
/// off by up to 2x the bound there (on the K = 6 model of generated traffic, whose broad
/// components are slabs at different orientations: one in the other's frame has standard
/// deviations 0.17–0.35 of its own); the frame goes from the first level straight to the
/// quasi-Monte Carlo one. There (1 in 10 of its frames, 9,812) it took the frames over the
/// bound from 1 (1.02x, the quasi-Monte Carlo level alone) to 0, worst 0.50x; of 3,001 of
/// those frames it sent 22 on, and about 1 % reached the last level in all. On every one of
/// its 98,119 frames (with SLAB_WEIGHT 0.004): 0 over the bound, worst 0.70x.
const SLAB_RATIO: f64 = 0.4;

/// See SLAB_RATIO. At 0.01, one of the 98,119 frames of that model (a g source of weight 0.25
/// with an f slab of weight 0.005 in its integrand, the rest of the mass in narrow components)
/// stopped at 6 nodes on 0.08008 against 0.07794 (quasi-Monte Carlo with 2^16 points; 1.04x
/// the bound); at 0.004 it goes on to 0.07845 (0.25x), at no measurable cost in speed.
const SLAB_WEIGHT: f64 = 0.004;

/// See SLAB_RATIO.
const SLAB_SOURCE: f64 = 0.01;

/// Two successive levels that agree end the refinement only if the forms at the finer one
/// are within this many tolerances of each other.
const CONVERGED_FORMS: f64 = 4.0;

/// Above this JS (nats) the first quadrature level is always checked against the next.
const HIGH_JS: f64 = std::f64::consts::LN_2 / 2.0;

/// A component q is *narrow* when its log-normaliser exceeds that of another component s
/// (of either mixture, both of weight ≥ SKIP_SOURCE) by more than this many nats (q's volume
/// under e^-2.5 = 1/12 of s's) and q's mean lies within NARROW_COVER of s. Where w_q N_q meets
/// the rest of the mixtures it puts a thin shell into the integrand H of the broad sources
/// (several of q's standard deviations out, thinner than the broad sources' node spacing, and
/// beyond q's own nodes), which no tensor rule of a practical order resolves: on models of
/// generated traffic the 4- to 16-node rules converged to values 10 % off.
///
/// The split: with H̄ the integrand of the mixtures without the narrow components,
/// ∫ N_c H = ∫ N_c H̄ + ∫ N_c (H − H̄) for every other source c. The first is smooth and
/// integrated at c's nodes; the second vanishes away from the narrow components (where they
/// are negligible against the rest) and is integrated over a ball of radius BALL_RADIUS in
/// each narrow component's whitened coordinates (radial Gauss–Legendre × Lebedev's 14
/// directions), shared between overlapping balls by N_q / Σ_narrow N_n (a partition of unity).
/// The narrow components' own integrals use the whole H at their own nodes. The split is exact;
/// only the rules are approximate. On the K = 4 model of the accuracy test
/// (`tests/intensity.rs`) it took the frames over the bound from 21 (with the crossing of
/// broad components onto narrow mixtures that it replaced; 203 with neither) to 0, worst
/// 0.50x; on the K = 6 model of 10 minutes of generated traffic from 95 to 22 of 9,812 (1 in
/// 10; 23 with the balls shared, MERGE_SD), worst 6.7x to 4.2x (3, worst 1.85x, with the
/// refinement's jump from 6 to 16 nodes, see `JsMethod::Quadrature`; 0, worst 0.50x, with a
/// quasi-Monte Carlo last level instead and the crossing-slab trigger, `SLAB_RATIO`). Those 3
/// have components narrow in one direction only (slabs), which this test of volumes does not
/// take out; there
/// the tensor rules converge slowly and not monotonically, and both forms can agree on a
/// wrong value (the worst frame before the jump: 0.5246 at 8 nodes with the forms 1e-4 apart, plain rules
/// 0.5242, 0.5005, 0.4919 at 8, 16, 20 nodes, Monte Carlo with 4·10⁶ draws 0.4841), so the
/// refinement check does not see them. Where the forms still disagreed after 16 and 20 nodes
/// (27 of those 9,812 frames, with a 20-node level after the 16), the bounded form, which is
/// reported, was over the bound on 3 against 4·10⁶-draw Monte Carlo, the mean of the two
/// forms on 11, the Hershey–Olsen form on 24. The
/// real highD pairs have no narrow component (same results, same speed).
const NARROW_MARGIN: f64 = 2.5;

/// Squared Mahalanobis distance (under the broad component s) within which a narrow
/// component's mean counts as lying in s (6 standard deviations).
const NARROW_COVER: f64 = 36.0;

/// Narrow components whose standard deviations agree within this factor in every direction
/// (`MixtureScorer::compare_covariances`) and whose means lie within MERGE_D2 of each other
/// share one ball.
const MERGE_SD: f64 = 1.5;

/// Squared Mahalanobis distance (under the ball's owner) within which narrow components of
/// alike covariances share a ball.
const MERGE_D2: f64 = 1.0;

/// Radius of the ball around a narrow component, in its standard deviations: at 7 its density
/// is e^-24.5 of its peak, far below the rest of the mixtures for any narrow component.
const BALL_RADIUS: f64 = 7.0;

/// Gauss–Legendre points in the ball's radius: 6 × 14 = 84 nodes. On the 75 frames of the
/// generated-traffic model that the split brought within the bound, a NumPy prototype's errors
/// were mean 0.08, max 0.32 of the bound with this rule, against 0.10 and 0.34 with 8 × 26
/// nodes (16 radial points changed no frame by more than 0.2 of the bound); 4 × 14 gave a max
/// of 1.1, 6 directions 0.51.
const BALL_RADIAL: usize = 6;

/// Sources (components of f or g) lighter than this are not integrated (see
/// `js_quadrature_body`).
const SKIP_SOURCE: f64 = 2e-5;

/// The builds of the quadrature's node loops: the same Rust code compiled for the baseline
/// target (SSE2 on x86-64), for AVX2 and for AVX-512, chosen at run time. No fused
/// multiply-adds are used (Rust does not contract `a * b + c`) and the node sums keep their
/// eight partial sums whatever the vector width, so all builds give the same bits (tested).
/// `CF_SCAN_SIMD=baseline|avx2|avx512` picks a narrower build than the CPU allows (for
/// benchmarks); a wider one than the CPU has is never used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// The target's baseline (SSE2 on x86-64: 4 nodes per instruction).
    Baseline,
    /// AVX2: 8 nodes per instruction.
    Avx2,
    /// AVX-512 (F, VL, DQ): 16 nodes per instruction.
    Avx512,
}

impl Simd {
    /// The widest build this CPU runs, capped by `CF_SCAN_SIMD`.
    pub fn detect() -> Simd {
        let cap = match std::env::var("CF_SCAN_SIMD").as_deref() {
            Ok("baseline") | Ok("sse2") => Simd::Baseline,
            Ok("avx2") => Simd::Avx2,
            _ => Simd::Avx512,
        };
        Simd::supported()
            .into_iter()
            .rfind(|s| *s as u8 <= cap as u8)
            .unwrap_or(Simd::Baseline)
    }

    /// The builds this CPU can run, narrowest first.
    pub fn supported() -> Vec<Simd> {
        let mut v = vec![Simd::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Simd::Avx2);
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                {
                    v.push(Simd::Avx512);
                }
            }
        }
        v
    }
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
    use super::*;

    /// The JS of 3-D mixtures f (covariances `cf`, weights `wf`, means `mf`) and g under a
    /// method.
    fn js_3d<'a>(
        cf: &'a [Vec<f64>],
        cg: &'a [Vec<f64>],
        wf: &'a [f64],
        mf: &'a [f64],
        wg: &'a [f64],
        mg: &'a [f64],
    ) -> impl FnMut(JsMethod) -> f64 + 'a {
        let which = Which {
            js: true,
            w2: false,
        };
        let mut sc = Scratch::default();
        move |m| {
            MixtureScorer::new(cf, cg, 3, m)
                .unwrap()
                .score(wf, mf, wg, mg, which, 3, &mut sc)
                .js
        }
    }

    /// Bounded Monte Carlo, standard deviation ≤ 3.5e-4 nats.
    const REFERENCE_MC: JsMethod = JsMethod::MonteCarloEntropy {
        samples: 1_000_000,
        seed: 5,
    };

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

    #[test]
    fn crossing_slabs_go_to_the_quasi_monte_carlo_level() {
        // Two slabs at different orientations (sd 0.09, 0.34, 0.8 along the axes; sd 0.08,
        // 0.16, 0.9 rotated by Euler xyz 60°, 30°, 45°), as the broad components of the K = 6
        // model of generated traffic, in both mixtures with other weights and means. Neither
        // is narrow (log-normalisers 0.75 nats apart). The tensor rules agree with themselves
        // on a wrong value (a NumPy prototype: 0.1474, 0.1472, 0.1462, 0.1411, 0.1354 at 4, 6,
        // 8, 16, 24 nodes, against 0.12716 by Monte Carlo with 2·10⁶ draws and 0.1271–0.1272
        // with 2,048 scrambled Sobol points under four scrambles). Without the crossing-slab
        // trigger (SLAB_RATIO 0) the default stops at 4 nodes on 0.14743.
        let a = vec![0.0081, 0.0, 0.0, 0.0, 0.1156, 0.0, 0.0, 0.0, 0.64];
        let b = vec![
            0.506_890_081_682_128_3,
            -0.276_837_5,
            0.273_917_352_388_675_2,
            -0.276_837_5,
            0.167_234_918_317_871_46,
            -0.142_073_566_983_370_6,
            0.273_917_352_388_675_2,
            -0.142_073_566_983_370_6,
            0.167_875,
        ];
        let (cf, cg) = (vec![a.clone(), b.clone()], vec![a, b]);
        let (wf, wg) = ([0.6, 0.4], [0.3, 0.7]);
        let mf = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
        let mg = [0.05, 0.1, 0.0, 0.0, 0.05, 0.1];
        let mut js = js_3d(&cf, &cg, &wf, &mf, &wg, &mg);
        let reference = js(REFERENCE_MC);
        let default = js(JsMethod::default());
        let bound = audit::js_bound(reference);
        assert!(
            (reference - 0.12716).abs() < 1.5e-3,
            "reference {reference}"
        );
        for nodes in [6, 16] {
            let tensor = js(JsMethod::Quadrature {
                nodes,
                adaptive: false,
            });
            eprintln!("{nodes} nodes: {tensor:.5}");
            assert!(
                (tensor - reference).abs() > bound,
                "{tensor} vs {reference}"
            );
        }
        // The audit's second rule (`audit::AUDIT_QMC_POINTS`) sees the crossing too.
        let qmc = js(JsMethod::QuasiMonteCarlo {
            points: audit::AUDIT_QMC_POINTS,
            seed: 11,
        });
        assert!(
            (qmc - reference).abs() < 0.25 * bound,
            "{qmc} vs {reference}"
        );
        eprintln!("reference {reference:.5}, default {default:.5}, quasi-MC {qmc:.5}");
        assert!(
            (default - reference).abs() < 0.25 * bound,
            "{default} vs {reference}"
        );
    }

    #[test]
    fn vector_and_baseline_builds_agree_bit_for_bit() {
        // Random 3-D mixtures (K = 4) with fixed covariances, one of f's components narrow
        // (NARROW_MARGIN); the AVX2 and AVX-512 builds (where the CPU has them) against the
        // baseline build of the same code.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut cov = |s: f64| {
            let a: Vec<f64> = (0..9).map(|_| rng.random::<f64>() - 0.5).collect();
            let mut c = vec![0.0; 9];
            for i in 0..3 {
                for j in 0..3 {
                    c[i * 3 + j] = (0..3).map(|k| a[i * 3 + k] * a[j * 3 + k]).sum::<f64>()
                        + if i == j { s } else { 0.0 };
                }
            }
            c
        };
        let mut cf: Vec<Vec<f64>> = (0..4).map(|i| cov(0.05 * (i + 1) as f64)).collect();
        cf[0].iter_mut().for_each(|v| *v *= 0.004);
        let cg: Vec<Vec<f64>> = (0..4).map(|i| cov(0.2 / (i + 1) as f64)).collect();
        let mut base = MixtureScorer::new(&cf, &cg, 3, JsMethod::default()).unwrap();
        base.simd = Simd::Baseline;
        let builds: Vec<MixtureScorer> = Simd::supported()
            .into_iter()
            .skip(1)
            .map(|simd| MixtureScorer {
                simd,
                ..base.clone()
            })
            .collect();
        eprintln!(
            "builds checked against the baseline: {:?}",
            Simd::supported()
        );
        let mut sc = Scratch::default();
        let which = Which {
            js: true,
            w2: false,
        };
        let mut with_narrow = 0;
        for _ in 0..200 {
            let w = |rng: &mut Xoshiro256PlusPlus| {
                let v: Vec<f64> = (0..4).map(|_| rng.random::<f64>().powi(3) + 1e-9).collect();
                let t: f64 = v.iter().sum();
                v.into_iter().map(|x| x / t).collect::<Vec<f64>>()
            };
            let (wf, wg) = (w(&mut rng), w(&mut rng));
            let mf: Vec<f64> = (0..12).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            let mg: Vec<f64> = (0..12).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            let b = base.score(&wf, &mf, &wg, &mg, which, 0, &mut sc).js;
            with_narrow += sc.narrow.contains(&true) as usize;
            for fast in &builds {
                let a = fast.score(&wf, &mf, &wg, &mg, which, 0, &mut sc).js;
                assert_eq!(a.to_bits(), b.to_bits(), "{:?}: {a} vs {b}", fast.simd);
            }
            assert!((0.0..=std::f64::consts::LN_2).contains(&b));
        }
        assert!(
            with_narrow > 50,
            "{with_narrow} of 200 frames had a narrow component"
        );
    }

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
