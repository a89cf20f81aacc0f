//! Editing one field of a scenario document by its path (`obstacles[2].speed`,
//! `experiment.latency_s`, `uav.start[2]`): how sweeps and Monte Carlo draws override a base
//! scenario. Unknown paths are errors, checked against the schema.

use sim::scenario::{IpoptValue, ObstacleMotion, ObstacleSpec, Scenario, ScenarioError};

/// Whether `doc` has a value at the field `path` (`obstacles[2].speed`): every key exists and every
/// index is within its array. A malformed path has none.
pub fn path_exists(doc: &toml::Value, path: &str) -> bool {
    let Ok(segs) = parse_path(path) else {
        return false;
    };
    let mut at = doc;
    for seg in segs {
        let next = match (seg, at) {
            (Seg::Key(k), toml::Value::Table(t)) => t.get(k),
            (Seg::Index(i), toml::Value::Array(a)) => a.get(i),
            _ => None,
        };
        match next {
            Some(v) => at = v,
            None => return false,
        }
    }
    true
}

/// One step of a field path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

fn parse_path(path: &str) -> Result<Vec<Seg<'_>>, ScenarioError> {
    let bad = |why: &str| ScenarioError::invalid(path, format!("malformed field path: {why}"));
    let mut segs = Vec::new();
    if path.is_empty() {
        return Err(bad("empty"));
    }
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(bad(&format!("`{part}` is not a key")));
        }
        segs.push(Seg::Key(key));
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| bad("missing `]`"))?;
            if !rest.starts_with('[') {
                return Err(bad(&format!("unexpected `{rest}`")));
            }
            let idx: usize = rest[1..close]
                .parse()
                .map_err(|_| bad(&format!("`{}` is not an index", &rest[1..close])))?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
        }
    }
    Ok(segs)
}

/// The key of a template table that takes any key (`solver.ipopt`, `solver.warm_ipopt`): no
/// path can name it, since [`parse_path`] takes letters, digits, `_` and `-` only.
const ANY_KEY: &str = "*";

/// A document holding every key the schema knows, used to reject unknown paths in [`set_path`]:
/// the lab scenario with every optional key present, and one obstacle holding the keys of all
/// four motions.
fn schema_template() -> toml::Value {
    let mut s = Scenario::lab();
    s.uav.waypoints = vec![[0.0; 3]];
    s.bounds.initial_speed = Some([0.0; 3]);
    s.experiment.manoeuvre_reaction_s = Some(0.0);
    // The raw Ipopt tables take any option name: `ANY_KEY` stands for every key of them.
    for table in [&mut s.solver.ipopt, &mut s.solver.warm_ipopt] {
        table.insert(ANY_KEY.into(), IpoptValue::Str(String::new()));
    }
    let motions = [
        ObstacleMotion::Static { position: [0.0; 3] },
        ObstacleMotion::Line {
            position: [0.0; 3],
            velocity: [0.0; 3],
        },
        ObstacleMotion::Circle {
            center: [0.0; 3],
            circle_radius: 0.0,
            angular_speed: 0.0,
            phase: 0.0,
        },
        ObstacleMotion::Waypoints {
            points: vec![[0.0; 3]],
            speed: 0.0,
            cyclic: false,
        },
    ];
    let mut union = toml::Table::new();
    for motion in motions {
        let spec = ObstacleSpec {
            radius: 0.0,
            motion,
        };
        if let Ok(toml::Value::Table(t)) = toml::Value::try_from(&spec) {
            union.extend(t);
        }
    }
    s.obstacles.clear();
    let mut doc =
        toml::Value::try_from(&s).unwrap_or_else(|_| toml::Value::Table(toml::Table::new()));
    if let Some(t) = doc.as_table_mut() {
        t.insert(
            "obstacles".into(),
            toml::Value::Array(vec![toml::Value::Table(union)]),
        );
    }
    doc
}

/// Sets the field at `path` in a scenario document, for batch sweeps. Paths are keys separated by
/// `.` with array indices in brackets: `obstacles[0].angular_speed`, `experiment.latency_s`,
/// `uav.start[2]`, `uav.waypoints` (a whole array), `transcription.constraint`. Missing tables and
/// optional keys are created; an index equal to an array's length appends.
///
/// The value's type is not checked here: [`Scenario::from_toml_value`] checks it (and every other
/// rule) afterwards.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming `path` if it is malformed, names a key the schema does not
/// have (checked per position; obstacles accept the keys of every motion, the motion itself is
/// checked when deserializing), indexes past an array's end, or goes through a value that is not a
/// table/array.
pub fn set_path(
    doc: &mut toml::Value,
    path: &str,
    value: toml::Value,
) -> Result<(), ScenarioError> {
    let segs = parse_path(path)?;
    let template = schema_template();
    let mut tmpl: Option<&toml::Value> = Some(&template);
    let mut cur = doc;
    let mut walked = String::new();
    let last = segs.len() - 1;
    for (n, seg) in segs.iter().enumerate() {
        match *seg {
            Seg::Key(key) => {
                let t_child = tmpl
                    .and_then(|t| t.as_table())
                    .and_then(|t| t.get(key).or_else(|| t.get(ANY_KEY)));
                if t_child.is_none() {
                    let place = if walked.is_empty() {
                        "the scenario".to_string()
                    } else {
                        format!("`{walked}`")
                    };
                    return Err(ScenarioError::invalid(
                        path,
                        format!("unknown field `{key}` in {place}"),
                    ));
                }
                tmpl = t_child;
                let table = cur.as_table_mut().ok_or_else(|| {
                    ScenarioError::invalid(path, format!("`{walked}` is not a table"))
                })?;
                if n == last {
                    table.insert(key.to_string(), value);
                    return Ok(());
                }
                if !table.contains_key(key) {
                    match t_child {
                        Some(toml::Value::Table(_)) => {
                            table.insert(key.to_string(), toml::Value::Table(toml::Table::new()));
                        }
                        _ => {
                            return Err(ScenarioError::invalid(
                                path,
                                format!(
                                "cannot set an element of `{walked}{}{key}`, which is not present",
                                if walked.is_empty() { "" } else { "." }
                            ),
                            ))
                        }
                    }
                }
                if !walked.is_empty() {
                    walked.push('.');
                }
                walked.push_str(key);
                cur = table.get_mut(key).ok_or_else(|| {
                    ScenarioError::invalid(path, format!("`{walked}` is missing"))
                })?;
            }
            Seg::Index(i) => {
                tmpl = match tmpl {
                    Some(toml::Value::Array(a)) => a.first(),
                    _ => None,
                };
                if tmpl.is_none() {
                    return Err(ScenarioError::invalid(
                        path,
                        format!("`{walked}` is not an array"),
                    ));
                }
                let arr = cur.as_array_mut().ok_or_else(|| {
                    ScenarioError::invalid(path, format!("`{walked}` is not an array"))
                })?;
                let len = arr.len();
                if n == last {
                    if i < len {
                        arr[i] = value;
                    } else if i == len {
                        arr.push(value);
                    } else {
                        return Err(ScenarioError::invalid(
                            path,
                            format!("index {i} past the end of `{walked}` (length {len})"),
                        ));
                    }
                    return Ok(());
                }
                walked.push_str(&format!("[{i}]"));
                cur = arr.get_mut(i).ok_or_else(|| {
                    ScenarioError::invalid(path, format!("index {i} past the end (length {len})"))
                })?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::constraints::ConstraintVariant;

    fn f(v: f64) -> toml::Value {
        toml::Value::Float(v)
    }

    #[test]
    fn set_path_overrides_and_rejects_unknown_paths() {
        let mut doc = Scenario::lab().to_toml_value().unwrap();
        set_path(&mut doc, "obstacles[0].angular_speed", f(-0.5)).unwrap();
        set_path(&mut doc, "experiment.latency_s", f(0.2)).unwrap();
        set_path(&mut doc, "uav.start[2]", f(0.6)).unwrap();
        set_path(
            &mut doc,
            "transcription.constraint",
            toml::Value::String("paper-squared".into()),
        )
        .unwrap();
        set_path(
            &mut doc,
            "uav.waypoints[0]",
            toml::Value::Array(vec![f(1.5), f(-1.5), f(0.75)]),
        )
        .unwrap();
        set_path(&mut doc, "experiment.seed", toml::Value::Integer(7)).unwrap();
        let s = Scenario::from_toml_value(doc.clone()).unwrap();
        assert_eq!(s.obstacles[0].turn_rate(), -0.5);
        assert_eq!(s.experiment.latency_s, 0.2);
        assert_eq!(s.uav.start, [-1.5, -1.5, 0.6]);
        assert_eq!(s.transcription.constraint, ConstraintVariant::PaperSquared);
        assert_eq!(s.uav.waypoints, vec![[1.5, -1.5, 0.75]]);
        assert_eq!(s.experiment.seed, 7);

        for (path, what) in [
            ("experiment.latency", "ok"),
            ("experiment.latncy_s", "latncy_s"),
            ("obstacles[0].angular_sped", "angular_sped"),
            ("uav.start.x", "unknown field `x` in `uav.start`"),
            ("uav.start[3]", "ok"),
            ("uav.start[4]", "past the end"),
            ("obstacles[3].radius", "past the end"),
            ("solvr.tolerance", "solvr"),
            ("experiment", "ok"),
            ("", "malformed"),
            ("uav..start", "malformed"),
            ("uav.start[x]", "malformed"),
            ("uav.start[1", "malformed"),
            ("name[0]", "not an array"),
        ] {
            let mut d = doc.clone();
            let r = set_path(&mut d, path, f(1.0));
            if what == "ok" {
                // structurally fine; the value's type is then checked on deserialization
                assert!(r.is_ok(), "{path}: {r:?}");
                assert!(Scenario::from_toml_value(d).is_err(), "{path}");
                continue;
            }
            match r {
                Err(ScenarioError::Invalid { field, reason }) => {
                    assert_eq!(field, path);
                    assert!(reason.contains(what), "{path}: {reason}");
                }
                other => panic!("{path}: expected Invalid, got {other:?}"),
            }
        }
        // a key of another motion passes the path check but not the schema
        let mut d = doc.clone();
        set_path(&mut d, "obstacles[0].speed", f(1.0)).unwrap();
        assert!(matches!(
            Scenario::from_toml_value(d),
            Err(ScenarioError::Parse(_))
        ));
        // missing optional tables and keys are created
        let mut d: toml::Value = toml::from_str(
            "name = \"m\"\n[uav]\nstart = [0.0, 0.0, 1.0]\ngoal = [1.0, 0.0, 1.0]\n[bounds]\n\
             position_lower = [-1.0, -1.0, 0.0]\nposition_upper = [2.0, 1.0, 2.0]\n\
             velocity_lower = [-1.0, -1.0, -1.0]\nvelocity_upper = [1.0, 1.0, 1.0]\n",
        )
        .unwrap();
        set_path(&mut d, "experiment.duration_s", f(20.0)).unwrap();
        set_path(
            &mut d,
            "bounds.initial_speed",
            toml::Value::Array(vec![f(0.1); 3]),
        )
        .unwrap();
        let err = set_path(&mut d, "uav.waypoints[1]", f(1.0)).unwrap_err();
        assert!(matches!(err, ScenarioError::Invalid { .. }));
        let s = Scenario::from_toml_value(d).unwrap();
        assert_eq!(s.experiment.duration_s, 20.0);
        assert_eq!(s.bounds.initial_speed, Some([0.1; 3]));
    }

    #[test]
    fn the_raw_ipopt_tables_take_any_option_name() {
        let mut doc = Scenario::lab().to_toml_value().unwrap();
        // Neither table is in the lab's document: both are made on the way.
        set_path(
            &mut doc,
            "solver.warm_ipopt.max_iter",
            toml::Value::Integer(5),
        )
        .unwrap();
        set_path(
            &mut doc,
            "solver.ipopt.mu_strategy",
            toml::Value::String("adaptive".into()),
        )
        .unwrap();
        let s = Scenario::from_toml_value(doc.clone()).unwrap();
        assert_eq!(s.solver.warm_ipopt.len(), 1);
        assert_eq!(
            s.solver_config().warm_options.get("max_iter"),
            Some(&ipopt::OptionValue::Int(5))
        );
        assert_eq!(
            s.solver_config().extra_options.get("mu_strategy"),
            Some(&ipopt::OptionValue::Str("adaptive".into()))
        );
        // Any name passes the path check; Ipopt refuses an unknown one when the scenario loads.
        set_path(&mut doc, "solver.ipopt.no_such_option", f(1.0)).unwrap();
        match Scenario::from_toml_value(doc.clone()) {
            Err(ScenarioError::Invalid { field, .. }) => {
                assert_eq!(field, "solver.ipopt.no_such_option")
            }
            other => panic!("expected Invalid, got {other:?}"),
        }
        // Only those two tables take any key, and no deeper path goes through them.
        for path in [
            "solver.no_such",
            "solver.ipopt.tol.x",
            "transcription.ipopt",
        ] {
            let err = set_path(&mut doc.clone(), path, f(1.0)).unwrap_err();
            assert!(matches!(err, ScenarioError::Invalid { .. }), "{path}");
        }
    }
}
