//! [`Nlp`]: an assembled problem, its cached evaluation, and its [`ipopt::Problem`] implementation.

use crate::cache::{Cache, Tier};
use crate::element::Element;
use crate::group::{Group, GroupId, GroupOps, Sink};
use crate::mode::{hessian_options, HessianMode};
use crate::structure::Structure;
use ipopt::{EvalError, Index, Options, Problem};
use std::fmt;

/// An assembled NLP built by [`crate::NlpBuilder`]; implements [`ipopt::Problem`].
///
/// Evaluation goes through a cache of three tiers at the last point (see the crate docs): values,
/// first derivatives, second derivatives, each computed at most once per point. The evaluation
/// methods never allocate.
pub struct Nlp {
    pub(crate) id: u64,
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) x_lower: Vec<f64>,
    pub(crate) x_upper: Vec<f64>,
    pub(crate) g_lower: Vec<f64>,
    pub(crate) g_upper: Vec<f64>,
    pub(crate) x0: Vec<f64>,
    pub(crate) obj_const: f64,
    pub(crate) con_const: Vec<f64>,
    pub(crate) structure: Structure,
    pub(crate) groups: Vec<Box<dyn GroupOps>>,
    pub(crate) cache: Cache,
    pub(crate) mode: HessianMode,
    /// See [`Nlp::set_eager_hessian`].
    pub(crate) eager_hessian: bool,
}

impl Clone for Nlp {
    /// A copy with the same structure and parameters; [`GroupId`]s of the original work on it.
    fn clone(&self) -> Self {
        Self {
            id: self.id,
            n: self.n,
            m: self.m,
            x_lower: self.x_lower.clone(),
            x_upper: self.x_upper.clone(),
            g_lower: self.g_lower.clone(),
            g_upper: self.g_upper.clone(),
            x0: self.x0.clone(),
            obj_const: self.obj_const,
            con_const: self.con_const.clone(),
            structure: self.structure.clone(),
            groups: self.groups.iter().map(|g| g.clone_box()).collect(),
            cache: self.cache.clone(),
            mode: self.mode,
            eager_hessian: self.eager_hessian,
        }
    }
}

impl fmt::Debug for Nlp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Nlp")
            .field("num_variables", &self.n)
            .field("num_constraints", &self.m)
            .field("jacobian_nonzeros", &self.structure.jacobian.len())
            .field("hessian_nonzeros", &self.structure.hessian.len())
            .field("groups", &self.groups.len())
            .field(
                "instances",
                &self.groups.iter().map(|g| g.len()).sum::<usize>(),
            )
            .field("hessian_mode", &self.mode)
            .field("eager_hessian", &self.eager_hessian)
            .finish()
    }
}

fn length_error(what: &str, got: usize, expected: usize) -> EvalError {
    EvalError::new(format!("{what} has length {got}, expected {expected}"))
}

#[inline]
fn expect_len(what: &str, got: usize, expected: usize) -> Result<(), EvalError> {
    if got == expected {
        Ok(())
    } else {
        Err(length_error(what, got, expected))
    }
}

impl Nlp {
    /// Number of variables `n`.
    pub fn num_variables(&self) -> usize {
        self.n
    }

    /// Number of constraint rows `m`.
    pub fn num_constraints(&self) -> usize {
        self.m
    }

    /// Number of element instances in all groups.
    pub fn num_instances(&self) -> usize {
        self.groups.iter().map(|g| g.len()).sum()
    }

    /// The group's element values (with their parameters), in the order they were added.
    ///
    /// # Panics
    /// If `id` was not returned by the builder of this problem (see [`Nlp::try_group`]).
    pub fn group<E: Element<K>, const K: usize>(&self, id: GroupId<E, K>) -> &[E] {
        match self.try_group(id) {
            Some(g) => g,
            None => panic!("{id:?} does not belong to this Nlp"),
        }
    }

    /// Mutable access to the group's element parameters (say, a moved obstacle) between solves;
    /// the instances' variables and targets cannot change. Invalidates the evaluation cache.
    ///
    /// # Panics
    /// If `id` was not returned by the builder of this problem (see [`Nlp::try_group_mut`]).
    pub fn group_mut<E: Element<K>, const K: usize>(&mut self, id: GroupId<E, K>) -> &mut [E] {
        match self.try_group_mut(id) {
            Some(g) => g,
            None => panic!("{id:?} does not belong to this Nlp"),
        }
    }

    /// [`Nlp::group`], or `None` if `id` belongs to another problem.
    pub fn try_group<E: Element<K>, const K: usize>(&self, id: GroupId<E, K>) -> Option<&[E]> {
        if id.nlp != self.id {
            return None;
        }
        let group = self.groups.get(id.index)?;
        let group = group.as_any().downcast_ref::<Group<E, K>>()?;
        Some(&group.elements)
    }

    /// [`Nlp::group_mut`], or `None` if `id` belongs to another problem.
    pub fn try_group_mut<E: Element<K>, const K: usize>(
        &mut self,
        id: GroupId<E, K>,
    ) -> Option<&mut [E]> {
        if id.nlp != self.id {
            return None;
        }
        self.cache.invalidate();
        let group = self.groups.get_mut(id.index)?;
        let group = group.as_any_mut().downcast_mut::<Group<E, K>>()?;
        Some(&mut group.elements)
    }

    /// The variable bounds `(lower, upper)`, to change between solves. Invalidates the cache.
    pub fn variable_bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        self.cache.invalidate();
        (&mut self.x_lower, &mut self.x_upper)
    }

    /// The variable bounds `(lower, upper)`.
    pub fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.x_lower, &self.x_upper)
    }

    /// The constraint bounds `(lower, upper)`, to change between solves.
    pub fn constraint_bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.g_lower, &mut self.g_upper)
    }

    /// The constraint bounds `(lower, upper)`.
    pub fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lower, &self.g_upper)
    }

    /// The starting point of a cold solve, to change between solves.
    pub fn initial_point_mut(&mut self) -> &mut [f64] {
        &mut self.x0
    }

    /// Rows and columns of the Jacobian nonzeros (sorted row-major, no duplicates).
    pub fn jacobian_structure(&self) -> (&[Index], &[Index]) {
        (&self.structure.jacobian.rows, &self.structure.jacobian.cols)
    }

    /// Rows and columns of the lower-triangular (`row ≥ col`) Hessian nonzeros (sorted row-major,
    /// no duplicates). This is the exact-Hessian structure, whatever the [`HessianMode`].
    pub fn hessian_structure(&self) -> (&[Index], &[Index]) {
        (&self.structure.hessian.rows, &self.structure.hessian.cols)
    }

    /// Chooses the exact or the limited-memory Hessian. Solve with the options of
    /// [`Nlp::solver_options`] (or [`hessian_options`]) merged into yours.
    pub fn set_hessian_mode(&mut self, mode: HessianMode) {
        self.mode = mode;
    }

    /// The current [`HessianMode`].
    pub fn hessian_mode(&self) -> HessianMode {
        self.mode
    }

    /// Whether any request at a new point (values, `∇f` or `J`) computes the second tier at once
    /// (default `false`; ignored in [`HessianMode::LimitedMemory`]).
    ///
    /// Ipopt asks for `∇f` and `J` at every accepted point and, with the exact Hessian, for `H` at
    /// the same point right after (all but the last point of a solve). When the elements' second
    /// orders are closed forms ([`Element::second_order`] overridden) rather than `Dual2` types,
    /// one pass of them costs about as much as a pass of first-order duals, so computing both in
    /// that one pass saves the first-order pass at the price of one unused Hessian per solve.
    ///
    /// Ipopt asks for `f` and `g` at a trial point before it knows whether the point is
    /// accepted, and almost every trial point is: over the planner's 150 s lab run it called
    /// `eval_f` 13 237 times and `eval_grad_f` 13 538 times (uprobes). So the values request runs
    /// the second tier too, and the accepted point's derivatives cost no second pass over the
    /// elements; a rejected trial point costs a second-order pass instead of a values pass.
    /// The values then come from [`Element::second_order`], so they are the values tier's
    /// numbers only where each element's second-order value is its [`Element::value`] bit for
    /// bit (the planner's elements are, and are tested to be).
    /// Whether all this wins depends on the elements: measure (the planner does).
    pub fn set_eager_hessian(&mut self, on: bool) {
        self.eager_hessian = on;
    }

    /// See [`Nlp::set_eager_hessian`].
    pub fn eager_hessian(&self) -> bool {
        self.eager_hessian
    }

    /// The Ipopt options this problem's [`HessianMode`] needs ([`hessian_options`]).
    pub fn solver_options(&self) -> Options {
        hessian_options(self.mode)
    }

    /// The objective at `x`, without Ipopt (cached like Ipopt's calls).
    ///
    /// # Panics
    /// If `x.len() != n`.
    pub fn objective_at(&mut self, x: &[f64]) -> f64 {
        self.assert_len("x", x.len(), self.n);
        self.ensure(Tier::Values, x, false);
        self.cache.f
    }

    /// The constraint values at `x` into `g`.
    ///
    /// # Panics
    /// If `x.len() != n` or `g.len() != m`.
    pub fn constraints_at(&mut self, x: &[f64], g: &mut [f64]) {
        self.assert_len("x", x.len(), self.n);
        self.assert_len("g", g.len(), self.m);
        self.ensure(Tier::Values, x, false);
        g.copy_from_slice(&self.cache.g);
    }

    /// The objective gradient at `x` into `grad`.
    ///
    /// # Panics
    /// If `x.len() != n` or `grad.len() != n`.
    pub fn gradient_at(&mut self, x: &[f64], grad: &mut [f64]) {
        self.assert_len("x", x.len(), self.n);
        self.assert_len("grad", grad.len(), self.n);
        self.ensure(Tier::First, x, false);
        grad.copy_from_slice(&self.cache.grad);
    }

    /// The Jacobian values at `x` into `values`, in the order of [`Nlp::jacobian_structure`].
    ///
    /// # Panics
    /// If `x.len() != n` or `values` does not have one entry per Jacobian nonzero.
    pub fn jacobian_at(&mut self, x: &[f64], values: &mut [f64]) {
        self.assert_len("x", x.len(), self.n);
        self.assert_len("values", values.len(), self.structure.jacobian.len());
        self.ensure(Tier::First, x, false);
        values.copy_from_slice(&self.cache.jac);
    }

    /// The values of the Hessian of the Lagrangian `σ ∇²f + Σ λ_i ∇²g_i` at `x`, in the order
    /// of [`Nlp::hessian_structure`] (whatever the [`HessianMode`]).
    ///
    /// # Panics
    /// If `x.len() != n`, `lambda.len() != m` or `values` does not have one entry per Hessian
    /// nonzero.
    pub fn hessian_at(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        self.assert_len("x", x.len(), self.n);
        self.assert_len("lambda", lambda.len(), self.m);
        self.assert_len("values", values.len(), self.structure.hessian.len());
        self.fill_hessian(x, false, sigma, lambda, values);
    }

    fn assert_len(&self, what: &str, got: usize, expected: usize) {
        assert!(
            got == expected,
            "{what} has length {got}, the problem needs {expected}"
        );
    }

    /// Brings the cache to `x` and to at least `tier`.
    fn ensure(&mut self, tier: Tier, x: &[f64], new_x: bool) {
        let eager = self.eager_hessian && self.mode == HessianMode::Exact;
        let tier = if eager && tier > Tier::Empty {
            Tier::Second
        } else {
            tier
        };
        self.cache.move_to(x, new_x);
        let have = self.cache.tier;
        if have >= tier {
            return;
        }
        let Self {
            cache,
            groups,
            structure,
            obj_const,
            con_const,
            ..
        } = self;
        let x = &cache.x;
        let values = have < Tier::Values;
        if values {
            cache.f = *obj_const;
            for &(col, c) in &structure.obj_linear {
                cache.f += c * x[col];
            }
            cache.g.copy_from_slice(con_const);
            structure.con_linear_rows.add_into(x, &mut cache.g);
        }
        let first = have < Tier::First && tier >= Tier::First;
        if first {
            cache.grad.copy_from_slice(&structure.grad_base);
            cache.jac.copy_from_slice(&structure.jac_base);
        }
        let mut sink = Sink {
            f: &mut cache.f,
            g: &mut cache.g,
            grad: &mut cache.grad,
            jac: &mut cache.jac,
            values,
            first,
        };
        for group in groups.iter_mut() {
            match tier {
                Tier::Empty => {}
                Tier::Values => group.add_values(x, sink.f, sink.g),
                Tier::First => group.add_first(x, &mut sink),
                Tier::Second => group.add_second(x, &mut sink),
            }
        }
        cache.tier = tier;
    }

    fn fill_hessian(&mut self, x: &[f64], new_x: bool, sigma: f64, lambda: &[f64], h: &mut [f64]) {
        self.ensure(Tier::Second, x, new_x);
        h.fill(0.0);
        for group in &self.groups {
            group.add_hessian(sigma, lambda, h);
        }
    }
}

impl Problem for Nlp {
    fn num_variables(&self) -> usize {
        self.n
    }

    fn num_constraints(&self) -> usize {
        self.m
    }

    fn bounds(
        &self,
        x_lower: &mut [f64],
        x_upper: &mut [f64],
        g_lower: &mut [f64],
        g_upper: &mut [f64],
    ) {
        x_lower.copy_from_slice(&self.x_lower);
        x_upper.copy_from_slice(&self.x_upper);
        g_lower.copy_from_slice(&self.g_lower);
        g_upper.copy_from_slice(&self.g_upper);
    }

    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.x0);
    }

    fn objective(&mut self, x: &[f64], new_x: bool) -> Result<f64, EvalError> {
        expect_len("x", x.len(), self.n)?;
        self.ensure(Tier::Values, x, new_x);
        Ok(self.cache.f)
    }

    fn objective_gradient(
        &mut self,
        x: &[f64],
        new_x: bool,
        grad: &mut [f64],
    ) -> Result<(), EvalError> {
        expect_len("x", x.len(), self.n)?;
        expect_len("grad", grad.len(), self.n)?;
        self.ensure(Tier::First, x, new_x);
        grad.copy_from_slice(&self.cache.grad);
        Ok(())
    }

    fn constraints(&mut self, x: &[f64], new_x: bool, g: &mut [f64]) -> Result<(), EvalError> {
        expect_len("x", x.len(), self.n)?;
        expect_len("g", g.len(), self.m)?;
        self.ensure(Tier::Values, x, new_x);
        g.copy_from_slice(&self.cache.g);
        Ok(())
    }

    fn jacobian_nonzeros(&self) -> usize {
        self.structure.jacobian.len()
    }

    fn jacobian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        rows.copy_from_slice(&self.structure.jacobian.rows);
        cols.copy_from_slice(&self.structure.jacobian.cols);
    }

    fn jacobian_values(
        &mut self,
        x: &[f64],
        new_x: bool,
        values: &mut [f64],
    ) -> Result<(), EvalError> {
        expect_len("x", x.len(), self.n)?;
        expect_len("values", values.len(), self.structure.jacobian.len())?;
        self.ensure(Tier::First, x, new_x);
        values.copy_from_slice(&self.cache.jac);
        Ok(())
    }

    fn hessian_nonzeros(&self) -> usize {
        match self.mode {
            HessianMode::Exact => self.structure.hessian.len(),
            HessianMode::LimitedMemory => 0,
        }
    }

    fn hessian_structure(&self, rows: &mut [Index], cols: &mut [Index]) {
        if self.mode == HessianMode::Exact {
            rows.copy_from_slice(&self.structure.hessian.rows);
            cols.copy_from_slice(&self.structure.hessian.cols);
        }
    }

    fn hessian_values(
        &mut self,
        x: &[f64],
        new_x: bool,
        obj_factor: f64,
        lambda: &[f64],
        _new_lambda: bool,
        values: &mut [f64],
    ) -> Result<(), EvalError> {
        if self.mode == HessianMode::LimitedMemory {
            return Err(EvalError::new(
                "this Nlp is in HessianMode::LimitedMemory and provides no Hessian",
            ));
        }
        expect_len("x", x.len(), self.n)?;
        expect_len("lambda", lambda.len(), self.m)?;
        expect_len("values", values.len(), self.structure.hessian.len())?;
        self.fill_hessian(x, new_x, obj_factor, lambda, values);
        Ok(())
    }
}
