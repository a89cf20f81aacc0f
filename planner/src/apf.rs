//! Artificial potential field (APF) correction of the optimal command (paper §III-B,
//! docs/design.md §6).
//!
//! Field of obstacle k: `F_k = ½ (1 + tanh(α R_k − ‖r_k‖)) − η` with `r_k = x − p_k`; command
//! `u_cmd = u_opt + Σ_k F_k r_k / ‖r_k‖`. Far from an obstacle `F_k → −η`: a small pull *toward*
//! it, which is the paper's form and the default; [`ApfSettings::clamp_at_zero`] removes it.
//!
//! Note that α multiplies only `R` (`tanh(αR − d)`, exactly as the paper writes it): with the
//! paper's values and `R = 0.5` the field is ½ − η where `d = αR = 0.9375 m`.
//!
//! Everything here is allocation-free; [`correction`] costs one `tanh` and one `sqrt` per obstacle.

use serde::{Deserialize, Serialize};

/// Paper value of α (dimensionless factor on the safety radius).
pub const PAPER_ALPHA: f64 = 1.875;
/// Paper value of η (m): the field's offset, so that far away `F → −η`.
pub const PAPER_ETA: f64 = 0.029;

/// Below this distance (m) between UAV and obstacle centre the direction `r/‖r‖` is undefined;
/// the correction then pushes along +x (deterministic, never NaN).
pub const MIN_DISTANCE: f64 = 1e-12;

/// Tuning of the potential field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ApfSettings {
    /// α: the field is centred at distance `α R` from the obstacle (default 1.875, the paper's).
    pub alpha: f64,
    /// η (m): offset subtracted from the sigmoid; far away the field tends to `−η`
    /// (default 0.029, the paper's).
    pub eta: f64,
    /// Clamp the field at zero, so that it only ever repels (default `false`: the paper's form,
    /// which pulls toward far obstacles by up to η).
    pub clamp_at_zero: bool,
}

impl Default for ApfSettings {
    /// The paper's values: α = 1.875, η = 0.029, no clamp.
    fn default() -> Self {
        ApfSettings {
            alpha: PAPER_ALPHA,
            eta: PAPER_ETA,
            clamp_at_zero: false,
        }
    }
}

/// Field strength `F = ½ (1 + tanh(α R − d)) − η` (m) at distance `distance` from the centre of
/// an obstacle of safety radius `radius`; `max(F, 0)` if [`ApfSettings::clamp_at_zero`].
#[inline]
pub fn field(settings: &ApfSettings, distance: f64, radius: f64) -> f64 {
    let f = 0.5 * (1.0 + (settings.alpha * radius - distance).tanh()) - settings.eta;
    if settings.clamp_at_zero {
        f.max(0.0)
    } else {
        f
    }
}

/// The APF correction `Σ_k F_k r_k / ‖r_k‖` (m) at UAV position `x` for obstacles given as
/// `(centre, safety radius)`. If the UAV is within [`MIN_DISTANCE`] of a centre, that obstacle
/// pushes along +x.
#[inline]
pub fn correction(settings: &ApfSettings, x: [f64; 3], obstacles: &[([f64; 3], f64)]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for &(p, radius) in obstacles {
        let r = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
        let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let f = field(settings, d, radius);
        if d > MIN_DISTANCE {
            let s = f / d;
            c[0] += s * r[0];
            c[1] += s * r[1];
            c[2] += s * r[2];
        } else {
            c[0] += f;
        }
    }
    c
}

/// The corrected command `u_cmd = u_opt + Σ_k F_k r_k / ‖r_k‖` (not clipped to the control box;
/// the caller clips, docs/design.md §6).
#[inline]
pub fn corrected_command(
    settings: &ApfSettings,
    u_opt: [f64; 3],
    x: [f64; 3],
    obstacles: &[([f64; 3], f64)],
) -> [f64; 3] {
    let c = correction(settings, x, obstacles);
    [u_opt[0] + c[0], u_opt[1] + c[1], u_opt[2] + c[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn default_is_the_paper() {
        let s = ApfSettings::default();
        assert_eq!((s.alpha, s.eta, s.clamp_at_zero), (1.875, 0.029, false));
    }

    #[test]
    fn field_values_by_hand() {
        let s = ApfSettings::default();
        // α R = 0.9375 for R = 0.5; values ½(1 + tanh(0.9375 − d)) − 0.029 computed separately.
        assert!(close(field(&s, 0.5, 0.5), 0.676_785_027_837_011_2, 1e-15));
        assert!(close(field(&s, 1.0, 0.5), 0.439_790_626_626_243_74, 1e-15));
        assert!(close(field(&s, 2.0, 0.5), 0.077_690_593_945_651_17, 1e-15));
        assert!(close(field(&s, 0.0, 0.5), 0.838_035_759_802_170_7, 1e-15));
        assert!(close(field(&s, 5.0, 0.5), -0.028_704_042_886_486_9, 1e-15));
        // ½ − η exactly at d = α R
        assert!(close(field(&s, 0.9375, 0.5), 0.5 - 0.029, 1e-16));
        // far away: → −η, or 0 when clamped
        assert!(close(field(&s, 100.0, 0.5), -0.029, 1e-15));
        let c = ApfSettings {
            clamp_at_zero: true,
            ..s
        };
        assert_eq!(field(&c, 100.0, 0.5), 0.0);
        assert_eq!(field(&c, 5.0, 0.5), 0.0);
        assert_eq!(field(&c, 1.0, 0.5), field(&s, 1.0, 0.5));
    }

    #[test]
    fn correction_direction() {
        let s = ApfSettings::default();
        let obs = [([0.0, 0.0, 0.75], 0.5)];
        // close, on +x side: pushed along +x by F(0.6)
        let c = correction(&s, [0.6, 0.0, 0.75], &obs);
        assert!(close(c[0], field(&s, 0.6, 0.5), 1e-15) && c[0] > 0.3);
        assert!(c[1].abs() < 1e-16 && c[2].abs() < 1e-16);
        // diagonal: magnitude F, direction r/‖r‖
        let c = correction(&s, [0.3, -0.4, 0.75], &obs);
        let f = field(&s, 0.5, 0.5);
        assert!(close(c[0], 0.6 * f, 1e-15) && close(c[1], -0.8 * f, 1e-15));
        // far: a pull of η toward the obstacle
        let c = correction(&s, [10.0, 0.0, 0.75], &obs);
        assert!(
            c[0] < 0.0 && close(c[0], field(&s, 10.0, 0.5), 1e-15) && close(c[0], -0.029, 1e-7)
        );
        let clamped = ApfSettings {
            clamp_at_zero: true,
            ..s
        };
        assert_eq!(correction(&clamped, [10.0, 0.0, 0.75], &obs), [0.0; 3]);
        // at the centre: deterministic, finite
        let c = correction(&s, [0.0, 0.0, 0.75], &obs);
        assert_eq!(c, [field(&s, 0.0, 0.5), 0.0, 0.0]);
        assert!(c.iter().all(|v| v.is_finite()));
        // no obstacles: no correction
        assert_eq!(correction(&s, [1.0, 2.0, 3.0], &[]), [0.0; 3]);
    }

    #[test]
    fn several_obstacles_sum() {
        let s = ApfSettings::default();
        let a = ([1.0, 0.0, 0.0], 0.5);
        let b = ([0.0, 2.0, 0.0], 0.3);
        let x = [0.2, 0.1, 0.4];
        let ca = correction(&s, x, &[a]);
        let cb = correction(&s, x, &[b]);
        let cab = correction(&s, x, &[a, b]);
        for k in 0..3 {
            assert!(close(cab[k], ca[k] + cb[k], 1e-15));
        }
        // symmetric pair: the lateral parts cancel
        let c = correction(
            &s,
            [0.0; 3],
            &[([1.0, 0.0, 0.0], 0.5), ([-1.0, 0.0, 0.0], 0.5)],
        );
        assert!(c[0].abs() < 1e-16);
        let u = corrected_command(&s, [1.0, 1.0, 1.0], x, &[a, b]);
        for k in 0..3 {
            assert!(close(u[k], 1.0 + cab[k], 1e-15));
        }
    }

    #[test]
    fn correction_is_fast() {
        let s = ApfSettings::default();
        let obs = [
            ([0.0, 0.0, 0.75], 0.5),
            ([1.0, 0.5, 0.75], 0.4),
            ([-1.0, 0.3, 0.7], 0.6),
            ([0.2, -1.1, 0.9], 0.5),
        ];
        let n = 200_000;
        let start = std::time::Instant::now();
        let mut acc = 0.0;
        for i in 0..n {
            let x = [i as f64 * 1e-6, 0.3, 0.75];
            let c = correction(&s, std::hint::black_box(x), std::hint::black_box(&obs));
            acc += c[0] + c[1] + c[2];
        }
        let per_call = start.elapsed().as_secs_f64() / n as f64;
        assert!(acc.is_finite());
        // target < 1 µs; the bound is loose because test machines are shared
        assert!(
            per_call < 10e-6,
            "APF correction took {per_call:e} s per call"
        );
    }
}
