//! The record of one optimizer slot of a closed loop, shared by the simulated loop
//! ([`crate::closed_loop`]), the background optimizer ([`crate::realtime`]) and the reports.

use planner::plan::Trajectory;
use planner::Plan;
use std::sync::Arc;

/// One optimizer slot: a solve, when it started and when its result became available.
#[derive(Debug, Clone)]
pub struct SolveRecord {
    /// Start time (loop clock), seconds.
    pub started_at: f64,
    /// When the result became available, seconds.
    pub available_at: f64,
    /// Status name of the plain NLP's solve (`injected_failure` for a fault; see
    /// [`Plan::regular_status`]).
    pub status: String,
    /// A new plan came out of the slot (the plain NLP's or the elastic re-solve's).
    pub converged: bool,
    /// The plain NLP failed (see [`Plan::regular_failed`]).
    pub regular_failed: bool,
    /// The plain NLP was proved infeasible ([`Plan::infeasible`]).
    pub infeasible: bool,
    /// The plain NLP with the soft margins failed, and the plan (if any) comes from the problem
    /// without them ([`Plan::soft_margins_given_up`]).
    pub soft_margins_given_up: bool,
    /// The plan comes from the elastic re-solve: its radius reduction σ, metres.
    pub elastic: Option<f64>,
    /// The plan is an escape ([`Plan::escape`]): its planned clearance over the horizon, metres.
    pub escape: Option<f64>,
    /// That plan's clearance certificate holds (see [`Plan::certified`]).
    pub certified: bool,
    /// Re-solves with inflated obstacles made to certify it.
    pub refinements: usize,
    /// Started warm.
    pub warm: bool,
    /// A failed warm solve was retried cold.
    pub retried_cold: bool,
    /// Iterations, all attempts.
    pub iterations: i32,
    /// Wall time of the solve, milliseconds.
    pub solve_time_ms: f64,
    /// The result was dropped (goal switched while it ran).
    pub dropped: bool,
    /// The plan, when `record_plans` is on and the plan was adopted.
    pub plan: Option<Arc<Trajectory>>,
}

impl SolveRecord {
    /// The record of a slot that produced `plan` (not dropped, plan not kept).
    pub fn of_plan(plan: &Plan, started_at: f64, available_at: f64) -> Self {
        Self {
            started_at,
            available_at,
            status: plan.regular_status().name().to_owned(),
            converged: plan.converged(),
            regular_failed: plan.regular_failed(),
            infeasible: plan.infeasible,
            soft_margins_given_up: plan.soft_margins_given_up(),
            elastic: plan.elastic,
            escape: plan.escape,
            certified: plan.certified,
            refinements: plan.refinements(),
            warm: plan.attempts.first().is_some_and(|a| a.warm),
            retried_cold: plan.retried_cold(),
            iterations: plan.total_iterations(),
            solve_time_ms: plan.solve_time().as_secs_f64() * 1e3,
            dropped: false,
            plan: None,
        }
    }
}
