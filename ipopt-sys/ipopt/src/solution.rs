//! What a solve returns: the final primal-dual point, Ipopt's status, counters and timings.

use crate::status::Status;
use std::time::Duration;

/// A primal-dual point: what a warm start needs and what a solve returns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Iterate {
    /// Variables (length `n`).
    pub x: Vec<f64>,
    /// Constraint multipliers (length `m`).
    pub mult_g: Vec<f64>,
    /// Multipliers of the lower variable bounds (length `n`).
    pub mult_x_lower: Vec<f64>,
    /// Multipliers of the upper variable bounds (length `n`).
    pub mult_x_upper: Vec<f64>,
}

/// Number of calls of each callback during one solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EvalCounts {
    /// `eval_f` calls.
    pub objective: u32,
    /// `eval_grad_f` calls.
    pub gradient: u32,
    /// `eval_g` calls.
    pub constraints: u32,
    /// `eval_jac_g` value calls.
    pub jacobian: u32,
    /// `eval_h` value calls.
    pub hessian: u32,
}

/// Counters and timings of one solve.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Statistics {
    /// Iterations Ipopt performed (the last iteration number it reported).
    pub iterations: i32,
    /// Final objective value.
    pub objective: f64,
    /// Largest violation of a constraint or variable bound at the returned point (unscaled).
    pub constraint_violation: f64,
    /// Last dual infeasibility Ipopt reported.
    pub dual_infeasibility: f64,
    /// Wall time from problem creation to free, lock wait excluded.
    pub wall_time: Duration,
    /// Wall time spent inside this crate's callbacks (the problem's evaluations and the observer).
    pub callback_time: Duration,
    /// Time spent waiting for the process-wide Ipopt lock.
    pub lock_wait: Duration,
    /// Number of calls of each evaluation callback.
    pub evaluations: EvalCounts,
}

/// The result of a solve that ran: whatever Ipopt's status, the final point is kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Ipopt's status.
    pub status: Status,
    /// Final primal-dual point (feed it back as [`Start::Warm`](crate::Start::Warm)).
    pub iterate: Iterate,
    /// Constraint values at the final point.
    pub constraints: Vec<f64>,
    /// Counters and timings.
    pub stats: Statistics,
}
