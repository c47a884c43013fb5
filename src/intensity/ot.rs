//! Exact optimal transport between two small discrete distributions: the transportation
//! simplex (the last solve's optimal basis as the start where it is still feasible, else the
//! northwest corner; MODI potentials, cycle pivots).
//!
//! Written by hand because the per-frame problem is tiny (K×K, K ≈ 4–12) and must be solved
//! ~10⁵ times a second without allocation; the Rust LP crates are general-purpose solvers that
//! allocate per call and are far slower at this size, and Sinkhorn would not be exact.

/// Reusable buffers for [`Emd::solve`].
#[derive(Debug, Clone, Default)]
pub struct Emd {
    basis: Vec<(usize, usize)>,
    flow: Vec<f64>,
    is_basic: Vec<bool>,
    u: Vec<f64>,
    v: Vec<f64>,
    known: Vec<bool>,
    adj: Vec<Vec<usize>>,
    parent: Vec<usize>,
    queue: Vec<usize>,
    ra: Vec<f64>,
    rb: Vec<f64>,
    pivots: usize,
    /// The shape (m, n) of the last solve whose basis is kept for the next (`forget` clears).
    warm: Option<(usize, usize)>,
    /// Scratch of `tree_flows`: the nodes' degrees in the basis tree and their residuals.
    degree: Vec<usize>,
    residual: Vec<f64>,
    dense: Vec<f64>,
}

impl Emd {
    /// Minimum of Σ P_ij c_ij over P ≥ 0 with row sums `a` and column sums `b` (`cost` is
    /// row-major m×n). `b` is rescaled to the total of `a` (they agree up to rounding).
    pub fn solve(&mut self, a: &[f64], b: &[f64], cost: &[f64]) -> f64 {
        let (m, n) = (a.len(), b.len());
        debug_assert_eq!(cost.len(), m * n);
        let sa: f64 = a.iter().sum();
        let sb: f64 = b.iter().sum();
        self.ra.clear();
        self.ra.extend_from_slice(a);
        self.rb.clear();
        self.rb.extend(b.iter().map(|x| x * sa / sb));
        // Warm start: the optimal basis of the last solve of this shape, where its tree's flows
        // for these marginals are feasible (consecutive frames of a pair move the weights and
        // means a little, so it is mostly still optimal and no pivot follows); else the
        // northwest corner.
        let warm = self.warm == Some((m, n)) && self.tree_flows(m, n, sa);
        if !warm {
            self.northwest(m, n);
        }
        let scale = cost.iter().fold(0.0f64, |s, c| s.max(c.abs())).max(1e-300);
        self.pivots = 0;
        let max_pivots = 50 * (m * n).max(4);
        while self.pivots < max_pivots {
            self.potentials(m, n, cost);
            // Entering cell: most negative reduced cost.
            let mut best = (usize::MAX, -1e-13 * scale);
            for i in 0..m {
                for j in 0..n {
                    if !self.is_basic[i * n + j] {
                        let r = cost[i * n + j] - self.u[i] - self.v[j];
                        if r < best.1 {
                            best = (i * n + j, r);
                        }
                    }
                }
            }
            if best.0 == usize::MAX {
                break;
            }
            self.pivot(best.0 / n, best.0 % n, m, n);
            self.pivots += 1;
        }
        self.warm = Some((m, n));
        // The value from the final basis alone, whatever the path to it: the tree's flows
        // solved again from the marginals, summed in the order of the cells. So a frame gets
        // the same bits however warm the start was (but where the optimum is degenerate and
        // the path ends at another optimal basis).
        // (A warm start without pivots has them already.)
        let solved = warm && self.pivots == 0;
        if !solved && !self.tree_flows(m, n, sa) {
            // Rounding left a flow below 0 at an optimal basis: the pivots' flows stand.
            self.flow.iter_mut().for_each(|x| *x = x.max(0.0));
        }
        self.dense.clear();
        self.dense.resize(m * n, 0.0);
        for (&(i, j), &x) in self.basis.iter().zip(&self.flow) {
            self.dense[i * n + j] = x;
        }
        self.dense.iter().zip(cost).map(|(x, c)| x * c).sum()
    }

    /// Forgets the basis kept for a warm start: the next solve starts from the northwest
    /// corner (a new pair, so that its scores do not depend on the pair scored before).
    pub fn forget(&mut self) {
        self.warm = None;
    }

    /// Northwest corner: m + n − 1 basic cells forming a spanning tree, with their flows
    /// (`self.ra` and `self.rb` kept: what is left of them in `self.residual`).
    fn northwest(&mut self, m: usize, n: usize) {
        self.basis.clear();
        self.flow.clear();
        self.is_basic.clear();
        self.is_basic.resize(m * n, false);
        self.residual.clear();
        self.residual.extend_from_slice(&self.ra);
        self.residual.extend_from_slice(&self.rb);
        let (mut i, mut j) = (0, 0);
        loop {
            let x = self.residual[i].min(self.residual[m + j]).max(0.0);
            self.basis.push((i, j));
            self.flow.push(x);
            self.is_basic[i * n + j] = true;
            self.residual[i] -= x;
            self.residual[m + j] -= x;
            if i == m - 1 && j == n - 1 {
                break;
            }
            if j == n - 1 || (i < m - 1 && self.residual[i] <= self.residual[m + j]) {
                i += 1;
            } else {
                j += 1;
            }
        }
    }

    /// The flows of the basis tree (`self.basis`) for the marginals in `self.ra` and
    /// `self.rb` (totals `total`), by eliminating leaves in the order of their index: a
    /// tree's flows are unique. Whether they are feasible (none below −1e-14 of the total;
    /// the small negatives of rounding set to 0). Leaves `self.ra` and `self.rb` as they
    /// were.
    fn tree_flows(&mut self, m: usize, n: usize, total: f64) -> bool {
        if self.basis.len() != m + n - 1 {
            return false;
        }
        self.build_adjacency(m, n);
        self.degree.clear();
        self.degree
            .extend(self.adj[..m + n].iter().map(|a| a.len()));
        self.residual.clear();
        self.residual.extend_from_slice(&self.ra);
        self.residual.extend_from_slice(&self.rb);
        self.known.clear();
        self.known.resize(self.basis.len(), false); // edges solved
        for _ in 0..self.basis.len() {
            let Some(leaf) = (0..m + n).find(|&v| self.degree[v] == 1) else {
                return false; // not a tree
            };
            let Some(&e) = self.adj[leaf].iter().find(|&&e| !self.known[e]) else {
                return false;
            };
            let (i, j) = self.basis[e];
            let other = if leaf < m { m + j } else { i };
            let x = self.residual[leaf];
            self.flow[e] = x;
            self.known[e] = true;
            self.residual[leaf] = 0.0;
            self.residual[other] -= x;
            self.degree[leaf] = 0;
            self.degree[other] -= 1;
        }
        let floor = -1e-14 * total.abs().max(f64::MIN_POSITIVE);
        if self.flow.iter().any(|&x| x < floor || !x.is_finite()) {
            return false;
        }
        self.flow.iter_mut().for_each(|x| *x = x.max(0.0));
        true
    }

    /// Dual potentials (u, v) of the current basis, u_0 = 0.
    fn potentials(&mut self, m: usize, n: usize, cost: &[f64]) {
        self.build_adjacency(m, n);
        self.u.clear();
        self.u.resize(m, 0.0);
        self.v.clear();
        self.v.resize(n, 0.0);
        self.known.clear();
        self.known.resize(m + n, false);
        self.known[0] = true;
        self.queue.clear();
        self.queue.push(0);
        let mut head = 0;
        while head < self.queue.len() {
            let node = self.queue[head];
            head += 1;
            for &e in &self.adj[node] {
                let (i, j) = self.basis[e];
                let other = if node < m { m + j } else { i };
                if self.known[other] {
                    continue;
                }
                if other >= m {
                    self.v[j] = cost[i * n + j] - self.u[i];
                } else {
                    self.u[i] = cost[i * n + j] - self.v[j];
                }
                self.known[other] = true;
                self.queue.push(other);
            }
        }
    }

    fn build_adjacency(&mut self, m: usize, n: usize) {
        self.adj.resize_with(m + n, Vec::new);
        for a in &mut self.adj[..m + n] {
            a.clear();
        }
        for (e, &(i, j)) in self.basis.iter().enumerate() {
            self.adj[i].push(e);
            self.adj[m + j].push(e);
        }
    }

    /// Brings cell (i, j) into the basis along its cycle and drops a blocking cell. Uses the
    /// adjacency that [`Emd::potentials`] just built for the same basis.
    fn pivot(&mut self, i: usize, j: usize, m: usize, n: usize) {
        // Tree path from column node j to row node i.
        self.parent.clear();
        self.parent.resize(m + n, usize::MAX);
        let start = m + j;
        self.queue.clear();
        self.queue.push(start);
        self.known.clear();
        self.known.resize(m + n, false);
        self.known[start] = true;
        let mut head = 0;
        while head < self.queue.len() {
            let node = self.queue[head];
            head += 1;
            if node == i {
                break;
            }
            for &e in &self.adj[node] {
                let (bi, bj) = self.basis[e];
                let other = if node < m { m + bj } else { bi };
                if !self.known[other] {
                    self.known[other] = true;
                    self.parent[other] = e;
                    self.queue.push(other);
                }
            }
        }
        // Walk back from row i to column j along the tree.
        let mut path: Vec<usize> = Vec::with_capacity(m + n);
        let mut node = i;
        while node != start {
            let e = self.parent[node];
            path.push(e);
            let (bi, bj) = self.basis[e];
            node = if node < m { m + bj } else { bi };
        }
        // path[0] shares row i with the entering cell: it gets −; then alternate.
        let mut theta = f64::INFINITY;
        let mut leave = usize::MAX;
        for (k, &e) in path.iter().enumerate() {
            if k % 2 == 0 && self.flow[e] < theta {
                theta = self.flow[e];
                leave = e;
            }
        }
        for (k, &e) in path.iter().enumerate() {
            if k % 2 == 0 {
                self.flow[e] -= theta;
            } else {
                self.flow[e] += theta;
            }
        }
        let (li, lj) = self.basis[leave];
        self.is_basic[li * n + lj] = false;
        self.basis[leave] = (i, j);
        self.flow[leave] = theta;
        self.is_basic[i * n + j] = true;
    }

    /// Dual potentials of the last solve (for optimality certificates in tests).
    pub fn duals(&self) -> (&[f64], &[f64]) {
        (&self.u, &self.v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn optimal_by_duality_on_random_problems() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let mut emd = Emd::default();
        for trial in 0..500 {
            let m = 1 + trial % 9;
            let n = 1 + (trial / 9) % 9;
            let mut a: Vec<f64> = (0..m).map(|_| rng.random::<f64>() + 1e-3).collect();
            let mut b: Vec<f64> = (0..n).map(|_| rng.random::<f64>() + 1e-3).collect();
            // Some exact ties and zero masses, as mixtures give.
            if trial % 7 == 0 {
                a[0] = 0.0;
                b[n - 1] = 0.0;
                a.push(0.5);
                b.push(0.5);
            }
            let sa: f64 = a.iter().sum();
            let sb: f64 = b.iter().sum();
            a.iter_mut().for_each(|x| *x /= sa);
            b.iter_mut().for_each(|x| *x /= sb);
            let (m, n) = (a.len(), b.len());
            let cost: Vec<f64> = (0..m * n)
                .map(|_| (rng.random::<f64>() * 4.0).floor())
                .collect();
            let primal = emd.solve(&a, &b, &cost);
            let (u, v) = emd.duals();
            let dual: f64 = a.iter().zip(u).map(|(x, y)| x * y).sum::<f64>()
                + b.iter().zip(v).map(|(x, y)| x * y).sum::<f64>();
            assert!(
                (primal - dual).abs() < 1e-12,
                "trial {trial}: {primal} vs {dual}"
            );
            for i in 0..m {
                for j in 0..n {
                    assert!(cost[i * n + j] - u[i] - v[j] > -1e-12, "trial {trial}");
                }
            }
        }
    }

    /// A warm start along a sequence of nearby problems (as the frames of a pair give) ends
    /// at the optimum (duality) with the same bits as a cold start of each problem (the value
    /// is taken from the final basis alone); problems of another shape in between start cold.
    #[test]
    fn warm_starts_give_the_bits_of_cold_starts() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (mut warm, mut cold) = (Emd::default(), Emd::default());
        let k = 6;
        let mut a: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.05).collect();
        let mut b: Vec<f64> = (0..k).map(|_| rng.random::<f64>() + 0.05).collect();
        let mut cost: Vec<f64> = (0..k * k).map(|_| rng.random::<f64>() * 3.0).collect();
        let (mut without_pivots, mut pivots) = (0, 0);
        for step in 0..2000 {
            // Drift, and now and then a jump or a problem of another shape.
            let jump = step % 97 == 0;
            for x in a.iter_mut().chain(b.iter_mut()) {
                *x = (*x * (1.0 + 0.05 * (rng.random::<f64>() - 0.5))).max(1e-4);
                if jump {
                    *x = rng.random::<f64>() + 0.01;
                }
            }
            for c in cost.iter_mut() {
                *c = (*c + 0.02 * (rng.random::<f64>() - 0.5)).max(0.0);
            }
            let (sa, sb): (f64, f64) = (a.iter().sum(), b.iter().sum());
            let an: Vec<f64> = a.iter().map(|x| x / sa).collect();
            let bn: Vec<f64> = b.iter().map(|x| x / sb).collect();
            if step % 89 == 0 {
                let v = warm.solve(&an[..3], &bn, &cost[..3 * k]);
                cold.forget();
                assert_eq!(
                    v.to_bits(),
                    cold.solve(&an[..3], &bn, &cost[..3 * k]).to_bits()
                );
            }
            let v = warm.solve(&an, &bn, &cost);
            without_pivots += usize::from(warm.pivots == 0);
            pivots += warm.pivots;
            cold.forget();
            let want = cold.solve(&an, &bn, &cost);
            assert_eq!(
                v.to_bits(),
                want.to_bits(),
                "step {step}: {v} against {want}"
            );
            let (u, w) = warm.duals();
            let dual: f64 = an.iter().zip(u).map(|(x, y)| x * y).sum::<f64>()
                + bn.iter().zip(w).map(|(x, y)| x * y).sum::<f64>();
            assert!((v - dual).abs() < 1e-12, "step {step}: {v} vs {dual}");
        }
        // Most warm starts need no pivot (a cold start from the northwest corner of 6 × 6
        // rarely does), and far fewer pivots in all.
        eprintln!("{without_pivots} of 2000 solves without a pivot, {pivots} pivots");
        assert!(without_pivots > 1000, "{without_pivots}");
        assert!(pivots < 2000, "{pivots} pivots");
    }

    #[test]
    fn hand_cases() {
        let mut emd = Emd::default();
        // Identity transport is free.
        let c = [0.0, 1.0, 1.0, 0.0];
        assert_eq!(emd.solve(&[0.3, 0.7], &[0.3, 0.7], &c), 0.0);
        // Moving 0.2 of mass across costs 0.2.
        assert!((emd.solve(&[0.5, 0.5], &[0.3, 0.7], &c) - 0.2).abs() < 1e-15);
    }
}
