//! The safety filter: a last check on the command, at the control rate.
//!
//! The optimizer re-plans at about 10 Hz, a latency behind the world, and when its NLP fails in a
//! squeeze the loop may switch between a plan to the goal and an escape plan from one slot to
//! the next (the stress batch's colliding runs 687 and 908 did). The APF alone cannot hold the
//! UAV out: between two obstacles its pushes cancel. So at every control step the filter rolls
//! the vehicle model forward under the command that is about to be sent (the plan plus the APF)
//! and, only if that comes closer than [`SafetySettings::buffer_m`] to a predicted obstacle
//! within [`SafetySettings::check_horizon_s`], replaces it with the straight dash that keeps the
//! largest clearance over [`SafetySettings::escape_horizon_s`]. Once engaged it keeps its dash
//! until another is better by [`SafetySettings::hysteresis_m`] (switching direction every step is
//! what it is there to stop) and lets go when the nominal command is safe again.
//!
//! The vehicle model is the one the simulator flies ([`Vehicle`]): a first-order response
//! `ẋ = K (u − x)` per axis to a position command `u`, applied a command delay after it is sent.
//! A dash at velocity `v` is the command `u = x̂ + v / K` re-sent at every step from the measured
//! position `x̂`, so its velocity stays inside the velocity box the plans keep.

use crate::error::PlanError;
use crate::obstacle::ObstacleModel;
use std::collections::VecDeque;

/// Settings of the safety filter. The defaults are in [`SafetySettings::default`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetySettings {
    /// How far ahead the command about to be sent is checked, seconds (> 0).
    pub check_horizon_s: f64,
    /// Horizon over which a dash is scored, seconds (≥ `check_horizon_s`).
    pub escape_horizon_s: f64,
    /// Clearance to the obstacles' radii the nominal command must keep over the check horizon,
    /// metres (≥ 0).
    pub buffer_m: f64,
    /// An engaged dash is kept unless another keeps this much more clearance; the filter lets go
    /// when the nominal command keeps the buffer plus this much (m, ≥ 0).
    pub hysteresis_m: f64,
}

impl Default for SafetySettings {
    /// Check 1 s ahead, score dashes over 2 s, no buffer (the filter acts on a predicted contact
    /// with a true radius) and a 1 cm hysteresis. Chosen on the stress batch's 57-run sample and
    /// its colliding runs 575, 687, 736, 819 and 908 (README, "Stress batch"): checking only 0.5 s
    /// ahead, or with a 1 cm buffer, left 575 and 819 colliding.
    fn default() -> Self {
        SafetySettings {
            check_horizon_s: 1.0,
            escape_horizon_s: 2.0,
            buffer_m: 0.0,
            hysteresis_m: 0.01,
        }
    }
}

impl SafetySettings {
    /// Checks the settings: every field finite, horizons positive and ordered, margins ≥ 0.
    pub fn validate(&self) -> Result<(), PlanError> {
        let check = |name: &str, v: f64, ok: bool, what: &str| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(PlanError::invalid(name, format!("must be {what}, got {v}")))
            }
        };
        check(
            "safety.check_horizon_s",
            self.check_horizon_s,
            self.check_horizon_s > 0.0 && self.check_horizon_s <= 10.0,
            "in (0, 10] s",
        )?;
        check(
            "safety.escape_horizon_s",
            self.escape_horizon_s,
            self.escape_horizon_s >= self.check_horizon_s && self.escape_horizon_s <= 10.0,
            "in [check_horizon_s, 10] s",
        )?;
        check(
            "safety.buffer_m",
            self.buffer_m,
            self.buffer_m >= 0.0,
            ">= 0 m",
        )?;
        check(
            "safety.hysteresis_m",
            self.hysteresis_m,
            self.hysteresis_m >= 0.0,
            ">= 0 m",
        )
    }
}

/// What the filter knows of the vehicle: its response, its delay and its boxes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Per-axis gain `K` of `ẋ = K (u − x)` (1/s, > 0).
    pub gains: [f64; 3],
    /// Time from sending a command to its effect, seconds (≥ 0).
    pub command_delay_s: f64,
    /// Velocity box a dash keeps (m/s).
    pub velocity: ([f64; 3], [f64; 3]),
    /// Control box every command is clipped to (m).
    pub control: ([f64; 3], [f64; 3]),
}

/// The filter's answer for one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// The command to send.
    pub command: [f64; 3],
    /// The dash velocity, when the filter replaced the nominal command.
    pub dash: Option<[f64; 3]>,
}

/// The safety filter of one closed loop (module docs). It remembers the commands it sent within
/// the last command delay, which are still on their way to the vehicle.
#[derive(Debug, Clone)]
pub struct SafetyFilter {
    settings: SafetySettings,
    vehicle: Vehicle,
    engaged: Option<[f64; 3]>,
    sent: VecDeque<(f64, [f64; 3])>,
    candidates: Vec<[f64; 3]>,
}

/// Step of the rollouts, seconds: the control rate of the lab.
const ROLLOUT_STEP_S: f64 = 1.0 / 60.0;
/// Horizontal directions of the candidate dashes.
const DIRECTIONS: usize = 24;

impl SafetyFilter {
    /// A filter for `vehicle` with `settings` (checked).
    pub fn new(settings: SafetySettings, vehicle: Vehicle) -> Result<Self, PlanError> {
        settings.validate()?;
        if !vehicle.gains.iter().all(|k| k.is_finite() && *k > 0.0) {
            return Err(PlanError::invalid(
                "uav.gains",
                format!("must be finite and > 0, got {:?}", vehicle.gains),
            ));
        }
        if !(vehicle.command_delay_s.is_finite() && vehicle.command_delay_s >= 0.0) {
            return Err(PlanError::invalid(
                "experiment.command_delay_s",
                format!("must be >= 0, got {}", vehicle.command_delay_s),
            ));
        }
        let candidates = candidate_dashes(vehicle.velocity);
        Ok(SafetyFilter {
            settings,
            vehicle,
            engaged: None,
            sent: VecDeque::new(),
            candidates,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &SafetySettings {
        &self.settings
    }

    /// The dash the filter holds, if engaged.
    pub fn engaged(&self) -> Option<[f64; 3]> {
        self.engaged
    }

    /// Filters the command for loop time `t` at measured position `x`. `nominal(τ)` is the
    /// command the loop would send at time `τ ≥ t` (the plan plus the APF), `obstacles` the
    /// predicted obstacles with their true radii. The returned command is remembered as sent.
    pub fn filter(
        &mut self,
        t: f64,
        x: [f64; 3],
        nominal: impl Fn(f64) -> [f64; 3],
        obstacles: &[ObstacleModel],
    ) -> Filtered {
        let s = self.settings;
        let nominal_check = self.rollout(t, x, s.check_horizon_s, obstacles, |tau, _| {
            self.clip(nominal(tau))
        }) - s.buffer_m;
        let keep_nominal = match self.engaged {
            None => nominal_check >= 0.0,
            Some(_) => nominal_check >= s.hysteresis_m,
        };
        let result = if keep_nominal || obstacles.is_empty() {
            self.engaged = None;
            Filtered {
                command: self.clip(nominal(t)),
                dash: None,
            }
        } else {
            let h = s.escape_horizon_s;
            let nominal_escape = self.rollout(t, x, h, obstacles, |tau, _| self.clip(nominal(tau)));
            let score = |v: [f64; 3]| self.rollout(t, x, h, obstacles, |_, xd| self.dash(xd, v));
            let mut best: Option<([f64; 3], f64)> = None;
            for &v in &self.candidates {
                let c = score(v);
                if best.is_none_or(|b| c > b.1) {
                    best = Some((v, c));
                }
            }
            let held = self.engaged.map(|v| (v, score(v)));
            let choice = match (held, best) {
                (Some(h), Some(b)) if h.1 >= b.1 - s.hysteresis_m => Some(h),
                (_, b) => b,
            };
            match choice {
                // The nominal command keeps as much over the escape horizon: it may be a curve
                // no straight dash matches, so leave it alone.
                Some((_, c)) if nominal_escape >= c => {
                    self.engaged = None;
                    Filtered {
                        command: self.clip(nominal(t)),
                        dash: None,
                    }
                }
                Some((v, _)) => {
                    self.engaged = Some(v);
                    Filtered {
                        command: self.dash(x, v),
                        dash: Some(v),
                    }
                }
                None => Filtered {
                    command: self.clip(nominal(t)),
                    dash: None,
                },
            }
        };
        self.sent.push_back((t, result.command));
        let keep_from = t - self.vehicle.command_delay_s - 2.0 * ROLLOUT_STEP_S;
        while self.sent.front().is_some_and(|(ts, _)| *ts < keep_from) {
            self.sent.pop_front();
        }
        result
    }

    /// The command of a dash at velocity `v` from position `x`, clipped to the control box.
    fn dash(&self, x: [f64; 3], v: [f64; 3]) -> [f64; 3] {
        let k = self.vehicle.gains;
        self.clip([0, 1, 2].map(|a| x[a] + v[a] / k[a]))
    }

    fn clip(&self, u: [f64; 3]) -> [f64; 3] {
        let (lo, hi) = self.vehicle.control;
        [0, 1, 2].map(|a| u[a].clamp(lo[a], hi[a]))
    }

    /// The smallest clearance (distance to a centre minus its radius) of the vehicle over
    /// `(t, t + horizon]` when, from the command delay on, it is sent `policy(τ, x(τ))` at each
    /// time `τ ≥ t` (`x(τ)` the rolled-out position then); before that the commands already sent
    /// arrive. The response over a step is exact for a command held over it.
    fn rollout(
        &self,
        t: f64,
        x0: [f64; 3],
        horizon: f64,
        obstacles: &[ObstacleModel],
        policy: impl Fn(f64, [f64; 3]) -> [f64; 3],
    ) -> f64 {
        let h = ROLLOUT_STEP_S;
        let delay = self.vehicle.command_delay_s;
        let steps = (horizon / h).ceil() as usize;
        let lag = (delay / h).round() as usize;
        let decay = self.vehicle.gains.map(|k| (-k * h).exp());
        // Positions at the rollout's steps, for the policy of a delayed command.
        let mut path = Vec::with_capacity(steps + 1);
        path.push(x0);
        let mut x = x0;
        let mut worst = f64::INFINITY;
        for j in 0..steps {
            let tau = t + j as f64 * h;
            let u = if j < lag {
                // Sent before `t`: the newest command sent by `tau − delay`, else the vehicle
                // holds its position (as the simulator's autopilot does before any arrives).
                let due = tau - delay + 1e-9;
                self.sent
                    .iter()
                    .rev()
                    .find(|(ts, _)| *ts <= due)
                    .map_or(x0, |(_, u)| *u)
            } else {
                let i = j - lag;
                policy(t + i as f64 * h, path[i])
            };
            for a in 0..3 {
                x[a] = u[a] + (x[a] - u[a]) * decay[a];
            }
            path.push(x);
            let when = tau + h;
            for o in obstacles {
                let p = o.position_at_f64(when);
                let d =
                    ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt();
                worst = worst.min(d - o.radius);
            }
        }
        worst
    }
}

/// The dashes the filter chooses from: hovering; [`DIRECTIONS`] horizontal directions at the
/// velocity box's full speed, each also climbing and descending at the vertical limit; the same
/// directions at half speed, level.
fn candidate_dashes(velocity: ([f64; 3], [f64; 3])) -> Vec<[f64; 3]> {
    let (lo, hi) = velocity;
    // The largest multiple of a direction inside the box (the box holds 0).
    let scale = |d: [f64; 3]| {
        let mut s = f64::INFINITY;
        for a in 0..3 {
            if d[a] > 1e-12 {
                s = s.min(hi[a] / d[a]);
            } else if d[a] < -1e-12 {
                s = s.min(lo[a] / d[a]);
            }
        }
        if s.is_finite() && s > 0.0 {
            s
        } else {
            0.0
        }
    };
    let mut out = vec![[0.0; 3]];
    for k in 0..DIRECTIONS {
        let th = std::f64::consts::TAU * k as f64 / DIRECTIONS as f64;
        let d = [th.cos(), th.sin(), 0.0];
        let s = scale(d);
        let level = d.map(|c| c * s);
        out.push(level);
        out.push(level.map(|c| 0.5 * c));
        for vz in [hi[2], lo[2]] {
            if vz != 0.0 {
                out.push([level[0], level[1], vz]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::Prediction;

    fn vehicle(delay: f64) -> Vehicle {
        Vehicle {
            gains: [1.0; 3],
            command_delay_s: delay,
            velocity: ([-0.5; 3], [0.5; 3]),
            control: ([-2.0, -2.0, 0.5], [2.0, 2.0, 1.0]),
        }
    }

    fn line(p: [f64; 3], v: [f64; 3], r: f64) -> ObstacleModel {
        ObstacleModel {
            position: p,
            radius: r,
            prediction: Prediction::ConstantVelocity { velocity: v },
            t_ref: 0.0,
        }
    }

    /// Closed form: the smallest distance between two points in linear motion over `[0, h]`.
    fn closest_approach(dp: [f64; 3], dv: [f64; 3], h: f64) -> f64 {
        let vv: f64 = dv.iter().map(|c| c * c).sum();
        let pv: f64 = dp.iter().zip(&dv).map(|(a, b)| a * b).sum();
        let s = if vv > 0.0 {
            (-pv / vv).clamp(0.0, h)
        } else {
            0.0
        };
        (0..3)
            .map(|a| (dp[a] + dv[a] * s).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn a_far_obstacle_leaves_the_command_alone() {
        let mut f = SafetyFilter::new(SafetySettings::default(), vehicle(0.0)).unwrap();
        let obs = [line([1.5, 0.0, 0.75], [0.0; 3], 0.5)];
        let u = [0.3, 0.1, 0.75];
        let out = f.filter(0.0, [0.0, 0.0, 0.75], |_| u, &obs);
        assert_eq!(
            out,
            Filtered {
                command: u,
                dash: None
            }
        );
    }

    #[test]
    fn a_hovering_uav_dodges_an_obstacle_coming_straight_at_it() {
        // An obstacle at 0.7 m/s comes straight at a hovering UAV: holding position it is hit
        // within 3 s (closed form below), so the filter must dash, and the dashes it sends keep
        // the UAV out of the sphere when they are flown.
        let r = 0.5;
        let obs = [line([1.3, 0.0, 0.75], [-0.7, 0.0, 0.0], r)];
        let x0 = [0.0, 0.0, 0.75];
        let hover_gap = closest_approach([1.3, 0.0, 0.0], [-0.7, 0.0, 0.0], 3.0);
        assert!(
            hover_gap < r,
            "the test must start on a collision course: {hover_gap}"
        );

        for delay in [0.0, 0.1] {
            let mut f = SafetyFilter::new(SafetySettings::default(), vehicle(delay)).unwrap();
            // Fly the filtered commands with the simulator's exact step and delay.
            let dt = 1.0 / 60.0;
            let mut x = x0;
            let mut queue: VecDeque<(f64, [f64; 3])> = VecDeque::new();
            let mut applied: Option<[f64; 3]> = None;
            let mut worst = f64::INFINITY;
            let mut dashed = 0;
            for k in 0..180 {
                let t = k as f64 * dt;
                let out = f.filter(t, x, |_| x0, &obs);
                dashed += usize::from(out.dash.is_some());
                queue.push_back((t + delay, out.command));
                while queue.front().is_some_and(|(ta, _)| *ta <= t + 1e-12) {
                    applied = queue.pop_front().map(|q| q.1);
                }
                let u = applied.unwrap_or(x);
                for a in 0..3 {
                    x[a] = u[a] + (x[a] - u[a]) * (-dt).exp();
                }
                let p = obs[0].position_at_f64(t + dt);
                let d =
                    ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt();
                worst = worst.min(d - r);
            }
            assert!(dashed > 0, "delay {delay}: the filter never acted");
            assert!(worst > 0.0, "delay {delay}: clearance {worst}");
        }
    }

    #[test]
    fn the_dash_is_a_velocity_inside_the_box() {
        let v = vehicle(0.0);
        let c = candidate_dashes(v.velocity);
        assert_eq!(c.len(), 1 + DIRECTIONS * 4);
        for d in &c {
            for a in 0..3 {
                assert!(d[a] >= -0.5 - 1e-12 && d[a] <= 0.5 + 1e-12, "{d:?}");
            }
        }
        // Full speed along a diagonal reaches the corner of the box.
        assert!(c
            .iter()
            .any(|d| (d[0] - 0.5).abs() < 1e-12 && (d[1] - 0.5).abs() < 1e-12));
    }

    #[test]
    fn bad_settings_are_refused() {
        let s = SafetySettings {
            check_horizon_s: f64::NAN,
            ..SafetySettings::default()
        };
        assert!(SafetyFilter::new(s, vehicle(0.0)).is_err());
        let s = SafetySettings {
            escape_horizon_s: 0.1,
            ..SafetySettings::default()
        };
        assert!(SafetyFilter::new(s, vehicle(0.0)).is_err());
        let s = SafetySettings {
            buffer_m: -0.01,
            ..SafetySettings::default()
        };
        assert!(SafetyFilter::new(s, vehicle(0.0)).is_err());
        let mut v = vehicle(0.0);
        v.gains[1] = 0.0;
        assert!(SafetyFilter::new(SafetySettings::default(), v).is_err());
    }
}
