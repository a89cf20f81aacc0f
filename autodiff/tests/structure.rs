//! The assembled sparsity structures on a problem with deliberately overlapping elements and
//! linear terms, and the builder's validation.

mod common;

use autodiff::{check_derivatives, BuildError, CheckSettings, NlpBuilder, Target};
use common::{planner_shaped, Product3, Square};
use std::collections::BTreeSet;

fn overlapping() -> autodiff::Nlp {
    let mut b = NlpBuilder::new(5);
    let r0 = b.add_constraint(f64::NEG_INFINITY, 1.0);
    let r1 = b.add_constraint(-1.0, 1.0);
    // Row 0: linear terms on (0,1) twice and (0,3); elements on {0,1,2} and {1}.
    b.add_linear(Target::Constraint(r0), 1, 2.0);
    b.add_linear(Target::Constraint(r0), 1, -0.5);
    b.add_linear(Target::Constraint(r0), 3, 1.0);
    b.add_group(vec![
        (Product3, [0, 1, 2], Target::Constraint(r0)),
        (Product3, [2, 1, 0], Target::Constraint(r1)),
        (Product3, [3, 3, 2], Target::Objective),
    ]);
    b.add_group(vec![
        (Square { w: 1.5 }, [1], Target::Constraint(r0)),
        (Square { w: -1.0 }, [4], Target::Objective),
        (Square { w: 2.0 }, [4], Target::Objective),
    ]);
    // Row 1: a linear term on (1,0), also touched by the element.
    b.add_linear(Target::Constraint(r1), 0, 3.0);
    b.add_linear(Target::Objective, 4, 1.0);
    b.build().expect("builds")
}

#[test]
fn overlapping_terms_share_nonzeros() {
    let mut nlp = overlapping();
    let (jr, jc) = nlp.jacobian_structure();
    let jac: Vec<(i32, i32)> = jr.iter().copied().zip(jc.iter().copied()).collect();
    assert_eq!(
        jac,
        vec![(0, 0), (0, 1), (0, 2), (0, 3), (1, 0), (1, 1), (1, 2)],
        "row-major, merged"
    );
    let (hr, hc) = nlp.hessian_structure();
    let hess: Vec<(i32, i32)> = hr.iter().copied().zip(hc.iter().copied()).collect();
    // {0,1,2} blocks of both Product3 rows and Square(1) merge into 6 entries; the objective's
    // Product3 over [3,3,2] gives (2,2) (3,2) (3,3); the two Square(4) share (4,4).
    assert_eq!(
        hess,
        vec![
            (0, 0),
            (1, 0),
            (1, 1),
            (2, 0),
            (2, 1),
            (2, 2),
            (3, 2),
            (3, 3),
            (4, 4)
        ]
    );
    assert!(hess.iter().all(|&(r, c)| r >= c), "lower triangle only");
    assert_eq!(
        hess.iter().collect::<BTreeSet<_>>().len(),
        hess.len(),
        "no duplicate"
    );
    assert_eq!(
        jac.iter().collect::<BTreeSet<_>>().len(),
        jac.len(),
        "no duplicate"
    );

    // The merged entries carry the sum of their contributions.
    let x = [0.5, -1.5, 2.0, 0.75, 3.0];
    let mut j = vec![0.0; jac.len()];
    nlp.jacobian_at(&x, &mut j);
    // ∂g₀/∂x₁ = 2 − 0.5 (linear) + x₀x₂ (product) + 2·1.5·x₁ (square) = 1.5 + 1 − 4.5
    assert_eq!(j[1], 1.5 + 1.0 - 4.5);
    // ∂g₁/∂x₀ = 3 (linear) + x₂x₁ (product) = 3 − 3
    assert_eq!(j[4], 0.0);
    let mut grad = [0.0; 5];
    nlp.gradient_at(&x, &mut grad);
    // f = x₃²x₂ + x₄² + x₄: ∂/∂x₃ = 2x₃x₂, ∂/∂x₄ = 2x₄ + 1
    assert_eq!(grad, [0.0, 0.0, 0.75 * 0.75, 2.0 * 0.75 * 2.0, 7.0]);

    let report = check_derivatives(&mut nlp, &x, &CheckSettings::default()).expect("runs");
    assert!(report.passes(1e-6), "{report}");
}

#[test]
fn the_planner_shaped_problem_has_the_expected_structure_and_correct_derivatives() {
    let nodes = 8;
    let mut p = planner_shaped(nodes);
    let n = 6 * nodes + 1;
    assert_eq!(p.nlp.num_variables(), n);
    assert_eq!(p.nlp.num_constraints(), 3 * nodes + nodes - 1);
    let (jr, jc) = p.nlp.jacobian_structure();
    // Collocation: nodes² linear + u_i and T per row (x_i is already there); segments: 7 each.
    assert_eq!(jr.len(), 3 * nodes * (nodes + 2) + 7 * (nodes - 1));
    let pairs: Vec<_> = jr.iter().zip(jc).collect();
    assert!(
        pairs.windows(2).all(|w| w[0] < w[1]),
        "sorted, no duplicates"
    );
    let (hr, hc) = p.nlp.hessian_structure();
    let pairs: Vec<_> = hr.iter().zip(hc).collect();
    assert!(
        pairs.windows(2).all(|w| w[0] < w[1]),
        "sorted, no duplicates"
    );
    assert!(hr.iter().zip(hc).all(|(r, c)| r >= c));

    let x = common::planner_point(nodes, 0.3);
    let report = check_derivatives(&mut p.nlp, &x, &CheckSettings::default()).expect("runs");
    println!("{report}");
    assert!(report.passes(1e-6), "{report}");
    // The segment elements are not flat at this point (the check would be vacuous otherwise).
    let mut g = vec![0.0; p.nlp.num_constraints()];
    p.nlp.constraints_at(&x, &mut g);
    assert!(g[3 * nodes..].iter().any(|v| v.abs() > 1e-3), "{g:?}");
}

#[test]
fn build_rejects_bad_input() {
    let err = |f: &dyn Fn(&mut NlpBuilder)| {
        let mut b = NlpBuilder::new(3);
        f(&mut b);
        b.build().expect_err("must be rejected")
    };
    assert_eq!(
        err(&|b| b.add_linear(Target::Objective, 3, 1.0)),
        BuildError::VariableIndex {
            context: "linear term 0".into(),
            index: 3,
            num_variables: 3
        }
    );
    assert_eq!(
        err(&|b| {
            b.add_constraint(0.0, 1.0);
            b.add_group(vec![
                (Product3, [0, 1, 2], Target::Constraint(0)),
                (Product3, [0, 7, 2], Target::Constraint(0)),
            ]);
        }),
        BuildError::VariableIndex {
            context: "group 0, instance 1".into(),
            index: 7,
            num_variables: 3
        }
    );
    assert_eq!(
        err(&|b| {
            b.add_constraint(0.0, 1.0);
            b.add_group(vec![(Square { w: 1.0 }, [0], Target::Constraint(1))]);
        }),
        BuildError::ConstraintIndex {
            context: "group 0, instance 0".into(),
            row: 1,
            num_constraints: 1
        }
    );
    assert_eq!(
        err(&|b| b.add_constant(Target::Constraint(0), 1.0)),
        BuildError::ConstraintIndex {
            context: "constant 0".into(),
            row: 0,
            num_constraints: 0
        }
    );
    assert_eq!(
        err(&|b| b.set_variable_bounds(vec![0.0; 2], vec![1.0; 3])),
        BuildError::Length {
            what: "variable lower bounds",
            got: 2,
            expected: 3
        }
    );
    assert_eq!(
        err(&|b| b.set_initial_point(vec![0.0; 4])),
        BuildError::Length {
            what: "initial point",
            got: 4,
            expected: 3
        }
    );
    assert_eq!(
        err(&|b| {
            b.add_constraint(0.0, f64::NAN);
        }),
        BuildError::NanBound {
            what: "constraint",
            index: 0
        }
    );
    assert_eq!(
        err(&|b| b.set_variable_bounds(vec![0.0, 2.0, 0.0], vec![1.0; 3])),
        BuildError::InvertedBounds {
            what: "variable",
            index: 1,
            lower: 2.0,
            upper: 1.0
        }
    );
    assert!(matches!(
        err(&|b| b.add_linear(Target::Objective, 0, f64::INFINITY)),
        BuildError::NonFinite { .. }
    ));
    assert!(matches!(
        err(&|b| b.set_initial_point(vec![0.0, f64::NAN, 0.0])),
        BuildError::NonFinite { .. }
    ));
    // The messages name the problem.
    let e = err(&|b| b.add_linear(Target::Objective, 3, 1.0));
    assert_eq!(
        e.to_string(),
        "linear term 0: variable index 3 is out of range (the problem has 3 variables)"
    );
}

#[test]
fn an_empty_problem_builds() {
    let mut nlp = NlpBuilder::new(2).build().expect("builds");
    assert_eq!(nlp.objective_at(&[1.0, 2.0]), 0.0);
    assert_eq!(nlp.jacobian_structure().0.len(), 0);
    assert_eq!(nlp.hessian_structure().0.len(), 0);
}

/// `w (x₀² + x₁ x₂)`: the Hessian over `[x₀, x₁, x₂]` is `w [[2, 0, 0], [0, 0, 1], [0, 1, 0]]`,
/// so `(1, 0)`, `(1, 1)`, `(2, 0)` and `(2, 2)` are zero everywhere; `WRONG` also declares the
/// nonzero `(2, 1)` zero.
#[derive(Clone)]
struct SquarePlusProduct<const WRONG: bool> {
    w: f64,
}

impl<const WRONG: bool> autodiff::Element<3> for SquarePlusProduct<WRONG> {
    fn eval<D: autodiff::DualNum<Primitive = f64> + Copy>(&self, x: &[D; 3]) -> D {
        (x[0] * x[0] + x[1] * x[2]) * self.w
    }

    fn hessian_is_zero(a: usize, b: usize) -> bool {
        matches!((a, b), (1, 0) | (1, 1) | (2, 0) | (2, 2)) || WRONG && (a, b) == (2, 1)
    }
}

fn declared_zeros<const WRONG: bool>() -> autodiff::Nlp {
    let mut b = NlpBuilder::new(4);
    let r0 = b.add_constraint(f64::NEG_INFINITY, 1.0);
    b.add_group(vec![
        (
            SquarePlusProduct::<WRONG> { w: 2.0 },
            [0, 1, 2],
            Target::Objective,
        ),
        // x₃ twice: the local (1, 0) pair, declared zero, would land on the diagonal (3, 3);
        // the local (2, 1) pair (x₃ · x₁) is the only cross term.
        (
            SquarePlusProduct::<WRONG> { w: -1.5 },
            [3, 3, 1],
            Target::Constraint(r0),
        ),
    ]);
    b.build().expect("builds")
}

/// Pairs an element declares zero ([`autodiff::Element::hessian_is_zero`]) are left out of the
/// Hessian structure, and the Hessian is still exact on the whole lower triangle (the checker
/// compares entries outside the structure too).
#[test]
fn pairs_declared_zero_are_left_out_of_the_hessian_structure() {
    let mut nlp = declared_zeros::<false>();
    let (hr, hc) = {
        let (r, c) = nlp.hessian_structure();
        (r.to_vec(), c.to_vec())
    };
    let hess: BTreeSet<(i32, i32)> = hr.iter().copied().zip(hc.iter().copied()).collect();
    // Instance 1 on [0, 1, 2]: (0, 0) and (2, 1). Instance 2 on [3, 3, 1]: local (0, 0) and
    // (1, 1) is (3, 3) (only (0, 0) kept), local (2, 1) is (3, 1).
    let want: BTreeSet<(i32, i32)> = [(0, 0), (2, 1), (3, 3), (3, 1)].into_iter().collect();
    assert_eq!(hess, want);
    let x = [0.3, -1.2, 0.7, 2.1];
    let report = check_derivatives(&mut nlp, &x, &CheckSettings::default()).expect("checks");
    assert!(report.passes(1e-6), "{report}");
    // The dense Hessian of the Lagrangian at σ = 1, λ = (0.8): 2·(x₀² + x₁ x₂) gives 4 at
    // (0, 0) and 2 at (2, 1); 0.8 · (−1.5)·(x₃² + x₃ x₁) gives −2.4 at (3, 3), −1.2 at (3, 1).
    let mut values = vec![0.0; hr.len()];
    nlp.hessian_at(&x, 1.0, &[0.8], &mut values);
    for ((r, c), v) in hr.iter().zip(&hc).zip(&values) {
        let want = match (r, c) {
            (0, 0) => 4.0,
            (2, 1) => 2.0,
            (3, 3) => -2.4,
            (3, 1) => -1.2,
            _ => unreachable!(),
        };
        assert!((v - want).abs() < 1e-12, "({r}, {c}): {v} against {want}");
    }
}

/// A declaration that is wrong (a nonzero entry declared zero) fails loudly in debug builds.
#[cfg(debug_assertions)]
#[test]
#[should_panic(expected = "is declared zero")]
fn a_wrong_zero_declaration_fails_in_debug_builds() {
    let mut nlp = declared_zeros::<true>();
    let mut values = vec![0.0; nlp.hessian_structure().0.len()];
    nlp.hessian_at(&[0.3, -1.2, 0.7, 2.1], 1.0, &[0.8], &mut values);
}
