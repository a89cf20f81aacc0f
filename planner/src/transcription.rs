//! The Chebyshev pseudospectral transcription (Fahroo & Ross 2002; paper §II-C,
//! docs/design.md §2) of the minimum-time problem into an NLP of the `autodiff` crate.
//!
//! Variables, phase by phase (one phase per leg between waypoints):
//! `x_0..x_N` (3 each), `u_0..u_N` (3 each), the phase duration `T_p` and its start time `S_p`.
//! `S_0` is pinned to the solve's start time and `S_{p+1} = S_p + T_p` is a linear row; it lets a
//! moving obstacle's prediction be evaluated at the right time in every phase with elements of a
//! fixed size.
//!
//! Rows, phase by phase: collocation `Σ_j D_ij x_j − T K (u_i − x_i) = 0` per node and axis
//! (linear part + a bilinear element), velocity bounds `v_L ≤ K (u_i − x_i) ≤ v_U` (linear), then
//! per obstacle the segment constraints of every segment and the node constraints of every node
//! (nonlinear elements), then the phase-chaining rows.

use crate::cgl::Cgl;
use crate::collocation;
use crate::constraints::ConstraintVariant;
use crate::constraints::{
    ElasticNode, ElasticSegment, NodeConstraint, SegmentConstraint, VelocityRegularization,
};
use crate::guess::{initial_guess, lift_off_common_plane, Sphere};
use crate::obstacle::ObstacleModel;
use crate::plan::Trajectory;
use crate::vec3::dist;
use crate::PlanError;
use autodiff::{GroupId, Nlp, NlpBuilder, Target};
use serde::{Deserialize, Serialize};

/// The cost of the NLP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CostKind {
    /// The paper's pure minimum time `Σ T_p` (`"time"`).
    Time,
    /// Minimum time plus `regularization` times a smoothness term (`"regularized"`), which makes
    /// the optimum unique (docs/design.md §1).
    Regularized,
}
toml_names!(CostKind { Time => "time", Regularized => "regularized" });

/// An obstacle whose sphere holds the start is planned with this fraction of the start's
/// distance from its centre as its radius ([`ProblemData::effective_radii`]).
pub const START_INSIDE_SHRINK: f64 = 0.99;

/// Shortest phase duration the NLP allows, seconds (T = 0 makes the collocation degenerate).
pub const MIN_PHASE_DURATION: f64 = 1e-2;
/// Longest phase duration the NLP allows, seconds.
pub const MAX_PHASE_DURATION: f64 = 1e4;

/// How far the escape form may grow every radius, metres: the clearance it maximizes counts up
/// to this much (beyond it every escape is as good as any other).
pub const ESCAPE_MAX_GAIN_M: f64 = 0.5;

/// Weight of the velocity regularization in the escape form's cost (at least; a scenario's own
/// regularization weight counts if larger): among the escapes of equal clearance, the calmest.
pub const ESCAPE_REGULARIZATION: f64 = 1.0;

/// Everything one solve of the transcribed problem depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemData {
    /// Measured UAV position at the solve's start (pinned, exempt from the position box).
    pub start: [f64; 3],
    /// Time of the solve's start, seconds (the obstacle predictions use the same clock).
    pub t0: f64,
    /// The goal.
    pub goal: [f64; 3],
    /// Waypoints visited in order before the goal (one phase per leg).
    pub waypoints: Vec<[f64; 3]>,
    /// Autopilot gains `K`.
    pub gains: [f64; 3],
    /// Position box.
    pub position_box: ([f64; 3], [f64; 3]),
    /// Control box.
    pub control_box: ([f64; 3], [f64; 3]),
    /// Velocity box.
    pub velocity_box: ([f64; 3], [f64; 3]),
    /// Optional per-axis bound on `|ẋ(t_0) − start_velocity|` (within the velocity box).
    pub initial_speed: Option<[f64; 3]>,
    /// Measured UAV velocity at the solve's start: the centre of the `initial_speed` bound (no
    /// effect without it). Zero: the bound is on the initial speed `|ẋ(t_0)|`.
    pub start_velocity: [f64; 3],
    /// Obstacles with their predictions.
    pub obstacles: Vec<ObstacleModel>,
    /// Gate sharpness δ.
    pub delta: f64,
    /// Guard ε.
    pub eps: f64,
    /// Obstacle constraint formulation.
    pub variant: ConstraintVariant,
    /// Cost.
    pub cost: CostKind,
    /// Weight of the velocity regularization (with `CostKind::Regularized`).
    pub regularization: f64,
}

impl ProblemData {
    /// Number of phases (legs).
    pub fn phases(&self) -> usize {
        self.waypoints.len() + 1
    }

    /// Leg end points: start, waypoints…, goal.
    pub fn leg_points(&self) -> Vec<[f64; 3]> {
        let mut pts = Vec::with_capacity(self.waypoints.len() + 2);
        pts.push(self.start);
        pts.extend_from_slice(&self.waypoints);
        pts.push(self.goal);
        pts
    }

    /// The safety radius each obstacle gets in this solve: its own, unless the start already lies
    /// inside it (a real UAV can be pushed in by noise or a late plan); then it is shrunk to 99 %
    /// of the current separation so that the problem stays feasible and the plan leads out.
    ///
    /// An obstacle the start lies inside gets [`START_INSIDE_SHRINK`] times the start's distance.
    pub fn effective_radii(&self) -> Vec<f64> {
        self.obstacles
            .iter()
            .map(|o| {
                let p = o.position_at_f64(self.t0);
                let d = dist(self.start, p);
                if d < o.radius {
                    START_INSIDE_SHRINK * d
                } else {
                    o.radius
                }
            })
            .collect()
    }
}

/// Where each variable of the NLP lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Nodes per phase (N + 1).
    pub nodes: usize,
    /// Number of phases.
    pub phases: usize,
}

impl Layout {
    /// Variables per phase.
    pub fn phase_len(&self) -> usize {
        6 * self.nodes + 2
    }
    /// Total number of variables.
    pub fn num_variables(&self) -> usize {
        self.phases * self.phase_len()
    }
    /// Index of axis `a` of the position at node `i` of phase `p`.
    pub fn x(&self, p: usize, i: usize, a: usize) -> usize {
        p * self.phase_len() + 3 * i + a
    }
    /// Index of axis `a` of the control at node `i` of phase `p`.
    pub fn u(&self, p: usize, i: usize, a: usize) -> usize {
        p * self.phase_len() + 3 * self.nodes + 3 * i + a
    }
    /// Index of the duration `T_p`.
    pub fn t(&self, p: usize) -> usize {
        p * self.phase_len() + 6 * self.nodes
    }
    /// Index of the start time `S_p`.
    pub fn s(&self, p: usize) -> usize {
        p * self.phase_len() + 6 * self.nodes + 1
    }
}

/// The obstacle elements of a transcription: hard (the paper's NLP) or elastic (radius `R − σ`).
#[derive(Debug, Clone, Copy)]
enum ObstacleGroups {
    Hard {
        segments: GroupId<SegmentConstraint, 8>,
        nodes: GroupId<NodeConstraint, 5>,
    },
    Elastic {
        segments: GroupId<ElasticSegment, 9>,
        nodes: GroupId<ElasticNode, 6>,
    },
}

/// The transcribed NLP, created once and updated in place between re-solves: its structure and
/// sizes never change (the paper's point about the smooth constraint).
///
/// The elastic form ([`Transcription::elastic`]) has one more variable, the radius reduction
/// `σ ∈ [0, min R]` shared by every obstacle constraint (radius `R − σ`), and the cost
/// `J + ρ σ`. It always has a collision-free-looking solution, and with `ρ` large it is the
/// plan with the largest common clearance, the fastest among those; `σ = 0` at its optimum means
/// the plain NLP is feasible there.
#[derive(Debug, Clone)]
pub struct Transcription {
    /// Variable layout.
    pub layout: Layout,
    /// Nodes, differentiation matrix, quadrature.
    pub cgl: Cgl,
    nlp: Nlp,
    groups: ObstacleGroups,
    /// Index of σ in the elastic form.
    sigma: Option<usize>,
    /// The escape form's fixed duration, seconds.
    escape: Option<f64>,
    /// Index of the obstacle each segment element belongs to (same order as the group).
    segment_obstacle: Vec<usize>,
    /// Index of the obstacle each node element belongs to.
    node_obstacle: Vec<usize>,
    /// Velocity rows of node 0 of phase 0 (the initial-speed bound tightens them).
    first_velocity_rows: [usize; 3],
    num_obstacles: usize,
    variant: ConstraintVariant,
    /// Start cold solves from `u = x + ẋ/K` instead of the paper's `u = x`.
    pub consistent_controls: bool,
    /// Lift a fresh guess off the horizontal plane it shares with every obstacle centre
    /// ([`crate::guess::lift_off_common_plane`]; [`SolverConfig::lift_guess`](crate::SolverConfig::lift_guess)).
    pub lift_guess: bool,
}

impl Transcription {
    /// Transcribes `data` with `N = nodes − 1`.
    pub fn new(cgl: Cgl, data: &ProblemData) -> Result<Self, PlanError> {
        Self::build(cgl, data, None, None)
    }

    /// The elastic form of the transcription of `data` (see [`Transcription`]): obstacle radii
    /// `R − σ` with `σ` one more variable, the last, and `weight · σ` added to the cost
    /// (seconds per metre).
    pub fn elastic(cgl: Cgl, data: &ProblemData, weight: f64) -> Result<Self, PlanError> {
        if !(weight.is_finite() && weight > 0.0) {
            return Err(PlanError::invalid(
                "elastic weight",
                format!("must be > 0, got {weight}"),
            ));
        }
        Self::build(cgl, data, Some(weight), None)
    }

    /// The escape form of the transcription of `data`: the elastic form over a fixed `horizon`
    /// (seconds) with the end point free and `σ` allowed down to −[`ESCAPE_MAX_GAIN_M`], so that
    /// it maximizes the smallest clearance over the horizon (`−σ`, metres) rather than reaching
    /// the goal; the calmest such plan, by a small velocity regularization. `data` must have a
    /// single leg (no waypoints): an escape goes nowhere in particular.
    pub fn escape(
        cgl: Cgl,
        data: &ProblemData,
        weight: f64,
        horizon: f64,
    ) -> Result<Self, PlanError> {
        if !(weight.is_finite() && weight > 0.0) {
            return Err(PlanError::invalid(
                "escape weight",
                format!("must be > 0, got {weight}"),
            ));
        }
        if !(MIN_PHASE_DURATION..=MAX_PHASE_DURATION).contains(&horizon) {
            return Err(PlanError::invalid(
                "escape horizon",
                format!("must be in [{MIN_PHASE_DURATION}, {MAX_PHASE_DURATION}] s, got {horizon}"),
            ));
        }
        if !data.waypoints.is_empty() {
            return Err(PlanError::StructureChanged(
                "the escape form has a single leg: no waypoints".into(),
            ));
        }
        Self::build(cgl, data, Some(weight), Some(horizon))
    }

    fn build(
        cgl: Cgl,
        data: &ProblemData,
        elastic: Option<f64>,
        escape: Option<f64>,
    ) -> Result<Self, PlanError> {
        let layout = Layout {
            nodes: cgl.degree() + 1,
            phases: data.phases(),
        };
        let nn = layout.nodes;
        let sigma = elastic.map(|_| layout.num_variables());
        let mut b = NlpBuilder::new(layout.num_variables() + usize::from(elastic.is_some()));
        let radii = data.effective_radii();
        let mut segs = Vec::new();
        let mut seg_obs = Vec::new();
        let mut node_elems = Vec::new();
        let mut node_obs = Vec::new();
        let mut first_velocity_rows = [0; 3];
        let mut collocation = Vec::new();
        let mut regularization = Vec::new();
        let quadrature = cgl.quadrature_weights().to_vec();

        for p in 0..layout.phases {
            collocation.extend(collocation::add_rows(
                &mut b,
                &cgl,
                data.gains,
                |i, a| layout.x(p, i, a),
                |i, a| layout.u(p, i, a),
                layout.t(p),
            ));
            // Velocity box: v_L ≤ K (u_i − x_i) ≤ v_U.
            for i in 0..nn {
                let rows = [0, 1, 2].map(|a| {
                    let row = b.add_constraint(data.velocity_box.0[a], data.velocity_box.1[a]);
                    b.add_linear(Target::Constraint(row), layout.u(p, i, a), data.gains[a]);
                    b.add_linear(Target::Constraint(row), layout.x(p, i, a), -data.gains[a]);
                    row
                });
                if p == 0 && i == 0 {
                    first_velocity_rows = rows;
                }
            }
            // Obstacles.
            for (k, obstacle) in data.obstacles.iter().enumerate() {
                // The escape form leaves out the segment from the pinned start: its clearance
                // is what it is, and with the radii grown it would make σ the start's own.
                let first_segment = usize::from(escape.is_some() && p == 0);
                for i in first_segment..nn - 1 {
                    let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
                    let x = |n: usize, a: usize| layout.x(p, n, a);
                    segs.push((
                        SegmentConstraint {
                            obstacle: *obstacle,
                            radius: radii[k],
                            tau: [cgl.nodes()[i], cgl.nodes()[i + 1]],
                            delta: data.delta,
                            eps: data.eps,
                            variant: data.variant,
                        },
                        [
                            x(i, 0),
                            x(i, 1),
                            x(i, 2),
                            x(i + 1, 0),
                            x(i + 1, 1),
                            x(i + 1, 2),
                            layout.t(p),
                            layout.s(p),
                        ],
                        Target::Constraint(row),
                    ));
                    seg_obs.push(k);
                }
                // The pinned start node is the measured state: a constraint on it could only be
                // infeasible, never useful.
                let first = usize::from(p == 0);
                for i in first..nn {
                    let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
                    node_elems.push((
                        NodeConstraint {
                            obstacle: *obstacle,
                            radius: radii[k],
                            tau: cgl.nodes()[i],
                        },
                        [
                            layout.x(p, i, 0),
                            layout.x(p, i, 1),
                            layout.x(p, i, 2),
                            layout.t(p),
                            layout.s(p),
                        ],
                        Target::Constraint(row),
                    ));
                    node_obs.push(k);
                }
            }
            // Phase chaining: S_{p+1} − S_p − T_p = 0.
            if p + 1 < layout.phases {
                let row = b.add_constraint(0.0, 0.0);
                b.add_linear(Target::Constraint(row), layout.s(p + 1), 1.0);
                b.add_linear(Target::Constraint(row), layout.s(p), -1.0);
                b.add_linear(Target::Constraint(row), layout.t(p), -1.0);
            }
            // Cost: Σ T_p (+ regularization).
            b.add_linear(Target::Objective, layout.t(p), 1.0);
            let weight = match (escape, data.cost) {
                (Some(_), CostKind::Regularized) => data.regularization.max(ESCAPE_REGULARIZATION),
                (Some(_), CostKind::Time) => ESCAPE_REGULARIZATION,
                (None, CostKind::Regularized) => data.regularization,
                (None, CostKind::Time) => 0.0,
            };
            if weight > 0.0 {
                for (i, q) in quadrature.iter().enumerate() {
                    let idx = [
                        layout.t(p),
                        layout.u(p, i, 0),
                        layout.u(p, i, 1),
                        layout.u(p, i, 2),
                        layout.x(p, i, 0),
                        layout.x(p, i, 1),
                        layout.x(p, i, 2),
                    ];
                    regularization.push((
                        VelocityRegularization {
                            weight: weight * q,
                            gains: data.gains,
                        },
                        idx,
                        Target::Objective,
                    ));
                }
            }
        }
        b.add_group(collocation);
        if !regularization.is_empty() {
            b.add_group(regularization);
        }
        let groups = match (elastic, sigma) {
            (Some(weight), Some(sv)) => {
                b.add_linear(Target::Objective, sv, weight);
                let segs = segs
                    .into_iter()
                    .map(|(e, v, t)| {
                        let mut w = [0; 9];
                        w[..8].copy_from_slice(&v);
                        w[8] = sv;
                        (ElasticSegment(e), w, t)
                    })
                    .collect();
                let nodes = node_elems
                    .into_iter()
                    .map(|(e, v, t)| {
                        let mut w = [0; 6];
                        w[..5].copy_from_slice(&v);
                        w[5] = sv;
                        (ElasticNode(e), w, t)
                    })
                    .collect();
                ObstacleGroups::Elastic {
                    segments: b.add_group(segs),
                    nodes: b.add_group(nodes),
                }
            }
            _ => ObstacleGroups::Hard {
                segments: b.add_group(segs),
                nodes: b.add_group(node_elems),
            },
        };
        let mut nlp = b
            .build()
            .map_err(|e| PlanError::Internal(format!("NLP assembly failed: {e}")))?;
        // Every element of this NLP has a closed-form second order, so a gradient
        // request computes the Hessian tier in the same pass (see `Nlp::set_eager_hessian`).
        nlp.set_eager_hessian(true);
        let mut t = Self {
            layout,
            cgl,
            nlp,
            groups,
            sigma,
            escape,
            segment_obstacle: seg_obs,
            node_obstacle: node_obs,
            first_velocity_rows,
            num_obstacles: data.obstacles.len(),
            variant: data.variant,
            consistent_controls: true,
            lift_guess: true,
        };
        t.update(data)?;
        Ok(t)
    }

    /// Updates bounds and obstacle predictions for a new solve. The structure (phases, nodes,
    /// number of obstacles, constraint variant) must be the one the transcription was built with.
    pub fn update(&mut self, data: &ProblemData) -> Result<(), PlanError> {
        if data.phases() != self.layout.phases || data.obstacles.len() != self.num_obstacles {
            return Err(PlanError::StructureChanged(format!(
                "built for {} phases and {} obstacles, got {} and {}",
                self.layout.phases,
                self.num_obstacles,
                data.phases(),
                data.obstacles.len()
            )));
        }
        if data.variant != self.variant {
            return Err(PlanError::StructureChanged(
                "the constraint variant cannot change".into(),
            ));
        }
        let l = self.layout;
        let nn = l.nodes;
        let legs = data.leg_points();
        {
            let (lo, hi) = self.nlp.variable_bounds_mut();
            for p in 0..l.phases {
                for i in 0..nn {
                    for a in 0..3 {
                        let (xi, ui) = (l.x(p, i, a), l.u(p, i, a));
                        lo[xi] = data.position_box.0[a];
                        hi[xi] = data.position_box.1[a];
                        lo[ui] = data.control_box.0[a];
                        hi[ui] = data.control_box.1[a];
                    }
                }
                // Leg end points are pinned (the start to the measured state, box or not).
                for (a, (&from, &to)) in legs[p].iter().zip(&legs[p + 1]).enumerate() {
                    let (first, last) = (l.x(p, 0, a), l.x(p, nn - 1, a));
                    lo[first] = from;
                    hi[first] = from;
                    lo[last] = to;
                    hi[last] = to;
                }
                lo[l.t(p)] = MIN_PHASE_DURATION;
                hi[l.t(p)] = MAX_PHASE_DURATION;
                lo[l.s(p)] = if p == 0 { data.t0 } else { f64::NEG_INFINITY };
                hi[l.s(p)] = if p == 0 { data.t0 } else { f64::INFINITY };
            }
            if let Some(horizon) = self.escape {
                // One leg of fixed duration whose end may lie anywhere in the box.
                for a in 0..3 {
                    let last = l.x(0, nn - 1, a);
                    lo[last] = data.position_box.0[a];
                    hi[last] = data.position_box.1[a];
                }
                lo[l.t(0)] = horizon;
                hi[l.t(0)] = horizon;
            }
        }
        {
            let (lo, hi) = self.nlp.constraint_bounds_mut();
            for (a, &row) in self.first_velocity_rows.iter().enumerate() {
                let (mut vl, mut vu) = (data.velocity_box.0[a], data.velocity_box.1[a]);
                if let Some(s) = data.initial_speed {
                    vl = vl.max(data.start_velocity[a] - s[a]);
                    vu = vu.min(data.start_velocity[a] + s[a]);
                }
                lo[row] = vl;
                hi[row] = vu;
            }
        }
        let radii = data.effective_radii();
        let segment = |e: &mut SegmentConstraint, k: usize| {
            e.obstacle = data.obstacles[k];
            e.radius = radii[k];
            e.delta = data.delta;
            e.eps = data.eps;
        };
        let node = |e: &mut NodeConstraint, k: usize| {
            e.obstacle = data.obstacles[k];
            e.radius = radii[k];
        };
        let (so, no) = (&self.segment_obstacle, &self.node_obstacle);
        match self.groups {
            ObstacleGroups::Hard { segments, nodes } => {
                for (e, &k) in self.nlp.group_mut(segments).iter_mut().zip(so) {
                    segment(e, k);
                }
                for (e, &k) in self.nlp.group_mut(nodes).iter_mut().zip(no) {
                    node(e, k);
                }
            }
            ObstacleGroups::Elastic { segments, nodes } => {
                for (e, &k) in self.nlp.group_mut(segments).iter_mut().zip(so) {
                    segment(&mut e.0, k);
                }
                for (e, &k) in self.nlp.group_mut(nodes).iter_mut().zip(no) {
                    node(&mut e.0, k);
                }
            }
        }
        if let Some(sv) = self.sigma {
            // σ may shrink every radius down to zero, never below (a negative radius would
            // make the squared constraints grow again).
            let smallest = radii.iter().copied().fold(f64::INFINITY, f64::min);
            let (lo, hi) = self.nlp.variable_bounds_mut();
            lo[sv] = if self.escape.is_some() {
                -ESCAPE_MAX_GAIN_M
            } else {
                0.0
            };
            hi[sv] = if smallest.is_finite() { smallest } else { 0.0 };
        }
        Ok(())
    }

    /// Index of the radius reduction σ in the elastic form, `None` in the plain one.
    pub fn sigma_index(&self) -> Option<usize> {
        self.sigma
    }

    /// The escape form's fixed duration (seconds), `None` in the other forms.
    pub fn escape_horizon(&self) -> Option<f64> {
        self.escape
    }

    /// A starting point for the escape form: the trajectory `position`/`control` (of time)
    /// sampled on the nodes of `[t0, t0 + horizon]`, the start node pinned to the measured start.
    /// `σ` (the last variable) is left to the caller. `None` in the other forms.
    pub fn sampled_guess(
        &self,
        data: &ProblemData,
        position: impl Fn(f64) -> [f64; 3],
        control: impl Fn(f64) -> [f64; 3],
    ) -> Option<Vec<f64>> {
        let horizon = self.escape?;
        let l = self.layout;
        let mut x = vec![0.0; l.num_variables()];
        for (i, tau) in self.cgl.nodes().iter().enumerate() {
            let t = data.t0 + tau * horizon;
            let (p, u) = if i == 0 {
                (data.start, control(t))
            } else {
                (position(t), control(t))
            };
            for a in 0..3 {
                x[l.x(0, i, a)] = p[a].clamp(data.position_box.0[a], data.position_box.1[a]);
                x[l.u(0, i, a)] = u[a].clamp(data.control_box.0[a], data.control_box.1[a]);
            }
        }
        for a in 0..3 {
            x[l.x(0, 0, a)] = data.start[a];
        }
        x[l.t(0)] = horizon;
        x[l.s(0)] = data.t0;
        Some(x)
    }

    /// A starting point of this (plain) form from `trajectory`, a plan of the same problem at
    /// another degree (the coarse start, [`SolverConfig::coarse_degree`](crate::SolverConfig::coarse_degree)):
    /// each phase's polynomials evaluated on this degree's nodes, clamped to the position and
    /// control boxes, the same durations and start times, node 0 the start. `None` for the
    /// elastic and escape forms, or when the phase counts differ.
    pub fn resampled_guess(&self, data: &ProblemData, trajectory: &Trajectory) -> Option<Vec<f64>> {
        if self.sigma.is_some() || self.escape.is_some() || trajectory.phases.len() != data.phases()
        {
            return None;
        }
        let l = self.layout;
        let mut x = vec![0.0; l.num_variables()];
        for (p, phase) in trajectory.phases.iter().enumerate() {
            for (i, &tau) in self.cgl.nodes().iter().enumerate() {
                let xp = trajectory.cgl.interpolate3(&phase.x, tau);
                let up = trajectory.cgl.interpolate3(&phase.u, tau);
                for a in 0..3 {
                    x[l.x(p, i, a)] = xp[a].clamp(data.position_box.0[a], data.position_box.1[a]);
                    x[l.u(p, i, a)] = up[a].clamp(data.control_box.0[a], data.control_box.1[a]);
                }
            }
            x[l.t(p)] = phase.duration;
            x[l.s(p)] = phase.start_time;
        }
        for a in 0..3 {
            x[l.x(0, 0, a)] = data.start[a];
        }
        Some(x)
    }

    /// A fresh initial guess (docs/design.md §4) written into the NLP's starting point; returns
    /// it.
    pub fn fresh_guess(&mut self, data: &ProblemData) -> Vec<f64> {
        let l = self.layout;
        let radii = data.effective_radii();
        let spheres: Vec<Sphere> = data
            .obstacles
            .iter()
            .zip(&radii)
            .map(|(o, &r)| Sphere {
                center: o.position_at_f64(data.t0),
                radius: r,
            })
            .collect();
        let v_max = [0, 1, 2].map(|a| {
            data.velocity_box.0[a]
                .abs()
                .min(data.velocity_box.1[a].abs())
                .max(1e-3)
        });
        let legs = data.leg_points();
        let mut x = vec![0.0; l.num_variables()];
        let mut s = data.t0;
        for p in 0..l.phases {
            let mut g = initial_guess(&self.cgl, legs[p], legs[p + 1], v_max, &spheres, 0.05);
            if self.lift_guess {
                let z = (data.position_box.0[2], data.position_box.1[2]);
                lift_off_common_plane(&mut g.x, self.cgl.nodes(), &spheres, z);
            }
            let t = g.t.clamp(MIN_PHASE_DURATION, MAX_PHASE_DURATION);
            for a in 0..3 {
                let xa: Vec<f64> = g.x.iter().map(|p| p[a]).collect();
                // u = x + ẋ/K with ẋ = D x / T: the guess then satisfies the collocation rows
                // (docs/design.md §4 starts from u = x; this consistent u saves Ipopt a dozen
                // iterations).
                let dx = self.cgl.derivative_values(&xa);
                for i in 0..l.nodes {
                    x[l.x(p, i, a)] = xa[i];
                    let u = collocation::consistent_control(xa[i], dx[i], t, data.gains[a]);
                    x[l.u(p, i, a)] = if self.consistent_controls {
                        u.clamp(data.control_box.0[a], data.control_box.1[a])
                    } else {
                        g.u[i][a]
                    };
                }
            }
            x[l.t(p)] = t;
            x[l.s(p)] = s;
            s += t;
        }
        // The elastic form has σ after the trajectory variables; the caller sets it.
        self.nlp.initial_point_mut()[..x.len()].copy_from_slice(&x);
        x
    }

    /// The NLP, for solving.
    pub fn nlp_mut(&mut self) -> &mut Nlp {
        &mut self.nlp
    }

    /// The NLP.
    pub fn nlp(&self) -> &Nlp {
        &self.nlp
    }
}
