//! The closed loop for real-time use: a background optimizer thread re-planning from the newest
//! pushed observation, and a command function for the caller's control loop.

use crate::error::{guard, CapiError, UavtrajStatus};
use crate::ffi;
use crate::planner::{LoopSettings, UavtrajLinearSolver, UavtrajPlanner};
use planner::obstacle::PredictorKind;
use planner::obstacle::{ObstacleModel, Prediction};
use planner::safety::SafetyFilter;
use planner::vec3::dist;
use planner::{Budget, Plan};
use sim::closed_loop::{command, planned_command};
use sim::estimator::ObstacleEstimator;
use sim::realtime::{BackgroundOptimizer, PlanRequest};
use sim::scenario::MAX_WAYPOINTS;
use sim::slot::SolveRecord;
use std::sync::Arc;
use std::time::Duration;

/// Counters of a closed loop (`uavtraj_loop_stats`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavtrajLoopStats {
    /// Finished optimizer solves (slots) so far.
    pub solves: usize,
    /// Observations pushed so far.
    pub observations: usize,
    /// The optimizer thread is running (false after `uavtraj_loop_stop`).
    pub running: bool,
    /// A plan for the current goal exists (the command follows it).
    pub has_plan: bool,
    /// Outcome of the newest finished solve: `OK` (converged, adopted), `SOLVE_FAILED` (did not
    /// converge, or its result was dropped because the goal changed while it ran), `INTERNAL`
    /// (the planner refused the request or panicked), `NOT_READY` (no solve finished yet).
    pub last_status: UavtrajStatus,
    /// Ipopt's return code of the newest finished solve (`INT32_MIN` when there is none or it
    /// did not reach Ipopt).
    pub last_ipopt_status: i32,
    /// Iterations of the newest finished solve, all attempts.
    pub last_iterations: i32,
    /// Wall time of the newest finished solve, seconds.
    pub last_solve_time_s: f64,
    /// Start time t0 of the plan the command follows (`NAN` when there is none).
    pub plan_start_time: f64,
    /// Maneuver time T of that plan (`NAN` when there is none).
    pub plan_duration: f64,
    /// The linear solver behind the loop's solves.
    pub linear_solver: UavtrajLinearSolver,
    /// The newest finished solve's plan came from the elastic re-solve after the plain NLP
    /// failed (see `UavtrajResult::elastic`); `last_ipopt_status` is then the plain NLP's code.
    pub last_elastic: bool,
    /// That elastic plan's radius reduction σ, metres (0 otherwise).
    pub last_radius_reduction: f64,
    /// The newest finished solve's plain NLP was proved infeasible.
    pub last_infeasible: bool,
    /// The newest finished solve's plan is an escape (see `UavtrajResult::escape`).
    pub last_escape: bool,
    /// Waypoints of the route still to pass before the goal (`uavtraj_loop_set_route`).
    pub waypoints_left: usize,
    /// The scenario's safety filter is on (`experiment.safety_filter`; see
    /// `uavtraj_loop_command`).
    pub safety_filter: bool,
    /// Commands the safety filter replaced with a dash so far.
    pub safety_dashes: usize,
}

/// A running closed loop (opaque): a background optimizer, obstacle estimators and the newest
/// plan. Start it with `uavtraj_loop_start`, free it with `uavtraj_loop_free`.
#[derive(Debug)]
pub struct UavtrajLoop {
    optimizer: Option<BackgroundOptimizer>,
    settings: LoopSettings,
    radii: Vec<f64>,
    estimators: Vec<ObstacleEstimator>,
    goal: [f64; 3],
    /// The waypoints still to pass before `goal`, in flying order.
    route: Vec<[f64; 3]>,
    /// The plan the command follows and the `t` of the first command that used it.
    current: Option<(Arc<Plan>, f64)>,
    observed: Option<Vec<[f64; 3]>>,
    /// The obstacles as predicted from the newest observation, with their true radii (what
    /// the safety filter checks; the plans add the planning margin). They change only when an
    /// observation is pushed, so commands do not estimate them again.
    predicted: Vec<ObstacleModel>,
    /// The safety filter, when the scenario switches it on, and its dashes so far.
    safety: Option<SafetyFilter>,
    safety_dashes: usize,
    last_t: Option<f64>,
    /// The `t` of the newest command returned: commands must not go back in time (the safety
    /// filter rolls out the ones it sent by their times).
    last_command_t: Option<f64>,
    observations: usize,
    records: Vec<SolveRecord>,
}

impl UavtrajLoop {
    fn last_record(&self) -> Option<SolveRecord> {
        match &self.optimizer {
            Some(o) => o.last_record(),
            None => self.records.last().cloned(),
        }
    }

    /// The newest plan for the current goal and when it was adopted (adopting a newer one from
    /// the optimizer at `t`).
    fn plan(&mut self, t: f64) -> Option<(&Arc<Plan>, f64)> {
        if let Some(p) = self.optimizer.as_ref().and_then(|o| o.newest_plan()) {
            let newer = self
                .current
                .as_ref()
                .is_none_or(|(c, _)| !Arc::ptr_eq(c, &p));
            if newer && self.fits(&p) {
                self.current = Some((p, t));
            }
        }
        self.current
            .as_ref()
            .filter(|(p, _)| p.goal == self.goal)
            .map(|(p, at)| (p, *at))
    }

    /// Whether `plan` was made for the current goal and the waypoints still to pass (one phase
    /// per leg). An escape plan is one phase of fixed duration, whatever the route.
    fn fits(&self, plan: &Plan) -> bool {
        plan.goal == self.goal
            && (plan.escape.is_some() || plan.trajectory.phases.len() == self.route.len() + 1)
    }

    /// Drops the next waypoint when `x` is within the scenario's goal tolerance of it.
    fn pass(&mut self, x: [f64; 3]) {
        let tolerance = self.settings.goal_tolerance_m;
        if self.route.first().is_some_and(|&w| dist(x, w) < tolerance) {
            self.route.remove(0);
        }
    }

    /// The obstacles as the estimators predict them, with the given velocities if any, and
    /// their true radii.
    fn models(&self, velocities: Option<&[f64]>) -> Result<Vec<ObstacleModel>, CapiError> {
        self.estimators
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let m = e
                    .estimate(self.settings.predictor)
                    .ok_or_else(|| CapiError::Internal("estimator without observation".into()))?;
                let Some(v) = velocities else { return Ok(m) };
                let velocity = [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
                let prediction = match (self.settings.predictor, m.prediction) {
                    (PredictorKind::Static, _) => Prediction::Static,
                    (_, Prediction::ConstantTurnRate { turn_rate, .. }) => {
                        Prediction::ConstantTurnRate {
                            velocity,
                            turn_rate,
                        }
                    }
                    _ => Prediction::ConstantVelocity { velocity },
                };
                Ok(ObstacleModel { prediction, ..m })
            })
            .collect()
    }
}

/// Starts a closed loop from a planner: the planner is MOVED into the loop's background optimizer
/// thread (afterwards `planner` can still be read with `uavtraj_planner_result` /
/// `uavtraj_planner_sample` and must still be freed, but its setters and solve return
/// `NOT_READY`). The loop's first plan is the planner's last converged solve, if any: solve once
/// before starting so that commands follow a plan from the first step. The loop takes the goal,
/// obstacle radii, predictor (`experiment.predictor`), estimator window, APF, safety filter
/// (`experiment.safety_filter`), `u_opt` mode and control box from the planner's scenario, and
/// its waypoints as the route to the goal (see `uavtraj_loop_set_route`); every re-solve is warm
/// and capped at `solver.max_time_s` of wall time, all its attempts (retry, elastic, escape)
/// together. Errors: `NULL_POINTER`, `NOT_READY` (planner already moved).
///
/// # Safety
/// `planner` must be NULL or a live handle; `out` NULL or valid for one pointer write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_start(
    planner: *mut UavtrajPlanner,
    out: *mut *mut UavtrajLoop,
) -> UavtrajStatus {
    guard(|| {
        if out.is_null() {
            return Err(CapiError::NullPointer("out"));
        }
        // SAFETY: not NULL and writable (contract); cleared so that it is NULL after an error.
        unsafe { out.write(std::ptr::null_mut()) };
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(planner, "planner") }?;
        h.planner_mut()?;
        let p = h
            .planner
            .take()
            .ok_or_else(|| CapiError::Internal("planner vanished".into()))?;
        let goal = p.data().goal;
        let route = p.data().waypoints.clone();
        let current = p.last_good().cloned().map(Arc::new);
        let cap = Duration::from_secs_f64(h.settings.max_time_s);
        let budget = Budget {
            deadline: Some(cap),
            total: Some(cap),
            ..Budget::default()
        };
        let optimizer = BackgroundOptimizer::start(p, budget);
        if !optimizer.is_running() {
            return Err(CapiError::Internal(
                "could not spawn the optimizer thread".into(),
            ));
        }
        let window = h.settings.estimator_window_s;
        let safety = h
            .settings
            .safety
            .map(|s| SafetyFilter::new(s, h.settings.vehicle))
            .transpose()?;
        let lp = UavtrajLoop {
            optimizer: Some(optimizer),
            settings: h.settings.clone(),
            radii: h.radii.clone(),
            estimators: h
                .radii
                .iter()
                .map(|&r| ObstacleEstimator::new(window, r))
                .collect(),
            goal,
            route,
            // A plan solved before the loop started is adopted at its own start time.
            current: current.map(|p| {
                let at = p.trajectory.start_time();
                (p, at)
            }),
            observed: None,
            predicted: Vec::new(),
            safety,
            safety_dashes: 0,
            last_t: None,
            last_command_t: None,
            observations: 0,
            records: Vec::new(),
        };
        // SAFETY: as above.
        unsafe { out.write(Box::into_raw(Box::new(lp))) };
        Ok(())
    })
}

/// Sets the goal the loop plans to (3 values). Plans for the previous goal are no longer
/// followed; a solve in flight for it is cancelled. A new goal clears the route: the loop flies
/// straight to it (`uavtraj_loop_set_route` sets a goal with waypoints); the same goal again
/// changes nothing. Errors: `NULL_POINTER`, `INVALID_ARGUMENT` (NaN or infinite, or outside
/// the position or the control box).
///
/// # Safety
/// `lp` must be NULL or a live loop handle; `goal` NULL or valid for 3 reads.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_set_goal(
    lp: *mut UavtrajLoop,
    goal: *const f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        // SAFETY: forwarded contract.
        let g = unsafe { ffi::vec3(goal, "goal") }?;
        h.settings.check_goal(g)?;
        if g != h.goal {
            h.goal = g;
            h.route.clear();
        }
        Ok(())
    })
}

/// Sets the goal (3 values) and the waypoints to pass on the way to it, in order (`waypoints`,
/// 3·count values; NULL when `count` is 0). Each plan then has one phase per leg. The loop drops
/// a waypoint from the route once a pushed UAV position lies within the scenario's
/// `experiment.goal_tolerance_m` of it, and from then on follows only plans made for the rest of
/// the route (an escape plan is followed whatever the route). Plans for another goal or route
/// are no longer adopted; the one being followed is kept until a plan for the new route
/// arrives, unless the goal changed. `uavtraj_loop_stats` reports `waypoints_left`. Errors:
/// `NULL_POINTER`, `INVALID_ARGUMENT` (NaN or infinite, a point outside the position or the
/// control box, more than 100 waypoints); on error nothing changes.
///
/// # Safety
/// `lp` must be NULL or a live loop handle; `goal` NULL or valid for 3 reads; `waypoints` NULL
/// or valid for 3·count reads.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_set_route(
    lp: *mut UavtrajLoop,
    goal: *const f64,
    waypoints: *const f64,
    count: usize,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        // SAFETY: forwarded contract.
        let g = unsafe { ffi::vec3(goal, "goal") }?;
        h.settings.check_goal(g)?;
        if count > MAX_WAYPOINTS {
            return Err(CapiError::invalid(format!(
                "at most {MAX_WAYPOINTS} waypoints, got count = {count}"
            )));
        }
        // SAFETY: forwarded contract (3·count does not overflow: count ≤ MAX_WAYPOINTS).
        let w = unsafe { ffi::input(waypoints, 3 * count, "waypoints") }?;
        let route: Vec<[f64; 3]> = ffi::triples(w).collect();
        for (i, &p) in route.iter().enumerate() {
            h.settings.check_point(&format!("waypoints[{i}]"), p)?;
        }
        h.goal = g;
        h.route = route;
        Ok(())
    })
}

/// Pushes an observation at time `t` (seconds, non-decreasing over calls): the UAV position
/// (3 values) and the centres of the `count` obstacles (`obstacle_positions`, 3·count values,
/// count = the scenario's obstacle count), optionally their velocities (`obstacle_velocities`,
/// 3·count values, or NULL). The loop's estimators fit each obstacle's motion (per the
/// scenario's predictor) to the pushed history; given velocities replace the estimated ones.
/// A waypoint of the route within `experiment.goal_tolerance_m` of the UAV is dropped
/// (`uavtraj_loop_set_route`). Then the optimizer is asked to re-plan from this state (it takes
/// the newest request whenever its previous solve is done). Errors: `NULL_POINTER`, `INVALID_ARGUMENT` (NaN, wrong count,
/// time going backwards).
///
/// # Safety
/// `lp` must be NULL or a live loop handle; every array NULL or valid for the reads above.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_push_observation(
    lp: *mut UavtrajLoop,
    t: f64,
    uav_position: *const f64,
    count: usize,
    obstacle_positions: *const f64,
    obstacle_velocities: *const f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        let t = ffi::finite(t, "t")?;
        if let Some(last) = h.last_t.filter(|&last| t < last) {
            return Err(CapiError::invalid(format!(
                "time went backwards: t = {t} after {last}"
            )));
        }
        // SAFETY: forwarded contract.
        let x = unsafe { ffi::vec3(uav_position, "uav_position") }?;
        if count != h.radii.len() {
            return Err(CapiError::invalid(format!(
                "the loop tracks {} obstacles, got count = {count}",
                h.radii.len()
            )));
        }
        let n3 = 3 * count;
        // SAFETY: forwarded contract.
        let p = unsafe { ffi::input(obstacle_positions, n3, "obstacle_positions") }?;
        // SAFETY: forwarded contract.
        let v = unsafe { ffi::optional_input(obstacle_velocities, n3, "obstacle_velocities") }?;
        let positions: Vec<[f64; 3]> = ffi::triples(p).collect();
        for (e, &q) in h.estimators.iter_mut().zip(&positions) {
            e.observe(t, q);
        }
        h.observed = Some(positions);
        h.last_t = Some(t);
        h.observations += 1;
        h.pass(x);
        h.predicted = h.models(v)?;
        if let Some(o) = &h.optimizer {
            // The scenario's planning margin (`experiment.planning_margin_m`), as the simulated
            // loop plans with it.
            let margin = h.settings.planning_margin_m;
            let obstacles = h
                .predicted
                .iter()
                .map(|m| ObstacleModel {
                    radius: m.radius + margin,
                    ..*m
                })
                .collect();
            o.request(PlanRequest {
                t0: t,
                start: x,
                obstacles,
                // The C API's tracker takes the caller's observations, which may be noisy: it
                // sets no manoeuvre margin (its manoeuvre test assumes exact positions).
                soft_margins: Vec::new(),
                goal: h.goal,
                waypoints: Some(h.route.clone()),
            });
        }
        Ok(())
    })
}

/// The command for the UAV at state `x` (3 values) and time `t`: `u_opt` from the newest plan for
/// the current goal at `t` (or at its start, per the scenario's `u_opt` mode), plus the APF
/// correction of the last observed obstacle positions, clipped to the control box; written to
/// `u_out` (3 values). When the scenario's safety filter is on (`experiment.safety_filter`, as
/// in `scenarios/lab.toml`), that command is first rolled out over the filter's horizon on the
/// scenario's vehicle (`uav.gains`, `experiment.command_delay_s`, the velocity box) against the
/// obstacles as predicted from the pushed observations; if it would come too close, a straight
/// dash away replaces it (`UavtrajLoopStats::safety_dashes` counts them). The filter remembers
/// the commands it returned, so call this once per control step: `t` must not be earlier than
/// the last command's. Without a plan for the current goal `u_opt` is `x` (hover, the APF still
/// acts). `*has_plan` (may be NULL) tells which. Never blocks on a solve. Errors:
/// `NULL_POINTER`, `INVALID_ARGUMENT` (NaN; `t` earlier than the last command's, which leaves
/// the loop as it was), `NOT_READY` (no observation pushed yet).
///
/// # Safety
/// `lp` must be NULL or a live loop handle; `x` NULL or valid for 3 reads; `u_out` NULL or valid
/// for 3 writes; `has_plan` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_command(
    lp: *mut UavtrajLoop,
    t: f64,
    x: *const f64,
    u_out: *mut f64,
    has_plan: *mut bool,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        let t = ffi::finite(t, "t")?;
        // SAFETY: forwarded contract.
        let x = unsafe { ffi::vec3(x, "x") }?;
        // SAFETY: forwarded contract.
        let out = unsafe { ffi::output(u_out, 3, 3, "u_out") }?;
        if let Some(last) = h.last_command_t.filter(|&last| t < last) {
            return Err(CapiError::invalid(format!(
                "time went backwards: t = {t} after the last command at {last}"
            )));
        }
        let mode = h.settings.u_opt;
        let plan = h.plan(t).map(|(p, at)| (p.clone(), at));
        let u_opt_at = |tau: f64| {
            plan.as_ref()
                .map(|(p, at)| planned_command(&p.trajectory, tau, mode, *at))
        };
        let u_opt = u_opt_at(t);
        let observed = h.observed.as_ref().ok_or_else(|| {
            CapiError::NotReady("push an observation before asking for a command".into())
        })?;
        let obstacles: Vec<([f64; 3], f64)> = observed
            .iter()
            .copied()
            .zip(h.radii.iter().copied())
            .collect();
        let (u, push) = command(
            u_opt.unwrap_or(x),
            x,
            &obstacles,
            h.settings.apf.as_ref(),
            h.settings.control_box,
        );
        let u = match h.safety.as_mut() {
            Some(filter) => {
                // What the loop would send next: the plan ahead, with the APF's push of now.
                let nominal = |tau: f64| {
                    let u = u_opt_at(tau).unwrap_or(x);
                    [u[0] + push[0], u[1] + push[1], u[2] + push[2]]
                };
                let filtered = filter.filter(t, x, nominal, &h.predicted);
                h.safety_dashes += usize::from(filtered.dash.is_some());
                filtered.command
            }
            None => u,
        };
        out.copy_from_slice(&u);
        h.last_command_t = Some(t);
        if !has_plan.is_null() {
            // SAFETY: not NULL and valid for one write (contract).
            unsafe { has_plan.write(u_opt.is_some()) };
        }
        Ok(())
    })
}

fn ipopt_code(name: &str) -> Option<i32> {
    (-200..=10).find(|&c| {
        let s = ipopt::Status::from_code(c);
        !matches!(s, ipopt::Status::Unknown(_)) && s.name() == name
    })
}

/// Copies the loop's counters into `*out`. Errors: `NULL_POINTER`.
///
/// # Safety
/// `lp` must be NULL or a live loop handle; `out` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_stats(
    lp: *mut UavtrajLoop,
    out: *mut UavtrajLoopStats,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        if out.is_null() {
            return Err(CapiError::NullPointer("out"));
        }
        let last = h.last_record();
        let now = h.last_t.unwrap_or(0.0);
        let plan = h.plan(now).map(|(p, _)| p.clone());
        let solves = match &h.optimizer {
            Some(o) => o.solves(),
            None => h.records.len(),
        };
        let s = UavtrajLoopStats {
            solves,
            observations: h.observations,
            running: h.optimizer.as_ref().is_some_and(|o| o.is_running()),
            has_plan: plan.is_some(),
            last_status: match &last {
                None => UavtrajStatus::NotReady,
                Some(r) if r.converged && !r.dropped => UavtrajStatus::Ok,
                Some(r) if r.status == "error" || r.status == "panic" => UavtrajStatus::Internal,
                Some(_) => UavtrajStatus::SolveFailed,
            },
            last_ipopt_status: last
                .as_ref()
                .and_then(|r| ipopt_code(&r.status))
                .unwrap_or(i32::MIN),
            last_iterations: last.as_ref().map_or(0, |r| r.iterations),
            last_solve_time_s: last.as_ref().map_or(0.0, |r| r.solve_time_ms * 1e-3),
            plan_start_time: plan
                .as_ref()
                .map_or(f64::NAN, |p| p.trajectory.start_time()),
            plan_duration: plan.as_ref().map_or(f64::NAN, |p| p.duration()),
            linear_solver: h.settings.linear_solver,
            last_elastic: last.as_ref().is_some_and(|r| r.elastic.is_some()),
            last_radius_reduction: last.as_ref().and_then(|r| r.elastic).unwrap_or(0.0),
            last_infeasible: last.as_ref().is_some_and(|r| r.infeasible),
            last_escape: last.as_ref().is_some_and(|r| r.escape.is_some()),
            waypoints_left: h.route.len(),
            safety_filter: h.safety.is_some(),
            safety_dashes: h.safety_dashes,
        };
        // SAFETY: forwarded contract.
        unsafe { ffi::write(out, s, "out") }
    })
}

/// Stops the background optimizer (cancelling a solve in flight and waiting for the thread).
/// The loop stays readable: commands follow the last plan, stats stay available; pushed
/// observations no longer trigger solves. Stopping twice is a no-op. Errors: `NULL_POINTER`.
///
/// # Safety
/// `lp` must be NULL or a live loop handle.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_stop(lp: *mut UavtrajLoop) -> UavtrajStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let h = unsafe { ffi::handle(lp, "loop") }?;
        // Adopt the newest plan before the optimizer goes, at the loop's latest time.
        h.plan(h.last_t.unwrap_or(0.0));
        if let Some(o) = h.optimizer.take() {
            h.records = o.stop();
        }
        Ok(())
    })
}

/// Stops (if running) and frees a loop. NULL is a no-op. The handle must not be used afterwards.
///
/// # Safety
/// `lp` must be NULL or a handle from `uavtraj_loop_start` not freed before.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_loop_free(lp: *mut UavtrajLoop) {
    if lp.is_null() {
        return;
    }
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: created by `Box::into_raw` in `uavtraj_loop_start`, not freed before (contract).
        drop(unsafe { Box::from_raw(lp) });
    }));
}
