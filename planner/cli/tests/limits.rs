//! `--max-iterations` and `--warm-max-iterations` reach the solves they cap (the peer benchmark
//! uses them to give our side Ipopt's default limits, those CasADi runs with), and a zero is
//! refused by the scenario validator, naming the field.
//!
//! `--ipopt-option` and `--warm-option` (`uavtraj solve`, `uavtraj peer-sequence`) reach the
//! solves they name and only those, typed as written; a bad name, type or value is refused before
//! any solve, naming the option, with nothing on standard output.

use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn uavtraj(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.code().is_some_and(|c| c == 0 || c == 1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// One plain attempt (no coarse start, refinement or elastic re-solve), so its iteration count
/// is the cap's. The lab's cold solve at N = 16 takes about 20 iterations, so a cap of 3 stops it.
const ONE_ATTEMPT: [&str; 6] = [
    "--coarse-degree",
    "0",
    "--no-elastic",
    "--max-refinements",
    "0",
    "--json",
];

#[test]
fn the_cold_cap_stops_a_cold_solve() {
    let mut args = vec!["solve", "--nodes", "16", "--max-iterations", "3"];
    args.extend(ONE_ATTEMPT);
    let v = json(&uavtraj(&args));
    assert_eq!(v["converged"], false, "{v}");
    assert_eq!(v["iterations"], 3, "{v}");
    assert_eq!(v["status"], "maximum_iterations_exceeded", "{v}");
    // Without the flag the same solve converges: the cap, not the problem, stopped it.
    let v = json(&uavtraj(&["solve", "--nodes", "16", "--json"]));
    assert_eq!(v["converged"], true, "{v}");
}

#[test]
fn the_warm_cap_stops_the_warm_attempt_only() {
    let run = |cap: &str| {
        let mut args = vec![
            "peer-sequence",
            "--nodes",
            "16",
            "--steps",
            "2",
            "--warm-max-iterations",
            cap,
        ];
        args.extend(&ONE_ATTEMPT[..5]);
        json(&uavtraj(&args))
    };
    let v = run("1");
    // The cold solve at t = 0 is not capped by the warm cap.
    assert_eq!(v["cold"]["converged"], true, "{}", v["cold"]);
    for step in v["steps"].as_array().unwrap() {
        let first = &step["attempts"][0];
        assert_eq!(first["warm"], true, "{step}");
        assert_eq!(first["iterations"], 1, "{step}");
        assert_eq!(first["status"], "maximum_iterations_exceeded", "{step}");
    }
    // At the default cap (100) the lab's re-solves converge warm in more than one iteration.
    let v = run("100");
    for step in v["steps"].as_array().unwrap() {
        let first = &step["attempts"][0];
        assert_eq!(first["status"], "solve_succeeded", "{step}");
        assert!(first["iterations"].as_i64().unwrap() > 1, "{step}");
    }
}

#[test]
fn a_zero_cap_names_its_field() {
    for (flag, field) in [
        ("--max-iterations", "solver.max_iterations"),
        ("--warm-max-iterations", "solver.warm_max_iterations"),
    ] {
        let o = uavtraj(&["solve", flag, "0"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag}: {err}");
        assert!(err.contains(field), "{flag}: {err}");
    }
}

fn sequence(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["peer-sequence", "--nodes", "16", "--steps", "2"];
    args.extend(&ONE_ATTEMPT[..5]);
    args.extend(extra);
    json(&uavtraj(&args))
}

#[test]
fn a_warm_option_reaches_the_warm_solves_only() {
    // Ipopt's `max_iter` of 2 for warm solves: the lab's warm re-solves at N = 16 take 3 or more
    // iterations (`the_warm_cap_stops_the_warm_attempt_only` checks > 1 at the default
    // cap), so 2 is the option's doing; the cold solve is not capped by it.
    let v = sequence(&["--warm-option", "max_iter=2"]);
    assert_eq!(v["cold"]["converged"], true, "{}", v["cold"]);
    assert!(
        v["cold"]["iterations"].as_i64().unwrap() > 2,
        "{}",
        v["cold"]
    );
    for step in v["steps"].as_array().unwrap() {
        let first = &step["attempts"][0];
        assert_eq!(first["warm"], true, "{step}");
        assert_eq!(first["iterations"], 2, "{step}");
        assert_eq!(first["status"], "maximum_iterations_exceeded", "{step}");
    }
}

#[test]
fn an_option_for_every_solve_reaches_the_cold_solve_and_a_warm_one_wins_over_it() {
    let mut args = vec!["solve", "--nodes", "16", "--ipopt-option", "max_iter=3"];
    args.extend(ONE_ATTEMPT);
    let v = json(&uavtraj(&args));
    assert_eq!(v["iterations"], 3, "{v}");
    assert_eq!(v["status"], "maximum_iterations_exceeded", "{v}");

    // For warm solves, a `--warm-option` of the same name is merged over `--ipopt-option`.
    let v = sequence(&[
        "--ipopt-option",
        "max_iter=40",
        "--warm-option",
        "max_iter=1",
    ]);
    assert_eq!(v["cold"]["converged"], true, "{}", v["cold"]);
    for step in v["steps"].as_array().unwrap() {
        assert_eq!(step["attempts"][0]["iterations"], 1, "{step}");
    }
}

#[test]
fn values_are_typed_as_written() {
    // `mu_init` is a real option: `1e-6` is a number and accepted, `1` an integer and refused.
    let mut args = vec!["solve", "--nodes", "8", "--ipopt-option", "mu_init=1e-6"];
    args.extend(ONE_ATTEMPT);
    let v = json(&uavtraj(&args));
    assert_eq!(v["converged"], true, "{v}");
    let o = uavtraj(&["solve", "--nodes", "8", "--ipopt-option", "mu_init=1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("mu_init") && err.contains("expects a number, got integer 1"),
        "{err}"
    );
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // A word is a string: one that is not among the option's settings is refused as such.
    let o = uavtraj(&["solve", "--nodes", "8", "--warm-option", "mu_strategy=fast"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("mu_strategy") && err.contains("\"fast\" is not one of its settings"),
        "{err}"
    );
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn bad_options_are_refused_with_their_name() {
    for (flag, given, expected) in [
        (
            "--ipopt-option",
            "no_such_option=3",
            "unknown Ipopt option `no_such_option`",
        ),
        (
            "--warm-option",
            "no_such_option=3",
            "unknown Ipopt option `no_such_option`",
        ),
        ("--ipopt-option", "max_iter=-1", "outside its range"),
        ("--ipopt-option", "mu_init", "is not NAME=VALUE"),
        ("--ipopt-option", "=3", "is not an Ipopt option name"),
        ("--ipopt-option", "tol=", "has no value"),
        ("--ipopt-option", "tol=nan", "is not a finite number"),
        (
            "--ipopt-option",
            "max_iter=99999999999",
            "does not fit an Ipopt integer",
        ),
        ("--ipopt-option", "linear_solver=ma27", "--linear-solver"),
    ] {
        for command in ["solve", "peer-sequence", "run"] {
            let o = uavtraj(&[command, "--nodes", "8", flag, given]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{command} {flag} {given}: {err}");
            assert!(err.contains(expected), "{command} {flag} {given}: {err}");
            // Ipopt prints a refusal and the option's documentation to standard output unless
            // the application that tries the option is muted.
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(out.is_empty(), "{command} {flag} {given}: stdout {out}");
        }
    }
}

#[test]
fn a_scenarios_warm_ipopt_table_reaches_the_warm_solves() {
    // The flags set `solver.ipopt` and `solver.warm_ipopt`; a scenario file can set them too.
    let lab = include_str!("../../../scenarios/lab.toml");
    let dir = std::env::temp_dir().join(format!("uavtraj-warm-ipopt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lab-warm-ipopt.toml");
    std::fs::write(&path, format!("{lab}\n[solver.warm_ipopt]\nmax_iter = 2\n")).unwrap();
    let v = sequence(&[path.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(v["cold"]["converged"], true, "{}", v["cold"]);
    for step in v["steps"].as_array().unwrap() {
        assert_eq!(step["attempts"][0]["iterations"], 2, "{step}");
    }
}
