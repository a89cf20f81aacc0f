//! The collision-avoidance constraints (paper §III-A, docs/design.md §3) and the other nonlinear
//! pieces of the transcription, each written once over any dual number so that the same code
//! yields values, exact gradients and exact Hessians.
//!
//! Every obstacle constraint is evaluated in the obstacle's frame: with the predicted obstacle
//! positions `p(t_i)`, `p(t_{i+1})` at the two node times, `a = C_i − p(t_i)` and
//! `b = C_{i+1} − p(t_{i+1})`. A static prediction gives exactly the paper's constraint.

use crate::obstacle::ObstacleModel;
use crate::vec3::{dot, sub};
use autodiff::{packed_index, Element};
use num_dual::{Dual2SVec64, DualNum};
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
///
/// The value depends on `a` and `b` only through `|a|²`, `a·b` and `|b|²` (it does not change
/// when the frame turns), and is computed from them by [`segment_value_of_products`].
pub fn segment_value<D: DualNum<Primitive = f64> + Copy>(
    variant: ConstraintVariant,
    a: [D; 3],
    b: [D; 3],
    radius: f64,
    shrink: Option<D>,
    delta: f64,
    eps: f64,
) -> D {
    let products = [dot(a, a), dot(a, b), dot(b, b)];
    segment_value_of_products(variant, products, radius, shrink, delta, eps)
}

/// [`segment_value`] from the products `[|a|², a·b, |b|²]`. With `e = b − a`: `a·e = a·b − |a|²`
/// and `|e|² = |a|² − 2 a·b + |b|²`; the projection of the obstacle (the frame's origin) on the
/// segment is `s = −a·e / (|e|² + ε²)`, guarded by `ε²` against a zero-length segment; and
/// `|a + s e|² = |a|² + 2 s a·e + s² |e|²`.
pub fn segment_value_of_products<D: DualNum<Primitive = f64> + Copy>(
    variant: ConstraintVariant,
    [aa, ab, bb]: [D; 3],
    radius: f64,
    shrink: Option<D>,
    delta: f64,
    eps: f64,
) -> D {
    let ae = ab - aa;
    let ee = aa - ab * 2.0 + bb;
    let s = -ae / (ee + eps * eps);
    let closest = |s: D| aa + s * ae * 2.0 + s * s * ee;
    match variant {
        ConstraintVariant::Paper => {
            let d = (closest(s) + eps * eps).sqrt();
            let gap = match shrink {
                None => d * -1.0 + radius,
                Some(sigma) => (sigma + d) * -1.0 + radius,
            };
            gate(s, delta) * gap * 0.5
        }
        ConstraintVariant::PaperSquared => {
            gate(s, delta) * squared_gap(radius, shrink, closest(s)) * 0.5
        }
        ConstraintVariant::Segment => {
            if s < 0.0 {
                squared_gap(radius, shrink, aa)
            } else if s > 1.0 {
                squared_gap(radius, shrink, bb)
            } else {
                squared_gap(radius, shrink, closest(s))
            }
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
    fn evaluate<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D], shrink: Option<D>) -> D {
        let [ti, tj] = self.node_times(v);
        let (pi, pj) = (self.obstacle.position_at(ti), self.obstacle.position_at(tj));
        self.of_centres(v, pi, pj, shrink)
    }

    /// [`SegmentConstraint::evaluate`] on `f64`, bitwise, with the centres from
    /// [`ObstacleModel::position_at_remembered`].
    fn plain(&self, v: &[f64], shrink: Option<f64>) -> f64 {
        let [ti, tj] = self.node_times(v);
        let o = &self.obstacle;
        let (pi, pj) = (o.position_at_remembered(ti), o.position_at_remembered(tj));
        self.of_centres(v, pi, pj, shrink)
    }

    /// The two node times `S + τ T` from `v = [.., T, S]`.
    fn node_times<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D]) -> [D; 2] {
        let (duration, start) = (v[6], v[7]);
        self.tau.map(|tau| node_time(start, duration, tau))
    }

    /// The value once the centres `p(t_i)`, `p(t_{i+1})` are known.
    fn of_centres<D: DualNum<Primitive = f64> + Copy>(
        &self,
        v: &[D],
        pi: [D; 3],
        pj: [D; 3],
        shrink: Option<D>,
    ) -> D {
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

impl SegmentConstraint {
    /// [`Element::second_order`] by the chain rule, in two steps.
    ///
    /// 1. The value is a function `f(P[, σ])` of the `KP` = 3 products `P = (|a|², a·b, |b|²)`
    ///    (see [`segment_value_of_products`]), and σ when elastic (`KP` = 4): `f` is
    ///    differentiated with `KP` dual directions, not 8 or 9.
    /// 2. `P` is quadratic in `y = (a, b)`, and `y` depends on the node positions linearly and on
    ///    `T` and `S` only through the two predicted centres `p(S + τ T)` (their time
    ///    derivatives from [`ObstacleModel::jet_at`]). With `J = ∂y/∂x = [I | D]`, `D` the two
    ///    columns `−p′ τ` and `−p′`:
    ///    `∇F = Jᵀ∇_y f` and `∇²F = Jᵀ ∇²_y f J + Σ_m ∂f/∂y_m ∇²y_m`, where `∇²y_m` is
    ///    `−p″_m [τ² τ; τ 1]` in the `(T, S)` block.
    ///
    /// Outer variables: `[C_i, C_{i+1}, T, S]`, then `σ` when elastic.
    // Index loops: the sums read as the formulas above.
    #[allow(clippy::needless_range_loop)]
    fn chained<const KP: usize>(&self, x: &[f64], grad: &mut [f64], hess: &mut [f64]) -> f64 {
        let elastic = KP == 4;
        let (duration, start) = (x[6], x[7]);
        // y = (a, b), and p′, p″ at the two node times.
        let mut y = [0.0; 6];
        let mut dp = [0.0; 6];
        let mut ddp = [0.0; 6];
        for (node, &tau) in self.tau.iter().enumerate() {
            let (p, v, acc) = self.obstacle.jet_at(start + duration * tau);
            for k in 0..3 {
                let m = 3 * node + k;
                y[m] = x[m] - p[k];
                dp[m] = v[k];
                ddp[m] = acc[k];
            }
        }
        // Step 1: f over the products (and σ).
        let (a, b) = ([y[0], y[1], y[2]], [y[3], y[4], y[5]]);
        let mut q = [dot(a, a), dot(a, b), dot(b, b), 0.0];
        if elastic {
            q[3] = x[8];
        } else if let Some(node) = self.outside_end(q) {
            return self.at_end(node, &y, &dp, &ddp, grad, hess);
        }
        let (_, fq, fqq) = match self.linear_in_products::<KP>(q) {
            Some(linear) => linear,
            None => {
                let qd: [Dual2SVec64<KP>; KP] =
                    std::array::from_fn(|j| Dual2SVec64::from_re(q[j]).derivative(j));
                let f = segment_value_of_products(
                    self.variant,
                    [qd[0], qd[1], qd[2]],
                    self.radius,
                    elastic.then(|| qd[KP - 1]),
                    self.delta,
                    self.eps,
                );
                let fq: [f64; KP] = f.v1.0.map_or([0.0; KP], |v| std::array::from_fn(|j| v[j]));
                let fqq: Option<[[f64; KP]; KP]> = f.v2.0.map(|v| {
                    std::array::from_fn(|i| std::array::from_fn(|j| v[(i.max(j), i.min(j))]))
                });
                (f.re, fq, fqq)
            }
        };
        // The value Ipopt sees is the values tier's ([`SegmentConstraint::plain`]), bit for bit:
        // with an eager Hessian the values at a new point come from this pass
        // (`autodiff::Nlp::set_eager_hessian`), and over the products the same number rounds
        // differently (one point in ten of the test below). `plain` reads the remembered sines;
        // only segments that project the obstacle inside, and elastic ones, come here.
        let value = self.plain(&x[..8], elastic.then(|| x[8]));
        let curved = fqq.is_some();
        let fqq = |i: usize, j: usize| fqq.map_or(0.0, |v| v[i][j]);
        // Step 2a: to y (and σ, as index 6). ∂P/∂y: |a|² → (2a, 0), a·b → (b, a), |b|² → (0, 2b).
        let dq = |j: usize, m: usize| -> f64 {
            match (j, m < 3) {
                (0, true) => 2.0 * y[m],
                (1, true) => y[m + 3],
                (1, false) => y[m - 3],
                (2, false) => 2.0 * y[m],
                _ => 0.0,
            }
        };
        let ky = if elastic { 7 } else { 6 };
        let mut gy = [0.0; 7];
        let mut hy = [[0.0; 7]; 7];
        for m in 0..6 {
            gy[m] = (0..3).map(|j| fq[j] * dq(j, m)).sum();
            for n in 0..=m {
                let mut v = 0.0;
                if curved {
                    for i in 0..3 {
                        for j in 0..3 {
                            v += fqq(i, j) * dq(i, m) * dq(j, n);
                        }
                    }
                }
                // The products' own curvature: 2 on |a|² and |b|², 1 between a_k and b_k.
                if m == n {
                    v += 2.0 * if m < 3 { fq[0] } else { fq[2] };
                } else if m == n + 3 {
                    v += fq[1];
                }
                hy[m][n] = v;
                hy[n][m] = v;
            }
            if elastic {
                let v = (0..3).map(|j| fqq(3, j) * dq(j, m)).sum();
                hy[6][m] = v;
                hy[m][6] = v;
            }
        }
        if elastic {
            gy[6] = fq[3];
            hy[6][6] = fqq(3, 3);
        }
        // Step 2b: to x. The outer index of y_m: a and b sit on C_i and C_{i+1}, σ after T, S.
        let out = |m: usize| if m < 6 { m } else { 8 };
        let tau = |m: usize| self.tau[m / 3];
        let d_t = |m: usize| if m < 6 { -dp[m] * tau(m) } else { 0.0 };
        let d_s = |m: usize| if m < 6 { -dp[m] } else { 0.0 };
        let mut full = [[0.0; 9]; 9];
        let (mut tt, mut st, mut ss) = (0.0, 0.0, 0.0);
        for m in 0..ky {
            for n in 0..=m {
                full[out(m)][out(n)] = hy[m][n];
            }
            let (mut ht, mut hs) = (0.0, 0.0);
            for n in 0..6 {
                ht += hy[m][n] * d_t(n);
                hs += hy[m][n] * d_s(n);
            }
            full[out(m).max(6)][out(m).min(6)] = ht;
            full[out(m).max(7)][out(m).min(7)] = hs;
            if m < 6 {
                let curvature = -gy[m] * ddp[m];
                tt += d_t(m) * ht + curvature * tau(m) * tau(m);
                st += d_s(m) * ht + curvature * tau(m);
                ss += d_s(m) * hs + curvature;
            }
        }
        full[6][6] = tt;
        full[7][6] = st;
        full[7][7] = ss;
        for m in 0..ky {
            grad[out(m)] = gy[m];
        }
        grad[6] = (0..6).map(|m| gy[m] * d_t(m)).sum();
        grad[7] = (0..6).map(|m| gy[m] * d_s(m)).sum();
        for r in 0..ky + 2 {
            for c in 0..=r {
                hess[packed_index(r, c)] = full[r][c];
            }
        }
        value
    }

    /// Which end of the segment is closest to the obstacle when its projection falls outside
    /// the segment (`s < 0`: node 0, `s > 1`: node 1), for the `Segment` variant; the same test
    /// on the same rounding as [`segment_value_of_products`]. `None` otherwise.
    fn outside_end(&self, q: [f64; 4]) -> Option<usize> {
        if self.variant != ConstraintVariant::Segment {
            return None;
        }
        let [aa, ab, bb, _] = q;
        let ae = ab - aa;
        let ee = aa - ab * 2.0 + bb;
        let s = -ae / (ee + self.eps * self.eps);
        if s < 0.0 {
            Some(0)
        } else if s > 1.0 {
            Some(1)
        } else {
            None
        }
    }

    /// [`Element::second_order`] of the plain `Segment` variant where the closest point is the
    /// end `node`: there the constraint is `R² − |r|²` with `r = C − p(S + τ T)` of that node
    /// alone, the node constraint's closed form ([`NodeConstraint`]) on the end's variables, and
    /// every other entry is zero. 2553 of the 2752 segment evaluations counted in
    /// [`SegmentConstraint::linear_in_products`] are of this kind.
    fn at_end(
        &self,
        node: usize,
        y: &[f64; 6],
        dp: &[f64; 6],
        ddp: &[f64; 6],
        grad: &mut [f64],
        hess: &mut [f64],
    ) -> f64 {
        let o = 3 * node;
        let tau = self.tau[node];
        let r = [y[o], y[o + 1], y[o + 2]];
        let v = [dp[o], dp[o + 1], dp[o + 2]];
        let acc = [ddp[o], ddp[o + 1], ddp[o + 2]];
        let r_dp = dot(r, v);
        let q = dot(r, acc) - dot(v, v);
        grad.fill(0.0);
        hess.fill(0.0);
        for k in 0..3 {
            grad[o + k] = -2.0 * r[k];
            hess[packed_index(o + k, o + k)] = -2.0;
            hess[packed_index(6, o + k)] = 2.0 * v[k] * tau;
            hess[packed_index(7, o + k)] = 2.0 * v[k];
        }
        grad[6] = 2.0 * tau * r_dp;
        grad[7] = 2.0 * r_dp;
        hess[packed_index(6, 6)] = 2.0 * q * tau * tau;
        hess[packed_index(7, 6)] = 2.0 * q * tau;
        hess[packed_index(7, 7)] = 2.0 * q;
        // `dot(r, r)` is `|a|²` or `|b|²` on the same rounding: the value of the generic path.
        -dot(r, r) + self.radius * self.radius
    }

    /// The segment constraint where the obstacle's projection falls outside the segment
    /// (`s < 0` or `s > 1`, the same test on the same rounding as [`segment_value_of_products`]):
    /// there it is `ρ² − |a|²` or `ρ² − |b|²`, linear in the products, so value, `∂f/∂P` and
    /// `∂²f/∂P²` (`None`: zero, except `∂²/∂σ² = 2` when elastic) need no dual numbers. Only the
    /// segments beside an obstacle project it inside: 199 of the 2752 segment evaluations of the
    /// 21 solves of `cargo run -p planner --example receding -- 16 segment linear=builtin`
    /// (counted with a temporary print, 2026-12-24). `None` for the other variants and for the
    /// segments that project it inside. The plain NLP's segments take [`SegmentConstraint::at_end`]
    /// before this; the elastic ones come here.
    #[allow(clippy::type_complexity)]
    fn linear_in_products<const KP: usize>(
        &self,
        q: [f64; 4],
    ) -> Option<(f64, [f64; KP], Option<[[f64; KP]; KP]>)> {
        if self.variant != ConstraintVariant::Segment {
            return None;
        }
        let [aa, ab, bb, sigma] = q;
        let ae = ab - aa;
        let ee = aa - ab * 2.0 + bb;
        let s = -ae / (ee + self.eps * self.eps);
        let (d2, slot) = if s < 0.0 {
            (aa, 0)
        } else if s > 1.0 {
            (bb, 2)
        } else {
            return None;
        };
        let mut fq = [0.0; KP];
        fq[slot] = -1.0;
        if KP == 4 {
            // (R − σ)² − d²: ∂/∂σ = −2 (R − σ), ∂²/∂σ² = 2.
            let r = -sigma + self.radius;
            fq[KP - 1] = -2.0 * r;
            let mut fqq = [[0.0; KP]; KP];
            fqq[KP - 1][KP - 1] = 2.0;
            Some((r * r - d2, fq, Some(fqq)))
        } else {
            Some((-d2 + self.radius * self.radius, fq, None))
        }
    }
}

impl Element<8> for SegmentConstraint {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 8]) -> D {
        self.evaluate(v, None)
    }

    fn value(&self, v: &[f64; 8]) -> f64 {
        self.plain(v, None)
    }

    fn second_order(&self, x: &[f64; 8], grad: &mut [f64; 8], hess: &mut [f64]) -> f64 {
        self.chained::<3>(x, grad, hess)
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
        self.0.evaluate(&v[..8], Some(v[8]))
    }

    fn value(&self, v: &[f64; 9]) -> f64 {
        self.0.plain(&v[..8], Some(v[8]))
    }

    fn second_order(&self, x: &[f64; 9], grad: &mut [f64; 9], hess: &mut [f64]) -> f64 {
        self.0.chained::<4>(x, grad, hess)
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
    fn evaluate<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D], shrink: Option<D>) -> D {
        let p = self.obstacle.position_at(node_time(v[4], v[3], self.tau));
        Self::of_centre(v, p, self.radius, shrink)
    }

    /// [`NodeConstraint::evaluate`] on `f64`, bitwise, with the centre from
    /// [`ObstacleModel::position_at_remembered`].
    fn plain(&self, v: &[f64], shrink: Option<f64>) -> f64 {
        let p = self
            .obstacle
            .position_at_remembered(node_time(v[4], v[3], self.tau));
        Self::of_centre(v, p, self.radius, shrink)
    }

    fn of_centre<D: DualNum<Primitive = f64> + Copy>(
        v: &[D],
        p: [D; 3],
        radius: f64,
        shrink: Option<D>,
    ) -> D {
        let r = sub([v[0], v[1], v[2]], p);
        squared_gap(radius, shrink, dot(r, r))
    }
}

impl NodeConstraint {
    /// [`Element::second_order`] in closed form. With `r = C − p(t)`, `t = S + τ T` and the
    /// radius `ρ = R` (or `R − σ`): `f = ρ² − |r|²`, `∂f/∂C = −2r`, `∂f/∂T = 2τ r·p′`,
    /// `∂f/∂S = 2 r·p′`, `∂f/∂σ = −2ρ`; `∂²f/∂C² = −2I`, `∂²f/∂C∂(T, S) = 2p′ (τ, 1)`,
    /// `∂²f/∂(T, S)² = 2 (r·p″ − |p′|²) [τ² τ; τ 1]`, `∂²f/∂σ² = 2`.
    /// Outer variables: `[C_i, T, S]`, then `σ` when `elastic`.
    fn closed_form(&self, x: &[f64], elastic: bool, grad: &mut [f64], hess: &mut [f64]) -> f64 {
        let tau = self.tau;
        let (p, dp, ddp) = self.obstacle.jet_at(x[4] + x[3] * tau);
        let r = [0, 1, 2].map(|k| x[k] - p[k]);
        let rho = if elastic {
            self.radius - x[5]
        } else {
            self.radius
        };
        let r_dp = dot(r, dp);
        let q = dot(r, ddp) - dot(dp, dp);
        hess.fill(0.0);
        for k in 0..3 {
            grad[k] = -2.0 * r[k];
            hess[packed_index(k, k)] = -2.0;
            hess[packed_index(3, k)] = 2.0 * dp[k] * tau;
            hess[packed_index(4, k)] = 2.0 * dp[k];
        }
        grad[3] = 2.0 * tau * r_dp;
        grad[4] = 2.0 * r_dp;
        hess[packed_index(3, 3)] = 2.0 * q * tau * tau;
        hess[packed_index(4, 3)] = 2.0 * q * tau;
        hess[packed_index(4, 4)] = 2.0 * q;
        if elastic {
            grad[5] = -2.0 * rho;
            hess[packed_index(5, 5)] = 2.0;
        }
        rho * rho - dot(r, r)
    }
}

/// The node constraint's Hessian over `[C (3), T, S]` (see [`NodeConstraint::closed_form`]):
/// `∂²f/∂C² = −2I`, so the three off-diagonal entries of the `C` block are zero.
fn node_hessian_is_zero(a: usize, b: usize) -> bool {
    a < 3 && b < a
}

impl Element<5> for NodeConstraint {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 5]) -> D {
        self.evaluate(v, None)
    }

    fn value(&self, v: &[f64; 5]) -> f64 {
        self.plain(v, None)
    }

    fn hessian_is_zero(a: usize, b: usize) -> bool {
        node_hessian_is_zero(a, b)
    }

    fn second_order(&self, x: &[f64; 5], grad: &mut [f64; 5], hess: &mut [f64]) -> f64 {
        self.closed_form(x, false, grad, hess)
    }
}

/// The elastic form of [`NodeConstraint`], radius `R − σ` (see [`ElasticSegment`]).
///
/// Variables: `[C_i (3), T, S, σ]`.
#[derive(Debug, Clone)]
pub struct ElasticNode(pub NodeConstraint);

impl Element<6> for ElasticNode {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, v: &[D; 6]) -> D {
        self.0.evaluate(&v[..5], Some(v[5]))
    }

    fn value(&self, v: &[f64; 6]) -> f64 {
        self.0.plain(&v[..5], Some(v[5]))
    }

    /// σ (index 5) enters only through `(R − σ)²`: its row is zero but for `∂²f/∂σ² = 2`.
    fn hessian_is_zero(a: usize, b: usize) -> bool {
        if a == 5 {
            b != 5
        } else {
            node_hessian_is_zero(a, b)
        }
    }

    fn second_order(&self, x: &[f64; 6], grad: &mut [f64; 6], hess: &mut [f64]) -> f64 {
        self.0.closed_form(x, true, grad, hess)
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

    /// Over `[T, u (3), x (3)]` only `(u_a, T)`, `(x_a, T)`, `(u_a, u_a)`, `(x_a, x_a)` and
    /// `(x_a, u_a)` are not zero (see [`Element::second_order`] below): `∂²f/∂T² = 0` and no
    /// entry couples two axes.
    fn hessian_is_zero(a: usize, b: usize) -> bool {
        let axis = |k: usize| (k - 1) % 3;
        b == 0 && a == 0 || b > 0 && axis(a) != axis(b)
    }

    /// Closed form: with `d_a = u_a − x_a`, `k_a = K_a²` and `Σ = Σ_a k_a d_a²`, `f = w T Σ`,
    /// `∂f/∂T = w Σ`, `∂f/∂u_a = −∂f/∂x_a = 2 w T k_a d_a`; `∂²f/∂T∂u_a = −∂²f/∂T∂x_a =
    /// 2 w k_a d_a`, `∂²f/∂u_a² = ∂²f/∂x_a² = −∂²f/∂u_a∂x_a = 2 w T k_a`, `∂²f/∂T² = 0`.
    fn second_order(&self, v: &[f64; 7], grad: &mut [f64; 7], hess: &mut [f64]) -> f64 {
        let (w, t) = (self.weight, v[0]);
        hess.fill(0.0);
        let mut sum = 0.0;
        // The value on `eval`'s rounding (`(K d)²`, not `K² d²`): with an eager Hessian the
        // values at a new point come from this pass (`autodiff::Nlp::set_eager_hessian`).
        let mut value_sum = 0.0;
        for a in 0..3 {
            let k = self.gains[a] * self.gains[a];
            let d = v[1 + a] - v[4 + a];
            sum += k * d * d;
            let vel = d * self.gains[a];
            value_sum += vel * vel;
            grad[1 + a] = 2.0 * w * t * k * d;
            grad[4 + a] = -grad[1 + a];
            hess[packed_index(1 + a, 0)] = 2.0 * w * k * d;
            hess[packed_index(4 + a, 0)] = -2.0 * w * k * d;
            hess[packed_index(1 + a, 1 + a)] = 2.0 * w * t * k;
            hess[packed_index(4 + a, 4 + a)] = 2.0 * w * t * k;
            hess[packed_index(4 + a, 1 + a)] = -2.0 * w * t * k;
        }
        grad[0] = w * sum;
        t * value_sum * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::{sample_predictions, Prediction};
    use autodiff::{dual_second_order, packed_len};

    /// A small deterministic generator of uniform numbers in `[lo, hi)`.
    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    fn segment(variant: ConstraintVariant, prediction: Prediction) -> SegmentConstraint {
        SegmentConstraint {
            obstacle: ObstacleModel {
                position: [0.1, -0.2, 0.75],
                radius: 0.5,
                prediction,
                t_ref: 0.3,
            },
            radius: 0.53,
            tau: [0.25, 0.4],
            delta: 0.05,
            eps: 1e-6,
            variant,
        }
    }

    /// The largest difference between two derivative arrays, relative to the reference's size.
    fn worst(got: &[f64], want: &[f64]) -> f64 {
        got.iter()
            .zip(want)
            .map(|(g, w)| (g - w).abs() / w.abs().max(1.0))
            .fold(0.0, f64::max)
    }

    /// Asserts that `e`'s [`Element::second_order`] agrees with [`dual_second_order`] at `x`: the
    /// value to `tol_value`, gradient and Hessian to `tol`, relative to their size. Returns the
    /// value and the reference's packed Hessian.
    fn agrees<E: Element<K> + std::fmt::Debug, const K: usize>(
        e: &E,
        x: &[f64; K],
        tol_value: f64,
        tol: f64,
    ) -> (f64, Vec<f64>) {
        // NaN-filled, so that an entry the override forgets to write fails.
        let (mut g, mut h) = ([0.0; K], vec![f64::NAN; packed_len(K)]);
        let (mut gd, mut hd) = ([0.0; K], vec![0.0; packed_len(K)]);
        let v = e.second_order(x, &mut g, &mut h);
        let vd = dual_second_order(e, x, &mut gd, &mut hd);
        // The values tier's override is the generic code's number, bitwise; twice, so that the
        // second call reads the remembered sines. The second order's value is that number too
        // (the values at a new point come from the second-order pass); against the full dual
        // evaluation it agrees to `tol_value` only, since `eval` on `f64` and on second-order
        // duals round differently (for the segment, by up to 2.8e-15 relative over the points
        // of the test below; the node constraint and the regularization not at all).
        for _ in 0..2 {
            assert_eq!(e.value(x).to_bits(), e.eval(x).to_bits(), "{e:?} at {x:?}");
        }
        assert_eq!(v.to_bits(), e.value(x).to_bits(), "{e:?} at {x:?}");
        assert!(
            (v - vd).abs() <= tol_value * vd.abs().max(1.0),
            "{e:?}: {v} {vd}"
        );
        assert!(worst(&g, &gd) < tol, "{e:?} at {x:?}: {g:?} {gd:?}");
        assert!(
            !h.iter().any(|v| v.is_nan()) && worst(&h, &hd) < tol,
            "{e:?}: {h:?} {hd:?}"
        );
        (v, hd)
    }

    /// The chain-rule second order of the segment element (plain and elastic) agrees with the
    /// full `Dual2SVec64` evaluation of the same `eval`, for every variant and prediction, at
    /// points whose projection falls before, on and after the segment.
    #[test]
    fn the_chain_rule_hessian_of_a_segment_is_the_dual_numbers_one() {
        let predictions = sample_predictions(1.3);
        let variants = [
            ConstraintVariant::Paper,
            ConstraintVariant::PaperSquared,
            ConstraintVariant::Segment,
        ];
        let mut rng = Lcg(7);
        let mut largest_time_curvature: f64 = 0.0;
        for prediction in predictions {
            for variant in variants {
                let e = segment(variant, prediction);
                for _ in 0..200 {
                    let mut x = [0.0; 9];
                    for v in x.iter_mut().take(6) {
                        *v = rng.uniform(-1.0, 1.0);
                    }
                    x[2] += 0.75;
                    x[5] += 0.75;
                    x[6] = rng.uniform(0.5, 8.0);
                    x[7] = rng.uniform(-1.0, 3.0);
                    x[8] = rng.uniform(0.0, 0.3);
                    let plain: [f64; 8] = std::array::from_fn(|k| x[k]);
                    let (v, hd) = agrees(&e, &plain, 1e-14, 1e-10);
                    if variant == ConstraintVariant::Segment {
                        // Against the closest point of the segment, found directly.
                        let t = [0, 1].map(|j| x[7] + x[6] * e.tau[j]);
                        let p = t.map(|t| e.obstacle.position_at_f64(t));
                        let a = [0, 1, 2].map(|k| x[k] - p[0][k]);
                        let b = [0, 1, 2].map(|k| x[3 + k] - p[1][k]);
                        let d = [0, 1, 2].map(|k| b[k] - a[k]);
                        let s = (-dot(a, d) / dot(d, d)).clamp(0.0, 1.0);
                        let c = [0, 1, 2].map(|k| a[k] + s * d[k]);
                        let want = e.radius * e.radius - dot(c, c);
                        assert!((v - want).abs() < 1e-12, "{v} {want}");
                    }
                    // ∂²/∂T² (packed (6, 6)): nonzero only through p′ and p″.
                    largest_time_curvature = largest_time_curvature.max(hd[27].abs());

                    agrees(&ElasticSegment(e.clone()), &x, 1e-14, 1e-10);
                }
            }
        }
        // The comparison covers the time block: it is not zero everywhere.
        assert!(largest_time_curvature > 1e-2, "{largest_time_curvature}");
    }

    /// The closed-form second orders of the node constraint (plain and elastic, every
    /// prediction) and of the velocity regularization agree with the full `Dual2SVec64`
    /// evaluation of the same `eval`.
    #[test]
    fn the_closed_form_hessians_are_the_dual_numbers_ones() {
        let mut rng = Lcg(11);
        for prediction in sample_predictions(-0.9) {
            let node = NodeConstraint {
                obstacle: segment(ConstraintVariant::Segment, prediction).obstacle,
                radius: 0.53,
                tau: 0.35,
            };
            for _ in 0..200 {
                let x: [f64; 6] = std::array::from_fn(|k| match k {
                    3 => rng.uniform(0.5, 8.0),
                    4 => rng.uniform(-1.0, 3.0),
                    5 => rng.uniform(0.0, 0.3),
                    _ => rng.uniform(-1.0, 1.0),
                });
                let plain: [f64; 5] = std::array::from_fn(|k| x[k]);
                agrees(&node, &plain, 0.0, 1e-12);
                agrees(&ElasticNode(node.clone()), &x, 0.0, 1e-12);
            }
        }
        let reg = VelocityRegularization {
            weight: 0.37,
            gains: [1.0, 0.8, 1.7],
        };
        for _ in 0..200 {
            let x: [f64; 7] = std::array::from_fn(|k| {
                if k == 0 {
                    rng.uniform(0.5, 8.0)
                } else {
                    rng.uniform(-2.0, 2.0)
                }
            });
            agrees(&reg, &x, 0.0, 1e-13);
        }
    }

    /// 300 points, coordinate `k` uniform in `range(k)`.
    fn random_points<const K: usize>(
        rng: &mut Lcg,
        range: impl Fn(usize) -> (f64, f64),
    ) -> Vec<[f64; K]> {
        (0..300)
            .map(|_| {
                std::array::from_fn(|k| {
                    let (lo, hi) = range(k);
                    rng.uniform(lo, hi)
                })
            })
            .collect()
    }

    /// The first `L` coordinates of each point.
    fn leading<const K: usize, const L: usize>(points: &[[f64; K]]) -> Vec<[f64; L]> {
        points
            .iter()
            .map(|x| std::array::from_fn(|k| x[k]))
            .collect()
    }

    /// Counts the points of `points` where `e`'s [`Element::second_order`] value is not the
    /// values tier's [`Element::value`] bit for bit (each point twice, so that the second
    /// evaluation reads the remembered sines).
    fn value_mismatches<E: Element<K>, const K: usize>(e: &E, points: &[[f64; K]]) -> usize {
        let (mut g, mut h) = ([0.0; K], vec![0.0; packed_len(K)]);
        let mut bad = 0;
        for x in points {
            for _ in 0..2 {
                let second = e.second_order(x, &mut g, &mut h);
                bad += usize::from(second.to_bits() != e.value(x).to_bits());
            }
        }
        bad
    }

    /// Asserts [`value_mismatches`] zero for a plain element on the leading `K` coordinates of
    /// the points and for its elastic form on all `KE`; returns the number of points checked.
    fn plain_and_elastic<A, B, const K: usize, const KE: usize>(
        plain: &A,
        elastic: &B,
        points: &[[f64; KE]],
    ) -> usize
    where
        A: Element<K> + std::fmt::Debug,
        B: Element<KE> + std::fmt::Debug,
    {
        assert_eq!(value_mismatches(plain, &leading(points)), 0, "{plain:?}");
        assert_eq!(value_mismatches(elastic, points), 0, "{elastic:?}");
        2 * points.len()
    }

    /// An NLP whose values are asked for at a new point may take them from the second-order pass
    /// (`autodiff::Nlp::set_eager_hessian`), so every element's second-order value must be the
    /// values tier's number bit for bit: the two passes then give Ipopt the same `f` and `g`.
    /// Checked for every element of the planner's NLPs, every variant and prediction (a turn
    /// below `TURN_RATE_EPSILON` too), at points whose obstacle projection falls before, on and
    /// after a segment, and against an independent number: the node constraint's value from
    /// the distance computed here.
    #[test]
    fn every_second_order_value_is_the_values_tiers_bit_for_bit() {
        let mut rng = Lcg(23);
        let mut predictions = sample_predictions(1.3).to_vec();
        predictions.push(Prediction::ConstantTurnRate {
            velocity: [0.4, 0.3, 0.02],
            turn_rate: 1e-12,
        });
        let mut checked = 0;
        for prediction in predictions {
            for variant in [
                ConstraintVariant::Paper,
                ConstraintVariant::PaperSquared,
                ConstraintVariant::Segment,
            ] {
                let e = segment(variant, prediction);
                let points: Vec<[f64; 9]> = random_points(&mut rng, |k| match k {
                    2 | 5 => (-0.25, 1.75),
                    6 => (0.5, 8.0),
                    7 => (-1.0, 3.0),
                    8 => (0.0, 0.3),
                    _ => (-1.0, 1.0),
                });
                checked += plain_and_elastic::<_, _, 8, 9>(&e, &ElasticSegment(e.clone()), &points);
            }
            let node = NodeConstraint {
                obstacle: segment(ConstraintVariant::Segment, prediction).obstacle,
                radius: 0.53,
                tau: 0.35,
            };
            let points: Vec<[f64; 6]> = random_points(&mut rng, |k| match k {
                3 => (0.5, 8.0),
                4 => (-1.0, 3.0),
                5 => (0.0, 0.3),
                _ => (-1.0, 1.0),
            });
            checked += plain_and_elastic::<_, _, 5, 6>(&node, &ElasticNode(node.clone()), &points);
            let plain: Vec<[f64; 5]> = leading(&points);
            for x in &plain {
                let c = node.obstacle.position_at_f64(x[4] + x[3] * node.tau);
                let d: f64 = (0..3).map(|k| (x[k] - c[k]).powi(2)).sum();
                let want = 0.53 * 0.53 - d;
                assert!((node.value(x) - want).abs() <= 1e-12, "{x:?}");
            }
        }
        let reg = VelocityRegularization {
            weight: 0.37,
            gains: [1.0, 0.8, 1.7],
        };
        let dynamics = crate::collocation::CollocationDynamics { gain: 1.3 };
        let points: Vec<[f64; 7]> =
            random_points(&mut rng, |k| if k == 0 { (0.5, 8.0) } else { (-2.0, 2.0) });
        assert_eq!(value_mismatches(&reg, &points), 0, "{reg:?}");
        let three: Vec<[f64; 3]> = leading(&points);
        assert_eq!(value_mismatches(&dynamics, &three), 0, "{dynamics:?}");
        checked += 2 * points.len();
        assert_eq!(checked, 4 * (3 * 2 + 2) * 300 + 2 * 300);
    }
}
