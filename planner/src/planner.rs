//! The receding-horizon planner: created once, re-solved with a new start, moved obstacles and
//! maybe a new goal; warm-started from the previous solution shifted by the elapsed time.

use crate::cgl::{Cgl, Degree};
use crate::obstacle::ObstacleModel;
use crate::plan::{plan_of, trajectory_of, Attempt, Plan, Trajectory, CERTIFICATE_TOLERANCE_M};
use crate::transcription::{ProblemData, Transcription, START_INSIDE_SHRINK};
use crate::vec3::dist;
use crate::warm;
use crate::PlanError;
use autodiff::{hessian_options, HessianMode};
use ipopt::{Control, Iterate, IterationInfo, Options, Solver, Start, Status};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Hessian of the Lagrangian given to Ipopt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HessianKind {
    /// Exact, by dual numbers (`"exact"`).
    Exact,
    /// Ipopt's limited-memory quasi-Newton approximation (`"lbfgs"`).
    Lbfgs,
}
toml_names!(HessianKind { Exact => "exact", Lbfgs => "lbfgs" });

/// The sparse linear solver behind Ipopt's Newton steps (see `ipopt::LinearSolver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolverKind {
    /// The built-in solver when its library is found, else MUMPS (`"auto"`, the default): chosen
    /// by [`LinearSolverKind::resolve`] when a planner is made, so that reading a scenario never
    /// depends on what has been built.
    Auto,
    /// Debian's MUMPS 5.5 (`"mumps"`): not thread-safe, solves are serialized process-wide.
    Mumps,
    /// The workspace's own sparse LDLᵀ behind Ipopt's MA27 interface (`"builtin"`): no global
    /// state, no lock.
    Builtin,
}
toml_names!(LinearSolverKind { Auto => "auto", Mumps => "mumps", Builtin => "builtin" });

impl LinearSolverKind {
    /// The solver `"auto"` stands for here and now: [`LinearSolverKind::Builtin`] when its
    /// library is found (see `ipopt::builtin_library_path`), else [`LinearSolverKind::Mumps`];
    /// the other kinds are themselves.
    pub fn resolve(self) -> LinearSolverKind {
        match self {
            LinearSolverKind::Auto if ipopt::builtin_library_path().is_ok() => {
                LinearSolverKind::Builtin
            }
            LinearSolverKind::Auto => LinearSolverKind::Mumps,
            other => other,
        }
    }

    /// The `ipopt` crate's solver for this kind, resolved (see [`LinearSolverKind::resolve`]).
    pub fn to_ipopt(self) -> ipopt::LinearSolver {
        match self.resolve() {
            LinearSolverKind::Mumps => ipopt::LinearSolver::Mumps,
            LinearSolverKind::Builtin | LinearSolverKind::Auto => ipopt::LinearSolver::Builtin,
        }
    }
}

/// Solver settings of a planner (the `[solver]` table of a scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    /// Exact Hessian (default) or L-BFGS.
    pub hessian: HessianKind,
    /// Ipopt's `tol`.
    pub tolerance: f64,
    /// Iteration cap of a cold solve.
    pub max_iterations: i32,
    /// Iteration cap of a warm re-solve.
    pub warm_max_iterations: i32,
    /// CPU-time cap of every solve, seconds (`max_cpu_time`).
    pub max_time_s: f64,
    /// Raw Ipopt options merged last into every solve (advanced; names and types are checked).
    /// A linear solver chosen here with [`Options::with_linear_solver`] wins over
    /// [`Self::linear_solver`], and a `mu_init` over [`COLD_MU_INIT`] and
    /// [`COARSE_START_MU_INIT`] (warm solves take theirs from [`Self::warm_options`]).
    pub extra_options: Options,
    /// Raw Ipopt options merged into warm solves only, over [`ipopt::default_warm_options`].
    pub warm_options: Options,
    /// The linear solver.
    pub linear_solver: ipopt::LinearSolver,
    /// Re-solves with inflated obstacles that make a plan's certificate hold (see
    /// [`Plan::certified`]); 0 only checks it. Default [`MAX_REFINEMENTS`].
    pub max_refinements: usize,
    /// When the warm solve and its cold retry both fail, solve the elastic form of the problem
    /// (obstacle radii `R − σ`, see [`Transcription::elastic`]) and return its plan: the one
    /// with the largest common clearance. When that plan too cuts an obstacle within
    /// [`ESCAPE_HORIZON_S`], or there is none, solve the escape form (see
    /// [`Transcription::escape`]) and fly it if its clearance over the horizon is larger.
    /// Default on.
    pub elastic: bool,
    /// Lift a cold solve's guess off the horizontal plane it shares with every obstacle centre
    /// (step 5 of docs/design.md §4, [`crate::guess::lift_off_common_plane`]): on that plane a
    /// mirror-symmetric NLP keeps Ipopt's iterates in it, and the lab's cold solve crawled for
    /// half its iterations. Default on (a scenario's `solver.lift_guess`); off starts from the
    /// paper's steps 1–4 alone.
    pub lift_guess: bool,
    /// The coarse start of cold solves ([`COARSE_START_MU_INIT`], docs/design.md §4): a cold
    /// solve of degree `N ≥ 4 c` ([`COARSE_START_MIN_RATIO`]) first solves the same problem at
    /// degree `c` from the fresh guess, then the degree-`N` problem from that solution resampled
    /// on its nodes; if either fails, it solves from the fresh guess as before. `None`: every
    /// cold solve starts from the fresh guess. Default `Some(16)` (a scenario's
    /// `solver.coarse_degree`, 0 = off).
    pub coarse_degree: Option<Degree>,
}

/// How a solve should start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveMode {
    /// From a fresh initial guess (docs/design.md §4).
    Cold,
    /// From the previous converged solution shifted by the elapsed time, with its multipliers;
    /// falls back to cold when there is none or the goal changed, and retries cold when the warm
    /// solve fails.
    Warm,
}

/// Limits of one solve, enforced through Ipopt's intermediate callback.
#[derive(Debug, Clone, Default)]
pub struct Budget {
    /// Stop after this many iterations (per attempt).
    pub max_iterations: Option<i32>,
    /// Stop an attempt after this much wall time.
    pub deadline: Option<Duration>,
    /// Wall time of the whole [`Planner::solve`], every attempt together (the warm solve, its
    /// cold retry, refinements, the elastic and escape re-solves): past it, the attempt under way
    /// stops at its next iteration and no further attempt starts, and the plan is the best one in
    /// hand. Without it a failed slot may run seven attempts, each up to [`Budget::deadline`].
    pub total: Option<Duration>,
    /// Stop when this flag becomes true (checked every iteration).
    pub cancel: Option<Arc<AtomicBool>>,
}

/// A [`Budget`] during one [`Planner::solve`]: with the instant its [`Budget::total`] runs out.
#[derive(Debug, Clone, Copy)]
struct Limits<'a> {
    budget: &'a Budget,
    until: Option<Instant>,
}

impl Limits<'_> {
    /// Cancelled, or the solve's total time is up: start no further attempt.
    fn stopped(&self) -> bool {
        self.budget.cancelled() || self.until.is_some_and(|u| Instant::now() >= u)
    }
}

impl Budget {
    /// The cancel flag is set.
    pub fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// Re-solves at most this many times, by default, to make a converged plan's certificate hold
/// (`solver.max_refinements`).
pub const MAX_REFINEMENTS: usize = 3;

/// Each refinement inflates an obstacle by its dip plus this much, metres, so that the next
/// plan clears the true radius with a little room (1 mm).
pub const REFINEMENT_MARGIN_M: f64 = 1e-3;

/// Weight `ρ` of the radius reduction σ in the elastic cost `J + ρ σ`, seconds per metre: one
/// centimetre of clearance is worth a second of flight time, far above what the plain problem's
/// radius multipliers reach (a few s/m), so the elastic optimum keeps the largest clearance first.
pub const ELASTIC_WEIGHT: f64 = 100.0;

/// Duration of an escape plan (see [`Plan::escape`]), seconds: long enough to leave the path of
/// an obstacle as fast as the UAV (0.5 m/s per axis in the lab, so up to a metre), short
/// enough that the predictions still hold.
pub const ESCAPE_HORIZON_S: f64 = 2.0;

/// An escape plan replaces a converged plan to the goal only when its smallest clearance over
/// [`ESCAPE_HORIZON_S`] is larger by more than this, metres.
pub const ESCAPE_GAIN_M: f64 = 1e-3;

/// Ipopt's `mu_init` of a cold solve (and of the coarse start's solve at the coarse degree),
/// unless `SolverConfig::extra_options` sets one: Ipopt's default 0.1 holds a fresh guess so far
/// inside the velocity and control boxes that a minimum-time plan, which flies on their bounds,
/// gets slower before it gets faster (the lab at N = 16: T from 6.6 up to 8.2 s in the first
/// six iterations, then back to 6.0). Cold iterations of the planner's solve, `uavtraj solve
/// SCENARIO --nodes N --json` at N = 8 / 16 / 32 / 64 (2026-12-24), before (0.1, the coarse
/// start from N = 32) → after (0.01, the coarse start from N = 64, [`COARSE_START_MIN_RATIO`]),
/// the same T wherever both converge:
/// lab 22 / 30 / 44 / 45 → 19 / 20 / 22 / 35, static 22 / 29 / 52 / 55 → 16 / 20 / 23 / 46,
/// two-obstacles 21 / 27 / 41 / 43 → 19 / 20 / 21 / 36, waypoints 53 / 62 / 81 / 83 →
/// 25 / 21 / 35 / 42, moving-obstacle 23 / 26 / 72 / 58 → 20 / 27 / 51 / 59 (at N = 8 to a
/// lower T, 8.354 instead of 9.037 s). The direct solves, the peer benchmark's constraint and
/// cost variants and what they do with it: docs/performance-log.md, fourteenth step.
pub const COLD_MU_INIT: f64 = 0.01;

/// `ma27_pivtol` of every solve that does not start warm (cold solves and their coarse starts,
/// the elastic and escape solves) with the built-in linear solver: MA27's threshold test on the
/// unpivoted attempt, `|L| ≤ 1/u` with `u` = 1e-6. Warm solves keep Ipopt's default 1e-8, at
/// which the built-in solver accepts any growth (`hsl::UNBOUNDED_GROWTH_UP_TO`); a solve far from
/// its solution is where an inaccurate factorization costs most. On the stress batch's shards
/// 1–5 (`uavtraj batch scenarios/stress.batch.toml --jobs 2 --shard K/10`, 500 runs) any growth
/// in every solve left 1273 slots whose plain NLP failed against 1235 before it, and the
/// growth test kept where a solve does not start warm 1224 (docs/performance-log.md, eighteenth
/// step). An `ma27_pivtol` in [`SolverConfig::extra_options`] wins.
pub const COLD_MA27_PIVTOL: f64 = 1e-6;

/// A warm solve runs Ipopt's adaptive barrier (`mu_strategy adaptive`, over
/// [`SolverConfig::warm_options`]) instead of the monotone one from `mu_init` 1e-9 after a warm
/// solve of more than this many iterations, and keeps it while its re-solves take more than
/// [`ADAPTIVE_BARRIER_UNTIL`] (see [`Attempt::adaptive_barrier`](crate::plan::Attempt)). A cold
/// solve, a solve without a warm attempt and [`Planner::reset`] return to the monotone barrier;
/// a `mu_strategy` in [`SolverConfig::warm_options`] or [`SolverConfig::extra_options`] turns
/// the rule off.
///
/// The monotone barrier from 1e-9 suits a re-solve whose shifted start is nearly optimal, and
/// most are: 18 of the lab's 20 at N = 16 take 2–6 iterations. Where the plan changes under the re-solves (a plan
/// that rounds an obstacle on the speed bound, whose degree-N polynomial the shift evaluates
/// between its old nodes), every re-solve of a sequence starts far off, and at `μ = 1e-9` the
/// fraction-to-the-boundary rule cuts the steps to a few per cent of the Newton step for dozens
/// of iterations. The adaptive barrier keeps μ up until the iterate is centred, but costs about
/// a quarter more per iteration (the lab's 20 re-solves at N = 16, 100 iterations either way:
/// 52 against 41 ms) and takes more iterations on easy re-solves, so it runs only in such a
/// stretch. The 20 re-solves of the receding sequence, 0.1 s apart, with the peer benchmark's
/// planner flags (no refinements, no elastic re-solve, no coarse start; a throw-away driver like
/// `examples/receding.rs`, 2026-12-24), iterations without → with the rule: `static` 247 → 246,
/// 539 → 404, 1438 → 516 at N = 16, 32, 64; `moving-obstacle` 241 → 239, 517 → 370,
/// 1080 → 510; the lab (100, 60, 62), `waypoints` (60, 46, 53) unchanged (measured before the
/// warm factorizations at N ≥ 20 took the unpivoted path, which changed the N = 32 and 64
/// sequences: docs/performance-log.md, nineteenth step). The limits 20 and 10
/// were chosen there: entering after 15 also switched the lab's second re-solve at N = 16
/// (17 iterations before it), and leaving at 20 made `static` at N = 64 swing between the two
/// (660 iterations).
pub const ADAPTIVE_BARRIER_AFTER: i32 = 20;

/// The warm solves keep the adaptive barrier of [`ADAPTIVE_BARRIER_AFTER`] while each takes
/// more than this many iterations; after an easier one the next returns to the monotone barrier.
pub const ADAPTIVE_BARRIER_UNTIL: i32 = 10;

/// Ipopt's `mu_init` of the degree-`N` solve that starts from the coarse solution (see
/// [`SolverConfig::coarse_degree`]): the point is near the optimum already, and the default
/// 0.1 pushes it back into the interior. On the lab at N = 64 (coarse degree 16, `cargo run
/// --release -p planner --example coarse_start`, 2026-12-23), the fine solve took 98 iterations
/// at 0.1, 21 at 1e-2, 17 at 1e-3, 15 at 1e-4 and 15 at 1e-5.
pub const COARSE_START_MU_INIT: f64 = 1e-4;

/// A cold solve takes the coarse start (see [`SolverConfig::coarse_degree`]) when its degree is
/// at least this many times the coarse one. It was 2 until the cold solves started their
/// barrier at [`COLD_MU_INIT`]; since then the direct solve is the faster one at N = 32 from the
/// default coarse degree 16, and the coarse start still wins at N = 64. `uavtraj solve FILE
/// --nodes N --json --coarse-degree 0|16`, the median of three (2026-12-24, 2-core machine),
/// direct → coarse start at N = 32 and at N = 64: lab 34.6 → 38.1 and 211.4 → 102.9 ms, lab
/// `--paper` 106.3 → 110.1 and 337.5 → 298.5, static 30.3 → 44.6 and 189.3 → 158.7,
/// two-obstacles 31.3 → 38.9 and 143.8 → 106.6, waypoints 135.6 → 112.3 and 500.4 → 324.0,
/// moving-obstacle 79.3 → 90.5 and 317.5 → 230.5, the same `T` in each pair.
pub const COARSE_START_MIN_RATIO: usize = 4;

/// The paper's planner as a re-solvable object (cloning it copies its NLP and last plan).
#[derive(Debug, Clone)]
pub struct Planner {
    degree: Degree,
    max_refinements: usize,
    data: ProblemData,
    transcription: Transcription,
    cold: Solver,
    warm: Solver,
    /// The coarse start's degree, its solver for the fine solve ([`COARSE_START_MU_INIT`]) and,
    /// once first needed, its coarse transcription.
    coarse: Option<(Degree, Solver, Option<Box<Transcription>>)>,
    /// The Hessian mode and guess lifting of every transcription made later (the coarse one).
    hessian_mode: HessianMode,
    lift_guess: bool,
    /// The elastic re-solve's solver and, once first needed, its transcription.
    elastic: Option<(Solver, Option<Box<Transcription>>)>,
    /// The escape form's transcription, once first needed (it uses the elastic solver).
    escape: Option<Box<Transcription>>,
    /// The last escape plan's trajectory (a start for the next escape).
    last_escape: Option<Trajectory>,
    last_good: Option<Plan>,
    /// The warm solver with Ipopt's adaptive barrier ([`ADAPTIVE_BARRIER_AFTER`]); `None` when
    /// [`SolverConfig::warm_options`] or [`SolverConfig::extra_options`] choose a `mu_strategy`.
    warm_adaptive: Option<Solver>,
    /// Whether the next warm solve runs the adaptive barrier ([`ADAPTIVE_BARRIER_AFTER`]); never
    /// set without [`Self::warm_adaptive`].
    adaptive_next: bool,
    /// Extra radius per obstacle that the plain NLP keeps and the fallbacks give up (empty: none;
    /// see [`Planner::set_soft_margins`]).
    soft_margins: Vec<f64>,
    /// Extra radius per obstacle that the next warm solve plans with, carried over from the
    /// last certified plan (empty: none; see [`Planner::carried_inflation`]).
    carried: Vec<f64>,
}

impl Planner {
    /// A planner for `data` whose phases are polynomials of `degree` (`degree + 1` nodes each).
    pub fn new(
        degree: Degree,
        data: ProblemData,
        config: &SolverConfig,
    ) -> Result<Self, PlanError> {
        validate_data(&data)?;
        let cgl = Cgl::with_degree(degree);
        let mut transcription = Transcription::new(cgl, &data)?;
        transcription.lift_guess = config.lift_guess;
        let mode = match config.hessian {
            HessianKind::Exact => HessianMode::Exact,
            HessianKind::Lbfgs => HessianMode::LimitedMemory,
        };
        transcription.nlp_mut().set_hessian_mode(mode);
        let base = |max_iter: i32| {
            let mut o = Options::new()
                .with("tol", config.tolerance)
                .with("max_iter", max_iter)
                .with("max_cpu_time", config.max_time_s);
            o.merge(&hessian_options(mode));
            o.merge(&config.extra_options);
            o
        };
        // The solves that do not start warm keep the built-in solver's growth test.
        let base_cold = |max_iter: i32| {
            let mut o = base(max_iter);
            if config.extra_options.get("ma27_pivtol").is_none() {
                o.set("ma27_pivtol", COLD_MA27_PIVTOL);
            }
            o
        };
        // `extra_options` are merged last, so a linear solver chosen there wins over
        // `linear_solver` (which would otherwise silently replace it).
        let linear = config
            .extra_options
            .linear_solver()
            .cloned()
            .unwrap_or_else(|| config.linear_solver.clone());
        let mut cold_options = base_cold(config.max_iterations);
        if config.extra_options.get("mu_init").is_none() {
            cold_options.set("mu_init", COLD_MU_INIT);
        }
        let cold = Solver::new(cold_options)?.with_linear_solver(linear.clone())?;
        let elastic = if config.elastic {
            let solver = Solver::new(base_cold(config.max_iterations))?
                .with_linear_solver(linear.clone())?;
            Some((solver, None))
        } else {
            None
        };
        let coarse = match config.coarse_degree {
            Some(c) if degree.get() >= COARSE_START_MIN_RATIO * c.get() => {
                let mut o = base_cold(config.max_iterations);
                if config.extra_options.get("mu_init").is_none() {
                    o.set("mu_init", COARSE_START_MU_INIT);
                }
                Some((c, Solver::new(o)?.with_linear_solver(linear.clone())?, None))
            }
            _ => None,
        };
        let warm_solver = |warm_options: Options| {
            Solver::new(base(config.warm_max_iterations))?
                .with_linear_solver(linear.clone())?
                .with_warm_options(warm_options)
        };
        // A barrier strategy the user chose, for warm solves or for every solve, is theirs.
        let chosen = config.warm_options.get("mu_strategy").is_some()
            || config.extra_options.get("mu_strategy").is_some();
        let warm_adaptive = if chosen {
            None
        } else {
            let mut o = config.warm_options.clone();
            o.set("mu_strategy", "adaptive");
            Some(warm_solver(o)?)
        };
        let warm = warm_solver(config.warm_options.clone())?;
        Ok(Self {
            degree,
            max_refinements: config.max_refinements,
            data,
            transcription,
            cold,
            warm,
            coarse,
            hessian_mode: mode,
            lift_guess: config.lift_guess,
            elastic,
            escape: None,
            last_escape: None,
            last_good: None,
            warm_adaptive,
            adaptive_next: false,
            soft_margins: Vec::new(),
            carried: Vec::new(),
        })
    }

    /// The degree of the coarse start of this planner's cold solves (see
    /// [`SolverConfig::coarse_degree`]): `None` when it is off or this planner's degree is below
    /// [`COARSE_START_MIN_RATIO`] times it.
    pub fn coarse_degree(&self) -> Option<Degree> {
        self.coarse.as_ref().map(|c| c.0)
    }

    /// The polynomial degree `N` of every phase (`N + 1` nodes).
    pub fn degree(&self) -> Degree {
        self.degree
    }

    /// The NLP's number of variables, `phases · (6 (N + 1) + 2)`.
    pub fn num_variables(&self) -> usize {
        self.transcription.nlp().num_variables()
    }

    /// The NLP's number of constraints (collocation, continuity, obstacles and the rest).
    pub fn num_constraints(&self) -> usize {
        self.transcription.nlp().num_constraints()
    }

    /// The problem the next solve works on.
    pub fn data(&self) -> &ProblemData {
        &self.data
    }

    /// The transcription (layout, nodes, the NLP itself).
    pub fn transcription(&self) -> &Transcription {
        &self.transcription
    }

    /// Mutable access to the NLP (derivative checks, diagnostics).
    pub fn nlp_mut(&mut self) -> &mut autodiff::Nlp {
        self.transcription.nlp_mut()
    }

    /// The last converged plan.
    pub fn last_good(&self) -> Option<&Plan> {
        self.last_good.as_ref()
    }

    /// Sets the measured start state and the time of the next solve.
    pub fn set_start(&mut self, position: [f64; 3], t0: f64) -> Result<(), PlanError> {
        finite3("start", position)?;
        if !t0.is_finite() {
            return Err(PlanError::invalid(
                "t0",
                format!("must be finite, got {t0}"),
            ));
        }
        self.data.start = position;
        self.data.t0 = t0;
        Ok(())
    }

    /// Replaces the obstacle predictions (same number as at creation).
    pub fn set_obstacles(&mut self, obstacles: Vec<ObstacleModel>) -> Result<(), PlanError> {
        if obstacles.len() != self.data.obstacles.len() {
            return Err(PlanError::StructureChanged(format!(
                "the planner was built for {} obstacles, got {}",
                self.data.obstacles.len(),
                obstacles.len()
            )));
        }
        for (k, o) in obstacles.iter().enumerate() {
            validate_obstacle(k, o)?;
        }
        self.data.obstacles = obstacles;
        Ok(())
    }

    /// Sets a soft margin per obstacle (m, finite, ≥ 0; one per obstacle, or none): room the plain
    /// NLP keeps around each obstacle on top of its radius, and that is given up before anything
    /// else. The plain solve (warm, then cold) plans with `radius + margin`; when it fails
    /// ([`Plan::soft_margins_given_up`]), the elastic re-solve, the escape, the certificate and
    /// the infeasibility proof use the radius alone (an elastic plan with σ = 0 then solves the
    /// problem without the margins).
    /// It suits a margin for what may happen rather than what is predicted (an obstacle that has
    /// manoeuvred may manoeuvre again): worth keeping while it costs nothing, not worth a
    /// collision with the predicted obstacle.
    pub fn set_soft_margins(&mut self, margins: Vec<f64>) -> Result<(), PlanError> {
        // Checked once here: `set_obstacles` keeps the number of obstacles.
        if !margins.is_empty() && margins.len() != self.data.obstacles.len() {
            return Err(PlanError::invalid(
                "soft_margins",
                format!(
                    "one per obstacle or none: {} for {} obstacles",
                    margins.len(),
                    self.data.obstacles.len()
                ),
            ));
        }
        for (k, m) in margins.iter().enumerate() {
            if !(m.is_finite() && *m >= 0.0) {
                return Err(PlanError::invalid(
                    &format!("soft_margins[{k}]"),
                    format!("must be finite and ≥ 0, got {m}"),
                ));
            }
        }
        self.soft_margins = margins;
        Ok(())
    }

    /// The plain NLP's data when it differs from `self.data`: the obstacles' radii with their
    /// soft margins (`None` without any).
    fn softened_data(&self) -> Option<ProblemData> {
        if self.soft_margins.iter().all(|m| *m == 0.0) {
            return None;
        }
        let mut data = self.data.clone();
        for (o, m) in data.obstacles.iter_mut().zip(&self.soft_margins) {
            o.radius += m;
        }
        Some(data)
    }

    /// Replaces the waypoints the route visits, in order, before the goal (a closed loop drops
    /// each one it has passed). Another number of waypoints is another number of phases, so the
    /// NLP is built anew and the next solve starts from a fresh guess, as after [`reset`]; the
    /// same waypoints change nothing.
    ///
    /// [`reset`]: Planner::reset
    pub fn set_waypoints(&mut self, waypoints: Vec<[f64; 3]>) -> Result<(), PlanError> {
        for (i, w) in waypoints.iter().enumerate() {
            finite3(&format!("waypoints[{i}]"), *w)?;
        }
        if waypoints == self.data.waypoints {
            return Ok(());
        }
        let mut data = self.data.clone();
        data.waypoints = waypoints;
        let mode = self.transcription.nlp().hessian_mode();
        let mut transcription = Transcription::new(self.transcription.cgl.clone(), &data)?;
        transcription.nlp_mut().set_hessian_mode(mode);
        transcription.lift_guess = self.transcription.lift_guess;
        self.data = data;
        self.transcription = transcription;
        if let Some((_, slot)) = self.elastic.as_mut() {
            *slot = None;
        }
        self.escape = None;
        self.reset();
        Ok(())
    }

    /// Sets a new goal; the next warm solve starts from a fresh guess.
    pub fn set_goal(&mut self, goal: [f64; 3]) -> Result<(), PlanError> {
        finite3("goal", goal)?;
        self.data.goal = goal;
        Ok(())
    }

    /// Solves from the current start, obstacles and goal.
    pub fn solve(&mut self, mode: SolveMode, budget: &Budget) -> Result<Plan, PlanError> {
        let budget = &Limits {
            budget,
            until: budget.total.map(|t| Instant::now() + t),
        };
        validate_data(&self.data)?;
        // The plain NLP's data; the fallbacks below use `self.data`.
        let softened = self.softened_data();
        let mut attempts = Vec::new();
        let warm_start = match mode {
            SolveMode::Warm => self.warm_start_point(),
            SolveMode::Cold => None,
        };
        // Only a warm solve plans with the carried inflation: it continues the encounter the
        // last plan was refined for. Everything else starts from the radii alone.
        let carried = match &warm_start {
            Some(_) => with_inflation(softened.as_ref().unwrap_or(&self.data), &self.carried),
            None => None,
        };
        self.carried.clear();
        self.transcription
            .update(carried.as_ref().or(softened.as_ref()).unwrap_or(&self.data))?;
        let soft = softened.is_some();
        let mut failed_warm = None;
        // The rule of `ADAPTIVE_BARRIER_AFTER` looks at the solve before this one only.
        let adaptive = std::mem::take(&mut self.adaptive_next);
        if let Some(iterate) = &warm_start {
            let solver = match &self.warm_adaptive {
                Some(s) if adaptive => s,
                _ => &self.warm,
            };
            let sol = run_ipopt(
                solver,
                self.transcription.nlp_mut(),
                Start::Warm(iterate),
                budget,
            )?;
            let limit = if adaptive {
                ADAPTIVE_BARRIER_UNTIL
            } else {
                ADAPTIVE_BARRIER_AFTER
            };
            self.adaptive_next = self.warm_adaptive.is_some() && sol.stats.iterations > limit;
            attempts.push(Attempt {
                softened: soft,
                adaptive_barrier: adaptive,
                ..attempt(&sol, true)
            });
            if sol.status.is_success() {
                let plan = self.make_plan(sol, attempts);
                let plain = carried.as_ref().or(softened.as_ref());
                let (plan, planned) = self.certify(plan, plain, budget)?;
                let base = softened.as_ref().unwrap_or(&self.data);
                self.carried = next_inflation(&plan, base, &planned);
                // Between solves the transcription holds the plain NLP, without the carry, as it
                // did before there was one (readers of `Planner::transcription` see that NLP).
                if carried.is_some() {
                    self.transcription.update(base)?;
                }
                self.last_good = Some(plan.clone());
                return Ok(plan);
            }
            failed_warm = Some(sol);
            if carried.is_some() {
                self.transcription
                    .update(softened.as_ref().unwrap_or(&self.data))?;
            }
        }
        let stopped = budget.stopped();
        let sol = match failed_warm {
            // Cancelled (nobody wants the result) or out of time: no cold retry; report the
            // failed warm solve.
            Some(sol) if stopped => sol,
            _ => {
                // The data is cloned only for the coarse start (it needs `self` mutably).
                let from_coarse = match self.coarse {
                    Some(_) => {
                        let data = softened.as_ref().unwrap_or(&self.data).clone();
                        self.solve_from_coarse(&data, soft, &mut attempts, budget)?
                    }
                    None => None,
                };
                match from_coarse {
                    Some(sol) => sol,
                    None => {
                        self.transcription
                            .fresh_guess(softened.as_ref().unwrap_or(&self.data));
                        let sol = self.run(Start::Cold, false, budget)?;
                        attempts.push(Attempt {
                            softened: soft,
                            ..attempt(&sol, false)
                        });
                        sol
                    }
                }
            }
        };
        let mut plan = self.make_plan(sol, attempts);
        if !plan.converged() {
            plan.infeasible = crate::feasibility::infeasibility_proof(&self.data).is_some();
            if !budget.stopped() {
                if let Some(elastic) = self.solve_elastic(warm_start.as_ref(), &plan, budget)? {
                    plan = elastic;
                }
            }
        }
        let (mut plan, planned) = self.certify(plan, softened.as_ref(), budget)?;
        self.carried = next_inflation(&plan, softened.as_ref().unwrap_or(&self.data), &planned);
        if plan.regular_failed() && !budget.stopped() {
            if let Some(escape) = self.solve_escape(&mut plan, budget)? {
                plan = escape;
                self.carried.clear();
            }
        }
        // An escape's point does not fit the plain NLP: the next warm start shifts the last plan
        // to the goal instead.
        if plan.converged() && plan.escape.is_none() {
            self.last_good = Some(plan.clone());
        }
        Ok(plan)
    }

    /// The coarse start of a cold solve of `data` (see [`SolverConfig::coarse_degree`]): the
    /// problem at the coarse degree from the fresh guess, then at the planner's degree from that
    /// solution. Both attempts go on `attempts` (the first marked [`Attempt::coarse`]). `None`
    /// when it is off or either solve failed: the caller then starts from the fresh guess.
    fn solve_from_coarse(
        &mut self,
        data: &ProblemData,
        soft: bool,
        attempts: &mut Vec<Attempt>,
        budget: &Limits<'_>,
    ) -> Result<Option<ipopt::Solution>, PlanError> {
        let Some((degree, fine, coarse)) = self.coarse.as_mut() else {
            return Ok(None);
        };
        if budget.stopped() {
            return Ok(None);
        }
        let tr = match coarse {
            Some(tr) => {
                tr.update(data)?;
                tr
            }
            None => {
                let mut tr = Transcription::new(Cgl::with_degree(*degree), data)?;
                tr.lift_guess = self.lift_guess;
                tr.nlp_mut().set_hessian_mode(self.hessian_mode);
                coarse.insert(Box::new(tr))
            }
        };
        tr.fresh_guess(data);
        let sol = run_ipopt(&self.cold, tr.nlp_mut(), Start::Cold, budget)?;
        attempts.push(Attempt {
            softened: soft,
            coarse: true,
            ..attempt(&sol, false)
        });
        if !sol.status.is_success() || budget.stopped() {
            return Ok(None);
        }
        let coarse_plan = trajectory_of(&tr.layout, &tr.cgl, &sol.iterate.x);
        let Some(x0) = self.transcription.resampled_guess(data, &coarse_plan) else {
            return Ok(None);
        };
        // The NLP's starting point is the one the solve starts from, as after a fresh guess
        // (`uavtraj solve --emit-iterates` hands it to the peer).
        let nlp = self.transcription.nlp_mut();
        nlp.initial_point_mut().copy_from_slice(&x0);
        let sol = run_ipopt(fine, nlp, Start::Cold, budget)?;
        attempts.push(Attempt {
            softened: soft,
            ..attempt(&sol, false)
        });
        Ok(sol.status.is_success().then_some(sol))
    }

    /// The escape after a failed plain NLP (see [`Plan::escape`]): when the plan in hand (the
    /// elastic one, or none) cuts an obstacle within [`ESCAPE_HORIZON_S`], solve the escape form
    /// from that plan's first seconds (or from hovering) and return it if it keeps a larger
    /// clearance over the horizon. `None`: no escape needed, off, or none better.
    fn solve_escape(
        &mut self,
        current: &mut Plan,
        budget: &Limits<'_>,
    ) -> Result<Option<Plan>, PlanError> {
        if self.elastic.is_none() || self.data.obstacles.is_empty() {
            return Ok(None);
        }
        let current_clearance = if current.converged() {
            near_term_clearance(
                &self.data,
                &self.data.effective_radii(),
                &current.trajectory,
            )
        } else {
            f64::NEG_INFINITY
        };
        if current_clearance >= -CERTIFICATE_TOLERANCE_M {
            return Ok(None);
        }
        // One leg from the start, ending anywhere: the goal only names the first leg's end.
        let mut data = self.data.clone();
        data.goal = data.leg_points()[1];
        data.waypoints.clear();
        let cgl = self.transcription.cgl.clone();
        let tr = match self.escape.as_mut() {
            Some(tr) => {
                tr.update(&data)?;
                tr
            }
            None => self.escape.insert(Box::new(Transcription::escape(
                cgl,
                &data,
                ELASTIC_WEIGHT,
                ESCAPE_HORIZON_S,
            )?)),
        };
        let Some((solver, _)) = self.elastic.as_ref() else {
            return Ok(None);
        };
        let Some(sv) = tr.sigma_index() else {
            return Ok(None);
        };
        let radii = data.effective_radii();
        // From the straight dash (or hovering) that keeps the largest clearance, and from the
        // plan in hand: the escape NLP is local, and the way out is often not the way the plan
        // to the goal was going.
        let dash = best_dash(&data, &radii);
        let mut guesses = Vec::new();
        guesses.extend(tr.sampled_guess(
            &data,
            |t| dash_position(&data, dash, t),
            |t| {
                let x = dash_position(&data, dash, t);
                [0, 1, 2].map(|a| x[a] + dash[a] / data.gains[a])
            },
        ));
        // The previous escape, if it still runs: keeping to one way out beats switching.
        if let Some(prev) = self.last_escape.as_ref().filter(|p| p.end_time() > data.t0) {
            guesses.extend(tj_guess(tr, &data, prev));
        }
        if current.converged() {
            let tj = &current.trajectory;
            guesses.extend(tj_guess(tr, &data, tj));
        }
        let mut attempts = current.attempts.clone();
        let mut best: Option<(f64, ipopt::Solution)> = None;
        for x0 in guesses {
            if budget.stopped() {
                break;
            }
            let x = with_feasible_sigma(tr, x0, &data.obstacles, &radii);
            let sol = run_ipopt(solver, tr.nlp_mut(), Start::Primal(&x), budget)?;
            attempts.push(Attempt {
                escape: true,
                ..attempt(&sol, false)
            });
            if sol.status.is_success() {
                let trajectory = trajectory_of(&tr.layout, &tr.cgl, &sol.iterate.x);
                let near = near_term_clearance(&data, &radii, &trajectory);
                let safe = near >= 0.0;
                if best.as_ref().is_none_or(|b| near > b.0) {
                    best = Some((near, sol));
                }
                // Clear of every sphere over the horizon: good enough, no further start.
                if safe {
                    break;
                }
            }
        }
        let best = best.filter(|b| b.0 > current_clearance + ESCAPE_GAIN_M);
        let Some((_, sol)) = best else {
            // Not better: the plan in hand stays, with the escape attempts on its record.
            current.attempts = attempts;
            return Ok(None);
        };
        let sigma = sol.iterate.x[sv];
        let mut plan = plan_of(&tr.layout, &tr.cgl, &data, sol, attempts);
        plan.goal = self.data.goal;
        plan.escape = Some(-sigma);
        plan.infeasible = current.infeasible;
        self.last_escape = Some(plan.trajectory.clone());
        Ok(Some(plan))
    }

    /// The elastic re-solve of a failed solve (see [`SolverConfig::elastic`]): from the warm
    /// start point when there is one (the plan being flown), then, unless that kept every radius,
    /// from a fresh guess; each with σ started where every obstacle constraint holds. Returns the
    /// converged plan of smaller σ, `None` when it is off, there are no obstacles, or every
    /// elastic attempt failed too.
    fn solve_elastic(
        &mut self,
        warm_start: Option<&Iterate>,
        failed: &Plan,
        budget: &Limits<'_>,
    ) -> Result<Option<Plan>, PlanError> {
        if self.elastic.is_none() || self.data.obstacles.is_empty() {
            return Ok(None);
        }
        // Two starts: the plan being flown (the homotopy the plain NLP lost) and a fresh guess
        // (which may find another way round); the second only when the first needed the radii
        // reduced.
        let mut first = warm_start.map(|it| it.x.clone());
        let Some((solver, slot)) = self.elastic.as_mut() else {
            return Ok(None);
        };
        if slot.is_none() {
            let cgl = self.transcription.cgl.clone();
            *slot = Some(Box::new(Transcription::elastic(
                cgl,
                &self.data,
                ELASTIC_WEIGHT,
            )?));
        }
        let Some(tr) = slot.as_deref_mut() else {
            return Ok(None);
        };
        tr.update(&self.data)?;
        let Some(sv) = tr.sigma_index() else {
            return Ok(None);
        };
        let radii = self.data.effective_radii();
        let mut attempts = failed.attempts.clone();
        let mut best: Option<(f64, ipopt::Solution)> = None;
        for round in 0..2 {
            if budget.stopped()
                || best
                    .as_ref()
                    .is_some_and(|b| b.0 <= CERTIFICATE_TOLERANCE_M)
            {
                break;
            }
            // The fresh guess is made only when it is tried.
            let x0 = match (round, first.take()) {
                (0, Some(x)) => x,
                (0, None) => continue,
                _ => self.transcription.fresh_guess(&self.data),
            };
            let x = with_feasible_sigma(tr, x0, &self.data.obstacles, &radii);
            let sol = run_ipopt(solver, tr.nlp_mut(), Start::Primal(&x), budget)?;
            attempts.push(Attempt {
                elastic: true,
                ..attempt(&sol, false)
            });
            if sol.status.is_success() {
                let sigma = sol.iterate.x[sv];
                if best.as_ref().is_none_or(|b| sigma < b.0) {
                    best = Some((sigma, sol));
                }
            }
        }
        let Some((sigma, mut sol)) = best else {
            return Ok(None);
        };
        // The plan's primal-dual point must fit the plain NLP's warm starts: drop σ.
        let n = self.transcription.layout.num_variables();
        sol.iterate.x.truncate(n);
        sol.iterate.mult_x_lower.truncate(n);
        sol.iterate.mult_x_upper.truncate(n);
        let mut plan = self.make_plan(sol, attempts);
        plan.elastic = Some(sigma);
        plan.infeasible = failed.infeasible;
        Ok(Some(plan))
    }

    /// Whether a converged plan's certificate holds for every obstacle.
    fn holds(plan: &Plan) -> bool {
        plan.clearance
            .iter()
            .all(|c| c.min_margin_m >= -CERTIFICATE_TOLERANCE_M)
    }

    /// Makes a converged plan's clearance certificate hold, if it can: the constraints bind only
    /// at the nodes and on straight segments, so the polynomial between nodes may cut a sphere.
    /// Each round inflates every cut obstacle by its dip (plus [`REFINEMENT_MARGIN_M`]) and
    /// re-solves warm from the plan, up to `max_refinements` rounds; the certificate is always
    /// measured against the true radii. Obstacles the start already lies inside (their radius is
    /// shrunk for this solve) are not inflated: no plan can be certified there. A refinement that
    /// does not converge leaves the best plan so far, marked not certified. A cancelled solve is
    /// not refined (nobody wants its result), as it gets no cold retry either; nor is one out of
    /// its [`Budget::total`].
    /// `plain` is the data the plain NLP was solved with when it is not `self.data` (soft
    /// margins, a carried inflation): a refinement inflates on top of it, and the transcription
    /// is left with it. Also returns the obstacles' radii the returned plan was solved with.
    fn certify(
        &mut self,
        mut plan: Plan,
        plain: Option<&ProblemData>,
        budget: &Limits<'_>,
    ) -> Result<(Plan, Vec<f64>), PlanError> {
        let base = plain.unwrap_or(&self.data);
        let mut planned: Vec<f64> = base.obstacles.iter().map(|o| o.radius).collect();
        plan.certified = plan.converged() && Self::holds(&plan);
        // An elastic plan is not refined: the plain NLP it would refine has just failed.
        if !plan.converged() || plan.certified || budget.stopped() || plan.elastic.is_some() {
            return Ok((plan, planned));
        }
        let radii = self.data.effective_radii();
        let mut inflated = base.clone();
        for _ in 0..self.max_refinements {
            if budget.stopped() {
                break;
            }
            let mut grew = false;
            for c in &plan.clearance {
                let k = c.obstacle;
                let shrunk = radii[k] < self.data.obstacles[k].radius;
                if c.min_margin_m < -CERTIFICATE_TOLERANCE_M && !shrunk {
                    inflated.obstacles[k].radius += -c.min_margin_m + REFINEMENT_MARGIN_M;
                    grew = true;
                }
            }
            if !grew {
                break;
            }
            self.transcription.update(&inflated)?;
            let sol = self.run(Start::Warm(&plan.iterate), true, budget)?;
            let mut attempts = plan.attempts.clone();
            attempts.push(Attempt {
                refinement: true,
                ..attempt(&sol, true)
            });
            if !sol.status.is_success() {
                plan.attempts = attempts;
                break;
            }
            // The certificate of `make_plan` is against `self.data`, the true radii.
            plan = self.make_plan(sol, attempts);
            planned = inflated.obstacles.iter().map(|o| o.radius).collect();
            if Self::holds(&plan) {
                plan.certified = true;
                break;
            }
        }
        self.transcription.update(plain.unwrap_or(&self.data))?;
        Ok((plan, planned))
    }

    /// The linear solver Ipopt uses for this planner's solves.
    pub fn linear_solver(&self) -> ipopt::LinearSolver {
        self.cold.linear_solver()
    }

    /// Forgets the previous solution: the next solve starts from a fresh guess.
    pub fn reset(&mut self) {
        self.last_good = None;
        self.last_escape = None;
        self.carried.clear();
        self.adaptive_next = false;
    }

    /// The extra radius per obstacle (m) that the next warm solve plans with (empty: none).
    ///
    /// When the dense polynomial of a warm plan dips into a sphere between nodes, the
    /// certificate refinement re-solves with that obstacle inflated by the dip
    /// ([`REFINEMENT_MARGIN_M`] included). The next re-solve, a tenth of a second later, meets
    /// the same dip, so the planner carries the inflation over instead of refining again: after
    /// every certified plan it keeps, per obstacle, the inflation that would leave the dense
    /// path [`REFINEMENT_MARGIN_M`] outside the sphere, `max(0, c − m + REFINEMENT_MARGIN_M)`
    /// with `c` the inflation the plan was solved with and `m` its certificate margin, counted
    /// only where the plan was solved inflated (refined, or with a carried inflation). Where the
    /// plan passes the obstacle with room to spare (`m > c + REFINEMENT_MARGIN_M`) that is zero:
    /// the inflation ends with the encounter. It never grows a sphere over the start. A cold
    /// solve plans without it (its refinements may start a new one), a failed warm solve drops
    /// it before its cold retry, and [`Planner::reset`] drops it. The certificate is always
    /// measured against the true radii, and a plan that still dips is refined as before.
    ///
    /// The carried plan is about the one the refinement would have produced, with the dip of a
    /// tenth of a second earlier: in the 150 s lab (`uavtraj run scenarios/lab.toml`,
    /// docs/performance-log.md, sixth step) the refinements fell from 368 to 156 and the loop's
    /// Ipopt iterations by 14 % (15 327 → 13 162), with the same goal times and the smallest
    /// clearance 1.8 mm smaller.
    pub fn carried_inflation(&self) -> &[f64] {
        &self.carried
    }

    fn run(
        &mut self,
        start: Start<'_>,
        warm: bool,
        budget: &Limits<'_>,
    ) -> Result<ipopt::Solution, PlanError> {
        let solver = if warm { &self.warm } else { &self.cold };
        run_ipopt(solver, self.transcription.nlp_mut(), start, budget)
    }

    /// The point the next warm solve starts from (see [`warm::shifted_start`]): the last
    /// converged plan shifted to the present, with its multipliers. `None` when there is no plan
    /// to shift (none yet, a new goal, or the plan has run out), and the warm solve then starts
    /// cold.
    pub fn warm_start_point(&self) -> Option<Iterate> {
        let prev = self.last_good.as_ref()?;
        warm::shifted_start(
            prev,
            &self.data,
            self.transcription.layout,
            &self.transcription.cgl,
        )
    }

    fn make_plan(&self, sol: ipopt::Solution, attempts: Vec<Attempt>) -> Plan {
        plan_of(
            &self.transcription.layout,
            &self.transcription.cgl,
            &self.data,
            sol,
            attempts,
        )
    }
}

/// `data` with every obstacle's radius grown by `inflation` (one per obstacle), or `None` when
/// nothing grows.
fn with_inflation(data: &ProblemData, inflation: &[f64]) -> Option<ProblemData> {
    if inflation.len() != data.obstacles.len() || inflation.iter().all(|c| *c <= 0.0) {
        return None;
    }
    let mut out = data.clone();
    for (o, c) in out.obstacles.iter_mut().zip(inflation) {
        // Never so far that the start falls inside the grown sphere, whose radius the NLP would
        // then shrink below the true one (`ProblemData::effective_radii`).
        let d = dist(data.start, o.position_at_f64(data.t0));
        let room = (START_INSIDE_SHRINK * d - o.radius).max(0.0);
        o.radius += c.max(0.0).min(room);
    }
    Some(out)
}

/// The inflation to carry into the next warm solve after the certified `plan`, solved with the
/// radii `planned` where the plain NLP has those of `base` (see [`Planner::carried_inflation`]).
/// Empty when nothing is carried.
fn next_inflation(plan: &Plan, base: &ProblemData, planned: &[f64]) -> Vec<f64> {
    if !plan.certified || planned.len() != base.obstacles.len() {
        return Vec::new();
    }
    let mut out = vec![0.0; planned.len()];
    for c in &plan.clearance {
        let Some(o) = base.obstacles.get(c.obstacle) else {
            continue;
        };
        let used = planned[c.obstacle] - o.radius;
        // A plan solved with the plain radius and certified had no dip to carry.
        if used <= 0.0 {
            continue;
        }
        let next = used - c.min_margin_m + REFINEMENT_MARGIN_M;
        if next.is_finite() && next > 0.0 {
            out[c.obstacle] = next;
        }
    }
    if out.iter().all(|c| *c == 0.0) {
        out.clear();
    }
    out
}

/// The trajectory point `x` of an elastic or escape transcription `tr` with its last variable,
/// σ, appended where every obstacle constraint holds (the radius shortfall of `x`, plus
/// [`REFINEMENT_MARGIN_M`], at most the smallest radius).
fn with_feasible_sigma(
    tr: &Transcription,
    mut x: Vec<f64>,
    obstacles: &[ObstacleModel],
    radii: &[f64],
) -> Vec<f64> {
    let needed = crate::feasibility::radius_shortfall(&tr.layout, &tr.cgl, &x, obstacles, radii);
    let smallest = radii.iter().copied().fold(f64::INFINITY, f64::min);
    x.push((needed + REFINEMENT_MARGIN_M).clamp(0.0, smallest));
    x
}

/// The smallest clearance of `trajectory` to the obstacles of `data` (radii `radii`) over the
/// first [`ESCAPE_HORIZON_S`] after `data.t0`, densely sampled (the trajectory holds its end
/// point after it ends).
fn near_term_clearance(data: &ProblemData, radii: &[f64], trajectory: &Trajectory) -> f64 {
    let end = trajectory.end_time();
    smallest_clearance(data, radii, 0, 200, |t| trajectory.position(t.min(end)))
}

/// The smallest clearance to the obstacles of `data` (radii `radii`) of the path `position` at
/// the times `t0 + j H / steps`, `j = first..=steps`, `H` = [`ESCAPE_HORIZON_S`].
fn smallest_clearance(
    data: &ProblemData,
    radii: &[f64],
    first: usize,
    steps: usize,
    position: impl Fn(f64) -> [f64; 3],
) -> f64 {
    let mut worst = f64::INFINITY;
    for j in first..=steps {
        let t = data.t0 + ESCAPE_HORIZON_S * j as f64 / steps as f64;
        let x = position(t);
        for (o, &r) in data.obstacles.iter().zip(radii) {
            let p = o.position_at_f64(t);
            worst = worst.min(dist(x, p) - r);
        }
    }
    worst
}

/// Where a dash at constant velocity `v` from the start has got after `t − t0` seconds, held
/// inside the position box.
fn dash_position(data: &ProblemData, v: [f64; 3], t: f64) -> [f64; 3] {
    let dt = (t - data.t0).max(0.0);
    [0, 1, 2].map(|a| {
        (data.start[a] + v[a] * dt).clamp(
            data.position_box.0[a].min(data.start[a]),
            data.position_box.1[a].max(data.start[a]),
        )
    })
}

/// The constant velocity, among hovering and the 26 dashes at the velocity box's faces, edges
/// and corners, whose path keeps the largest smallest clearance over [`ESCAPE_HORIZON_S`] to the
/// predicted obstacles (radii `radii`), sampled every 20 ms: a global look at the ways out that
/// the escape NLP then refines locally.
fn best_dash(data: &ProblemData, radii: &[f64]) -> [f64; 3] {
    let (lo, hi) = data.velocity_box;
    let mut best = ([0.0; 3], f64::NEG_INFINITY);
    let steps = (ESCAPE_HORIZON_S / 0.02).round() as usize;
    for code in 0..27 {
        let pick = |a: usize, c: usize| match c {
            0 => 0.0,
            1 => hi[a],
            _ => lo[a],
        };
        let v = [
            pick(0, code % 3),
            pick(1, (code / 3) % 3),
            pick(2, code / 9),
        ];
        let worst = smallest_clearance(data, radii, 1, steps, |t| dash_position(data, v, t));
        if worst > best.1 {
            best = (v, worst);
        }
    }
    best.0
}

/// The escape form's starting point from the first seconds of `trajectory`.
fn tj_guess(tr: &Transcription, data: &ProblemData, trajectory: &Trajectory) -> Option<Vec<f64>> {
    let end = trajectory.end_time();
    tr.sampled_guess(
        data,
        |t| trajectory.position(t.min(end)),
        |t| trajectory.control(t.min(end)),
    )
}

/// One Ipopt run of `nlp` under `budget` (iterations, deadline, cancel flag, checked every
/// iteration); a non-finite evaluation is reported as `invalid_number_detected`, keeping the point.
fn run_ipopt(
    solver: &Solver,
    nlp: &mut autodiff::Nlp,
    start: Start<'_>,
    budget: &Limits<'_>,
) -> Result<ipopt::Solution, PlanError> {
    let begun = Instant::now();
    let mut observer = |info: &IterationInfo| {
        let over_iter = (budget.budget.max_iterations).is_some_and(|m| info.iteration >= m);
        let over_time = (budget.budget.deadline).is_some_and(|d| begun.elapsed() >= d);
        if over_iter || over_time || budget.stopped() {
            Control::Stop
        } else {
            Control::Continue
        }
    };
    match solver.solve(nlp, start, Some(&mut observer)) {
        Ok(sol) => Ok(sol),
        Err(ipopt::SolveError::Evaluation { partial, .. }) => {
            // A non-finite evaluation at some trial point: report it as a failed solve and keep
            // the point, so the caller's loop goes on with its last good plan.
            let mut sol = *partial;
            sol.status = Status::InvalidNumberDetected;
            Ok(sol)
        }
        Err(e) => Err(PlanError::Solver(e)),
    }
}

fn attempt(sol: &ipopt::Solution, warm: bool) -> Attempt {
    Attempt {
        warm,
        coarse: false,
        softened: false,
        elastic: false,
        escape: false,
        refinement: false,
        adaptive_barrier: false,
        status: sol.status,
        iterations: sol.stats.iterations,
        wall_time: sol.stats.wall_time,
        callback_time: sol.stats.callback_time,
    }
}

fn finite3(field: &str, v: [f64; 3]) -> Result<(), PlanError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(PlanError::invalid(
            &format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        )),
        None => Ok(()),
    }
}

fn validate_obstacle(k: usize, o: &ObstacleModel) -> Result<(), PlanError> {
    finite3(&format!("obstacles[{k}].position"), o.position)?;
    if !(o.radius.is_finite() && o.radius > 0.0) {
        return Err(PlanError::invalid(
            &format!("obstacles[{k}].radius"),
            format!("must be > 0, got {}", o.radius),
        ));
    }
    if !o.t_ref.is_finite() {
        return Err(PlanError::invalid(
            &format!("obstacles[{k}].t_ref"),
            "must be finite",
        ));
    }
    match o.prediction {
        crate::obstacle::Prediction::Static => {}
        crate::obstacle::Prediction::ConstantVelocity { velocity } => {
            finite3(&format!("obstacles[{k}].velocity"), velocity)?
        }
        crate::obstacle::Prediction::ConstantTurnRate {
            velocity,
            turn_rate,
        } => {
            finite3(&format!("obstacles[{k}].velocity"), velocity)?;
            if !turn_rate.is_finite() {
                return Err(PlanError::invalid(
                    &format!("obstacles[{k}].turn_rate"),
                    "must be finite",
                ));
            }
        }
    }
    Ok(())
}

fn validate_data(d: &ProblemData) -> Result<(), PlanError> {
    finite3("start", d.start)?;
    finite3("goal", d.goal)?;
    for (i, w) in d.waypoints.iter().enumerate() {
        finite3(&format!("waypoints[{i}]"), *w)?;
    }
    for (k, o) in d.obstacles.iter().enumerate() {
        validate_obstacle(k, o)?;
        let p = o.position_at_f64(d.t0);
        let distance = dist(d.goal, p);
        if distance < o.radius && matches!(o.prediction, crate::obstacle::Prediction::Static) {
            return Err(PlanError::invalid(
                "goal",
                format!(
                    "lies inside static obstacle {k} (distance {distance:.3} m < R = {} m)",
                    o.radius
                ),
            ));
        }
    }
    if !(d.delta.is_finite() && d.delta > 0.0) {
        return Err(PlanError::invalid(
            "transcription.delta",
            format!("must be > 0, got {}", d.delta),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::ConstraintVariant;
    use crate::transcription::CostKind;

    /// The lab's data with one static sphere of radius 1 at the origin and the start at
    /// `distance` from its centre along x.
    fn data(distance: f64) -> ProblemData {
        ProblemData {
            start: [distance, 0.0, 0.0],
            t0: 0.0,
            goal: [1.5, 1.5, 0.75],
            waypoints: vec![],
            gains: [1.0; 3],
            position_box: ([-2.0, -2.0, -1.0], [2.0, 2.0, 1.0]),
            control_box: ([-2.0, -2.0, -1.0], [2.0, 2.0, 1.0]),
            velocity_box: ([-0.5; 3], [0.5; 3]),
            initial_speed: None,
            start_velocity: [0.0; 3],
            obstacles: vec![ObstacleModel::fixed([0.0; 3], 1.0)],
            delta: 0.05,
            eps: 1e-6,
            variant: ConstraintVariant::Segment,
            cost: CostKind::Time,
            regularization: 0.0,
        }
    }

    fn inflated_radius(distance: f64, inflation: f64) -> Option<f64> {
        with_inflation(&data(distance), &[inflation]).map(|d| d.obstacles[0].radius)
    }

    #[test]
    fn a_carried_inflation_never_grows_a_sphere_over_the_start() {
        // Far from the start: the whole inflation.
        assert_eq!(inflated_radius(1.5, 0.02), Some(1.02));
        // Up to 99 % of the start's distance: 0.99 · 1.5 = 1.485.
        let r = inflated_radius(1.5, 0.6).unwrap();
        assert!((r - 1.485).abs() < 1e-15, "{r}");
        // 0.99 · 1.005 = 0.99495 < 1: no room at all, the true radius stays.
        assert_eq!(inflated_radius(1.005, 0.02), Some(1.0));
        // So the NLP's radius of that sphere is the true one, not a shrunk one.
        let grown = with_inflation(&data(1.005), &[0.02]).unwrap();
        assert_eq!(grown.effective_radii(), vec![1.0]);
        // Nothing to carry, or a carry for another number of obstacles: no new data.
        assert_eq!(inflated_radius(1.5, 0.0), None);
        assert!(with_inflation(&data(1.5), &[0.01, 0.01]).is_none());
    }
}
