//! An independent reference for the transcription's minimum time without obstacles.
//!
//! For a fixed `T` the no-obstacle NLP is linear in `(x, u)`: collocation `D x = T K (u − x)`,
//! pinned end points and boxes. So its exact optimum `T*_N` is the smallest `T` at which that
//! polytope is not empty, found here by bisection on `T` with an LP (clarabel). Nothing of the
//! code under test is used: the differentiation matrix is Trefethen's `cheb` on `[−1, 1]`,
//! written out again below and mapped to the planner's ascending nodes on `[0, 1]`.
#![allow(dead_code)] // each test binary that includes this uses a part of it

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};

/// One axis-separable, obstacle-free minimum-time problem.
#[derive(Debug, Clone)]
pub struct Case {
    pub start: [f64; 3],
    pub goal: [f64; 3],
    pub gains: [f64; 3],
    pub position_box: ([f64; 3], [f64; 3]),
    pub control_box: ([f64; 3], [f64; 3]),
    pub velocity_box: ([f64; 3], [f64; 3]),
    pub initial_speed: Option<[f64; 3]>,
}

impl Case {
    /// A case where the control box binds: u_x ≤ 1.6 with the goal at x = 1.5 and K = 1
    /// (continuous optimum ln 31 ≈ 3.434 s, which no polynomial of finite degree attains, so
    /// `T*_N` moves with N), a faster y axis (K = 2) and a loose velocity box.
    pub fn binding_control_box() -> Self {
        Self {
            start: [-1.5, -1.5, 0.75],
            goal: [1.5, 1.5, 0.75],
            gains: [1.0, 2.0, 1.0],
            position_box: ([-2.0, -2.0, 0.5], [2.0, 2.0, 1.0]),
            control_box: ([-1.6, -1.6, 0.5], [1.6, 1.6, 1.0]),
            velocity_box: ([-10.0, -10.0, -10.0], [10.0, 10.0, 10.0]),
            initial_speed: None,
        }
    }

    /// The case as a scenario TOML (pure time cost, no obstacles) at degree `n`.
    pub fn toml(&self, n: usize) -> String {
        let v = |a: [f64; 3]| format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]);
        let speed = self
            .initial_speed
            .map(|s| format!("initial_speed = {}\n", v(s)))
            .unwrap_or_default();
        format!(
            "name = \"lp-reference\"\nobstacles = []\n\
             [uav]\nstart = {}\ngoal = {}\ngains = {}\n\
             [bounds]\nposition_lower = {}\nposition_upper = {}\n\
             control_lower = {}\ncontrol_upper = {}\n\
             velocity_lower = {}\nvelocity_upper = {}\n{speed}\
             [transcription]\nnodes = {n}\ncost = \"time\"\n\
             [solver]\ntolerance = 1e-10\nmax_time_s = 60.0\n",
            v(self.start),
            v(self.goal),
            v(self.gains),
            v(self.position_box.0),
            v(self.position_box.1),
            v(self.control_box.0),
            v(self.control_box.1),
            v(self.velocity_box.0),
            v(self.velocity_box.1),
        )
    }
}

/// The CGL differentiation matrix of degree `n` for the ascending nodes
/// `τ_i = (1 − cos(π i / n)) / 2` on `[0, 1]`, row-major.
///
/// Trefethen (Spectral Methods in MATLAB, `cheb.m`): on `x_j = cos(π j / n)`,
/// `D_ij = (c_i / c_j) / (x_i − x_j)` with `c = (2, 1, …, 1, 2) · (−1)^j`, and the diagonal makes
/// each row sum to zero. `τ = (1 − x) / 2` keeps the index order and gives `d/dτ = −2 d/dx`.
pub fn differentiation_matrix(n: usize) -> Vec<f64> {
    let m = n + 1;
    let x: Vec<f64> = (0..m)
        .map(|j| (std::f64::consts::PI * j as f64 / n as f64).cos())
        .collect();
    let c: Vec<f64> = (0..m)
        .map(|j| {
            let end = if j == 0 || j == n { 2.0 } else { 1.0 };
            if j % 2 == 0 {
                end
            } else {
                -end
            }
        })
        .collect();
    let mut d = vec![0.0; m * m];
    for i in 0..m {
        let mut row = 0.0;
        for j in 0..m {
            if i != j {
                let v = (c[i] / c[j]) / (x[i] - x[j]);
                d[i * m + j] = v;
                row += v;
            }
        }
        d[i * m + i] = -row;
    }
    d.iter().map(|v| -2.0 * v).collect()
}

/// The smallest box violation `m` that the transcription at degree `n` and duration `t` needs:
/// min m such that collocation and end points hold exactly, the position box holds, and the
/// control and velocity boxes (and the initial-speed bound) hold when widened by `m`. `m ≤ 0`
/// means `t` is feasible.
pub fn box_violation(case: &Case, n: usize, t: f64) -> f64 {
    let m = n + 1;
    let d = differentiation_matrix(n);
    // Variables: x[a][i] at 3i + a, u[a][i] at 3m + 3i + a, the margin at 6m.
    let xi = |i: usize, a: usize| 3 * i + a;
    let ui = |i: usize, a: usize| 3 * m + 3 * i + a;
    let margin = 6 * m;
    let nvar = 6 * m + 1;
    let (mut rows, mut cols, mut vals, mut rhs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    let mut push = |entries: &[(usize, f64)], b: f64, row: &mut usize| {
        for &(c, v) in entries {
            rows.push(*row);
            cols.push(c);
            vals.push(v);
        }
        rhs.push(b);
        *row += 1;
    };
    // Equalities first (zero cone): Σ_j D_ij x_j − t K (u_i − x_i) = 0, x_0 = start, x_N = goal.
    for a in 0..3 {
        let k = case.gains[a];
        for i in 0..m {
            let mut e: Vec<(usize, f64)> = (0..m).map(|j| (xi(j, a), d[i * m + j])).collect();
            e[i].1 += t * k;
            e.push((ui(i, a), -t * k));
            push(&e, 0.0, &mut row);
        }
        push(&[(xi(0, a), 1.0)], case.start[a], &mut row);
        push(&[(xi(n, a), 1.0)], case.goal[a], &mut row);
    }
    let equalities = row;
    // Inequalities `A z ≤ b` (nonnegative cone on b − A z).
    for a in 0..3 {
        let k = case.gains[a];
        for i in 0..m {
            push(
                &[(ui(i, a), 1.0), (margin, -1.0)],
                case.control_box.1[a],
                &mut row,
            );
            push(
                &[(ui(i, a), -1.0), (margin, -1.0)],
                -case.control_box.0[a],
                &mut row,
            );
            let (mut vl, mut vu) = (case.velocity_box.0[a], case.velocity_box.1[a]);
            if let (0, Some(s)) = (i, case.initial_speed) {
                vl = vl.max(-s[a]);
                vu = vu.min(s[a]);
            }
            push(
                &[(ui(i, a), k), (xi(i, a), -k), (margin, -1.0)],
                vu,
                &mut row,
            );
            push(
                &[(ui(i, a), -k), (xi(i, a), k), (margin, -1.0)],
                -vl,
                &mut row,
            );
            if i != 0 && i != n {
                push(&[(xi(i, a), 1.0)], case.position_box.1[a], &mut row);
                push(&[(xi(i, a), -1.0)], -case.position_box.0[a], &mut row);
            }
        }
    }
    // The margin is bounded below so that the LP is bounded.
    push(&[(margin, -1.0)], 10.0, &mut row);
    let a = CscMatrix::new_from_triplets(row, nvar, rows, cols, vals);
    let p = CscMatrix::<f64>::zeros((nvar, nvar));
    let mut q = vec![0.0; nvar];
    q[margin] = 1.0;
    let cones = [ZeroConeT(equalities), NonnegativeConeT(row - equalities)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(500)
        .build()
        .expect("clarabel settings");
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &rhs, &cones, settings).expect("clarabel problem");
    solver.solve();
    let s = &solver.solution;
    assert!(
        matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "LP at N = {n}, T = {t}: {:?}",
        s.status
    );
    s.x[margin]
}

/// `T*_N`: the smallest feasible duration of the transcription at degree `n`, by bisection on
/// the sign of [`box_violation`]. Also checks that no duration in `[T*/2, T*)` on a grid is
/// feasible, so the bracket found the first feasible `T`, not a later one.
pub fn minimum_time(case: &Case, n: usize) -> f64 {
    let (mut lo, mut hi) = (0.05, 200.0);
    assert!(box_violation(case, n, lo) > 0.0, "T = {lo} is feasible");
    assert!(box_violation(case, n, hi) < 0.0, "T = {hi} is infeasible");
    while hi - lo > 1e-10 * hi {
        let mid = 0.5 * (lo + hi);
        if box_violation(case, n, mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    for k in 1..=10 {
        let t = hi * (1.0 - 0.05 * k as f64);
        assert!(
            box_violation(case, n, t) > 0.0,
            "N = {n}: T = {t} below the bisection's T* = {hi} is feasible too"
        );
    }
    hi
}
