//! A converged plan must not look like a clean success when its polynomial cuts a sphere between
//! the nodes (issue 15, item 3): the planner refines it until the certificate holds, or reports
//! "converged, not certified".
//!
//! The case: the lab's route around a static sphere of radius 1.9 m at the origin, whose plans
//! cut the sphere by 12 mm (N = 16) and 35 mm (N = 32) between nodes without refinement. The
//! clearance is checked here by sampling the returned trajectory densely and measuring the
//! distance to the sphere's centre directly, not with the planner's certificate.

use planner::{Budget, Outcome, SolveMode};
use sim::scenario::Scenario;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");
const CENTRE: [f64; 3] = [0.0, 0.0, 0.75];
const R: f64 = 1.9;

fn big_sphere(nodes: usize, max_refinements: u32) -> String {
    sphere(nodes, max_refinements, R)
}

/// The lab with one static sphere of `radius` at `CENTRE`.
fn sphere(nodes: usize, max_refinements: u32, radius: f64) -> String {
    let lab = include_str!("../../../scenarios/lab.toml");
    let mut doc: toml::Table = toml::from_str(lab).unwrap();
    let obstacle: toml::Table = toml::from_str(&format!(
        "radius = {radius}\nmotion = \"static\"\nposition = [{}, {}, {}]",
        CENTRE[0], CENTRE[1], CENTRE[2]
    ))
    .unwrap();
    doc.insert(
        "obstacles".into(),
        toml::Value::Array(vec![obstacle.into()]),
    );
    doc["transcription"]["nodes"] = toml::Value::Integer(nodes as i64);
    doc["solver"]["max_refinements"] = toml::Value::Integer(i64::from(max_refinements));
    toml::to_string(&doc).unwrap()
}

/// min over a dense sampling of ‖x(t) − c‖ − R.
fn sampled_clearance(plan: &planner::Plan) -> f64 {
    let t0 = plan.trajectory.start_time();
    let t = plan.duration();
    (0..=8000)
        .map(|i| {
            let x = plan.trajectory.position(t0 + t * i as f64 / 8000.0);
            let d = ((x[0] - CENTRE[0]).powi(2)
                + (x[1] - CENTRE[1]).powi(2)
                + (x[2] - CENTRE[2]).powi(2))
            .sqrt();
            d - R
        })
        .fold(f64::INFINITY, f64::min)
}

fn solve(text: &str) -> planner::Plan {
    let s = Scenario::from_toml_str(text).unwrap();
    let mut p = s.planner().unwrap();
    p.solve(SolveMode::Cold, &Budget::default()).unwrap()
}

#[test]
fn without_refinement_the_cut_is_reported_as_not_certified() {
    for n in [16, 32] {
        let plan = solve(&big_sphere(n, 0));
        assert!(plan.converged(), "N = {n}: {:?}", plan.status);
        let cut = sampled_clearance(&plan);
        assert!(
            cut < -5e-3,
            "N = {n}: the case no longer cuts the sphere ({cut})"
        );
        assert!(!plan.certified, "N = {n}: cut {cut} m but certified");
        assert_eq!(plan.outcome(), Outcome::ConvergedNotCertified);
        assert_eq!(plan.refinements(), 0);
    }
}

#[test]
fn refinement_makes_the_plan_clear_the_sphere() {
    for n in [16, 32] {
        let plan = solve(&big_sphere(n, 3));
        assert!(plan.converged(), "N = {n}: {:?}", plan.status);
        assert!(plan.certified, "N = {n}");
        assert_eq!(plan.outcome(), Outcome::Certified);
        assert!(plan.refinements() >= 1, "N = {n}");
        let clearance = sampled_clearance(&plan);
        assert!(clearance > -1e-4, "N = {n}: still cuts by {clearance} m");
        // The refined plan flies around a slightly larger sphere: it is feasible for the true
        // one and can only be slower than the cutting plan.
        let cutting = solve(&big_sphere(n, 0));
        assert!(plan.duration() >= cutting.duration() - 1e-6, "N = {n}");
    }
}

#[test]
fn a_refined_inflation_is_carried_into_the_next_warm_solve() {
    let s = Scenario::from_toml_str(&big_sphere(16, 3)).unwrap();
    let mut p = s.planner().unwrap();
    let first = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(first.certified && first.refinements() >= 1, "{first:?}");
    assert_eq!(p.carried_inflation().len(), 1);

    // The same situation again and again. Without the carried inflation every warm solve would
    // fall back to the plain optimum, which cuts by 12 mm, and be refined. With it the carry
    // settles within a few solves (the dip is not linear in the radius, so the first carry can
    // fall short) and a warm solve is certified as it stands.
    let mut settled = None;
    for _ in 0..4 {
        let carried = p.carried_inflation().to_vec();
        let plan = p.solve(SolveMode::Warm, &Budget::default()).unwrap();
        assert!(plan.certified, "{plan:?}");
        assert!(sampled_clearance(&plan) > -1e-4);
        if plan.refinements() == 0 {
            settled = Some((carried, plan));
            break;
        }
    }
    let (carried, plan) = settled.expect("every warm solve needed a refinement");
    assert_eq!(carried.len(), 1);
    assert!(carried[0] > 5e-3 && carried[0] < 5e-2, "{carried:?}");

    // That plan is the plan of the sphere grown by exactly the carried inflation, solved by a
    // fresh planner without refinement (T changes by milliseconds per millimetre of radius).
    let reference = solve(&sphere(16, 0, R + carried[0]));
    assert!(reference.converged());
    assert!(
        (plan.duration() - reference.duration()).abs() < 1e-6,
        "carried {} s against {} s for the sphere grown by {} m",
        plan.duration(),
        reference.duration(),
        carried[0]
    );
    let unrefined = solve(&big_sphere(16, 0));
    assert!(plan.duration() - unrefined.duration() > 1e-4);
}

#[test]
fn the_carried_inflation_ends_with_the_encounter() {
    // The warm solve below starts from the detour around the big sphere and ends on the
    // straight route: more than the default 100 iterations for some carried inflations.
    let mut doc: toml::Table = toml::from_str(&big_sphere(16, 3)).unwrap();
    doc["solver"]["warm_max_iterations"] = toml::Value::Integer(500);
    let s = Scenario::from_toml_str(&toml::to_string(&doc).unwrap()).unwrap();
    let mut p = s.planner().unwrap();
    p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert_eq!(p.carried_inflation().len(), 1);
    // The sphere shrinks to 0.2 m and moves off the route, into a corner.
    let far = planner::obstacle::ObstacleModel::fixed([1.7, -1.7, 0.75], 0.2);
    p.set_obstacles(vec![far]).unwrap();
    let plan = p.solve(SolveMode::Warm, &Budget::default()).unwrap();
    // One warm attempt that converged: its plan, not a cold retry's, sets the carry.
    assert_eq!(plan.attempts.len(), 1, "{:?}", plan.attempts);
    assert!(plan.attempts[0].warm && plan.converged());
    assert!(plan.certified);
    assert!(plan.clearance[0].min_margin_m > 0.5, "{:?}", plan.clearance);
    assert!(
        p.carried_inflation().is_empty(),
        "{:?}",
        p.carried_inflation()
    );

    // A fresh planner with that obstacle from the start, cold, finds the same plan: the
    // inflation left no trace.
    let mut fresh = s.planner().unwrap();
    fresh.set_obstacles(vec![far]).unwrap();
    let reference = fresh.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(
        (plan.duration() - reference.duration()).abs() < 1e-6,
        "{} against {}",
        plan.duration(),
        reference.duration()
    );
}

#[test]
fn uavtraj_solve_and_batch_report_a_plan_that_is_not_certified() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("certificate");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("sphere.toml");
    std::fs::write(&file, big_sphere(16, 0)).unwrap();
    let o = Command::new(BIN)
        .args(["solve", file.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "solve_succeeded");
    assert_eq!(v["certified"], false);
    assert_eq!(v["outcome"], "converged_not_certified");

    let spec = dir.join("sphere.batch.toml");
    std::fs::write(
        &spec,
        format!(
            "run = \"solve\"\nbase = \"{}\"\n[[sweep]]\npath = \"solver.max_refinements\"\nvalues = [0, 3]\n",
            file.display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(BIN)
        .args([
            "batch",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("results.ndjson")).unwrap();
    let mut by_refinements = Vec::new();
    for line in text.lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        by_refinements.push((
            r["sweep"]["solver.max_refinements"].as_i64().unwrap(),
            r["ok"].as_bool().unwrap(),
            r["summary"]["outcome"].as_str().unwrap().to_owned(),
            r["error"].as_str().unwrap_or("").to_owned(),
        ));
    }
    by_refinements.sort();
    assert_eq!(by_refinements.len(), 2);
    assert!(!by_refinements[0].1, "{by_refinements:?}");
    assert_eq!(by_refinements[0].2, "converged_not_certified");
    assert!(
        by_refinements[0].3.contains("not certified"),
        "{by_refinements:?}"
    );
    assert!(by_refinements[1].1, "{by_refinements:?}");
    assert_eq!(by_refinements[1].2, "certified");
}
