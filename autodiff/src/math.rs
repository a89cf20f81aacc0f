//! Scalar functions for elements that `num-dual` 0.15 evaluates badly, and the generic chain rule
//! they are built on.
//!
//! `num-dual` 0.15.1 computes `DualNum::tanh` as `sinh(x) / cosh(x)` on dual numbers: both
//! overflow for `|x| > 710`, and the derivatives become `inf / inf = NaN` (the `f64` value
//! `x.tanh()` is fine). A tanh gate with a small width `δ` reaches such arguments easily
//! (`tanh(s/δ)` with `s` in the hundreds when two nodes nearly coincide). Use [`tanh`] instead.

use num_dual::DualNum;

/// `f(x)` for a scalar function whose value and first two derivatives at `x`'s real part are
/// `value`, `first` and `second`: the chain rule through any dual number of this crate's tiers.
///
/// It evaluates the second-order Taylor polynomial `f₀ + f₁ δ + ½ f₂ δ²` with `δ = x − re(x)`,
/// which is exact for `f64`, first-order and second-order dual numbers (`δ` has a zero real part,
/// so higher powers vanish there). For third-order dual types the third derivative would be
/// missing, so this function panics if `D::NDERIV > 2`.
///
/// ```
/// use autodiff::{math::chain, DualNum};
/// use num_dual::Dual2SVec64;
///
/// // softplus(x) = ln(1 + eˣ), stable for large x, with its derivatives written out.
/// fn softplus<D: DualNum<Primitive = f64> + Copy>(x: D) -> D {
///     let a = x.re();
///     let s = 1.0 / (1.0 + (-a).exp());
///     chain(x, a.max(0.0) + (-a.abs()).exp().ln_1p(), s, s * (1.0 - s))
/// }
///
/// let x = Dual2SVec64::<1>::from_re(800.0).derivative(0);
/// let y = softplus(x);
/// assert_eq!(y.re, 800.0);
/// assert_eq!(y.v1.0.map(|g| g[0]), Some(1.0));
/// ```
#[inline]
pub fn chain<D: DualNum<Primitive = f64> + Copy>(x: D, value: f64, first: f64, second: f64) -> D {
    assert!(
        D::NDERIV <= 2,
        "autodiff::chain is exact only up to second-order dual numbers"
    );
    if D::NDERIV == 0 {
        return D::from(value);
    }
    let delta = x - x.re();
    let linear = delta * first + value;
    if D::NDERIV == 1 {
        linear
    } else {
        delta * delta * (0.5 * second) + linear
    }
}

/// `tanh(x)` with finite derivatives for every finite `x` (see the [module docs](self) for why
/// `DualNum::tanh` is not enough), and cheaper than `sinh / cosh` on dual numbers.
///
/// ```
/// use autodiff::DualNum;
/// use num_dual::DualSVec64;
///
/// let x = DualSVec64::<1>::from_re(800.0).derivative(0);
/// assert!(x.tanh().eps.0.is_some_and(|g| g[0].is_nan())); // num-dual 0.15.1
/// assert_eq!(autodiff::math::tanh(x).eps.0.map(|g| g[0]), Some(0.0));
/// ```
#[inline]
pub fn tanh<D: DualNum<Primitive = f64> + Copy>(x: D) -> D {
    if D::NDERIV > 2 {
        return x.tanh();
    }
    let t = x.re().tanh();
    let s = 1.0 - t * t;
    chain(x, t, s, -2.0 * t * s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::element::{element_gradient, element_hessian, Element};

    #[derive(Clone)]
    struct Tanh(f64);
    impl Element<2> for Tanh {
        fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
            tanh(x[0] * x[1] * self.0)
        }
    }

    #[derive(Clone)]
    struct LibraryTanh(f64);
    impl Element<2> for LibraryTanh {
        fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
            (x[0] * x[1] * self.0).tanh()
        }
    }

    #[test]
    fn tanh_matches_the_library_where_the_library_is_finite() {
        for x in [[0.3, -1.2], [2.0, 1.5], [-0.01, 0.7]] {
            let (v, g, h) = element_hessian(&Tanh(1.7), &x);
            let (lv, lg, lh) = element_hessian(&LibraryTanh(1.7), &x);
            assert!((v - lv).abs() < 1e-15);
            for k in 0..2 {
                assert!((g[k] - lg[k]).abs() < 1e-14, "{g:?} {lg:?}");
                for l in 0..2 {
                    assert!((h[k][l] - lh[k][l]).abs() < 1e-13, "{h:?} {lh:?}");
                }
            }
            assert_eq!(element_gradient(&Tanh(1.7), &x), (v, g));
        }
    }

    #[test]
    fn tanh_stays_finite_for_large_arguments() {
        let x = [30.0, 40.0];
        let (_, lg, _) = element_hessian(&LibraryTanh(1.0), &x);
        assert!(lg[0].is_nan(), "num-dual's tanh overflows: {lg:?}");
        let (v, g, h) = element_hessian(&Tanh(1.0), &x);
        assert_eq!(v, 1.0);
        assert_eq!(g, [0.0, 0.0]);
        assert_eq!(h, [[0.0, 0.0], [0.0, 0.0]]);
        let (v, g, h) = element_hessian(&Tanh(-1.0), &x);
        assert_eq!((v, g, h), (-1.0, [0.0; 2], [[0.0; 2]; 2]));
    }

    #[test]
    fn chain_is_exact_for_a_cubic() {
        // f(u) = u³ at u = x·y: f₀ = u³, f₁ = 3u², f₂ = 6u.
        #[derive(Clone)]
        struct Cube;
        impl Element<2> for Cube {
            fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
                let u = x[0] * x[1];
                let a = u.re();
                chain(u, a * a * a, 3.0 * a * a, 6.0 * a)
            }
        }
        let (x, y) = (1.5, -2.0);
        let u: f64 = x * y;
        let (v, g, h) = element_hessian(&Cube, &[x, y]);
        assert_eq!(v, u.powi(3));
        assert_eq!(g, [3.0 * u * u * y, 3.0 * u * u * x]);
        assert_eq!(h[0][0], 6.0 * u * y * y);
        assert_eq!(h[1][0], 6.0 * u * x * y + 3.0 * u * u);
        assert_eq!(h[1][1], 6.0 * u * x * x);
    }
}
