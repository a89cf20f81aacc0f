//! One run: executing it, and the line of `results.ndjson` it becomes.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::spec::{Job, RunKind};
use super::BatchError;
use planner::{Budget, SolveMode};
use sim::closed_loop::{self, Clock, LoopConfig};
use sim::scenario::Scenario;

/// A solve-only run counts as colliding when its clearance certificate is below this, metres.
pub const SOLVE_COLLISION_MARGIN_M: f64 = -1e-3;

/// Deterministic per-run metrics (in simulated time they repeat exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Closed loop: control steps below R. Solve: 1 if the plan's clearance certificate is below
    /// [`SOLVE_COLLISION_MARGIN_M`], else 0.
    pub collisions: usize,
    /// Smallest clearance `‖x − p‖ − R`, metres (`None` without obstacles).
    pub min_clearance_m: Option<f64>,
    /// Goals reached (closed loop only).
    pub legs_completed: Option<usize>,
    /// Optimizer slots (1 for a solve).
    pub solves: usize,
    /// Slots without a new plan (a solve: 1 if it did not converge).
    pub solve_failures: usize,
    /// Planned duration T, seconds (solve only).
    pub plan_duration_s: Option<f64>,
}

/// Wall-clock measurements of a run (they vary between runs; excluded from comparisons).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the run, seconds.
    pub wall_time_s: f64,
    /// Median solve time, milliseconds.
    pub solve_ms_median: f64,
    /// 95th percentile of the solve time, milliseconds.
    pub solve_ms_p95: f64,
    /// Largest solve time, milliseconds.
    pub solve_ms_max: f64,
}

/// What executing a run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The run finished as intended (closed loop: it ran and flew at least one plan, see
    /// [`plan_never_adopted`]; solve: it converged).
    pub ok: bool,
    /// Why not, if not.
    pub error: Option<String>,
    /// Metrics, when the run produced any (a non-converged solve still has them).
    pub metrics: Option<Metrics>,
    /// The full summary without wall-clock fields (closed loop: [`closed_loop::Summary`]).
    pub summary: Option<Json>,
    /// Wall-clock measurements.
    pub timing: Option<Timing>,
}

impl Outcome {
    /// A failure with a reason and nothing else.
    pub fn failed(reason: impl Into<String>) -> Outcome {
        Outcome {
            ok: false,
            error: Some(reason.into()),
            metrics: None,
            summary: None,
            timing: None,
        }
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Executes one run of `kind` on a (valid) scenario, in this process and thread. Closed-loop runs
/// use the simulated clock. Errors become failed outcomes, never panics of the caller (a panic
/// inside the planner is caught and reported).
pub fn execute(kind: RunKind, scenario: &Scenario) -> Outcome {
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match kind {
        RunKind::ClosedLoop => closed(scenario),
        RunKind::Solve => solve(scenario),
    }));
    r.unwrap_or_else(|p| Outcome::failed(format!("panicked: {}", panic_message(&*p))))
}

/// The message of a caught panic (`unknown panic` when it is neither a `String` nor a `&str`).
pub(crate) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into())
}

/// Whether a closed-loop run never flew a plan: every optimizer slot failed or was dropped (or
/// there was none), so the UAV only ever hovered with the APF. Its clearance and collision
/// count say nothing about the planner, and such a run must not look like a success.
pub fn plan_never_adopted(s: &closed_loop::Summary) -> bool {
    s.solve_failures + s.solves_dropped >= s.solves
}

/// Why a closed-loop run never flew a plan (see [`plan_never_adopted`]), with the final Ipopt
/// statuses counted.
pub fn no_plan_reason(s: &closed_loop::Summary) -> String {
    let statuses: Vec<String> = s
        .statuses
        .iter()
        .map(|(k, n)| format!("{n} × {k}"))
        .collect();
    format!(
        "no plan was ever adopted: {} of {} solves failed, {} dropped ({})",
        s.solve_failures,
        s.solves,
        s.solves_dropped,
        if statuses.is_empty() {
            "no solve".to_string()
        } else {
            statuses.join(", ")
        }
    )
}

fn closed(scenario: &Scenario) -> Outcome {
    let mut config = LoopConfig::from_scenario(scenario);
    config.clock = Clock::Simulated;
    config.record_plans = false;
    match closed_loop::run(scenario, &config, None) {
        Err(e) => Outcome::failed(e.to_string()),
        Ok(r) => {
            let s = &r.summary;
            let no_plan = plan_never_adopted(s);
            Outcome {
                ok: !no_plan,
                error: no_plan.then(|| no_plan_reason(s)),
                metrics: Some(Metrics {
                    collisions: s.collisions,
                    min_clearance_m: finite(s.min_clearance_m),
                    legs_completed: Some(s.legs_completed),
                    solves: s.solves,
                    solve_failures: s.solve_failures,
                    plan_duration_s: None,
                }),
                summary: serde_json::to_value(s.without_wall_clock()).ok(),
                timing: Some(Timing {
                    wall_time_s: s.wall_time_s,
                    solve_ms_median: s.solve_time_ms.median,
                    solve_ms_p95: s.solve_time_ms.p95,
                    solve_ms_max: s.solve_time_ms.max,
                }),
            }
        }
    }
}

fn solve(scenario: &Scenario) -> Outcome {
    let begun = std::time::Instant::now();
    let plan = scenario.planner().and_then(|mut p| {
        let plan = p.solve(SolveMode::Cold, &Budget::default())?;
        Ok((plan, p))
    });
    match plan {
        Err(e) => Outcome::failed(e.to_string()),
        Ok((plan, planner)) => {
            let clearance = plan.min_clearance();
            let ms = plan.solve_time().as_secs_f64() * 1e3;
            let converged = plan.converged();
            let error = if !converged {
                Some(format!("solver did not converge: {}", plan.status.name()))
            } else if !plan.certified {
                Some(format!(
                    "converged, not certified: the plan cuts a sphere by {:.4} m between nodes",
                    -clearance
                ))
            } else {
                None
            };
            Outcome {
                ok: error.is_none(),
                error,
                metrics: Some(Metrics {
                    collisions: usize::from(clearance < SOLVE_COLLISION_MARGIN_M),
                    min_clearance_m: finite(clearance),
                    legs_completed: None,
                    solves: 1,
                    solve_failures: usize::from(!converged),
                    plan_duration_s: Some(plan.duration()),
                }),
                summary: Some(serde_json::json!({
                    "status": plan.status.name(),
                    "converged": converged,
                    "certified": plan.certified,
                    "outcome": plan.outcome().as_str(),
                    "T": plan.duration(),
                    "iterations": plan.iterations(),
                    "objective": plan.objective,
                    "constraint_violation": plan.constraint_violation,
                    "min_clearance_m": finite(clearance),
                    "degree": planner.degree().get(),
                    "nodes": planner.degree().node_count(),
                    "variables": planner.num_variables(),
                    "constraints": planner.num_constraints(),
                })),
                timing: Some(Timing {
                    wall_time_s: begun.elapsed().as_secs_f64(),
                    solve_ms_median: ms,
                    solve_ms_p95: ms,
                    solve_ms_max: ms,
                }),
            }
        }
    }
}

/// One line of `results.ndjson`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index in the batch.
    pub index: usize,
    /// Stable run id.
    pub id: String,
    /// Group key (sweep parameters).
    pub group: String,
    /// Swept values, by path.
    pub sweep: BTreeMap<String, Json>,
    /// Monte Carlo draws, by path.
    #[serde(default)]
    pub draws: BTreeMap<String, f64>,
    /// Monte Carlo replicate.
    #[serde(default)]
    pub replicate: Option<usize>,
    /// What the run produced.
    #[serde(flatten)]
    pub outcome: Outcome,
}

impl RunRecord {
    /// The record of `job` with `outcome`.
    pub fn new(job: &Job, outcome: Outcome) -> RunRecord {
        RunRecord {
            index: job.index,
            id: job.id.clone(),
            group: job.group.clone(),
            sweep: job.sweep.clone(),
            draws: job.draws.clone(),
            replicate: job.replicate,
            outcome,
        }
    }

    /// The record without its wall-clock measurements, for comparing batches.
    pub fn without_wall_clock(&self) -> RunRecord {
        let mut r = self.clone();
        r.outcome.timing = None;
        r
    }

    /// The record as one line of JSON with its newline.
    ///
    /// # Errors
    /// Only if serialization fails (it does not for records built here).
    pub fn to_line(&self) -> Result<String, BatchError> {
        let mut s = serde_json::to_string(self)?;
        s.push('\n');
        Ok(s)
    }
}

/// A results file read back.
#[derive(Debug, Default)]
pub struct ResultsFile {
    /// The complete records, in file order.
    pub records: Vec<RunRecord>,
    /// Bytes up to the end of the last complete line: appending must start here.
    pub valid_len: u64,
    /// A trailing partial line (a run being written when the batch was killed) was ignored.
    pub torn_tail: bool,
}

/// What [`scan_results`] found besides the records it handed over.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ResultsScan {
    /// Complete records read.
    pub records: usize,
    /// Bytes up to the end of the last complete line: appending must start here.
    pub valid_len: u64,
    /// A trailing partial line (a run being written when the batch was killed) was ignored.
    pub torn_tail: bool,
}

/// Reads `results.ndjson` (missing file: empty). A last line without its newline is torn and
/// ignored; any other line must be a record.
///
/// # Errors
/// [`BatchError::Io`], or [`BatchError::Record`] naming the line.
pub fn read_results(path: &Path) -> Result<ResultsFile, BatchError> {
    let mut records = Vec::new();
    let scan = scan_results(path, |_, r| {
        records.push(r);
        Ok(())
    })?;
    Ok(ResultsFile {
        records,
        valid_len: scan.valid_len,
        torn_tail: scan.torn_tail,
    })
}

/// Reads `results.ndjson` as a stream (missing file: empty), handing each complete record to
/// `f` with its 1-based position among the records, so that memory does not grow with the file
/// unless `f` keeps the records. Lines as in [`read_results`]; an error of `f` stops the scan.
///
/// # Errors
/// [`BatchError::Io`], [`BatchError::Record`] naming the line, or the error of `f`.
pub fn scan_results(
    path: &Path,
    mut f: impl FnMut(usize, RunRecord) -> Result<(), BatchError>,
) -> Result<ResultsScan, BatchError> {
    use std::io::BufRead;
    let file = match std::fs::File::open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(ResultsScan::default()),
        Err(e) => return Err(BatchError::io(path, e)),
    };
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    let mut scan = ResultsScan::default();
    let mut line = Vec::new();
    for n in 1.. {
        line.clear();
        let read = reader
            .read_until(b'\n', &mut line)
            .map_err(|e| BatchError::io(path, e))?;
        if read == 0 {
            break;
        }
        if line.last() != Some(&b'\n') {
            // A last line without its newline: torn.
            scan.torn_tail = true;
            break;
        }
        scan.valid_len += read as u64;
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let r: RunRecord = serde_json::from_slice(&line).map_err(|e| BatchError::Record {
            path: path.display().to_string(),
            line: n,
            reason: e.to_string(),
        })?;
        scan.records += 1;
        f(scan.records, r)?;
    }
    Ok(scan)
}
