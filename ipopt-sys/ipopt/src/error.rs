use crate::solution::Solution;
use thiserror::Error;

/// An evaluation that a [`crate::Problem`] method could not perform (a domain error, say).
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{message}")]
pub struct EvalError {
    /// What went wrong.
    pub message: String,
}

impl EvalError {
    /// An evaluation error with a message.
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
        }
    }
}

/// Why a solve produced no regular result.
///
/// Ipopt statuses such as "infeasible" or "maximum iterations" are *not* errors: they come back in
/// [`Solution::status`]. These variants are failures of the problem definition, the options or a
/// callback; where a solve already ran, its partial [`Solution`] is kept in the error.
#[derive(Debug, Error)]
pub enum SolveError {
    /// No option of that name exists in this Ipopt.
    #[error("unknown Ipopt option `{name}`")]
    UnknownOption {
        /// The option's name.
        name: String,
    },
    /// The option exists but takes another type (or the value is out of its range or list).
    #[error("Ipopt option `{name}`: {reason}")]
    InvalidOption {
        /// The option's name.
        name: String,
        /// What is wrong with the value.
        reason: String,
    },
    /// Sizes or structure of the problem are inconsistent.
    #[error("invalid problem definition: {0}")]
    InvalidProblem(String),
    /// A warm start's arrays do not match the problem's sizes.
    #[error("warm start `{array}` has length {got}, the problem needs {expected}")]
    WarmStartSize {
        /// Which array.
        array: &'static str,
        /// Its length.
        got: usize,
        /// The problem's size.
        expected: usize,
    },
    /// A callback returned an error or wrote a non-finite number.
    #[error("evaluation failed in `{callback}`: {message}")]
    Evaluation {
        /// The callback (`eval_f`, `eval_grad_f`, `eval_g`, `eval_jac_g`, `eval_h`).
        callback: &'static str,
        /// What went wrong.
        message: String,
        /// The solve's state when it stopped.
        partial: Box<Solution>,
    },
    /// A callback panicked; the panic was caught at the C boundary.
    #[error("callback `{callback}` panicked: {message}")]
    CallbackPanicked {
        /// The callback that panicked (`observer` for the intermediate callback).
        callback: &'static str,
        /// The panic message.
        message: String,
        /// The solve's state when it stopped.
        partial: Box<Solution>,
    },
    /// The requested [`crate::LinearSolver`] cannot be used (library missing or rejected).
    #[error("linear solver unavailable: {0}")]
    LinearSolverUnavailable(String),
    /// Ipopt refused to create the problem.
    /// Also returned for the sizes `CreateIpoptProblem` refuses (constraints without Jacobian
    /// nonzeros, or Jacobian nonzeros without constraints).
    #[error("Ipopt could not create the problem or its application")]
    CreateFailed,
}
