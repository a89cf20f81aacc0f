//! Loading a scenario is pure (issue 17, item 4): `solver.linear_solver = "auto"`, the default,
//! is resolved when a planner is made, from what is installed then, and the run records which
//! solver ran. One test, because it changes the process environment.

use planner::planner::LinearSolverKind;
use sim::closed_loop::{self, LoopConfig};
use sim::scenario::Scenario;

const LAB: &str = include_str!("../../scenarios/lab.toml");

#[test]
fn auto_is_resolved_when_the_planner_is_made_not_when_the_scenario_is_read() {
    assert!(
        !LAB.contains("linear_solver"),
        "the lab file leaves the default"
    );
    let mut s = Scenario::from_toml_str(LAB).unwrap();
    s.experiment.duration_s = 0.5;
    assert_eq!(s.solver.linear_solver, LinearSolverKind::Auto);

    // No built-in library where the loader is told to look: the same scenario reads the same,
    // and its planner and runs use MUMPS.
    std::env::set_var(ipopt::BUILTIN_LIBRARY_ENV, "/nonexistent/libhsl.so");
    let again = Scenario::from_toml_str(LAB).unwrap();
    assert_eq!(again.solver.linear_solver, LinearSolverKind::Auto);
    assert_eq!(LinearSolverKind::Auto.resolve(), LinearSolverKind::Mumps);
    let p = s.planner().unwrap();
    assert_eq!(p.linear_solver(), ipopt::LinearSolver::Mumps);
    let r = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None).unwrap();
    assert_eq!(r.summary.linear_solver, "mumps");

    // The library `cargo test` builds, found again: the built-in solver.
    std::env::remove_var(ipopt::BUILTIN_LIBRARY_ENV);
    assert_eq!(LinearSolverKind::Auto.resolve(), LinearSolverKind::Builtin);
    let p = s.planner().unwrap();
    assert_eq!(p.linear_solver(), ipopt::LinearSolver::Builtin);
    let r = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None).unwrap();
    assert_eq!(r.summary.linear_solver, "builtin");
    // An explicit choice is itself.
    assert_eq!(LinearSolverKind::Mumps.resolve(), LinearSolverKind::Mumps);
}
