//! The quadrature rules of the JS estimator, laid out once per model for every pair of
//! components: tensor Gauss–Hermite and scrambled Sobol points.

use super::gauss::{gauss_hermite, sobol_normal};
use super::kernels;
use super::mixture::MixtureScorer;

/// Most Gauss–Hermite nodes per dimension a tensor rule takes.
pub(super) const MAX_NODES: usize = 20;

/// Most Sobol points per component a quasi-Monte Carlo rule takes (the Owen-scrambled
/// sequence of `gauss::sobol_normal` has 2^16).
pub(super) const MAX_POINTS: usize = 1 << 16;

/// Longest future (dimension of f and g) the rules handle: the node loops keep a target's
/// whitened offset in a 4-vector (`quadrature::fill_terms`).
pub(super) const MAX_FUTURE: usize = 4;

/// A rule in standard coordinates, before it is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Rule {
    /// Tensor Gauss–Hermite with `nodes` points per dimension.
    GaussHermite { nodes: usize },
    /// The first `points` Owen-scrambled Sobol points (scramble `seed`) through the normal
    /// quantile, weights 1/points.
    Sobol { points: usize, seed: u32 },
}

/// One rule laid out for every (source component c, target component e):
/// the offsets P_e L_c z_j of the nodes in e's whitened coordinates (SoA by coordinate) and their
/// squared norms, in single precision (see `kernels`), the node count padded to a whole number
/// of vector lanes with zero-weight nodes at the centre.
#[derive(Debug, Clone)]
pub(super) struct Quad {
    pub(super) nq: usize,
    pub(super) qw: Vec<f32>,
    /// The largest norm of a node in standard coordinates (`quadrature::PRUNE`).
    pub(super) radius: f64,
    pub(super) cz: Vec<f32>,
    pub(super) cz2: Vec<f32>,
}

impl MixtureScorer {
    /// `rule` laid out for every (source, target) pair of this mixture's components.
    pub(super) fn lay_out(&self, rule: Rule) -> Quad {
        match rule {
            Rule::GaussHermite { nodes } => self.layout(nodes),
            Rule::Sobol { points, seed } => self.layout_qmc(points, seed),
        }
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

    /// Lays out a rule with nodes `zs` (nq × dy, standard coordinates, padded) and weights
    /// `qw` (0 on padding) for every (source, target) pair.
    pub(super) fn layout_nodes(&self, zs: &[f64], qw: &[f64]) -> Quad {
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
        let radius = zs
            .chunks_exact(dy)
            .zip(qw)
            .filter(|(_, w)| **w > 0.0)
            .map(|(z, _)| z.iter().map(|v| v * v).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        Quad {
            nq,
            radius,
            qw: qw.iter().map(|&w| w as f32).collect(),
            cz,
            cz2,
        }
    }
}
