//! Per-group statistics of a batch and its plots.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::record::RunRecord;
use super::spec::BatchMeta;
use super::BatchError;
use crate::report::{draw_histogram, draw_lines};

/// Statistics of one group of runs (one grid point), or of the whole batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// Group key.
    pub group: String,
    /// Swept values of the group, by path.
    pub sweep: BTreeMap<String, Json>,
    /// Runs recorded.
    pub runs: usize,
    /// Runs that succeeded.
    pub succeeded: usize,
    /// `succeeded / runs`.
    pub success_rate: f64,
    /// Fraction of the successful runs with collisions > 0 (`None` without successful runs).
    pub collision_rate: Option<f64>,
    /// Smallest clearance over the successful runs, metres.
    pub clearance_min_m: Option<f64>,
    /// 5th percentile of the per-run smallest clearance, metres.
    pub clearance_p5_m: Option<f64>,
    /// Median of the per-run smallest clearance, metres.
    pub clearance_median_m: Option<f64>,
    /// Median over runs of the per-run median solve time, ms.
    pub solve_ms_median: Option<f64>,
    /// 95th percentile over runs of the per-run p95 solve time, ms.
    pub solve_ms_p95: Option<f64>,
    /// Largest solve time of any run, ms.
    pub solve_ms_max: Option<f64>,
    /// Mean legs completed (closed loop).
    pub legs_mean: Option<f64>,
    /// Mean planned duration T, seconds (solve runs).
    pub plan_duration_mean_s: Option<f64>,
    /// Failure reasons, counted.
    pub failures: BTreeMap<String, usize>,
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSummary {
    /// The batch.
    pub meta: BatchMeta,
    /// Runs recorded (distinct ids).
    pub recorded_runs: usize,
    /// Runs of the batch not recorded (e.g. other shards, or an interrupted batch).
    pub missing_runs: usize,
    /// All runs together.
    pub overall: GroupSummary,
    /// Per group, in grid order.
    pub groups: Vec<GroupSummary>,
}

/// Nearest-rank percentile of a sorted sample.
fn rank(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let n = sorted.len();
    Some(sorted[((q * n as f64).ceil() as usize).clamp(1, n) - 1])
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn summarize(group: &str, sweep: BTreeMap<String, Json>, runs: &[&RunRecord]) -> GroupSummary {
    let ok: Vec<&RunRecord> = runs.iter().copied().filter(|r| r.outcome.ok).collect();
    let sorted = |f: &dyn Fn(&RunRecord) -> Option<f64>| {
        let mut v: Vec<f64> = ok
            .iter()
            .filter_map(|r| f(r))
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let clearance = sorted(&|r| r.outcome.metrics.as_ref()?.min_clearance_m);
    let med = sorted(&|r| Some(r.outcome.timing.as_ref()?.solve_ms_median));
    let p95 = sorted(&|r| Some(r.outcome.timing.as_ref()?.solve_ms_p95));
    let max = sorted(&|r| Some(r.outcome.timing.as_ref()?.solve_ms_max));
    let legs = sorted(&|r| r.outcome.metrics.as_ref()?.legs_completed.map(|l| l as f64));
    let plan_t = sorted(&|r| r.outcome.metrics.as_ref()?.plan_duration_s);
    let colliding = ok
        .iter()
        .filter(|r| r.outcome.metrics.as_ref().is_some_and(|m| m.collisions > 0))
        .count();
    let mut failures = BTreeMap::new();
    for r in runs.iter().filter(|r| !r.outcome.ok) {
        let reason = r.outcome.error.clone().unwrap_or_else(|| "unknown".into());
        *failures.entry(reason).or_insert(0) += 1;
    }
    GroupSummary {
        group: group.to_string(),
        sweep,
        runs: runs.len(),
        succeeded: ok.len(),
        success_rate: if runs.is_empty() {
            0.0
        } else {
            ok.len() as f64 / runs.len() as f64
        },
        collision_rate: (!ok.is_empty()).then(|| colliding as f64 / ok.len() as f64),
        clearance_min_m: clearance.first().copied(),
        clearance_p5_m: rank(&clearance, 0.05),
        clearance_median_m: rank(&clearance, 0.5),
        solve_ms_median: rank(&med, 0.5),
        solve_ms_p95: rank(&p95, 0.95),
        solve_ms_max: max.last().copied(),
        legs_mean: mean(&legs),
        plan_duration_mean_s: mean(&plan_t),
        failures,
    }
}

/// Keeps the first record of every id, sorted by run index.
pub fn dedup(records: Vec<RunRecord>) -> Vec<RunRecord> {
    let mut seen = std::collections::HashSet::new();
    let mut out: Vec<RunRecord> = records
        .into_iter()
        .filter(|r| seen.insert(r.id.clone()))
        .collect();
    out.sort_by_key(|r| r.index);
    out
}

/// Per-group statistics of the records (deduplicated by id; groups in the order of their first
/// run index), computed in parallel.
pub fn aggregate(meta: &BatchMeta, records: &[RunRecord]) -> BatchSummary {
    let mut order: Vec<(usize, &str)> = Vec::new();
    let mut by_group: BTreeMap<&str, Vec<&RunRecord>> = BTreeMap::new();
    let mut seen = std::collections::HashSet::new();
    for r in records {
        if !seen.insert(r.id.as_str()) {
            continue;
        }
        let e = by_group.entry(r.group.as_str()).or_default();
        e.push(r);
    }
    for (g, rs) in &by_group {
        order.push((rs.iter().map(|r| r.index).min().unwrap_or(0), g));
    }
    order.sort();
    let groups: Vec<GroupSummary> = order
        .par_iter()
        .map(|&(_, g)| {
            let rs = &by_group[g];
            summarize(g, rs[0].sweep.clone(), rs)
        })
        .collect();
    let all: Vec<&RunRecord> = by_group.values().flatten().copied().collect();
    BatchSummary {
        meta: meta.clone(),
        recorded_runs: all.len(),
        missing_runs: meta.total_runs.saturating_sub(all.len()),
        overall: summarize("overall", BTreeMap::new(), &all),
        groups,
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// `summary.csv`: one line per group in grid order, then `overall`; the swept values as text
/// (strings unquoted), empty where a group has none.
fn write_csv(path: &Path, s: &BatchSummary) -> Result<(), BatchError> {
    let file = std::fs::File::create(path).map_err(|e| BatchError::io(path, e))?;
    let mut w = csv::Writer::from_writer(file);
    let rows = |w: &mut csv::Writer<std::fs::File>| -> csv::Result<()> {
        let mut header = vec!["group"];
        header.extend(s.meta.sweep_paths.iter().map(String::as_str));
        header.extend([
            "runs",
            "succeeded",
            "success_rate",
            "collision_rate",
            "clearance_min_m",
            "clearance_p5_m",
            "clearance_median_m",
            "solve_ms_median",
            "solve_ms_p95",
            "solve_ms_max",
            "legs_mean",
            "plan_duration_mean_s",
        ]);
        w.write_record(&header)?;
        for g in s.groups.iter().chain(std::iter::once(&s.overall)) {
            w.write_field(&g.group)?;
            for p in &s.meta.sweep_paths {
                match g.sweep.get(p) {
                    Some(Json::String(v)) => w.write_field(v)?,
                    Some(other) => w.write_field(other.to_string())?,
                    None => w.write_field("")?,
                }
            }
            w.write_field(g.runs.to_string())?;
            w.write_field(g.succeeded.to_string())?;
            w.write_field(format!("{}", g.success_rate))?;
            for v in [
                g.collision_rate,
                g.clearance_min_m,
                g.clearance_p5_m,
                g.clearance_median_m,
                g.solve_ms_median,
                g.solve_ms_p95,
                g.solve_ms_max,
                g.legs_mean,
                g.plan_duration_mean_s,
            ] {
                w.write_field(opt(v))?;
            }
            w.write_record(None::<&[u8]>)?;
        }
        w.flush()?;
        Ok(())
    };
    rows(&mut w).map_err(|e| BatchError::io(path, e.into()))
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), BatchError> {
    let mut f = std::fs::File::create(path).map_err(|e| BatchError::io(path, e))?;
    f.write_all(bytes).map_err(|e| BatchError::io(path, e))
}

/// The x coordinate of a group: the first swept value if numeric, else its position in the
/// sweep's list.
fn x_of(meta: &BatchMeta, g: &GroupSummary) -> Option<f64> {
    let p = meta.sweep_paths.first()?;
    let v = g.sweep.get(p)?;
    v.as_f64().or_else(|| {
        meta.sweep_values
            .first()?
            .iter()
            .position(|w| w == v)
            .map(|i| i as f64)
    })
}

/// Series against the first swept parameter: one per combination of the other swept values.
fn series_by_rest(
    meta: &BatchMeta,
    s: &BatchSummary,
    f: &dyn Fn(&GroupSummary) -> Option<f64>,
) -> Vec<(String, Vec<(f64, f64)>)> {
    let mut out: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for g in &s.groups {
        let (Some(x), Some(y)) = (x_of(meta, g), f(g)) else {
            continue;
        };
        let rest: Vec<String> = meta.sweep_paths[1..]
            .iter()
            .filter_map(|p| g.sweep.get(p).map(|v| format!("{p}={v}")))
            .collect();
        let key = rest.join(", ");
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, pts)) => pts.push((x, y)),
            None => out.push((key, vec![(x, y)])),
        }
    }
    for (_, pts) in &mut out {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out.truncate(8);
    out
}

type Plot<'a> = Box<dyn Fn() -> Result<(), BatchError> + Send + Sync + 'a>;

/// Writes `summary.json`, `summary.csv` and the plots into `dir`: `clearance.svg` and
/// `rates.svg` against the first swept parameter (with sweeps), `clearance_hist.svg` and
/// `solve_times.svg` (histograms over runs). Plots are drawn in parallel.
///
/// # Errors
/// [`BatchError::Io`], [`BatchError::Json`] or [`BatchError::Report`].
pub fn write_outputs(
    dir: &Path,
    summary: &BatchSummary,
    records: &[RunRecord],
) -> Result<Vec<String>, BatchError> {
    let json = serde_json::to_string_pretty(summary)? + "\n";
    write_file(&dir.join("summary.json"), json.as_bytes())?;
    write_csv(&dir.join("summary.csv"), summary)?;
    let meta = &summary.meta;
    let mut written = vec!["summary.json".to_string(), "summary.csv".to_string()];
    let mut plots: Vec<(&str, Plot<'_>)> = Vec::new();
    let x_desc = meta.sweep_paths.first().cloned().unwrap_or_default();
    if !meta.sweep_paths.is_empty() && !summary.groups.is_empty() {
        let single = meta.sweep_paths.len() == 1;
        let clearance: Vec<(String, Vec<(f64, f64)>)> = if single {
            [
                ("min", series_by_rest(meta, summary, &|g| g.clearance_min_m)),
                ("p5", series_by_rest(meta, summary, &|g| g.clearance_p5_m)),
                (
                    "median",
                    series_by_rest(meta, summary, &|g| g.clearance_median_m),
                ),
            ]
            .into_iter()
            .filter_map(|(n, mut s)| s.pop().map(|(_, pts)| (n.to_string(), pts)))
            .collect()
        } else {
            series_by_rest(meta, summary, &|g| g.clearance_median_m)
                .into_iter()
                .map(|(k, p)| (format!("median, {k}"), p))
                .collect()
        };
        let rates: Vec<(String, Vec<(f64, f64)>)> = if single {
            [
                (
                    "collision rate",
                    series_by_rest(meta, summary, &|g| g.collision_rate),
                ),
                (
                    "success rate",
                    series_by_rest(meta, summary, &|g| Some(g.success_rate)),
                ),
            ]
            .into_iter()
            .filter_map(|(n, mut s)| s.pop().map(|(_, pts)| (n.to_string(), pts)))
            .collect()
        } else {
            series_by_rest(meta, summary, &|g| g.collision_rate)
                .into_iter()
                .map(|(k, p)| (format!("collision rate, {k}"), p))
                .collect()
        };
        let xd = x_desc.clone();
        plots.push((
            "clearance.svg",
            Box::new(move || {
                let s: Vec<(&str, Vec<(f64, f64)>)> = clearance
                    .iter()
                    .map(|(n, p)| (n.as_str(), p.clone()))
                    .collect();
                draw_lines(
                    &dir.join("clearance.svg"),
                    &format!("{}: smallest clearance per run", meta.name),
                    &xd,
                    "clearance [m]",
                    &s,
                    Some(0.0),
                )
                .map_err(BatchError::from)
            }),
        ));
        let xd = x_desc.clone();
        plots.push((
            "rates.svg",
            Box::new(move || {
                let s: Vec<(&str, Vec<(f64, f64)>)> =
                    rates.iter().map(|(n, p)| (n.as_str(), p.clone())).collect();
                draw_lines(
                    &dir.join("rates.svg"),
                    &format!("{}: collision and success rates", meta.name),
                    &xd,
                    "fraction of runs",
                    &s,
                    Some(0.0),
                )
                .map_err(BatchError::from)
            }),
        ));
    }
    let ok = || records.iter().filter(|r| r.outcome.ok);
    let clearances: Vec<f64> = ok()
        .filter_map(|r| r.outcome.metrics.as_ref()?.min_clearance_m)
        .collect();
    let times: Vec<f64> = ok()
        .filter_map(|r| Some(r.outcome.timing.as_ref()?.solve_ms_median))
        .collect();
    if !clearances.is_empty() {
        plots.push((
            "clearance_hist.svg",
            Box::new(move || {
                draw_histogram(
                    &dir.join("clearance_hist.svg"),
                    &format!("{}: smallest clearance per run", meta.name),
                    "clearance [m]",
                    &clearances,
                    20,
                )
                .map_err(BatchError::from)
            }),
        ));
    }
    if !times.is_empty() {
        plots.push((
            "solve_times.svg",
            Box::new(move || {
                draw_histogram(
                    &dir.join("solve_times.svg"),
                    &format!("{}: median solve time per run", meta.name),
                    "solve time [ms]",
                    &times,
                    20,
                )
                .map_err(BatchError::from)
            }),
        ));
    }
    plots
        .par_iter()
        .map(|(_, f)| f())
        .collect::<Result<Vec<()>, _>>()?;
    written.extend(plots.iter().map(|(n, _)| n.to_string()));
    Ok(written)
}
