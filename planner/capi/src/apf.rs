//! The APF-corrected command as a stateless function.

use crate::error::{guard, CapiError, UavtrajStatus};
use crate::ffi;
use planner::apf::ApfSettings;
use sim::closed_loop::command;

/// Paper value of the APF's α (`F = ½ (1 + tanh(α R − ‖r‖)) − η`).
pub const UAVTRAJ_APF_PAPER_ALPHA: f64 = 1.875;
/// Paper value of the APF's η, metres.
pub const UAVTRAJ_APF_PAPER_ETA: f64 = 0.029;

/// The corrected command `u_cmd = u_opt + Σ_k F_k r_k / ‖r_k‖` with `r_k = x − p_k` and
/// `F_k = ½ (1 + tanh(α R_k − ‖r_k‖)) − η` (clamped at 0 if `clamp_at_zero`), then clipped to
/// the box `[control_lower, control_upper]` when both are given (either may be NULL: no
/// clipping). `x`, `u_opt`, `u_out` and the bounds hold 3 values; `obstacle_positions` holds
/// 3·count, `radii` count. Errors: `NULL_POINTER`, `INVALID_ARGUMENT` (NaN, α ≤ 0, η < 0,
/// radius ≤ 0, a lower bound above its upper bound).
///
/// # Safety
/// Every pointer must be NULL or valid for the reads or writes stated above; `u_out` must not
/// overlap the inputs.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn uavtraj_apf_command(
    x: *const f64,
    u_opt: *const f64,
    count: usize,
    obstacle_positions: *const f64,
    radii: *const f64,
    alpha: f64,
    eta: f64,
    clamp_at_zero: bool,
    control_lower: *const f64,
    control_upper: *const f64,
    u_out: *mut f64,
) -> UavtrajStatus {
    guard(|| {
        // SAFETY (all): forwarded contract, lengths as documented.
        let x = unsafe { ffi::vec3(x, "x") }?;
        // SAFETY: as above.
        let u = unsafe { ffi::vec3(u_opt, "u_opt") }?;
        let n3 = count
            .checked_mul(3)
            .ok_or_else(|| CapiError::invalid("count is too large"))?;
        // SAFETY: as above.
        let p = unsafe { ffi::input(obstacle_positions, n3, "obstacle_positions") }?;
        // SAFETY: as above.
        let r = unsafe { ffi::input(radii, count, "radii") }?;
        let settings = apf_settings(alpha, eta, clamp_at_zero)?;
        if let Some(k) = r.iter().position(|&r| r <= 0.0) {
            return Err(CapiError::invalid(format!(
                "`radii[{k}]` must be > 0, got {}",
                r[k]
            )));
        }
        let bounds = if control_lower.is_null() || control_upper.is_null() {
            ([f64::NEG_INFINITY; 3], [f64::INFINITY; 3])
        } else {
            // SAFETY: as above.
            let lo = unsafe { ffi::vec3(control_lower, "control_lower") }?;
            // SAFETY: as above.
            let hi = unsafe { ffi::vec3(control_upper, "control_upper") }?;
            if let Some(a) = (0..3).find(|&a| lo[a] > hi[a]) {
                return Err(CapiError::invalid(format!(
                    "control_lower[{a}] = {} is above control_upper[{a}] = {}",
                    lo[a], hi[a]
                )));
            }
            (lo, hi)
        };
        let obstacles: Vec<([f64; 3], f64)> = ffi::triples(p).zip(r.iter().copied()).collect();
        let (cmd, _) = command(u, x, &obstacles, Some(&settings), bounds);
        // SAFETY: valid for 3 writes (contract); NULL is checked.
        let out = unsafe { ffi::output(u_out, 3, 3, "u_out") }?;
        out.copy_from_slice(&cmd);
        Ok(())
    })
}

/// Checked APF settings.
pub(crate) fn apf_settings(alpha: f64, eta: f64, clamp: bool) -> Result<ApfSettings, CapiError> {
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(CapiError::invalid(format!(
            "`alpha` must be > 0, got {alpha}"
        )));
    }
    if !(eta.is_finite() && eta >= 0.0) {
        return Err(CapiError::invalid(format!("`eta` must be >= 0, got {eta}")));
    }
    Ok(ApfSettings {
        alpha,
        eta,
        clamp_at_zero: clamp,
    })
}
