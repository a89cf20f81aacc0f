//! `max_cpu_time` counts the CPU time of the solving thread, not of the whole process (Ipopt's
//! own clock), so parallel solves and busy neighbours cannot end a solve early.

use ipopt::test_problems::Hs071;
use ipopt::{thread_cpu_time, Control, IterationInfo, Options, Solver, Start, Status};
use std::time::Duration;

/// Burns `d` of this thread's CPU time. (Burning wall time instead made the counts depend on how
/// busy the machine was: under load 60 ms of wall time are less CPU, and the solve ran on.)
fn burn(d: Duration) {
    let start = thread_cpu_time().expect("thread clock");
    let mut acc = 1u64;
    while thread_cpu_time().expect("thread clock") - start < d {
        for _ in 0..1000 {
            acc = acc.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
    }
    std::hint::black_box(acc);
}

fn solver(limit: f64) -> Solver {
    Solver::new(
        Options::new()
            .with("tol", 1e-10)
            .with("max_cpu_time", limit),
    )
    .expect("options")
}

#[test]
fn cpu_burnt_by_other_threads_does_not_count() {
    // Every iteration another thread burns 60 ms of CPU while this one waits for it: the
    // process's CPU clock passes the 0.25 s limit after five iterations, this thread's never.
    let mut observer = |_: &IterationInfo| {
        std::thread::spawn(|| burn(Duration::from_millis(60)))
            .join()
            .expect("burner");
        Control::Continue
    };
    let sol = solver(0.25)
        .solve(&mut Hs071, Start::Cold, Some(&mut observer))
        .expect("solve");
    assert_eq!(sol.status, Status::SolveSucceeded);
    assert!(
        sol.stats.iterations >= 5,
        "{} iterations",
        sol.stats.iterations
    );
}

#[test]
fn cpu_burnt_by_the_solving_thread_counts() {
    let mut observer = |_: &IterationInfo| {
        burn(Duration::from_millis(60));
        Control::Continue
    };
    let sol = solver(0.1)
        .solve(&mut Hs071, Start::Cold, Some(&mut observer))
        .expect("solve");
    assert_eq!(sol.status, Status::MaximumCpuTimeExceeded);
    assert!(
        (1..=3).contains(&sol.stats.iterations),
        "stopped after {} iterations",
        sol.stats.iterations
    );
}
