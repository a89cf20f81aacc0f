//! A stray `ipopt.opt` in the working directory must not change the solver.
//! Own test binary: it changes the process's working directory.

use ipopt::test_problems::Hs071;
use ipopt::{Options, Solver, Start, Status};

#[test]
fn a_stray_ipopt_opt_is_ignored_unless_named() {
    let dir = std::env::temp_dir().join(format!("ipopt-opt-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("ipopt.opt"), "max_iter 1\n").unwrap();
    std::env::set_current_dir(&dir).unwrap();

    let sol = Solver::new(Options::new())
        .unwrap()
        .solve(&mut Hs071, Start::Cold, None)
        .unwrap();
    assert_eq!(
        sol.status,
        Status::SolveSucceeded,
        "the stray file was read"
    );

    let named = Solver::new(Options::new().option_file(dir.join("ipopt.opt"))).unwrap();
    let sol = named.solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_eq!(
        sol.status,
        Status::MaximumIterationsExceeded,
        "the named file was not read"
    );
    assert_eq!(sol.stats.iterations, 1);

    // The file is read again at every solve of the same solver: a line taken out of it is
    // out of force at the next solve, although the solver's own options are the same.
    std::fs::write(dir.join("ipopt.opt"), "\n").unwrap();
    let sol = named.solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_eq!(
        sol.status,
        Status::SolveSucceeded,
        "the old file stayed in force"
    );
    assert!(sol.stats.iterations > 1);
    std::fs::write(dir.join("ipopt.opt"), "max_iter 2\n").unwrap();
    let sol = named.solve(&mut Hs071, Start::Cold, None).unwrap();
    assert_eq!(sol.status, Status::MaximumIterationsExceeded);
    assert_eq!(sol.stats.iterations, 2);
    let _ = std::fs::remove_dir_all(&dir);
}
