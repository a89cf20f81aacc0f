//! Problems shared by the integration tests: HS071 written as elements, closed-form elements, and
//! a small problem of the planner's shape with the paper's obstacle-segment element.
#![allow(dead_code)]

use autodiff::math::tanh;
use autodiff::{DualNum, Element, GroupId, Nlp, NlpBuilder, Target};

/// HS071's objective `x₀x₃(x₀+x₁+x₂) + x₂` as one 4-variable element.
#[derive(Clone)]
pub struct Hs071Objective;
impl Element<4> for Hs071Objective {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 4]) -> D {
        x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
    }
}

/// `x₀x₁x₂x₃`.
#[derive(Clone)]
pub struct Product4;
impl Element<4> for Product4 {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 4]) -> D {
        x[0] * x[1] * x[2] * x[3]
    }
}

/// `w · x²`.
#[derive(Clone)]
pub struct Square {
    pub w: f64,
}
impl Element<1> for Square {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 1]) -> D {
        x[0] * x[0] * self.w
    }
}

/// `x₀ x₁ x₂`.
#[derive(Clone)]
pub struct Product3;
impl Element<3> for Product3 {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 3]) -> D {
        x[0] * x[1] * x[2]
    }
}

/// HS071 with the objective as one element, `x₁x₂x₃x₄ ≥ 25` as an element and `Σxᵢ² = 40` as
/// four 1-variable elements.
pub fn hs071_elements() -> Nlp {
    let mut b = NlpBuilder::new(4);
    b.set_variable_bounds(vec![1.0; 4], vec![5.0; 4]);
    b.set_initial_point(vec![1.0, 5.0, 5.0, 1.0]);
    let r0 = b.add_constraint(25.0, f64::INFINITY);
    let r1 = b.add_constraint(40.0, 40.0);
    b.add_group(vec![(Hs071Objective, [0, 1, 2, 3], Target::Objective)]);
    b.add_group(vec![(Product4, [0, 1, 2, 3], Target::Constraint(r0))]);
    b.add_group(
        (0..4)
            .map(|i| (Square { w: 1.0 }, [i], Target::Constraint(r1)))
            .collect(),
    );
    b.build().expect("HS071 builds")
}

/// `x₀x₃(x₀+x₁+x₂)` (the nonlinear part of HS071's objective).
#[derive(Clone)]
pub struct Hs071ObjectiveNonlinear;
impl Element<4> for Hs071ObjectiveNonlinear {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 4]) -> D {
        x[0] * x[3] * (x[0] + x[1] + x[2])
    }
}

/// HS071 again, mixing in linear terms and constants: the objective's `+ x₂` is a linear term,
/// and `Σxᵢ² = 40` is written as `Σxᵢ² − 40 + 40`, each half a constant.
pub fn hs071_mixed() -> Nlp {
    let mut b = NlpBuilder::new(4);
    b.set_variable_bounds(vec![1.0; 4], vec![5.0; 4]);
    b.set_initial_point(vec![1.0, 5.0, 5.0, 1.0]);
    let r0 = b.add_constraint(25.0, f64::INFINITY);
    let r1 = b.add_constraint(40.0, 40.0);
    b.add_group(vec![(
        Hs071ObjectiveNonlinear,
        [0, 1, 2, 3],
        Target::Objective,
    )]);
    b.add_linear(Target::Objective, 2, 1.0);
    b.add_group(vec![(Product4, [0, 1, 2, 3], Target::Constraint(r0))]);
    b.add_group(
        (0..4)
            .map(|i| (Square { w: 1.0 }, [i], Target::Constraint(r1)))
            .collect(),
    );
    b.add_constant(Target::Constraint(r1), -40.0);
    b.add_constant(Target::Constraint(r1), 40.0);
    b.build().expect("HS071 builds")
}

/// The paper's obstacle-segment element over a moving obstacle: with `C₀ = x[0..3]`,
/// `C₁ = x[3..6]`, `T = x[6]` and the obstacle at `p + v τ_k T` at the two node times,
/// `a = C₀ − p₀, b = C₁ − p₁, e = b − a, s = −a·e/(e·e+ε²), d = √(|a + s e|² + ε²),
/// Γ = tanh(s/δ) − tanh((s−1)/δ)`, value `½ Γ (R − d)`.
#[derive(Clone, Debug)]
pub struct Segment {
    pub p: [f64; 3],
    pub v: [f64; 3],
    pub tau: [f64; 2],
    pub radius: f64,
    pub eps: f64,
    pub delta: f64,
}

impl Element<7> for Segment {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 7]) -> D {
        let t = x[6];
        let a: [D; 3] = std::array::from_fn(|k| x[k] - (t * (self.v[k] * self.tau[0]) + self.p[k]));
        let b: [D; 3] =
            std::array::from_fn(|k| x[3 + k] - (t * (self.v[k] * self.tau[1]) + self.p[k]));
        let e: [D; 3] = std::array::from_fn(|k| b[k] - a[k]);
        let dot = |u: &[D; 3], w: &[D; 3]| u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
        let eps2 = self.eps * self.eps;
        let s = -dot(&a, &e) / (dot(&e, &e) + eps2);
        let c: [D; 3] = std::array::from_fn(|k| a[k] + e[k] * s);
        let d = (dot(&c, &c) + eps2).sqrt();
        let gate = tanh(s / self.delta) - tanh((s - 1.0) / self.delta);
        gate * (-d + self.radius) * 0.5
    }
}

/// `w · T · (u − x)` over `[T, u, x]`.
#[derive(Clone)]
pub struct Bilinear {
    pub w: f64,
}
impl Element<3> for Bilinear {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 3]) -> D {
        x[0] * (x[1] - x[2]) * self.w
    }
}

/// A problem of the planner's shape with `nodes` nodes: positions `x` (3 per node), controls `u`
/// (3 per node) and the time `T`; collocation rows `D·x − ½T(u − x) = 0` with a dense
/// pseudo-random `D`; one obstacle-segment constraint `≤ 0` per segment; objective
/// `T + 0.01 Σ|u|²`.
pub struct PlannerShaped {
    pub nlp: Nlp,
    pub segments: GroupId<Segment, 7>,
}

pub fn planner_shaped(nodes: usize) -> PlannerShaped {
    let n = 6 * nodes + 1;
    let pos = |i: usize, a: usize| 3 * i + a;
    let ctl = |i: usize, a: usize| 3 * nodes + 3 * i + a;
    let t = n - 1;
    let mut b = NlpBuilder::new(n);
    let mut bilinear = Vec::new();
    for i in 0..nodes {
        for a in 0..3 {
            let row = b.add_constraint(0.0, 0.0);
            for j in 0..nodes {
                let d = ((i * 31 + j * 17 + a * 7) as f64 * 0.7).sin();
                b.add_linear(Target::Constraint(row), pos(j, a), d);
            }
            bilinear.push((
                Bilinear { w: -0.5 },
                [t, ctl(i, a), pos(i, a)],
                Target::Constraint(row),
            ));
        }
    }
    b.add_group(bilinear);
    let mut segments = Vec::new();
    for i in 0..nodes - 1 {
        let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
        let seg = Segment {
            p: [1.0, 0.5 + 0.01 * i as f64, 0.2],
            v: [0.1, -0.05, 0.0],
            tau: [
                i as f64 / (nodes - 1) as f64,
                (i + 1) as f64 / (nodes - 1) as f64,
            ],
            radius: 0.8,
            eps: 1e-3,
            delta: 0.05,
        };
        segments.push((
            seg,
            [
                pos(i, 0),
                pos(i, 1),
                pos(i, 2),
                pos(i + 1, 0),
                pos(i + 1, 1),
                pos(i + 1, 2),
                t,
            ],
            Target::Constraint(row),
        ));
    }
    let segments = b.add_group(segments);
    b.add_linear(Target::Objective, t, 1.0);
    b.add_group(
        (0..3 * nodes)
            .map(|k| (Square { w: 0.01 }, [ctl(k / 3, k % 3)], Target::Objective))
            .collect(),
    );
    let mut lower = vec![f64::NEG_INFINITY; n];
    let mut upper = vec![f64::INFINITY; n];
    lower[t] = 0.1;
    upper[t] = 100.0;
    b.set_variable_bounds(lower, upper);
    b.set_initial_point(planner_point(nodes, 0.0));
    PlannerShaped {
        nlp: b.build().expect("planner-shaped problem builds"),
        segments,
    }
}

/// A point of the planner-shaped problem: a straight line from (0,0,0) to (2,1,0.5) through the
/// obstacle's neighbourhood, controls near the velocity, `T = 5 + shift`.
pub fn planner_point(nodes: usize, shift: f64) -> Vec<f64> {
    let mut x = vec![0.0; 6 * nodes + 1];
    let end = [2.0, 1.0, 0.5];
    for i in 0..nodes {
        let s = i as f64 / (nodes - 1) as f64;
        for a in 0..3 {
            x[3 * i + a] = end[a] * s + 0.05 * ((i + a) as f64 + shift).sin();
            x[3 * nodes + 3 * i + a] = end[a] / 5.0 + 0.02 * ((2 * i + a) as f64 - shift).cos();
        }
    }
    x[6 * nodes] = 5.0 + shift;
    x
}
