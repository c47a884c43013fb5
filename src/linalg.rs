//! Small dense linear algebra shared by the mixture fit ([`crate::model`]) and the scorer
//! ([`crate::intensity`]): one Cholesky factorisation and one triangular solve.
//!
//! The factorisation is nalgebra's; what is written here is the row-major layout the hot loops
//! use (a flat lower triangle, no allocation per solve), which nalgebra's types do not give.

use nalgebra::DMatrix;

/// Lower Cholesky factor L of `m` (row-major, n×n, upper part zero) and log det `m`; `None` if
/// `m` is not positive definite.
pub fn chol(m: &DMatrix<f64>) -> Option<(Vec<f64>, f64)> {
    let n = m.nrows();
    let l = nalgebra::Cholesky::new(m.clone())?.l();
    let mut out = vec![0.0; n * n];
    let mut logdet = 0.0;
    for i in 0..n {
        for j in 0..=i {
            out[i * n + j] = l[(i, j)];
        }
        logdet += 2.0 * l[(i, i)].ln();
    }
    Some((out, logdet))
}

/// Solves L z = x − mu by forward substitution (L row-major lower triangular, d×d) into `z`
/// and returns |z|², the squared Mahalanobis distance of `x` from `mu` under L Lᵀ.
#[inline]
pub fn forward_mahalanobis(x: &[f64], mu: &[f64], l: &[f64], z: &mut [f64]) -> f64 {
    let d = x.len();
    let mut q = 0.0;
    for i in 0..d {
        let row = &l[i * d..i * d + i];
        let mut s = x[i] - mu[i];
        for (lij, zj) in row.iter().zip(z.iter()) {
            s -= lij * zj;
        }
        let zi = s / l[i * d + i];
        z[i] = zi;
        q += zi * zi;
    }
    q
}
