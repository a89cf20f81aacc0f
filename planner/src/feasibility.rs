//! Telling a truly infeasible problem from a local failure of Ipopt.
//!
//! When the plain NLP fails, the planner asks two questions. Is there provably no way out: does
//! every trajectory that respects the velocity and position bounds enter some obstacle's
//! predicted sphere ([`infeasibility_proof`])? And how much must the radii shrink for a given
//! trajectory to clear every sphere ([`radius_shortfall`], the elastic re-solve's starting σ)?

use crate::cgl::Cgl;
use crate::obstacle::ObstacleModel;
use crate::transcription::{Layout, ProblemData};
use crate::vec3::norm;

/// How far ahead [`infeasibility_proof`] looks, seconds.
pub const PROOF_HORIZON_S: f64 = 10.0;

/// The time step of [`infeasibility_proof`]'s scan, seconds.
pub const PROOF_STEP_S: f64 = 0.01;

/// Evidence that no trajectory avoids the obstacles: at `t0 + after_s`, the box of every position
/// the UAV can reach by then lies inside the (effective) safety sphere of `obstacle`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InfeasibilityProof {
    /// The obstacle whose sphere swallows the reachable box.
    pub obstacle: usize,
    /// Seconds after the solve's start.
    pub after_s: f64,
}

/// A sufficient test of infeasibility of the continuous problem the NLP approximates.
///
/// The UAV's velocity lies in the velocity box, so after `τ` seconds its position lies in the
/// box `start + [v_L τ, v_U τ]`, intersected with the position box on every axis where the start
/// is inside it. A box lies inside a ball exactly when its eight corners do. If, at some `τ` of
/// the scan (every [`PROOF_STEP_S`] up to [`PROOF_HORIZON_S`]), the reachable box lies inside one
/// obstacle's predicted sphere of its effective radius, every trajectory collides and no solver
/// could have found a plan. `None` proves nothing: the problem may be feasible, or infeasible in
/// a way this test does not see (a box covered by several spheres together, say).
pub fn infeasibility_proof(data: &ProblemData) -> Option<InfeasibilityProof> {
    let radii = data.effective_radii();
    let (vl, vu) = data.velocity_box;
    let (pl, ph) = data.position_box;
    let steps = (PROOF_HORIZON_S / PROOF_STEP_S).round() as usize;
    for step in 1..=steps {
        let tau = step as f64 * PROOF_STEP_S;
        let reach = [0, 1, 2].map(|a| {
            let s = data.start[a];
            let (mut lo, mut hi) = (s + vl[a] * tau, s + vu[a] * tau);
            if (pl[a]..=ph[a]).contains(&s) {
                lo = lo.max(pl[a]);
                hi = hi.min(ph[a]);
            }
            (lo, hi)
        });
        for (k, (o, &r)) in data.obstacles.iter().zip(&radii).enumerate() {
            let p = o.position_at_f64(data.t0 + tau);
            // The farthest corner from the centre, axis by axis.
            let far2: f64 = (0..3)
                .map(|a| {
                    let (lo, hi) = reach[a];
                    (p[a] - lo).abs().max((hi - p[a]).abs()).powi(2)
                })
                .sum();
            if far2 < r * r {
                return Some(InfeasibilityProof {
                    obstacle: k,
                    after_s: tau,
                });
            }
        }
    }
    None
}

/// The smallest σ ≥ 0 for which the trajectory variables `x` (in `layout`) satisfy every obstacle
/// constraint with radii `radii − σ`: the largest `R_k − d` over the nodes (the pinned start node
/// aside) and over the straight segments between them, measured in the obstacle's frame as the
/// NLP's constraints are.
pub fn radius_shortfall(
    layout: &Layout,
    cgl: &Cgl,
    x: &[f64],
    obstacles: &[ObstacleModel],
    radii: &[f64],
) -> f64 {
    let mut worst: f64 = 0.0;
    for p in 0..layout.phases {
        let (t, s) = (x[layout.t(p)], x[layout.s(p)]);
        for (o, &r) in obstacles.iter().zip(radii) {
            // Node positions relative to the obstacle at the node times.
            let rel: Vec<[f64; 3]> = cgl
                .nodes()
                .iter()
                .enumerate()
                .map(|(i, tau)| {
                    let c = o.position_at_f64(s + tau * t);
                    [0, 1, 2].map(|a| x[layout.x(p, i, a)] - c[a])
                })
                .collect();
            for i in 0..rel.len() {
                if i > 0 || p > 0 {
                    worst = worst.max(r - norm(rel[i]));
                }
                if i + 1 < rel.len() {
                    let d = segment_distance(rel[i], rel[i + 1]);
                    // The segment from the pinned start may begin inside (radius shrunk then).
                    worst = worst.max(r - d);
                }
            }
        }
    }
    worst
}

/// Distance from the origin to the segment `a → b`.
fn segment_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    let s = if ee > 0.0 {
        (-(a[0] * e[0] + a[1] * e[1] + a[2] * e[2]) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm([a[0] + s * e[0], a[1] + s * e[1], a[2] + s * e[2]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::ConstraintVariant;
    use crate::obstacle::{ObstacleModel, Prediction};
    use crate::transcription::CostKind;

    fn data(start: [f64; 3], obstacle: ObstacleModel) -> ProblemData {
        ProblemData {
            start,
            t0: 0.0,
            goal: [1.5, 1.5, 0.75],
            waypoints: vec![],
            gains: [1.0; 3],
            position_box: ([-2.0, -2.0, 0.5], [2.0, 2.0, 1.0]),
            control_box: ([-2.0, -2.0, 0.5], [2.0, 2.0, 1.0]),
            velocity_box: ([-0.5; 3], [0.5; 3]),
            initial_speed: None,
            start_velocity: [0.0; 3],
            obstacles: vec![obstacle],
            delta: 0.05,
            eps: 1e-6,
            variant: ConstraintVariant::Segment,
            cost: CostKind::Time,
            regularization: 0.0,
        }
    }

    fn moving(position: [f64; 3], velocity: [f64; 3], radius: f64) -> ObstacleModel {
        ObstacleModel {
            position,
            radius,
            t_ref: 0.0,
            prediction: Prediction::ConstantVelocity { velocity },
        }
    }

    #[test]
    fn a_corner_pinned_uav_facing_a_fast_big_obstacle_is_proved_infeasible() {
        // Pinned in the corner (2, 2, 0.5) of the box, the UAV reaches at most the box
        // [2 − 0.5 τ, 2]² × [0.5, 0.5 + 0.5 τ] after τ seconds, while an obstacle of radius 1
        // comes at it along the diagonal at 2 m/s. The corners of that box are checked here,
        // by hand, at the time the proof names and one step before.
        let c0 = [0.2, 0.2, 0.75];
        let v = [2.0 / 2f64.sqrt(), 2.0 / 2f64.sqrt(), 0.0];
        let d = data([2.0, 2.0, 0.5], moving(c0, v, 1.0));
        let proof = infeasibility_proof(&d).expect("proved");
        // Independent check at the proof's time: every corner of the reachable box is inside.
        let tau = proof.after_s;
        let c = [c0[0] + v[0] * tau, c0[1] + v[1] * tau, 0.75];
        for x in [2.0 - 0.5 * tau, 2.0] {
            for y in [2.0 - 0.5 * tau, 2.0] {
                for z in [0.5, (0.5 + 0.5 * tau).min(1.0)] {
                    let dd = crate::vec3::dist([x, y, z], c);
                    assert!(dd < 1.0, "corner ({x}, {y}, {z}) at {dd} m");
                }
            }
        }
        // And one step earlier some corner was still outside (the scan stops at the first τ).
        let tau = tau - PROOF_STEP_S;
        let c = [c0[0] + v[0] * tau, c0[1] + v[1] * tau, 0.75];
        let far = ((2.0 - 0.5 * tau - c[0])
            .abs()
            .max((2.0 - c[0]).abs())
            .powi(2)
            * 2.0
            + (0.5f64 - c[2])
                .abs()
                .max(((0.5 + 0.5 * tau).min(1.0) - c[2]).abs())
                .powi(2))
        .sqrt();
        assert!(far >= 1.0, "{far}");
    }

    #[test]
    fn an_obstacle_the_uav_can_outrun_proves_nothing() {
        // The same obstacle at 0.3 m/s, slower than the UAV's 0.5 m/s per axis, far away.
        let v = [0.3 / 2f64.sqrt(), 0.3 / 2f64.sqrt(), 0.0];
        let d = data([-1.5, -1.5, 0.75], moving([0.0, 0.0, 0.75], v, 0.5));
        assert_eq!(infeasibility_proof(&d), None);
    }

    #[test]
    fn the_shortfall_is_the_deepest_cut_of_a_node_or_segment() {
        // Degree 2: nodes at τ = 0, 0.5, 1 (CGL on [0, 1]); a straight line through a static
        // sphere of radius 0.5 at the origin, passing 0.2 m from its centre: shortfall 0.3.
        let cgl = Cgl::with_degree(crate::cgl::Degree::new(2).expect("degree"));
        let layout = Layout {
            nodes: 3,
            phases: 1,
        };
        let mut x = vec![0.0; layout.num_variables()];
        for (i, px) in [-1.0, 0.3, 1.0].into_iter().enumerate() {
            x[layout.x(0, i, 0)] = px;
            x[layout.x(0, i, 1)] = 0.2;
        }
        x[layout.t(0)] = 1.0;
        let o = ObstacleModel {
            position: [0.0; 3],
            radius: 0.5,
            t_ref: 0.0,
            prediction: Prediction::Static,
        };
        let got = radius_shortfall(&layout, &cgl, &x, &[o], &[0.5]);
        assert!((got - 0.3).abs() < 1e-12, "{got}");
        // Clear of the sphere: no shortfall.
        for i in 0..3 {
            x[layout.x(0, i, 1)] = 0.8;
        }
        assert_eq!(radius_shortfall(&layout, &cgl, &x, &[o], &[0.5]), 0.0);
    }
}
