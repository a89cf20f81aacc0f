//! Experiments with the planner: batches of closed-loop runs over sweeps and Monte Carlo draws
//! ([`batch`]), the solve and loop benchmarks ([`bench`](mod@bench)), and the files and plots a run leaves
//! behind ([`report`]).

#![forbid(unsafe_code)]

pub mod batch;
pub mod bench;
pub mod report;
