//! Shared pieces of the property tests (`tests/fuzz_scenario.rs`, `tests/fuzz_batch.rs`): the
//! case count, hostile values, the schema's field names and an independent statement of the
//! invariants a loaded scenario must satisfy.
//!
//! The invariants are written from the documentation of `Scenario::validate` and the scenario
//! files, not by calling the validator: a scenario that loads must satisfy every one of them.

#![allow(dead_code)] // each test file uses a different subset

use proptest::prelude::*;
use sim::scenario::{ObstacleMotion, Scenario};

#[path = "fuzz_config.rs"]
mod fuzz_config;
pub use fuzz_config::config;

// ---- the schema ---------------------------------------------------------------------------

/// Keys of each table of the scenario schema (from `scenarios/lab.toml` and the docs of
/// `sim::scenario`). Obstacle tables hold the keys of every motion.
pub const SCHEMA: &[(&str, &[&str])] = &[
    (
        "",
        &[
            "name",
            "uav",
            "bounds",
            "obstacles",
            "transcription",
            "solver",
            "experiment",
        ],
    ),
    (
        "uav",
        &["start", "goal", "waypoints", "gains", "start_velocity"],
    ),
    (
        "bounds",
        &[
            "position_lower",
            "position_upper",
            "control_lower",
            "control_upper",
            "velocity_lower",
            "velocity_upper",
            "initial_speed",
        ],
    ),
    (
        "obstacles",
        &[
            "radius",
            "motion",
            "position",
            "velocity",
            "center",
            "circle_radius",
            "angular_speed",
            "phase",
            "points",
            "speed",
            "cyclic",
        ],
    ),
    (
        "transcription",
        &[
            "nodes",
            "delta",
            "constraint",
            "cost",
            "regularization",
            "epsilon",
            "paper",
        ],
    ),
    (
        "solver",
        &[
            "hessian",
            "tolerance",
            "max_iterations",
            "max_time_s",
            "warm_max_iterations",
            "linear_solver",
            "max_refinements",
        ],
    ),
    (
        "experiment",
        &[
            "duration_s",
            "control_rate_hz",
            "goal_tolerance_m",
            "latency",
            "latency_s",
            "predictor",
            "estimator_window_s",
            "u_opt",
            "apf",
            "apf_alpha",
            "apf_eta",
            "apf_clamp",
            "position_noise_m",
            "command_delay_s",
            "seed",
            "back_and_forth",
        ],
    ),
];

/// The keys of table `table` (`""`: the top level): [`SCHEMA`], and the keys the library writes
/// for the lab scenario (so that a key added to the schema later is known here too).
pub fn schema_keys(table: &str) -> Vec<String> {
    static WRITTEN: std::sync::OnceLock<toml::Value> = std::sync::OnceLock::new();
    let lab = WRITTEN.get_or_init(|| {
        Scenario::lab()
            .to_toml_value()
            .unwrap_or(toml::Value::Table(toml::Table::new()))
    });
    let mut keys: Vec<String> = SCHEMA
        .iter()
        .filter(|(t, _)| *t == table)
        .flat_map(|(_, k)| k.iter().map(|k| k.to_string()))
        .collect();
    let written = match table {
        "" => lab.as_table(),
        "obstacles" => lab
            .get("obstacles")
            .and_then(|o| o.get(0))
            .and_then(|o| o.as_table()),
        t => lab.get(t).and_then(|v| v.as_table()),
    };
    keys.extend(written.into_iter().flat_map(|t| t.keys().cloned()));
    keys
}

/// Whether `s` is a key of some table of the schema.
pub fn schema_key(s: &str) -> bool {
    SCHEMA
        .iter()
        .any(|(t, _)| schema_keys(t).iter().any(|k| k == s))
}

/// Whether `field` is a path of the schema: `key(.key)*` with `[index]` suffixes, every key
/// known in its table (`obstacles[2].radius`, `bounds.position_lower[1]`, `uav.waypoints[0][2]`).
pub fn known_field(field: &str) -> bool {
    let mut table = "";
    let parts: Vec<&str> = field.split('.').collect();
    if parts.is_empty() || parts.len() > 2 {
        return false;
    }
    for (n, part) in parts.iter().enumerate() {
        let key = match part.find('[') {
            Some(i) => {
                let rest = &part[i..];
                // every suffix is `[digits]`
                let ok = rest.split_inclusive(']').all(|s| {
                    s.len() > 2
                        && s.starts_with('[')
                        && s.ends_with(']')
                        && s[1..s.len() - 1].chars().all(|c| c.is_ascii_digit())
                });
                if !ok {
                    return false;
                }
                &part[..i]
            }
            None => part,
        };
        if !schema_keys(table).iter().any(|k| k == key) {
            return false;
        }
        if n == 0 {
            table = key;
        }
    }
    true
}

// ---- values -------------------------------------------------------------------------------

/// Hostile floating-point numbers: NaN, ±inf, the largest and smallest magnitudes, subnormals,
/// signed zeros, negative and huge values, and arbitrary bit patterns.
pub fn hostile_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::sample::select(vec![
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
            1e308,
            -1e308,
            1e300,
            1e19,
            1e12,
            1e9,
            1e7,
            1e4,
            1e3,
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            2.2e-308,
            1e-300,
            1e-7,
            -1.0,
            -1e-9,
            -1e308,
        ]),
        any::<f64>(),
    ]
}

/// A number in the range of the lab scenario's values.
pub fn plausible_f64() -> impl Strategy<Value = f64> {
    prop_oneof![-3.0..3.0f64, 0.0..1.0f64, Just(0.5), Just(1.0)]
}

/// A number: mostly plausible, sometimes hostile.
pub fn number() -> impl Strategy<Value = f64> {
    prop_oneof![3 => plausible_f64(), 2 => hostile_f64()]
}

/// Strings, including path separators, parent folders, NUL and other control characters,
/// non-ASCII text and long strings.
pub fn hostile_string() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            String::new(),
            "../../x".to_string(),
            "/etc/passwd".to_string(),
            "..".to_string(),
            ".".to_string(),
            "a/b\\c".to_string(),
            "C:\\temp\\x".to_string(),
            "nul\0byte".to_string(),
            "line\nbreak\r\t".to_string(),
            "\"quoted\" 'single' = [x]".to_string(),
            "ünïcødé ✈ 无人机".to_string(),
            "x".repeat(5000),
            "nan".to_string(),
            "inf".to_string(),
            "segment".to_string(),
            "turn-rate".to_string(),
        ]),
        ".{0,40}",
    ]
}

/// A float value of a TOML document.
pub fn float_value() -> impl Strategy<Value = toml::Value> {
    number().prop_map(toml::Value::Float)
}

/// Any TOML value, hostile in type and content: numbers, integers at the extremes, strings,
/// booleans, arrays of 0–6 mixed elements (wrong lengths, wrong element types), tables.
pub fn any_value() -> impl Strategy<Value = toml::Value> {
    let leaf = prop_oneof![
        4 => float_value(),
        2 => prop_oneof![
            any::<i64>(),
            Just(i64::MAX),
            Just(i64::MIN),
            Just(0i64),
            Just(-1i64),
            Just(1i64 << 62),
            -5i64..300,
        ]
        .prop_map(toml::Value::Integer),
        1 => hostile_string().prop_map(toml::Value::String),
        1 => any::<bool>().prop_map(toml::Value::Boolean),
    ];
    leaf.prop_recursive(2, 12, 6, |inner| {
        prop_oneof![
            3 => prop::collection::vec(float_value(), 0..6).prop_map(toml::Value::Array),
            1 => prop::collection::vec(inner.clone(), 0..6).prop_map(toml::Value::Array),
            1 => prop::collection::btree_map("[a-z_]{1,12}", inner, 0..3)
                .prop_map(|m| toml::Value::Table(m.into_iter().collect())),
        ]
    })
}

// ---- the invariants of a loaded scenario --------------------------------------------------

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Distance from `p` to the box `[l, u]` (0 inside), computed here independently.
fn outside_box(p: [f64; 3], l: [f64; 3], u: [f64; 3]) -> f64 {
    let mut d = [0.0; 3];
    for a in 0..3 {
        d[a] = if p[a] < l[a] {
            l[a] - p[a]
        } else if p[a] > u[a] {
            p[a] - u[a]
        } else {
            0.0
        };
    }
    norm(d)
}

/// Every floating-point number of the scenario, with its field path.
pub fn numbers(s: &Scenario) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    let mut v3 = |name: String, v: &[f64; 3]| {
        for (a, x) in v.iter().enumerate() {
            out.push((format!("{name}[{a}]"), *x));
        }
    };
    v3("uav.start".into(), &s.uav.start);
    v3("uav.goal".into(), &s.uav.goal);
    for (i, w) in s.uav.waypoints.iter().enumerate() {
        v3(format!("uav.waypoints[{i}]"), w);
    }
    v3("uav.gains".into(), &s.uav.gains);
    v3("uav.start_velocity".into(), &s.uav.start_velocity);
    let b = &s.bounds;
    v3("bounds.position_lower".into(), &b.position_lower);
    v3("bounds.position_upper".into(), &b.position_upper);
    v3("bounds.control_lower".into(), &b.control_lower);
    v3("bounds.control_upper".into(), &b.control_upper);
    v3("bounds.velocity_lower".into(), &b.velocity_lower);
    v3("bounds.velocity_upper".into(), &b.velocity_upper);
    if let Some(i) = &b.initial_speed {
        v3("bounds.initial_speed".into(), i);
    }
    for (k, o) in s.obstacles.iter().enumerate() {
        match &o.motion {
            ObstacleMotion::Static { position } => v3(format!("obstacles[{k}].position"), position),
            ObstacleMotion::Line { position, velocity } => {
                v3(format!("obstacles[{k}].position"), position);
                v3(format!("obstacles[{k}].velocity"), velocity);
            }
            ObstacleMotion::Circle { center, .. } => v3(format!("obstacles[{k}].center"), center),
            ObstacleMotion::Waypoints { points, .. } => {
                for (i, p) in points.iter().enumerate() {
                    v3(format!("obstacles[{k}].points[{i}]"), p);
                }
            }
        }
    }
    for (k, o) in s.obstacles.iter().enumerate() {
        out.push((format!("obstacles[{k}].radius"), o.radius));
        match &o.motion {
            ObstacleMotion::Circle {
                circle_radius,
                angular_speed,
                phase,
                ..
            } => {
                out.push((format!("obstacles[{k}].circle_radius"), *circle_radius));
                out.push((format!("obstacles[{k}].angular_speed"), *angular_speed));
                out.push((format!("obstacles[{k}].phase"), *phase));
            }
            ObstacleMotion::Waypoints { speed, .. } => {
                out.push((format!("obstacles[{k}].speed"), *speed));
            }
            _ => {}
        }
    }
    let t = &s.transcription;
    out.push(("transcription.delta".into(), t.delta));
    out.push(("transcription.regularization".into(), t.regularization));
    out.push(("transcription.epsilon".into(), t.epsilon));
    out.push(("solver.tolerance".into(), s.solver.tolerance));
    out.push(("solver.max_time_s".into(), s.solver.max_time_s));
    let e = &s.experiment;
    for (name, x) in [
        ("duration_s", e.duration_s),
        ("control_rate_hz", e.control_rate_hz),
        ("goal_tolerance_m", e.goal_tolerance_m),
        ("latency_s", e.latency_s),
        ("estimator_window_s", e.estimator_window_s),
        ("apf_alpha", e.apf_alpha),
        ("apf_eta", e.apf_eta),
        ("position_noise_m", e.position_noise_m),
        ("command_delay_s", e.command_delay_s),
    ] {
        out.push((format!("experiment.{name}"), x));
    }
    out
}

/// The true centre of an obstacle at `t = 0`, from the motion's definition.
fn centre_at_zero(m: &ObstacleMotion) -> [f64; 3] {
    match m {
        ObstacleMotion::Static { position } | ObstacleMotion::Line { position, .. } => *position,
        ObstacleMotion::Circle {
            center,
            circle_radius,
            phase,
            ..
        } => [
            center[0] + circle_radius * phase.cos(),
            center[1] + circle_radius * phase.sin(),
            center[2],
        ],
        ObstacleMotion::Waypoints { points, .. } => points.first().copied().unwrap_or([0.0; 3]),
    }
}

/// Relative slack for comparisons that the validator makes with its own rounding.
const SLACK: f64 = 1e-9;

/// Checks what the rest of the program relies on from a scenario that loaded (written from the
/// documentation of `Scenario::validate`). Returns the first violation.
pub fn invariants(s: &Scenario) -> Result<(), String> {
    let fail = |what: String| Err(what);
    for (name, x) in numbers(s) {
        if !x.is_finite() {
            return fail(format!("{name} = {x} is not finite"));
        }
    }
    let u = &s.uav;
    if u.waypoints.len() > 100 {
        return fail(format!("{} waypoints (at most 100)", u.waypoints.len()));
    }
    for (a, k) in u.gains.iter().enumerate() {
        if *k <= 0.0 {
            return fail(format!("uav.gains[{a}] = {k} ≤ 0"));
        }
    }
    if norm(u.start_velocity) > 1000.0 * (1.0 + SLACK) {
        return fail(format!(
            "start speed {} above 1000 m/s",
            norm(u.start_velocity)
        ));
    }
    let b = &s.bounds;
    for (name, l, h) in [
        ("position", b.position_lower, b.position_upper),
        ("control", b.control_lower, b.control_upper),
        ("velocity", b.velocity_lower, b.velocity_upper),
    ] {
        for a in 0..3 {
            if l[a] > h[a] {
                return fail(format!(
                    "{name} box not ordered on axis {a}: {} > {}",
                    l[a], h[a]
                ));
            }
        }
    }
    for a in 0..3 {
        if b.velocity_lower[a] > 0.0 || b.velocity_upper[a] < 0.0 {
            return fail(format!("the velocity box excludes 0 on axis {a}"));
        }
    }
    if let Some(is) = &b.initial_speed {
        for (a, &s0) in is.iter().enumerate() {
            if s0 < 0.0 {
                return fail(format!("bounds.initial_speed[{a}] = {s0} < 0"));
            }
            let v0 = u.start_velocity[a];
            if v0 - s0 > b.velocity_upper[a] || v0 + s0 < b.velocity_lower[a] {
                return fail(format!(
                    "the first velocity interval on axis {a} misses the box"
                ));
            }
        }
    }
    // The route.
    let mut route = vec![("uav.start".to_string(), u.start)];
    for (i, w) in u.waypoints.iter().enumerate() {
        route.push((format!("uav.waypoints[{i}]"), *w));
    }
    route.push(("uav.goal".to_string(), u.goal));
    let out = outside_box(u.start, b.position_lower, b.position_upper);
    if out > 1.0 + SLACK {
        return fail(format!("the start lies {out} m outside the position box"));
    }
    for (name, p) in &route[1..] {
        for (what, l, h) in [
            ("position", b.position_lower, b.position_upper),
            ("control", b.control_lower, b.control_upper),
        ] {
            for a in 0..3 {
                if p[a] < l[a] || p[a] > h[a] {
                    return fail(format!("{name} lies outside the {what} box on axis {a}"));
                }
            }
        }
    }
    for w in route.windows(2) {
        let (a, b2) = (w[0].1, w[1].1);
        let d = dist(a, b2);
        if d < 1e-6 * (1.0 - SLACK) {
            return fail(format!("{} coincides with {}", w[1].0, w[0].0));
        }
        if !d.is_finite() {
            return fail(format!(
                "the leg {} → {} has no finite length",
                w[0].0, w[1].0
            ));
        }
        for ax in 0..3 {
            let da = b2[ax] - a[ax];
            if da > 1e-6 * (1.0 + SLACK) && b.velocity_upper[ax] <= 0.0 {
                return fail(format!(
                    "the leg into {} must move in +{ax} at speed 0",
                    w[1].0
                ));
            }
            if da < -1e-6 * (1.0 + SLACK) && b.velocity_lower[ax] >= 0.0 {
                return fail(format!(
                    "the leg into {} must move in −{ax} at speed 0",
                    w[1].0
                ));
            }
        }
    }
    // Obstacles.
    for (k, o) in s.obstacles.iter().enumerate() {
        if o.radius <= 0.0 {
            return fail(format!("obstacles[{k}].radius = {} ≤ 0", o.radius));
        }
        match &o.motion {
            ObstacleMotion::Static { .. } => {}
            ObstacleMotion::Line { velocity, .. } => {
                let big = velocity.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                if big > 1000.0 || norm(*velocity) > 1000.0 * (1.0 + SLACK) {
                    return fail(format!("obstacles[{k}] flies faster than 1000 m/s"));
                }
            }
            ObstacleMotion::Circle {
                circle_radius,
                angular_speed,
                ..
            } => {
                if *circle_radius < 0.0 {
                    return fail(format!("obstacles[{k}].circle_radius < 0"));
                }
                if (circle_radius * angular_speed).abs() > 1000.0 * (1.0 + SLACK) {
                    return fail(format!("obstacles[{k}] circles faster than 1000 m/s"));
                }
            }
            ObstacleMotion::Waypoints {
                points,
                speed,
                cyclic,
            } => {
                if points.len() < 2 || points.len() > 1000 {
                    return fail(format!("obstacles[{k}] has {} points", points.len()));
                }
                if *speed <= 0.0 || *speed > 1000.0 {
                    return fail(format!("obstacles[{k}].speed = {speed}"));
                }
                let n = points.len();
                let legs = if *cyclic { n } else { n - 1 };
                for i in 0..legs {
                    if dist(points[i], points[(i + 1) % n]) < 1e-6 * (1.0 - SLACK) {
                        return fail(format!("obstacles[{k}]: consecutive points coincide"));
                    }
                }
            }
        }
        let c = centre_at_zero(&o.motion);
        if !c.iter().all(|x| x.is_finite()) {
            return fail(format!(
                "obstacles[{k}] has no finite centre at t = 0: {c:?}"
            ));
        }
        for (name, p) in &route {
            let d = dist(c, *p);
            if d < o.radius * (1.0 - SLACK) {
                return fail(format!(
                    "{name} lies inside obstacles[{k}] at t = 0 ({d} < R = {})",
                    o.radius
                ));
            }
        }
        // The true motion stays finite over the run (the simulated world samples it).
        for t in [0.0, 0.5, 1.0, s.experiment.duration_s] {
            let p = s.obstacle_position(k, t);
            let v = s.obstacle_velocity(k, t);
            if !p.iter().chain(&v).all(|x| x.is_finite()) {
                return fail(format!(
                    "obstacles[{k}] at t = {t}: position {p:?}, velocity {v:?} not finite"
                ));
            }
        }
    }
    // Settings.
    let t = &s.transcription;
    if !(2..=200).contains(&t.nodes) {
        return fail(format!("transcription.nodes = {}", t.nodes));
    }
    if t.delta <= 0.0 || t.epsilon <= 0.0 || t.regularization < 0.0 {
        return fail("transcription.delta/epsilon/regularization out of range".into());
    }
    let so = &s.solver;
    // The realtime loops turn the CPU-time cap into a `Duration` (their solve deadline).
    if std::time::Duration::try_from_secs_f64(so.max_time_s).is_err() {
        return fail(format!(
            "solver.max_time_s = {:e} s is no Duration",
            so.max_time_s
        ));
    }
    if so.tolerance <= 0.0
        || so.max_time_s <= 0.0
        || so.max_iterations == 0
        || so.warm_max_iterations == 0
        || so.max_refinements > 10
    {
        return fail("solver settings out of range".into());
    }
    let e = &s.experiment;
    if e.duration_s <= 0.0 || e.control_rate_hz <= 0.0 || e.control_rate_hz > 10_000.0 {
        return fail("experiment.duration_s / control_rate_hz out of range".into());
    }
    let steps = (e.duration_s * e.control_rate_hz).round();
    if !(1.0..=1e7).contains(&steps) {
        return fail(format!("{steps} control steps (1..=1e7)"));
    }
    if e.goal_tolerance_m <= 0.0
        || e.latency_s < 0.0
        || e.estimator_window_s <= 0.0
        || e.apf_alpha <= 0.0
        || e.apf_eta < 0.0
        || e.position_noise_m < 0.0
        || e.position_noise_m > 10.0
        || e.command_delay_s < 0.0
    {
        return fail("experiment settings out of range".into());
    }
    for (name, x) in [
        ("estimator_window_s", e.estimator_window_s),
        ("command_delay_s", e.command_delay_s),
    ] {
        if x * e.control_rate_hz > 1e5 * (1.0 + SLACK) {
            return fail(format!(
                "experiment.{name} spans more than 1e5 control steps"
            ));
        }
    }
    Ok(())
}

// ---- edits of TOML documents --------------------------------------------------------------

/// One step of a path in a document.
#[derive(Debug, Clone, PartialEq)]
pub enum Seg {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// The field path of `segs` as the scenario's errors write it (`obstacles[0].points[1][2]`).
pub fn path_string(segs: &[Seg]) -> String {
    let mut s = String::new();
    for seg in segs {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Every node of a document (tables, arrays, leaves), root excluded, in a stable order.
pub fn nodes(doc: &toml::Value) -> Vec<Vec<Seg>> {
    fn walk(v: &toml::Value, at: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
        match v {
            toml::Value::Table(t) => {
                for (k, child) in t {
                    at.push(Seg::Key(k.clone()));
                    out.push(at.clone());
                    walk(child, at, out);
                    at.pop();
                }
            }
            toml::Value::Array(a) => {
                for (i, child) in a.iter().enumerate() {
                    at.push(Seg::Index(i));
                    out.push(at.clone());
                    walk(child, at, out);
                    at.pop();
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(doc, &mut Vec::new(), &mut out);
    out
}

/// The node at `segs`.
pub fn node<'a>(doc: &'a toml::Value, segs: &[Seg]) -> Option<&'a toml::Value> {
    let mut cur = doc;
    for seg in segs {
        cur = match seg {
            Seg::Key(k) => cur.as_table()?.get(k)?,
            Seg::Index(i) => cur.as_array()?.get(*i)?,
        };
    }
    Some(cur)
}

/// The node at `segs`, mutably.
pub fn node_mut<'a>(doc: &'a mut toml::Value, segs: &[Seg]) -> Option<&'a mut toml::Value> {
    let mut cur = doc;
    for seg in segs {
        cur = match seg {
            Seg::Key(k) => cur.as_table_mut()?.get_mut(k)?,
            Seg::Index(i) => cur.as_array_mut()?.get_mut(*i)?,
        };
    }
    Some(cur)
}

/// How a replaced node gets its new value.
#[derive(Debug, Clone)]
pub enum Replacement {
    /// A number times this factor (other nodes become the factor itself).
    Scale(f64),
    /// A number plus this offset.
    Shift(f64),
    /// This value.
    Value(toml::Value),
}

/// One edit of a scenario document.
#[derive(Debug, Clone)]
pub enum Edit {
    /// Replace an existing node.
    Replace(prop::sample::Index, Replacement),
    /// Delete an existing node (a key of its table, an element of its array).
    Delete(prop::sample::Index),
    /// Set a key of the schema (present or not) in its table; obstacle keys go to an existing
    /// obstacle (or a new one).
    SetKey(prop::sample::Index, prop::sample::Index, toml::Value),
    /// Insert a key the schema does not have into a table of the document.
    Unknown(prop::sample::Index, String, toml::Value),
    /// Append a copy of an obstacle (or of an array's element).
    Duplicate(prop::sample::Index),
}

/// An arbitrary edit.
pub fn edit() -> impl Strategy<Value = Edit> {
    let replacement = prop_oneof![
        3 => prop_oneof![
            prop::sample::select(vec![-1.0, 0.0, 0.5, 2.0, 1e3, 1e-3, 1e300, -1e300, 1e-320]),
            hostile_f64(),
        ]
        .prop_map(Replacement::Scale),
        2 => prop_oneof![-2.0..2.0f64, hostile_f64()].prop_map(Replacement::Shift),
        3 => any_value().prop_map(Replacement::Value),
    ];
    prop_oneof![
        6 => (any::<prop::sample::Index>(), replacement).prop_map(|(i, r)| Edit::Replace(i, r)),
        2 => any::<prop::sample::Index>().prop_map(Edit::Delete),
        2 => (any::<prop::sample::Index>(), any::<prop::sample::Index>(), any_value())
            .prop_map(|(t, k, v)| Edit::SetKey(t, k, v)),
        1 => (any::<prop::sample::Index>(), "[a-z_]{1,10}", any_value())
            .prop_map(|(i, k, v)| Edit::Unknown(i, k, v)),
        1 => any::<prop::sample::Index>().prop_map(Edit::Duplicate),
    ]
}

/// Applies `e` to `doc`; returns the path it touched, if any.
pub fn apply(doc: &mut toml::Value, e: &Edit) -> Option<Vec<Seg>> {
    let all = nodes(doc);
    match e {
        Edit::Replace(i, r) => {
            if all.is_empty() {
                return None;
            }
            let at = all[i.index(all.len())].clone();
            let node = node_mut(doc, &at)?;
            let new = match (r, &*node) {
                (Replacement::Scale(f), toml::Value::Float(x)) => toml::Value::Float(x * f),
                (Replacement::Scale(f), toml::Value::Integer(x)) => {
                    toml::Value::Float(*x as f64 * f)
                }
                (Replacement::Scale(f), _) => toml::Value::Float(*f),
                (Replacement::Shift(d), toml::Value::Float(x)) => toml::Value::Float(x + d),
                (Replacement::Shift(d), toml::Value::Integer(x)) => {
                    toml::Value::Integer(x.saturating_add(*d as i64))
                }
                (Replacement::Shift(d), _) => toml::Value::Float(*d),
                (Replacement::Value(v), _) => v.clone(),
            };
            *node = new;
            Some(at)
        }
        Edit::Delete(i) => {
            if all.is_empty() {
                return None;
            }
            let at = all[i.index(all.len())].clone();
            let (last, parent) = at.split_last()?;
            let parent = node_mut(doc, parent)?;
            match (last, parent) {
                (Seg::Key(k), toml::Value::Table(t)) => {
                    t.remove(k);
                }
                (Seg::Index(n), toml::Value::Array(a)) => {
                    a.remove(*n);
                }
                _ => return None,
            }
            Some(at)
        }
        Edit::SetKey(t, k, v) => {
            let (table, keys) = SCHEMA[t.index(SCHEMA.len())];
            let key = keys[k.index(keys.len())].to_string();
            let root = doc.as_table_mut()?;
            let (target, at) = match table {
                "" => (root, vec![]),
                "obstacles" => {
                    let arr = root
                        .entry("obstacles")
                        .or_insert_with(|| toml::Value::Array(vec![]));
                    let arr = arr.as_array_mut()?;
                    if arr.is_empty() {
                        arr.push(toml::Value::Table(toml::Table::new()));
                    }
                    let n = t.index(arr.len());
                    let at = vec![Seg::Key("obstacles".into()), Seg::Index(n)];
                    (arr[n].as_table_mut()?, at)
                }
                name => {
                    let tab = root
                        .entry(name)
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    (tab.as_table_mut()?, vec![Seg::Key(name.into())])
                }
            };
            target.insert(key.clone(), v.clone());
            let mut at = at;
            at.push(Seg::Key(key));
            Some(at)
        }
        Edit::Unknown(i, key, v) => {
            let tables: Vec<&Vec<Seg>> = all
                .iter()
                .filter(|p| node(doc, p).is_some_and(|n| n.is_table()))
                .collect();
            let mut at = if tables.is_empty() {
                vec![]
            } else {
                tables[i.index(tables.len())].clone()
            };
            // Only keys the table does not know.
            let key = format!("zz_{key}");
            node_mut(doc, &at)?
                .as_table_mut()?
                .insert(key.clone(), v.clone());
            at.push(Seg::Key(key));
            Some(at)
        }
        Edit::Duplicate(i) => {
            let arrays: Vec<&Vec<Seg>> = all
                .iter()
                .filter(|p| {
                    node(doc, p)
                        .and_then(|n| n.as_array())
                        .is_some_and(|a| !a.is_empty())
                })
                .collect();
            if arrays.is_empty() {
                return None;
            }
            let at = arrays[i.index(arrays.len())].clone();
            let arr = node_mut(doc, &at)?.as_array_mut()?;
            let copy = arr[i.index(arr.len())].clone();
            arr.push(copy);
            Some(at)
        }
    }
}
