//! Exact or limited-memory Hessian, and the Ipopt options that go with each.

use ipopt::Options;

/// Which Hessian of the Lagrangian Ipopt uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum HessianMode {
    /// The exact Hessian from second-order dual numbers (the default).
    #[default]
    Exact,
    /// Ipopt's quasi-Newton approximation (`hessian_approximation limited-memory`): the problem
    /// reports 0 Hessian nonzeros and no element is ever evaluated with second-order duals.
    LimitedMemory,
}

/// The Ipopt options a solve in `mode` needs (`hessian_approximation exact` or
/// `limited-memory`); merge them into your own with [`Options::merge`].
///
/// ```
/// use autodiff::{hessian_options, HessianMode};
/// let mut options = ipopt::Options::new().with("tol", 1e-8);
/// options.merge(&hessian_options(HessianMode::LimitedMemory));
/// assert_eq!(
///     options.get("hessian_approximation"),
///     Some(&ipopt::OptionValue::Str("limited-memory".into()))
/// );
/// ```
pub fn hessian_options(mode: HessianMode) -> Options {
    let value = match mode {
        HessianMode::Exact => "exact",
        HessianMode::LimitedMemory => "limited-memory",
    };
    Options::new().with("hessian_approximation", value)
}
