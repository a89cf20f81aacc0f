//! The uavtraj planner for C and C++ flight stacks: a thin C layer over the Rust API of the
//! `planner` crate, with opaque handles, `int32_t` status codes and a thread-local error message.
//!
//! The header `include/uavtraj.h` (workspace root) is generated from this crate by cbindgen
//! (`planner/capi/cbindgen.toml`) and checked by `tests/header.rs`; regenerate it with
//! `UAVTRAJ_BLESS=1 cargo test -p uavtraj --test header`.
//!
//! Rules kept by every entry point: it runs its body under `catch_unwind` (no panic crosses the
//! boundary), checks every pointer for NULL, every number for NaN and every output buffer against
//! its stated length before writing, and reports failures as a status code plus the message of
//! [`uavtraj_last_error`]. Its `unsafe` code is this C boundary only; the other FFI boundaries
//! are in the `ipopt-sys`, `ipopt` and `hsl` crates.

mod apf;
mod closed_loop;
mod error;
mod ffi;
mod planner;

pub use crate::apf::{uavtraj_apf_command, UAVTRAJ_APF_PAPER_ALPHA, UAVTRAJ_APF_PAPER_ETA};
pub use crate::closed_loop::{
    uavtraj_loop_command, uavtraj_loop_free, uavtraj_loop_push_observation, uavtraj_loop_set_goal,
    uavtraj_loop_set_route, uavtraj_loop_start, uavtraj_loop_stats, uavtraj_loop_stop, UavtrajLoop,
    UavtrajLoopStats,
};
pub use crate::error::{
    uavtraj_last_error, uavtraj_last_error_message, uavtraj_status_name, CapiError, UavtrajStatus,
};
pub use crate::planner::{
    uavtraj_planner_clearance, uavtraj_planner_create_from_file, uavtraj_planner_create_from_toml,
    uavtraj_planner_free, uavtraj_planner_obstacle_count, uavtraj_planner_problem_size,
    uavtraj_planner_result, uavtraj_planner_sample, uavtraj_planner_set_goal,
    uavtraj_planner_set_obstacles, uavtraj_planner_set_start, uavtraj_planner_solve,
    UavtrajLinearSolver, UavtrajPlanner, UavtrajProblemSize, UavtrajResult, UavtrajSolveMode,
};

use std::ffi::c_char;

/// Major version of the library this header belongs to.
pub const UAVTRAJ_VERSION_MAJOR: u32 = 0;
/// Minor version.
pub const UAVTRAJ_VERSION_MINOR: u32 = 2;
/// Patch version.
pub const UAVTRAJ_VERSION_PATCH: u32 = 0;
/// The version as a string, `"MAJOR.MINOR.PATCH"` (the header builds its `UAVTRAJ_VERSION`
/// macro from the three numbers, since cbindgen cannot emit string constants).
pub const UAVTRAJ_VERSION: &str = "0.2.0";

/// The version of the loaded library as a static string (`"MAJOR.MINOR.PATCH"`); compare with
/// `UAVTRAJ_VERSION` to detect a header/library mismatch. Never NULL.
#[no_mangle]
pub extern "C" fn uavtraj_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}
