//! C callers see the elastic re-solve (issue 15, item 7): a plan from it is reported as such,
//! with its radius reduction, beside Ipopt's answer to the plain NLP.

use std::ffi::{CStr, CString};
use std::ptr::null_mut;
use uavtraj::*;

fn last_error() -> String {
    // SAFETY: `uavtraj_last_error` never returns NULL and the string is NUL-terminated.
    unsafe { CStr::from_ptr(uavtraj_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// The lab with a corridor 0.2 m wide and 0.1 m high blocked by a static sphere of radius 0.5 at
/// its middle: the largest clearance any plan keeps is √(0.1² + 0.05²) − 0.5 (the corridor's
/// corner at x = 0), so the elastic radius reduction is σ* = 0.5 − √0.0125.
fn corridor(elastic: bool) -> String {
    let lab = include_str!("../../../scenarios/lab.toml");
    let mut doc: toml::Table = toml::from_str(lab).unwrap();
    let obs: toml::Table = toml::from_str(
        "[[obstacles]]\nradius = 0.5\nmotion = \"static\"\nposition = [0.0, 0.0, 0.75]",
    )
    .unwrap();
    doc.insert("obstacles".into(), obs["obstacles"].clone());
    let put = |doc: &mut toml::Table, t: &str, k: &str, v: toml::Value| {
        doc.get_mut(t)
            .and_then(|x| x.as_table_mut())
            .unwrap()
            .insert(k.into(), v);
    };
    put(
        &mut doc,
        "uav",
        "start",
        toml::Value::try_from([-1.5, 0.0, 0.75]).unwrap(),
    );
    put(
        &mut doc,
        "uav",
        "goal",
        toml::Value::try_from([1.5, 0.0, 0.75]).unwrap(),
    );
    let lo = toml::Value::try_from([-2.0, -0.1, 0.7]).unwrap();
    let hi = toml::Value::try_from([2.0, 0.1, 0.8]).unwrap();
    put(&mut doc, "bounds", "position_lower", lo);
    put(&mut doc, "bounds", "position_upper", hi);
    put(&mut doc, "solver", "elastic", toml::Value::Boolean(elastic));
    put(
        &mut doc,
        "solver",
        "max_iterations",
        toml::Value::Integer(300),
    );
    toml::to_string(&doc).unwrap()
}

/// Creates, solves cold and frees a planner; returns the solve's status and the result.
fn solve(toml: &str) -> (UavtrajStatus, UavtrajResult) {
    let text = CString::new(toml).unwrap();
    let mut p = null_mut();
    // SAFETY: valid string, out pointer and handle, freed once; an all-zero `UavtrajResult` is
    // a valid value (numbers, bools false, enum 0 = MUMPS).
    unsafe {
        let s = uavtraj_planner_create_from_toml(text.as_ptr(), &mut p);
        assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
        let status = uavtraj_planner_solve(p, 0);
        let mut r = std::mem::zeroed::<UavtrajResult>();
        assert_eq!(uavtraj_planner_result(p, &mut r), UavtrajStatus::Ok);
        uavtraj_planner_free(p);
        (status, r)
    }
}

#[test]
fn an_elastic_plan_is_reported_with_its_radius_reduction() {
    let (status, r) = solve(&corridor(true));
    assert_eq!(status, UavtrajStatus::Ok, "{}", last_error());
    assert!(r.converged && r.elastic && !r.certified && !r.infeasible);
    let expected = 0.5 - (0.1f64.powi(2) + 0.05f64.powi(2)).sqrt();
    assert!(
        (r.radius_reduction - expected).abs() < 1e-4,
        "σ = {} vs {expected}",
        r.radius_reduction
    );
    // Ipopt's answer to the plain NLP is a failure; the elastic solve's is a success.
    assert!(matches!(r.ipopt_status, 0 | 1), "{}", r.ipopt_status);
    assert!(
        !matches!(r.regular_ipopt_status, 0 | 1),
        "{}",
        r.regular_ipopt_status
    );
}

#[test]
fn without_the_elastic_re_solve_the_c_caller_gets_solve_failed() {
    let (status, r) = solve(&corridor(false));
    assert_eq!(status, UavtrajStatus::SolveFailed);
    assert!(!r.converged && !r.elastic);
    assert_eq!(r.radius_reduction, 0.0);
    assert_eq!(r.ipopt_status, r.regular_ipopt_status);
}
