//! Scenario files (TOML): the UAV task, bounds, obstacles with their true motion, transcription,
//! solver and experiment settings. `scenarios/lab.toml` is the commented reference file; the
//! built-in [`Scenario::lab`] is identical to it (docs/design.md §7).
//!
//! Every table rejects unknown keys (`deny_unknown_fields`), so a typo is an error rather than a
//! silently ignored setting. Missing optional keys take the documented defaults. Loading always
//! validates ([`Scenario::validate`]); errors name the offending field by its path, e.g.
//! `obstacles[0].radius` or `bounds.position_lower[2]`.
//!
//! Batch sweeps override single fields generically: [`Scenario::to_toml_value`], then
//! [`set_path`] (e.g. `obstacles[0].phase`, `experiment.latency_s`, `uav.start[2]`; unknown paths
//! are errors), then [`Scenario::from_toml_value`].

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use planner::apf::{ApfSettings, PAPER_ALPHA, PAPER_ETA};
use planner::cgl::Degree;
use planner::constraints::ConstraintVariant;
use planner::obstacle::{ObstacleModel, Prediction, PredictorKind};
use planner::planner::{
    default_planner_warm_options, HessianKind, LinearSolverKind, Planner, SolverConfig,
    MAX_REFINEMENTS,
};
use planner::transcription::{CostKind, ProblemData};
use planner::PlanError;

/// Two consecutive route points closer than this (m) count as identical.
pub const MIN_LEG_LENGTH: f64 = 1e-6;

/// How far (m) the start may lie outside the position box (a real UAV may start slightly outside
/// it; the start node is pinned to the measured state and exempt from the box).
pub const MAX_START_OUTSIDE_BOX: f64 = 1.0;

/// Largest supported number of nodes per phase.
pub const MAX_NODES: usize = 200;

/// Largest number of route waypoints (`uav.waypoints`; one NLP phase each).
pub const MAX_WAYPOINTS: usize = 100;

/// Largest number of points of an obstacle's waypoint motion.
pub const MAX_OBSTACLE_POINTS: usize = 1000;

/// Largest control rate (Hz).
pub const MAX_CONTROL_RATE_HZ: f64 = 10_000.0;

/// Largest number of control steps of a run, `duration_s × control_rate_hz` (e.g. 46 h at 60 Hz).
pub const MAX_CONTROL_STEPS: f64 = 1e7;

/// Largest number of control steps the estimator window (and the command delay) may span,
/// `estimator_window_s × control_rate_hz` (their histories hold one entry per step).
pub const MAX_HISTORY_STEPS: f64 = 1e5;

/// Largest CPU-time cap of a solve (s): the real-time loops turn it into a `Duration`, which
/// holds at most about 1.8e19 s.
pub const MAX_SOLVE_TIME_S: f64 = 1e6;

/// Largest standard deviation of the position noise (m).
pub const MAX_POSITION_NOISE_M: f64 = 10.0;

/// Largest speed of an obstacle and of the UAV's start velocity (m/s).
pub const MAX_SPEED: f64 = 1_000.0;

/// Errors of loading, validating or editing a scenario.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// A value is out of range, inconsistent, or a path names no field.
    #[error("invalid scenario field `{field}`: {reason}")]
    Invalid {
        /// Path of the field, e.g. `obstacles[0].radius` or `bounds.position_lower[2]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The TOML does not parse or does not match the schema (toml's message, with line and
    /// column where known).
    #[error("cannot parse scenario: {0}")]
    Parse(#[from] toml::de::Error),
    /// The scenario could not be written as TOML.
    #[error("cannot write scenario as TOML: {0}")]
    Serialize(#[from] toml::ser::Error),
    /// The scenario file could not be read.
    #[error("cannot read scenario file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// A scenario the planner or the closed loop refuses is an invalid input of theirs; the field
/// path stays the same.
impl From<ScenarioError> for PlanError {
    fn from(e: ScenarioError) -> Self {
        match e {
            ScenarioError::Invalid { field, reason } => PlanError::InvalidInput { field, reason },
            other => PlanError::invalid("scenario", other.to_string()),
        }
    }
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Implements `as_str` and `Display` with the serde (TOML) spelling of a unit enum.
macro_rules! toml_names {
    ($ty:ty { $($variant:ident => $name:literal),* $(,)? }) => {
        impl $ty {
            /// The spelling used in scenario files.
            pub fn as_str(&self) -> &'static str {
                match self {
                    $(<$ty>::$variant => $name),*
                }
            }
        }
        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

/// A complete scenario. See `scenarios/lab.toml` for a commented example.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name of the scenario (free text, used in reports).
    pub name: String,
    /// The UAV: route and autopilot gains (`[uav]`, required).
    pub uav: Uav,
    /// Position, control and velocity boxes (`[bounds]`, required).
    pub bounds: Bounds,
    /// Obstacles with their true motion (`[[obstacles]]`; default: none).
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Pseudospectral transcription (`[transcription]`; every key has a default).
    #[serde(default)]
    pub transcription: TranscriptionSettings,
    /// Ipopt settings (`[solver]`; every key has a default).
    #[serde(default)]
    pub solver: SolverSettings,
    /// Closed-loop experiment settings (`[experiment]`; every key has a default).
    #[serde(default)]
    pub experiment: Experiment,
}

/// The UAV's route and its first-order autopilot model `ẋ = diag(K)(u − x)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uav {
    /// Start position `x(t_0)` (m). Exempt from the position box, but at most
    /// [`MAX_START_OUTSIDE_BOX`] outside it.
    pub start: [f64; 3],
    /// Goal position `x(t_f)` (m); must lie inside the position and control boxes.
    pub goal: [f64; 3],
    /// Waypoints visited in order between start and goal, one phase per leg (m).
    /// Default: none (one phase).
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
    /// Autopilot gains `K = (Kx, Ky, Kz)` (1/s), each > 0. Default `[1.0, 1.0, 1.0]`.
    #[serde(default = "default_gains")]
    pub gains: [f64; 3],
    /// Measured velocity of the UAV at the start of the plan (m/s), `|v| ≤` [`MAX_SPEED`].
    /// Default zero (hovering).
    ///
    /// The state of the first-order model is the position only, so the velocity enters the
    /// problem through [`Bounds::initial_speed`]: with that bound set, the plan's first velocity
    /// is bounded around the measured one, `|ẋ(t_0) − start_velocity| ≤ initial_speed` per axis
    /// (within the velocity box), which is what the bound is for ("to prevent abrupt
    /// accelerations"). Without `initial_speed` it has no effect. Only single solves use it
    /// (`uavtraj solve`, batch `run = "solve"`): the closed loop starts at rest and rejects a
    /// non-zero value.
    #[serde(default)]
    pub start_velocity: [f64; 3],
}

/// Default autopilot gains: `[1.0, 1.0, 1.0]` 1/s (docs/design.md §7).
pub fn default_gains() -> [f64; 3] {
    [1.0, 1.0, 1.0]
}

/// Boxes on position, commanded position and velocity (per axis, m and m/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "BoundsFile")]
pub struct Bounds {
    /// Lower corner of the position box `x_L` (m).
    pub position_lower: [f64; 3],
    /// Upper corner of the position box `x_U` (m).
    pub position_upper: [f64; 3],
    /// Lower corner of the control box `u_L` (m). Default: `position_lower`.
    pub control_lower: [f64; 3],
    /// Upper corner of the control box `u_U` (m). Default: `position_upper`.
    pub control_upper: [f64; 3],
    /// Lower velocity bound `v_L` (m/s); must be ≤ 0 per axis.
    pub velocity_lower: [f64; 3],
    /// Upper velocity bound `v_U` (m/s); must be ≥ 0 per axis.
    pub velocity_upper: [f64; 3],
    /// Optional per-axis bound on the change of velocity at the start, `|ẋ(t_0) − v_0|` (m/s),
    /// each ≥ 0, where `v_0` is [`Uav::start_velocity`] (zero by default, so the bound is on the
    /// initial speed `|ẋ(t_0)|`). Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_speed: Option<[f64; 3]>,
}

/// The file form of [`Bounds`], where the control box may be omitted.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoundsFile {
    position_lower: [f64; 3],
    position_upper: [f64; 3],
    #[serde(default)]
    control_lower: Option<[f64; 3]>,
    #[serde(default)]
    control_upper: Option<[f64; 3]>,
    velocity_lower: [f64; 3],
    velocity_upper: [f64; 3],
    #[serde(default)]
    initial_speed: Option<[f64; 3]>,
}

impl From<BoundsFile> for Bounds {
    fn from(b: BoundsFile) -> Bounds {
        Bounds {
            control_lower: b.control_lower.unwrap_or(b.position_lower),
            control_upper: b.control_upper.unwrap_or(b.position_upper),
            position_lower: b.position_lower,
            position_upper: b.position_upper,
            velocity_lower: b.velocity_lower,
            velocity_upper: b.velocity_upper,
            initial_speed: b.initial_speed,
        }
    }
}

impl Bounds {
    /// Per-axis speed bound `min(−v_L, v_U)` (m/s), e.g. for the straight-line time of a guess.
    pub fn speed_limit(&self) -> [f64; 3] {
        [0, 1, 2].map(|a| (-self.velocity_lower[a]).min(self.velocity_upper[a]))
    }
}

/// One obstacle: its safety radius and its true motion in the simulated world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleSpec {
    /// Safety radius `R` (m), > 0: the UAV must keep `‖x − p(t)‖ ≥ R`.
    pub radius: f64,
    /// The true motion, selected by the key `motion` (see [`ObstacleMotion`]).
    #[serde(flatten)]
    pub motion: ObstacleMotion,
}

/// True motion of an obstacle, selected by `motion = "static" | "line" | "circle" | "waypoints"`.
/// Keys that do not belong to the selected motion are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "motion", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ObstacleMotion {
    /// Does not move.
    Static {
        /// Centre (m).
        position: [f64; 3],
    },
    /// Straight line at constant velocity: `p(t) = position + velocity · t`.
    Line {
        /// Centre at `t = 0` (m).
        position: [f64; 3],
        /// Velocity (m/s).
        velocity: [f64; 3],
    },
    /// Horizontal circle: `p(t) = center + circle_radius (cos(ωt + φ), sin(ωt + φ), 0)`.
    Circle {
        /// Centre of the circle (m); its z is the obstacle's constant height.
        center: [f64; 3],
        /// Radius of the circle (m), ≥ 0 (0: hovering at `center`).
        circle_radius: f64,
        /// Angular speed ω (rad/s), signed: positive is counter-clockwise seen from above.
        angular_speed: f64,
        /// Phase φ at `t = 0` (rad). Default 0.
        #[serde(default)]
        phase: f64,
    },
    /// Piecewise-linear flight through `points` at constant `speed`, starting at the first point at
    /// `t = 0`. With `cyclic = true` it flies back to the first point and repeats forever;
    /// otherwise it stops at the last point (and waits at the first one before `t = 0`).
    Waypoints {
        /// At least two points (m); consecutive points must differ.
        points: Vec<[f64; 3]>,
        /// Speed along the path (m/s), > 0.
        speed: f64,
        /// Loop back to the first point. Default `false`.
        #[serde(default)]
        cyclic: bool,
    },
}

/// How the simulated clock charges the time of a solve (docs/design.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LatencyModel {
    /// A fixed latency `latency_s` per solve: deterministic (`"fixed"`).
    Fixed,
    /// The measured wall time of each solve (`"measured"`).
    Measured,
}
toml_names!(LatencyModel { Fixed => "fixed", Measured => "measured" });

/// Which control of the latest solution is commanded (docs/design.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UOptMode {
    /// `u` at the time elapsed since that solve's start (`"elapsed"`).
    Elapsed,
    /// `u(0)`, as the paper does (`"initial"`).
    Initial,
    /// `u` at the time elapsed since the control loop adopted the plan (`"adopted"`): the
    /// plan's `t = 0` is the moment it arrives, so its first command is the paper's `u(0)`, but
    /// taken at the present time of the newest plan instead of held at its start.
    Adopted,
}
toml_names!(UOptMode { Elapsed => "elapsed", Initial => "initial", Adopted => "adopted" });

/// Pseudospectral transcription settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TranscriptionSettings {
    /// Polynomial degree `N` per phase (`N + 1` nodes), `2..=200`. Default 16.
    #[serde(default = "default_nodes")]
    pub nodes: usize,
    /// Gate sharpness δ > 0 of the paper's constraint. Default 0.05 (the paper's figure).
    #[serde(default = "default_delta")]
    pub delta: f64,
    /// Collision constraint variant. Default `"segment"`.
    #[serde(default = "default_constraint")]
    pub constraint: ConstraintVariant,
    /// Cost. Default `"regularized"`.
    #[serde(default = "default_cost")]
    pub cost: CostKind,
    /// Weight ≥ 0 of the regularization term (used with `cost = "regularized"`). Default 1e-3.
    #[serde(default = "default_regularization")]
    pub regularization: f64,
    /// Guard ε > 0 under square roots and divisions (m). Default 1e-6.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
    /// Select exactly the paper's choices, overriding the related settings without changing them
    /// (see [`Scenario::effective_constraint`] and the other `effective_*` methods). Default
    /// `false`.
    #[serde(default)]
    pub paper: bool,
}

/// Default number of nodes: 16 (docs/design.md §7).
pub fn default_nodes() -> usize {
    16
}
/// Default gate sharpness: 0.05 (the paper's figure).
pub fn default_delta() -> f64 {
    0.05
}
/// Default constraint variant: [`ConstraintVariant::Segment`] (no Ipopt stalls in the reference
/// loop, docs/design.md §3).
pub fn default_constraint() -> ConstraintVariant {
    ConstraintVariant::Segment
}
/// Default cost: [`CostKind::Regularized`] (unique optimum, docs/design.md §1).
pub fn default_cost() -> CostKind {
    CostKind::Regularized
}
/// Default regularization weight: 1e-3.
pub fn default_regularization() -> f64 {
    1e-3
}
/// Default guard ε: 1e-6.
pub fn default_epsilon() -> f64 {
    1e-6
}

impl Default for TranscriptionSettings {
    fn default() -> Self {
        TranscriptionSettings {
            nodes: default_nodes(),
            delta: default_delta(),
            constraint: default_constraint(),
            cost: default_cost(),
            regularization: default_regularization(),
            epsilon: default_epsilon(),
            paper: false,
        }
    }
}

/// Ipopt settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSettings {
    /// Hessian of the Lagrangian. Default `"exact"`.
    #[serde(default = "default_hessian")]
    pub hessian: HessianKind,
    /// Ipopt's `tol` (> 0). Default 1e-8.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Ipopt's `max_iter` of a cold solve (≥ 1). Default 500.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// CPU-time cap of each solve (s, > 0; Ipopt's `max_cpu_time`). Default 1.0.
    #[serde(default = "default_max_time_s")]
    pub max_time_s: f64,
    /// `max_iter` of a warm-started re-solve (≥ 1). Default 100.
    #[serde(default = "default_warm_max_iterations")]
    pub warm_max_iterations: u32,
    /// Linear solver: `"auto"`, `"mumps"` or `"builtin"`. Default `"auto"`: the built-in one
    /// when its library is found when the planner is made, else MUMPS (see
    /// [`default_linear_solver`]); `summary.json` and the C result record which ran.
    #[serde(default = "default_linear_solver")]
    pub linear_solver: LinearSolverKind,
    /// Re-solves with inflated obstacles that make a converged plan's clearance certificate hold
    /// (0..=10; 0 only reports whether it holds). Default 3 (`planner::MAX_REFINEMENTS`).
    #[serde(default = "default_max_refinements")]
    pub max_refinements: u32,
    /// When the warm solve and its cold retry fail, solve the elastic problem (obstacle radii
    /// shrunk by a penalized common σ ≥ 0) and fly its plan: the one with the largest common
    /// clearance; when that plan cuts a sphere within the next 2 s, fly an escape plan instead if
    /// it keeps a larger clearance over them (`planner::SolverConfig::elastic`). Default true.
    #[serde(default = "default_true")]
    pub elastic: bool,
}

/// Default planning margin of a closed loop: 0.03 m. Measured on run 310 of the stress batch
/// (`scenarios/stress.batch.toml`: the circling drone at 1.39 rad/s and a near-static second one,
/// the UAV squeezed between them): 73 colliding control steps (−17 cm) with no margin, none with
/// 0.03, 0.06 or 0.1 m; the 150 s lab keeps its 16 legs of 9.19 s with it.
pub fn default_planning_margin_m() -> f64 {
    0.03
}

/// Default number of certificate refinements: 3.
pub fn default_max_refinements() -> u32 {
    3
}

/// Default Hessian: [`HessianKind::Exact`].
pub fn default_hessian() -> HessianKind {
    HessianKind::Exact
}
/// Default tolerance: 1e-8.
pub fn default_tolerance() -> f64 {
    1e-8
}
/// Default cold iteration cap: 500.
pub fn default_max_iterations() -> u32 {
    500
}
/// Default CPU-time cap per solve: 1.0 s.
pub fn default_max_time_s() -> f64 {
    1.0
}
/// Default linear solver: [`LinearSolverKind::Auto`], which a planner resolves to
/// [`LinearSolverKind::Builtin`] when its library is found, else to [`LinearSolverKind::Mumps`].
///
/// The built-in solver wins at every size of the lab problem measured (`cargo bench -p
/// uavtraj-suite --bench kkt` and `cargo run --release -p planner --example receding -- N
/// segment linear=mumps|builtin`, README "Performance"): cold solves 1.7–2.7× faster at
/// N = 8…32, warm re-solves 1.2–1.8× faster, and at N = 64 its warm
/// re-solves converge within the 1 s CPU cap where MUMPS's do not. It also needs no
/// process-wide lock.
pub fn default_linear_solver() -> LinearSolverKind {
    LinearSolverKind::Auto
}
/// Default warm iteration cap: 100.
pub fn default_warm_max_iterations() -> u32 {
    100
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            hessian: default_hessian(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            max_time_s: default_max_time_s(),
            warm_max_iterations: default_warm_max_iterations(),
            max_refinements: default_max_refinements(),
            elastic: true,
            linear_solver: default_linear_solver(),
        }
    }
}

/// Closed-loop experiment settings (docs/design.md §6, §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Length of the run in simulated time (s, > 0). Default 150.
    #[serde(default = "default_duration_s")]
    pub duration_s: f64,
    /// Rate of the control (APF) loop (Hz, > 0). Default 60.
    #[serde(default = "default_control_rate_hz")]
    pub control_rate_hz: f64,
    /// Distance to the goal at which it counts as reached (m, > 0). Default 0.05.
    #[serde(default = "default_goal_tolerance_m")]
    pub goal_tolerance_m: f64,
    /// How a solve's latency is charged in simulated time. Default `"fixed"`.
    #[serde(default = "default_latency")]
    pub latency: LatencyModel,
    /// The fixed latency of a solve (s, ≥ 0; with `latency = "fixed"`). Default 0.1.
    #[serde(default = "default_latency_s")]
    pub latency_s: f64,
    /// Obstacle motion model of the planner. Default `"turn-rate"`.
    #[serde(default = "default_predictor")]
    pub predictor: PredictorKind,
    /// History (s, > 0) the obstacle estimator fits its model to. Default 0.5.
    #[serde(default = "default_estimator_window_s")]
    pub estimator_window_s: f64,
    /// Which control of the latest solution is commanded. Default `"elapsed"`.
    #[serde(default = "default_u_opt")]
    pub u_opt: UOptMode,
    /// Apply the APF correction. Default `true`.
    #[serde(default = "default_true")]
    pub apf: bool,
    /// APF α (> 0). Default 1.875 (the paper's).
    #[serde(default = "default_apf_alpha")]
    pub apf_alpha: f64,
    /// APF η (m, ≥ 0). Default 0.029 (the paper's).
    #[serde(default = "default_apf_eta")]
    pub apf_eta: f64,
    /// Clamp the APF field at zero (no pull toward far obstacles). Default `false`.
    #[serde(default)]
    pub apf_clamp: bool,
    /// Standard deviation of Gaussian noise on the measured position (m, ≥ 0). Default 0.
    #[serde(default)]
    pub position_noise_m: f64,
    /// Delay between command and its effect on the plant (s, ≥ 0). Default 0.
    #[serde(default)]
    pub command_delay_s: f64,
    /// Margin added to every obstacle's radius in the plans of a closed loop (m, 0..=1): room for
    /// what the loop cannot predict (the obstacle's motion during the latency, the APF's push,
    /// noise). Collisions, the clearance and the APF use the true radius. Default 0.03;
    /// `transcription.paper` uses 0.
    #[serde(default = "default_planning_margin_m")]
    pub planning_margin_m: f64,
    /// Seed of the noise generator. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Fly start → goal → start … for the whole duration (the route reversed, waypoints
    /// included); otherwise stop at the goal. Default `true`.
    #[serde(default = "default_true")]
    pub back_and_forth: bool,
}

/// Default experiment length: 150 s (the paper's).
pub fn default_duration_s() -> f64 {
    150.0
}
/// Default control rate: 60 Hz (the paper's APF rate).
pub fn default_control_rate_hz() -> f64 {
    60.0
}
/// Default goal tolerance: 0.05 m.
pub fn default_goal_tolerance_m() -> f64 {
    0.05
}
/// Default latency model: [`LatencyModel::Fixed`] (deterministic).
pub fn default_latency() -> LatencyModel {
    LatencyModel::Fixed
}
/// Default fixed latency: 0.1 s (the paper's ~10 Hz re-planning).
pub fn default_latency_s() -> f64 {
    0.1
}
/// Default predictor: [`PredictorKind::TurnRate`].
pub fn default_predictor() -> PredictorKind {
    PredictorKind::TurnRate
}
/// Default estimator window: 0.5 s.
pub fn default_estimator_window_s() -> f64 {
    0.5
}
/// Default commanded control: [`UOptMode::Elapsed`].
pub fn default_u_opt() -> UOptMode {
    UOptMode::Elapsed
}
/// `true`, the default of `apf` and `back_and_forth`.
pub fn default_true() -> bool {
    true
}
/// Default APF α: 1.875 (the paper's).
pub fn default_apf_alpha() -> f64 {
    PAPER_ALPHA
}
/// Default APF η: 0.029 (the paper's).
pub fn default_apf_eta() -> f64 {
    PAPER_ETA
}

impl Default for Experiment {
    fn default() -> Self {
        Experiment {
            duration_s: default_duration_s(),
            control_rate_hz: default_control_rate_hz(),
            goal_tolerance_m: default_goal_tolerance_m(),
            latency: default_latency(),
            latency_s: default_latency_s(),
            predictor: default_predictor(),
            estimator_window_s: default_estimator_window_s(),
            u_opt: default_u_opt(),
            apf: true,
            apf_alpha: default_apf_alpha(),
            apf_eta: default_apf_eta(),
            apf_clamp: false,
            position_noise_m: 0.0,
            command_delay_s: 0.0,
            planning_margin_m: default_planning_margin_m(),
            seed: 0,
            back_and_forth: true,
        }
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

impl ObstacleSpec {
    /// True centre at time `t` (s).
    pub fn position(&self, t: f64) -> [f64; 3] {
        match &self.motion {
            ObstacleMotion::Static { position } => *position,
            ObstacleMotion::Line { position, velocity } => {
                [0, 1, 2].map(|a| position[a] + velocity[a] * t)
            }
            ObstacleMotion::Circle {
                center,
                circle_radius,
                angular_speed,
                phase,
            } => {
                let (s, c) = (angular_speed * t + phase).sin_cos();
                [
                    center[0] + circle_radius * c,
                    center[1] + circle_radius * s,
                    center[2],
                ]
            }
            ObstacleMotion::Waypoints {
                points,
                speed,
                cyclic,
            } => waypoint_state(points, *speed, *cyclic, t).0,
        }
    }

    /// True velocity at time `t` (m/s); for waypoint motion the velocity of the leg being flown
    /// (right-continuous at the corners).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        match &self.motion {
            ObstacleMotion::Static { .. } => [0.0; 3],
            ObstacleMotion::Line { velocity, .. } => *velocity,
            ObstacleMotion::Circle {
                circle_radius,
                angular_speed,
                phase,
                ..
            } => {
                let (s, c) = (angular_speed * t + phase).sin_cos();
                let v = circle_radius * angular_speed;
                [-v * s, v * c, 0.0]
            }
            ObstacleMotion::Waypoints {
                points,
                speed,
                cyclic,
            } => waypoint_state(points, *speed, *cyclic, t).1,
        }
    }

    /// True turn rate about the vertical (rad/s): `angular_speed` for a circle, 0 otherwise.
    pub fn turn_rate(&self) -> f64 {
        match self.motion {
            ObstacleMotion::Circle { angular_speed, .. } => angular_speed,
            _ => 0.0,
        }
    }

    /// The exact model of kind `kind` built from the true state at time `t` (which becomes the
    /// model's `t_ref`): position only (static), position and velocity (constant velocity), or
    /// position, velocity and [`ObstacleSpec::turn_rate`] (turn rate).
    pub fn prediction(&self, t: f64, kind: PredictorKind) -> ObstacleModel {
        let prediction = match kind {
            PredictorKind::Static => Prediction::Static,
            PredictorKind::ConstantVelocity => Prediction::ConstantVelocity {
                velocity: self.velocity(t),
            },
            PredictorKind::TurnRate => Prediction::ConstantTurnRate {
                velocity: self.velocity(t),
                turn_rate: self.turn_rate(),
            },
        };
        ObstacleModel {
            position: self.position(t),
            radius: self.radius,
            prediction,
            t_ref: t,
        }
    }
}

/// Position and velocity on the piecewise-linear path through `points` at `speed`.
fn waypoint_state(points: &[[f64; 3]], speed: f64, cyclic: bool, t: f64) -> ([f64; 3], [f64; 3]) {
    let first = match points.first() {
        Some(p) => *p,
        None => return ([0.0; 3], [0.0; 3]),
    };
    let n = points.len();
    let legs = if cyclic { n } else { n - 1 };
    let leg = |k: usize| (points[k], points[(k + 1) % n]);
    let total: f64 = (0..legs).map(|k| dist(leg(k).0, leg(k).1)).sum();
    if total.is_nan() || total <= 0.0 || speed.is_nan() || speed <= 0.0 || !t.is_finite() {
        return (first, [0.0; 3]);
    }
    let mut s = speed * t;
    if cyclic {
        s = s.rem_euclid(total);
    } else if s < 0.0 {
        return (first, [0.0; 3]);
    } else if s >= total {
        return (points[n - 1], [0.0; 3]);
    }
    for k in 0..legs {
        let (a, b) = leg(k);
        let l = dist(a, b);
        if l <= 0.0 {
            continue;
        }
        if s < l || k + 1 == legs {
            let f = (s / l).min(1.0);
            let d = sub(b, a);
            return (
                [0, 1, 2].map(|i| a[i] + f * d[i]),
                [0, 1, 2].map(|i| speed * d[i] / l),
            );
        }
        s -= l;
    }
    (first, [0.0; 3])
}

/// Collects validation checks with field paths.
struct Check;

impl Check {
    fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(invalid(field, format!("must be finite, got {v}")))
        }
    }
    fn finite3(field: &str, v: &[f64; 3]) -> Result<(), ScenarioError> {
        for (a, x) in v.iter().enumerate() {
            Check::finite(&format!("{field}[{a}]"), *x)?;
        }
        Ok(())
    }
    /// A span of `seconds` at `rate_hz` that a history holds one entry per step of.
    fn history(field: &str, seconds: f64, rate_hz: f64) -> Result<(), ScenarioError> {
        if seconds * rate_hz <= MAX_HISTORY_STEPS {
            Ok(())
        } else {
            Err(invalid(
                field,
                format!(
                    "{seconds} s spans {:e} control steps at experiment.control_rate_hz = \
                     {rate_hz}, above the supported {MAX_HISTORY_STEPS:e}",
                    seconds * rate_hz
                ),
            ))
        }
    }
    fn speed(field: &str, v: f64) -> Result<(), ScenarioError> {
        if v <= MAX_SPEED {
            Ok(())
        } else {
            Err(invalid(
                field,
                format!("a speed of {v:e} m/s is above the supported {MAX_SPEED} m/s"),
            ))
        }
    }
    fn positive(field: &str, v: f64) -> Result<(), ScenarioError> {
        Check::finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(invalid(field, format!("must be > 0, got {v}")))
        }
    }
    fn nonnegative(field: &str, v: f64) -> Result<(), ScenarioError> {
        Check::finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(invalid(field, format!("must be ≥ 0, got {v}")))
        }
    }
    fn ordered(
        section: &str,
        lo: &str,
        hi: &str,
        l: &[f64; 3],
        u: &[f64; 3],
    ) -> Result<(), ScenarioError> {
        for a in 0..3 {
            if l[a] > u[a] {
                return Err(invalid(
                    format!("{section}.{lo}[{a}]"),
                    format!(
                        "lower bound {} exceeds the upper bound {section}.{hi}[{a}] = {}",
                        l[a], u[a]
                    ),
                ));
            }
        }
        Ok(())
    }
    fn inside(
        field: &str,
        p: &[f64; 3],
        l: &[f64; 3],
        u: &[f64; 3],
        what: &str,
    ) -> Result<(), ScenarioError> {
        for a in 0..3 {
            if p[a] < l[a] || p[a] > u[a] {
                return Err(invalid(
                    format!("{field}[{a}]"),
                    format!("{} lies outside the {what} [{}, {}]", p[a], l[a], u[a]),
                ));
            }
        }
        Ok(())
    }
}

/// Checks every 3-vector of a scenario document: exactly three numbers, each finite (serde's
/// fixed-size arrays would take the first three elements of a longer array and drop the rest).
/// Fields that are missing or not arrays are left to the schema.
fn check_vectors(doc: &toml::Value) -> Result<(), ScenarioError> {
    if let Some(uav) = doc.get("uav") {
        for key in ["start", "goal", "gains", "start_velocity"] {
            vec3(uav.get(key), &format!("uav.{key}"))?;
        }
        if let Some(toml::Value::Array(ws)) = uav.get("waypoints") {
            if ws.len() > MAX_WAYPOINTS {
                return Err(invalid(
                    "uav.waypoints",
                    format!("at most {MAX_WAYPOINTS} waypoints, got {}", ws.len()),
                ));
            }
            for (i, w) in ws.iter().enumerate() {
                vec3(Some(w), &format!("uav.waypoints[{i}]"))?;
            }
        }
    }
    if let Some(b) = doc.get("bounds") {
        for key in [
            "position_lower",
            "position_upper",
            "control_lower",
            "control_upper",
            "velocity_lower",
            "velocity_upper",
            "initial_speed",
        ] {
            vec3(b.get(key), &format!("bounds.{key}"))?;
        }
    }
    if let Some(toml::Value::Array(obstacles)) = doc.get("obstacles") {
        for (k, o) in obstacles.iter().enumerate() {
            obstacle_types(o, k)?;
            for key in ["position", "velocity", "center"] {
                vec3(o.get(key), &format!("obstacles[{k}].{key}"))?;
            }
            if let Some(toml::Value::Array(points)) = o.get("points") {
                if points.len() > MAX_OBSTACLE_POINTS {
                    return Err(invalid(
                        format!("obstacles[{k}].points"),
                        format!("at most {MAX_OBSTACLE_POINTS} points, got {}", points.len()),
                    ));
                }
                for (i, p) in points.iter().enumerate() {
                    vec3(Some(p), &format!("obstacles[{k}].points[{i}]"))?;
                }
            }
        }
    }
    Ok(())
}

/// The types of an obstacle table's keys, checked here because serde's errors inside the
/// flattened motion name neither the key nor the obstacle ("invalid type: sequence, expected
/// f64" at `[[obstacles]]`; "missing field `radius`" for a missing `motion`; "unknown variant"
/// for a misspelt one). Keys of another motion and unknown keys are left to serde, whose
/// message names them.
fn obstacle_types(o: &toml::Value, k: usize) -> Result<(), ScenarioError> {
    use serde::de::Error as _;
    let Some(t) = o.as_table() else {
        return Ok(());
    };
    let schema = |field: String, why: String| {
        ScenarioError::Parse(toml::de::Error::custom(format!("`{field}`: {why}")))
    };
    let f = |key: &str| format!("obstacles[{k}].{key}");
    match t.get("motion") {
        None => {
            return Err(schema(
                f("motion"),
                "missing (one of \"static\", \"line\", \"circle\", \"waypoints\")".into(),
            ))
        }
        Some(toml::Value::String(m))
            if ["static", "line", "circle", "waypoints"].contains(&m.as_str()) => {}
        Some(toml::Value::String(m)) => {
            return Err(schema(
                f("motion"),
                format!(
                    "unknown motion `{m}` (one of \"static\", \"line\", \"circle\", \"waypoints\")"
                ),
            ))
        }
        Some(other) => {
            return Err(schema(
                f("motion"),
                format!("expected a string, got the {} {other}", other.type_str()),
            ))
        }
    }
    for (key, v) in t {
        let expected = match key.as_str() {
            "radius" | "circle_radius" | "angular_speed" | "phase" | "speed" => {
                (!matches!(v, toml::Value::Float(_) | toml::Value::Integer(_)))
                    .then_some("a number")
            }
            "cyclic" => (!v.is_bool()).then_some("a boolean"),
            "position" | "velocity" | "center" => {
                (!v.is_array()).then_some("an array of 3 numbers [x, y, z]")
            }
            "points" => match v.as_array() {
                None => Some("an array of points [x, y, z]"),
                Some(ps) => ps
                    .iter()
                    .any(|p| !p.is_array())
                    .then_some("an array of points [x, y, z]"),
            },
            _ => None,
        };
        if let Some(expected) = expected {
            return Err(schema(
                f(key),
                format!("expected {expected}, got the {} {v}", v.type_str()),
            ));
        }
    }
    Ok(())
}

/// One 3-vector of [`check_vectors`].
fn vec3(value: Option<&toml::Value>, field: &str) -> Result<(), ScenarioError> {
    let Some(toml::Value::Array(a)) = value else {
        return Ok(());
    };
    if a.len() != 3 {
        return Err(invalid(
            field,
            format!(
                "must be exactly 3 numbers [x, y, z], got {} element(s)",
                a.len()
            ),
        ));
    }
    for (i, x) in a.iter().enumerate() {
        match x {
            toml::Value::Integer(_) => {}
            toml::Value::Float(f) if f.is_finite() => {}
            toml::Value::Float(f) => {
                return Err(invalid(
                    format!("{field}[{i}]"),
                    format!("must be finite, got {f}"),
                ))
            }
            other => {
                return Err(invalid(
                    format!("{field}[{i}]"),
                    format!("must be a number, got the {} {other}", other.type_str()),
                ))
            }
        }
    }
    Ok(())
}

/// Euclidean distance from `p` to the box `[l, u]` (0 inside).
/// Euclidean distance from `p` to the box `[l, u]` (0 inside it).
pub fn distance_to_box(p: &[f64; 3], l: &[f64; 3], u: &[f64; 3]) -> f64 {
    let d = [0, 1, 2].map(|a| (l[a] - p[a]).max(0.0).max(p[a] - u[a]));
    norm(d)
}

impl Scenario {
    /// A planner for this scenario: its start, goal, waypoints, bounds and its obstacles at
    /// `t = 0` predicted with the experiment's predictor, and its `[solver]` settings.
    pub fn planner(&self) -> Result<Planner, PlanError> {
        let data = self.problem_data(0.0, self.effective_predictor());
        // `transcription.nodes` is the degree N (N + 1 nodes), as everywhere else.
        let degree = Degree::new(self.transcription.nodes)
            .map_err(|e| PlanError::invalid("transcription.nodes", e.to_string()))?;
        Planner::new(degree, data, &self.solver_config())
    }

    /// The planner's settings from the `[solver]` table.
    pub fn solver_config(&self) -> SolverConfig {
        let s = &self.solver;
        SolverConfig {
            hessian: s.hessian,
            tolerance: s.tolerance,
            max_iterations: i32::try_from(s.max_iterations).unwrap_or(i32::MAX),
            warm_max_iterations: i32::try_from(s.warm_max_iterations).unwrap_or(i32::MAX),
            max_time_s: s.max_time_s,
            extra_options: ipopt::Options::new(),
            warm_options: default_planner_warm_options(),
            linear_solver: s.linear_solver.to_ipopt(),
            max_refinements: usize::try_from(s.max_refinements).unwrap_or(MAX_REFINEMENTS),
            elastic: s.elastic,
        }
    }

    /// The problem at time `t`: start, goal, bounds, and the obstacles predicted from their true
    /// state at `t` with `predictor`.
    pub fn problem_data(&self, t: f64, predictor: PredictorKind) -> ProblemData {
        let tr = &self.transcription;
        let b = &self.bounds;
        ProblemData {
            start: self.uav.start,
            t0: t,
            goal: self.uav.goal,
            waypoints: self.uav.waypoints.clone(),
            gains: self.uav.gains,
            position_box: (b.position_lower, b.position_upper),
            control_box: (b.control_lower, b.control_upper),
            velocity_box: (b.velocity_lower, b.velocity_upper),
            initial_speed: b.initial_speed,
            start_velocity: self.uav.start_velocity,
            obstacles: (0..self.obstacles.len())
                .map(|k| self.prediction_at(k, t, predictor))
                .collect(),
            delta: tr.delta,
            eps: tr.epsilon,
            variant: self.effective_constraint(),
            cost: self.effective_cost(),
            regularization: self.effective_regularization(),
        }
    }

    /// The lab scenario of the paper with the values docs/design.md §7 fixes; identical to
    /// `scenarios/lab.toml`.
    pub fn lab() -> Scenario {
        Scenario {
            name: "lab".to_string(),
            uav: Uav {
                start: [-1.5, -1.5, 0.75],
                goal: [1.5, 1.5, 0.75],
                waypoints: Vec::new(),
                gains: [1.0, 1.0, 1.0],
                start_velocity: [0.0; 3],
            },
            bounds: Bounds {
                position_lower: [-2.0, -2.0, 0.5],
                position_upper: [2.0, 2.0, 1.0],
                control_lower: [-2.0, -2.0, 0.5],
                control_upper: [2.0, 2.0, 1.0],
                velocity_lower: [-0.5, -0.5, -0.5],
                velocity_upper: [0.5, 0.5, 0.5],
                initial_speed: Some([0.5, 0.5, 0.5]),
            },
            obstacles: vec![ObstacleSpec {
                radius: 0.5,
                motion: ObstacleMotion::Circle {
                    center: [0.0, 0.0, 0.75],
                    circle_radius: 0.5,
                    angular_speed: 1.0,
                    phase: 0.0,
                },
            }],
            transcription: TranscriptionSettings::default(),
            solver: SolverSettings::default(),
            experiment: Experiment::default(),
        }
    }

    /// Parses and validates a scenario from TOML text.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for TOML or schema errors (unknown keys included),
    /// [`ScenarioError::Invalid`] for values [`Scenario::validate`] rejects.
    pub fn from_toml_str(text: &str) -> Result<Scenario, ScenarioError> {
        // The document tree first, for the checks serde cannot make (the lengths of 3-vectors);
        // then the typed scenario from the text, whose schema errors carry line and column.
        let doc: toml::Table = toml::from_str(text)?;
        check_vectors(&toml::Value::Table(doc))?;
        let s: Scenario = toml::from_str(text)?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    ///
    /// # Errors
    /// [`ScenarioError::Io`] if the file cannot be read, otherwise as [`Scenario::from_toml_str`].
    pub fn from_file(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Scenario::from_toml_str(&text)
    }

    /// Builds and validates a scenario from a TOML document tree (e.g. after [`set_path`]).
    ///
    /// # Errors
    /// As [`Scenario::from_toml_str`].
    pub fn from_toml_value(value: toml::Value) -> Result<Scenario, ScenarioError> {
        check_vectors(&value)?;
        let s: Scenario = value.try_into()?;
        s.validate()?;
        Ok(s)
    }

    /// The scenario as a TOML document tree, e.g. to apply [`set_path`] overrides.
    ///
    /// # Errors
    /// [`ScenarioError::Serialize`] (only for values TOML cannot hold, such as a seed above
    /// `i64::MAX`).
    pub fn to_toml_value(&self) -> Result<toml::Value, ScenarioError> {
        Ok(toml::Value::try_from(self)?)
    }

    /// The scenario as TOML text (all keys explicit; parses back to an equal scenario).
    ///
    /// # Errors
    /// As [`Scenario::to_toml_value`].
    pub fn to_toml_string(&self) -> Result<String, ScenarioError> {
        Ok(toml::to_string(self)?)
    }

    /// The route: start, waypoints in order, goal.
    pub fn route(&self) -> Vec<[f64; 3]> {
        let mut r = Vec::with_capacity(self.uav.waypoints.len() + 2);
        r.push(self.uav.start);
        r.extend_from_slice(&self.uav.waypoints);
        r.push(self.uav.goal);
        r
    }

    /// True centre of obstacle `k` at time `t` (s).
    ///
    /// # Panics
    /// If `k >= self.obstacles.len()`.
    pub fn obstacle_position(&self, k: usize, t: f64) -> [f64; 3] {
        self.obstacles[k].position(t)
    }

    /// True velocity of obstacle `k` at time `t` (m/s).
    ///
    /// # Panics
    /// If `k >= self.obstacles.len()`.
    pub fn obstacle_velocity(&self, k: usize, t: f64) -> [f64; 3] {
        self.obstacles[k].velocity(t)
    }

    /// The exact model of kind `kind` of obstacle `k` from its true state at time `t`
    /// (see [`ObstacleSpec::prediction`]).
    ///
    /// # Panics
    /// If `k >= self.obstacles.len()`.
    pub fn prediction_at(&self, k: usize, t: f64, kind: PredictorKind) -> ObstacleModel {
        self.obstacles[k].prediction(t, kind)
    }

    /// The constraint variant in force: `"paper"` if `transcription.paper`, else
    /// `transcription.constraint`.
    pub fn effective_constraint(&self) -> ConstraintVariant {
        if self.transcription.paper {
            ConstraintVariant::Paper
        } else {
            self.transcription.constraint
        }
    }

    /// The cost in force: `"time"` if `transcription.paper`, else `transcription.cost`.
    pub fn effective_cost(&self) -> CostKind {
        if self.transcription.paper {
            CostKind::Time
        } else {
            self.transcription.cost
        }
    }

    /// The regularization weight in force: 0 unless the effective cost is regularized.
    pub fn effective_regularization(&self) -> f64 {
        match self.effective_cost() {
            CostKind::Time => 0.0,
            CostKind::Regularized => self.transcription.regularization,
        }
    }

    /// The closed loop's planning margin in force: 0 if `transcription.paper` (the paper plans
    /// with the safety radius itself), else `experiment.planning_margin_m`.
    pub fn effective_planning_margin(&self) -> f64 {
        if self.transcription.paper {
            0.0
        } else {
            self.experiment.planning_margin_m
        }
    }

    /// Where `u_opt` is taken from the plan in force (`initial` in paper mode).
    pub fn effective_u_opt(&self) -> UOptMode {
        if self.transcription.paper {
            UOptMode::Initial
        } else {
            self.experiment.u_opt
        }
    }

    /// The obstacle predictor in force: frozen obstacles (`"static"`, as the paper re-solves) if
    /// `transcription.paper`, else `experiment.predictor`.
    pub fn effective_predictor(&self) -> PredictorKind {
        if self.transcription.paper {
            PredictorKind::Static
        } else {
            self.experiment.predictor
        }
    }

    /// The APF in force, `None` if switched off: with `transcription.paper` always on with the
    /// paper's α, η and no clamp.
    pub fn effective_apf(&self) -> Option<ApfSettings> {
        if self.transcription.paper {
            Some(ApfSettings::default())
        } else if self.experiment.apf {
            Some(ApfSettings {
                alpha: self.experiment.apf_alpha,
                eta: self.experiment.apf_eta,
                clamp_at_zero: self.experiment.apf_clamp,
            })
        } else {
            None
        }
    }

    /// Checks every value; the error names the first offending field by its path.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for: NaN or infinite numbers; non-positive gains, safety radii,
    /// δ, ε, tolerances, durations, rates or window; `nodes` outside `2..=200`; negative
    /// regularization, latency, noise, delay, initial-speed bound or circle radius; zero
    /// iteration caps; a lower bound above its upper bound; a velocity box without 0 or without
    /// room to move where a leg must move; a goal or waypoint outside the position or control box;
    /// a start more than [`MAX_START_OUTSIDE_BOX`] outside the position box; identical consecutive
    /// route points; a route point inside an obstacle's sphere at `t = 0`; waypoint motion with
    /// fewer than two points, identical consecutive points or a non-positive speed; a start
    /// velocity whose initial-speed interval misses the velocity box. Resource limits: more than
    /// [`MAX_WAYPOINTS`] waypoints or [`MAX_OBSTACLE_POINTS`] obstacle points, a control rate
    /// above [`MAX_CONTROL_RATE_HZ`], a run of no control step or of more than
    /// [`MAX_CONTROL_STEPS`], an estimator window or command delay of more than
    /// [`MAX_HISTORY_STEPS`] steps, a position noise above [`MAX_POSITION_NOISE_M`], an obstacle
    /// or start speed above [`MAX_SPEED`], a solve time cap above [`MAX_SOLVE_TIME_S`], a route
    /// leg whose length overflows.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_uav()?;
        self.validate_bounds()?;
        self.validate_obstacles()?;
        self.validate_settings()?;
        self.validate_route()
    }

    fn validate_uav(&self) -> Result<(), ScenarioError> {
        let u = &self.uav;
        Check::finite3("uav.start", &u.start)?;
        Check::finite3("uav.goal", &u.goal)?;
        for (i, w) in u.waypoints.iter().enumerate() {
            Check::finite3(&format!("uav.waypoints[{i}]"), w)?;
        }
        if u.waypoints.len() > MAX_WAYPOINTS {
            return Err(invalid(
                "uav.waypoints",
                format!(
                    "at most {MAX_WAYPOINTS} waypoints, got {}",
                    u.waypoints.len()
                ),
            ));
        }
        for (a, k) in u.gains.iter().enumerate() {
            Check::positive(&format!("uav.gains[{a}]"), *k)?;
        }
        Check::finite3("uav.start_velocity", &u.start_velocity)?;
        Check::speed("uav.start_velocity", norm(u.start_velocity))?;
        Ok(())
    }

    fn validate_bounds(&self) -> Result<(), ScenarioError> {
        let b = &self.bounds;
        Check::finite3("bounds.position_lower", &b.position_lower)?;
        Check::finite3("bounds.position_upper", &b.position_upper)?;
        Check::finite3("bounds.control_lower", &b.control_lower)?;
        Check::finite3("bounds.control_upper", &b.control_upper)?;
        Check::finite3("bounds.velocity_lower", &b.velocity_lower)?;
        Check::finite3("bounds.velocity_upper", &b.velocity_upper)?;
        Check::ordered(
            "bounds",
            "position_lower",
            "position_upper",
            &b.position_lower,
            &b.position_upper,
        )?;
        Check::ordered(
            "bounds",
            "control_lower",
            "control_upper",
            &b.control_lower,
            &b.control_upper,
        )?;
        Check::ordered(
            "bounds",
            "velocity_lower",
            "velocity_upper",
            &b.velocity_lower,
            &b.velocity_upper,
        )?;
        for a in 0..3 {
            if b.velocity_lower[a] > 0.0 {
                return Err(invalid(
                    format!("bounds.velocity_lower[{a}]"),
                    format!(
                        "the velocity box must contain 0 (hovering), got {}",
                        b.velocity_lower[a]
                    ),
                ));
            }
            if b.velocity_upper[a] < 0.0 {
                return Err(invalid(
                    format!("bounds.velocity_upper[{a}]"),
                    format!(
                        "the velocity box must contain 0 (hovering), got {}",
                        b.velocity_upper[a]
                    ),
                ));
            }
        }
        if let Some(s) = &b.initial_speed {
            for (a, v) in s.iter().enumerate() {
                Check::nonnegative(&format!("bounds.initial_speed[{a}]"), *v)?;
            }
        }
        Ok(())
    }

    fn validate_obstacles(&self) -> Result<(), ScenarioError> {
        for (k, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{k}].{name}");
            Check::positive(&f("radius"), o.radius)?;
            match &o.motion {
                ObstacleMotion::Static { position } => Check::finite3(&f("position"), position)?,
                ObstacleMotion::Line { position, velocity } => {
                    Check::finite3(&f("position"), position)?;
                    Check::finite3(&f("velocity"), velocity)?;
                    // ‖v‖ of huge finite components overflows to inf: compare it scaled.
                    let big = velocity.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    let speed = if big > 0.0 {
                        big * norm(velocity.map(|x| x / big))
                    } else {
                        0.0
                    };
                    Check::speed(&f("velocity"), speed)?;
                }
                ObstacleMotion::Circle {
                    center,
                    circle_radius,
                    angular_speed,
                    phase,
                } => {
                    Check::finite3(&f("center"), center)?;
                    Check::nonnegative(&f("circle_radius"), *circle_radius)?;
                    Check::finite(&f("angular_speed"), *angular_speed)?;
                    Check::finite(&f("phase"), *phase)?;
                    Check::speed(&f("angular_speed"), (circle_radius * angular_speed).abs())?;
                }
                ObstacleMotion::Waypoints {
                    points,
                    speed,
                    cyclic,
                } => {
                    if points.len() > MAX_OBSTACLE_POINTS {
                        return Err(invalid(
                            f("points"),
                            format!("at most {MAX_OBSTACLE_POINTS} points, got {}", points.len()),
                        ));
                    }
                    if points.len() < 2 {
                        return Err(invalid(
                            f("points"),
                            format!(
                                "waypoint motion needs at least 2 points, got {}",
                                points.len()
                            ),
                        ));
                    }
                    for (i, p) in points.iter().enumerate() {
                        Check::finite3(&f(&format!("points[{i}]")), p)?;
                    }
                    let n = points.len();
                    let legs = if *cyclic { n } else { n - 1 };
                    for i in 0..legs {
                        let j = (i + 1) % n;
                        if dist(points[i], points[j]) < MIN_LEG_LENGTH {
                            return Err(invalid(
                                f(&format!("points[{j}]")),
                                format!(
                                    "coincides with points[{i}] (consecutive points must differ)"
                                ),
                            ));
                        }
                    }
                    Check::positive(&f("speed"), *speed)?;
                    Check::speed(&f("speed"), *speed)?;
                }
            }
        }
        Ok(())
    }

    fn validate_settings(&self) -> Result<(), ScenarioError> {
        let t = &self.transcription;
        if t.nodes < 2 || t.nodes > MAX_NODES {
            return Err(invalid(
                "transcription.nodes",
                format!("must be in 2..={MAX_NODES}, got {}", t.nodes),
            ));
        }
        Check::positive("transcription.delta", t.delta)?;
        Check::nonnegative("transcription.regularization", t.regularization)?;
        Check::positive("transcription.epsilon", t.epsilon)?;

        let s = &self.solver;
        Check::positive("solver.tolerance", s.tolerance)?;
        if s.max_iterations == 0 {
            return Err(invalid("solver.max_iterations", "must be ≥ 1"));
        }
        Check::positive("solver.max_time_s", s.max_time_s)?;
        if s.max_time_s > MAX_SOLVE_TIME_S {
            return Err(invalid(
                "solver.max_time_s",
                format!("at most {MAX_SOLVE_TIME_S:e} s, got {:e}", s.max_time_s),
            ));
        }
        if s.max_refinements > 10 {
            return Err(invalid(
                "solver.max_refinements",
                format!("must be in 0..=10, got {}", s.max_refinements),
            ));
        }
        if s.warm_max_iterations == 0 {
            return Err(invalid("solver.warm_max_iterations", "must be ≥ 1"));
        }

        let e = &self.experiment;
        Check::positive("experiment.duration_s", e.duration_s)?;
        Check::positive("experiment.control_rate_hz", e.control_rate_hz)?;
        if e.control_rate_hz > MAX_CONTROL_RATE_HZ {
            return Err(invalid(
                "experiment.control_rate_hz",
                format!(
                    "at most {MAX_CONTROL_RATE_HZ} Hz, got {}",
                    e.control_rate_hz
                ),
            ));
        }
        let steps = (e.duration_s * e.control_rate_hz).round();
        if steps < 1.0 {
            return Err(invalid(
                "experiment.duration_s",
                format!(
                    "{} s at {} Hz gives no control step (the run needs at least one: \
                     duration_s ≥ 0.5 / control_rate_hz = {} s)",
                    e.duration_s,
                    e.control_rate_hz,
                    0.5 / e.control_rate_hz
                ),
            ));
        }
        if steps > MAX_CONTROL_STEPS {
            return Err(invalid(
                "experiment.duration_s",
                format!(
                    "{} s at {} Hz is {steps:e} control steps, above the supported \
                     {MAX_CONTROL_STEPS:e}",
                    e.duration_s, e.control_rate_hz
                ),
            ));
        }
        Check::positive("experiment.goal_tolerance_m", e.goal_tolerance_m)?;
        Check::nonnegative("experiment.latency_s", e.latency_s)?;
        Check::positive("experiment.estimator_window_s", e.estimator_window_s)?;
        Check::history(
            "experiment.estimator_window_s",
            e.estimator_window_s,
            e.control_rate_hz,
        )?;
        Check::positive("experiment.apf_alpha", e.apf_alpha)?;
        Check::nonnegative("experiment.apf_eta", e.apf_eta)?;
        Check::nonnegative("experiment.position_noise_m", e.position_noise_m)?;
        if e.position_noise_m > MAX_POSITION_NOISE_M {
            return Err(invalid(
                "experiment.position_noise_m",
                format!(
                    "at most {MAX_POSITION_NOISE_M} m, got {:e}",
                    e.position_noise_m
                ),
            ));
        }
        Check::nonnegative("experiment.command_delay_s", e.command_delay_s)?;
        Check::nonnegative("experiment.planning_margin_m", e.planning_margin_m)?;
        if e.planning_margin_m > 1.0 {
            return Err(invalid(
                "experiment.planning_margin_m",
                format!("at most 1 m, got {}", e.planning_margin_m),
            ));
        }
        Check::history(
            "experiment.command_delay_s",
            e.command_delay_s,
            e.control_rate_hz,
        )
    }

    fn validate_route(&self) -> Result<(), ScenarioError> {
        let b = &self.bounds;
        // The first velocity is bounded to [v0 − s, v0 + s] ∩ [v_L, v_U]: it must not be empty.
        if let Some(s) = &b.initial_speed {
            for a in 0..3 {
                let (v0, s) = (self.uav.start_velocity[a], s[a]);
                if v0 - s > b.velocity_upper[a] || v0 + s < b.velocity_lower[a] {
                    return Err(invalid(
                        format!("uav.start_velocity[{a}]"),
                        format!(
                            "{v0} m/s: with bounds.initial_speed[{a}] = {s} the first velocity \
                             must lie in [{}, {}], which misses the velocity box [{}, {}]",
                            v0 - s,
                            v0 + s,
                            b.velocity_lower[a],
                            b.velocity_upper[a]
                        ),
                    ));
                }
            }
        }
        let mut named: Vec<(String, [f64; 3])> = vec![("uav.start".into(), self.uav.start)];
        for (i, w) in self.uav.waypoints.iter().enumerate() {
            named.push((format!("uav.waypoints[{i}]"), *w));
        }
        named.push(("uav.goal".into(), self.uav.goal));

        let outside = distance_to_box(&self.uav.start, &b.position_lower, &b.position_upper);
        if outside > MAX_START_OUTSIDE_BOX {
            return Err(invalid(
                "uav.start",
                format!(
                    "lies {outside:.3} m outside the position box (bounds.position_lower/upper; at most {MAX_START_OUTSIDE_BOX} m allowed)"
                ),
            ));
        }
        for (name, p) in &named[1..] {
            Check::inside(
                name,
                p,
                &b.position_lower,
                &b.position_upper,
                "position box (bounds.position_lower/upper)",
            )?;
            Check::inside(
                name,
                p,
                &b.control_lower,
                &b.control_upper,
                "control box (bounds.control_lower/upper)",
            )?;
        }
        for w in named.windows(2) {
            let (prev, a) = &w[0];
            let (this, p) = &w[1];
            let length = dist(*a, *p);
            if length < MIN_LEG_LENGTH {
                return Err(invalid(
                    this.clone(),
                    format!(
                        "coincides with the previous route point {prev} (a leg needs a length)"
                    ),
                ));
            }
            if !length.is_finite() {
                return Err(invalid(
                    this.clone(),
                    format!(
                        "{p:?} is too far from the previous route point {prev} {a:?}: the \
                         leg's length is not a finite number"
                    ),
                ));
            }
            let d = sub(*p, *a);
            for (ax, &da) in d.iter().enumerate() {
                if da > MIN_LEG_LENGTH && b.velocity_upper[ax] <= 0.0 {
                    return Err(invalid(
                        format!("bounds.velocity_upper[{ax}]"),
                        format!("is 0, but the leg {prev} → {this} must move in +axis {ax}"),
                    ));
                }
                if da < -MIN_LEG_LENGTH && b.velocity_lower[ax] >= 0.0 {
                    return Err(invalid(
                        format!("bounds.velocity_lower[{ax}]"),
                        format!("is 0, but the leg {prev} → {this} must move in −axis {ax}"),
                    ));
                }
            }
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let c = o.position(0.0);
            for (name, p) in &named {
                let d = dist(c, *p);
                if d < o.radius {
                    return Err(invalid(
                        format!("obstacles[{k}]"),
                        format!(
                            "its safety sphere at t = 0 (centre {c:?}, R = {}) contains {name} {p:?} (distance {d:.3} m)",
                            o.radius
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Whether `doc` has a value at the field `path` (`obstacles[2].speed`): every key exists and every
/// index is within its array. A malformed path has none.
pub fn path_exists(doc: &toml::Value, path: &str) -> bool {
    let Ok(segs) = parse_path(path) else {
        return false;
    };
    let mut at = doc;
    for seg in segs {
        let next = match (seg, at) {
            (Seg::Key(k), toml::Value::Table(t)) => t.get(k),
            (Seg::Index(i), toml::Value::Array(a)) => a.get(i),
            _ => None,
        };
        match next {
            Some(v) => at = v,
            None => return false,
        }
    }
    true
}

/// One step of a field path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

fn parse_path(path: &str) -> Result<Vec<Seg<'_>>, ScenarioError> {
    let bad = |why: &str| invalid(path, format!("malformed field path: {why}"));
    let mut segs = Vec::new();
    if path.is_empty() {
        return Err(bad("empty"));
    }
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(bad(&format!("`{part}` is not a key")));
        }
        segs.push(Seg::Key(key));
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| bad("missing `]`"))?;
            if !rest.starts_with('[') {
                return Err(bad(&format!("unexpected `{rest}`")));
            }
            let idx: usize = rest[1..close]
                .parse()
                .map_err(|_| bad(&format!("`{}` is not an index", &rest[1..close])))?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
        }
    }
    Ok(segs)
}

/// A document holding every key the schema knows, used to reject unknown paths in [`set_path`]:
/// the lab scenario with every optional key present, and one obstacle holding the keys of all
/// four motions.
fn schema_template() -> toml::Value {
    let mut s = Scenario::lab();
    s.uav.waypoints = vec![[0.0; 3]];
    s.bounds.initial_speed = Some([0.0; 3]);
    let motions = [
        ObstacleMotion::Static { position: [0.0; 3] },
        ObstacleMotion::Line {
            position: [0.0; 3],
            velocity: [0.0; 3],
        },
        ObstacleMotion::Circle {
            center: [0.0; 3],
            circle_radius: 0.0,
            angular_speed: 0.0,
            phase: 0.0,
        },
        ObstacleMotion::Waypoints {
            points: vec![[0.0; 3]],
            speed: 0.0,
            cyclic: false,
        },
    ];
    let mut union = toml::Table::new();
    for motion in motions {
        let spec = ObstacleSpec {
            radius: 0.0,
            motion,
        };
        if let Ok(toml::Value::Table(t)) = toml::Value::try_from(&spec) {
            union.extend(t);
        }
    }
    s.obstacles.clear();
    let mut doc =
        toml::Value::try_from(&s).unwrap_or_else(|_| toml::Value::Table(toml::Table::new()));
    if let Some(t) = doc.as_table_mut() {
        t.insert(
            "obstacles".into(),
            toml::Value::Array(vec![toml::Value::Table(union)]),
        );
    }
    doc
}

/// Sets the field at `path` in a scenario document, for batch sweeps. Paths are keys separated by
/// `.` with array indices in brackets: `obstacles[0].angular_speed`, `experiment.latency_s`,
/// `uav.start[2]`, `uav.waypoints` (a whole array), `transcription.constraint`. Missing tables and
/// optional keys are created; an index equal to an array's length appends.
///
/// The value's type is not checked here: [`Scenario::from_toml_value`] checks it (and every other
/// rule) afterwards.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming `path` if it is malformed, names a key the schema does not
/// have (checked per position; obstacles accept the keys of every motion, the motion itself is
/// checked when deserializing), indexes past an array's end, or goes through a value that is not a
/// table/array.
pub fn set_path(
    doc: &mut toml::Value,
    path: &str,
    value: toml::Value,
) -> Result<(), ScenarioError> {
    let segs = parse_path(path)?;
    let template = schema_template();
    let mut tmpl: Option<&toml::Value> = Some(&template);
    let mut cur = doc;
    let mut walked = String::new();
    let last = segs.len() - 1;
    for (n, seg) in segs.iter().enumerate() {
        match *seg {
            Seg::Key(key) => {
                let t_child = tmpl.and_then(|t| t.as_table()).and_then(|t| t.get(key));
                if t_child.is_none() {
                    let place = if walked.is_empty() {
                        "the scenario".to_string()
                    } else {
                        format!("`{walked}`")
                    };
                    return Err(invalid(path, format!("unknown field `{key}` in {place}")));
                }
                tmpl = t_child;
                let table = cur
                    .as_table_mut()
                    .ok_or_else(|| invalid(path, format!("`{walked}` is not a table")))?;
                if n == last {
                    table.insert(key.to_string(), value);
                    return Ok(());
                }
                if !table.contains_key(key) {
                    match t_child {
                        Some(toml::Value::Table(_)) => {
                            table.insert(key.to_string(), toml::Value::Table(toml::Table::new()));
                        }
                        _ => {
                            return Err(invalid(
                                path,
                                format!(
                                "cannot set an element of `{walked}{}{key}`, which is not present",
                                if walked.is_empty() { "" } else { "." }
                            ),
                            ))
                        }
                    }
                }
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(key);
                cur = table
                    .get_mut(key)
                    .ok_or_else(|| invalid(path, format!("`{walked}` is missing")))?;
            }
            Seg::Index(i) => {
                tmpl = match tmpl {
                    Some(toml::Value::Array(a)) => a.first(),
                    _ => None,
                };
                if tmpl.is_none() {
                    return Err(invalid(path, format!("`{walked}` is not an array")));
                }
                let arr = cur
                    .as_array_mut()
                    .ok_or_else(|| invalid(path, format!("`{walked}` is not an array")))?;
                let len = arr.len();
                if n == last {
                    if i < len {
                        arr[i] = value;
                    } else if i == len {
                        arr.push(value);
                    } else {
                        return Err(invalid(
                            path,
                            format!("index {i} past the end of `{walked}` (length {len})"),
                        ));
                    }
                    return Ok(());
                }
                walked.push_str(&format!("[{i}]"));
                cur = arr.get_mut(i).ok_or_else(|| {
                    invalid(path, format!("index {i} past the end (length {len})"))
                })?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join("scenarios")
            .join(name)
    }

    fn invalid_field(r: Result<Scenario, ScenarioError>) -> String {
        match r {
            Err(ScenarioError::Invalid { field, .. }) => field,
            other => panic!("expected an Invalid error, got {other:?}"),
        }
    }

    fn with(path: &str, value: toml::Value) -> Result<Scenario, ScenarioError> {
        let mut doc = Scenario::lab().to_toml_value().unwrap();
        set_path(&mut doc, path, value)?;
        Scenario::from_toml_value(doc)
    }

    fn f(v: f64) -> toml::Value {
        toml::Value::Float(v)
    }

    #[test]
    fn lab_file_equals_builtin() {
        let s = Scenario::from_file(file("lab.toml")).unwrap();
        assert_eq!(s, Scenario::lab());
        Scenario::lab().validate().unwrap();
    }

    #[test]
    fn all_scenario_files_load_and_validate() {
        for name in [
            "lab.toml",
            "two-obstacles.toml",
            "waypoints.toml",
            "moving-obstacle.toml",
            "static.toml",
        ] {
            let s = Scenario::from_file(file(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!s.obstacles.is_empty(), "{name}");
            // round trip through text
            let back = Scenario::from_toml_str(&s.to_toml_string().unwrap()).unwrap();
            assert_eq!(back, s, "{name}");
        }
        let two = Scenario::from_file(file("two-obstacles.toml")).unwrap();
        assert_eq!(two.obstacles.len(), 2);
        assert_eq!(
            two.obstacles[1].motion,
            ObstacleMotion::Static {
                position: [0.9, -0.6, 0.75]
            }
        );
        let wp = Scenario::from_file(file("waypoints.toml")).unwrap();
        assert!(!wp.uav.waypoints.is_empty());
        let st = Scenario::from_file(file("static.toml")).unwrap();
        assert_eq!(st.obstacle_position(0, 12.0), [0.0, 0.0, 0.75]);
    }

    #[test]
    fn moving_obstacle_crosses_the_straight_path() {
        let s = Scenario::from_file(file("moving-obstacle.toml")).unwrap();
        assert!(matches!(s.obstacles[0].motion, ObstacleMotion::Line { .. }));
        // Fly the straight line at the speed bound (the minimum-time plan with a frozen
        // obstacle, which is far from the line at t = 0) and measure the true clearance.
        let (a, b) = (s.uav.start, s.uav.goal);
        let v = s.bounds.speed_limit();
        let t_total = (0..3)
            .map(|k| (b[k] - a[k]).abs() / v[k])
            .fold(0.0, f64::max);
        let frozen = s.obstacle_position(0, 0.0);
        let mut min_moving = f64::INFINITY;
        let mut min_frozen = f64::INFINITY;
        for i in 0..=1000 {
            let t = t_total * i as f64 / 1000.0;
            let p = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t / t_total);
            min_moving = min_moving.min(dist(p, s.obstacle_position(0, t)));
            min_frozen = min_frozen.min(dist(p, frozen));
        }
        let r = s.obstacles[0].radius;
        assert!(
            min_frozen > 2.0 * r,
            "frozen obstacle must look harmless: {min_frozen}"
        );
        assert!(
            min_moving < 0.6 * r,
            "the true obstacle must hit the frozen plan: {min_moving}"
        );
    }

    #[test]
    fn defaults_apply_and_control_box_defaults_to_position_box() {
        let text = r#"
            name = "minimal"
            [uav]
            start = [0.0, 0.0, 1.0]
            goal = [1.0, 0.0, 1.0]
            [bounds]
            position_lower = [-1.0, -1.0, 0.0]
            position_upper = [2.0, 1.0, 2.0]
            velocity_lower = [-1, -1, -1]
            velocity_upper = [1, 1, 1]
        "#;
        let s = Scenario::from_toml_str(text).unwrap();
        assert_eq!(s.bounds.control_lower, [-1.0, -1.0, 0.0]);
        assert_eq!(s.bounds.control_upper, [2.0, 1.0, 2.0]);
        assert_eq!(s.bounds.initial_speed, None);
        assert_eq!(s.uav.gains, [1.0; 3]);
        assert_eq!(s.uav.start_velocity, [0.0; 3]);
        assert!(s.obstacles.is_empty());
        assert_eq!(s.transcription, TranscriptionSettings::default());
        assert_eq!(s.solver, SolverSettings::default());
        assert_eq!(s.experiment, Experiment::default());
        assert_eq!(s.transcription.nodes, 16);
        assert_eq!(s.transcription.constraint, ConstraintVariant::Segment);
        assert_eq!(s.experiment.apf_alpha, 1.875);
        assert_eq!(s.experiment.predictor, PredictorKind::TurnRate);
        // written out, the defaults become explicit and read back equal
        assert_eq!(
            Scenario::from_toml_str(&s.to_toml_string().unwrap()).unwrap(),
            s
        );
    }

    #[test]
    fn unknown_keys_are_errors() {
        let text = Scenario::lab().to_toml_string().unwrap();
        for (from, to) in [
            ("duration_s", "duraton_s"),
            ("circle_radius", "circle_radus"),
            ("velocity_upper", "velocity_uper"),
            ("gains", "gain"),
            ("[solver]", "[solvr]"),
        ] {
            let bad = text.replacen(from, to, 1);
            match Scenario::from_toml_str(&bad) {
                Err(ScenarioError::Parse(e)) => {
                    let msg = e.to_string();
                    assert!(
                        msg.contains(to.trim_matches(['[', ']'])) || msg.contains("unknown"),
                        "{msg}"
                    );
                }
                other => panic!("{to}: expected a parse error, got {other:?}"),
            }
        }
        // a key of another motion
        let bad = text.replacen("phase = 0.0", "phase = 0.0\nvelocity = [0.0, 0.0, 0.0]", 1);
        assert!(
            matches!(Scenario::from_toml_str(&bad), Err(ScenarioError::Parse(_))),
            "{bad}"
        );
        // unknown enum spelling
        let bad = text.replacen("\"segment\"", "\"segmnt\"", 1);
        assert!(matches!(
            Scenario::from_toml_str(&bad),
            Err(ScenarioError::Parse(_))
        ));
    }

    #[test]
    fn parse_errors_carry_line_and_column() {
        let err = Scenario::from_toml_str("name = \"x\"\n[uav]\nstart = [1, 2\n").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("line 3") || msg.contains("3:"), "{msg}");
        let err = Scenario::from_file("/nonexistent/scenario.toml").unwrap_err();
        assert!(matches!(err, ScenarioError::Io { .. }));
        assert!(err.to_string().contains("/nonexistent/scenario.toml"));
    }

    #[test]
    fn validation_names_the_field() {
        let cases: Vec<(&str, toml::Value, &str)> = vec![
            ("obstacles[0].radius", f(0.0), "obstacles[0].radius"),
            ("obstacles[0].radius", f(-1.0), "obstacles[0].radius"),
            ("obstacles[0].radius", f(f64::NAN), "obstacles[0].radius"),
            (
                "obstacles[0].circle_radius",
                f(-0.1),
                "obstacles[0].circle_radius",
            ),
            (
                "obstacles[0].angular_speed",
                f(f64::INFINITY),
                "obstacles[0].angular_speed",
            ),
            (
                "bounds.position_lower[2]",
                f(1.5),
                "bounds.position_lower[2]",
            ),
            (
                "bounds.position_lower[2]",
                f(f64::NAN),
                "bounds.position_lower[2]",
            ),
            (
                "bounds.control_upper[0]",
                f(-3.0),
                "bounds.control_lower[0]",
            ),
            (
                "bounds.velocity_lower[1]",
                f(0.1),
                "bounds.velocity_lower[1]",
            ),
            (
                "bounds.velocity_upper[1]",
                f(-0.1),
                "bounds.velocity_upper[1]",
            ),
            (
                "bounds.initial_speed[0]",
                f(-0.1),
                "bounds.initial_speed[0]",
            ),
            ("uav.gains[1]", f(0.0), "uav.gains[1]"),
            ("uav.goal[2]", f(1.2), "uav.goal[2]"),
            ("uav.goal[0]", f(f64::NEG_INFINITY), "uav.goal[0]"),
            ("bounds.control_upper[2]", f(0.7), "uav.goal[2]"),
            (
                "uav.start",
                toml::Value::Array(vec![f(-3.5), f(-1.5), f(0.75)]),
                "uav.start",
            ),
            (
                "uav.goal",
                toml::Value::Array(vec![f(-1.5), f(-1.5), f(0.75)]),
                "uav.goal",
            ),
            (
                "uav.goal",
                toml::Value::Array(vec![f(0.6), f(0.1), f(0.75)]),
                "obstacles[0]",
            ),
            (
                "transcription.nodes",
                toml::Value::Integer(1),
                "transcription.nodes",
            ),
            (
                "transcription.nodes",
                toml::Value::Integer(201),
                "transcription.nodes",
            ),
            ("transcription.delta", f(0.0), "transcription.delta"),
            ("transcription.epsilon", f(-1e-6), "transcription.epsilon"),
            (
                "transcription.regularization",
                f(-1.0),
                "transcription.regularization",
            ),
            ("solver.tolerance", f(0.0), "solver.tolerance"),
            (
                "solver.max_iterations",
                toml::Value::Integer(0),
                "solver.max_iterations",
            ),
            ("solver.max_time_s", f(0.0), "solver.max_time_s"),
            ("experiment.duration_s", f(-1.0), "experiment.duration_s"),
            (
                "experiment.control_rate_hz",
                f(0.0),
                "experiment.control_rate_hz",
            ),
            (
                "experiment.goal_tolerance_m",
                f(0.0),
                "experiment.goal_tolerance_m",
            ),
            ("experiment.latency_s", f(-0.1), "experiment.latency_s"),
            (
                "experiment.position_noise_m",
                f(-0.1),
                "experiment.position_noise_m",
            ),
            (
                "experiment.command_delay_s",
                f(-0.1),
                "experiment.command_delay_s",
            ),
            (
                "experiment.estimator_window_s",
                f(0.0),
                "experiment.estimator_window_s",
            ),
        ];
        for (path, value, field) in cases {
            let got = invalid_field(with(path, value.clone()));
            assert_eq!(got, field, "setting {path} = {value}");
        }
    }

    #[test]
    fn route_rules() {
        // the start may be slightly outside the position box (not more than 1 m)
        let mut s = Scenario::lab();
        s.uav.start = [-1.5, -1.5, 0.3];
        s.validate().unwrap();
        s.uav.start = [-2.9, -1.5, 0.75];
        s.validate().unwrap();
        s.uav.start = [-2.9, -2.9, 0.75];
        assert_eq!(invalid_field(s.validate().map(|_| s.clone())), "uav.start");
        // waypoints: inside the boxes, different from their neighbours, outside obstacles
        let mut s = Scenario::lab();
        s.uav.waypoints = vec![[1.5, -1.5, 0.75]];
        s.validate().unwrap();
        s.uav.waypoints = vec![[1.5, -1.5, 1.5]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[0][2]"
        );
        s.uav.waypoints = vec![[-1.5, -1.5, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[0]"
        );
        s.uav.waypoints = vec![[1.0, -1.0, 0.75], [1.0, -1.0, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[1]"
        );
        s.uav.waypoints = vec![[1.5, 1.5, 0.75]];
        assert_eq!(invalid_field(s.validate().map(|_| s.clone())), "uav.goal");
        s.uav.waypoints = vec![[0.5, 0.2, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0]"
        );
        // a zero velocity bound where a leg must move
        let mut s = Scenario::lab();
        s.bounds.velocity_upper[0] = 0.0;
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "bounds.velocity_upper[0]"
        );
        s.bounds.velocity_upper[0] = 0.5;
        s.bounds.velocity_lower[2] = 0.0;
        s.bounds.velocity_upper[2] = 0.0;
        s.validate().unwrap(); // no leg moves in z
                               // waypoint motion rules
        let mut s = Scenario::lab();
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75]],
            speed: 0.3,
            cyclic: true,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].points"
        );
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75], [0.5, 0.0, 0.75]],
            speed: 0.0,
            cyclic: true,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].speed"
        );
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75], [0.5, 0.0, 0.75], [0.5, 0.0, 0.75]],
            speed: 0.3,
            cyclic: false,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].points[2]"
        );
    }

    #[test]
    fn true_motion_of_all_four_kinds() {
        let mut s = Scenario::lab();
        // the lab circle: (0.5 cos t, 0.5 sin t, 0.75)
        for t in [0.0, 0.7, 3.0, 100.0] {
            let p = s.obstacle_position(0, t);
            let v = s.obstacle_velocity(0, t);
            assert!((p[0] - 0.5 * t.cos()).abs() < 1e-12 && (p[1] - 0.5 * t.sin()).abs() < 1e-12);
            assert_eq!(p[2], 0.75);
            assert!((v[0] + 0.5 * t.sin()).abs() < 1e-12 && (v[1] - 0.5 * t.cos()).abs() < 1e-12);
            assert_eq!(v[2], 0.0);
        }
        s.obstacles = vec![
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Static {
                    position: [1.0, 1.0, 0.75],
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Line {
                    position: [1.5, -1.2, 0.75],
                    velocity: [-0.35, 0.35, 0.0],
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Waypoints {
                    points: vec![[0.0, 0.0, 0.75], [1.0, 0.0, 0.75], [1.0, 2.0, 0.75]],
                    speed: 0.5,
                    cyclic: true,
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Waypoints {
                    points: vec![[0.0, 0.0, 0.75], [1.0, 0.0, 0.75], [1.0, 2.0, 0.75]],
                    speed: 0.5,
                    cyclic: false,
                },
            },
        ];
        assert_eq!(s.obstacle_position(0, 5.0), [1.0, 1.0, 0.75]);
        assert_eq!(s.obstacle_velocity(0, 5.0), [0.0; 3]);
        let p = s.obstacle_position(1, 2.0);
        assert!((p[0] - 0.8).abs() < 1e-15 && (p[1] + 0.5).abs() < 1e-15);
        assert_eq!(s.obstacle_velocity(1, 2.0), [-0.35, 0.35, 0.0]);
        // cyclic triangle: legs 1, 2, √5 long → period (3 + √5)/0.5
        let close = |a: [f64; 3], b: [f64; 3]| dist(a, b) < 1e-12;
        assert!(close(s.obstacle_position(2, 1.0), [0.5, 0.0, 0.75]));
        assert!(close(s.obstacle_velocity(2, 1.0), [0.5, 0.0, 0.0]));
        assert!(close(s.obstacle_position(2, 4.0), [1.0, 1.0, 0.75]));
        assert!(close(s.obstacle_velocity(2, 4.0), [0.0, 0.5, 0.0]));
        let period = (3.0 + 5f64.sqrt()) / 0.5;
        assert!(close(
            s.obstacle_position(2, period + 4.0),
            [1.0, 1.0, 0.75]
        ));
        assert!(close(
            s.obstacle_position(2, -period + 1.0),
            [0.5, 0.0, 0.75]
        ));
        let back = s.obstacle_position(2, 6.0 + 5f64.sqrt()); // half-way along the closing leg
        assert!(close(back, [0.5, 1.0, 0.75]), "{back:?}");
        let v = s.obstacle_velocity(2, 6.0 + 5f64.sqrt());
        assert!(close(v, [-0.5 / 5f64.sqrt(), -1.0 / 5f64.sqrt(), 0.0]));
        // non-cyclic: stops at the last point, waits at the first before t = 0
        assert!(close(s.obstacle_position(3, 100.0), [1.0, 2.0, 0.75]));
        assert_eq!(s.obstacle_velocity(3, 100.0), [0.0; 3]);
        assert!(close(s.obstacle_position(3, -1.0), [0.0, 0.0, 0.75]));
        assert!(close(s.obstacle_position(3, 4.0), [1.0, 1.0, 0.75]));
    }

    #[test]
    fn predictions_from_the_true_state() {
        let s = Scenario::lab();
        let t0 = 2.5;
        let st = s.prediction_at(0, t0, PredictorKind::Static);
        assert_eq!(st.prediction, Prediction::Static);
        assert_eq!(st.position, s.obstacle_position(0, t0));
        assert_eq!((st.t_ref, st.radius), (t0, 0.5));
        let cv = s.prediction_at(0, t0, PredictorKind::ConstantVelocity);
        assert_eq!(
            cv.prediction,
            Prediction::ConstantVelocity {
                velocity: s.obstacle_velocity(0, t0)
            }
        );
        let tr = s.prediction_at(0, t0, PredictorKind::TurnRate);
        assert_eq!(
            tr.prediction,
            Prediction::ConstantTurnRate {
                velocity: s.obstacle_velocity(0, t0),
                turn_rate: 1.0
            }
        );
        // the turn-rate model of the circle is exact
        for k in 0..=100 {
            let t = t0 + 0.1 * k as f64;
            assert!(dist(tr.position_at_f64(t), s.obstacle_position(0, t)) < 1e-12);
        }
        // a line: constant velocity and turn rate (ω = 0) are exact too
        let m = Scenario::from_file(file("moving-obstacle.toml")).unwrap();
        let tr = m.prediction_at(0, 1.0, PredictorKind::TurnRate);
        assert!(
            matches!(tr.prediction, Prediction::ConstantTurnRate { turn_rate, .. } if turn_rate == 0.0)
        );
        assert!(dist(tr.position_at_f64(7.0), m.obstacle_position(0, 7.0)) < 1e-12);
    }

    #[test]
    fn paper_switch_resolves_without_mutating() {
        let mut s = Scenario::lab();
        assert_eq!(s.effective_constraint(), ConstraintVariant::Segment);
        assert_eq!(s.effective_cost(), CostKind::Regularized);
        assert_eq!(s.effective_regularization(), 1e-3);
        assert_eq!(s.effective_u_opt(), UOptMode::Elapsed);
        assert_eq!(s.effective_predictor(), PredictorKind::TurnRate);
        s.experiment.apf = false;
        assert_eq!(s.effective_apf(), None);
        s.transcription.paper = true;
        let before = s.clone();
        assert_eq!(s.effective_constraint(), ConstraintVariant::Paper);
        assert_eq!(s.effective_cost(), CostKind::Time);
        assert_eq!(s.effective_regularization(), 0.0);
        assert_eq!(s.effective_u_opt(), UOptMode::Initial);
        assert_eq!(s.effective_predictor(), PredictorKind::Static);
        assert_eq!(s.effective_apf(), Some(ApfSettings::default()));
        assert_eq!(s, before);
        assert_eq!(s.transcription.constraint, ConstraintVariant::Segment);
    }

    #[test]
    fn set_path_overrides_and_rejects_unknown_paths() {
        let mut doc = Scenario::lab().to_toml_value().unwrap();
        set_path(&mut doc, "obstacles[0].angular_speed", f(-0.5)).unwrap();
        set_path(&mut doc, "experiment.latency_s", f(0.2)).unwrap();
        set_path(&mut doc, "uav.start[2]", f(0.6)).unwrap();
        set_path(
            &mut doc,
            "transcription.constraint",
            toml::Value::String("paper-squared".into()),
        )
        .unwrap();
        set_path(
            &mut doc,
            "uav.waypoints[0]",
            toml::Value::Array(vec![f(1.5), f(-1.5), f(0.75)]),
        )
        .unwrap();
        set_path(&mut doc, "experiment.seed", toml::Value::Integer(7)).unwrap();
        let s = Scenario::from_toml_value(doc.clone()).unwrap();
        assert_eq!(s.obstacles[0].turn_rate(), -0.5);
        assert_eq!(s.experiment.latency_s, 0.2);
        assert_eq!(s.uav.start, [-1.5, -1.5, 0.6]);
        assert_eq!(s.transcription.constraint, ConstraintVariant::PaperSquared);
        assert_eq!(s.uav.waypoints, vec![[1.5, -1.5, 0.75]]);
        assert_eq!(s.experiment.seed, 7);

        for (path, what) in [
            ("experiment.latency", "ok"),
            ("experiment.latncy_s", "latncy_s"),
            ("obstacles[0].angular_sped", "angular_sped"),
            ("uav.start.x", "unknown field `x` in `uav.start`"),
            ("uav.start[3]", "ok"),
            ("uav.start[4]", "past the end"),
            ("obstacles[3].radius", "past the end"),
            ("solvr.tolerance", "solvr"),
            ("experiment", "ok"),
            ("", "malformed"),
            ("uav..start", "malformed"),
            ("uav.start[x]", "malformed"),
            ("uav.start[1", "malformed"),
            ("name[0]", "not an array"),
        ] {
            let mut d = doc.clone();
            let r = set_path(&mut d, path, f(1.0));
            if what == "ok" {
                // structurally fine; the value's type is then checked on deserialization
                assert!(r.is_ok(), "{path}: {r:?}");
                assert!(Scenario::from_toml_value(d).is_err(), "{path}");
                continue;
            }
            match r {
                Err(ScenarioError::Invalid { field, reason }) => {
                    assert_eq!(field, path);
                    assert!(reason.contains(what), "{path}: {reason}");
                }
                other => panic!("{path}: expected Invalid, got {other:?}"),
            }
        }
        // a key of another motion passes the path check but not the schema
        let mut d = doc.clone();
        set_path(&mut d, "obstacles[0].speed", f(1.0)).unwrap();
        assert!(matches!(
            Scenario::from_toml_value(d),
            Err(ScenarioError::Parse(_))
        ));
        // missing optional tables and keys are created
        let mut d: toml::Value = toml::from_str(
            "name = \"m\"\n[uav]\nstart = [0.0, 0.0, 1.0]\ngoal = [1.0, 0.0, 1.0]\n[bounds]\n\
             position_lower = [-1.0, -1.0, 0.0]\nposition_upper = [2.0, 1.0, 2.0]\n\
             velocity_lower = [-1.0, -1.0, -1.0]\nvelocity_upper = [1.0, 1.0, 1.0]\n",
        )
        .unwrap();
        set_path(&mut d, "experiment.duration_s", f(20.0)).unwrap();
        set_path(
            &mut d,
            "bounds.initial_speed",
            toml::Value::Array(vec![f(0.1); 3]),
        )
        .unwrap();
        let err = set_path(&mut d, "uav.waypoints[1]", f(1.0)).unwrap_err();
        assert!(matches!(err, ScenarioError::Invalid { .. }));
        let s = Scenario::from_toml_value(d).unwrap();
        assert_eq!(s.experiment.duration_s, 20.0);
        assert_eq!(s.bounds.initial_speed, Some([0.1; 3]));
    }

    #[test]
    fn enum_names_match_serde() {
        for v in [
            ConstraintVariant::Paper,
            ConstraintVariant::PaperSquared,
            ConstraintVariant::Segment,
        ] {
            let s = toml::Value::try_from(v).unwrap();
            assert_eq!(s.as_str(), Some(v.as_str()));
        }
        for v in [
            PredictorKind::Static,
            PredictorKind::ConstantVelocity,
            PredictorKind::TurnRate,
        ] {
            assert_eq!(toml::Value::try_from(v).unwrap().as_str(), Some(v.as_str()));
        }
        assert_eq!(HessianKind::Lbfgs.to_string(), "lbfgs");
        assert_eq!(
            toml::Value::try_from(HessianKind::Lbfgs).unwrap().as_str(),
            Some("lbfgs")
        );
        assert_eq!(LatencyModel::Measured.to_string(), "measured");
        assert_eq!(UOptMode::Initial.to_string(), "initial");
        assert_eq!(CostKind::Regularized.to_string(), "regularized");
    }
}
