//! Chebyshev–Gauss–Lobatto (CGL) nodes on `[0, 1]` and the operators of the pseudospectral
//! transcription (docs/design.md §2): the differentiation matrix of the Lagrange basis,
//! barycentric interpolation of values and derivatives, and Clenshaw–Curtis quadrature weights.
//!
//! The nodes are ascending, `τ_i = (1 − cos(π i / N)) / 2` for `i = 0..=N`, so `τ_0 = 0` and
//! `τ_N = 1` exactly. The paper writes `cos(π k / n)` on `[−1, 1]`, i.e. the same set in descending
//! order; every operator here uses the ascending order consistently.

use std::f64::consts::PI;

use thiserror::Error;

/// Smallest supported polynomial degree `N` (three nodes).
pub const MIN_DEGREE: usize = 2;

/// Errors of [`Cgl::new`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CglError {
    /// The degree is below [`MIN_DEGREE`].
    #[error("CGL degree N = {0} is too small: N must be at least {MIN_DEGREE}")]
    DegreeTooSmall(usize),
}

/// The polynomial degree `N` of a CGL transcription: every phase has `N + 1` nodes
/// `τ_0 … τ_N`, and the state and control are polynomials of degree `N`.
///
/// Degree and node count differ by one, and mixing them up once made every `nodes = N` scenario
/// solve degree `N + 1`. So the planner takes a `Degree`, and the two constructors say which of
/// the two numbers they are given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Degree(usize);

impl Degree {
    /// The degree `n` (`n + 1` nodes).
    ///
    /// # Errors
    /// [`CglError::DegreeTooSmall`] if `n < MIN_DEGREE`.
    pub fn new(n: usize) -> Result<Self, CglError> {
        if n < MIN_DEGREE {
            return Err(CglError::DegreeTooSmall(n));
        }
        Ok(Self(n))
    }

    /// The degree of a transcription with `count` nodes per phase, `count − 1`.
    ///
    /// # Errors
    /// [`CglError::DegreeTooSmall`] if `count < MIN_DEGREE + 1`.
    pub fn from_node_count(count: usize) -> Result<Self, CglError> {
        Self::new(count.saturating_sub(1))
    }

    /// `N`.
    pub fn get(self) -> usize {
        self.0
    }

    /// The number of nodes per phase, `N + 1`.
    pub fn node_count(self) -> usize {
        self.0 + 1
    }
}

impl std::fmt::Display for Degree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// CGL nodes of degree `N` on `[0, 1]` with their differentiation matrix, barycentric weights and
/// Clenshaw–Curtis quadrature weights (all computed once in [`Cgl::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Cgl {
    n: usize,
    nodes: Vec<f64>,
    /// Row-major `(N+1) × (N+1)`.
    diff: Vec<f64>,
    bary: Vec<f64>,
    quad: Vec<f64>,
}

/// `τ_i − τ_j` computed without cancellation:
/// `(cos(πj/N) − cos(πi/N)) / 2 = sin(π(i+j)/(2N)) · sin(π(i−j)/(2N))`.
fn node_difference(n: usize, i: usize, j: usize) -> f64 {
    let two_n = 2.0 * n as f64;
    let sum = (i + j) as f64;
    let diff = i as f64 - j as f64;
    (PI * sum / two_n).sin() * (PI * diff / two_n).sin()
}

/// The CGL node `τ_i = (1 − cos(π i / N)) / 2` of degree `n`, computed as `sin²(π i / (2N))`,
/// mirrored so that the set is exactly symmetric about ½ and `τ_0 = 0`, `τ_N = 1` (and
/// `τ_{N/2} = ½` for even N) hold exactly. [`Cgl::nodes`] holds the same values.
///
/// # Panics
/// If `i > n` or `n == 0`.
pub fn node(n: usize, i: usize) -> f64 {
    assert!(n > 0 && i <= n, "CGL node index out of range");
    if 2 * i == n {
        0.5
    } else if 2 * i < n {
        let s = (PI * i as f64 / (2.0 * n as f64)).sin();
        s * s
    } else {
        let s = (PI * (n - i) as f64 / (2.0 * n as f64)).sin();
        1.0 - s * s
    }
}

impl Cgl {
    /// Builds the CGL nodes and operators of degree `n` (`n + 1` nodes).
    ///
    /// # Errors
    /// [`CglError::DegreeTooSmall`] if `n < 2`.
    pub fn new(n: usize) -> Result<Cgl, CglError> {
        if n < MIN_DEGREE {
            return Err(CglError::DegreeTooSmall(n));
        }
        let m = n + 1;
        let nodes: Vec<f64> = (0..m).map(|i| node(n, i)).collect();
        let bary: Vec<f64> = (0..m)
            .map(|i| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                if i == 0 || i == n {
                    0.5 * sign
                } else {
                    sign
                }
            })
            .collect();

        // D_ij = (w_j / w_i) / (τ_i − τ_j) for i ≠ j; the diagonal by the negative-sum trick
        // (each row of D annihilates constants), summed from the smallest magnitude up.
        let mut diff = vec![0.0; m * m];
        let mut off_diagonal = Vec::with_capacity(m);
        for i in 0..m {
            off_diagonal.clear();
            for j in 0..m {
                if i != j {
                    let dij = (bary[j] / bary[i]) / node_difference(n, i, j);
                    diff[i * m + j] = dij;
                    off_diagonal.push(dij);
                }
            }
            off_diagonal.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
            diff[i * m + i] = -off_diagonal.iter().sum::<f64>();
        }

        let quad = clenshaw_curtis(n);
        Ok(Cgl {
            n,
            nodes,
            diff,
            bary,
            quad,
        })
    }

    /// The CGL nodes and operators of `degree`.
    pub fn with_degree(degree: Degree) -> Cgl {
        match Cgl::new(degree.get()) {
            Ok(c) => c,
            // A `Degree` is at least MIN_DEGREE by construction, the only error of `new`.
            Err(_) => unreachable!("a Degree is never below MIN_DEGREE"),
        }
    }

    /// The polynomial degree `N` (the number of nodes is `N + 1`).
    pub fn degree(&self) -> usize {
        self.n
    }

    /// Number of nodes, `N + 1`.
    pub fn len(&self) -> usize {
        self.n + 1
    }

    /// Always `false` (there are at least three nodes); present for API symmetry with `len`.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The ascending nodes `τ_0 = 0 < τ_1 < … < τ_N = 1`.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// The differentiation matrix on `[0, 1]`, row-major `(N+1) × (N+1)`:
    /// `(D v)_i = p'(τ_i)` for the degree-`N` interpolant `p` of the values `v` at the nodes.
    /// It equals the classic CGL matrix on `[−1, 1]` (for ascending nodes) times 2.
    pub fn differentiation(&self) -> &[f64] {
        &self.diff
    }

    /// Entry `D_ij` of the differentiation matrix.
    ///
    /// # Panics
    /// If `i` or `j` exceeds `N`.
    pub fn d(&self, i: usize, j: usize) -> f64 {
        assert!(i <= self.n && j <= self.n, "CGL index out of range");
        self.diff[i * (self.n + 1) + j]
    }

    /// Barycentric weights `w_i = (−1)^i`, halved at both ends.
    pub fn barycentric_weights(&self) -> &[f64] {
        &self.bary
    }

    /// Clenshaw–Curtis quadrature weights on `[0, 1]`: `∫₀¹ p(τ) dτ = Σ_i q_i p(τ_i)` exactly for
    /// every polynomial of degree ≤ `N`. They are positive and sum to 1.
    pub fn quadrature_weights(&self) -> &[f64] {
        &self.quad
    }

    /// Barycentric coefficients at `tau`, scaled by `τ − τ_k` for the node `k` nearest to `tau`
    /// (so that none overflows however close `tau` is to a node): calls `f(j, c_j)` with
    /// `c_k = w_k` and `c_j = w_j (τ − τ_k)/(τ − τ_j)`, and returns `Σ_j c_j`. At a node exactly
    /// all other coefficients vanish, so the interpolant takes the node's value exactly.
    fn coefficients(&self, tau: f64, mut f: impl FnMut(usize, f64)) -> f64 {
        let k = self.nearest(tau);
        let h = tau - self.nodes[k];
        let mut den = 0.0;
        for (j, (&t, &w)) in self.nodes.iter().zip(&self.bary).enumerate() {
            let c = if j == k { w } else { w * (h / (tau - t)) };
            f(j, c);
            den += c;
        }
        den
    }

    /// The node nearest to `tau` by the computed distance `|τ − τ_j|`, the first of equally near
    /// ones: the node a scan of all nodes with `min_by` picks, found by bisection.
    ///
    /// The nodes ascend, and rounding is monotone, so the computed distances do not rise up to
    /// the last node below `tau` and do not fall from the first node at or above it: the nearest
    /// is one of those two, or an earlier node at the same rounded distance (a walk to the left
    /// finds it; ties of that kind take a `tau` far outside `[0, 1]`). NaN gives node 0, as the
    /// scan does. The clearance certificate interpolates at every sample of every plan; the scan
    /// of all 17 nodes at degree 16 was about a third of the coefficients' time.
    fn nearest(&self, tau: f64) -> usize {
        let nodes = &self.nodes;
        let dist = |j: usize| (tau - nodes[j]).abs();
        // `i` is the first node at or above `tau` (0 for NaN: no comparison with it holds).
        let i = nodes.partition_point(|&t| t < tau);
        if i == 0 {
            return 0;
        }
        if i < nodes.len() && dist(i) < dist(i - 1) {
            return i;
        }
        let mut k = i - 1;
        let d = dist(k);
        while k > 0 && dist(k - 1) == d {
            k -= 1;
        }
        k
    }

    /// `Σ_j D_kj v_j`, the derivative of the interpolant at node `k`.
    fn row_dot(&self, k: usize, values: &[f64]) -> f64 {
        let m = self.len();
        self.diff[k * m..(k + 1) * m]
            .iter()
            .zip(values)
            .map(|(d, v)| d * v)
            .sum()
    }

    /// `Σ_j D_kj p_j` per coordinate.
    fn row_dot3(&self, k: usize, points: &[[f64; 3]]) -> [f64; 3] {
        let m = self.len();
        let mut acc = [0.0; 3];
        for (d, p) in self.diff[k * m..(k + 1) * m].iter().zip(points) {
            for a in 0..3 {
                acc[a] += d * p[a];
            }
        }
        acc
    }

    /// Value at `tau` of the degree-`N` interpolant of `values` (one per node), by the
    /// barycentric formula (stable, O(N), no allocation). Exact at the nodes and free of
    /// overflow arbitrarily close to them. `tau` outside `[0, 1]` extrapolates the polynomial.
    ///
    /// # Panics
    /// If `values.len() != N + 1`.
    pub fn interpolate(&self, values: &[f64], tau: f64) -> f64 {
        assert_eq!(values.len(), self.len(), "one value per CGL node expected");
        let mut num = 0.0;
        let den = self.coefficients(tau, |j, c| num += c * values[j]);
        num / den
    }

    /// Derivative `dp/dτ` at `tau` of the degree-`N` interpolant of `values`.
    ///
    /// Computed as the barycentric interpolant of the node derivatives `D v` (the derivative is
    /// a polynomial of degree `N − 1`, so this is exact in exact arithmetic), which stays stable
    /// arbitrarily close to a node and equals `(D v)_k` at node `k`. Cost O(N²), no allocation;
    /// for many evaluations of the same values precompute [`Cgl::derivative_values`] and call
    /// [`Cgl::interpolate`] on them.
    ///
    /// # Panics
    /// If `values.len() != N + 1`.
    pub fn interpolate_derivative(&self, values: &[f64], tau: f64) -> f64 {
        assert_eq!(values.len(), self.len(), "one value per CGL node expected");
        let mut num = 0.0;
        let den = self.coefficients(tau, |j, c| {
            if c != 0.0 {
                num += c * self.row_dot(j, values);
            }
        });
        num / den
    }

    /// The node derivatives `D v` of the interpolant of `values`.
    ///
    /// # Panics
    /// If `values.len() != N + 1`.
    pub fn derivative_values(&self, values: &[f64]) -> Vec<f64> {
        assert_eq!(values.len(), self.len(), "one value per CGL node expected");
        (0..self.len()).map(|k| self.row_dot(k, values)).collect()
    }

    /// [`Cgl::interpolate`] of each coordinate of 3-D points.
    ///
    /// # Panics
    /// If `points.len() != N + 1`.
    // Not inlined: inside the certificate's loop the compiler ran out of registers and kept the
    // denominator's sum on the stack (a store and a load at every node, on the loop's critical
    // path; `perf annotate` of the lab loop, 2026-12-24).
    #[inline(never)]
    pub fn interpolate3(&self, points: &[[f64; 3]], tau: f64) -> [f64; 3] {
        assert_eq!(points.len(), self.len(), "one point per CGL node expected");
        // The coefficients of `Cgl::coefficients` in the same order and the same operations, with
        // the three sums in named locals: through the closure they went to the stack and back at
        // every node (`perf annotate` of the lab loop, 2026-12-24).
        let k = self.nearest(tau);
        let h = tau - self.nodes[k];
        let (mut x, mut y, mut z, mut den) = (0.0, 0.0, 0.0, 0.0);
        for (j, ((&t, &w), p)) in self.nodes.iter().zip(&self.bary).zip(points).enumerate() {
            let c = if j == k { w } else { w * (h / (tau - t)) };
            x += c * p[0];
            y += c * p[1];
            z += c * p[2];
            den += c;
        }
        [x / den, y / den, z / den]
    }

    /// [`Cgl::interpolate_derivative`] of each coordinate of 3-D points.
    ///
    /// # Panics
    /// If `points.len() != N + 1`.
    pub fn interpolate_derivative3(&self, points: &[[f64; 3]], tau: f64) -> [f64; 3] {
        assert_eq!(points.len(), self.len(), "one point per CGL node expected");
        let mut num = [0.0; 3];
        let den = self.coefficients(tau, |j, c| {
            if c != 0.0 {
                let d = self.row_dot3(j, points);
                for a in 0..3 {
                    num[a] += c * d[a];
                }
            }
        });
        num.map(|x| x / den)
    }
}

/// Clenshaw–Curtis weights for the CGL nodes, on `[0, 1]` (half the `[−1, 1]` weights;
/// Trefethen, *Spectral Methods in MATLAB*, `clencurt`). The weights are symmetric, so the
/// ascending order needs no reversal.
fn clenshaw_curtis(n: usize) -> Vec<f64> {
    let nf = n as f64;
    let mut w = vec![0.0; n + 1];
    let even = n & 1 == 0;
    let end = if even {
        1.0 / (nf * nf - 1.0)
    } else {
        1.0 / (nf * nf)
    };
    w[0] = end;
    w[n] = end;
    for (i, wi) in w.iter_mut().enumerate().take(n).skip(1) {
        let theta = PI * i as f64 / nf;
        let mut v = 1.0;
        if even {
            for k in 1..n / 2 {
                let kf = k as f64;
                v -= 2.0 * (2.0 * kf * theta).cos() / (4.0 * kf * kf - 1.0);
            }
            v -= (nf * theta).cos() / (nf * nf - 1.0);
        } else {
            for k in 1..=(n - 1) / 2 {
                let kf = k as f64;
                v -= 2.0 * (2.0 * kf * theta).cos() / (4.0 * kf * kf - 1.0);
            }
        }
        *wi = 2.0 * v / nf;
    }
    // [−1, 1] → [0, 1]
    w.iter_mut().for_each(|x| *x *= 0.5);
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random numbers in [0, 1) (xorshift64*), so tests need no crate.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
            (r >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Chebyshev polynomial `T_k(s)` and its derivative w.r.t. `s` by the recurrence.
    fn cheb(k: usize, s: f64) -> (f64, f64) {
        let (mut t0, mut t1) = (1.0, s);
        let (mut d0, mut d1) = (0.0, 1.0);
        if k == 0 {
            return (1.0, 0.0);
        }
        for _ in 1..k {
            let t2 = 2.0 * s * t1 - t0;
            let d2 = 2.0 * t1 + 2.0 * s * d1 - d0;
            t0 = t1;
            t1 = t2;
            d0 = d1;
            d1 = d2;
        }
        (t1, d1)
    }

    /// Test polynomials of degree k on [0, 1]: the monomial τ^k and the shifted Chebyshev
    /// polynomial T_k(2τ − 1) (value, d/dτ).
    type Poly = Box<dyn Fn(f64) -> (f64, f64)>;

    fn test_polys(k: usize) -> Vec<Poly> {
        vec![
            Box::new(move |t: f64| {
                let v = t.powi(k as i32);
                let d = if k == 0 {
                    0.0
                } else {
                    k as f64 * t.powi(k as i32 - 1)
                };
                (v, d)
            }),
            Box::new(move |t: f64| {
                let (v, d) = cheb(k, 2.0 * t - 1.0);
                (v, 2.0 * d)
            }),
        ]
    }

    #[test]
    fn rejects_small_degree() {
        assert_eq!(Cgl::new(1), Err(CglError::DegreeTooSmall(1)));
        assert_eq!(Cgl::new(0), Err(CglError::DegreeTooSmall(0)));
        assert!(Cgl::new(2).is_ok());
    }

    #[test]
    fn nodes_ascending_symmetric_and_match_formula() {
        for n in [2, 3, 8, 16, 17, 64, 200] {
            let c = Cgl::new(n).unwrap();
            let t = c.nodes();
            assert_eq!(t.len(), n + 1);
            assert_eq!(c.degree(), n);
            assert_eq!(t[0], 0.0);
            assert_eq!(t[n], 1.0);
            for i in 0..=n {
                let expect = (1.0 - (PI * i as f64 / n as f64).cos()) / 2.0;
                assert!((t[i] - expect).abs() < 1e-15, "n={n} i={i}");
                assert!((t[i] + t[n - i] - 1.0).abs() < 1e-15);
                if i > 0 {
                    assert!(t[i] > t[i - 1]);
                }
            }
        }
        // N = 2: {0, 1/2, 1}; N = 4: {0, (1 − √½)/2, 1/2, …}
        let c = Cgl::new(2).unwrap();
        assert_eq!(c.nodes(), &[0.0, 0.5, 1.0]);
        let c = Cgl::new(4).unwrap();
        assert!((c.nodes()[1] - (1.0 - 0.5f64.sqrt()) / 2.0).abs() < 1e-16);
    }

    #[test]
    fn differentiation_matrix_known_entries() {
        // N = 2 on [0, 1] with nodes 0, ½, 1: p = a + bτ + cτ² through the nodes.
        let c = Cgl::new(2).unwrap();
        let expect = [[-3.0, 4.0, -1.0], [-1.0, 0.0, 1.0], [1.0, -4.0, 3.0]];
        for (i, row) in expect.iter().enumerate() {
            for (j, &e) in row.iter().enumerate() {
                assert!((c.d(i, j) - e).abs() < 1e-13, "D[{i}][{j}] = {}", c.d(i, j));
            }
        }
        // Corners: on [−1, 1] ascending, D_00 = −(2N² + 1)/6; times 2 on [0, 1].
        for n in [4, 16, 64] {
            let c = Cgl::new(n).unwrap();
            let nf = n as f64;
            let corner = -(2.0 * nf * nf + 1.0) / 3.0;
            assert!((c.d(0, 0) - corner).abs() < 1e-10 * corner.abs(), "n={n}");
            assert!((c.d(n, n) + corner).abs() < 1e-10 * corner.abs(), "n={n}");
            // D_0N = (1/2)(−1)^N · 2 / (τ_0 − τ_N) · ... = −(−1)^N / 2 on [−1,1] ×2 → −(−1)^N
            let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
            assert!((c.d(0, n) + sign).abs() < 1e-12, "n={n}: {}", c.d(0, n));
        }
        assert_eq!(Cgl::new(3).unwrap().differentiation().len(), 16);
    }

    #[test]
    fn differentiation_exact_for_polynomials_up_to_degree_n() {
        for n in [2, 8, 16, 64] {
            let c = Cgl::new(n).unwrap();
            let m = n + 1;
            for k in 0..=n {
                for p in test_polys(k) {
                    let v: Vec<f64> = c.nodes().iter().map(|&t| p(t).0).collect();
                    let scale = c.nodes().iter().map(|&t| p(t).1.abs()).fold(1.0, f64::max);
                    for i in 0..m {
                        let dv: f64 = (0..m).map(|j| c.d(i, j) * v[j]).sum();
                        let exact = p(c.nodes()[i]).1;
                        assert!(
                            (dv - exact).abs() <= 1e-10 * scale,
                            "n={n} k={k} i={i}: {dv} vs {exact}"
                        );
                    }
                    let dv = c.derivative_values(&v);
                    for (i, &t) in c.nodes().iter().enumerate() {
                        assert!((dv[i] - p(t).1).abs() <= 1e-10 * scale);
                    }
                }
            }
        }
    }

    #[test]
    fn rows_annihilate_constants() {
        for n in [2, 8, 16, 64, 200] {
            let c = Cgl::new(n).unwrap();
            for row in c.differentiation().chunks_exact(n + 1) {
                assert!(row.iter().sum::<f64>().abs() < 1e-9);
            }
        }
    }

    #[test]
    fn interpolation_reproduces_polynomials_at_random_points() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        for n in [2, 8, 16, 64] {
            let c = Cgl::new(n).unwrap();
            for k in 0..=n {
                for p in test_polys(k) {
                    let v: Vec<f64> = c.nodes().iter().map(|&t| p(t).0).collect();
                    let dscale = c.nodes().iter().map(|&t| p(t).1.abs()).fold(1.0, f64::max);
                    for _ in 0..10 {
                        let t = rng.next();
                        let (val, der) = p(t);
                        let got = c.interpolate(&v, t);
                        assert!((got - val).abs() < 1e-12, "n={n} k={k} t={t}");
                        let gd = c.interpolate_derivative(&v, t);
                        assert!((gd - der).abs() < 1e-10 * dscale, "n={n} k={k} t={t}");
                    }
                }
            }
        }
    }

    #[test]
    fn interpolation_is_exact_at_nodes_and_stable_near_them() {
        let c = Cgl::new(16).unwrap();
        // A smooth non-polynomial function: exact at nodes, continuous near them.
        let f = |t: f64| (3.0 * t).sin() + t * t;
        let v: Vec<f64> = c.nodes().iter().map(|&t| f(t)).collect();
        let dv = c.derivative_values(&v);
        for (i, &t) in c.nodes().iter().enumerate() {
            assert_eq!(c.interpolate(&v, t), v[i]);
            assert_eq!(c.interpolate_derivative(&v, t), dv[i]);
            for h in [1e-310, 1e-300, 1e-17, 1e-15, 1e-13, 1e-10, 1e-8] {
                for s in [-1.0, 1.0] {
                    let tt = t + s * h;
                    if tt == t {
                        continue;
                    }
                    let p = c.interpolate(&v, tt);
                    let d = c.interpolate_derivative(&v, tt);
                    assert!(p.is_finite() && d.is_finite());
                    // |p(τ) − p(τ_i)| ≤ |p'| h + rounding
                    assert!((p - v[i]).abs() < 1e-12 + 10.0 * h, "i={i} h={h}");
                    assert!(
                        (d - dv[i]).abs() < 1e-10 + 1e3 * h,
                        "i={i} h={h}: {d} {}",
                        dv[i]
                    );
                }
            }
        }
        // Huge values right next to a node: no overflow (the coefficients are scaled).
        let big: Vec<f64> = v.iter().map(|x| x * 1e300).collect();
        for h in [1e-320, 1e-310, 1e-200] {
            let t = c.nodes()[5] + h;
            let p = c.interpolate(&big, t);
            assert!(
                p.is_finite() && (p / 1e300 - v[5]).abs() < 1e-13,
                "h={h}: {p}"
            );
            let p3 = c.interpolate3(&vec![[1e300, -1e300, 1e300]; 17], t);
            assert!(
                p3.iter().all(|x| (x.abs() / 1e300 - 1.0).abs() < 1e-13),
                "{p3:?}"
            );
        }
        // Spectral accuracy of the interpolant of sin(3τ) + τ² at N = 16.
        for k in 0..50 {
            let t = k as f64 / 49.0 + 0.003;
            assert!((c.interpolate(&v, t) - f(t)).abs() < 1e-11 || t > 1.0);
        }
    }

    /// The node a scan of all nodes picks: the first with the smallest computed distance.
    fn nearest_by_scan(c: &Cgl, tau: f64) -> usize {
        c.nodes()
            .iter()
            .enumerate()
            .min_by(|a, b| (tau - a.1).abs().total_cmp(&(tau - b.1).abs()))
            .map_or(0, |(k, _)| k)
    }

    #[test]
    fn the_nearest_node_is_the_one_a_scan_of_all_nodes_finds() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut ties = 0;
        for n in MIN_DEGREE..=64 {
            let c = Cgl::new(n).unwrap();
            let nodes = c.nodes().to_vec();
            let mut taus = vec![
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                1e300,
                -1e300,
                1e20,
                -1e20,
                -0.0,
                -0.5,
                1.5,
            ];
            for w in nodes.windows(2) {
                let mid = 0.5 * (w[0] + w[1]);
                taus.extend([mid, mid.next_down(), mid.next_up()]);
                // The certificate's samples (`Trajectory::dense_times`, 20 per segment).
                taus.extend((0..20).map(|s| w[0] + (w[1] - w[0]) * s as f64 / 20.0));
            }
            for &t in &nodes {
                taus.extend([t, t.next_down(), t.next_up()]);
            }
            taus.extend((0..200).map(|_| 3.0 * uniform() - 1.0));
            for tau in taus {
                let scan = nearest_by_scan(&c, tau);
                assert_eq!(c.nearest(tau), scan, "degree {n}, tau {tau:e}");
                let d = (tau - nodes[scan]).abs();
                if nodes.iter().filter(|&&t| (tau - t).abs() == d).count() > 1 {
                    ties += 1;
                }
            }
        }
        // Ties (midpoints, and every node at once far away) were among the cases.
        assert!(ties > 100, "only {ties} ties");
    }

    #[test]
    fn interpolate3_is_the_scalar_interpolant_bit_for_bit() {
        for n in [MIN_DEGREE, 8, 16, 33] {
            let c = Cgl::new(n).unwrap();
            let pts: Vec<[f64; 3]> = c
                .nodes()
                .iter()
                .map(|&t| [(3.0 * t).sin(), t * t - 0.3, (t * 2.0).cos()])
                .collect();
            let col = |a: usize| -> Vec<f64> { pts.iter().map(|p| p[a]).collect() };
            for s in 0..=400 {
                let t = -0.1 + 1.2 * s as f64 / 400.0;
                let p = c.interpolate3(&pts, t);
                for (a, &pa) in p.iter().enumerate() {
                    assert_eq!(pa.to_bits(), c.interpolate(&col(a), t).to_bits());
                }
            }
        }
    }

    #[test]
    fn interpolate3_matches_scalar() {
        let c = Cgl::new(8).unwrap();
        let pts: Vec<[f64; 3]> = c
            .nodes()
            .iter()
            .map(|&t| [t, t * t, (t * 2.0).cos()])
            .collect();
        let col = |a: usize| -> Vec<f64> { pts.iter().map(|p| p[a]).collect() };
        for t in [0.0, 0.1234, 0.5, c.nodes()[3], 0.999, 1.0] {
            let p = c.interpolate3(&pts, t);
            let d = c.interpolate_derivative3(&pts, t);
            for a in 0..3 {
                assert!((p[a] - c.interpolate(&col(a), t)).abs() < 1e-14);
                assert!((d[a] - c.interpolate_derivative(&col(a), t)).abs() < 1e-12);
            }
            assert!((d[0] - 1.0).abs() < 1e-12);
            assert!((d[1] - 2.0 * t).abs() < 1e-12);
        }
    }

    #[test]
    fn quadrature_integrates_monomials_exactly() {
        for n in [2, 3, 8, 9, 16, 64, 200] {
            let c = Cgl::new(n).unwrap();
            let q = c.quadrature_weights();
            assert_eq!(q.len(), n + 1);
            assert!((q.iter().sum::<f64>() - 1.0).abs() < 1e-14, "n={n}");
            assert!(q.iter().all(|&w| w > 0.0));
            for i in 0..=n {
                assert!((q[i] - q[n - i]).abs() < 1e-15);
            }
            for k in 0..=n.min(40) {
                let integral: f64 = c
                    .nodes()
                    .iter()
                    .zip(q)
                    .map(|(&t, &w)| w * t.powi(k as i32))
                    .sum();
                let exact = 1.0 / (k as f64 + 1.0);
                assert!((integral - exact).abs() < 1e-14, "n={n} k={k}");
            }
            // shifted Chebyshev polynomials up to degree N: ∫₀¹ T_k(2τ−1) dτ = ½∫ T_k =
            // 1/(1 − k²) for even k, 0 for odd k.
            for k in 0..=n {
                let integral: f64 = c
                    .nodes()
                    .iter()
                    .zip(q)
                    .map(|(&t, &w)| w * cheb(k, 2.0 * t - 1.0).0)
                    .sum();
                let exact = if k % 2 == 1 {
                    0.0
                } else {
                    1.0 / (1.0 - (k * k) as f64)
                };
                assert!((integral - exact).abs() < 1e-13, "n={n} k={k}");
            }
        }
        // N = 2 is Simpson's rule.
        let c = Cgl::new(2).unwrap();
        let q = c.quadrature_weights();
        for (w, e) in q.iter().zip([1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0]) {
            assert!((w - e).abs() < 1e-15);
        }
    }
}
