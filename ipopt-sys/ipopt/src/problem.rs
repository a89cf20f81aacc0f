use crate::error::EvalError;

/// Index type of sparse structures, as Ipopt's C interface wants it (`int`).
pub type Index = i32;

/// A nonlinear program `min f(x)  s.t.  g_L ≤ g(x) ≤ g_U,  x_L ≤ x ≤ x_U`.
///
/// Evaluation methods take `&mut self` so that an implementation can cache work between the
/// separate calls Ipopt makes at the same point (`new_x == false` means `x` has not changed since
/// the previous call of any evaluation method).
///
/// Infinite bounds are written as `f64::INFINITY` / `f64::NEG_INFINITY` (any value beyond ±1e19 is
/// infinite for Ipopt).
pub trait Problem {
    /// Number of variables `n`.
    fn num_variables(&self) -> usize;
    /// Number of constraints `m`.
    fn num_constraints(&self) -> usize;
    /// Fills the variable bounds (length `n`) and constraint bounds (length `m`).
    fn bounds(
        &self,
        x_lower: &mut [f64],
        x_upper: &mut [f64],
        g_lower: &mut [f64],
        g_upper: &mut [f64],
    );
    /// Fills the starting point of a cold solve (length `n`).
    fn initial_point(&self, x: &mut [f64]);

    /// The objective `f(x)`.
    fn objective(&mut self, x: &[f64], new_x: bool) -> Result<f64, EvalError>;
    /// The gradient `∇f(x)` (length `n`).
    fn objective_gradient(
        &mut self,
        x: &[f64],
        new_x: bool,
        grad: &mut [f64],
    ) -> Result<(), EvalError>;
    /// The constraint values `g(x)` (length `m`).
    fn constraints(&mut self, x: &[f64], new_x: bool, g: &mut [f64]) -> Result<(), EvalError>;

    /// Number of structural nonzeros of the constraint Jacobian.
    fn jacobian_nonzeros(&self) -> usize;
    /// Row and column (0-based) of every Jacobian nonzero, in the order of [`Problem::jacobian_values`].
    fn jacobian_structure(&self, rows: &mut [Index], cols: &mut [Index]);
    /// Values of the Jacobian nonzeros at `x`.
    fn jacobian_values(
        &mut self,
        x: &[f64],
        new_x: bool,
        values: &mut [f64],
    ) -> Result<(), EvalError>;

    /// Number of nonzeros of the lower triangle of the Hessian of the Lagrangian; 0 when the problem
    /// provides no Hessian (then set `hessian_approximation limited-memory`).
    fn hessian_nonzeros(&self) -> usize {
        0
    }
    /// Row and column of every lower-triangular (`row ≥ col`) Hessian nonzero.
    fn hessian_structure(&self, _rows: &mut [Index], _cols: &mut [Index]) {}
    /// Values of `σ ∇²f(x) + Σ λ_i ∇²g_i(x)` at the structure's positions.
    fn hessian_values(
        &mut self,
        _x: &[f64],
        _new_x: bool,
        _obj_factor: f64,
        _lambda: &[f64],
        _new_lambda: bool,
        _values: &mut [f64],
    ) -> Result<(), EvalError> {
        Err(EvalError::new(
            "this problem provides no Hessian; set `hessian_approximation limited-memory`",
        ))
    }
}
