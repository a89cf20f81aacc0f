//! Benchmarks of the `autodiff` crate:
//!
//! * `element/segment7/{value,gradient,hessian}`: one 7-variable obstacle-segment element
//!   (the paper's tanh-gated distance to a moving obstacle) with `f64`, first-order and
//!   second-order duals;
//! * `full_eval/n=…`: one complete `f + g + ∇f + J + H` evaluation (through the `ipopt::Problem`
//!   methods, at a new point each time) of a synthetic problem of the planner's shape with about
//!   100, 200 and 400 variables;
//! * `tier/n=…/{values,first,second}`: the same problem, one tier at a time.
//!
//! Run with `cargo bench -p uavtraj-suite --bench autodiff` (add `-- --quick` for a fast pass).

use autodiff::math::tanh;
use autodiff::{
    element_gradient, element_hessian, element_value, DualNum, Element, Nlp, NlpBuilder, Target,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ipopt::Problem;
use std::hint::black_box;

/// The paper's obstacle-segment element over a moving obstacle: `C₀ = x[0..3]`, `C₁ = x[3..6]`,
/// `T = x[6]`, obstacle at `p + v τ_k T` at the two node times; `a = C₀ − p₀, b = C₁ − p₁,
/// e = b − a, s = −a·e/(e·e+ε²), d = √(|a + s e|² + ε²), Γ = tanh(s/δ) − tanh((s−1)/δ)`,
/// value `½ Γ (R − d)`.
#[derive(Clone)]
struct Segment {
    p: [f64; 3],
    v: [f64; 3],
    tau: [f64; 2],
    radius: f64,
    eps: f64,
    delta: f64,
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

/// `w · T · (u − x)` over `[T, u, x]` (the dynamics part of a collocation row).
#[derive(Clone)]
struct Bilinear {
    w: f64,
}
impl Element<3> for Bilinear {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 3]) -> D {
        x[0] * (x[1] - x[2]) * self.w
    }
}

/// `w · x²`.
#[derive(Clone)]
struct Square {
    w: f64,
}
impl Element<1> for Square {
    fn eval<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 1]) -> D {
        x[0] * x[0] * self.w
    }
}

fn segment(i: usize, nodes: usize) -> Segment {
    Segment {
        p: [1.0, 0.5 + 0.01 * i as f64, 0.2],
        v: [0.1, -0.05, 0.0],
        tau: [
            i as f64 / (nodes - 1) as f64,
            (i + 1) as f64 / (nodes - 1) as f64,
        ],
        radius: 0.8,
        eps: 1e-3,
        delta: 0.05,
    }
}

/// One phase with `nodes` nodes: positions and controls (3 each per node) and `T`, so
/// `n = 6 nodes + 1`. Collocation rows `D·x − ½T(u − x) = 0` (dense pseudo-random `D` as linear
/// terms, the bilinear part as elements), one segment constraint per segment, objective
/// `T + 0.01 Σ|u|²`.
fn planner_shaped(nodes: usize) -> Nlp {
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
    let segments = (0..nodes - 1)
        .map(|i| {
            let row = b.add_constraint(f64::NEG_INFINITY, 0.0);
            let vars = [
                pos(i, 0),
                pos(i, 1),
                pos(i, 2),
                pos(i + 1, 0),
                pos(i + 1, 1),
                pos(i + 1, 2),
                t,
            ];
            (segment(i, nodes), vars, Target::Constraint(row))
        })
        .collect();
    b.add_group(segments);
    b.add_linear(Target::Objective, t, 1.0);
    b.add_group(
        (0..3 * nodes)
            .map(|k| (Square { w: 0.01 }, [ctl(k / 3, k % 3)], Target::Objective))
            .collect(),
    );
    b.build().expect("the synthetic problem builds")
}

/// A straight line through the obstacle's neighbourhood, controls near the velocity.
fn point(nodes: usize, shift: f64) -> Vec<f64> {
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

fn bench_element(c: &mut Criterion) {
    const BATCH: usize = 64;
    let nodes = BATCH + 1;
    let elements: Vec<Segment> = (0..BATCH).map(|i| segment(i, nodes)).collect();
    let x = point(nodes, 0.2);
    let inputs: Vec<[f64; 7]> = (0..BATCH)
        .map(|i| {
            let mut v = [0.0; 7];
            v[..6].copy_from_slice(&x[3 * i..3 * i + 6]);
            v[6] = x[6 * nodes];
            v
        })
        .collect();
    let mut group = c.benchmark_group("element/segment7");
    group.throughput(Throughput::Elements(BATCH as u64));
    group.bench_function("value", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for (e, x) in elements.iter().zip(&inputs) {
                s += element_value(e, black_box(x));
            }
            s
        })
    });
    group.bench_function("gradient", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for (e, x) in elements.iter().zip(&inputs) {
                let (v, g) = element_gradient(e, black_box(x));
                s += v + g[6];
            }
            s
        })
    });
    group.bench_function("hessian", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for (e, x) in elements.iter().zip(&inputs) {
                let (v, g, h) = element_hessian(e, black_box(x));
                s += v + g[6] + h[6][0];
            }
            s
        })
    });
    group.finish();
}

struct Bufs {
    g: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    hess: Vec<f64>,
    lambda: Vec<f64>,
}

fn bench_full(c: &mut Criterion) {
    let mut full = c.benchmark_group("full_eval");
    let mut tiers = Vec::new();
    for nodes in [16, 33, 66] {
        let mut nlp = planner_shaped(nodes);
        let n = nlp.num_variables();
        let m = nlp.num_constraints();
        let points = [point(nodes, 0.0), point(nodes, 0.1)];
        let mut bufs = Bufs {
            g: vec![0.0; m],
            grad: vec![0.0; n],
            jac: vec![0.0; nlp.jacobian_nonzeros()],
            hess: vec![0.0; nlp.hessian_nonzeros()],
            lambda: (0..m).map(|i| (i as f64 * 0.37).sin()).collect(),
        };
        eprintln!(
            "n = {n}: m = {m}, Jacobian nonzeros {}, Hessian nonzeros {}, instances {}",
            bufs.jac.len(),
            bufs.hess.len(),
            nlp.num_instances()
        );
        let mut k = 0;
        full.bench_function(BenchmarkId::from_parameter(format!("n={n}")), |b| {
            b.iter(|| {
                k ^= 1;
                let x = &points[k];
                let f = nlp.objective(x, true).expect("f");
                nlp.constraints(x, false, &mut bufs.g).expect("g");
                nlp.objective_gradient(x, false, &mut bufs.grad)
                    .expect("grad");
                nlp.jacobian_values(x, false, &mut bufs.jac).expect("J");
                nlp.hessian_values(x, false, 1.0, &bufs.lambda, true, &mut bufs.hess)
                    .expect("H");
                f + bufs.hess[0]
            })
        });
        tiers.push((n, nlp, points, bufs));
    }
    full.finish();

    let mut group = c.benchmark_group("tier");
    for (n, nlp, points, bufs) in &mut tiers {
        let mut k = 0;
        group.bench_function(format!("n={n}/values"), |b| {
            b.iter(|| {
                k ^= 1;
                nlp.constraints(&points[k], true, &mut bufs.g).expect("g");
                bufs.g[0]
            })
        });
        group.bench_function(format!("n={n}/first"), |b| {
            b.iter(|| {
                k ^= 1;
                nlp.jacobian_values(&points[k], true, &mut bufs.jac)
                    .expect("J");
                bufs.jac[0]
            })
        });
        group.bench_function(format!("n={n}/second"), |b| {
            b.iter(|| {
                k ^= 1;
                nlp.hessian_values(&points[k], true, 1.0, &bufs.lambda, true, &mut bufs.hess)
                    .expect("H");
                bufs.hess[0]
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_element, bench_full);
criterion_main!(benches);
