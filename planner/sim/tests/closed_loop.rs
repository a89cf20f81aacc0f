//! End-to-end tests of the closed loop (issue: APF, background re-solves, the 150 s lab).

use planner::obstacle::PredictorKind;
use planner::PlanError;
use sim::closed_loop::{run, FaultInjection, LoopConfig};
use sim::scenario::{LatencyModel, ObstacleMotion, ObstacleSpec, Scenario};

fn lab_config(s: &Scenario) -> LoopConfig {
    LoopConfig::from_scenario(s)
}

#[test]
fn the_150_s_lab_with_a_fixed_10_hz_optimizer_has_no_collision() {
    let s = Scenario::lab();
    let r = run(&s, &lab_config(&s), None).unwrap().summary;
    assert_eq!(r.collisions, 0, "{r:#?}");
    assert!(r.legs_completed >= 12, "{r:#?}");
    assert_eq!(r.solve_failures, 0, "{r:#?}");
    // Every adopted plan's certificate holds (292 of 1501 needed a refinement when this was
    // written): no plan cut the predicted sphere between its nodes.
    assert_eq!(r.uncertified_solves, 0, "{r:#?}");
    assert!(r.refined_solves > 0, "{r:#?}");
    assert!(r.min_clearance_m >= 0.0, "{r:#?}");
    assert!((r.optimizer_hz - 10.0).abs() < 0.5, "{}", r.optimizer_hz);
    assert!((r.control_hz - 60.0).abs() < 1e-9, "{}", r.control_hz);
}

#[test]
fn the_150_s_lab_with_measured_latency_has_no_collision() {
    let mut s = Scenario::lab();
    s.experiment.latency = LatencyModel::Measured;
    let r = run(&s, &lab_config(&s), None).unwrap().summary;
    assert_eq!(r.collisions, 0, "{r:#?}");
    assert!(r.legs_completed >= 12, "{r:#?}");
    assert_eq!(r.solve_failures, 0, "{r:#?}");
    assert!(r.min_clearance_m >= 0.0, "{r:#?}");
}

#[test]
fn eight_starting_phases_of_the_obstacle_give_no_collision() {
    for k in 0..8 {
        let mut s = Scenario::lab();
        s.experiment.duration_s = 45.0;
        if let ObstacleMotion::Circle { phase, .. } = &mut s.obstacles[0].motion {
            *phase = k as f64 * std::f64::consts::FRAC_PI_4;
        }
        let r = run(&s, &lab_config(&s), None).unwrap().summary;
        assert_eq!(r.collisions, 0, "phase {k}·π/4: {r:#?}");
        assert!(r.legs_completed >= 3, "phase {k}·π/4: {r:#?}");
    }
}

#[test]
fn without_the_apf_the_collision_count_is_reported() {
    let mut s = Scenario::lab();
    s.experiment.apf = false;
    s.experiment.predictor = PredictorKind::TurnRate;
    let r = run(&s, &lab_config(&s), None).unwrap().summary;
    assert!(!r.apf);
    assert_eq!(r.apf_max_correction_m, 0.0);
    assert!(r.legs_completed >= 10, "{r:#?}");
    eprintln!(
        "no APF, turn-rate predictor: {} collision steps in {} episodes, min clearance {:.4} m",
        r.collisions, r.collision_episodes, r.min_clearance_m
    );
}

#[test]
fn the_same_run_twice_gives_the_same_summary() {
    let mut s = Scenario::lab();
    s.experiment.duration_s = 30.0;
    s.experiment.position_noise_m = 0.005;
    s.experiment.seed = 42;
    let a = run(&s, &lab_config(&s), None).unwrap();
    let b = run(&s, &lab_config(&s), None).unwrap();
    let ja = serde_json::to_string(&a.summary.without_wall_clock()).unwrap();
    let jb = serde_json::to_string(&b.summary.without_wall_clock()).unwrap();
    assert_eq!(ja, jb);
    assert_eq!(a.steps, b.steps);
}

/// A UAV with no plan at all (every solve fails) hovers where it is, and an obstacle on a line
/// runs straight through that point: its centre is there at t = 5 s, so without the safety
/// filter the clearance reaches −R (closed form), and with it the UAV dashes out of the way.
#[test]
fn the_safety_filter_takes_a_hovering_uav_out_of_an_obstacles_way() {
    let mut s = Scenario::lab();
    s.uav.start = [-1.0, -1.0, 0.75];
    s.obstacles = vec![ObstacleSpec {
        radius: 0.5,
        motion: ObstacleMotion::Line {
            position: [1.0, -1.0, 0.75],
            velocity: [-0.4, 0.0, 0.0],
        },
    }];
    s.experiment.duration_s = 8.0;
    s.experiment.apf = false;
    let fly = |filter: bool| {
        let mut s = s.clone();
        s.experiment.safety_filter = filter;
        let mut c = lab_config(&s);
        c.faults.fail_every = Some(1);
        run(&s, &c, None).unwrap().summary
    };
    let off = fly(false);
    assert!(!off.safety_filter);
    assert_eq!(off.safety_filter_steps, 0);
    assert!((off.min_clearance_m + 0.5).abs() < 1e-9, "{off:#?}");
    let on = fly(true);
    assert!(on.safety_filter);
    assert!(on.safety_filter_steps > 0, "{on:#?}");
    assert_eq!(on.collisions, 0, "{on:#?}");
    assert!(on.min_clearance_m > 0.0, "{on:#?}");
}

#[test]
fn failed_and_slow_solves_do_not_stall_the_control_loop() {
    let s = Scenario::lab();
    let mut c = lab_config(&s);
    c.faults = FaultInjection {
        fail_every: Some(5),
        slow_every: Some(7),
        slow_latency_s: 1.0,
    };
    let r = run(&s, &c, None).unwrap();
    let sum = &r.summary;
    assert_eq!(r.steps.len(), 9000, "the control loop must keep its rate");
    assert_eq!(sum.collisions, 0, "{sum:#?}");
    // Every 5th slot is an injected failure: it ends without a plan, unless a goal switch
    // dropped it first (then it counts as dropped, not as a failure).
    let injected = sum.statuses.get("injected_failure").copied().unwrap_or(0);
    assert_eq!(injected, sum.solves / 5, "{sum:#?}");
    assert!(
        sum.solve_failures <= injected && sum.solve_failures + sum.solves_dropped >= injected,
        "{sum:#?}"
    );
    assert!(sum.legs_completed >= 10, "{sum:#?}");
}

#[test]
fn bad_experiment_values_give_named_errors() {
    let mut s = Scenario::lab();
    s.experiment.duration_s = -1.0;
    match run(&s, &lab_config(&Scenario::lab()), None) {
        Err(e) => assert!(e.to_string().contains("duration"), "{e}"),
        Ok(_) => panic!("a negative duration was accepted"),
    }
    let s = Scenario::lab();
    let mut c = lab_config(&s);
    c.control_rate_hz = 0.0;
    match run(&s, &c, None) {
        Err(PlanError::InvalidInput { field, .. }) => {
            assert_eq!(field, "experiment.control_rate_hz")
        }
        other => panic!("{other:?}"),
    }
}

/// Which time of the newest plan each `u_opt` mode commands, over 3 s of the lab with a fixed
/// 0.1 s latency: a plan started at `s` is adopted at `a = s + 0.1`; at a later `t` `elapsed`
/// commands its `u(t)`, `initial` its `u(s)`, and `adopted` its `u(s + t − a) = u(t − 0.1)`.
#[test]
fn each_u_opt_mode_commands_its_time_of_the_newest_plan() {
    use sim::scenario::UOptMode;
    let mut s = Scenario::lab();
    s.transcription.nodes = 8;
    s.experiment.duration_s = 3.0;
    let latency = s.experiment.latency_s;
    for (mode, lag) in [
        (UOptMode::Elapsed, None),
        (UOptMode::Initial, None),
        (UOptMode::Adopted, Some(latency)),
    ] {
        let mut config = lab_config(&s);
        config.u_opt = mode;
        config.record_plans = true;
        let r = run(&s, &config, None).unwrap();
        let adopted: Vec<_> = r
            .solves
            .iter()
            .filter_map(|rec| rec.plan.as_ref().map(|p| (rec.available_at, p.clone())))
            .collect();
        assert!(adopted.len() > 10, "{mode:?}: {} plans", adopted.len());
        let mut checked = 0;
        for step in &r.steps {
            // The plan in force: the last one adopted at or before this step.
            let Some((at, plan)) = adopted.iter().rev().find(|(a, _)| *a <= step.t + 1e-9) else {
                continue;
            };
            let start = plan.start_time();
            let expected = match mode {
                UOptMode::Elapsed => plan.control(step.t),
                UOptMode::Initial => plan.control(start),
                UOptMode::Adopted => {
                    // The first plan is solved before the loop and adopted at its start.
                    let lag = if *at == start { 0.0 } else { lag.unwrap() };
                    plan.control(step.t - lag)
                }
            };
            for a in 0..3 {
                assert!(
                    (step.u_opt[a] - expected[a]).abs() < 1e-12,
                    "{mode:?} at t = {}: {:?} vs {expected:?}",
                    step.t,
                    step.u_opt
                );
            }
            checked += 1;
        }
        assert!(checked > 150, "{mode:?}: {checked} steps");
    }
}

/// The first control step at or after `from` within `tolerance` of `w`.
fn first_pass(
    steps: &[sim::closed_loop::Step],
    w: [f64; 3],
    from: f64,
    tolerance: f64,
) -> Option<f64> {
    steps
        .iter()
        .find(|st| {
            st.t >= from
                && (0..3)
                    .map(|a| (st.position[a] - w[a]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    < tolerance
        })
        .map(|st| st.t)
}

#[test]
fn a_route_with_waypoints_is_flown_through_them_in_order_and_back() {
    // The shipped scenario: start → (1.5, −1.5) → (−1.5, 1.5) → goal, the lab's obstacle on its
    // circle. Before the loop dropped passed waypoints, the UAV held at the first one for ever.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/waypoints.toml"
    );
    let mut s = Scenario::from_file(path).unwrap();
    s.experiment.duration_s = 50.0;
    let config = lab_config(&s);
    let tol = config.goal_tolerance_m;
    let (w1, w2) = (s.uav.waypoints[0], s.uav.waypoints[1]);
    let r = run(&s, &config, None).unwrap();
    assert_eq!(r.summary.collisions, 0, "{:#?}", r.summary);
    let arrival = *r.goal_times.first().expect("the goal is reached");
    let t1 = first_pass(&r.steps, w1, 0.0, tol).expect("the first waypoint is passed");
    let t2 = first_pass(&r.steps, w2, t1, tol).expect("then the second");
    assert!(
        t2 < arrival,
        "waypoints at {t1} and {t2} s, goal at {arrival} s"
    );
    // Not through the second before the first: the route is flown in its order.
    assert!(first_pass(&r.steps, w2, 0.0, tol) == Some(t2), "{t1} {t2}");
    // The flight back visits them in reverse.
    let back2 = first_pass(&r.steps, w2, arrival, tol).expect("back through the second");
    let back1 = first_pass(&r.steps, w1, back2, tol).expect("then the first");
    assert!(
        first_pass(&r.steps, w1, arrival, tol) == Some(back1),
        "back at {back2} and {back1} s"
    );
}
