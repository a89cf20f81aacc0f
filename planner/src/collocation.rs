//! The collocation of the dynamics (Fahroo & Ross 2002; paper §II-C, docs/design.md §2): the
//! first-order autopilot model `ẋ = K (u − x)` imposed at the CGL nodes of a phase of duration
//! `T`, with the derivative of the state polynomial taken by the differentiation matrix `D` on
//! `τ ∈ [0, 1]`:
//!
//! `Σ_j D_ij x_j − T K (u_i − x_i) = 0` per node `i` and axis.
//!
//! The `D x` part is linear; the rest is one bilinear element per node and axis
//! ([`CollocationDynamics`]), so its exact Hessian is two entries.

use crate::cgl::Cgl;
use autodiff::{Element, NlpBuilder, Target};
use num_dual::DualNum;

/// The bilinear part of the collocation row of one axis at one node: `−T K (u − x)`
/// (the `Σ_j D_ij x_j` part is a linear term).
///
/// Variables: `[T, u, x]`.
#[derive(Debug, Clone)]
pub struct CollocationDynamics {
    /// The autopilot gain `K` of this axis.
    pub gain: f64,
}

impl Element<3> for CollocationDynamics {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 3]) -> D {
        v[0] * (v[1] - v[2]) * -self.gain
    }

    /// Only `∂²f/∂T∂u` and `∂²f/∂T∂x` are not zero: `(1, 0)` and `(2, 0)`.
    fn hessian_is_zero(a: usize, b: usize) -> bool {
        b != 0 || a == 0
    }

    /// Closed form: `f = −K T (u − x)`, `∇f = −K (u − x, T, −T)`, and the Hessian's only entries
    /// `∂²f/∂T∂u = −K`, `∂²f/∂T∂x = K`.
    fn second_order(&self, v: &[f64; 3], grad: &mut [f64; 3], hess: &mut [f64]) -> f64 {
        let k = self.gain;
        let d = v[1] - v[2];
        *grad = [-k * d, -k * v[0], k * v[0]];
        // Packed (0,0) (1,0) (1,1) (2,0) (2,1) (2,2).
        hess.copy_from_slice(&[0.0, -k, 0.0, k, 0.0, 0.0]);
        v[0] * d * -k
    }
}

/// The collocation rows of one phase, added to `b`: for every node `i` and axis `a`, the row
/// `Σ_j D_ij x_j − T K_a (u_i − x_i) = 0`. `x(i, a)` and `u(i, a)` are the variable indices of
/// the state and the control at node `i`, `t` that of the phase duration. Returns the bilinear
/// elements, to be added as one group with the other phases'.
pub fn add_rows(
    b: &mut NlpBuilder,
    cgl: &Cgl,
    gains: [f64; 3],
    x: impl Fn(usize, usize) -> usize,
    u: impl Fn(usize, usize) -> usize,
    t: usize,
) -> Vec<(CollocationDynamics, [usize; 3], Target)> {
    let nodes = cgl.degree() + 1;
    let mut elements = Vec::with_capacity(3 * nodes);
    for i in 0..nodes {
        for (a, &gain) in gains.iter().enumerate() {
            let row = b.add_constraint(0.0, 0.0);
            for j in 0..nodes {
                let d = cgl.d(i, j);
                if d != 0.0 {
                    b.add_linear(Target::Constraint(row), x(j, a), d);
                }
            }
            elements.push((
                CollocationDynamics { gain },
                [t, u(i, a), x(i, a)],
                Target::Constraint(row),
            ));
        }
    }
    elements
}

/// The control that makes a node satisfy its collocation row: `u = x + ẋ/K` with
/// `ẋ = (D x)_i / T`, from the state `x`, its derivative `dx_dtau = (D x)_i` on `τ ∈ [0, 1]`,
/// the phase duration `t` and the gain `k`.
pub fn consistent_control(x: f64, dx_dtau: f64, t: f64, k: f64) -> f64 {
    x + dx_dtau / (t * k)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form second order is the full dual-number one.
    #[test]
    fn the_closed_form_hessian_is_the_dual_numbers_one() {
        let e = CollocationDynamics { gain: 1.7 };
        for x in [[6.0, 0.3, -0.2], [0.5, -1.0, 2.0], [2.0, 0.0, 0.0]] {
            let (mut g, mut h) = ([0.0; 3], [f64::NAN; 6]);
            let (mut gd, mut hd) = ([0.0; 3], [0.0; 6]);
            let v = e.second_order(&x, &mut g, &mut h);
            let vd = autodiff::dual_second_order(&e, &x, &mut gd, &mut hd);
            assert_eq!((v, g, h), (vd, gd, hd));
        }
    }

    /// Variables of one phase of degree `n`: `x` (3 per node), `u` (3 per node), `T`.
    fn phase(n: usize) -> (Cgl, autodiff::Nlp) {
        let cgl = Cgl::new(n).unwrap();
        let nodes = n + 1;
        let mut b = NlpBuilder::new(6 * nodes + 1);
        let elements = add_rows(
            &mut b,
            &cgl,
            [0.5, 1.0, 2.0],
            |i, a| 3 * i + a,
            |i, a| 3 * nodes + 3 * i + a,
            6 * nodes,
        );
        b.add_group(elements);
        (cgl, b.build().unwrap())
    }

    #[test]
    fn a_polynomial_flown_with_its_own_controls_satisfies_every_row() {
        // x_a(t) = c_a t³ on t ∈ [0, T], T = 2: ẋ = 3 c_a t², and the model ẋ = K (u − x) holds
        // with u = x + ẋ/K, written here from the closed form, not from the code under test.
        let (n, t_end, gains, c) = (8, 2.0, [0.5, 1.0, 2.0], [1.0, -0.5, 0.25]);
        let (cgl, mut nlp) = phase(n);
        let nodes = n + 1;
        let mut v = vec![0.0; 6 * nodes + 1];
        for (i, &tau) in cgl.nodes().iter().enumerate() {
            let t: f64 = tau * t_end;
            for a in 0..3 {
                let x = c[a] * t.powi(3);
                v[3 * i + a] = x;
                v[3 * nodes + 3 * i + a] = x + 3.0 * c[a] * t * t / gains[a];
            }
        }
        v[6 * nodes] = t_end;
        let mut g = vec![0.0; 3 * nodes];
        nlp.constraints_at(&v, &mut g);
        assert!(g.iter().all(|r| r.abs() < 1e-11), "{g:?}");
        // The rows see the dynamics: the same controls with T = 3 violate them.
        v[6 * nodes] = 3.0;
        nlp.constraints_at(&v, &mut g);
        assert!(g.iter().any(|r| r.abs() > 0.1), "{g:?}");
    }

    #[test]
    fn the_consistent_control_inverts_the_model() {
        // x(τ) = τ² on a phase of T = 2 with K = 0.5: ẋ = 2τ/T = τ, u = x + ẋ/K = τ² + 2τ.
        let tau: f64 = 0.3;
        let u = consistent_control(tau * tau, 2.0 * tau, 2.0, 0.5);
        assert!((u - (tau * tau + 2.0 * tau)).abs() < 1e-15);
    }
}
