//! A failed or infeasible solve needs a better answer than the stale plan (issue 15, item 7): the
//! elastic re-solve, which keeps the largest common clearance, and a diagnosis that tells a
//! proved-infeasible problem from a local failure of Ipopt.

use planner::{Budget, Outcome, SolveMode};
use sim::closed_loop::{self, LoopConfig};
use sim::scenario::Scenario;
use std::time::Duration;

/// `doc[table][key] = value`, adding the key when the lab file does not spell it out.
fn set(doc: &mut toml::Table, table: &str, key: &str, value: toml::Value) {
    doc.get_mut(table)
        .and_then(|t| t.as_table_mut())
        .unwrap()
        .insert(key.into(), value);
}

/// The lab with `obstacles` and `edit`, and without the loop's safety filter: these tests are
/// about the planner's own fallbacks (elastic plans, escapes, margins), which the filter's dashes
/// would keep from being needed.
fn lab_with(obstacles: &str, edit: impl FnOnce(&mut toml::Table)) -> Scenario {
    let lab = include_str!("../../scenarios/lab.toml");
    let mut doc: toml::Table = toml::from_str(lab).unwrap();
    set(
        &mut doc,
        "experiment",
        "safety_filter",
        toml::Value::Boolean(false),
    );
    let obs: toml::Table = toml::from_str(obstacles).unwrap();
    doc.insert("obstacles".into(), obs["obstacles"].clone());
    edit(&mut doc);
    Scenario::from_toml_str(&toml::to_string(&doc).unwrap()).unwrap()
}

/// A corridor 0.2 m wide and 0.1 m high along x, blocked by a static sphere of radius 0.5 at its
/// middle: every path from start to goal crosses the plane x = 0 within the corridor's cross
/// section, whose farthest point from the centre is a corner at √(0.1² + 0.05²) m. So the
/// largest clearance any plan can keep is that distance minus R, and the elastic plan's radius
/// reduction must be σ* = 0.5 − √0.0125 = 0.388197 m.
fn corridor(elastic: bool) -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "static"
position = [0.0, 0.0, 0.75]
"#,
        |doc| {
            doc["uav"]["start"] = toml::Value::try_from([-1.5, 0.0, 0.75]).unwrap();
            doc["uav"]["goal"] = toml::Value::try_from([1.5, 0.0, 0.75]).unwrap();
            doc["bounds"]["position_lower"] = toml::Value::try_from([-2.0, -0.1, 0.7]).unwrap();
            doc["bounds"]["position_upper"] = toml::Value::try_from([2.0, 0.1, 0.8]).unwrap();
            set(doc, "solver", "elastic", toml::Value::Boolean(elastic));
            doc["solver"]["max_iterations"] = toml::Value::Integer(300);
        },
    )
}

#[test]
fn a_blocked_corridor_gives_the_elastic_plan_of_largest_clearance() {
    let s = corridor(true);
    let mut p = s.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(
        plan.regular_failed(),
        "the plain NLP is infeasible: {:?}",
        plan.attempts
    );
    assert!(
        plan.converged(),
        "the elastic re-solve converges: {:?}",
        plan.attempts
    );
    let sigma = plan.elastic.expect("an elastic plan");
    let expected = 0.5 - (0.1f64.powi(2) + 0.05f64.powi(2)).sqrt();
    assert!(
        (sigma - expected).abs() < 1e-4,
        "σ = {sigma}, closed form {expected}"
    );
    assert_eq!(plan.outcome(), Outcome::Elastic);
    assert!(!plan.certified);
    // Its certificate, against the true radius, is the clearance the corridor allows.
    assert!(
        (plan.min_clearance() + expected).abs() < 2e-3,
        "min clearance {} vs −{expected}",
        plan.min_clearance()
    );
    // The plan reaches the goal through the corridor, inside the box.
    let end = plan
        .trajectory
        .position(plan.trajectory.start_time() + plan.duration());
    assert!((end[0] - 1.5).abs() < 1e-6, "{end:?}");
    // The cheap proof does not see a corridor blocked in the middle: not "proved infeasible".
    assert!(!plan.infeasible);
}

#[test]
fn without_the_elastic_re_solve_the_blocked_corridor_gives_no_plan() {
    let s = corridor(false);
    let mut p = s.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(!plan.converged());
    assert_eq!(plan.elastic, None);
    assert_eq!(plan.outcome(), Outcome::Failed);
}

/// The corridor of [`corridor`] with the UAV at x = −0.5 and the sphere coming at it along the
/// corridor from x = 0.3 at 0.3 m/s, on its way to the goal behind the sphere. Every plan to the
/// goal crosses the sphere within a second or two. The UAV can retreat at 0.5 m/s, faster than
/// the sphere comes, so its clearance can only grow from the 0.8 − 0.5 = 0.3 m it has now: at
/// 0.5 − 0.3 = 0.2 m/s. The escape form counts it from the first node after the pinned start
/// on, at `t₁ = H (1 − cos(π/N))/2` (CGL nodes), so the largest smallest clearance it can plan
/// is 0.3 + 0.2 t₁ (plus what moving sideways in the corridor adds, under 0.1 mm there).
fn head_on(elastic: bool) -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "line"
position = [0.3, 0.0, 0.75]
velocity = [-0.3, 0.0, 0.0]
"#,
        |doc| {
            doc["uav"]["start"] = toml::Value::try_from([-0.5, 0.0, 0.75]).unwrap();
            doc["uav"]["goal"] = toml::Value::try_from([1.5, 0.0, 0.75]).unwrap();
            doc["bounds"]["position_lower"] = toml::Value::try_from([-2.0, -0.1, 0.7]).unwrap();
            doc["bounds"]["position_upper"] = toml::Value::try_from([2.0, 0.1, 0.8]).unwrap();
            doc["experiment"]["predictor"] = toml::Value::String("constant-velocity".into());
            set(doc, "solver", "elastic", toml::Value::Boolean(elastic));
            doc["solver"]["max_iterations"] = toml::Value::Integer(300);
        },
    )
}

#[test]
fn an_obstacle_coming_head_on_down_a_corridor_gives_the_escape_of_largest_clearance() {
    let s = head_on(true);
    let mut p = s.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.regular_failed(), "{:?}", plan.attempts);
    assert!(plan.converged(), "{:?}", plan.attempts);
    assert_eq!(plan.outcome(), Outcome::Escape, "{:?}", plan.attempts);
    let kept = plan.escape.expect("an escape");
    let h = planner::planner::ESCAPE_HORIZON_S;
    let n = s.transcription.nodes as f64;
    let t1 = h * (1.0 - (std::f64::consts::PI / n).cos()) / 2.0;
    let expected = 0.3 + 0.2 * t1;
    // Tolerance: the velocity box binds at the nodes only, so the polynomial may go a little
    // faster between the start and the first node.
    assert!(
        (kept - expected).abs() < 1e-3,
        "escape clearance {kept}, closed form {expected}"
    );
    // It flies for the escape horizon from the measured start, and its dense clearance holds.
    assert!((plan.duration() - planner::planner::ESCAPE_HORIZON_S).abs() < 1e-9);
    let t0 = plan.trajectory.start_time();
    let first = plan.trajectory.position(t0);
    assert!((first[0] + 0.5).abs() < 1e-9, "{first:?}");
    assert!(
        plan.min_clearance() > 0.3 - 5e-3,
        "dense clearance {}",
        plan.min_clearance()
    );
    // Retreating: 2 s later the sphere's centre is at x = −0.3, so the UAV must be at x ≤ −1.1.
    let end = plan.trajectory.position(t0 + plan.duration());
    assert!(end[0] <= -1.1 + 2e-3, "{end:?}");
    // It is still the plan for this goal (the loop adopts it), not a plan that reaches it.
    assert_eq!(plan.goal, [1.5, 0.0, 0.75]);
}

#[test]
fn without_the_fallbacks_the_head_on_obstacle_gives_no_plan() {
    let s = head_on(false);
    let mut p = s.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(!plan.converged());
    assert_eq!((plan.elastic, plan.escape), (None, None));
}

#[test]
fn the_total_budget_stops_the_fallbacks_and_keeps_the_plan_in_hand() {
    // Unbounded, the head-on case runs the cold solve, the elastic re-solves and the escape.
    let s = head_on(true);
    let mut p = s.planner().unwrap();
    let free = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(free.attempts.len() >= 3, "{:?}", free.attempts);
    assert!(free.attempts.iter().any(|a| a.elastic) && free.escape.is_some());
    // With no time at all, the cold solve stops at its first iteration and nothing follows it;
    // its point comes back as the plan, not as an error.
    let mut p = s.planner().unwrap();
    let none = Budget {
        total: Some(Duration::ZERO),
        ..Budget::default()
    };
    let plan = p.solve(SolveMode::Cold, &none).unwrap();
    assert_eq!(plan.attempts.len(), 1, "{:?}", plan.attempts);
    assert!(plan.attempts[0].iterations <= 1, "{:?}", plan.attempts);
    assert_eq!(plan.status, ipopt::Status::UserRequestedStop);
    assert_eq!((plan.elastic, plan.escape), (None, None));
    assert_eq!(plan.trajectory.phases.len(), 1);
    // A warm solve out of time gets no cold retry: one attempt, the stopped warm one (a stopped
    // warm solve with time left is retried cold).
    let lab = Scenario::lab();
    let mut p = lab.planner().unwrap();
    assert!(p
        .solve(SolveMode::Cold, &Budget::default())
        .unwrap()
        .converged());
    let warm = p.solve(SolveMode::Warm, &none).unwrap();
    assert_eq!(warm.attempts.len(), 1, "{:?}", warm.attempts);
    assert!(warm.attempts[0].warm && !warm.converged());
}

#[test]
fn a_uav_pinned_in_a_corner_by_a_fast_obstacle_is_proved_infeasible() {
    // The UAV sits near the corner (2, 2, 0.5) of the position box; an obstacle of radius 1 comes
    // at it along the diagonal at 2 m/s, four times the UAV's 0.5 m/s per axis. Within 0.5 s the
    // box of every position the UAV can reach lies inside the sphere.
    let s = lab_with(
        r#"
[[obstacles]]
radius = 1.0
motion = "line"
position = [0.3, 0.3, 0.75]
velocity = [1.4142135623730951, 1.4142135623730951, 0.0]
"#,
        |doc| {
            doc["uav"]["start"] = toml::Value::try_from([1.95, 1.95, 0.55]).unwrap();
            doc["uav"]["goal"] = toml::Value::try_from([-1.5, -1.5, 0.75]).unwrap();
            doc["experiment"]["predictor"] = toml::Value::String("constant-velocity".into());
        },
    );
    let mut p = s.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.regular_failed(), "{:?}", plan.attempts);
    assert!(plan.infeasible, "{:?}", plan.attempts);
    // The best answer still exists: an elastic plan that gives up clearance, never a fake clean one.
    assert_ne!(plan.outcome(), Outcome::Certified);
}

/// Crossing traffic from the issue's reproduction (planning margin off): the lab's circling drone (ω = 0.822 rad/s; run 37 of a 60-run crossing batch)
/// plus a second drone of radius 0.5 crossing at (0.329, 0.019) m/s, which pins the UAV against
/// the box's wall at x = 2. Without the elastic re-solve the plain NLP turns infeasible for 23
/// slots, the loop flies the stale plan plus the APF and collides (38 control steps, −8.2 cm);
/// with it, no collision.
fn crossing(elastic: bool) -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "circle"
center = [0.0, 0.0, 0.75]
circle_radius = 0.5
angular_speed = 0.8224279836934201
phase = 5.939934966635361

[[obstacles]]
radius = 0.5
motion = "line"
position = [-1.206567876646544, -0.028014682605036034, 0.75]
velocity = [0.3294481491186873, 0.018901327158588443, 0.0]
"#,
        |doc| {
            doc["experiment"]["duration_s"] = toml::Value::Float(10.0);
            // Without the planning margin, so that the elastic re-solve alone is tested.
            set(
                doc,
                "experiment",
                "planning_margin_m",
                toml::Value::Float(0.0),
            );
            set(doc, "solver", "elastic", toml::Value::Boolean(elastic));
        },
    )
}

#[test]
fn crossing_traffic_that_collided_on_the_stale_plan_is_flown_clear_with_elastic_plans() {
    let with = closed_loop::run(
        &crossing(true),
        &LoopConfig::from_scenario(&crossing(true)),
        None,
    )
    .unwrap()
    .summary;
    assert_eq!(with.collisions, 0, "min clearance {}", with.min_clearance_m);
    assert!(with.min_clearance_m > 0.0);
    // The plain NLP failed in some slots, and each of them got an elastic or an escape plan.
    let failed = with.infeasible_solves + with.local_failures + with.undetermined_failures;
    assert!(failed > 0, "{with:?}");
    assert_eq!(with.elastic_solves + with.escape_solves, failed, "{with:?}");
    assert_eq!(with.solve_failures, 0);

    // The same run without it: the test sees the defect it guards against.
    let without = closed_loop::run(
        &crossing(false),
        &LoopConfig::from_scenario(&crossing(false)),
        None,
    )
    .unwrap()
    .summary;
    assert!(without.collisions > 0, "{without:?}");
    assert!(without.solve_failures > 0);
    assert_eq!(without.elastic_solves, 0);
}

/// Run 310 of the stress batch (`scenarios/stress.batch.toml`): the circling drone at 1.39 rad/s
/// and a second, nearly static one at (−1.01, 0.40), position noise 1.7 mm and a command delay of
/// 10.5 ms. The flown path (latency, the APF's push along the drone's track) ends between the
/// two, where the plain NLP fails from t ≈ 14.4 s. With the bare safety radius and elastic plans
/// it collided 73 control steps (−17 cm); with the 3 cm planning margin as well, 9 steps
/// (−1.8 cm); with no fallback at all, −3 cm. Escape plans fly it out of the squeeze.
fn squeeze(margin: f64, fallbacks: bool) -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "circle"
center = [0.0, 0.0, 0.75]
circle_radius = 0.5
angular_speed = 1.387627634302615
phase = 4.914398818470355

[[obstacles]]
radius = 0.5
motion = "line"
position = [-1.0140028874173246, 0.39931490840344563, 0.75]
velocity = [0.008455893338367715, -0.014304405102079754, 0.0]
"#,
        |doc| {
            doc["experiment"]["duration_s"] = toml::Value::Float(17.0);
            doc["experiment"]["position_noise_m"] = toml::Value::Float(0.0017491481433321821);
            doc["experiment"]["command_delay_s"] = toml::Value::Float(0.010513824258604965);
            set(
                doc,
                "experiment",
                "planning_margin_m",
                toml::Value::Float(margin),
            );
            set(doc, "solver", "elastic", toml::Value::Boolean(fallbacks));
        },
    )
}

#[test]
fn escape_plans_fly_the_uav_out_of_a_squeeze_between_two_drones() {
    let default = sim::scenario::Experiment::default().planning_margin_m;
    for margin in [default, 0.0] {
        let s = squeeze(margin, true);
        let with = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None)
            .unwrap()
            .summary;
        assert_eq!(with.collisions, 0, "margin {margin}: {with:?}");
        assert!(with.escape_solves > 0, "margin {margin}: {with:?}");
        assert_eq!(with.planning_margin_m, margin);
    }
    // Without the fallbacks the test sees the collision it guards against; the clearance is
    // measured against the true radius.
    let s = squeeze(0.0, false);
    let without = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None)
        .unwrap()
        .summary;
    assert!(without.collisions > 0, "{without:?}");
    assert!(without.min_clearance_m < 0.0, "{without:?}");
    assert_eq!(without.escape_solves, 0);
}

/// Two static spheres of R = 0.5 at y = ±0.9 across a box of |y| ≤ 1.3 and z ∈ [0.5, 1]: every
/// path crosses the plane x = 0, where with their true radii the band |y| < 0.4 is free (the
/// straight line keeps 0.4 m from both). With one more metre around the first sphere (1.5 m) no
/// point of that cross-section is free: the big sphere leaves only y ≤ 0.9 − √(1.5² − 0.25²) =
/// −0.579, and the other sphere covers y ∈ (−0.9 − 0.433, −0.9 + 0.433) there, down past the box.
fn gate() -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "static"
position = [0.0, 0.9, 0.75]

[[obstacles]]
radius = 0.5
motion = "static"
position = [0.0, -0.9, 0.75]
"#,
        |doc| {
            doc["uav"]["start"] = toml::Value::try_from([-1.5, 0.0, 0.75]).unwrap();
            doc["uav"]["goal"] = toml::Value::try_from([1.5, 0.0, 0.75]).unwrap();
            doc["bounds"]["position_lower"] = toml::Value::try_from([-2.0, -1.3, 0.5]).unwrap();
            doc["bounds"]["position_upper"] = toml::Value::try_from([2.0, 1.3, 1.0]).unwrap();
            doc["solver"]["max_iterations"] = toml::Value::Integer(300);
        },
    )
}

#[test]
fn a_soft_margin_is_kept_while_it_can_be_and_given_up_before_the_true_radius() {
    // Kept: with 0.5 m around the second sphere only, the gate is still open but narrower (the
    // free band at x = 0 is y ∈ (0.1, 0.4) at z = 0.75, where the straight line y = 0 keeps only
    // 0.4 m), so the plain NLP converges and keeps the margin.
    let s = gate();
    let mut p = s.planner().unwrap();
    p.set_soft_margins(vec![0.0, 0.5]).unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(!plan.regular_failed(), "{:?}", plan.attempts);
    let second = plan.clearance.iter().find(|c| c.obstacle == 1).unwrap();
    assert!(
        second.min_margin_m >= 0.5 - 5e-3,
        "the soft margin is kept: clearance {} to the second sphere",
        second.min_margin_m
    );

    assert!(!plan.soft_margins_given_up());

    // Given up: with 1 m around the first sphere the gate is shut. The fallbacks plan with the
    // true radii, which leave the 0.8 m band open: a plan to the goal, no sphere cut, and no
    // radius to shrink.
    let mut p = s.planner().unwrap();
    p.set_soft_margins(vec![1.0, 0.0]).unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(
        plan.soft_margins_given_up(),
        "the softened NLP is infeasible"
    );
    assert!(plan.regular_failed());
    assert!(
        plan.converged() && plan.escape.is_none(),
        "{:?}",
        plan.attempts
    );
    assert!(
        plan.min_clearance() >= -1e-3,
        "no sphere is cut: {}",
        plan.min_clearance()
    );
    assert!(plan.elastic.is_some_and(|s| s < 1e-4), "{:?}", plan.elastic);
    let end = plan.trajectory.position(plan.trajectory.end_time());
    assert!(
        planner::vec3::dist(end, [1.5, 0.0, 0.75]) < 1e-3,
        "it reaches the goal: {end:?}"
    );

    // The same metre as a hard radius: the elastic plan would shrink both radii alike and cut
    // the second sphere by the common σ (about 5 cm at the best point of the shut
    // cross-section), so the planner gives the goal up for an escape.
    let mut hard = s.clone();
    hard.obstacles[0].radius = 1.5;
    let mut p = hard.planner().unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.regular_failed());
    let second = plan.clearance.iter().find(|c| c.obstacle == 1).unwrap();
    assert!(
        plan.escape.is_some() || second.min_margin_m < -0.02,
        "the hard margin costs the goal or the true radius: {} ({:?})",
        second.min_margin_m,
        plan.outcome(),
    );
}

#[test]
fn soft_margins_are_checked() {
    let mut p = gate().planner().unwrap();
    assert!(p.set_soft_margins(vec![0.1]).is_err(), "one per obstacle");
    assert!(p.set_soft_margins(vec![0.1, f64::NAN]).is_err());
    assert!(p.set_soft_margins(vec![-0.1, 0.0]).is_err());
    assert!(p.set_soft_margins(Vec::new()).is_ok(), "none");
}

/// Run 502 of the stress batch: the lab's circling drone and a patrol at 0.66 m/s, which turns its
/// corner (1, −1)… at t = 5.44 s, 0.13 s before it reaches the UAV. The loop answers a manoeuvre
/// only after the wait for a slot, the 0.1 s latency and the 0.09 s command delay: too late for
/// that corner, so the room has to be kept beforehand.
fn patrol_corner(reaction_s: Option<f64>) -> Scenario {
    lab_with(
        r#"
[[obstacles]]
radius = 0.5
motion = "circle"
center = [0.0, 0.0, 0.75]
circle_radius = 0.5
angular_speed = 0.7975379493159408
phase = 0.8093983857246388

[[obstacles]]
radius = 0.5
motion = "waypoints"
points = [[-0.6106626638632626, 1.0, 0.75], [1.0, 1.0, 0.75], [1.0, -1.0, 0.75], [-1.0, -1.0, 0.75]]
speed = 0.6638850686793
cyclic = true
"#,
        |doc| {
            doc["experiment"]["duration_s"] = toml::Value::Float(6.5);
            doc["experiment"]["position_noise_m"] = toml::Value::Float(0.019287488912248737);
            doc["experiment"]["command_delay_s"] = toml::Value::Float(0.09276668104881346);
            if let Some(r) = reaction_s {
                set(
                    doc,
                    "experiment",
                    "manoeuvre_reaction_s",
                    toml::Value::Float(r),
                );
            }
        },
    )
}

#[test]
fn a_patrol_that_has_turned_corners_gets_room_for_the_next_one() {
    // Without the manoeuvre margin the corner hits the UAV (47 colliding steps over 20 s in the
    // stress batch).
    let s = patrol_corner(Some(0.0));
    let without = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None).unwrap();
    assert!(
        without.summary.collisions > 0,
        "min clearance {}",
        without.summary.min_clearance_m
    );
    assert_eq!(without.summary.manoeuvre_margin_m, 0.0);
    // With it (by default 2 × 0.1 s + 0.093 s, times the patrol's |Δv| = 0.66 √2 at its right
    // angles: 0.275 m), no collision.
    let s = patrol_corner(None);
    let with = closed_loop::run(&s, &LoopConfig::from_scenario(&s), None).unwrap();
    assert_eq!(
        with.summary.collisions, 0,
        "min clearance {}",
        with.summary.min_clearance_m
    );
    let expected = 0.6638850686793 * 2f64.sqrt() * (0.2 + 0.09276668104881346);
    assert!(
        (with.summary.manoeuvre_margin_m - expected).abs() < 1e-6,
        "{} vs {expected}",
        with.summary.manoeuvre_margin_m
    );
}
