//! The C API's closed loop flies a route through its waypoints: it drops each waypoint once the
//! pushed UAV position passes it (`experiment.goal_tolerance_m`), and `uavtraj_loop_set_route`
//! gives a new goal with waypoints. The UAV, its first-order autopilot and the circling obstacle
//! are simulated here in closed form (as `examples/c/lab.c` does), not with the `sim` crate.
//!
//! Pacing: each optimizer request is solved before the simulated clock goes on (the test waits
//! for the loop's solve counter), so the outcome does not depend on how loaded the machine is.

use std::ptr::{null, null_mut};
use std::time::{Duration, Instant};
use uavtraj::*;

mod common;
use common::{last_error, ok};

const WAYPOINTS: &str = include_str!("../../../scenarios/waypoints.toml");
/// The scenario's route and its `experiment.goal_tolerance_m` (the default, 0.05 m).
const START: [f64; 3] = [-1.5, -1.5, 0.75];
const GOAL: [f64; 3] = [1.5, 1.5, 0.75];
const ROUTE: [[f64; 3]; 2] = [[1.5, -1.5, 0.75], [-1.5, 1.5, 0.75]];
const TOLERANCE: f64 = 0.05;
/// The scenario's obstacle: radius 0.5 m, circling (0, 0, 0.75) at radius 0.5 m and 1 rad/s.
const OBSTACLE_R: f64 = 0.5;
/// Autopilot gain K (1/s), `uav.gains`' default.
const GAIN: f64 = 1.0;
/// Optimizer requests at the paper's 10 Hz, commands at its 60 Hz.
const PUSH_DT: f64 = 0.1;
const COMMANDS_PER_PUSH: usize = 6;

fn obstacle_at(t: f64) -> [f64; 3] {
    [0.5 * t.cos(), 0.5 * t.sin(), 0.75]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn stats(lp: *mut UavtrajLoop) -> UavtrajLoopStats {
    let mut st = std::mem::MaybeUninit::<UavtrajLoopStats>::uninit();
    // SAFETY: `lp` is a live loop; `st` is valid for one write.
    unsafe {
        ok(uavtraj_loop_stats(lp, st.as_mut_ptr()), "stats");
        st.assume_init()
    }
}

/// A planner for `scenarios/waypoints.toml`, with one cold solve done if `solve_first`, moved
/// into a new loop.
fn start_loop(solve_first: bool) -> (*mut UavtrajPlanner, *mut UavtrajLoop) {
    let toml = std::ffi::CString::new(WAYPOINTS).expect("no NUL in the scenario");
    let mut p = null_mut();
    let mut lp = null_mut();
    // SAFETY: valid string and out pointers.
    unsafe {
        ok(
            uavtraj_planner_create_from_toml(toml.as_ptr(), &mut p),
            "create",
        );
        if solve_first {
            ok(
                uavtraj_planner_solve(p, UavtrajSolveMode::Cold as i32),
                "cold solve",
            );
        }
        ok(uavtraj_loop_start(p, &mut lp), "loop start");
    }
    (p, lp)
}

/// What a flight saw.
struct Flight {
    /// First time within `TOLERANCE` of each point of `targets`, in the order given (`None`
    /// when never).
    first_within: Vec<Option<f64>>,
    /// `waypoints_left` after each push, with the UAV position pushed.
    pushes: Vec<([f64; 3], usize)>,
    /// Smallest distance from the UAV to the obstacle's surface over all command steps.
    min_clearance: f64,
    /// Time the flight ended (the goal reached, or `t_end`).
    t: f64,
}

/// Flies the loop from `x` at `t` until the UAV is within `TOLERANCE` of `goal` or `t_end`.
fn fly(
    lp: *mut UavtrajLoop,
    x: &mut [f64; 3],
    mut t: f64,
    t_end: f64,
    goal: [f64; 3],
    targets: &[[f64; 3]],
) -> Flight {
    let dt = PUSH_DT / COMMANDS_PER_PUSH as f64;
    let decay = 1.0 - (-GAIN * dt).exp();
    let mut f = Flight {
        first_within: vec![None; targets.len()],
        pushes: Vec::new(),
        min_clearance: f64::INFINITY,
        t,
    };
    while t < t_end && dist(*x, goal) >= TOLERANCE {
        let before = stats(lp).solves;
        let obs = obstacle_at(t);
        // SAFETY: live loop; 3-value arrays.
        let s =
            unsafe { uavtraj_loop_push_observation(lp, t, x.as_ptr(), 1, obs.as_ptr(), null()) };
        ok(s, "push");
        f.pushes.push((*x, stats(lp).waypoints_left));
        // Lockstep: wait for the solve of this request (a cold solve after a waypoint may take
        // a while on a loaded machine; the loop's own cap is `solver.max_time_s`).
        let waited = Instant::now();
        while stats(lp).solves == before && waited.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_micros(200));
        }
        for _ in 0..COMMANDS_PER_PUSH {
            let mut u = [0.0; 3];
            let mut has_plan = false;
            // SAFETY: live loop; 3-value arrays and one bool.
            let s =
                unsafe { uavtraj_loop_command(lp, t, x.as_ptr(), u.as_mut_ptr(), &mut has_plan) };
            ok(s, "command");
            for a in 0..3 {
                x[a] += (u[a] - x[a]) * decay;
            }
            t += dt;
            f.min_clearance = f.min_clearance.min(dist(*x, obstacle_at(t)) - OBSTACLE_R);
            for (seen, &w) in f.first_within.iter_mut().zip(targets) {
                if seen.is_none() && dist(*x, w) < TOLERANCE {
                    *seen = Some(t);
                }
            }
        }
    }
    f.t = t;
    f
}

#[test]
fn the_loop_flies_its_route_through_the_waypoints_in_order_and_a_new_route_after() {
    let (p, lp) = start_loop(true);
    assert_eq!(stats(lp).waypoints_left, 2, "the scenario's two waypoints");

    // To the goal through both waypoints. Straight to the goal the UAV would pass neither
    // corner (each lies 2.1 m off the diagonal); held at the first waypoint it would never
    // reach the second.
    let mut x = START;
    let out = fly(lp, &mut x, 0.0, 60.0, GOAL, &[ROUTE[0], ROUTE[1], GOAL]);
    let [Some(t1), Some(t2), Some(tg)] = out.first_within[..] else {
        panic!(
            "not every point reached within 60 s: {:?}, UAV at {x:?}",
            out.first_within
        );
    };
    eprintln!(
        "to the goal: waypoints at t = {t1:.2} s and {t2:.2} s, goal at {tg:.2} s, smallest \
         clearance {:.3} m, {} solves",
        out.min_clearance,
        stats(lp).solves
    );
    assert!(t1 < t2 && t2 < tg, "order: {t1} {t2} {tg}");
    assert!(
        out.min_clearance > 0.0,
        "collision: clearance {}",
        out.min_clearance
    );
    // `waypoints_left` follows the pushed positions: it falls by one at the first push within
    // the tolerance of the next waypoint, and never otherwise.
    let mut next = 0;
    for (k, &(xp, left)) in out.pushes.iter().enumerate() {
        if next < 2 && dist(xp, ROUTE[next]) < TOLERANCE {
            next += 1;
        }
        assert_eq!(left, 2 - next, "push {k} at {xp:?}");
    }
    assert_eq!(next, 2);

    // Back to the start through the second waypoint only. A straight flight crosses the
    // obstacle's circle and passes 2.1 m from that corner.
    let back = [ROUTE[1]];
    // SAFETY: live loop; 3 and 3·1 values.
    ok(
        unsafe { uavtraj_loop_set_route(lp, START.as_ptr(), back.as_ptr().cast(), 1) },
        "set route",
    );
    assert_eq!(stats(lp).waypoints_left, 1);
    let home = fly(lp, &mut x, out.t, out.t + 60.0, START, &[ROUTE[1], START]);
    let [Some(tw), Some(ts)] = home.first_within[..] else {
        panic!(
            "the way back missed a point within 60 s: {:?}, UAV at {x:?}",
            home.first_within
        );
    };
    eprintln!(
        "back: waypoint at t = {tw:.2} s, start at {ts:.2} s, smallest clearance {:.3} m, {} \
         solves in all",
        home.min_clearance,
        stats(lp).solves
    );
    assert!(tw < ts, "order back: {tw} {ts}");
    assert!(
        home.min_clearance > 0.0,
        "collision on the way back: clearance {}",
        home.min_clearance
    );
    assert_eq!(stats(lp).waypoints_left, 0);
    // SAFETY: live handles, freed once.
    unsafe {
        ok(uavtraj_loop_stop(lp), "stop");
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
    }
}

#[test]
fn a_bad_route_is_refused_and_changes_nothing() {
    let (p, lp) = start_loop(false);
    // SAFETY: live handles; every array below holds the values its call reads.
    unsafe {
        assert_eq!(stats(lp).waypoints_left, 2);
        // Outside the position box (z ≤ 1.0): named by index and coordinate.
        let high = [[1.5, -1.5, 0.75], [0.0, 0.0, 1.5]];
        let s = uavtraj_loop_set_route(lp, GOAL.as_ptr(), high.as_ptr().cast(), 2);
        assert_eq!(s, UavtrajStatus::InvalidArgument);
        assert!(last_error().contains("waypoints[1][2]"), "{}", last_error());
        let nan = [f64::NAN, 0.0, 0.75];
        let s = uavtraj_loop_set_route(lp, GOAL.as_ptr(), nan.as_ptr(), 1);
        assert_eq!(s, UavtrajStatus::InvalidArgument);
        let many = vec![0.0; 3 * 101];
        let s = uavtraj_loop_set_route(lp, GOAL.as_ptr(), many.as_ptr(), 101);
        assert_eq!(s, UavtrajStatus::InvalidArgument);
        assert!(last_error().contains("at most 100"), "{}", last_error());
        let s = uavtraj_loop_set_route(lp, GOAL.as_ptr(), null(), 1);
        assert_eq!(s, UavtrajStatus::NullPointer);
        let s = uavtraj_loop_set_route(lp, null(), ROUTE.as_ptr().cast(), 2);
        assert_eq!(s, UavtrajStatus::NullPointer);
        // A huge count fails on the limit, before 3·count could overflow.
        let s = uavtraj_loop_set_route(lp, GOAL.as_ptr(), ROUTE.as_ptr().cast(), usize::MAX);
        assert_eq!(s, UavtrajStatus::InvalidArgument);
        let s = uavtraj_loop_set_route(null_mut(), GOAL.as_ptr(), null(), 0);
        assert_eq!(s, UavtrajStatus::NullPointer);
        assert_eq!(
            stats(lp).waypoints_left,
            2,
            "a refused route changes nothing"
        );

        // The same goal keeps the route; another goal clears it; an empty route is fine.
        ok(uavtraj_loop_set_goal(lp, GOAL.as_ptr()), "same goal");
        assert_eq!(stats(lp).waypoints_left, 2);
        ok(uavtraj_loop_set_goal(lp, START.as_ptr()), "another goal");
        assert_eq!(stats(lp).waypoints_left, 0);
        ok(
            uavtraj_loop_set_route(lp, GOAL.as_ptr(), ROUTE.as_ptr().cast(), 2),
            "route",
        );
        assert_eq!(stats(lp).waypoints_left, 2);
        ok(
            uavtraj_loop_set_route(lp, GOAL.as_ptr(), null(), 0),
            "no waypoints",
        );
        assert_eq!(stats(lp).waypoints_left, 0);
        ok(uavtraj_loop_stop(lp), "stop");
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
    }
}

/// A plan that finished for the old route but is picked up only after the UAV has passed a
/// waypoint is not followed: it would fly back to the waypoint. The loop keeps the plan it
/// follows until one for the rest of the route arrives.
#[test]
fn a_plan_for_a_waypoint_already_passed_is_not_adopted() {
    let (p, lp) = start_loop(true);
    let obs = obstacle_at(0.1);
    let start = START;
    let mut u = [0.0; 3];
    let mut has_plan = false;
    // SAFETY: live handles; 3-value arrays and one bool.
    unsafe {
        // Plan A: from the start, through both waypoints. Nothing reads the loop while it is
        // solved (`uavtraj_loop_stats` and `uavtraj_loop_command` would adopt it); a warm
        // solve takes tens of milliseconds and is capped at `solver.max_time_s` = 1 s.
        ok(
            uavtraj_loop_push_observation(lp, 0.1, start.as_ptr(), 1, obs.as_ptr(), null()),
            "push A",
        );
        std::thread::sleep(Duration::from_millis(1500));
        // Then the UAV is measured at the first waypoint: the route drops it.
        ok(
            uavtraj_loop_push_observation(lp, 0.2, ROUTE[0].as_ptr(), 1, obs.as_ptr(), null()),
            "push B",
        );
        ok(
            uavtraj_loop_command(lp, 0.2, ROUTE[0].as_ptr(), u.as_mut_ptr(), &mut has_plan),
            "command",
        );
        let st = stats(lp);
        assert_eq!(st.waypoints_left, 1);
        assert!(st.solves >= 1, "plan A was solved: {st:?}");
        assert_eq!(
            st.plan_start_time, 0.0,
            "the loop still follows the plan solved before it started, not plan A (t0 = 0.1)"
        );
        // Plan B, for the rest of the route, is adopted once it arrives.
        let waited = Instant::now();
        while stats(lp).solves < 2 && waited.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_millis(1));
        }
        let st = stats(lp);
        assert_eq!(st.last_status, UavtrajStatus::Ok, "{st:?}");
        assert_eq!(st.plan_start_time, 0.2, "{st:?}");
        ok(uavtraj_loop_stop(lp), "stop");
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
    }
}
