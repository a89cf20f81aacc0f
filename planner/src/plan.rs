//! A solved trajectory: node values per phase, evaluation at any time, and the clearance
//! certificate.

use crate::cgl::Cgl;
use crate::obstacle::ObstacleModel;
use crate::vec3::dist;
use serde::Serialize;

/// One phase (leg) of a trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    /// Start time `S_p`, seconds.
    pub start_time: f64,
    /// Duration `T_p`, seconds.
    pub duration: f64,
    /// Positions at the CGL nodes.
    pub x: Vec<[f64; 3]>,
    /// Commanded positions at the CGL nodes.
    pub u: Vec<[f64; 3]>,
}

/// The smallest margin `‖x(t) − p_k(t)‖ − R_k` of one obstacle along the dense polynomial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Clearance {
    /// Obstacle index.
    pub obstacle: usize,
    /// Minimum of `‖x(t) − p_k(t)‖ − R_k`, metres (negative: the polynomial enters the sphere).
    pub min_margin_m: f64,
    /// Time where the minimum occurs, seconds.
    pub time_s: f64,
    /// UAV position there.
    pub position: [f64; 3],
}

/// Samples per segment (between consecutive nodes) of the clearance certificate.
pub const CERTIFICATE_SAMPLES_PER_SEGMENT: usize = 20;

/// A trajectory as the polynomials of its phases.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Nodes and quadrature shared by all phases.
    pub cgl: Cgl,
    /// The phases in time order.
    pub phases: Vec<Phase>,
}

impl Trajectory {
    /// Start time of the first phase.
    pub fn start_time(&self) -> f64 {
        self.phases.first().map_or(0.0, |p| p.start_time)
    }

    /// Total duration `Σ T_p`.
    pub fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.duration).sum()
    }

    /// End time.
    pub fn end_time(&self) -> f64 {
        self.start_time() + self.duration()
    }

    /// The phase containing `t` (clamped to the trajectory) and its normalized time `τ ∈ [0, 1]`.
    fn locate(&self, t: f64) -> (&Phase, f64) {
        let last = self.phases.len() - 1;
        for (k, p) in self.phases.iter().enumerate() {
            if t <= p.start_time + p.duration || k == last {
                let tau = if p.duration > 0.0 {
                    (t - p.start_time) / p.duration
                } else {
                    0.0
                };
                return (p, tau.clamp(0.0, 1.0));
            }
        }
        (&self.phases[last], 1.0)
    }

    /// Position `x(t)` (held at the ends outside the trajectory's time span).
    pub fn position(&self, t: f64) -> [f64; 3] {
        let (p, tau) = self.locate(t);
        self.cgl.interpolate3(&p.x, tau)
    }

    /// Commanded position `u(t)`.
    pub fn control(&self, t: f64) -> [f64; 3] {
        let (p, tau) = self.locate(t);
        self.cgl.interpolate3(&p.u, tau)
    }

    /// Velocity `ẋ(t)` of the position polynomial (zero outside the time span).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        if t < self.start_time() || t > self.end_time() {
            return [0.0; 3];
        }
        let (p, tau) = self.locate(t);
        let d = self.cgl.interpolate_derivative3(&p.x, tau);
        [d[0] / p.duration, d[1] / p.duration, d[2] / p.duration]
    }

    /// Dense sample times: `samples_per_segment` per segment between nodes, every phase.
    pub fn dense_times(&self, samples_per_segment: usize) -> Vec<f64> {
        let nodes = self.cgl.nodes();
        let mut out = Vec::new();
        for p in &self.phases {
            for w in nodes.windows(2) {
                for s in 0..samples_per_segment {
                    let tau = w[0] + (w[1] - w[0]) * s as f64 / samples_per_segment as f64;
                    out.push(p.start_time + tau * p.duration);
                }
            }
        }
        out.push(self.end_time());
        out
    }

    /// The clearance certificate: for each obstacle the minimum of `‖x(t) − p_k(t)‖ − R_k`
    /// over a dense sampling of the polynomial (nodes and straight segments are constrained; the
    /// polynomial between them is not, so this is the true margin users must see).
    pub fn clearance(&self, obstacles: &[ObstacleModel]) -> Vec<Clearance> {
        let times = self.dense_times(CERTIFICATE_SAMPLES_PER_SEGMENT);
        obstacles
            .iter()
            .enumerate()
            .map(|(k, o)| {
                let mut best = Clearance {
                    obstacle: k,
                    min_margin_m: f64::INFINITY,
                    time_s: 0.0,
                    position: [0.0; 3],
                };
                for &t in &times {
                    let x = self.position(t);
                    let p = o.position_at_f64(t);
                    let m = dist(x, p) - o.radius;
                    if m < best.min_margin_m {
                        best = Clearance {
                            obstacle: k,
                            min_margin_m: m,
                            time_s: t,
                            position: x,
                        };
                    }
                }
                best
            })
            .collect()
    }
}
