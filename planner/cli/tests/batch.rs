//! End-to-end tests of `uavtraj batch`: determinism over --jobs and shards, kill and resume, SPEC
//! errors (and invalid swept values) before any run, failed runs recorded, the thread and
//! process executors.

use lab::batch::{read_results, RunRecord};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// A fresh folder for one test.
fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("batch-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The smoke SPEC with shorter runs (so that the test file stays fast), written into `dir`.
fn smoke(dir: &Path, duration_s: f64) -> PathBuf {
    smoke_with(dir, duration_s, |_| {})
}

/// The smoke SPEC with shorter runs and `edit` applied to the SPEC document, written into `dir`.
fn smoke_with(dir: &Path, duration_s: f64, edit: impl FnOnce(&mut toml::Table)) -> PathBuf {
    let text = std::fs::read_to_string(scenarios().join("smoke.batch.toml")).unwrap();
    let mut doc: toml::Table = text.parse().unwrap();
    doc.insert(
        "base".into(),
        scenarios().join("lab.toml").display().to_string().into(),
    );
    doc["overrides"]["experiment"]
        .as_table_mut()
        .unwrap()
        .insert("duration_s".into(), duration_s.into());
    edit(&mut doc);
    let p = dir.join("smoke.batch.toml");
    std::fs::write(&p, toml::to_string(&doc).unwrap()).unwrap();
    p
}

fn batch(args: &[&str]) -> Output {
    let out = Command::new(BIN).arg("batch").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "uavtraj batch {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The records of a folder, wall clock removed, by run index.
fn records(dir: &Path) -> Vec<RunRecord> {
    let mut r: Vec<RunRecord> = read_results(&dir.join("results.ndjson"))
        .unwrap()
        .records
        .iter()
        .map(RunRecord::without_wall_clock)
        .collect();
    r.sort_by_key(|r| r.index);
    r
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn jobs_and_shards_give_the_same_results() {
    let d = tmp("determinism");
    let spec = smoke(&d, 1.5);
    let (one, two, m) = (d.join("j1"), d.join("j2"), d.join("merged"));
    let (s1, s2) = (d.join("s1"), d.join("s2"));
    let t = Instant::now();
    batch(&[s(&spec), "--out", s(&one), "--jobs", "1"]);
    batch(&[s(&spec), "--out", s(&two), "--jobs", "2"]);
    // The two shards at the same time, as two machines would.
    let shard = |i: &str, out: &Path| {
        Command::new(BIN)
            .args([
                "batch",
                s(&spec),
                "--out",
                s(out),
                "--jobs",
                "1",
                "--shard",
                i,
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (shard("1/2", &s1), shard("2/2", &s2));
    for c in [a, b] {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    batch(&["merge", s(&s1), s(&s2), "--out", s(&m)]);
    eprintln!(
        "four batches of 8 runs in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    let full = records(&one);
    assert_eq!(full.len(), 8);
    assert!(full.iter().all(|r| r.outcome.ok), "{full:?}");
    assert_eq!(records(&two), full, "--jobs 1 and --jobs 2 differ");
    assert_eq!(records(&s1).len(), 4);
    assert!(records(&s1).iter().all(|r| r.index % 2 == 0));
    assert_eq!(
        records(&m),
        full,
        "merged shards differ from the full batch"
    );
    // Monte Carlo draws differ between runs but not between batches.
    assert_ne!(full[0].draws, full[1].draws);
    for dir in [&one, &m] {
        for f in ["summary.json", "summary.csv", "clearance.svg", "rates.svg"] {
            assert!(dir.join(f).exists(), "{} missing", dir.join(f).display());
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["groups"].as_array().unwrap().len(), 4);
    assert_eq!(summary["groups"][0]["runs"], 2);
    assert_eq!(summary["missing_runs"], 0);
    let csv = std::fs::read_to_string(one.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4 + 1, "{csv}");
}

#[cfg(unix)]
#[test]
fn a_killed_batch_resumes_without_duplicates() {
    use std::os::unix::process::CommandExt;
    let d = tmp("resume");
    let spec = smoke(&d, 1.5);
    let out = d.join("out");
    let results = out.join("results.ndjson");
    let mut child = Command::new(BIN)
        .args(["batch", s(&spec), "--out", s(&out), "--jobs", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let t = Instant::now();
    let lines = || {
        std::fs::read_to_string(&results)
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    while lines() < 2 {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no results after 60 s"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended too early"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Kill the whole process group: the batch and its workers.
    let pgid = format!("-{}", child.id());
    let st = Command::new("kill")
        .args(["-KILL", "--", &pgid])
        .status()
        .unwrap();
    assert!(st.success());
    let _ = child.wait();
    let before = lines();
    assert!(before < 8, "the batch finished before it was killed");

    // Without --resume the folder is refused; with it, only the missing runs run.
    let o = Command::new(BIN)
        .args(["batch", s(&spec), "--out", s(&out)])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    batch(&[s(&spec), "--out", s(&out), "--resume", "--jobs", "2"]);
    let r = records(&out);
    let idx: Vec<usize> = r.iter().map(|r| r.index).collect();
    assert_eq!(idx, (0..8).collect::<Vec<_>>(), "every run exactly once");
    let mut ids: Vec<&str> = r.iter().map(|r| r.id.as_str()).collect();
    ids.dedup();
    assert_eq!(ids.len(), 8);
    // A second resume has nothing to do.
    let o = batch(&[s(&spec), "--out", s(&out), "--resume"]);
    assert_eq!(records(&out).len(), 8);
    assert!(String::from_utf8_lossy(&o.stdout).contains("8 of 8 runs"));
}

#[test]
fn bad_specs_are_refused_before_any_run() {
    let d = tmp("bad");
    let cases = [
        (
            "[[sweep]]\npath = \"obstacles[0].angular_sped\"\nvalues = [1.0]\n",
            "sweep[0].path",
        ),
        (
            "[[sweep]]\npath = \"experiment.latency_s\"\nrange = { start = 0.01, stop = 0.5, count = 0 }\n",
            "sweep[0].range.count",
        ),
        ("[monte_carlo]\ncount = -5\n", "monte_carlo.count"),
        (
            "[overrides]\nexperiment.duration = 3.0\n",
            "overrides.experiment.duration",
        ),
    ];
    for (k, (text, field)) in cases.iter().enumerate() {
        let spec = d.join(format!("bad{k}.batch.toml"));
        std::fs::write(&spec, format!("run = \"solve\"\n{text}")).unwrap();
        let out = d.join(format!("out{k}"));
        let o = Command::new(BIN)
            .args(["batch", s(&spec), "--out", s(&out)])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(field), "`{field}` not named in: {err}");
        assert!(
            !out.join("results.ndjson").exists(),
            "results written for a bad SPEC"
        );
    }
}

#[test]
fn failed_runs_are_recorded_and_the_batch_goes_on() {
    let d = tmp("failures");
    let spec = d.join("fail.batch.toml");
    std::fs::write(
        &spec,
        format!(
            "run = \"solve\"\nbase = \"{}\"\n\
             [[sweep]]\npath = \"obstacles[0].radius\"\nvalues = [0.5, 0.4]\n\
             [[sweep]]\npath = \"solver.max_iterations\"\nvalues = [2, 500]\n",
            scenarios().join("lab.toml").display()
        ),
    )
    .unwrap();
    let out = d.join("out");
    batch(&[s(&spec), "--out", s(&out), "--jobs", "2"]);
    let r = records(&out);
    assert_eq!(r.len(), 4);
    let reason = |i: usize| r[i].outcome.error.clone().unwrap_or_default();
    // 2 iterations do not converge, 500 do.
    for i in [0, 2] {
        assert!(
            !r[i].outcome.ok && reason(i).contains("did not converge"),
            "{:?}",
            r[i]
        );
        assert!(r[i].outcome.metrics.is_some());
    }
    for i in [1, 3] {
        assert!(r[i].outcome.ok, "{:?}", r[i]);
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["overall"]["succeeded"], 2);
    assert_eq!(summary["overall"]["runs"], 4);
}

#[test]
fn invalid_swept_values_refuse_the_batch_before_any_run() {
    let d = tmp("invalid-values");
    let spec = d.join("invalid.batch.toml");
    std::fs::write(
        &spec,
        "run = \"solve\"\n[[sweep]]\npath = \"obstacles[0].radius\"\nvalues = [0.5, -1.0]\n",
    )
    .unwrap();
    let out = d.join("out");
    let o = Command::new(BIN)
        .args(["batch", s(&spec), "--out", s(&out)])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("run 1") && err.contains("obstacles[0].radius"),
        "{err}"
    );
    assert!(!out.join("results.ndjson").exists());
}

#[test]
fn example_specs_load() {
    for (name, runs) in [
        ("smoke", 8),
        ("lab-phases", 100),
        ("speed-sweep", 40),
        ("latency-sweep", 50),
    ] {
        let p = scenarios().join(format!("{name}.batch.toml"));
        let spec = lab::batch::BatchSpec::from_file(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(spec.run_count(), runs, "{name}");
        assert_eq!(spec.name, name);
        for i in [0, runs - 1] {
            spec.job(i)
                .scenario
                .unwrap_or_else(|e| panic!("{name} run {i}: {e}"));
        }
    }
}

/// The `executor` recorded in a folder's batch.json and summary.json (`meta`).
fn executor_of(dir: &Path) -> (serde_json::Value, serde_json::Value) {
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap()
    };
    (
        json("batch.json")["executor"].clone(),
        json("summary.json")["meta"]["executor"].clone(),
    )
}

/// The numbers of a run that matter, for a readable failure.
fn key_numbers(r: &RunRecord) -> (usize, usize, Option<usize>, Option<f64>, usize, usize) {
    let m = r.outcome.metrics.as_ref().expect("metrics");
    (
        r.index,
        m.collisions,
        m.legs_completed,
        m.min_clearance_m,
        m.solves,
        m.solve_failures,
    )
}

#[test]
fn threads_and_processes_give_the_same_runs() {
    let d = tmp("executors");
    // 2 speeds x 2 phases, 1 s each, fixed latency in simulated time, built-in linear solver.
    let spec = smoke_with(&d, 1.0, |doc| {
        doc["overrides"]["solver"]
            .as_table_mut()
            .unwrap()
            .insert("linear_solver".into(), "builtin".into());
        doc["sweep"].as_array_mut().unwrap()[0]
            .as_table_mut()
            .unwrap()
            .insert("values".into(), toml::Value::try_from([0.5, 1.0]).unwrap());
    });
    let (th, pr) = (d.join("threads"), d.join("processes"));
    let t = Instant::now();
    let run = |executor: &str, out: &Path| {
        let o = batch(&[
            s(&spec),
            "--out",
            s(out),
            "--jobs",
            "2",
            "--executor",
            executor,
        ]);
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = run("threads", &th);
    assert!(
        err.contains("on 2 thread(s) (executor threads") && err.contains("batch [threads]: 4/4"),
        "{err}"
    );
    let err = run("processes", &pr);
    assert!(
        err.contains("on 2 worker process(es) (executor processes"),
        "{err}"
    );
    eprintln!(
        "two batches of 4 runs in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    let (a, b) = (records(&th), records(&pr));
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|r| r.outcome.ok), "{a:?}");
    let (ka, kb): (Vec<_>, Vec<_>) = (
        a.iter().map(key_numbers).collect(),
        b.iter().map(key_numbers).collect(),
    );
    assert_eq!(
        ka, kb,
        "(index, collisions, legs, min clearance, solves, failures): threads vs processes"
    );
    assert_eq!(
        a, b,
        "whole records (wall clock removed): threads vs processes"
    );
    assert_eq!(executor_of(&th), ("threads".into(), "threads".into()));
    assert_eq!(executor_of(&pr), ("processes".into(), "processes".into()));

    // A torn threads batch resumes with `auto` (threads: every run is built-in) to the same runs.
    let results = th.join("results.ndjson");
    let text = std::fs::read_to_string(&results).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let torn = format!(
        "{}\n{}\n{}",
        lines[0],
        lines[1],
        &lines[2][..lines[2].len() / 2]
    );
    std::fs::write(&results, torn).unwrap();
    let o = batch(&[s(&spec), "--out", s(&th), "--resume", "--jobs", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 already done, 2 to run on 2 thread(s)"),
        "{err}"
    );
    assert_eq!(records(&th), b, "resumed threads batch vs processes");
    let text = std::fs::read_to_string(&results).unwrap();
    assert_eq!(text.lines().count(), 4, "{text}");
}

/// A solve-only SPEC (N = 8, no CPU-time cap in practice) with `extra` appended.
fn solve_spec(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let p = dir.join(format!("{name}.batch.toml"));
    std::fs::write(
        &p,
        format!(
            "run = \"solve\"\nbase = \"{}\"\n[overrides]\n\"transcription.nodes\" = 8\n\
             \"solver.max_time_s\" = 60.0\n{extra}",
            scenarios().join("lab.toml").display()
        ),
    )
    .unwrap();
    p
}

#[test]
fn the_executor_follows_the_linear_solver() {
    let d = tmp("auto-executor");
    let builtin = solve_spec(
        &d,
        "builtin",
        "\"solver.linear_solver\" = \"builtin\"\n\
         [[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.0, 1.0]\n",
    );
    let mixed = solve_spec(
        &d,
        "mixed",
        "[[sweep]]\npath = \"solver.linear_solver\"\nvalues = [\"builtin\", \"mumps\"]\n",
    );

    // auto: threads when every run is built-in, processes as soon as one uses MUMPS.
    let out = d.join("builtin-auto");
    let o = batch(&[s(&builtin), "--out", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("executor threads: every run uses the built-in linear solver"),
        "{err}"
    );
    assert_eq!(executor_of(&out), ("threads".into(), "threads".into()));
    assert!(records(&out).iter().all(|r| r.outcome.ok));

    let out = d.join("mixed-auto");
    let o = batch(&[s(&mixed), "--out", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(
            "executor processes: run 1 uses linear solver mumps, which is not thread-safe"
        ),
        "{err}"
    );
    assert_eq!(executor_of(&out), ("processes".into(), "processes".into()));
    let r = records(&out);
    assert_eq!(r.len(), 2);
    assert!(r.iter().all(|r| r.outcome.ok), "{r:?}");

    // --executor threads with a MUMPS run: refused before anything is written.
    let out = d.join("mixed-threads");
    let o = Command::new(BIN)
        .args([
            "batch",
            s(&mixed),
            "--out",
            s(&out),
            "--executor",
            "threads",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "--executor threads: run 1 uses linear solver mumps, which is not thread-safe"
        ),
        "{err}"
    );
    assert!(!out.join("batch.json").exists() && !out.join("results.ndjson").exists());

    // Shards run by different executors merge; the merged folder names no single executor.
    let (s1, s2, m) = (d.join("s1"), d.join("s2"), d.join("merged"));
    batch(&[s(&builtin), "--out", s(&s1), "--shard", "1/2"]);
    batch(&[
        s(&builtin),
        "--out",
        s(&s2),
        "--shard",
        "2/2",
        "--executor",
        "processes",
    ]);
    batch(&["merge", s(&s1), s(&s2), "--out", s(&m)]);
    assert_eq!(
        executor_of(&m),
        (serde_json::Value::Null, serde_json::Value::Null)
    );
    assert_eq!(records(&m), records(&d.join("builtin-auto")));
    // One shard alone is an incomplete batch: the merge writes it but exits 1 and says so.
    let half = Command::new(BIN)
        .args(["batch", "merge", s(&s1), s(&s1), "--out", s(&m)])
        .output()
        .unwrap();
    let total = records(&d.join("builtin-auto")).len();
    let kept = records(&m).len();
    assert_eq!(half.status.code(), Some(1));
    let err = String::from_utf8_lossy(&half.stderr);
    assert!(
        err.contains(&format!(
            "incomplete: {} of {total} runs missing",
            total - kept
        )),
        "{err}"
    );
    assert!(kept > 0 && kept < total);
    assert_eq!(executor_of(&m), ("threads".into(), "threads".into()));
}
