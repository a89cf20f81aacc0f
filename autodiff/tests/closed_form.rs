//! Gradients and Hessians of closed-form functions, through the element helpers and through the
//! assembled `Nlp` (objective and constraint targets, repeated variables), against hand-derived
//! formulas.

mod common;

use autodiff::{element_gradient, element_hessian, DualNum, Element, Nlp, NlpBuilder, Target};
use common::{Product3, Square};
use ipopt::Problem;

/// `a == e` to 1e-12 relative (exactly, where the hand-derived value is 0).
fn assert_close(a: f64, e: f64, what: &str) {
    assert!(
        a == e || (a - e).abs() <= 1e-12 * e.abs(),
        "{what}: got {a:e}, expected {e:e} (rel. error {:e})",
        (a - e).abs() / e.abs()
    );
}

#[derive(Clone)]
struct Rosenbrock;
impl Element<2> for Rosenbrock {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
        let a = -x[0] + 1.0;
        let b = x[1] - x[0] * x[0];
        a * a + b * b * 100.0
    }
}

#[derive(Clone)]
struct TanhProduct;
impl Element<2> for TanhProduct {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
        (x[0] * x[1]).tanh()
    }
}

#[derive(Clone)]
struct Norm3;
impl Element<3> for Norm3 {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 3]) -> D {
        (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
    }
}

/// Gradient and full Hessian of `f` through an `Nlp` with the element as its only objective
/// instance (σ = 1) and, separately, as its only constraint (λ = −2.5, Hessian divided back).
fn through_nlp<E: Element<K>, const K: usize>(
    e: E,
    x: &[f64; K],
) -> (f64, Vec<f64>, Vec<Vec<f64>>) {
    let vars: [usize; K] = std::array::from_fn(|k| k);
    let mut b = NlpBuilder::new(K);
    b.add_group(vec![(e.clone(), vars, Target::Objective)]);
    let mut obj = b.build().expect("builds");
    let mut b = NlpBuilder::new(K);
    let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
    b.add_group(vec![(e, vars, Target::Constraint(row))]);
    let mut con = b.build().expect("builds");

    let f = obj.objective(x, true).expect("f");
    let mut grad = vec![0.0; K];
    obj.objective_gradient(x, false, &mut grad).expect("grad");
    let h_obj = dense_hessian(&mut obj, x, 1.0, &[]);

    let mut g = [0.0];
    con.constraints(x, true, &mut g).expect("g");
    assert_eq!(g[0], f, "constraint value = objective value");
    let mut jac = vec![0.0; K];
    con.jacobian_values(x, false, &mut jac).expect("J");
    assert_eq!(jac, grad, "Jacobian row = gradient");
    let h_con = dense_hessian(&mut con, x, 7.0, &[-2.5]);
    for (ro, rc) in h_obj.iter().zip(&h_con) {
        for (&a, &c) in ro.iter().zip(rc) {
            assert_close(c / -2.5, a, "λ-weighted constraint Hessian");
        }
    }
    (f, grad, h_obj)
}

/// The assembled lower-triangular Hessian as a dense symmetric matrix.
fn dense_hessian(nlp: &mut Nlp, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<Vec<f64>> {
    let n = nlp.num_variables();
    let (rows, cols) = nlp.hessian_structure();
    let (rows, cols) = (rows.to_vec(), cols.to_vec());
    let mut v = vec![0.0; rows.len()];
    nlp.hessian_values(x, false, sigma, lambda, true, &mut v)
        .expect("H");
    let mut h = vec![vec![0.0; n]; n];
    for ((&r, &c), &v) in rows.iter().zip(&cols).zip(&v) {
        assert!(r >= c, "upper-triangle entry ({r}, {c})");
        h[r as usize][c as usize] += v;
        if r != c {
            h[c as usize][r as usize] += v;
        }
    }
    h
}

fn assert_derivatives<const K: usize>(
    (f, grad, hess): (f64, Vec<f64>, Vec<Vec<f64>>),
    ef: f64,
    eg: [f64; K],
    eh: [[f64; K]; K],
) {
    assert_close(f, ef, "value");
    for k in 0..K {
        assert_close(grad[k], eg[k], &format!("gradient {k}"));
        for l in 0..K {
            assert_close(hess[k][l], eh[k][l], &format!("Hessian ({k}, {l})"));
        }
    }
}

fn check<E: Element<K>, const K: usize>(
    e: E,
    x: [f64; K],
    ef: f64,
    eg: [f64; K],
    eh: [[f64; K]; K],
) {
    // The element helpers...
    let (v, g, h) = element_hessian(&e, &x);
    assert_derivatives(
        (v, g.to_vec(), h.iter().map(|r| r.to_vec()).collect()),
        ef,
        eg,
        eh,
    );
    let (v1, g1) = element_gradient(&e, &x);
    assert_eq!((v1, g1), (v, g), "first- and second-order duals agree");
    // ...and the assembled problem.
    assert_derivatives(through_nlp(e, &x), ef, eg, eh);
}

#[test]
fn rosenbrock() {
    let (x, y) = (-1.2, 1.7);
    let (a, b) = (1.0 - x, y - x * x);
    check(
        Rosenbrock,
        [x, y],
        a * a + 100.0 * b * b,
        [-2.0 * a - 400.0 * x * b, 200.0 * b],
        [
            [2.0 - 400.0 * b + 800.0 * x * x, -400.0 * x],
            [-400.0 * x, 200.0],
        ],
    );
}

#[test]
fn product_xyz() {
    let (x, y, z) = (1.5, -2.25, 3.125);
    check(
        Product3,
        [x, y, z],
        x * y * z,
        [y * z, x * z, x * y],
        [[0.0, z, y], [z, 0.0, x], [y, x, 0.0]],
    );
}

#[test]
fn tanh_of_a_product() {
    let (x, y) = (0.7, -0.45);
    let t = (x * y).tanh();
    let s = 1.0 - t * t; // sech²
    check(
        TanhProduct,
        [x, y],
        t,
        [s * y, s * x],
        [
            [-2.0 * s * t * y * y, s * (1.0 - 2.0 * t * x * y)],
            [s * (1.0 - 2.0 * t * x * y), -2.0 * s * t * x * x],
        ],
    );
}

#[test]
fn sqrt_of_a_sum_of_squares() {
    let p = [1.0, -2.0, 2.5];
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let eh: [[f64; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| ((i == j) as u8 as f64 - p[i] * p[j] / (r * r)) / r)
    });
    check(Norm3, p, r, [p[0] / r, p[1] / r, p[2] / r], eh);
}

#[test]
fn an_instance_listing_a_variable_twice_sums_its_contributions() {
    // Product3 over [x, x, y] is x²y: ∇ = (2xy, x²), H = [[2y, 2x], [2x, 0]]. The local entry
    // (1, 0) lands on the global diagonal (0, 0) and must count twice there.
    let (x, y) = (1.75, -0.6);
    let mut b = NlpBuilder::new(2);
    let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
    b.add_group(vec![(Product3, [0, 0, 1], Target::Constraint(row))]);
    b.add_group(vec![(Product3, [1, 0, 0], Target::Objective)]);
    let mut nlp = b.build().expect("builds");
    let p = [x, y];
    // The objective instance multiplies in the order y·x·x.
    assert_close(nlp.objective_at(&p), x * x * y, "value");
    let mut grad = [0.0; 2];
    nlp.gradient_at(&p, &mut grad);
    assert_close(grad[0], 2.0 * x * y, "∂/∂x");
    assert_close(grad[1], x * x, "∂/∂y");
    let (rows, cols) = nlp.jacobian_structure();
    assert_eq!((rows, cols), (&[0, 0][..], &[0, 1][..]));
    let mut jac = [0.0; 2];
    nlp.jacobian_at(&p, &mut jac);
    assert_eq!(jac, [2.0 * x * y, x * x]);
    // σ = 1 for the objective copy, λ = 3 for the constraint copy: 4 × the Hessian of x²y.
    let h = dense_hessian(&mut nlp, &p, 1.0, &[3.0]);
    let expected = [[8.0 * y, 8.0 * x], [8.0 * x, 0.0]];
    for k in 0..2 {
        for l in 0..2 {
            assert_close(h[k][l], expected[k][l], &format!("Hessian ({k}, {l})"));
        }
    }
    assert_eq!(nlp.hessian_structure().0.len(), 3);
}

#[test]
fn linear_terms_and_constants_add_to_values_and_first_derivatives_only() {
    // f = 2 x₀ − x₁ + 3 + 0.5 x₁²,  g = x₀ + x₀ (two terms on one entry) + x₀x₁x₁ − 1.
    let mut b = NlpBuilder::new(2);
    let row = b.add_constraint(0.0, 0.0);
    b.add_linear(Target::Objective, 0, 2.0);
    b.add_linear(Target::Objective, 1, -1.0);
    b.add_constant(Target::Objective, 3.0);
    b.add_group(vec![(Square { w: 0.5 }, [1], Target::Objective)]);
    b.add_linear(Target::Constraint(row), 0, 1.0);
    b.add_linear(Target::Constraint(row), 0, 1.0);
    b.add_constant(Target::Constraint(row), -1.0);
    b.add_group(vec![(Product3, [0, 1, 1], Target::Constraint(row))]);
    let mut nlp = b.build().expect("builds");
    let p = [1.5, -2.0];
    assert_eq!(nlp.objective_at(&p), 3.0 + 2.0 + 3.0 + 2.0);
    let mut g = [0.0];
    nlp.constraints_at(&p, &mut g);
    assert_eq!(g, [3.0 + 6.0 - 1.0]);
    let mut grad = [0.0; 2];
    nlp.gradient_at(&p, &mut grad);
    assert_eq!(grad, [2.0, -1.0 - 2.0]);
    let mut jac = [0.0; 2];
    nlp.jacobian_at(&p, &mut jac);
    assert_eq!(jac, [2.0 + 4.0, 2.0 * 1.5 * -2.0]);
    // H = σ [[0, 0], [0, 1]] + λ [[0, 2x₁], [2x₁, 2x₀]]; the linear terms add nothing.
    let h = dense_hessian(&mut nlp, &p, 2.0, &[0.5]);
    assert_eq!(h, vec![vec![0.0, -2.0], vec![-2.0, 2.0 + 1.5]]);
}
