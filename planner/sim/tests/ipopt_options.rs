//! Raw Ipopt options in a scenario (`[solver.ipopt]`, `[solver.warm_ipopt]`): typed as TOML
//! writes them, merged into the planner's settings, written back only when set, and refused
//! with the option's path when Ipopt or the checks before it refuse them.

use ipopt::OptionValue;
use sim::scenario::{Scenario, ScenarioError};

const LAB: &str = include_str!("../../../scenarios/lab.toml");

fn lab_with(tables: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(&format!("{LAB}\n{tables}"))
}

#[test]
fn options_reach_the_planners_settings_with_their_toml_types() {
    let s = lab_with(
        "[solver.ipopt]\nmu_strategy = \"adaptive\"\nmax_iter = 40\nbound_push = 1e-3\n\
         [solver.warm_ipopt]\nmu_init = 1e-6\n",
    )
    .unwrap();
    let c = s.solver_config();
    assert_eq!(
        c.extra_options.get("mu_strategy"),
        Some(&OptionValue::Str("adaptive".into()))
    );
    assert_eq!(c.extra_options.get("max_iter"), Some(&OptionValue::Int(40)));
    assert_eq!(
        c.extra_options.get("bound_push"),
        Some(&OptionValue::Num(1e-3))
    );
    // The warm table goes over the planner's own warm options: its `mu_init` of 1e-9 is
    // replaced, the others stay.
    let own = planner::warm::default_options();
    assert_eq!(own.get("mu_init"), Some(&OptionValue::Num(1e-9)));
    assert_eq!(c.warm_options.get("mu_init"), Some(&OptionValue::Num(1e-6)));
    assert_eq!(c.warm_options.iter().count(), own.iter().count());
    assert_eq!(c.extra_options.get("mu_init"), None);
}

#[test]
fn the_tables_are_written_only_when_set_and_read_back_the_same() {
    let plain = Scenario::lab().to_toml_string().unwrap();
    assert!(!plain.contains("ipopt"), "{plain}");
    let s = lab_with("[solver.warm_ipopt]\nmax_iter = 7\nmu_strategy = \"adaptive\"\n").unwrap();
    let again = Scenario::from_toml_str(&s.to_toml_string().unwrap()).unwrap();
    assert_eq!(again, s);
    assert_eq!(
        again.solver_config().warm_options.get("max_iter"),
        Some(&OptionValue::Int(7))
    );
}

#[test]
fn refused_options_name_their_path() {
    for (table, expected_field, reason) in [
        (
            "[solver.ipopt]\nmu_init = 1\n",
            "solver.ipopt.mu_init",
            "expects a number, got integer 1",
        ),
        (
            "[solver.warm_ipopt]\nno_such_option = 1.0\n",
            "solver.warm_ipopt.no_such_option",
            "unknown Ipopt option",
        ),
        (
            "[solver.ipopt]\nmu_strategy = \"fast\"\n",
            "solver.ipopt.mu_strategy",
            "is not one of its settings",
        ),
        (
            "[solver.ipopt]\nmax_iter = -1\n",
            "solver.ipopt.max_iter",
            "outside its range",
        ),
        (
            "[solver.ipopt]\nmax_iter = 99999999999\n",
            "solver.ipopt.max_iter",
            "32-bit",
        ),
        ("[solver.ipopt]\ntol = nan\n", "solver.ipopt.tol", "finite"),
        (
            "[solver.ipopt]\nlinear_solver = \"ma27\"\n",
            "solver.ipopt.linear_solver",
            "solver.linear_solver",
        ),
    ] {
        match lab_with(table) {
            Err(ScenarioError::Invalid { field, reason: why }) => {
                assert_eq!(field, expected_field, "{table}: {why}");
                assert!(why.contains(reason), "{table}: {why}");
            }
            other => panic!("{table}: expected an Invalid error, got {other:?}"),
        }
    }
    // An array or a table is no Ipopt value: the schema refuses it.
    assert!(matches!(
        lab_with("[solver.ipopt]\ntol = [1e-8]\n"),
        Err(ScenarioError::Parse(_))
    ));
}
