//! Classic test problems, hand-coded against [`Problem`], for tests, examples and benchmarks.

use crate::error::EvalError;
use crate::problem::{Index, Problem};

/// Hock–Schittkowski problem 71:
/// `min x₁x₄(x₁+x₂+x₃) + x₃  s.t.  x₁x₂x₃x₄ ≥ 25,  Σxᵢ² = 40,  1 ≤ x ≤ 5`, from `(1, 5, 5, 1)`.
/// Optimum `f* = 17.0140173`, `x* ≈ (1, 4.743, 3.821, 1.379)`.
#[derive(Debug, Clone, Default)]
pub struct Hs071;

impl Hs071 {
    /// The optimal objective value.
    pub const OPTIMUM: f64 = 17.014_017_140_224_13;
    /// The optimal point.
    pub const SOLUTION: [f64; 4] = [1.0, 4.742_999_637_9, 3.821_149_984_3, 1.379_408_293_3];
}

impl Problem for Hs071 {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        xl.fill(1.0);
        xu.fill(5.0);
        gl.copy_from_slice(&[25.0, 40.0]);
        gu.copy_from_slice(&[f64::INFINITY, 40.0]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[1.0, 5.0, 5.0, 1.0]);
    }
    fn objective(&mut self, x: &[f64], _: bool) -> Result<f64, EvalError> {
        Ok(x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2])
    }
    fn objective_gradient(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = x[0] * x[3] + x[3] * (x[0] + x[1] + x[2]);
        g[1] = x[0] * x[3];
        g[2] = x[0] * x[3] + 1.0;
        g[3] = x[0] * (x[0] + x[1] + x[2]);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], _: bool, g: &mut [f64]) -> Result<(), EvalError> {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x.iter().map(|v| v * v).sum();
        Ok(())
    }
    fn jacobian_nonzeros(&self) -> usize {
        8
    }
    fn jacobian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        for k in 0..8 {
            rows[k] = (k / 4) as Index;
            cols[k] = (k % 4) as Index;
        }
    }
    fn jacobian_values(&mut self, x: &[f64], _: bool, v: &mut [f64]) -> Result<(), EvalError> {
        v[0] = x[1] * x[2] * x[3];
        v[1] = x[0] * x[2] * x[3];
        v[2] = x[0] * x[1] * x[3];
        v[3] = x[0] * x[1] * x[2];
        for i in 0..4 {
            v[4 + i] = 2.0 * x[i];
        }
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        10
    }
    fn hessian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        let mut k = 0;
        for r in 0..4 {
            for c in 0..=r {
                rows[k] = r;
                cols[k] = c;
                k += 1;
            }
        }
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        _: bool,
        s: f64,
        l: &[f64],
        _: bool,
        v: &mut [f64],
    ) -> Result<(), EvalError> {
        // Lower triangle, row by row: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3).
        v[0] = s * 2.0 * x[3] + l[1] * 2.0;
        v[1] = s * x[3] + l[0] * x[2] * x[3];
        v[2] = l[1] * 2.0;
        v[3] = s * x[3] + l[0] * x[1] * x[3];
        v[4] = l[0] * x[0] * x[3];
        v[5] = l[1] * 2.0;
        v[6] = s * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
        v[7] = s * x[0] + l[0] * x[0] * x[2];
        v[8] = s * x[0] + l[0] * x[0] * x[1];
        v[9] = l[1] * 2.0;
        Ok(())
    }
}
