use crate::callbacks::{self, Context, CpuLimit, Failure};
use crate::cpu_time::thread_cpu_time;
use crate::error::SolveError;
use crate::linear_solver::LinearSolver;
use crate::observer::Observer;
use crate::options::{OptionValue, Options};
use crate::problem::{Index, Problem};
use crate::raw::{maybe_locked, to_c_options, Application};
use crate::registry;
use crate::solution::{EvalCounts, Iterate, Solution, Statistics};
use crate::status::Status;
use std::sync::{Mutex, TryLockError};
use std::time::{Duration, Instant};

/// Where a solve starts.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// From [`Problem::initial_point`], Ipopt's default multipliers.
    Cold,
    /// From these variables, Ipopt's default multipliers (a primal-only warm start saves little).
    Primal(&'a [f64]),
    /// From a full primal-dual point (`warm_start_init_point yes` plus the solver's warm options).
    Warm(&'a Iterate),
}

/// Options every solve gets unless the caller sets them: a library must not print.
fn quiet_defaults() -> Options {
    Options::new().with("print_level", 0).with("sb", "yes")
}

/// Options added to a [`Start::Warm`] solve (each can be overridden through
/// [`Solver::with_warm_options`]). Small pushes keep the starting point and multipliers where the
/// previous solve left them; `mu_init` starts the barrier near where it ended.
pub fn default_warm_options() -> Options {
    Options::new()
        .with("warm_start_init_point", "yes")
        .with("warm_start_bound_push", 1e-9)
        .with("warm_start_bound_frac", 1e-9)
        .with("warm_start_slack_bound_push", 1e-9)
        .with("warm_start_slack_bound_frac", 1e-9)
        .with("warm_start_mult_bound_push", 1e-9)
        .with("mu_init", 1e-4)
}

/// An Ipopt solver with validated options; create it once and solve as often as you like.
///
/// A solver keeps one Ipopt application (Ipopt's `IpoptApplication`, through the C++ shim of
/// `ipopt-sys`) alive from its first solve until it is dropped, so that Ipopt registers its
/// options once rather than at every solve. Each solve gives it exactly its own options (nothing
/// set for one solve carries over to the next: the options list is rebuilt unless it holds these
/// options already) and gives Ipopt the problem's current bounds and starting point. A clone starts with an application of its own; two threads solving with one
/// solver at the same time are served by the kept application and, for the second, a temporary
/// one.
#[derive(Debug, Clone)]
pub struct Solver {
    options: Options,
    warm_options: Options,
    /// Ipopt options selecting the linear solver (empty: Ipopt's default, MUMPS).
    linear_options: Vec<(&'static str, &'static str)>,
    /// Whether solves take the process-wide lock.
    locked: bool,
    /// The application kept between solves (created at the first solve).
    app: AppSlot,
}

/// The solver's kept [`Application`]; cloning gives an empty slot.
#[derive(Default)]
struct AppSlot(Mutex<Option<Application>>);

impl Clone for AppSlot {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for AppSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let state = match self.0.try_lock() {
            Ok(app) if app.is_some() => "kept",
            Ok(_) => "none yet",
            Err(_) => "in use",
        };
        f.write_str(state)
    }
}

impl Solver {
    /// A solver with these options. Every option is checked against this Ipopt's registry: an
    /// unknown name, a wrong type or a value Ipopt rejects is an error naming the option.
    ///
    /// A linear solver chosen with [`Options::with_linear_solver`] is loaded here (once per
    /// process), so a missing library is reported now, not at the first solve.
    pub fn new(options: Options) -> Result<Self, SolveError> {
        registry::validate(&options)?;
        let warm_options = default_warm_options();
        let mut solver = Self {
            options,
            warm_options,
            linear_options: Vec::new(),
            locked: true,
            app: AppSlot::default(),
        };
        if let Some(linear) = solver.options.linear_solver().cloned() {
            solver = solver.with_linear_solver(linear)?;
        }
        Ok(solver)
    }

    /// Uses this linear solver for every solve (see [`LinearSolver`]); the default is MUMPS.
    ///
    /// `Solver::new(options)?.with_linear_solver(LinearSolver::Builtin)?` selects the built-in
    /// thread-safe solver: its library is loaded now, and solves then run without the
    /// process-wide lock. Errors if the library cannot be found or loaded, or if the options
    /// already set `linear_solver`/`linear_system_scaling` in a way that contradicts the choice.
    pub fn with_linear_solver(mut self, linear: LinearSolver) -> Result<Self, SolveError> {
        let selected = linear.prepare()?;
        for (name, value) in &selected {
            match self.options.get(name) {
                Some(OptionValue::Str(v)) if v != value => {
                    return Err(SolveError::InvalidOption {
                        name: (*name).to_owned(),
                        reason: format!(
                            "set to `{v}`, but the linear solver {linear:?} needs `{value}`"
                        ),
                    })
                }
                _ => {}
            }
        }
        self.locked = linear.needs_lock();
        // The kept application was made for the old lock setting (and none exists before the
        // first solve): start afresh.
        self.app = AppSlot::default();
        self.options = self.options.clone().with_linear_solver(linear);
        self.linear_options = selected;
        Ok(self)
    }

    /// The linear solver of this solver's solves.
    pub fn linear_solver(&self) -> LinearSolver {
        self.options.linear_solver().cloned().unwrap_or_default()
    }

    /// Replaces options used on warm starts only (merged over [`default_warm_options`]).
    pub fn with_warm_options(mut self, warm: Options) -> Result<Self, SolveError> {
        registry::validate(&warm)?;
        self.warm_options = default_warm_options();
        self.warm_options.merge(&warm);
        Ok(self)
    }

    /// The options of cold solves.
    pub fn options(&self) -> &Options {
        &self.options
    }

    /// Solves `problem` from `start`; `observer` sees every iteration and may stop the solve.
    pub fn solve(
        &self,
        problem: &mut dyn Problem,
        start: Start<'_>,
        observer: Option<&mut dyn Observer>,
    ) -> Result<Solution, SolveError> {
        let n = problem.num_variables();
        let m = problem.num_constraints();
        if n == 0 {
            return Err(SolveError::InvalidProblem(
                "the problem has no variables".into(),
            ));
        }
        let too_big = |what: &str, v: usize| {
            SolveError::InvalidProblem(format!("{what} = {v} does not fit Ipopt's 32-bit index"))
        };
        let n_i = Index::try_from(n).map_err(|_| too_big("n", n))?;
        let m_i = Index::try_from(m).map_err(|_| too_big("m", m))?;

        let (mut x_l, mut x_u, mut g_l, mut g_u) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; m]);
        problem.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
        check_bounds("variable", &x_l, &x_u)?;
        check_bounds("constraint", &g_l, &g_u)?;

        let nj = problem.jacobian_nonzeros();
        let (mut jr, mut jc) = (vec![0; nj], vec![0; nj]);
        problem.jacobian_structure(&mut jr, &mut jc);
        check_structure("Jacobian", &jr, &jc, m, n, false)?;
        let nh = problem.hessian_nonzeros();
        let (mut hr, mut hc) = (vec![0; nh], vec![0; nh]);
        problem.hessian_structure(&mut hr, &mut hc);
        check_structure("Hessian", &hr, &hc, n, n, true)?;
        let nj_i = Index::try_from(nj).map_err(|_| too_big("Jacobian nonzeros", nj))?;
        let nh_i = Index::try_from(nh).map_err(|_| too_big("Hessian nonzeros", nh))?;

        let mut iterate = Iterate {
            x: vec![0.0; n],
            mult_g: vec![0.0; m],
            mult_x_lower: vec![0.0; n],
            mult_x_upper: vec![0.0; n],
        };
        match start {
            Start::Cold => problem.initial_point(&mut iterate.x),
            Start::Primal(x) => {
                size_check("x", x.len(), n)?;
                iterate.x.copy_from_slice(x);
            }
            Start::Warm(w) => {
                size_check("x", w.x.len(), n)?;
                size_check("mult_g", w.mult_g.len(), m)?;
                size_check("mult_x_lower", w.mult_x_lower.len(), n)?;
                size_check("mult_x_upper", w.mult_x_upper.len(), n)?;
                iterate.clone_from(w);
            }
        }
        if let Some(i) = iterate.x.iter().position(|v| !v.is_finite()) {
            return Err(SolveError::InvalidProblem(format!(
                "starting point x[{i}] = {} is not finite",
                iterate.x[i]
            )));
        }

        let mut options = quiet_defaults();
        // An empty option file name means Ipopt opens nothing, so a stray ./ipopt.opt is ignored.
        let file = self
            .options
            .option_file_path()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        options.set("option_file_name", file);
        options.merge(&self.options);
        for (name, value) in &self.linear_options {
            options.set(name, *value);
        }
        match start {
            Start::Warm(_) => {
                options.merge(&self.warm_options);
            }
            _ => {
                options.set("warm_start_init_point", "no");
            }
        }
        // Ipopt's own `max_cpu_time` reads the process's CPU clock, which parallel solves and
        // other threads advance too; the limit is enforced per thread in the intermediate
        // callback instead (see `cpu_time`).
        // The wall clock first: the wall time since `wall_start` then bounds the CPU time since
        // `cpu_start` from above (see `CpuLimit::exceeded`).
        let wall_start = Instant::now();
        let cpu_start = thread_cpu_time();
        let cpu_limit = match (options.get("max_cpu_time"), cpu_start) {
            (Some(OptionValue::Num(limit)), Some(cpu_start)) => {
                let limit = Duration::try_from_secs_f64(*limit).unwrap_or(Duration::MAX);
                options.set("max_cpu_time", 1e20);
                Some(CpuLimit {
                    cpu_start,
                    wall_start,
                    limit,
                })
            }
            _ => None,
        };
        let options = to_c_options(&options)?;

        let mut g = vec![0.0; m];
        let mut obj = 0.0;
        let mut ctx = Context {
            problem: &mut *problem,
            observer: observer.map(|o| &mut *o),
            n,
            m,
            jac_rows: &jr,
            jac_cols: &jc,
            hess_rows: &hr,
            hess_cols: &hc,
            failure: None,
            callback_time: Duration::ZERO,
            counts: EvalCounts::default(),
            last: None,
            cpu_limit,
            cpu_exceeded: false,
        };

        // The sizes CreateIpoptProblem refused (it returned null) are still refused.
        if (m == 0 && nj != 0) || (m > 0 && nj == 0) {
            return Err(SolveError::CreateFailed);
        }
        let ctx_ptr: *mut Context<'_, '_, '_> = &mut ctx;
        let nlp = ipopt_sys::shim::UavtrajIpoptNlp {
            n: n_i,
            m: m_i,
            nele_jac: nj_i,
            nele_hess: nh_i,
            x_l: x_l.as_ptr(),
            x_u: x_u.as_ptr(),
            g_l: g_l.as_ptr(),
            g_u: g_u.as_ptr(),
            x: iterate.x.as_mut_ptr(),
            z_l: iterate.mult_x_lower.as_mut_ptr(),
            z_u: iterate.mult_x_upper.as_mut_ptr(),
            lambda: iterate.mult_g.as_mut_ptr(),
            g: g.as_mut_ptr(),
            obj: &mut obj,
            eval_f: Some(callbacks::eval_f),
            eval_g: Some(callbacks::eval_g),
            eval_grad_f: Some(callbacks::eval_grad_f),
            eval_jac_g: Some(callbacks::eval_jac_g),
            eval_h: Some(callbacks::eval_h),
            intermediate: Some(callbacks::intermediate),
            user_data: ctx_ptr.cast(),
        };

        let (outcome, lock_wait) = maybe_locked(self.locked, || {
            let started = Instant::now();
            // The kept application, or a temporary one while another thread solves with it
            // (created and dropped here, under the lock if the solver takes it).
            let mut kept = match self.app.0.try_lock() {
                Ok(guard) => Some(guard),
                Err(TryLockError::Poisoned(e)) => Some(e.into_inner()),
                Err(TryLockError::WouldBlock) => None,
            };
            let mut temporary = None;
            let app = match kept.as_deref_mut() {
                Some(slot) => kept_or_new(slot, self.locked)?,
                None => temporary.insert(Application::new(false)?),
            };
            if let Err((name, value)) = app.apply(options)? {
                let name = name.to_string_lossy().into_owned();
                return Err(registry::explain_rejection(&name, &value));
            }
            // SAFETY: every array of `nlp` has the problem's size (x_l, x_u, x, z_l, z_u: n;
            // g_l, g_u, g, lambda: m) and outlives the call; `ctx` outlives it and only the
            // callbacks touch it; with a locked solver the lock is held (`maybe_locked`).
            let code = unsafe { app.solve(&nlp) };
            drop(temporary);
            Ok((code, started.elapsed()))
        });
        let (code, wall) = outcome?;

        let violation = violation(&iterate.x, &x_l, &x_u).max(violation(&g, &g_l, &g_u));
        let last = ctx.last;
        let stats = Statistics {
            iterations: last.map_or(0, |l| l.iteration),
            objective: obj,
            constraint_violation: violation,
            dual_infeasibility: last.map_or(f64::NAN, |l| l.dual_infeasibility),
            wall_time: wall,
            callback_time: ctx.callback_time,
            lock_wait,
            evaluations: ctx.counts,
        };
        let status = match Status::from_code(code) {
            Status::UserRequestedStop if ctx.cpu_exceeded => Status::MaximumCpuTimeExceeded,
            s => s,
        };
        let solution = Solution {
            status,
            iterate,
            constraints: g,
            stats,
        };
        match ctx.failure {
            None => Ok(solution),
            Some(Failure::Eval { callback, message }) => Err(SolveError::Evaluation {
                callback,
                message,
                partial: Box::new(solution),
            }),
            Some(Failure::Panic { callback, message }) => Err(SolveError::CallbackPanicked {
                callback,
                message,
                partial: Box::new(solution),
            }),
        }
    }
}

/// The application in `slot`, created first if there is none (dropped under the lock if `locked`).
fn kept_or_new(
    slot: &mut Option<Application>,
    locked: bool,
) -> Result<&mut Application, SolveError> {
    if slot.is_none() {
        *slot = Some(Application::new(locked)?);
    }
    slot.as_mut().ok_or(SolveError::CreateFailed)
}

fn size_check(array: &'static str, got: usize, expected: usize) -> Result<(), SolveError> {
    if got == expected {
        Ok(())
    } else {
        Err(SolveError::WarmStartSize {
            array,
            got,
            expected,
        })
    }
}

fn check_bounds(what: &str, lower: &[f64], upper: &[f64]) -> Result<(), SolveError> {
    for (i, (l, u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || u.is_nan() {
            return Err(SolveError::InvalidProblem(format!(
                "{what} bound {i} is NaN"
            )));
        }
        if l > u {
            return Err(SolveError::InvalidProblem(format!(
                "{what} {i}: lower bound {l} > upper bound {u}"
            )));
        }
    }
    Ok(())
}

fn check_structure(
    what: &str,
    rows: &[Index],
    cols: &[Index],
    nr: usize,
    nc: usize,
    lower: bool,
) -> Result<(), SolveError> {
    for (k, (&r, &c)) in rows.iter().zip(cols).enumerate() {
        if r < 0 || c < 0 || r as usize >= nr || c as usize >= nc {
            return Err(SolveError::InvalidProblem(format!(
                "{what} entry {k} at ({r}, {c}) is outside the {nr}×{nc} matrix"
            )));
        }
        if lower && c > r {
            return Err(SolveError::InvalidProblem(format!(
                "{what} entry {k} at ({r}, {c}) is in the upper triangle"
            )));
        }
    }
    Ok(())
}

fn violation(v: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    v.iter()
        .zip(lower.iter().zip(upper))
        .fold(0.0, |acc, (&x, (&l, &u))| {
            let below = if l > -1e19 { l - x } else { 0.0 };
            let above = if u < 1e19 { x - u } else { 0.0 };
            acc.max(below).max(above)
        })
}
