//! The evaluation cache: each tier computed at most once per point, the Hessian tier filling the
//! others, multipliers never cached, and `group_mut` invalidating.

mod common;

use autodiff::{DualNum, Element, GroupId, Nlp, NlpBuilder, Target};
use common::{planner_point, planner_shaped};
use ipopt::Problem;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// `c · x₀² x₁`, counting its evaluations per derivative order (`D::NDERIV`: 0 for `f64`, 1 for
/// first-order, 2 for second-order duals).
#[derive(Clone)]
struct Counted {
    c: f64,
    calls: Arc<[AtomicUsize; 3]>,
}

impl Element<2> for Counted {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
        self.calls[D::NDERIV].fetch_add(1, Ordering::Relaxed);
        x[0] * x[0] * x[1] * self.c
    }
}

struct Fixture {
    nlp: Nlp,
    id: GroupId<Counted, 2>,
    calls: Arc<[AtomicUsize; 3]>,
}

impl Fixture {
    /// Three instances: one in the objective, two in constraint 0; one linear term in each.
    fn new() -> Self {
        let calls = Arc::new([
            AtomicUsize::new(0),
            AtomicUsize::new(0),
            AtomicUsize::new(0),
        ]);
        let e = |c| Counted {
            c,
            calls: calls.clone(),
        };
        let mut b = NlpBuilder::new(3);
        let row = b.add_constraint(0.0, 1.0);
        let id = b.add_group(vec![
            (e(1.0), [0, 1], Target::Objective),
            (e(2.0), [1, 2], Target::Constraint(row)),
            (e(-1.0), [2, 0], Target::Constraint(row)),
        ]);
        b.add_linear(Target::Objective, 2, 1.0);
        b.add_linear(Target::Constraint(row), 1, 1.0);
        Self {
            nlp: b.build().expect("builds"),
            id,
            calls,
        }
    }

    /// Evaluations per order since the last call.
    fn take(&self) -> [usize; 3] {
        std::array::from_fn(|k| self.calls[k].swap(0, Ordering::Relaxed))
    }

    fn hessian(&mut self, x: &[f64], new_x: bool, sigma: f64, lambda: f64) -> Vec<f64> {
        let mut h = vec![0.0; self.nlp.hessian_nonzeros()];
        self.nlp
            .hessian_values(x, new_x, sigma, &[lambda], true, &mut h)
            .expect("H");
        h
    }

    /// `∇f` and `J` at `x`, gradient first (as Ipopt asks for them at an accepted point).
    fn derivatives(&mut self, x: &[f64], new_x: bool) -> (Vec<f64>, Vec<f64>) {
        let mut grad = vec![0.0; 3];
        self.nlp
            .objective_gradient(x, new_x, &mut grad)
            .expect("grad");
        let mut jac = vec![0.0; self.nlp.jacobian_nonzeros()];
        self.nlp.jacobian_values(x, false, &mut jac).expect("J");
        (grad, jac)
    }

    /// `(f, g, ∇f, J)` through the `Problem` methods.
    fn first(&mut self, x: &[f64], new_x: bool) -> (f64, Vec<f64>, Vec<f64>, Vec<f64>) {
        let f = self.nlp.objective(x, new_x).expect("f");
        let mut g = vec![0.0; 1];
        self.nlp.constraints(x, false, &mut g).expect("g");
        let mut grad = vec![0.0; 3];
        self.nlp
            .objective_gradient(x, false, &mut grad)
            .expect("grad");
        let mut jac = vec![0.0; self.nlp.jacobian_nonzeros()];
        self.nlp.jacobian_values(x, false, &mut jac).expect("J");
        (f, g, grad, jac)
    }
}

const X: [f64; 3] = [1.5, -0.5, 2.0];
const Y: [f64; 3] = [0.25, 1.0, -3.0];

#[test]
fn each_tier_is_computed_once_per_point() {
    let mut t = Fixture::new();
    let f = t.nlp.objective(&X, true).expect("f");
    assert_eq!(f, 1.5 * 1.5 * -0.5 + 2.0);
    assert_eq!(
        t.take(),
        [3, 0, 0],
        "values: one f64 evaluation per instance"
    );
    let mut g = [0.0];
    t.nlp.constraints(&X, false, &mut g).expect("g");
    t.nlp.objective(&X, false).expect("f");
    assert_eq!(t.take(), [0, 0, 0], "values are cached");
    let mut grad = [0.0; 3];
    t.nlp
        .objective_gradient(&X, false, &mut grad)
        .expect("grad");
    assert_eq!(
        t.take(),
        [0, 3, 0],
        "first derivatives: one dual evaluation per instance"
    );
    let mut jac = vec![0.0; t.nlp.jacobian_nonzeros()];
    t.nlp.jacobian_values(&X, false, &mut jac).expect("J");
    t.nlp
        .objective_gradient(&X, false, &mut grad)
        .expect("grad");
    assert_eq!(t.take(), [0, 0, 0]);
    let h1 = t.hessian(&X, false, 1.0, 1.0);
    assert_eq!(t.take(), [0, 0, 1 + 2]);
    // Other multipliers at the same point: no element evaluation, and H is linear in (σ, λ).
    let h2 = t.hessian(&X, false, 2.0, -3.0);
    let ho = t.hessian(&X, false, 1.0, 0.0);
    assert_eq!(
        t.take(),
        [0, 0, 0],
        "element Hessians are cached, multipliers are not"
    );
    for ((a, b), o) in h1.iter().zip(&h2).zip(&ho) {
        let con = a - o;
        assert!(
            (b - (2.0 * o - 3.0 * con)).abs() < 1e-12,
            "{h1:?} {h2:?} {ho:?}"
        );
    }
    assert!(h1.iter().zip(&h2).any(|(a, b)| a != b));
}

#[test]
fn the_hessian_tier_first_fills_the_others() {
    let mut t = Fixture::new();
    let mut reference = Fixture::new();
    let expected = reference.first(&Y, true);
    reference.take();
    t.hessian(&Y, true, 1.0, 1.0);
    assert_eq!(t.take(), [0, 0, 3]);
    let got = t.first(&Y, false);
    assert_eq!(
        t.take(),
        [0, 0, 0],
        "f, g, ∇f and J come from the Hessian tier"
    );
    assert_eq!(got, expected);
    // And the values-first order at a new point, then the Hessian: each tier once.
    t.first(&X, true);
    t.hessian(&X, false, 1.0, 1.0);
    t.first(&X, false);
    assert_eq!(t.take(), [3, 3, 3]);
}

#[test]
fn an_eager_hessian_comes_with_the_first_derivatives() {
    let mut t = Fixture::new();
    assert!(!t.nlp.eager_hessian(), "off by default");
    t.nlp.set_eager_hessian(true);
    let f = t.nlp.objective(&X, true).expect("f");
    assert_eq!(
        t.take(),
        [0, 0, 3],
        "the values at a new point come from the second-order pass"
    );
    let (grad, jac) = t.derivatives(&X, false);
    let h = t.hessian(&X, false, 1.0, 1.0);
    assert_eq!(
        t.take(),
        [0, 0, 0],
        "∇f, J and H at the same point need no pass of their own"
    );
    // The closed forms of f = x₀²x₁ + x₂ and g = 2 x₁² x₂ − x₂² x₀ + x₁ at X = (1.5, −0.5, 2).
    let [x0, x1, x2] = X;
    assert_eq!(f, x0 * x0 * x1 + x2);
    let mut g = [0.0];
    t.nlp.constraints(&X, false, &mut g).expect("g");
    assert_eq!(t.take(), [0, 0, 0]);
    assert!(
        (g[0] - (2.0 * x1 * x1 * x2 - x2 * x2 * x0 + x1)).abs() < 1e-14,
        "{g:?}"
    );
    let expected_grad = [2.0 * x0 * x1, x0 * x0, 1.0];
    for (a, b) in grad.iter().zip(&expected_grad) {
        assert!((a - b).abs() < 1e-14, "{grad:?} {expected_grad:?}");
    }
    assert!(jac.iter().any(|&v| (v + x2 * x2).abs() < 1e-14), "{jac:?}");
    // The lazy order gives the same numbers.
    let mut lazy = Fixture::new();
    let (_, jac_lazy) = lazy.derivatives(&X, true);
    assert_eq!(lazy.take(), [0, 3, 0]);
    assert_eq!(jac, jac_lazy);
    assert_eq!(h, lazy.hessian(&X, false, 1.0, 1.0));
    // Without an exact Hessian nothing would ask for it: the first-order pass again.
    t.nlp.set_hessian_mode(autodiff::HessianMode::LimitedMemory);
    t.derivatives(&Y, true);
    assert_eq!(t.take(), [0, 3, 0]);
}

#[test]
fn a_point_is_new_if_ipopt_says_so_or_if_it_differs() {
    let mut t = Fixture::new();
    t.nlp.objective(&X, true).expect("f");
    t.nlp.objective(&X, true).expect("f");
    assert_eq!(t.take(), [6, 0, 0], "new_x = true recomputes");
    // new_x = false but another point (a caller that got new_x wrong): recompute, right values.
    let fy = t.nlp.objective(&Y, false).expect("f");
    assert_eq!(t.take(), [3, 0, 0]);
    assert_eq!(fy, 0.25 * 0.25 * 1.0 - 3.0);
}

#[test]
fn group_mut_changes_the_values_and_invalidates_the_cache() {
    let mut t = Fixture::new();
    let (f0, g0, grad0, _) = t.first(&X, true);
    let h0 = t.hessian(&X, false, 1.0, 1.0);
    t.take();
    assert_eq!(t.nlp.group(t.id).len(), 3);
    assert_eq!(t.nlp.group(t.id)[1].c, 2.0);
    t.nlp.group_mut(t.id)[0].c = 3.0; // objective instance: x₀²x₁ · 3
    t.nlp.group_mut(t.id)[1].c = 0.0; // constraint instance vanishes
    let (f1, g1, grad1, _) = t.first(&X, false);
    let h1 = t.hessian(&X, false, 1.0, 1.0);
    assert_eq!(
        t.take(),
        [3, 3, 3],
        "recomputed although x and new_x say 'same point'"
    );
    let q = 1.5 * 1.5 * -0.5;
    assert_eq!(f1 - f0, 2.0 * q);
    assert_eq!(g1[0] - g0[0], -2.0 * (-0.5 * -0.5 * 2.0));
    assert_eq!(grad1[0], 3.0 * grad0[0]);
    assert_ne!(h1, h0);
    // The objective-only Hessian scaled by 3.
    let ho = t.hessian(&X, false, 1.0, 0.0);
    let mut fresh = Fixture::new();
    let ho0 = fresh.hessian(&X, true, 1.0, 0.0);
    for (a, b) in ho.iter().zip(&ho0) {
        assert_eq!(*a, 3.0 * b);
    }
}

#[test]
fn group_ids_belong_to_their_problem() {
    let a = Fixture::new();
    let b = Fixture::new();
    assert!(a.nlp.try_group(b.id).is_none());
    assert!(a.nlp.try_group(a.id).is_some());
    let clone = a.nlp.clone();
    assert_eq!(clone.group(a.id).len(), 3);
}

#[test]
fn moving_an_obstacle_changes_the_segment_constraints() {
    let nodes = 6;
    let mut p = planner_shaped(nodes);
    let x = planner_point(nodes, 0.0);
    let m = p.nlp.num_constraints();
    let mut g0 = vec![0.0; m];
    p.nlp.constraints_at(&x, &mut g0);
    for seg in p.nlp.group_mut(p.segments) {
        seg.p[2] += 0.3;
    }
    let mut g1 = vec![0.0; m];
    p.nlp.constraints_at(&x, &mut g1);
    assert_eq!(
        g0[..3 * nodes],
        g1[..3 * nodes],
        "collocation rows unchanged"
    );
    // Segments whose closest point to the obstacle lies outside them are gated off (≈ 0) either
    // way; the ones near the obstacle change.
    let changed = g0[3 * nodes..]
        .iter()
        .zip(&g1[3 * nodes..])
        .filter(|(a, b)| (*a - *b).abs() > 1e-3)
        .count();
    assert!(changed >= 2, "{g0:?} {g1:?}");
}

#[test]
fn nlp_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Nlp>();
}

/// `x₀ x₁`.
#[derive(Clone)]
struct Product;

impl Element<2> for Product {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
        x[0] * x[1]
    }
}

/// `x²`.
#[derive(Clone)]
struct Square;

impl Element<1> for Square {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 1]) -> D {
        x[0] * x[0]
    }
}

/// The gradient and Jacobian entries that several writes share are summed, and each pass
/// starts from the constant parts again, not from what the last pass left: two instances of a
/// group on the same pair of variables, an instance whose two variables are one, a second group
/// on an entry of the first, and linear terms under all of them. Against the closed forms, at
/// three points in turn, with and without the eager Hessian (the second- and first-order passes).
#[test]
fn shared_derivative_entries_are_summed_afresh_at_every_point() {
    for eager in [false, true] {
        let mut b = NlpBuilder::new(3);
        let (r0, r1) = (b.add_constraint(0.0, 1.0), b.add_constraint(0.0, 1.0));
        b.add_linear(Target::Constraint(r0), 0, 2.0);
        b.add_linear(Target::Constraint(r0), 1, 1.5);
        b.add_linear(Target::Constraint(r1), 2, -1.0);
        b.add_linear(Target::Objective, 1, 0.5);
        b.add_group(vec![
            (Product, [0, 1], Target::Constraint(r0)),
            (Product, [1, 0], Target::Constraint(r0)),
            (Product, [2, 2], Target::Constraint(r1)),
            (Product, [0, 2], Target::Objective),
            (Product, [2, 0], Target::Objective),
        ]);
        b.add_group(vec![
            (Square, [1], Target::Constraint(r0)),
            (Square, [1], Target::Objective),
        ]);
        let mut nlp = b.build().expect("builds");
        nlp.set_eager_hessian(eager);
        let mut rows = vec![0; nlp.jacobian_nonzeros()];
        let mut cols = rows.clone();
        Problem::jacobian_structure(&nlp, &mut rows, &mut cols);
        assert_eq!((rows, cols), (vec![0, 0, 1], vec![0, 1, 2]));
        for x in [X, Y, X, [-4.0, 0.75, 0.5]] {
            let [x0, x1, x2] = x;
            // g₀ = 2x₀ + 1.5x₁ + 2x₀x₁ + x₁², g₁ = −x₂ + x₂², f = 0.5x₁ + 2x₀x₂ + x₁².
            let want_jac = [2.0 + 2.0 * x1, 1.5 + 2.0 * x0 + 2.0 * x1, -1.0 + 2.0 * x2];
            let want_grad = [2.0 * x2, 0.5 + 2.0 * x1, 2.0 * x0];
            let f = nlp.objective(&x, true).expect("f");
            let mut grad = [0.0; 3];
            nlp.objective_gradient(&x, false, &mut grad).expect("grad");
            let mut jac = [0.0; 3];
            nlp.jacobian_values(&x, false, &mut jac).expect("J");
            assert_eq!(f, 0.5 * x1 + 2.0 * x0 * x2 + x1 * x1, "eager {eager}");
            assert_eq!(grad, want_grad, "eager {eager} at {x:?}");
            assert_eq!(jac, want_jac, "eager {eager} at {x:?}");
        }
    }
}

/// Jacobian and gradient entries that no element touches hold their linear coefficients at
/// every point, and the touched ones between them are reset and summed afresh: a dense linear
/// row with one element in its middle, a row whose linear entry sits before two element entries,
/// and an objective with a linear-only entry. Against the closed forms, at four points in turn,
/// with and without the eager Hessian.
#[test]
fn untouched_linear_entries_keep_their_coefficients_at_every_point() {
    for eager in [false, true] {
        let mut b = NlpBuilder::new(5);
        let (r0, r1) = (b.add_constraint(0.0, 1.0), b.add_constraint(0.0, 1.0));
        for (col, c) in [1.0, 2.0, 3.0, 4.0, 5.0].into_iter().enumerate() {
            b.add_linear(Target::Constraint(r0), col, c);
        }
        b.add_linear(Target::Constraint(r1), 0, -1.0);
        b.add_linear(Target::Objective, 4, 7.0);
        b.add_group(vec![
            (Product, [1, 3], Target::Constraint(r1)),
            (Product, [0, 0], Target::Objective),
        ]);
        b.add_group(vec![(Square, [2], Target::Constraint(r0))]);
        let mut nlp = b.build().expect("builds");
        nlp.set_eager_hessian(eager);
        let mut rows = vec![0; nlp.jacobian_nonzeros()];
        let mut cols = rows.clone();
        Problem::jacobian_structure(&nlp, &mut rows, &mut cols);
        assert_eq!(
            (rows, cols),
            (vec![0, 0, 0, 0, 0, 1, 1, 1], vec![0, 1, 2, 3, 4, 0, 1, 3])
        );
        for x in [
            [1.0, 2.0, 3.0, 4.0, 5.0],
            [-0.5, 0.25, -2.0, 3.5, 1.0],
            [1.0, 2.0, 3.0, 4.0, 5.0],
            [0.0, -1.0, 0.5, -3.0, 2.0],
        ] {
            // g₀ = x₀ + 2x₁ + 3x₂ + 4x₃ + 5x₄ + x₂², g₁ = −x₀ + x₁x₃, f = 7x₄ + x₀².
            let want_jac = [1.0, 2.0, 3.0 + 2.0 * x[2], 4.0, 5.0, -1.0, x[3], x[1]];
            let want_grad = [2.0 * x[0], 0.0, 0.0, 0.0, 7.0];
            let f = nlp.objective(&x, true).expect("f");
            let mut grad = [0.0; 5];
            nlp.objective_gradient(&x, false, &mut grad).expect("grad");
            let mut jac = [0.0; 8];
            nlp.jacobian_values(&x, false, &mut jac).expect("J");
            assert_eq!(f, 7.0 * x[4] + x[0] * x[0], "eager {eager}");
            assert_eq!(grad, want_grad, "eager {eager} at {x:?}");
            assert_eq!(jac, want_jac, "eager {eager} at {x:?}");
        }
    }
}
