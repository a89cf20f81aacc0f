//! `uavtraj run`: the paper's closed-loop lab experiment.

use crate::common::{at_path, outln, ScenarioArgs};
use clap::Args;
use lab::batch::record::{no_plan_reason, plan_never_adopted};
use lab::report::{
    draw_histogram, draw_lines, draw_top_view, write_solves_csv, write_steps_csv, TopView,
};
use planner::obstacle::PredictorKind;
use sim::closed_loop::{self, Clock, LoopConfig, RunResult};
use sim::scenario::{LatencyModel, Scenario, UOptMode};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `uavtraj run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Run on the wall clock with the optimizer in a background thread (default: simulated time).
    #[arg(long)]
    pub realtime: bool,
    /// Output folder (default: `out/<scenario>/`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Switch the APF off, to see what the optimizer achieves alone.
    #[arg(long)]
    pub no_apf: bool,
    /// Switch the safety filter off (experiment.safety_filter = false): the command is the plan
    /// plus the APF, never a dash.
    #[arg(long)]
    pub no_safety_filter: bool,
    /// Run length, seconds (overrides experiment.duration_s).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Fixed optimizer latency, seconds (overrides experiment.latency_s and sets latency = fixed).
    #[arg(
        long,
        conflicts_with = "measured_latency",
        allow_negative_numbers = true
    )]
    pub latency: Option<f64>,
    /// Each solve becomes available after its own measured wall time.
    #[arg(long)]
    pub measured_latency: bool,
    /// Obstacle predictor: static, constant-velocity or turn-rate.
    #[arg(long, value_parser = parse_predictor)]
    pub predictor: Option<PredictorKind>,
    /// Evaluate u_opt at the plan's start, u(0), as the paper does (default: at the elapsed time).
    /// The same as `--u-opt initial`.
    #[arg(long, conflicts_with = "u_opt")]
    pub u0: bool,
    /// Where u_opt is taken on the newest plan: elapsed (time since its solve started), initial
    /// (u(0), the paper's literal reading) or adopted (time since the loop adopted it, so the
    /// plan starts from u(0) when it arrives). Overrides experiment.u_opt.
    #[arg(long, value_parser = parse_u_opt, value_name = "MODE")]
    pub u_opt: Option<UOptMode>,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Keep only the summary (no trajectory.csv, no plots): constant memory for long runs.
    #[arg(long)]
    pub summary_only: bool,
}

fn parse_u_opt(s: &str) -> Result<UOptMode, String> {
    match s {
        "elapsed" => Ok(UOptMode::Elapsed),
        "initial" => Ok(UOptMode::Initial),
        "adopted" => Ok(UOptMode::Adopted),
        o => Err(format!(
            "unknown u_opt mode `{o}` (elapsed, initial, adopted)"
        )),
    }
}

fn parse_predictor(s: &str) -> Result<PredictorKind, String> {
    match s {
        "static" => Ok(PredictorKind::Static),
        "constant-velocity" => Ok(PredictorKind::ConstantVelocity),
        "turn-rate" => Ok(PredictorKind::TurnRate),
        o => Err(format!(
            "unknown predictor `{o}` (static, constant-velocity, turn-rate)"
        )),
    }
}

pub fn run(args: RunArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    let mut scenario = args.scenario.load()?;
    if let Some(d) = args.duration {
        scenario.experiment.duration_s = d;
    }
    if let Some(l) = args.latency {
        scenario.experiment.latency = LatencyModel::Fixed;
        scenario.experiment.latency_s = l;
    }
    if args.measured_latency {
        scenario.experiment.latency = LatencyModel::Measured;
    }
    if let Some(p) = args.predictor {
        scenario.experiment.predictor = p;
    }
    if args.no_apf {
        scenario.experiment.apf = false;
    }
    if args.no_safety_filter {
        scenario.experiment.safety_filter = false;
    }
    scenario.validate()?;
    let mut config = LoopConfig::from_scenario(&scenario);
    // `--paper` fixes the predictor and the APF in the scenario (`effective_*`); a flag given
    // beside it is still what the user asked for, so it wins over the paper's choice.
    if let Some(p) = args.predictor {
        config.predictor = p;
    }
    if args.no_apf {
        config.apf = None;
    }
    if args.u0 {
        config.u_opt = UOptMode::Initial;
    }
    if let Some(m) = args.u_opt {
        config.u_opt = m;
    }
    config.clock = if args.realtime {
        Clock::RealTime
    } else {
        Clock::Simulated
    };
    config.record_plans = !args.summary_only;
    config.record = !args.summary_only;

    let name = args.scenario.name(&scenario);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(args.scenario.folder_name(&scenario)));
    std::fs::create_dir_all(&out).map_err(at_path("cannot create folder", &out))?;

    let terminal = std::io::stderr().is_terminal();
    let mut progress = |t: f64, d: f64, legs: usize, collisions: usize| {
        if terminal {
            eprint!("\r  t = {t:6.1} / {d:.0} s   legs {legs:3}   collisions {collisions:4}");
            let _ = std::io::stderr().flush();
        }
    };
    // Ctrl-C (SIGINT) ends the run at the next control step; what was flown is written as
    // usual, marked `interrupted`. (A second handler cannot be installed: ignore that case.)
    let stop = config.stop.clone();
    let _ = ctrlc::set_handler(move || stop.raise());
    let result = closed_loop::run(&scenario, &config, Some(&mut progress))?;
    if terminal {
        eprintln!();
    }
    let s = &result.summary;
    // A run that never flew a plan only hovered with the APF: its clearance says nothing.
    let no_plan = plan_never_adopted(s);
    let verdict = if no_plan {
        "no_plan"
    } else if s.collisions > 0 {
        "collision"
    } else {
        "ok"
    };
    let mut summary_json = serde_json::to_value(s)?;
    if let Some(m) = summary_json.as_object_mut() {
        m.insert("verdict".into(), verdict.into());
    }

    let summary_path = out.join("summary.json");
    std::fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary_json)? + "\n",
    )
    .map_err(at_path("cannot write", &summary_path))?;
    if !args.summary_only {
        write_steps_csv(&out.join("trajectory.csv"), &result.steps)?;
        write_solves_csv(&out.join("solves.csv"), &result.solves)?;
        plots(&out, &scenario, &result)?;
    }

    if args.json {
        outln!("{}", serde_json::to_string_pretty(&summary_json)?);
    } else {
        let ok = |b: bool| {
            if no_plan {
                "NO PLAN"
            } else if b {
                "ok"
            } else {
                "CHECK"
            }
        };
        outln!(
            "uavtraj run: {name} ({:?} clock, {} s)",
            s.clock,
            s.sim_time_s
        );
        outln!("  {:<22} {:>12}   paper / target", "metric", "value");
        outln!(
            "  {:<22} {:>12}   0 ({})",
            "collisions",
            s.collisions,
            ok(s.collisions == 0)
        );
        outln!(
            "  {:<22} {:>12.4}   ≥ 0",
            "min clearance [m]",
            s.min_clearance_m
        );
        outln!("  {:<22} {:>12}", "legs completed", s.legs_completed);
        outln!(
            "  {:<22} {:>12.2}   ≈ 9 s (Fig. 7)",
            "mean leg time [s]",
            s.mean_leg_time_s
        );
        outln!(
            "  {:<22} {:>12}   ({} warm, {} cold retries, {} dropped)",
            "solves",
            s.solves,
            s.warm_solves,
            s.cold_retries,
            s.solves_dropped
        );
        outln!("  {:<22} {:>12}", "solve failures", s.solve_failures);
        outln!(
            "  {:<22} {:>12}   ({} proved infeasible, {} local, {} undetermined)",
            "plain NLP failed",
            s.infeasible_solves + s.local_failures + s.undetermined_failures,
            s.infeasible_solves,
            s.local_failures,
            s.undetermined_failures
        );
        outln!(
            "  {:<22} {:>12}   ({} with radii reduced, max σ {:.4} m)",
            "elastic plans",
            s.elastic_solves,
            s.elastic_cut_solves,
            s.elastic_max_reduction_m
        );
        outln!(
            "  {:<22} {:>12}   (no plan to the goal kept clear over the next {} s)",
            "escape plans",
            s.escape_solves,
            planner::planner::ESCAPE_HORIZON_S
        );
        outln!(
            "  {:<22} {:>12}   ({} certified after refinement)",
            "plans not certified",
            s.uncertified_solves,
            s.refined_solves
        );
        outln!(
            "  {:<22} {:>12}   median {:.2} / p95 {:.2} / max {:.2}",
            "solve time [ms]",
            "",
            s.solve_time_ms.median,
            s.solve_time_ms.p95,
            s.solve_time_ms.max
        );
        outln!(
            "  {:<22} {:>12.1}   ≈ 10 Hz",
            "optimizer rate [Hz]",
            s.optimizer_hz
        );
        outln!(
            "  {:<22} {:>12.1}   ≈ 60 Hz",
            "control rate [Hz]",
            s.control_hz
        );
        outln!(
            "  {:<22} {:>12.4}",
            "max APF correction [m]",
            s.apf_max_correction_m
        );
        if s.safety_filter {
            outln!(
                "  {:<22} {:>12}",
                "safety filter dashes",
                s.safety_filter_steps
            );
        }
        outln!("  {:<22} {:>12.2}", "wall time [s]", s.wall_time_s);
        outln!(
            "  latency {} {} s, predictor {}, constraint {}, cost {}, N = {}, linear solver {}, APF {}, safety filter {}",
            s.latency_model,
            s.latency_s,
            s.predictor,
            s.constraint_variant,
            s.cost,
            s.degree,
            s.linear_solver,
            if s.apf { "on" } else { "off" },
            if s.safety_filter { "on" } else { "off" }
        );
        if no_plan {
            outln!("  verdict: NO PLAN, {}", no_plan_reason(s));
        }
        if args.summary_only {
            outln!(
                "  wrote {}/summary.json (--summary-only: no trajectory, solves or plots)",
                out.display()
            );
        } else {
            outln!("  wrote {}/{{summary.json, trajectory.csv, solves.csv, topview_*.svg, clearance.svg, solve_times.svg}}", out.display());
        }
    }
    if no_plan {
        eprintln!("uavtraj run: {}", no_plan_reason(s));
    }
    if s.interrupted {
        eprintln!(
            "uavtraj run: interrupted at t = {:.2} s of {} s; wrote what was flown to {}",
            s.sim_time_s,
            scenario.experiment.duration_s,
            out.display()
        );
    }
    // 130: interrupted (128 + SIGINT, the shell's convention); 1: collisions; 3: no plan was
    // ever adopted (every solve failed or was dropped).
    Ok(if s.interrupted {
        ExitCode::from(130)
    } else if no_plan {
        ExitCode::from(3)
    } else if s.collisions == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn plots(out: &Path, scenario: &Scenario, r: &RunResult) -> Result<(), Box<dyn std::error::Error>> {
    let b = &scenario.bounds;
    let limits = (
        b.position_lower[0] - 0.2,
        b.position_upper[0] + 0.2,
        b.position_lower[1] - 0.2,
        b.position_upper[1] + 0.2,
    );
    // Top views of the first legs (like the paper's Fig. 7): flown path, obstacle disks at the
    // window's middle, obstacle tracks, and the plans adopted in the window.
    let mut bounds = vec![0.0];
    bounds.extend(r.goal_times.iter().copied().take(4));
    if bounds.len() == 1 {
        bounds.push(r.steps.last().map_or(0.0, |s| s.t));
    }
    for (w, win) in bounds.windows(2).enumerate() {
        let (t0, t1) = (win[0], win[1]);
        let in_win: Vec<_> = r.steps.iter().filter(|s| s.t >= t0 && s.t <= t1).collect();
        if in_win.is_empty() {
            continue;
        }
        let mid = &in_win[in_win.len() / 2];
        let plans: Vec<_> = r
            .solves
            .iter()
            .filter(|s| s.started_at >= t0 && s.started_at < t1)
            .filter_map(|s| s.plan.as_deref())
            .collect();
        let stride = (plans.len() / 6).max(1);
        let shown: Vec<_> = plans.into_iter().step_by(stride).collect();
        let view = TopView {
            title: format!(
                "leg {}: t = {:.1}–{:.1} s, {} plans shown",
                w + 1,
                t0,
                t1,
                shown.len()
            ),
            plans: shown,
            flown: in_win
                .iter()
                .map(|s| (s.position[0], s.position[1]))
                .collect(),
            disks: scenario
                .obstacles
                .iter()
                .zip(&mid.obstacles)
                .map(|(o, p)| ((p[0], p[1]), o.radius))
                .collect(),
            tracks: (0..scenario.obstacles.len())
                .map(|k| {
                    in_win
                        .iter()
                        .map(|s| (s.obstacles[k][0], s.obstacles[k][1]))
                        .collect()
                })
                .collect(),
            limits,
            markers: vec![
                (scenario.uav.start[0], scenario.uav.start[1]),
                (scenario.uav.goal[0], scenario.uav.goal[1]),
            ],
        };
        draw_top_view(&out.join(format!("topview_{}.svg", w + 1)), &view)?;
    }
    let clearance: Vec<(f64, f64)> = r.steps.iter().map(|s| (s.t, s.clearance)).collect();
    draw_lines(
        &out.join("clearance.svg"),
        "clearance ‖x − p‖ − R",
        "t [s]",
        "clearance [m]",
        &[("clearance", clearance)],
        Some(0.0),
    )?;
    let times: Vec<f64> = r
        .solves
        .iter()
        .filter(|s| s.status != "injected_failure")
        .map(|s| s.solve_time_ms)
        .collect();
    draw_histogram(
        &out.join("solve_times.svg"),
        "solve time per optimizer slot",
        "solve time [ms]",
        &times,
        30,
    )?;
    Ok(())
}
