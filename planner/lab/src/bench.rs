//! The measurements behind `uavtraj bench`: a benchmark report that needs nothing but the binary.
//!
//! Criterion benchmarks in `benches/` measure the same things more carefully; this module is the
//! quick, self-contained version that prints one table against the paper's figures.

use planner::apf::{correction, ApfSettings};
use planner::PlanError;
use planner::{Budget, Plan, SolveMode};
use serde::Serialize;
use sim::closed_loop::{run, LoopConfig};
use sim::scenario::{ObstacleMotion, ObstacleSpec, Scenario};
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
    /// `solver.coarse_degree` of the solves at each N (0: every cold solve from the fresh
    /// guess); `None`: the lab scenario's (16). The closed loop runs the lab as it is.
    pub coarse_degree: Option<u32>,
}

impl BenchSettings {
    /// The full report: N = 8, 16, 32, 64, the 150 s lab loop.
    pub fn full() -> Self {
        Self {
            degrees: vec![8, 16, 32, 64],
            cold_repeats: 5,
            warm_steps: 20,
            loop_seconds: 150.0,
            coarse_degree: None,
        }
    }
    /// A quick report: N = 8, 16, 32, a 20 s loop.
    pub fn quick() -> Self {
        Self {
            degrees: vec![8, 16, 32],
            cold_repeats: 2,
            warm_steps: 10,
            loop_seconds: 20.0,
            coarse_degree: None,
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
    /// Iterations of a cold solve (median; all its attempts, as `total_iterations`).
    pub cold_iterations: f64,
    /// Cold solves that did not converge (at N = 64 the 1 s CPU cap binds on a busy machine,
    /// and the warm sequence then starts from that unconverged plan).
    pub cold_failures: usize,
    /// Median warm re-solve of the receding-horizon sequence, ms.
    pub warm_ms: f64,
    /// Worst warm re-solve, ms.
    pub warm_worst_ms: f64,
    /// 95th percentile (nearest rank) of the warm re-solves, ms: with the quick report's 10
    /// re-solves the worst, with the full report's 20 the second worst.
    pub warm_p95_ms: f64,
    /// Mean warm iterations.
    pub warm_iterations: f64,
    /// Share of warm solve time spent in our callbacks (function and derivative evaluation).
    pub callback_share: f64,
    /// Warm re-solves that did not converge.
    pub warm_failures: usize,
    /// Where the time of a cold solve goes (mean over the repeats).
    pub cold_split: TimeSplit,
    /// Where the time of a warm re-solve goes (mean over the sequence).
    pub warm_split: TimeSplit,
}

/// Where the time of a solve goes, mean per solve. The linear solver's parts come from the
/// built-in solver's per-thread counters (`ipopt::builtin_counters`); with MUMPS they are not
/// available, and everything outside our callbacks counts as Ipopt.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TimeSplit {
    /// Whole solve, ms.
    pub total_ms: f64,
    /// Factorizations of the KKT matrix, ms.
    pub factorization_ms: f64,
    /// Triangular solves with the factors, ms.
    pub triangular_ms: f64,
    /// Symbolic analyses (one per solve), ms.
    pub analysis_ms: f64,
    /// Our function and derivative evaluations, ms.
    pub callbacks_ms: f64,
    /// The rest: Ipopt's own work (and the planner's set-up around the solve), ms.
    pub ipopt_ms: f64,
    /// Iterations per solve.
    pub iterations: f64,
    /// Factorizations per iteration (inertia correction adds factorizations).
    pub factorizations_per_iteration: f64,
    /// Share of the factorizations that took the pivoted path.
    pub pivoted_share: f64,
    /// The linear solver's counters were available (built-in solver).
    pub counted: bool,
    /// [`Self::ipopt_ms`] of each solve against its iterations, fitted by least squares over
    /// the solves: what a solve costs in Ipopt's own work however few its iterations, and what
    /// each iteration adds. `None` where the solves do not take at least two different
    /// numbers of iterations (the cold repeats of one problem).
    pub ipopt_fit: Option<IterationFit>,
}

/// A straight line `ms = per_solve_ms + per_iteration_ms × iterations`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IterationFit {
    /// The intercept: time of a solve that takes no iteration, ms.
    pub per_solve_ms: f64,
    /// The slope: time each iteration adds, ms.
    pub per_iteration_ms: f64,
}

impl IterationFit {
    /// The least-squares line through `(iterations, ms)` points; `None` with fewer than two
    /// different iteration counts (no slope to fit) or a non-finite point.
    pub fn least_squares(points: &[(f64, f64)]) -> Option<Self> {
        if points.len() < 2 || points.iter().any(|(x, y)| !x.is_finite() || !y.is_finite()) {
            return None;
        }
        let n = points.len() as f64;
        let mean_x = points.iter().map(|p| p.0).sum::<f64>() / n;
        let mean_y = points.iter().map(|p| p.1).sum::<f64>() / n;
        // Centred sums: the textbook `n Σxy − Σx Σy` loses digits when the counts are large.
        let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
        let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
        if sxx == 0.0 {
            return None;
        }
        let slope = sxy / sxx;
        Some(IterationFit {
            per_solve_ms: mean_y - slope * mean_x,
            per_iteration_ms: slope,
        })
    }
}

/// Sums solves into a [`TimeSplit`].
#[derive(Debug, Default)]
struct SplitSum {
    solves: usize,
    total: f64,
    callbacks: f64,
    iterations: f64,
    kkt: Option<ipopt::KktCounters>,
    /// Per solve: (iterations, Ipopt's own ms, whether the KKT counters were read), for
    /// [`TimeSplit::ipopt_fit`].
    own: Vec<(f64, f64, bool)>,
}

impl SplitSum {
    /// Solves `f` (one `planner.solve`) with the counters read around it.
    fn measure(&mut self, f: impl FnOnce() -> Result<Plan, PlanError>) -> Result<Plan, PlanError> {
        let before = ipopt::builtin_counters();
        let plan = f()?;
        let after = ipopt::builtin_counters();
        self.solves += 1;
        self.total += plan.solve_time().as_secs_f64();
        self.callbacks += plan.callback_time().as_secs_f64();
        self.iterations += f64::from(plan.total_iterations());
        // The library is loaded by the first built-in solve: count from then on (its analysis
        // and first factorizations happened before `before` could be read, so skip that solve).
        let mut own = plan.solve_time().as_secs_f64() - plan.callback_time().as_secs_f64();
        let counted = before.is_some() && after.is_some();
        if let (Some(b), Some(a)) = (before, after) {
            let d = a.since(&b);
            let sum = self.kkt.get_or_insert_with(Default::default);
            *sum = sum.plus(&d);
            own -= (d.factorization_ns + d.solve_ns + d.analysis_ns) as f64 * 1e-9;
        }
        self.own.push((
            f64::from(plan.total_iterations()),
            own.max(0.0) * 1e3,
            counted,
        ));
        Ok(plan)
    }

    fn split(&self) -> TimeSplit {
        let n = self.solves.max(1) as f64;
        let ms = |ns: u64| ns as f64 * 1e-6 / n;
        let (total, callbacks) = (self.total * 1e3 / n, self.callbacks * 1e3 / n);
        let iterations = self.iterations / n;
        // With the counters, only the solves whose KKT time could be taken out.
        let points: Vec<(f64, f64)> = self
            .own
            .iter()
            .filter(|p| p.2 || self.kkt.is_none())
            .map(|p| (p.0, p.1))
            .collect();
        let ipopt_fit = IterationFit::least_squares(&points);
        match self.kkt {
            Some(k) => {
                let (fact, tri, an) = (ms(k.factorization_ns), ms(k.solve_ns), ms(k.analysis_ns));
                TimeSplit {
                    total_ms: total,
                    factorization_ms: fact,
                    triangular_ms: tri,
                    analysis_ms: an,
                    callbacks_ms: callbacks,
                    ipopt_ms: (total - fact - tri - an - callbacks).max(0.0),
                    iterations,
                    factorizations_per_iteration: k.factorizations as f64
                        / (iterations * n).max(1.0),
                    pivoted_share: k.pivoted as f64 / (k.factorizations as f64).max(1.0),
                    counted: true,
                    ipopt_fit,
                }
            }
            None => TimeSplit {
                total_ms: total,
                callbacks_ms: callbacks,
                ipopt_ms: (total - callbacks).max(0.0),
                iterations,
                ipopt_fit,
                ..TimeSplit::default()
            },
        }
    }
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
    /// `solver.coarse_degree` of the solves at each N: a cold solve of degree `N ≥ 4c` starts
    /// from a solve at degree `c`, whose iterations and time its figures include; 0: off.
    pub coarse_degree: u32,
    /// Share of the machine's CPU time that its hypervisor gave to others while the report ran
    /// ("steal" in `/proc/stat`), 0..=1; `None` where the kernel does not say. The development
    /// machine read 0.5 on some evenings, and then every time in the report is up to twice what
    /// the same build takes on a quiet host.
    pub steal_share: Option<f64>,
}

/// Cumulative CPU time of the whole machine, in the kernel's ticks: (all of it, stolen).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuTicks {
    /// user + nice + system + idle + iowait + irq + softirq + steal.
    pub total: u64,
    /// steal: time a virtual CPU was ready to run while the hypervisor ran something else.
    pub steal: u64,
}

impl CpuTicks {
    /// The machine's counters now (Linux: the `cpu` line of `/proc/stat`).
    pub fn now() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The `cpu` line of a `/proc/stat` text; `None` when it is missing or has fewer than the
    /// eight fields up to steal (kernels before 2.6.11).
    pub fn parse(stat: &str) -> Option<Self> {
        let line = stat
            .lines()
            .find(|l| l.split_whitespace().next() == Some("cpu"))?;
        let fields: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .take(8)
            .map(|f| f.parse().ok())
            .collect::<Option<_>>()?;
        (fields.len() == 8).then(|| Self {
            total: fields.iter().sum(),
            steal: fields[7],
        })
    }

    /// Share of the ticks between `self` and a later reading `later` that were stolen.
    pub fn steal_share_until(&self, later: &Self) -> Option<f64> {
        let total = later.total.checked_sub(self.total)?;
        let steal = later.steal.checked_sub(self.steal)?;
        (total > 0).then(|| steal as f64 / total as f64)
    }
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
/// The planner is made by [`Scenario::planner`](sim::scenario::Scenario::planner), as `uavtraj run` and `uavtraj solve` make
/// theirs, so a row at `N` measures the problem those commands solve at `nodes = N`.
pub fn solve_row(n: usize, settings: &BenchSettings) -> Result<SolveRow, PlanError> {
    let mut s = Scenario::lab();
    s.transcription.nodes = n;
    if let Some(c) = settings.coarse_degree {
        s.solver.coarse_degree = c;
    }
    let predictor = s.effective_predictor();
    let mut cold_ms = Vec::new();
    let mut cold_it = Vec::new();
    let mut planner = s.planner()?;
    let mut first = None;
    // One cold solve first, unmeasured, so that the linear solver's library is loaded and its
    // counters readable for every measured solve.
    planner.solve(SolveMode::Cold, &Budget::default())?;
    let mut cold_split = SplitSum::default();
    let mut cold_failures = 0;
    for _ in 0..settings.cold_repeats.max(1) {
        let plan = cold_split.measure(|| planner.solve(SolveMode::Cold, &Budget::default()))?;
        cold_ms.push(plan.solve_time().as_secs_f64() * 1e3);
        cold_it.push(plan.total_iterations() as f64);
        cold_failures += usize::from(!plan.converged());
        first = Some(plan);
    }
    let mut plan = first.ok_or_else(|| PlanError::Internal("no cold solve".into()))?;
    let (mut warm_ms, mut warm_it, mut cb, mut total, mut failures) =
        (Vec::new(), Vec::new(), 0.0, 0.0, 0);
    let mut warm_split = SplitSum::default();
    for k in 1..=settings.warm_steps {
        let t = 0.1 * k as f64;
        planner.set_start(plan.trajectory.position(t), t)?;
        planner.set_obstacles(vec![s.prediction_at(0, t, predictor)])?;
        let next = warm_split.measure(|| planner.solve(SolveMode::Warm, &Budget::default()))?;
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
    let p95 = if warm_ms.is_empty() {
        f64::NAN
    } else {
        sim::closed_loop::Percentiles::of(&warm_ms).p95
    };
    Ok(SolveRow {
        degree: planner.degree().get(),
        nodes_per_phase: planner.degree().node_count(),
        variables: planner.num_variables(),
        constraints: planner.num_constraints(),
        cold_ms: median(&mut cold_ms),
        cold_iterations: median(&mut cold_it),
        cold_failures,
        warm_ms: median(&mut warm_ms),
        warm_worst_ms: worst,
        warm_p95_ms: p95,
        warm_iterations: warm_it.iter().sum::<f64>() / warm_it.len().max(1) as f64,
        callback_share: if total > 0.0 { cb / total } else { 0.0 },
        warm_failures: failures,
        cold_split: cold_split.split(),
        warm_split: warm_split.split(),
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
    let ticks = CpuTicks::now();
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
        coarse_degree: settings
            .coarse_degree
            .unwrap_or(Scenario::lab().solver.coarse_degree),
        steal_share: ticks
            .zip(CpuTicks::now())
            .and_then(|(a, b)| a.steal_share_until(&b)),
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
            "uavtraj bench (Ipopt {}, {} linear solver, lab problem, 1 obstacle; {})",
            self.ipopt,
            self.linear_solver,
            match self.coarse_degree {
                0 => "cold solves from the fresh guess".to_owned(),
                c => format!(
                    "cold solves at N >= {} start from one at degree {c}, included",
                    planner::planner::COARSE_START_MIN_RATIO * c as usize
                ),
            }
        )?;
        writeln!(
            f,
            "  {:>3} {:>5} {:>5} {:>5} | {:>9} {:>6} | {:>9} {:>9} {:>9} {:>7} | {:>9}",
            "N",
            "nodes",
            "vars",
            "cons",
            "cold ms",
            "iter",
            "warm ms",
            "p95 ms",
            "worst ms",
            "iter",
            "callbacks"
        )?;
        for r in &self.solves {
            writeln!(
                f,
                "  {:>3} {:>5} {:>5} {:>5} | {:>9.2} {:>6.0} | {:>9.2} {:>9.2} {:>9.2} {:>7.1} | {:>8.1}%{}",
                r.degree,
                r.nodes_per_phase,
                r.variables,
                r.constraints,
                r.cold_ms,
                r.cold_iterations,
                r.warm_ms,
                r.warm_p95_ms,
                r.warm_worst_ms,
                r.warm_iterations,
                100.0 * r.callback_share,
                match (r.cold_failures, r.warm_failures) {
                    (0, 0) => String::new(),
                    (0, w) => format!("  ({w} warm failures)"),
                    (c, 0) => format!("  ({c} cold not converged)"),
                    (c, w) => format!("  ({c} cold not converged, {w} warm failures)"),
                }
            )?;
        }
        writeln!(
            f,
            "  where a solve's time goes (mean per solve, ms; KKT parts from the built-in solver's counters)"
        )?;
        writeln!(
            f,
            "  {:>3} {:>4} | {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} | {:>6} {:>8} {:>8}",
            "N",
            "",
            "total",
            "factor",
            "solves",
            "analyse",
            "callbacks",
            "ipopt",
            "iter",
            "fact/it",
            "pivoted"
        )?;
        for r in &self.solves {
            for (name, s) in [("cold", &r.cold_split), ("warm", &r.warm_split)] {
                let kkt = |v: f64| {
                    if s.counted {
                        format!("{v:8.2}")
                    } else {
                        format!("{:>8}", "-")
                    }
                };
                writeln!(
                    f,
                    "  {:>3} {:>4} | {:8.2} {} {} {} {:9.2} {:8.2} | {:6.1} {} {}",
                    r.degree,
                    name,
                    s.total_ms,
                    kkt(s.factorization_ms),
                    kkt(s.triangular_ms),
                    kkt(s.analysis_ms),
                    s.callbacks_ms,
                    s.ipopt_ms,
                    s.iterations,
                    kkt(s.factorizations_per_iteration),
                    if s.counted {
                        format!("{:7.0}%", 100.0 * s.pivoted_share)
                    } else {
                        format!("{:>8}", "-")
                    },
                )?;
            }
        }
        let fits: Vec<String> = self
            .solves
            .iter()
            .filter_map(|r| {
                r.warm_split.ipopt_fit.map(|fit| {
                    format!(
                        "N = {} {:.2} + {:.3}",
                        r.degree, fit.per_solve_ms, fit.per_iteration_ms
                    )
                })
            })
            .collect();
        if !fits.is_empty() {
            writeln!(
                f,
                "  ipopt per warm solve, ms per solve + ms per iteration (least squares): {}",
                fits.join(", ")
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
        )?;
        match self.steal_share {
            Some(s) if s >= 0.05 => write!(
                f,
                "\n  the hypervisor took {:.0} % of this machine's CPU time during the report: \
                 these times are inflated; compare runs only from quiet periods",
                100.0 * s
            ),
            Some(s) => write!(
                f,
                "\n  CPU time stolen by the hypervisor: {:.1} %",
                100.0 * s
            ),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{CpuTicks, IterationFit};

    /// Points on a known line give it back (intercept and slope computed by hand), and points
    /// off it give the line of the normal equations, here worked out in closed form.
    #[test]
    fn the_fit_of_ipopts_work_is_the_least_squares_line() {
        let on = [
            (3.0, 0.29 + 0.144 * 3.0),
            (17.0, 0.29 + 0.144 * 17.0),
            (5.0, 1.01),
        ];
        let fit = IterationFit::least_squares(&on).unwrap();
        assert!((fit.per_iteration_ms - 0.144).abs() < 1e-12, "{fit:?}");
        assert!((fit.per_solve_ms - 0.29).abs() < 1e-12, "{fit:?}");
        // (0, 0), (1, 1), (2, 1): x̄ = 1, ȳ = 2/3, Sxx = 2, Sxy = 1 → slope 1/2, intercept 1/6.
        let fit = IterationFit::least_squares(&[(0.0, 0.0), (1.0, 1.0), (2.0, 1.0)]).unwrap();
        assert!((fit.per_iteration_ms - 0.5).abs() < 1e-15, "{fit:?}");
        assert!((fit.per_solve_ms - 1.0 / 6.0).abs() < 1e-15, "{fit:?}");
        // No slope without two different iteration counts; no line through a NaN.
        assert_eq!(IterationFit::least_squares(&[(4.0, 1.0), (4.0, 2.0)]), None);
        assert_eq!(IterationFit::least_squares(&[(4.0, 1.0)]), None);
        assert_eq!(IterationFit::least_squares(&[]), None);
        assert_eq!(
            IterationFit::least_squares(&[(1.0, f64::NAN), (2.0, 1.0)]),
            None
        );
    }

    #[test]
    fn steal_is_read_from_the_machines_cpu_line() {
        // Two readings of a 2-CPU machine; guest and guest_nice (the last two) are already
        // counted in user and must not be added again.
        let before = "cpu  100 5 50 800 10 2 3 30 7 1\ncpu0 60 2 25 400 5 1 2 15 4 0\n";
        let after = "cpu0 1 1 1 1 1 1 1 1\ncpu  200 5 100 1500 10 2 3 180 9 1\nintr 5\n";
        let (a, b) = (
            CpuTicks::parse(before).expect("before"),
            CpuTicks::parse(after).expect("after"),
        );
        assert_eq!(
            a,
            CpuTicks {
                total: 1000,
                steal: 30
            }
        );
        assert_eq!(
            b,
            CpuTicks {
                total: 2000,
                steal: 180
            }
        );
        // 150 stolen of 1000 ticks.
        assert_eq!(a.steal_share_until(&b), Some(0.15));
        // Counters that went backwards (another boot) or did not move give no share.
        assert_eq!(b.steal_share_until(&a), None);
        assert_eq!(a.steal_share_until(&a), None);
    }

    #[test]
    fn a_cpu_line_without_steal_gives_nothing() {
        assert_eq!(CpuTicks::parse("cpu  100 5 50 800 10 2 3\n"), None);
        assert_eq!(CpuTicks::parse("cpu0 1 2 3 4 5 6 7 8\n"), None);
        assert_eq!(CpuTicks::parse("cpu  1 2 x 4 5 6 7 8\n"), None);
    }
}
