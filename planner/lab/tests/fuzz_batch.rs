//! Property tests of the batch SPEC parser (issue 15): sweeps, ranges, Monte Carlo parameters and
//! overrides, hostile in numbers, counts, types and paths, must never panic; a SPEC either loads,
//! and then expands to exactly the product of its sweep lengths and the Monte Carlo count, with
//! every run's scenario either valid (the independent invariants hold) or refused by name, or it
//! is refused with an error naming the SPEC field. No run is executed.
//!
//! The short run is part of `cargo test`; `scripts/fuzz` runs many more cases
//! (`UAVTRAJ_FUZZ_CASES`, see docs/fuzzing.md).

#[path = "../../../tests/support/fuzz.rs"]
mod fuzz;

use fuzz::{any_value, config, hostile_f64, hostile_string, invariants, known_field, number};
use lab::batch::{BatchError, BatchSpec, MAX_RUNS, MAX_SWEEP_VALUES};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use sim::scenario::Scenario;
use std::path::Path;

/// Cases per property in the short run (`scripts/test`).
const SHORT_RUN_CASES: u32 = 150;

fn scenarios_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

// ---- SPEC generation ------------------------------------------------------------------------

/// Field paths for sweeps, draws and overrides: fields of the lab scenario, and paths that do
/// not exist or are malformed.
fn field_path() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(vec![
            "experiment.latency_s",
            "experiment.position_noise_m",
            "experiment.duration_s",
            "experiment.seed",
            "experiment.predictor",
            "obstacles[0].phase",
            "obstacles[0].radius",
            "obstacles[0].angular_speed",
            "uav.start[2]",
            "uav.goal",
            "bounds.velocity_upper[0]",
            "transcription.nodes",
            "transcription.constraint",
            "solver.max_time_s",
        ])
        .prop_map(String::from),
        1 => prop::sample::select(vec![
            "experiment.nope",
            "obstacles[1].radius",
            "obstacles[0].radius[0]",
            "uav.start[7]",
            "uav.start.x",
            "",
            "a..b",
            "solvr.tolerance",
            "name[0]",
            "uav.start[",
            "uav.start[-1]",
            "uav.start[99999999999999999999]",
        ])
        .prop_map(String::from),
        1 => ".{0,16}",
    ]
}

/// A count as the SPEC writes it (`range.count`, `monte_carlo.count`): small, zero, negative,
/// at and past the limits of a sweep and of a batch, near the integer limits.
fn count() -> impl Strategy<Value = i64> {
    prop_oneof![
        6 => 1i64..5,
        1 => prop::sample::select(vec![
            0,
            -1,
            -3,
            i64::MIN,
            i64::MAX,
            (1i64 << 62) + 1,
            1 << 32,
            MAX_SWEEP_VALUES as i64 + 1,
            MAX_RUNS as i64 + 1,
            1001,
        ]),
    ]
}

/// A range bound: plausible numbers, integers, hostile numbers, wrong types.
fn bound() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        4 => (0.0..2.0f64).prop_map(toml::Value::Float),
        2 => (0i64..40).prop_map(toml::Value::Integer),
        2 => hostile_f64().prop_map(toml::Value::Float),
        1 => prop::sample::select(vec![i64::MAX, i64::MIN, (1 << 53) + 1, (1 << 62) + 1])
            .prop_map(toml::Value::Integer),
        1 => any_value(),
    ]
}

#[derive(Debug, Clone)]
enum SweepGen {
    Values(String, Vec<toml::Value>),
    Range(String, toml::Value, toml::Value, i64, Option<bool>),
    Both(String),
    Neither(String),
}

fn sweep() -> impl Strategy<Value = SweepGen> {
    prop_oneof![
        4 => (field_path(), prop::collection::vec(
            prop_oneof![3 => number().prop_map(toml::Value::Float), 1 => any_value()], 0..5))
            .prop_map(|(p, v)| SweepGen::Values(p, v)),
        4 => (field_path(), bound(), bound(), count(), prop::option::of(any::<bool>()))
            .prop_map(|(p, a, b, c, e)| SweepGen::Range(p, a, b, c, e)),
        1 => field_path().prop_map(SweepGen::Both),
        1 => field_path().prop_map(SweepGen::Neither),
    ]
}

#[derive(Debug, Clone)]
struct ParamGen {
    path: String,
    dist: String,
    keys: Vec<(&'static str, f64)>,
}

fn param() -> impl Strategy<Value = ParamGen> {
    let key = prop::sample::select(vec!["low", "high", "mean", "std"]);
    (
        field_path(),
        prop_oneof![
            4 => prop::sample::select(vec!["uniform", "normal"]).prop_map(String::from),
            1 => prop::sample::select(vec!["Uniform", "gauss", ""]).prop_map(String::from),
        ],
        prop::collection::vec((key, number()), 0..4),
    )
        .prop_map(|(path, dist, keys)| ParamGen { path, dist, keys })
}

#[derive(Debug, Clone)]
struct McGen {
    count: i64,
    seed: Option<i64>,
    params: Vec<ParamGen>,
}

#[derive(Debug, Clone)]
struct SpecGen {
    name: Option<String>,
    run: Option<String>,
    base: Option<toml::Value>,
    overrides: Vec<(String, toml::Value)>,
    sweeps: Vec<SweepGen>,
    monte_carlo: Option<McGen>,
}

fn spec() -> impl Strategy<Value = SpecGen> {
    let mc = (
        count(),
        prop::option::of(prop_oneof![Just(-1i64), 0i64..100, Just(i64::MAX)]),
        prop::collection::vec(param(), 0..3),
    )
        .prop_map(|(count, seed, params)| McGen {
            count,
            seed,
            params,
        });
    (
        prop::option::of(hostile_string()),
        prop::option::of(
            prop::sample::select(vec!["closed-loop", "solve", "simulate"]).prop_map(String::from),
        ),
        prop::option::of(prop_oneof![
            prop::sample::select(vec![
                "lab.toml",
                "static.toml",
                "waypoints.toml",
                "nonexistent.toml",
                "../README.md",
                "/dev/null",
            ])
            .prop_map(|s| toml::Value::String(s.into())),
            Just(
                Scenario::lab()
                    .to_toml_value()
                    .unwrap_or(toml::Value::Boolean(false))
            ),
            any_value(),
        ]),
        prop::collection::vec(
            (
                field_path(),
                prop_oneof![number().prop_map(toml::Value::Float), any_value()],
            ),
            0..3,
        ),
        prop::collection::vec(sweep(), 0..3),
        prop::option::of(mc),
    )
        .prop_map(
            |(name, run, base, overrides, sweeps, monte_carlo)| SpecGen {
                name,
                run,
                base,
                overrides,
                sweeps,
                monte_carlo,
            },
        )
}

/// The SPEC as TOML text.
fn spec_text(g: &SpecGen) -> Option<String> {
    let mut t = toml::Table::new();
    if let Some(n) = &g.name {
        t.insert("name".into(), toml::Value::String(n.clone()));
    }
    if let Some(r) = &g.run {
        t.insert("run".into(), toml::Value::String(r.clone()));
    }
    if let Some(b) = &g.base {
        t.insert("base".into(), b.clone());
    }
    if !g.overrides.is_empty() {
        // Quoted keys: each is one path (the flattening of dotted keys is the parser's job).
        let o: toml::Table = g.overrides.iter().cloned().collect();
        t.insert("overrides".into(), toml::Value::Table(o));
    }
    let sweeps: Vec<toml::Value> = g
        .sweeps
        .iter()
        .map(|s| {
            let mut st = toml::Table::new();
            let range = |a: &toml::Value, b: &toml::Value, c: i64, e: Option<bool>| {
                let mut r = toml::Table::new();
                r.insert("start".into(), a.clone());
                r.insert("stop".into(), b.clone());
                r.insert("count".into(), toml::Value::Integer(c));
                if let Some(e) = e {
                    r.insert("endpoint".into(), toml::Value::Boolean(e));
                }
                toml::Value::Table(r)
            };
            match s {
                SweepGen::Values(p, v) => {
                    st.insert("path".into(), toml::Value::String(p.clone()));
                    st.insert("values".into(), toml::Value::Array(v.clone()));
                }
                SweepGen::Range(p, a, b, c, e) => {
                    st.insert("path".into(), toml::Value::String(p.clone()));
                    st.insert("range".into(), range(a, b, *c, *e));
                }
                SweepGen::Both(p) => {
                    st.insert("path".into(), toml::Value::String(p.clone()));
                    st.insert(
                        "values".into(),
                        toml::Value::Array(vec![toml::Value::Float(0.1)]),
                    );
                    let r = range(&toml::Value::Float(0.0), &toml::Value::Float(1.0), 2, None);
                    st.insert("range".into(), r);
                }
                SweepGen::Neither(p) => {
                    st.insert("path".into(), toml::Value::String(p.clone()));
                }
            }
            toml::Value::Table(st)
        })
        .collect();
    if !sweeps.is_empty() {
        t.insert("sweep".into(), toml::Value::Array(sweeps));
    }
    if let Some(mc) = &g.monte_carlo {
        let mut m = toml::Table::new();
        m.insert("count".into(), toml::Value::Integer(mc.count));
        if let Some(s) = mc.seed {
            m.insert("seed".into(), toml::Value::Integer(s));
        }
        let params: Vec<toml::Value> = mc
            .params
            .iter()
            .map(|p| {
                let mut pt = toml::Table::new();
                pt.insert("path".into(), toml::Value::String(p.path.clone()));
                pt.insert("dist".into(), toml::Value::String(p.dist.clone()));
                for (k, v) in &p.keys {
                    pt.insert((*k).into(), toml::Value::Float(*v));
                }
                toml::Value::Table(pt)
            })
            .collect();
        if !params.is_empty() {
            m.insert("param".into(), toml::Value::Array(params));
        }
        t.insert("monte_carlo".into(), toml::Value::Table(m));
    }
    toml::to_string(&t).ok()
}

// ---- checks ---------------------------------------------------------------------------------

/// Whether `field` is a field path of the SPEC format (scenarios/smoke.batch.toml).
fn spec_field(field: &str) -> bool {
    let idx = |s: &str, prefix: &str| -> Option<String> {
        let rest = s.strip_prefix(prefix)?.strip_prefix('[')?;
        let close = rest.find(']')?;
        rest[..close]
            .chars()
            .all(|c| c.is_ascii_digit())
            .then(|| rest[close + 1..].to_string())
    };
    if [
        "name",
        "run",
        "base",
        "overrides",
        "sweep",
        "monte_carlo.count",
        "monte_carlo.seed",
    ]
    .contains(&field)
    {
        return true;
    }
    if field.starts_with("overrides.") {
        // `overrides.<the path as written>`, even an empty or malformed one
        return true;
    }
    if let Some(rest) = idx(field, "sweep") {
        return [
            "",
            ".path",
            ".values",
            ".range",
            ".range.start",
            ".range.stop",
            ".range.count",
        ]
        .contains(&rest.as_str());
    }
    if let Some(rest) = idx(field, "monte_carlo.param") {
        return [".path", ".dist", ".low", ".high", ".mean", ".std"].contains(&rest.as_str());
    }
    false
}

/// Whether a scenario error message names a field (between backticks) of the scenario schema.
fn names_scenario_field(msg: &str) -> bool {
    let ticks: Vec<usize> = msg.match_indices('`').map(|(i, _)| i).collect();
    ticks.iter().enumerate().any(|(n, &i)| {
        ticks[n + 1..].iter().any(|&j| {
            let s = &msg[i + 1..j];
            known_field(s) || fuzz::schema_key(s)
        })
    })
}

/// The runs a SPEC must expand to, counted from what was generated: the product of the sweep
/// lengths (a list's length, a range's count) and the Monte Carlo count.
fn expected_runs(g: &SpecGen) -> Option<u128> {
    let mut n: u128 = 1;
    for s in &g.sweeps {
        let len = match s {
            SweepGen::Values(_, v) => v.len() as u128,
            SweepGen::Range(_, _, _, c, _) => u128::try_from(*c).ok()?,
            _ => return None,
        };
        n = n.checked_mul(len)?;
    }
    if let Some(mc) = &g.monte_carlo {
        n = n.checked_mul(u128::try_from(mc.count).ok()?)?;
    }
    Some(n)
}

/// The number at `path` (`a.b[2]`) of a scenario document.
fn number_at(doc: &toml::Value, path: &str) -> Option<f64> {
    let mut cur = doc;
    for part in path.split('.') {
        let (key, idx) = match part.find('[') {
            Some(i) => (&part[..i], Some(&part[i..])),
            None => (part, None),
        };
        cur = cur.get(key)?;
        if let Some(idx) = idx {
            for i in idx.split(']').filter(|s| !s.is_empty()) {
                cur = cur.get(i.strip_prefix('[')?.parse::<usize>().ok()?)?;
            }
        }
    }
    match cur {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn as_f64(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Checks a parse outcome against the generated SPEC.
fn check_spec(g: &SpecGen, text: &str) -> Result<(), TestCaseError> {
    let r = BatchSpec::from_toml_str(text, &scenarios_dir());
    let spec = match r {
        Err(BatchError::Spec { field, reason }) => {
            prop_assert!(
                spec_field(&field),
                "the error names `{field}`, not a SPEC field: {reason}\n{text}"
            );
            prop_assert!(!reason.is_empty());
            return Ok(());
        }
        Err(e @ BatchError::Parse { .. }) => {
            let msg = e.to_string();
            prop_assert!(msg.contains("line"), "a parse error without a place: {msg}");
            return Ok(());
        }
        Err(e @ BatchError::Base(_)) => {
            let msg = e.to_string();
            prop_assert!(
                names_scenario_field(&msg) || msg.contains("line") || msg.contains("cannot read"),
                "a base error that names no field: {msg}\n{text}"
            );
            return Ok(());
        }
        Err(e) => {
            return Err(TestCaseError::fail(format!(
                "unexpected error: {e}\n{text}"
            )))
        }
        Ok(s) => s,
    };
    // The count, independently.
    let want = expected_runs(g);
    prop_assert_eq!(want, Some(spec.run_count() as u128), "run count\n{}", text);
    prop_assert!(spec.run_count() >= 1 && spec.run_count() as u64 <= MAX_RUNS);
    for (s, gs) in spec.sweeps.iter().zip(&g.sweeps) {
        if let SweepGen::Range(_, a, b, c, e) = gs {
            prop_assert_eq!(s.values.len() as i64, *c);
            let (ga, gb) = (a, b);
            let (a, b) = (as_f64(a), as_f64(b));
            let (Some(a), Some(b)) = (a, b) else {
                return Err(TestCaseError::fail(format!(
                    "a range of non-numbers loaded\n{text}"
                )));
            };
            let (lo, hi) = (a.min(b), a.max(b));
            for v in &s.values {
                let x = as_f64(v).unwrap_or(f64::NAN);
                prop_assert!(
                    x.is_finite() && x >= lo && x <= hi,
                    "range value {v} outside [{lo}, {hi}] (or not finite)\n{text}"
                );
            }
            prop_assert_eq!(as_f64(&s.values[0]), Some(a), "the range starts at start");
            // Integer values are the integers written, exactly (seeds, node counts).
            if let (toml::Value::Integer(i), toml::Value::Integer(j)) = (&ga, &gb) {
                if let Some(v) = s.values[0].as_integer() {
                    prop_assert_eq!(v, *i, "an integer range starts at start exactly\n{}", text);
                }
                if e.unwrap_or(true) && *c > 1 {
                    if let Some(v) = s.values.last().and_then(|v| v.as_integer()) {
                        prop_assert_eq!(v, *j, "an integer range ends at stop exactly\n{}", text);
                    }
                }
            }
            if e.unwrap_or(true) && *c > 1 {
                prop_assert_eq!(s.values.last().and_then(as_f64), Some(b), "ends at stop");
            }
        }
    }
    // Some runs: first, last, and a few between.
    let n = spec.run_count();
    let mut picks = vec![0, n - 1, n / 2, n / 3, (n * 2) / 3];
    picks.dedup();
    for i in picks {
        let job = spec.job(i);
        prop_assert_eq!(job.index, i);
        match (&job.scenario, job.check()) {
            (Ok(sc), Ok(_)) => {
                if let Err(why) = invariants(sc) {
                    return Err(TestCaseError::fail(format!(
                        "run {i} has a scenario that breaks an invariant: {why}\n{text}"
                    )));
                }
                // The swept numbers are in the run's scenario.
                let doc = sc
                    .to_toml_value()
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                for (path, v) in &job.sweep {
                    if let (Some(want), Some(got)) = (v.as_f64(), number_at(&doc, path)) {
                        prop_assert_eq!(got, want, "run {} at {}", i, path);
                    }
                }
                for (path, x) in &job.draws {
                    prop_assert!(x.is_finite());
                    if let Some(got) = number_at(&doc, path) {
                        prop_assert_eq!(got, *x, "run {} draw at {}", i, path);
                    }
                }
            }
            (Err(msg), Err(e)) => {
                prop_assert!(
                    names_scenario_field(msg) || msg.contains("monte_carlo.param"),
                    "run {i} is refused without a field: {msg}"
                );
                prop_assert!(e.to_string().contains(msg.as_str()));
            }
            (a, b) => {
                return Err(TestCaseError::fail(format!(
                    "the job's scenario and its check disagree: {a:?} / {b:?}"
                )))
            }
        }
        for (k, p) in spec
            .monte_carlo
            .iter()
            .flat_map(|m| m.params.iter().enumerate())
        {
            if let (lab::batch::Distribution::Uniform { low, high }, Some(x)) =
                (p.dist, job.draws.get(&p.path))
            {
                prop_assert!(
                    *x >= low && *x <= high,
                    "param {k}: draw {x} outside [{low}, {high}]"
                );
            }
        }
    }
    Ok(())
}

// ---- one defect in a valid SPEC -------------------------------------------------------------

/// One thing wrong in an otherwise valid SPEC, and the field its error must name.
#[derive(Debug, Clone)]
enum Defect {
    RangeCount(i64),
    RangeBound(bool, f64),
    RangeOverflow(f64),
    EmptyValues,
    SweepPath(String),
    SweptTwice,
    OverridePath(String),
    McCount(i64),
    McSeed(i64),
    Inverted(f64, f64),
    NonFinite(&'static str, f64),
    NegativeStd(f64),
    UniformOverflow,
    UnknownDist(String),
    AlsoSwept,
    TooManyRuns,
}

fn defect() -> impl Strategy<Value = Defect> {
    let bad_path = prop::sample::select(vec![
        "experiment.latencys",
        "experiment.latncy_s",
        "obstacles[3].radius",
        "uav.start[4]",
        "uav.start.x",
        "a..b",
        "solvr.tolerance",
    ])
    .prop_map(String::from);
    let non_finite = prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
    prop_oneof![
        prop_oneof![
            Just(0i64),
            Just(-1),
            Just(i64::MIN),
            Just(MAX_SWEEP_VALUES as i64 + 1),
            Just(i64::MAX)
        ]
        .prop_map(Defect::RangeCount),
        (any::<bool>(), non_finite.clone()).prop_map(|(s, x)| Defect::RangeBound(s, x)),
        prop::sample::select(vec![1e308, f64::MAX, 9e307]).prop_map(Defect::RangeOverflow),
        Just(Defect::EmptyValues),
        bad_path.clone().prop_map(Defect::SweepPath),
        Just(Defect::SweptTwice),
        bad_path.prop_map(Defect::OverridePath),
        prop_oneof![
            Just(0i64),
            Just(-5),
            Just(MAX_RUNS as i64 + 1),
            Just(i64::MAX)
        ]
        .prop_map(Defect::McCount),
        prop_oneof![Just(-1i64), Just(i64::MIN)].prop_map(Defect::McSeed),
        (0.0..10.0f64, 1e-9..10.0f64).prop_map(|(h, d)| Defect::Inverted(h + d, h)),
        (
            prop::sample::select(vec!["low", "high", "mean", "std"]),
            non_finite
        )
            .prop_map(|(k, x)| Defect::NonFinite(k, x)),
        prop_oneof![Just(-1e-300), Just(-1.0), Just(f64::MIN)].prop_map(Defect::NegativeStd),
        Just(Defect::UniformOverflow),
        prop::sample::select(vec!["Uniform", "gaussian", "", "lognormal"])
            .prop_map(|s| Defect::UnknownDist(s.into())),
        Just(Defect::AlsoSwept),
        Just(Defect::TooManyRuns),
    ]
}

/// A valid SPEC (a sweep over the phase, Monte Carlo over the latency) with `d` in it; the
/// field its error must name.
fn defective(d: &Defect) -> (SpecGen, &'static str) {
    let mut g = SpecGen {
        name: Some("fuzz".into()),
        run: Some("solve".into()),
        base: None,
        overrides: vec![("experiment.duration_s".into(), toml::Value::Float(5.0))],
        sweeps: vec![SweepGen::Range(
            "obstacles[0].phase".into(),
            toml::Value::Float(0.0),
            toml::Value::Float(3.0),
            3,
            None,
        )],
        monte_carlo: Some(McGen {
            count: 2,
            seed: Some(1),
            params: vec![ParamGen {
                path: "experiment.latency_s".into(),
                dist: "uniform".into(),
                keys: vec![("low", 0.0), ("high", 0.2)],
            }],
        }),
    };
    let f = |x: f64| toml::Value::Float(x);
    let field = match d {
        Defect::RangeCount(c) => {
            g.sweeps[0] = SweepGen::Range("obstacles[0].phase".into(), f(0.0), f(1.0), *c, None);
            "sweep[0].range.count"
        }
        Defect::RangeBound(start, x) => {
            let (a, b) = if *start {
                (f(*x), f(1.0))
            } else {
                (f(0.0), f(*x))
            };
            g.sweeps[0] = SweepGen::Range("obstacles[0].phase".into(), a, b, 3, None);
            if *start {
                "sweep[0].range.start"
            } else {
                "sweep[0].range.stop"
            }
        }
        Defect::RangeOverflow(x) => {
            g.sweeps[0] = SweepGen::Range("obstacles[0].phase".into(), f(-x), f(*x), 3, None);
            "sweep[0].range.stop"
        }
        Defect::EmptyValues => {
            g.sweeps[0] = SweepGen::Values("obstacles[0].phase".into(), vec![]);
            "sweep[0].values"
        }
        Defect::SweepPath(p) => {
            g.sweeps[0] = SweepGen::Values(p.clone(), vec![f(0.1)]);
            "sweep[0].path"
        }
        Defect::SweptTwice => {
            g.sweeps
                .push(SweepGen::Values("obstacles[0].phase".into(), vec![f(0.1)]));
            "sweep[1].path"
        }
        Defect::OverridePath(p) => {
            g.overrides.push((p.clone(), f(1.0)));
            // the field is `overrides.<path>`: checked by prefix below
            "overrides."
        }
        Defect::McCount(c) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.count = *c;
            }
            "monte_carlo.count"
        }
        Defect::McSeed(s) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.seed = Some(*s);
            }
            "monte_carlo.seed"
        }
        Defect::Inverted(low, high) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.params[0].keys = vec![("low", *low), ("high", *high)];
            }
            "monte_carlo.param[0].high"
        }
        Defect::NonFinite(key, x) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                let p = &mut m.params[0];
                if matches!(*key, "mean" | "std") {
                    p.dist = "normal".into();
                    p.keys = vec![("mean", 0.1), ("std", 0.01)];
                }
                for kv in p.keys.iter_mut().filter(|kv| kv.0 == *key) {
                    kv.1 = *x;
                }
            }
            match *key {
                "low" => "monte_carlo.param[0].low",
                "high" => "monte_carlo.param[0].high",
                "mean" => "monte_carlo.param[0].mean",
                _ => "monte_carlo.param[0].std",
            }
        }
        Defect::NegativeStd(s) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.params[0].dist = "normal".into();
                m.params[0].keys = vec![("mean", 0.1), ("std", *s)];
            }
            "monte_carlo.param[0].std"
        }
        Defect::UniformOverflow => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.params[0].keys = vec![("low", -1e308), ("high", 1e308)];
            }
            "monte_carlo.param[0].high"
        }
        Defect::UnknownDist(d) => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.params[0].dist = d.clone();
            }
            "monte_carlo.param[0].dist"
        }
        Defect::AlsoSwept => {
            if let Some(m) = g.monte_carlo.as_mut() {
                m.params[0].path = "obstacles[0].phase".into();
            }
            "monte_carlo.param[0].path"
        }
        Defect::TooManyRuns => {
            // 10⁴ × 10⁴ × 10⁴ × 10⁴ = 10¹⁶ runs, above the limit of 2⁵³ ≈ 9.007 × 10¹⁵ at the
            // fourth sweep (10¹² fits)
            g.sweeps = [
                "obstacles[0].phase",
                "experiment.apf_eta",
                "obstacles[0].angular_speed",
                "experiment.position_noise_m",
            ]
            .iter()
            .map(|p| SweepGen::Range((*p).into(), f(0.0), f(1.0), 10_000, None))
            .collect();
            "sweep[3]"
        }
    };
    (g, field)
}

// ---- swept and drawn values are checked per run -------------------------------------------

/// A field of the lab scenario whose rule is local (no other field constrains it there), and
/// that rule, stated from the scenario documentation.
fn simple_rule(path: &str, v: &toml::Value) -> bool {
    let num = as_f64(v).filter(|x| x.is_finite());
    match path {
        "experiment.latency_s" | "experiment.apf_eta" => num.is_some_and(|x| x >= 0.0),
        // its history holds one command per control step (60 Hz in the lab): at most 1e5
        "experiment.command_delay_s" => num.is_some_and(|x| x >= 0.0 && x * 60.0 <= 1e5),
        "experiment.position_noise_m" => num.is_some_and(|x| (0.0..=10.0).contains(&x)),
        "obstacles[0].phase" => num.is_some(),
        "experiment.apf_alpha" | "experiment.goal_tolerance_m" => num.is_some_and(|x| x > 0.0),
        "transcription.nodes" => matches!(v, toml::Value::Integer(n) if (2..=200).contains(n)),
        "transcription.constraint" => {
            matches!(v.as_str(), Some("paper" | "paper-squared" | "segment"))
        }
        _ => true,
    }
}

fn simple_path() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "experiment.latency_s",
        "experiment.apf_eta",
        "experiment.command_delay_s",
        "experiment.position_noise_m",
        "obstacles[0].phase",
        "experiment.apf_alpha",
        "experiment.goal_tolerance_m",
        "transcription.nodes",
        "transcription.constraint",
    ])
}

fn sweep_value() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        3 => number().prop_map(toml::Value::Float),
        1 => prop_oneof![-3i64..300, Just(i64::MAX), Just(i64::MIN)].prop_map(toml::Value::Integer),
        1 => prop::sample::select(vec!["fast", "segment", "paper", ""])
            .prop_map(|s| toml::Value::String(s.into())),
        1 => any_value(),
    ]
}

proptest! {
    #![proptest_config(config(SHORT_RUN_CASES))]

    /// Arbitrary SPECs: never a panic; loaded ⇒ the independent run count, ranges inside their
    /// bounds, each sampled run valid with its swept and drawn values in it, or refused naming
    /// a field; refused ⇒ the error names a SPEC field.
    #[test]
    fn arbitrary_specs(g in spec()) {
        let Some(text) = spec_text(&g) else {
            return Err(TestCaseError::reject("not writable as TOML"));
        };
        check_spec(&g, &text)?;
    }

    /// A valid SPEC with one defect is refused, by the defect's field.
    #[test]
    fn one_defect_is_named(d in defect()) {
        let (g, field) = defective(&d);
        let text = spec_text(&g).ok_or_else(|| TestCaseError::fail("not writable"))?;
        let r = BatchSpec::from_toml_str(&text, &scenarios_dir());
        match &r {
            Err(BatchError::Spec { field: got, .. }) => prop_assert!(
                if field.ends_with('.') { got.starts_with(field) } else { got == field },
                "{d:?}: expected `{field}`, got `{got}`: {r:?}"
            ),
            other => prop_assert!(false, "{d:?}: expected an error naming `{field}`, got {other:?}\n{text}"),
        }
        // Without the defect the same SPEC loads (the test's own control).
        let (ok, _) = defective(&Defect::EmptyValues);
        let mut ok = ok;
        ok.sweeps[0] = SweepGen::Values("obstacles[0].phase".into(), vec![toml::Value::Float(0.5)]);
        let text = spec_text(&ok).ok_or_else(|| TestCaseError::fail("not writable"))?;
        let r = BatchSpec::from_toml_str(&text, &scenarios_dir());
        prop_assert!(r.as_ref().is_ok_and(|s| s.run_count() == 2), "{r:?}");
    }

    /// Swept and drawn values are checked per run: a run is valid exactly when its values meet
    /// the field's rule, and a refused run names the field.
    #[test]
    fn runs_are_checked_by_their_values(
        sweeps in prop::collection::vec((simple_path(), prop::collection::vec(sweep_value(), 1..4)), 1..3),
        draw in prop::option::of((simple_path(), -1.0..1.0f64, 0.0..2.0f64)),
    ) {
        let mut g = SpecGen {
            name: None,
            run: Some("closed-loop".into()),
            base: None,
            overrides: vec![],
            sweeps: vec![],
            monte_carlo: None,
        };
        for (p, v) in &sweeps {
            if g.sweeps.iter().any(|s| matches!(s, SweepGen::Values(q, _) if q == p)) {
                continue;
            }
            g.sweeps.push(SweepGen::Values((*p).to_string(), v.clone()));
        }
        if let Some((p, low, width)) = draw {
            let swept = g.sweeps.iter().any(|s| matches!(s, SweepGen::Values(q, _) if q == p));
            if !swept && p != "transcription.nodes" && p != "transcription.constraint" {
                g.monte_carlo = Some(McGen {
                    count: 3,
                    seed: Some(5),
                    params: vec![ParamGen {
                        path: p.to_string(),
                        dist: "uniform".into(),
                        keys: vec![("low", low), ("high", low + width)],
                    }],
                });
            }
        }
        let text = spec_text(&g).ok_or_else(|| TestCaseError::fail("not writable"))?;
        let spec = BatchSpec::from_toml_str(&text, &scenarios_dir())
            .map_err(|e| TestCaseError::fail(format!("refused: {e}\n{text}")))?;
        prop_assert_eq!(Some(spec.run_count() as u128), expected_runs(&g));
        let reps = g.monte_carlo.as_ref().map_or(1, |m| m.count as usize);
        for i in 0..spec.run_count() {
            let job = spec.job(i);
            let mut valid = true;
            let mut offending = Vec::new();
            // Run i: the first sweep varies slowest, the Monte Carlo replicate fastest.
            let mut grid = i / reps;
            let mut picks = vec![0; g.sweeps.len()];
            for (k, gs) in g.sweeps.iter().enumerate().rev() {
                let SweepGen::Values(_, v) = gs else { continue };
                picks[k] = grid % v.len();
                grid /= v.len();
            }
            for (gs, &k) in g.sweeps.iter().zip(&picks) {
                let SweepGen::Values(p, values) = gs else { continue };
                if !simple_rule(p, &values[k]) {
                    valid = false;
                    offending.push(p.clone());
                }
            }
            for (p, x) in &job.draws {
                if !simple_rule(p, &toml::Value::Float(*x)) {
                    valid = false;
                    offending.push(p.clone());
                }
            }
            match job.check() {
                Ok(sc) => {
                    prop_assert!(valid, "run {i} accepted {:?} / {:?}", job.sweep, job.draws);
                    if let Err(why) = invariants(sc) {
                        return Err(TestCaseError::fail(format!("run {i}: {why}")));
                    }
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(!valid, "run {i} refused: {msg}");
                    prop_assert!(
                        offending.iter().any(|p| msg.contains(p.as_str())),
                        "run {i} refused without naming {offending:?}: {msg}"
                    );
                }
            }
        }
    }
}

// ---- regressions: the bugs these properties found -------------------------------------------

/// `range = { start = -1e308, stop = 1e308, count = 3 }` loaded with the values NaN, inf and
/// 1e308 (the step overflows), which the SPEC never wrote.
#[test]
fn regression_a_range_whose_step_overflows_is_refused() {
    let text = "[[sweep]]\npath = \"obstacles[0].phase\"\n\
                range = { start = -1e308, stop = 1e308, count = 3 }\n";
    match BatchSpec::from_toml_str(text, &scenarios_dir()) {
        Err(BatchError::Spec { field, .. }) => assert_eq!(field, "sweep[0].range.stop"),
        other => panic!("expected the range to be refused, got {other:?}"),
    }
    // The largest span that does not overflow still loads, with finite values.
    let text = "[[sweep]]\npath = \"obstacles[0].phase\"\n\
                range = { start = -8e307, stop = 8e307, count = 3 }\n";
    let spec = BatchSpec::from_toml_str(text, &scenarios_dir()).expect("a finite range");
    let v: Vec<f64> = spec.sweeps[0].values.iter().filter_map(as_f64).collect();
    assert_eq!(v, vec![-8e307, 0.0, 8e307]);
}

/// Integer ranges were computed in f64: `start = 2^53 + 1` became 2^53 (a seed sweep ran other
/// seeds than written).
#[test]
fn regression_integer_ranges_are_exact() {
    let a: i64 = (1 << 53) + 1;
    let text = format!(
        "[[sweep]]\npath = \"experiment.seed\"\nrange = {{ start = {a}, stop = {}, count = 3 }}\n",
        a + 4
    );
    let spec = BatchSpec::from_toml_str(&text, &scenarios_dir()).expect("a seed range");
    let got: Vec<i64> = spec.sweeps[0]
        .values
        .iter()
        .filter_map(|v| v.as_integer())
        .collect();
    assert_eq!(got, vec![a, a + 2, a + 4]);
    let seed = spec.job(2).scenario.expect("a valid run").experiment.seed;
    assert_eq!(seed, (a + 4) as u64);
    // Not a whole step: floats, as before (7 / 2).
    let text =
        "[[sweep]]\npath = \"obstacles[0].phase\"\nrange = { start = 0, stop = 7, count = 3 }\n";
    let spec = BatchSpec::from_toml_str(text, &scenarios_dir()).expect("a range");
    assert_eq!(spec.sweeps[0].values[1], toml::Value::Float(3.5));
    // Without the endpoint: 0, 4, 8 of 0..12.
    let text = "[[sweep]]\npath = \"transcription.nodes\"\n\
                range = { start = 4, stop = 16, count = 3, endpoint = false }\n";
    let spec = BatchSpec::from_toml_str(text, &scenarios_dir()).expect("a range");
    let got: Vec<i64> = spec.sweeps[0]
        .values
        .iter()
        .filter_map(|v| v.as_integer())
        .collect();
    assert_eq!(got, vec![4, 8, 12]);
}
