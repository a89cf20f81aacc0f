//! Groups: all instances of one element kind, with their variable indices, targets, precomputed
//! scatter positions and cached per-instance Hessians, behind one object-safe trait so that an
//! [`crate::Nlp`] can hold groups of different element types and arities.

use crate::element::{first_order, packed_index, packed_len, Element, Target};
use std::any::Any;
use std::fmt;
use std::marker::PhantomData;

/// A handle to a group of element instances, returned by [`crate::NlpBuilder::add_group`] and
/// used with [`crate::Nlp::group`] / [`crate::Nlp::group_mut`] to read or change the instances'
/// parameters between solves.
///
/// It is `Copy` whatever `E` is, and it belongs to the builder that created it (and to the
/// [`crate::Nlp`] built from it and that `Nlp`'s clones).
pub struct GroupId<E, const K: usize> {
    pub(crate) nlp: u64,
    pub(crate) index: usize,
    _element: PhantomData<fn() -> E>,
}

impl<E, const K: usize> GroupId<E, K> {
    pub(crate) fn new(nlp: u64, index: usize) -> Self {
        Self {
            nlp,
            index,
            _element: PhantomData,
        }
    }

    /// The group's position among the problem's groups, in the order they were added.
    pub fn index(&self) -> usize {
        self.index
    }
}

impl<E, const K: usize> Clone for GroupId<E, K> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<E, const K: usize> Copy for GroupId<E, K> {}

impl<E, const K: usize> PartialEq for GroupId<E, K> {
    fn eq(&self, other: &Self) -> bool {
        self.nlp == other.nlp && self.index == other.index
    }
}
impl<E, const K: usize> Eq for GroupId<E, K> {}

impl<E, const K: usize> fmt::Debug for GroupId<E, K> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "GroupId<{}, {K}>(#{} of problem {})",
            std::any::type_name::<E>(),
            self.index,
            self.nlp
        )
    }
}

/// Where evaluated element values and first derivatives are added.
pub(crate) struct Sink<'a> {
    /// The objective value.
    pub f: &'a mut f64,
    /// Constraint values.
    pub g: &'a mut [f64],
    /// Objective gradient.
    pub grad: &'a mut [f64],
    /// Jacobian values.
    pub jac: &'a mut [f64],
    /// Add values into `f` and `g` (false: the values tier is cached already).
    pub values: bool,
    /// Add first derivatives into `grad` and `jac` (false: that tier is cached already).
    pub first: bool,
}

impl Sink<'_> {
    #[inline]
    fn add_value(&mut self, target: Target, v: f64) {
        match target {
            Target::Objective => *self.f += v,
            Target::Constraint(row) => self.g[row] += v,
        }
    }

    #[inline]
    fn add_gradient<const K: usize>(&mut self, target: Target, pos: &[usize; K], grad: &[f64; K]) {
        let out: &mut [f64] = match target {
            Target::Objective => self.grad,
            Target::Constraint(_) => self.jac,
        };
        for (&p, &d) in pos.iter().zip(grad) {
            out[p] += d;
        }
    }
}

/// What an [`crate::Nlp`] needs from a group, whatever its element type and arity.
pub(crate) trait GroupOps: Send {
    /// Number of instances.
    fn len(&self) -> usize;
    /// Visits every instance's variable indices and target.
    fn visit(&self, f: &mut dyn FnMut(&[usize], Target));
    /// [`Element::hessian_is_zero`] of the group's element type.
    fn hessian_is_zero(&self, a: usize, b: usize) -> bool;
    /// Computes the scatter positions from the assembled structure: `jac(row, col)` is the
    /// position of a Jacobian nonzero, `hess(row, col)` (`row ≥ col`) of a Hessian nonzero.
    fn assign(&mut self, jac: &dyn Fn(usize, usize) -> usize, hess: &dyn Fn(usize, usize) -> usize);
    /// Adds the instances' values into `f` and `g`.
    fn add_values(&self, x: &[f64], f: &mut f64, g: &mut [f64]);
    /// Evaluates with first-order duals and adds into the sink.
    fn add_first(&self, x: &[f64], sink: &mut Sink<'_>);
    /// Evaluates with second-order duals, adds into the sink, and caches every instance's Hessian.
    fn add_second(&mut self, x: &[f64], sink: &mut Sink<'_>);
    /// Adds `σ ∇²` (objective instances) and `λ_row ∇²` (constraint instances) of the cached
    /// Hessians into the Hessian values.
    fn add_hessian(&self, sigma: f64, lambda: &[f64], h: &mut [f64]);
    /// For downcasting in [`crate::Nlp::group`].
    fn as_any(&self) -> &dyn Any;
    /// For downcasting in [`crate::Nlp::group_mut`].
    fn as_any_mut(&mut self) -> &mut dyn Any;
    /// A boxed copy (for `Clone for Nlp`).
    fn clone_box(&self) -> Box<dyn GroupOps>;
}

/// All instances of one element kind `E` of arity `K`.
#[derive(Clone)]
pub(crate) struct Group<E, const K: usize> {
    /// The elements, with their parameters (what `group_mut` hands out).
    pub elements: Vec<E>,
    vars: Vec<[usize; K]>,
    targets: Vec<Target>,
    /// Per instance: where each local gradient entry goes (into the objective gradient for
    /// objective instances, into the Jacobian values otherwise).
    first_pos: Vec<[usize; K]>,
    /// The packed local entries that can be nonzero (not [`Element::hessian_is_zero`]), in
    /// packed order: the ones scattered into the Hessian.
    hess_local: Vec<usize>,
    /// Per instance, `hess_local.len()` Hessian-value positions, one per entry of `hess_local`.
    hess_pos: Vec<usize>,
    /// `(index into hess_vals, Hessian position)` of local off-diagonal entries whose two
    /// variables are the same global variable: those land on a global diagonal twice.
    hess_twice: Vec<(usize, usize)>,
    /// Per instance, the packed local Hessian at the cached point.
    hess_vals: Vec<f64>,
}

impl<E: Element<K>, const K: usize> Group<E, K> {
    pub(crate) fn new(instances: Vec<(E, [usize; K], Target)>) -> Self {
        let len = instances.len();
        let mut elements = Vec::with_capacity(len);
        let mut vars = Vec::with_capacity(len);
        let mut targets = Vec::with_capacity(len);
        for (e, v, t) in instances {
            elements.push(e);
            vars.push(v);
            targets.push(t);
        }
        Self {
            elements,
            vars,
            targets,
            first_pos: Vec::new(),
            hess_local: Vec::new(),
            hess_pos: Vec::new(),
            hess_twice: Vec::new(),
            hess_vals: vec![0.0; len * packed_len(K)],
        }
    }

    #[inline]
    fn gather(x: &[f64], vars: &[usize; K]) -> [f64; K] {
        std::array::from_fn(|k| x[vars[k]])
    }
}

#[inline]
fn weight(target: Target, sigma: f64, lambda: &[f64]) -> f64 {
    match target {
        Target::Objective => sigma,
        Target::Constraint(row) => lambda[row],
    }
}

impl<E: Element<K>, const K: usize> GroupOps for Group<E, K> {
    fn len(&self) -> usize {
        self.elements.len()
    }

    fn visit(&self, f: &mut dyn FnMut(&[usize], Target)) {
        for (v, &t) in self.vars.iter().zip(&self.targets) {
            f(v, t);
        }
    }

    fn hessian_is_zero(&self, a: usize, b: usize) -> bool {
        E::hessian_is_zero(a, b)
    }

    fn assign(
        &mut self,
        jac: &dyn Fn(usize, usize) -> usize,
        hess: &dyn Fn(usize, usize) -> usize,
    ) {
        let p = packed_len(K);
        self.first_pos = self
            .vars
            .iter()
            .zip(&self.targets)
            .map(|(v, t)| match *t {
                Target::Objective => *v,
                Target::Constraint(row) => std::array::from_fn(|k| jac(row, v[k])),
            })
            .collect();
        let kept: Vec<(usize, usize)> = (0..K)
            .flat_map(|a| (0..=a).map(move |b| (a, b)))
            .filter(|&(a, b)| !E::hessian_is_zero(a, b))
            .collect();
        self.hess_local = kept.iter().map(|&(a, b)| packed_index(a, b)).collect();
        self.hess_pos = Vec::with_capacity(self.vars.len() * kept.len());
        self.hess_twice.clear();
        for (i, v) in self.vars.iter().enumerate() {
            for &(a, b) in &kept {
                let (r, c) = (v[a].max(v[b]), v[a].min(v[b]));
                let pos = hess(r, c);
                self.hess_pos.push(pos);
                if a != b && r == c {
                    self.hess_twice.push((i * p + packed_index(a, b), pos));
                }
            }
        }
    }

    fn add_values(&self, x: &[f64], f: &mut f64, g: &mut [f64]) {
        for ((e, v), &t) in self.elements.iter().zip(&self.vars).zip(&self.targets) {
            let value = e.value(&Self::gather(x, v));
            match t {
                Target::Objective => *f += value,
                Target::Constraint(row) => g[row] += value,
            }
        }
    }

    fn add_first(&self, x: &[f64], sink: &mut Sink<'_>) {
        let mut grad = [0.0; K];
        for (((e, v), &t), pos) in self
            .elements
            .iter()
            .zip(&self.vars)
            .zip(&self.targets)
            .zip(&self.first_pos)
        {
            let value = first_order(e, &Self::gather(x, v), &mut grad);
            if sink.values {
                sink.add_value(t, value);
            }
            sink.add_gradient(t, pos, &grad);
        }
    }

    fn add_second(&mut self, x: &[f64], sink: &mut Sink<'_>) {
        let mut grad = [0.0; K];
        let p = packed_len(K);
        for (i, (((e, v), &t), pos)) in self
            .elements
            .iter()
            .zip(&self.vars)
            .zip(&self.targets)
            .zip(&self.first_pos)
            .enumerate()
        {
            let hess = &mut self.hess_vals[i * p..(i + 1) * p];
            let value = e.second_order(&Self::gather(x, v), &mut grad, hess);
            #[cfg(debug_assertions)]
            for a in 0..K {
                for b in 0..=a {
                    let h = hess[packed_index(a, b)];
                    debug_assert!(
                        !E::hessian_is_zero(a, b) || h == 0.0,
                        "{}: Hessian entry ({a}, {b}) is declared zero but is {h}",
                        std::any::type_name::<E>()
                    );
                }
            }
            if sink.values {
                sink.add_value(t, value);
            }
            if sink.first {
                sink.add_gradient(t, pos, &grad);
            }
        }
    }

    fn add_hessian(&self, sigma: f64, lambda: &[f64], h: &mut [f64]) {
        let p = packed_len(K);
        if p == 0 {
            return;
        }
        let kept = self.hess_local.len();
        if kept == 0 {
            return;
        }
        for ((&t, vals), pos) in self
            .targets
            .iter()
            .zip(self.hess_vals.chunks_exact(p))
            .zip(self.hess_pos.chunks_exact(kept))
        {
            let w = weight(t, sigma, lambda);
            if w == 0.0 {
                continue;
            }
            if kept == p {
                for (&q, &v) in pos.iter().zip(vals) {
                    h[q] += w * v;
                }
            } else {
                for (&q, &k) in pos.iter().zip(&self.hess_local) {
                    h[q] += w * vals[k];
                }
            }
        }
        for &(k, q) in &self.hess_twice {
            h[q] += weight(self.targets[k / p], sigma, lambda) * self.hess_vals[k];
        }
    }

    fn as_any(&self) -> &dyn Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }

    fn clone_box(&self) -> Box<dyn GroupOps> {
        Box::new(self.clone())
    }
}
