//! The coarse start of a cold solve (`SolverConfig::coarse_degree`, docs/design.md §4) step by
//! step on a scenario: the direct solve at degree N from the fresh guess, the solve at the coarse
//! degree, then the degree-N problem from the coarse solution at several `mu_init`.
//!
//! `cargo run --release -p planner --example coarse_start -- [N] [coarse] [scenario.toml]`
//! (defaults 64, 16, the lab).

use planner::{Budget, Degree, Planner, SolveMode};
use sim::scenario::Scenario;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fine: usize = args.first().map_or(Ok(64), |a| a.parse())?;
    let coarse: usize = args.get(1).map_or(Ok(16), |a| a.parse())?;
    let s = match args.get(2) {
        Some(path) => Scenario::from_file(path)?,
        None => Scenario::lab(),
    };
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut config = s.solver_config();
    config.coarse_degree = None;
    config.max_refinements = 0;
    let mut direct = Planner::new(Degree::new(fine)?, data.clone(), &config)?;
    let mut lower = Planner::new(Degree::new(coarse)?, data.clone(), &config)?;
    // First solves load the linear solver's library; time the second ones.
    direct.solve(SolveMode::Cold, &Budget::default())?;
    lower.solve(SolveMode::Cold, &Budget::default())?;
    let report = |what: &str, plan: &planner::Plan| {
        println!(
            "{what}: {} iterations, {:.1} ms, T = {:.6} s, {}",
            plan.iterations(),
            plan.solve_time().as_secs_f64() * 1e3,
            plan.duration(),
            plan.status
        )
    };
    report(
        &format!("direct, N = {fine}"),
        &direct.solve(SolveMode::Cold, &Budget::default())?,
    );
    let from = lower.solve(SolveMode::Cold, &Budget::default())?;
    report(&format!("coarse, N = {coarse}"), &from);
    let x0 = direct
        .transcription()
        .resampled_guess(&data, &from.trajectory)
        .ok_or("the coarse plan does not fit the fine problem")?;
    let t = direct.transcription().layout.t(0);
    for mu in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5] {
        let options = ipopt::Options::new()
            .with("tol", config.tolerance)
            .with("max_iter", config.max_iterations)
            .with("mu_init", mu);
        let solver = ipopt::Solver::new(options)?.with_linear_solver(direct.linear_solver())?;
        let started = Instant::now();
        let sol = solver.solve(direct.nlp_mut(), ipopt::Start::Primal(&x0), None)?;
        println!(
            "  N = {fine} from it, mu_init {mu:.0e}: {} iterations, {:.1} ms, T_1 = {:.6} s, {:?}",
            sol.stats.iterations,
            started.elapsed().as_secs_f64() * 1e3,
            sol.iterate.x[t],
            sol.status
        );
    }
    Ok(())
}
