//! The paper's planner: a Chebyshev pseudospectral transcription of the minimum-time problem with
//! the smooth tanh-gated obstacle constraint, solved by Ipopt with exact derivatives, re-solved
//! warm in a receding horizon, and corrected at a high rate by an artificial potential field.
//!
//! This crate is the core: it knows problems ([`transcription::ProblemData`]), not scenario files
//! or simulations. Data flows one way: problem → [`transcription`] (with [`constraints`],
//! [`cgl`], [`guess`]) → [`planner`] (Ipopt) → [`plan`] (trajectory, clearance certificate) →
//! [`apf`] (command). The crates above it: `sim` (scenario files, the world, the estimator, the
//! closed loop), `lab` (batches, benchmarks, reports), `cli` (the `uavtraj` program) and
//! `uavtraj` (the C API).
//!
//! ```no_run
//! use planner::{Budget, SolveMode};
//! use sim::scenario::Scenario;
//! let mut p = Scenario::lab().planner()?;
//! let plan = p.solve(SolveMode::Cold, &Budget::default())?;
//! println!("T = {:.3} s, {} iterations, clearance {:.3} m", plan.duration(), plan.iterations(), plan.min_clearance());
//! # Ok::<(), planner::PlanError>(())
//! ```

#![forbid(unsafe_code)]

#[macro_use]
mod names;

pub mod apf;
pub mod cgl;
pub mod collocation;
pub mod constraints;
mod error;
pub mod feasibility;
pub mod guess;
pub mod obstacle;
pub mod plan;
pub mod planner;
pub mod safety;
pub mod transcription;
pub mod vec3;
pub mod warm;

pub use crate::cgl::Degree;
pub use crate::planner::{Budget, Planner, SolveMode, SolverConfig};
pub use error::PlanError;
pub use plan::{Attempt, Clearance, Outcome, Plan, Trajectory};
