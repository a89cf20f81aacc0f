//! The data the peer benchmark (`scripts/bench-peer`, `benches/peer/`) needs to solve exactly our
//! problems with an independent implementation (CasADi): `uavtraj solve --json --emit-iterates`
//! adds [`iterates_json`] to the solve's JSON, and the hidden `uavtraj peer-sequence` runs the
//! warm receding-horizon sequence and prints, per step, the problem, the shifted starting point
//! it used and its result.

use crate::common::ScenarioArgs;
use clap::Args;
use planner::{Budget, Plan, Planner, SolveMode};
use serde_json::{json, Value};
use sim::scenario::Scenario;
use std::process::ExitCode;

/// Arguments of the hidden `uavtraj peer-sequence`.
#[derive(Debug, Args)]
pub struct SequenceArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Warm re-solves after the cold one.
    #[arg(long, default_value_t = 20)]
    pub steps: usize,
    /// Time between two solves, seconds (the obstacle moves on, the UAV advances along the plan).
    #[arg(long, default_value_t = 0.1)]
    pub dt: f64,
}

/// The problem data of the planner's next solve: start, time, route, boxes, obstacle predictions
/// (as serialized [`planner::obstacle::ObstacleModel`]s) and the radii actually used.
pub fn problem_json(planner: &Planner) -> Result<Value, serde_json::Error> {
    let d = planner.data();
    Ok(json!({
        "start": d.start,
        "t0": d.t0,
        "goal": d.goal,
        "waypoints": d.waypoints,
        "gains": d.gains,
        "position_box": [d.position_box.0, d.position_box.1],
        "control_box": [d.control_box.0, d.control_box.1],
        "velocity_box": [d.velocity_box.0, d.velocity_box.1],
        "initial_speed": d.initial_speed,
        "obstacles": serde_json::to_value(&d.obstacles)?,
        "effective_radii": d.effective_radii(),
        "delta": d.delta,
        "eps": d.eps,
        "constraint": d.variant.as_str(),
        "cost": d.cost.as_str(),
        "regularization": d.regularization,
    }))
}

/// Layout, node times, variable and constraint bounds of the planner's NLP (infinite bounds as
/// `null`), and the problem data ([`problem_json`]).
pub fn layout_json(planner: &Planner) -> Result<Value, serde_json::Error> {
    let tr = planner.transcription();
    let l = tr.layout;
    let nlp = tr.nlp();
    let (xl, xu) = nlp.variable_bounds();
    let (gl, gu) = nlp.constraint_bounds();
    let finite =
        |v: &[f64]| -> Vec<Option<f64>> { v.iter().map(|x| x.is_finite().then_some(*x)).collect() };
    Ok(json!({
        "layout": {
            "nodes_per_phase": l.nodes,
            "phases": l.phases,
            "phase_len": l.phase_len(),
            "order": "per phase: x (node-major, 3 axes), u (node-major, 3 axes), T, S",
        },
        "ipopt_version": ipopt::ipopt_version(),
        "linear_solver": format!("{:?}", planner.linear_solver()),
        "tau": tr.cgl.nodes(),
        "num_variables": nlp.num_variables(),
        "num_constraints": nlp.num_constraints(),
        "x_lower": finite(xl),
        "x_upper": finite(xu),
        "g_lower": finite(gl),
        "g_upper": finite(gu),
        "problem": problem_json(planner)?,
    }))
}

/// What `--emit-iterates` adds to `uavtraj solve --json`: [`layout_json`], the initial point of
/// the cold solve and the solution.
pub fn iterates_json(
    planner: &Planner,
    initial_x: &[f64],
    plan: &Plan,
) -> Result<Value, serde_json::Error> {
    let mut v = layout_json(planner)?;
    v["initial_x"] = json!(initial_x);
    v["solution_x"] = json!(plan.iterate.x);
    v["multipliers"] = multipliers_json(plan);
    Ok(v)
}

/// The NLP's current starting point (the fresh guess after a cold solve).
pub fn initial_point(planner: &mut Planner) -> Vec<f64> {
    let mut x = vec![0.0; planner.nlp_mut().num_variables()];
    ipopt::Problem::initial_point(planner.nlp_mut(), &mut x);
    x
}

/// The primal point the planner's next warm solve starts from: the last converged plan shifted
/// to the new start time, start node pinned to the measured position. `None` when the planner
/// would start cold (no plan, another goal, or too little of the first phase left).
///
/// It is [`Planner::warm_start_point`], so the peer solves from the very point ours starts from.
pub fn shifted_primal(planner: &Planner) -> Option<Vec<f64>> {
    planner.warm_start_point().map(|it| it.x)
}

/// Ipopt's multipliers at the plan's point: `mult_g` of the constraints, `z_lower` and `z_upper`
/// of the variable bounds (stationarity: `∇f + Jᵀ mult_g − z_lower + z_upper = 0`).
fn multipliers_json(plan: &Plan) -> Value {
    let it = &plan.iterate;
    json!({"mult_g": it.mult_g, "z_lower": it.mult_x_lower, "z_upper": it.mult_x_upper})
}

fn plan_json(plan: &Plan) -> Value {
    json!({
        "status": plan.status.name(),
        "converged": plan.converged(),
        "iterations": plan.iterations(),
        "total_iterations": plan.total_iterations(),
        "attempts": plan.attempts.iter().map(|a| json!({
            "warm": a.warm,
            "coarse": a.coarse,
            "status": a.status.name(),
            "iterations": a.iterations,
            "wall_ms": a.wall_time.as_secs_f64() * 1e3,
        })).collect::<Vec<_>>(),
        "retried_cold": plan.retried_cold(),
        "T": plan.duration(),
        "objective": plan.objective,
        "constraint_violation": plan.constraint_violation,
        "min_clearance_m": plan.min_clearance(),
        "solve_time_ms": plan.solve_time().as_secs_f64() * 1e3,
        "solution_x": plan.iterate.x,
        "multipliers": multipliers_json(plan),
    })
}

/// `uavtraj peer-sequence`: a cold solve at `t = 0`, then `steps` warm re-solves, each `dt`
/// later with the obstacles predicted from their true state then and the UAV advanced along the
/// last converged plan (as `lab::bench::solve_row` does). Prints one JSON document.
pub fn run_sequence(args: SequenceArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(format!("--dt must be > 0, got {}", args.dt).into());
    }
    let scenario: Scenario = args.scenario.load()?;
    let predictor = scenario.effective_predictor();
    let mut planner = scenario.planner()?;
    let layout = layout_json(&planner)?;
    let cold = planner.solve(SolveMode::Cold, &Budget::default())?;
    let cold_x0 = initial_point(&mut planner);
    let mut cold_json = plan_json(&cold);
    cold_json["initial_x"] = json!(cold_x0);
    let mut plan = cold.clone();
    let mut steps = Vec::with_capacity(args.steps);
    let mut failures = 0usize;
    for k in 1..=args.steps {
        let t = args.dt * k as f64;
        planner.set_start(plan.trajectory.position(t), t)?;
        let obstacles = (0..scenario.obstacles.len())
            .map(|i| scenario.prediction_at(i, t, predictor))
            .collect();
        planner.set_obstacles(obstacles)?;
        let problem = problem_json(&planner)?;
        let warm_x0 = shifted_primal(&planner);
        let next = planner.solve(SolveMode::Warm, &Budget::default())?;
        let mut step = plan_json(&next);
        step["step"] = json!(k);
        step["problem"] = problem;
        step["warm_x0"] = json!(warm_x0);
        if next.attempts.iter().any(|a| !a.warm) {
            // A cold attempt (fallback or retry) started from the fresh guess.
            step["cold_x0"] = json!(initial_point(&mut planner));
        }
        steps.push(step);
        if next.converged() {
            plan = next;
        } else {
            failures += 1;
        }
    }
    let out = json!({
        "scenario": args.scenario.name(&scenario),
        "predictor": predictor.as_str(),
        "dt": args.dt,
        "iterates": layout,
        "cold": cold_json,
        "steps": steps,
        "warm_failures": failures,
    });
    println!("{}", serde_json::to_string(&out)?);
    Ok(if cold.converged() && failures == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
