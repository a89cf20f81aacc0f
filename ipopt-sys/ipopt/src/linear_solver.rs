//! Choosing Ipopt's linear solver: MUMPS (Debian's build), the built-in thread-safe KKT solver
//! of the `hsl` crate, or a real HSL library.
//!
//! Debian's Ipopt 3.11 has MUMPS compiled in and reaches the HSL codes only through its *HSL
//! loader*: with `linear_solver ma27` it `dlopen`s `libhsl.so` and looks up `ma27id_`…`ma27cd_`.
//! [`LinearSolver::Builtin`] and [`LinearSolver::Hsl`] load such a library once per process, by
//! absolute path with `RTLD_NOW | RTLD_GLOBAL`, and register it with Ipopt's loader
//! (`LSL_loadHSL`), so no `LD_LIBRARY_PATH` is needed. One HSL library per process: asking for
//! another one after the first has been loaded is an error.

use crate::error::SolveError;
use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
use std::ffi::{c_char, c_int, CStr, CString};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Environment variable naming the built-in solver's library (`libhsl.so` of the `hsl` crate).
pub const BUILTIN_LIBRARY_ENV: &str = "UAVTRAJ_HSL_LIB";

/// File name of the built-in solver's library.
pub const BUILTIN_LIBRARY_NAME: &str = "libhsl.so";

/// The sparse symmetric-indefinite solver behind Ipopt's Newton steps.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum LinearSolver {
    /// MUMPS 5.5, compiled into Debian's Ipopt (the default). Not thread-safe: solves are
    /// serialized by a process-wide lock.
    #[default]
    Mumps,
    /// The built-in solver of the `hsl` crate behind Ipopt's MA27 interface: a sparse
    /// LDLᵀ without global state, so solves using it run in parallel without the lock.
    ///
    /// Its library is found through [`BUILTIN_LIBRARY_ENV`], else as [`BUILTIN_LIBRARY_NAME`]
    /// next to the current executable, or next to the shared library this crate is linked into
    /// (`libuavtraj.so` for C programs), or in one of their three parent directories (cargo puts
    /// it in `target/<profile>/`, test binaries in `target/<profile>/deps/`; build it with
    /// `cargo build -p hsl`). It has no MC19, so `linear_system_scaling` is set to `none`
    /// (asking for `mc19` with it is an error).
    Builtin,
    /// A real HSL library (e.g. a `libcoinhsl.so` or `libhsl.so` the user has), used through
    /// `linear_solver ma27`. Solves keep the process-wide lock (MA27 has Fortran COMMON blocks).
    Hsl(PathBuf),
}

impl LinearSolver {
    /// True if solves with this solver need Ipopt's process-wide lock.
    pub fn needs_lock(&self) -> bool {
        !matches!(self, Self::Builtin)
    }

    /// Loads the solver's library if it has one (once per process) and returns the Ipopt options
    /// that select it.
    pub(crate) fn prepare(&self) -> Result<Vec<(&'static str, &'static str)>, SolveError> {
        match self {
            Self::Mumps => Ok(vec![("linear_solver", "mumps")]),
            Self::Builtin => {
                let path = builtin_library_path()?;
                ensure_loaded(&path, true)?;
                Ok(vec![
                    ("linear_solver", "ma27"),
                    ("linear_system_scaling", "none"),
                ])
            }
            Self::Hsl(path) => {
                ensure_loaded(path, false)?;
                Ok(vec![("linear_solver", "ma27")])
            }
        }
    }
}

fn unavailable(message: String) -> SolveError {
    SolveError::LinearSolverUnavailable(message)
}

/// The file of the loaded object (executable or shared library) that holds `addr`, by `dladdr`.
fn object_of(addr: *const std::ffi::c_void) -> Option<PathBuf> {
    // SAFETY: an all-zero Dl_info is a valid value to be overwritten (pointers null).
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    // SAFETY: dladdr only reads the address and writes into `info`.
    let found = unsafe { libc::dladdr(addr, &mut info) } != 0;
    if !found || info.dli_fname.is_null() {
        return None;
    }
    // SAFETY: dli_fname is a NUL-terminated path owned by the dynamic loader, valid while the
    // object stays loaded (it holds this very function).
    let name = unsafe { CStr::from_ptr(info.dli_fname) };
    let path = PathBuf::from(std::ffi::OsStr::from_bytes(name.to_bytes()));
    // The main program may be reported by its bare name: resolve it through the file system.
    path.canonicalize().ok()
}

/// The object this crate's code is linked into: the executable for a Rust program,
/// `libuavtraj.so` for a C program that links the C API.
fn this_object() -> Option<PathBuf> {
    object_of(builtin_library_path as *const std::ffi::c_void)
}

/// Where the built-in solver's library is: [`BUILTIN_LIBRARY_ENV`] if set, else the first
/// [`BUILTIN_LIBRARY_NAME`] found next to the current executable or next to the shared library
/// holding this crate (`libuavtraj.so`), or up to three directories up from either, or in a
/// `deps/` folder there (where `cargo test` leaves it).
pub fn builtin_library_path() -> Result<PathBuf, SolveError> {
    if let Some(p) = std::env::var_os(BUILTIN_LIBRARY_ENV) {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(unavailable(format!(
                "{BUILTIN_LIBRARY_ENV}={} is not a file",
                p.display()
            )))
        };
    }
    let exe = std::env::current_exe()
        .map_err(|e| unavailable(format!("cannot locate the current executable: {e}")))?;
    // `cargo build` uplifts the library next to the binaries (`target/<profile>/`), but `cargo
    // test` leaves it in `target/<profile>/deps/` only: look in both. A C program finds it next
    // to `libuavtraj.so`, wherever the program itself is.
    let mut searched: Vec<PathBuf> = Vec::new();
    for object in std::iter::once(exe).chain(this_object()) {
        for d in object
            .parent()
            .into_iter()
            .flat_map(Path::ancestors)
            .take(4)
        {
            for p in [
                d.join(BUILTIN_LIBRARY_NAME),
                d.join("deps").join(BUILTIN_LIBRARY_NAME),
            ] {
                if !searched.contains(&p) {
                    searched.push(p);
                }
            }
        }
    }
    searched
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| {
            unavailable(format!(
            "the built-in KKT solver library {BUILTIN_LIBRARY_NAME} was not found (looked in {}); \
             build it with `cargo build -p hsl` (same profile) or set {BUILTIN_LIBRARY_ENV}",
            searched
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))
        })
}

/// Counts and times of the built-in KKT solver's calls on the calling thread (the layout of
/// the `hsl` crate's `counters::Counters`); subtract two readings of [`builtin_counters`] to
/// split a solve's time.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct KktCounters {
    /// Analyses (`ma27ad_`).
    pub analyses: u64,
    /// Factorizations (`ma27bd_`).
    pub factorizations: u64,
    /// Factorizations that took the pivoted (multifrontal) path.
    pub pivoted: u64,
    /// Factorizations that ended in an error (singular and the like).
    pub failed: u64,
    /// Triangular solves (`ma27cd_`).
    pub solves: u64,
    /// Time in analyses, nanoseconds.
    pub analysis_ns: u64,
    /// Time in factorizations, nanoseconds.
    pub factorization_ns: u64,
    /// Time in triangular solves, nanoseconds.
    pub solve_ns: u64,
}

impl KktCounters {
    /// The work done between `earlier` and `self`.
    pub fn since(&self, earlier: &KktCounters) -> KktCounters {
        KktCounters {
            analyses: self.analyses.saturating_sub(earlier.analyses),
            factorizations: self.factorizations.saturating_sub(earlier.factorizations),
            pivoted: self.pivoted.saturating_sub(earlier.pivoted),
            failed: self.failed.saturating_sub(earlier.failed),
            solves: self.solves.saturating_sub(earlier.solves),
            analysis_ns: self.analysis_ns.saturating_sub(earlier.analysis_ns),
            factorization_ns: self
                .factorization_ns
                .saturating_sub(earlier.factorization_ns),
            solve_ns: self.solve_ns.saturating_sub(earlier.solve_ns),
        }
    }

    /// The work of `self` and `other` together (field by field, saturating).
    pub fn plus(&self, other: &KktCounters) -> KktCounters {
        KktCounters {
            analyses: self.analyses.saturating_add(other.analyses),
            factorizations: self.factorizations.saturating_add(other.factorizations),
            pivoted: self.pivoted.saturating_add(other.pivoted),
            failed: self.failed.saturating_add(other.failed),
            solves: self.solves.saturating_add(other.solves),
            analysis_ns: self.analysis_ns.saturating_add(other.analysis_ns),
            factorization_ns: self.factorization_ns.saturating_add(other.factorization_ns),
            solve_ns: self.solve_ns.saturating_add(other.solve_ns),
        }
    }
}

type CountersFn = unsafe extern "C" fn(*mut KktCounters);

/// The calling thread's [`KktCounters`] when the built-in solver's library is loaded (a solve
/// with [`LinearSolver::Builtin`] has run in this process) and has them; `None` otherwise.
pub fn builtin_counters() -> Option<KktCounters> {
    let f = LOADED.get()?.counters?;
    let mut out = KktCounters::default();
    // SAFETY: `f` is `uavtraj_kkt_counters` of the library kept loaded in `LOADED`, whose
    // signature is `fn(*mut Counters)` with `Counters` laid out as `KktCounters`; `out` is valid
    // for one write.
    unsafe { f(&mut out) };
    Some(out)
}

/// The HSL library this process has loaded.
#[derive(Debug)]
struct Loaded {
    path: PathBuf,
    /// `uavtraj_kkt_counters` of the built-in solver (valid while `_library` is loaded).
    counters: Option<CountersFn>,
    /// Kept open for the life of the process (Ipopt holds pointers into it).
    _library: Library,
}

static LOADED: OnceLock<Loaded> = OnceLock::new();
static LOADING: Mutex<()> = Mutex::new(());

type LoadHsl = unsafe extern "C" fn(*const c_char, *mut c_char, c_int) -> c_int;
type IsAvailable = unsafe extern "C" fn() -> c_int;
type Version = unsafe extern "C" fn() -> *const c_char;

fn check_same(loaded: &Loaded, path: &Path) -> Result<(), SolveError> {
    if loaded.path == path {
        Ok(())
    } else {
        Err(unavailable(format!(
            "this process already uses the HSL library {}; cannot switch to {} \
             (Ipopt's loader holds one library per process)",
            loaded.path.display(),
            path.display()
        )))
    }
}

/// Loads `path` (once) and registers it with Ipopt's HSL loader.
fn ensure_loaded(path: &Path, builtin: bool) -> Result<(), SolveError> {
    let path = path
        .canonicalize()
        .map_err(|e| unavailable(format!("HSL library {}: {e}", path.display())))?;
    if let Some(l) = LOADED.get() {
        return check_same(l, &path);
    }
    let _guard = LOADING.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(l) = LOADED.get() {
        return check_same(l, &path);
    }
    let loaded = load(&path, builtin)?;
    check_same(LOADED.get_or_init(|| loaded), &path)
}

/// A handle of the loaded libipopt (the object defining `IpoptSolve`), or of the global scope
/// when it cannot be found that way.
fn ipopt_library() -> Library {
    let libipopt = object_of(ipopt_sys::IpoptSolve as *const std::ffi::c_void);
    if let Some(path) = libipopt {
        // SAFETY: RTLD_NOLOAD only returns a handle of an object that is already loaded (this
        // one is: it holds IpoptSolve); no initializer runs.
        if let Ok(l) = unsafe { Library::open(Some(&path), RTLD_NOW | libc::RTLD_NOLOAD) } {
            return l;
        }
    }
    Library::this()
}

fn load(path: &Path, builtin: bool) -> Result<Loaded, SolveError> {
    let shown = path.display();
    // SAFETY: loading runs the library's initializers; an HSL library (ours is plain Rust
    // without constructors, HSL's are Fortran) has no initializer with preconditions.
    let library = unsafe { Library::open(Some(path), RTLD_NOW | RTLD_GLOBAL) }
        .map_err(|e| unavailable(format!("cannot load {shown}: {e}")))?;
    for sym in ["ma27id_", "ma27ad_", "ma27bd_", "ma27cd_"] {
        let name = CString::new(sym).expect("no NUL");
        // SAFETY: only the symbol's address is looked up; it is not called here.
        if unsafe { library.get::<unsafe extern "C" fn()>(name.as_bytes_with_nul()) }.is_err() {
            return Err(unavailable(format!(
                "{shown} has no {sym}: not an MA27 library"
            )));
        }
    }
    if builtin {
        // SAFETY: `uavtraj_kkt_version` has this signature in the hsl crate.
        let version =
            unsafe { library.get::<Version>(b"uavtraj_kkt_version\0") }.map_err(|_| {
                unavailable(format!(
                    "{shown} is not the built-in solver (no uavtraj_kkt_version); \
                 use LinearSolver::Hsl for a real HSL library"
                ))
            })?;
        // SAFETY: returns a pointer to a static NUL-terminated string.
        let v = unsafe { CStr::from_ptr(version()) };
        // The marker predates the crate's rename to `hsl` and is kept: it is part of its C ABI.
        if !v.to_bytes().starts_with(b"uavtraj-kkt") {
            return Err(unavailable(format!(
                "{shown}: unexpected identification {v:?}"
            )));
        }
    }
    // Register it with Ipopt's HSL loader now, once, so that no solve ever runs the loader
    // (which writes process-wide function pointers) concurrently with another. The loader's
    // symbols are looked up in libipopt itself: when this crate lives in a library opened with
    // RTLD_LOCAL (Python's ctypes does that), libipopt's symbols are not in the global scope
    // that `Library::this()` searches.
    let this = ipopt_library();
    // SAFETY: LSL_loadHSL has this signature in Ipopt 3.11's HSLLoader.
    let load_hsl = unsafe { this.get::<LoadHsl>(b"LSL_loadHSL\0") }.map_err(|_| {
        unavailable("this Ipopt has no HSL loader (LSL_loadHSL): it cannot use MA27".into())
    })?;
    let cpath = CString::new(path.as_os_str().as_bytes())
        .map_err(|_| unavailable(format!("{shown}: path contains a NUL byte")))?;
    let mut msg = [0 as c_char; 512];
    // SAFETY: a NUL-terminated path and a message buffer of the length passed.
    let rc = unsafe { load_hsl(cpath.as_ptr(), msg.as_mut_ptr(), msg.len() as c_int) };
    if rc != 0 {
        msg[msg.len() - 1] = 0;
        // SAFETY: the buffer is NUL-terminated (last byte forced above).
        let m = unsafe { CStr::from_ptr(msg.as_ptr()) }.to_string_lossy();
        return Err(unavailable(format!(
            "Ipopt's HSL loader rejected {shown}: {m}"
        )));
    }
    // SAFETY: LSL_isMA27available has this signature where it exists (3.11.x loaders).
    if let Ok(avail) = unsafe { this.get::<IsAvailable>(b"LSL_isMA27available\0") } {
        // SAFETY: a plain query of the loader's state.
        if unsafe { avail() } == 0 {
            return Err(unavailable(format!(
                "Ipopt's HSL loader found no MA27 in {shown}"
            )));
        }
    }
    let counters = if builtin {
        // SAFETY: `uavtraj_kkt_counters` has this signature in the hsl crate; only its address is
        // read here, and the library stays loaded with it (`Loaded::_library`).
        unsafe { library.get::<CountersFn>(b"uavtraj_kkt_counters\0") }
            .ok()
            .map(|f| *f)
    } else {
        None
    };
    Ok(Loaded {
        path: path.to_path_buf(),
        counters,
        _library: library,
    })
}
