//! The checks of a loaded scenario ([`Scenario::validate`]) and of its document before serde
//! reads it ([`check_vectors`]): every error names the field by its path.

use super::*;
use planner::vec3::{dist, norm, sub};

/// Collects validation checks with field paths.
struct Check;

impl Check {
    fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(ScenarioError::invalid(
                field,
                format!("must be finite, got {v}"),
            ))
        }
    }
    fn finite3(field: &str, v: &[f64; 3]) -> Result<(), ScenarioError> {
        for (a, x) in v.iter().enumerate() {
            Check::finite(&format!("{field}[{a}]"), *x)?;
        }
        Ok(())
    }
    /// A span of `seconds` at `rate_hz` that a history holds one entry per step of.
    fn history(field: &str, seconds: f64, rate_hz: f64) -> Result<(), ScenarioError> {
        if seconds * rate_hz <= MAX_HISTORY_STEPS {
            Ok(())
        } else {
            Err(ScenarioError::invalid(
                field,
                format!(
                    "{seconds} s spans {:e} control steps at experiment.control_rate_hz = \
                     {rate_hz}, above the supported {MAX_HISTORY_STEPS:e}",
                    seconds * rate_hz
                ),
            ))
        }
    }
    fn speed(field: &str, v: f64) -> Result<(), ScenarioError> {
        if v <= MAX_SPEED {
            Ok(())
        } else {
            Err(ScenarioError::invalid(
                field,
                format!("a speed of {v:e} m/s is above the supported {MAX_SPEED} m/s"),
            ))
        }
    }
    fn positive(field: &str, v: f64) -> Result<(), ScenarioError> {
        Check::finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(ScenarioError::invalid(
                field,
                format!("must be > 0, got {v}"),
            ))
        }
    }
    fn nonnegative(field: &str, v: f64) -> Result<(), ScenarioError> {
        Check::finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(ScenarioError::invalid(
                field,
                format!("must be ≥ 0, got {v}"),
            ))
        }
    }
    fn ordered(
        section: &str,
        lo: &str,
        hi: &str,
        l: &[f64; 3],
        u: &[f64; 3],
    ) -> Result<(), ScenarioError> {
        for a in 0..3 {
            if l[a] > u[a] {
                return Err(ScenarioError::invalid(
                    format!("{section}.{lo}[{a}]"),
                    format!(
                        "lower bound {} exceeds the upper bound {section}.{hi}[{a}] = {}",
                        l[a], u[a]
                    ),
                ));
            }
        }
        Ok(())
    }
    fn inside(
        field: &str,
        p: &[f64; 3],
        l: &[f64; 3],
        u: &[f64; 3],
        what: &str,
    ) -> Result<(), ScenarioError> {
        for a in 0..3 {
            if p[a] < l[a] || p[a] > u[a] {
                return Err(ScenarioError::invalid(
                    format!("{field}[{a}]"),
                    format!("{} lies outside the {what} [{}, {}]", p[a], l[a], u[a]),
                ));
            }
        }
        Ok(())
    }
}

/// Checks every 3-vector of a scenario document: exactly three numbers, each finite (serde's
/// fixed-size arrays would take the first three elements of a longer array and drop the rest).
/// Fields that are missing or not arrays are left to the schema.
pub(super) fn check_vectors(doc: &toml::Value) -> Result<(), ScenarioError> {
    if let Some(uav) = doc.get("uav") {
        for key in ["start", "goal", "gains", "start_velocity"] {
            vec3(uav.get(key), &format!("uav.{key}"))?;
        }
        if let Some(toml::Value::Array(ws)) = uav.get("waypoints") {
            if ws.len() > MAX_WAYPOINTS {
                return Err(ScenarioError::invalid(
                    "uav.waypoints",
                    format!("at most {MAX_WAYPOINTS} waypoints, got {}", ws.len()),
                ));
            }
            for (i, w) in ws.iter().enumerate() {
                vec3(Some(w), &format!("uav.waypoints[{i}]"))?;
            }
        }
    }
    if let Some(b) = doc.get("bounds") {
        for key in [
            "position_lower",
            "position_upper",
            "control_lower",
            "control_upper",
            "velocity_lower",
            "velocity_upper",
            "initial_speed",
        ] {
            vec3(b.get(key), &format!("bounds.{key}"))?;
        }
    }
    if let Some(toml::Value::Array(obstacles)) = doc.get("obstacles") {
        for (k, o) in obstacles.iter().enumerate() {
            obstacle_types(o, k)?;
            for key in ["position", "velocity", "center"] {
                vec3(o.get(key), &format!("obstacles[{k}].{key}"))?;
            }
            if let Some(toml::Value::Array(points)) = o.get("points") {
                if points.len() > MAX_OBSTACLE_POINTS {
                    return Err(ScenarioError::invalid(
                        format!("obstacles[{k}].points"),
                        format!("at most {MAX_OBSTACLE_POINTS} points, got {}", points.len()),
                    ));
                }
                for (i, p) in points.iter().enumerate() {
                    vec3(Some(p), &format!("obstacles[{k}].points[{i}]"))?;
                }
            }
        }
    }
    Ok(())
}

/// The types of an obstacle table's keys, checked here because serde's errors inside the
/// flattened motion name neither the key nor the obstacle ("invalid type: sequence, expected
/// f64" at `[[obstacles]]`; "missing field `radius`" for a missing `motion`; "unknown variant"
/// for a misspelt one). Keys of another motion and unknown keys are left to serde, whose
/// message names them.
fn obstacle_types(o: &toml::Value, k: usize) -> Result<(), ScenarioError> {
    use serde::de::Error as _;
    let Some(t) = o.as_table() else {
        return Ok(());
    };
    let schema = |field: String, why: String| {
        ScenarioError::Parse(toml::de::Error::custom(format!("`{field}`: {why}")))
    };
    let f = |key: &str| format!("obstacles[{k}].{key}");
    match t.get("motion") {
        None => {
            return Err(schema(
                f("motion"),
                "missing (one of \"static\", \"line\", \"circle\", \"waypoints\")".into(),
            ))
        }
        Some(toml::Value::String(m))
            if ["static", "line", "circle", "waypoints"].contains(&m.as_str()) => {}
        Some(toml::Value::String(m)) => {
            return Err(schema(
                f("motion"),
                format!(
                    "unknown motion `{m}` (one of \"static\", \"line\", \"circle\", \"waypoints\")"
                ),
            ))
        }
        Some(other) => {
            return Err(schema(
                f("motion"),
                format!("expected a string, got the {} {other}", other.type_str()),
            ))
        }
    }
    for (key, v) in t {
        let expected = match key.as_str() {
            "radius" | "circle_radius" | "angular_speed" | "phase" | "speed" => {
                (!matches!(v, toml::Value::Float(_) | toml::Value::Integer(_)))
                    .then_some("a number")
            }
            "cyclic" => (!v.is_bool()).then_some("a boolean"),
            "position" | "velocity" | "center" => {
                (!v.is_array()).then_some("an array of 3 numbers [x, y, z]")
            }
            "points" => match v.as_array() {
                None => Some("an array of points [x, y, z]"),
                Some(ps) => ps
                    .iter()
                    .any(|p| !p.is_array())
                    .then_some("an array of points [x, y, z]"),
            },
            _ => None,
        };
        if let Some(expected) = expected {
            return Err(schema(
                f(key),
                format!("expected {expected}, got the {} {v}", v.type_str()),
            ));
        }
    }
    Ok(())
}

/// One 3-vector of [`check_vectors`].
fn vec3(value: Option<&toml::Value>, field: &str) -> Result<(), ScenarioError> {
    let Some(toml::Value::Array(a)) = value else {
        return Ok(());
    };
    if a.len() != 3 {
        return Err(ScenarioError::invalid(
            field,
            format!(
                "must be exactly 3 numbers [x, y, z], got {} element(s)",
                a.len()
            ),
        ));
    }
    for (i, x) in a.iter().enumerate() {
        match x {
            toml::Value::Integer(_) => {}
            toml::Value::Float(f) if f.is_finite() => {}
            toml::Value::Float(f) => {
                return Err(ScenarioError::invalid(
                    format!("{field}[{i}]"),
                    format!("must be finite, got {f}"),
                ))
            }
            other => {
                return Err(ScenarioError::invalid(
                    format!("{field}[{i}]"),
                    format!("must be a number, got the {} {other}", other.type_str()),
                ))
            }
        }
    }
    Ok(())
}

/// Euclidean distance from `p` to the box `[l, u]` (0 inside).
/// Euclidean distance from `p` to the box `[l, u]` (0 inside it).
pub fn distance_to_box(p: &[f64; 3], l: &[f64; 3], u: &[f64; 3]) -> f64 {
    let d = [0, 1, 2].map(|a| (l[a] - p[a]).max(0.0).max(p[a] - u[a]));
    norm(d)
}

impl Scenario {
    /// Checks every value; the error names the first offending field by its path.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for: NaN or infinite numbers; non-positive gains, safety radii,
    /// δ, ε, tolerances, durations, rates or window; `nodes` outside `2..=200`; negative
    /// regularization, latency, noise, delay, initial-speed bound or circle radius; zero
    /// iteration caps; a lower bound above its upper bound; a velocity box without 0 or without
    /// room to move where a leg must move; a goal or waypoint outside the position or control box;
    /// a start more than [`MAX_START_OUTSIDE_BOX`] outside the position box; identical consecutive
    /// route points; a route point inside an obstacle's sphere at `t = 0`; waypoint motion with
    /// fewer than two points, identical consecutive points or a non-positive speed; a start
    /// velocity whose initial-speed interval misses the velocity box. Resource limits: more than
    /// [`MAX_WAYPOINTS`] waypoints or [`MAX_OBSTACLE_POINTS`] obstacle points, a control rate
    /// above [`MAX_CONTROL_RATE_HZ`], a run of no control step or of more than
    /// [`MAX_CONTROL_STEPS`], an estimator window or command delay of more than
    /// [`MAX_HISTORY_STEPS`] steps, a position noise above [`MAX_POSITION_NOISE_M`], an obstacle
    /// or start speed above [`MAX_SPEED`], a solve time cap above [`MAX_SOLVE_TIME_S`], a route
    /// leg whose length overflows.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_uav()?;
        self.validate_bounds()?;
        self.validate_obstacles()?;
        self.validate_settings()?;
        self.validate_route()
    }

    fn validate_uav(&self) -> Result<(), ScenarioError> {
        let u = &self.uav;
        Check::finite3("uav.start", &u.start)?;
        Check::finite3("uav.goal", &u.goal)?;
        for (i, w) in u.waypoints.iter().enumerate() {
            Check::finite3(&format!("uav.waypoints[{i}]"), w)?;
        }
        if u.waypoints.len() > MAX_WAYPOINTS {
            return Err(ScenarioError::invalid(
                "uav.waypoints",
                format!(
                    "at most {MAX_WAYPOINTS} waypoints, got {}",
                    u.waypoints.len()
                ),
            ));
        }
        for (a, k) in u.gains.iter().enumerate() {
            Check::positive(&format!("uav.gains[{a}]"), *k)?;
        }
        Check::finite3("uav.start_velocity", &u.start_velocity)?;
        Check::speed("uav.start_velocity", norm(u.start_velocity))?;
        Ok(())
    }

    fn validate_bounds(&self) -> Result<(), ScenarioError> {
        let b = &self.bounds;
        Check::finite3("bounds.position_lower", &b.position_lower)?;
        Check::finite3("bounds.position_upper", &b.position_upper)?;
        Check::finite3("bounds.control_lower", &b.control_lower)?;
        Check::finite3("bounds.control_upper", &b.control_upper)?;
        Check::finite3("bounds.velocity_lower", &b.velocity_lower)?;
        Check::finite3("bounds.velocity_upper", &b.velocity_upper)?;
        Check::ordered(
            "bounds",
            "position_lower",
            "position_upper",
            &b.position_lower,
            &b.position_upper,
        )?;
        Check::ordered(
            "bounds",
            "control_lower",
            "control_upper",
            &b.control_lower,
            &b.control_upper,
        )?;
        Check::ordered(
            "bounds",
            "velocity_lower",
            "velocity_upper",
            &b.velocity_lower,
            &b.velocity_upper,
        )?;
        for a in 0..3 {
            if b.velocity_lower[a] > 0.0 {
                return Err(ScenarioError::invalid(
                    format!("bounds.velocity_lower[{a}]"),
                    format!(
                        "the velocity box must contain 0 (hovering), got {}",
                        b.velocity_lower[a]
                    ),
                ));
            }
            if b.velocity_upper[a] < 0.0 {
                return Err(ScenarioError::invalid(
                    format!("bounds.velocity_upper[{a}]"),
                    format!(
                        "the velocity box must contain 0 (hovering), got {}",
                        b.velocity_upper[a]
                    ),
                ));
            }
        }
        if let Some(s) = &b.initial_speed {
            for (a, v) in s.iter().enumerate() {
                Check::nonnegative(&format!("bounds.initial_speed[{a}]"), *v)?;
            }
        }
        Ok(())
    }

    fn validate_obstacles(&self) -> Result<(), ScenarioError> {
        for (k, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{k}].{name}");
            Check::positive(&f("radius"), o.radius)?;
            match &o.motion {
                ObstacleMotion::Static { position } => Check::finite3(&f("position"), position)?,
                ObstacleMotion::Line { position, velocity } => {
                    Check::finite3(&f("position"), position)?;
                    Check::finite3(&f("velocity"), velocity)?;
                    // ‖v‖ of huge finite components overflows to inf: compare it scaled.
                    let big = velocity.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    let speed = if big > 0.0 {
                        big * norm(velocity.map(|x| x / big))
                    } else {
                        0.0
                    };
                    Check::speed(&f("velocity"), speed)?;
                }
                ObstacleMotion::Circle {
                    center,
                    circle_radius,
                    angular_speed,
                    phase,
                } => {
                    Check::finite3(&f("center"), center)?;
                    Check::nonnegative(&f("circle_radius"), *circle_radius)?;
                    Check::finite(&f("angular_speed"), *angular_speed)?;
                    Check::finite(&f("phase"), *phase)?;
                    Check::speed(&f("angular_speed"), (circle_radius * angular_speed).abs())?;
                }
                ObstacleMotion::Waypoints {
                    points,
                    speed,
                    cyclic,
                } => {
                    if points.len() > MAX_OBSTACLE_POINTS {
                        return Err(ScenarioError::invalid(
                            f("points"),
                            format!("at most {MAX_OBSTACLE_POINTS} points, got {}", points.len()),
                        ));
                    }
                    if points.len() < 2 {
                        return Err(ScenarioError::invalid(
                            f("points"),
                            format!(
                                "waypoint motion needs at least 2 points, got {}",
                                points.len()
                            ),
                        ));
                    }
                    for (i, p) in points.iter().enumerate() {
                        Check::finite3(&f(&format!("points[{i}]")), p)?;
                    }
                    let n = points.len();
                    let legs = if *cyclic { n } else { n - 1 };
                    for i in 0..legs {
                        let j = (i + 1) % n;
                        if dist(points[i], points[j]) < MIN_LEG_LENGTH {
                            return Err(ScenarioError::invalid(
                                f(&format!("points[{j}]")),
                                format!(
                                    "coincides with points[{i}] (consecutive points must differ)"
                                ),
                            ));
                        }
                    }
                    Check::positive(&f("speed"), *speed)?;
                    Check::speed(&f("speed"), *speed)?;
                }
            }
        }
        Ok(())
    }

    fn validate_settings(&self) -> Result<(), ScenarioError> {
        let t = &self.transcription;
        if t.nodes < 2 || t.nodes > MAX_NODES {
            return Err(ScenarioError::invalid(
                "transcription.nodes",
                format!("must be in 2..={MAX_NODES}, got {}", t.nodes),
            ));
        }
        Check::positive("transcription.delta", t.delta)?;
        Check::nonnegative("transcription.regularization", t.regularization)?;
        Check::positive("transcription.epsilon", t.epsilon)?;

        let s = &self.solver;
        Check::positive("solver.tolerance", s.tolerance)?;
        if s.max_iterations == 0 {
            return Err(ScenarioError::invalid(
                "solver.max_iterations",
                "must be ≥ 1",
            ));
        }
        Check::positive("solver.max_time_s", s.max_time_s)?;
        if s.max_time_s > MAX_SOLVE_TIME_S {
            return Err(ScenarioError::invalid(
                "solver.max_time_s",
                format!("at most {MAX_SOLVE_TIME_S:e} s, got {:e}", s.max_time_s),
            ));
        }
        if s.max_refinements > 10 {
            return Err(ScenarioError::invalid(
                "solver.max_refinements",
                format!("must be in 0..=10, got {}", s.max_refinements),
            ));
        }
        if s.warm_max_iterations == 0 {
            return Err(ScenarioError::invalid(
                "solver.warm_max_iterations",
                "must be ≥ 1",
            ));
        }
        if s.coarse_degree == 1 || s.coarse_degree as usize > MAX_NODES {
            return Err(ScenarioError::invalid(
                "solver.coarse_degree",
                format!(
                    "must be 0 (off) or in 2..={MAX_NODES}, got {}",
                    s.coarse_degree
                ),
            ));
        }

        for (table, options) in [
            ("solver.ipopt", &s.ipopt),
            ("solver.warm_ipopt", &s.warm_ipopt),
        ] {
            check_ipopt_options(table, options)?;
        }

        let e = &self.experiment;
        Check::positive("experiment.duration_s", e.duration_s)?;
        Check::positive("experiment.control_rate_hz", e.control_rate_hz)?;
        if e.control_rate_hz > MAX_CONTROL_RATE_HZ {
            return Err(ScenarioError::invalid(
                "experiment.control_rate_hz",
                format!(
                    "at most {MAX_CONTROL_RATE_HZ} Hz, got {}",
                    e.control_rate_hz
                ),
            ));
        }
        let steps = (e.duration_s * e.control_rate_hz).round();
        if steps < 1.0 {
            return Err(ScenarioError::invalid(
                "experiment.duration_s",
                format!(
                    "{} s at {} Hz gives no control step (the run needs at least one: \
                     duration_s ≥ 0.5 / control_rate_hz = {} s)",
                    e.duration_s,
                    e.control_rate_hz,
                    0.5 / e.control_rate_hz
                ),
            ));
        }
        if steps > MAX_CONTROL_STEPS {
            return Err(ScenarioError::invalid(
                "experiment.duration_s",
                format!(
                    "{} s at {} Hz is {steps:e} control steps, above the supported \
                     {MAX_CONTROL_STEPS:e}",
                    e.duration_s, e.control_rate_hz
                ),
            ));
        }
        Check::positive("experiment.goal_tolerance_m", e.goal_tolerance_m)?;
        Check::nonnegative("experiment.latency_s", e.latency_s)?;
        Check::positive("experiment.estimator_window_s", e.estimator_window_s)?;
        Check::history(
            "experiment.estimator_window_s",
            e.estimator_window_s,
            e.control_rate_hz,
        )?;
        Check::positive("experiment.apf_alpha", e.apf_alpha)?;
        Check::nonnegative("experiment.apf_eta", e.apf_eta)?;
        Check::nonnegative("experiment.position_noise_m", e.position_noise_m)?;
        if e.position_noise_m > MAX_POSITION_NOISE_M {
            return Err(ScenarioError::invalid(
                "experiment.position_noise_m",
                format!(
                    "at most {MAX_POSITION_NOISE_M} m, got {:e}",
                    e.position_noise_m
                ),
            ));
        }
        Check::nonnegative("experiment.command_delay_s", e.command_delay_s)?;
        Check::nonnegative("experiment.planning_margin_m", e.planning_margin_m)?;
        if e.planning_margin_m > 1.0 {
            return Err(ScenarioError::invalid(
                "experiment.planning_margin_m",
                format!("at most 1 m, got {}", e.planning_margin_m),
            ));
        }
        if let Some(r) = e.manoeuvre_reaction_s {
            Check::nonnegative("experiment.manoeuvre_reaction_s", r)?;
            if r > 10.0 {
                return Err(ScenarioError::invalid(
                    "experiment.manoeuvre_reaction_s",
                    format!("at most 10 s, got {r}"),
                ));
            }
        }
        Check::history(
            "experiment.command_delay_s",
            e.command_delay_s,
            e.control_rate_hz,
        )
    }

    fn validate_route(&self) -> Result<(), ScenarioError> {
        let b = &self.bounds;
        // The first velocity is bounded to [v0 − s, v0 + s] ∩ [v_L, v_U]: it must not be empty.
        if let Some(s) = &b.initial_speed {
            for a in 0..3 {
                let (v0, s) = (self.uav.start_velocity[a], s[a]);
                if v0 - s > b.velocity_upper[a] || v0 + s < b.velocity_lower[a] {
                    return Err(ScenarioError::invalid(
                        format!("uav.start_velocity[{a}]"),
                        format!(
                            "{v0} m/s: with bounds.initial_speed[{a}] = {s} the first velocity \
                             must lie in [{}, {}], which misses the velocity box [{}, {}]",
                            v0 - s,
                            v0 + s,
                            b.velocity_lower[a],
                            b.velocity_upper[a]
                        ),
                    ));
                }
            }
        }
        let mut named: Vec<(String, [f64; 3])> = vec![("uav.start".into(), self.uav.start)];
        for (i, w) in self.uav.waypoints.iter().enumerate() {
            named.push((format!("uav.waypoints[{i}]"), *w));
        }
        named.push(("uav.goal".into(), self.uav.goal));

        let outside = distance_to_box(&self.uav.start, &b.position_lower, &b.position_upper);
        if outside > MAX_START_OUTSIDE_BOX {
            return Err(ScenarioError::invalid(
                "uav.start",
                format!(
                    "lies {outside:.3} m outside the position box (bounds.position_lower/upper; at most {MAX_START_OUTSIDE_BOX} m allowed)"
                ),
            ));
        }
        for (name, p) in &named[1..] {
            Check::inside(
                name,
                p,
                &b.position_lower,
                &b.position_upper,
                "position box (bounds.position_lower/upper)",
            )?;
            Check::inside(
                name,
                p,
                &b.control_lower,
                &b.control_upper,
                "control box (bounds.control_lower/upper)",
            )?;
        }
        for w in named.windows(2) {
            let (prev, a) = &w[0];
            let (this, p) = &w[1];
            let length = dist(*a, *p);
            if length < MIN_LEG_LENGTH {
                return Err(ScenarioError::invalid(
                    this.clone(),
                    format!(
                        "coincides with the previous route point {prev} (a leg needs a length)"
                    ),
                ));
            }
            if !length.is_finite() {
                return Err(ScenarioError::invalid(
                    this.clone(),
                    format!(
                        "{p:?} is too far from the previous route point {prev} {a:?}: the \
                         leg's length is not a finite number"
                    ),
                ));
            }
            let d = sub(*p, *a);
            for (ax, &da) in d.iter().enumerate() {
                if da > MIN_LEG_LENGTH && b.velocity_upper[ax] <= 0.0 {
                    return Err(ScenarioError::invalid(
                        format!("bounds.velocity_upper[{ax}]"),
                        format!("is 0, but the leg {prev} → {this} must move in +axis {ax}"),
                    ));
                }
                if da < -MIN_LEG_LENGTH && b.velocity_lower[ax] >= 0.0 {
                    return Err(ScenarioError::invalid(
                        format!("bounds.velocity_lower[{ax}]"),
                        format!("is 0, but the leg {prev} → {this} must move in −axis {ax}"),
                    ));
                }
            }
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let c = o.position(0.0);
            for (name, p) in &named {
                let d = dist(c, *p);
                if d < o.radius {
                    return Err(ScenarioError::invalid(
                        format!("obstacles[{k}]"),
                        format!(
                            "its safety sphere at t = 0 (centre {c:?}, R = {}) contains {name} {p:?} (distance {d:.3} m)",
                            o.radius
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The raw Ipopt options of `[solver.ipopt]` or `[solver.warm_ipopt]`: each value representable
/// (an integer in 32 bits, a finite number), no `linear_solver` (which `solver.linear_solver`
/// chooses, loading the built-in library), then every name, type and value as the linked Ipopt
/// takes it. The error names the option, `solver.ipopt.NAME`.
fn check_ipopt_options(
    table: &str,
    options: &std::collections::BTreeMap<String, super::IpoptValue>,
) -> Result<(), ScenarioError> {
    let field = |name: &str| format!("{table}.{name}");
    let mut all = ipopt::Options::new();
    for (name, value) in options {
        if name == "linear_solver" {
            return Err(ScenarioError::invalid(
                field(name),
                "choose the linear solver with solver.linear_solver",
            ));
        }
        let v = value.to_option_value().ok_or_else(|| {
            ScenarioError::invalid(field(name), "does not fit Ipopt's 32-bit integer")
        })?;
        if let ipopt::OptionValue::Num(x) = v {
            if !x.is_finite() {
                return Err(ScenarioError::invalid(field(name), "must be finite"));
            }
        }
        all.set(name, v);
    }
    if all.iter().next().is_none() {
        return Ok(());
    }
    // One check of them all (one scratch application); Ipopt's error names the option it refused.
    ipopt::Solver::new(all).map(drop).map_err(|e| {
        let at = match &e {
            ipopt::SolveError::UnknownOption { name }
            | ipopt::SolveError::InvalidOption { name, .. } => field(name),
            _ => table.to_owned(),
        };
        ScenarioError::invalid(at, e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{f, invalid_field, with};
    use super::*;

    #[test]
    fn validation_names_the_field() {
        let cases: Vec<(&str, toml::Value, &str)> = vec![
            ("obstacles[0].radius", f(0.0), "obstacles[0].radius"),
            ("obstacles[0].radius", f(-1.0), "obstacles[0].radius"),
            ("obstacles[0].radius", f(f64::NAN), "obstacles[0].radius"),
            (
                "obstacles[0].circle_radius",
                f(-0.1),
                "obstacles[0].circle_radius",
            ),
            (
                "obstacles[0].angular_speed",
                f(f64::INFINITY),
                "obstacles[0].angular_speed",
            ),
            (
                "bounds.position_lower[2]",
                f(1.5),
                "bounds.position_lower[2]",
            ),
            (
                "bounds.position_lower[2]",
                f(f64::NAN),
                "bounds.position_lower[2]",
            ),
            (
                "bounds.control_upper[0]",
                f(-3.0),
                "bounds.control_lower[0]",
            ),
            (
                "bounds.velocity_lower[1]",
                f(0.1),
                "bounds.velocity_lower[1]",
            ),
            (
                "bounds.velocity_upper[1]",
                f(-0.1),
                "bounds.velocity_upper[1]",
            ),
            (
                "bounds.initial_speed[0]",
                f(-0.1),
                "bounds.initial_speed[0]",
            ),
            ("uav.gains[1]", f(0.0), "uav.gains[1]"),
            ("uav.goal[2]", f(1.2), "uav.goal[2]"),
            ("uav.goal[0]", f(f64::NEG_INFINITY), "uav.goal[0]"),
            ("bounds.control_upper[2]", f(0.7), "uav.goal[2]"),
            (
                "uav.start",
                toml::Value::Array(vec![f(-3.5), f(-1.5), f(0.75)]),
                "uav.start",
            ),
            (
                "uav.goal",
                toml::Value::Array(vec![f(-1.5), f(-1.5), f(0.75)]),
                "uav.goal",
            ),
            (
                "uav.goal",
                toml::Value::Array(vec![f(0.6), f(0.1), f(0.75)]),
                "obstacles[0]",
            ),
            (
                "transcription.nodes",
                toml::Value::Integer(1),
                "transcription.nodes",
            ),
            (
                "transcription.nodes",
                toml::Value::Integer(201),
                "transcription.nodes",
            ),
            ("transcription.delta", f(0.0), "transcription.delta"),
            ("transcription.epsilon", f(-1e-6), "transcription.epsilon"),
            (
                "transcription.regularization",
                f(-1.0),
                "transcription.regularization",
            ),
            ("solver.tolerance", f(0.0), "solver.tolerance"),
            (
                "solver.max_iterations",
                toml::Value::Integer(0),
                "solver.max_iterations",
            ),
            ("solver.max_time_s", f(0.0), "solver.max_time_s"),
            ("experiment.duration_s", f(-1.0), "experiment.duration_s"),
            (
                "experiment.control_rate_hz",
                f(0.0),
                "experiment.control_rate_hz",
            ),
            (
                "experiment.goal_tolerance_m",
                f(0.0),
                "experiment.goal_tolerance_m",
            ),
            ("experiment.latency_s", f(-0.1), "experiment.latency_s"),
            (
                "experiment.position_noise_m",
                f(-0.1),
                "experiment.position_noise_m",
            ),
            (
                "experiment.command_delay_s",
                f(-0.1),
                "experiment.command_delay_s",
            ),
            (
                "experiment.estimator_window_s",
                f(0.0),
                "experiment.estimator_window_s",
            ),
            (
                "solver.coarse_degree",
                toml::Value::Integer(1),
                "solver.coarse_degree",
            ),
            (
                "solver.coarse_degree",
                toml::Value::Integer(201),
                "solver.coarse_degree",
            ),
        ];
        for (path, value, field) in cases {
            let got = invalid_field(with(path, value.clone()));
            assert_eq!(got, field, "setting {path} = {value}");
        }
    }

    #[test]
    fn route_rules() {
        // the start may be slightly outside the position box (not more than 1 m)
        let mut s = Scenario::lab();
        s.uav.start = [-1.5, -1.5, 0.3];
        s.validate().unwrap();
        s.uav.start = [-2.9, -1.5, 0.75];
        s.validate().unwrap();
        s.uav.start = [-2.9, -2.9, 0.75];
        assert_eq!(invalid_field(s.validate().map(|_| s.clone())), "uav.start");
        // waypoints: inside the boxes, different from their neighbours, outside obstacles
        let mut s = Scenario::lab();
        s.uav.waypoints = vec![[1.5, -1.5, 0.75]];
        s.validate().unwrap();
        s.uav.waypoints = vec![[1.5, -1.5, 1.5]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[0][2]"
        );
        s.uav.waypoints = vec![[-1.5, -1.5, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[0]"
        );
        s.uav.waypoints = vec![[1.0, -1.0, 0.75], [1.0, -1.0, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "uav.waypoints[1]"
        );
        s.uav.waypoints = vec![[1.5, 1.5, 0.75]];
        assert_eq!(invalid_field(s.validate().map(|_| s.clone())), "uav.goal");
        s.uav.waypoints = vec![[0.5, 0.2, 0.75]];
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0]"
        );
        // a zero velocity bound where a leg must move
        let mut s = Scenario::lab();
        s.bounds.velocity_upper[0] = 0.0;
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "bounds.velocity_upper[0]"
        );
        s.bounds.velocity_upper[0] = 0.5;
        s.bounds.velocity_lower[2] = 0.0;
        s.bounds.velocity_upper[2] = 0.0;
        s.validate().unwrap(); // no leg moves in z
                               // waypoint motion rules
        let mut s = Scenario::lab();
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75]],
            speed: 0.3,
            cyclic: true,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].points"
        );
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75], [0.5, 0.0, 0.75]],
            speed: 0.0,
            cyclic: true,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].speed"
        );
        s.obstacles[0].motion = ObstacleMotion::Waypoints {
            points: vec![[0.0, 0.0, 0.75], [0.5, 0.0, 0.75], [0.5, 0.0, 0.75]],
            speed: 0.3,
            cyclic: false,
        };
        assert_eq!(
            invalid_field(s.validate().map(|_| s.clone())),
            "obstacles[0].points[2]"
        );
    }
}
