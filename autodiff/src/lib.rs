//! Exact sparse gradients, Jacobians and Lagrangian Hessians for Ipopt, assembled from small
//! dual-number *elements* and constant *linear terms*.
//!
//! # Why elements and linear terms
//! In a pseudospectral trajectory NLP every nonlinear function is small: an obstacle-segment
//! constraint reads two nodes' positions and the final time (7 variables), a dynamics defect reads
//! a handful. Such a function is written once as an [`Element`], generic over the number type, and
//! evaluated with `f64` for values, [`num_dual::DualSVec64<K>`] for exact gradients and
//! [`num_dual::Dual2SVec64<K>`] for exact Hessians. Fixed-size duals live on the stack, so the
//! cost of an instance depends on its `K`, never on the problem size.
//!
//! Much of such a problem is linear with constant coefficients (the dense `D·x` part of the
//! collocation rows, velocity bounds, a minimum-time objective `T`). Dual numbers would only
//! rediscover those constants, and a dense `D` row as an element would make an `(N+1)`-variable
//! element with an `(N+1)²` Hessian block of zeros. So they are [linear terms](NlpBuilder::add_linear):
//! their coefficients are copied into the gradient and Jacobian and contribute nothing to the
//! Hessian.
//!
//! # Structure and scatter maps
//! [`NlpBuilder::build`] assembles, once:
//! * the Jacobian structure: every `(row, col)` of a linear term or a constraint instance's
//!   variable, sorted row-major, duplicates merged (a linear term and an element on the same entry
//!   share one nonzero);
//! * the Hessian structure: the lower triangle (`row ≥ col`) of every instance's `K × K` block in
//!   global indices, sorted row-major, duplicates merged;
//! * for every instance, its scatter positions: `K` positions into the gradient (objective
//!   instances) or the Jacobian values (constraint instances), and `K(K+1)/2` positions into the
//!   Hessian values. An instance may list one variable several times; its contributions are summed
//!   (an off-diagonal local entry that falls on a global diagonal counts twice, as the symmetric
//!   matrix demands).
//!
//! Evaluation is then pure scatter-add, with no searching and no allocation: every buffer is
//! allocated in `build`.
//!
//! # The cache
//! Ipopt calls `f`, `g`, `∇f`, `J` and `H` separately at the same point. An [`Nlp`] keeps the last
//! point and how far it got there, in three tiers, each computed at most once per point:
//! 1. **values** (`f`, `g`): plain `f64` evaluation;
//! 2. **first derivatives** (`∇f`, `J`, values as a by-product): first-order duals;
//! 3. **second derivatives**: second-order duals give value, gradient and Hessian of every instance
//!    together; if this tier comes first it fills the other two as well.
//!
//! With [`Nlp::set_eager_hessian`] any request at a new point (values or first derivatives)
//! runs the third tier at once, for elements whose second orders are closed forms and give the
//! values tier's numbers bit for bit: the planner's transcription does, since Ipopt asks for the
//! derivatives at nearly every point whose values it asked for, and for the Hessian right after
//! the gradient.
//!
//! The point counts as unchanged only if Ipopt says `new_x == false` *and* `x` equals the cached
//! point bit for bit. `σ` and `λ` are not cached (they change between calls), but the per-instance
//! element Hessians are, so a second Hessian call at the same point with other multipliers is only
//! a weighted scatter. [`Nlp::group_mut`] and [`Nlp::variable_bounds_mut`] invalidate the cache.
//!
//! # Scalar functions
//! [`math::tanh`] replaces `DualNum::tanh`, whose derivatives are NaN beyond `|x| ≈ 710` in
//! `num-dual` 0.15.1; [`math::chain`] applies any scalar function with known derivatives.
//!
//! # Performance
//! Measured with `benches/autodiff.rs` (release profile, shared 2-core machine): the 7-variable
//! obstacle-segment element takes about 37 ns as `f64`, 0.5 µs with its gradient and 7.6 µs with
//! its Hessian; one full `f + g + ∇f + J + H` evaluation of a planner-shaped problem with 397
//! variables about 0.6 ms, almost all of it second-order duals. `num-dual` moves its large dual
//! structs through many small non-inlined functions; building with `codegen-units = 1` and
//! `lto = "fat"` made dual evaluation 1.5–3× faster in the same benchmark.
//!
//! # Checking derivatives
//! [`check_derivatives`] compares any [`ipopt::Problem`]'s gradient, full Jacobian and the lower
//! triangle of its Lagrangian Hessian with central differences, structural zeros included.
//!
//! # Example
//! ```
//! use autodiff::{DualNum, Element, NlpBuilder, Target};
//! use ipopt::{Options, Solver, Start, Status};
//!
//! /// `(x₀ − a)² + (x₁ − b)²`
//! #[derive(Clone)]
//! struct Distance2 {
//!     a: f64,
//!     b: f64,
//! }
//! impl Element<2> for Distance2 {
//!     fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
//!         let (dx, dy) = (x[0] - self.a, x[1] - self.b);
//!         dx * dx + dy * dy
//!     }
//! }
//!
//! // min (x₀ − 1)² + (x₁ − 2)²  s.t.  x₀ + x₁ ≤ 1
//! let mut b = NlpBuilder::new(2);
//! let target = b.add_group(vec![(Distance2 { a: 1.0, b: 2.0 }, [0, 1], Target::Objective)]);
//! let row = b.add_constraint(f64::NEG_INFINITY, 1.0);
//! b.add_linear(Target::Constraint(row), 0, 1.0);
//! b.add_linear(Target::Constraint(row), 1, 1.0);
//! let mut nlp = b.build()?;
//!
//! let solver = Solver::new(nlp.solver_options())?;
//! let sol = solver.solve(&mut nlp, Start::Cold, None)?;
//! assert_eq!(sol.status, Status::SolveSucceeded);
//! assert!((sol.iterate.x[0] - 0.0).abs() < 1e-6 && (sol.iterate.x[1] - 1.0).abs() < 1e-6);
//!
//! // Move the target and solve again: the structure stays, the cache is invalidated.
//! nlp.group_mut(target)[0] = Distance2 { a: 2.0, b: 0.0 };
//! let sol = solver.solve(&mut nlp, Start::Cold, None)?;
//! assert!((sol.iterate.x[0] - 1.5).abs() < 1e-6 && (sol.iterate.x[1] + 0.5).abs() < 1e-6);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]

mod builder;
mod cache;
mod check;
mod element;
mod error;
mod group;
pub mod math;
mod mode;
mod nlp;
mod structure;

pub use builder::NlpBuilder;
pub use check::{check_derivatives, BlockReport, CheckReport, CheckSettings};
pub use element::{
    dual_second_order, element_gradient, element_hessian, element_value, packed_index, packed_len,
    Element, Target,
};
pub use error::{BuildError, CheckError};
pub use group::GroupId;
pub use mode::{hessian_options, HessianMode};
pub use nlp::Nlp;
/// The dual-number trait elements are written against (re-exported from `num-dual`).
pub use num_dual::DualNum;
