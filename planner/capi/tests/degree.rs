//! Through the C API too, `transcription.nodes = N` builds degree N (N + 1 nodes): the sizes
//! follow the closed-form counts and the minimum time is the independent LP optimum.

#[path = "../../../tests/support/cgl_lp.rs"]
mod cgl_lp;

use cgl_lp::{minimum_time, Case};
use std::ffi::{CStr, CString};
use std::ptr::null_mut;
use uavtraj::*;

fn last_error() -> String {
    // SAFETY: `uavtraj_last_error` never returns NULL and the string is NUL-terminated.
    unsafe { CStr::from_ptr(uavtraj_last_error()) }
        .to_string_lossy()
        .into_owned()
}

fn planner(toml: &str) -> *mut UavtrajPlanner {
    let text = CString::new(toml).unwrap();
    let mut p = null_mut();
    // SAFETY: valid string and out pointer.
    let s = unsafe { uavtraj_planner_create_from_toml(text.as_ptr(), &mut p) };
    assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
    p
}

fn size(p: *mut UavtrajPlanner) -> UavtrajProblemSize {
    let mut out = UavtrajProblemSize {
        degree: 0,
        nodes_per_phase: 0,
        phases: 0,
        variables: 0,
        constraints: 0,
    };
    // SAFETY: live handle, valid out pointer.
    let s = unsafe { uavtraj_planner_problem_size(p, &mut out) };
    assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
    out
}

/// Solves `p` cold (asserting `OK`), frees it and returns its result.
fn solve_and_free(p: *mut UavtrajPlanner) -> UavtrajResult {
    // SAFETY: `p` is a live handle, freed once here; `r` is a valid out pointer, and an all-zero
    // `UavtrajResult` is a valid value (numbers, bools false, enum 0 = MUMPS).
    unsafe {
        assert_eq!(
            uavtraj_planner_solve(p, 0),
            UavtrajStatus::Ok,
            "{}",
            last_error()
        );
        let mut r = std::mem::zeroed::<UavtrajResult>();
        assert_eq!(uavtraj_planner_result(p, &mut r), UavtrajStatus::Ok);
        uavtraj_planner_free(p);
        r
    }
}

#[test]
fn the_c_api_solves_degree_n_to_the_lp_optimum() {
    let case = Case::binding_control_box();
    for n in [4, 8] {
        let p = planner(&case.toml(n));
        assert_eq!(
            size(p),
            UavtrajProblemSize {
                degree: n,
                nodes_per_phase: n + 1,
                phases: 1,
                variables: 6 * (n + 1) + 2,
                constraints: 6 * (n + 1),
            }
        );
        let r = solve_and_free(p);
        let reference = minimum_time(&case, n);
        assert!(
            (r.duration - reference).abs() < 1e-6,
            "N = {n}: {} vs {reference}",
            r.duration
        );
    }
}

#[test]
fn the_lab_through_the_c_api_has_the_closed_form_size() {
    // One obstacle, two phases through a waypoint: per phase 6 (N + 1) + 2 variables; rows per
    // phase 6 (N + 1) + N segments + the nodes (N in the first phase, whose start is pinned,
    // N + 1 in the second) and one chaining row between the phases.
    let lab = include_str!("../../../scenarios/lab.toml")
        .replace("nodes = 16", "nodes = 6")
        .replace("waypoints = []", "waypoints = [[0.0, 1.5, 0.75]]");
    let p = planner(&lab);
    let n = 6;
    let got = size(p);
    // SAFETY: live handle.
    unsafe { uavtraj_planner_free(p) };
    assert_eq!(
        got,
        UavtrajProblemSize {
            degree: n,
            nodes_per_phase: n + 1,
            phases: 2,
            variables: 2 * (6 * (n + 1) + 2),
            constraints: 2 * (6 * (n + 1) + n) + n + (n + 1) + 1,
        }
    );
    // NULL is refused by name.
    // SAFETY: NULL handle and NULL output are the cases under test.
    let s = unsafe { uavtraj_planner_problem_size(null_mut(), null_mut()) };
    assert_eq!(s, UavtrajStatus::NullPointer);
}

/// `UavtrajResult::certified`: a static sphere of radius 1.9 m on the lab's route, whose N = 16
/// plan cuts it by about 12 mm between nodes without refinement, is converged but not certified
/// with `max_refinements = 0` and certified with the default refinements.
#[test]
fn the_c_result_says_whether_the_certificate_holds() {
    let lab = include_str!("../../../scenarios/lab.toml");
    let start = lab.find("\n[[obstacles]]").unwrap() + 1;
    let end = lab.find("[transcription]").unwrap();
    let sphere =
        "[[obstacles]]\nradius = 1.9\nmotion = \"static\"\nposition = [0.0, 0.0, 0.75]\n\n";
    let base = format!("{}{}{}", &lab[..start], sphere, &lab[end..]);
    for (refinements, certified) in [(0, false), (3, true)] {
        let text = base.replace(
            "max_refinements = 3",
            &format!("max_refinements = {refinements}"),
        );
        let p = planner(&text);
        let r = solve_and_free(p);
        assert!(r.converged);
        assert_eq!(r.certified, certified, "max_refinements = {refinements}");
        if certified {
            assert!(r.min_clearance >= -1e-4, "{}", r.min_clearance);
        } else {
            assert!(r.min_clearance < -5e-3, "{}", r.min_clearance);
        }
    }
}
