//! The built-in KKT solver (the `hsl` crate, behind Ipopt's MA27 interface) against MUMPS.
//!
//! `cargo bench -p uavtraj-suite --bench kkt` (the workspace build also produces the solver's
//! `libhsl.so`; else `cargo build --release -p hsl` first or set `UAVTRAJ_HSL_LIB`).
//!
//! * `kkt_factor_solve/N…`: one factorization + one solve of a KKT matrix of the planner's
//!   lab problem in Ipopt's full-space form `[[W + Σx, 0, Jcᵀ, Jdᵀ], [0, Σs, 0, −I],
//!   [Jc, 0, 0, 0], [Jd, −I, 0, 0]]` (slacks for the inequality rows), built from the real
//!   Jacobian and Hessian at the initial guess (fixed variables removed, `−1e-4 I` on the
//!   constraint block); the analysis (ordering) is done once outside. The unpivoted attempt
//!   fails on it, so the pivoted multifrontal factorization runs (with delayed pivots), as on
//!   every warm re-solve. `builtin` builds the pattern's plan and work arrays every time
//!   (`hsl::factorize`), `builtin_planned` reuses them as `ma27bd_` does through its per-thread
//!   cache (`hsl::factorize_planned`), and `builtin_pivoted` is the planned path on the same
//!   pattern with `−1e-8 I` on the constraint block (Ipopt's own `δc` is 0 or about 1e-8).
//! * `cold_solve/{mumps,builtin}/N…`: a whole cold Ipopt solve of the lab problem.
//! * `warm_resolve/{mumps,builtin}/N…`: a warm re-solve 0.1 s later (start moved along the plan,
//!   obstacle moved on its circle).
//! * A table (stderr) of the KKT time per iteration and its share of a cold solve, from Ipopt's
//!   own timing statistics.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use ipopt::{LinearSolver, Options, Problem};
use planner::Degree;
use planner::{Budget, Planner, SolveMode};
use sim::scenario::Scenario;
use std::time::Duration;

fn lab(nodes: usize) -> Scenario {
    let mut s = Scenario::lab();
    s.transcription.nodes = nodes;
    s
}

/// A KKT matrix of the lab problem at its initial guess, as MA27 triplets (1-based, lower).
struct Kkt {
    n: usize,
    irn: Vec<i32>,
    icn: Vec<i32>,
    values: Vec<f64>,
}

fn lab_kkt(nodes: usize, delta_c: f64) -> Kkt {
    let mut planner = lab(nodes).planner().expect("planner");
    let nlp = planner.nlp_mut();
    let (nx, m) = (nlp.num_variables(), nlp.num_constraints());
    let mut x = vec![0.0; nx];
    nlp.initial_point(&mut x);
    let (jr, jc) = nlp.jacobian_structure();
    let (jr, jc) = (jr.to_vec(), jc.to_vec());
    let (hr, hc) = nlp.hessian_structure();
    let (hr, hc) = (hr.to_vec(), hc.to_vec());
    let mut jv = vec![0.0; jr.len()];
    nlp.jacobian_at(&x, &mut jv);
    let mut hv = vec![0.0; hr.len()];
    let lambda = vec![0.0; m];
    nlp.hessian_at(&x, 1.0, &lambda, &mut hv);
    let (mut xl, mut xu) = (vec![0.0; nx], vec![0.0; nx]);
    let (mut gl, mut gu) = (vec![0.0; m], vec![0.0; m]);
    nlp.bounds(&mut xl, &mut xu, &mut gl, &mut gu);
    // Ipopt removes fixed variables (`fixed_variable_treatment make_parameter`).
    let mut col = vec![None; nx];
    let mut nfree = 0;
    for i in 0..nx {
        if xl[i] != xu[i] {
            col[i] = Some(nfree);
            nfree += 1;
        }
    }
    let nx = nfree;
    // One slack per inequality row.
    let mut slack = vec![None; m];
    let mut ns = 0;
    for r in 0..m {
        if gl[r] != gu[r] {
            slack[r] = Some(nx + ns);
            ns += 1;
        }
    }
    let n = nx + ns + m;
    let mut t = Kkt {
        n,
        irn: vec![],
        icn: vec![],
        values: vec![],
    };
    let mut push = |i: usize, j: usize, v: f64| {
        t.irn.push(i as i32 + 1);
        t.icn.push(j as i32 + 1);
        t.values.push(v);
    };
    for k in 0..hr.len() {
        if let (Some(r), Some(c)) = (col[hr[k] as usize], col[hc[k] as usize]) {
            push(r, c, hv[k]);
        }
    }
    for i in 0..nx {
        push(i, i, 1.0 + 0.01 * i as f64); // Σx + δx
    }
    for s in 0..ns {
        push(nx + s, nx + s, 2.0); // Σs
    }
    for k in 0..jr.len() {
        if let Some(c) = col[jc[k] as usize] {
            push(nx + ns + jr[k] as usize, c, jv[k]);
        }
    }
    for (r, s) in slack.iter().enumerate() {
        if let Some(s) = *s {
            push(nx + ns + r, s, -1.0);
        }
        // −δc: the Jacobian at the guess is rank-deficient, so some regularization is needed.
        push(nx + ns + r, nx + ns + r, -delta_c);
    }
    t
}

fn factor_solve(c: &mut Criterion) {
    let mut g = c.benchmark_group("kkt_factor_solve");
    g.sample_size(30).measurement_time(Duration::from_secs(3));
    for nodes in [16, 32, 64] {
        let k = lab_kkt(nodes, 1e-4);
        let mut ikeep = vec![0; 3 * k.n];
        let (an, _) = hsl::analyse(k.n, &k.irn, &k.icn, &mut ikeep, false).expect("analysis");
        let mut a = vec![0.0; an.la.max(k.values.len()) * 2];
        let mut iw = vec![0; an.liw * 2];
        let mut work = vec![0.0; k.n];
        let rhs: Vec<f64> = (0..k.n).map(|i| (i % 7) as f64 - 3.0).collect();
        let mut x = rhs.clone();
        // One call first to size the workspace (grows only if delayed pivots need more).
        let f = loop {
            a[..k.values.len()].copy_from_slice(&k.values);
            match hsl::factorize(k.n, &k.irn, &k.icn, &mut a, &mut iw, &ikeep, 1e-8, 0.0) {
                Ok(f) => break f,
                Err(e) if e.flag == hsl::flag::LA_TOO_SMALL => a.resize(e.detail as usize, 0.0),
                Err(e) if e.flag == hsl::flag::LIW_TOO_SMALL => iw.resize(e.detail as usize, 0),
                Err(e) => panic!("factorization failed: {e:?}"),
            }
        };
        eprintln!(
            "N = {nodes}: KKT order {}, {} entries, nnz(L) = {}, {} fronts (largest {}), \
             negative eigenvalues {}, 2×2 pivots {}, delayed pivots {}",
            k.n,
            k.values.len(),
            an.nnz_l,
            an.fronts,
            f.max_front,
            f.negative,
            f.two_by_two,
            f.delayed
        );
        g.bench_function(BenchmarkId::new("builtin", format!("N{nodes}")), |b| {
            b.iter(|| {
                a[..k.values.len()].copy_from_slice(&k.values);
                hsl::factorize(k.n, &k.irn, &k.icn, &mut a, &mut iw, &ikeep, 1e-8, 0.0)
                    .expect("factor");
                x.copy_from_slice(&rhs);
                assert!(hsl::solve(&a, &iw, &mut x, &mut work));
                x[0]
            })
        });
        for (name, delta_c) in [("builtin_planned", 1e-4), ("builtin_pivoted", 1e-8)] {
            let k = lab_kkt(nodes, delta_c);
            let mut plan = hsl::Plan::new(k.n, &k.irn, &k.icn, &ikeep).expect("plan");
            let mut scratch = hsl::Scratch::default();
            let mut factor = |a: &mut Vec<f64>, iw: &mut Vec<i32>| loop {
                a[..k.values.len()].copy_from_slice(&k.values);
                match hsl::factorize_planned(&mut plan, &mut scratch, a, iw, 1e-8, 0.0) {
                    (Ok(f), _) => break f,
                    (Err(e), _) if e.flag == hsl::flag::LA_TOO_SMALL => {
                        a.resize(e.detail as usize, 0.0)
                    }
                    (Err(e), _) if e.flag == hsl::flag::LIW_TOO_SMALL => {
                        iw.resize(e.detail as usize, 0)
                    }
                    (Err(e), _) => panic!("{name}: factorization failed: {e:?}"),
                }
            };
            let f = factor(&mut a, &mut iw);
            eprintln!(
                "N = {nodes} {name}: pivoted {}, 2×2 pivots {}, delayed pivots {}, largest front {}",
                f.pivoted, f.two_by_two, f.delayed, f.max_front
            );
            g.bench_function(BenchmarkId::new(name, format!("N{nodes}")), |b| {
                b.iter(|| {
                    factor(&mut a, &mut iw);
                    x.copy_from_slice(&rhs);
                    assert!(hsl::solve(&a, &iw, &mut x, &mut work));
                    x[0]
                })
            });
        }
    }
    g.finish();
}

fn cold_solves(c: &mut Criterion) {
    let mut g = c.benchmark_group("cold_solve");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for nodes in [16, 32, 64] {
        for (name, linear) in [
            ("mumps", LinearSolver::Mumps),
            ("builtin", LinearSolver::Builtin),
        ] {
            let s = lab(nodes);
            let data = s.problem_data(0.0, s.effective_predictor());
            let mut config = s.solver_config();
            config.extra_options = Options::new().with_linear_solver(linear);
            let mut p =
                Planner::new(Degree::new(nodes).expect("degree"), data, &config).expect("planner");
            let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("solve");
            eprintln!(
                "N = {nodes} {name}: {:?}, {} iterations, objective {:.12}",
                plan.status,
                plan.iterations(),
                plan.objective
            );
            g.bench_function(BenchmarkId::new(name, format!("N{nodes}")), |b| {
                b.iter(|| {
                    p.solve(SolveMode::Cold, &Budget::default())
                        .expect("solve")
                        .objective
                })
            });
        }
    }
    g.finish();
}

fn lab_planner(nodes: usize, linear: LinearSolver, extra: Options) -> Planner {
    let s = lab(nodes);
    let data = s.problem_data(0.0, s.effective_predictor());
    let mut config = s.solver_config();
    config.extra_options = extra.with_linear_solver(linear);
    Planner::new(Degree::new(nodes).expect("degree"), data, &config).expect("planner")
}

/// A planner that has solved cold once, with its start and obstacle moved on by 0.1 s.
fn warm_ready(nodes: usize, linear: LinearSolver) -> Planner {
    let s = lab(nodes);
    let mut p = lab_planner(nodes, linear, Options::new());
    let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("cold");
    p.set_start(plan.trajectory.position(0.1), 0.1)
        .expect("start");
    p.set_obstacles(vec![s.prediction_at(0, 0.1, s.effective_predictor())])
        .expect("obstacles");
    p
}

fn warm_resolves(c: &mut Criterion) {
    let mut g = c.benchmark_group("warm_resolve");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    for nodes in [16, 32, 64] {
        for (name, linear) in [
            ("mumps", LinearSolver::Mumps),
            ("builtin", LinearSolver::Builtin),
        ] {
            let base = warm_ready(nodes, linear);
            let once = base
                .clone()
                .solve(SolveMode::Warm, &Budget::default())
                .expect("warm");
            eprintln!(
                "warm N = {nodes} {name}: {}, {} iterations, objective {:.12}",
                once.status,
                once.total_iterations(),
                once.objective
            );
            g.bench_function(BenchmarkId::new(name, format!("N{nodes}")), |b| {
                b.iter_batched(
                    || base.clone(),
                    |mut p| {
                        p.solve(SolveMode::Warm, &Budget::default())
                            .expect("warm")
                            .objective
                    },
                    BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
}

/// The share of a cold solve spent in the linear solver, from Ipopt's own timing statistics
/// (`print_timing_statistics`, written to a file): wall time of `LinearSystemSymbolicFactorization`,
/// `LinearSystemFactorization` and `LinearSystemBackSolve` per iteration, printed as a table once (not a criterion group: Ipopt
/// reports milliseconds, and one solve of each size is enough for a share).
fn kkt_share(_: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("hsl-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    eprintln!("KKT time per iteration of a cold lab solve (Ipopt's timing statistics, wall):");
    eprintln!("| N | solver | iterations | KKT ms/iteration | whole solve ms | KKT share |");
    eprintln!("|---|---|---|---|---|---|");
    for nodes in [16, 32, 64] {
        for (name, linear) in [
            ("mumps", LinearSolver::Mumps),
            ("builtin", LinearSolver::Builtin),
        ] {
            let file = dir.join(format!("{name}-{nodes}.txt"));
            let extra = Options::new()
                .with("print_timing_statistics", "yes")
                .with("output_file", file.display().to_string())
                .with("file_print_level", 3);
            let mut p = lab_planner(nodes, linear, extra);
            let plan = p.solve(SolveMode::Cold, &Budget::default()).expect("solve");
            let text = std::fs::read_to_string(&file).unwrap_or_default();
            let wall = |label: &str| -> f64 {
                text.lines()
                    .find(|l| l.trim_start().starts_with(label))
                    .and_then(|l| l.rsplit("wall:").next())
                    .and_then(|w| w.trim().trim_end_matches(')').trim().parse().ok())
                    .unwrap_or(f64::NAN)
            };
            let kkt = wall("LinearSystemSymbolicFactorization")
                + wall("LinearSystemFactorization")
                + wall("LinearSystemBackSolve");
            let overall = wall("OverallAlgorithm");
            let it = plan.iterations().max(1) as f64;
            eprintln!(
                "| {nodes} | {name} | {} | {:.2} | {:.0} | {:.0} % |",
                plan.iterations(),
                1e3 * kkt / it,
                1e3 * overall,
                100.0 * kkt / overall
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, factor_solve, kkt_share, cold_solves, warm_resolves);
criterion_main!(benches);
