//! Batches of any size within the limits (issue 15, item 10): run counts are exact (no
//! wrapping), sizes past the limits are refused by name, and runs are generated from
//! `(SPEC, index)` when they are needed, so a shard of a batch of 10^12 runs runs at once and
//! memory before the first result does not grow with the number of runs.
//!
//! Every expected count, index and value here is worked out by hand from the SPEC's text.

use lab::batch::{
    read_results, BatchError, BatchSpec, Selection, Shard, MAX_RUNS, MAX_SELECTED_RUNS,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// A fresh folder for one test.
fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("batch-limits-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn spec(text: &str) -> Result<BatchSpec, BatchError> {
    BatchSpec::from_toml_str(text, &scenarios())
}

/// The message of a SPEC error naming `field`.
fn spec_error(r: Result<BatchSpec, BatchError>, field: &str) -> String {
    match r {
        Err(e @ BatchError::Spec { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains(&format!("`{field}`")),
                "{field} not named: {msg}"
            );
            msg
        }
        other => panic!("expected a spec error naming {field}, got {other:?}"),
    }
}

/// Solve runs on the lab at N = 8 (fast), with `body` appended.
fn solve_spec(body: &str) -> String {
    format!(
        "run = \"solve\"\nbase = \"lab.toml\"\n[overrides]\n\"transcription.nodes\" = 8\n\
         \"solver.max_time_s\" = 60.0\n{body}"
    )
}

/// 10^4 phases × 10^4 speeds × 10^4 replicates = 10^12 runs.
const TERA: &str = "[[sweep]]\npath = \"obstacles[0].phase\"\n\
    range = { start = 0.0, stop = 9999.0, count = 10000 }\n\
    [[sweep]]\npath = \"obstacles[0].angular_speed\"\n\
    range = { start = 0.5, stop = 1.5, count = 10000 }\n\
    [monte_carlo]\ncount = 10000\nseed = 3\n\
    [[monte_carlo.param]]\npath = \"experiment.latency_s\"\ndist = \"uniform\"\nlow = 0.0\nhigh = 0.1\n";

#[test]
fn run_counts_are_exact_up_to_the_limit_and_refused_by_name_past_it() {
    // 2^62 + 1 replicates: the exact count in the error, not 4 runs.
    let msg = spec_error(
        spec(&format!("[monte_carlo]\ncount = {}\n", (1u64 << 62) + 1)),
        "monte_carlo.count",
    );
    assert!(msg.contains("4611686018427387905 runs"), "{msg}");
    // 2^16 values in each of four sweeps: 2^64 = 18446744073709551616 runs, past 2^53 at the
    // fourth sweep (2^48 fits).
    let sweeps: String = [
        "obstacles[0].phase",
        "obstacles[0].angular_speed",
        "experiment.latency_s",
        "experiment.apf_eta",
    ]
    .iter()
    .map(|p| {
        format!("[[sweep]]\npath = \"{p}\"\nrange = {{ start = 0.0, stop = 1.0, count = 65536 }}\n")
    })
    .collect();
    let msg = spec_error(spec(&sweeps), "sweep[3]");
    assert!(msg.contains("18446744073709551616 runs"), "{msg}");
    // Exactly 2^53 runs load, and the last run is computed from its index alone.
    let s = spec(&format!("[monte_carlo]\ncount = {}\n", 1u64 << 53)).unwrap();
    assert_eq!(s.run_count() as u64, 1u64 << 53);
    assert_eq!(MAX_RUNS, 9_007_199_254_740_992);
    let last = s.job((1usize << 53) - 1);
    assert_eq!(last.replicate, Some((1usize << 53) - 1));
    assert!(last.scenario.is_ok());
    // One more is refused.
    let msg = spec_error(
        spec(&format!("[monte_carlo]\ncount = {}\n", (1u64 << 53) + 1)),
        "monte_carlo.count",
    );
    assert!(msg.contains("9007199254740993 runs"), "{msg}");
    // A sweep of more than 10^6 values is refused by the sweep's own limit.
    spec_error(
        spec("[[sweep]]\npath = \"obstacles[0].phase\"\nrange = { start = 0.0, stop = 1.0, count = 1000001 }\n"),
        "sweep[0].range.count",
    );
}

#[test]
fn a_batch_of_10_to_the_12_runs_is_generated_lazily() {
    let s = spec(&solve_spec(TERA)).unwrap();
    assert_eq!(s.run_count(), 1_000_000_000_000);
    assert_eq!(s.grid_size(), 100_000_000);
    // Run 5 × 10^11: grid point 5 × 10^11 / 10^4 = 5 × 10^7, replicate 0; the speed (the
    // faster sweep) is 5 × 10^7 mod 10^4 = 0, the phase 5 × 10^7 / 10^4 = 5000.
    let j = s.job(500_000_000_000);
    assert_eq!(j.replicate, Some(0));
    assert_eq!(j.sweep["obstacles[0].phase"], serde_json::json!(5000.0));
    assert_eq!(
        j.sweep["obstacles[0].angular_speed"],
        serde_json::json!(0.5)
    );
    let sc = j.scenario.as_ref().unwrap();
    let lat = j.draws["experiment.latency_s"];
    assert!((0.0..0.1).contains(&lat) && sc.experiment.latency_s == lat);
    // The last run: every index at its last value.
    let j = s.job(999_999_999_999);
    assert_eq!(j.replicate, Some(9999));
    assert_eq!(j.sweep["obstacles[0].phase"], serde_json::json!(9999.0));
    assert_eq!(
        j.sweep["obstacles[0].angular_speed"],
        serde_json::json!(1.5)
    );

    // The whole batch is too much for one invocation; a shard of it is not.
    match Selection::new(&s, Shard::ALL) {
        Err(e @ BatchError::TooManySelected { .. }) => {
            let msg = e.to_string();
            // 10^12 runs in shards of at most 10^6: N ≥ 10^6.
            assert!(
                msg.contains("N ≥ 1000000") && msg.contains("1000000000000"),
                "{msg}"
            );
        }
        other => panic!("expected TooManySelected, got {other:?}"),
    }
    assert_eq!(MAX_SELECTED_RUNS, 1_000_000);
    let shard = Shard::parse("1/500000000000").unwrap();
    let sel = Selection::new(&s, shard).unwrap();
    assert_eq!(sel.len(), 2);
    assert_eq!(sel.indices().collect::<Vec<_>>(), vec![0, 500_000_000_000]);
    // Shard 10^6 / 10^6 holds runs 999999, 1999999, … : (10^12 − 999999 − 1) / 10^6 + 1 = 10^6.
    let sel = Selection::new(&s, Shard::parse("1000000/1000000").unwrap()).unwrap();
    assert_eq!(sel.len(), 1_000_000);
    assert_eq!(sel.indices().next(), Some(999_999));
    assert_eq!(sel.indices().next_back(), Some(999_999_999_999));
}

#[test]
fn shard_sizes_agree_with_counting_the_runs() {
    // 5 × 7 = 35 runs; every shard of N = 1..=40 against a count of `i % N == I − 1`.
    let s = spec(
        "[[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.0, 1.0, 2.0, 3.0, 4.0]\n\
         [monte_carlo]\ncount = 7\n",
    )
    .unwrap();
    for n in 1..=40usize {
        for i in 1..=n {
            let shard = Shard { index: i, count: n };
            let want: Vec<usize> = (0..35).filter(|k| k % n == i - 1).collect();
            let sel = Selection::new(&s, shard).unwrap();
            assert_eq!(sel.len(), want.len(), "{shard}");
            assert_eq!(sel.indices().collect::<Vec<_>>(), want, "{shard}");
        }
    }
}

#[test]
fn a_shard_of_a_batch_of_10_to_the_12_runs_runs_at_once() {
    let d = tmp("tera");
    let p = d.join("tera.batch.toml");
    std::fs::write(
        &p,
        solve_spec(TERA).replace(
            "base = \"lab.toml\"",
            &format!("base = \"{}\"", scenarios().join("lab.toml").display()),
        ),
    )
    .unwrap();
    let out = d.join("out");
    let t = Instant::now();
    let o = Command::new(BIN)
        .args(["batch", p.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--shard", "1/500000000000", "--jobs", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("1000000000000 runs (solve 100000000), shard 1/500000000000: 2 selected"),
        "{err}"
    );
    let r = read_results(&out.join("results.ndjson")).unwrap().records;
    let mut idx: Vec<usize> = r.iter().map(|r| r.index).collect();
    idx.sort_unstable();
    assert_eq!(idx, vec![0, 500_000_000_000]);
    assert!(r.iter().all(|r| r.outcome.ok), "{r:?}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("batch.json")).unwrap()).unwrap();
    assert_eq!(meta["total_runs"], serde_json::json!(1_000_000_000_000u64));
    // Resuming the finished shard has nothing to do.
    let o = Command::new(BIN)
        .args(["batch", p.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--shard", "1/500000000000", "--resume"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("2 already done, 0 to run"),
        "{err}"
    );
    eprintln!(
        "two runs of a 10^12-run batch in {:.1} s",
        t.elapsed().as_secs_f64()
    );

    // The whole batch is refused before anything is written, saying how to shard it.
    let out = d.join("whole");
    let o = Command::new(BIN)
        .args(["batch", p.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--shard I/N with N ≥ 1000000"), "{err}");
    assert!(!out.join("results.ndjson").exists());
}

/// The peak resident memory (`VmHWM`) of a process, in KiB.
#[cfg(target_os = "linux")]
fn peak_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(target_os = "linux")]
#[test]
fn memory_before_the_first_result_does_not_grow_with_the_runs() {
    // 30 × 1000 = 30 000 runs. Built all at once (the scenario of every run, then its TOML)
    // they took about 6 KB each, 180 MB here (6 GB for 10^6 runs); generated one at a time the
    // batch process stays near its size with no runs (about 10 MB).
    let d = tmp("memory");
    let p = d.join("many.batch.toml");
    std::fs::write(
        &p,
        solve_spec(
            "[[sweep]]\npath = \"obstacles[0].phase\"\n\
             range = { start = 0.0, stop = 6.0, count = 30 }\n\
             [monte_carlo]\ncount = 1000\nseed = 2\n\
             [[monte_carlo.param]]\npath = \"obstacles[0].angular_speed\"\ndist = \"uniform\"\n\
             low = 0.5\nhigh = 1.5\n",
        )
        .replace(
            "base = \"lab.toml\"",
            &format!("base = \"{}\"", scenarios().join("lab.toml").display()),
        ),
    )
    .unwrap();
    let out = d.join("out");
    let results = out.join("results.ndjson");
    // Worker processes: the runs' own memory (Ipopt's) is not in the batch process.
    let mut child = Command::new(BIN)
        .args(["batch", p.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--jobs", "1", "--executor", "processes"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let mut peak = 0;
    while std::fs::metadata(&results).map_or(true, |m| m.len() == 0) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended before its first result"
        );
        assert!(
            t.elapsed() < Duration::from_secs(600),
            "no result after 600 s"
        );
        peak = peak_kib(child.id()).unwrap_or(peak);
        std::thread::sleep(Duration::from_millis(50));
    }
    peak = peak_kib(child.id()).unwrap_or(peak);
    let _ = child.kill();
    let _ = child.wait();
    eprintln!(
        "first result of 30 000 runs after {:.1} s, peak memory {} KiB",
        t.elapsed().as_secs_f64(),
        peak
    );
    assert!(peak > 0, "no VmHWM read");
    assert!(
        peak < 64 * 1024,
        "the batch process took {peak} KiB before its first result"
    );
}
