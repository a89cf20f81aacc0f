//! The planner in closed loop: scenario files ([`scenario`]), the simulated world with the
//! obstacles' true motion ([`world`]), the obstacle tracker ([`estimator`]), the control loop
//! that re-solves in the background and corrects with the APF ([`closed_loop`], [`realtime`]).
//!
//! Data flows one way: [`scenario::Scenario`] → [`planner::Planner`] (with obstacles from the
//! [`estimator`]) → [`planner::Plan`] → command → [`world::World`].
//!
//! ```no_run
//! use sim::closed_loop::{run, LoopConfig};
//! use sim::scenario::Scenario;
//! let s = Scenario::lab();
//! let r = run(&s, &LoopConfig::from_scenario(&s), None)?;
//! println!("{} legs, min clearance {:.3} m", r.summary.legs_completed, r.summary.min_clearance_m);
//! # Ok::<(), planner::PlanError>(())
//! ```

#![forbid(unsafe_code)]

pub mod closed_loop;
pub mod estimator;
pub mod realtime;
pub mod scenario;
pub mod slot;
pub mod world;
