//! The paper's planner: a Chebyshev pseudospectral transcription of the minimum-time problem with
//! the smooth tanh-gated obstacle constraint, solved by Ipopt with exact derivatives, re-solved
//! warm in a receding horizon, and corrected at a high rate by an artificial potential field.
//!
//! Data flows one way: [`scenario`] → [`transcription`] (with [`constraints`], [`cgl`],
//! [`guess`]) → [`planner`] (Ipopt) → [`plan`] (trajectory, clearance certificate) →
//! [`apf`] and [`closed_loop`] (command).
//!
//! ```no_run
//! use planner::{scenario::Scenario, Budget, Planner, SolveMode};
//! let mut p = Scenario::lab().planner()?;
//! let plan = p.solve(SolveMode::Cold, &Budget::default())?;
//! println!("T = {:.3} s, {} iterations, clearance {:.3} m", plan.duration(), plan.iterations(), plan.min_clearance());
//! # Ok::<(), planner::PlanError>(())
//! ```

#![forbid(unsafe_code)]

#[macro_use]
mod names;

pub mod apf;
pub mod batch;
pub mod bench;
pub mod cgl;
pub mod closed_loop;
pub mod constraints;
mod error;
pub mod estimator;
pub mod feasibility;
pub mod guess;
pub mod obstacle;
pub mod plan;
pub mod planner;
pub mod realtime;
pub mod report;
pub mod scenario;
pub mod slot;
pub mod transcription;
pub mod world;

pub use crate::cgl::Degree;
pub use crate::planner::{Attempt, Budget, Outcome, Plan, Planner, SolveMode, SolverConfig};
pub use error::PlanError;
pub use plan::{Clearance, Trajectory};
