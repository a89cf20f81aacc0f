//! Watching a solve: what each iteration reports and how an observer stops the solve.

/// What the intermediate callback reports each iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationInfo {
    /// In the restoration phase.
    pub restoration: bool,
    /// Iteration number (0 is the starting point).
    pub iteration: i32,
    /// Objective value (unscaled).
    pub objective: f64,
    /// Primal infeasibility (scaled, as Ipopt prints it).
    pub primal_infeasibility: f64,
    /// Dual infeasibility.
    pub dual_infeasibility: f64,
    /// Barrier parameter.
    pub mu: f64,
    /// Norm of the step.
    pub step_norm: f64,
    /// Hessian regularization of this iteration.
    pub regularization: f64,
    /// Dual step size.
    pub alpha_dual: f64,
    /// Primal step size.
    pub alpha_primal: f64,
    /// Line-search trials.
    pub line_search_trials: i32,
}

/// What an [`Observer`] tells the solver after an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// Stop now; the solve returns [`Status::UserRequestedStop`](crate::Status::UserRequestedStop).
    Stop,
}

/// Watches iterations (progress, logs) and may stop a solve (deadline, cancellation).
pub trait Observer {
    /// Called once per iteration, including iteration 0.
    fn observe(&mut self, info: &IterationInfo) -> Control;
}

impl<F: FnMut(&IterationInfo) -> Control> Observer for F {
    fn observe(&mut self, info: &IterationInfo) -> Control {
        self(info)
    }
}
