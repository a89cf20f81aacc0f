//! The paper's Chebyshev pseudospectral minimum-time UAV planner with APF correction
//! (see `DESIGN.md`).
//!
//! Modules so far:
//! - [`cgl`]: Chebyshev–Gauss–Lobatto nodes, differentiation matrix, interpolation, quadrature;
//! - [`obstacle`]: obstacle motion predictions, generic over dual numbers;
//! - [`scenario`]: TOML scenario files, validation, true obstacle motion, sweep overrides;
//! - [`guess`]: the initial guess of DESIGN §4;
//! - [`apf`]: the artificial potential field correction of DESIGN §6.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod apf;
pub mod cgl;
pub mod guess;
pub mod obstacle;
pub mod scenario;
// Further modules (constraints, transcription, planner/solve, ...) are added alongside.
