//! The evaluation cache: the point it holds, how far it has been evaluated there (the tier), and
//! the assembled values and first derivatives. All buffers are allocated once, in
//! [`crate::NlpBuilder::build`]; the per-instance element Hessians live in the groups.

/// How much is known at the cached point. Each tier includes the ones below it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Tier {
    /// Nothing (no point yet, a new point, or invalidated).
    Empty,
    /// `f` and `g` (plain `f64` evaluation of every element).
    Values,
    /// Also `∇f` and the Jacobian values (first-order duals).
    First,
    /// Also every instance's element Hessian (second-order duals).
    Second,
}

/// Assembled results at one point.
#[derive(Debug, Clone)]
pub(crate) struct Cache {
    /// The point (valid when `tier > Empty`).
    pub x: Vec<f64>,
    /// What has been computed at `x`.
    pub tier: Tier,
    /// Objective value.
    pub f: f64,
    /// Constraint values.
    pub g: Vec<f64>,
    /// Objective gradient.
    pub grad: Vec<f64>,
    /// Jacobian values, in the order of the Jacobian structure.
    pub jac: Vec<f64>,
}

impl Cache {
    /// An empty cache with buffers for `n` variables, `m` constraints and `nnz_jac` nonzeros.
    pub fn new(n: usize, m: usize, nnz_jac: usize) -> Self {
        Self {
            x: vec![0.0; n],
            tier: Tier::Empty,
            f: 0.0,
            g: vec![0.0; m],
            grad: vec![0.0; n],
            jac: vec![0.0; nnz_jac],
        }
    }

    /// Moves the cache to `x`: kept only if Ipopt says the point is not new *and* `x` is bitwise
    /// the cached point (a cheap guard against callers whose `new_x` is wrong).
    pub fn move_to(&mut self, x: &[f64], new_x: bool) {
        // Counting the differing entries without an early exit compiles to a vector loop; `all`
        // compares entry by entry. Ipopt passes the same point back three times or so at every
        // accepted point (`∇f`, `J`, `H` after `f` and `g`), so this runs about as often as an
        // evaluation.
        let same = !new_x
            && self.tier > Tier::Empty
            && self.x.len() == x.len()
            && self
                .x
                .iter()
                .zip(x)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count()
                == 0;
        if !same {
            self.x.copy_from_slice(x);
            self.tier = Tier::Empty;
        }
    }

    /// Forgets everything (the element parameters or the problem changed).
    pub fn invalidate(&mut self) {
        self.tier = Tier::Empty;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_is_kept_only_when_not_new_and_equal() {
        let mut c = Cache::new(2, 0, 0);
        c.move_to(&[1.0, 2.0], false);
        assert_eq!(c.tier, Tier::Empty);
        c.tier = Tier::First;
        c.move_to(&[1.0, 2.0], false);
        assert_eq!(c.tier, Tier::First);
        c.move_to(&[1.0, 2.0], true);
        assert_eq!(c.tier, Tier::Empty);
        c.tier = Tier::Values;
        // Ipopt claims "same point", but it is not: recompute.
        c.move_to(&[1.0, 2.5], false);
        assert_eq!(c.tier, Tier::Empty);
        assert_eq!(c.x, vec![1.0, 2.5]);
    }

    /// One differing entry anywhere (in the vector body or the remainder of the compare) makes
    /// the point new, and so does a differing sign of zero or NaN payload: the compare is of bits.
    #[test]
    fn any_differing_bit_anywhere_makes_the_point_new() {
        let base: Vec<f64> = (0..11).map(|i| i as f64 * 0.5 - 1.0).collect();
        let mut c = Cache::new(base.len(), 0, 0);
        for at in 0..base.len() {
            for other in [f64::from_bits(base[at].to_bits() ^ 1), -base[at], f64::NAN] {
                c.move_to(&base, true);
                c.tier = Tier::First;
                c.move_to(&base, false);
                assert_eq!(c.tier, Tier::First, "the same point is kept");
                let mut y = base.clone();
                y[at] = other;
                c.move_to(&y, false);
                assert_eq!(c.tier, Tier::Empty, "entry {at} = {other}");
                assert_eq!(c.x[at].to_bits(), other.to_bits());
            }
        }
    }
}
