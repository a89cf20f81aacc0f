//! The receding-horizon sequence of the lab problem: one cold solve, then 20 warm re-solves, each
//! after 0.1 s of obstacle motion on the lab circle with the UAV advanced along its plan.
//!
//! `cargo run --release -p planner --example receding -- [N] [variant] [ipopt_option=value ...]`
//! (options prefixed `warm:` apply to warm solves only; `linear=builtin` picks the built-in KKT
//! solver).

use ipopt::OptionValue;
use planner::constraints::ConstraintVariant;
use planner::{Budget, Planner, SolveMode};
use sim::scenario::Scenario;

fn parse(v: &str) -> OptionValue {
    if let Ok(i) = v.parse::<i32>() {
        OptionValue::Int(i)
    } else if let Ok(f) = v.parse::<f64>() {
        OptionValue::Num(f)
    } else {
        OptionValue::Str(v.to_owned())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut s = Scenario::lab();
    if let Some(n) = args.first() {
        s.transcription.nodes = n.parse()?;
    }
    if let Some(v) = args.get(1) {
        s.transcription.constraint = match v.as_str() {
            "paper" => ConstraintVariant::Paper,
            "paper-squared" => ConstraintVariant::PaperSquared,
            _ => ConstraintVariant::Segment,
        };
    }
    let mut config = s.solver_config();
    for a in args.iter().skip(2) {
        let (k, v) = a.split_once('=').ok_or("options are name=value")?;
        if k == "linear" {
            config.linear_solver = if v == "builtin" {
                ipopt::LinearSolver::Builtin
            } else {
                ipopt::LinearSolver::Mumps
            };
            continue;
        }
        match k.strip_prefix("warm:") {
            Some(w) => config.warm_options.set(w, parse(v)),
            None => config.extra_options.set(k, parse(v)),
        };
    }
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut planner = Planner::new(planner::Degree::new(s.transcription.nodes)?, data, &config)?;
    let c0 = ipopt::builtin_counters();
    let cold = planner.solve(SolveMode::Cold, &Budget::default())?;
    if let (Some(a), Some(b)) = (c0, ipopt::builtin_counters()) {
        println!(
            "cold factorizations {} (pivoted {}), solves {}",
            b.factorizations - a.factorizations,
            b.pivoted - a.pivoted,
            b.solves - a.solves
        );
    }
    println!(
        "cold: {} it, {:.2} ms, T = {:.4}, status {}",
        cold.iterations(),
        cold.solve_time().as_secs_f64() * 1e3,
        cold.duration(),
        cold.status
    );
    let mut plan = cold;
    let mut times = Vec::new();
    let mut iters = Vec::new();
    let mut refinements = Vec::new();
    for k in 1..=20 {
        let t = 0.1 * k as f64;
        let x = plan.trajectory.position(t);
        planner.set_start(x, t)?;
        planner.set_obstacles(vec![s.prediction_at(0, t, s.effective_predictor())])?;
        plan = planner.solve(SolveMode::Warm, &Budget::default())?;
        times.push(plan.solve_time().as_secs_f64() * 1e3);
        iters.push(plan.total_iterations());
        refinements.push(plan.refinements());
        if !plan.converged() || plan.retried_cold() {
            println!(
                "  re-solve {k}: {} (retried cold: {})",
                plan.status,
                plan.retried_cold()
            );
        }
    }
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "warm: iterations {:?}\n      refinements {:?}\n      median {:.2} ms, worst {:.2} ms, mean iterations {:.1}",
        iters,
        refinements,
        sorted[sorted.len() / 2],
        sorted[sorted.len() - 1],
        iters.iter().sum::<i32>() as f64 / iters.len() as f64
    );
    Ok(())
}
