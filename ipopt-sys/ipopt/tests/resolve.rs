//! One `Solver` re-solving: its Ipopt application is kept between solves, so bounds that change
//! between solves and per-solve options must take effect at every solve and leave nothing behind.

use ipopt::test_problems::Hs071;
use ipopt::{EvalError, Index, LinearSolver, Options, Problem, Solution, Solver, Start, Status};

/// `min (x₀ − 3)² + (x₁ − 1)²  s.t.  x₀ ≤ u,  x₀ + x₁ ≤ s` (other bounds ±10, far away), with `u`
/// and `s` changed between solves.
struct Qp {
    u: f64,
    s: f64,
}

impl Qp {
    /// The optimum by hand: the unconstrained (3, 1), else the projection onto `x₀ + x₁ = s`,
    /// else `x₀ = u` with `x₁ = min(1, s − u)`.
    fn closed_form(&self) -> [f64; 2] {
        let (c0, c1) = (3.0, 1.0);
        if c0 <= self.u && c0 + c1 <= self.s {
            return [c0, c1];
        }
        let shift = (c0 + c1 - self.s).max(0.0) / 2.0;
        let projected = [c0 - shift, c1 - shift];
        if projected[0] <= self.u {
            return projected;
        }
        [self.u, c1.min(self.s - self.u)]
    }
}

impl Problem for Qp {
    fn num_variables(&self) -> usize {
        2
    }
    fn num_constraints(&self) -> usize {
        1
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        xl.fill(-10.0);
        xu.copy_from_slice(&[self.u, 10.0]);
        gl[0] = f64::NEG_INFINITY;
        gu[0] = self.s;
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(0.0);
    }
    fn objective(&mut self, x: &[f64], _: bool) -> Result<f64, EvalError> {
        Ok((x[0] - 3.0).powi(2) + (x[1] - 1.0).powi(2))
    }
    fn objective_gradient(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = 2.0 * (x[0] - 3.0);
        g[1] = 2.0 * (x[1] - 1.0);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = x[0] + x[1];
        Ok(())
    }
    fn jacobian_nonzeros(&self) -> usize {
        2
    }
    fn jacobian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        rows.copy_from_slice(&[0, 0]);
        cols.copy_from_slice(&[0, 1]);
    }
    fn jacobian_values(&mut self, _: &[f64], _: bool, v: &mut [f64]) -> Result<(), EvalError> {
        v.fill(1.0);
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        2
    }
    fn hessian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        rows.copy_from_slice(&[0, 1]);
        cols.copy_from_slice(&[0, 1]);
    }
    fn hessian_values(
        &mut self,
        _: &[f64],
        _: bool,
        obj_factor: f64,
        _: &[f64],
        _: bool,
        v: &mut [f64],
    ) -> Result<(), EvalError> {
        v.fill(2.0 * obj_factor);
        Ok(())
    }
}

fn solvers() -> Vec<Solver> {
    let options = || Options::new().with("tol", 1e-10);
    let mut out = vec![Solver::new(options()).unwrap()];
    // The built-in solver where its library was built (`cargo build -p hsl`).
    if let Ok(s) = Solver::new(options()).and_then(|s| s.with_linear_solver(LinearSolver::Builtin))
    {
        out.push(s);
    }
    out
}

fn assert_at(sol: &Solution, expected: [f64; 2], what: &str) {
    assert_eq!(sol.status, Status::SolveSucceeded, "{what}");
    for (x, e) in sol.iterate.x.iter().zip(expected) {
        assert!(
            (x - e).abs() < 1e-7,
            "{what}: x = {:?}, expected {expected:?}",
            sol.iterate.x
        );
    }
}

#[test]
fn bounds_changed_between_solves_take_effect_at_each_solve() {
    let cases = [
        (10.0, 10.0),
        (2.0, 10.0),
        (10.0, 2.0),
        (1.0, 1.5),
        (10.0, 10.0),
        (2.0, 10.0),
    ];
    for solver in solvers() {
        let mut qp = Qp { u: 0.0, s: 0.0 };
        let mut previous: Option<Solution> = None;
        for (k, &(u, s)) in cases.iter().enumerate() {
            qp.u = u;
            qp.s = s;
            let expected = qp.closed_form();
            let cold = solver.solve(&mut qp, Start::Cold, None).unwrap();
            assert_at(
                &cold,
                expected,
                &format!("{:?} cold {k} (u {u}, s {s})", solver.linear_solver()),
            );
            // A warm start from the optimum of the previous bounds, as the planner re-solves.
            if let Some(p) = &previous {
                let warm = solver
                    .solve(&mut qp, Start::Warm(&p.iterate), None)
                    .unwrap();
                assert_at(
                    &warm,
                    expected,
                    &format!("{:?} warm {k} (u {u}, s {s})", solver.linear_solver()),
                );
            }
            previous = Some(cold);
        }
    }
}

/// The same numbers to the bit, and the same iteration count.
fn assert_identical(a: &Solution, b: &Solution, what: &str) {
    assert_eq!(a.status, b.status, "{what}");
    assert_eq!(a.stats.iterations, b.stats.iterations, "{what}");
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.iterate.x), bits(&b.iterate.x), "{what}: x");
    assert_eq!(
        bits(&a.iterate.mult_g),
        bits(&b.iterate.mult_g),
        "{what}: mult_g"
    );
    assert_eq!(
        bits(&a.iterate.mult_x_lower),
        bits(&b.iterate.mult_x_lower),
        "{what}: z_L"
    );
    assert_eq!(
        bits(&a.iterate.mult_x_upper),
        bits(&b.iterate.mult_x_upper),
        "{what}: z_U"
    );
}

#[test]
fn a_warm_solve_options_do_not_leak_into_the_next_cold_solve() {
    // Warm solves of this solver stop after one iteration and start the barrier at 1e-4; cold
    // solves set neither, so they must run as on a solver that never solved warm.
    let warm_only = Options::new().with("max_iter", 1);
    for base in solvers() {
        let solver = base.clone().with_warm_options(warm_only.clone()).unwrap();
        let fresh = base.clone().solve(&mut Hs071, Start::Cold, None).unwrap();
        assert!(fresh.stats.iterations > 1);

        let first = solver.solve(&mut Hs071, Start::Cold, None).unwrap();
        assert_identical(&first, &fresh, "first cold solve");
        // A warm start from a point that is not optimal needs more than one iteration.
        let mut start = first.iterate.clone();
        start.x = vec![1.0, 5.0, 5.0, 1.0];
        let warm = solver.solve(&mut Hs071, Start::Warm(&start), None).unwrap();
        assert_eq!(warm.status, Status::MaximumIterationsExceeded);
        assert_eq!(warm.stats.iterations, 1);
        let again = solver.solve(&mut Hs071, Start::Cold, None).unwrap();
        assert_identical(&again, &fresh, "cold solve after a warm one");
    }
}

#[test]
fn two_mumps_solvers_alive_at_once_solve_in_turn_and_from_two_threads() {
    // With MUMPS, each solver's application keeps the MUMPS instance of its last solve until
    // the next solve or the solver's drop. Two such idle instances next to running solves must not
    // disturb anything: results stay identical to the bit.
    let make = || Solver::new(Options::new().with("tol", 1e-10)).unwrap();
    let reference = make().solve(&mut Hs071, Start::Cold, None).unwrap();
    let (a, b) = (make(), make());
    for k in 0..3 {
        for s in [&a, &b] {
            let sol = s.solve(&mut Hs071, Start::Cold, None).unwrap();
            assert_identical(&sol, &reference, &format!("in turn {k}"));
        }
    }
    std::thread::scope(|scope| {
        for s in [&a, &b] {
            let reference = &reference;
            scope.spawn(move || {
                for k in 0..20 {
                    let sol = s.solve(&mut Hs071, Start::Cold, None).unwrap();
                    assert_identical(&sol, reference, &format!("thread, solve {k}"));
                }
            });
        }
    });
    drop(a);
    let sol = b.solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_identical(&sol, &reference, "after dropping the other solver");
}
