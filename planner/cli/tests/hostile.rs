//! Regression tests of issue 15 ("Reliability from the outside"): hostile inputs to the scenario
//! parser, the batch SPEC and the `uavtraj` command line must give clear errors naming the field,
//! never a silent wrong answer, a panic or a write outside `out/`.

use lab::batch::{execute, BatchError, BatchSpec, RunKind};
use planner::{Budget, SolveMode};
use sim::closed_loop::{self, LoopConfig};
use sim::scenario::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn lab_text() -> String {
    std::fs::read_to_string(scenarios().join("lab.toml")).unwrap()
}

/// The lab file with the first line starting with `key =` replaced by `line`.
fn lab_with(key: &str, line: &str) -> String {
    let text = lab_text();
    let mut found = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !found && l.starts_with(&format!("{key} =")) {
                found = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(found, "no `{key} =` line in lab.toml");
    out.join("\n") + "\n"
}

/// A fresh folder for one test.
fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("hostile-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn invalid_field(r: Result<Scenario, ScenarioError>) -> (String, String) {
    match r {
        Err(ScenarioError::Invalid { field, reason }) => (field, reason),
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

fn uavtraj(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

// ---- 1. uav.start_velocity ----------------------------------------------------------------

/// The first velocity `ẋ(t0) = K (u(t0) − x(t0))` of a plan.
fn first_velocity(plan: &planner::Plan, gains: [f64; 3]) -> [f64; 3] {
    let p = &plan.trajectory.phases[0];
    [0, 1, 2].map(|a| gains[a] * (p.u[0][a] - p.x[0][a]))
}

#[test]
fn start_velocity_centres_the_initial_speed_bound() {
    // Flying toward the goal at 0.4 m/s per axis in x and y, with at most 0.05 m/s of change
    // allowed at the start: the plan's first velocity lies in [0.35, 0.45] (x, y), [−0.05, 0.05]
    // (z). Before the fix the bound was taken around zero, |ẋ(t0)| ≤ 0.05.
    let mut s = Scenario::lab();
    s.uav.start_velocity = [0.4, 0.4, 0.0];
    s.bounds.initial_speed = Some([0.05; 3]);
    s.validate().unwrap();
    let mut planner = s.planner().unwrap();
    let plan = planner.solve(SolveMode::Cold, &Budget::default()).unwrap();
    assert!(plan.converged(), "{}", plan.status);
    let v = first_velocity(&plan, s.uav.gains);
    let tol = 1e-6;
    for a in 0..2 {
        assert!(
            (0.35 - tol..=0.45 + tol).contains(&v[a]),
            "axis {a}: first velocity {v:?} outside [0.35, 0.45]"
        );
    }
    assert!(v[2].abs() <= 0.05 + tol, "{v:?}");
}

#[test]
fn start_velocity_rules() {
    let mut s = Scenario::lab();
    s.bounds.initial_speed = Some([0.05; 3]);
    s.uav.start_velocity = [0.0, -0.6, 0.0]; // [−0.65, −0.55] misses [−0.5, 0.5]
    let (field, reason) = invalid_field(s.validate().map(|_| s.clone()));
    assert_eq!(field, "uav.start_velocity[1]", "{reason}");
    s.uav.start_velocity = [0.0, -0.54, 0.0]; // [−0.59, −0.49] meets it
    s.validate().unwrap();
    // The closed loop starts at rest: a start velocity is refused there, not ignored.
    let config = LoopConfig::from_scenario(&s);
    match closed_loop::run(&s, &config, None) {
        Err(e) => assert!(e.to_string().contains("uav.start_velocity"), "{e}"),
        Ok(_) => panic!("the closed loop ignored uav.start_velocity"),
    }
}

// ---- 2. three-vectors ---------------------------------------------------------------------

#[test]
fn three_vectors_take_exactly_three_numbers() {
    let cases = [
        (
            "gains",
            "gains = [1.0, 1.0, 1.0, -5.0, nan]",
            "uav.gains",
            "got 5",
        ),
        ("start", "start = [-1.5, -1.5]", "uav.start", "got 2"),
        (
            "start_velocity",
            "start_velocity = [0.0, 0.0, 0.0, \"fast\"]",
            "uav.start_velocity",
            "got 4",
        ),
        (
            "velocity_lower",
            "velocity_lower = [-0.5, -0.5, -0.5, -0.5]",
            "bounds.velocity_lower",
            "got 4",
        ),
        (
            "initial_speed",
            "initial_speed = [0.5, 0.5, 0.5, [1]]",
            "bounds.initial_speed",
            "got 4",
        ),
        (
            "center",
            "center = [0.0, 0.0, 0.75, 9.0]",
            "obstacles[0].center",
            "got 4",
        ),
        (
            "waypoints",
            "waypoints = [[1.5, -1.5, 0.75, 0.0]]",
            "uav.waypoints[0]",
            "got 4",
        ),
        (
            "goal",
            "goal = [1.5, \"x\", 0.75]",
            "uav.goal[1]",
            "must be a number",
        ),
        ("goal", "goal = [1.5, nan, 0.75]", "uav.goal[1]", "finite"),
    ];
    for (key, line, field, why) in cases {
        let (f, reason) = invalid_field(Scenario::from_toml_str(&lab_with(key, line)));
        assert_eq!(f, field, "{line}: {reason}");
        assert!(reason.contains(why), "{line}: {reason}");
    }
    // The same through the document tree (batch overrides): an appended fourth element.
    let mut doc = Scenario::lab().to_toml_value().unwrap();
    lab::batch::path::set_path(&mut doc, "uav.gains[3]", toml::Value::Float(-5.0)).unwrap();
    assert_eq!(invalid_field(Scenario::from_toml_value(doc)).0, "uav.gains");
    // Integers are numbers.
    Scenario::from_toml_str(&lab_with("gains", "gains = [1, 1, 1]")).unwrap();
}

// ---- 6. runs that never fly a plan --------------------------------------------------------

#[test]
fn a_run_without_control_steps_is_an_error() {
    let mut s = Scenario::lab();
    s.experiment.duration_s = 0.001; // 0.06 steps at 60 Hz
    let (field, _) = invalid_field(s.validate().map(|_| s.clone()));
    assert_eq!(field, "experiment.duration_s");
}

/// The lab for 1 s with every solve capped at one iteration: no solve converges.
fn failing_lab() -> Scenario {
    let mut s = Scenario::lab();
    s.experiment.duration_s = 1.0;
    s.solver.max_iterations = 1;
    s.solver.warm_max_iterations = 1;
    s
}

#[test]
fn a_closed_loop_run_that_never_adopts_a_plan_is_not_ok() {
    let o = execute(RunKind::ClosedLoop, &failing_lab());
    assert!(!o.ok, "{o:?}");
    let e = o.error.clone().unwrap_or_default();
    assert!(e.contains("no plan"), "{e}");
    assert!(o.metrics.is_some(), "the metrics are kept");
}

#[test]
fn uavtraj_run_without_a_plan_has_its_own_verdict_and_exit_code() {
    let d = tmp("no-plan");
    let p = d.join("fail.toml");
    std::fs::write(&p, failing_lab().to_toml_string().unwrap()).unwrap();
    let o = uavtraj(&d, &["run", p.to_str().unwrap(), "--summary-only"]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(3), "{out}\n{}", text(&o.stderr));
    assert!(!out.contains("(ok)"), "{out}");
    assert!(out.contains("NO PLAN"), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/lab/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["verdict"], "no_plan");
}

// ---- 4, 5, 8, 10. batches -----------------------------------------------------------------

fn spec(text: &str) -> Result<BatchSpec, BatchError> {
    BatchSpec::from_toml_str(text, Path::new("."))
}

fn spec_field(r: Result<BatchSpec, BatchError>) -> String {
    match r {
        Err(BatchError::Spec { field, .. }) => field,
        other => panic!("expected a spec error, got {other:?}"),
    }
}

#[test]
fn infinite_draws_are_refused_up_front() {
    let f = spec_field(spec(
        "[monte_carlo]\ncount = 2\n[[monte_carlo.param]]\npath = \"obstacles[0].phase\"\n\
         dist = \"uniform\"\nlow = -1e308\nhigh = 1e308\n",
    ));
    assert_eq!(f, "monte_carlo.param[0].high");
    let f = spec_field(spec(
        "[monte_carlo]\ncount = 2\n[[monte_carlo.param]]\npath = \"obstacles[0].phase\"\n\
         dist = \"normal\"\nmean = 0.0\nstd = 1e308\n",
    ));
    assert_eq!(f, "monte_carlo.param[0].std");
}

#[test]
fn huge_batches_are_refused() {
    // 65536^4 = 2^64 runs: past the limit of 2^53 at the fourth sweep (65536^3 = 2^48 fits).
    let sweep = |path: &str| {
        format!(
            "[[sweep]]\npath = \"{path}\"\nrange = {{ start = 0.0, stop = 1.0, count = 65536 }}\n"
        )
    };
    let text: String = [
        "obstacles[0].phase",
        "obstacles[0].angular_speed",
        "experiment.latency_s",
        "experiment.apf_eta",
    ]
    .iter()
    .map(|p| sweep(p))
    .collect();
    match spec(&text) {
        Err(e @ BatchError::Spec { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("`sweep[3]`") && msg.contains("18446744073709551616 runs"),
                "{msg}"
            );
        }
        other => panic!("expected a spec error, got {other:?}"),
    }
    // 2^62 + 1 replicates used to wrap to 4 runs; the count is exact.
    match spec(&format!("[monte_carlo]\ncount = {}\n", (1u64 << 62) + 1)) {
        Err(e @ BatchError::Spec { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("`monte_carlo.count`") && msg.contains("4611686018427387905 runs"),
                "{msg}"
            );
        }
        other => panic!("expected a spec error, got {other:?}"),
    }
    let f = spec_field(spec(
        "[[sweep]]\npath = \"obstacles[0].phase\"\nrange = { start = 0.0, stop = 1.0, count = 1000000000000 }\n",
    ));
    assert_eq!(f, "sweep[0].range.count");
}

#[test]
fn scenario_resource_limits_name_the_field() {
    let cases = [
        (
            "control_rate_hz",
            "control_rate_hz = 1e9",
            "experiment.control_rate_hz",
        ),
        (
            "estimator_window_s",
            "estimator_window_s = 1e9",
            "experiment.estimator_window_s",
        ),
        ("duration_s", "duration_s = 1e9", "experiment.duration_s"),
        (
            "position_noise_m",
            "position_noise_m = 1e308",
            "experiment.position_noise_m",
        ),
        (
            "command_delay_s",
            "command_delay_s = 1e9",
            "experiment.command_delay_s",
        ),
    ];
    for (key, line, field) in cases {
        let (f, reason) = invalid_field(Scenario::from_toml_str(&lab_with(key, line)));
        assert_eq!(f, field, "{line}: {reason}");
    }
    // 400 000 waypoints.
    let many: Vec<String> = (0..400_000)
        .map(|i| format!("[{}, 0.0, 0.75]", -1.0 + (i % 2) as f64))
        .collect();
    let line = format!("waypoints = [{}]", many.join(", "));
    let (f, reason) = invalid_field(Scenario::from_toml_str(&lab_with("waypoints", &line)));
    assert_eq!(f, "uav.waypoints", "{reason}");
    // A line velocity of 1e308: the real value, not NaN.
    let mut s = Scenario::lab();
    s.obstacles[0].motion = sim::scenario::ObstacleMotion::Line {
        position: [1.5, -1.2, 0.75],
        velocity: [1e308, 1e308, 0.0],
    };
    let (f, reason) = invalid_field(s.validate().map(|_| s.clone()));
    assert_eq!(f, "obstacles[0].velocity");
    assert!(
        reason.contains("e308") && !reason.contains("NaN"),
        "{reason}"
    );
}

fn batch_cmd(dir: &Path, spec_text: &str, out: &str, extra: &[&str]) -> Output {
    let p = dir.join("spec.batch.toml");
    std::fs::write(&p, spec_text).unwrap();
    let mut args = vec!["batch", p.to_str().unwrap(), "--out", out, "--jobs", "1"];
    args.extend_from_slice(extra);
    uavtraj(dir, &args)
}

#[test]
fn invalid_swept_and_drawn_values_stop_the_batch_before_any_run() {
    let d = tmp("bad-values");
    let cases = [
        (
            "[[sweep]]\npath = \"experiment.latency_s\"\nvalues = [0.1, \"fast\"]\n",
            "experiment.latency_s",
        ),
        (
            "[[sweep]]\npath = \"experiment.latency_s\"\nvalues = [0.1, nan]\n",
            "experiment.latency_s",
        ),
        (
            "[[sweep]]\npath = \"experiment.latency_s\"\nvalues = [0.1, -0.2]\n",
            "experiment.latency_s",
        ),
        (
            "[monte_carlo]\ncount = 8\nseed = 3\n[[monte_carlo.param]]\npath = \"experiment.latency_s\"\n\
             dist = \"uniform\"\nlow = -1.0\nhigh = -0.5\n",
            "experiment.latency_s",
        ),
    ];
    for (k, (body, field)) in cases.iter().enumerate() {
        let out = format!("out{k}");
        let o = batch_cmd(&d, &format!("run = \"solve\"\n{body}"), &out, &[]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {err}");
        assert!(err.contains(field) && err.contains("run "), "{body}: {err}");
        assert!(
            !d.join(&out).join("results.ndjson").exists(),
            "{body}: runs were started"
        );
    }
}

#[test]
fn a_batch_whose_every_run_fails_exits_non_zero() {
    let d = tmp("all-fail");
    let o = batch_cmd(
        &d,
        "run = \"solve\"\n[[sweep]]\npath = \"solver.max_iterations\"\nvalues = [1, 2]\n",
        "out",
        &[],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("every one of the 2"));
    // One success is enough for 0.
    let o = batch_cmd(
        &d,
        "run = \"solve\"\n[[sweep]]\npath = \"solver.max_iterations\"\nvalues = [1, 500]\n",
        "out2",
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
}

#[test]
fn resume_refuses_records_that_are_not_runs_of_the_spec() {
    let d = tmp("resume");
    let a = "run = \"solve\"\n[[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.0, 1.0, 2.0]\n";
    let o = batch_cmd(&d, a, "a", &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let results = std::fs::read_to_string(d.join("a/results.ndjson")).unwrap();
    let first = results.lines().next().unwrap().to_string();

    // Records of another SPEC (same folder layout, no batch.json to tell).
    let b = "run = \"solve\"\n[[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.5, 1.5, 2.5]\n";
    std::fs::create_dir_all(d.join("b")).unwrap();
    std::fs::write(d.join("b/results.ndjson"), &results).unwrap();
    let o = batch_cmd(&d, b, "b", &["--resume"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("another batch"), "{err}");

    // A bogus index, and a bogus id, in records of this SPEC.
    let mut rec: serde_json::Value = serde_json::from_str(&first).unwrap();
    rec["index"] = 6.into();
    std::fs::create_dir_all(d.join("c")).unwrap();
    std::fs::write(d.join("c/results.ndjson"), format!("{rec}\n")).unwrap();
    let o = batch_cmd(&d, a, "c", &["--resume"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("out of range"), "{err}");
    let mut rec: serde_json::Value = serde_json::from_str(&first).unwrap();
    rec["id"] = "0123456789abcdef".into();
    std::fs::write(d.join("c/results.ndjson"), format!("{first}\n{rec}\n")).unwrap();
    let o = batch_cmd(&d, a, "c", &["--resume"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("0123456789abcdef"), "{err}");

    // Its own records resume.
    std::fs::write(d.join("c/results.ndjson"), format!("{first}\n")).unwrap();
    let o = batch_cmd(&d, a, "c", &["--resume"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("3 of 3 runs"),
        "{}",
        text(&o.stdout)
    );
}

// ---- 11, 12, 13. the command line ---------------------------------------------------------

#[test]
fn a_full_or_closed_stdout_is_an_error_not_a_panic() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    if let Ok(full) = full {
        let o = Command::new(BIN)
            .args(["solve", "--json"])
            .stdout(full)
            .output()
            .unwrap();
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("standard output"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // The reader goes away before the solve prints.
    let mut child = Command::new(BIN)
        .args(["solve", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = text(&o.stderr);
    assert_ne!(o.status.code(), Some(101), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn scenario_names_cannot_leave_out() {
    let d = tmp("names");
    let cwd = d.join("a/b");
    std::fs::create_dir_all(&cwd).unwrap();
    let outside = d.join("escaped");
    for name in ["../../x", outside.to_str().unwrap(), ".."] {
        let mut s = Scenario::lab();
        s.name = name.to_string();
        s.experiment.duration_s = 0.5;
        let p = cwd.join("s.toml");
        std::fs::write(&p, s.to_toml_string().unwrap()).unwrap();
        let o = uavtraj(&cwd, &["run", "s.toml", "--summary-only"]);
        assert!(o.status.success(), "{name}: {}", text(&o.stderr));
        // Exactly one folder under out/, holding the summary; nothing next to a/ or at the
        // absolute path.
        let dirs: Vec<_> = std::fs::read_dir(cwd.join("out"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(dirs.len(), 1, "{name}: {dirs:?}");
        assert!(dirs[0].join("summary.json").exists(), "{name}: {dirs:?}");
        assert!(!d.join("x").exists() && !outside.exists(), "{name}");
        std::fs::remove_dir_all(cwd.join("out")).unwrap();
    }
}

#[test]
fn io_and_toml_errors_name_the_path_once() {
    let d = tmp("io");
    // --out is a file: the folder cannot be created.
    std::fs::write(d.join("file"), "").unwrap();
    for cmd in [
        vec![
            "run",
            "--duration",
            "0.5",
            "--summary-only",
            "--out",
            "file",
        ],
        vec!["solve", "--out", "file"],
    ] {
        let o = uavtraj(&d, &cmd);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(err.contains("file:"), "{cmd:?}: {err}");
        assert!(!err.contains("caused by"), "{cmd:?}: {err}");
    }
    // A missing file and a TOML syntax error: the cause is printed once.
    let o = uavtraj(&d, &["solve", "missing.toml"]);
    let err = text(&o.stderr);
    assert!(err.contains("missing.toml"), "{err}");
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    std::fs::write(d.join("bad.toml"), "name = \n").unwrap();
    let o = uavtraj(&d, &["solve", "bad.toml"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("caused by"), "{err}");
}

#[test]
fn negative_numbers_reach_the_validator() {
    let d = tmp("negative");
    for (args, field) in [
        (vec!["run", "--duration", "-1"], "experiment.duration_s"),
        (vec!["run", "--latency", "-0.5"], "experiment.latency_s"),
        (vec!["solve", "--max-time", "-1"], "solver.max_time_s"),
    ] {
        let o = uavtraj(&d, &args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?}: {err}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}
