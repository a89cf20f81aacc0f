//! Batch throughput (runs per second) of `uavtraj batch` with the thread executor against worker
//! processes: the built-in linear solver on threads and on processes, and MUMPS on processes
//! (MUMPS cannot use threads).
//!
//! The benchmark runs the real `uavtraj` binary, so build it (and the built-in solver's
//! `libhsl.so`) in the same profile first:
//!
//! ```sh
//! cargo build --release -p cli --bin uavtraj
//! cargo build --release -p hsl
//! cargo bench -p uavtraj-suite --bench batch
//! ```
//!
//! (`UAVTRAJ_BIN=/path/to/uavtraj` overrides where the binary is looked for.) Two fixed batches,
//! both with `--jobs 2` and in simulated time with a fixed latency:
//!
//! * `closed_loop`: 8 closed-loop runs of 2 s (2 obstacle speeds × 4 phases) — the usual batch;
//! * `solve`: 16 cold solves at N = 16 (16 obstacle phases) — short runs, where starting
//!   processes weighs most.
//!
//! Criterion reports the time per batch and, with the throughput set to the number of runs,
//! runs per second (`elem/s`). Criterion measures one configuration after the other, so on a
//! shared machine a busy minute lands on one of them; `UAVTRAJ_BATCH_ROUNDS=R cargo bench -p
//! uavtraj-suite --bench batch` instead runs R rounds of all six batches in rotating order and
//! prints the median time per batch, runs per second and the ratios.

use criterion::{BenchmarkId, Criterion, Throughput};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The `uavtraj` binary: `UAVTRAJ_BIN`, else next to the bench executable's `deps/` folder.
fn uavtraj() -> PathBuf {
    if let Some(p) = std::env::var_os("UAVTRAJ_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("current exe");
    exe.ancestors()
        .skip(1)
        .take(3)
        .map(|d| d.join("uavtraj"))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "no uavtraj binary near {}: run `cargo build --release -p cli --bin uavtraj` \
                 and `cargo build --release -p hsl` first, or set UAVTRAJ_BIN",
                exe.display()
            )
        })
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

/// A batch SPEC with `linear_solver`, written into the bench's temporary folder.
fn spec(name: &str, linear_solver: &str, body: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-batch");
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let p = dir.join(format!("{name}-{linear_solver}.batch.toml"));
    let text = format!(
        "name = \"{name}\"\nbase = \"{}\"\n{body}\n\
         [overrides]\n\"solver.linear_solver\" = \"{linear_solver}\"\n\
         \"experiment.latency\" = \"fixed\"\n\"experiment.latency_s\" = 0.1\n\
         \"experiment.duration_s\" = 2.0\n\"solver.max_time_s\" = 60.0\n",
        scenarios().join("lab.toml").display()
    );
    std::fs::write(&p, text).expect("spec");
    p
}

const CLOSED_LOOP: &str = "run = \"closed-loop\"\n\
    [[sweep]]\npath = \"obstacles[0].angular_speed\"\nvalues = [0.5, 1.0]\n\
    [monte_carlo]\ncount = 4\nseed = 1\n\
    [[monte_carlo.param]]\npath = \"obstacles[0].phase\"\ndist = \"uniform\"\nlow = 0.0\n\
    high = 6.283185307179586\n";

const SOLVE: &str = "run = \"solve\"\n\
    [[sweep]]\npath = \"obstacles[0].phase\"\nrange = { start = 0.0, stop = 6.283185307179586, \
    count = 16, endpoint = false }\n";

/// One whole batch into a fresh folder.
fn run_batch(bin: &Path, spec: &Path, out: &Path, executor: &str) {
    let _ = std::fs::remove_dir_all(out);
    let st = Command::new(bin)
        .args(["batch", &spec.display().to_string(), "--out"])
        .arg(out)
        .args(["--jobs", "2", "--executor", executor])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("start uavtraj batch");
    assert!(st.success(), "uavtraj batch {} failed", spec.display());
}

/// The batches: name, SPEC body, runs.
const BATCHES: [(&str, &str, u64); 2] = [("closed_loop", CLOSED_LOOP, 8), ("solve", SOLVE, 16)];

/// The configurations: linear solver, executor (MUMPS cannot use threads).
const CONFIGS: [(&str, &str); 3] = [
    ("builtin", "threads"),
    ("builtin", "processes"),
    ("mumps", "processes"),
];

/// Writes the SPEC and runs the batch once, checking that every run succeeded (a missing
/// libhsl.so, say, would make the built-in runs fail at once and look fast). Returns the SPEC
/// and the output folder.
fn prepare(
    bin: &Path,
    name: &str,
    body: &str,
    runs: u64,
    linear: &str,
    executor: &str,
) -> (PathBuf, PathBuf) {
    let spec = spec(name, linear, body);
    let out = spec.with_extension(format!("{executor}.out"));
    run_batch(bin, &spec, &out, executor);
    let results = std::fs::read_to_string(out.join("results.ndjson")).expect("results");
    assert_eq!(results.lines().count() as u64, runs, "{name}/{linear}");
    if let Some(bad) = results.lines().find(|l| !l.contains("\"ok\":true")) {
        panic!("{name}/{linear}/{executor}: a run failed: {bad}");
    }
    (spec, out)
}

fn throughput(c: &mut Criterion) {
    let bin = uavtraj();
    for (name, body, runs) in BATCHES {
        let mut g = c.benchmark_group(format!("batch_{name}"));
        g.sample_size(10)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(20))
            .throughput(Throughput::Elements(runs));
        for (linear, executor) in CONFIGS {
            let (spec, out) = prepare(&bin, name, body, runs, linear, executor);
            g.bench_function(BenchmarkId::new(linear, executor), |b| {
                b.iter(|| run_batch(&bin, &spec, &out, executor))
            });
        }
        g.finish();
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `rounds` rounds of every batch × configuration, in an order rotated every round.
fn interleaved(rounds: usize) {
    let bin = uavtraj();
    let mut cases = Vec::new();
    for (name, body, runs) in BATCHES {
        for (linear, executor) in CONFIGS {
            let (spec, out) = prepare(&bin, name, body, runs, linear, executor);
            cases.push((name, runs, linear, executor, spec, out, Vec::new()));
        }
    }
    for round in 0..rounds {
        let n = cases.len();
        for k in 0..n {
            let case = &mut cases[(k + round) % n];
            let t = Instant::now();
            run_batch(&bin, &case.4, &case.5, case.3);
            case.6.push(t.elapsed().as_secs_f64());
        }
        eprintln!("round {}/{rounds} done", round + 1);
    }
    println!("batch throughput, --jobs 2, median of {rounds} interleaved rounds");
    let mut medians = std::collections::HashMap::new();
    for (name, runs, linear, executor, _, _, times) in &cases {
        let m = median(times.clone());
        let (lo, hi) = times
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        println!(
            "  {name:<12} {linear:<8} {executor:<10} {m:7.3} s per batch ({lo:.3}–{hi:.3})  {:6.2} runs/s",
            *runs as f64 / m
        );
        medians.insert((*name, *linear, *executor), m);
    }
    for (name, _, _) in BATCHES {
        let m = |l: &str, e: &str| medians[&(name, l, e)];
        println!(
            "  {name:<12} runs/s ratios: builtin threads / builtin processes {:.2}, \
             builtin threads / mumps processes {:.2}, builtin processes / mumps processes {:.2}",
            m("builtin", "processes") / m("builtin", "threads"),
            m("mumps", "processes") / m("builtin", "threads"),
            m("mumps", "processes") / m("builtin", "processes"),
        );
    }
}

fn main() {
    if let Some(r) = std::env::var_os("UAVTRAJ_BATCH_ROUNDS") {
        let rounds = r
            .to_str()
            .and_then(|s| s.parse().ok())
            .filter(|&n: &usize| n > 0)
            .expect("UAVTRAJ_BATCH_ROUNDS: a positive number of rounds");
        interleaved(rounds);
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    throughput(&mut c);
    c.final_summary();
}
