//! Error types.

use ipopt::EvalError;
use thiserror::Error;

/// Why [`crate::NlpBuilder::build`] refused the problem.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BuildError {
    /// A linear term or an element instance names a variable that does not exist.
    #[error("{context}: variable index {index} is out of range (the problem has {num_variables} variables)")]
    VariableIndex {
        /// Which term (`"linear term 3"`, `"group 1, instance 7"`).
        context: String,
        /// The offending index.
        index: usize,
        /// `n`.
        num_variables: usize,
    },
    /// A target names a constraint row that was never added.
    #[error("{context}: constraint row {row} is out of range (the problem has {num_constraints} constraints)")]
    ConstraintIndex {
        /// Which term.
        context: String,
        /// The offending row.
        row: usize,
        /// `m`.
        num_constraints: usize,
    },
    /// A vector has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    Length {
        /// Which vector (`"variable lower bounds"`, `"initial point"`...).
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it needs.
        expected: usize,
    },
    /// A bound is NaN.
    #[error("{what} bound {index} is NaN")]
    NanBound {
        /// `"variable"` or `"constraint"`.
        what: &'static str,
        /// Index of the variable or constraint.
        index: usize,
    },
    /// A lower bound exceeds its upper bound.
    #[error("{what} {index}: lower bound {lower} > upper bound {upper}")]
    InvertedBounds {
        /// `"variable"` or `"constraint"`.
        what: &'static str,
        /// Index of the variable or constraint.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A coefficient, constant or starting value is NaN or infinite.
    #[error("{context} is not finite ({value})")]
    NonFinite {
        /// Which number (`"linear term 2 coefficient"`, `"initial point 4"`...).
        context: String,
        /// Its value.
        value: f64,
    },
    /// The problem is too big for Ipopt's 32-bit indices.
    #[error("{what} does not fit Ipopt's 32-bit index")]
    TooLarge {
        /// What overflowed.
        what: &'static str,
    },
}

/// Why [`crate::check_derivatives`] could not run (a failed check is a [`crate::CheckReport`],
/// not an error).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CheckError {
    /// The point or the multipliers have the wrong length.
    #[error("{what} has length {got}, the problem needs {expected}")]
    Length {
        /// `"x"` or `"multipliers"`.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length the problem needs.
        expected: usize,
    },
    /// A setting is unusable (a step that is not a positive finite number, a non-finite factor).
    #[error("invalid check setting `{name}` = {value}")]
    InvalidSetting {
        /// The setting's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The problem's sparsity structure names an entry outside its matrix.
    #[error(
        "{block} structure entry {entry} at ({row}, {col}) is outside the {rows}×{cols} matrix"
    )]
    Structure {
        /// `"jacobian"` or `"hessian"`.
        block: &'static str,
        /// Position of the entry in the structure.
        entry: usize,
        /// Its row.
        row: i64,
        /// Its column.
        col: i64,
        /// Rows of the matrix.
        rows: usize,
        /// Columns of the matrix.
        cols: usize,
    },
    /// A problem method returned an error.
    #[error("`{callback}` failed: {source}")]
    Evaluation {
        /// The [`ipopt::Problem`] method.
        callback: &'static str,
        /// Its error.
        source: EvalError,
    },
}
