//! Helpers shared by the C API's integration tests.

use std::ffi::CStr;
use uavtraj::{uavtraj_last_error, UavtrajStatus};

/// The calling thread's last error message.
pub fn last_error() -> String {
    // SAFETY: `uavtraj_last_error` never returns NULL and the string is NUL-terminated.
    unsafe { CStr::from_ptr(uavtraj_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// Asserts `OK`, naming `what` and the error message otherwise.
pub fn ok(s: UavtrajStatus, what: &str) {
    assert_eq!(s, UavtrajStatus::Ok, "{what}: {}", last_error());
}
