//! The paper's closed loop (§III-C): the optimizer re-solves from the newest state and obstacle
//! estimate whenever its previous solve is done, while the control loop runs at a fixed rate on
//! the newest finished plan plus the APF correction.
//!
//! Two clocks:
//! * [`Clock::Simulated`] (default, deterministic): a solve started at simulated time `t` is
//!   computed at once but becomes available only at `t + latency` (fixed, or the solve's measured
//!   wall time). With a fixed latency the same scenario and seed give the same run, byte for byte.
//! * [`Clock::RealTime`]: the optimizer runs in a background thread ([`crate::realtime`]) and the
//!   control loop sleeps to the wall clock.

use crate::estimator::ObstacleEstimator;
use crate::realtime::{BackgroundOptimizer, PlanRequest};
use crate::scenario::{LatencyModel, Scenario, UOptMode};
use crate::slot::SolveRecord;
use crate::world::World;
use planner::apf::{correction, ApfSettings};
use planner::obstacle::ObstacleModel;
use planner::obstacle::PredictorKind;
use planner::plan::Trajectory;
use planner::safety::{SafetyFilter, SafetySettings, Vehicle};
use planner::vec3::dist;
use planner::{Budget, Plan, Planner, SolveMode};
use planner::{Degree, PlanError};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Which clock drives the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// Deterministic simulated time.
    Simulated,
    /// Wall clock and a background optimizer thread.
    RealTime,
}

/// Deliberate faults, for testing that the loop survives them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultInjection {
    /// Every n-th solve (1-based) fails without producing a plan.
    pub fail_every: Option<usize>,
    /// Every n-th solve (1-based) takes `slow_latency_s` to become available.
    pub slow_every: Option<usize>,
    /// The latency of the slow solves, seconds.
    pub slow_latency_s: f64,
}

/// Settings of a closed-loop run (from a scenario's `[experiment]` table, overridable).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    /// Run length, seconds (simulated or wall).
    pub duration_s: f64,
    /// Control (APF) rate, Hz.
    pub control_rate_hz: f64,
    /// Distance at which the goal counts as reached, metres; a waypoint passed this close is
    /// dropped from the route ([`planner::Planner::set_waypoints`]).
    pub goal_tolerance_m: f64,
    /// Latency model of the simulated clock.
    pub latency: LatencyModel,
    /// Fixed latency, seconds.
    pub latency_s: f64,
    /// Obstacle predictor given to the planner.
    pub predictor: PredictorKind,
    /// Where `u_opt` is taken from the plan.
    pub u_opt: UOptMode,
    /// APF settings, `None` to switch the APF off.
    pub apf: Option<ApfSettings>,
    /// Safety filter settings ([`planner::safety`]), `None` to switch the filter off.
    pub safety: Option<SafetySettings>,
    /// Fly start → goal → start … for the whole run.
    pub back_and_forth: bool,
    /// Obstacle history used by the estimator, seconds.
    pub estimator_window_s: f64,
    /// Added to every obstacle's radius in the plans (not in the collision count, the clearance or
    /// the APF), metres.
    pub planning_margin_m: f64,
    /// Reaction time behind the margin around obstacles seen to manoeuvre (s; their plan radius
    /// grows by this times the largest change of velocity they have shown), 0 for none.
    pub manoeuvre_reaction_s: f64,
    /// Faults to inject.
    pub faults: FaultInjection,
    /// Keep every adopted plan for plotting (memory grows with the run).
    pub record_plans: bool,
    /// Keep every control step and solve record in the result (default). Off, a run keeps only
    /// its summary statistics and holds constant memory however long it flies.
    pub record: bool,
    /// Which clock.
    pub clock: Clock,
    /// Set it (from a signal handler, another thread) to end the run at the next control step:
    /// the result holds what was flown so far and its summary says `interrupted`.
    pub stop: StopFlag,
}

/// A flag that ends a closed-loop run early ([`LoopConfig::stop`]); clones share the flag.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<std::sync::atomic::AtomicBool>);

impl StopFlag {
    /// Asks the run to stop.
    pub fn raise(&self) {
        self.0.store(true, std::sync::atomic::Ordering::SeqCst);
    }
    /// The run was asked to stop.
    pub fn is_raised(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::SeqCst)
    }
}

impl PartialEq for StopFlag {
    /// Two flags are equal when they are the same flag.
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl LoopConfig {
    /// The settings of a scenario's `[experiment]` table.
    pub fn from_scenario(s: &Scenario) -> Self {
        let e = &s.experiment;
        Self {
            duration_s: e.duration_s,
            control_rate_hz: e.control_rate_hz,
            goal_tolerance_m: e.goal_tolerance_m,
            latency: e.latency,
            latency_s: e.latency_s,
            predictor: s.effective_predictor(),
            u_opt: s.effective_u_opt(),
            apf: s.effective_apf(),
            safety: s.effective_safety(),
            back_and_forth: e.back_and_forth,
            estimator_window_s: e.estimator_window_s,
            planning_margin_m: s.effective_planning_margin(),
            manoeuvre_reaction_s: s.effective_manoeuvre_reaction(),
            faults: FaultInjection::default(),
            record_plans: false,
            record: true,
            clock: Clock::Simulated,
            stop: StopFlag::default(),
        }
    }

    fn validate(&self) -> Result<(), PlanError> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlanError::invalid(field, format!("must be > 0, got {v}")))
            }
        };
        positive("experiment.duration_s", self.duration_s)?;
        positive("experiment.control_rate_hz", self.control_rate_hz)?;
        positive("experiment.goal_tolerance_m", self.goal_tolerance_m)?;
        positive("experiment.estimator_window_s", self.estimator_window_s)?;
        if !(0.0..=1.0).contains(&self.planning_margin_m) {
            return Err(PlanError::invalid(
                "experiment.planning_margin_m",
                format!("must be in [0, 1] m, got {}", self.planning_margin_m),
            ));
        }
        if !(0.0..=10.0).contains(&self.manoeuvre_reaction_s) {
            return Err(PlanError::invalid(
                "experiment.manoeuvre_reaction_s",
                format!("must be in [0, 10] s, got {}", self.manoeuvre_reaction_s),
            ));
        }
        if !(self.latency_s.is_finite() && self.latency_s >= 0.0) {
            return Err(PlanError::invalid(
                "experiment.latency_s",
                format!("must be ≥ 0, got {}", self.latency_s),
            ));
        }
        Ok(())
    }
}

/// One control step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// Time, seconds.
    pub t: f64,
    /// True UAV position.
    pub position: [f64; 3],
    /// The plan's command.
    pub u_opt: [f64; 3],
    /// The command sent (plan + APF, clipped to the control box).
    pub u_cmd: [f64; 3],
    /// True obstacle positions.
    pub obstacles: Vec<[f64; 3]>,
    /// Smallest `‖x − p_k‖ − R_k` over the obstacles.
    pub clearance: f64,
    /// The safety filter replaced the command with a dash ([`planner::safety`]).
    pub dashed: bool,
}

/// Median, 95th percentile and maximum.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

impl Percentiles {
    /// Of a sample (zeros when empty); nearest-rank percentiles.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self {
            median: rank(0.5),
            p95: rank(0.95),
            max: v[v.len() - 1],
        }
    }
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Control steps with a separation below R.
    pub collisions: usize,
    /// Maximal runs of consecutive colliding steps.
    pub collision_episodes: usize,
    /// Smallest `‖x − p_k‖ − R_k` over the run, metres.
    pub min_clearance_m: f64,
    /// Goals reached.
    pub legs_completed: usize,
    /// Mean time per completed leg, seconds.
    pub mean_leg_time_s: f64,
    /// Optimizer slots.
    pub solves: usize,
    /// Slots that ended without a new plan.
    pub solve_failures: usize,
    /// Slots whose plain NLP failed although it was feasible: the elastic re-solve found a plan
    /// that keeps every radius (σ within the certificate tolerance), so Ipopt's failure was local.
    pub local_failures: usize,
    /// Slots whose plain NLP failed and was proved infeasible: no trajectory within the velocity
    /// and position bounds avoids the predicted spheres ([`planner::feasibility`]).
    pub infeasible_solves: usize,
    /// Slots whose plain NLP failed with neither proof: the elastic plan needed the radii
    /// reduced (a local optimum may hide a feasible plan), or the elastic re-solve failed too.
    pub undetermined_failures: usize,
    /// Slots whose plan came from the elastic re-solve after the plain NLP failed (adopted: it
    /// is the plan with the largest common clearance the optimizer found).
    pub elastic_solves: usize,
    /// Of those, the plans that needed the radii reduced (σ above the certificate tolerance).
    pub elastic_cut_solves: usize,
    /// Largest radius reduction σ of an elastic plan, metres (0 without any).
    pub elastic_max_reduction_m: f64,
    /// Slots whose plan is an escape (adopted): no plan to the goal the optimizer found kept
    /// clear of the obstacles over the next seconds, so the UAV flew where the clearance over
    /// them is largest ([`Plan::escape`]).
    pub escape_solves: usize,
    /// Slots whose plain NLP failed with the manoeuvre margins, so that the fallbacks planned
    /// without them ([`SolveRecord::soft_margins_given_up`]). When the elastic plan then keeps
    /// every true radius (σ ≤ [`planner::plan::CERTIFICATE_TOLERANCE_M`]) the problem without the
    /// margins was solved, and the slot is not counted as a failure of the plain NLP above.
    pub manoeuvre_margin_given_up: usize,
    /// Slots whose result was dropped at a goal switch.
    pub solves_dropped: usize,
    /// Slots that started warm.
    pub warm_solves: usize,
    /// Warm solves that failed and were retried cold.
    pub cold_retries: usize,
    /// Converged solves whose certificate needed re-solves with inflated obstacles.
    pub refined_solves: usize,
    /// Converged solves of the plain NLP whose plan still cut a sphere between nodes (adopted all
    /// the same: it is the optimizer's best answer, and the APF acts on top of it). Elastic plans
    /// are counted apart.
    pub uncertified_solves: usize,
    /// Every final Ipopt status, counted.
    pub statuses: BTreeMap<String, usize>,
    /// Wall time per solve, milliseconds.
    pub solve_time_ms: Percentiles,
    /// Iterations per solve.
    pub iterations: Percentiles,
    /// Optimizer slots per second of run time.
    pub optimizer_hz: f64,
    /// Control steps per second of run time.
    pub control_hz: f64,
    /// Run length, seconds of loop time.
    pub sim_time_s: f64,
    /// Wall time of the run, seconds.
    pub wall_time_s: f64,
    /// Largest APF correction, metres.
    pub apf_max_correction_m: f64,
    /// Control steps at which the safety filter replaced the command with a dash
    /// ([`planner::safety`]).
    pub safety_filter_steps: usize,
    /// `simulated` or `real-time`.
    pub clock: Clock,
    /// `fixed` or `measured`.
    pub latency_model: String,
    /// The fixed latency, seconds.
    pub latency_s: f64,
    /// Obstacle predictor.
    pub predictor: String,
    /// Constraint variant.
    pub constraint_variant: String,
    /// Cost.
    pub cost: String,
    /// Polynomial degree N of every phase (`transcription.nodes`).
    pub degree: usize,
    /// Nodes per phase, N + 1.
    pub nodes_per_phase: usize,
    /// Variables of the NLP.
    pub variables: usize,
    /// Constraints of the NLP.
    pub constraints: usize,
    /// Ipopt's linear solver (`mumps` or `builtin`).
    pub linear_solver: String,
    /// APF on.
    pub apf: bool,
    /// Safety filter on.
    pub safety_filter: bool,
    /// Where `u_opt` is taken.
    pub u_opt: String,
    /// The planning margin on the obstacle radii, metres.
    pub planning_margin_m: f64,
    /// The reaction time behind the margin around obstacles seen to manoeuvre, seconds.
    pub manoeuvre_reaction_s: f64,
    /// The largest manoeuvre margin any plan used, metres (0 when no obstacle manoeuvred).
    pub manoeuvre_margin_m: f64,
    /// Random seed.
    pub seed: u64,
    /// The run was stopped early ([`LoopConfig::stop`], Ctrl-C): `sim_time_s` is what was flown.
    pub interrupted: bool,
}

impl Summary {
    /// The summary with wall-clock fields zeroed, for comparing runs.
    pub fn without_wall_clock(&self) -> Self {
        let mut s = self.clone();
        s.wall_time_s = 0.0;
        s.solve_time_ms = Percentiles::default();
        s
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: Summary,
    /// Every control step.
    pub steps: Vec<Step>,
    /// Every optimizer slot.
    pub solves: Vec<SolveRecord>,
    /// Times at which a goal was reached.
    pub goal_times: Vec<f64>,
}

/// Progress reports while a run goes on.
pub trait Progress {
    /// Called about once per simulated second.
    fn update(&mut self, t: f64, duration: f64, legs: usize, collisions: usize);
}

impl<F: FnMut(f64, f64, usize, usize)> Progress for F {
    fn update(&mut self, t: f64, duration: f64, legs: usize, collisions: usize) {
        self(t, duration, legs, collisions)
    }
}

/// Collects what a run produces. Statistics are kept online, so that a long run with
/// `record = false` holds constant memory apart from two `f32` per solve for the percentiles.
#[derive(Default)]
struct Recorder {
    record: bool,
    steps: Vec<Step>,
    solves: Vec<SolveRecord>,
    goal_times: Vec<f64>,
    apf_max: f64,
    safety_steps: usize,
    step_count: usize,
    collisions: usize,
    episodes: usize,
    inside: bool,
    min_clearance: f64,
    solve_count: usize,
    failures: usize,
    local_failures: usize,
    infeasible: usize,
    undetermined: usize,
    elastic: usize,
    elastic_cut: usize,
    elastic_max: f64,
    escapes: usize,
    soft_given_up: usize,
    dropped: usize,
    warm: usize,
    cold_retries: usize,
    refined: usize,
    uncertified: usize,
    manoeuvre_margin_m: f64,
    statuses: BTreeMap<String, usize>,
    times_ms: Vec<f32>,
    iterations: Vec<f32>,
}

impl Recorder {
    fn new(record: bool) -> Self {
        Self {
            record,
            min_clearance: f64::INFINITY,
            ..Self::default()
        }
    }

    /// Keeps the largest manoeuvre margin of the plans.
    fn saw(&mut self, margins: Vec<f64>) -> Vec<f64> {
        for m in &margins {
            self.manoeuvre_margin_m = self.manoeuvre_margin_m.max(*m);
        }
        margins
    }

    fn step(&mut self, step: Step, correction: [f64; 3]) {
        let c = correction;
        self.apf_max = self
            .apf_max
            .max((c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt());
        self.step_count += 1;
        let colliding = step.clearance < 0.0;
        if colliding {
            self.collisions += 1;
            if !self.inside {
                self.episodes += 1;
            }
        }
        self.inside = colliding;
        self.min_clearance = self.min_clearance.min(step.clearance);
        if self.record {
            self.steps.push(step);
        }
    }

    /// A finished optimizer slot.
    fn solve(&mut self, r: SolveRecord) {
        self.solve_count += 1;
        if r.dropped {
            self.dropped += 1;
        } else if !r.converged {
            self.failures += 1;
        }
        let elastic = r.elastic.filter(|_| r.converged);
        let cut = elastic.is_some_and(|sigma| sigma > planner::plan::CERTIFICATE_TOLERANCE_M);
        // The plain NLP failed only with the manoeuvre margins: the elastic plan keeps every true
        // radius, so the problem without them was solved. A margin given up, not a failure.
        let margin_only = r.soft_margins_given_up && elastic.is_some() && !cut;
        if r.status != INJECTED && r.regular_failed && !margin_only {
            if r.infeasible {
                self.infeasible += 1;
            } else if elastic.is_some() && !cut {
                // The elastic re-solve found a plan that keeps every radius: the plain NLP was
                // feasible, and Ipopt's failure was local.
                self.local_failures += 1;
            } else {
                self.undetermined += 1;
            }
        }
        if let Some(sigma) = elastic {
            self.elastic += 1;
            self.elastic_cut += usize::from(cut);
            self.elastic_max = self.elastic_max.max(sigma);
        }
        self.escapes += usize::from(r.converged && r.escape.is_some());
        self.soft_given_up += usize::from(r.soft_margins_given_up);
        self.warm += usize::from(r.warm);
        self.cold_retries += usize::from(r.retried_cold);
        self.refined += usize::from(r.converged && r.refinements > 0);
        self.uncertified +=
            usize::from(r.converged && !r.certified && r.elastic.is_none() && r.escape.is_none());
        *self.statuses.entry(r.status.clone()).or_insert(0) += 1;
        if r.status != INJECTED {
            self.times_ms.push(r.solve_time_ms as f32);
            self.iterations.push(r.iterations as f32);
        }
        if self.record {
            self.solves.push(r);
        }
    }
}

/// Status of a slot whose failure was injected.
const INJECTED: &str = "injected_failure";

/// The current target and the next one, and the waypoints still to pass on the way.
struct Targets {
    list: [[f64; 3]; 2],
    index: usize,
    back_and_forth: bool,
    done: bool,
    /// The scenario's waypoints, in the order of the flight to the goal.
    waypoints: Vec<[f64; 3]>,
    /// The waypoints of the current leg not passed yet, in flying order (the flight back to the
    /// start visits them in reverse).
    route: Vec<[f64; 3]>,
}

impl Targets {
    fn new(scenario: &Scenario, back_and_forth: bool) -> Self {
        Targets {
            list: [scenario.uav.goal, scenario.uav.start],
            index: 0,
            back_and_forth,
            done: false,
            waypoints: scenario.uav.waypoints.clone(),
            route: scenario.uav.waypoints.clone(),
        }
    }
    fn current(&self) -> [f64; 3] {
        self.list[self.index]
    }
    /// Reached the current goal: switch (or stop holding there when not flying back and forth).
    fn reached(&mut self) {
        if self.back_and_forth {
            self.index = 1 - self.index;
            self.route = self.waypoints.clone();
            if self.index == 1 {
                self.route.reverse();
            }
        } else {
            self.done = true;
        }
    }
    /// Drops the next waypoint when `x` is within `tolerance` of it; whether it did.
    fn pass(&mut self, x: [f64; 3], tolerance: f64) -> bool {
        let passed = !self.done && self.route.first().is_some_and(|&w| dist(x, w) < tolerance);
        if passed {
            self.route.remove(0);
        }
        passed
    }
    /// Whether `plan` was made for the current goal and the waypoints still to pass (one phase
    /// per leg).
    fn fits(&self, plan: &Plan) -> bool {
        // An escape plan is one phase of fixed duration, whatever the route.
        plan.goal == self.current()
            && (plan.escape.is_some() || plan.trajectory.phases.len() == self.route.len() + 1)
    }
}

fn clip(u: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|a| u[a].clamp(lo[a], hi[a]))
}

/// `u_opt` from a plan at loop time `t`.
///
/// `adopted_at` is the time the control loop took the plan over (only [`UOptMode::Adopted`]
/// reads it): a plan solved from the state at its start time arrives a latency later, so
/// `elapsed` skips the part of it that was flown while it was being solved, `initial` holds
/// its first command, and `adopted` replays it from its start as if it had been solved now.
pub fn planned_command(plan: &Trajectory, t: f64, mode: UOptMode, adopted_at: f64) -> [f64; 3] {
    match mode {
        UOptMode::Elapsed => plan.control(t),
        UOptMode::Initial => plan.control(plan.start_time()),
        UOptMode::Adopted => plan.control(plan.start_time() + (t - adopted_at).max(0.0)),
    }
}

/// The plan the control loop follows and the loop time at which it took it over.
#[derive(Debug, Clone)]
struct Adopted {
    plan: Arc<Plan>,
    at: f64,
}

/// The command the UAV receives: `u_opt` plus the APF correction of the observed obstacles
/// (position, radius), clipped to the control box. Returns `(u_cmd, correction)`.
pub fn command(
    u_opt: [f64; 3],
    x: [f64; 3],
    obstacles: &[([f64; 3], f64)],
    apf: Option<&ApfSettings>,
    control_box: ([f64; 3], [f64; 3]),
) -> ([f64; 3], [f64; 3]) {
    let c = apf.map_or([0.0; 3], |s| correction(s, x, obstacles));
    let u = [u_opt[0] + c[0], u_opt[1] + c[1], u_opt[2] + c[2]];
    (clip(u, control_box.0, control_box.1), c)
}

/// Runs the closed loop of a scenario.
pub fn run(
    scenario: &Scenario,
    config: &LoopConfig,
    progress: Option<&mut dyn Progress>,
) -> Result<RunResult, PlanError> {
    scenario.validate()?;
    config.validate()?;
    if scenario.uav.start_velocity != [0.0; 3] {
        // The loop's UAV starts at rest, and re-solves have no velocity measurement.
        return Err(PlanError::invalid(
            "uav.start_velocity",
            format!(
                "the closed loop starts at rest and needs [0, 0, 0], got {:?} (only single \
                 solves use a start velocity)",
                scenario.uav.start_velocity
            ),
        ));
    }
    match config.clock {
        Clock::Simulated => run_simulated(scenario, config, progress),
        Clock::RealTime => run_realtime(scenario, config, progress),
    }
}

fn estimators(
    scenario: &Scenario,
    config: &LoopConfig,
    world: &World,
    dt: f64,
) -> Vec<ObstacleEstimator> {
    // The tracker has been watching the obstacles for one window before the run starts.
    let mut est: Vec<_> = scenario
        .obstacles
        .iter()
        .map(|o| ObstacleEstimator::new(config.estimator_window_s, o.radius))
        .collect();
    let pre = (config.estimator_window_s / dt).ceil() as i64;
    for k in -pre..0 {
        let t = k as f64 * dt;
        for (i, e) in est.iter_mut().enumerate() {
            e.observe(t, world.obstacle_position_at(i, t));
        }
    }
    est
}

/// The planner's obstacle models: the estimates, with the planning margin on their radii.
fn obstacle_models(
    est: &[ObstacleEstimator],
    config: &LoopConfig,
) -> Result<Vec<planner::obstacle::ObstacleModel>, PlanError> {
    est.iter()
        .enumerate()
        .map(|(k, e)| {
            let mut m = e
                .estimate(config.predictor)
                .ok_or_else(|| PlanError::Internal(format!("no observation of obstacle {k}")))?;
            m.radius += config.planning_margin_m;
            Ok(m)
        })
        .collect()
}

/// The manoeuvre margins ([`LoopConfig::manoeuvre_reaction_s`]): soft margins of the plans
/// ([`Planner::set_soft_margins`]), which the plain NLP keeps and the fallbacks give up, so that
/// a margin for a corner that may come never costs a collision with the obstacle as predicted.
fn manoeuvre_margins(est: &[ObstacleEstimator], config: &LoopConfig) -> Vec<f64> {
    est.iter()
        .map(|e| e.largest_manoeuvre() * config.manoeuvre_reaction_s)
        .collect()
}

fn run_simulated(
    scenario: &Scenario,
    config: &LoopConfig,
    mut progress: Option<&mut dyn Progress>,
) -> Result<RunResult, PlanError> {
    let wall = Instant::now();
    let dt = 1.0 / config.control_rate_hz;
    let steps = (config.duration_s * config.control_rate_hz).round() as usize;
    let mut world = World::new(scenario);
    let mut est = estimators(scenario, config, &world, dt);
    // With a fixed latency the solve's duration does not matter to the simulation, and a CPU-time
    // cap would make the result depend on how busy the machine is: cap by iterations only.
    let mut planner = if config.latency == LatencyModel::Fixed {
        let mut unbounded = scenario.clone();
        unbounded.solver.max_time_s = 1e6;
        unbounded.planner()?
    } else {
        scenario.planner()?
    };
    let mut targets = Targets::new(scenario, config.back_and_forth);
    let radii: Vec<f64> = scenario.obstacles.iter().map(|o| o.radius).collect();
    let mut rec = Recorder::new(config.record);
    let mut safety = safety_filter(scenario, config)?;
    let mut current: Option<Adopted> = None;
    // A solve in flight: its record, when it becomes available, its plan, and the goal it was made for.
    let mut in_flight: Option<(SolveRecord, f64, Option<Plan>, [f64; 3])> = None;
    let mut next_progress = 0.0;
    let mut flown = config.duration_s;
    for k in 0..steps {
        let t = k as f64 * dt;
        if config.stop.is_raised() {
            flown = t;
            break;
        }
        for (i, e) in est.iter_mut().enumerate() {
            e.observe(t, world.obstacle_position(i));
        }
        let x_meas = world.measured_position();

        // Adopt a solve whose latency has elapsed.
        if in_flight.as_ref().is_some_and(|f| f.1 <= t + 1e-9) {
            if let Some((mut r, _, plan, goal)) = in_flight.take() {
                // Made for another goal, or through a waypoint passed since.
                if goal != targets.current() || plan.as_ref().is_some_and(|p| !targets.fits(p)) {
                    r.dropped = true;
                } else if let Some(plan) = plan.filter(|p| p.converged()) {
                    let plan = Arc::new(plan);
                    if config.record_plans {
                        r.plan = Some(Arc::new(plan.trajectory.clone()));
                    }
                    current = Some(Adopted { plan, at: t });
                }
                rec.solve(r);
            }
        }
        // Start the next solve from the newest state as soon as the previous one is done.
        if in_flight.is_none() && !targets.done {
            let n = rec.solve_count + 1;
            let goal = targets.current();
            planner.set_goal(goal)?;
            if planner.data().waypoints != targets.route {
                planner.set_waypoints(targets.route.clone())?;
            }
            planner.set_start(x_meas, t)?;
            planner.set_obstacles(obstacle_models(&est, config)?)?;
            planner.set_soft_margins(rec.saw(manoeuvre_margins(&est, config)))?;
            let injected_failure = config
                .faults
                .fail_every
                .is_some_and(|m| n.is_multiple_of(m));
            let (plan, record) = if injected_failure {
                (
                    None,
                    SolveRecord {
                        started_at: t,
                        available_at: t,
                        status: INJECTED.into(),
                        converged: false,
                        regular_failed: true,
                        infeasible: false,
                        soft_margins_given_up: false,
                        elastic: None,
                        escape: None,
                        certified: false,
                        refinements: 0,
                        warm: false,
                        retried_cold: false,
                        iterations: 0,
                        solve_time_ms: 0.0,
                        dropped: false,
                        plan: None,
                    },
                )
            } else {
                let plan = planner.solve(SolveMode::Warm, &Budget::default())?;
                let rec = SolveRecord::of_plan(&plan, t, t);
                (Some(plan), rec)
            };
            let slow = config
                .faults
                .slow_every
                .is_some_and(|m| n.is_multiple_of(m));
            let latency = if slow {
                config.faults.slow_latency_s
            } else {
                match config.latency {
                    LatencyModel::Fixed => config.latency_s,
                    LatencyModel::Measured => record.solve_time_ms / 1e3,
                }
            };
            // The very first plan is solved before the loop starts (paper, Table I, step 3).
            let available = if k == 0 { t } else { t + latency };
            let mut record = record;
            record.available_at = available;
            if k == 0 {
                if let Some(plan) = plan.filter(|p| p.converged()) {
                    if config.record_plans {
                        record.plan = Some(Arc::new(plan.trajectory.clone()));
                    }
                    current = Some(Adopted {
                        plan: Arc::new(plan),
                        at: t,
                    });
                }
                rec.solve(record);
            } else {
                in_flight = Some((record, available, plan, goal));
            }
        }

        // The control step: newest plan + APF, clipped.
        let plan = current.as_ref().filter(|_| !targets.done);
        let u_cmd = control_step(
            &mut rec,
            &world,
            plan,
            &targets,
            x_meas,
            t,
            config,
            &radii,
            safety.as_mut().map(|f| (f, est.as_slice())),
        );
        world.step(u_cmd, dt);

        if !targets.done && dist(world.position, targets.current()) < config.goal_tolerance_m {
            rec.goal_times.push(t + dt);
            targets.reached();
            // The solve in flight has the old goal: its result is dropped when it arrives.
            planner.reset();
        }
        // A waypoint passed: the next solve plans the rest of the route (the one in flight, still
        // through it, is dropped when it arrives).
        targets.pass(world.position, config.goal_tolerance_m);
        if let Some(p) = progress.as_deref_mut() {
            if t >= next_progress {
                p.update(t, config.duration_s, rec.goal_times.len(), rec.collisions);
                next_progress += 1.0;
            }
        }
    }
    if let Some((record, ..)) = in_flight.take() {
        rec.solve(record);
    }
    let size = ProblemSize::of(&planner);
    let summary = summarize(scenario, config, size, &rec, flown.max(dt), wall.elapsed());
    Ok(RunResult {
        summary,
        steps: rec.steps,
        solves: rec.solves,
        goal_times: rec.goal_times,
    })
}

fn run_realtime(
    scenario: &Scenario,
    config: &LoopConfig,
    mut progress: Option<&mut dyn Progress>,
) -> Result<RunResult, PlanError> {
    let dt = 1.0 / config.control_rate_hz;
    let mut world = World::new(scenario);
    let mut est = estimators(scenario, config, &world, dt);
    let mut planner = scenario.planner()?;
    let mut targets = Targets::new(scenario, config.back_and_forth);
    // The initial plan, before the loop starts (paper, Table I, step 3).
    planner.set_obstacles(obstacle_models(&est, config)?)?;
    planner.set_soft_margins(manoeuvre_margins(&est, config))?;
    let first = planner.solve(SolveMode::Cold, &Budget::default())?;
    // A slot's attempts together, not each of them, get the cap: the loop flies a stale plan
    // while they run.
    let cap = Duration::from_secs_f64(scenario.solver.max_time_s);
    let budget = Budget {
        deadline: Some(cap),
        total: Some(cap),
        ..Budget::default()
    };
    let size = ProblemSize::of(&planner);
    let optimizer = BackgroundOptimizer::start(planner, budget);
    let radii: Vec<f64> = scenario.obstacles.iter().map(|o| o.radius).collect();
    let mut rec = Recorder::new(config.record);
    let mut safety = safety_filter(scenario, config)?;
    let mut current: Option<Adopted> = first.converged().then(|| Adopted {
        plan: Arc::new(first),
        at: 0.0,
    });
    let start = Instant::now();
    let mut next_progress = 0.0;
    let mut last_u_cmd = scenario.uav.start;
    let mut k: u64 = 0;
    loop {
        // Sleep to the next tick of the wall clock.
        let due = Duration::from_secs_f64(k as f64 * dt);
        let now = start.elapsed();
        if now < due {
            std::thread::sleep(due - now);
        }
        let t = start.elapsed().as_secs_f64();
        if t >= config.duration_s || config.stop.is_raised() {
            break;
        }
        let step_dt = (t - world.time).max(0.0);
        if step_dt > 0.0 && k > 0 {
            // The world advances with the wall clock (the last command held over the gap).
            world.step(last_u_cmd, step_dt);
        }
        world.time = t;
        for (i, e) in est.iter_mut().enumerate() {
            e.observe(t, world.obstacle_position(i));
        }
        let x_meas = world.measured_position();
        if !targets.done && dist(x_meas, targets.current()) < config.goal_tolerance_m {
            rec.goal_times.push(t);
            targets.reached();
        }
        targets.pass(x_meas, config.goal_tolerance_m);
        optimizer.request(PlanRequest {
            t0: t,
            start: x_meas,
            obstacles: obstacle_models(&est, config)?,
            soft_margins: rec.saw(manoeuvre_margins(&est, config)),
            goal: targets.current(),
            waypoints: Some(targets.route.clone()),
        });
        if let Some(p) = optimizer.newest_plan() {
            let newer = current.as_ref().is_none_or(|c| !Arc::ptr_eq(&c.plan, &p));
            if newer && targets.fits(&p) {
                current = Some(Adopted { plan: p, at: t });
            }
        }
        let plan = current
            .as_ref()
            .filter(|a| !targets.done && a.plan.goal == targets.current());
        last_u_cmd = control_step(
            &mut rec,
            &world,
            plan,
            &targets,
            x_meas,
            t,
            config,
            &radii,
            safety.as_mut().map(|f| (f, est.as_slice())),
        );
        if let Some(p) = progress.as_deref_mut() {
            if t >= next_progress {
                p.update(t, config.duration_s, rec.goal_times.len(), rec.collisions);
                next_progress += 1.0;
            }
        }
        k += 1;
    }
    let elapsed = start.elapsed();
    for record in optimizer.stop() {
        rec.solve(record);
    }
    let summary = summarize(scenario, config, size, &rec, elapsed.as_secs_f64(), elapsed);
    Ok(RunResult {
        summary,
        steps: rec.steps,
        solves: rec.solves,
        goal_times: rec.goal_times,
    })
}

/// The loop's safety filter, if [`LoopConfig::safety`] is on: the scenario's UAV response,
/// command delay, velocity and control boxes.
fn safety_filter(
    scenario: &Scenario,
    config: &LoopConfig,
) -> Result<Option<SafetyFilter>, PlanError> {
    let Some(settings) = config.safety else {
        return Ok(None);
    };
    let b = &scenario.bounds;
    let vehicle = Vehicle {
        gains: scenario.uav.gains,
        command_delay_s: scenario.experiment.command_delay_s,
        velocity: (b.velocity_lower, b.velocity_upper),
        control: (b.control_lower, b.control_upper),
    };
    SafetyFilter::new(settings, vehicle).map(Some)
}

/// One control step, the same for both clocks: `u_opt` from the plan (without a plan for the
/// current goal the UAV hovers at its measured position, or holds the goal once the run is
/// done), plus the APF of the observed obstacles, clipped to the control box, then the safety
/// filter (with the predicted obstacles), recorded.
#[allow(clippy::too_many_arguments)]
fn control_step(
    rec: &mut Recorder,
    world: &World,
    plan: Option<&Adopted>,
    targets: &Targets,
    x_meas: [f64; 3],
    t: f64,
    config: &LoopConfig,
    radii: &[f64],
    safety: Option<(&mut SafetyFilter, &[ObstacleEstimator])>,
) -> [f64; 3] {
    let b = &world.scenario().bounds;
    let u_opt_at = |tau: f64| match plan {
        Some(a) => planned_command(&a.plan.trajectory, tau, config.u_opt, a.at),
        None if targets.done => targets.current(),
        None => x_meas,
    };
    let u_opt = u_opt_at(t);
    let observed: Vec<([f64; 3], f64)> = (0..world.num_obstacles())
        .map(|i| (world.obstacle_position(i), radii[i]))
        .collect();
    let (u_cmd, c) = command(
        u_opt,
        x_meas,
        &observed,
        config.apf.as_ref(),
        (b.control_lower, b.control_upper),
    );
    let (u_cmd, dashed) = match safety {
        Some((filter, est)) => {
            // The obstacles as the tracker predicts them, with their true radii (no planning
            // margin).
            let models: Vec<ObstacleModel> = est
                .iter()
                .filter_map(|e| e.estimate(config.predictor))
                .collect();
            // What the loop would send next: the plan ahead, with the APF's push of now.
            let nominal = |tau: f64| {
                let u = u_opt_at(tau);
                [u[0] + c[0], u[1] + c[1], u[2] + c[2]]
            };
            let out = filter.filter(t, x_meas, nominal, &models);
            (out.command, out.dash.is_some())
        }
        None => (u_cmd, false),
    };
    rec.safety_steps += usize::from(dashed);
    let clearance = observed
        .iter()
        .map(|(p, r)| dist(world.position, *p) - r)
        .fold(f64::INFINITY, f64::min);
    let step = Step {
        t,
        position: world.position,
        u_opt,
        u_cmd,
        obstacles: observed.iter().map(|o| o.0).collect(),
        clearance,
        dashed,
    };
    rec.step(step, c);
    u_cmd
}

/// The size of the NLP a run solved, for its summary.
#[derive(Debug, Clone, Copy)]
struct ProblemSize {
    degree: Degree,
    variables: usize,
    constraints: usize,
}

impl ProblemSize {
    fn of(planner: &Planner) -> Self {
        Self {
            degree: planner.degree(),
            variables: planner.num_variables(),
            constraints: planner.num_constraints(),
        }
    }
}

fn summarize(
    scenario: &Scenario,
    config: &LoopConfig,
    size: ProblemSize,
    rec: &Recorder,
    run_time: f64,
    wall: Duration,
) -> Summary {
    let mut leg_times = Vec::new();
    let mut last = 0.0;
    for &g in &rec.goal_times {
        leg_times.push(g - last);
        last = g;
    }
    let mean_leg = if leg_times.is_empty() {
        0.0
    } else {
        leg_times.iter().sum::<f64>() / leg_times.len() as f64
    };
    let times: Vec<f64> = rec.times_ms.iter().map(|&v| f64::from(v)).collect();
    let iters: Vec<f64> = rec.iterations.iter().map(|&v| f64::from(v)).collect();
    Summary {
        scenario: scenario.name.clone(),
        collisions: rec.collisions,
        collision_episodes: rec.episodes,
        min_clearance_m: rec.min_clearance,
        legs_completed: rec.goal_times.len(),
        mean_leg_time_s: mean_leg,
        solves: rec.solve_count,
        solve_failures: rec.failures,
        local_failures: rec.local_failures,
        infeasible_solves: rec.infeasible,
        undetermined_failures: rec.undetermined,
        elastic_solves: rec.elastic,
        elastic_cut_solves: rec.elastic_cut,
        elastic_max_reduction_m: rec.elastic_max,
        escape_solves: rec.escapes,
        manoeuvre_margin_given_up: rec.soft_given_up,
        solves_dropped: rec.dropped,
        warm_solves: rec.warm,
        cold_retries: rec.cold_retries,
        refined_solves: rec.refined,
        uncertified_solves: rec.uncertified,
        statuses: rec.statuses.clone(),
        solve_time_ms: Percentiles::of(&times),
        iterations: Percentiles::of(&iters),
        optimizer_hz: rec.solve_count as f64 / run_time,
        control_hz: rec.step_count as f64 / run_time,
        sim_time_s: run_time,
        wall_time_s: wall.as_secs_f64(),
        apf_max_correction_m: rec.apf_max,
        safety_filter_steps: rec.safety_steps,
        clock: config.clock,
        latency_model: match config.latency {
            LatencyModel::Fixed => "fixed".into(),
            LatencyModel::Measured => "measured".into(),
        },
        latency_s: config.latency_s,
        predictor: config.predictor.as_str().into(),
        constraint_variant: scenario.effective_constraint().as_str().into(),
        cost: scenario.effective_cost().as_str().into(),
        degree: size.degree.get(),
        nodes_per_phase: size.degree.node_count(),
        variables: size.variables,
        constraints: size.constraints,
        linear_solver: scenario.solver.linear_solver.resolve().as_str().into(),
        apf: config.apf.is_some(),
        safety_filter: config.safety.is_some(),
        u_opt: config.u_opt.as_str().into(),
        planning_margin_m: config.planning_margin_m,
        manoeuvre_reaction_s: config.manoeuvre_reaction_s,
        manoeuvre_margin_m: rec.manoeuvre_margin_m,
        seed: scenario.experiment.seed,
        interrupted: config.stop.is_raised(),
    }
}
