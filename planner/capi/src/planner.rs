//! The planner handle: create from a scenario, set start, obstacles and goal, solve, read the
//! result and sample the trajectory.

use crate::error::{guard, CapiError, UavtrajStatus};
use crate::ffi;
use planner::apf::ApfSettings;
use planner::obstacle::{ObstacleModel, Prediction, PredictorKind};
use planner::safety::{SafetySettings, Vehicle};
use planner::{Budget, Plan, Planner, SolveMode};
use sim::scenario::{distance_to_box, Scenario, UOptMode, MAX_START_OUTSIDE_BOX};
use std::ffi::{c_char, CStr};

/// How `uavtraj_planner_solve` starts (pass the value as its `int32_t mode`).
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UavtrajSolveMode {
    /// From a fresh initial guess.
    Cold = 0,
    /// From the previous converged solution shifted to the new start time, with its multipliers;
    /// falls back to cold without one (or after a goal change) and retries cold if it fails.
    Warm = 1,
}

/// Ipopt's linear solver behind a planner (`UavtrajResult::linear_solver`).
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UavtrajLinearSolver {
    /// MUMPS, compiled into Debian's Ipopt (solves serialized process-wide).
    Mumps = 0,
    /// The workspace's built-in sparse LDLᵀ (`libhsl.so`), thread-safe.
    Builtin = 1,
    /// A real HSL library named by the user.
    Hsl = 2,
}

impl From<&ipopt::LinearSolver> for UavtrajLinearSolver {
    fn from(l: &ipopt::LinearSolver) -> Self {
        match l {
            ipopt::LinearSolver::Mumps => Self::Mumps,
            ipopt::LinearSolver::Builtin => Self::Builtin,
            ipopt::LinearSolver::Hsl(_) => Self::Hsl,
        }
    }
}

/// The result of the last solve of a planner (`uavtraj_planner_result`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavtrajResult {
    /// Ipopt's return code of the final attempt (0 solved, 1 solved to acceptable level,
    /// negative or other values: failures; see Ipopt's `ApplicationReturnStatus`).
    pub ipopt_status: i32,
    /// Ipopt converged (to the full or the acceptable tolerance).
    pub converged: bool,
    /// The final attempt started warm.
    pub warm: bool,
    /// Iterations of the final attempt.
    pub iterations: i32,
    /// Iterations of all attempts (a failed warm solve and its cold retry).
    pub total_iterations: i32,
    /// Start time of the trajectory, seconds (the `t0` of `uavtraj_planner_set_start`).
    pub start_time: f64,
    /// Maneuver time T (sum over the phases), seconds.
    pub duration: f64,
    /// The smallest clearance margin over all obstacles, metres (`INFINITY` without obstacles).
    pub min_clearance: f64,
    /// Wall time of the solve, seconds.
    pub solve_time_s: f64,
    /// Number of obstacles (the length `uavtraj_planner_clearance` needs).
    pub obstacle_count: usize,
    /// The linear solver Ipopt used (the built-in one is found through `UAVTRAJ_HSL_LIB` or as
    /// `libhsl.so` next to `libuavtraj.so` or the executable; otherwise MUMPS).
    pub linear_solver: UavtrajLinearSolver,
    /// Converged and the clearance certificate holds (`min_clearance` ≥ −0.1 mm, after up to 3
    /// re-solves with inflated obstacles). Converged but not certified: the plan cuts a sphere
    /// between its nodes, so `uavtraj_planner_solve` returned `OK` for a plan to use with care.
    pub certified: bool,
    /// Ipopt's return code for the problem as posed (the warm solve or its cold retry; the
    /// elastic re-solve aside). Differs from `ipopt_status` only when `elastic` is true.
    pub regular_ipopt_status: i32,
    /// The plain NLP failed and the plan comes from the elastic re-solve (obstacle radii shrunk
    /// by a common, penalized `radius_reduction`): the plan with the largest common clearance
    /// the optimizer found. Not certified when `radius_reduction` exceeds 0.1 mm.
    pub elastic: bool,
    /// The elastic plan's radius reduction σ, metres (0 when `elastic` is false).
    pub radius_reduction: f64,
    /// The plain NLP failed and is proved infeasible: every trajectory within the velocity and
    /// position bounds enters some obstacle's predicted sphere.
    pub infeasible: bool,
    /// The plan is an escape: no plan to the goal kept clear of the obstacles over the next
    /// 2 seconds, so this one flies that long to wherever the smallest
    /// clearance is largest, and ends short of the goal; the next solve plans to the goal again.
    pub escape: bool,
    /// The escape plan's smallest planned clearance over its horizon, metres (0 when `escape`
    /// is false).
    pub escape_clearance: f64,
}

/// The size of a planner's NLP (`uavtraj_planner_problem_size`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UavtrajProblemSize {
    /// Polynomial degree N of every phase: the scenario's `transcription.nodes`.
    pub degree: usize,
    /// Nodes per phase, N + 1.
    pub nodes_per_phase: usize,
    /// Phases (one per leg: start, waypoints, goal).
    pub phases: usize,
    /// Variables of the NLP, `phases · (6 (N + 1) + 2)`.
    pub variables: usize,
    /// Constraints of the NLP.
    pub constraints: usize,
}

/// What a closed loop started from this planner needs from its scenario.
#[derive(Debug, Clone)]
pub(crate) struct LoopSettings {
    pub predictor: PredictorKind,
    pub estimator_window_s: f64,
    pub planning_margin_m: f64,
    pub u_opt: UOptMode,
    pub apf: Option<ApfSettings>,
    pub control_box: ([f64; 3], [f64; 3]),
    pub position_box: ([f64; 3], [f64; 3]),
    pub max_time_s: f64,
    pub linear_solver: UavtrajLinearSolver,
    /// `experiment.goal_tolerance_m`: a waypoint counts as passed within this distance.
    pub goal_tolerance_m: f64,
    /// The safety filter in force (`experiment.safety_filter`), `None` when off.
    pub safety: Option<SafetySettings>,
    /// The vehicle the safety filter predicts: `uav.gains`, `experiment.command_delay_s`, the
    /// velocity and control boxes.
    pub vehicle: Vehicle,
}

/// A receding-horizon planner (opaque). Create it with `uavtraj_planner_create_from_toml` or
/// `uavtraj_planner_create_from_file`, free it with `uavtraj_planner_free`.
#[derive(Debug)]
pub struct UavtrajPlanner {
    /// `None` once moved into a closed loop.
    pub(crate) planner: Option<Planner>,
    pub(crate) settings: LoopSettings,
    pub(crate) radii: Vec<f64>,
    pub(crate) plan: Option<Plan>,
    /// Kept apart from `planner`, which a closed loop takes.
    pub(crate) size: UavtrajProblemSize,
}

impl UavtrajPlanner {
    fn from_scenario(s: &Scenario) -> Result<Self, CapiError> {
        let planner = s.planner()?;
        let linear_solver = UavtrajLinearSolver::from(&planner.linear_solver());
        let radii = planner.data().obstacles.iter().map(|o| o.radius).collect();
        let size = UavtrajProblemSize {
            degree: planner.degree().get(),
            nodes_per_phase: planner.degree().node_count(),
            phases: planner.data().phases(),
            variables: planner.num_variables(),
            constraints: planner.num_constraints(),
        };
        Ok(Self {
            size,
            planner: Some(planner),
            settings: LoopSettings {
                predictor: s.effective_predictor(),
                estimator_window_s: s.experiment.estimator_window_s,
                planning_margin_m: s.effective_planning_margin(),
                u_opt: s.effective_u_opt(),
                apf: s.effective_apf(),
                control_box: (s.bounds.control_lower, s.bounds.control_upper),
                position_box: (s.bounds.position_lower, s.bounds.position_upper),
                max_time_s: s.solver.max_time_s,
                linear_solver,
                goal_tolerance_m: s.experiment.goal_tolerance_m,
                safety: s.effective_safety(),
                vehicle: Vehicle {
                    gains: s.uav.gains,
                    command_delay_s: s.experiment.command_delay_s,
                    velocity: (s.bounds.velocity_lower, s.bounds.velocity_upper),
                    control: (s.bounds.control_lower, s.bounds.control_upper),
                },
            },
            radii,
            plan: None,
        })
    }

    pub(crate) fn planner_mut(&mut self) -> Result<&mut Planner, CapiError> {
        self.planner.as_mut().ok_or_else(|| {
            CapiError::NotReady(
                "the planner was moved into a closed loop (uavtraj_loop_start)".into(),
            )
        })
    }

    fn plan(&self) -> Result<&Plan, CapiError> {
        self.plan
            .as_ref()
            .ok_or_else(|| CapiError::NotReady("no solve has run on this planner yet".into()))
    }
}

/// # Safety
/// `s` must be NULL or a valid NUL-terminated string.
unsafe fn c_str<'a>(s: *const c_char, name: &'static str) -> Result<&'a CStr, CapiError> {
    if s.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    // SAFETY: not NULL and NUL-terminated by the caller's contract.
    Ok(unsafe { CStr::from_ptr(s) })
}

/// # Safety
/// `out` must be NULL or valid for one pointer write.
unsafe fn create(
    out: *mut *mut UavtrajPlanner,
    make: impl FnOnce() -> Result<Scenario, CapiError>,
) -> UavtrajStatus {
    guard(|| {
        if out.is_null() {
            return Err(CapiError::NullPointer("out"));
        }
        // SAFETY: `out` is not NULL and writable by the caller's contract; cleared first so
        // that it is NULL (and safe to free) after any error.
        unsafe { out.write(std::ptr::null_mut()) };
        let handle = UavtrajPlanner::from_scenario(&make()?)?;
        // SAFETY: as above.
        unsafe { out.write(Box::into_raw(Box::new(handle))) };
        Ok(())
    })
}

/// Creates a planner from a scenario given as TOML text (the format of `scenarios/lab.toml`),
/// with the scenario's start, goal, bounds and obstacles at t = 0. On success `*out` is the new
/// handle; on error `*out` is set to NULL (if `out` is not NULL).
///
/// Errors: `NULL_POINTER` (`toml` or `out`), `PARSE_ERROR` (bad TOML, unknown key, not UTF-8),
/// `INVALID_ARGUMENT` (a value the scenario check rejects).
///
/// # Safety
/// `toml` must be NULL or a NUL-terminated string; `out` NULL or valid for one pointer write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_create_from_toml(
    toml: *const c_char,
    out: *mut *mut UavtrajPlanner,
) -> UavtrajStatus {
    let make = || {
        // SAFETY: forwarded contract of `toml`.
        let text = unsafe { c_str(toml, "toml") }?
            .to_str()
            .map_err(|e| CapiError::Parse(format!("the scenario text is not UTF-8: {e}")))?;
        Ok(Scenario::from_toml_str(text)?)
    };
    // SAFETY: forwarded contract of `out`.
    unsafe { create(out, make) }
}

/// Creates a planner from a scenario file (TOML). As `uavtraj_planner_create_from_toml`, plus
/// `IO_ERROR` when the file cannot be read.
///
/// # Safety
/// `path` must be NULL or a NUL-terminated string; `out` NULL or valid for one pointer write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_create_from_file(
    path: *const c_char,
    out: *mut *mut UavtrajPlanner,
) -> UavtrajStatus {
    let make = || {
        // SAFETY: forwarded contract of `path`.
        let p = unsafe { c_str(path, "path") }?;
        #[cfg(unix)]
        let p = {
            use std::os::unix::ffi::OsStrExt;
            std::path::PathBuf::from(std::ffi::OsStr::from_bytes(p.to_bytes()))
        };
        #[cfg(not(unix))]
        let p = std::path::PathBuf::from(
            p.to_str()
                .map_err(|e| CapiError::invalid(format!("path is not UTF-8: {e}")))?,
        );
        Ok(Scenario::from_file(p)?)
    };
    // SAFETY: forwarded contract of `out`.
    unsafe { create(out, make) }
}

/// Frees a planner. NULL is a no-op. The handle must not be used afterwards.
///
/// # Safety
/// `planner` must be NULL or a handle from `uavtraj_planner_create_*` not freed before.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_free(planner: *mut UavtrajPlanner) {
    if planner.is_null() {
        return;
    }
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: created by `Box::into_raw` in `create` and not freed before (contract).
        drop(unsafe { Box::from_raw(planner) });
    }));
}

/// Sets the measured start state of the next solve: `position` (3 values, metres) at time `t0`
/// (seconds, the clock of the obstacle predictions). Errors: `NULL_POINTER`, `INVALID_ARGUMENT`
/// (NaN or infinite, or more than 1 m outside the position box, as the scenario check allows),
/// `NOT_READY` (planner moved into a loop).
///
/// # Safety
/// `planner` must be NULL or a live handle; `position` NULL or valid for 3 reads.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_set_start(
    planner: *mut UavtrajPlanner,
    position: *const f64,
    t0: f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        // SAFETY: forwarded contract.
        let x = unsafe { ffi::vec3(position, "position") }?;
        let t0 = ffi::finite(t0, "t0")?;
        h.settings.check_start(x)?;
        Ok(h.planner_mut()?.set_start(x, t0)?)
    })
}

/// Sets the goal of the next solve (3 values, metres); a new goal makes the next warm solve start
/// from a fresh guess. Errors as `uavtraj_planner_set_start`, and `INVALID_ARGUMENT` for a goal
/// outside the position or the control box (the scenario check's rule).
///
/// # Safety
/// `planner` must be NULL or a live handle; `goal` NULL or valid for 3 reads.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_set_goal(
    planner: *mut UavtrajPlanner,
    goal: *const f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        // SAFETY: forwarded contract.
        let g = unsafe { ffi::vec3(goal, "goal") }?;
        h.settings.check_goal(g)?;
        Ok(h.planner_mut()?.set_goal(g)?)
    })
}

impl LoopSettings {
    /// The scenario check's rule for a goal: inside the position and the control box (a goal
    /// outside them cannot be reached, and the planner would only report failed solves).
    pub(crate) fn check_goal(&self, g: [f64; 3]) -> Result<(), CapiError> {
        self.check_point("goal", g)
    }

    /// [`Self::check_goal`]'s rule for any point the route must reach (`name` is how the error
    /// names it: `goal`, `waypoints[3]`; the coordinate's index follows).
    pub(crate) fn check_point(&self, name: &str, g: [f64; 3]) -> Result<(), CapiError> {
        for (what, (lo, hi)) in [
            ("position box", self.position_box),
            ("control box", self.control_box),
        ] {
            for a in 0..3 {
                if !(lo[a]..=hi[a]).contains(&g[a]) {
                    return Err(CapiError::invalid(format!(
                        "{name}[{a}] = {} lies outside the {what} [{}, {}]",
                        g[a], lo[a], hi[a]
                    )));
                }
            }
        }
        Ok(())
    }

    /// The scenario check's rule for a start: at most `MAX_START_OUTSIDE_BOX` outside the
    /// position box.
    pub(crate) fn check_start(&self, x: [f64; 3]) -> Result<(), CapiError> {
        let (lo, hi) = self.position_box;
        let outside = distance_to_box(&x, &lo, &hi);
        if outside > MAX_START_OUTSIDE_BOX {
            return Err(CapiError::invalid(format!(
                "position {x:?} lies {outside:.3} m outside the position box (at most \
                 {MAX_START_OUTSIDE_BOX} m allowed)"
            )));
        }
        Ok(())
    }
}

/// The obstacle models of `count` obstacles from flat arrays.
pub(crate) fn obstacle_models(
    positions: &[f64],
    velocities: Option<&[f64]>,
    radii: &[f64],
    turn_rates: Option<&[f64]>,
    t_ref: f64,
) -> Result<Vec<ObstacleModel>, CapiError> {
    if turn_rates.is_some() && velocities.is_none() {
        return Err(CapiError::invalid(
            "`turn_rates` given without `velocities` (a turn-rate prediction needs a velocity)",
        ));
    }
    let velocity = |k: usize| velocities.map(|v| [v[3 * k], v[3 * k + 1], v[3 * k + 2]]);
    ffi::triples(positions)
        .enumerate()
        .map(|(k, position)| {
            let radius = radii[k];
            if radius <= 0.0 {
                return Err(CapiError::invalid(format!(
                    "`radii[{k}]` must be > 0, got {radius}"
                )));
            }
            let prediction = match (velocity(k), turn_rates) {
                (None, _) => Prediction::Static,
                (Some(velocity), None) => Prediction::ConstantVelocity { velocity },
                (Some(velocity), Some(w)) => Prediction::ConstantTurnRate {
                    velocity,
                    turn_rate: w[k],
                },
            };
            Ok(ObstacleModel {
                position,
                radius,
                prediction,
                t_ref,
            })
        })
        .collect()
}

/// Sets the obstacles of the next solve: `count` obstacles (the number the scenario has; it
/// cannot change) with centres `positions[3k..3k+3]` at the start time `t0` of the last
/// `uavtraj_planner_set_start`, safety radii `radii[k] > 0`, and a motion prediction:
/// static if `velocities` is NULL, constant velocity `velocities[3k..3k+3]` (m/s) if
/// `turn_rates` is NULL, else a constant turn rate `turn_rates[k]` (rad/s, counter-clockwise
/// seen from +z) about the vertical. `positions` holds 3·count values, `velocities` 3·count,
/// `radii` and `turn_rates` count. Errors: `NULL_POINTER`, `INVALID_ARGUMENT` (NaN, radius ≤ 0,
/// wrong count, turn rates without velocities), `NOT_READY` (planner moved into a loop).
///
/// # Safety
/// `planner` must be NULL or a live handle; every array NULL or valid for the reads above.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_set_obstacles(
    planner: *mut UavtrajPlanner,
    count: usize,
    positions: *const f64,
    velocities: *const f64,
    radii: *const f64,
    turn_rates: *const f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        if count != h.radii.len() {
            return Err(CapiError::invalid(format!(
                "the planner was built for {} obstacles, got count = {count}",
                h.radii.len()
            )));
        }
        let n3 = count
            .checked_mul(3)
            .ok_or_else(|| CapiError::invalid("count is too large"))?;
        // SAFETY (all four): forwarded contract, lengths as documented.
        let positions = unsafe { ffi::input(positions, n3, "positions") }?;
        // SAFETY: as above.
        let velocities = unsafe { ffi::optional_input(velocities, n3, "velocities") }?;
        // SAFETY: as above.
        let radii = unsafe { ffi::input(radii, count, "radii") }?;
        // SAFETY: as above.
        let turn_rates = unsafe { ffi::optional_input(turn_rates, count, "turn_rates") }?;
        let p = h.planner_mut()?;
        let t0 = p.data().t0;
        let models = obstacle_models(positions, velocities, radii, turn_rates, t0)?;
        p.set_obstacles(models)?;
        Ok(())
    })
}

/// Solves from the current start, obstacles and goal. `mode` is a `UavtrajSolveMode` value.
/// Blocks until the solve ends (capped by the scenario's `[solver]` limits). Returns `OK` when
/// Ipopt converged and `SOLVE_FAILED` when it did not; in both cases the result and trajectory
/// of this solve replace the previous ones. Other errors (`INVALID_ARGUMENT` for an unknown mode
/// or an infeasible setup such as a goal inside a static obstacle, `NOT_READY` for a planner
/// moved into a loop) keep the previous result.
///
/// # Safety
/// `planner` must be NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_solve(
    planner: *mut UavtrajPlanner,
    mode: i32,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        let mode = match mode {
            0 => SolveMode::Cold,
            1 => SolveMode::Warm,
            m => {
                return Err(CapiError::invalid(format!(
                    "unknown solve mode {m} (0 = cold, 1 = warm)"
                )))
            }
        };
        let plan = h.planner_mut()?.solve(mode, &Budget::default())?;
        let (converged, status) = (plan.converged(), plan.status);
        h.plan = Some(plan);
        if converged {
            Ok(())
        } else {
            Err(CapiError::SolveFailed(format!(
                "Ipopt stopped with status {status} ({}); the result is still readable",
                status.code()
            )))
        }
    })
}

/// Copies the result of the last solve into `*out`. Errors: `NULL_POINTER`, `NOT_READY` (no
/// solve yet).
///
/// # Safety
/// `planner` must be NULL or a live handle; `out` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_result(
    planner: *mut UavtrajPlanner,
    out: *mut UavtrajResult,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        if out.is_null() {
            return Err(CapiError::NullPointer("out"));
        }
        let p = h.plan()?;
        let r = UavtrajResult {
            ipopt_status: p.status.code(),
            converged: p.converged(),
            warm: p.warm(),
            iterations: p.iterations(),
            total_iterations: p.total_iterations(),
            start_time: p.trajectory.start_time(),
            duration: p.duration(),
            min_clearance: p.min_clearance(),
            solve_time_s: p.solve_time().as_secs_f64(),
            obstacle_count: p.clearance.len(),
            linear_solver: h.settings.linear_solver,
            certified: p.certified,
            regular_ipopt_status: p.regular_status().code(),
            elastic: p.elastic.is_some(),
            radius_reduction: p.elastic.unwrap_or(0.0),
            escape: p.escape.is_some(),
            escape_clearance: p.escape.unwrap_or(0.0),
            infeasible: p.infeasible,
        };
        // SAFETY: forwarded contract.
        unsafe { ffi::write(out, r, "out") }
    })
}

/// Number of obstacles the planner was built for.
///
/// # Safety
/// `planner` must be NULL or a live handle; `out` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_obstacle_count(
    planner: *mut UavtrajPlanner,
    out: *mut usize,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        // SAFETY: forwarded contract.
        unsafe { ffi::write(out, h.radii.len(), "out") }
    })
}

/// The size of the planner's NLP: degree N, nodes per phase (N + 1), phases, variables and
/// constraints. Stays readable after the planner moved into a loop. Errors: `NULL_POINTER`.
///
/// # Safety
/// `planner` must be NULL or a live handle; `out` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_problem_size(
    planner: *mut UavtrajPlanner,
    out: *mut UavtrajProblemSize,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        // SAFETY: forwarded contract.
        unsafe { ffi::write(out, h.size, "out") }
    })
}

/// The clearance certificate of the last solve: for each obstacle k, `margins[k]` = the minimum
/// of ‖x(t) − p_k(t)‖ − R_k over a dense sampling of the trajectory polynomial (metres; negative
/// means the planned path enters the sphere). `len` is the capacity of `margins`, at least the
/// obstacle count. Errors: `NULL_POINTER`, `BUFFER_TOO_SHORT`, `NOT_READY`.
///
/// # Safety
/// `planner` must be NULL or a live handle; `margins` NULL or valid for `len` writes.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_planner_clearance(
    planner: *mut UavtrajPlanner,
    margins: *mut f64,
    len: usize,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        let p = h.plan()?;
        // SAFETY: forwarded contract.
        let out = unsafe { ffi::output(margins, len, p.clearance.len(), "margins") }?;
        for (o, c) in out.iter_mut().zip(&p.clearance) {
            *o = c.min_margin_m;
        }
        Ok(())
    })
}

/// Samples the trajectory of the last solve at `count` times `times[i]` (seconds, same clock as
/// `t0`; held at the end points outside the trajectory's span). Writes `positions[3i..3i+3]`
/// (x(t)), `commands[3i..3i+3]` (the commanded position u(t)) and `velocities[3i..3i+3]` (ẋ(t),
/// zero outside the span); each output may be NULL when not wanted, and each `*_len` is that
/// buffer's capacity in doubles (at least 3·count). Nothing is written on error. Errors:
/// `NULL_POINTER` (`planner`, `times` with count > 0), `INVALID_ARGUMENT` (a NaN time),
/// `BUFFER_TOO_SHORT`, `NOT_READY` (no solve yet).
///
/// # Safety
/// `planner` must be NULL or a live handle; `times` NULL or valid for `count` reads; each output
/// NULL or valid for its `*_len` writes, none overlapping another.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn uavtraj_planner_sample(
    planner: *mut UavtrajPlanner,
    times: *const f64,
    count: usize,
    positions: *mut f64,
    positions_len: usize,
    commands: *mut f64,
    commands_len: usize,
    velocities: *mut f64,
    velocities_len: usize,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        if count > 0 && times.is_null() {
            return Err(CapiError::NullPointer("times"));
        }
        // SAFETY: forwarded contract.
        let times = unsafe { ffi::input(times, count, "times") }?;
        let n3 = count
            .checked_mul(3)
            .ok_or_else(|| CapiError::invalid("count is too large"))?;
        // SAFETY (all three): forwarded contract.
        let pos = unsafe { ffi::optional_output(positions, positions_len, n3, "positions") }?;
        // SAFETY: as above.
        let cmd = unsafe { ffi::optional_output(commands, commands_len, n3, "commands") }?;
        // SAFETY: as above.
        let vel = unsafe { ffi::optional_output(velocities, velocities_len, n3, "velocities") }?;
        let traj = &h.plan()?.trajectory;
        let fill = |buf: Option<&mut [f64]>, f: &dyn Fn(f64) -> [f64; 3]| {
            if let Some(buf) = buf {
                for (chunk, &t) in buf.chunks_exact_mut(3).zip(times) {
                    chunk.copy_from_slice(&f(t));
                }
            }
        };
        fill(pos, &|t| traj.position(t));
        fill(cmd, &|t| traj.control(t));
        fill(vel, &|t| traj.velocity(t));
        Ok(())
    })
}
