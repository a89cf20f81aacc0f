//! The derivative checker finds deliberately wrong derivatives in hand-coded problems and names
//! the entry, also when the entry is missing from the sparsity structure.

use autodiff::{check_derivatives, CheckError, CheckSettings};
use ipopt::test_problems::Hs071;
use ipopt::{EvalError, Index, Problem};

#[derive(Clone, Copy, PartialEq)]
enum Bug {
    None,
    /// `∂f/∂x₃` off by 0.01.
    Gradient,
    /// `∂g₁/∂x₁` off by 0.1 (Jacobian value 5 of the row-major structure).
    JacobianValue,
    /// The Jacobian structure lacks `(0, 2)`.
    JacobianMissing,
    /// The Hessian entry `(2, 1)` (value 4) off by 0.5.
    HessianValue,
    /// The Hessian structure lacks `(3, 0)`.
    HessianMissing,
}

/// HS071 with one bug.
struct Buggy(Bug);

impl Buggy {
    fn jac_keep(&self) -> impl Fn(&usize) -> bool + '_ {
        // Row-major HS071 structure: entry 2 is (0, 2).
        move |&k| !(self.0 == Bug::JacobianMissing && k == 2)
    }
    fn hess_keep(&self) -> impl Fn(&usize) -> bool + '_ {
        // Row-major lower triangle: entry 6 is (3, 0).
        move |&k| !(self.0 == Bug::HessianMissing && k == 6)
    }
}

impl Problem for Buggy {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, a: &mut [f64], b: &mut [f64], c: &mut [f64], d: &mut [f64]) {
        Hs071.bounds(a, b, c, d)
    }
    fn initial_point(&self, x: &mut [f64]) {
        Hs071.initial_point(x)
    }
    fn objective(&mut self, x: &[f64], n: bool) -> Result<f64, EvalError> {
        Hs071.objective(x, n)
    }
    fn objective_gradient(&mut self, x: &[f64], n: bool, g: &mut [f64]) -> Result<(), EvalError> {
        Hs071.objective_gradient(x, n, g)?;
        if self.0 == Bug::Gradient {
            g[3] += 0.01;
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], n: bool, g: &mut [f64]) -> Result<(), EvalError> {
        Hs071.constraints(x, n, g)
    }
    fn jacobian_nonzeros(&self) -> usize {
        (0..8).filter(self.jac_keep()).count()
    }
    fn jacobian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        let (mut r, mut c) = ([0; 8], [0; 8]);
        Hs071.jacobian_structure(&mut r, &mut c);
        for (i, k) in (0..8).filter(self.jac_keep()).enumerate() {
            (rows[i], cols[i]) = (r[k], c[k]);
        }
    }
    fn jacobian_values(&mut self, x: &[f64], n: bool, values: &mut [f64]) -> Result<(), EvalError> {
        let mut v = [0.0; 8];
        Hs071.jacobian_values(x, n, &mut v)?;
        if self.0 == Bug::JacobianValue {
            v[5] += 0.1;
        }
        for (i, k) in (0..8).filter(self.jac_keep()).enumerate() {
            values[i] = v[k];
        }
        Ok(())
    }
    fn hessian_nonzeros(&self) -> usize {
        (0..10).filter(self.hess_keep()).count()
    }
    fn hessian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        let (mut r, mut c) = ([0; 10], [0; 10]);
        Hs071.hessian_structure(&mut r, &mut c);
        for (i, k) in (0..10).filter(self.hess_keep()).enumerate() {
            (rows[i], cols[i]) = (r[k], c[k]);
        }
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        n: bool,
        s: f64,
        l: &[f64],
        nl: bool,
        values: &mut [f64],
    ) -> Result<(), EvalError> {
        let mut v = [0.0; 10];
        Hs071.hessian_values(x, n, s, l, nl, &mut v)?;
        if self.0 == Bug::HessianValue {
            v[4] += 0.5;
        }
        for (i, k) in (0..10).filter(self.hess_keep()).enumerate() {
            values[i] = v[k];
        }
        Ok(())
    }
}

const X: [f64; 4] = [1.3, 4.1, 3.7, 1.9];

fn check(bug: Bug) -> autodiff::CheckReport {
    let report = check_derivatives(&mut Buggy(bug), &X, &CheckSettings::default()).expect("runs");
    println!("{report}");
    report
}

/// Asserts that exactly `block` fails, at `entry`, with about `size` error.
fn assert_fails_at(
    report: &autodiff::CheckReport,
    block: &str,
    entry: (usize, usize),
    size: f64,
    in_structure: bool,
) {
    assert!(!report.passes(1e-6), "{report}");
    for b in &report.blocks {
        if b.block == block {
            assert_eq!(b.worst_entry, Some(entry), "{report}");
            assert_eq!(b.worst_in_structure, in_structure, "{report}");
            assert!(
                (b.max_abs_error - size).abs() < 1e-5 * size.max(1.0),
                "{report}"
            );
        } else {
            assert!(b.max_rel_error < 1e-6, "only {block} is wrong:\n{report}");
        }
    }
}

#[test]
fn a_correct_problem_passes() {
    let r = check(Bug::None);
    assert!(r.passes(1e-6), "{r}");
    assert!(r.worst_rel_error() < 1e-6 && r.worst_rel_error() > 0.0);
}

#[test]
fn a_wrong_gradient_entry_is_found() {
    assert_fails_at(&check(Bug::Gradient), "gradient", (0, 3), 0.01, true);
}

#[test]
fn a_wrong_jacobian_entry_is_found() {
    assert_fails_at(&check(Bug::JacobianValue), "jacobian", (1, 1), 0.1, true);
}

#[test]
fn a_jacobian_entry_missing_from_the_structure_is_found() {
    // ∂(x₀x₁x₂x₃)/∂x₂ = x₀x₁x₃
    // With λ₀ = 0 the Hessian check, which differentiates the analytic Jacobian, does not see
    // row 0; with λ₀ ≠ 0 the missing entry spoils the Hessian block too.
    let settings = CheckSettings {
        multipliers: Some(vec![0.0, 0.5]),
        ..CheckSettings::default()
    };
    let r = check_derivatives(&mut Buggy(Bug::JacobianMissing), &X, &settings).expect("runs");
    println!("{r}");
    assert_fails_at(&r, "jacobian", (0, 2), X[0] * X[1] * X[3], false);
    let r = check(Bug::JacobianMissing);
    assert_eq!(
        r.block("jacobian").and_then(|b| b.worst_entry),
        Some((0, 2))
    );
    assert!(
        r.block("hessian").is_some_and(|b| b.max_rel_error > 1e-3),
        "{r}"
    );
    assert_eq!(r.block("jacobian").map(|b| b.worst_analytic), Some(0.0));
    assert!(r.to_string().contains("(0, 2)*"), "{r}");
}

#[test]
fn a_wrong_hessian_entry_is_found() {
    // σ = 1 and default multipliers; the error is the 0.5 added.
    assert_fails_at(&check(Bug::HessianValue), "hessian", (2, 1), 0.5, true);
}

#[test]
fn a_hessian_entry_missing_from_the_structure_is_found() {
    // H₃₀ = σ(2x₀ + x₁ + x₂) + λ₀x₁x₂.
    let lambda = [0.7, -1.3];
    let settings = CheckSettings {
        objective_factor: 1.0,
        multipliers: Some(lambda.to_vec()),
        ..CheckSettings::default()
    };
    let r = check_derivatives(&mut Buggy(Bug::HessianMissing), &X, &settings).expect("runs");
    println!("{r}");
    let h30 = 2.0 * X[0] + X[1] + X[2] + lambda[0] * X[1] * X[2];
    assert_fails_at(&r, "hessian", (3, 0), h30, false);
    let hb = r.block("hessian").expect("checked");
    assert_eq!(hb.worst_analytic, 0.0);
    assert!((hb.worst_estimate - h30).abs() < 1e-6, "{r}");
    // The default multipliers find it too.
    let r = check(Bug::HessianMissing);
    assert_eq!(
        r.block("hessian").and_then(|b| b.worst_entry),
        Some((3, 0)),
        "{r}"
    );
}

#[test]
fn explicit_multipliers_are_used() {
    // With λ = 0 and σ = 0 the Hessian of the Lagrangian is zero: the Hessian bug is invisible.
    let settings = CheckSettings {
        objective_factor: 0.0,
        multipliers: Some(vec![0.0, 0.0]),
        ..CheckSettings::default()
    };
    let r = check_derivatives(&mut Buggy(Bug::HessianMissing), &X, &settings).expect("runs");
    assert!(r.passes(1e-6), "{r}");
    // With λ = (1, 0), σ = 0: H₃₀ = x₁x₂ is missing.
    let settings = CheckSettings {
        objective_factor: 0.0,
        multipliers: Some(vec![1.0, 0.0]),
        ..CheckSettings::default()
    };
    let r = check_derivatives(&mut Buggy(Bug::HessianMissing), &X, &settings).expect("runs");
    let hb = r.block("hessian").expect("checked");
    assert_eq!(hb.worst_entry, Some((3, 0)));
    assert!((hb.worst_estimate - X[1] * X[2]).abs() < 1e-6, "{r}");
}

#[test]
fn unusable_input_is_an_error() {
    let s = CheckSettings::default();
    assert_eq!(
        check_derivatives(&mut Hs071, &[1.0; 3], &s),
        Err(CheckError::Length {
            what: "x",
            got: 3,
            expected: 4
        })
    );
    let bad = CheckSettings {
        multipliers: Some(vec![1.0]),
        ..CheckSettings::default()
    };
    assert_eq!(
        check_derivatives(&mut Hs071, &X, &bad),
        Err(CheckError::Length {
            what: "multipliers",
            got: 1,
            expected: 2
        })
    );
    let bad = CheckSettings {
        step: 0.0,
        ..CheckSettings::default()
    };
    assert!(matches!(
        check_derivatives(&mut Hs071, &X, &bad),
        Err(CheckError::InvalidSetting { name: "step", .. })
    ));
}
