//! Umbrella crate of the uavtraj workspace: it re-exports the member crates so that the
//! end-to-end tests in `tests/` and the benchmarks in `benches/` can reach the whole stack.
pub use autodiff;
pub use ipopt;
pub use planner;
