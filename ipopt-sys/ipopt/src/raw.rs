//! The raw plumbing of Ipopt's C interface that the solver, the callbacks and the option registry
//! share: the process-wide lock, the guard that frees a problem, option values ready for C, and
//! the panic catcher of the C boundary. It sits below all three, so none of them imports another
//! for it.

use crate::error::SolveError;
use crate::options::{OptionValue, Options};
use std::ffi::CString;
use std::panic::{catch_unwind, UnwindSafe};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One process-wide lock: MUMPS keeps global Fortran state, so two Ipopt problems alive at once
/// (create, solve *and* free) abort the process. Held from `CreateIpoptProblem` to
/// `FreeIpoptProblem`.
static IPOPT_LOCK: Mutex<()> = Mutex::new(());

/// Runs `f` while holding the process-wide Ipopt lock (a poisoned lock is still a lock: the state
/// it guards lives in C and is torn down by every `FreeIpoptProblem`).
pub(crate) fn with_ipopt_lock<R>(f: impl FnOnce() -> R) -> (R, Duration) {
    let start = Instant::now();
    let guard = IPOPT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let waited = start.elapsed();
    let r = f();
    drop(guard);
    (r, waited)
}

/// Runs `f` under the process-wide lock if `locked`, else directly (zero wait).
pub(crate) fn maybe_locked<R>(locked: bool, f: impl FnOnce() -> R) -> (R, Duration) {
    if locked {
        with_ipopt_lock(f)
    } else {
        (f(), Duration::ZERO)
    }
}

/// Frees the Ipopt problem however the solve ends.
pub(crate) struct ProblemGuard(pub(crate) ipopt_sys::IpoptProblem);

impl ProblemGuard {
    pub(crate) fn set(&self, name: &CString, value: &CValue) -> bool {
        let key = name.as_ptr() as *mut _;
        // SAFETY: self.0 is a live problem; Ipopt copies the strings and does not write to them.
        unsafe {
            match value {
                CValue::Str(s) => {
                    ipopt_sys::AddIpoptStrOption(self.0, key, s.as_ptr() as *mut _) != 0
                }
                CValue::Num(v) => ipopt_sys::AddIpoptNumOption(self.0, key, *v) != 0,
                CValue::Int(v) => ipopt_sys::AddIpoptIntOption(self.0, key, *v) != 0,
            }
        }
    }
}

impl Drop for ProblemGuard {
    fn drop(&mut self) {
        // SAFETY: created by CreateIpoptProblem, freed exactly once, while the lock is held.
        unsafe { ipopt_sys::FreeIpoptProblem(self.0) }
    }
}

/// An option value ready for C.
pub(crate) enum CValue {
    Str(CString),
    Num(f64),
    Int(i32),
}

pub(crate) fn to_c_options(options: &Options) -> Result<Vec<(CString, CValue)>, SolveError> {
    let nul = |name: &str| SolveError::InvalidOption {
        name: name.to_owned(),
        reason: "contains a NUL byte".into(),
    };
    options
        .iter()
        .map(|(name, value)| {
            let key = CString::new(name).map_err(|_| nul(name))?;
            let v = match value {
                OptionValue::Str(s) => {
                    CValue::Str(CString::new(s.as_str()).map_err(|_| nul(name))?)
                }
                OptionValue::Num(v) => CValue::Num(*v),
                OptionValue::Int(v) => CValue::Int(*v),
            };
            Ok((key, v))
        })
        .collect()
}

/// Runs `f` and stops a panic in it before it can unwind into C: `Err` holds the panic's message.
/// The callbacks run the problem's methods and the observer through it, so nothing unwinds
/// into Ipopt.
pub(crate) fn catch_panic<R>(f: impl FnOnce() -> R + UnwindSafe) -> Result<R, String> {
    catch_unwind(f).map_err(|payload| panic_message(&*payload))
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_owned()
    }
}
