//! `uavtraj solve`.

use crate::common::{at_path, outln, ScenarioArgs};
use autodiff::{check_derivatives, CheckSettings};
use clap::Args;
use lab::report::{draw_top_view, write_plan_csv, TopView};
use planner::{Budget, SolveMode};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `uavtraj solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Print the result as JSON (status, iterations, T, clearance certificate, solve time).
    #[arg(long)]
    pub json: bool,
    /// Write trajectory.csv and plan.svg (top view) into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Check the exact derivatives against central finite differences at the initial guess
    /// and at the solution, and report the worst errors.
    #[arg(long)]
    pub check_derivatives: bool,
    /// With `--json`: add an `iterates` object with the NLP's layout, node times, bounds, problem
    /// data, the initial point and the solution (for the peer benchmark, `scripts/bench-peer`).
    #[arg(long, requires = "json")]
    pub emit_iterates: bool,
}

pub fn run(args: SolveArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    let scenario = args.scenario.load()?;
    let mut planner = scenario.planner()?;
    let plan = planner.solve(SolveMode::Cold, &Budget::default())?;
    // The cold solve started from the fresh guess, which is still the NLP's starting point.
    let emitted = if args.emit_iterates {
        let initial = crate::peer::initial_point(&mut planner);
        Some(crate::peer::iterates_json(&planner, &initial, &plan)?)
    } else {
        None
    };

    let mut checks = Vec::new();
    if args.check_derivatives {
        let settings = CheckSettings::default();
        // The cold solve started from the initial guess, which is still the NLP's starting point.
        let mut guess = vec![0.0; planner.nlp_mut().num_variables()];
        ipopt::Problem::initial_point(planner.nlp_mut(), &mut guess);
        let at_guess = check_derivatives(planner.nlp_mut(), &guess, &settings)?;
        let at_solution = check_derivatives(planner.nlp_mut(), &plan.iterate.x, &settings)?;
        checks.push(("initial guess", at_guess));
        checks.push(("solution", at_solution));
    }

    if args.json {
        let clearance: Vec<_> = plan
            .clearance
            .iter()
            .map(|c| json!({"obstacle": c.obstacle, "min_margin_m": c.min_margin_m, "time_s": c.time_s, "position": c.position}))
            .collect();
        let mut out = json!({
            "scenario": args.scenario.name(&scenario),
            // What Ipopt answered to the problem as posed; an elastic plan is reported apart.
            "status": plan.regular_status().name(),
            "converged": plan.converged() && !plan.regular_failed(),
            "elastic_radius_reduction_m": plan.elastic,
            "escape_clearance_m": plan.escape,
            "infeasible": plan.infeasible,
            "certified": plan.certified,
            "outcome": plan.outcome().as_str(),
            "refinements": plan.refinements(),
            "iterations": plan.iterations(),
            "total_iterations": plan.total_iterations(),
            "T": plan.duration(),
            "phase_durations": plan.trajectory.phases.iter().map(|p| p.duration).collect::<Vec<_>>(),
            "objective": plan.objective,
            "constraint_violation": plan.constraint_violation,
            "clearance": clearance,
            "min_clearance_m": plan.min_clearance(),
            "solve_time_ms": plan.solve_time().as_secs_f64() * 1e3,
            "callback_time_ms": plan.callback_time().as_secs_f64() * 1e3,
            // The coarse start's solve at a lower degree, when the cold solve began with one.
            "coarse_start": plan.attempts.iter().find(|a| a.coarse).map(|a| json!({
                "degree": planner.coarse_degree().map(|d| d.get()),
                "status": a.status.name(),
                "iterations": a.iterations,
                "wall_ms": a.wall_time.as_secs_f64() * 1e3,
            })),
            "degree": planner.degree().get(),
            "nodes": planner.degree().node_count(),
            "variables": planner.num_variables(),
            "constraints": planner.num_constraints(),
            "constraint": scenario.effective_constraint().as_str(),
            "cost": scenario.effective_cost().as_str(),
        });
        if let Some(iterates) = emitted {
            out["iterates"] = iterates;
        }
        if !checks.is_empty() {
            out["derivative_check"] = json!(checks
                .iter()
                .map(|(at, r)| json!({"at": at, "worst_rel_error": r.worst_rel_error(), "report": r.to_string()}))
                .collect::<Vec<_>>());
        }
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        outln!("scenario      {}", args.scenario.name(&scenario));
        outln!(
            "problem       degree N = {} ({} nodes per phase), {} phase(s), {} obstacle(s), {} variables, {} constraints, constraint {}, cost {}",
            planner.degree(),
            planner.degree().node_count(),
            plan.trajectory.phases.len(),
            plan.obstacles.len(),
            planner.num_variables(),
            planner.num_constraints(),
            scenario.effective_constraint().as_str(),
            scenario.effective_cost().as_str()
        );
        outln!(
            "status        {} after {} iterations ({} in all attempts)",
            plan.regular_status(),
            plan.iterations(),
            plan.total_iterations()
        );
        if let Some(a) = plan.attempts.iter().find(|a| a.coarse) {
            outln!(
                "coarse start  degree {}: {} after {} iterations, {:.2} ms",
                planner.coarse_degree().map_or(0, |d| d.get()),
                a.status,
                a.iterations,
                a.wall_time.as_secs_f64() * 1e3
            );
        }
        if plan.regular_failed() {
            outln!(
                "diagnosis     {}",
                if plan.infeasible {
                    "proved infeasible: every trajectory within the bounds enters a predicted sphere"
                } else {
                    "not proved infeasible"
                }
            );
        }
        if let Some(kept) = plan.escape {
            outln!(
                "escape        {} (no plan to the goal kept clear; {} s away from it, planned clearance {:.4} m)",
                plan.status,
                planner::planner::ESCAPE_HORIZON_S,
                kept
            );
        }
        if let Some(sigma) = plan.elastic {
            outln!(
                "elastic       {} (radius reduction σ = {:.4} m)",
                plan.status,
                sigma
            );
        }
        outln!(
            "outcome       {}{}",
            plan.outcome().as_str(),
            match plan.refinements() {
                0 => String::new(),
                r => format!(" after {r} refinement(s) with inflated obstacles"),
            }
        );
        outln!("T             {:.4} s", plan.duration());
        outln!(
            "solve time    {:.2} ms ({:.2} ms in our callbacks)",
            plan.solve_time().as_secs_f64() * 1e3,
            plan.callback_time().as_secs_f64() * 1e3
        );
        outln!("violation     {:.2e}", plan.constraint_violation);
        for c in &plan.clearance {
            outln!(
                "clearance     obstacle {}: min ‖x(t) − p(t)‖ − R = {:+.4} m at t = {:.3} s",
                c.obstacle,
                c.min_margin_m,
                c.time_s
            );
        }
        for (at, report) in &checks {
            outln!("derivatives at the {at}:\n{report}");
        }
    }

    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(at_path("cannot create folder", dir))?;
        write_plan_csv(
            &dir.join("trajectory.csv"),
            &plan.trajectory,
            &plan.obstacles,
        )?;
        let b = &scenario.bounds;
        let disks = plan
            .obstacles
            .iter()
            .map(|o| {
                let p = o.position_at_f64(plan.trajectory.start_time());
                ((p[0], p[1]), o.radius)
            })
            .collect();
        let tracks = plan
            .obstacles
            .iter()
            .map(|o| {
                plan.trajectory
                    .dense_times(4)
                    .iter()
                    .map(|&t| o.position_at_f64(t))
                    .map(|p| (p[0], p[1]))
                    .collect()
            })
            .collect();
        let view = TopView {
            title: format!(
                "{}: T = {:.3} s, {}",
                args.scenario.name(&scenario),
                plan.duration(),
                plan.status
            ),
            plans: vec![&plan.trajectory],
            disks,
            tracks,
            limits: (
                b.position_lower[0] - 0.2,
                b.position_upper[0] + 0.2,
                b.position_lower[1] - 0.2,
                b.position_upper[1] + 0.2,
            ),
            markers: vec![
                (scenario.uav.start[0], scenario.uav.start[1]),
                (scenario.uav.goal[0], scenario.uav.goal[1]),
            ],
            ..TopView::default()
        };
        draw_top_view(&dir.join("plan.svg"), &view)?;
        if !args.json {
            outln!(
                "wrote         {}/trajectory.csv, {}/plan.svg",
                dir.display(),
                dir.display()
            );
        }
    }

    let failed_check = checks.iter().any(|(_, r)| !r.passes(1e-6));
    // A converged plan whose certificate does not hold is not a clean success either.
    Ok(if !plan.certified || failed_check {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
