//! Property tests of the scenario parser and its validation (issue 15): generated and mutated
//! scenarios, hostile in every numeric field, in types, lengths, keys and names, must never
//! panic; they either load, and then satisfy the invariants the planner relies on (checked here
//! independently of `Scenario::validate`) and survive a round trip through TOML, or fail with a
//! message that names the field (or, for TOML syntax, the line).
//!
//! The short run is part of `cargo test`; `scripts/fuzz` runs many more cases
//! (`UAVTRAJ_FUZZ_CASES`, see docs/fuzzing.md).

#[path = "../../../tests/support/fuzz.rs"]
mod fuzz;

use fuzz::{
    apply, config, edit, hostile_f64, hostile_string, invariants, known_field, node, path_string,
    Edit, Seg,
};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use sim::scenario::{
    Bounds, Experiment, ObstacleMotion, ObstacleSpec, Scenario, ScenarioError, SolverSettings,
    TranscriptionSettings, Uav,
};
use std::path::Path;
use std::sync::OnceLock;

/// Cases per property in the short run (`scripts/test`).
const SHORT_RUN_CASES: u32 = 200;

/// The scenario files of `scenarios/` (not the batch SPECs), name and text.
fn files() -> &'static [(String, String)] {
    static FILES: OnceLock<Vec<(String, String)>> = OnceLock::new();
    FILES.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
        let mut v: Vec<(String, String)> = std::fs::read_dir(&dir)
            .expect("the scenarios folder")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter_map(|p| {
                let name = p.file_name()?.to_str()?.to_string();
                (name.ends_with(".toml") && !name.ends_with(".batch.toml"))
                    .then(|| std::fs::read_to_string(&p).ok().map(|t| (name, t)))
                    .flatten()
            })
            .collect();
        v.sort();
        assert!(v.len() >= 5, "expected the scenario files, found {v:?}");
        v
    })
}

fn doc_of(text: &str) -> toml::Value {
    toml::Value::Table(toml::from_str(text).expect("a scenario file parses as TOML"))
}

/// Checks one load: a loaded scenario satisfies the invariants and round-trips through TOML
/// text and the document tree; an error names a field of the schema (validation) or a place
/// (TOML: line, or the key path). Returns the scenario if it loaded.
fn check_load(
    r: &Result<Scenario, ScenarioError>,
    input: &str,
) -> Result<Option<Scenario>, TestCaseError> {
    match r {
        Ok(s) => {
            if let Err(why) = invariants(s) {
                return Err(TestCaseError::fail(format!(
                    "accepted a scenario that breaks an invariant: {why}\ninput:\n{input}"
                )));
            }
            let text = s
                .to_toml_string()
                .map_err(|e| TestCaseError::fail(format!("cannot write it back: {e}")))?;
            let back = Scenario::from_toml_str(&text);
            prop_assert!(
                matches!(&back, Ok(b) if b == s),
                "text round trip changed it: {back:?}\nwritten:\n{text}"
            );
            let value = s
                .to_toml_value()
                .map_err(|e| TestCaseError::fail(format!("cannot write it back: {e}")))?;
            let back = Scenario::from_toml_value(value);
            prop_assert!(
                matches!(&back, Ok(b) if b == s),
                "document round trip changed it: {back:?}"
            );
            Ok(Some(s.clone()))
        }
        Err(e @ ScenarioError::Invalid { field, reason }) => {
            prop_assert!(
                known_field(field),
                "the error names `{field}`, not a field of the schema: {e}\ninput:\n{input}"
            );
            prop_assert!(!reason.is_empty(), "no reason: {e}");
            prop_assert!(e.to_string().contains(field.as_str()));
            Ok(None)
        }
        Err(e @ ScenarioError::Parse(_)) => {
            let msg = e.to_string();
            prop_assert!(
                msg.contains("line") || names_a_field(&msg),
                "a parse error without a place: {msg}\ninput:\n{input}"
            );
            Ok(None)
        }
        Err(e) => Err(TestCaseError::fail(format!(
            "unexpected error kind from text: {e}"
        ))),
    }
}

/// Whether a message names, in backticks, a field path or a key of the schema.
fn names_a_field(msg: &str) -> bool {
    // Any text between two backticks (a quoted value may hold a backtick itself).
    let ticks: Vec<usize> = msg.match_indices('`').map(|(i, _)| i).collect();
    ticks.iter().enumerate().any(|(n, &i)| {
        ticks[n + 1..].iter().any(|&j| {
            let s = &msg[i + 1..j];
            known_field(s) || fuzz::schema_key(s)
        })
    })
}

/// Loads a document both as text and as a tree; both must agree.
fn check_doc(doc: &toml::Value) -> Result<(Option<Scenario>, String), TestCaseError> {
    let text = match toml::to_string(doc) {
        Ok(t) => t,
        // (a document toml cannot write, e.g. a table after a plain value in an array)
        Err(_) => return Err(TestCaseError::reject("not writable as TOML")),
    };
    let from_text = Scenario::from_toml_str(&text);
    let a = check_load(&from_text, &text)?;
    let from_doc = Scenario::from_toml_value(doc.clone());
    let b = check_load(&from_doc, &text)?;
    prop_assert_eq!(
        &a,
        &b,
        "text and document loads disagree:\ntext: {:?}\ndoc: {:?}\ninput:\n{}",
        from_text.as_ref().err().map(|e| e.to_string()),
        from_doc.as_ref().err().map(|e| e.to_string()),
        text
    );
    let msg = from_text.err().map(|e| e.to_string()).unwrap_or_default();
    Ok((a, msg))
}

/// What an error after a single edit at `at` must mention: the path or one of its prefixes that
/// names a field (at least two steps, or a top-level key), or the bare key (TOML's own
/// messages show the line, `unknown field `x``).
fn mentions_edit(msg: &str, at: &[Seg]) -> bool {
    let mut names: Vec<String> = Vec::new();
    for n in 1..=at.len() {
        if n >= 2 || at.len() == 1 {
            names.push(path_string(&at[..n]));
        }
    }
    if let Some(k) = at.iter().rev().find_map(|s| match s {
        Seg::Key(k) => Some(k.clone()),
        Seg::Index(_) => None,
    }) {
        names.push(k);
    }
    // "the position box (bounds.position_lower/upper)" names both corners
    let pairs: Vec<String> = names
        .iter()
        .filter(|n| n.contains("_upper"))
        .map(|n| n.replace("_upper", "_lower/upper"))
        .collect();
    names.extend(pairs);
    names.iter().any(|n| msg.contains(n.as_str()))
}

/// Checks a document after `edits`: every load property, and with a single edit of a valid
/// base, that an error names what was edited — exactly the edited path when a finite number became non-finite.
fn check_edited(base: &toml::Value, edits: &[Edit]) -> Result<(), TestCaseError> {
    let mut doc = base.clone();
    let touched: Vec<Option<Vec<Seg>>> = edits.iter().map(|e| apply(&mut doc, e)).collect();
    let (loaded, msg) = check_doc(&doc)?;
    // What a single edit must be named by holds when the base itself is valid.
    if Scenario::from_toml_value(base.clone()).is_err() {
        return Ok(());
    }
    if let ([Edit::Replace(..)], [Some(at)]) = (edits, touched.as_slice()) {
        let was_float = node(base, at).is_some_and(|v| v.is_float());
        let now = node(&doc, at).and_then(|v| v.as_float());
        if let (true, Some(x)) = (was_float, now) {
            if !x.is_finite() {
                let r = Scenario::from_toml_value(doc.clone());
                let want = path_string(at);
                prop_assert!(
                    matches!(&r, Err(ScenarioError::Invalid { field, .. }) if *field == want),
                    "{want} = {x}: expected an error naming `{want}`, got {r:?}"
                );
            }
        }
    }
    if let ([_], [Some(at)], None) = (edits, touched.as_slice(), &loaded) {
        // A table put in place may be refused for a key of its own ("unknown field `x`").
        let inner = node(&doc, at)
            .and_then(|v| v.as_table())
            .is_some_and(|t| t.keys().any(|k| msg.contains(&format!("`{k}`"))));
        prop_assert!(
            inner || mentions_edit(&msg, at),
            "after editing `{}` the error does not mention it: {msg}",
            path_string(at)
        );
    }
    Ok(())
}

// ---- generated scenarios --------------------------------------------------------------------

/// A point of the box `[l, u]` at fractions `f`.
fn lerp(l: [f64; 3], u: [f64; 3], f: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|a| l[a] + (u[a] - l[a]) * f[a])
}

fn frac3() -> impl Strategy<Value = [f64; 3]> {
    [0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64]
}

#[derive(Debug, Clone)]
enum MotionKind {
    Static,
    Line([f64; 3]),
    Circle(f64, f64, f64),
    Waypoints(Vec<[f64; 3]>, f64, bool),
}

fn obstacle() -> impl Strategy<Value = (f64, [f64; 3], MotionKind)> {
    let motion = prop_oneof![
        Just(MotionKind::Static),
        [-1.0..1.0f64, -1.0..1.0f64, -0.2..0.2f64].prop_map(MotionKind::Line),
        (0.0..1.0f64, -2.0..2.0f64, 0.0..6.3f64).prop_map(|(r, w, p)| MotionKind::Circle(r, w, p)),
        (
            prop::collection::vec(frac3(), 1..4),
            0.05..1.0f64,
            any::<bool>()
        )
            .prop_map(|(p, s, c)| MotionKind::Waypoints(p, s, c)),
    ];
    (0.05..1.0f64, frac3(), motion)
}

/// A scenario of plausible random values (often invalid: a goal inside an obstacle, a leg without
/// speed), with every length multiplied by `scale` (tiny, huge, subnormal).
fn generated_scenario() -> impl Strategy<Value = Scenario> {
    let boxes = (
        (0.5..4.0f64, -1.0..1.0f64, 0.05..2.0f64),
        prop::option::of((-0.5..0.5f64, -0.5..0.5f64)),
        [-1.0..=0.0f64, -1.0..=0.0f64, -1.0..=0.0f64],
        [0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64],
        prop::option::of([0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64]),
    );
    let route = (frac3(), frac3(), prop::collection::vec(frac3(), 0..3));
    let settings = (
        2usize..40,
        prop::sample::select(vec![0.5, 1.0, 5.0, 150.0]),
        prop::sample::select(vec![10.0, 60.0, 1000.0]),
        [0.0..1.0f64, 0.0..1.0f64, 0.0..0.2f64],
        prop::collection::vec(obstacle(), 0..4),
    );
    let scale = prop_oneof![
        6 => Just(1.0),
        1 => prop::sample::select(vec![
            1e-3, 1e3, 1e100, 1e300, 1e307, 5e307, 8e307, 1e-300, 1e-310, 5e-324, -1.0,
        ]),
        1 => hostile_f64(),
    ];
    (boxes, route, settings, scale).prop_map(|(boxes, route, settings, scale)| {
        let ((half, zc, zh), ctrl, vl, vu, init) = boxes;
        let pl = [-half, -half, zc - zh];
        let pu = [half, half, zc + zh];
        let (cl, cu) = match ctrl {
            None => (pl, pu),
            Some((a, b)) => (pl.map(|x| x + a), pu.map(|x| x + b)),
        };
        let (fs, fg, fw) = route;
        let (nodes, duration, rate, noise, obstacles) = settings;
        let s = |v: [f64; 3]| v.map(|x| x * scale);
        let obstacles = obstacles
            .into_iter()
            .map(|(radius, at, m)| {
                let p = s(lerp(pl, pu, at));
                let motion = match m {
                    MotionKind::Static => ObstacleMotion::Static { position: p },
                    MotionKind::Line(v) => ObstacleMotion::Line {
                        position: p,
                        velocity: v,
                    },
                    MotionKind::Circle(r, w, ph) => ObstacleMotion::Circle {
                        center: p,
                        circle_radius: r * scale,
                        angular_speed: w,
                        phase: ph,
                    },
                    MotionKind::Waypoints(pts, speed, cyclic) => ObstacleMotion::Waypoints {
                        points: std::iter::once(p)
                            .chain(pts.into_iter().map(|f| s(lerp(pl, pu, f))))
                            .collect(),
                        speed,
                        cyclic,
                    },
                };
                ObstacleSpec {
                    radius: radius * scale,
                    motion,
                }
            })
            .collect();
        Scenario {
            name: "generated".into(),
            uav: Uav {
                start: s(lerp(pl, pu, fs)),
                goal: s(lerp(pl, pu, fg)),
                waypoints: fw.into_iter().map(|f| s(lerp(pl, pu, f))).collect(),
                gains: [1.0, 1.0, 1.0],
                start_velocity: [0.0; 3],
            },
            bounds: Bounds {
                position_lower: s(pl),
                position_upper: s(pu),
                control_lower: s(cl),
                control_upper: s(cu),
                velocity_lower: vl,
                velocity_upper: vu,
                initial_speed: init,
            },
            obstacles,
            transcription: TranscriptionSettings {
                nodes,
                ..TranscriptionSettings::default()
            },
            solver: SolverSettings::default(),
            experiment: Experiment {
                duration_s: duration,
                control_rate_hz: rate,
                position_noise_m: noise[2],
                ..Experiment::default()
            },
        }
    })
}

/// One edit of a file's text.
#[derive(Debug, Clone)]
enum TextEdit {
    DeleteLine(prop::sample::Index),
    DuplicateLine(prop::sample::Index),
    /// Replace the value of a `key = value` line.
    ReplaceValue(prop::sample::Index, String),
    /// Insert text at a character.
    Insert(prop::sample::Index, String),
    /// Cut the text at a character.
    Truncate(prop::sample::Index),
    /// Append a copy of a `[table]` or `[[array]]` section.
    DuplicateTable(prop::sample::Index),
}

fn text_edit() -> impl Strategy<Value = TextEdit> {
    let token = prop_oneof![
        prop::sample::select(vec![
            "nan",
            "+nan",
            "-nan",
            "inf",
            "+inf",
            "-inf",
            "1e309",
            "-1e309",
            "1e308",
            "5e-324",
            "-0.0",
            "0",
            "-1",
            "1_000",
            "0x10",
            "0o7",
            "0b1",
            "9223372036854775807",
            "9223372036854775808",
            "-9223372036854775809",
            "true",
            "\"\"",
            "\"../../x\"",
            "[]",
            "[1.0]",
            "[1.0, 2.0]",
            "[1.0, 2.0, 3.0, 4.0]",
            "[1.0, \"x\", 3.0]",
            "[nan, 0.0, 0.0]",
            "[[1.0, 2.0, 3.0]]",
            "{}",
            "{ a = 1 }",
            "1979-05-27",
            "'''x'''",
            "",
            "=",
            "[",
        ])
        .prop_map(String::from),
        ".{0,12}",
    ];
    prop_oneof![
        1 => any::<prop::sample::Index>().prop_map(TextEdit::DeleteLine),
        1 => any::<prop::sample::Index>().prop_map(TextEdit::DuplicateLine),
        3 => (any::<prop::sample::Index>(), token.clone())
            .prop_map(|(i, t)| TextEdit::ReplaceValue(i, t)),
        1 => (any::<prop::sample::Index>(), token).prop_map(|(i, t)| TextEdit::Insert(i, t)),
        1 => any::<prop::sample::Index>().prop_map(TextEdit::Truncate),
        1 => any::<prop::sample::Index>().prop_map(TextEdit::DuplicateTable),
    ]
}

fn apply_text(text: &str, e: &TextEdit) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let join = |v: Vec<String>| v.join("\n") + "\n";
    let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    if lines.is_empty() {
        return text.to_string();
    }
    match e {
        TextEdit::DeleteLine(i) => {
            let mut v = own(&lines);
            v.remove(i.index(v.len()));
            join(v)
        }
        TextEdit::DuplicateLine(i) => {
            let mut v = own(&lines);
            let k = i.index(v.len());
            v.insert(k, v[k].clone());
            join(v)
        }
        TextEdit::ReplaceValue(i, t) => {
            let assignments: Vec<usize> = (0..lines.len())
                .filter(|&k| !lines[k].trim_start().starts_with('#') && lines[k].contains('='))
                .collect();
            let mut v = own(&lines);
            if let Some(&k) = assignments.get(i.index(assignments.len().max(1))) {
                let key = v[k].split('=').next().unwrap_or("").to_string();
                v[k] = format!("{key}= {t}");
            }
            join(v)
        }
        TextEdit::Insert(i, t) => {
            let chars: Vec<char> = text.chars().collect();
            let k = i.index(chars.len() + 1);
            let mut s: String = chars[..k].iter().collect();
            s.push_str(t);
            s.extend(&chars[k..]);
            s
        }
        TextEdit::Truncate(i) => {
            let chars: Vec<char> = text.chars().collect();
            chars[..i.index(chars.len() + 1)].iter().collect()
        }
        TextEdit::DuplicateTable(i) => {
            let headers: Vec<usize> = (0..lines.len())
                .filter(|&k| lines[k].starts_with('['))
                .collect();
            if headers.is_empty() {
                return text.to_string();
            }
            let h = i.index(headers.len());
            let end = headers.get(h + 1).copied().unwrap_or(lines.len());
            let mut v = own(&lines);
            v.extend(own(&lines[headers[h]..end]));
            join(v)
        }
    }
}

// ---- the properties -------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(SHORT_RUN_CASES))]

    /// (b) The scenario files (and the built-in lab) with 0–4 edits of their document: values
    /// replaced (hostile numbers, wrong types, wrong lengths), keys deleted, schema keys set,
    /// unknown keys inserted, obstacles and array elements duplicated.
    #[test]
    fn edited_scenario_files(
        file in any::<prop::sample::Index>(),
        edits in prop::collection::vec(edit(), 0..5),
    ) {
        let files = files();
        let (_, text) = &files[file.index(files.len())];
        check_edited(&doc_of(text), &edits)?;
    }

    /// (b) A single edit of a scenario file: an error names what was edited, and a finite
    /// number made NaN or infinite is refused by its exact path.
    #[test]
    fn one_edit_is_named(file in any::<prop::sample::Index>(), e in edit()) {
        let files = files();
        let (_, text) = &files[file.index(files.len())];
        check_edited(&doc_of(text), std::slice::from_ref(&e))?;
    }

    /// (b) The files' text with edits: lines deleted or duplicated, values replaced by hostile
    /// tokens, text inserted or cut, tables duplicated.
    #[test]
    fn edited_scenario_text(
        file in any::<prop::sample::Index>(),
        edits in prop::collection::vec(text_edit(), 1..4),
    ) {
        let files = files();
        let (_, text) = &files[file.index(files.len())];
        let mut t = text.clone();
        for e in &edits {
            t = apply_text(&t, e);
        }
        check_load(&Scenario::from_toml_str(&t), &t)?;
    }

    /// (a) Structurally valid scenarios of random values at any scale, then 0–2 hostile edits.
    #[test]
    fn generated_scenarios(
        s in generated_scenario(),
        edits in prop::collection::vec(edit(), 0..3),
    ) {
        let doc = match s.to_toml_value() {
            Ok(d) => d,
            Err(e) => return Err(TestCaseError::fail(format!("cannot write {s:?}: {e}"))),
        };
        check_edited(&doc, &edits)?;
    }

    /// `name` is free text: any string (separators, `..`, NUL, newlines) loads unchanged and
    /// survives the round trip.
    #[test]
    fn names_are_free_text(name in hostile_string()) {
        let mut doc = Scenario::lab().to_toml_value().expect("lab as TOML");
        if let Some(t) = doc.as_table_mut() {
            t.insert("name".into(), toml::Value::String(name.clone()));
        }
        let (loaded, msg) = check_doc(&doc)?;
        let s = loaded.ok_or_else(|| TestCaseError::fail(format!("name {name:?} refused: {msg}")))?;
        prop_assert_eq!(s.name, name);
    }
}

// ---- regressions: the bugs these properties found -------------------------------------------

/// The lab file with the line `key = …` (first match) replaced by `line` (`None`: removed).
fn lab_with(key: &str, line: Option<&str>) -> String {
    let lab = &files()
        .iter()
        .find(|(n, _)| n == "lab.toml")
        .expect("lab.toml")
        .1;
    let mut done = false;
    let mut out = String::new();
    for l in lab.lines() {
        if !done && l.starts_with(&format!("{key} =")) {
            done = true;
            if let Some(line) = line {
                out.push_str(line);
                out.push('\n');
            }
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    assert!(done, "no `{key} =` line in lab.toml");
    out
}

fn parse_message(text: &str) -> String {
    match Scenario::from_toml_str(text) {
        Err(e @ ScenarioError::Parse(_)) => e.to_string(),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

/// A leg from x = −9e307 to x = +9e307 inside a box of ±1e308 was accepted: its length
/// overflows to infinity (and so would the initial guess's time).
#[test]
fn regression_a_leg_whose_length_overflows_is_refused() {
    let mut s = Scenario::lab();
    s.bounds.position_lower[0] = -1e308;
    s.bounds.position_upper[0] = 1e308;
    s.bounds.control_lower[0] = -1e308;
    s.bounds.control_upper[0] = 1e308;
    s.uav.start[0] = -9e307;
    s.uav.goal[0] = 9e307;
    match s.validate() {
        Err(ScenarioError::Invalid { field, reason }) => {
            assert_eq!(field, "uav.goal");
            assert!(reason.contains("not a finite number"), "{reason}");
        }
        other => panic!("expected the goal to be refused, got {other:?}"),
    }
    // (‖d‖ squares the components: legs above about 1.3e154 m overflow.) 1e150 m is finite.
    s.uav.start[0] = 0.0;
    s.uav.goal[0] = 1e150;
    s.validate().expect("a leg of 1e150 m");
    s.uav.goal[0] = 1e155;
    assert!(s.validate().is_err(), "a leg of 1e155 m");
}

/// A wrong type inside an obstacle (the motion is a flattened enum) gave "invalid type:
/// sequence, expected f64" at `[[obstacles]]`, naming neither the key nor the obstacle.
#[test]
fn regression_a_wrong_type_in_an_obstacle_is_named() {
    for (key, line, field) in [
        (
            "circle_radius",
            "circle_radius = []",
            "obstacles[0].circle_radius",
        ),
        ("radius", "radius = \"0.5\"", "obstacles[0].radius"),
        ("phase", "phase = true", "obstacles[0].phase"),
        ("center", "center = 0.0", "obstacles[0].center"),
    ] {
        let msg = parse_message(&lab_with(key, Some(line)));
        assert!(msg.contains(field), "{line}: {msg}");
    }
}

/// An obstacle without `motion` was refused with "missing field `radius`" (it has one).
#[test]
fn regression_a_missing_motion_is_named() {
    let msg = parse_message(&lab_with("motion", None));
    assert!(
        msg.contains("obstacles[0].motion") && msg.contains("missing"),
        "{msg}"
    );
    assert!(!msg.contains("radius"), "{msg}");
}

/// `motion = ""` gave "unknown variant ``" without the field.
#[test]
fn regression_an_unknown_motion_is_named() {
    for m in ["\"\"", "\"Circle\"", "\"orbit\""] {
        let msg = parse_message(&lab_with("motion", Some(&format!("motion = {m}"))));
        assert!(msg.contains("obstacles[0].motion"), "{m}: {msg}");
    }
    let msg = parse_message(&lab_with("motion", Some("motion = 3")));
    assert!(msg.contains("obstacles[0].motion"), "{msg}");
}

/// `solver.max_time_s = 1e308` was accepted, and the real-time loops (`uavtraj run --realtime`,
/// `uavtraj_loop_start`) panicked turning it into a `Duration` (at most ~1.8e19 s).
#[test]
fn regression_a_solve_time_cap_beyond_a_duration_is_refused() {
    for x in ["1e308", "1e20", "2e6"] {
        let text = lab_with("max_time_s", Some(&format!("max_time_s = {x}")));
        match Scenario::from_toml_str(&text) {
            Err(ScenarioError::Invalid { field, .. }) => assert_eq!(field, "solver.max_time_s"),
            other => panic!("max_time_s = {x}: expected an error, got {other:?}"),
        }
    }
    let s = Scenario::from_toml_str(&lab_with("max_time_s", Some("max_time_s = 1e6")))
        .expect("a cap of 1e6 s");
    assert!(std::time::Duration::try_from_secs_f64(s.solver.max_time_s).is_ok());
}

/// A start too far outside the position box was refused with "the position box" and no field
/// of the box; the message now names it as the goal's does.
#[test]
fn regression_the_start_box_error_names_the_box() {
    let text = lab_with("position_lower", Some("position_lower = [1.0, -2.0, 0.5]"));
    match Scenario::from_toml_str(&text) {
        Err(e @ ScenarioError::Invalid { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("uav.start") && msg.contains("bounds.position_lower"),
                "{msg}"
            );
        }
        other => panic!("expected the start to be refused, got {other:?}"),
    }
}
