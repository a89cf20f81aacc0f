use thiserror::Error;

/// Why the planner could not produce a plan.
///
/// A solve that ran but did not converge is *not* an error: it comes back as a
/// [`crate::Plan`] whose status says so, with its trajectory kept.
#[derive(Debug, Error)]
pub enum PlanError {
    /// An input value is invalid (NaN, negative radius, goal inside an obstacle…).
    #[error("invalid {field}: {reason}")]
    InvalidInput {
        /// Which input, as a field path.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// An update would change the NLP's structure (number of phases or obstacles, variant).
    #[error("the problem's structure cannot change between re-solves: {0}")]
    StructureChanged(String),
    /// The solver layer refused the problem or a callback failed.
    #[error("Ipopt: {0}")]
    Solver(#[from] ipopt::SolveError),
    /// A bug: please report it.
    #[error("internal error: {0}")]
    Internal(String),
}

impl PlanError {
    /// An [`PlanError::InvalidInput`] for `field`.
    pub fn invalid(field: &str, reason: impl Into<String>) -> Self {
        Self::InvalidInput {
            field: field.to_owned(),
            reason: reason.into(),
        }
    }
}
