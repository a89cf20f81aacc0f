//! The proptest configuration every property test of the workspace uses (`tests/fuzz_*.rs` here
//! and `planner/capi/tests/fuzz.rs`, which includes this file by path).

use proptest::test_runner::Config;

/// The number of cases of each property: `UAVTRAJ_FUZZ_CASES` if set (`scripts/fuzz` sets it
/// high), else `default` (the short run of `scripts/test`). Failures are not persisted to files
/// (`proptest-regressions/` would appear in the source tree): proptest prints the minimal input,
/// and every bug found is kept as a named regression test instead.
pub fn config(default: u32) -> Config {
    let cases = std::env::var("UAVTRAJ_FUZZ_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(default);
    // The short run inside `scripts/test` (no UAVTRAJ_FUZZ_CASES) draws the same inputs every
    // time, so that CI cannot turn red on a lucky draw; the long run (`scripts/fuzz`) and
    // `PROPTEST_RNG_SEED=N` draw fresh or chosen ones.
    let rng_seed = if std::env::var_os("UAVTRAJ_FUZZ_CASES").is_none()
        && std::env::var_os("PROPTEST_RNG_SEED").is_none()
    {
        proptest::test_runner::RngSeed::Fixed(15)
    } else {
        Config::default().rng_seed
    };
    Config {
        cases,
        rng_seed,
        failure_persistence: None,
        // Generated inputs are rejected (prop_assume) rarely; keep the default limits otherwise.
        ..Config::default()
    }
}
