//! A finite-difference derivative checker for any [`ipopt::Problem`].
//!
//! * Gradient: central differences of `f`.
//! * Jacobian: central differences of `g`, compared on **every** `(row, col)`, structural zeros
//!   included, so an entry missing from the structure shows up at its `(row, col)`.
//! * Hessian of the Lagrangian `σ ∇²f + Σ λ_i ∇²g_i`: central differences of the *analytic*
//!   `σ ∇f + Jᵀλ`, compared on the whole lower triangle (again including entries missing from the
//!   structure).
//!
//! The error of an entry is `|analytic − fd|` (absolute) and `|analytic − fd| / max(1, |fd|)`
//! (relative: absolute for small entries, relative for large ones). A non-finite value counts as an
//! infinite error.
//!
//! Cost: `2n` points, at each of which `f`, `g`, `∇f` and the Jacobian are evaluated once, plus
//! `O(n (m + n))` work to compare dense columns.

use crate::error::CheckError;
use ipopt::{EvalError, Index, Problem};
use std::fmt;

/// Settings of [`check_derivatives`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckSettings {
    /// The central-difference step, relative: variable `j` moves by
    /// `±step · max(1, |x_j|)`. Default `1e-6` (the truncation error `O(step²)` and the rounding
    /// error `O(ε / step)` are then both near `1e-10` for well-scaled functions).
    pub step: f64,
    /// `σ`, the objective's factor in the Lagrangian whose Hessian is checked. Default `1.0`.
    pub objective_factor: f64,
    /// The constraint multipliers `λ` of the checked Lagrangian (length `m`). Default (`None`):
    /// deterministic pseudo-random numbers in `[-1, 1]`, the same on every run, so that no
    /// constraint's Hessian can hide behind a zero multiplier.
    pub multipliers: Option<Vec<f64>>,
}

impl Default for CheckSettings {
    fn default() -> Self {
        Self {
            step: 1e-6,
            objective_factor: 1.0,
            multipliers: None,
        }
    }
}

/// The comparison of one derivative block.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockReport {
    /// `"gradient"`, `"jacobian"` or `"hessian"`.
    pub block: &'static str,
    /// Largest `|analytic − fd|`.
    pub max_abs_error: f64,
    /// Largest `|analytic − fd| / max(1, |fd|)`.
    pub max_rel_error: f64,
    /// `(row, col)` of the entry with the largest relative error (the row is 0 for the gradient;
    /// `row ≥ col` for the Hessian); `None` if no entry was checked.
    pub worst_entry: Option<(usize, usize)>,
    /// Entries compared (`n` for the gradient, `m·n` for the Jacobian, `n(n+1)/2` for the Hessian).
    pub entries_checked: usize,
    /// The analytic value at the worst entry (0 for an entry outside the structure).
    pub worst_analytic: f64,
    /// The finite-difference estimate at the worst entry.
    pub worst_estimate: f64,
    /// Whether the worst entry is part of the problem's sparsity structure (always `true` for the
    /// gradient). `false` with a large error means a nonzero missing from the structure.
    pub worst_in_structure: bool,
}

impl BlockReport {
    fn new(block: &'static str) -> Self {
        Self {
            block,
            max_abs_error: 0.0,
            max_rel_error: 0.0,
            worst_entry: None,
            entries_checked: 0,
            worst_analytic: 0.0,
            worst_estimate: 0.0,
            worst_in_structure: true,
        }
    }

    /// Records one comparison.
    fn record(&mut self, row: usize, col: usize, analytic: f64, fd: f64, in_structure: bool) {
        let mut abs = (analytic - fd).abs();
        if !abs.is_finite() {
            abs = f64::INFINITY;
        }
        let rel = if abs.is_finite() {
            abs / fd.abs().max(1.0)
        } else {
            f64::INFINITY
        };
        self.entries_checked += 1;
        self.max_abs_error = self.max_abs_error.max(abs);
        if self.worst_entry.is_none() || rel > self.max_rel_error {
            self.max_rel_error = rel;
            self.worst_entry = Some((row, col));
            self.worst_analytic = analytic;
            self.worst_estimate = fd;
            self.worst_in_structure = in_structure;
        }
    }
}

/// What [`check_derivatives`] found: one [`BlockReport`] per checked block, in the order gradient,
/// Jacobian, Hessian. The Hessian block is missing when the problem provides no Hessian
/// (`hessian_nonzeros() == 0` and `hessian_values` returns an error, as in limited-memory mode).
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// The blocks.
    pub blocks: Vec<BlockReport>,
}

impl CheckReport {
    /// The largest relative error of all blocks (0 if nothing was checked).
    pub fn worst_rel_error(&self) -> f64 {
        self.blocks
            .iter()
            .map(|b| b.max_rel_error)
            .fold(0.0, f64::max)
    }

    /// True if every block's relative error is below `tol`.
    pub fn passes(&self, tol: f64) -> bool {
        self.blocks.iter().all(|b| b.max_rel_error < tol)
    }

    /// The block of that name, if it was checked.
    pub fn block(&self, name: &str) -> Option<&BlockReport> {
        self.blocks.iter().find(|b| b.block == name)
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<9} {:>8} {:>12} {:>12}  {:<14} {:>14} {:>14}",
            "block",
            "entries",
            "max abs err",
            "max rel err",
            "worst (r, c)",
            "analytic",
            "finite diff"
        )?;
        for b in &self.blocks {
            let entry = match b.worst_entry {
                Some((r, c)) if b.worst_in_structure => format!("({r}, {c})"),
                Some((r, c)) => format!("({r}, {c})*"),
                None => "-".to_owned(),
            };
            writeln!(
                f,
                "{:<9} {:>8} {:>12.3e} {:>12.3e}  {:<14} {:>14.6e} {:>14.6e}",
                b.block,
                b.entries_checked,
                b.max_abs_error,
                b.max_rel_error,
                entry,
                b.worst_analytic,
                b.worst_estimate
            )?;
        }
        if self.blocks.iter().any(|b| !b.worst_in_structure) {
            writeln!(f, "(* = not in the sparsity structure)")?;
        }
        Ok(())
    }
}

/// A sparse matrix as per-column lists of `(row, position in the values array)`.
struct Columns {
    start: Vec<usize>,
    entries: Vec<(usize, usize)>,
}

impl Columns {
    /// Groups the structure by column; with `lower`, entries are mirrored to `row ≥ col`.
    fn new(
        block: &'static str,
        rows: &[Index],
        cols: &[Index],
        nrows: usize,
        ncols: usize,
        lower: bool,
    ) -> Result<Self, CheckError> {
        let mut rc = Vec::with_capacity(rows.len());
        for (k, (&r, &c)) in rows.iter().zip(cols).enumerate() {
            let (ru, cu) = match (usize::try_from(r), usize::try_from(c)) {
                (Ok(ru), Ok(cu)) if ru < nrows && cu < ncols => (ru, cu),
                _ => {
                    return Err(CheckError::Structure {
                        block,
                        entry: k,
                        row: r.into(),
                        col: c.into(),
                        rows: nrows,
                        cols: ncols,
                    })
                }
            };
            rc.push(if lower {
                (ru.max(cu), ru.min(cu))
            } else {
                (ru, cu)
            });
        }
        let mut start = vec![0; ncols + 1];
        for &(_, c) in &rc {
            start[c + 1] += 1;
        }
        for j in 0..ncols {
            start[j + 1] += start[j];
        }
        let mut fill = start.clone();
        let mut entries = vec![(0, 0); rc.len()];
        for (k, &(r, c)) in rc.iter().enumerate() {
            entries[fill[c]] = (r, k);
            fill[c] += 1;
        }
        Ok(Self { start, entries })
    }

    /// Scatters column `j` of `values` into the dense `out` (duplicates summed) and marks the
    /// structural entries in `mask`.
    fn scatter(&self, j: usize, values: &[f64], out: &mut [f64], mask: &mut [bool]) {
        for &(r, k) in &self.entries[self.start[j]..self.start[j + 1]] {
            out[r] += values[k];
            mask[r] = true;
        }
    }

    /// Undoes [`Columns::scatter`].
    fn clear(&self, j: usize, out: &mut [f64], mask: &mut [bool]) {
        for &(r, _) in &self.entries[self.start[j]..self.start[j + 1]] {
            out[r] = 0.0;
            mask[r] = false;
        }
    }
}

/// Deterministic multipliers in `[-1, 1]` (a 64-bit linear congruential generator, fixed seed).
fn default_multipliers(m: usize) -> Vec<f64> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..m)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            // The top 53 bits as a number in [0, 1), mapped to [-1, 1).
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            2.0 * u - 1.0
        })
        .collect()
}

fn eval<T>(callback: &'static str, r: Result<T, EvalError>) -> Result<T, CheckError> {
    r.map_err(|source| CheckError::Evaluation { callback, source })
}

/// Everything evaluated at one point.
struct Point {
    f: f64,
    g: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    /// `σ ∇f + Jᵀλ`.
    lagrangian_grad: Vec<f64>,
}

impl Point {
    fn new(n: usize, m: usize, nj: usize) -> Self {
        Self {
            f: 0.0,
            g: vec![0.0; m],
            grad: vec![0.0; n],
            jac: vec![0.0; nj],
            lagrangian_grad: vec![0.0; n],
        }
    }

    /// Evaluates `f`, `g`, `∇f`, `J` at `x` (in the order Ipopt tends to use) and `σ∇f + Jᵀλ`.
    fn eval(
        &mut self,
        problem: &mut dyn Problem,
        x: &[f64],
        jac_cols: &[Index],
        jac_rows: &[Index],
        sigma: f64,
        lambda: &[f64],
    ) -> Result<(), CheckError> {
        self.f = eval("objective", problem.objective(x, true))?;
        eval("constraints", problem.constraints(x, false, &mut self.g))?;
        eval(
            "objective_gradient",
            problem.objective_gradient(x, false, &mut self.grad),
        )?;
        eval(
            "jacobian_values",
            problem.jacobian_values(x, false, &mut self.jac),
        )?;
        for (l, g) in self.lagrangian_grad.iter_mut().zip(&self.grad) {
            *l = sigma * g;
        }
        // The structure was validated, so the indices are in range.
        for ((&r, &c), &v) in jac_rows.iter().zip(jac_cols).zip(&self.jac) {
            self.lagrangian_grad[c as usize] += lambda[r as usize] * v;
        }
        Ok(())
    }
}

/// Compares the problem's gradient, Jacobian and Hessian of the Lagrangian at `x` with central
/// finite differences.
///
/// * Gradient: central differences of `f`.
/// * Jacobian: central differences of `g`, compared on **every** `(row, col)`, structural zeros
///   included, so a nonzero missing from the structure shows up at its `(row, col)`.
/// * Hessian of the Lagrangian `σ ∇²f + Σ λ_i ∇²g_i` (σ and λ from `settings`): central
///   differences of the *analytic* `σ ∇f + Jᵀλ`, compared on the whole lower triangle, again
///   including entries missing from the structure. A wrong Jacobian therefore also shows in the
///   Hessian block (unless its row's multiplier is 0). Skipped when the problem has no Hessian.
///
/// The error of an entry is `|analytic − fd|` (absolute) and `|analytic − fd| / max(1, |fd|)`
/// (relative: absolute for entries below 1, relative above). A non-finite value on either side
/// counts as an infinite error. The finite-difference error itself is `O(step²)` times the third
/// derivatives: for strongly curved elements (narrow tanh gates) take a smaller step before
/// blaming the analytic side.
///
/// Cost: `2n` points, at each of which `f`, `g`, `∇f` and the Jacobian are evaluated once, plus
/// `O(n (m + n))` comparisons (about 0.1 s for 400 variables of the planner's shape).
///
/// Every evaluation is made with `new_x = true` at a new point, so caching problems are exercised
/// the way Ipopt does. The finite differences may step slightly outside the variable bounds.
///
/// # Errors
/// A point or multiplier vector of the wrong length, unusable settings, a structure entry outside
/// its matrix, or a problem method returning an error.
pub fn check_derivatives(
    problem: &mut dyn Problem,
    x: &[f64],
    settings: &CheckSettings,
) -> Result<CheckReport, CheckError> {
    let n = problem.num_variables();
    let m = problem.num_constraints();
    if x.len() != n {
        return Err(CheckError::Length {
            what: "x",
            got: x.len(),
            expected: n,
        });
    }
    if !(settings.step.is_finite() && settings.step > 0.0) {
        return Err(CheckError::InvalidSetting {
            name: "step",
            value: settings.step,
        });
    }
    let sigma = settings.objective_factor;
    if !sigma.is_finite() {
        return Err(CheckError::InvalidSetting {
            name: "objective_factor",
            value: sigma,
        });
    }
    let lambda = match &settings.multipliers {
        Some(l) if l.len() != m => {
            return Err(CheckError::Length {
                what: "multipliers",
                got: l.len(),
                expected: m,
            })
        }
        Some(l) => l.clone(),
        None => default_multipliers(m),
    };

    let nj = problem.jacobian_nonzeros();
    let (mut jr, mut jc) = (vec![0; nj], vec![0; nj]);
    problem.jacobian_structure(&mut jr, &mut jc);
    let jac_columns = Columns::new("jacobian", &jr, &jc, m, n, false)?;

    // The analytic Hessian at x (if the problem has one).
    let nh = problem.hessian_nonzeros();
    let (mut hr, mut hc) = (vec![0; nh], vec![0; nh]);
    problem.hessian_structure(&mut hr, &mut hc);
    let hess_columns = Columns::new("hessian", &hr, &hc, n, n, true)?;
    let mut hess = vec![0.0; nh];
    let has_hessian = match problem.hessian_values(x, true, sigma, &lambda, true, &mut hess) {
        Ok(()) => true,
        Err(_) if nh == 0 => false,
        Err(e) => {
            return Err(CheckError::Evaluation {
                callback: "hessian_values",
                source: e,
            })
        }
    };

    let mut at_x = Point::new(n, m, nj);
    at_x.eval(problem, x, &jc, &jr, sigma, &lambda)?;
    let mut plus = Point::new(n, m, nj);
    let mut minus = Point::new(n, m, nj);

    let mut gradient = BlockReport::new("gradient");
    let mut jacobian = BlockReport::new("jacobian");
    let mut hessian = BlockReport::new("hessian");
    let mut dense_j = vec![0.0; m];
    let mut mask_j = vec![false; m];
    let mut dense_h = vec![0.0; n];
    let mut mask_h = vec![false; n];
    let mut xs = x.to_vec();

    for j in 0..n {
        let h = settings.step * x[j].abs().max(1.0);
        xs[j] = x[j] + h;
        let xp = xs[j];
        plus.eval(problem, &xs, &jc, &jr, sigma, &lambda)?;
        xs[j] = x[j] - h;
        let dx = xp - xs[j];
        minus.eval(problem, &xs, &jc, &jr, sigma, &lambda)?;
        xs[j] = x[j];

        gradient.record(0, j, at_x.grad[j], (plus.f - minus.f) / dx, true);

        jac_columns.scatter(j, &at_x.jac, &mut dense_j, &mut mask_j);
        for i in 0..m {
            let fd = (plus.g[i] - minus.g[i]) / dx;
            jacobian.record(i, j, dense_j[i], fd, mask_j[i]);
        }
        jac_columns.clear(j, &mut dense_j, &mut mask_j);

        if has_hessian {
            hess_columns.scatter(j, &hess, &mut dense_h, &mut mask_h);
            for i in j..n {
                let fd = (plus.lagrangian_grad[i] - minus.lagrangian_grad[i]) / dx;
                hessian.record(i, j, dense_h[i], fd, mask_h[i]);
            }
            hess_columns.clear(j, &mut dense_h, &mut mask_h);
        }
    }

    let mut blocks = vec![gradient, jacobian];
    if has_hessian {
        blocks.push(hessian);
    }
    Ok(CheckReport { blocks })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_multipliers_are_deterministic_and_in_range() {
        let a = default_multipliers(1000);
        assert_eq!(a, default_multipliers(1000));
        assert!(a.iter().all(|v| (-1.0..1.0).contains(v)));
        // Spread over the whole interval, not stuck near one value.
        assert!(a.iter().any(|&v| v < -0.9) && a.iter().any(|&v| v > 0.9));
        assert!(a.iter().all(|&v| v != 0.0));
    }

    #[test]
    fn relative_error_is_absolute_below_one() {
        let mut b = BlockReport::new("gradient");
        b.record(0, 0, 0.5, 0.25, true);
        assert_eq!(b.max_rel_error, 0.25);
        b.record(0, 1, 300.0, 200.0, true);
        assert_eq!(b.max_rel_error, 0.5);
        assert_eq!(b.worst_entry, Some((0, 1)));
        b.record(0, 2, f64::NAN, 1.0, true);
        assert_eq!(b.max_rel_error, f64::INFINITY);
        assert_eq!(b.worst_entry, Some((0, 2)));
    }
}
