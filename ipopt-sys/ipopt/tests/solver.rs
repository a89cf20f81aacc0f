//! The safe solver layer on HS071 and on misbehaving problems.

use ipopt::test_problems::Hs071;
use ipopt::{
    Control, EvalError, Index, IterationInfo, Options, Problem, SolveError, Solver, Start, Status,
};

fn solver() -> Solver {
    Solver::new(Options::new().with("tol", 1e-10)).expect("valid options")
}

fn assert_hs071_optimum(sol: &ipopt::Solution) {
    assert_eq!(sol.status, Status::SolveSucceeded);
    assert!(
        (sol.stats.objective - Hs071::OPTIMUM).abs() < 1e-6,
        "f* = {}",
        sol.stats.objective
    );
    for (x, x_star) in sol.iterate.x.iter().zip(Hs071::SOLUTION) {
        assert!((x - x_star).abs() < 1e-6, "x = {:?}", sol.iterate.x);
    }
    // Ipopt relaxes every bound by bound_relax_factor = 1e-8 · max(1, |bound|): the active
    // x₁x₂x₃x₄ ≥ 25 may end up to 2.5e-7 short. The violation we report is the true, unrelaxed one.
    let v = sol.stats.constraint_violation;
    assert!((0.0..=2.6e-7).contains(&v), "violation {v}");
}

#[test]
fn hs071_converges_to_the_known_optimum() {
    let sol = solver().solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_hs071_optimum(&sol);
    assert!(
        sol.stats.iterations > 3,
        "iterations {}",
        sol.stats.iterations
    );
    assert!(sol.stats.evaluations.hessian > 0);
    assert!(sol.stats.callback_time <= sol.stats.wall_time);
    // The multiplier of the active inequality x1 x2 x3 x4 >= 25 is nonzero.
    assert!(sol.iterate.mult_g[0].abs() > 1e-3);
}

#[test]
fn warm_start_from_the_optimum_takes_a_quarter_of_the_cold_iterations() {
    let s = solver();
    let cold = s.solve(&mut Hs071, Start::Cold, None).unwrap();
    let warm = s
        .solve(&mut Hs071, Start::Warm(&cold.iterate), None)
        .unwrap();
    assert_hs071_optimum(&warm);
    assert!(
        4 * warm.stats.iterations <= cold.stats.iterations,
        "cold {} warm {}",
        cold.stats.iterations,
        warm.stats.iterations
    );
}

#[test]
fn eight_threads_solve_at_once_without_fault() {
    let s = solver();
    std::thread::scope(|scope| {
        for _ in 0..8 {
            scope.spawn(|| {
                for _ in 0..10 {
                    let sol = s.solve(&mut Hs071, Start::Cold, None).unwrap();
                    assert_hs071_optimum(&sol);
                }
            });
        }
    });
}

/// HS071 with one callback sabotaged after a number of calls.
struct Sabotaged {
    inner: Hs071,
    calls: usize,
    after: usize,
    mode: Sabotage,
}

#[derive(Clone, Copy)]
enum Sabotage {
    PanicInJacobian,
    NanInGradient,
    ErrorInConstraints,
}

impl Problem for Sabotaged {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, a: &mut [f64], b: &mut [f64], c: &mut [f64], d: &mut [f64]) {
        self.inner.bounds(a, b, c, d)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.inner.initial_point(x)
    }
    fn objective(&mut self, x: &[f64], n: bool) -> Result<f64, EvalError> {
        self.inner.objective(x, n)
    }
    fn objective_gradient(&mut self, x: &[f64], n: bool, g: &mut [f64]) -> Result<(), EvalError> {
        self.inner.objective_gradient(x, n, g)?;
        self.calls += 1;
        if matches!(self.mode, Sabotage::NanInGradient) && self.calls > self.after {
            g[2] = f64::NAN;
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], n: bool, g: &mut [f64]) -> Result<(), EvalError> {
        self.calls += 1;
        if matches!(self.mode, Sabotage::ErrorInConstraints) && self.calls > self.after {
            return Err(EvalError::new("model blew up"));
        }
        self.inner.constraints(x, n, g)
    }
    fn jacobian_nonzeros(&self) -> usize {
        8
    }
    fn jacobian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        self.inner.jacobian_structure(r, c)
    }
    fn jacobian_values(&mut self, x: &[f64], n: bool, v: &mut [f64]) -> Result<(), EvalError> {
        self.calls += 1;
        if matches!(self.mode, Sabotage::PanicInJacobian) && self.calls > self.after {
            panic!("deliberate panic in the Jacobian");
        }
        self.inner.jacobian_values(x, n, v)
    }
    fn hessian_nonzeros(&self) -> usize {
        10
    }
    fn hessian_structure(&self, r: &mut [Index], c: &mut [Index]) {
        self.inner.hessian_structure(r, c)
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        n: bool,
        s: f64,
        l: &[f64],
        nl: bool,
        v: &mut [f64],
    ) -> Result<(), EvalError> {
        self.inner.hessian_values(x, n, s, l, nl, v)
    }
}

#[test]
fn a_panicking_callback_becomes_an_error_and_the_process_goes_on() {
    let s = solver();
    let mut p = Sabotaged {
        inner: Hs071,
        calls: 0,
        after: 3,
        mode: Sabotage::PanicInJacobian,
    };
    match s.solve(&mut p, Start::Cold, None) {
        Err(SolveError::CallbackPanicked {
            callback,
            message,
            partial,
        }) => {
            assert_eq!(callback, "eval_jac_g");
            assert!(message.contains("deliberate panic"), "{message}");
            assert_eq!(partial.iterate.x.len(), 4);
        }
        other => panic!("expected a caught panic, got {other:?}"),
    }
    // Ipopt and MUMPS are still usable.
    assert_hs071_optimum(&s.solve(&mut Hs071, Start::Cold, None).unwrap());
}

#[test]
fn a_nan_from_a_callback_is_an_evaluation_error_naming_it() {
    let s = solver();
    let mut p = Sabotaged {
        inner: Hs071,
        calls: 0,
        after: 2,
        mode: Sabotage::NanInGradient,
    };
    match s.solve(&mut p, Start::Cold, None) {
        Err(SolveError::Evaluation {
            callback, message, ..
        }) => {
            assert_eq!(callback, "eval_grad_f");
            assert!(message.contains("index 2"), "{message}");
        }
        other => panic!("expected an evaluation error, got {other:?}"),
    }
    let mut p = Sabotaged {
        inner: Hs071,
        calls: 0,
        after: 1,
        mode: Sabotage::ErrorInConstraints,
    };
    match s.solve(&mut p, Start::Cold, None) {
        Err(
            e @ SolveError::Evaluation {
                callback: "eval_g", ..
            },
        ) => {
            assert!(e.to_string().contains("model blew up"), "{e}")
        }
        other => panic!("expected an evaluation error in eval_g, got {other:?}"),
    }
    assert_hs071_optimum(&s.solve(&mut Hs071, Start::Cold, None).unwrap());
}

#[test]
fn an_observer_can_stop_the_solve_and_a_panicking_one_is_caught() {
    let s = solver();
    let mut seen = Vec::new();
    let mut stop_at_two = |info: &IterationInfo| {
        seen.push(info.iteration);
        if info.iteration >= 2 {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    let sol = s
        .solve(&mut Hs071, Start::Cold, Some(&mut stop_at_two))
        .unwrap();
    assert_eq!(sol.status, Status::UserRequestedStop);
    assert_eq!(sol.stats.iterations, 2);
    assert_eq!(seen, vec![0, 1, 2]);

    let mut bad = |_: &IterationInfo| -> Control { panic!("observer bug") };
    match s.solve(&mut Hs071, Start::Cold, Some(&mut bad)) {
        Err(SolveError::CallbackPanicked {
            callback: "observer",
            ..
        }) => {}
        other => panic!("expected the observer's panic, got {other:?}"),
    }
}

#[test]
fn options_are_checked_by_name_and_type() {
    match Solver::new(Options::new().with("no_such_option", 1.0)) {
        Err(SolveError::UnknownOption { name }) => assert_eq!(name, "no_such_option"),
        other => panic!("{other:?}"),
    }
    match Solver::new(Options::new().with("max_iter", 1.5)) {
        Err(e @ SolveError::InvalidOption { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("max_iter") && text.contains("expects an integer"),
                "{text}"
            );
        }
        other => panic!("{other:?}"),
    }
    match Solver::new(Options::new().with("tol", 3)) {
        Err(e @ SolveError::InvalidOption { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("`tol`") && text.contains("expects a number"),
                "{text}"
            );
        }
        other => panic!("{other:?}"),
    }
    match Solver::new(Options::new().with("mu_strategy", "bogus")) {
        Err(e @ SolveError::InvalidOption { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("mu_strategy") && text.contains("\"bogus\""),
                "{text}"
            );
        }
        other => panic!("{other:?}"),
    }
    match Solver::new(Options::new().with("tol", -1.0)) {
        Err(e @ SolveError::InvalidOption { .. }) => {
            assert!(e.to_string().contains("range"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // Valid options of each type pass and take effect.
    let s = Solver::new(
        Options::new()
            .with("max_iter", 3)
            .with("mu_strategy", "adaptive")
            .with("tol", 1e-9),
    )
    .unwrap();
    let sol = s.solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_eq!(sol.status, Status::MaximumIterationsExceeded);
    assert_eq!(sol.stats.iterations, 3);
}

#[test]
fn bad_problem_definitions_and_warm_starts_are_errors() {
    let s = solver();
    let short = ipopt::Iterate {
        x: vec![1.0; 3],
        ..Default::default()
    };
    match s.solve(&mut Hs071, Start::Warm(&short), None) {
        Err(SolveError::WarmStartSize {
            array: "x",
            got: 3,
            expected: 4,
        }) => {}
        other => panic!("{other:?}"),
    }
    match s.solve(&mut Hs071, Start::Primal(&[1.0, f64::NAN, 1.0, 1.0]), None) {
        Err(SolveError::InvalidProblem(msg)) => assert!(msg.contains("x[1]"), "{msg}"),
        other => panic!("{other:?}"),
    }
}
