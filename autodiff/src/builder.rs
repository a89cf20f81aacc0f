//! [`NlpBuilder`]: collects variables, constraint rows, linear terms, constants and element groups,
//! then validates everything and assembles an [`Nlp`] once.

use crate::cache::Cache;
use crate::element::{Element, Target};
use crate::error::BuildError;
use crate::group::{Group, GroupId, GroupOps};
use crate::mode::HessianMode;
use crate::nlp::Nlp;
use crate::structure::Structure;
use std::sync::atomic::{AtomicU64, Ordering};

/// Gives every builder (and so every [`Nlp`] and [`GroupId`]) a distinct identity.
static NEXT_PROBLEM_ID: AtomicU64 = AtomicU64::new(1);

/// Collects the pieces of an NLP `min f(x) s.t. g_L ≤ g(x) ≤ g_U, x_L ≤ x ≤ x_U`, where `f` and
/// every `g_i` are sums of constants, linear terms `coef · x[col]` and element instances.
///
/// Nothing is checked until [`NlpBuilder::build`], which reports the first problem it finds.
///
/// ```
/// use autodiff::{DualNum, Element, NlpBuilder, Target};
///
/// /// `x₀ · x₁`
/// #[derive(Clone)]
/// struct Product;
/// impl Element<2> for Product {
///     fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 2]) -> D {
///         x[0] * x[1]
///     }
/// }
///
/// // min x₀ + x₁  s.t.  x₀ x₁ ≥ 1
/// let mut b = NlpBuilder::new(2);
/// b.add_linear(Target::Objective, 0, 1.0);
/// b.add_linear(Target::Objective, 1, 1.0);
/// let row = b.add_constraint(1.0, f64::INFINITY);
/// b.add_group(vec![(Product, [0, 1], Target::Constraint(row))]);
/// let mut nlp = b.build()?;
/// assert_eq!(nlp.objective_at(&[2.0, 3.0]), 5.0);
/// let mut g = [0.0];
/// nlp.constraints_at(&[2.0, 3.0], &mut g);
/// assert_eq!(g, [6.0]);
/// # Ok::<(), autodiff::BuildError>(())
/// ```
pub struct NlpBuilder {
    id: u64,
    num_variables: usize,
    g_lower: Vec<f64>,
    g_upper: Vec<f64>,
    x_lower: Vec<f64>,
    x_upper: Vec<f64>,
    x0: Vec<f64>,
    linear: Vec<(Target, usize, f64)>,
    constants: Vec<(Target, f64)>,
    groups: Vec<Box<dyn GroupOps>>,
}

impl NlpBuilder {
    /// A problem with `num_variables` free variables (bounds `±∞`, starting point 0), no
    /// constraints and a zero objective.
    pub fn new(num_variables: usize) -> Self {
        Self {
            id: NEXT_PROBLEM_ID.fetch_add(1, Ordering::Relaxed),
            num_variables,
            g_lower: Vec::new(),
            g_upper: Vec::new(),
            x_lower: vec![f64::NEG_INFINITY; num_variables],
            x_upper: vec![f64::INFINITY; num_variables],
            x0: vec![0.0; num_variables],
            linear: Vec::new(),
            constants: Vec::new(),
            groups: Vec::new(),
        }
    }

    /// Number of variables.
    pub fn num_variables(&self) -> usize {
        self.num_variables
    }

    /// Number of constraint rows added so far.
    pub fn num_constraints(&self) -> usize {
        self.g_lower.len()
    }

    /// Adds a constraint row `lower ≤ g_i(x) ≤ upper` (use `±f64::INFINITY` for a one-sided row,
    /// `lower == upper` for an equality) and returns its row index `i`. The row's value is the sum
    /// of everything later targeted at [`Target::Constraint`]`(i)`.
    pub fn add_constraint(&mut self, lower: f64, upper: f64) -> usize {
        self.g_lower.push(lower);
        self.g_upper.push(upper);
        self.g_lower.len() - 1
    }

    /// Adds the constant-coefficient term `coef · x[col]` into `target`. Linear terms are never
    /// differentiated numerically: their coefficients are copied into the gradient or Jacobian.
    /// Several terms on the same `(target, col)` are summed.
    pub fn add_linear(&mut self, target: Target, col: usize, coef: f64) {
        self.linear.push((target, col, coef));
    }

    /// Adds a constant to `target`'s value.
    pub fn add_constant(&mut self, target: Target, value: f64) {
        self.constants.push((target, value));
    }

    /// Adds a group of instances of one element kind: each is (the element value with its own
    /// parameters, the `K` global variable indices it reads, in the element's order, the target it
    /// adds into). An instance may list the same variable more than once; its derivative
    /// contributions are summed.
    ///
    /// The returned handle reaches the instances' parameters later through
    /// [`Nlp::group_mut`]; their number, variables and targets are fixed.
    pub fn add_group<E: Element<K>, const K: usize>(
        &mut self,
        instances: Vec<(E, [usize; K], Target)>,
    ) -> GroupId<E, K> {
        let index = self.groups.len();
        self.groups.push(Box::new(Group::new(instances)));
        GroupId::new(self.id, index)
    }

    /// Sets the variable bounds (length `n` each; `±f64::INFINITY` for none). Default: free.
    pub fn set_variable_bounds(&mut self, lower: Vec<f64>, upper: Vec<f64>) {
        self.x_lower = lower;
        self.x_upper = upper;
    }

    /// Sets the starting point of a cold solve (length `n`). Default: all zeros.
    pub fn set_initial_point(&mut self, x: Vec<f64>) {
        self.x0 = x;
    }

    /// Checks every index, length and number, assembles the sparsity structures and scatter maps
    /// and allocates every evaluation buffer.
    ///
    /// # Errors
    /// Out-of-range variable or constraint indices, bound or starting-point vectors of the wrong
    /// length, NaN or inverted bounds, non-finite coefficients, constants or starting values, and
    /// sizes beyond Ipopt's 32-bit indices.
    pub fn build(mut self) -> Result<Nlp, BuildError> {
        let n = self.num_variables;
        let m = self.g_lower.len();
        if i32::try_from(n).is_err() {
            return Err(BuildError::TooLarge {
                what: "the number of variables",
            });
        }
        if i32::try_from(m).is_err() {
            return Err(BuildError::TooLarge {
                what: "the number of constraints",
            });
        }
        length("variable lower bounds", self.x_lower.len(), n)?;
        length("variable upper bounds", self.x_upper.len(), n)?;
        length("initial point", self.x0.len(), n)?;
        bounds("variable", &self.x_lower, &self.x_upper)?;
        bounds("constraint", &self.g_lower, &self.g_upper)?;
        for (i, &v) in self.x0.iter().enumerate() {
            finite(|| format!("initial point {i}"), v)?;
        }

        let check_target = |context: &dyn Fn() -> String, t: Target| match t {
            Target::Constraint(row) if row >= m => Err(BuildError::ConstraintIndex {
                context: context(),
                row,
                num_constraints: m,
            }),
            _ => Ok(()),
        };
        let check_var = |context: &dyn Fn() -> String, index: usize| {
            if index < n {
                Ok(())
            } else {
                Err(BuildError::VariableIndex {
                    context: context(),
                    index,
                    num_variables: n,
                })
            }
        };
        for (i, &(t, col, coef)) in self.linear.iter().enumerate() {
            let context = || format!("linear term {i}");
            check_target(&context, t)?;
            check_var(&context, col)?;
            finite(|| format!("linear term {i} coefficient"), coef)?;
        }
        let mut obj_const = 0.0;
        let mut con_const = vec![0.0; m];
        for (i, &(t, c)) in self.constants.iter().enumerate() {
            check_target(&|| format!("constant {i}"), t)?;
            finite(|| format!("constant {i}"), c)?;
            match t {
                Target::Objective => obj_const += c,
                Target::Constraint(row) => con_const[row] += c,
            }
        }
        for (g, group) in self.groups.iter().enumerate() {
            let mut instance = 0;
            let mut result = Ok(());
            group.visit(&mut |vars, t| {
                if result.is_ok() {
                    let context = || format!("group {g}, instance {instance}");
                    result = check_target(&context, t);
                    for &v in vars {
                        if result.is_ok() {
                            result = check_var(&context, v);
                        }
                    }
                }
                instance += 1;
            });
            result?;
        }

        let structure =
            Structure::assemble(n, &self.linear, &mut self.groups).ok_or(BuildError::TooLarge {
                what: "the number of structural nonzeros",
            })?;
        let cache = Cache::new(n, m, structure.jacobian.len());
        Ok(Nlp {
            id: self.id,
            n,
            m,
            x_lower: self.x_lower,
            x_upper: self.x_upper,
            g_lower: self.g_lower,
            g_upper: self.g_upper,
            x0: self.x0,
            obj_const,
            con_const,
            structure,
            groups: self.groups,
            cache,
            mode: HessianMode::Exact,
            eager_hessian: false,
        })
    }
}

fn length(what: &'static str, got: usize, expected: usize) -> Result<(), BuildError> {
    if got == expected {
        Ok(())
    } else {
        Err(BuildError::Length {
            what,
            got,
            expected,
        })
    }
}

fn bounds(what: &'static str, lower: &[f64], upper: &[f64]) -> Result<(), BuildError> {
    for (index, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() {
            return Err(BuildError::NanBound { what, index });
        }
        if l > u {
            return Err(BuildError::InvertedBounds {
                what,
                index,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}

fn finite(context: impl FnOnce() -> String, value: f64) -> Result<(), BuildError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(BuildError::NonFinite {
            context: context(),
            value,
        })
    }
}
