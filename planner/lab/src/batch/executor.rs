//! How a batch executes its runs: in worker processes, or on a thread pool in this process.
//!
//! Debian's Ipopt with MUMPS is not thread-safe: every solve holds one process-wide lock, so
//! parallel runs need separate processes (`uavtraj batch worker`, one run at a time over JSON
//! lines). The built-in KKT solver (`solver.linear_solver = "builtin"`, the scenario default when
//! its library is found) has no global state and its solves take no lock, so a batch whose every
//! run uses it can run on a rayon thread pool instead: no process start-up, no JSON round trip of
//! the outcome.
//!
//! Both executors compute a run with the same function, [`answer`] (scenario TOML in, outcome
//! out), so they give identical records. [`choose_executor`] picks one from an
//! [`ExecutorChoice`]; [`run_in_threads`] is the thread executor (the process executor lives in
//! the `uavtraj` binary, which is the worker).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};

use serde::{Deserialize, Serialize};

use super::record::{execute, panic_message, Outcome};
use super::spec::RunKind;
use super::BatchError;
use sim::scenario::Scenario;

/// Stack size of each thread of the thread executor: Linux's default main-thread stack, 8 MiB.
const MAIN_THREAD_STACK: usize = 8 << 20;

/// Where the runs of a batch execute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Executor {
    /// A rayon thread pool in the batch process (`"threads"`); only for thread-safe runs.
    Threads,
    /// `uavtraj batch worker` processes, one run at a time each (`"processes"`).
    Processes,
}

impl Executor {
    /// `"threads"` or `"processes"`, as in `batch.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Executor::Threads => "threads",
            Executor::Processes => "processes",
        }
    }
}

impl std::fmt::Display for Executor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the user asked for (`uavtraj batch --executor`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum ExecutorChoice {
    /// Threads when every run is thread-safe, processes otherwise (the default).
    #[default]
    Auto,
    /// Threads; an error if any run is not thread-safe.
    Threads,
    /// Processes, whatever the runs.
    Processes,
}

impl std::str::FromStr for ExecutorChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(ExecutorChoice::Auto),
            "threads" => Ok(ExecutorChoice::Threads),
            "processes" => Ok(ExecutorChoice::Processes),
            other => Err(format!(
                "unknown executor `{other}` (auto, threads, processes)"
            )),
        }
    }
}

impl std::fmt::Display for ExecutorChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ExecutorChoice::Auto => "auto",
            ExecutorChoice::Threads => "threads",
            ExecutorChoice::Processes => "processes",
        })
    }
}

/// The executor of a batch and why it was chosen (for the header line).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExecutorDecision {
    /// The executor.
    pub executor: Executor,
    /// Why, in a few words (e.g. `every run uses the built-in linear solver`).
    pub reason: String,
}

/// Whether runs of `scenario` may execute in parallel threads of one process: true exactly when
/// its linear solver needs no process-wide lock (the built-in one; MUMPS and a user-supplied
/// HSL library keep the lock).
pub fn thread_safe(scenario: &Scenario) -> bool {
    !scenario.solver_config().linear_solver.needs_lock()
}

/// What the executor choice needs to know of the runs of a batch, gathered one run at a time
/// ([`ExecutorSurvey::observe`]) so that the runs need not be held together: how many there are
/// and the first that is not [`thread_safe`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExecutorSurvey {
    runs: usize,
    /// The lowest-index run that is not thread-safe, with its linear solver.
    first_unsafe: Option<(usize, String)>,
}

impl ExecutorSurvey {
    /// Counts run `index` with `scenario`.
    pub fn observe(&mut self, index: usize, scenario: &Scenario) {
        self.runs += 1;
        if !thread_safe(scenario) && self.first_unsafe.as_ref().is_none_or(|(i, _)| index < *i) {
            self.first_unsafe = Some((index, scenario.solver.linear_solver.resolve().to_string()));
        }
    }

    /// The survey of the runs of both surveys.
    pub fn merge(self, other: ExecutorSurvey) -> ExecutorSurvey {
        let first_unsafe = match (self.first_unsafe, other.first_unsafe) {
            (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
            (a, b) => a.or(b),
        };
        ExecutorSurvey {
            runs: self.runs + other.runs,
            first_unsafe,
        }
    }

    /// Runs observed.
    pub fn runs(&self) -> usize {
        self.runs
    }

    /// Picks the executor for the observed runs (the runs of the batch or shard that have a
    /// valid scenario; invalid ones fail without executing and do not count).
    ///
    /// `Auto` gives threads when every run is [`thread_safe`] (and there is at least one run),
    /// else processes; `Processes` always gives processes.
    ///
    /// # Errors
    /// [`BatchError::NotThreadSafe`] for `Threads` when a run is not thread-safe, naming the
    /// first such run and its linear solver.
    pub fn decide(&self, choice: ExecutorChoice) -> Result<ExecutorDecision, BatchError> {
        let decide = |executor, reason: &str| ExecutorDecision {
            executor,
            reason: reason.to_string(),
        };
        if choice == ExecutorChoice::Processes {
            return Ok(decide(Executor::Processes, "--executor processes"));
        }
        match (choice, &self.first_unsafe) {
            (ExecutorChoice::Threads, Some((run, solver))) => Err(BatchError::NotThreadSafe {
                run: *run,
                linear_solver: solver.clone(),
            }),
            (_, Some((run, solver))) => Ok(decide(
                Executor::Processes,
                &format!("run {run} uses linear solver {solver}, which is not thread-safe"),
            )),
            (ExecutorChoice::Threads, None) => Ok(decide(Executor::Threads, "--executor threads")),
            (_, None) if self.runs == 0 => Ok(decide(Executor::Processes, "no runs to execute")),
            (_, None) => Ok(decide(
                Executor::Threads,
                "every run uses the built-in linear solver",
            )),
        }
    }
}

/// Picks the executor for runs `(index, scenario)`: [`ExecutorSurvey::decide`] on the survey of
/// the runs (it stops at the first run that is not thread-safe).
///
/// # Errors
/// As [`ExecutorSurvey::decide`].
pub fn choose_executor<'a>(
    choice: ExecutorChoice,
    runs: impl IntoIterator<Item = (usize, &'a Scenario)>,
) -> Result<ExecutorDecision, BatchError> {
    let mut survey = ExecutorSurvey::default();
    for (index, scenario) in runs {
        survey.observe(index, scenario);
        if survey.first_unsafe.is_some() {
            break;
        }
    }
    survey.decide(choice)
}

/// One run to execute: what a worker process reads as a line of JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRequest {
    /// Run index in the batch.
    pub index: usize,
    /// What the run does.
    pub kind: RunKind,
    /// The run's scenario as TOML (both executors parse this same text).
    pub scenario: String,
}

impl RunRequest {
    /// The request for run `index` of `kind` on `scenario`.
    ///
    /// # Errors
    /// If the scenario cannot be written as TOML ([`BatchError::Base`]).
    pub fn new(index: usize, kind: RunKind, scenario: &Scenario) -> Result<Self, BatchError> {
        Ok(RunRequest {
            index,
            kind,
            scenario: scenario.to_toml_string()?,
        })
    }
}

/// The outcome of a [`RunRequest`]: what a worker process answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunAnswer {
    /// Run index in the batch.
    pub index: usize,
    /// What the run produced.
    pub outcome: Outcome,
}

/// Computes one run: parses the scenario and [`execute`]s it. The single code path of both
/// executors (a worker process calls it for each line it reads, the thread pool for each run).
/// Never panics: a scenario that does not parse, an error or a panic of the run gives a failed
/// outcome.
pub fn answer(req: &RunRequest) -> RunAnswer {
    let outcome = match Scenario::from_toml_str(&req.scenario) {
        Ok(s) => execute(req.kind, &s),
        Err(e) => Outcome::failed(e.to_string()),
    };
    RunAnswer {
        index: req.index,
        outcome,
    }
}

/// The thread executor: runs `requests` on a rayon pool of `threads` threads (at least one), in
/// order (first in, first started), computing each with `run` (normally [`answer`]) and sending
/// its answer on `tx` as soon as it is done.
///
/// The requests are taken from the iterator one at a time, as threads become free, so a lazy
/// iterator (one that builds each run's scenario when it is taken) keeps only the runs in flight
/// in memory.
///
/// Each run is isolated: a panic of `run` becomes a failed outcome `panicked: …` for that run
/// and the others go on. When the receiver is gone, runs not yet started are skipped. Only call
/// it with [`thread_safe`] runs (see [`choose_executor`]).
///
/// # Errors
/// [`BatchError::ThreadPool`] if the pool cannot be started (nothing has run then).
pub fn run_in_threads<I, F>(
    requests: I,
    threads: usize,
    run: F,
    tx: &mpsc::Sender<RunAnswer>,
) -> Result<(), BatchError>
where
    I: IntoIterator<Item = RunRequest>,
    I::IntoIter: Send,
    F: Fn(&RunRequest) -> RunAnswer + Sync,
{
    let threads = threads.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("uavtraj-batch-{i}"))
        // The stack a worker process runs on (its main thread's), not rayon's 2 MiB default: a
        // stack overflow aborts the whole process, where a worker would only lose its run.
        .stack_size(MAIN_THREAD_STACK)
        .build()?;
    let queue = Mutex::new(requests.into_iter());
    let stop = AtomicBool::new(false);
    let (run, stop, queue) = (&run, &stop, &queue);
    // The next request, or none when the queue is done or was poisoned by a panic of the
    // iterator (then nothing more is started).
    let next = move || queue.lock().ok().and_then(|mut q| q.next());
    pool.scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            scope.spawn(move |_| {
                while !stop.load(Ordering::Relaxed) {
                    let Some(req) = next() else { break };
                    let a = catch_unwind(AssertUnwindSafe(|| run(&req))).unwrap_or_else(|p| {
                        RunAnswer {
                            index: req.index,
                            outcome: Outcome::failed(format!("panicked: {}", panic_message(&*p))),
                        }
                    });
                    if tx.send(a).is_err() {
                        stop.store(true, Ordering::Relaxed);
                    }
                }
            });
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab(linear: planner::planner::LinearSolverKind) -> Scenario {
        let mut s = Scenario::lab();
        s.solver.linear_solver = linear;
        s
    }

    #[test]
    fn auto_takes_threads_only_when_every_run_is_thread_safe() {
        use planner::planner::LinearSolverKind::{Builtin, Mumps};
        let (b, m) = (lab(Builtin), lab(Mumps));
        let pick = |c, runs: &[&Scenario]| {
            choose_executor(c, runs.iter().copied().enumerate()).map(|d| d.executor)
        };
        assert_eq!(
            pick(ExecutorChoice::Auto, &[&b, &b]).unwrap(),
            Executor::Threads
        );
        assert_eq!(
            pick(ExecutorChoice::Auto, &[&b, &m]).unwrap(),
            Executor::Processes
        );
        assert_eq!(
            pick(ExecutorChoice::Auto, &[]).unwrap(),
            Executor::Processes
        );
        assert_eq!(
            pick(ExecutorChoice::Processes, &[&b]).unwrap(),
            Executor::Processes
        );
        assert_eq!(
            pick(ExecutorChoice::Threads, &[&b]).unwrap(),
            Executor::Threads
        );
        match pick(ExecutorChoice::Threads, &[&b, &m]) {
            Err(e @ BatchError::NotThreadSafe { run: 1, .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains("mumps") && msg.contains("not thread-safe"),
                    "{msg}"
                );
            }
            other => panic!("expected NotThreadSafe for run 1, got {other:?}"),
        }
    }

    #[test]
    fn choices_parse_and_print() {
        for c in ["auto", "threads", "processes"] {
            assert_eq!(c.parse::<ExecutorChoice>().unwrap().to_string(), c);
        }
        assert!("thread".parse::<ExecutorChoice>().is_err());
        assert_eq!(
            serde_json::to_string(&Executor::Threads).unwrap(),
            "\"threads\""
        );
    }

    #[test]
    fn a_panicking_run_fails_alone_and_every_other_run_is_answered() {
        let requests: Vec<RunRequest> = (0..6)
            .map(|index| RunRequest {
                index,
                kind: RunKind::Solve,
                scenario: String::new(),
            })
            .collect();
        let (tx, rx) = mpsc::channel();
        let fake = |r: &RunRequest| {
            assert!(r.index != 3, "boom in run {}", r.index);
            RunAnswer {
                index: r.index,
                outcome: Outcome::failed(format!("fake {}", r.index)),
            }
        };
        run_in_threads(requests, 2, fake, &tx).unwrap();
        drop(tx);
        let mut got: Vec<RunAnswer> = rx.iter().collect();
        got.sort_by_key(|a| a.index);
        assert_eq!(got.len(), 6);
        for a in &got {
            let e = a.outcome.error.clone().unwrap_or_default();
            if a.index == 3 {
                assert!(e.contains("panicked") && e.contains("boom in run 3"), "{e}");
            } else {
                assert_eq!(e, format!("fake {}", a.index));
            }
        }
    }

    #[test]
    fn requests_are_taken_as_threads_become_free() {
        use std::sync::atomic::AtomicUsize;
        // An endless stream of requests: the executor takes one whenever a thread is free, so
        // at most one per thread is taken and not yet answered; it stops when the receiver is
        // gone.
        let (taken, answered, most) = (
            AtomicUsize::new(0),
            AtomicUsize::new(0),
            AtomicUsize::new(0),
        );
        let requests = (0..).map(|index| {
            let in_flight =
                taken.fetch_add(1, Ordering::SeqCst) + 1 - answered.load(Ordering::SeqCst);
            most.fetch_max(in_flight, Ordering::SeqCst);
            RunRequest {
                index,
                kind: RunKind::Solve,
                scenario: String::new(),
            }
        });
        let (tx, rx) = mpsc::channel::<RunAnswer>();
        let fake = |r: &RunRequest| {
            std::thread::sleep(std::time::Duration::from_millis(1));
            answered.fetch_add(1, Ordering::SeqCst);
            RunAnswer {
                index: r.index,
                outcome: Outcome::failed("fake"),
            }
        };
        std::thread::scope(|s| {
            s.spawn(move || {
                let got: Vec<usize> = rx.iter().take(40).map(|a| a.index).collect();
                assert_eq!(got.len(), 40);
            });
            run_in_threads(requests, 3, fake, &tx).unwrap();
        });
        assert!(taken.load(Ordering::SeqCst) >= 40);
        let most = most.load(Ordering::SeqCst);
        assert!(
            (1..=3).contains(&most),
            "{most} requests in flight on 3 threads"
        );
    }

    #[test]
    fn an_unparsable_scenario_is_a_failed_answer() {
        let a = answer(&RunRequest {
            index: 7,
            kind: RunKind::Solve,
            scenario: "not = [toml".into(),
        });
        assert_eq!(a.index, 7);
        assert!(!a.outcome.ok && a.outcome.error.is_some());
    }
}
