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
        let same = !new_x
            && self.tier > Tier::Empty
            && self.x.len() == x.len()
            && self
                .x
                .iter()
                .zip(x)
                .all(|(a, b)| a.to_bits() == b.to_bits());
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
}
