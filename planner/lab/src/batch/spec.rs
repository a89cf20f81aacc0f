//! Batch SPEC files: parsing, checking, expansion into runs, sharding.
//!
//! ```toml
//! name = "speed-sweep"          # default: the file stem
//! run = "closed-loop"           # or "solve" (one cold solve per run)
//! base = "lab.toml"             # relative to the SPEC; omitted: the built-in lab;
//!                               # or an inline [base] table with the scenario schema
//! [overrides]                   # applied to every run, keys are field paths
//! experiment.duration_s = 20.0
//! "obstacles[0].phase" = 0.5
//!
//! [[sweep]]                     # several sweeps form a cartesian grid
//! path = "obstacles[0].angular_speed"
//! range = { start = 0.25, stop = 2.0, count = 8 }   # endpoint = false excludes stop
//! # values = [0.25, 0.5, 1.0]
//!
//! [monte_carlo]                 # `count` draws per grid point
//! count = 10
//! seed = 1
//! [[monte_carlo.param]]
//! path = "obstacles[0].phase"
//! dist = "uniform"              # low, high; or "normal": mean, std
//! low = 0.0
//! high = 6.283185307179586
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::{fnv1a64, BatchError};
use crate::batch::path::{path_exists, set_path};
use sim::scenario::Scenario;
use sim::world::Rng;

/// Largest number of runs of a batch SPEC (the sweep lengths times the Monte Carlo count): 2^53.
///
/// Runs are generated one at a time from `(SPEC, index)` ([`BatchSpec::job`]), so a SPEC's size
/// costs no memory; the limit keeps every run index and count an integer that JSON readers using
/// doubles (`results.ndjson`, `batch.json`, `summary.json`) read exactly. What one invocation
/// runs is limited apart, by [`MAX_SELECTED_RUNS`].
pub const MAX_RUNS: u64 = 1 << 53;

/// Largest number of values of one sweep (`range.count` or the length of `values`): each sweep's
/// values are held in memory and written into `batch.json`.
pub const MAX_SWEEP_VALUES: usize = 1_000_000;

/// Largest number of runs one invocation of `uavtraj batch` selects (the whole batch, or its
/// `--shard`): they are checked one by one before the first starts, `--resume` keeps the indices
/// of the runs already done, and the summary of the output folder holds the records of all of
/// them in memory. A larger batch runs as shards ([`Selection::new`](super::Selection::new)
/// says how many) merged with `uavtraj batch merge`.
pub const MAX_SELECTED_RUNS: usize = 1_000_000;

/// What each run of a batch does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunKind {
    /// The closed loop in simulated time ([`sim::closed_loop::run`]).
    ClosedLoop,
    /// One cold solve of the scenario ([`planner::Planner::solve`]).
    Solve,
}

/// One swept field and its values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// Field path, e.g. `obstacles[0].angular_speed`.
    pub path: String,
    /// The values, in order (at least one).
    pub values: Vec<toml::Value>,
}

/// The distribution of a Monte Carlo parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "dist", rename_all = "kebab-case")]
pub enum Distribution {
    /// Uniform on `[low, high)`.
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end (≥ low).
        high: f64,
    },
    /// Gaussian.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (≥ 0).
        std: f64,
    },
}

/// One Monte Carlo parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct McParam {
    /// Field path.
    pub path: String,
    /// Its distribution.
    #[serde(flatten)]
    pub dist: Distribution,
    /// Drawn only for runs whose scenario document has the field (`when_present = true`: the
    /// key is written in the base, the overrides or the run's swept values), e.g. the third
    /// obstacle's speed where a sweep gives some runs one obstacle and others three. A run
    /// without the field records no draw for it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub when_present: bool,
}

/// Monte Carlo draws: `count` replicates per grid point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarlo {
    /// Replicates per grid point (≥ 1).
    pub count: usize,
    /// Base seed.
    pub seed: u64,
    /// The drawn parameters (may be empty: plain replicates).
    pub params: Vec<McParam>,
}

/// A checked batch SPEC.
#[derive(Debug, Clone)]
pub struct BatchSpec {
    /// Name of the batch (reports).
    pub name: String,
    /// What each run does.
    pub kind: RunKind,
    /// The base scenario with the overrides applied (validated).
    pub base: Scenario,
    /// The overrides applied to every run, in order.
    pub overrides: Vec<(String, toml::Value)>,
    /// The sweeps; the first varies slowest.
    pub sweeps: Vec<Sweep>,
    /// Monte Carlo draws, if any.
    pub monte_carlo: Option<MonteCarlo>,
    /// The product of the sweep lengths and the Monte Carlo count, checked at parse time.
    runs: usize,
    base_doc: toml::Value,
}

/// One run of a batch, ready to execute.
#[derive(Debug, Clone)]
pub struct Job {
    /// Run index in `0..run_count`.
    pub index: usize,
    /// Stable id (hash of the index and the parameters).
    pub id: String,
    /// Group key: the sweep parameters (`path=value, …`), `all` without sweeps.
    pub group: String,
    /// The swept values of this run, by path.
    pub sweep: BTreeMap<String, Json>,
    /// The Monte Carlo draws of this run, by path.
    pub draws: BTreeMap<String, f64>,
    /// Monte Carlo replicate index, if the batch has Monte Carlo draws.
    pub replicate: Option<usize>,
    /// The run's scenario, or why it is invalid ([`Job::check`]; `uavtraj batch` then refuses
    /// the whole batch before any run starts).
    pub scenario: Result<Scenario, String>,
}

impl Job {
    /// The run's scenario, checked before any run of the batch starts (swept and drawn values
    /// included).
    ///
    /// # Errors
    /// [`BatchError::InvalidRun`] if it is invalid, naming the run's index, its parameters and
    /// the scenario error (which names the field).
    pub fn check(&self) -> Result<&Scenario, BatchError> {
        self.scenario.as_ref().map_err(|reason| {
            let mut params: Vec<String> = Vec::new();
            if !self.sweep.is_empty() {
                params.push(self.group.clone());
            }
            params.extend(self.draws.iter().map(|(p, x)| format!("{p}={x}")));
            BatchError::InvalidRun {
                index: self.index,
                params: params.join(", "),
                reason: reason.clone(),
            }
        })
    }
}

/// A deterministic slice of a batch: runs with `index % count == index_1based - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number I.
    pub index: usize,
    /// Number of shards N.
    pub count: usize,
}

impl Shard {
    /// The whole batch (1/1).
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `I/N` with `1 ≤ I ≤ N`.
    ///
    /// # Errors
    /// [`BatchError::Shard`] otherwise.
    pub fn parse(s: &str) -> Result<Shard, BatchError> {
        let bad = || BatchError::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether run `index` belongs to this shard.
    pub fn contains(&self, index: usize) -> bool {
        index % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What `batch.json` holds: enough to resume, merge and summarize a results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchMeta {
    /// Batch name.
    pub name: String,
    /// Run kind.
    pub kind: RunKind,
    /// Hash of the expanded SPEC; files with different fingerprints do not mix.
    pub fingerprint: String,
    /// Runs of the whole batch.
    pub total_runs: usize,
    /// Swept paths, in grid order.
    pub sweep_paths: Vec<String>,
    /// Their values (as JSON).
    pub sweep_values: Vec<Vec<Json>>,
    /// Monte Carlo replicates per grid point (1 without Monte Carlo).
    pub replicates: usize,
    /// The random-number generator of the Monte Carlo draws and the position noise
    /// ([`sim::world::GENERATOR`]); `None` in a folder written before it was recorded (by
    /// the generator before ChaCha12). Results of different generators do not mix. Not part of
    /// the fingerprint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    /// Where the runs of the invocation that last wrote the folder executed (`None`: not
    /// recorded — the SPEC alone, a folder written before executors existed, or a merge of
    /// shards that used different executors). Not part of the fingerprint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub executor: Option<super::Executor>,
}

// ---- the file format ----------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    name: Option<String>,
    run: Option<RunKind>,
    base: Option<toml::Value>,
    overrides: Option<toml::Table>,
    #[serde(default)]
    sweep: Vec<SweepFile>,
    monte_carlo: Option<MonteCarloFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    path: String,
    values: Option<Vec<toml::Value>>,
    range: Option<RangeFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeFile {
    start: toml::Value,
    stop: toml::Value,
    count: i64,
    endpoint: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MonteCarloFile {
    count: i64,
    seed: Option<i64>,
    #[serde(default)]
    param: Vec<ParamFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamFile {
    path: String,
    dist: String,
    low: Option<f64>,
    high: Option<f64>,
    mean: Option<f64>,
    std: Option<f64>,
    #[serde(default)]
    when_present: bool,
}

fn number(v: &toml::Value, field: &str) -> Result<f64, BatchError> {
    match v {
        toml::Value::Integer(i) => Ok(*i as f64),
        toml::Value::Float(f) if f.is_finite() => Ok(*f),
        other => Err(BatchError::spec(
            field,
            format!("expected a finite number, got {other}"),
        )),
    }
}

fn range_values(r: &RangeFile, field: &str) -> Result<Vec<toml::Value>, BatchError> {
    let start = number(&r.start, &format!("{field}.start"))?;
    let stop = number(&r.stop, &format!("{field}.stop"))?;
    if r.count < 1 {
        return Err(BatchError::spec(
            format!("{field}.count"),
            format!("the range is empty: count must be ≥ 1, got {}", r.count),
        ));
    }
    if r.count as u64 > MAX_SWEEP_VALUES as u64 {
        return Err(BatchError::spec(
            format!("{field}.count"),
            format!(
                "at most {MAX_SWEEP_VALUES} values per sweep, got {}",
                r.count
            ),
        ));
    }
    let count = r.count as usize;
    let endpoint = r.endpoint.unwrap_or(true);
    if count > 1 && endpoint && start == stop {
        return Err(BatchError::spec(
            field,
            format!("start = stop = {start} with count {count} repeats one value"),
        ));
    }
    let step = match (count, endpoint) {
        (1, true) => 0.0,
        (_, true) => (stop - start) / (count - 1) as f64,
        (_, false) => (stop - start) / count as f64,
    };
    if !step.is_finite() {
        return Err(BatchError::spec(
            format!("{field}.stop"),
            format!(
                "the values from {start:e} to {stop:e} are not finite numbers (stop − start \
                 overflows)"
            ),
        ));
    }
    // Integer ranges stay integers when every value is one (e.g. `transcription.nodes`),
    // computed exactly: in f64, integers above 2^53 (seeds) would be rounded.
    if let (toml::Value::Integer(a), toml::Value::Integer(b)) = (&r.start, &r.stop) {
        let (a, b) = (i128::from(*a), i128::from(*b));
        let div = match (count, endpoint) {
            (1, true) => 1,
            (_, true) => count as i128 - 1,
            (_, false) => count as i128,
        };
        if (b - a) % div == 0 {
            let step = (b - a) / div;
            // Each value lies between `a` and `b`, so it is an i64.
            return Ok((0..count)
                .map(|k| toml::Value::Integer((a + step * k as i128) as i64))
                .collect());
        }
    }
    Ok((0..count)
        .map(|k| {
            let v = if endpoint && k + 1 == count && count > 1 {
                stop
            } else {
                start + step * k as f64
            };
            toml::Value::Float(v)
        })
        .collect())
}

fn param(p: &ParamFile, field: &str) -> Result<Distribution, BatchError> {
    let need = |v: Option<f64>, key: &str| -> Result<f64, BatchError> {
        match v {
            Some(x) if x.is_finite() => Ok(x),
            Some(x) => Err(BatchError::spec(
                format!("{field}.{key}"),
                format!("must be finite, got {x}"),
            )),
            None => Err(BatchError::spec(
                format!("{field}.{key}"),
                format!("missing (required by dist = \"{}\")", p.dist),
            )),
        }
    };
    let forbid = |v: Option<f64>, key: &str| -> Result<(), BatchError> {
        match v {
            Some(_) => Err(BatchError::spec(
                format!("{field}.{key}"),
                format!("not a parameter of dist = \"{}\"", p.dist),
            )),
            None => Ok(()),
        }
    };
    match p.dist.as_str() {
        "uniform" => {
            forbid(p.mean, "mean")?;
            forbid(p.std, "std")?;
            let (low, high) = (need(p.low, "low")?, need(p.high, "high")?);
            if high < low {
                return Err(BatchError::spec(
                    format!("{field}.high"),
                    format!("high = {high} is below low = {low}"),
                ));
            }
            if !(high - low).is_finite() {
                return Err(BatchError::spec(
                    format!("{field}.high"),
                    format!(
                        "draws from [{low:e}, {high:e}] are not finite numbers (high − low \
                         overflows)"
                    ),
                ));
            }
            Ok(Distribution::Uniform { low, high })
        }
        "normal" => {
            forbid(p.low, "low")?;
            forbid(p.high, "high")?;
            let (mean, std) = (need(p.mean, "mean")?, need(p.std, "std")?);
            if std < 0.0 {
                return Err(BatchError::spec(
                    format!("{field}.std"),
                    format!("must be ≥ 0, got {std}"),
                ));
            }
            // The largest |z| of the ziggurat draw is in its tail, R + (53 ln 2)/R with
            // R = 3.6541528853610088 and the smallest open-interval uniform 2⁻⁵³: 13.71 < 14.
            if !(mean.abs() + 14.0 * std).is_finite() {
                return Err(BatchError::spec(
                    format!("{field}.std"),
                    format!(
                        "draws of mean {mean:e} ± 14 × std {std:e} are not finite numbers \
                         (they overflow)"
                    ),
                ));
            }
            Ok(Distribution::Normal { mean, std })
        }
        other => Err(BatchError::spec(
            format!("{field}.dist"),
            format!("unknown distribution `{other}` (uniform, normal)"),
        )),
    }
}

/// Flattens an overrides table: nested tables (from dotted keys) become `a.b` paths; quoted keys
/// such as `"obstacles[0].phase"` are paths already.
fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flatten(&path, inner, out),
            other => out.push((path, other.clone())),
        }
    }
}

fn check_path(doc: &toml::Value, path: &str, field: &str) -> Result<(), BatchError> {
    let mut probe = doc.clone();
    set_path(&mut probe, path, toml::Value::Float(0.0))
        .map_err(|e| BatchError::spec(field, format!("`{path}`: {e}")))
}

fn to_json(v: &toml::Value) -> Json {
    serde_json::to_value(v).unwrap_or(Json::Null)
}

/// Compact text of a parameter value for group keys (`0.5`, `"turn-rate"`, `[1,2]`).
fn compact(v: &Json) -> String {
    v.to_string()
}

// ---- deterministic draws ------------------------------------------------------------------

/// The 8-byte domain of the keys of Monte Carlo draws: the draw of parameter `k` for run `i` is
/// drawn from the start of the stream [`Rng::keyed`]`(seed, i, k, DRAW_DOMAIN)`.
pub const DRAW_DOMAIN: [u8; 8] = *b"mc-draws";

/// The draw of parameter `k` for run `index`, from the start of the ChaCha12 stream keyed by
/// `(seed, index, k, "mc-draws")` ([`sim::world::Rng::keyed`]), so it depends on these alone —
/// not on the other parameters, the number of workers, the executor or the shard.
fn draw(seed: u64, index: usize, k: usize, dist: Distribution) -> f64 {
    let mut rng = Rng::keyed(seed, index as u64, k as u64, DRAW_DOMAIN);
    match dist {
        Distribution::Uniform { low, high } => rng.uniform(low, high),
        Distribution::Normal { mean, std } => rng.normal(mean, std),
    }
}

/// The number of runs of a batch, the product of the sweep lengths and the Monte Carlo count,
/// computed exactly (u128, checked) and at most [`MAX_RUNS`]. The error names the factor that
/// takes the product past the limit: `sweep[k]`, or `monte_carlo.count` when the grid alone fits.
fn run_count(sweeps: &[Sweep], mc: Option<&MonteCarlo>) -> Result<usize, BatchError> {
    let factors: Vec<(String, u128)> = sweeps
        .iter()
        .enumerate()
        .map(|(k, s)| (format!("sweep[{k}]"), s.values.len() as u128))
        .chain(mc.map(|m| ("monte_carlo.count".to_string(), m.count as u128)))
        .collect();
    let lengths = || {
        factors
            .iter()
            .map(|(f, n)| format!("{f}: {n}"))
            .collect::<Vec<_>>()
            .join(" × ")
    };
    let mut product: u128 = 1;
    for (k, (field, n)) in factors.iter().enumerate() {
        let Some(p) = product.checked_mul(*n) else {
            return Err(BatchError::spec(
                field,
                format!(
                    "the batch has more than 2^128 runs ({}), more than the limit of \
                     {MAX_RUNS} (2^53)",
                    lengths()
                ),
            ));
        };
        product = p;
        if product > u128::from(MAX_RUNS) {
            // The whole product, if it can be written, for the message.
            let total = factors[k + 1..]
                .iter()
                .try_fold(product, |p, (_, n)| p.checked_mul(*n));
            return Err(BatchError::spec(
                field,
                format!(
                    "the batch has {} runs ({}), more than the limit of {MAX_RUNS} (2^53)",
                    total.map_or_else(|| "more than 2^128".to_string(), |t| t.to_string()),
                    lengths()
                ),
            ));
        }
    }
    if product == 0 {
        return Err(BatchError::spec("sweep", "the batch has no runs"));
    }
    usize::try_from(product).map_err(|_| {
        BatchError::spec(
            "sweep",
            format!("the batch has {product} runs, more than this platform can index"),
        )
    })
}

impl BatchSpec {
    /// Reads and checks a SPEC file; a relative `base` path is taken relative to it.
    ///
    /// # Errors
    /// [`BatchError::Io`], [`BatchError::Parse`], or as [`BatchSpec::from_toml_str`].
    pub fn from_file(path: &Path) -> Result<BatchSpec, BatchError> {
        let text = std::fs::read_to_string(path).map_err(|e| BatchError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let default_name = path
            .file_name()
            .map(|n| {
                n.to_string_lossy()
                    .trim_end_matches(".toml")
                    .trim_end_matches(".batch")
                    .to_string()
            })
            .unwrap_or_else(|| "batch".into());
        Self::parse(&text, dir, &default_name, &path.display().to_string())
    }

    /// Parses and checks SPEC text; a relative `base` path is taken relative to `dir`.
    ///
    /// Every check of the SPEC itself happens here, before any run: the base scenario must be
    /// valid, every path (overrides, sweeps, Monte Carlo) must name a scenario field, ranges and
    /// value lists must not be empty and hold at most [`MAX_SWEEP_VALUES`] values, counts must be
    /// ≥ 1, the batch at most [`MAX_RUNS`] runs (counted exactly, without overflow), and
    /// distributions well-formed with finite draws. Each run's scenario (the swept and drawn
    /// values in it) is checked by [`Job::check`], which `uavtraj batch` calls for every run
    /// before the first one starts.
    ///
    /// # Errors
    /// [`BatchError::Parse`] for TOML/schema errors (unknown keys included), [`BatchError::Spec`]
    /// naming the field otherwise, [`BatchError::Base`] for an invalid base scenario.
    pub fn from_toml_str(text: &str, dir: &Path) -> Result<BatchSpec, BatchError> {
        Self::parse(text, dir, "batch", "<spec>")
    }

    fn parse(
        text: &str,
        dir: &Path,
        default_name: &str,
        source: &str,
    ) -> Result<BatchSpec, BatchError> {
        let file: SpecFile = toml::from_str(text).map_err(|e| BatchError::Parse {
            path: source.to_string(),
            source: e,
        })?;
        let base = match &file.base {
            None => Scenario::lab(),
            Some(toml::Value::String(p)) => {
                let p = PathBuf::from(p);
                let p = if p.is_absolute() { p } else { dir.join(p) };
                Scenario::from_file(&p)?
            }
            Some(t @ toml::Value::Table(_)) => Scenario::from_toml_value(t.clone())?,
            Some(other) => {
                return Err(BatchError::spec(
                    "base",
                    format!(
                        "expected a scenario file path or a [base] table, got a {}",
                        other.type_str()
                    ),
                ))
            }
        };
        let mut doc = base.to_toml_value()?;
        let mut overrides = Vec::new();
        if let Some(t) = &file.overrides {
            flatten("", t, &mut overrides);
        }
        for (path, value) in &overrides {
            set_path(&mut doc, path, value.clone())
                .map_err(|e| BatchError::spec(format!("overrides.{path}"), e.to_string()))?;
        }
        let base = Scenario::from_toml_value(doc.clone()).map_err(|e| {
            BatchError::spec("overrides", format!("the overridden base is invalid: {e}"))
        })?;

        let mut sweeps = Vec::new();
        for (i, s) in file.sweep.iter().enumerate() {
            let field = format!("sweep[{i}]");
            if s.path.is_empty() {
                return Err(BatchError::spec(format!("{field}.path"), "empty path"));
            }
            check_path(&doc, &s.path, &format!("{field}.path"))?;
            let values = match (&s.values, &s.range) {
                (Some(v), None) => {
                    if v.is_empty() {
                        return Err(BatchError::spec(
                            format!("{field}.values"),
                            "empty list of values",
                        ));
                    }
                    if v.len() > MAX_SWEEP_VALUES {
                        return Err(BatchError::spec(
                            format!("{field}.values"),
                            format!(
                                "at most {MAX_SWEEP_VALUES} values per sweep, got {}",
                                v.len()
                            ),
                        ));
                    }
                    v.clone()
                }
                (None, Some(r)) => range_values(r, &format!("{field}.range"))?,
                (Some(_), Some(_)) => {
                    return Err(BatchError::spec(
                        field,
                        "give either `values` or `range`, not both",
                    ))
                }
                (None, None) => return Err(BatchError::spec(field, "missing `values` or `range`")),
            };
            if sweeps.iter().any(|o: &Sweep| o.path == s.path) {
                return Err(BatchError::spec(
                    format!("{field}.path"),
                    format!("`{}` is swept twice", s.path),
                ));
            }
            sweeps.push(Sweep {
                path: s.path.clone(),
                values,
            });
        }

        let monte_carlo = match &file.monte_carlo {
            None => None,
            Some(mc) => {
                if mc.count < 1 {
                    return Err(BatchError::spec(
                        "monte_carlo.count",
                        format!("must be ≥ 1, got {}", mc.count),
                    ));
                }
                let seed = mc.seed.unwrap_or(0);
                if seed < 0 {
                    return Err(BatchError::spec(
                        "monte_carlo.seed",
                        format!("must be ≥ 0, got {seed}"),
                    ));
                }
                let mut params = Vec::new();
                for (k, p) in mc.param.iter().enumerate() {
                    let field = format!("monte_carlo.param[{k}]");
                    if !p.when_present {
                        check_path(&doc, &p.path, &format!("{field}.path"))?;
                    }
                    if sweeps.iter().any(|s| s.path == p.path) {
                        return Err(BatchError::spec(
                            format!("{field}.path"),
                            format!("`{}` is also swept", p.path),
                        ));
                    }
                    params.push(McParam {
                        path: p.path.clone(),
                        dist: param(p, &field)?,
                        when_present: p.when_present,
                    });
                }
                Some(MonteCarlo {
                    count: mc.count as usize,
                    seed: seed as u64,
                    params,
                })
            }
        };
        let runs = run_count(&sweeps, monte_carlo.as_ref())?;
        Ok(BatchSpec {
            name: file
                .name
                .clone()
                .unwrap_or_else(|| default_name.to_string()),
            kind: file.run.unwrap_or(RunKind::ClosedLoop),
            base,
            overrides,
            sweeps,
            monte_carlo,
            runs,
            base_doc: doc,
        })
    }

    /// Grid points (product of the sweep lengths; 1 without sweeps).
    pub fn grid_size(&self) -> usize {
        self.runs / self.replicates()
    }

    /// Monte Carlo replicates per grid point (1 without Monte Carlo).
    pub fn replicates(&self) -> usize {
        self.monte_carlo.as_ref().map_or(1, |m| m.count)
    }

    /// Runs of the whole batch (at most [`MAX_RUNS`]).
    pub fn run_count(&self) -> usize {
        self.runs
    }

    /// Hash of everything that determines the runs (kind, base after overrides, sweeps, draws).
    pub fn fingerprint(&self) -> String {
        let canon = serde_json::json!({
            "kind": self.kind,
            "base": to_json(&self.base_doc),
            "sweeps": self.sweeps,
            "monte_carlo": self.monte_carlo,
        });
        format!("{:016x}", fnv1a64(canon.to_string().as_bytes()))
    }

    /// The `batch.json` record of this SPEC.
    pub fn meta(&self) -> BatchMeta {
        BatchMeta {
            name: self.name.clone(),
            kind: self.kind,
            fingerprint: self.fingerprint(),
            total_runs: self.run_count(),
            sweep_paths: self.sweeps.iter().map(|s| s.path.clone()).collect(),
            sweep_values: self
                .sweeps
                .iter()
                .map(|s| s.values.iter().map(to_json).collect())
                .collect(),
            replicates: self.replicates(),
            generator: Some(sim::world::GENERATOR.to_string()),
            executor: None,
        }
    }

    /// Run `index` (`< run_count()`): its parameters, id, group and scenario.
    ///
    /// # Panics
    /// If `index` is out of range.
    pub fn job(&self, index: usize) -> Job {
        self.build_job(index, true)
    }

    /// The stable id of run `index` (`< run_count()`), as [`BatchSpec::job`] gives it, without
    /// building its scenario.
    ///
    /// # Panics
    /// If `index` is out of range.
    pub fn run_id(&self, index: usize) -> String {
        self.build_job(index, false).id
    }

    /// Checks that records read back from a results file (for `--resume`) belong to this batch:
    /// each index is a run of it and each id is that run's id.
    ///
    /// # Errors
    /// [`BatchError::ForeignRecord`] for the first record that does not.
    pub fn check_records<'a>(
        &self,
        records: impl IntoIterator<Item = &'a super::RunRecord>,
    ) -> Result<(), BatchError> {
        for (n, r) in records.into_iter().enumerate() {
            self.check_record(n + 1, r.index, &r.id)?;
        }
        Ok(())
    }

    /// Checks one record read back from a results file, the `record`-th (1-based): its `index`
    /// is a run of this batch and `id` is that run's id. [`BatchSpec::check_records`] one record
    /// at a time, for a file read as a stream.
    ///
    /// # Errors
    /// [`BatchError::ForeignRecord`] if it is not a run of this batch.
    pub fn check_record(&self, record: usize, index: usize, id: &str) -> Result<(), BatchError> {
        let total = self.run_count();
        let bad = |reason: String| BatchError::ForeignRecord { record, reason };
        if index >= total {
            return Err(bad(format!(
                "run index {index} is out of range: this batch has {total} runs (0..{total})"
            )));
        }
        let want = self.run_id(index);
        if id != want {
            return Err(bad(format!(
                "run {index} has id {id}, but run {index} of this SPEC has id {want} (a record of \
                 another batch, or an edited one)"
            )));
        }
        Ok(())
    }

    fn build_job(&self, index: usize, build: bool) -> Job {
        assert!(index < self.run_count(), "run index {index} out of range");
        let reps = self.replicates();
        let mut grid = index / reps;
        let mut picks = vec![0; self.sweeps.len()];
        for (i, s) in self.sweeps.iter().enumerate().rev() {
            picks[i] = grid % s.values.len();
            grid /= s.values.len();
        }
        // Whether a `when_present` draw applies depends on the run's document, so the id of such
        // a batch's runs needs the document too.
        let build_doc = build
            || self
                .monte_carlo
                .as_ref()
                .is_some_and(|m| m.params.iter().any(|p| p.when_present));
        let mut doc = if build_doc {
            self.base_doc.clone()
        } else {
            toml::Value::Table(toml::Table::new())
        };
        let mut errors = Vec::new();
        let mut sweep = BTreeMap::new();
        let mut group = Vec::new();
        for (s, &k) in self.sweeps.iter().zip(&picks) {
            let v = &s.values[k];
            let set = if build_doc {
                set_path(&mut doc, &s.path, v.clone())
            } else {
                Ok(())
            };
            if let Err(e) = set {
                errors.push(e.to_string());
            }
            let j = to_json(v);
            group.push(format!("{}={}", s.path, compact(&j)));
            sweep.insert(s.path.clone(), j);
        }
        let mut draws = BTreeMap::new();
        let replicate = self.monte_carlo.as_ref().map(|mc| {
            for (k, p) in mc.params.iter().enumerate() {
                if p.when_present && !path_exists(&doc, &p.path) {
                    continue;
                }
                let x = draw(mc.seed, index, k, p.dist);
                if !x.is_finite() {
                    errors.push(format!(
                        "monte_carlo.param[{k}] (`{}`): the draw {x} is not a finite number",
                        p.path
                    ));
                    continue;
                }
                let set = if build_doc {
                    set_path(&mut doc, &p.path, toml::Value::Float(x))
                } else {
                    Ok(())
                };
                if let Err(e) = set {
                    errors.push(e.to_string());
                }
                draws.insert(p.path.clone(), x);
            }
            index % reps
        });
        let scenario = if !build {
            Err("not built".into())
        } else if errors.is_empty() {
            Scenario::from_toml_value(doc).map_err(|e| e.to_string())
        } else {
            Err(errors.join("; "))
        };
        let material = serde_json::json!([index, sweep, draws, replicate]).to_string();
        Job {
            index,
            id: format!("{:016x}", fnv1a64(material.as_bytes())),
            group: if group.is_empty() {
                "all".into()
            } else {
                group.join(", ")
            },
            sweep,
            draws,
            replicate,
            scenario,
        }
    }

    /// The run indices of a shard, in order, generated as they are asked for (a shard of a
    /// batch of 10^12 runs costs nothing until its runs are taken).
    pub fn indices(&self, shard: Shard) -> std::iter::StepBy<std::ops::Range<usize>> {
        // `Shard::parse` gives 1 ≤ index ≤ count.
        (shard.index.saturating_sub(1).min(self.runs)..self.runs).step_by(shard.count.max(1))
    }

    /// How many runs a shard holds: ⌈(run_count − (I − 1)) / N⌉, without listing them.
    pub fn shard_len(&self, shard: Shard) -> usize {
        let first = shard.index.saturating_sub(1);
        if first >= self.runs {
            0
        } else {
            (self.runs - first - 1) / shard.count.max(1) + 1
        }
    }

    /// The record of run `index` (`< run_count()`) with `outcome`: its id, group, swept values and
    /// draws recomputed from the SPEC (its scenario is not built).
    ///
    /// # Panics
    /// If `index` is out of range.
    pub fn record(&self, index: usize, outcome: super::Outcome) -> super::RunRecord {
        super::RunRecord::new(&self.build_job(index, false), outcome)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<BatchSpec, BatchError> {
        BatchSpec::from_toml_str(text, Path::new("."))
    }

    fn field(r: Result<BatchSpec, BatchError>) -> String {
        match r {
            Err(BatchError::Spec { field, .. }) => field,
            other => panic!("expected a spec error, got {other:?}"),
        }
    }

    #[test]
    fn grid_and_monte_carlo_expand_in_order() {
        let s = spec(
            r#"
            run = "solve"
            [[sweep]]
            path = "obstacles[0].angular_speed"
            values = [0.5, 1.0]
            [[sweep]]
            path = "transcription.nodes"
            range = { start = 8, stop = 16, count = 3 }
            [monte_carlo]
            count = 2
            seed = 7
            [[monte_carlo.param]]
            path = "obstacles[0].phase"
            dist = "uniform"
            low = 0.0
            high = 1.0
            "#,
        )
        .unwrap();
        assert_eq!(s.run_count(), 12);
        assert_eq!(s.sweeps[1].values[1], toml::Value::Integer(12));
        let j = s.job(5);
        assert_eq!(j.replicate, Some(1));
        assert_eq!(
            j.group,
            "obstacles[0].angular_speed=0.5, transcription.nodes=16"
        );
        let sc = j.scenario.unwrap();
        assert_eq!(sc.transcription.nodes, 16);
        let d = j.draws["obstacles[0].phase"];
        assert!((0.0..1.0).contains(&d));
        // Draws depend on (seed, index) only.
        assert_eq!(s.job(5).draws, j.draws);
        assert_ne!(s.job(4).draws, j.draws);
        let ids: std::collections::BTreeSet<_> = (0..12).map(|i| s.job(i).id).collect();
        assert_eq!(ids.len(), 12);
    }

    #[test]
    fn bad_specs_name_the_field() {
        assert_eq!(
            field(spec(
                "[[sweep]]\npath = \"obstacles[0].angular_sped\"\nvalues = [1.0]"
            )),
            "sweep[0].path"
        );
        assert_eq!(
            field(spec("[[sweep]]\npath = \"experiment.latency_s\"\nrange = { start = 0, stop = 1, count = 0 }")),
            "sweep[0].range.count"
        );
        assert_eq!(
            field(spec("[monte_carlo]\ncount = -3")),
            "monte_carlo.count"
        );
        assert_eq!(
            field(spec(
                "[[sweep]]\npath = \"experiment.latency_s\"\nvalues = []"
            )),
            "sweep[0].values"
        );
        assert_eq!(
            field(spec("[monte_carlo]\ncount = 2\n[[monte_carlo.param]]\npath = \"experiment.latency_s\"\ndist = \"normal\"\nmean = 0.1\nstd = -1")),
            "monte_carlo.param[0].std"
        );
        assert!(matches!(
            spec("runs = \"solve\""),
            Err(BatchError::Parse { .. })
        ));
    }

    #[test]
    fn invalid_values_are_found_per_run() {
        let s = spec("[[sweep]]\npath = \"obstacles[0].radius\"\nvalues = [0.5, -1.0]").unwrap();
        assert!(s.job(0).scenario.is_ok() && s.job(0).check().is_ok());
        let e = s.job(1).scenario.unwrap_err();
        assert!(e.contains("obstacles[0].radius"), "{e}");
        match s.job(1).check() {
            Err(e @ BatchError::InvalidRun { index: 1, .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains("obstacles[0].radius=-1.0") && msg.contains("must be > 0"),
                    "{msg}"
                );
            }
            other => panic!("expected InvalidRun for run 1, got {other:?}"),
        }
    }

    #[test]
    fn shards_partition() {
        let sh = Shard::parse("2/3").unwrap();
        assert!(sh.contains(1) && sh.contains(4) && !sh.contains(0));
        assert!(
            Shard::parse("0/3").is_err()
                && Shard::parse("4/3").is_err()
                && Shard::parse("x").is_err()
        );
    }

    #[test]
    fn ranges_without_endpoint() {
        let s = spec("[[sweep]]\npath = \"obstacles[0].phase\"\nrange = { start = 0.0, stop = 4.0, count = 4, endpoint = false }").unwrap();
        let v: Vec<f64> = s.sweeps[0]
            .values
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        assert_eq!(v, vec![0.0, 1.0, 2.0, 3.0]);
    }
}
