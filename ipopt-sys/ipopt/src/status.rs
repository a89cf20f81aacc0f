use ipopt_sys::status as s;

/// The outcome of an Ipopt solve (`ApplicationReturnStatus`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// Converged to the requested tolerance.
    SolveSucceeded,
    /// Converged to the "acceptable" tolerance.
    SolvedToAcceptableLevel,
    /// The problem is locally infeasible.
    InfeasibleProblemDetected,
    /// The search direction became too small.
    SearchDirectionBecomesTooSmall,
    /// The iterates diverge.
    DivergingIterates,
    /// An [`crate::Observer`] (or an internal check) stopped the solve.
    UserRequestedStop,
    /// A feasible point was found (square problems).
    FeasiblePointFound,
    /// `max_iter` reached.
    MaximumIterationsExceeded,
    /// The restoration phase failed.
    RestorationFailed,
    /// The step computation failed.
    ErrorInStepComputation,
    /// `max_cpu_time` reached.
    MaximumCpuTimeExceeded,
    /// Fewer degrees of freedom than equality constraints.
    NotEnoughDegreesOfFreedom,
    /// The problem definition is invalid.
    InvalidProblemDefinition,
    /// An option is invalid.
    InvalidOption,
    /// A NaN or Inf was seen.
    InvalidNumberDetected,
    /// An unrecoverable exception in Ipopt.
    UnrecoverableException,
    /// A non-Ipopt exception.
    NonIpoptExceptionThrown,
    /// Out of memory.
    InsufficientMemory,
    /// Ipopt's internal error.
    InternalError,
    /// A code this crate does not know.
    Unknown(i32),
}

impl Status {
    /// Maps Ipopt's return code.
    pub fn from_code(code: i32) -> Self {
        match code {
            s::Solve_Succeeded => Self::SolveSucceeded,
            s::Solved_To_Acceptable_Level => Self::SolvedToAcceptableLevel,
            s::Infeasible_Problem_Detected => Self::InfeasibleProblemDetected,
            s::Search_Direction_Becomes_Too_Small => Self::SearchDirectionBecomesTooSmall,
            s::Diverging_Iterates => Self::DivergingIterates,
            s::User_Requested_Stop => Self::UserRequestedStop,
            s::Feasible_Point_Found => Self::FeasiblePointFound,
            s::Maximum_Iterations_Exceeded => Self::MaximumIterationsExceeded,
            s::Restoration_Failed => Self::RestorationFailed,
            s::Error_In_Step_Computation => Self::ErrorInStepComputation,
            s::Maximum_CpuTime_Exceeded => Self::MaximumCpuTimeExceeded,
            s::Not_Enough_Degrees_Of_Freedom => Self::NotEnoughDegreesOfFreedom,
            s::Invalid_Problem_Definition => Self::InvalidProblemDefinition,
            s::Invalid_Option => Self::InvalidOption,
            s::Invalid_Number_Detected => Self::InvalidNumberDetected,
            s::Unrecoverable_Exception => Self::UnrecoverableException,
            s::NonIpopt_Exception_Thrown => Self::NonIpoptExceptionThrown,
            s::Insufficient_Memory => Self::InsufficientMemory,
            s::Internal_Error => Self::InternalError,
            other => Self::Unknown(other),
        }
    }

    /// Ipopt's numeric code.
    pub fn code(self) -> i32 {
        match self {
            Self::SolveSucceeded => s::Solve_Succeeded,
            Self::SolvedToAcceptableLevel => s::Solved_To_Acceptable_Level,
            Self::InfeasibleProblemDetected => s::Infeasible_Problem_Detected,
            Self::SearchDirectionBecomesTooSmall => s::Search_Direction_Becomes_Too_Small,
            Self::DivergingIterates => s::Diverging_Iterates,
            Self::UserRequestedStop => s::User_Requested_Stop,
            Self::FeasiblePointFound => s::Feasible_Point_Found,
            Self::MaximumIterationsExceeded => s::Maximum_Iterations_Exceeded,
            Self::RestorationFailed => s::Restoration_Failed,
            Self::ErrorInStepComputation => s::Error_In_Step_Computation,
            Self::MaximumCpuTimeExceeded => s::Maximum_CpuTime_Exceeded,
            Self::NotEnoughDegreesOfFreedom => s::Not_Enough_Degrees_Of_Freedom,
            Self::InvalidProblemDefinition => s::Invalid_Problem_Definition,
            Self::InvalidOption => s::Invalid_Option,
            Self::InvalidNumberDetected => s::Invalid_Number_Detected,
            Self::UnrecoverableException => s::Unrecoverable_Exception,
            Self::NonIpoptExceptionThrown => s::NonIpopt_Exception_Thrown,
            Self::InsufficientMemory => s::Insufficient_Memory,
            Self::InternalError => s::Internal_Error,
            Self::Unknown(c) => c,
        }
    }

    /// Converged, to the full or the acceptable tolerance.
    pub fn is_success(self) -> bool {
        matches!(self, Self::SolveSucceeded | Self::SolvedToAcceptableLevel)
    }

    /// A short snake_case name, stable for logs and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::SolveSucceeded => "solve_succeeded",
            Self::SolvedToAcceptableLevel => "solved_to_acceptable_level",
            Self::InfeasibleProblemDetected => "infeasible_problem_detected",
            Self::SearchDirectionBecomesTooSmall => "search_direction_becomes_too_small",
            Self::DivergingIterates => "diverging_iterates",
            Self::UserRequestedStop => "user_requested_stop",
            Self::FeasiblePointFound => "feasible_point_found",
            Self::MaximumIterationsExceeded => "maximum_iterations_exceeded",
            Self::RestorationFailed => "restoration_failed",
            Self::ErrorInStepComputation => "error_in_step_computation",
            Self::MaximumCpuTimeExceeded => "maximum_cpu_time_exceeded",
            Self::NotEnoughDegreesOfFreedom => "not_enough_degrees_of_freedom",
            Self::InvalidProblemDefinition => "invalid_problem_definition",
            Self::InvalidOption => "invalid_option",
            Self::InvalidNumberDetected => "invalid_number_detected",
            Self::UnrecoverableException => "unrecoverable_exception",
            Self::NonIpoptExceptionThrown => "non_ipopt_exception_thrown",
            Self::InsufficientMemory => "insufficient_memory",
            Self::InternalError => "internal_error",
            Self::Unknown(_) => "unknown",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unknown(c) => write!(f, "unknown ({c})"),
            other => f.write_str(other.name()),
        }
    }
}
