//! Headless batch experiments: parameter sweeps and Monte Carlo draws over scenarios, run in
//! simulated time so that results repeat.
//!
//! A batch SPEC (TOML, see `scenarios/*.batch.toml`) names a base scenario, the kind of run
//! (`closed-loop` or `solve`), overrides applied to every run, sweeps (a cartesian grid over
//! scenario fields named by path, e.g. `obstacles[0].angular_speed`) and Monte Carlo draws.
//! This module holds everything but the worker-process orchestration (which lives in the
//! `uavtraj` binary, `uavtraj batch`):
//!
//! * [`spec`]: parsing and checking a SPEC ([`BatchSpec`]), expanding it into runs ([`Job`]),
//!   stable run ids, deterministic per-run draws, sharding ([`Shard`]);
//! * [`select`]: the runs one invocation runs ([`Selection`]: a shard, generated lazily) and
//!   their check before the first one starts;
//! * [`record`]: executing one run ([`execute`]) and the line of `results.ndjson` it becomes
//!   ([`RunRecord`]), reading such a file back (a torn last line is ignored);
//! * [`executor`]: where runs execute — worker processes, or a rayon thread pool when every run
//!   uses the built-in (thread-safe) linear solver ([`choose_executor`], [`run_in_threads`]) —
//!   and the per-run function both use ([`answer`]);
//! * [`aggregate`](mod@aggregate): per-group statistics (`summary.json`, `summary.csv`) and SVG plots.
//!
//! Runs are numbered `0..run_count` with the first sweep varying slowest and the Monte Carlo
//! replicate fastest. Run `i` is computed from `(SPEC, i)` when it is needed (the index is
//! decomposed into one value per sweep and the replicate; the draws are seeded from `i`), so no
//! list of runs is ever built: a batch may have up to [`MAX_RUNS`] (2^53) runs, of which one
//! invocation (a shard) runs at most [`MAX_SELECTED_RUNS`]. Each draw comes from the start of a
//! ChaCha12 stream keyed by `(seed, run index, parameter)` ([`sim::world::Rng::keyed`]), so
//! neither the number of workers, the executor nor sharding changes it, and it is the same on
//! every platform; `batch.json` records the generator ([`sim::world::GENERATOR`]).

pub mod aggregate;
pub mod executor;
pub mod path;
pub mod record;
pub mod select;
pub mod spec;

pub use aggregate::{aggregate, dedup, write_outputs, BatchSummary, GroupSummary};
pub use executor::{
    answer, choose_executor, run_in_threads, thread_safe, Executor, ExecutorChoice,
    ExecutorDecision, ExecutorSurvey, RunAnswer, RunRequest,
};
pub use record::{
    execute, read_results, scan_results, Metrics, Outcome, ResultsFile, ResultsScan, RunRecord,
    Timing,
};
pub use select::Selection;
pub use spec::{
    BatchMeta, BatchSpec, Distribution, Job, McParam, MonteCarlo, RunKind, Shard, Sweep, MAX_RUNS,
    MAX_SELECTED_RUNS, MAX_SWEEP_VALUES,
};

use thiserror::Error;

/// Errors of batch specs, result files and batch outputs.
#[derive(Debug, Error)]
pub enum BatchError {
    /// A SPEC field is missing, malformed or out of range.
    #[error("invalid batch spec field `{field}`: {reason}")]
    Spec {
        /// Path of the field in the SPEC, e.g. `sweep[1].range.count` or `sweep[0].path`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The SPEC does not parse as TOML or does not match the SPEC schema.
    #[error("cannot parse batch spec {path}: {source}")]
    Parse {
        /// The SPEC file.
        path: String,
        /// toml's message (with line and column).
        #[source]
        source: toml::de::Error,
    },
    /// The base scenario is invalid.
    #[error("invalid base scenario: {0}")]
    Base(#[from] sim::scenario::ScenarioError),
    /// One invocation would select more runs than it may run ([`MAX_SELECTED_RUNS`]).
    #[error(
        "shard {shard} of this batch holds {selected} of its {total} runs, more than the \
         {limit} one invocation runs (they are checked before the first one starts and their \
         records are summarized in memory): run it as shards, --shard I/N with N ≥ \
         {min_shards}, and combine them with `uavtraj batch merge`"
    )]
    TooManySelected {
        /// The shard, `I/N` (`1/1`: the whole batch).
        shard: String,
        /// Runs it holds.
        selected: usize,
        /// Runs of the batch.
        total: usize,
        /// [`MAX_SELECTED_RUNS`].
        limit: usize,
        /// The smallest N whose shards all fit.
        min_shards: usize,
    },
    /// A `--shard` argument is malformed.
    #[error("invalid shard `{0}`: expected I/N with 1 ≤ I ≤ N")]
    Shard(String),
    /// A line of a results file is not a run record.
    #[error("{path}:{line}: not a batch result record: {reason}")]
    Record {
        /// The results file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// The JSON error.
        reason: String,
    },
    /// A run of the batch has an invalid scenario (a swept or drawn value the scenario check
    /// rejects): the batch is refused before any run starts.
    #[error("run {index}{} is invalid: {reason}", if params.is_empty() { String::new() } else { format!(" ({params})") })]
    InvalidRun {
        /// Run index.
        index: usize,
        /// Its swept and drawn values, `path=value, …` (empty without any).
        params: String,
        /// The scenario error, naming the field.
        reason: String,
    },
    /// A record of the results file to resume is not a run of this batch.
    #[error(
        "results.ndjson, record {record}: {reason}; refusing to resume (choose another --out)"
    )]
    ForeignRecord {
        /// 1-based position of the record in the file.
        record: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// Files to be combined or resumed come from different SPECs.
    #[error("{0}")]
    Mismatch(String),
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// JSON encoding error.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A plot could not be drawn.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// `--executor threads` was asked for, but a run's linear solver is not thread-safe.
    #[error(
        "--executor threads: run {run} uses linear solver {linear_solver}, which is not \
         thread-safe (MUMPS keeps global state: its solves are serialized process-wide); set \
         solver.linear_solver = \"builtin\" for every run, or use --executor processes or auto"
    )]
    NotThreadSafe {
        /// The first such run.
        run: usize,
        /// Its linear solver (`mumps`).
        linear_solver: String,
    },
    /// The thread pool of the thread executor could not be started.
    #[error("cannot start the batch thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

impl BatchError {
    /// A [`BatchError::Spec`] for `field`.
    pub fn spec(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Spec {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// A [`BatchError::Io`] for `path`.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// 64-bit FNV-1a, the hash behind run ids and spec fingerprints (stable across platforms and
/// releases, unlike `std`'s hasher).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
