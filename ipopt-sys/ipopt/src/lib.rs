//! A safe layer over the system Ipopt (3.11, Debian's `coinor-libipopt-dev`).
//!
//! * [`Problem`] describes an NLP: sizes, bounds, starting point, objective, gradient, constraints,
//!   the sparse Jacobian and the sparse lower-triangular Hessian of the Lagrangian.
//! * [`Solver`] holds validated [`Options`] and is created once, then solves any number of problems,
//!   cold ([`Start::Cold`]) or warm from a previous [`Iterate`] with all three multiplier arrays
//!   ([`Start::Warm`]).
//! * An [`Observer`] watches every iteration and may stop the solve (deadlines, cancellation): Ipopt
//!   3.11 has no `max_wall_time`.
//!
//! # Safety rules this crate enforces
//! * MUMPS, Ipopt's only linear solver on Debian, is not thread-safe: two solves at once abort the
//!   process inside Fortran. Every call that can reach MUMPS (a solve, and dropping a [`Solver`],
//!   whose kept Ipopt application holds its last solve's MUMPS instance) holds one process-wide
//!   lock, so any number of threads may call [`Solver::solve`] at once; they are served one at a
//!   time.
//!   With [`LinearSolver::Builtin`] (the `hsl` crate's solver behind Ipopt's MA27
//!   interface, chosen by [`Solver::with_linear_solver`] or [`Options::with_linear_solver`])
//!   solves need no lock and run in parallel.
//! * A panic inside a [`Problem`] method or an [`Observer`] is caught at the C boundary and the solve
//!   ends with [`SolveError::CallbackPanicked`]; nothing unwinds through Ipopt.
//! * A non-finite value written by a callback ends the solve with [`SolveError::Evaluation`], naming
//!   the callback.
//! * Ipopt reads an `ipopt.opt` file from the current directory on every solve if one exists. A
//!   stray file would silently change the solver, so this crate *ignores it by default*
//!   ([`Options::option_file`] reads a file you name explicitly).

// What each module uses of the others; every arrow points down, so there is no cycle:
//   solver        -> callbacks, registry, raw, options, linear_solver, problem, observer,
//                    solution, error, status, cpu_time
//   registry      -> raw, options, error
//   callbacks     -> raw, problem, observer, solution, cpu_time
//   raw           -> options, error      (the lock, the problem guard, the kept application,
//                                         C values, panic catching)
//   options       -> linear_solver
//   linear_solver -> error
//   test_problems -> problem, error
//   problem       -> error
//   error         -> solution
//   solution      -> status
//   observer, status, cpu_time: none
mod callbacks;
mod cpu_time;
mod error;
mod linear_solver;
mod observer;
mod options;
mod problem;
mod raw;
mod registry;
mod solution;
mod solver;
mod status;
pub mod test_problems;

pub use cpu_time::{
    ipopt_cpu_time, ipopt_sys_time, ipopt_wallclock_time, thread_cpu_time, IPOPT_CLOCK_CALLS,
};
pub use error::{EvalError, SolveError};
pub use linear_solver::{
    builtin_counters, builtin_library_path, KktCounters, LinearSolver, BUILTIN_LIBRARY_ENV,
    BUILTIN_LIBRARY_NAME,
};
pub use observer::{Control, IterationInfo, Observer};
pub use options::{OptionValue, Options};
pub use problem::{Index, Problem};
pub use solution::{EvalCounts, Iterate, Solution, Statistics};
pub use solver::{default_warm_options, Solver, Start};
pub use status::Status;

/// The Ipopt version this crate was built against (`"3.11.9"` on Debian bookworm).
pub fn ipopt_version() -> &'static str {
    ipopt_sys::LINKED_VERSION
}
