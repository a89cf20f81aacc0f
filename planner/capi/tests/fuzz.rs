//! Property test of the C entry points (issue 15), through the same `extern "C"` functions C
//! calls: random sequences of create, setters (NaN, ±inf, huge, negative radii, wrong counts,
//! NULL pointers wherever the header allows them), reads, solve modes, closed-loop calls and
//! frees. Every call must return a documented status code (never `PANIC`), leave a retrievable
//! message on error and none on success, write no output on error, and follow the header's rules
//! checked here from the header alone (a NULL handle is `NULL_POINTER`, a NaN argument is
//! `INVALID_ARGUMENT` naming it, a moved planner is `NOT_READY`, ...). Every buffer passed is
//! valid for the length the header says the call reads or writes. Solves are rare and capped.
//!
//! The short run is part of `cargo test`; `scripts/fuzz` runs many more cases
//! (`UAVTRAJ_FUZZ_CASES`, see docs/fuzzing.md).

#[path = "../../../tests/support/fuzz_config.rs"]
mod fuzz_config;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError};
use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};
use uavtraj::*;

/// Cases (call sequences) in the short run (`scripts/test`).
const SHORT_RUN_CASES: u32 = 60;

fn config() -> Config {
    fuzz_config::config(SHORT_RUN_CASES)
}

const LAB: &str = include_str!("../../../scenarios/lab.toml");
const TWO: &str = include_str!("../../../scenarios/two-obstacles.toml");
const WAYPOINTS: &str = include_str!("../../../scenarios/waypoints.toml");

/// The degree of every scenario the sequences create (small: solves stay cheap).
const DEGREE: usize = 6;

/// A scenario text made cheap to solve: degree 6, at most 150 iterations and 0.3 s per solve.
fn cheap(text: &str) -> String {
    let mut t = text.to_string();
    if !t.contains("[transcription]") {
        t.push_str("\n[transcription]\n");
    }
    t = t.replace("nodes = 16", "");
    t = t.replace(
        "[transcription]",
        &format!("[transcription]\nnodes = {DEGREE}"),
    );
    t = t.replace("max_iterations = 500", "");
    t = t.replace("max_time_s = 1.0", "");
    if !t.contains("[solver]") {
        t.push_str("\n[solver]\n");
    }
    t.replace(
        "[solver]",
        "[solver]\nmax_iterations = 150\nmax_time_s = 0.3",
    )
}

/// `[[obstacles]]` tables in a scenario text (the count a planner is built for).
fn obstacle_tables(text: &str) -> usize {
    text.lines().filter(|l| l.trim() == "[[obstacles]]").count()
}

fn hostile_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -2.5..2.5f64,
        1 => prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN,
            1e300,
            -1e300,
            0.0,
            -0.0,
            5e-324,
            -1.0,
            1e19,
        ]),
    ]
}

fn vec3() -> impl Strategy<Value = Option<[f64; 3]>> {
    prop_oneof![
        8 => [hostile_f64(), hostile_f64(), hostile_f64()].prop_map(Some),
        // in the boxes of the scenarios (x, y in [−2, 2], z in [0.5, 1])
        4 => [-2.0..2.0f64, -2.0..2.0f64, 0.5..1.0f64].prop_map(Some),
        1 => Just(None),
    ]
}

/// Which scenario text a create gets.
#[derive(Debug, Clone)]
enum Source {
    Lab,
    Two,
    Waypoints,
    /// The lab with one line replaced (`key = value`).
    Edited(&'static str, String),
    Garbage(Vec<u8>),
    Null,
}

fn source() -> impl Strategy<Value = Source> {
    let key = prop::sample::select(vec![
        "radius",
        "circle_radius",
        "angular_speed",
        "estimator_window_s",
        "apf_alpha",
        "control_rate_hz",
        "max_time_s",
        "goal",
        "start",
    ]);
    let value = prop_oneof![
        hostile_f64().prop_map(|x| format!("{x:?}").replace("NaN", "nan")),
        Just("1e308".to_string()),
        Just("1e20".to_string()),
        Just("[0.0, 0.0, 0.75]".to_string()),
        Just("[1.0, 1.0]".to_string()),
        Just("\"x\"".to_string()),
    ];
    prop_oneof![
        3 => Just(Source::Lab),
        1 => Just(Source::Two),
        1 => Just(Source::Waypoints),
        3 => (key, value).prop_map(|(k, v)| Source::Edited(k, v)),
        1 => prop::collection::vec(any::<u8>(), 0..40).prop_map(Source::Garbage),
        1 => Just(Source::Null),
    ]
}

fn source_text(s: &Source) -> Option<Vec<u8>> {
    Some(match s {
        Source::Lab => cheap(LAB).into_bytes(),
        Source::Two => cheap(TWO).into_bytes(),
        Source::Waypoints => cheap(WAYPOINTS).into_bytes(),
        Source::Edited(key, value) => {
            let lab = cheap(LAB);
            let mut out = String::new();
            let mut done = false;
            for l in lab.lines() {
                if !done && l.starts_with(&format!("{key} =")) {
                    done = true;
                    out.push_str(&format!("{key} = {value}\n"));
                } else {
                    out.push_str(l);
                    out.push('\n');
                }
            }
            out.into_bytes()
        }
        Source::Garbage(b) => b.iter().map(|&c| if c == 0 { b'x' } else { c }).collect(),
        Source::Null => return None,
    })
}

/// One call. Handles are picked from the live pool by index (or NULL).
#[derive(Debug, Clone)]
enum Op {
    Create(Source, bool),
    CreateFromFile(u8),
    SetStart(Option<prop::sample::Index>, Option<[f64; 3]>, f64),
    SetGoal(Option<prop::sample::Index>, Option<[f64; 3]>),
    SetObstacles {
        h: Option<prop::sample::Index>,
        count: usize,
        positions: Option<Vec<f64>>,
        velocities: Option<Vec<f64>>,
        radii: Option<Vec<f64>>,
        turn_rates: Option<Vec<f64>>,
    },
    Solve(Option<prop::sample::Index>, i32),
    Result(Option<prop::sample::Index>, bool),
    Clearance(Option<prop::sample::Index>, usize, bool),
    Sample(Option<prop::sample::Index>, Vec<f64>, [Option<usize>; 3]),
    Sizes(Option<prop::sample::Index>),
    Apf {
        x: Option<[f64; 3]>,
        u: Option<[f64; 3]>,
        obstacles: Vec<([f64; 3], f64)>,
        alpha: f64,
        eta: f64,
        bounds: Option<([f64; 3], [f64; 3])>,
        out: bool,
    },
    LoopStart(Option<prop::sample::Index>, bool),
    LoopSetGoal(Option<prop::sample::Index>, Option<[f64; 3]>),
    LoopSetRoute(
        Option<prop::sample::Index>,
        Option<[f64; 3]>,
        usize,
        Option<Vec<f64>>,
    ),
    LoopPush(
        Option<prop::sample::Index>,
        f64,
        Option<[f64; 3]>,
        usize,
        Vec<f64>,
        bool,
    ),
    LoopCommand(
        Option<prop::sample::Index>,
        f64,
        Option<[f64; 3]>,
        bool,
        bool,
    ),
    LoopStats(Option<prop::sample::Index>, bool),
    LoopStop(Option<prop::sample::Index>),
    FreeLoop(Option<prop::sample::Index>),
    Free(Option<prop::sample::Index>),
    ErrorCopy(usize),
    StatusName(i32),
}

fn handle() -> impl Strategy<Value = Option<prop::sample::Index>> {
    prop_oneof![9 => any::<prop::sample::Index>().prop_map(Some), 1 => Just(None)]
}

fn values(n: std::ops::Range<usize>) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(hostile_f64(), n)
}

fn op() -> impl Strategy<Value = Op> {
    let mode = prop_oneof![
        // real solves are rare: they cost up to the 0.3 s cap
        1 => 0i32..2,
        5 => prop::sample::select(vec![2, -1, 7, i32::MAX, i32::MIN]),
    ];
    let obstacles = (0usize..4).prop_flat_map(|count| {
        (
            Just(count),
            prop::option::weighted(0.9, values(3 * count..3 * count + 1)),
            prop::option::weighted(0.4, values(3 * count..3 * count + 1)),
            prop::option::weighted(
                0.9,
                prop::collection::vec(
                    prop_oneof![3 => 0.05..1.0f64, 1 => hostile_f64()],
                    count..count + 1,
                ),
            ),
            prop::option::weighted(0.3, values(count..count + 1)),
        )
    });
    let apf = (
        vec3(),
        vec3(),
        prop::collection::vec(
            ([hostile_f64(), hostile_f64(), hostile_f64()], hostile_f64()),
            0..3,
        ),
        prop_oneof![3 => Just(1.875), 1 => hostile_f64()],
        prop_oneof![3 => Just(0.029), 1 => hostile_f64()],
        prop::option::of((
            [hostile_f64(), hostile_f64(), hostile_f64()],
            [hostile_f64(), hostile_f64(), hostile_f64()],
        )),
        prop::bool::weighted(0.9),
    );
    let buffer = prop_oneof![2 => (0usize..12).prop_map(Some), 1 => Just(None)];
    prop_oneof![
        4 => (source(), prop::bool::weighted(0.95)).prop_map(|(s, o)| Op::Create(s, o)),
        1 => any::<u8>().prop_map(Op::CreateFromFile),
        3 => (handle(), vec3(), prop_oneof![4 => 0.0..10.0f64, 1 => hostile_f64()])
            .prop_map(|(h, p, t)| Op::SetStart(h, p, t)),
        3 => (handle(), vec3()).prop_map(|(h, g)| Op::SetGoal(h, g)),
        4 => (handle(), obstacles).prop_map(|(h, (count, positions, velocities, radii, turn_rates))| {
            Op::SetObstacles { h, count, positions, velocities, radii, turn_rates }
        }),
        2 => (handle(), mode).prop_map(|(h, m)| Op::Solve(h, m)),
        2 => (handle(), prop::bool::weighted(0.9)).prop_map(|(h, o)| Op::Result(h, o)),
        1 => (handle(), 0usize..4, prop::bool::weighted(0.9))
            .prop_map(|(h, l, o)| Op::Clearance(h, l, o)),
        2 => (handle(), values(0..4), [buffer.clone(), buffer.clone(), buffer])
            .prop_map(|(h, t, b)| Op::Sample(h, t, b)),
        1 => handle().prop_map(Op::Sizes),
        2 => apf.prop_map(|(x, u, obstacles, alpha, eta, bounds, out)| Op::Apf {
            x, u, obstacles, alpha, eta, bounds, out
        }),
        1 => (handle(), prop::bool::weighted(0.9)).prop_map(|(h, o)| Op::LoopStart(h, o)),
        1 => (handle(), vec3()).prop_map(|(h, g)| Op::LoopSetGoal(h, g)),
        1 => (handle(), vec3(), 0usize..4, prop::option::weighted(0.9, values(0..12)))
            .prop_map(|(h, g, c, w)| Op::LoopSetRoute(h, g, c, w)),
        2 => (handle(), prop_oneof![4 => 0.0..5.0f64, 1 => hostile_f64()], vec3(), 0usize..3,
              values(0..9), any::<bool>())
            .prop_map(|(h, t, x, c, p, v)| Op::LoopPush(h, t, x, c, p, v)),
        2 => (handle(), prop_oneof![4 => 0.0..5.0f64, 1 => hostile_f64()], vec3(),
              prop::bool::weighted(0.9), any::<bool>())
            .prop_map(|(h, t, x, o, hp)| Op::LoopCommand(h, t, x, o, hp)),
        1 => (handle(), prop::bool::weighted(0.9)).prop_map(|(h, o)| Op::LoopStats(h, o)),
        1 => handle().prop_map(Op::LoopStop),
        1 => handle().prop_map(Op::FreeLoop),
        2 => handle().prop_map(Op::Free),
        1 => (0usize..20).prop_map(Op::ErrorCopy),
        1 => any::<i32>().prop_map(Op::StatusName),
    ]
}

// ---- the model ----------------------------------------------------------------------------

struct Planner {
    ptr: *mut UavtrajPlanner,
    obstacles: usize,
    phases: usize,
    moved: bool,
    solved: bool,
}

struct Loop {
    ptr: *mut UavtrajLoop,
    obstacles: usize,
    observed: bool,
    last_t: Option<f64>,
    /// The `t` of the last command returned (commands must not go back in time).
    last_command_t: Option<f64>,
}

#[derive(Default)]
struct Pool {
    planners: Vec<Planner>,
    loops: Vec<Loop>,
}

impl Drop for Pool {
    fn drop(&mut self) {
        // SAFETY: every pointer in the pool is a live handle, freed once here.
        unsafe {
            for l in self.loops.drain(..) {
                uavtraj_loop_free(l.ptr);
            }
            for p in self.planners.drain(..) {
                uavtraj_planner_free(p.ptr);
            }
        }
    }
}

fn pick<T>(v: &[T], i: &Option<prop::sample::Index>) -> Option<usize> {
    match i {
        Some(i) if !v.is_empty() => Some(i.index(v.len())),
        _ => None,
    }
}

fn last_error() -> String {
    // SAFETY: never NULL, NUL-terminated.
    unsafe { CStr::from_ptr(uavtraj_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// What the header says a call returns, where that follows from one argument alone, and a word
/// its message must hold.
type Expect = Option<(UavtrajStatus, String)>;

fn null_arg(name: &str) -> Expect {
    Some((UavtrajStatus::NullPointer, format!("`{name}`")))
}

/// The first non-finite value of `v`, as the message names it (`name[i]`).
fn non_finite(v: &[f64], name: &str) -> Expect {
    v.iter()
        .position(|x| !x.is_finite())
        .map(|i| (UavtrajStatus::InvalidArgument, format!("{name}[{i}]")))
}

/// Checks the status of one call and its message.
fn check(op: &Op, status: UavtrajStatus, expect: &Expect) -> Result<(), TestCaseError> {
    let code = status as i32;
    prop_assert!(
        (0..=9).contains(&code),
        "{op:?}: status {code} is not documented"
    );
    prop_assert!(
        status != UavtrajStatus::Panic,
        "{op:?}: a panic reached the boundary: {}",
        last_error()
    );
    // SAFETY: a static string.
    let name = unsafe { CStr::from_ptr(uavtraj_status_name(code)) };
    prop_assert!(name.to_bytes().starts_with(b"UAVTRAJ_STATUS_"));
    prop_assert!(name.to_bytes() != b"UAVTRAJ_STATUS_UNKNOWN");
    let msg = last_error();
    // SAFETY: NULL with length 0 asks for the length.
    let n = unsafe { uavtraj_last_error_message(null_mut(), 0) };
    prop_assert_eq!(n, msg.len());
    if status == UavtrajStatus::Ok {
        prop_assert!(msg.is_empty(), "{op:?}: OK with a message: {msg}");
    } else {
        prop_assert!(!msg.is_empty(), "{op:?}: {status:?} without a message");
    }
    if let Some((want, word)) = expect {
        prop_assert_eq!(status, *want, "{:?}: {}", op, msg);
        prop_assert!(
            msg.contains(word.as_str()),
            "{op:?}: `{msg}` does not name {word}"
        );
    }
    Ok(())
}

/// Runs one call against the pool; checks its status and outputs.
fn run(pool: &mut Pool, op: &Op) -> Result<(), TestCaseError> {
    const SENTINEL: f64 = -1234.5;
    // SAFETY (whole function): every pointer passed is NULL, a live handle of the pool, or a
    // buffer valid for the length the header says the call reads or writes.
    unsafe {
        match op {
            Op::Create(src, with_out) => {
                let text = source_text(src);
                let c = text
                    .as_ref()
                    .map(|t| CString::new(t.clone()).unwrap_or_default());
                let mut p = std::ptr::dangling_mut::<UavtrajPlanner>();
                let out = if *with_out {
                    &mut p as *mut _
                } else {
                    null_mut()
                };
                let s = uavtraj_planner_create_from_toml(
                    c.as_ref().map_or(null(), |c| c.as_ptr()),
                    out,
                );
                let expect = match (&c, with_out) {
                    // both NULL: either may be named
                    (None, false) => Some((UavtrajStatus::NullPointer, "null pointer".into())),
                    (None, _) => null_arg("toml"),
                    (_, false) => null_arg("out"),
                    _ => None,
                };
                check(op, s, &expect)?;
                if !*with_out {
                    return Ok(());
                }
                if s == UavtrajStatus::Ok {
                    prop_assert!(!p.is_null());
                    let text = String::from_utf8_lossy(text.as_deref().unwrap_or_default());
                    let obstacles = obstacle_tables(&text);
                    let phases = if matches!(src, Source::Waypoints) {
                        3
                    } else {
                        1
                    };
                    let mut count = 99;
                    prop_assert_eq!(
                        uavtraj_planner_obstacle_count(p, &mut count),
                        UavtrajStatus::Ok
                    );
                    prop_assert_eq!(count, obstacles);
                    pool.planners.push(Planner {
                        ptr: p,
                        obstacles,
                        phases,
                        moved: false,
                        solved: false,
                    });
                } else {
                    prop_assert!(p.is_null(), "{op:?}: out not NULL after an error");
                    prop_assert!(
                        matches!(
                            s,
                            UavtrajStatus::NullPointer
                                | UavtrajStatus::ParseError
                                | UavtrajStatus::InvalidArgument
                        ),
                        "{op:?}: {s:?} {}",
                        last_error()
                    );
                }
            }
            Op::CreateFromFile(k) => {
                let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/");
                let path = match k % 5 {
                    0 => format!("{root}lab.toml"),
                    1 => format!("{root}no-such-file.toml"),
                    2 => root.to_string(),
                    3 => format!("{root}smoke.batch.toml"),
                    _ => String::new(),
                };
                let c = CString::new(path.clone()).unwrap_or_default();
                let mut p = null_mut();
                let s = uavtraj_planner_create_from_file(c.as_ptr(), &mut p);
                let expect = match k % 5 {
                    1 | 2 | 4 => Some((UavtrajStatus::IoError, String::new())),
                    3 => Some((UavtrajStatus::ParseError, String::new())),
                    _ => None,
                };
                check(op, s, &expect)?;
                if s == UavtrajStatus::Ok {
                    // the full lab (degree 16): never solved here, only set and freed
                    uavtraj_planner_free(p);
                }
            }
            Op::SetStart(h, x, t0) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let s =
                    uavtraj_planner_set_start(ptr, x.as_ref().map_or(null(), |x| x.as_ptr()), *t0);
                let expect = if i.is_none() {
                    null_arg("planner")
                } else if let Some(x) = x {
                    non_finite(x, "position").or_else(|| {
                        (!t0.is_finite()).then(|| (UavtrajStatus::InvalidArgument, "`t0`".into()))
                    })
                } else {
                    null_arg("position")
                };
                check(op, s, &expect)?;
                // far outside every box: refused whatever the planner
                if let (Some(_), Some(x)) = (i, x) {
                    if x.iter().all(|v| v.is_finite()) && t0.is_finite() && x[0].abs() > 10.0 {
                        prop_assert_eq!(s, UavtrajStatus::InvalidArgument);
                    }
                }
                if let (Some(i), Some(x)) = (i, x) {
                    // inside the position box of every scenario here (x, y ∈ [−2, 2], z ∈ [0.5, 1])
                    let ok_args = x[0].abs() <= 2.0
                        && x[1].abs() <= 2.0
                        && (0.5..=1.0).contains(&x[2])
                        && t0.is_finite();
                    if pool.planners[i].moved && ok_args {
                        prop_assert_eq!(s, UavtrajStatus::NotReady, "{}", last_error());
                    }
                }
            }
            Op::SetGoal(h, g) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let s = uavtraj_planner_set_goal(ptr, g.as_ref().map_or(null(), |g| g.as_ptr()));
                let expect = match (i, g) {
                    (None, _) => null_arg("planner"),
                    (_, None) => null_arg("goal"),
                    (_, Some(g)) => non_finite(g, "goal"),
                };
                check(op, s, &expect)?;
                if let (Some(_), Some(g)) = (i, g) {
                    // z = 0.75 is inside every scenario's boxes; |x| > 2.5 is outside all of them
                    if g.iter().all(|v| v.is_finite()) && g[0].abs() > 2.5 {
                        prop_assert_eq!(s, UavtrajStatus::InvalidArgument, "{}", last_error());
                    }
                }
            }
            Op::SetObstacles {
                h,
                count,
                positions,
                velocities,
                radii,
                turn_rates,
            } => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let p = |v: &Option<Vec<f64>>| v.as_ref().map_or(null(), |v| v.as_ptr());
                let s = uavtraj_planner_set_obstacles(
                    ptr,
                    *count,
                    p(positions),
                    p(velocities),
                    p(radii),
                    p(turn_rates),
                );
                let expect = match i {
                    None => null_arg("planner"),
                    Some(i) if pool.planners[i].obstacles != *count => {
                        Some((UavtrajStatus::InvalidArgument, format!("count = {count}")))
                    }
                    Some(_) => None,
                };
                check(op, s, &expect)?;
                if let Some(i) = i {
                    if pool.planners[i].obstacles == *count && *count > 0 {
                        let bad_radius = radii
                            .as_ref()
                            .is_some_and(|r| r.iter().any(|r| r.is_finite() && *r <= 0.0));
                        let all_finite = [positions, velocities, radii, turn_rates]
                            .iter()
                            .all(|v| v.as_ref().is_none_or(|v| v.iter().all(|x| x.is_finite())));
                        // (the header does not order the checks: with both a NULL and an
                        // invalid value either code is right)
                        let missing = positions.is_none() || radii.is_none();
                        let invalid = !all_finite
                            || bad_radius
                            || (turn_rates.is_some() && velocities.is_none());
                        let allowed: &[UavtrajStatus] = match (missing, invalid) {
                            (true, true) => {
                                &[UavtrajStatus::NullPointer, UavtrajStatus::InvalidArgument]
                            }
                            (true, false) => &[UavtrajStatus::NullPointer],
                            (false, true) => &[UavtrajStatus::InvalidArgument],
                            (false, false) => &[
                                UavtrajStatus::Ok,
                                UavtrajStatus::InvalidArgument,
                                UavtrajStatus::NotReady,
                            ],
                        };
                        // a moved planner may say so before it looks at the values
                        let moved = pool.planners[i].moved && s == UavtrajStatus::NotReady;
                        prop_assert!(
                            allowed.contains(&s) || moved,
                            "{op:?}: {s:?} {}",
                            last_error()
                        );
                        if pool.planners[i].moved && !missing && !invalid {
                            prop_assert_eq!(s, UavtrajStatus::NotReady);
                        }
                    }
                }
            }
            Op::Solve(h, mode) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let s = uavtraj_planner_solve(ptr, *mode);
                let expect = match i {
                    None => null_arg("planner"),
                    Some(_) if !(0..=1).contains(mode) => {
                        Some((UavtrajStatus::InvalidArgument, format!("solve mode {mode}")))
                    }
                    Some(i) if pool.planners[i].moved => {
                        Some((UavtrajStatus::NotReady, "closed loop".into()))
                    }
                    Some(_) => None,
                };
                check(op, s, &expect)?;
                if let Some(i) = i {
                    if matches!(s, UavtrajStatus::Ok | UavtrajStatus::SolveFailed) {
                        pool.planners[i].solved = true;
                    }
                }
            }
            Op::Result(h, with_out) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let mut r = std::mem::zeroed::<UavtrajResult>();
                r.duration = SENTINEL;
                let out = if *with_out {
                    &mut r as *mut _
                } else {
                    null_mut()
                };
                let s = uavtraj_planner_result(ptr, out);
                let expect = match i {
                    None => null_arg("planner"),
                    Some(_) if !with_out => null_arg("out"),
                    Some(i) if !pool.planners[i].solved => {
                        Some((UavtrajStatus::NotReady, "no solve".into()))
                    }
                    Some(_) => Some((UavtrajStatus::Ok, String::new())),
                };
                check(op, s, &expect)?;
                if s == UavtrajStatus::Ok {
                    let p = &pool.planners[i.unwrap_or(0)];
                    prop_assert_eq!(r.obstacle_count, p.obstacles);
                    prop_assert!(r.duration.is_finite() && r.start_time.is_finite());
                    prop_assert!(!r.certified || r.converged);
                } else {
                    prop_assert_eq!(r.duration, SENTINEL, "written on error");
                }
            }
            Op::Clearance(h, len, with_out) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let mut buf = vec![SENTINEL; *len];
                let out = if *with_out {
                    buf.as_mut_ptr()
                } else {
                    null_mut()
                };
                let s = uavtraj_planner_clearance(ptr, out, *len);
                let expect = match i {
                    None => null_arg("planner"),
                    Some(i) if !pool.planners[i].solved => {
                        Some((UavtrajStatus::NotReady, "no solve".into()))
                    }
                    Some(_) if !with_out => null_arg("margins"),
                    Some(i) if *len < pool.planners[i].obstacles => {
                        Some((UavtrajStatus::BufferTooShort, "margins".into()))
                    }
                    Some(_) => Some((UavtrajStatus::Ok, String::new())),
                };
                check(op, s, &expect)?;
                if s != UavtrajStatus::Ok {
                    prop_assert!(buf.iter().all(|&x| x == SENTINEL), "written on error");
                }
            }
            Op::Sample(h, times, lens) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let n = times.len();
                let mut bufs: Vec<Vec<f64>> = lens
                    .iter()
                    .map(|l| vec![SENTINEL; l.unwrap_or(0)])
                    .collect();
                let ptrs: Vec<*mut f64> = bufs
                    .iter_mut()
                    .zip(lens)
                    .map(|(b, l)| {
                        if l.is_some() {
                            b.as_mut_ptr()
                        } else {
                            null_mut()
                        }
                    })
                    .collect();
                let len = |k: usize| lens[k].unwrap_or(0);
                let s = uavtraj_planner_sample(
                    ptr,
                    if n > 0 { times.as_ptr() } else { null() },
                    n,
                    ptrs[0],
                    len(0),
                    ptrs[1],
                    len(1),
                    ptrs[2],
                    len(2),
                );
                let short = lens.iter().any(|l| l.is_some_and(|l| l < 3 * n));
                let expect = match i {
                    None => null_arg("planner"),
                    Some(_) => non_finite(times, "times"),
                };
                check(op, s, &expect)?;
                if let Some(i) = i {
                    if expect.is_none() {
                        if short {
                            prop_assert_eq!(s, UavtrajStatus::BufferTooShort);
                        } else if !pool.planners[i].solved {
                            prop_assert_eq!(s, UavtrajStatus::NotReady);
                        } else {
                            prop_assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
                        }
                    }
                }
                if s == UavtrajStatus::Ok {
                    for (b, l) in bufs.iter().zip(lens) {
                        if l.is_some() {
                            prop_assert!(b[..3 * n].iter().all(|x| x.is_finite()));
                            prop_assert!(b[3 * n..].iter().all(|&x| x == SENTINEL));
                        }
                    }
                } else {
                    prop_assert!(
                        bufs.iter().flatten().all(|&x| x == SENTINEL),
                        "written on error"
                    );
                }
            }
            Op::Sizes(h) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let mut z = std::mem::zeroed::<UavtrajProblemSize>();
                let s = uavtraj_planner_problem_size(ptr, &mut z);
                let expect = if i.is_none() {
                    null_arg("planner")
                } else {
                    Some((UavtrajStatus::Ok, String::new()))
                };
                check(op, s, &expect)?;
                if let Some(i) = i {
                    // The header: degree N, N + 1 nodes, phases · (6 (N + 1) + 2) variables.
                    let phases = pool.planners[i].phases;
                    prop_assert_eq!(z.degree, DEGREE);
                    prop_assert_eq!(z.nodes_per_phase, DEGREE + 1);
                    prop_assert_eq!(z.phases, phases);
                    prop_assert_eq!(z.variables, phases * (6 * (DEGREE + 1) + 2));
                }
            }
            Op::Apf {
                x,
                u,
                obstacles,
                alpha,
                eta,
                bounds,
                out,
            } => {
                let pos: Vec<f64> = obstacles.iter().flat_map(|(p, _)| *p).collect();
                let radii: Vec<f64> = obstacles.iter().map(|(_, r)| *r).collect();
                let mut res = [SENTINEL; 3];
                let (lo, hi) = bounds.map_or((None, None), |(l, h)| (Some(l), Some(h)));
                let s = uavtraj_apf_command(
                    x.as_ref().map_or(null(), |x| x.as_ptr()),
                    u.as_ref().map_or(null(), |u| u.as_ptr()),
                    obstacles.len(),
                    pos.as_ptr(),
                    radii.as_ptr(),
                    *alpha,
                    *eta,
                    false,
                    lo.as_ref().map_or(null(), |l| l.as_ptr()),
                    hi.as_ref().map_or(null(), |h| h.as_ptr()),
                    if *out { res.as_mut_ptr() } else { null_mut() },
                );
                let expect = match (x, u) {
                    (None, _) => null_arg("x"),
                    (Some(x), _) if non_finite(x, "x").is_some() => non_finite(x, "x"),
                    (_, None) => null_arg("u_opt"),
                    (_, Some(u)) => non_finite(u, "u_opt"),
                };
                check(op, s, &expect)?;
                let all_ok = x.is_some_and(|x| x.iter().all(|v| v.is_finite()))
                    && u.is_some_and(|u| u.iter().all(|v| v.is_finite()))
                    && pos.iter().all(|v| v.is_finite())
                    && radii.iter().all(|r| r.is_finite() && *r > 0.0)
                    && alpha.is_finite()
                    && *alpha > 0.0
                    && eta.is_finite()
                    && *eta >= 0.0
                    && bounds.is_none_or(|(l, h)| {
                        l.iter().chain(&h).all(|v| v.is_finite()) && (0..3).all(|a| l[a] <= h[a])
                    })
                    && *out;
                prop_assert_eq!(
                    s == UavtrajStatus::Ok,
                    all_ok,
                    "{:?}: {:?} {}",
                    op,
                    s,
                    last_error()
                );
                if s == UavtrajStatus::Ok {
                    if let Some((l, h)) = bounds {
                        for a in 0..3 {
                            prop_assert!(res[a] >= l[a] && res[a] <= h[a], "clipped: {res:?}");
                        }
                    }
                } else {
                    prop_assert_eq!(res, [SENTINEL; 3], "written on error");
                }
            }
            Op::LoopStart(h, with_out) => {
                let i = pick(&pool.planners, h);
                let ptr = i.map_or(null_mut(), |i| pool.planners[i].ptr);
                let mut lp = std::ptr::dangling_mut::<UavtrajLoop>();
                let out = if *with_out {
                    &mut lp as *mut _
                } else {
                    null_mut()
                };
                let s = uavtraj_loop_start(ptr, out);
                let expect = match i {
                    _ if !with_out => null_arg("out"),
                    None => null_arg("planner"),
                    Some(i) if pool.planners[i].moved => {
                        Some((UavtrajStatus::NotReady, "moved".into()))
                    }
                    Some(_) => Some((UavtrajStatus::Ok, String::new())),
                };
                check(op, s, &expect)?;
                if *with_out && s != UavtrajStatus::Ok {
                    prop_assert!(lp.is_null(), "out not NULL after an error");
                }
                if let (UavtrajStatus::Ok, Some(i)) = (s, i) {
                    pool.planners[i].moved = true;
                    let obstacles = pool.planners[i].obstacles;
                    pool.loops.push(Loop {
                        ptr: lp,
                        obstacles,
                        observed: false,
                        last_t: None,
                        last_command_t: None,
                    });
                }
            }
            Op::LoopSetGoal(h, g) => {
                let i = pick(&pool.loops, h);
                let ptr = i.map_or(null_mut(), |i| pool.loops[i].ptr);
                let s = uavtraj_loop_set_goal(ptr, g.as_ref().map_or(null(), |g| g.as_ptr()));
                let expect = match (i, g) {
                    (None, _) => null_arg("loop"),
                    (_, None) => null_arg("goal"),
                    (_, Some(g)) => non_finite(g, "goal"),
                };
                check(op, s, &expect)?;
            }
            Op::LoopSetRoute(h, g, count, waypoints) => {
                let i = pick(&pool.loops, h);
                let ptr = i.map_or(null_mut(), |i| pool.loops[i].ptr);
                // a buffer of 3·count values, as the header requires
                let w = waypoints.clone().map(|mut w| {
                    w.resize(3 * count, 0.75);
                    w
                });
                let s = uavtraj_loop_set_route(
                    ptr,
                    g.as_ref().map_or(null(), |g| g.as_ptr()),
                    w.as_ref().map_or(null(), |w| w.as_ptr()),
                    *count,
                );
                let expect = match (i, g) {
                    (None, _) => null_arg("loop"),
                    (_, None) => null_arg("goal"),
                    // A finite goal may still lie outside the boxes, which is checked first.
                    (_, Some(g)) => non_finite(g, "goal"),
                };
                check(op, s, &expect)?;
            }
            Op::LoopPush(h, t, x, count, positions, with_velocities) => {
                let i = pick(&pool.loops, h);
                let ptr = i.map_or(null_mut(), |i| pool.loops[i].ptr);
                // buffers of 3·count values, as the header requires
                let mut pos = positions.clone();
                pos.resize(3 * count, 0.0);
                let vel = vec![0.1; 3 * count];
                let s = uavtraj_loop_push_observation(
                    ptr,
                    *t,
                    x.as_ref().map_or(null(), |x| x.as_ptr()),
                    *count,
                    pos.as_ptr(),
                    if *with_velocities {
                        vel.as_ptr()
                    } else {
                        null()
                    },
                );
                let expect = match i {
                    None => null_arg("loop"),
                    Some(_) if !t.is_finite() => {
                        Some((UavtrajStatus::InvalidArgument, "`t`".into()))
                    }
                    Some(i) if pool.loops[i].last_t.is_some_and(|l| *t < l) => {
                        Some((UavtrajStatus::InvalidArgument, "backwards".into()))
                    }
                    Some(_) => match x {
                        None => null_arg("uav_position"),
                        Some(x) => non_finite(x, "uav_position"),
                    },
                };
                check(op, s, &expect)?;
                if let Some(i) = i {
                    if expect.is_none() {
                        let wrong_count = *count != pool.loops[i].obstacles;
                        let want = if wrong_count || pos.iter().any(|v| !v.is_finite()) {
                            UavtrajStatus::InvalidArgument
                        } else {
                            UavtrajStatus::Ok
                        };
                        prop_assert_eq!(s, want, "{}", last_error());
                    }
                    if s == UavtrajStatus::Ok {
                        pool.loops[i].observed = true;
                        pool.loops[i].last_t = Some(*t);
                    }
                }
            }
            Op::LoopCommand(h, t, x, with_out, with_has_plan) => {
                let i = pick(&pool.loops, h);
                let ptr = i.map_or(null_mut(), |i| pool.loops[i].ptr);
                let mut u = [SENTINEL; 3];
                let mut has_plan = false;
                let backwards =
                    i.is_some_and(|i| pool.loops[i].last_command_t.is_some_and(|l| *t < l));
                let s = uavtraj_loop_command(
                    ptr,
                    *t,
                    x.as_ref().map_or(null(), |x| x.as_ptr()),
                    if *with_out {
                        u.as_mut_ptr()
                    } else {
                        null_mut()
                    },
                    if *with_has_plan {
                        &mut has_plan
                    } else {
                        null_mut()
                    },
                );
                let expect = match i {
                    None => null_arg("loop"),
                    Some(_) if !t.is_finite() => {
                        Some((UavtrajStatus::InvalidArgument, "`t`".into()))
                    }
                    Some(_) => match x {
                        None => null_arg("x"),
                        Some(x) if non_finite(x, "x").is_some() => non_finite(x, "x"),
                        Some(_) if !with_out => null_arg("u_out"),
                        Some(_) if backwards => {
                            Some((UavtrajStatus::InvalidArgument, "backwards".into()))
                        }
                        Some(_) => None,
                    },
                };
                check(op, s, &expect)?;
                if let (Some(i), None) = (i, &expect) {
                    let want = if pool.loops[i].observed {
                        UavtrajStatus::Ok
                    } else {
                        UavtrajStatus::NotReady
                    };
                    prop_assert_eq!(s, want, "{}", last_error());
                }
                if let (Some(i), UavtrajStatus::Ok) = (i, s) {
                    pool.loops[i].last_command_t = Some(*t);
                }
                if s == UavtrajStatus::Ok {
                    prop_assert!(u.iter().all(|v| v.is_finite()), "command {u:?}");
                } else {
                    prop_assert_eq!(u, [SENTINEL; 3], "written on error");
                }
            }
            Op::LoopStats(h, with_out) => {
                let i = pick(&pool.loops, h);
                let ptr = i.map_or(null_mut(), |i| pool.loops[i].ptr);
                let mut st = std::mem::zeroed::<UavtrajLoopStats>();
                let s = uavtraj_loop_stats(ptr, if *with_out { &mut st } else { null_mut() });
                let expect = match i {
                    None => null_arg("loop"),
                    Some(_) if !with_out => null_arg("out"),
                    Some(_) => Some((UavtrajStatus::Ok, String::new())),
                };
                check(op, s, &expect)?;
                if s == UavtrajStatus::Ok {
                    prop_assert!((0..=9).contains(&(st.last_status as i32)));
                }
            }
            Op::LoopStop(h) => {
                let i = pick(&pool.loops, h);
                let s = uavtraj_loop_stop(i.map_or(null_mut(), |i| pool.loops[i].ptr));
                let expect = if i.is_none() {
                    null_arg("loop")
                } else {
                    Some((UavtrajStatus::Ok, String::new()))
                };
                check(op, s, &expect)?;
            }
            Op::FreeLoop(h) => match pick(&pool.loops, h) {
                Some(i) => uavtraj_loop_free(pool.loops.remove(i).ptr),
                None => uavtraj_loop_free(null_mut()),
            },
            Op::Free(h) => match pick(&pool.planners, h) {
                Some(i) => uavtraj_planner_free(pool.planners.remove(i).ptr),
                None => uavtraj_planner_free(null_mut()),
            },
            Op::ErrorCopy(len) => {
                let full = last_error();
                let mut buf = vec![7 as c_char; *len];
                let n = uavtraj_last_error_message(
                    if *len > 0 {
                        buf.as_mut_ptr()
                    } else {
                        null_mut()
                    },
                    *len,
                );
                prop_assert_eq!(n, full.len());
                if *len > 0 {
                    let got = CStr::from_ptr(buf.as_ptr()).to_bytes();
                    prop_assert_eq!(got, &full.as_bytes()[..full.len().min(len - 1)]);
                }
            }
            Op::StatusName(code) => {
                let name = CStr::from_ptr(uavtraj_status_name(*code))
                    .to_string_lossy()
                    .into_owned();
                prop_assert_eq!(
                    name == "UAVTRAJ_STATUS_UNKNOWN",
                    !(0..=9).contains(code),
                    "{}: {}",
                    code,
                    name
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    /// Random call sequences: documented codes only, never a panic, messages on every error
    /// and none on success, no output written on error, the header's rules.
    #[test]
    fn call_sequences(first in source(), ops in prop::collection::vec(op(), 1..16)) {
        let mut pool = Pool::default();
        let mut solves = 0;
        // Start with a planner most of the time (the pool is empty before).
        for op in std::iter::once(&Op::Create(first, true)).chain(&ops) {
            // At most one real solve per sequence (each is capped at 0.3 s).
            if let Op::Solve(_, 0 | 1) = op {
                solves += 1;
                if solves > 1 {
                    continue;
                }
            }
            run(&mut pool, op)?;
        }
    }
}

/// `solver.max_time_s = 1e308` created a planner, and `uavtraj_loop_start` then returned
/// `UAVTRAJ_STATUS_PANIC` ("cannot convert float seconds to Duration"): the sequence
/// `Create(max_time_s = 1e308)`, `LoopStart`, which `call_sequences` shrinks to when the cap is
/// removed. The scenario check now refuses caps above 1e6 s.
#[test]
fn regression_a_huge_solve_time_cap_cannot_reach_the_loop() {
    let text = |x: &str| {
        CString::new(LAB.replace("max_time_s = 1.0", &format!("max_time_s = {x}")))
            .unwrap_or_default()
    };
    let mut p = null_mut();
    // SAFETY (whole test): valid strings and out pointers; handles freed once.
    unsafe {
        let s = uavtraj_planner_create_from_toml(text("1e308").as_ptr(), &mut p);
        assert_eq!(s, UavtrajStatus::InvalidArgument);
        assert!(p.is_null());
        assert!(
            last_error().contains("solver.max_time_s"),
            "{}",
            last_error()
        );
        let s = uavtraj_planner_create_from_toml(text("1e6").as_ptr(), &mut p);
        assert_eq!(s, UavtrajStatus::Ok, "{}", last_error());
        let mut lp = null_mut();
        assert_eq!(
            uavtraj_loop_start(p, &mut lp),
            UavtrajStatus::Ok,
            "{}",
            last_error()
        );
        uavtraj_loop_free(lp);
        uavtraj_planner_free(p);
    }
}
