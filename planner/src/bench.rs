//! The measurements behind `uavtraj bench`: a benchmark report that needs nothing but the binary.
//!
//! Criterion benchmarks in `benches/` measure the same things more carefully; this module is the
//! quick, self-contained version that prints one table against the paper's figures.

use crate::apf::{correction, ApfSettings};
use crate::closed_loop::{run, LoopConfig};
use crate::planner::{Budget, Planner, SolveMode};
use crate::scenario::{ObstacleMotion, ObstacleSpec, Scenario};
use crate::PlanError;
use serde::Serialize;
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSettings {
    /// Polynomial degrees N (N + 1 nodes each), as `transcription.nodes`.
    pub degrees: Vec<usize>,
    /// Repetitions of each cold solve.
    pub cold_repeats: usize,
    /// Warm re-solves of the receding-horizon sequence (each after 0.1 s).
    pub warm_steps: usize,
    /// Simulated seconds of the closed-loop measurement.
    pub loop_seconds: f64,
}

impl BenchSettings {
    /// The full report: N = 8, 16, 32, 64, the 150 s lab loop.
    pub fn full() -> Self {
        Self {
            degrees: vec![8, 16, 32, 64],
            cold_repeats: 5,
            warm_steps: 20,
            loop_seconds: 150.0,
        }
    }
    /// A quick report: N = 8, 16, 32, a 20 s loop.
    pub fn quick() -> Self {
        Self {
            degrees: vec![8, 16, 32],
            cold_repeats: 2,
            warm_steps: 10,
            loop_seconds: 20.0,
        }
    }
}

/// Cold and warm solve figures at one N.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveRow {
    /// Polynomial degree N.
    pub degree: usize,
    /// Nodes per phase, N + 1.
    pub nodes_per_phase: usize,
    /// Variables of the NLP.
    pub variables: usize,
    /// Constraints of the NLP.
    pub constraints: usize,
    /// Median cold solve, ms.
    pub cold_ms: f64,
    /// Iterations of a cold solve.
    pub cold_iterations: f64,
    /// Median warm re-solve of the receding-horizon sequence, ms.
    pub warm_ms: f64,
    /// Worst warm re-solve, ms.
    pub warm_worst_ms: f64,
    /// Mean warm iterations.
    pub warm_iterations: f64,
    /// Share of warm solve time spent in our callbacks (function and derivative evaluation).
    pub callback_share: f64,
    /// Warm re-solves that did not converge.
    pub warm_failures: usize,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// One row per N.
    pub solves: Vec<SolveRow>,
    /// Optimizer rate a warm N = 16 re-solve allows, Hz (1 / median).
    pub optimizer_hz: f64,
    /// The paper's optimizer rate, Hz.
    pub paper_optimizer_hz: f64,
    /// APF correction with 4 obstacles, ns per step.
    pub apf_ns: f64,
    /// APF rate that allows, Hz.
    pub apf_hz: f64,
    /// The paper's APF rate, Hz.
    pub paper_apf_hz: f64,
    /// Simulated seconds of the closed loop measured.
    pub loop_sim_s: f64,
    /// Its wall time, s.
    pub loop_wall_s: f64,
    /// Ipopt version.
    pub ipopt: String,
    /// The linear solver of every solve (the scenario default, `mumps` or `builtin`).
    pub linear_solver: String,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Cold solves and the receding-horizon sequence of the lab problem at degree `n`.
///
/// The planner is made by [`Planner::from_scenario`], as `uavtraj run` and `uavtraj solve` make
/// theirs, so a row at `N` measures the problem those commands solve at `nodes = N`.
pub fn solve_row(n: usize, settings: &BenchSettings) -> Result<SolveRow, PlanError> {
    let mut s = Scenario::lab();
    s.transcription.nodes = n;
    let predictor = s.effective_predictor();
    let mut cold_ms = Vec::new();
    let mut cold_it = Vec::new();
    let mut planner = Planner::from_scenario(&s)?;
    let mut first = None;
    for _ in 0..settings.cold_repeats.max(1) {
        let plan = planner.solve(SolveMode::Cold, &Budget::default())?;
        cold_ms.push(plan.solve_time().as_secs_f64() * 1e3);
        cold_it.push(plan.iterations() as f64);
        first = Some(plan);
    }
    let mut plan = first.ok_or_else(|| PlanError::Internal("no cold solve".into()))?;
    let (mut warm_ms, mut warm_it, mut cb, mut total, mut failures) =
        (Vec::new(), Vec::new(), 0.0, 0.0, 0);
    for k in 1..=settings.warm_steps {
        let t = 0.1 * k as f64;
        planner.set_start(plan.trajectory.position(t), t)?;
        planner.set_obstacles(vec![s.prediction_at(0, t, predictor)])?;
        let next = planner.solve(SolveMode::Warm, &Budget::default())?;
        warm_ms.push(next.solve_time().as_secs_f64() * 1e3);
        warm_it.push(next.total_iterations() as f64);
        cb += next.callback_time().as_secs_f64();
        total += next.solve_time().as_secs_f64();
        if !next.converged() {
            failures += 1;
        } else {
            plan = next;
        }
    }
    let worst = warm_ms.iter().copied().fold(0.0, f64::max);
    Ok(SolveRow {
        degree: planner.degree().get(),
        nodes_per_phase: planner.degree().node_count(),
        variables: planner.num_variables(),
        constraints: planner.num_constraints(),
        cold_ms: median(&mut cold_ms),
        cold_iterations: median(&mut cold_it),
        warm_ms: median(&mut warm_ms),
        warm_worst_ms: worst,
        warm_iterations: warm_it.iter().sum::<f64>() / warm_it.len().max(1) as f64,
        callback_share: if total > 0.0 { cb / total } else { 0.0 },
        warm_failures: failures,
    })
}

/// Nanoseconds per APF correction with four obstacles.
pub fn apf_ns() -> f64 {
    let s = ApfSettings::default();
    let obstacles = [
        ([0.3, 0.1, 0.75], 0.5),
        ([-0.4, 0.2, 0.8], 0.5),
        ([0.9, -0.6, 0.75], 0.3),
        ([1.2, 1.0, 0.7], 0.4),
    ];
    let reps = 200_000;
    let start = Instant::now();
    let mut acc = [0.0; 3];
    for k in 0..reps {
        let x = [0.001 * (k % 1000) as f64, -0.5, 0.75];
        let c = correction(
            &s,
            std::hint::black_box(x),
            std::hint::black_box(&obstacles),
        );
        acc[0] += c[0];
    }
    std::hint::black_box(acc);
    start.elapsed().as_secs_f64() * 1e9 / reps as f64
}

/// Runs the whole report.
pub fn run_report(
    settings: &BenchSettings,
    mut progress: impl FnMut(&str),
) -> Result<BenchReport, PlanError> {
    let mut rows = Vec::new();
    for &n in &settings.degrees {
        progress(&format!("solves at N = {n}"));
        rows.push(solve_row(n, settings)?);
    }
    progress("APF step");
    let apf = apf_ns();
    progress(&format!(
        "closed loop, {} s simulated",
        settings.loop_seconds
    ));
    let mut s = Scenario::lab();
    s.experiment.duration_s = settings.loop_seconds;
    let started = Instant::now();
    run(&s, &LoopConfig::from_scenario(&s), None)?;
    let loop_wall = started.elapsed().as_secs_f64();
    let warm16 = rows
        .iter()
        .find(|r| r.degree == 16)
        .map_or(f64::NAN, |r| r.warm_ms);
    Ok(BenchReport {
        solves: rows,
        optimizer_hz: 1e3 / warm16,
        paper_optimizer_hz: 10.0,
        apf_ns: apf,
        apf_hz: 1e9 / apf,
        paper_apf_hz: 60.0,
        loop_sim_s: settings.loop_seconds,
        loop_wall_s: loop_wall,
        ipopt: ipopt::ipopt_version().to_owned(),
        linear_solver: Scenario::lab().solver.linear_solver.as_str().to_owned(),
    })
}

/// A lab scenario with `count` obstacles: the lab's circling one plus static ones beside the path.
pub fn lab_with_obstacles(count: usize) -> Scenario {
    let mut s = Scenario::lab();
    let extra = [[0.9, -0.6, 0.75], [-0.8, 0.7, 0.75], [0.6, 1.2, 0.75]];
    for p in extra.iter().take(count.saturating_sub(1)) {
        s.obstacles.push(ObstacleSpec {
            radius: 0.3,
            motion: ObstacleMotion::Static { position: *p },
        });
    }
    s
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "uavtraj bench (Ipopt {}, {} linear solver, lab problem, 1 obstacle)",
            self.ipopt, self.linear_solver
        )?;
        writeln!(
            f,
            "  {:>3} {:>5} {:>5} {:>5} | {:>9} {:>6} | {:>9} {:>9} {:>7} | {:>9}",
            "N",
            "nodes",
            "vars",
            "cons",
            "cold ms",
            "iter",
            "warm ms",
            "worst ms",
            "iter",
            "callbacks"
        )?;
        for r in &self.solves {
            writeln!(
                f,
                "  {:>3} {:>5} {:>5} {:>5} | {:>9.2} {:>6.0} | {:>9.2} {:>9.2} {:>7.1} | {:>8.1}%{}",
                r.degree,
                r.nodes_per_phase,
                r.variables,
                r.constraints,
                r.cold_ms,
                r.cold_iterations,
                r.warm_ms,
                r.warm_worst_ms,
                r.warm_iterations,
                100.0 * r.callback_share,
                if r.warm_failures > 0 {
                    format!("  ({} warm failures)", r.warm_failures)
                } else {
                    String::new()
                }
            )?;
        }
        writeln!(
            f,
            "  optimizer rate (warm, N = 16): {:8.0} Hz   paper: {:.0} Hz   ({:.0}x)",
            self.optimizer_hz,
            self.paper_optimizer_hz,
            self.optimizer_hz / self.paper_optimizer_hz
        )?;
        writeln!(
            f,
            "  APF step (4 obstacles): {:6.0} ns = {:8.0} Hz   paper: {:.0} Hz",
            self.apf_ns, self.apf_hz, self.paper_apf_hz
        )?;
        write!(
            f,
            "  closed loop: {:.0} s simulated in {:.2} s wall",
            self.loop_sim_s, self.loop_wall_s
        )
    }
}
