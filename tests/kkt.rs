//! Ipopt with the built-in KKT solver (the `hsl` crate behind the MA27 interface) against MUMPS:
//! classic test problems, the lab problem of the planner, parallel solves without the lock, and
//! the workspace-growing protocol.
//!
//! The built-in solver's library (`target/<profile>/libhsl.so`) is built by `cargo test` of the
//! workspace (the `hsl` crate is a default member); on its own, build it first with
//! `cargo build -p hsl`, or set `UAVTRAJ_HSL_LIB`.

use ipopt::test_problems::Hs071;
use ipopt::{EvalError, Index, LinearSolver, Options, Problem, Solution, Solver, Start, Status};
use planner::{Budget, Degree, Planner, SolveMode};
use sim::scenario::Scenario;

fn solve_with(linear: LinearSolver, options: Options, problem: &mut dyn Problem) -> Solution {
    let solver = Solver::new(options.with("tol", 1e-10))
        .and_then(|s| s.with_linear_solver(linear))
        .expect("solver");
    solver.solve(problem, Start::Cold, None).expect("solve")
}

/// Solves with MUMPS and with the built-in solver; both must succeed with the same objective.
fn same_answer(
    name: &str,
    make: &dyn Fn() -> Box<dyn Problem>,
    options: Options,
) -> (Solution, Solution) {
    let mumps = solve_with(LinearSolver::Mumps, options.clone(), &mut *make());
    let builtin = solve_with(LinearSolver::Builtin, options, &mut *make());
    assert_eq!(builtin.status, mumps.status, "{name}: status");
    assert!(
        mumps.status.is_success(),
        "{name}: MUMPS status {:?}",
        mumps.status
    );
    let (a, b) = (mumps.stats.objective, builtin.stats.objective);
    assert!(
        (a - b).abs() <= 1e-8 * a.abs().max(1.0),
        "{name}: objective MUMPS {a} vs built-in {b}"
    );
    for (x, y) in mumps.iterate.x.iter().zip(&builtin.iterate.x) {
        assert!(
            (x - y).abs() <= 1e-6 * x.abs().max(1.0),
            "{name}: x {x} vs {y}"
        );
    }
    assert_eq!(builtin.stats.lock_wait, std::time::Duration::ZERO);
    (mumps, builtin)
}

/// Rosenbrock in 2-D with the box `x₁ ≤ 0.5`: optimum on the bound, `(0.5, 0.25)`, `f = 0.25`.
struct Rosenbrock;

impl Problem for Rosenbrock {
    fn num_variables(&self) -> usize {
        2
    }
    fn num_constraints(&self) -> usize {
        0
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], _: &mut [f64], _: &mut [f64]) {
        xl.copy_from_slice(&[-2.0, -2.0]);
        xu.copy_from_slice(&[0.5, 2.0]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[-1.2, 1.0]);
    }
    fn objective(&mut self, x: &[f64], _: bool) -> Result<f64, EvalError> {
        Ok(100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2))
    }
    fn objective_gradient(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = -400.0 * x[0] * (x[1] - x[0] * x[0]) - 2.0 * (1.0 - x[0]);
        g[1] = 200.0 * (x[1] - x[0] * x[0]);
        Ok(())
    }
    fn constraints(&mut self, _: &[f64], _: bool, _: &mut [f64]) -> Result<(), EvalError> {
        Ok(())
    }
    fn jacobian_nonzeros(&self) -> usize {
        0
    }
    fn jacobian_structure(&self, _: &mut [Index], _: &mut [Index]) {}
    fn jacobian_values(&mut self, _: &[f64], _: bool, _: &mut [f64]) -> Result<(), EvalError> {
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        3
    }
    fn hessian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        r.copy_from_slice(&[0, 1, 1]);
        c.copy_from_slice(&[0, 0, 1]);
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        _: bool,
        s: f64,
        _: &[f64],
        _: bool,
        v: &mut [f64],
    ) -> Result<(), EvalError> {
        v[0] = s * (1200.0 * x[0] * x[0] - 400.0 * x[1] + 2.0);
        v[1] = s * (-400.0 * x[0]);
        v[2] = s * 200.0;
        Ok(())
    }
}

/// An equality-constrained convex QP: `min ½ Σ (i+1) xᵢ² − Σ xᵢ` s.t. `A x = b` (two rows),
/// free variables. Its KKT matrix has an unregularized zero block.
struct EqualityQp {
    n: usize,
    /// If true, the second constraint is a multiple of the first (rank-deficient Jacobian: the
    /// KKT matrix is singular until Ipopt regularizes it).
    redundant: bool,
}

impl EqualityQp {
    fn rows(&self) -> [Vec<f64>; 2] {
        let a: Vec<f64> = (0..self.n).map(|i| 1.0 + (i % 3) as f64).collect();
        let b: Vec<f64> = if self.redundant {
            a.iter().map(|v| 2.0 * v).collect()
        } else {
            (0..self.n)
                .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
                .collect()
        };
        [a, b]
    }
    fn rhs(&self) -> [f64; 2] {
        if self.redundant {
            [3.0, 6.0]
        } else {
            [3.0, 0.5]
        }
    }
}

impl Problem for EqualityQp {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        xl.fill(-1e20);
        xu.fill(1e20);
        gl.copy_from_slice(&self.rhs());
        gu.copy_from_slice(&self.rhs());
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(0.0);
    }
    fn objective(&mut self, x: &[f64], _: bool) -> Result<f64, EvalError> {
        Ok(x.iter()
            .enumerate()
            .map(|(i, v)| 0.5 * (i + 1) as f64 * v * v - v)
            .sum())
    }
    fn objective_gradient(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        for (i, (gi, v)) in g.iter_mut().zip(x).enumerate() {
            *gi = (i + 1) as f64 * v - 1.0;
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        for (gk, row) in g.iter_mut().zip(self.rows()) {
            *gk = row.iter().zip(x).map(|(a, v)| a * v).sum();
        }
        Ok(())
    }
    fn jacobian_nonzeros(&self) -> usize {
        2 * self.n
    }
    fn jacobian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        for k in 0..2 * self.n {
            r[k] = (k / self.n) as Index;
            c[k] = (k % self.n) as Index;
        }
    }
    fn jacobian_values(&mut self, _: &[f64], _: bool, v: &mut [f64]) -> Result<(), EvalError> {
        let [a, b] = self.rows();
        v[..self.n].copy_from_slice(&a);
        v[self.n..].copy_from_slice(&b);
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        self.n
    }
    fn hessian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        for i in 0..self.n {
            r[i] = i as Index;
            c[i] = i as Index;
        }
    }
    fn hessian_values(
        &mut self,
        _: &[f64],
        _: bool,
        s: f64,
        _: &[f64],
        _: bool,
        v: &mut [f64],
    ) -> Result<(), EvalError> {
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = s * (i + 1) as f64;
        }
        Ok(())
    }
}

/// `min x₀ + x₁` s.t. `x₀ − x₁ = 0`, `x₀ + x₁ = 2`, free variables: a linear problem whose KKT
/// matrix has an all-zero diagonal, so no 1×1 pivot exists and the dense pivoted factorization
/// (which needs more workspace than the analysis asked for) must take over.
struct ZeroDiagonal;

impl Problem for ZeroDiagonal {
    fn num_variables(&self) -> usize {
        2
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        xl.fill(-1e20);
        xu.fill(1e20);
        gl.copy_from_slice(&[0.0, 2.0]);
        gu.copy_from_slice(&[0.0, 2.0]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[3.0, -1.0]);
    }
    fn objective(&mut self, x: &[f64], _: bool) -> Result<f64, EvalError> {
        Ok(x[0] + x[1])
    }
    fn objective_gradient(&mut self, _: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g.fill(1.0);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = x[0] - x[1];
        g[1] = x[0] + x[1];
        Ok(())
    }
    fn jacobian_nonzeros(&self) -> usize {
        4
    }
    fn jacobian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        r.copy_from_slice(&[0, 0, 1, 1]);
        c.copy_from_slice(&[0, 1, 0, 1]);
    }
    fn jacobian_values(&mut self, _: &[f64], _: bool, v: &mut [f64]) -> Result<(), EvalError> {
        v.copy_from_slice(&[1.0, -1.0, 1.0, 1.0]);
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        0
    }
    fn hessian_values(
        &mut self,
        _: &[f64],
        _: bool,
        _: f64,
        _: &[f64],
        _: bool,
        _: &mut [f64],
    ) -> Result<(), EvalError> {
        Ok(())
    }
}

#[test]
fn hs071_matches_mumps() {
    let (_, b) = same_answer("HS071", &|| Box::new(Hs071), Options::new());
    assert!((b.stats.objective - Hs071::OPTIMUM).abs() < 1e-6);
}

#[test]
fn bounded_rosenbrock_matches_mumps() {
    let (_, b) = same_answer("Rosenbrock", &|| Box::new(Rosenbrock), Options::new());
    assert!(
        (b.stats.objective - 0.25).abs() < 1e-7,
        "{}",
        b.stats.objective
    );
}

#[test]
fn an_equality_constrained_qp_matches_mumps() {
    same_answer(
        "equality QP",
        &|| {
            Box::new(EqualityQp {
                n: 30,
                redundant: false,
            })
        },
        Options::new(),
    );
}

#[test]
fn a_rank_deficient_jacobian_is_regularized_by_ipopt_and_matches_mumps() {
    same_answer(
        "redundant QP",
        &|| {
            Box::new(EqualityQp {
                n: 12,
                redundant: true,
            })
        },
        Options::new(),
    );
}

#[test]
fn a_zero_diagonal_kkt_matrix_matches_mumps() {
    let (_, b) = same_answer("zero diagonal", &|| Box::new(ZeroDiagonal), Options::new());
    assert!((b.stats.objective - 2.0).abs() < 1e-9);
}

#[test]
fn tiny_initial_workspaces_are_grown_by_ipopt_and_the_solve_succeeds() {
    // The smallest factors Ipopt allows (1.0): the analysis's sizes exactly, so the dense
    // fallback of ZeroDiagonal answers -4 and Ipopt must grow LA and call again.
    let tiny = Options::new()
        .with("ma27_liw_init_factor", 1.0)
        .with("ma27_la_init_factor", 1.0)
        .with("ma27_meminc_factor", 1.5);
    let (_, b) = same_answer(
        "zero diagonal, tiny workspace",
        &|| Box::new(ZeroDiagonal),
        tiny.clone(),
    );
    assert!((b.stats.objective - 2.0).abs() < 1e-9);
    same_answer("HS071, tiny workspace", &|| Box::new(Hs071), tiny.clone());
    same_answer(
        "redundant QP, tiny workspace",
        &|| {
            Box::new(EqualityQp {
                n: 12,
                redundant: true,
            })
        },
        tiny,
    );
}

#[test]
fn eight_threads_solve_hs071_at_once_without_the_lock() {
    let solver = Solver::new(Options::new().with("tol", 1e-10))
        .unwrap()
        .with_linear_solver(LinearSolver::Builtin)
        .unwrap();
    let reference = solve_with(LinearSolver::Mumps, Options::new(), &mut Hs071);
    let start = std::sync::Barrier::new(8);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|_| {
                s.spawn(|| {
                    start.wait();
                    (0..20)
                        .map(|_| solver.solve(&mut Hs071, Start::Cold, None).unwrap())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for sol in h.join().unwrap() {
                assert_eq!(sol.status, Status::SolveSucceeded);
                assert_eq!(sol.stats.lock_wait, std::time::Duration::ZERO);
                assert!(
                    (sol.stats.objective - reference.stats.objective).abs()
                        <= 1e-8 * reference.stats.objective
                );
                assert_eq!(sol.stats.iterations, reference.stats.iterations);
            }
        }
    });
}

#[test]
fn the_builtin_solver_is_not_the_default_and_contradictions_are_rejected() {
    let s = Solver::new(Options::new()).unwrap();
    assert_eq!(s.linear_solver(), LinearSolver::Mumps);
    let err = Solver::new(Options::new().with("linear_system_scaling", "mc19"))
        .unwrap()
        .with_linear_solver(LinearSolver::Builtin)
        .unwrap_err();
    assert!(err.to_string().contains("linear_system_scaling"), "{err}");
    let err = Solver::new(Options::new())
        .unwrap()
        .with_linear_solver(LinearSolver::Hsl("/nonexistent/libhsl.so".into()))
        .unwrap_err();
    assert!(
        matches!(err, ipopt::SolveError::LinearSolverUnavailable(_)),
        "{err}"
    );
}

/// A cold solve of `s` with linear solver `l`, under a 30 s CPU cap: the tests below compare
/// answers, not speed, and MUMPS needs most of the default 1 s at N = 32 (it hit the cap once on
/// a busy machine).
fn cold_plan(s: &Scenario, l: &LinearSolver) -> planner::Plan {
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut config = s.solver_config();
    config.max_time_s = 30.0;
    config.extra_options = Options::new().with_linear_solver(l.clone());
    let mut p = Planner::new(
        Degree::new(s.transcription.nodes).expect("degree"),
        data,
        &config,
    )
    .expect("planner");
    // The solver chosen in extra_options is the one used (it once silently lost to the
    // scenario's default, and these comparisons compared MUMPS with itself).
    assert_eq!(&p.linear_solver(), l);
    p.solve(SolveMode::Cold, &Budget::default()).expect("solve")
}

/// A cold solve of `s` with MUMPS and with the built-in solver give the same status,
/// objective (1e-8 relative) and durations.
fn assert_same_answer(what: &str, s: &Scenario) {
    let mut plans = [LinearSolver::Mumps, LinearSolver::Builtin].map(|l| cold_plan(s, &l));
    let [m, b] = &mut plans;
    assert!(m.converged(), "{what}: MUMPS {:?}", m.status);
    assert_eq!(b.status, m.status, "{what}");
    assert!(
        (m.objective - b.objective).abs() <= 1e-8 * m.objective.abs().max(1.0),
        "{what}: objective MUMPS {} vs built-in {}",
        m.objective,
        b.objective
    );
    let (pm, pb) = (&m.trajectory.phases, &b.trajectory.phases);
    assert_eq!(pm.len(), pb.len(), "{what}");
    for (pm, pb) in pm.iter().zip(pb) {
        assert!(
            (pm.duration - pb.duration).abs() < 1e-6 * pm.duration.max(1.0),
            "{what}: phase durations {} vs {}",
            pm.duration,
            pb.duration
        );
    }
}

#[test]
fn the_lab_problem_converges_to_the_mumps_answer() {
    for nodes in [8, 16, 32, 64] {
        let mut s = Scenario::lab();
        s.transcription.nodes = nodes;
        assert_same_answer(&format!("lab, N = {nodes}"), &s);
    }
}

/// Every shipped scenario, the moving obstacle included. (At degree 17, which `nodes = 16` built
/// before issue 13, the moving obstacle's cold solve ran through a region where Ipopt
/// regularized with δ ≈ 1e10 and the two solvers ended in different local minima, T = 8.29 s
/// and 8.58 s; at degree 16 both reach T = 7.98857 s.)
#[test]
fn the_shipped_scenarios_converge_to_the_mumps_answer() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for name in ["two-obstacles", "waypoints", "static", "moving-obstacle"] {
        let s = Scenario::from_file(dir.join(format!("{name}.toml"))).expect("scenario");
        assert_same_answer(name, &s);
    }
}

/// What must repeat exactly between a solve in parallel and the same solve alone.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SolveDigest {
    status: Status,
    iterations: i32,
    objective: f64,
    duration: f64,
}

/// The lab scenario (N = 16, built-in linear solver): a cold solve, then `warm` receding-horizon
/// re-solves 0.1 s apart (start advanced along the plan, obstacle moved on its circle).
fn lab_sequence(warm: usize) -> Vec<SolveDigest> {
    let mut s = Scenario::lab();
    s.transcription.nodes = 16;
    s.solver.linear_solver = planner::planner::LinearSolverKind::Builtin;
    let pred = s.effective_predictor();
    let mut p = s.planner().expect("planner");
    let digest = |plan: &planner::Plan| SolveDigest {
        status: plan.status,
        iterations: plan.total_iterations(),
        objective: plan.objective,
        duration: plan.duration(),
    };
    let mut plan = p.solve(SolveMode::Cold, &Budget::default()).expect("cold");
    assert!(plan.converged(), "cold: {:?}", plan.status);
    let mut out = vec![digest(&plan)];
    for k in 1..=warm {
        let t = 0.1 * k as f64;
        p.set_start(plan.trajectory.position(t), t).expect("start");
        p.set_obstacles(vec![s.prediction_at(0, t, pred)])
            .expect("obstacles");
        let next = p.solve(SolveMode::Warm, &Budget::default()).expect("warm");
        out.push(digest(&next));
        if next.converged() {
            plan = next;
        }
    }
    out
}

#[test]
fn eight_threads_plan_the_lab_at_once_like_one_thread_alone() {
    const WARM: usize = 3;
    let alone = lab_sequence(WARM);
    assert!(alone.iter().all(|d| d.status.is_success()), "{alone:?}");
    let start = std::sync::Barrier::new(8);
    let parallel: Vec<Vec<SolveDigest>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|_| {
                s.spawn(|| {
                    start.wait();
                    lab_sequence(WARM)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-8 * a.abs().max(1.0);
    for (thread, seq) in parallel.iter().enumerate() {
        for (k, (p, a)) in seq.iter().zip(&alone).enumerate() {
            let what = format!("thread {thread}, solve {k}: parallel {p:?} vs alone {a:?}");
            assert_eq!(p.status, a.status, "{what}");
            assert_eq!(p.iterations, a.iterations, "{what}");
            assert!(close(p.objective, a.objective), "{what}");
            assert!(close(p.duration, a.duration), "{what}");
        }
        assert_eq!(seq.len(), alone.len());
    }
}

/// The built-in solver's counters, read through the `ipopt` crate, describe the solve that ran:
/// one analysis per `IpoptSolve`, at least one factorization and one triangular solve per
/// iteration (factorizations rejected by the inertia test get no solve). (`KktCounters` mirrors `hsl::counters::Counters`; a
/// layout mismatch would show here as nonsense counts. This file must not use the `hsl` rlib:
/// linked in, its `ma27*_` would be exported by the test binary and Ipopt would call those
/// instead of `libhsl.so`'s.)
#[test]
fn the_builtin_counters_describe_a_solve() {
    let mut s = Scenario::lab();
    s.transcription.nodes = 8;
    // Loads the library (its counters are readable from then on).
    cold_plan(&s, &LinearSolver::Builtin);
    std::thread::spawn(move || {
        let before = ipopt::builtin_counters().expect("the built-in solver is loaded");
        let plan = cold_plan(&s, &LinearSolver::Builtin);
        let d = ipopt::builtin_counters().unwrap().since(&before);
        let iterations = plan.iterations() as u64;
        assert_eq!(d.analyses, 1, "{d:?}");
        assert!(
            d.factorizations > iterations,
            "{d:?} vs {iterations} iterations"
        );
        assert!(d.solves >= iterations, "{d:?}");
        assert!(d.pivoted <= d.factorizations, "{d:?}");
        assert!(d.factorization_ns > 0 && d.solve_ns > 0, "{d:?}");
    })
    .join()
    .unwrap();
}

/// Solves that do not start warm keep the built-in solver's growth test
/// (`planner::planner::COLD_MA27_PIVTOL`), warm ones do not (`hsl::UNBOUNDED_GROWTH_UP_TO` at
/// Ipopt's default `ma27_pivtol`): the lab's cold solve at N = 16 sends some factorizations to
/// the pivoted path (the growth test fails on them), the same cold solve at `ma27_pivtol` 1e-8
/// none, and the warm re-solve after it none either.
#[test]
fn cold_solves_keep_the_growth_test_and_warm_ones_accept_any_growth() {
    let mut s = Scenario::lab();
    s.transcription.nodes = 16;
    s.solver.coarse_degree = 0;
    // Loads the library (its counters are readable from then on).
    cold_plan(&s, &LinearSolver::Builtin);
    std::thread::spawn(move || {
        let run = |pivtol: Option<f64>| {
            let mut config = s.solver_config();
            config.extra_options = Options::new().with_linear_solver(LinearSolver::Builtin);
            if let Some(u) = pivtol {
                config.extra_options.set("ma27_pivtol", u);
            }
            let data = s.problem_data(0.0, s.effective_predictor());
            let mut p = Planner::new(Degree::new(16).unwrap(), data, &config).unwrap();
            let before = ipopt::builtin_counters().expect("the built-in solver is loaded");
            let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
            let cold = ipopt::builtin_counters().unwrap().since(&before);
            assert!(plan.converged(), "{}", plan.status);
            p.set_start(plan.trajectory.position(0.1), 0.1).unwrap();
            p.set_obstacles(vec![s.prediction_at(0, 0.1, s.effective_predictor())])
                .unwrap();
            let before = ipopt::builtin_counters().unwrap();
            let next = p.solve(SolveMode::Warm, &Budget::default()).unwrap();
            let warm = ipopt::builtin_counters().unwrap().since(&before);
            assert!(next.converged() && next.attempts[0].warm, "{}", next.status);
            (cold, warm)
        };
        let (cold, warm) = run(None);
        assert!(cold.pivoted > 0, "{cold:?}");
        assert!(warm.factorizations > 0 && warm.pivoted == 0, "{warm:?}");
        let (cold, _) = run(Some(1e-8));
        assert!(cold.factorizations > 0 && cold.pivoted == 0, "{cold:?}");
    })
    .join()
    .unwrap();
}
