//! `--max-iterations` and `--warm-max-iterations` reach the solves they cap (the peer benchmark
//! uses them to give our side Ipopt's default limits, those CasADi runs with), and a zero is
//! refused by the scenario validator, naming the field.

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
