//! `uavtraj batch`: sweeps and Monte Carlo batches, resumable and shardable; `uavtraj batch
//! merge` combines shards.
//!
//! Two executors run the runs (`--executor`, default `auto`):
//!
//! * **processes** — Ipopt with MUMPS is not thread-safe, so each worker is a separate
//!   `uavtraj batch worker` process exchanging JSON lines over stdin/stdout; a worker that dies
//!   is replaced and its run retried once, then recorded as failed;
//! * **threads** — when every run uses the built-in linear solver (`solver.linear_solver =
//!   "builtin"`, the scenario default when its library is found; its solves take no lock), a
//!   rayon pool of `--jobs` threads runs them in this process; a run that panics is recorded as
//!   failed and the others go on.
//!
//! `auto` picks threads exactly when every run of the batch (or shard) uses the built-in
//! solver; `--executor threads` with a MUMPS run is an error. Both compute a run with
//! [`lab::batch::answer`], so they write the same records; the choice is printed in the
//! header line and recorded as `executor` in `batch.json` and `summary.json` (`meta`).
//!
//! Runs are never listed: each is built from `(SPEC, index)` when it is needed ([`Selection`]),
//! so memory does not grow with the number of runs. One invocation runs at most
//! [`lab::batch::MAX_SELECTED_RUNS`]; a larger batch runs as shards.
//!
//! Before anything is written, every selected run's scenario is checked
//! ([`lab::batch::Job::check`], with progress shown when it takes long: a swept or drawn
//! value the scenario check rejects refuses the batch), and with `--resume` every record already
//! in `results.ndjson` must be a run of this SPEC ([`BatchSpec::check_record`]). The
//! batch exits 1 when every recorded run failed.

use crate::common::{outln, StdoutError};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use lab::batch::{
    aggregate, answer, dedup, read_results, run_in_threads, scan_results, write_outputs,
    BatchError, BatchMeta, BatchSpec, Executor, ExecutorChoice, Outcome, RunAnswer, RunKind,
    RunRecord, RunRequest, Selection, Shard,
};
use std::collections::HashSet;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitCode, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Instant;

type BoxError = Box<dyn std::error::Error>;

/// Marks the worker's answer lines (anything else on its stdout is ignored).
const MARK: &str = "@@uavtraj-batch ";

/// Arguments of `uavtraj batch`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BatchArgs {
    #[command(subcommand)]
    pub command: Option<BatchCommand>,
    /// The batch SPEC (TOML; see scenarios/*.batch.toml).
    #[arg(required = true)]
    pub spec: Option<PathBuf>,
    /// Output folder: results.ndjson, batch.json, summary.json, summary.csv, plots.
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Parallel runs: worker processes or threads (default: the number of cores).
    #[arg(long, short, allow_negative_numbers = true)]
    pub jobs: Option<usize>,
    /// Where runs execute: `threads` (a thread pool in this process; every run must use the
    /// built-in linear solver, MUMPS is not thread-safe), `processes` (worker processes), or
    /// `auto`: threads when every run uses the built-in linear solver, else processes.
    #[arg(long, value_name = "auto|threads|processes", default_value_t = ExecutorChoice::Auto)]
    pub executor: ExecutorChoice,
    /// Run only the runs with index % N == I − 1.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Continue the batch in --out: run only the runs missing from its results.ndjson.
    #[arg(long)]
    pub resume: bool,
}

/// Subcommands of `uavtraj batch`.
#[derive(Debug, Subcommand)]
pub enum BatchCommand {
    /// Combine the results of shards (deduplicated by run id) and recompute the summaries.
    Merge {
        /// Shard output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Internal: a worker process reading runs on stdin and answering on stdout.
    #[command(hide = true)]
    Worker,
}

pub fn run(args: BatchArgs) -> Result<ExitCode, BoxError> {
    match args.command {
        Some(BatchCommand::Worker) => worker(),
        Some(BatchCommand::Merge { dirs, out }) => merge(&dirs, &out),
        None => {
            let (Some(spec), Some(out)) = (args.spec.clone(), args.out.clone()) else {
                return Err("a SPEC and --out DIR are required".into());
            };
            batch(&spec, &out, &args)
        }
    }
}

fn worker() -> Result<ExitCode, BoxError> {
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout();
    for line in stdin.lock().lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let req: RunRequest = serde_json::from_str(&line)?;
        let json = serde_json::to_string(&answer(&req))?;
        stdout.write_all(format!("{MARK}{json}\n").as_bytes())?;
        stdout.flush()?;
    }
    Ok(ExitCode::SUCCESS)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BatchError + '_ {
    move |e| BatchError::io(path, e)
}

fn read_meta(dir: &Path) -> Result<Option<BatchMeta>, BoxError> {
    let p = dir.join("batch.json");
    match std::fs::read_to_string(&p) {
        Ok(t) => Ok(Some(
            serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))?,
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(BatchError::io(&p, e).into()),
    }
}

fn write_meta(dir: &Path, meta: &BatchMeta) -> Result<(), BoxError> {
    let p = dir.join("batch.json");
    std::fs::write(&p, serde_json::to_string_pretty(meta)? + "\n").map_err(io(&p))?;
    Ok(())
}

/// The generator of a folder's `batch.json`, for messages.
fn generator_name(meta: &BatchMeta) -> String {
    match &meta.generator {
        Some(g) => format!("generator {g}"),
        None => "the generator before ChaCha12 (not recorded in its batch.json)".to_string(),
    }
}

/// Appends whole lines to results.ndjson: one write call per line, then flush.
struct Appender {
    file: std::fs::File,
    path: PathBuf,
}

impl Appender {
    fn append(&mut self, r: &RunRecord) -> Result<(), BoxError> {
        let line = r.to_line()?;
        self.file
            .write_all(line.as_bytes())
            .map_err(io(&self.path))?;
        self.file.flush().map_err(io(&self.path))?;
        Ok(())
    }
}

fn batch(spec_path: &Path, out: &Path, args: &BatchArgs) -> Result<ExitCode, BoxError> {
    // Every check of the SPEC happens before anything is written.
    let spec = BatchSpec::from_file(spec_path)?;
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::ALL,
    };
    let jobs_n = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // The runs are generated from (SPEC, index) as they are needed, never listed.
    let selection = Selection::new(&spec, shard)?;
    // Every run's scenario (swept and drawn values included) is valid, or nothing runs. The
    // executor depends on the SPEC and shard alone (not on what is already done), and a refused
    // --executor threads writes nothing.
    let checking = CheckProgress::new(&spec.name, selection.len());
    let survey = selection.check(jobs_n, &|n| checking.update(n));
    checking.done();
    let decision = survey?.decide(args.executor)?;
    let mut meta = spec.meta();
    meta.executor = Some(decision.executor);
    let results_path = out.join("results.ndjson");

    std::fs::create_dir_all(out).map_err(io(out))?;
    let old_meta = read_meta(out)?;
    if let Some(old) = &old_meta {
        let has_results = std::fs::metadata(&results_path).is_ok_and(|m| m.len() > 0);
        if old.generator != meta.generator && (args.resume || has_results) {
            return Err(BatchError::Mismatch(format!(
                "{} holds results drawn with {}; this build draws with {}: the Monte Carlo \
                 draws and the position noise differ, so the results do not mix (choose \
                 another --out)",
                out.display(),
                generator_name(old),
                generator_name(&meta)
            ))
            .into());
        }
    }
    // What is already done, read as a stream: the indices of the selected runs (sorted), and the
    // count of every record. With --resume, records of another SPEC, or with an index or id
    // this SPEC does not have, are refused.
    let mut done: Vec<usize> = Vec::new();
    let existing = scan_results(&results_path, |n, r| {
        if args.resume {
            spec.check_record(n, r.index, &r.id)?;
        }
        if selection.contains(r.index) {
            done.push(r.index);
        }
        Ok(())
    })
    .map_err(|e| match e {
        e @ BatchError::ForeignRecord { .. } => format!("{}: {e}", results_path.display()).into(),
        e => BoxError::from(e),
    })?;
    done.sort_unstable();
    done.dedup();
    if let Some(old) = old_meta {
        if old.fingerprint != meta.fingerprint && (args.resume || existing.records > 0) {
            return Err(BatchError::Mismatch(format!(
                "{} holds results of a different batch (`{}`, fingerprint {}; this SPEC has {})",
                out.display(),
                old.name,
                old.fingerprint,
                meta.fingerprint
            ))
            .into());
        }
    }
    if !args.resume && (existing.records > 0 || existing.torn_tail) {
        return Err(format!(
            "{} already holds {} runs: pass --resume to continue that batch, or choose another --out",
            results_path.display(),
            existing.records
        )
        .into());
    }
    write_meta(out, &meta)?;
    // Drop a torn last line so that appended lines start on a line of their own.
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&results_path)
        .map_err(io(&results_path))?;
    if existing.torn_tail {
        file.set_len(existing.valid_len)
            .map_err(io(&results_path))?;
    }
    let mut appender = Appender {
        file,
        path: results_path.clone(),
    };

    let n_selected = selection.len();
    let already = done.len();
    let n_todo = n_selected - already;
    let parallel = jobs_n.min(n_todo.max(1));
    eprintln!(
        "batch {}: {} runs ({} {}), shard {shard}: {} selected, {} already done, {} to run on {} {} (executor {}: {})",
        spec.name,
        spec.run_count(),
        match spec.kind {
            RunKind::ClosedLoop => "closed-loop",
            RunKind::Solve => "solve",
        },
        spec.grid_size(),
        n_selected,
        already,
        n_todo,
        parallel,
        match decision.executor {
            Executor::Threads => "thread(s)",
            Executor::Processes => "worker process(es)",
        },
        decision.executor,
        decision.reason,
    );

    let progress = Reporter::new(n_todo as u64, decision.executor);
    let mut failed = 0usize;
    // The runs to do, built one at a time as an executor takes them (the job, its scenario and
    // its TOML live only while the run is in flight). A run whose request cannot be built fails
    // without an executor; the check above makes that the exception.
    let stop = AtomicBool::new(false);
    let early: Mutex<Vec<RunAnswer>> = Mutex::new(Vec::new());
    let requests = selection
        .indices()
        .filter(|i| done.binary_search(i).is_err())
        .take_while(|_| !stop.load(Ordering::Relaxed))
        .filter_map(|index| match request(&spec, index) {
            Ok(req) => Some(req),
            Err(reason) => {
                if let Ok(mut e) = early.lock() {
                    e.push(RunAnswer {
                        index,
                        outcome: Outcome::failed(reason),
                    });
                }
                None
            }
        });
    let n_workers = jobs_n.min(n_todo);
    let (tx, rx) = mpsc::channel::<RunAnswer>();
    let exe = match decision.executor {
        Executor::Processes if n_todo > 0 => Some(std::env::current_exe()?),
        _ => None,
    };
    let mut appended = Ok(());
    let mut panicked = false;
    std::thread::scope(|scope| {
        let mut handles = Vec::new();
        match (decision.executor, &exe) {
            _ if n_todo == 0 => drop(requests),
            (Executor::Processes, Some(exe)) => {
                let queue = Arc::new(Mutex::new(requests));
                for _ in 0..n_workers {
                    let (queue, tx) = (queue.clone(), tx.clone());
                    handles.push(scope.spawn(move || drive_worker(exe, &*queue, &tx)));
                }
            }
            (Executor::Processes, None) => drop(requests),
            (Executor::Threads, _) => {
                let tx = tx.clone();
                handles.push(scope.spawn(move || {
                    run_in_threads(requests, n_workers, answer, &tx).map_err(|e| e.to_string())
                }));
            }
        }
        drop(tx);
        for answer in rx {
            if !selection.contains(answer.index) {
                continue;
            }
            let r = spec.record(answer.index, answer.outcome);
            if let Err(e) = appender.append(&r) {
                // Stop handing out runs; those in flight end and are not recorded.
                stop.store(true, Ordering::Relaxed);
                appended = Err(e);
                break;
            }
            if !r.outcome.ok {
                failed += 1;
            }
            progress.finished(&r);
        }
        for h in handles {
            match h.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => eprintln!("uavtraj batch: {} executor: {e}", decision.executor),
                Err(_) => panicked = true,
            }
        }
    });
    appended?;
    if panicked {
        return Err(format!("the {} executor thread panicked", decision.executor).into());
    }
    // Runs that failed before an executor took them.
    for a in early.into_inner().unwrap_or_default() {
        let r = spec.record(a.index, a.outcome);
        appender.append(&r)?;
        failed += 1;
        progress.finished(&r);
    }
    progress.done();

    let records = read_for_summary(&results_path)?;
    let summary = aggregate(&meta, &records);
    let written = write_outputs(out, &summary, &records)?;
    print_table(&summary)?;
    outln!(
        "  {} failed in this invocation; wrote {}/{{results.ndjson, batch.json, {}}}",
        failed,
        out.display(),
        written.join(", ")
    );
    Ok(verdict(&summary))
}

/// The request of run `index`, its scenario built now; why not if it cannot be built.
fn request(spec: &BatchSpec, index: usize) -> Result<RunRequest, String> {
    let job = spec.job(index);
    match &job.scenario {
        Ok(s) => RunRequest::new(index, spec.kind, s).map_err(|e| e.to_string()),
        Err(reason) => Err(reason.clone()),
    }
}

/// The records of a results file for the summary, deduplicated and sorted by index, without
/// their full summaries (the statistics and plots do not use them), so that memory holds only
/// what the summary needs.
fn read_for_summary(path: &Path) -> Result<Vec<RunRecord>, BatchError> {
    let mut records = Vec::new();
    scan_results(path, |_, mut r| {
        r.outcome.summary = None;
        records.push(r);
        Ok(())
    })?;
    Ok(dedup(records))
}

/// Exit code of a batch: 1 when it recorded runs and every one of them failed, else 0.
fn verdict(s: &lab::batch::BatchSummary) -> ExitCode {
    if s.recorded_runs > 0 && s.overall.succeeded == 0 {
        eprintln!(
            "uavtraj batch: every one of the {} recorded runs failed",
            s.recorded_runs
        );
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

struct WorkerProc {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

fn spawn(exe: &Path) -> std::io::Result<WorkerProc> {
    let mut child = Command::new(exe)
        .args(["batch", "worker"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()?;
    let stdin = child
        .stdin
        .take()
        .ok_or_else(|| std::io::Error::other("no stdin"))?;
    let stdout = BufReader::new(
        child
            .stdout
            .take()
            .ok_or_else(|| std::io::Error::other("no stdout"))?,
    );
    Ok(WorkerProc {
        child,
        stdin,
        stdout,
    })
}

/// Sends one request and waits for its answer; `None` if the worker died.
fn exchange(w: &mut WorkerProc, req: &RunRequest) -> Option<RunAnswer> {
    let line = serde_json::to_string(req).ok()? + "\n";
    w.stdin.write_all(line.as_bytes()).ok()?;
    w.stdin.flush().ok()?;
    let mut buf = String::new();
    loop {
        buf.clear();
        if w.stdout.read_line(&mut buf).ok()? == 0 {
            return None;
        }
        if let Some(json) = buf.trim_end().strip_prefix(MARK) {
            let a: RunAnswer = serde_json::from_str(json).ok()?;
            return (a.index == req.index).then_some(a);
        }
    }
}

/// One worker slot: takes runs from the queue (built as they are taken) until it is empty; a worker that dies is replaced
/// and its run retried once, then recorded as failed.
fn drive_worker(
    exe: &Path,
    queue: &Mutex<impl Iterator<Item = RunRequest>>,
    tx: &mpsc::Sender<RunAnswer>,
) -> Result<(), String> {
    let mut proc: Option<WorkerProc> = None;
    loop {
        let Some(req) = queue.lock().map_err(|e| e.to_string())?.next() else {
            break;
        };
        let mut attempts = 0;
        let answer = loop {
            attempts += 1;
            if proc.is_none() {
                proc =
                    Some(spawn(exe).map_err(|e| format!("cannot start {}: {e}", exe.display()))?);
            }
            let w = proc.as_mut().ok_or("no worker")?;
            match exchange(w, &req) {
                Some(a) => break a,
                None => {
                    let status = w
                        .child
                        .wait()
                        .map(|s| s.to_string())
                        .unwrap_or_else(|e| e.to_string());
                    proc = None;
                    if attempts >= 2 {
                        break RunAnswer {
                            index: req.index,
                            outcome: Outcome::failed(format!(
                                "worker process died twice on this run ({status})"
                            )),
                        };
                    }
                }
            }
        };
        if tx.send(answer).is_err() {
            break;
        }
    }
    if let Some(mut w) = proc {
        drop(w.stdin);
        let _ = w.child.wait();
    }
    Ok(())
}

/// Progress of the check of the selected runs before the first one starts: a bar on a
/// terminal; otherwise, when the check takes long, a line every [`CHECK_LINE_EVERY`].
struct CheckProgress<'a> {
    bar: Option<ProgressBar>,
    name: &'a str,
    total: usize,
    start: Instant,
    /// When the last plain line was printed (none yet: the start).
    last_line: Mutex<Instant>,
}

/// Interval of the plain progress lines of the check (and the delay before the first).
const CHECK_LINE_EVERY: std::time::Duration = std::time::Duration::from_secs(5);

impl<'a> CheckProgress<'a> {
    fn new(name: &'a str, total: usize) -> CheckProgress<'a> {
        let bar = (std::io::stderr().is_terminal() && total > 0).then(|| {
            let b = ProgressBar::new(total as u64);
            b.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40.green/blue}] {pos}/{len} runs checked  {per_sec}  ETA {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b
        });
        let start = Instant::now();
        CheckProgress {
            bar,
            name,
            total,
            start,
            last_line: Mutex::new(start),
        }
    }

    /// `n` runs checked (called from the checking threads).
    fn update(&self, n: usize) {
        if let Some(b) = &self.bar {
            b.set_position(n as u64);
            return;
        }
        let Ok(mut last) = self.last_line.lock() else {
            return;
        };
        if last.elapsed() < CHECK_LINE_EVERY || n >= self.total {
            return;
        }
        *last = Instant::now();
        let t = self.start.elapsed().as_secs_f64();
        let rate = n as f64 / t.max(1e-9);
        eprintln!(
            "batch {}: checked {n}/{} runs, {rate:.0} runs/s, ETA {:.0} s",
            self.name,
            self.total,
            (self.total - n) as f64 / rate.max(1e-9)
        );
    }

    fn done(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// A progress bar on a terminal, plain lines otherwise; both name the executor.
struct Reporter {
    bar: Option<ProgressBar>,
    executor: Executor,
    total: u64,
    count: std::cell::Cell<u64>,
    failed: std::cell::Cell<u64>,
    start: Instant,
}

impl Reporter {
    fn new(total: u64, executor: Executor) -> Reporter {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40.cyan/blue}] {pos}/{len} runs  {per_sec}  ETA {eta}  {prefix}, {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(executor.as_str());
            b
        });
        Reporter {
            bar,
            executor,
            total,
            count: 0.into(),
            failed: 0.into(),
            start: Instant::now(),
        }
    }

    fn finished(&self, r: &RunRecord) {
        self.count.set(self.count.get() + 1);
        if !r.outcome.ok {
            self.failed.set(self.failed.get() + 1);
        }
        let n = self.count.get();
        match &self.bar {
            Some(b) => {
                b.set_message(format!("{} failed", self.failed.get()));
                b.inc(1);
            }
            None => {
                let t = self.start.elapsed().as_secs_f64();
                let rate = n as f64 / t.max(1e-9);
                let eta = (self.total - n) as f64 / rate.max(1e-9);
                eprintln!(
                    "batch [{}]: {n}/{} runs ({} failed), {rate:.2} runs/s, ETA {eta:.0} s; run {} [{}] {}",
                    self.executor,
                    self.total,
                    self.failed.get(),
                    r.index,
                    r.group,
                    if r.outcome.ok { "ok" } else { "FAILED" }
                );
            }
        }
    }

    fn done(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}

fn print_table(s: &lab::batch::BatchSummary) -> Result<(), StdoutError> {
    let f = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    outln!(
        "uavtraj batch: {} ({} of {} runs recorded)",
        s.meta.name,
        s.recorded_runs,
        s.meta.total_runs
    );
    outln!(
        "  {:<44} {:>5} {:>7} {:>7} {:>9} {:>9} {:>9}",
        "group",
        "runs",
        "ok",
        "coll",
        "clr min",
        "clr p5",
        "solve ms"
    );
    let shown = s.groups.len().min(40);
    for g in s
        .groups
        .iter()
        .take(shown)
        .chain(std::iter::once(&s.overall))
    {
        let mut name = g.group.clone();
        if name.chars().count() > 44 {
            name = name.chars().take(43).collect::<String>() + "…";
        }
        outln!(
            "  {:<44} {:>5} {:>6.0}% {:>6}% {:>9} {:>9} {:>9}",
            name,
            g.runs,
            g.success_rate * 100.0,
            g.collision_rate
                .map_or("-".into(), |c| format!("{:.0}", c * 100.0)),
            f(g.clearance_min_m, 3),
            f(g.clearance_p5_m, 3),
            f(g.solve_ms_median, 1),
        );
    }
    if s.groups.len() > shown {
        outln!("  … {} more groups in summary.csv", s.groups.len() - shown);
    }
    Ok(())
}

fn merge(dirs: &[PathBuf], out: &Path) -> Result<ExitCode, BoxError> {
    let mut meta: Option<BatchMeta> = None;
    let mut executors = HashSet::new();
    let mut records = Vec::new();
    for d in dirs {
        let m = read_meta(d)?
            .ok_or_else(|| format!("{}: no batch.json (not a batch output folder)", d.display()))?;
        if let Some(first) = &meta {
            if first.fingerprint != m.fingerprint {
                return Err(BatchError::Mismatch(format!(
                    "{} comes from a different batch (`{}`, fingerprint {}) than {} (`{}`, {})",
                    d.display(),
                    m.name,
                    m.fingerprint,
                    dirs[0].display(),
                    first.name,
                    first.fingerprint
                ))
                .into());
            }
            if first.generator != m.generator {
                return Err(BatchError::Mismatch(format!(
                    "{} holds results drawn with {}, {} with {}: the Monte Carlo draws and the \
                     position noise differ, so the results do not mix",
                    d.display(),
                    generator_name(&m),
                    dirs[0].display(),
                    generator_name(first)
                ))
                .into());
            }
        }
        executors.insert(m.executor);
        if meta.is_none() {
            meta = Some(m);
        }
        records.extend(read_results(&d.join("results.ndjson"))?.records);
    }
    let mut meta = meta.ok_or("no folders to merge")?;
    // The shards' executor if they all used the same one.
    meta.executor = match executors.len() {
        1 => executors.into_iter().next().flatten(),
        _ => None,
    };
    let records = dedup(records);
    std::fs::create_dir_all(out).map_err(io(out))?;
    write_meta(out, &meta)?;
    let mut text = String::new();
    for r in &records {
        text.push_str(&r.to_line()?);
    }
    let p = out.join("results.ndjson");
    std::fs::write(&p, text).map_err(io(&p))?;
    let summary = aggregate(&meta, &records);
    let written = write_outputs(out, &summary, &records)?;
    print_table(&summary)?;
    outln!(
        "  merged {} folders: {} distinct runs ({} missing); wrote {}/{{results.ndjson, batch.json, {}}}",
        dirs.len(),
        records.len(),
        summary.missing_runs,
        out.display(),
        written.join(", ")
    );
    if summary.missing_runs > 0 {
        // The folder is written (nothing is lost), but an incomplete merge must not pass for a
        // finished batch in a script or a job dependency.
        eprintln!(
            "uavtraj batch merge: incomplete: {} of {} runs missing; run the missing shards \
             (uavtraj batch SPEC --shard I/N --resume) and merge again",
            summary.missing_runs, meta.total_runs
        );
        return Ok(ExitCode::from(1));
    }
    Ok(verdict(&summary))
}
