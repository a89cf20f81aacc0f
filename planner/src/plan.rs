//! What a solve returns: the [`Plan`] with its [`Attempt`]s and [`Outcome`], and its
//! [`Trajectory`]: node values per phase, evaluation at any time, and the clearance certificate.

use crate::cgl::Cgl;
use crate::obstacle::ObstacleModel;
use crate::transcription::{Layout, ProblemData};
use crate::vec3::dist;
use ipopt::{Iterate, Status};
use serde::Serialize;
use std::time::Duration;

/// One Ipopt run within a [`Plan`]'s solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attempt {
    /// Started warm.
    pub warm: bool,
    /// The coarse start's solve at the coarse degree (see
    /// [`SolverConfig::coarse_degree`](crate::planner::SolverConfig::coarse_degree)): not the
    /// problem as posed, only a start for it.
    pub coarse: bool,
    /// A plain solve with the soft margins on the radii
    /// (see [`Planner::set_soft_margins`](crate::Planner::set_soft_margins)).
    pub softened: bool,
    /// The elastic re-solve after the plain NLP failed (see [`SolverConfig::elastic`](crate::planner::SolverConfig::elastic)).
    pub elastic: bool,
    /// The escape solve after the elastic plan cut an obstacle (see [`Plan::escape`]).
    pub escape: bool,
    /// A re-solve with inflated obstacles that makes the certificate hold
    /// (see [`Plan::certified`]), warm from the previous attempt's solution.
    pub refinement: bool,
    /// A warm solve with Ipopt's adaptive barrier (`mu_strategy adaptive`) instead of the
    /// monotone one from `mu_init` 1e-9, after hard warm solves (see
    /// [`ADAPTIVE_BARRIER_AFTER`](crate::planner::ADAPTIVE_BARRIER_AFTER)).
    pub adaptive_barrier: bool,
    /// Ipopt's status.
    pub status: Status,
    /// Iterations.
    pub iterations: i32,
    /// Wall time of this attempt.
    pub wall_time: Duration,
    /// Time inside our callbacks.
    pub callback_time: Duration,
}

impl Attempt {
    /// An attempt at the problem as posed: not a refinement, elastic, escape or coarse solve.
    pub fn plain(&self) -> bool {
        !self.refinement && !self.elastic && !self.escape && !self.coarse
    }
}

/// The result of [`Planner::solve`](crate::Planner::solve): the trajectory of the final attempt, whether or not it
/// converged (check [`Plan::converged`]).
#[derive(Debug, Clone)]
pub struct Plan {
    /// Status of the final attempt.
    pub status: Status,
    /// The attempts in order (a failed warm solve followed by its cold retry gives two).
    pub attempts: Vec<Attempt>,
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Final objective value.
    pub objective: f64,
    /// Largest constraint or bound violation at the returned point.
    pub constraint_violation: f64,
    /// The clearance certificate per obstacle, against the predictions used in the solve.
    pub clearance: Vec<Clearance>,
    /// The obstacle predictions the plan was made for.
    pub obstacles: Vec<ObstacleModel>,
    /// Primal-dual point for warm starts.
    pub iterate: Iterate,
    /// The goal this plan flies to.
    pub goal: [f64; 3],
    /// Converged and its clearance certificate holds: the dense polynomial keeps every
    /// obstacle's radius, to [`CERTIFICATE_TOLERANCE_M`]. A converged plan that is not certified
    /// cuts a sphere between its nodes even after `solver.max_refinements` refinements (or starts
    /// inside one); it is still the optimizer's best answer, but not a clean success.
    pub certified: bool,
    /// The plan comes from the elastic re-solve (the plain NLP failed): the radius reduction
    /// `σ ≥ 0`, metres, its obstacle constraints needed. `Some(0.0)`-like values (below
    /// [`CERTIFICATE_TOLERANCE_M`]) mean the plain problem was feasible after all and Ipopt's
    /// failure was local.
    pub elastic: Option<f64>,
    /// The plain NLP failed and the problem is proved infeasible: every trajectory within the
    /// velocity and position bounds enters an obstacle's predicted sphere (see
    /// [`crate::feasibility::infeasibility_proof`]). False when it failed without such a proof
    /// (a local failure of Ipopt, or an infeasibility the cheap proof does not see).
    pub infeasible: bool,
    /// The plan is an escape: every plan to the goal the planner found cut an obstacle within
    /// [`ESCAPE_HORIZON_S`](crate::planner::ESCAPE_HORIZON_S) (or there was none), so this one flies for that long to wherever the
    /// smallest clearance over the horizon is largest, and ends there, short of the goal. The
    /// value is that planned clearance (metres, at the nodes; [`Plan::clearance`] has the dense
    /// one). The next solve plans to the goal again from where it has got to.
    pub escape: Option<f64>,
}

/// How far the certificate may dip below zero and still hold, metres (solver tolerance, not
/// safety margin: 0.1 mm).
pub const CERTIFICATE_TOLERANCE_M: f64 = 1e-4;

/// What a solve produced, for reports: `failed`, `elastic`, `converged_not_certified` or
/// `certified`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Ipopt did not converge (not even the elastic re-solve or the escape).
    Failed,
    /// No plan to the goal kept clear of the obstacles over the next [`ESCAPE_HORIZON_S`](crate::planner::ESCAPE_HORIZON_S); the
    /// plan is an escape (see [`Plan::escape`]).
    Escape,
    /// The plain NLP failed; the plan is the elastic re-solve's, which needed its obstacle radii
    /// reduced (see [`Plan::elastic`]). The best clearance available, not a clean success.
    Elastic,
    /// Converged, but the plan cuts a sphere between its nodes (see [`Plan::certified`]).
    ConvergedNotCertified,
    /// Converged and certified.
    Certified,
}

impl Outcome {
    /// The name used in JSON and tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Failed => "failed",
            Self::Elastic => "elastic",
            Self::Escape => "escape",
            Self::ConvergedNotCertified => "converged_not_certified",
            Self::Certified => "certified",
        }
    }
}

impl Plan {
    /// Ipopt converged (to the full or the acceptable tolerance).
    pub fn converged(&self) -> bool {
        self.status.is_success()
    }
    /// Failed, converged but not certified, or certified.
    pub fn outcome(&self) -> Outcome {
        match (self.converged(), self.certified, self.elastic) {
            (false, ..) => Outcome::Failed,
            _ if self.escape.is_some() => Outcome::Escape,
            (true, true, _) => Outcome::Certified,
            (true, false, Some(sigma)) if sigma > CERTIFICATE_TOLERANCE_M => Outcome::Elastic,
            (true, false, _) => Outcome::ConvergedNotCertified,
        }
    }
    /// The final status of the plain NLP (refinements and the elastic re-solve aside): what
    /// Ipopt answered to the problem as posed.
    pub fn regular_status(&self) -> Status {
        self.attempts
            .iter()
            .rfind(|a| a.plain())
            .map_or(self.status, |a| a.status)
    }
    /// The plain NLP with the soft margins failed and the plan (if any) comes from the problem
    /// without them (see [`Planner::set_soft_margins`](crate::Planner::set_soft_margins)).
    pub fn soft_margins_given_up(&self) -> bool {
        let mut softened = self
            .attempts
            .iter()
            .filter(|a| a.softened && !a.coarse)
            .peekable();
        softened.peek().is_some() && !softened.any(|a| a.status.is_success())
    }
    /// The plain NLP failed (its plan, if any, comes from the elastic re-solve).
    pub fn regular_failed(&self) -> bool {
        !self.regular_status().is_success()
    }
    /// Total duration `Σ T_p`, seconds.
    pub fn duration(&self) -> f64 {
        self.trajectory.duration()
    }
    /// Iterations of all attempts.
    pub fn total_iterations(&self) -> i32 {
        self.attempts.iter().map(|a| a.iterations).sum()
    }
    /// Iterations of the final attempt.
    pub fn iterations(&self) -> i32 {
        self.attempts.last().map_or(0, |a| a.iterations)
    }
    /// Wall time of all attempts.
    pub fn solve_time(&self) -> Duration {
        self.attempts.iter().map(|a| a.wall_time).sum()
    }
    /// Time inside our callbacks, all attempts.
    pub fn callback_time(&self) -> Duration {
        self.attempts.iter().map(|a| a.callback_time).sum()
    }
    /// The final attempt (refinements aside) started warm.
    pub fn warm(&self) -> bool {
        self.attempts
            .iter()
            .rfind(|a| a.plain())
            .is_some_and(|a| a.warm)
    }
    /// A warm attempt failed and the plan comes from its cold retry.
    pub fn retried_cold(&self) -> bool {
        let mut plain = self.attempts.iter().filter(|a| a.plain());
        plain.next().is_some_and(|a| a.warm) && plain.next().is_some()
    }
    /// Re-solves with inflated obstacles that tried to make the certificate hold.
    pub fn refinements(&self) -> usize {
        self.attempts.iter().filter(|a| a.refinement).count()
    }
    /// The smallest clearance margin over all obstacles (∞ without obstacles).
    pub fn min_clearance(&self) -> f64 {
        self.clearance
            .iter()
            .map(|c| c.min_margin_m)
            .fold(f64::INFINITY, f64::min)
    }
}

/// The trajectory of the primal point `x` of a transcription with layout `l` and nodes `cgl`.
pub(crate) fn trajectory_of(l: &Layout, cgl: &Cgl, x: &[f64]) -> Trajectory {
    let phases = (0..l.phases)
        .map(|p| Phase {
            start_time: x[l.s(p)],
            duration: x[l.t(p)],
            x: (0..l.nodes)
                .map(|i| [0, 1, 2].map(|a| x[l.x(p, i, a)]))
                .collect(),
            u: (0..l.nodes)
                .map(|i| [0, 1, 2].map(|a| x[l.u(p, i, a)]))
                .collect(),
        })
        .collect();
    Trajectory {
        cgl: cgl.clone(),
        phases,
    }
}

/// The plan of solution `sol` of a transcription with layout `l` and nodes `cgl` of `data`,
/// its certificate computed, before refinements or fallbacks mark it.
pub(crate) fn plan_of(
    l: &Layout,
    cgl: &Cgl,
    data: &ProblemData,
    sol: ipopt::Solution,
    attempts: Vec<Attempt>,
) -> Plan {
    let trajectory = trajectory_of(l, cgl, &sol.iterate.x);
    let clearance = trajectory.clearance(&data.obstacles);
    Plan {
        status: sol.status,
        attempts,
        trajectory,
        objective: sol.stats.objective,
        constraint_violation: sol.stats.constraint_violation,
        clearance,
        obstacles: data.obstacles.clone(),
        iterate: sol.iterate,
        goal: data.goal,
        certified: false,
        elastic: None,
        infeasible: false,
        escape: None,
    }
}

/// One phase (leg) of a trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    /// Start time `S_p`, seconds.
    pub start_time: f64,
    /// Duration `T_p`, seconds.
    pub duration: f64,
    /// Positions at the CGL nodes.
    pub x: Vec<[f64; 3]>,
    /// Commanded positions at the CGL nodes.
    pub u: Vec<[f64; 3]>,
}

/// The smallest margin `‖x(t) − p_k(t)‖ − R_k` of one obstacle along the dense polynomial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Clearance {
    /// Obstacle index.
    pub obstacle: usize,
    /// Minimum of `‖x(t) − p_k(t)‖ − R_k`, metres (negative: the polynomial enters the sphere).
    pub min_margin_m: f64,
    /// Time where the minimum occurs, seconds.
    pub time_s: f64,
    /// UAV position there.
    pub position: [f64; 3],
}

/// Samples per segment (between consecutive nodes) of the clearance certificate.
pub const CERTIFICATE_SAMPLES_PER_SEGMENT: usize = 20;

/// A trajectory as the polynomials of its phases.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Nodes and quadrature shared by all phases.
    pub cgl: Cgl,
    /// The phases in time order.
    pub phases: Vec<Phase>,
}

impl Trajectory {
    /// Start time of the first phase.
    pub fn start_time(&self) -> f64 {
        self.phases.first().map_or(0.0, |p| p.start_time)
    }

    /// Total duration `Σ T_p`.
    pub fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.duration).sum()
    }

    /// End time.
    pub fn end_time(&self) -> f64 {
        self.start_time() + self.duration()
    }

    /// The phase containing `t` (clamped to the trajectory) and its normalized time `τ ∈ [0, 1]`.
    fn locate(&self, t: f64) -> (&Phase, f64) {
        let last = self.phases.len() - 1;
        for (k, p) in self.phases.iter().enumerate() {
            if t <= p.start_time + p.duration || k == last {
                let tau = if p.duration > 0.0 {
                    (t - p.start_time) / p.duration
                } else {
                    0.0
                };
                return (p, tau.clamp(0.0, 1.0));
            }
        }
        (&self.phases[last], 1.0)
    }

    /// Position `x(t)` (held at the ends outside the trajectory's time span).
    pub fn position(&self, t: f64) -> [f64; 3] {
        let (p, tau) = self.locate(t);
        self.cgl.interpolate3(&p.x, tau)
    }

    /// Commanded position `u(t)`.
    pub fn control(&self, t: f64) -> [f64; 3] {
        let (p, tau) = self.locate(t);
        self.cgl.interpolate3(&p.u, tau)
    }

    /// Velocity `ẋ(t)` of the position polynomial (zero outside the time span).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        if t < self.start_time() || t > self.end_time() {
            return [0.0; 3];
        }
        let (p, tau) = self.locate(t);
        let d = self.cgl.interpolate_derivative3(&p.x, tau);
        [d[0] / p.duration, d[1] / p.duration, d[2] / p.duration]
    }

    /// Dense sample times: `samples_per_segment` per segment between nodes, every phase.
    pub fn dense_times(&self, samples_per_segment: usize) -> Vec<f64> {
        let nodes = self.cgl.nodes();
        let mut out = Vec::new();
        for p in &self.phases {
            for w in nodes.windows(2) {
                for s in 0..samples_per_segment {
                    let tau = w[0] + (w[1] - w[0]) * s as f64 / samples_per_segment as f64;
                    out.push(p.start_time + tau * p.duration);
                }
            }
        }
        out.push(self.end_time());
        out
    }

    /// The clearance certificate: for each obstacle the minimum of `‖x(t) − p_k(t)‖ − R_k`
    /// over a dense sampling of the polynomial (nodes and straight segments are constrained; the
    /// polynomial between them is not, so this is the true margin users must see).
    pub fn clearance(&self, obstacles: &[ObstacleModel]) -> Vec<Clearance> {
        let times = self.dense_times(CERTIFICATE_SAMPLES_PER_SEGMENT);
        obstacles
            .iter()
            .enumerate()
            .map(|(k, o)| {
                let mut best = Clearance {
                    obstacle: k,
                    min_margin_m: f64::INFINITY,
                    time_s: 0.0,
                    position: [0.0; 3],
                };
                for &t in &times {
                    let x = self.position(t);
                    let p = o.position_at_f64(t);
                    let m = dist(x, p) - o.radius;
                    if m < best.min_margin_m {
                        best = Clearance {
                            obstacle: k,
                            min_margin_m: m,
                            time_s: t,
                            position: x,
                        };
                    }
                }
                best
            })
            .collect()
    }
}
