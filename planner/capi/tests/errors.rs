//! Every documented error path of the C API returns its code and a message, through the same
//! extern functions C calls (linked here as an rlib).

use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};
use uavtraj::*;

const LAB: &str = include_str!("../../../scenarios/lab.toml");

fn last_error() -> String {
    // SAFETY: `uavtraj_last_error` never returns NULL and the string is NUL-terminated.
    unsafe { CStr::from_ptr(uavtraj_last_error()) }
        .to_string_lossy()
        .into_owned()
}

fn expect(status: UavtrajStatus, code: UavtrajStatus, needle: &str) {
    assert_eq!(status, code, "message: {}", last_error());
    let msg = last_error();
    assert!(
        msg.contains(needle),
        "message {msg:?} does not mention {needle:?}"
    );
    // The copying accessor agrees, and truncates safely.
    let mut buf = [0 as c_char; 12];
    // SAFETY: `buf` holds 12 bytes.
    let n = unsafe { uavtraj_last_error_message(buf.as_mut_ptr(), buf.len()) };
    assert_eq!(n, msg.len());
    // SAFETY: NUL-terminated by the call.
    let short = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_bytes();
    assert_eq!(short, &msg.as_bytes()[..11.min(msg.len())]);
}

fn lab_planner() -> *mut UavtrajPlanner {
    let text = CString::new(LAB).unwrap();
    let mut p = null_mut();
    // SAFETY: valid string and out pointer.
    let s = unsafe { uavtraj_planner_create_from_toml(text.as_ptr(), &mut p) };
    assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
    assert!(!p.is_null());
    p
}

#[test]
fn null_handles_and_null_outputs() {
    let x = [0.0; 3];
    // SAFETY (whole test): every non-NULL pointer is valid for the stated lengths.
    unsafe {
        expect(
            uavtraj_planner_set_start(null_mut(), x.as_ptr(), 0.0),
            UavtrajStatus::NullPointer,
            "planner",
        );
        expect(
            uavtraj_planner_solve(null_mut(), 0),
            UavtrajStatus::NullPointer,
            "planner",
        );
        expect(
            uavtraj_loop_command(null_mut(), 0.0, x.as_ptr(), null_mut(), null_mut()),
            UavtrajStatus::NullPointer,
            "loop",
        );
        expect(
            uavtraj_loop_stop(null_mut()),
            UavtrajStatus::NullPointer,
            "loop",
        );
        expect(
            uavtraj_planner_create_from_toml(null(), &mut null_mut()),
            UavtrajStatus::NullPointer,
            "toml",
        );
        let text = CString::new(LAB).unwrap();
        expect(
            uavtraj_planner_create_from_toml(text.as_ptr(), null_mut()),
            UavtrajStatus::NullPointer,
            "out",
        );
        let p = lab_planner();
        expect(
            uavtraj_planner_set_goal(p, null()),
            UavtrajStatus::NullPointer,
            "goal",
        );
        expect(
            uavtraj_planner_result(p, null_mut()),
            UavtrajStatus::NullPointer,
            "out",
        );
        let mut u = [0.0; 3];
        expect(
            uavtraj_apf_command(
                x.as_ptr(),
                null(),
                0,
                null(),
                null(),
                1.875,
                0.029,
                false,
                null(),
                null(),
                u.as_mut_ptr(),
            ),
            UavtrajStatus::NullPointer,
            "u_opt",
        );
        // Freeing NULL is a no-op.
        uavtraj_planner_free(null_mut());
        uavtraj_loop_free(null_mut());
        uavtraj_planner_free(p);
    }
}

#[test]
fn bad_toml_and_bad_files() {
    let mut p = std::ptr::dangling_mut::<UavtrajPlanner>(); // reset to NULL on error
    let bad = CString::new("name = \"x\"\n[uav\nstart = [").unwrap();
    // SAFETY: valid pointers.
    unsafe {
        expect(
            uavtraj_planner_create_from_toml(bad.as_ptr(), &mut p),
            UavtrajStatus::ParseError,
            "parse",
        );
        assert!(p.is_null());
        uavtraj_planner_free(p);
        let typo = CString::new(LAB.replace("gains =", "gainz =")).unwrap();
        expect(
            uavtraj_planner_create_from_toml(typo.as_ptr(), &mut p),
            UavtrajStatus::ParseError,
            "gainz",
        );
        let invalid = CString::new(LAB.replace("radius = 0.5", "radius = -0.5")).unwrap();
        expect(
            uavtraj_planner_create_from_toml(invalid.as_ptr(), &mut p),
            UavtrajStatus::InvalidArgument,
            "radius",
        );
        let missing = CString::new("/nonexistent/uavtraj/lab.toml").unwrap();
        expect(
            uavtraj_planner_create_from_file(missing.as_ptr(), &mut p),
            UavtrajStatus::IoError,
            "/nonexistent/uavtraj/lab.toml",
        );
        assert!(p.is_null());
    }
}

#[test]
fn nan_and_invalid_arguments() {
    let p = lab_planner();
    let nan = [0.0, f64::NAN, 0.75];
    let ok = [0.0, 0.0, 0.75];
    // SAFETY (whole test): valid pointers and lengths.
    unsafe {
        expect(
            uavtraj_planner_set_start(p, nan.as_ptr(), 0.0),
            UavtrajStatus::InvalidArgument,
            "position[1]",
        );
        expect(
            uavtraj_planner_set_start(p, ok.as_ptr(), f64::INFINITY),
            UavtrajStatus::InvalidArgument,
            "t0",
        );
        expect(
            uavtraj_planner_set_goal(p, nan.as_ptr()),
            UavtrajStatus::InvalidArgument,
            "goal[1]",
        );
        // The scenario check's rules (lab.toml: position and control box z ∈ [0.5, 1.0], x, y ∈
        // [−2, 2]; a start may lie at most 1 m outside the position box). They were accepted.
        expect(
            uavtraj_planner_set_goal(p, [0.0, 0.0, 1.2].as_ptr()),
            UavtrajStatus::InvalidArgument,
            "goal[2]",
        );
        expect(
            uavtraj_planner_set_start(p, [3.2, 0.0, 0.75].as_ptr(), 0.0),
            UavtrajStatus::InvalidArgument,
            "outside the position box",
        );
        assert_eq!(
            uavtraj_planner_set_start(p, [2.9, 0.0, 0.75].as_ptr(), 0.0),
            UavtrajStatus::Ok,
            "0.9 m outside is allowed: {}",
            last_error()
        );
        assert_eq!(
            uavtraj_planner_set_goal(p, [2.0, -2.0, 1.0].as_ptr()),
            UavtrajStatus::Ok,
            "a corner of the boxes is inside: {}",
            last_error()
        );
        let pos = [0.5, 0.0, 0.75];
        expect(
            uavtraj_planner_set_obstacles(p, 1, pos.as_ptr(), null(), [-0.5].as_ptr(), null()),
            UavtrajStatus::InvalidArgument,
            "radii[0]",
        );
        expect(
            uavtraj_planner_set_obstacles(p, 1, pos.as_ptr(), null(), [f64::NAN].as_ptr(), null()),
            UavtrajStatus::InvalidArgument,
            "radii[0]",
        );
        expect(
            uavtraj_planner_set_obstacles(p, 2, pos.as_ptr(), null(), [0.5].as_ptr(), null()),
            UavtrajStatus::InvalidArgument,
            "1 obstacles",
        );
        expect(
            uavtraj_planner_set_obstacles(
                p,
                1,
                pos.as_ptr(),
                null(),
                [0.5].as_ptr(),
                [1.0].as_ptr(),
            ),
            UavtrajStatus::InvalidArgument,
            "turn_rates",
        );
        expect(
            uavtraj_planner_set_obstacles(p, 1, null(), null(), [0.5].as_ptr(), null()),
            UavtrajStatus::NullPointer,
            "positions",
        );
        expect(
            uavtraj_planner_solve(p, 7),
            UavtrajStatus::InvalidArgument,
            "solve mode 7",
        );
        let mut u = [0.0; 3];
        expect(
            uavtraj_apf_command(
                ok.as_ptr(),
                ok.as_ptr(),
                1,
                pos.as_ptr(),
                [0.5].as_ptr(),
                f64::NAN,
                0.029,
                false,
                null(),
                null(),
                u.as_mut_ptr(),
            ),
            UavtrajStatus::InvalidArgument,
            "alpha",
        );
        // A valid call still succeeds afterwards and clears the message.
        let s = uavtraj_planner_set_obstacles(p, 1, pos.as_ptr(), null(), [0.5].as_ptr(), null());
        assert_eq!(s, UavtrajStatus::Ok);
        assert_eq!(last_error(), "");
        uavtraj_planner_free(p);
    }
}

#[test]
fn not_ready_short_buffers_and_a_full_cycle() {
    let p = lab_planner();
    let times = [0.0, 1.0, 2.0];
    let mut out = [0.0; 9];
    let mut result = std::mem::MaybeUninit::<UavtrajResult>::uninit();
    // SAFETY (whole test): valid pointers; stated lengths are the true capacities or less.
    unsafe {
        // Before the first solve nothing can be read.
        expect(
            uavtraj_planner_result(p, result.as_mut_ptr()),
            UavtrajStatus::NotReady,
            "no solve",
        );
        expect(
            uavtraj_planner_sample(
                p,
                times.as_ptr(),
                3,
                out.as_mut_ptr(),
                9,
                null_mut(),
                0,
                null_mut(),
                0,
            ),
            UavtrajStatus::NotReady,
            "no solve",
        );
        let mut margins = [0.0; 1];
        expect(
            uavtraj_planner_clearance(p, margins.as_mut_ptr(), 1),
            UavtrajStatus::NotReady,
            "no solve",
        );
        // Solve (cold), then read.
        assert_eq!(
            uavtraj_planner_solve(p, 0),
            UavtrajStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!(
            uavtraj_planner_result(p, result.as_mut_ptr()),
            UavtrajStatus::Ok
        );
        let r = result.assume_init();
        assert!(r.converged && r.ipopt_status >= 0 && r.iterations > 0);
        assert!((r.duration - 6.0).abs() < 1.0, "T = {}", r.duration);
        assert_eq!(r.obstacle_count, 1);
        // Short and NULL buffers: codes, and nothing written.
        expect(
            uavtraj_planner_clearance(p, margins.as_mut_ptr(), 0),
            UavtrajStatus::BufferTooShort,
            "margins",
        );
        expect(
            uavtraj_planner_clearance(p, null_mut(), 1),
            UavtrajStatus::NullPointer,
            "margins",
        );
        out = [42.0; 9];
        expect(
            uavtraj_planner_sample(
                p,
                times.as_ptr(),
                3,
                out.as_mut_ptr(),
                8,
                null_mut(),
                0,
                null_mut(),
                0,
            ),
            UavtrajStatus::BufferTooShort,
            "`positions` holds 8 values, 9 needed",
        );
        let mut cmd = [0.0; 9];
        expect(
            uavtraj_planner_sample(
                p,
                times.as_ptr(),
                3,
                out.as_mut_ptr(),
                9,
                cmd.as_mut_ptr(),
                3,
                null_mut(),
                0,
            ),
            UavtrajStatus::BufferTooShort,
            "commands",
        );
        assert_eq!(out, [42.0; 9], "nothing is written on error");
        expect(
            uavtraj_planner_sample(
                p,
                null(),
                3,
                out.as_mut_ptr(),
                9,
                null_mut(),
                0,
                null_mut(),
                0,
            ),
            UavtrajStatus::NullPointer,
            "times",
        );
        let nan_times = [0.0, f64::NAN, 1.0];
        expect(
            uavtraj_planner_sample(
                p,
                nan_times.as_ptr(),
                3,
                out.as_mut_ptr(),
                9,
                null_mut(),
                0,
                null_mut(),
                0,
            ),
            UavtrajStatus::InvalidArgument,
            "times[1]",
        );
        // Valid sampling: starts at the scenario start.
        let mut vel = [0.0; 9];
        let s = uavtraj_planner_sample(
            p,
            times.as_ptr(),
            3,
            out.as_mut_ptr(),
            9,
            cmd.as_mut_ptr(),
            9,
            vel.as_mut_ptr(),
            9,
        );
        assert_eq!(s, UavtrajStatus::Ok);
        assert!((out[0] + 1.5).abs() < 1e-6 && (out[1] + 1.5).abs() < 1e-6);
        assert!(vel.iter().all(|v| v.abs() <= 0.5 + 1e-6));
        assert_eq!(
            uavtraj_planner_clearance(p, margins.as_mut_ptr(), 1),
            UavtrajStatus::Ok
        );
        assert!((margins[0] - r.min_clearance).abs() < 1e-12);

        // The loop: no command before an observation; the planner is moved into it.
        let mut lp = null_mut();
        assert_eq!(
            uavtraj_loop_start(p, &mut lp),
            UavtrajStatus::Ok,
            "{}",
            last_error()
        );
        let x = [-1.5, -1.5, 0.75];
        let mut u = [0.0; 3];
        let mut has_plan = false;
        expect(
            uavtraj_loop_command(lp, 0.0, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::NotReady,
            "observation",
        );
        expect(
            uavtraj_planner_solve(p, 1),
            UavtrajStatus::NotReady,
            "moved into a closed loop",
        );
        let mut lp2 = std::ptr::dangling_mut::<UavtrajLoop>();
        expect(
            uavtraj_loop_start(p, &mut lp2),
            UavtrajStatus::NotReady,
            "moved",
        );
        assert!(lp2.is_null(), "out is NULL after an error");
        // The planner's result stays readable after the move.
        assert_eq!(
            uavtraj_planner_result(p, result.as_mut_ptr()),
            UavtrajStatus::Ok
        );
        let obs = [0.5, 0.0, 0.75];
        assert_eq!(
            uavtraj_loop_push_observation(lp, 0.0, x.as_ptr(), 1, obs.as_ptr(), null()),
            UavtrajStatus::Ok
        );
        expect(
            uavtraj_loop_push_observation(lp, -1.0, x.as_ptr(), 1, obs.as_ptr(), null()),
            UavtrajStatus::InvalidArgument,
            "backwards",
        );
        expect(
            uavtraj_loop_push_observation(lp, 0.1, x.as_ptr(), 2, obs.as_ptr(), null()),
            UavtrajStatus::InvalidArgument,
            "count = 2",
        );
        assert_eq!(
            uavtraj_loop_command(lp, 0.0, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::Ok
        );
        assert!(
            has_plan,
            "the loop starts with the planner's converged plan"
        );
        expect(
            uavtraj_loop_command(lp, f64::NAN, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::InvalidArgument,
            "`t`",
        );
        // Commands may not go back in time (the safety filter rolls out what it sent by its
        // times); the same time again is fine, and a refused call writes nothing.
        assert_eq!(
            uavtraj_loop_command(lp, 0.2, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::Ok
        );
        let mut untouched = [7.0; 3];
        expect(
            uavtraj_loop_command(lp, 0.1, x.as_ptr(), untouched.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::InvalidArgument,
            "t = 0.1 after the last command at 0.2",
        );
        assert_eq!(untouched, [7.0; 3]);
        assert_eq!(
            uavtraj_loop_command(lp, 0.2, x.as_ptr(), u.as_mut_ptr(), &mut has_plan),
            UavtrajStatus::Ok
        );
        let mut stats = std::mem::MaybeUninit::<UavtrajLoopStats>::uninit();
        assert_eq!(uavtraj_loop_stop(lp), UavtrajStatus::Ok);
        assert_eq!(
            uavtraj_loop_stop(lp),
            UavtrajStatus::Ok,
            "stopping twice is fine"
        );
        assert_eq!(
            uavtraj_loop_stats(lp, stats.as_mut_ptr()),
            UavtrajStatus::Ok
        );
        let st = stats.assume_init();
        assert!(!st.running && st.has_plan && st.observations == 1);
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
    }
}

#[test]
fn apf_command_matches_the_paper_field() {
    let x = [1.0, 0.0, 0.75];
    let u_opt = [1.0, 0.0, 0.75];
    let obs = [0.0, 0.0, 0.75];
    let mut u = [0.0; 3];
    // SAFETY: valid pointers and lengths.
    let s = unsafe {
        uavtraj_apf_command(
            x.as_ptr(),
            u_opt.as_ptr(),
            1,
            obs.as_ptr(),
            [0.5].as_ptr(),
            1.875,
            0.029,
            false,
            null(),
            null(),
            u.as_mut_ptr(),
        )
    };
    assert_eq!(s, UavtrajStatus::Ok);
    // F(d = 1, R = 0.5) = 0.43979..., pushing along +x.
    assert!((u[0] - 1.439_790_626_626_243_7).abs() < 1e-12, "{u:?}");
    assert_eq!((u[1], u[2]), (0.0, 0.75));
    // Clipped to a box.
    let (lo, hi) = ([-2.0, -2.0, 0.5], [1.2, 2.0, 1.0]);
    // SAFETY: valid pointers and lengths.
    let s = unsafe {
        uavtraj_apf_command(
            x.as_ptr(),
            u_opt.as_ptr(),
            1,
            obs.as_ptr(),
            [0.5].as_ptr(),
            1.875,
            0.029,
            true,
            lo.as_ptr(),
            hi.as_ptr(),
            u.as_mut_ptr(),
        )
    };
    assert_eq!(s, UavtrajStatus::Ok);
    assert_eq!(u[0], 1.2);
}
