//! End-to-end tests of the planner (issue: the paper's pseudospectral minimum-time problem).

use autodiff::{check_derivatives, CheckSettings};
use ipopt::Problem;
use planner::constraints::ConstraintVariant;
use planner::obstacle::{ObstacleModel, Prediction, PredictorKind};
use planner::transcription::CostKind;
use planner::{Budget, PlanError, Planner, SolveMode};
use sim::scenario::{ObstacleMotion, ObstacleSpec, Scenario};

fn lab_without_obstacles() -> Scenario {
    let mut s = Scenario::lab();
    s.obstacles.clear();
    s
}

fn static_obstacle(center: [f64; 3], radius: f64) -> ObstacleSpec {
    ObstacleSpec {
        radius,
        motion: ObstacleMotion::Static { position: center },
    }
}

fn solve(s: &Scenario) -> planner::Plan {
    let mut p = s.planner().expect("planner");
    p.solve(SolveMode::Cold, &Budget::default()).expect("solve")
}

#[test]
fn without_obstacles_the_pure_time_optimum_is_the_analytic_six_seconds() {
    for n in [8, 16, 32] {
        let mut s = lab_without_obstacles();
        s.transcription.nodes = n;
        s.transcription.cost = CostKind::Time;
        let plan = solve(&s);
        assert!(plan.converged(), "N = {n}: {}", plan.status);
        assert!(
            (plan.duration() - 6.0).abs() < 1e-6,
            "N = {n}: T = {}",
            plan.duration()
        );
    }
}

#[test]
fn set_waypoints_changes_the_route_and_the_nlp_with_it() {
    let n = 16;
    let mut s = lab_without_obstacles();
    s.transcription.nodes = n;
    s.transcription.cost = CostKind::Time;
    let mut planner = s.planner().unwrap();
    let corner = [1.5, -1.5, 0.75];
    planner.set_waypoints(vec![corner]).unwrap();
    // One phase per leg, 6 (N + 1) + 2 variables each.
    assert_eq!(planner.num_variables(), 2 * (6 * (n + 1) + 2));
    let plan = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.converged(), "{}", plan.status);
    // 3 m along x, then 3 m along y, each at the 0.5 m/s of the velocity box: 6 s + 6 s.
    assert!(
        (plan.duration() - 12.0).abs() < 1e-6,
        "T = {}",
        plan.duration()
    );
    let first = &plan.trajectory.phases[0];
    let at = plan.trajectory.position(first.start_time + first.duration);
    assert!((0..3).all(|a| (at[a] - corner[a]).abs() < 1e-9), "{at:?}");
    // Back to the straight route: one phase, the diagonal's 6 s.
    planner.set_waypoints(Vec::new()).unwrap();
    assert_eq!(planner.num_variables(), 6 * (n + 1) + 2);
    let plan = planner.solve(SolveMode::Warm, &Budget::default()).unwrap();
    assert!(plan.converged() && !plan.warm(), "{}", plan.status);
    assert!(
        (plan.duration() - 6.0).abs() < 1e-6,
        "T = {}",
        plan.duration()
    );
    assert!(matches!(
        planner.set_waypoints(vec![[f64::NAN, 0.0, 0.75]]),
        Err(PlanError::InvalidInput { .. })
    ));
}

#[test]
fn the_regularized_cost_stays_within_one_percent_of_the_minimum_time() {
    for n in [8, 16, 32] {
        let mut s = lab_without_obstacles();
        s.transcription.nodes = n;
        s.transcription.cost = CostKind::Regularized;
        let plan = solve(&s);
        assert!(plan.converged(), "N = {n}: {}", plan.status);
        assert!(
            (plan.duration() - 6.0).abs() < 0.06,
            "N = {n}: T = {}",
            plan.duration()
        );
    }
}

/// Every constraint row of the NLP at the plan's point lies within its bounds (to `tol`).
fn assert_constraints_hold(planner: &mut Planner, x: &[f64], tol: f64) {
    let nlp = planner.nlp_mut();
    let m = nlp.num_constraints();
    let (mut xl, mut xu, mut gl, mut gu) = (
        vec![0.0; x.len()],
        vec![0.0; x.len()],
        vec![0.0; m],
        vec![0.0; m],
    );
    Problem::bounds(nlp, &mut xl, &mut xu, &mut gl, &mut gu);
    let mut g = vec![0.0; m];
    nlp.constraints_at(x, &mut g);
    for i in 0..m {
        assert!(
            g[i] >= gl[i] - tol && g[i] <= gu[i] + tol,
            "row {i}: {} not in [{}, {}]",
            g[i],
            gl[i],
            gu[i]
        );
    }
}

/// An independent dense check of the certificate: sample the trajectory finely and compare.
fn independent_min_margin(plan: &planner::Plan, k: usize) -> f64 {
    let traj = &plan.trajectory;
    let o = &plan.obstacles[k];
    let (t0, t1) = (traj.start_time(), traj.end_time());
    (0..=20000)
        .map(|i| {
            let t = t0 + (t1 - t0) * i as f64 / 20000.0;
            let x = traj.position(t);
            let p = o.position_at_f64(t);
            ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt()
                - o.radius
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn static_obstacles_are_avoided_and_the_certificate_is_right() {
    let one = vec![static_obstacle([0.0, 0.0, 0.75], 0.5)];
    let two = vec![
        static_obstacle([0.0, 0.0, 0.75], 0.5),
        static_obstacle([0.9, -0.6, 0.75], 0.3),
    ];
    for obstacles in [one, two] {
        let mut s = Scenario::lab();
        s.obstacles = obstacles;
        let mut planner = s.planner().unwrap();
        let plan = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
        assert!(plan.converged(), "{}", plan.status);
        assert!(
            plan.duration() > 6.0,
            "an obstacle on the diagonal must cost time: T = {}",
            plan.duration()
        );
        assert_constraints_hold(&mut planner, &plan.iterate.x, 1e-6);
        assert_eq!(plan.clearance.len(), s.obstacles.len());
        for c in &plan.clearance {
            let dense = independent_min_margin(&plan, c.obstacle);
            // The certificate samples 20 points per segment, the check 20000 along the whole path.
            assert!(
                c.min_margin_m >= dense - 1e-9,
                "certificate {} below the dense minimum {dense}",
                c.min_margin_m
            );
            assert!(
                c.min_margin_m - dense < 2e-3,
                "certificate {} misses the dense minimum {dense}",
                c.min_margin_m
            );
            assert!(
                dense > -0.02,
                "the polynomial dips {dense} m into obstacle {}",
                c.obstacle
            );
        }
    }
}

#[test]
fn waypoints_are_visited_in_order() {
    let mut s = lab_without_obstacles();
    s.uav.waypoints = vec![[1.5, -1.5, 0.75], [0.0, 0.0, 0.9]];
    let plan = solve(&s);
    assert!(plan.converged(), "{}", plan.status);
    assert_eq!(plan.trajectory.phases.len(), 3);
    let mut t = plan.trajectory.start_time();
    for (k, w) in s.uav.waypoints.iter().enumerate() {
        t += plan.trajectory.phases[k].duration;
        let x = plan.trajectory.position(t);
        for a in 0..3 {
            assert!((x[a] - w[a]).abs() < 1e-6, "waypoint {k}: {x:?} vs {w:?}");
        }
    }
    // Leg 1 is 3 m along y at 0.5 m/s: at least 6 s.
    assert!(plan.trajectory.phases[0].duration >= 6.0 - 1e-6);
}

#[test]
fn a_predicted_moving_obstacle_is_avoided_where_a_frozen_one_is_hit() {
    let s = Scenario::from_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/moving-obstacle.toml"
    ))
    .unwrap();
    let truth = |t: f64| s.obstacle_position(0, t);
    let radius = s.obstacles[0].radius;
    let min_true_margin = |plan: &planner::Plan| {
        let tr = &plan.trajectory;
        (0..=4000)
            .map(|i| {
                let t = tr.start_time() + tr.duration() * i as f64 / 4000.0;
                let (x, p) = (tr.position(t), truth(t));
                ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt()
                    - radius
            })
            .fold(f64::INFINITY, f64::min)
    };
    let mut frozen = s.clone();
    frozen.experiment.predictor = PredictorKind::Static;
    let frozen_plan = solve(&frozen);
    assert!(frozen_plan.converged());
    let mut predicted = s.clone();
    predicted.experiment.predictor = PredictorKind::ConstantVelocity;
    let predicted_plan = solve(&predicted);
    assert!(predicted_plan.converged(), "{}", predicted_plan.status);
    let (mf, mp) = (
        min_true_margin(&frozen_plan),
        min_true_margin(&predicted_plan),
    );
    assert!(
        mf < 0.0,
        "the frozen-obstacle plan should hit the moving obstacle (margin {mf})"
    );
    assert!(
        mp > -0.01,
        "the predicted-obstacle plan should clear it (margin {mp})"
    );
}

/// A warm re-solve is measured against what the planner would do without it: a cold solve from a
/// fresh guess at the same state. Over the first half second of the lab (the UAV advanced along
/// the first plan, the obstacle predicted at each time), each warm re-solve takes fewer iterations
/// than that cold solve, and all of them together at most two thirds. (This test used to compare
/// with the first cold solve, 74 iterations from the paper's guess; with the lifted guess that
/// solve takes 30, and the first warm re-solve, as the contact with the obstacle changes, 16.
/// Here: warm 16, 4, 3, 18, 6 against cold 32, 25, 25, 24, 25. docs/performance-log.md,
/// eighth step.)
#[test]
fn warm_re_solves_take_fewer_iterations_than_cold_solves_of_the_same_state() {
    let s = Scenario::lab();
    let mut planner = s.planner().unwrap();
    let first = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(first.converged());
    let (mut warm_total, mut cold_total) = (0, 0);
    let mut previous = first.clone();
    for step in 1..=5 {
        let dt = 0.1 * step as f64;
        let start = previous.trajectory.position(dt);
        let obstacles = vec![s.prediction_at(0, dt, PredictorKind::TurnRate)];
        planner.set_start(start, dt).unwrap();
        planner.set_obstacles(obstacles.clone()).unwrap();
        let warm = planner.solve(SolveMode::Warm, &Budget::default()).unwrap();
        assert!(warm.converged(), "t = {dt}: {}", warm.status);
        assert!(warm.warm() && !warm.retried_cold(), "t = {dt}");
        let mut fresh = s.planner().unwrap();
        fresh.set_start(start, dt).unwrap();
        fresh.set_obstacles(obstacles).unwrap();
        let cold = fresh.solve(SolveMode::Cold, &Budget::default()).unwrap();
        assert!(cold.converged(), "t = {dt}: {}", cold.status);
        assert!(
            warm.iterations() < cold.iterations(),
            "t = {dt}: warm {} cold {}",
            warm.iterations(),
            cold.iterations()
        );
        warm_total += warm.iterations();
        cold_total += cold.iterations();
        previous = warm;
    }
    assert!(
        3 * warm_total <= 2 * cold_total,
        "warm {warm_total} cold {cold_total} iterations"
    );
}

/// The collocation rows `Σ_j D_ij x_j − T K (u_i − x_i)` of the first phase at `x`, computed
/// here from the differentiation matrix rather than through the NLP.
fn first_phase_collocation(planner: &Planner, gains: [f64; 3], x: &[f64]) -> Vec<f64> {
    let tr = planner.transcription();
    let (l, cgl) = (tr.layout, &tr.cgl);
    let nodes = cgl.len();
    let mut rows = Vec::new();
    for i in 0..nodes {
        for (a, &k) in gains.iter().enumerate() {
            let dx: f64 = (0..nodes).map(|j| cgl.d(i, j) * x[l.x(0, j, a)]).sum();
            rows.push(dx - x[l.t(0)] * k * (x[l.u(0, i, a)] - x[l.x(0, i, a)]));
        }
    }
    rows
}

#[test]
fn a_start_off_the_plan_is_moved_along_the_dynamics_in_the_warm_start() {
    let mut s = Scenario::lab();
    // Unequal gains, so that an axis mixed up with another shows.
    s.uav.gains = [1.0, 2.0, 0.5];
    let mut planner = s.planner().unwrap();
    let cold = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(cold.converged(), "{}", cold.status);
    let t0 = 0.1;
    let on_plan = cold.trajectory.position(t0);
    planner.set_start(on_plan, t0).unwrap();
    let resampled = planner.warm_start_point().unwrap().x;
    // Ahead of the plan on x and y, which it flies at the speed bound: taking the offset back
    // slows the UAV down. Behind it, the way back would need more speed than the velocity box
    // allows, and the warm start moves the commands into the box instead (next test).
    let delta = [0.03, 0.02, 0.01];
    let off_plan: [f64; 3] = std::array::from_fn(|a| on_plan[a] + delta[a]);
    planner.set_start(off_plan, t0).unwrap();
    let moved = planner.warm_start_point().unwrap().x;

    let l = planner.transcription().layout;
    let last = planner.transcription().cgl.len() - 1;
    for a in 0..3 {
        assert_eq!(moved[l.x(0, 0, a)], off_plan[a]);
        // The phase still ends where the plan's did (the goal here).
        assert!((moved[l.x(0, last, a)] - resampled[l.x(0, last, a)]).abs() < 1e-12);
        assert_eq!(moved[l.x(0, last, a)], s.uav.goal[a]);
    }
    // The resampled polynomials meet the dynamics only approximately between the old nodes; the
    // displacement must add next to nothing to that. Pinning node 0 alone would add D_i0 δ_a:
    // |D_00| = (2N² + 1)/3 = 171 at N = 16, so about 5 on the x row of node 0 (4.95 when this
    // was written; 1e-8 with the move).
    let (r0, r1) = (
        first_phase_collocation(&planner, s.uav.gains, &resampled),
        first_phase_collocation(&planner, s.uav.gains, &moved),
    );
    // Rows whose command either start has on a bound of the velocity or control box are left
    // out: there the warm start moved the command into the box (the next test), which leaves a
    // residual of its own.
    let data = planner.data();
    let on_a_bound = |x: &[f64], i: usize, a: usize| {
        let (xi, ui) = (x[l.x(0, i, a)], x[l.u(0, i, a)]);
        let k = s.uav.gains[a];
        [
            xi + data.velocity_box.0[a] / k,
            xi + data.velocity_box.1[a] / k,
            data.control_box.0[a],
            data.control_box.1[a],
        ]
        .contains(&ui)
    };
    let free: Vec<usize> = (0..r0.len())
        .filter(|&k| !on_a_bound(&resampled, k / 3, k % 3) && !on_a_bound(&moved, k / 3, k % 3))
        .collect();
    assert!(
        2 * free.len() > r0.len(),
        "{} of {} rows free",
        free.len(),
        r0.len()
    );
    let added = free
        .iter()
        .map(|&k| (r0[k] - r1[k]).abs())
        .fold(0.0, f64::max);
    assert!(
        added < 1e-3,
        "the displacement adds {added} to the collocation rows"
    );
    // And it is not just the first node that moved: the displacement decays along the phase.
    let node = |x: &[f64], i: usize| x[l.x(0, i, 0)];
    let (d1, d2) = (
        node(&moved, 1) - node(&resampled, 1),
        node(&moved, 2) - node(&resampled, 2),
    );
    assert!(0.0 < d2 && d2 < d1 && d1 < delta[0], "{d1} {d2}");
}

/// A start behind the plan, which flies at the speed bound: the start's relaxation would take
/// the offset back faster than the velocity box allows, and the warm start's commands are moved
/// into the box. Checked against the box itself, from the iterate's own positions and commands:
/// every node's `K (u − x)` lies in it, and some command sits exactly on the bound
/// `x + v_U / K`, which only the move puts there.
#[test]
fn a_start_behind_the_plan_keeps_the_warm_start_in_the_velocity_box() {
    let s = Scenario::lab();
    let mut planner = s.planner().unwrap();
    let cold = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(cold.converged(), "{}", cold.status);
    let t0 = 0.1;
    let on_plan = cold.trajectory.position(t0);
    // The plan's velocity at t0: at the bound on x and y (the diagonal at 0.5 m/s per axis).
    let v = cold.trajectory.velocity(t0);
    assert!(v[0] > 0.49 && v[1] > 0.49, "{v:?}");
    let behind = [on_plan[0] - 0.05, on_plan[1] - 0.05, on_plan[2]];
    planner.set_start(behind, t0).unwrap();
    let x = planner.warm_start_point().unwrap().x;
    let l = planner.transcription().layout;
    let data = planner.data();
    let (lo, hi) = data.velocity_box;
    let mut on_bound = 0;
    for i in 0..planner.transcription().cgl.len() {
        for a in 0..3 {
            let (xi, ui) = (x[l.x(0, i, a)], x[l.u(0, i, a)]);
            let speed = s.uav.gains[a] * (ui - xi);
            assert!(
                lo[a] - 1e-12 <= speed && speed <= hi[a] + 1e-12,
                "node {i} axis {a}: K (u − x) = {speed}"
            );
            on_bound += usize::from(ui == xi + hi[a] / s.uav.gains[a]);
        }
    }
    assert!(on_bound > 0, "no command was moved onto the bound");
    // The warm solve from it converges.
    let plan = planner.solve(SolveMode::Warm, &Budget::default()).unwrap();
    assert!(plan.converged() && plan.warm(), "{}", plan.status);
}

#[test]
fn every_variant_and_cost_converges_with_one_and_two_obstacles() {
    for variant in [
        ConstraintVariant::Paper,
        ConstraintVariant::PaperSquared,
        ConstraintVariant::Segment,
    ] {
        for cost in [CostKind::Time, CostKind::Regularized] {
            for two in [false, true] {
                let mut s = Scenario::lab();
                s.transcription.constraint = variant;
                s.transcription.cost = cost;
                if two {
                    s.obstacles.push(static_obstacle([0.9, -0.6, 0.75], 0.3));
                }
                let plan = solve(&s);
                assert!(
                    plan.converged(),
                    "{variant:?} {cost:?} two={two}: {}",
                    plan.status
                );
                assert!(
                    plan.min_clearance() > -0.05,
                    "{variant:?} {cost:?}: clearance {}",
                    plan.min_clearance()
                );
            }
        }
    }
}

#[test]
fn a_start_slightly_outside_the_position_box_still_solves() {
    let mut s = Scenario::lab();
    s.uav.start = [-2.03, -1.5, 0.47];
    let plan = solve(&s);
    assert!(plan.converged(), "{}", plan.status);
    let x0 = plan.trajectory.position(0.0);
    assert!(
        (x0[0] + 2.03).abs() < 1e-9 && (x0[2] - 0.47).abs() < 1e-9,
        "start not pinned: {x0:?}"
    );
}

#[test]
fn invalid_inputs_give_named_errors() {
    let mut p = Scenario::lab().planner().unwrap();
    match p.set_start([f64::NAN, 0.0, 0.75], 0.0) {
        Err(PlanError::InvalidInput { field, .. }) => assert_eq!(field, "start[0]"),
        other => panic!("{other:?}"),
    }
    let bad = ObstacleModel {
        position: [0.0, 0.0, 0.75],
        radius: -0.5,
        prediction: Prediction::Static,
        t_ref: 0.0,
    };
    match p.set_obstacles(vec![bad]) {
        Err(PlanError::InvalidInput { field, .. }) => assert_eq!(field, "obstacles[0].radius"),
        other => panic!("{other:?}"),
    }
    match p.set_obstacles(vec![]) {
        Err(PlanError::StructureChanged(_)) => {}
        other => panic!("{other:?}"),
    }
    let inside = ObstacleModel {
        position: [1.5, 1.5, 0.75],
        radius: 0.5,
        prediction: Prediction::Static,
        t_ref: 0.0,
    };
    p.set_obstacles(vec![inside]).unwrap();
    match p.solve(SolveMode::Cold, &Budget::default()) {
        Err(PlanError::InvalidInput { field, reason }) => {
            assert_eq!(field, "goal");
            assert!(reason.contains("inside"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_derivatives_of_the_whole_lab_problem_pass_the_checker() {
    for variant in [
        ConstraintVariant::Paper,
        ConstraintVariant::PaperSquared,
        ConstraintVariant::Segment,
    ] {
        let mut s = Scenario::lab();
        s.transcription.constraint = variant;
        s.transcription.nodes = 8;
        let mut planner = s.planner().unwrap();
        let plan = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
        let report = check_derivatives(
            planner.nlp_mut(),
            &plan.iterate.x,
            &CheckSettings::default(),
        )
        .unwrap();
        assert!(report.passes(1e-6), "{variant:?}:\n{report}");
    }
}

/// The lab's first plan leaves the plane `z = 0.75` of the start, the goal and the obstacle's
/// centre (over the obstacle or under it: the box `z ∈ [0.5, 1]` is symmetric about that plane,
/// so both are optimal) and keeps the straight diagonal, whose `T` is `max_a |Δ_a| / v_a =
/// 3 / 0.5 = 6` s: the change of height is free, `x` and `y` fly at their speed bound and `z`
/// idles. The paper's guess lies on that plane, which the NLP is mirror-symmetric about; the
/// lifted guess starts off it and reaches an optimum of the same `T` in fewer iterations
/// (docs/performance-log.md, eighth step: 74 → 30 at N = 16).
#[test]
fn the_lifted_guess_reaches_an_optimum_off_the_plane_in_fewer_iterations() {
    let mut s = Scenario::lab();
    s.transcription.nodes = 16;
    let data = s.problem_data(0.0, s.effective_predictor());
    let degree = planner::Degree::new(16).unwrap();
    let mut results = Vec::new();
    for lift in [true, false] {
        let mut config = s.solver_config();
        config.lift_guess = lift;
        let mut p = Planner::new(degree, data.clone(), &config).unwrap();
        let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
        assert!(plan.converged(), "lift {lift}: {}", plan.status);
        assert!(
            (plan.duration() - 6.0).abs() < 1e-3,
            "lift {lift}: T = {}",
            plan.duration()
        );
        let off = (0..=600)
            .map(|k| (plan.trajectory.position(plan.duration() * k as f64 / 600.0)[2] - 0.75).abs())
            .fold(0.0, f64::max);
        assert!(
            off > 0.2,
            "lift {lift}: the plan stays within {off} m of the plane"
        );
        results.push((plan.iterations(), plan.duration()));
    }
    let ((lifted, t_lifted), (paper, t_paper)) = (results[0], results[1]);
    assert!(
        lifted < paper,
        "lifted {lifted} iterations, paper's guess {paper}"
    );
    assert!(
        (t_lifted - t_paper).abs() < 1e-9,
        "T {t_lifted} against {t_paper}"
    );
}

/// The coarse start (`SolverConfig::coarse_degree`) of a cold solve at N = 64: the degree-16
/// solve, then N = 64 from its solution. The reference is the direct solve from the fresh guess
/// (coarse start off): the same plan or its mirror image (the lab's N = 64 optima; other
/// scenarios can end in another local optimum), and the fine solve from the coarse solution
/// takes under half the direct solve's iterations, which a badly resampled start would not:
/// 15 against 40 at N = 64. (This test ran at N = 32, 14 against 44, until the cold solves' own
/// `mu_init` ([`planner::planner::COLD_MU_INIT`]) cut the direct N = 32 solve to 22.)
#[test]
fn the_coarse_start_reaches_the_direct_plan_in_fewer_fine_iterations() {
    let mut s = Scenario::lab();
    s.transcription.nodes = 64;
    s.solver.max_refinements = 0;
    let data = s.problem_data(0.0, s.effective_predictor());
    let degree = planner::Degree::new(64).unwrap();
    let with = s.solver_config();
    assert_eq!(with.coarse_degree.map(|d| d.get()), Some(16));
    let mut without = with.clone();
    without.coarse_degree = None;
    let mut coarse_planner = Planner::new(degree, data.clone(), &with).unwrap();
    let mut direct_planner = Planner::new(degree, data, &without).unwrap();
    assert_eq!(coarse_planner.coarse_degree().map(|d| d.get()), Some(16));
    assert_eq!(direct_planner.coarse_degree(), None);
    let coarse = coarse_planner
        .solve(SolveMode::Cold, &Budget::default())
        .unwrap();
    let direct = direct_planner
        .solve(SolveMode::Cold, &Budget::default())
        .unwrap();
    assert!(coarse.converged() && direct.converged());
    assert_eq!(direct.attempts.len(), 1);
    assert!(!direct.attempts[0].coarse);
    assert_eq!(coarse.attempts.len(), 2);
    assert!(coarse.attempts[0].coarse && coarse.attempts[0].status.is_success());
    assert!(!coarse.attempts[1].coarse && !coarse.attempts[1].warm);
    assert!(!coarse.retried_cold() && coarse.regular_status().is_success());
    assert_eq!(
        coarse.total_iterations(),
        coarse.attempts[0].iterations + coarse.iterations()
    );
    assert!(
        2 * coarse.iterations() < direct.iterations(),
        "fine {} iterations from the coarse start, {} from the fresh guess",
        coarse.iterations(),
        direct.iterations()
    );
    assert!((coarse.duration() - direct.duration()).abs() < 1e-6);
    // The lab is mirror-symmetric about the plane z = 0.75 (see the lifted-guess test above), so
    // the two may fly the same plan over the obstacle and under it.
    let apart = |mirror: bool| {
        (0..=200)
            .map(|k| {
                let t = direct.duration() * k as f64 / 200.0;
                let (a, mut b) = (coarse.trajectory.position(t), direct.trajectory.position(t));
                if mirror {
                    b[2] = 1.5 - b[2];
                }
                (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    };
    let (same, mirrored) = (apart(false), apart(true));
    assert!(
        same.min(mirrored) < 1e-2,
        "the plans are {same} m apart ({mirrored} m mirrored)"
    );
}

/// A coarse solve that fails (here: stopped by the iteration budget) leaves the cold solve to
/// start from the fresh guess, exactly as without the coarse start.
#[test]
fn a_failed_coarse_start_falls_back_to_the_fresh_guess() {
    let mut s = Scenario::lab();
    s.transcription.nodes = 64;
    s.solver.max_refinements = 0;
    s.solver.elastic = false;
    let data = s.problem_data(0.0, s.effective_predictor());
    let degree = planner::Degree::new(64).unwrap();
    let with = s.solver_config();
    let mut without = with.clone();
    without.coarse_degree = None;
    let budget = Budget {
        max_iterations: Some(3),
        ..Budget::default()
    };
    let mut coarse_planner = Planner::new(degree, data.clone(), &with).unwrap();
    let mut direct_planner = Planner::new(degree, data, &without).unwrap();
    let plan = coarse_planner.solve(SolveMode::Cold, &budget).unwrap();
    let direct = direct_planner.solve(SolveMode::Cold, &budget).unwrap();
    assert_eq!(plan.attempts.len(), 2);
    assert!(plan.attempts[0].coarse && !plan.attempts[0].status.is_success());
    assert!(!plan.attempts[1].coarse);
    assert_eq!(plan.attempts[1].iterations, direct.attempts[0].iterations);
    assert!(!plan.converged());
    let start = |p: &mut Planner| {
        let mut x = vec![0.0; p.nlp_mut().num_variables()];
        p.nlp_mut().initial_point(&mut x);
        x
    };
    assert_eq!(start(&mut coarse_planner), start(&mut direct_planner));
}

/// `Transcription::resampled_guess` against a closed form: a trajectory of degree 8 whose
/// position and command are cubics in time, resampled on the degree-16 nodes, gives the cubics'
/// values there (a cubic is its own degree-8 interpolant), the same duration and start, node 0
/// the start, and the boxes hold.
#[test]
fn a_resampled_guess_takes_the_coarse_polynomials_values_on_the_fine_nodes() {
    use planner::cgl::Cgl;
    use planner::plan::Phase;
    use planner::transcription::Transcription;
    let s = Scenario::lab();
    let data = s.problem_data(0.0, s.effective_predictor());
    let (t0, duration) = (0.0, 6.0);
    let pos = |t: f64| {
        [
            -1.5 + 0.5 * t,
            -1.5 + 0.02 * t * t * t,
            0.75 + 0.1 * t - 0.02 * t * t,
        ]
    };
    let ctl = |t: f64| [-1.0 + 0.5 * t, -1.5 + 0.06 * t * t, 0.8 - 0.01 * t * t * t];
    let coarse = Cgl::with_degree(planner::Degree::new(8).unwrap());
    let nodes: Vec<f64> = coarse.nodes().to_vec();
    let trajectory = planner::Trajectory {
        cgl: coarse,
        phases: vec![Phase {
            start_time: t0,
            duration,
            x: nodes.iter().map(|&tau| pos(t0 + tau * duration)).collect(),
            u: nodes.iter().map(|&tau| ctl(t0 + tau * duration)).collect(),
        }],
    };
    let fine = Cgl::with_degree(planner::Degree::new(16).unwrap());
    let tr = Transcription::new(fine.clone(), &data).unwrap();
    let x = tr.resampled_guess(&data, &trajectory).unwrap();
    let l = tr.layout;
    assert_eq!(x[l.t(0)], duration);
    assert_eq!(x[l.s(0)], t0);
    for (i, &tau) in fine.nodes().iter().enumerate() {
        let (p, u) = (pos(t0 + tau * duration), ctl(t0 + tau * duration));
        for a in 0..3 {
            let p = p[a].clamp(data.position_box.0[a], data.position_box.1[a]);
            let u = u[a].clamp(data.control_box.0[a], data.control_box.1[a]);
            let p = if i == 0 { data.start[a] } else { p };
            assert!((x[l.x(0, i, a)] - p).abs() < 1e-12, "x node {i} axis {a}");
            assert!((x[l.u(0, i, a)] - u).abs() < 1e-12, "u node {i} axis {a}");
        }
    }
    // The command's z cubic goes below the control box's 0.5 after 30^(1/3) ≈ 3.1 s (and the
    // position's y one above 2 after 4.8 s): those nodes take the box's bound.
    assert!(fine
        .nodes()
        .iter()
        .enumerate()
        .any(|(i, &tau)| ctl(tau * duration)[2] < data.control_box.0[2]
            && x[l.u(0, i, 2)] == data.control_box.0[2]));
    // Another phase count is refused.
    let mut two = trajectory.clone();
    two.phases.push(two.phases[0].clone());
    assert!(tr.resampled_guess(&data, &two).is_none());
}

/// A cold solve of the lab at N = 16 with `config`, checked to converge to its `T` of 6 s (the
/// diagonal at the speed bound, see the lifted-guess test above).
fn lab16_cold(s: &Scenario, config: &planner::SolverConfig) -> planner::Plan {
    let mut s = s.clone();
    s.transcription.nodes = 16;
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut p = Planner::new(planner::Degree::new(16).unwrap(), data, config).unwrap();
    let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.converged(), "{}", plan.status);
    assert!(
        (plan.duration() - 6.0).abs() < 1e-3,
        "T = {}",
        plan.duration()
    );
    plan
}

/// A cold solve starts its barrier at [`planner::planner::COLD_MU_INIT`] unless the options say
/// otherwise: the lab at N = 16 reaches the same `T` (6 s, the diagonal at the speed bound, see
/// the lifted-guess test above) in fewer iterations than from Ipopt's default 0.1, which
/// `extra_options` brings back (20 against 30 when this was written).
#[test]
fn cold_solves_start_the_barrier_lower_than_ipopts_default() {
    let s = Scenario::lab();
    let ours = s.solver_config();
    assert!(ours.extra_options.get("mu_init").is_none());
    let mut ipopts = ours.clone();
    ipopts.extra_options.set("mu_init", 0.1);
    let iterations: Vec<i32> = [&ours, &ipopts]
        .into_iter()
        .map(|config| lab16_cold(&s, config).total_iterations())
        .collect();
    assert!(
        iterations[0] < iterations[1],
        "mu_init {}: {} iterations, 0.1: {}",
        planner::planner::COLD_MU_INIT,
        iterations[0],
        iterations[1]
    );
}

/// A `mu_init` in `extra_options` reaches the fine solve of the coarse start too, as the doc of
/// `SolverConfig::extra_options` says ("merged last into every solve"): until 2026-12-24 the
/// coarse start's solver set [`planner::planner::COARSE_START_MU_INIT`] over it, and both
/// planners below took the same iterations. Ipopt's default 0.1 pushes the resampled coarse
/// solution back into the interior, so the fine solve takes more iterations than at 1e-4.
#[test]
fn a_users_mu_init_reaches_the_coarse_starts_fine_solve() {
    let s = Scenario::lab();
    let mut ours = s.solver_config();
    ours.coarse_degree = Some(planner::Degree::new(4).unwrap());
    let mut users = ours.clone();
    users.extra_options.set("mu_init", 0.1);
    let mut fine = Vec::new();
    for config in [&ours, &users] {
        let plan = lab16_cold(&s, config);
        // The coarse attempt, then the fine one from its solution.
        assert_eq!(plan.attempts.len(), 2, "{:?}", plan.attempts);
        assert!(plan.attempts[0].coarse && !plan.attempts[1].coarse);
        fine.push(plan.attempts[1].iterations);
    }
    assert!(
        fine[0] < fine[1],
        "fine solve from the coarse start: {} iterations at mu_init {}, {} at the user's 0.1",
        fine[0],
        planner::planner::COARSE_START_MU_INIT,
        fine[1]
    );
}

/// The warm solves of one planner's receding sequence on `scenario` at degree `n`: per re-solve
/// (each 0.1 s later, the UAV advanced along its plan, the obstacles predicted anew), the warm
/// attempt's iterations, whether it ran the adaptive barrier, and the plan's duration.
fn receding(
    s: &Scenario,
    n: usize,
    config: &planner::SolverConfig,
    steps: usize,
) -> Vec<(i32, bool, f64)> {
    receding_held(s, n, config, steps, steps)
}

/// [`receding`], but the clock stops after re-solve `held_after`: the re-solves after it solve
/// the problem of that one again, from its own solution (easy re-solves).
fn receding_held(
    s: &Scenario,
    n: usize,
    config: &planner::SolverConfig,
    steps: usize,
    held_after: usize,
) -> Vec<(i32, bool, f64)> {
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut p = Planner::new(planner::Degree::new(n).unwrap(), data, config).unwrap();
    let mut plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.converged(), "cold: {}", plan.status);
    let mut out = Vec::new();
    for k in 1..=steps {
        let t = 0.1 * k.min(held_after) as f64;
        p.set_start(plan.trajectory.position(t), t).unwrap();
        let obstacles = (0..s.obstacles.len())
            .map(|i| s.prediction_at(i, t, s.effective_predictor()))
            .collect();
        p.set_obstacles(obstacles).unwrap();
        plan = p.solve(SolveMode::Warm, &Budget::default()).unwrap();
        assert!(plan.converged(), "re-solve {k}: {}", plan.status);
        let first = plan.attempts[0];
        assert!(first.warm, "re-solve {k} started cold");
        out.push((first.iterations, first.adaptive_barrier, plan.duration()));
    }
    out
}

/// The adaptive barrier after a hard warm solve (`planner::planner::ADAPTIVE_BARRIER_AFTER`): on
/// the `static` scenario at N = 32, whose re-solves start far from their optimum, it runs exactly
/// after a monotone re-solve of more than 20 iterations or an adaptive one of more than 10, the
/// sequence takes fewer iterations than with the monotone barrier alone (`mu_strategy
/// monotone` in the warm options turns the rule off), and every re-solve reaches the same `T` as
/// the monotone planner's.
#[test]
fn a_hard_warm_solve_hands_the_next_one_the_adaptive_barrier() {
    let s = Scenario::from_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/static.toml"
    ))
    .unwrap();
    let ours = s.solver_config();
    let mut monotone = ours.clone();
    monotone.warm_options.set("mu_strategy", "monotone");
    // Nine re-solves: the rule enters after the third (21 iterations when this was written) and
    // stays while they take 11–27; the clock stops after the seventh, so the eighth solves the
    // seventh's problem again (3 iterations) and the rule leaves. (Before the warm factorizations
    // at N = 32 took the unpivoted path, the moving sequence itself had a re-solve of 10
    // iterations at the eighth; now its adaptive re-solves take 11–27 for at least 16 steps.)
    let steps = 9;
    let rule = receding_held(&s, 32, &ours, steps, 7);
    let plain = receding_held(&s, 32, &monotone, steps, 7);
    let (after, until) = (
        planner::planner::ADAPTIVE_BARRIER_AFTER,
        planner::planner::ADAPTIVE_BARRIER_UNTIL,
    );
    for k in 0..steps {
        let expected = k > 0 && rule[k - 1].0 > if rule[k - 1].1 { until } else { after };
        assert_eq!(rule[k].1, expected, "re-solve {}: {rule:?}", k + 1);
        assert!(!plain[k].1, "re-solve {}: {plain:?}", k + 1);
        assert!(
            (rule[k].2 - plain[k].2).abs() < 1e-4,
            "re-solve {}: T {} against {}",
            k + 1,
            rule[k].2,
            plain[k].2
        );
    }
    assert!(rule.iter().any(|r| r.1), "{rule:?}");
    assert!(
        rule.windows(2).any(|w| w[0].1 && !w[1].1),
        "the adaptive barrier never handed back: {rule:?}"
    );
    let total = |v: &[(i32, bool, f64)]| v.iter().map(|r| r.0).sum::<i32>();
    assert!(
        total(&rule) < total(&plain),
        "{} iterations with the rule, {} without: {rule:?} {plain:?}",
        total(&rule),
        total(&plain)
    );
}

/// A `mu_strategy` the user put in `extra_options` (every solve's options) is theirs too: the
/// planner never switches those warm solves to the adaptive barrier, and they take exactly the
/// iterations of the same choice made in `warm_options`. On `static` at N = 32 the default
/// rule does switch (checked here too), so a planner that ignored `extra_options` here would run
/// adaptive attempts and a different number of iterations.
#[test]
fn a_barrier_strategy_in_the_extra_options_turns_the_adaptive_rule_off() {
    let s = Scenario::from_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/static.toml"
    ))
    .unwrap();
    let mut extra = s.solver_config();
    extra.extra_options.set("mu_strategy", "monotone");
    let mut warm = s.solver_config();
    warm.warm_options.set("mu_strategy", "monotone");
    let steps = 5;
    let by_extra = receding(&s, 32, &extra, steps);
    let by_warm = receding(&s, 32, &warm, steps);
    let by_default = receding(&s, 32, &s.solver_config(), steps);
    assert!(by_default.iter().any(|r| r.1), "{by_default:?}");
    assert!(by_extra.iter().all(|r| !r.1), "{by_extra:?}");
    let its = |v: &[(i32, bool, f64)]| v.iter().map(|r| r.0).collect::<Vec<_>>();
    assert_eq!(its(&by_extra), its(&by_warm));
}
