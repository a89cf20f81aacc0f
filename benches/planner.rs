//! Criterion benchmarks of the whole planner against the paper's timings (issue: benchmarks).
//!
//! `cargo bench -p uavtraj-suite --bench planner` (add `-- <filter>` to pick a group, e.g.
//! `-- warm_resolve/N16`). Iteration counts and T are printed once per configuration on stderr.

use autodiff::Element;
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use ipopt::Problem;
use lab::bench::lab_with_obstacles;
use planner::apf::{correction, ApfSettings};
use planner::constraints::{ConstraintVariant, SegmentConstraint};
use planner::obstacle::{ObstacleModel, Prediction};
use planner::planner::HessianKind;
use planner::transcription::CostKind;
use planner::{Budget, Planner, SolveMode};
use sim::closed_loop::{run, LoopConfig};
use sim::scenario::Scenario;
use std::hint::black_box;
use std::time::Duration;

fn scenario(n: usize, obstacles: usize) -> Scenario {
    let mut s = lab_with_obstacles(obstacles);
    s.transcription.nodes = n;
    s
}

/// A planner that has solved cold once, and its start/obstacles moved on by 0.1 s.
fn warm_ready(s: &Scenario) -> Planner {
    let mut p = s.planner().expect("planner");
    let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("cold");
    let pred = s.effective_predictor();
    p.set_start(plan.trajectory.position(0.1), 0.1)
        .expect("start");
    p.set_obstacles(
        (0..s.obstacles.len())
            .map(|k| s.prediction_at(k, 0.1, pred))
            .collect(),
    )
    .expect("obstacles");
    p
}

fn cold_and_warm(c: &mut Criterion) {
    let mut cold = c.benchmark_group("cold_solve");
    cold.sample_size(10)
        .measurement_time(Duration::from_secs(3));
    for n in [8, 16, 32, 64] {
        for obs in [1, 2, 4] {
            let s = scenario(n, obs);
            let base = s.planner().expect("planner");
            let once = base
                .clone()
                .solve(SolveMode::Cold, &Budget::default())
                .expect("cold");
            eprintln!(
                "cold N{n}/obs{obs}: {} iterations, T = {:.4}, {}",
                once.iterations(),
                once.duration(),
                once.status
            );
            cold.bench_function(BenchmarkId::from_parameter(format!("N{n}/obs{obs}")), |b| {
                b.iter_batched(
                    || base.clone(),
                    |mut p| p.solve(SolveMode::Cold, &Budget::default()),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    cold.finish();
    let mut warm = c.benchmark_group("warm_resolve");
    warm.sample_size(20)
        .measurement_time(Duration::from_secs(3));
    for n in [8, 16, 32, 64] {
        for obs in [1, 2, 4] {
            let s = scenario(n, obs);
            let base = warm_ready(&s);
            let once = base
                .clone()
                .solve(SolveMode::Warm, &Budget::default())
                .expect("warm");
            eprintln!(
                "warm N{n}/obs{obs}: {} iterations, {}",
                once.total_iterations(),
                once.status
            );
            warm.bench_function(BenchmarkId::from_parameter(format!("N{n}/obs{obs}")), |b| {
                b.iter_batched(
                    || base.clone(),
                    |mut p| p.solve(SolveMode::Warm, &Budget::default()),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    warm.finish();
}

fn constraint_variants(c: &mut Criterion) {
    let mut g = c.benchmark_group("variants");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    for variant in [
        ConstraintVariant::Paper,
        ConstraintVariant::PaperSquared,
        ConstraintVariant::Segment,
    ] {
        for n in [8, 16, 32, 64] {
            let mut s = scenario(n, 1);
            s.transcription.constraint = variant;
            let name = format!("{}/N{n}", variant.as_str());
            let base = s.planner().expect("planner");
            let cold = base
                .clone()
                .solve(SolveMode::Cold, &Budget::default())
                .expect("cold");
            let ready = warm_ready(&s);
            let warm = ready
                .clone()
                .solve(SolveMode::Warm, &Budget::default())
                .expect("warm");
            eprintln!(
                "{name}: cold {} iterations ({}), warm {} iterations ({})",
                cold.iterations(),
                cold.status,
                warm.total_iterations(),
                warm.status
            );
            g.bench_function(BenchmarkId::new("cold", &name), |b| {
                b.iter_batched(
                    || base.clone(),
                    |mut p| p.solve(SolveMode::Cold, &Budget::default()),
                    BatchSize::LargeInput,
                )
            });
            g.bench_function(BenchmarkId::new("warm", &name), |b| {
                b.iter_batched(
                    || ready.clone(),
                    |mut p| p.solve(SolveMode::Warm, &Budget::default()),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
}

fn receding_sequence(c: &mut Criterion) {
    let s = Scenario::lab();
    let pred = s.effective_predictor();
    let mut base = s.planner().expect("planner");
    let first = base
        .solve(SolveMode::Cold, &Budget::default())
        .expect("cold");
    let sequence = |p: &mut Planner| {
        let mut plan = first.clone();
        let mut times = Vec::with_capacity(20);
        for k in 1..=20 {
            let t = 0.1 * k as f64;
            p.set_start(plan.trajectory.position(t), t).expect("start");
            p.set_obstacles(vec![s.prediction_at(0, t, pred)])
                .expect("obstacles");
            let next = p.solve(SolveMode::Warm, &Budget::default()).expect("warm");
            times.push(next.solve_time().as_secs_f64() * 1e3);
            if next.converged() {
                plan = next;
            }
        }
        times
    };
    let mut times = sequence(&mut base.clone());
    times.sort_by(f64::total_cmp);
    eprintln!(
        "receding N16: per-solve median {:.3} ms, worst {:.3} ms",
        times[times.len() / 2],
        times[times.len() - 1]
    );
    let mut g = c.benchmark_group("receding_horizon");
    g.sample_size(10);
    g.bench_function("N16/20_resolves", |b| {
        b.iter_batched(
            || base.clone(),
            |mut p| sequence(&mut p),
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn derivatives(c: &mut Criterion) {
    let mut g = c.benchmark_group("derivatives_fgJH");
    for n in [8, 16, 32, 64] {
        let s = scenario(n, 1);
        let mut p = s.planner().expect("planner");
        let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("cold");
        let nlp = p.nlp_mut();
        let (nv, m) = (nlp.num_variables(), nlp.num_constraints());
        let (nj, nh) = (
            Problem::jacobian_nonzeros(nlp),
            Problem::hessian_nonzeros(nlp),
        );
        let x0 = plan.iterate.x.clone();
        let mut x1 = x0.clone();
        x1[0] += 1e-9;
        let lambda = plan.iterate.mult_g.clone();
        let (mut grad, mut gv, mut jv, mut hv) =
            (vec![0.0; nv], vec![0.0; m], vec![0.0; nj], vec![0.0; nh]);
        let mut flip = false;
        g.bench_function(BenchmarkId::from_parameter(format!("N{n}")), |b| {
            b.iter(|| {
                // Alternate between two points so that every call evaluates anew.
                flip = !flip;
                let x = if flip { &x0 } else { &x1 };
                let f = Problem::objective(nlp, x, true).expect("f");
                Problem::objective_gradient(nlp, x, false, &mut grad).expect("grad");
                Problem::constraints(nlp, x, false, &mut gv).expect("g");
                Problem::jacobian_values(nlp, x, false, &mut jv).expect("J");
                Problem::hessian_values(nlp, x, false, 1.0, &lambda, true, &mut hv).expect("H");
                f
            })
        });
    }
    g.finish();
}

/// One obstacle-segment element's second order (value, gradient, packed Hessian) at the lab's
/// cold optimum: the full `Dual2SVec64<8>` evaluation against the chain rule through the obstacle
/// frame that the NLP uses ([`Element::second_order`]), for a circling obstacle's turn-rate
/// prediction.
fn segment_element(c: &mut Criterion) {
    let mut g = c.benchmark_group("segment_second_order");
    let e = SegmentConstraint {
        obstacle: ObstacleModel {
            position: [0.5, 0.0, 0.75],
            radius: 0.5,
            prediction: Prediction::ConstantTurnRate {
                velocity: [0.0, 0.5, 0.0],
                turn_rate: 1.0,
            },
            t_ref: 0.0,
        },
        radius: 0.53,
        tau: [0.4, 0.45],
        delta: 0.05,
        eps: 1e-6,
        variant: ConstraintVariant::Segment,
    };
    let x = [-0.2, -0.4, 0.75, -0.1, -0.45, 0.76, 6.0, 0.0];
    let (mut grad, mut hess) = ([0.0; 8], [0.0; 36]);
    g.bench_function("dual", |b| {
        b.iter(|| autodiff::dual_second_order(&e, black_box(&x), &mut grad, &mut hess))
    });
    g.bench_function("chain", |b| {
        b.iter(|| e.second_order(black_box(&x), &mut grad, &mut hess))
    });
    g.finish();
}

fn apf_step(c: &mut Criterion) {
    let s = ApfSettings::default();
    let obstacles = [
        ([0.3, 0.1, 0.75], 0.5),
        ([-0.4, 0.2, 0.8], 0.5),
        ([0.9, -0.6, 0.75], 0.3),
        ([1.2, 1.0, 0.7], 0.4),
    ];
    c.bench_function("apf_step/4_obstacles", |b| {
        b.iter(|| {
            correction(
                &s,
                std::hint::black_box([0.1, -0.5, 0.75]),
                std::hint::black_box(&obstacles),
            )
        })
    });
}

fn lab_loop(c: &mut Criterion) {
    let s = Scenario::lab();
    let config = LoopConfig::from_scenario(&s);
    let mut g = c.benchmark_group("lab_loop");
    g.sample_size(10).measurement_time(Duration::from_secs(60));
    g.bench_function("150s_simulated", |b| {
        b.iter(|| run(&s, &config, None).expect("run").summary.collisions)
    });
    g.finish();
}

fn hessian_and_cost(c: &mut Criterion) {
    let mut g = c.benchmark_group("variants_N16");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    for (name, hessian, cost) in [
        (
            "exact/regularized",
            HessianKind::Exact,
            CostKind::Regularized,
        ),
        (
            "lbfgs/regularized",
            HessianKind::Lbfgs,
            CostKind::Regularized,
        ),
        ("exact/time", HessianKind::Exact, CostKind::Time),
        ("lbfgs/time", HessianKind::Lbfgs, CostKind::Time),
    ] {
        let mut s = Scenario::lab();
        s.solver.hessian = hessian;
        s.transcription.cost = cost;
        let base = s.planner().expect("planner");
        let cold = base
            .clone()
            .solve(SolveMode::Cold, &Budget::default())
            .expect("cold");
        let warm = warm_ready(&s)
            .solve(SolveMode::Warm, &Budget::default())
            .expect("warm");
        eprintln!(
            "{name}: cold {} iterations ({}), T = {:.4}; warm {} iterations ({})",
            cold.iterations(),
            cold.status,
            cold.duration(),
            warm.total_iterations(),
            warm.status
        );
        g.bench_function(BenchmarkId::new("cold", name), |b| {
            b.iter_batched(
                || base.clone(),
                |mut p| p.solve(SolveMode::Cold, &Budget::default()),
                BatchSize::LargeInput,
            )
        });
        let ready = warm_ready(&s);
        g.bench_function(BenchmarkId::new("warm", name), |b| {
            b.iter_batched(
                || ready.clone(),
                |mut p| p.solve(SolveMode::Warm, &Budget::default()),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

/// The clearance certificate of a converged lab plan (`Trajectory::clearance`: 321 samples of
/// the polynomial at N = 16, each a barycentric interpolation), which the planner computes after
/// every solve.
fn certificate(c: &mut Criterion) {
    let mut g = c.benchmark_group("certificate");
    for n in [8, 16, 32] {
        let s = scenario(n, 1);
        let mut p = s.planner().expect("planner");
        let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("cold");
        let pred = s.effective_predictor();
        let obstacles: Vec<ObstacleModel> = (0..s.obstacles.len())
            .map(|k| s.prediction_at(k, 0.0, pred))
            .collect();
        g.bench_function(BenchmarkId::from_parameter(format!("N{n}")), |b| {
            b.iter(|| black_box(plan.trajectory.clearance(black_box(&obstacles))))
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    certificate,
    cold_and_warm,
    constraint_variants,
    receding_sequence,
    derivatives,
    segment_element,
    apf_step,
    hessian_and_cost,
    lab_loop
);
criterion_main!(benches);
