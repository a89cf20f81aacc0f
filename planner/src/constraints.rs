//! The collision-avoidance constraints (paper §III-A, docs/design.md §3) and the other nonlinear
//! pieces of the transcription, each written once over any dual number so that the same code
//! yields values, exact gradients and exact Hessians.
//!
//! Every obstacle constraint is evaluated in the obstacle's frame: with the predicted obstacle
//! positions `p(t_i)`, `p(t_{i+1})` at the two node times, `a = C_i − p(t_i)` and
//! `b = C_{i+1} − p(t_{i+1})`. A static prediction gives exactly the paper's constraint.

use crate::obstacle::ObstacleModel;
use crate::vec3::{dot, sub};
use autodiff::Element;
use num_dual::DualNum;
use serde::{Deserialize, Serialize};

/// Which collision constraint the transcription uses (docs/design.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConstraintVariant {
    /// The paper's eq. 5: `½ Γ (R − d) ≤ 0` (`"paper"`).
    Paper,
    /// `½ Γ (R² − d²) ≤ 0` (`"paper-squared"`).
    PaperSquared,
    /// Squared distance to the closest point of the segment `≥ R²` (`"segment"`, not the paper).
    Segment,
}
toml_names!(ConstraintVariant { Paper => "paper", PaperSquared => "paper-squared", Segment => "segment" });

/// Projection parameter `s` of the obstacle (the origin of the obstacle frame) on the segment
/// `a → b`, guarded by `ε²` against a zero-length segment.
pub fn projection<D: DualNum<Primitive = f64> + Copy>(a: [D; 3], b: [D; 3], eps: f64) -> D {
    let e = sub(b, a);
    -dot(a, e) / (dot(e, e) + eps * eps)
}

/// The paper's gate `Γ(s) = tanh(s/δ) − tanh((s − 1)/δ)`: ≈ 2 for `0 < s < 1`, ≈ 0 outside,
/// never exactly 0.
pub fn gate<D: DualNum<Primitive = f64> + Copy>(s: D, delta: f64) -> D {
    // num-dual's tanh goes through sinh/cosh and overflows to NaN derivatives for |s/δ| > ~710,
    // which a narrow gate reaches easily; autodiff's tanh saturates cleanly.
    autodiff::math::tanh(s / delta) - autodiff::math::tanh((s - 1.0) / delta)
}

/// The segment constraint value in the obstacle frame, for each variant:
/// * `Paper` (eq. 5): `½ Γ (R − d) ≤ 0`, `d = sqrt(|a + s e|² + ε²)`;
/// * `PaperSquared`: `½ Γ (R² − d²) ≤ 0`, `d² = |a + s e|²`;
/// * `Segment`: `R² − |a + clamp(s, 0, 1) e|² ≤ 0` (squared distance to the closest point of the
///   segment; not the paper's, non-smooth only where the clamp switches).
///
/// All three are written as `value ≤ 0`, so one bound serves every variant. `shrink` is the
/// elastic NLP's radius reduction σ (the radius is then `R − σ`); `None` keeps `R` a constant,
/// which keeps the dual-number arithmetic of the plain NLP scalar where it can be.
pub fn segment_value<D: DualNum<Primitive = f64> + Copy>(
    variant: ConstraintVariant,
    a: [D; 3],
    b: [D; 3],
    radius: f64,
    shrink: Option<D>,
    delta: f64,
    eps: f64,
) -> D {
    let e = sub(b, a);
    let s = projection(a, b, eps);
    let closest = |s: D| [a[0] + s * e[0], a[1] + s * e[1], a[2] + s * e[2]];
    match variant {
        ConstraintVariant::Paper => {
            let c = closest(s);
            let d = (dot(c, c) + eps * eps).sqrt();
            let gap = match shrink {
                None => d * -1.0 + radius,
                Some(sigma) => (sigma + d) * -1.0 + radius,
            };
            gate(s, delta) * gap * 0.5
        }
        ConstraintVariant::PaperSquared => {
            let c = closest(s);
            gate(s, delta) * squared_gap(radius, shrink, dot(c, c)) * 0.5
        }
        ConstraintVariant::Segment => {
            let s = if s < 0.0 {
                D::from(0.0)
            } else if s > 1.0 {
                D::from(1.0)
            } else {
                s
            };
            let c = closest(s);
            squared_gap(radius, shrink, dot(c, c))
        }
    }
}

/// `r² − d²` with `r = R` or, elastic, `r = R − σ`.
fn squared_gap<D: DualNum<Primitive = f64> + Copy>(radius: f64, shrink: Option<D>, d2: D) -> D {
    match shrink {
        None => d2 * -1.0 + radius * radius,
        Some(sigma) => {
            let r = sigma * -1.0 + radius;
            r * r - d2
        }
    }
}

/// Node times `t = S + τ T` of a phase that starts at `S` and lasts `T`.
fn node_time<D: DualNum<Primitive = f64> + Copy>(start: D, duration: D, tau: f64) -> D {
    start + duration * tau
}

/// The obstacle constraint on the segment between nodes `i` and `i + 1` of a phase.
///
/// Variables: `[C_i (3), C_{i+1} (3), T, S]` (phase duration and start time).
#[derive(Debug, Clone)]
pub struct SegmentConstraint {
    /// The obstacle's motion prediction and safety radius.
    pub obstacle: ObstacleModel,
    /// Safety radius used in this solve (the obstacle's `R`, relaxed when the start is inside).
    pub radius: f64,
    /// Normalized node times `τ_i`, `τ_{i+1}`.
    pub tau: [f64; 2],
    /// Gate sharpness δ.
    pub delta: f64,
    /// Guard ε.
    pub eps: f64,
    /// Which formulation.
    pub variant: ConstraintVariant,
}

impl SegmentConstraint {
    /// The value for node positions and times `v = [C_i, C_{i+1}, T, S]` and a radius.
    fn value<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D], shrink: Option<D>) -> D {
        let (duration, start) = (v[6], v[7]);
        let pi = self
            .obstacle
            .position_at(node_time(start, duration, self.tau[0]));
        let pj = self
            .obstacle
            .position_at(node_time(start, duration, self.tau[1]));
        let a = sub([v[0], v[1], v[2]], pi);
        let b = sub([v[3], v[4], v[5]], pj);
        segment_value(
            self.variant,
            a,
            b,
            self.radius,
            shrink,
            self.delta,
            self.eps,
        )
    }
}

impl Element<8> for SegmentConstraint {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 8]) -> D {
        self.value(v, None)
    }
}

/// The elastic form of [`SegmentConstraint`]: the safety radius is `R − σ`, where `σ ≥ 0` is
/// one more variable of the elastic NLP (the radius reduction, shared by every obstacle), so
/// that a problem without a collision-free plan still has a solution: the one that keeps the
/// largest common clearance.
///
/// Variables: `[C_i (3), C_{i+1} (3), T, S, σ]`.
#[derive(Debug, Clone)]
pub struct ElasticSegment(pub SegmentConstraint);

impl Element<9> for ElasticSegment {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 9]) -> D {
        self.0.value(&v[..8], Some(v[8]))
    }
}

/// The node constraint `R² − ‖C_i − p(t_i)‖² ≤ 0`: without it a corner node could sit inside a
/// sphere where the gated segment constraints are nearly inactive.
///
/// Variables: `[C_i (3), T, S]`.
#[derive(Debug, Clone)]
pub struct NodeConstraint {
    /// The obstacle's motion prediction and safety radius.
    pub obstacle: ObstacleModel,
    /// Safety radius used in this solve.
    pub radius: f64,
    /// Normalized node time `τ_i`.
    pub tau: f64,
}

impl NodeConstraint {
    fn value<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D], shrink: Option<D>) -> D {
        let p = self.obstacle.position_at(node_time(v[4], v[3], self.tau));
        let r = sub([v[0], v[1], v[2]], p);
        squared_gap(self.radius, shrink, dot(r, r))
    }
}

impl Element<5> for NodeConstraint {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 5]) -> D {
        self.value(v, None)
    }
}

/// The elastic form of [`NodeConstraint`], radius `R − σ` (see [`ElasticSegment`]).
///
/// Variables: `[C_i (3), T, S, σ]`.
#[derive(Debug, Clone)]
pub struct ElasticNode(pub NodeConstraint);

impl Element<6> for ElasticNode {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 6]) -> D {
        self.0.value(&v[..5], Some(v[5]))
    }
}

/// The regularization term of one node: `w q_i T ‖K (u_i − x_i)‖²`, the Clenshaw–Curtis
/// quadrature of `w ∫ ‖ẋ‖² dt`. Among the many minimum-time trajectories (only the bottleneck axis
/// is tight) it picks the one with the least kinetic effort, which makes the optimum unique.
///
/// Variables: `[T, u (3), x (3)]`.
#[derive(Debug, Clone)]
pub struct VelocityRegularization {
    /// `w q_i`: the weight times the quadrature weight of the node.
    pub weight: f64,
    /// The autopilot gains.
    pub gains: [f64; 3],
}

impl Element<7> for VelocityRegularization {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 7]) -> D {
        let mut sum = D::from(0.0);
        for a in 0..3 {
            let vel = (v[1 + a] - v[4 + a]) * self.gains[a];
            sum += vel * vel;
        }
        v[0] * sum * self.weight
    }
}
