//! The `extern "C"` trampolines Ipopt calls. This is the only place where Ipopt's raw pointers
//! become Rust slices, and where panics are stopped (by [`catch_panic`]) before they reach C.

use crate::cpu_time::thread_cpu_time;
use crate::observer::{Control, IterationInfo, Observer};
use crate::problem::{Index, Problem};
use crate::raw::catch_panic;
use crate::solution::EvalCounts;
use ipopt_sys::{Bool, Number, UserDataPtr, FALSE, TRUE};
use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

/// What stopped a solve from inside a callback.
#[derive(Debug, Clone)]
pub(crate) enum Failure {
    Eval {
        callback: &'static str,
        message: String,
    },
    Panic {
        callback: &'static str,
        message: String,
    },
}

/// Everything a solve's callbacks share; Ipopt hands a pointer to it back as `user_data`.
pub(crate) struct Context<'a, 'p, 'o> {
    pub problem: &'a mut (dyn Problem + 'p),
    pub observer: Option<&'a mut (dyn Observer + 'o)>,
    pub n: usize,
    pub m: usize,
    pub jac_rows: &'a [Index],
    pub jac_cols: &'a [Index],
    pub hess_rows: &'a [Index],
    pub hess_cols: &'a [Index],
    pub failure: Option<Failure>,
    pub callback_time: Duration,
    pub counts: EvalCounts,
    pub last: Option<IterationInfo>,
    /// `max_cpu_time`, enforced here against the thread's clock.
    pub cpu_limit: Option<CpuLimit>,
    /// Set when the solve was stopped by `cpu_limit`.
    pub cpu_exceeded: bool,
}

/// `max_cpu_time` of one solve, against the solving thread's CPU clock.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CpuLimit {
    /// The thread's CPU clock at the start.
    pub cpu_start: Duration,
    /// The wall clock at the start, read before `cpu_start`.
    pub wall_start: Instant,
    /// The limit.
    pub limit: Duration,
}

impl CpuLimit {
    /// Whether the thread has used `limit` of CPU time since the start. The thread's CPU clock is
    /// a system call (about 0.24 µs on the 2-core machine, once per iteration), while a thread's
    /// CPU time cannot run ahead of the wall clock (read first, so its interval is the longer);
    /// so the CPU clock is read only once the wall clock has passed the limit.
    fn exceeded(&self) -> bool {
        self.wall_start.elapsed() >= self.limit
            && thread_cpu_time().is_some_and(|now| now.saturating_sub(self.cpu_start) >= self.limit)
    }
}

// `v - v` on purpose: see below.
#[allow(clippy::eq_op)]
fn first_non_finite(values: &[f64]) -> Option<(usize, f64)> {
    // Counting without an early exit compiles to a vector loop; `find` walks value by value, and
    // every evaluation's output passes through here (2 022 values at each accepted point of the
    // lab problem at degree 16: f, g, ∇f, and the Jacobian's 1 279 and the Hessian's 504
    // nonzeros). The index is looked up only when something is wrong.
    //
    // `v - v` is +0 exactly for every finite `v` and NaN for ±∞ and NaN, so `v - v != 0` is
    // `!v.is_finite()`; as a floating-point compare it is one instruction per pair of values in
    // the baseline x86-64 instruction set, where `is_finite`'s test of the exponent bits
    // compiled to an emulated 64-bit integer compare.
    if values.iter().filter(|&&v| v - v != 0.0).count() == 0 {
        return None;
    }
    values
        .iter()
        .copied()
        .enumerate()
        .find(|(_, v)| !v.is_finite())
}

impl Context<'_, '_, '_> {
    /// Runs one evaluation: refuses after a failure, times it, catches panics, checks outputs.
    fn run(
        &mut self,
        callback: &'static str,
        f: impl FnOnce(&mut dyn Problem) -> Result<(), String>,
    ) -> Bool {
        if self.failure.is_some() {
            return FALSE;
        }
        let start = Instant::now();
        let outcome = catch_panic(AssertUnwindSafe(|| f(&mut *self.problem)));
        self.callback_time += start.elapsed();
        match outcome {
            Ok(Ok(())) => TRUE,
            Ok(Err(message)) => {
                self.failure = Some(Failure::Eval { callback, message });
                FALSE
            }
            Err(message) => {
                self.failure = Some(Failure::Panic { callback, message });
                FALSE
            }
        }
    }
}

fn check(values: &[f64], what: &str) -> Result<(), String> {
    match first_non_finite(values) {
        Some((i, v)) => Err(format!("non-finite {what} {v} at index {i}")),
        None => Ok(()),
    }
}

/// # Safety
/// `user_data` must be the `Context` passed to `IpoptSolve`, `x` must hold `n` numbers.
pub(crate) unsafe extern "C" fn eval_f(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    obj_value: *mut Number,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: Ipopt passes back the `&mut Context` given to IpoptSolve, which outlives the solve,
    // and calls the callbacks one at a time on the solving thread, so this is the only reference.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    if x.is_null() || obj_value.is_null() || n as usize != ctx.n {
        return FALSE;
    }
    // SAFETY: Ipopt's x holds n numbers and obj_value points to one, valid during this call.
    let (x, out) = unsafe { (std::slice::from_raw_parts(x, n as usize), &mut *obj_value) };
    ctx.counts.objective += 1;
    ctx.run("eval_f", |p| {
        let v = p.objective(x, new_x != 0).map_err(|e| e.message)?;
        check(&[v], "objective")?;
        *out = v;
        Ok(())
    })
}

/// # Safety
/// As [`eval_f`]; `grad_f` must hold `n` numbers.
pub(crate) unsafe extern "C" fn eval_grad_f(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    grad_f: *mut Number,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: see eval_f.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    if x.is_null() || grad_f.is_null() || n as usize != ctx.n {
        return FALSE;
    }
    // SAFETY: x and grad_f are Ipopt's arrays of n numbers, distinct, valid during this call.
    let (x, out) = unsafe {
        (
            std::slice::from_raw_parts(x, n as usize),
            std::slice::from_raw_parts_mut(grad_f, n as usize),
        )
    };
    ctx.counts.gradient += 1;
    ctx.run("eval_grad_f", |p| {
        p.objective_gradient(x, new_x != 0, out)
            .map_err(|e| e.message)?;
        check(out, "gradient entry")
    })
}

/// # Safety
/// As [`eval_f`]; `g` must hold `m` numbers.
pub(crate) unsafe extern "C" fn eval_g(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    m: Index,
    g: *mut Number,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: see eval_f.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    if x.is_null() || n as usize != ctx.n || m as usize != ctx.m || (g.is_null() && m > 0) {
        return FALSE;
    }
    // SAFETY: x holds n and g holds m numbers (Ipopt's arrays), valid during this call.
    let (x, out) = unsafe {
        let out: &mut [f64] = if m == 0 {
            &mut []
        } else {
            std::slice::from_raw_parts_mut(g, m as usize)
        };
        (std::slice::from_raw_parts(x, n as usize), out)
    };
    ctx.counts.constraints += 1;
    ctx.run("eval_g", |p| {
        p.constraints(x, new_x != 0, out).map_err(|e| e.message)?;
        check(out, "constraint value")
    })
}

/// # Safety
/// As [`eval_f`]; with `values` null, `iRow`/`jCol` must hold `nele_jac` indices, otherwise
/// `values` must hold `nele_jac` numbers.
#[allow(non_snake_case)]
pub(crate) unsafe extern "C" fn eval_jac_g(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    m: Index,
    nele_jac: Index,
    iRow: *mut Index,
    jCol: *mut Index,
    values: *mut Number,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: see eval_f.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    let nnz = nele_jac as usize;
    if nnz != ctx.jac_rows.len() || m as usize != ctx.m {
        return FALSE;
    }
    if values.is_null() {
        if nnz == 0 {
            return TRUE;
        }
        if iRow.is_null() || jCol.is_null() {
            return FALSE;
        }
        // SAFETY: in structure mode Ipopt passes two arrays of nele_jac indices.
        unsafe {
            std::slice::from_raw_parts_mut(iRow, nnz).copy_from_slice(ctx.jac_rows);
            std::slice::from_raw_parts_mut(jCol, nnz).copy_from_slice(ctx.jac_cols);
        }
        return TRUE;
    }
    if x.is_null() || n as usize != ctx.n {
        return FALSE;
    }
    // SAFETY: in value mode x holds n numbers and values holds nele_jac numbers.
    let (x, out) = unsafe {
        (
            std::slice::from_raw_parts(x, n as usize),
            std::slice::from_raw_parts_mut(values, nnz),
        )
    };
    ctx.counts.jacobian += 1;
    ctx.run("eval_jac_g", |p| {
        p.jacobian_values(x, new_x != 0, out)
            .map_err(|e| e.message)?;
        check(out, "Jacobian entry")
    })
}

/// # Safety
/// As [`eval_jac_g`], with `lambda` holding `m` numbers in value mode.
#[allow(non_snake_case, clippy::too_many_arguments)]
pub(crate) unsafe extern "C" fn eval_h(
    n: Index,
    x: *mut Number,
    new_x: Bool,
    obj_factor: Number,
    m: Index,
    lambda: *mut Number,
    new_lambda: Bool,
    nele_hess: Index,
    iRow: *mut Index,
    jCol: *mut Index,
    values: *mut Number,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: see eval_f.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    let nnz = nele_hess as usize;
    if nnz != ctx.hess_rows.len() || m as usize != ctx.m {
        return FALSE;
    }
    if values.is_null() {
        if nnz == 0 {
            return TRUE;
        }
        if iRow.is_null() || jCol.is_null() {
            return FALSE;
        }
        // SAFETY: in structure mode Ipopt passes two arrays of nele_hess indices.
        unsafe {
            std::slice::from_raw_parts_mut(iRow, nnz).copy_from_slice(ctx.hess_rows);
            std::slice::from_raw_parts_mut(jCol, nnz).copy_from_slice(ctx.hess_cols);
        }
        return TRUE;
    }
    if x.is_null() || n as usize != ctx.n || (lambda.is_null() && m > 0) {
        return FALSE;
    }
    // SAFETY: in value mode x holds n, lambda m and values nele_hess numbers.
    let (x, lambda, out) = unsafe {
        let lambda: &[f64] = if m == 0 {
            &[]
        } else {
            std::slice::from_raw_parts(lambda, m as usize)
        };
        (
            std::slice::from_raw_parts(x, n as usize),
            lambda,
            std::slice::from_raw_parts_mut(values, nnz),
        )
    };
    ctx.counts.hessian += 1;
    ctx.run("eval_h", |p| {
        p.hessian_values(x, new_x != 0, obj_factor, lambda, new_lambda != 0, out)
            .map_err(|e| e.message)?;
        check(out, "Hessian entry")
    })
}

/// # Safety
/// `user_data` must be the `Context` passed to `IpoptSolve`.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe extern "C" fn intermediate(
    alg_mod: Index,
    iter_count: Index,
    obj_value: Number,
    inf_pr: Number,
    inf_du: Number,
    mu: Number,
    d_norm: Number,
    regularization_size: Number,
    alpha_du: Number,
    alpha_pr: Number,
    ls_trials: Index,
    user_data: UserDataPtr,
) -> Bool {
    // SAFETY: see eval_f.
    let ctx = unsafe { &mut *(user_data as *mut Context<'_, '_, '_>) };
    let info = IterationInfo {
        restoration: alg_mod == ipopt_sys::algorithm_mode::RestorationPhaseMode,
        iteration: iter_count,
        objective: obj_value,
        primal_infeasibility: inf_pr,
        dual_infeasibility: inf_du,
        mu,
        step_norm: d_norm,
        regularization: regularization_size,
        alpha_dual: alpha_du,
        alpha_primal: alpha_pr,
        line_search_trials: ls_trials,
    };
    ctx.last = Some(info);
    if ctx.failure.is_some() {
        return FALSE;
    }
    if ctx.cpu_limit.is_some_and(|limit| limit.exceeded()) {
        ctx.cpu_exceeded = true;
        return FALSE;
    }
    let Some(observer) = ctx.observer.as_mut() else {
        return TRUE;
    };
    let start = Instant::now();
    let outcome = catch_panic(AssertUnwindSafe(|| observer.observe(&info)));
    ctx.callback_time += start.elapsed();
    match outcome {
        Ok(Control::Continue) => TRUE,
        Ok(Control::Stop) => FALSE,
        Err(message) => {
            ctx.failure = Some(Failure::Panic {
                callback: "observer",
                message,
            });
            FALSE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::first_non_finite;

    /// The first non-finite entry is found wherever it sits (in the vector body and in the
    /// remainder), whatever its kind: every value is checked against `f64::is_finite`, over the
    /// edges of the finite range (±0, subnormals, ±`f64::MAX`) and NaNs of either sign, quiet or
    /// signalling, with payloads.
    #[test]
    fn the_first_non_finite_entry_is_the_one_is_finite_finds() {
        let finite = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::from_bits(1),
            -f64::from_bits(1),
            f64::MAX,
            -f64::MAX,
            1.0,
            -3.5e300,
        ];
        let bad = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(0xfff4_0000_0000_0000),
            f64::from_bits(0x7fff_ffff_ffff_ffff),
        ];
        for len in [0, 1, 3, 4, 7, 8, 33] {
            let clean: Vec<f64> = (0..len).map(|i| finite[i % finite.len()]).collect();
            assert_eq!(first_non_finite(&clean), None, "{clean:?}");
            for at in 0..len {
                for &b in &bad {
                    let mut v = clean.clone();
                    v[at] = b;
                    // A later bad entry too: the first one is reported.
                    if at + 2 < len {
                        v[at + 2] = f64::NAN;
                    }
                    let want = v.iter().position(|x| !x.is_finite());
                    let got = first_non_finite(&v);
                    assert_eq!(got.map(|(i, _)| i), want, "{v:?}");
                    assert_eq!(got.map(|(_, x)| x.to_bits()), Some(b.to_bits()));
                }
            }
        }
    }
}
