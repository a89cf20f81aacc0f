//! The simulated world: the first-order plant integrated exactly per control step, with optional
//! position noise and command delay, and the true obstacle motions of a scenario.

use crate::scenario::Scenario;
use std::collections::VecDeque;

/// A small deterministic PRNG (SplitMix64) with Gaussian samples (Box–Muller), so that the same
/// seed gives the same run on every machine without pulling a random-number crate into the loop.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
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
                p[0] + sigma * self.rng.normal(),
                p[1] + sigma * self.rng.normal(),
                p[2] + sigma * self.rng.normal(),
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

    #[test]
    fn the_rng_is_deterministic_and_roughly_normal() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "var {var}");
    }
}
