//! Motion predictions of an obstacle (docs/design.md §3, "moving obstacles").
//!
//! The collision constraints evaluate the obstacle at `t_i = t_0 + τ_i T`, which depends on the
//! NLP variable `T`; so the prediction is written generically over the dual scalar
//! ([`ObstacleModel::position_at`]) and differentiates exactly through `T`.

use num_dual::DualNum;
use serde::{Deserialize, Serialize};
use std::cell::Cell;

/// Which motion model the planner fits to the observed obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PredictorKind {
    /// Frozen at the last observed position, as in the paper (`"static"`).
    Static,
    /// Constant velocity (`"constant-velocity"`).
    ConstantVelocity,
    /// Constant speed and turn rate about the vertical (`"turn-rate"`).
    TurnRate,
}
toml_names!(PredictorKind { Static => "static", ConstantVelocity => "constant-velocity", TurnRate => "turn-rate" });

/// Below this magnitude (rad/s) a turn rate is treated by a series expansion that reduces to
/// constant velocity at zero, continuously and with continuous derivatives.
pub const TURN_RATE_EPSILON: f64 = 1e-9;

/// How an obstacle is predicted to move after the reference time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Prediction {
    /// The obstacle stays where it was at the reference time (the paper's frozen obstacle).
    Static,
    /// Straight-line motion at a constant velocity (m/s).
    ConstantVelocity {
        /// Velocity at the reference time (m/s).
        velocity: [f64; 3],
    },
    /// Constant speed with the horizontal velocity turning at a constant rate about the vertical
    /// axis (a horizontal circle, or a helix with a vertical component); the vertical velocity
    /// component stays constant. A turn rate with `|ω| <` [`TURN_RATE_EPSILON`] behaves as
    /// constant velocity, smoothly.
    ConstantTurnRate {
        /// Velocity at the reference time (m/s).
        velocity: [f64; 3],
        /// Signed turn rate ω (rad/s), positive counter-clockwise seen from above (+z).
        turn_rate: f64,
    },
}

/// An obstacle as the planner sees it: a sphere of safety radius `radius` whose centre is
/// `position` at time `t_ref`, moving as `prediction` says.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObstacleModel {
    /// Centre of the obstacle at the reference time `t_ref` (m).
    pub position: [f64; 3],
    /// Safety radius `R` (m): the UAV must keep `‖x − p(t)‖ ≥ R`.
    pub radius: f64,
    /// Predicted motion after (and before) `t_ref`.
    pub prediction: Prediction,
    /// Reference time (s) at which `position` (and the prediction's velocity) hold.
    pub t_ref: f64,
}

/// `(sin θ / ω, (1 − cos θ) / ω)` with `θ = ω Δ`, i.e. the integrals `∫₀^Δ cos(ωs) ds` and
/// `∫₀^Δ sin(ωs) ds`, without cancellation (`1 − cos θ = 2 sin²(θ/2)`) and by a series for tiny ω.
fn turn_integrals<D: DualNum<Primitive = f64> + Copy>(omega: f64, dt: D) -> (D, D) {
    if omega.abs() < TURN_RATE_EPSILON {
        // θ ≤ 1e-9 · Δ: the series to θ⁴ is exact to rounding for any realistic horizon.
        let theta = dt * omega;
        let t2 = theta * theta;
        let s = dt * (D::from(1.0) - t2 * (1.0 / 6.0) + t2 * t2 * (1.0 / 120.0));
        let c = dt * theta * (D::from(0.5) - t2 * (1.0 / 24.0) + t2 * t2 * (1.0 / 720.0));
        (s, c)
    } else {
        // One sin_cos of θ/2 for both: sin θ = 2 sin(θ/2) cos(θ/2).
        turn_integrals_of(omega, (dt * (0.5 * omega)).sin_cos())
    }
}

/// [`turn_integrals`] for `|ω| ≥` [`TURN_RATE_EPSILON`] from `(sin(θ/2), cos(θ/2))`.
fn turn_integrals_of<D: DualNum<Primitive = f64> + Copy>(
    omega: f64,
    (sin_half, cos_half): (D, D),
) -> (D, D) {
    let scale = 2.0 / omega;
    (sin_half * cos_half * scale, sin_half * sin_half * scale)
}

/// The turning obstacle's centre from the integrals `(s, c)` of [`turn_integrals`]:
/// `∫₀^Δ R(ωs) ds · v_h` with `R` the rotation about +z, and the vertical drift.
fn turn_position<D: DualNum<Primitive = f64> + Copy>(
    p: [f64; 3],
    v: [f64; 3],
    dt: D,
    (s, c): (D, D),
) -> [D; 3] {
    [
        s * v[0] - c * v[1] + p[0],
        c * v[0] + s * v[1] + p[1],
        dt * v[2] + p[2],
    ]
}

impl ObstacleModel {
    /// A static obstacle at `position` with safety radius `radius`.
    pub fn fixed(position: [f64; 3], radius: f64) -> ObstacleModel {
        ObstacleModel {
            position,
            radius,
            prediction: Prediction::Static,
            t_ref: 0.0,
        }
    }

    /// Predicted centre at time `t` (s, same clock as `t_ref`), generic over the dual scalar so
    /// that derivatives with respect to `t` (and through it the phase duration `T`) are exact.
    pub fn position_at<D: DualNum<Primitive = f64> + Copy>(&self, t: D) -> [D; 3] {
        let p = self.position;
        let dt = t - self.t_ref;
        match self.prediction {
            Prediction::Static => p.map(D::from),
            Prediction::ConstantVelocity { velocity: v } => {
                [dt * v[0] + p[0], dt * v[1] + p[1], dt * v[2] + p[2]]
            }
            Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate,
            } => turn_position(p, v, dt, turn_integrals(turn_rate, dt)),
        }
    }

    /// [`ObstacleModel::position_at`] for plain `f64` time.
    pub fn position_at_f64(&self, t: f64) -> [f64; 3] {
        self.position_at::<f64>(t)
    }

    /// Predicted velocity of the centre at time `t` (the time derivative of
    /// [`ObstacleModel::position_at`]).
    pub fn velocity_at<D: DualNum<Primitive = f64> + Copy>(&self, t: D) -> [D; 3] {
        let dt = t - self.t_ref;
        match self.prediction {
            Prediction::Static => [D::from(0.0); 3],
            Prediction::ConstantVelocity { velocity: v } => v.map(D::from),
            Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate,
            } => {
                let (sin, cos) = (dt * turn_rate).sin_cos();
                [
                    cos * v[0] - sin * v[1],
                    sin * v[0] + cos * v[1],
                    D::from(v[2]),
                ]
            }
        }
    }

    /// [`ObstacleModel::velocity_at`] for plain `f64` time.
    pub fn velocity_at_f64(&self, t: f64) -> [f64; 3] {
        self.velocity_at::<f64>(t)
    }

    /// [`ObstacleModel::position_at_f64`], bitwise, with the turn's sine and cosine taken from
    /// [`remembered_sin_cos`]: the constraint elements evaluate the centre at the same node times
    /// many times per point (see there).
    pub fn position_at_remembered(&self, t: f64) -> [f64; 3] {
        match self.prediction {
            Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate,
            } if turn_rate.abs() >= TURN_RATE_EPSILON => {
                let dt = t - self.t_ref;
                let half = remembered_sin_cos(dt * (0.5 * turn_rate));
                turn_position(self.position, v, dt, turn_integrals_of(turn_rate, half))
            }
            _ => self.position_at_f64(t),
        }
    }

    /// The predicted centre `p(t)` and its first two time derivatives `p′(t)`, `p″(t)`, in
    /// closed form (one remembered sine and cosine for a turn, see [`remembered_sin_cos`]). With
    /// `θ = ω Δ`: `p′ = (cos θ v_x − sin θ v_y, sin θ v_x + cos θ v_y, v_z)` and
    /// `p″ = ω (−sin θ v_x − cos θ v_y, cos θ v_x − sin θ v_y, 0)`. A turn rate below
    /// [`TURN_RATE_EPSILON`] goes through the series of [`ObstacleModel::position_at`] with a
    /// second-order dual number.
    pub fn jet_at(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let dt = t - self.t_ref;
        match self.prediction {
            Prediction::Static => (self.position, [0.0; 3], [0.0; 3]),
            Prediction::ConstantVelocity { velocity: v } => {
                ([0, 1, 2].map(|k| dt * v[k] + self.position[k]), v, [0.0; 3])
            }
            Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate: omega,
            } if omega.abs() >= TURN_RATE_EPSILON => {
                // One lookup for the centre and its derivatives.
                let half = remembered_sin_cos(dt * (0.5 * omega));
                let p = turn_position(self.position, v, dt, turn_integrals_of(omega, half));
                let (sin_half, cos_half) = half;
                let sin = 2.0 * sin_half * cos_half;
                let cos = 1.0 - 2.0 * sin_half * sin_half;
                (
                    p,
                    [cos * v[0] - sin * v[1], sin * v[0] + cos * v[1], v[2]],
                    [
                        omega * (-sin * v[0] - cos * v[1]),
                        omega * (cos * v[0] - sin * v[1]),
                        0.0,
                    ],
                )
            }
            Prediction::ConstantTurnRate { .. } => {
                let p = self.position_at(num_dual::Dual2_64::from_re(t).derivative());
                (p.map(|p| p.re), p.map(|p| p.v1), p.map(|p| p.v2))
            }
        }
    }
}

/// Entries of the per-thread table of [`remembered_sin_cos`] (a power of two).
const REMEMBERED: usize = 128;

thread_local! {
    /// `(argument bits, sin, cos)`; the empty entries hold the bits of one NaN and a NaN sine and
    /// cosine, which is what `sin_cos` of that NaN gives, so they need no flag.
    static SIN_COS: [Cell<(u64, f64, f64)>; REMEMBERED] =
        const { [const { Cell::new((u64::MAX, f64::NAN, f64::NAN)) }; REMEMBERED] };
}

/// `x.sin_cos()`, bitwise, remembered in a small per-thread table keyed by the bits of `x`.
///
/// At every point Ipopt evaluates, each node time of a phase is seen by the two segment
/// constraints that share the node and by its node constraint, once for the values at a trial
/// point and again for the derivatives when that point is accepted: about six evaluations of
/// the same turn angle, each a `sincos` call of its own before. The table keeps the last
/// argument per slot (direct-mapped, 128 slots), so a lookup costs a hash and a compare and a
/// collision only costs a recomputation.
pub fn remembered_sin_cos(x: f64) -> (f64, f64) {
    let bits = x.to_bits();
    // Fibonacci hashing: the top bits of the product mix every bit of the argument.
    let slot =
        (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - REMEMBERED.trailing_zeros())) as usize;
    SIN_COS.with(|table| {
        let entry = &table[slot];
        let (key, s, c) = entry.get();
        if key == bits {
            (s, c)
        } else {
            let (s, c) = x.sin_cos();
            entry.set((bits, s, c));
            (s, c)
        }
    })
}

/// One prediction of each kind, the turn at `turn_rate`, for the tests of the elements that
/// evaluate them.
#[cfg(test)]
pub(crate) fn sample_predictions(turn_rate: f64) -> [Prediction; 3] {
    [
        Prediction::Static,
        Prediction::ConstantVelocity {
            velocity: [0.3, -0.2, 0.05],
        },
        Prediction::ConstantTurnRate {
            velocity: [0.4, 0.3, 0.02],
            turn_rate,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;

    /// The lab obstacle: centre (0, 0, 0.75), radius 0.5 m, 1 rad/s, phase 0.
    fn circle(t: f64) -> ([f64; 3], [f64; 3]) {
        (
            [0.5 * t.cos(), 0.5 * t.sin(), 0.75],
            [-0.5 * t.sin(), 0.5 * t.cos(), 0.0],
        )
    }

    fn turn_model_at(t0: f64, omega: f64) -> ObstacleModel {
        let (p, v) = circle(t0);
        ObstacleModel {
            position: p,
            radius: 0.5,
            prediction: Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate: omega,
            },
            t_ref: t0,
        }
    }

    #[test]
    fn remembered_sines_are_the_computed_ones_bitwise() {
        // 1000 arguments in a few rounds, so that the 128 slots collide and are revisited, with
        // repeats, a NaN (and the empty slots' own NaN bits), infinities and signed zeros.
        let mut args: Vec<f64> = (0..1000)
            .map(|k| (k as f64 * 0.7311).sin() * 40.0)
            .collect();
        args.extend([
            0.0,
            -0.0,
            f64::NAN,
            f64::from_bits(u64::MAX),
            f64::INFINITY,
            1e300,
        ]);
        for round in 0..3 {
            for &x in args.iter().chain(args.iter().rev().take(200)) {
                let (s, c) = remembered_sin_cos(x);
                let (ws, wc) = x.sin_cos();
                assert_eq!(
                    (s.to_bits(), c.to_bits()),
                    (ws.to_bits(), wc.to_bits()),
                    "round {round}, x = {x:e}"
                );
            }
        }
    }

    #[test]
    fn the_closed_form_jet_is_the_dual_numbers_one() {
        let [fixed, straight, turn] = sample_predictions(-1.7);
        let tiny_turn = sample_predictions(1e-12)[2];
        let predictions = [fixed, straight, turn, tiny_turn];
        let mut largest_acceleration: f64 = 0.0;
        for prediction in predictions {
            let m = ObstacleModel {
                position: [0.2, -0.4, 0.75],
                radius: 0.5,
                prediction,
                t_ref: 1.5,
            };
            for k in 0..200 {
                let t = -3.0 + 0.061 * k as f64;
                let (p, v, a) = m.jet_at(t);
                let d = m.position_at(num_dual::Dual2_64::from_re(t).derivative());
                for axis in 0..3 {
                    assert!((p[axis] - d[axis].re).abs() < 1e-13, "{prediction:?} t={t}");
                    assert!((v[axis] - d[axis].v1).abs() < 1e-13, "{prediction:?} t={t}");
                    assert!((a[axis] - d[axis].v2).abs() < 1e-13, "{prediction:?} t={t}");
                    largest_acceleration = largest_acceleration.max(a[axis].abs());
                }
                assert_eq!(
                    m.position_at_remembered(t).map(f64::to_bits),
                    m.position_at_f64(t).map(f64::to_bits)
                );
            }
        }
        // |p″| = |ω| |v_h| = 1.7 · 0.5 for the turn.
        assert!(
            (largest_acceleration - 0.85).abs() < 0.05,
            "{largest_acceleration}"
        );
    }

    #[test]
    fn turn_rate_prediction_reproduces_the_lab_circle() {
        for t0 in [0.0, 1.3, 7.77, -2.0] {
            let m = turn_model_at(t0, 1.0);
            for k in 0..=1000 {
                let t = t0 + 10.0 * k as f64 / 1000.0;
                let (p, v) = circle(t);
                let q = m.position_at_f64(t);
                let w = m.velocity_at_f64(t);
                for a in 0..3 {
                    assert!((q[a] - p[a]).abs() < 1e-12, "t0={t0} t={t} a={a}");
                    assert!((w[a] - v[a]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn derivative_wrt_time_is_the_velocity() {
        let m = turn_model_at(0.4, 1.0);
        for t in [0.4, 1.0, 3.5, 9.9] {
            let p = m.position_at(Dual64::from(t).derivative());
            let (_, v) = circle(t);
            for a in 0..3 {
                assert!((p[a].eps - v[a]).abs() < 1e-12, "t={t} a={a}");
                assert!((p[a].re - circle(t).0[a]).abs() < 1e-12);
            }
        }
        // the same for constant velocity and static
        let cv = ObstacleModel {
            position: [1.0, 2.0, 3.0],
            radius: 0.3,
            prediction: Prediction::ConstantVelocity {
                velocity: [0.1, -0.2, 0.3],
            },
            t_ref: 2.0,
        };
        let p = cv.position_at(Dual64::from(5.0).derivative());
        assert!((p[0].re - 1.3).abs() < 1e-15 && (p[1].re - 1.4).abs() < 1e-15);
        assert!((p[2].re - 3.9).abs() < 1e-15);
        assert_eq!([p[0].eps, p[1].eps, p[2].eps], [0.1, -0.2, 0.3]);
        let st = ObstacleModel::fixed([1.0, 2.0, 3.0], 0.5);
        let p = st.position_at(Dual64::from(5.0).derivative());
        assert_eq!([p[0].re, p[1].re, p[2].re], [1.0, 2.0, 3.0]);
        assert_eq!([p[0].eps, p[1].eps, p[2].eps], [0.0; 3]);
    }

    #[test]
    fn small_turn_rate_is_continuous_with_constant_velocity() {
        let v = [0.3, -0.4, 0.05];
        let make = |w: f64| ObstacleModel {
            position: [0.1, 0.2, 0.7],
            radius: 0.5,
            prediction: Prediction::ConstantTurnRate {
                velocity: v,
                turn_rate: w,
            },
            t_ref: 1.0,
        };
        let cv = ObstacleModel {
            prediction: Prediction::ConstantVelocity { velocity: v },
            ..make(0.0)
        };
        for t in [1.0, 2.0, 11.0, 101.0] {
            let exact = cv.position_at_f64(t);
            for w in [0.0, 1e-12, -1e-10, 0.99e-9, 1.01e-9, -1.01e-9] {
                let p = make(w).position_at_f64(t);
                let dv = make(w).position_at(Dual64::from(t).derivative());
                for a in 0..3 {
                    // deviation from a straight line is ~ |ω| Δ² |v| / 2
                    let tol = 1e-13 + w.abs() * (t - 1.0) * (t - 1.0);
                    assert!((p[a] - exact[a]).abs() <= tol, "w={w} t={t} a={a}");
                    assert!((dv[a].eps - v[a]).abs() <= 1e-13 + 2.0 * w.abs() * (t - 1.0));
                    assert!(p[a].is_finite());
                }
            }
        }
        // Either side of the threshold agrees to rounding (the series is exact there).
        let a = make(0.999_999e-9).position_at_f64(50.0);
        let b = make(1.000_001e-9).position_at_f64(50.0);
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn negative_turn_rate_turns_clockwise_and_helix_climbs() {
        // clockwise circle of radius 2 about the origin: start (2,0), v = (0,−2), ω = −1
        let m = ObstacleModel {
            position: [2.0, 0.0, 1.0],
            radius: 0.1,
            prediction: Prediction::ConstantTurnRate {
                velocity: [0.0, -2.0, 0.1],
                turn_rate: -1.0,
            },
            t_ref: 0.0,
        };
        let p = m.position_at_f64(std::f64::consts::FRAC_PI_2);
        assert!(p[0].abs() < 1e-14 && (p[1] + 2.0).abs() < 1e-14);
        assert!((p[2] - 1.0 - 0.1 * std::f64::consts::FRAC_PI_2).abs() < 1e-14);
        // second derivative of a dual: the centripetal acceleration |a| = v²/r = 2
        let h = m.position_at(num_dual::Dual2_64::from(0.0).derivative());
        assert!((h[0].v2 + 2.0).abs() < 1e-14 && h[1].v2.abs() < 1e-14);
    }
}
