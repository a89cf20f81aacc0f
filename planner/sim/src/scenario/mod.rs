//! Scenario files (TOML): the UAV task, bounds, obstacles with their true motion, transcription,
//! solver and experiment settings. `scenarios/lab.toml` is the commented reference file; the
//! built-in [`Scenario::lab`] is identical to it (docs/design.md §7).
//!
//! Every table rejects unknown keys (`deny_unknown_fields`), so a typo is an error rather than a
//! silently ignored setting. Missing optional keys take the documented defaults. Loading always
//! validates ([`Scenario::validate`]); errors name the offending field by its path, e.g.
//! `obstacles[0].radius` or `bounds.position_lower[2]`.
//!
//! The module is the schema and its loading; the checks of [`Scenario::validate`] live in
//! `validate.rs`, the true motion of an obstacle ([`ObstacleSpec::position`]) in the
//! [`crate::world`], and the editing of single fields by path that batch sweeps use in the `lab`
//! crate (`lab::batch::path`): [`Scenario::to_toml_value`], an edit, then
//! [`Scenario::from_toml_value`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use planner::apf::{ApfSettings, PAPER_ALPHA, PAPER_ETA};
use planner::cgl::Degree;
use planner::constraints::ConstraintVariant;
use planner::obstacle::{ObstacleModel, PredictorKind};
use planner::planner::{HessianKind, LinearSolverKind, Planner, SolverConfig, MAX_REFINEMENTS};
use planner::safety::SafetySettings;
use planner::transcription::{CostKind, ProblemData};
use planner::PlanError;

mod validate;
use validate::check_vectors;
pub use validate::distance_to_box;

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

impl ScenarioError {
    /// A [`ScenarioError::Invalid`] for the field at `field` (a path such as
    /// `obstacles[0].radius`).
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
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
planner::toml_names!(LatencyModel { Fixed => "fixed", Measured => "measured" });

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
planner::toml_names!(UOptMode { Elapsed => "elapsed", Initial => "initial", Adopted => "adopted" });

/// Pseudospectral transcription settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TranscriptionSettings {
    /// Polynomial degree `N` per phase (`N + 1` nodes), `2..=200`. Default 16.
    pub nodes: usize,
    /// Gate sharpness δ > 0 of the paper's constraint. Default 0.05 (the paper's figure).
    pub delta: f64,
    /// Collision constraint variant. Default `"segment"`.
    pub constraint: ConstraintVariant,
    /// Cost. Default `"regularized"`.
    pub cost: CostKind,
    /// Weight ≥ 0 of the regularization term (used with `cost = "regularized"`). Default 1e-3.
    pub regularization: f64,
    /// Guard ε > 0 under square roots and divisions (m). Default 1e-6.
    pub epsilon: f64,
    /// Select exactly the paper's choices, overriding the related settings without changing them
    /// (see [`Scenario::effective_constraint`] and the other `effective_*` methods). Default
    /// `false`.
    pub paper: bool,
}

impl Default for TranscriptionSettings {
    fn default() -> Self {
        TranscriptionSettings {
            // Default number of nodes: 16 (docs/design.md §7).
            nodes: 16,
            // Default gate sharpness: 0.05 (the paper's figure).
            delta: 0.05,
            // Default constraint variant: [`ConstraintVariant::Segment`] (no Ipopt stalls in the reference
            // loop, docs/design.md §3).
            constraint: ConstraintVariant::Segment,
            // Default cost: [`CostKind::Regularized`] (unique optimum, docs/design.md §1).
            cost: CostKind::Regularized,
            regularization: 1e-3,
            epsilon: 1e-6,
            paper: false,
        }
    }
}

/// Ipopt settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// Hessian of the Lagrangian. Default `"exact"`.
    pub hessian: HessianKind,
    /// Ipopt's `tol` (> 0). Default 1e-8.
    pub tolerance: f64,
    /// Ipopt's `max_iter` of a cold solve (≥ 1). Default 500.
    pub max_iterations: u32,
    /// CPU-time cap of each solve (s, > 0; Ipopt's `max_cpu_time`). In real time (`uavtraj run
    /// --realtime`, the C API's loop) it is also the wall-time budget of a whole optimizer slot,
    /// all its attempts together ([`planner::Budget::total`]). Default 1.0.
    pub max_time_s: f64,
    /// `max_iter` of a warm-started re-solve (≥ 1). Default 100.
    pub warm_max_iterations: u32,
    /// Linear solver: `"auto"`, `"mumps"` or `"builtin"`. Default `"auto"`: the built-in one
    /// when its library is found when the planner is made, else MUMPS (see
    /// [`SolverSettings::default`]); `summary.json` and the C result record which ran.
    pub linear_solver: LinearSolverKind,
    /// Re-solves with inflated obstacles that make a converged plan's clearance certificate hold
    /// (0..=10; 0 only reports whether it holds). Default 3 (`planner::MAX_REFINEMENTS`).
    pub max_refinements: u32,
    /// When the warm solve and its cold retry fail, solve the elastic problem (obstacle radii
    /// shrunk by a penalized common σ ≥ 0) and fly its plan: the one with the largest common
    /// clearance; when that plan cuts a sphere within the next 2 s, fly an escape plan instead if
    /// it keeps a larger clearance over them (`planner::SolverConfig::elastic`). Default true.
    pub elastic: bool,
    /// Lift a cold solve's guess off the horizontal plane it shares with every obstacle centre
    /// (docs/design.md §4 step 5, `planner::SolverConfig::lift_guess`); false starts from the
    /// paper's steps 1–4 alone. Default true.
    pub lift_guess: bool,
    /// Degree `c` of the coarse start of cold solves: a cold solve of degree `N ≥ 4c` first
    /// solves the problem at degree `c`, then at `N` from that solution, and starts from the
    /// fresh guess only if either fails (`planner::SolverConfig::coarse_degree`). 0 turns it
    /// off; else in `2..=200`. Default 16.
    pub coarse_degree: u32,
    /// Raw Ipopt options for every solve, by Ipopt's own names (the `[solver.ipopt]` table, e.g.
    /// `mu_strategy = "adaptive"`): a TOML integer is an Ipopt integer, a float a number, a
    /// string a string. Merged last over the planner's own options
    /// (`planner::SolverConfig::extra_options`), so each one wins, `max_iter` over the iteration
    /// caps above included; checked by Ipopt when the scenario is validated. For experiments;
    /// default none.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub ipopt: BTreeMap<String, IpoptValue>,
    /// Raw Ipopt options for warm re-solves only (the `[solver.warm_ipopt]` table), merged over
    /// the planner's warm options (`planner::warm::default_options`) and over
    /// [`SolverSettings::ipopt`]. Default none.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub warm_ipopt: BTreeMap<String, IpoptValue>,
}

/// The value of a raw Ipopt option in a scenario, typed as TOML writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum IpoptValue {
    /// A TOML integer: an Ipopt integer option (`max_iter = 100`); it must fit 32 bits.
    Int(i64),
    /// A TOML float: an Ipopt numeric option (`mu_init = 1e-6`).
    Num(f64),
    /// A TOML string: an Ipopt string option (`mu_strategy = "adaptive"`).
    Str(String),
}

impl IpoptValue {
    /// As Ipopt takes it; `None` for an integer that does not fit Ipopt's 32-bit `int`.
    pub fn to_option_value(&self) -> Option<ipopt::OptionValue> {
        match self {
            IpoptValue::Int(v) => i32::try_from(*v).ok().map(ipopt::OptionValue::Int),
            IpoptValue::Num(v) => Some(ipopt::OptionValue::Num(*v)),
            IpoptValue::Str(v) => Some(ipopt::OptionValue::Str(v.clone())),
        }
    }
}

impl From<ipopt::OptionValue> for IpoptValue {
    fn from(v: ipopt::OptionValue) -> Self {
        match v {
            ipopt::OptionValue::Int(v) => IpoptValue::Int(v.into()),
            ipopt::OptionValue::Num(v) => IpoptValue::Num(v),
            ipopt::OptionValue::Str(v) => IpoptValue::Str(v),
        }
    }
}

/// The options of a `[solver.ipopt]`-like table as Ipopt takes them (values that do not fit are
/// left out; [`Scenario::validate`] refuses them first).
fn ipopt_options(table: &BTreeMap<String, IpoptValue>) -> ipopt::Options {
    let mut o = ipopt::Options::new();
    for (name, value) in table {
        if let Some(v) = value.to_option_value() {
            o.set(name, v);
        }
    }
    o
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            hessian: HessianKind::Exact,
            tolerance: 1e-8,
            max_iterations: 500,
            max_time_s: 1.0,
            warm_max_iterations: 100,
            max_refinements: 3,
            elastic: true,
            lift_guess: true,
            coarse_degree: 16,
            ipopt: BTreeMap::new(),
            warm_ipopt: BTreeMap::new(),
            // Default linear solver: [`LinearSolverKind::Auto`], which a planner resolves to
            // [`LinearSolverKind::Builtin`] when its library is found, else to [`LinearSolverKind::Mumps`].
            //
            // The built-in solver wins at every size of the lab problem measured (`cargo bench -p
            // uavtraj-suite --bench kkt` and `cargo run --release -p planner --example receding -- N
            // segment linear=mumps|builtin`, README "Performance"): cold solves 1.7–2.7× faster at
            // N = 8…32, warm re-solves 1.2–1.8× faster, and at N = 64 its warm
            // re-solves converge within the 1 s CPU cap where MUMPS's do not. It also needs no
            // process-wide lock.
            linear_solver: LinearSolverKind::Auto,
        }
    }
}

/// Closed-loop experiment settings (docs/design.md §6, §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Experiment {
    /// Length of the run in simulated time (s, > 0). Default 150.
    pub duration_s: f64,
    /// Rate of the control (APF) loop (Hz, > 0). Default 60.
    pub control_rate_hz: f64,
    /// Distance to the goal at which it counts as reached (m, > 0), and to a waypoint at which
    /// the closed loop drops it from the route. Default 0.05.
    pub goal_tolerance_m: f64,
    /// How a solve's latency is charged in simulated time. Default `"fixed"`.
    pub latency: LatencyModel,
    /// The fixed latency of a solve (s, ≥ 0; with `latency = "fixed"`). Default 0.1.
    pub latency_s: f64,
    /// Obstacle motion model of the planner. Default `"turn-rate"`.
    pub predictor: PredictorKind,
    /// History (s, > 0) the obstacle estimator fits its model to. Default 0.5.
    pub estimator_window_s: f64,
    /// Which control of the latest solution is commanded. Default `"elapsed"`.
    pub u_opt: UOptMode,
    /// Apply the APF correction. Default `true`.
    pub apf: bool,
    /// APF α (> 0). Default 1.875 (the paper's).
    pub apf_alpha: f64,
    /// APF η (m, ≥ 0). Default 0.029 (the paper's).
    pub apf_eta: f64,
    /// Clamp the APF field at zero (no pull toward far obstacles). Default `false`.
    pub apf_clamp: bool,
    /// Run the safety filter on the command ([`planner::safety`]): at every control step the
    /// command about to be sent is rolled forward over 1 s against the predicted obstacles
    /// (true radii), and where it would touch one it is replaced by the straight dash that keeps
    /// the largest clearance over 2 s. Default `true`; `transcription.paper` always uses `false`
    /// (the paper has no such filter). It never acts in the 150 s lab (its trajectory is the same
    /// with and without it); README "Stress batch" has what it does there.
    pub safety_filter: bool,
    /// Standard deviation of Gaussian noise on the measured position (m, ≥ 0). Default 0.
    pub position_noise_m: f64,
    /// Delay between command and its effect on the plant (s, ≥ 0). Default 0.
    pub command_delay_s: f64,
    /// Margin added to every obstacle's radius in the plans of a closed loop (m, 0..=1): room for
    /// what the loop cannot predict (the obstacle's motion during the latency, the APF's push,
    /// noise). Collisions, the clearance and the APF use the true radius. Default 0.03;
    /// `transcription.paper` uses 0.
    pub planning_margin_m: f64,
    /// Reaction time (s, 0..=10) behind a second margin, around obstacles seen to manoeuvre: in
    /// the plans such an obstacle's radius grows by this times the largest change of velocity it
    /// has shown ([`crate::estimator::ObstacleEstimator::largest_manoeuvre`]; √2 v for a patrol at
    /// speed v that turned a right angle). No predictor sees a corner before it comes, and the
    /// loop answers one only after the wait for the next solve, the solve's latency and the
    /// command's delay. Default (absent): `2 latency_s + command_delay_s`; 0 switches the margin
    /// off; `transcription.paper` uses 0.
    pub manoeuvre_reaction_s: Option<f64>,
    /// Seed of the noise generator. Default 0.
    pub seed: u64,
    /// Fly start → goal → start … for the whole duration (the route reversed, waypoints
    /// included); otherwise stop at the goal. Default `true`.
    pub back_and_forth: bool,
}

impl Default for Experiment {
    fn default() -> Self {
        Experiment {
            // Default experiment length: 150 s (the paper's).
            duration_s: 150.0,
            control_rate_hz: 60.0,
            goal_tolerance_m: 0.05,
            latency: LatencyModel::Fixed,
            // Default fixed latency: 0.1 s (the paper's ~10 Hz re-planning).
            latency_s: 0.1,
            predictor: PredictorKind::TurnRate,
            estimator_window_s: 0.5,
            u_opt: UOptMode::Elapsed,
            apf: true,
            apf_alpha: PAPER_ALPHA,
            apf_eta: PAPER_ETA,
            apf_clamp: false,
            safety_filter: true,
            position_noise_m: 0.0,
            command_delay_s: 0.0,
            // Default planning margin of a closed loop: 0.03 m. Measured on run 310 of the stress batch
            // (`scenarios/stress.batch.toml`: the circling drone at 1.39 rad/s and a near-static second one,
            // the UAV squeezed between them): 73 colliding control steps (−17 cm) with no margin, none with
            // 0.03, 0.06 or 0.1 m; the 150 s lab keeps its 16 legs of 9.19 s with it.
            planning_margin_m: 0.03,
            manoeuvre_reaction_s: None,
            seed: 0,
            back_and_forth: true,
        }
    }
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
            extra_options: ipopt_options(&s.ipopt),
            warm_options: {
                let mut o = planner::warm::default_options();
                o.merge(&ipopt_options(&s.warm_ipopt));
                o
            },
            linear_solver: s.linear_solver.to_ipopt(),
            max_refinements: usize::try_from(s.max_refinements).unwrap_or(MAX_REFINEMENTS),
            elastic: s.elastic,
            lift_guess: s.lift_guess,
            coarse_degree: usize::try_from(s.coarse_degree)
                .ok()
                .filter(|&c| c > 0)
                .and_then(|c| Degree::new(c).ok()),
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

    /// Builds and validates a scenario from a TOML document tree (e.g. after an edit by `lab::batch::path::set_path`).
    ///
    /// # Errors
    /// As [`Scenario::from_toml_str`].
    pub fn from_toml_value(value: toml::Value) -> Result<Scenario, ScenarioError> {
        check_vectors(&value)?;
        let s: Scenario = value.try_into()?;
        s.validate()?;
        Ok(s)
    }

    /// The scenario as a TOML document tree, e.g. to edit by path (`lab::batch::path::set_path`).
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

    /// The reaction time behind the manoeuvre margin in force (s): 0 if `transcription.paper`,
    /// else `experiment.manoeuvre_reaction_s`, by default `2 latency_s + command_delay_s`.
    pub fn effective_manoeuvre_reaction(&self) -> f64 {
        let e = &self.experiment;
        if self.transcription.paper {
            0.0
        } else {
            e.manoeuvre_reaction_s
                .unwrap_or(2.0 * e.latency_s + e.command_delay_s)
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

    /// The safety filter in force ([`Experiment::safety_filter`]), `None` if switched off: with
    /// `transcription.paper` always off.
    pub fn effective_safety(&self) -> Option<SafetySettings> {
        (self.experiment.safety_filter && !self.transcription.paper).then(SafetySettings::default)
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::vec3::dist;

    fn file(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join("scenarios")
            .join(name)
    }

    pub(super) fn invalid_field(r: Result<Scenario, ScenarioError>) -> String {
        match r {
            Err(ScenarioError::Invalid { field, .. }) => field,
            other => panic!("expected an Invalid error, got {other:?}"),
        }
    }

    /// The lab scenario with the value at `path` (`obstacles[0].radius`, `uav.start[2]`) of its
    /// document replaced, loaded again. The path must exist: the batch's `set_path` (crate
    /// `lab`) is the general editor, with its schema checks.
    pub(super) fn with(path: &str, value: toml::Value) -> Result<Scenario, ScenarioError> {
        let mut doc = Scenario::lab().to_toml_value().unwrap();
        let mut at = &mut doc;
        for seg in path.split('.') {
            let (key, index) = match seg.split_once('[') {
                Some((k, i)) => (k, Some(i.trim_end_matches(']').parse::<usize>().unwrap())),
                None => (seg, None),
            };
            at = at
                .get_mut(key)
                .unwrap_or_else(|| panic!("no {key} in {path}"));
            if let Some(i) = index {
                at = at
                    .get_mut(i)
                    .unwrap_or_else(|| panic!("no [{i}] in {path}"));
            }
        }
        *at = value;
        Scenario::from_toml_value(doc)
    }

    pub(super) fn f(v: f64) -> toml::Value {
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
