//! `nodes = N` is degree N (N + 1 nodes) through every entry point, checked against an
//! independent optimum: the LP bisection of `support/cgl_lp.rs`.
//!
//! The no-obstacle case has a binding control box, so its exact transcription optimum `T*_N`
//! changes with N (the velocity-box case gives 6.0 s at every N and cannot see the degree).

#[path = "../../../tests/support/cgl_lp.rs"]
mod cgl_lp;

use cgl_lp::{minimum_time, Case};
use lab::bench::{solve_row, BenchSettings};
use planner::{Budget, SolveMode};
use sim::closed_loop::{run, LoopConfig};
use sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

/// Variables of one phase at degree `n`: x and u at N + 1 nodes, T and the start time S.
fn variables(n: usize) -> usize {
    6 * (n + 1) + 2
}

/// Constraints of one phase at degree `n` with `obstacles` obstacles: collocation and the
/// velocity box at every node (3 axes each), and per obstacle one row per segment (N) and per
/// node except the pinned start (N).
fn constraints(n: usize, obstacles: usize) -> usize {
    6 * (n + 1) + obstacles * 2 * n
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("degree-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_reference_sees_the_degree() {
    // The LP reference itself must tell degrees apart, or the tests below prove nothing; and its
    // optimum must approach the continuous bang-bang time ln 31 (u_x = 1.6 all along).
    let case = Case::binding_control_box();
    let t: Vec<f64> = [4, 8, 16].iter().map(|&n| minimum_time(&case, n)).collect();
    assert!((t[0] - t[1]).abs() > 1e-4, "{t:?}");
    assert!((t[1] - t[2]).abs() > 1e-8, "{t:?}");
    let continuous = 31f64.ln();
    assert!(
        (t[2] - continuous).abs() < (t[0] - continuous).abs(),
        "{t:?}"
    );
    assert!((t[2] - continuous).abs() < 1e-2, "{t:?} vs {continuous}");
}

#[test]
fn the_rust_api_solves_degree_n_to_the_lp_optimum() {
    let case = Case::binding_control_box();
    for n in [4, 8, 16, 32] {
        let s = Scenario::from_toml_str(&case.toml(n)).unwrap();
        let mut p = s.planner().unwrap();
        assert_eq!(p.degree().get(), n);
        assert_eq!(p.degree().node_count(), n + 1);
        assert_eq!(p.num_variables(), variables(n), "N = {n}");
        assert_eq!(p.num_constraints(), constraints(n, 0), "N = {n}");
        let plan = p.solve(SolveMode::Cold, &Budget::default()).unwrap();
        assert!(plan.converged(), "N = {n}: {:?}", plan.status);
        let reference = minimum_time(&case, n);
        assert!(
            (plan.duration() - reference).abs() < 1e-6,
            "N = {n}: NLP T = {:.10}, LP T* = {reference:.10}",
            plan.duration()
        );
        // Degree N means N + 1 node times in the plan.
        assert_eq!(plan.trajectory.phases[0].x.len(), n + 1);
    }
}

#[test]
fn uavtraj_solve_reports_the_degree_and_the_lp_optimum() {
    let d = tmp("cli");
    let case = Case::binding_control_box();
    // The file says N = 4; `--nodes` overrides it, so the degree comes from the flag.
    let file = d.join("case.toml");
    std::fs::write(&file, case.toml(4)).unwrap();
    for n in [8, 16] {
        let out = Command::new(BIN)
            .args([
                "solve",
                file.to_str().unwrap(),
                "--nodes",
                &n.to_string(),
                "--json",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["degree"], n);
        assert_eq!(v["nodes"], n + 1);
        assert_eq!(v["variables"], variables(n));
        assert_eq!(v["constraints"], constraints(n, 0));
        let t = v["T"].as_f64().unwrap();
        let reference = minimum_time(&case, n);
        assert!((t - reference).abs() < 1e-6, "N = {n}: {t} vs {reference}");
    }
}

#[test]
fn a_solve_batch_records_the_degree_and_the_lp_optimum() {
    let d = tmp("batch");
    let case = Case::binding_control_box();
    let base = d.join("case.toml");
    std::fs::write(&base, case.toml(4)).unwrap();
    let spec = d.join("degree.batch.toml");
    std::fs::write(
        &spec,
        format!(
            "run = \"solve\"\nbase = \"{}\"\n[[sweep]]\npath = \"transcription.nodes\"\nvalues = [4, 8]\n",
            base.display()
        ),
    )
    .unwrap();
    let out = d.join("out");
    let status = Command::new(BIN)
        .args([
            "batch",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let text = std::fs::read_to_string(out.join("results.ndjson")).unwrap();
    let mut seen = Vec::new();
    for line in text.lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let summary = &r["summary"];
        let n = summary["degree"].as_u64().unwrap() as usize;
        assert_eq!(summary["nodes"], n + 1);
        assert_eq!(summary["variables"], variables(n));
        assert_eq!(summary["constraints"], constraints(n, 0));
        let t = summary["T"].as_f64().unwrap();
        let reference = minimum_time(&case, n);
        assert!((t - reference).abs() < 1e-6, "N = {n}: {t} vs {reference}");
        seen.push(n);
    }
    seen.sort_unstable();
    assert_eq!(seen, [4, 8]);
}

#[test]
fn bench_and_run_build_the_same_degree() {
    // The lab has one obstacle: 2N obstacle rows on top of the 6 (N + 1).
    let settings = BenchSettings {
        degrees: vec![8],
        cold_repeats: 1,
        warm_steps: 0,
        loop_seconds: 0.0,
        coarse_degree: None,
    };
    let row = solve_row(8, &settings).unwrap();
    assert_eq!(
        (
            row.degree,
            row.nodes_per_phase,
            row.variables,
            row.constraints
        ),
        (8, 9, variables(8), constraints(8, 1))
    );
    // The lab's cold N = 8 solve converges well inside the 1 s cap, so none is counted as not
    // converged, and all attempts together took at least one iteration.
    assert_eq!(row.cold_failures, 0);
    assert!(row.cold_iterations >= 1.0);

    let mut s = Scenario::lab();
    s.transcription.nodes = 8;
    s.experiment.duration_s = 0.3;
    let r = run(&s, &LoopConfig::from_scenario(&s), None).unwrap();
    let m = &r.summary;
    assert_eq!(
        (m.degree, m.nodes_per_phase, m.variables, m.constraints),
        (8, 9, variables(8), constraints(8, 1))
    );
}
