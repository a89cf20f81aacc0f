//! Status codes, the Rust error behind them, the thread-local last-error message and the guard
//! that every entry point runs its body in.

use planner::PlanError;
use sim::scenario::ScenarioError;
use std::cell::RefCell;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use thiserror::Error;

/// The status code every function returns (an `int32_t`). `UAVTRAJ_STATUS_OK` is 0; every other
/// value is an error whose message `uavtraj_last_error()` gives on the calling thread.
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UavtrajStatus {
    /// Success.
    Ok = 0,
    /// A required pointer (handle, input array or output buffer) was NULL.
    NullPointer = 1,
    /// An argument is invalid: NaN or infinite number, non-positive radius, wrong obstacle
    /// count, unknown solve mode, decreasing time...
    InvalidArgument = 2,
    /// An output buffer's stated length is shorter than what the call must write; nothing was
    /// written.
    BufferTooShort = 3,
    /// The scenario text is not valid TOML or does not match the scenario schema, or is not UTF-8.
    ParseError = 4,
    /// The scenario file could not be read.
    IoError = 5,
    /// The call needs something that is not there yet: a result or a trajectory before the first
    /// solve, a planner that was moved into a closed loop, a command before the first
    /// observation.
    NotReady = 6,
    /// The solver ran but did not converge. The result and the trajectory of that solve are
    /// still readable (`uavtraj_planner_result`, `uavtraj_planner_sample`).
    SolveFailed = 7,
    /// An internal error (the solver refused the problem, a bug).
    Internal = 8,
    /// A panic was caught at the boundary (a bug: please report it). The handle may be freed.
    Panic = 9,
}

impl UavtrajStatus {
    /// The constant's name as a static C string.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Ok => "UAVTRAJ_STATUS_OK\0",
            Self::NullPointer => "UAVTRAJ_STATUS_NULL_POINTER\0",
            Self::InvalidArgument => "UAVTRAJ_STATUS_INVALID_ARGUMENT\0",
            Self::BufferTooShort => "UAVTRAJ_STATUS_BUFFER_TOO_SHORT\0",
            Self::ParseError => "UAVTRAJ_STATUS_PARSE_ERROR\0",
            Self::IoError => "UAVTRAJ_STATUS_IO_ERROR\0",
            Self::NotReady => "UAVTRAJ_STATUS_NOT_READY\0",
            Self::SolveFailed => "UAVTRAJ_STATUS_SOLVE_FAILED\0",
            Self::Internal => "UAVTRAJ_STATUS_INTERNAL\0",
            Self::Panic => "UAVTRAJ_STATUS_PANIC\0",
        }
    }

    /// The status for a raw code, if it is one.
    pub(crate) fn from_code(code: i32) -> Option<Self> {
        Some(match code {
            0 => Self::Ok,
            1 => Self::NullPointer,
            2 => Self::InvalidArgument,
            3 => Self::BufferTooShort,
            4 => Self::ParseError,
            5 => Self::IoError,
            6 => Self::NotReady,
            7 => Self::SolveFailed,
            8 => Self::Internal,
            9 => Self::Panic,
            _ => return None,
        })
    }
}

/// Why a C API call failed; its `Display` text becomes the last-error message.
#[derive(Debug, Error)]
pub enum CapiError {
    /// A required pointer was NULL.
    #[error("null pointer: `{0}` must not be NULL")]
    NullPointer(&'static str),
    /// An argument is invalid.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// An output buffer is too short.
    #[error("buffer too short: `{name}` holds {len} values, {needed} needed")]
    BufferTooShort {
        /// The parameter.
        name: &'static str,
        /// Its stated length.
        len: usize,
        /// The length the call needs.
        needed: usize,
    },
    /// Bad scenario text.
    #[error("parse error: {0}")]
    Parse(String),
    /// Unreadable scenario file.
    #[error("I/O error: {0}")]
    Io(String),
    /// Something is missing.
    #[error("not ready: {0}")]
    NotReady(String),
    /// The solve did not converge (its result is kept).
    #[error("solve failed: {0}")]
    SolveFailed(String),
    /// Internal error.
    #[error("internal error: {0}")]
    Internal(String),
}

impl CapiError {
    /// The status code of this error.
    pub fn status(&self) -> UavtrajStatus {
        match self {
            Self::NullPointer(_) => UavtrajStatus::NullPointer,
            Self::InvalidArgument(_) => UavtrajStatus::InvalidArgument,
            Self::BufferTooShort { .. } => UavtrajStatus::BufferTooShort,
            Self::Parse(_) => UavtrajStatus::ParseError,
            Self::Io(_) => UavtrajStatus::IoError,
            Self::NotReady(_) => UavtrajStatus::NotReady,
            Self::SolveFailed(_) => UavtrajStatus::SolveFailed,
            Self::Internal(_) => UavtrajStatus::Internal,
        }
    }

    /// An [`CapiError::InvalidArgument`].
    pub(crate) fn invalid(msg: impl Into<String>) -> Self {
        Self::InvalidArgument(msg.into())
    }
}

impl From<ScenarioError> for CapiError {
    fn from(e: ScenarioError) -> Self {
        let msg = e.to_string();
        match e {
            ScenarioError::Parse(_) => Self::Parse(msg),
            ScenarioError::Io { .. } => Self::Io(msg),
            ScenarioError::Invalid { .. } => Self::InvalidArgument(msg),
            ScenarioError::Serialize(_) => Self::Internal(msg),
        }
    }
}

impl From<PlanError> for CapiError {
    fn from(e: PlanError) -> Self {
        match e {
            e @ (PlanError::InvalidInput { .. } | PlanError::StructureChanged(_)) => {
                Self::InvalidArgument(e.to_string())
            }
            e @ (PlanError::Solver(_) | PlanError::Internal(_)) => Self::Internal(e.to_string()),
        }
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(msg: &str) {
    let c = CString::new(msg.replace('\0', "\\0")).unwrap_or_default();
    // `try_with`: during thread teardown the slot may be gone; then the message is dropped.
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut slot) = e.try_borrow_mut() {
            *slot = c;
        }
    });
}

/// Runs an entry point's body: maps its error to a status code and the last-error message, and
/// catches any panic so that none unwinds into C.
pub(crate) fn guard(f: impl FnOnce() -> Result<(), CapiError>) -> UavtrajStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_last_error("");
            UavtrajStatus::Ok
        }
        Ok(Err(e)) => {
            set_last_error(&e.to_string());
            e.status()
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown payload".into());
            set_last_error(&format!("panic caught at the C boundary (a bug): {what}"));
            UavtrajStatus::Panic
        }
    }
}

/// The message of the last failed call on this thread (empty after a successful call). The
/// pointer is never NULL and stays valid until the next call into this library on the same
/// thread.
#[no_mangle]
pub extern "C" fn uavtraj_last_error() -> *const c_char {
    catch_unwind(|| {
        LAST_ERROR
            .try_with(|e| e.try_borrow().map(|s| s.as_ptr()).ok())
            .ok()
            .flatten()
    })
    .ok()
    .flatten()
    .unwrap_or(c"".as_ptr())
}

/// Copies the message of the last failed call on this thread into `buf` (`len` bytes including
/// the terminating NUL), truncating if needed; always NUL-terminates when `len > 0`. Returns the
/// length of the full message in bytes without the NUL (like `snprintf`), so a return value
/// `>= len` means it was truncated. `buf` may be NULL when `len` is 0 (to query the length).
///
/// # Safety
/// `buf` must be NULL or valid for writes of `len` bytes.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_last_error_message(buf: *mut c_char, len: usize) -> usize {
    catch_unwind(AssertUnwindSafe(|| {
        let msg: Vec<u8> = LAST_ERROR
            .try_with(|e| e.try_borrow().map(|s| s.as_bytes().to_vec()).ok())
            .ok()
            .flatten()
            .unwrap_or_default();
        if !buf.is_null() && len > 0 {
            let n = msg.len().min(len - 1);
            // SAFETY: `buf` is valid for `len` bytes (caller's contract) and `n + 1 <= len`;
            // `msg` is our own vector, so the regions do not overlap.
            unsafe {
                std::ptr::copy_nonoverlapping(msg.as_ptr().cast::<c_char>(), buf, n);
                *buf.add(n) = 0;
            }
        }
        msg.len()
    }))
    .unwrap_or(0)
}

/// The name of a status code as a static string (for example `"UAVTRAJ_STATUS_NOT_READY"`), or
/// `"UAVTRAJ_STATUS_UNKNOWN"` for a value that is not a status code. Never NULL.
#[no_mangle]
pub extern "C" fn uavtraj_status_name(status: i32) -> *const c_char {
    let name = UavtrajStatus::from_code(status).map_or("UAVTRAJ_STATUS_UNKNOWN\0", |s| s.name());
    name.as_ptr().cast()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last() -> String {
        // SAFETY: `uavtraj_last_error` returns a valid NUL-terminated string.
        unsafe { CStr::from_ptr(uavtraj_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let s = guard(|| panic!("boom {}", 42));
        assert_eq!(s, UavtrajStatus::Panic);
        assert!(last().contains("boom 42"), "{}", last());
        assert_eq!(guard(|| Ok(())), UavtrajStatus::Ok);
        assert_eq!(last(), "");
    }

    #[test]
    fn messages_are_truncated_and_nul_terminated() {
        let s = guard(|| Err(CapiError::NotReady("0123456789".into())));
        assert_eq!(s, UavtrajStatus::NotReady);
        let full = last();
        let mut buf = [1 as c_char; 8];
        // SAFETY: `buf` holds 8 bytes.
        let n = unsafe { uavtraj_last_error_message(buf.as_mut_ptr(), buf.len()) };
        assert_eq!(n, full.len());
        // SAFETY: the function NUL-terminated `buf`.
        let got = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap();
        assert_eq!(got, &full[..7]);
        // SAFETY: NULL with length 0 is allowed.
        assert_eq!(
            unsafe { uavtraj_last_error_message(std::ptr::null_mut(), 0) },
            full.len()
        );
    }

    #[test]
    fn status_names_round_trip() {
        for code in 0..10 {
            let s = UavtrajStatus::from_code(code).unwrap();
            assert_eq!(s as i32, code);
            assert!(s.name().ends_with('\0'));
        }
        // SAFETY: static NUL-terminated strings.
        let n = unsafe { CStr::from_ptr(uavtraj_status_name(99)) };
        assert_eq!(n.to_str().unwrap(), "UAVTRAJ_STATUS_UNKNOWN");
    }
}
