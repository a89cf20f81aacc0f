//! The raw plumbing of Ipopt's C interface that the solver, the callbacks and the option registry
//! share: the process-wide lock, the guard that frees a problem, the persistent application of
//! the C++ shim, option values ready for C, and the panic catcher of the C boundary. It sits below
//! all three, so none of them imports another for it.

use crate::error::SolveError;
use crate::options::{OptionValue, Options};
use ipopt_sys::shim;
use std::ffi::{c_void, CString};
use std::panic::{catch_unwind, UnwindSafe};
use std::ptr::NonNull;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One process-wide lock: MUMPS keeps global Fortran state (the instance table of its C wrapper
/// and module variables), so two threads in MUMPS at once abort the process. Every call that can
/// reach MUMPS holds it: `CreateIpoptProblem` to `FreeIpoptProblem` of the C interface, and, for
/// a persistent [`Application`], each solve (which builds a new algorithm with a new MUMPS
/// instance and destroys the previous one) and the application's destruction (which destroys
/// the last one). An idle instance between two solves makes no MUMPS call.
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

/// One `IpoptApplication` of the C++ shim (`ipopt-sys/src/shim.cpp`), kept alive across solves so
/// that Ipopt registers its options once instead of at every solve.
///
/// Its last solve's algorithm objects (with MUMPS, a MUMPS instance) live until the next solve
/// replaces them or the application is dropped. `locked` says whether dropping it must take the
/// process-wide lock: true for an application of a locked solver that is dropped outside a solve.
pub(crate) struct Application {
    ptr: NonNull<c_void>,
    locked: bool,
    /// The options its options list holds now, in the order they were set: the last
    /// [`Application::apply`] that Ipopt took whole (`None` after a refusal, and at first).
    applied: Option<Vec<(CString, CValue)>>,
}

// SAFETY: the application is a heap object of Ipopt's without thread affinity; it is used by one
// thread at a time (behind the solver's mutex, or owned by one solve), and every call that can
// reach MUMPS is made under the process-wide lock when `locked` (see `IPOPT_LOCK`).
unsafe impl Send for Application {}

impl Application {
    /// A new application (Ipopt registers all its options here). `locked`: drop it under the
    /// process-wide lock. The caller holds that lock already if its solver needs it.
    pub(crate) fn new(locked: bool) -> Result<Self, SolveError> {
        // SAFETY: no arguments; returns an owned application or null (exceptions are caught).
        let raw = unsafe { shim::uavtraj_ipopt_app_new() };
        let ptr = NonNull::new(raw).ok_or(SolveError::CreateFailed)?;
        Ok(Self {
            ptr,
            locked,
            applied: None,
        })
    }

    /// Gives the next solve exactly `options`: forgets the last solve's options ([`reset`])
    /// and sets these, unless they are the ones the application holds already, set in the
    /// same order. Then the reset and the settings would rebuild the same list, since Ipopt
    /// reads its options during a solve but does not set any. The list is always rebuilt when
    /// an option file is named: `Initialize` reads the file at every solve, and a line taken
    /// out of it since the last solve must not stay in force. A warm solver re-solves with the
    /// same options every time, and setting them was 1.3–1.5 % of the lab loop's samples
    /// (`perf record --call-graph dwarf` of `uavtraj run scenarios/lab.toml`, 2026-12-24;
    /// 0.04 % now). `Err((name, value))` names the option Ipopt refused.
    ///
    /// [`reset`]: Application::reset
    pub(crate) fn apply(
        &mut self,
        options: Vec<(CString, CValue)>,
    ) -> Result<Result<(), (CString, CValue)>, SolveError> {
        let no_file = CValue::Str(CString::default());
        let reads_a_file = options
            .iter()
            .any(|(name, value)| name.as_bytes() == b"option_file_name" && *value != no_file);
        if !reads_a_file && self.applied.as_ref() == Some(&options) {
            return Ok(Ok(()));
        }
        self.applied = None;
        self.reset()?;
        for (name, value) in &options {
            if !self.set(name, value) {
                return Ok(Err((name.clone(), value.clone())));
            }
        }
        self.applied = Some(options);
        Ok(Ok(()))
    }

    /// Forgets every option of the last solve and restores the journals of a new application.
    pub(crate) fn reset(&mut self) -> Result<(), SolveError> {
        // SAFETY: a live application, used by this thread only (`&mut self`).
        match unsafe { shim::uavtraj_ipopt_app_reset(self.ptr.as_ptr()) } {
            0 => Ok(()),
            _ => Err(SolveError::CreateFailed),
        }
    }

    /// Removes the application's journals: until the next [`Application::reset`] nothing it
    /// does prints, not even the refusal of an option (which Ipopt writes to standard output
    /// with the option's documentation).
    pub(crate) fn mute(&mut self) -> Result<(), SolveError> {
        // SAFETY: a live application, used by this thread only (`&mut self`).
        match unsafe { shim::uavtraj_ipopt_app_mute(self.ptr.as_ptr()) } {
            0 => Ok(()),
            _ => Err(SolveError::CreateFailed),
        }
    }

    /// Sets one option; false if Ipopt refuses it.
    pub(crate) fn set(&mut self, name: &CString, value: &CValue) -> bool {
        let app = self.ptr.as_ptr();
        // SAFETY: a live application; both strings are NUL-terminated and only read (Ipopt copies
        // them).
        let took = unsafe {
            match value {
                CValue::Str(s) => shim::uavtraj_ipopt_app_set_str(app, name.as_ptr(), s.as_ptr()),
                CValue::Num(v) => shim::uavtraj_ipopt_app_set_num(app, name.as_ptr(), *v),
                CValue::Int(v) => shim::uavtraj_ipopt_app_set_int(app, name.as_ptr(), *v),
            }
        };
        took == 1
    }

    /// Initializes the application with the options set and solves `nlp`.
    ///
    /// # Safety
    /// Every pointer of `nlp` must be valid for the sizes it states during the call (the g arrays
    /// may be null only when `m` = 0) and `user_data` must be what the callbacks expect. With a
    /// locked solver, the caller holds the process-wide lock.
    pub(crate) unsafe fn solve(
        &mut self,
        nlp: &shim::UavtrajIpoptNlp,
    ) -> ipopt_sys::ApplicationReturnStatus {
        // SAFETY: a live application used by this thread only; `nlp` as the caller guarantees.
        unsafe { shim::uavtraj_ipopt_app_solve(self.ptr.as_ptr(), nlp) }
    }
}

impl Drop for Application {
    fn drop(&mut self) {
        let ptr = self.ptr.as_ptr();
        // SAFETY: created by uavtraj_ipopt_app_new and freed exactly once; under the lock when
        // this application's solver needs it (its MUMPS instance is torn down here).
        let free = || unsafe { shim::uavtraj_ipopt_app_free(ptr) };
        if self.locked {
            with_ipopt_lock(free);
        } else {
            free();
        }
    }
}

/// An option value ready for C.
#[derive(Debug, Clone)]
pub(crate) enum CValue {
    Str(CString),
    Num(f64),
    Int(i32),
}

/// Equal when Ipopt would be given the same value: numbers compare by their bits.
impl PartialEq for CValue {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (CValue::Str(a), CValue::Str(b)) => a == b,
            (CValue::Num(a), CValue::Num(b)) => a.to_bits() == b.to_bits(),
            (CValue::Int(a), CValue::Int(b)) => a == b,
            _ => false,
        }
    }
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
