//! The C API's loop runs the scenario's safety filter on every command: a hovering UAV (no plan,
//! no APF) dashes out of the way of a drone flying straight at it. The plant and the obstacle
//! are simulated here in closed form.

use std::ffi::CString;
use std::ptr::{null, null_mut};
use uavtraj::*;

mod common;
use common::ok;

/// The obstacle: radius 0.5 m, from (1, −1, 0.75) at (−0.4, 0, 0) m/s, so its centre is at the
/// UAV's start (−1, −1, 0.75) at t = 5 s.
fn scenario(safety_filter: bool) -> String {
    format!(
        r#"
name = "head-on"
[uav]
start = [-1.0, -1.0, 0.75]
goal = [1.5, 1.5, 0.75]
[bounds]
position_lower = [-2.0, -2.0, 0.5]
position_upper = [2.0, 2.0, 1.0]
velocity_lower = [-0.5, -0.5, -0.5]
velocity_upper = [0.5, 0.5, 0.5]
initial_speed = [0.5, 0.5, 0.5]
[experiment]
apf = false
safety_filter = {safety_filter}
[[obstacles]]
radius = 0.5
motion = "line"
position = [1.0, -1.0, 0.75]
velocity = [-0.4, 0.0, 0.0]
"#
    )
}

const START: [f64; 3] = [-1.0, -1.0, 0.75];
const RADIUS: f64 = 0.5;
/// `uav.gains`' default, 1/s; the control rate, Hz.
const GAIN: f64 = 1.0;
const RATE_HZ: f64 = 60.0;

fn obstacle_at(t: f64) -> [f64; 3] {
    [1.0 - 0.4 * t, -1.0, 0.75]
}

/// Hovers for 8 s with the loop's optimizer stopped (no plan ever); returns the smallest
/// clearance over the control steps and the loop's stats.
fn hover(safety_filter: bool, give_velocities: bool) -> (f64, UavtrajLoopStats) {
    let toml = CString::new(scenario(safety_filter)).expect("no NUL");
    let (mut p, mut lp) = (null_mut(), null_mut());
    let dt = 1.0 / RATE_HZ;
    let decay = 1.0 - (-GAIN * dt).exp();
    let velocity = [-0.4, 0.0, 0.0];
    let mut x = START;
    let mut min_clearance = f64::INFINITY;
    let mut st = std::mem::MaybeUninit::<UavtrajLoopStats>::uninit();
    // SAFETY: valid pointers; every array holds the values its call reads or writes.
    unsafe {
        ok(
            uavtraj_planner_create_from_toml(toml.as_ptr(), &mut p),
            "create",
        );
        ok(uavtraj_loop_start(p, &mut lp), "loop start");
        // No solve: the UAV has no plan and hovers where it is measured.
        ok(uavtraj_loop_stop(lp), "stop");
        for k in 0..(8.0 * RATE_HZ) as usize {
            let t = k as f64 * dt;
            let o = obstacle_at(t);
            let v = if give_velocities {
                velocity.as_ptr()
            } else {
                null()
            };
            ok(
                uavtraj_loop_push_observation(lp, t, x.as_ptr(), 1, o.as_ptr(), v),
                "push",
            );
            let mut u = [0.0; 3];
            let mut has_plan = true;
            ok(
                uavtraj_loop_command(lp, t, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
                "command",
            );
            assert!(!has_plan);
            for a in 0..3 {
                x[a] += (u[a] - x[a]) * decay;
            }
            let o = obstacle_at(t + dt);
            let d = (0..3).map(|a| (x[a] - o[a]).powi(2)).sum::<f64>().sqrt();
            min_clearance = min_clearance.min(d - RADIUS);
        }
        ok(uavtraj_loop_stats(lp, st.as_mut_ptr()), "stats");
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
        (min_clearance, st.assume_init())
    }
}

#[test]
fn without_the_filter_the_obstacle_runs_through_the_hovering_uav() {
    let (clearance, st) = hover(false, false);
    assert!(!st.safety_filter);
    assert_eq!(st.safety_dashes, 0);
    // The UAV never moves (every command is its own position), and the obstacle's centre
    // reaches it at t = 5 s, a control step: the clearance is −R.
    assert!((clearance + RADIUS).abs() < 1e-9, "{clearance}");
}

#[test]
fn the_filter_dashes_the_hovering_uav_out_of_the_way() {
    for give_velocities in [false, true] {
        let (clearance, st) = hover(true, give_velocities);
        eprintln!(
            "velocities given: {give_velocities}: smallest clearance {clearance:.3} m, {} dashes",
            st.safety_dashes
        );
        assert!(st.safety_filter);
        assert!(st.safety_dashes > 0, "{st:?}");
        assert!(
            clearance > 0.0,
            "velocities given: {give_velocities}; clearance {clearance}; {st:?}"
        );
    }
}
