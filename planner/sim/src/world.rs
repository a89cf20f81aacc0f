//! The simulated world: the first-order plant integrated exactly per control step, with optional
//! position noise and command delay, and the true obstacle motions of a scenario.

use crate::scenario::{ObstacleMotion, ObstacleSpec, Scenario};
use planner::obstacle::{ObstacleModel, Prediction, PredictorKind};
use planner::vec3::{dist, sub};
use rand::distr::{Distribution, Uniform};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Normal, StandardNormal};
use std::collections::VecDeque;

/// The random-number generator of the simulation and of batch Monte Carlo draws, as recorded in
/// `batch.json` (`generator`): the crates and the minor versions that fix the draws.
///
/// ChaCha12 (`rand_chacha`) is portable: a key gives the same stream on every platform. rand's
/// `Uniform` and `rand_distr`'s `Normal` are portable items of the Rand project, whose policy
/// allows value-breaking changes only in minor releases, and documents them in the changelog: a
/// bump of any of the three minor versions below may change the draws and must update this
/// string (a test compares it with `Cargo.lock`). The normal draws use `exp` and `ln` in rare
/// branches of the ziggurat, so they are as portable as the platform's `libm` there.
pub const GENERATOR: &str = "ChaCha12 (rand_chacha 0.10) keyed by (seed, stream a, stream b, \
    domain) as little-endian u64s; uniform: rand 0.10 Uniform; normal: rand_distr 0.6 Normal \
    (ziggurat)";

/// The 8-byte domain of the key of the position-noise stream ([`Rng::new`]).
pub const POSITION_NOISE_DOMAIN: [u8; 8] = *b"position";

/// A seeded, portable random-number stream: ChaCha12 keyed by a seed, two stream numbers and a
/// domain tag (see [`Rng::keyed`]), with uniform and Gaussian samples.
#[derive(Debug, Clone)]
pub struct Rng(ChaCha12Rng);

impl Rng {
    /// The position-noise stream of a seed (`experiment.seed`): [`Rng::keyed`]`(seed, 0, 0,
    /// `[`POSITION_NOISE_DOMAIN`]`)`.
    pub fn new(seed: u64) -> Self {
        Self::keyed(seed, 0, 0, POSITION_NOISE_DOMAIN)
    }

    /// The stream whose ChaCha12 key is the 32 bytes `seed ‖ a ‖ b ‖ domain` (each number as 8
    /// little-endian bytes), with nonce 0 and block counter 0. Distinct keys give independent
    /// streams, so e.g. one per (run, parameter) needs no mixing of the numbers.
    pub fn keyed(seed: u64, a: u64, b: u64, domain: [u8; 8]) -> Self {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..16].copy_from_slice(&a.to_le_bytes());
        key[16..24].copy_from_slice(&b.to_le_bytes());
        key[24..].copy_from_slice(&domain);
        Self(ChaCha12Rng::from_seed(key))
    }

    /// Uniform in `[low, high)` (rand's `Uniform`); `low` when `high == low`; NaN when the
    /// bounds are not finite, `high < low` or `high − low` overflows.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        if high == low && low.is_finite() {
            return low;
        }
        match Uniform::new(low, high) {
            Ok(u) => u.sample(&mut self.0),
            Err(_) => f64::NAN,
        }
    }

    /// Gaussian with `mean` and standard deviation `std` (`rand_distr`'s `Normal`); NaN when
    /// `std` is negative or not finite.
    pub fn normal(&mut self, mean: f64, std: f64) -> f64 {
        match Normal::new(mean, std) {
            Ok(n) if std >= 0.0 => n.sample(&mut self.0),
            _ => f64::NAN,
        }
    }

    /// Standard normal (`rand_distr`'s `StandardNormal`).
    pub fn standard_normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }
}

/// The simulated UAV and its surroundings.
#[derive(Debug, Clone)]
pub struct World {
    scenario: Scenario,
    /// Simulated time, seconds.
    pub time: f64,
    /// True UAV position.
    pub position: [f64; 3],
    delayed: VecDeque<(f64, [f64; 3])>,
    applied: Option<[f64; 3]>,
    rng: Rng,
}

impl World {
    /// The world of a scenario at `t = 0`, the UAV at the scenario's start.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            scenario: scenario.clone(),
            time: 0.0,
            position: scenario.uav.start,
            delayed: VecDeque::new(),
            applied: None,
            rng: Rng::new(scenario.experiment.seed),
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The measured UAV position (true position plus the scenario's position noise).
    pub fn measured_position(&mut self) -> [f64; 3] {
        let sigma = self.scenario.experiment.position_noise_m;
        if sigma > 0.0 {
            let p = self.position;
            [
                p[0] + sigma * self.rng.standard_normal(),
                p[1] + sigma * self.rng.standard_normal(),
                p[2] + sigma * self.rng.standard_normal(),
            ]
        } else {
            self.position
        }
    }

    /// True position of obstacle `k` now.
    pub fn obstacle_position(&self, k: usize) -> [f64; 3] {
        self.scenario.obstacle_position(k, self.time)
    }

    /// True position of obstacle `k` at time `t`.
    pub fn obstacle_position_at(&self, k: usize, t: f64) -> [f64; 3] {
        self.scenario.obstacle_position(k, t)
    }

    /// Number of obstacles.
    pub fn num_obstacles(&self) -> usize {
        self.scenario.obstacles.len()
    }

    /// Applies the command `u` for `dt` seconds: `x ← u + (x − u) e^{−K dt}` per axis (exact for a
    /// command held over the step), after the scenario's command delay.
    pub fn step(&mut self, u: [f64; 3], dt: f64) {
        let delay = self.scenario.experiment.command_delay_s;
        let u = if delay > 0.0 {
            self.delayed.push_back((self.time + delay, u));
            while self
                .delayed
                .front()
                .is_some_and(|(t, _)| *t <= self.time + 1e-12)
            {
                if let Some((_, c)) = self.delayed.pop_front() {
                    self.applied = Some(c);
                }
            }
            // Until the first delayed command arrives the autopilot holds its position.
            self.applied.unwrap_or(self.position)
        } else {
            u
        };
        let k = self.scenario.uav.gains;
        for a in 0..3 {
            let decay = (-k[a] * dt).exp();
            self.position[a] = u[a] + (self.position[a] - u[a]) * decay;
        }
        self.time += dt;
    }
}

// The true motion of the obstacles: what the world moves them by, and what the predictions of
// the tests and of `uavtraj solve` start from.

impl ObstacleSpec {
    /// True centre at time `t` (s).
    pub fn position(&self, t: f64) -> [f64; 3] {
        match &self.motion {
            ObstacleMotion::Static { position } => *position,
            ObstacleMotion::Line { position, velocity } => {
                [0, 1, 2].map(|a| position[a] + velocity[a] * t)
            }
            ObstacleMotion::Circle {
                center,
                circle_radius,
                angular_speed,
                phase,
            } => {
                let (s, c) = (angular_speed * t + phase).sin_cos();
                [
                    center[0] + circle_radius * c,
                    center[1] + circle_radius * s,
                    center[2],
                ]
            }
            ObstacleMotion::Waypoints {
                points,
                speed,
                cyclic,
            } => waypoint_state(points, *speed, *cyclic, t).0,
        }
    }

    /// True velocity at time `t` (m/s); for waypoint motion the velocity of the leg being flown
    /// (right-continuous at the corners).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        match &self.motion {
            ObstacleMotion::Static { .. } => [0.0; 3],
            ObstacleMotion::Line { velocity, .. } => *velocity,
            ObstacleMotion::Circle {
                circle_radius,
                angular_speed,
                phase,
                ..
            } => {
                let (s, c) = (angular_speed * t + phase).sin_cos();
                let v = circle_radius * angular_speed;
                [-v * s, v * c, 0.0]
            }
            ObstacleMotion::Waypoints {
                points,
                speed,
                cyclic,
            } => waypoint_state(points, *speed, *cyclic, t).1,
        }
    }

    /// True turn rate about the vertical (rad/s): `angular_speed` for a circle, 0 otherwise.
    pub fn turn_rate(&self) -> f64 {
        match self.motion {
            ObstacleMotion::Circle { angular_speed, .. } => angular_speed,
            _ => 0.0,
        }
    }

    /// The exact model of kind `kind` built from the true state at time `t` (which becomes the
    /// model's `t_ref`): position only (static), position and velocity (constant velocity), or
    /// position, velocity and [`ObstacleSpec::turn_rate`] (turn rate).
    pub fn prediction(&self, t: f64, kind: PredictorKind) -> ObstacleModel {
        let prediction = match kind {
            PredictorKind::Static => Prediction::Static,
            PredictorKind::ConstantVelocity => Prediction::ConstantVelocity {
                velocity: self.velocity(t),
            },
            PredictorKind::TurnRate => Prediction::ConstantTurnRate {
                velocity: self.velocity(t),
                turn_rate: self.turn_rate(),
            },
        };
        ObstacleModel {
            position: self.position(t),
            radius: self.radius,
            prediction,
            t_ref: t,
        }
    }
}

/// Position and velocity on the piecewise-linear path through `points` at `speed`.
fn waypoint_state(points: &[[f64; 3]], speed: f64, cyclic: bool, t: f64) -> ([f64; 3], [f64; 3]) {
    let first = match points.first() {
        Some(p) => *p,
        None => return ([0.0; 3], [0.0; 3]),
    };
    let n = points.len();
    let legs = if cyclic { n } else { n - 1 };
    let leg = |k: usize| (points[k], points[(k + 1) % n]);
    let total: f64 = (0..legs).map(|k| dist(leg(k).0, leg(k).1)).sum();
    if total.is_nan() || total <= 0.0 || speed.is_nan() || speed <= 0.0 || !t.is_finite() {
        return (first, [0.0; 3]);
    }
    let mut s = speed * t;
    if cyclic {
        s = s.rem_euclid(total);
    } else if s < 0.0 {
        return (first, [0.0; 3]);
    } else if s >= total {
        return (points[n - 1], [0.0; 3]);
    }
    for k in 0..legs {
        let (a, b) = leg(k);
        let l = dist(a, b);
        if l <= 0.0 {
            continue;
        }
        if s < l || k + 1 == legs {
            let f = (s / l).min(1.0);
            let d = sub(b, a);
            return (
                [0, 1, 2].map(|i| a[i] + f * d[i]),
                [0, 1, 2].map(|i| speed * d[i] / l),
            );
        }
        s -= l;
    }
    (first, [0.0; 3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_step_is_the_exact_solution_of_the_first_order_model() {
        let s = Scenario::lab();
        let mut w = World::new(&s);
        let x0 = w.position;
        let u = [0.0, 0.0, 0.75];
        // Many small steps and one big step must agree (exact integration).
        for _ in 0..100 {
            w.step(u, 0.01);
        }
        let expected = [0, 1, 2].map(|a| u[a] + (x0[a] - u[a]) * (-s.uav.gains[a] * 1.0f64).exp());
        for (got, want) in w.position.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12);
        }
        assert!((w.time - 1.0).abs() < 1e-12);
    }

    /// Mean, variance and the fractions within 1, 2 and 3 standard deviations of a sample.
    fn moments(xs: &[f64], mean: f64, std: f64) -> (f64, f64, [f64; 3]) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
        let within = [1.0, 2.0, 3.0]
            .map(|k| xs.iter().filter(|x| ((*x - mean) / std).abs() < k).count() as f64 / n);
        (m, var, within)
    }

    #[test]
    fn the_noise_is_standard_normal_and_repeats_for_a_seed() {
        let n = 20000;
        let xs: Vec<f64> = {
            let mut a = Rng::new(7);
            (0..n).map(|_| a.standard_normal()).collect()
        };
        let mut b = Rng::new(7);
        assert!(xs.iter().all(|&x| x == b.standard_normal()), "seed 7 twice");
        let mut c = Rng::new(8);
        assert!(
            xs.iter().take(8).any(|&x| x != c.standard_normal()),
            "seeds 7 and 8"
        );
        // Standard errors for n = 20000: mean 1/√n = 0.0071, variance √(2/n) = 0.010; the
        // fractions within 1, 2, 3 σ of a Gaussian are 0.6827, 0.9545, 0.9973, with standard
        // errors √(p(1 − p)/n) = 0.0033, 0.0015, 0.0004. Tolerances are about 4.5 of them.
        let (mean, var, within) = moments(&xs, 0.0, 1.0);
        assert!(mean.abs() < 0.032, "mean {mean}");
        assert!((var - 1.0).abs() < 0.045, "variance {var}");
        let expected = [(0.6827, 0.015), (0.9545, 0.007), (0.9973, 0.002)];
        for (got, (want, tol)) in within.into_iter().zip(expected) {
            assert!((got - want).abs() < tol, "fraction {got} for {want}");
        }
    }

    #[test]
    fn uniform_and_normal_draws_have_their_parameters() {
        let mut r = Rng::keyed(1, 2, 3, *b"testtest");
        let n = 20000;
        // Uniform on [2, 5): mean 3.5, variance 9/12 = 0.75 (standard errors 0.0061, 0.0047).
        let us: Vec<f64> = (0..n).map(|_| r.uniform(2.0, 5.0)).collect();
        assert!(us.iter().all(|u| (2.0..5.0).contains(u)));
        let (mean, var, _) = moments(&us, 3.5, 1.0);
        assert!(
            (mean - 3.5).abs() < 0.03 && (var - 0.75).abs() < 0.025,
            "{mean} {var}"
        );
        // Normal(−1, 0.25): the same checks as the standard normal, scaled.
        let zs: Vec<f64> = (0..n).map(|_| r.normal(-1.0, 0.25)).collect();
        let (mean, var, within) = moments(&zs, -1.0, 0.25);
        assert!((mean + 1.0).abs() < 0.008, "mean {mean}");
        assert!((var - 0.0625).abs() < 0.003, "variance {var}");
        assert!((within[0] - 0.6827).abs() < 0.015, "{within:?}");
        // Degenerate and invalid parameters.
        assert_eq!(r.uniform(4.0, 4.0), 4.0);
        assert_eq!(r.normal(4.0, 0.0), 4.0);
        assert!(r.uniform(5.0, 4.0).is_nan() && r.normal(0.0, -1.0).is_nan());
        assert!(r.uniform(-f64::MAX, f64::MAX).is_nan());
    }

    #[test]
    fn measured_positions_carry_the_noise_of_the_seed() {
        let mut s = Scenario::lab();
        s.experiment.position_noise_m = 0.01;
        s.experiment.seed = 3;
        let (mut a, mut b) = (World::new(&s), World::new(&s));
        let truth = a.position;
        let ma: Vec<[f64; 3]> = (0..2000).map(|_| a.measured_position()).collect();
        let mb: Vec<[f64; 3]> = (0..2000).map(|_| b.measured_position()).collect();
        assert_eq!(ma, mb, "the same seed, the same noise");
        // Per axis, the error over 2000 samples has standard deviation 0.01 m (within 10 %:
        // the standard error of a standard deviation is σ/√(2n) = 1.6 %).
        for axis in 0..3 {
            let e: Vec<f64> = ma.iter().map(|m| m[axis] - truth[axis]).collect();
            let (mean, var, _) = moments(&e, 0.0, 0.01);
            assert!(mean.abs() < 0.001, "axis {axis}: mean {mean}");
            assert!(
                (var.sqrt() - 0.01).abs() < 0.001,
                "axis {axis}: std {}",
                var.sqrt()
            );
        }
        s.experiment.position_noise_m = 0.0;
        assert_eq!(World::new(&s).measured_position(), truth);
    }

    #[test]
    fn true_motion_of_all_four_kinds() {
        let mut s = Scenario::lab();
        // the lab circle: (0.5 cos t, 0.5 sin t, 0.75)
        for t in [0.0, 0.7, 3.0, 100.0] {
            let p = s.obstacle_position(0, t);
            let v = s.obstacle_velocity(0, t);
            assert!((p[0] - 0.5 * t.cos()).abs() < 1e-12 && (p[1] - 0.5 * t.sin()).abs() < 1e-12);
            assert_eq!(p[2], 0.75);
            assert!((v[0] + 0.5 * t.sin()).abs() < 1e-12 && (v[1] - 0.5 * t.cos()).abs() < 1e-12);
            assert_eq!(v[2], 0.0);
        }
        s.obstacles = vec![
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Static {
                    position: [1.0, 1.0, 0.75],
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Line {
                    position: [1.5, -1.2, 0.75],
                    velocity: [-0.35, 0.35, 0.0],
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Waypoints {
                    points: vec![[0.0, 0.0, 0.75], [1.0, 0.0, 0.75], [1.0, 2.0, 0.75]],
                    speed: 0.5,
                    cyclic: true,
                },
            },
            ObstacleSpec {
                radius: 0.3,
                motion: ObstacleMotion::Waypoints {
                    points: vec![[0.0, 0.0, 0.75], [1.0, 0.0, 0.75], [1.0, 2.0, 0.75]],
                    speed: 0.5,
                    cyclic: false,
                },
            },
        ];
        assert_eq!(s.obstacle_position(0, 5.0), [1.0, 1.0, 0.75]);
        assert_eq!(s.obstacle_velocity(0, 5.0), [0.0; 3]);
        let p = s.obstacle_position(1, 2.0);
        assert!((p[0] - 0.8).abs() < 1e-15 && (p[1] + 0.5).abs() < 1e-15);
        assert_eq!(s.obstacle_velocity(1, 2.0), [-0.35, 0.35, 0.0]);
        // cyclic triangle: legs 1, 2, √5 long → period (3 + √5)/0.5
        let close = |a: [f64; 3], b: [f64; 3]| dist(a, b) < 1e-12;
        assert!(close(s.obstacle_position(2, 1.0), [0.5, 0.0, 0.75]));
        assert!(close(s.obstacle_velocity(2, 1.0), [0.5, 0.0, 0.0]));
        assert!(close(s.obstacle_position(2, 4.0), [1.0, 1.0, 0.75]));
        assert!(close(s.obstacle_velocity(2, 4.0), [0.0, 0.5, 0.0]));
        let period = (3.0 + 5f64.sqrt()) / 0.5;
        assert!(close(
            s.obstacle_position(2, period + 4.0),
            [1.0, 1.0, 0.75]
        ));
        assert!(close(
            s.obstacle_position(2, -period + 1.0),
            [0.5, 0.0, 0.75]
        ));
        let back = s.obstacle_position(2, 6.0 + 5f64.sqrt()); // half-way along the closing leg
        assert!(close(back, [0.5, 1.0, 0.75]), "{back:?}");
        let v = s.obstacle_velocity(2, 6.0 + 5f64.sqrt());
        assert!(close(v, [-0.5 / 5f64.sqrt(), -1.0 / 5f64.sqrt(), 0.0]));
        // non-cyclic: stops at the last point, waits at the first before t = 0
        assert!(close(s.obstacle_position(3, 100.0), [1.0, 2.0, 0.75]));
        assert_eq!(s.obstacle_velocity(3, 100.0), [0.0; 3]);
        assert!(close(s.obstacle_position(3, -1.0), [0.0, 0.0, 0.75]));
        assert!(close(s.obstacle_position(3, 4.0), [1.0, 1.0, 0.75]));
    }

    #[test]
    fn predictions_from_the_true_state() {
        let s = Scenario::lab();
        let t0 = 2.5;
        let st = s.prediction_at(0, t0, PredictorKind::Static);
        assert_eq!(st.prediction, Prediction::Static);
        assert_eq!(st.position, s.obstacle_position(0, t0));
        assert_eq!((st.t_ref, st.radius), (t0, 0.5));
        let cv = s.prediction_at(0, t0, PredictorKind::ConstantVelocity);
        assert_eq!(
            cv.prediction,
            Prediction::ConstantVelocity {
                velocity: s.obstacle_velocity(0, t0)
            }
        );
        let tr = s.prediction_at(0, t0, PredictorKind::TurnRate);
        assert_eq!(
            tr.prediction,
            Prediction::ConstantTurnRate {
                velocity: s.obstacle_velocity(0, t0),
                turn_rate: 1.0
            }
        );
        // the turn-rate model of the circle is exact
        for k in 0..=100 {
            let t = t0 + 0.1 * k as f64;
            assert!(dist(tr.position_at_f64(t), s.obstacle_position(0, t)) < 1e-12);
        }
        // a line: constant velocity and turn rate (ω = 0) are exact too
        let file = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/moving-obstacle.toml"
        );
        let m = Scenario::from_file(file).unwrap();
        let tr = m.prediction_at(0, 1.0, PredictorKind::TurnRate);
        assert!(
            matches!(tr.prediction, Prediction::ConstantTurnRate { turn_rate, .. } if turn_rate == 0.0)
        );
        assert!(dist(tr.position_at_f64(7.0), m.obstacle_position(0, 7.0)) < 1e-12);
    }
}
