//! Elements: small scalar functions written once over any dual-number type, and the three ways
//! this crate evaluates them (plain value, value + gradient, value + gradient + Hessian).

use num_dual::{Dual2SVec64, DualNum, DualSVec64};

/// A small scalar function of `K` variables, written once over any dual number type.
///
/// The same code is evaluated with `f64` (values), [`DualSVec64<K>`] (exact gradients) and
/// [`Dual2SVec64<K>`] (exact gradients and Hessians). An element value carries its own parameters
/// (an obstacle's position, a weight...), which [`crate::Nlp::group_mut`] may change between
/// solves.
///
/// Write constants as `D::from(c)` and scale with `d * c` (a dual number times an `f64`; the
/// reverse order `c * d` does not compile for a generic `D`).
///
/// ```
/// use autodiff::{DualNum, Element};
///
/// /// `w · x₀ · x₁`
/// #[derive(Clone)]
/// struct Bilinear {
///     w: f64,
/// }
///
/// impl Element<2> for Bilinear {
///     fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
///         x[0] * x[1] * self.w
///     }
/// }
///
/// let (v, g, h) = autodiff::element_hessian(&Bilinear { w: 3.0 }, &[2.0, 5.0]);
/// assert_eq!((v, g, h), (30.0, [15.0, 6.0], [[0.0, 3.0], [3.0, 0.0]]));
/// ```
pub trait Element<const K: usize>: Clone + Send + 'static {
    /// The element's value at `x` (the `K` variables the instance was given, in its order).
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; K]) -> D;

    /// Whether the entry `(a, b)`, `a ≥ b`, of this element type's Hessian is zero at every
    /// point, for every instance and parameter value. Default: no entry is.
    ///
    /// The NLP leaves such pairs out of the Hessian structure (unless another element needs the
    /// same pair of variables), so that the KKT matrix Ipopt factors has fewer nonzeros and its
    /// elimination less fill. [`Element::second_order`] still writes the whole packed triangle;
    /// the entries declared zero are not scattered (debug builds check that they are zero).
    fn hessian_is_zero(a: usize, b: usize) -> bool {
        let _ = (a, b);
        false
    }

    /// The value at `x` as a plain `f64`, for the values tier (`f` and `g` at a trial point).
    ///
    /// The default is [`Element::eval`] on `f64`. An element may override it with a cheaper path
    /// to the same number (say, one that reuses work shared with other instances); it must agree
    /// with [`Element::eval`] to rounding, and its tests compare the two.
    fn value(&self, x: &[f64; K]) -> f64 {
        self.eval(x)
    }

    /// The value at `x`, its gradient (into `grad`) and its Hessian's packed lower triangle (into
    /// `hess`, length [`packed_len`]`(K)`, row-major: `(0,0) (1,0) (1,1) (2,0) …`).
    ///
    /// The default, [`dual_second_order`], evaluates [`Element::eval`] with
    /// [`Dual2SVec64<K>`], whose every operation carries a full `K × K` matrix. An element that is
    /// a function of fewer intermediate quantities may override this with the chain rule through
    /// them; the override must be exact, and its tests compare it with [`dual_second_order`].
    fn second_order(&self, x: &[f64; K], grad: &mut [f64; K], hess: &mut [f64]) -> f64 {
        dual_second_order(self, x, grad, hess)
    }
}

/// Where an element's value (or a linear term, or a constant) goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// Added into the objective `f(x)`.
    Objective,
    /// Added into constraint row `g_i(x)` (a row index returned by
    /// [`crate::NlpBuilder::add_constraint`]).
    Constraint(usize),
}

/// Number of entries of the packed lower triangle of a `k × k` matrix: `k (k + 1) / 2`.
pub const fn packed_len(k: usize) -> usize {
    k * (k + 1) / 2
}

/// Position of the lower-triangle entry `(a, b)`, `a ≥ b`, in the row-major packed lower triangle
/// `(0,0) (1,0) (1,1) (2,0) …`.
pub const fn packed_index(a: usize, b: usize) -> usize {
    a * (a + 1) / 2 + b
}

/// The element's value at `x` (plain `f64` evaluation, [`Element::value`]).
pub fn element_value<E: Element<K>, const K: usize>(element: &E, x: &[f64; K]) -> f64 {
    element.value(x)
}

/// The element's value and exact gradient at `x` (forward mode, [`DualSVec64<K>`]).
pub fn element_gradient<E: Element<K>, const K: usize>(
    element: &E,
    x: &[f64; K],
) -> (f64, [f64; K]) {
    let mut grad = [0.0; K];
    let value = first_order(element, x, &mut grad);
    (value, grad)
}

/// The element's value, exact gradient and exact (full, symmetric) Hessian at `x`
/// ([`Dual2SVec64<K>`]).
pub fn element_hessian<E: Element<K>, const K: usize>(
    element: &E,
    x: &[f64; K],
) -> (f64, [f64; K], [[f64; K]; K]) {
    let mut grad = [0.0; K];
    let mut hess = [[0.0; K]; K];
    let d = second_order_dual(element, x);
    let value = d.re;
    if let Some(v1) = d.v1.0 {
        for (k, g) in grad.iter_mut().enumerate() {
            *g = v1[k];
        }
    }
    if let Some(v2) = d.v2.0 {
        for (a, row) in hess.iter_mut().enumerate() {
            for (b, h) in row.iter_mut().enumerate() {
                // Symmetrize from the lower triangle, exactly as the assembled Hessian uses it.
                *h = if a >= b { v2[(a, b)] } else { v2[(b, a)] };
            }
        }
    }
    (value, grad, hess)
}

/// Value and gradient (written into `grad`) with [`DualSVec64<K>`].
#[inline]
pub(crate) fn first_order<E: Element<K>, const K: usize>(
    element: &E,
    x: &[f64; K],
    grad: &mut [f64; K],
) -> f64 {
    let xd: [DualSVec64<K>; K] = std::array::from_fn(|k| DualSVec64::from_re(x[k]).derivative(k));
    let r = element.eval(&xd);
    match r.eps.0 {
        Some(eps) => {
            for (k, g) in grad.iter_mut().enumerate() {
                *g = eps[k];
            }
        }
        None => grad.fill(0.0),
    }
    r.re
}

#[inline]
fn second_order_dual<E: Element<K>, const K: usize>(element: &E, x: &[f64; K]) -> Dual2SVec64<K> {
    let xd: [Dual2SVec64<K>; K] = std::array::from_fn(|k| Dual2SVec64::from_re(x[k]).derivative(k));
    element.eval(&xd)
}

/// Value, gradient (into `grad`) and the packed lower-triangular Hessian (into `hess`, length
/// [`packed_len`]`(K)`) with [`Dual2SVec64<K>`]: the default of [`Element::second_order`].
#[inline]
pub fn dual_second_order<E: Element<K>, const K: usize>(
    element: &E,
    x: &[f64; K],
    grad: &mut [f64; K],
    hess: &mut [f64],
) -> f64 {
    debug_assert_eq!(hess.len(), packed_len(K));
    let r = second_order_dual(element, x);
    match r.v1.0 {
        Some(v1) => {
            for (k, g) in grad.iter_mut().enumerate() {
                *g = v1[k];
            }
        }
        None => grad.fill(0.0),
    }
    match r.v2.0 {
        Some(v2) => {
            for a in 0..K {
                for b in 0..=a {
                    hess[packed_index(a, b)] = v2[(a, b)];
                }
            }
        }
        None => hess.fill(0.0),
    }
    r.re
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone)]
    struct Cubic;
    impl Element<2> for Cubic {
        fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
            x[0] * x[0] * x[1] + x[1].powi(3) * 2.0 + D::from(1.0)
        }
    }

    #[test]
    fn packed_layout_is_row_major_lower() {
        assert_eq!(packed_len(4), 10);
        let order: Vec<usize> = (0..4)
            .flat_map(|a| (0..=a).map(move |b| packed_index(a, b)))
            .collect();
        assert_eq!(order, (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn three_tiers_agree_on_a_cubic() {
        let x = [1.5, -2.0];
        // f = x²y + 2y³ + 1, ∇f = (2xy, x² + 6y²), H = [[2y, 2x], [2x, 12y]]
        let f = 1.5 * 1.5 * -2.0 + 2.0 * -8.0 + 1.0;
        assert_eq!(element_value(&Cubic, &x), f);
        let (v, g) = element_gradient(&Cubic, &x);
        assert_eq!(v, f);
        assert_eq!(g, [2.0 * 1.5 * -2.0, 1.5 * 1.5 + 6.0 * 4.0]);
        let (v2, g2, h) = element_hessian(&Cubic, &x);
        assert_eq!((v2, g2), (v, g));
        assert_eq!(h, [[-4.0, 3.0], [3.0, -24.0]]);
        let mut gp = [0.0; 2];
        let mut hp = [0.0; 3];
        Cubic.second_order(&x, &mut gp, &mut hp);
        assert_eq!(hp, [-4.0, 3.0, -24.0]);
    }
}
