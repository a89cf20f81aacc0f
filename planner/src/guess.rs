//! The initial guess of one phase (paper §III-A, last paragraph; docs/design.md §4 steps 1–4).
//!
//! 1. [`straight_line`]: the nodes on the straight line from start to goal, `u_i = x_i`, and
//!    `T` the straight-line time at the per-axis speed bound;
//! 2. [`push_nodes_out`]: every interior node inside a sphere moves radially out of it;
//! 3. [`push_segments_out`]: every segment whose projection point (of a sphere's centre) lies on the
//!    segment and inside the sphere moves perpendicularly out;
//! 4. [`shorten`]: where the direct line between two guess points clears every sphere, the points
//!    between them are put on it.
//!
//! [`initial_guess`] runs all four. The spheres are static snapshots; for moving obstacles the caller
//! chooses the time of the snapshot. The end points `x[0]` and `x[N]` are boundary conditions and
//! are never moved.
//!
//! All functions take a relative `margin ≥ 0`: a point is "inside" a sphere of radius `R` when it is
//! closer than `R (1 + margin)` to the centre, and is moved to exactly that distance (e.g.
//! `margin = 0.05` keeps 5 % of `R` clear). Negative or NaN margins are treated as 0.

use crate::cgl::{self, Cgl};
use crate::vec3::{add, dot, lerp, norm, scale, sub};

/// Shortest duration (s) a guess ever gets, so that `T > 0` even for coincident end points.
pub const MIN_DURATION: f64 = 1e-3;

/// Speed bounds below this (m/s), or NaN, are raised to it when computing durations.
pub const MIN_SPEED: f64 = 1e-6;

/// How many sweeps [`push_nodes_out`] and [`push_segments_out`] make at most, and how many rounds
/// of both [`initial_guess`] makes at most, before giving up (overlapping spheres can make the
/// rules fight; the result is then the best effort).
pub const MAX_PASSES: usize = 32;

/// A static sphere to keep out of: centre (m) and radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre (m).
    pub center: [f64; 3],
    /// Radius (m), typically the obstacle's safety radius `R`.
    pub radius: f64,
}

/// An initial guess of one phase: `N + 1` states and controls at the CGL nodes and a duration.
#[derive(Debug, Clone, PartialEq)]
pub struct Guess {
    /// Positions at the `N + 1` nodes (m); `x[0]` is the start, `x[N]` the goal.
    pub x: Vec<[f64; 3]>,
    /// Commanded positions at the nodes (m); the guess uses `u_i = x_i`.
    pub u: Vec<[f64; 3]>,
    /// Phase duration `T` (s), at least [`MIN_DURATION`].
    pub t: f64,
}

fn clean_margin(margin: f64) -> f64 {
    if margin > 0.0 {
        margin
    } else {
        0.0
    }
}

/// A deterministic unit vector perpendicular to `dir`, horizontal first: `ẑ × dir` normalized
/// (the horizontal direction to the left of `dir`), or `+x` if `dir` is vertical or zero.
fn perpendicular(dir: [f64; 3]) -> [f64; 3] {
    let h = [-dir[1], dir[0], 0.0];
    let n = norm(h);
    if n > 1e-12 * norm(dir).max(f64::MIN_POSITIVE) && n > 0.0 {
        scale(h, 1.0 / n)
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// Time (s) to fly the straight segment `delta` at per-axis speed bounds `v_max`:
/// `max_axis |Δ_a| / v_a`.
fn axis_time(delta: [f64; 3], v_max: [f64; 3]) -> f64 {
    (0..3)
        .map(|a| delta[a].abs() / v_max[a].max(MIN_SPEED))
        .fold(0.0, f64::max)
}

/// Time (s) to fly the polygon through `x` at the per-axis speed bounds: the sum over segments of
/// `max_axis |Δ_a| / v_a` (at least [`MIN_DURATION`]). For a straight line this is the exact
/// minimum time `max_axis |x_goal − x_start| / v_a`.
pub fn path_time(x: &[[f64; 3]], v_max: [f64; 3]) -> f64 {
    x.windows(2)
        .map(|w| axis_time(sub(w[1], w[0]), v_max))
        .sum::<f64>()
        .max(MIN_DURATION)
}

/// Closest point of segment `[a, b]` to `c`, as the clamped parameter and the distance.
fn segment_distance(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let s = if l2 > 0.0 {
        (dot(sub(c, a), ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(lerp(a, b, s), c))
}

/// The smallest clearance `distance − radius` (m) of the polygon through `x` (nodes and the
/// straight segments between them) from the spheres; `+∞` without spheres. Negative means the
/// polygon enters a sphere.
pub fn min_clearance(x: &[[f64; 3]], spheres: &[Sphere]) -> f64 {
    let mut m = f64::INFINITY;
    for sp in spheres {
        for p in x {
            m = m.min(norm(sub(*p, sp.center)) - sp.radius);
        }
        for w in x.windows(2) {
            m = m.min(segment_distance(w[0], w[1], sp.center) - sp.radius);
        }
    }
    m
}

/// Step 1: the straight line from `start` to `goal` at the CGL nodes (`x_i = start + τ_i (goal −
/// start)`), `u_i = x_i`, and `T = max_axis |goal_a − start_a| / v_max_a` (the exact minimum time
/// with box velocity bounds), at least [`MIN_DURATION`]. `v_max` is the per-axis speed bound
/// (m/s), e.g. `min(−v_L, v_U)` per axis; values below [`MIN_SPEED`] are raised to it.
pub fn straight_line(cgl: &Cgl, start: [f64; 3], goal: [f64; 3], v_max: [f64; 3]) -> Guess {
    let x: Vec<[f64; 3]> = cgl
        .nodes()
        .iter()
        .map(|&t| if t == 1.0 { goal } else { lerp(start, goal, t) })
        .collect();
    Guess {
        u: x.clone(),
        t: axis_time(sub(goal, start), v_max).max(MIN_DURATION),
        x,
    }
}

/// Step 2: moves every interior node (not `x[0]`, not `x[N]`) that lies inside a sphere radially
/// (along centre → node) to distance `R (1 + margin)` from the centre. A node exactly at a centre
/// moves perpendicular to the local path direction (`x[i+1] − x[i−1]`), horizontal first. Repeats
/// up to [`MAX_PASSES`] sweeps while a push into another sphere happened.
pub fn push_nodes_out(x: &mut [[f64; 3]], spheres: &[Sphere], margin: f64) {
    let margin = clean_margin(margin);
    let n = x.len();
    if n < 3 {
        return;
    }
    for _ in 0..MAX_PASSES {
        let mut moved = false;
        for i in 1..n - 1 {
            for sp in spheres {
                let target = sp.radius * (1.0 + margin);
                let r = sub(x[i], sp.center);
                let d = norm(r);
                if d >= target || d.is_nan() {
                    continue;
                }
                let dir = if d > 1e-12 * target {
                    scale(r, 1.0 / d)
                } else {
                    perpendicular(sub(x[i + 1], x[i - 1]))
                };
                x[i] = add(sp.center, scale(dir, target));
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
}

/// Step 3: for every segment `[x_i, x_{i+1}]` and sphere whose centre projects strictly inside the
/// segment (`0 < s < 1`) at a distance below `R (1 + margin)`, moves the segment perpendicularly
/// (along projection point − centre) out to that distance: both end points if both are free;
/// if one is a fixed boundary point (`x[0]` or `x[N]`), the free one by the amount that moves the
/// projection point out (`deficit / s` or `deficit / (1 − s)`, at most 10 × the deficit per sweep).
/// If the centre lies exactly on the segment the direction is horizontal-first perpendicular to it.
/// Repeats up to [`MAX_PASSES`] sweeps while something moved.
pub fn push_segments_out(x: &mut [[f64; 3]], spheres: &[Sphere], margin: f64) {
    let margin = clean_margin(margin);
    let n = x.len();
    if n < 3 {
        return;
    }
    let last = n - 1;
    for _ in 0..MAX_PASSES {
        let mut moved = false;
        for i in 0..last {
            for sp in spheres {
                let (a, b) = (x[i], x[i + 1]);
                let ab = sub(b, a);
                let l2 = dot(ab, ab);
                if l2 <= 0.0 || l2.is_nan() {
                    continue;
                }
                let s = dot(sub(sp.center, a), ab) / l2;
                if !(s > 0.0 && s < 1.0) {
                    continue;
                }
                let target = sp.radius * (1.0 + margin);
                let r = sub(lerp(a, b, s), sp.center);
                let d = norm(r);
                if d >= target || d.is_nan() {
                    continue;
                }
                let dir = if d > 1e-12 * target {
                    scale(r, 1.0 / d)
                } else {
                    perpendicular(ab)
                };
                let deficit = target - d;
                let (free_a, free_b) = (i != 0, i + 1 != last);
                match (free_a, free_b) {
                    (true, true) => {
                        x[i] = add(a, scale(dir, deficit));
                        x[i + 1] = add(b, scale(dir, deficit));
                    }
                    (false, true) => {
                        x[i + 1] = add(b, scale(dir, (deficit / s).min(10.0 * deficit)));
                    }
                    (true, false) => {
                        x[i] = add(a, scale(dir, (deficit / (1.0 - s)).min(10.0 * deficit)));
                    }
                    (false, false) => continue,
                }
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
}

/// Whether segment `[a, b]` keeps at least `R (1 + margin)` (less a relative 1e-9, so that points
/// placed exactly at the margin count as clear) from every sphere.
fn segment_clear(a: [f64; 3], b: [f64; 3], spheres: &[Sphere], margin: f64) -> bool {
    spheres
        .iter()
        .all(|sp| segment_distance(a, b, sp.center) >= sp.radius * (1.0 + margin) * (1.0 - 1e-9))
}

/// Step 4: string pulling. From each kept point `x_i` (starting at `x[0]`) finds the farthest
/// later point `x_j` whose direct segment clears every sphere by the margin, and puts the points
/// between them on that segment, distributed by the CGL spacing of their nodes
/// (`x_k = x_i + (τ_k − τ_i)/(τ_j − τ_i) (x_j − x_i)`, with `τ` the CGL nodes of degree
/// `x.len() − 1`); then continues from `x_j`. The node count and the end points never change.
pub fn shorten(x: &mut [[f64; 3]], spheres: &[Sphere], margin: f64) {
    let margin = clean_margin(margin);
    let n = match x.len().checked_sub(1) {
        Some(n) if n >= 2 => n,
        _ => return,
    };
    let tau: Vec<f64> = (0..=n).map(|i| cgl::node(n, i)).collect();
    let mut i = 0;
    while i < n {
        let mut j = n;
        while j > i + 1 && !segment_clear(x[i], x[j], spheres, margin) {
            j -= 1;
        }
        let (a, b) = (x[i], x[j]);
        for k in i + 1..j {
            x[k] = lerp(a, b, (tau[k] - tau[i]) / (tau[j] - tau[i]));
        }
        i = j;
    }
}

/// Whether every node and every segment obeys the rules of steps 2 and 3 (interior nodes at least
/// `R (1 + margin)` from every centre, no interior projection point closer than that).
fn rules_satisfied(x: &[[f64; 3]], spheres: &[Sphere], margin: f64) -> bool {
    let n = x.len();
    if n < 3 {
        return true;
    }
    let tol = 1.0 - 1e-9;
    for sp in spheres {
        let target = sp.radius * (1.0 + margin) * tol;
        if x[1..n - 1]
            .iter()
            .any(|p| norm(sub(*p, sp.center)) < target)
        {
            return false;
        }
        for w in x.windows(2) {
            let ab = sub(w[1], w[0]);
            let l2 = dot(ab, ab);
            if l2 > 0.0 {
                let s = dot(sub(sp.center, w[0]), ab) / l2;
                if s > 0.0 && s < 1.0 && norm(sub(lerp(w[0], w[1], s), sp.center)) < target {
                    return false;
                }
            }
        }
    }
    true
}

/// The whole initial guess of docs/design.md §4: [`straight_line`], then rounds of
/// [`push_nodes_out`] and [`push_segments_out`] until both rules hold (at most [`MAX_PASSES`]
/// rounds), then [`shorten`];
/// finally `u_i = x_i` and `T` = [`path_time`] of the guess polygon at the speed bound.
pub fn initial_guess(
    cgl: &Cgl,
    start: [f64; 3],
    goal: [f64; 3],
    v_max: [f64; 3],
    spheres: &[Sphere],
    margin: f64,
) -> Guess {
    let margin = clean_margin(margin);
    let mut g = straight_line(cgl, start, goal, v_max);
    for _ in 0..MAX_PASSES {
        if rules_satisfied(&g.x, spheres, margin) {
            break;
        }
        push_nodes_out(&mut g.x, spheres, margin);
        push_segments_out(&mut g.x, spheres, margin);
    }
    shorten(&mut g.x, spheres, margin);
    g.u = g.x.clone();
    g.t = path_time(&g.x, v_max);
    g
}

/// Step 5 (ours, not the paper's): lifts a guess off the horizontal plane it shares with every
/// sphere centre, and returns whether it did.
///
/// When the start, the goal and every sphere centre lie at one height `z₀`, steps 1–4 push the
/// nodes out radially, that is horizontally, and the whole guess stays in the plane `z = z₀`.
/// With a position box symmetric about `z₀` (as in the lab, `z ∈ [0.5, 1]` about 0.75) the NLP
/// is then mirror-symmetric about that plane and so is every Ipopt iterate, in exact arithmetic:
/// the solve cannot leave the plane except along negative curvature, through rounding. In the lab
/// the optimum does leave it (it flies the straight diagonal and passes over the obstacle at the
/// box's top, or under it at the bottom, `T = 6` s), and the cold solve at N = 16 spent
/// iterations 18–53 of 74 crawling there: each needed a Hessian perturbation `δ_w ≈ 1…6` for
/// the direction `z` (the reduced Hessian's lowest eigenvalue was −1.0, on the `z` of the nodes
/// beside the obstacle), and that `δ_w` shortened the steps along every other direction, whose
/// curvature was 1e-3.
///
/// The lift: each interior node rises (or sinks) by `h sin(π τ_i)`, `τ_i ∈ [0, 1]` its node,
/// with `h` half the room between `z₀` and the box's farther `z` bound (up when the rooms are
/// equal), at most the largest radius (also when that side is unbounded). Nothing happens when
/// a node or a centre is off the plane (by more than 1e-9 (1 + |z₀|)), when there are no
/// spheres, or when the box leaves no room. Measured on the lab's first solve (`uavtraj solve
/// scenarios/lab.toml --nodes N`) and in docs/performance-log.md (eighth step).
pub fn lift_off_common_plane(
    x: &mut [[f64; 3]],
    tau: &[f64],
    spheres: &[Sphere],
    z_bounds: (f64, f64),
) -> bool {
    let (Some(first), Some(largest)) =
        (x.first(), spheres.iter().map(|s| s.radius).reduce(f64::max))
    else {
        return false;
    };
    let z0 = first[2];
    let tol = 1e-9 * (1.0 + z0.abs());
    let on_plane = |z: f64| (z - z0).abs() <= tol;
    if tau.len() != x.len()
        || !x.iter().all(|p| on_plane(p[2]))
        || !spheres.iter().all(|s| on_plane(s.center[2]))
    {
        return false;
    }
    let (up, down) = (z_bounds.1 - z0, z0 - z_bounds.0);
    let room = up.max(down);
    // (`f64::min` would turn a NaN room into the radius.) An unbounded side leaves the radius.
    if room.is_nan() || room <= 0.0 {
        return false;
    }
    let h = (0.5 * room).min(largest);
    if !(h > 0.0 && h.is_finite()) {
        return false;
    }
    let h = if up >= down { h } else { -h };
    let n = x.len();
    for (p, &t) in x[1..n - 1].iter_mut().zip(&tau[1..n - 1]) {
        p[2] += h * (std::f64::consts::PI * t).sin();
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vec3::dist;

    const START: [f64; 3] = [-1.5, -1.5, 0.75];
    const GOAL: [f64; 3] = [1.5, 1.5, 0.75];
    const V: [f64; 3] = [0.5, 0.5, 0.5];

    #[test]
    fn straight_line_nodes_and_time() {
        let c = Cgl::new(16).unwrap();
        let g = straight_line(&c, START, GOAL, V);
        assert_eq!(g.x.len(), 17);
        assert_eq!(g.x[0], START);
        assert_eq!(g.x[16], GOAL);
        assert_eq!(g.x[8], [0.0, 0.0, 0.75]);
        for (i, p) in g.x.iter().enumerate() {
            let t = c.nodes()[i];
            assert!((p[0] - (-1.5 + 3.0 * t)).abs() < 1e-15);
            assert!((p[1] - (-1.5 + 3.0 * t)).abs() < 1e-15);
            assert_eq!(p[2], 0.75);
        }
        assert_eq!(g.u, g.x);
        assert!((g.t - 6.0).abs() < 1e-15);
        // the bottleneck axis decides: Δ = (3, 1, 0.2) at v = (0.5, 0.1, 1) → max(6, 10, 0.2)
        let g = straight_line(&c, [0.0; 3], [3.0, 1.0, 0.2], [0.5, 0.1, 1.0]);
        assert!((g.t - 10.0).abs() < 1e-12);
        // coincident end points: still T > 0
        let g = straight_line(&c, START, START, V);
        assert_eq!(g.t, MIN_DURATION);
        // a zero speed bound does not produce infinities
        let g = straight_line(&c, START, GOAL, [0.0, 0.5, 0.5]);
        assert!(g.t.is_finite() && g.t > 1e5);
    }

    #[test]
    fn nodes_inside_move_radially_out() {
        let c = Cgl::new(16).unwrap();
        let mut x = straight_line(&c, START, GOAL, V).x;
        let before = x.clone();
        // off-centre sphere: nodes move along centre → node
        let sp = Sphere {
            center: [0.1, -0.1, 0.75],
            radius: 0.5,
        };
        push_nodes_out(&mut x, &[sp], 0.05);
        let mut moved = 0;
        for (i, (p, q)) in x.iter().zip(&before).enumerate() {
            let d0 = dist(*q, sp.center);
            if d0 < 0.525 {
                moved += 1;
                assert!((dist(*p, sp.center) - 0.525).abs() < 1e-12, "node {i}");
                // radial: the old and new node lie on the same ray from the centre
                let r0 = scale(sub(*q, sp.center), 1.0 / d0);
                let r1 = scale(sub(*p, sp.center), 1.0 / 0.525);
                assert!(dist(r0, r1) < 1e-12);
            } else {
                assert_eq!(p, q, "node {i} was outside and must stay");
            }
        }
        assert!(moved >= 3, "the test must move some nodes");
        assert_eq!(x[0], START);
        assert_eq!(x[16], GOAL);
    }

    #[test]
    fn node_at_the_centre_moves_horizontally_left() {
        let c = Cgl::new(16).unwrap();
        let mut x = straight_line(&c, START, GOAL, V).x;
        let sp = Sphere {
            center: [0.0, 0.0, 0.75],
            radius: 0.5,
        };
        push_nodes_out(&mut x, &[sp], 0.0);
        // node 8 sat exactly on the centre: it moves to the left of the path direction (1, 1, 0)
        let h = 0.5 / 2f64.sqrt();
        assert!(dist(x[8], [-h, h, 0.75]) < 1e-12, "{:?}", x[8]);
        for p in &x[1..16] {
            assert!(dist(*p, sp.center) >= 0.5 - 1e-12);
        }
    }

    #[test]
    fn fixed_end_points_inside_never_move() {
        let c = Cgl::new(4).unwrap();
        let mut x = straight_line(&c, [0.0; 3], [4.0, 0.0, 0.0], V).x;
        let spheres = [
            Sphere {
                center: [0.1, 0.0, 0.0],
                radius: 0.5,
            },
            Sphere {
                center: [3.9, 0.1, 0.0],
                radius: 0.5,
            },
        ];
        push_nodes_out(&mut x, &spheres, 0.05);
        push_segments_out(&mut x, &spheres, 0.05);
        shorten(&mut x, &spheres, 0.05);
        assert_eq!(x[0], [0.0; 3]);
        assert_eq!(x[4], [4.0, 0.0, 0.0]);
        let g = initial_guess(&c, [0.0; 3], [4.0, 0.0, 0.0], V, &spheres, 0.05);
        assert_eq!(g.x[0], [0.0; 3]);
        assert_eq!(g.x[4], [4.0, 0.0, 0.0]);
        assert!(g.x.iter().all(|p| p.iter().all(|v| v.is_finite())));
    }

    #[test]
    fn segment_through_a_sphere_is_pushed_out_perpendicularly() {
        let sp = Sphere {
            center: [0.0, 0.0, 0.0],
            radius: 0.5,
        };
        // both inner nodes outside the sphere, the segment between them passes 0.2 from the centre
        let mut x = vec![
            [-3.0, 0.0, 0.0],
            [-1.0, 0.2, 0.0],
            [1.0, 0.2, 0.0],
            [3.0, 0.0, 0.0],
        ];
        assert!(dist(x[1], sp.center) > 0.5 && dist(x[2], sp.center) > 0.5);
        push_nodes_out(&mut x, &[sp], 0.05);
        assert_eq!(x[1], [-1.0, 0.2, 0.0], "nodes outside stay");
        push_segments_out(&mut x, &[sp], 0.05);
        // translated perpendicularly (+y) by 0.525 − 0.2
        assert!(dist(x[1], [-1.0, 0.525, 0.0]) < 1e-12, "{:?}", x[1]);
        assert!(dist(x[2], [1.0, 0.525, 0.0]) < 1e-12);
        assert_eq!(x[0], [-3.0, 0.0, 0.0]);
        assert_eq!(x[3], [3.0, 0.0, 0.0]);
        assert!(segment_distance(x[1], x[2], sp.center) >= 0.5);
        // the end segments still cross? their projections lie outside or they are clear
        assert!(min_clearance(&x, &[sp]) >= 0.0);
    }

    #[test]
    fn segment_with_centre_on_it_uses_a_deterministic_perpendicular() {
        let sp = Sphere {
            center: [0.0, 0.0, 0.75],
            radius: 0.5,
        };
        let mut x = vec![
            [-3.0, 0.0, 0.75],
            [-1.0, 0.0, 0.75],
            [1.0, 0.0, 0.75],
            [3.0, 0.0, 0.75],
        ];
        push_segments_out(&mut x, &[sp], 0.0);
        // ẑ × (+x) = +y: horizontal, left of the direction of flight
        assert!(dist(x[1], [-1.0, 0.5, 0.75]) < 1e-12, "{:?}", x[1]);
        assert!(dist(x[2], [1.0, 0.5, 0.75]) < 1e-12);
        // vertical segment through the centre: +x
        let mut x = vec![
            [0.0, 0.0, -3.0],
            [0.0, 0.0, -1.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 3.0],
        ];
        let sp = Sphere {
            center: [0.0; 3],
            radius: 0.5,
        };
        push_segments_out(&mut x, &[sp], 0.0);
        assert!(dist(x[1], [0.5, 0.0, -1.0]) < 1e-12, "{:?}", x[1]);
    }

    #[test]
    fn segment_with_one_fixed_end_is_pushed_out() {
        let sp = Sphere {
            center: [0.0, 0.0, 0.0],
            radius: 0.5,
        };
        // N = 2: only x[1] is free; the segment x[0]–x[1] passes 0.1 from the centre
        let mut x = vec![[-2.0, 0.1, 0.0], [2.0, 0.1, 0.0], [2.0, 3.0, 0.0]];
        push_segments_out(&mut x, &[sp], 0.05);
        assert_eq!(x[0], [-2.0, 0.1, 0.0]);
        assert_eq!(x[2], [2.0, 3.0, 0.0]);
        assert!(x[1][1] > 0.1, "moved away from the centre side: {:?}", x[1]);
        assert!(
            segment_distance(x[0], x[1], sp.center) >= 0.525 * (1.0 - 1e-6),
            "{}",
            segment_distance(x[0], x[1], sp.center)
        );
        assert!(min_clearance(&x, &[sp]) >= 0.0);
    }

    #[test]
    fn shorten_removes_a_detour_when_nothing_is_in_the_way() {
        let c = Cgl::new(8).unwrap();
        let straight = straight_line(&c, START, GOAL, V).x;
        let mut x = straight.clone();
        for (k, p) in x.iter_mut().enumerate().take(7).skip(2) {
            p[0] -= 0.3 * k as f64;
            p[2] += 0.1;
        }
        shorten(&mut x, &[], 0.05);
        for (p, q) in x.iter().zip(&straight) {
            assert!(dist(*p, *q) < 1e-12);
        }
        // a sphere far away does not matter either
        let far = Sphere {
            center: [5.0, -5.0, 0.75],
            radius: 0.5,
        };
        let mut y = straight.clone();
        y[4][1] += 1.0;
        shorten(&mut y, &[far], 0.05);
        for (p, q) in y.iter().zip(&straight) {
            assert!(dist(*p, *q) < 1e-12);
        }
    }

    #[test]
    fn shorten_keeps_a_detour_around_a_sphere_in_the_way() {
        let c = Cgl::new(16).unwrap();
        let sp = Sphere {
            center: [0.0, 0.0, 0.75],
            radius: 0.5,
        };
        let mut x = straight_line(&c, START, GOAL, V).x;
        push_nodes_out(&mut x, &[sp], 0.05);
        push_segments_out(&mut x, &[sp], 0.05);
        assert!(min_clearance(&x, &[sp]) >= 0.0);
        let before = x.clone();
        shorten(&mut x, &[sp], 0.05);
        // still around the sphere (on its left, +(-1, 1) side), still clear, ends fixed
        assert!(
            min_clearance(&x, &[sp]) >= 0.025 * 0.999,
            "{}",
            min_clearance(&x, &[sp])
        );
        let lateral = x
            .iter()
            .map(|p| (p[1] - p[0]) / 2f64.sqrt())
            .fold(f64::MIN, f64::max);
        assert!(lateral >= 0.5, "the detour was kept: lateral {lateral}");
        assert_eq!(x[0], START);
        assert_eq!(x[16], GOAL);
        // and it is shorter than before
        let len = |v: &[[f64; 3]]| v.windows(2).map(|w| dist(w[0], w[1])).sum::<f64>();
        assert!(len(&x) <= len(&before) + 1e-12);
    }

    #[test]
    fn initial_guess_clears_the_lab_obstacle_and_two_spheres() {
        let c = Cgl::new(16).unwrap();
        let spheres = [
            Sphere {
                center: [0.5, 0.0, 0.75],
                radius: 0.5,
            },
            Sphere {
                center: [-0.6, -0.5, 0.75],
                radius: 0.3,
            },
        ];
        for sps in [&spheres[..1], &spheres[..]] {
            let g = initial_guess(&c, START, GOAL, V, sps, 0.05);
            assert_eq!(g.x.len(), 17);
            assert_eq!(g.x[0], START);
            assert_eq!(g.x[16], GOAL);
            assert_eq!(g.u, g.x);
            assert!(
                min_clearance(&g.x, sps) > 0.0,
                "{}",
                min_clearance(&g.x, sps)
            );
            assert!(g.t > 6.0 && g.t < 8.0, "T = {}", g.t);
            assert!((g.t - path_time(&g.x, V)).abs() < 1e-15);
            // the guess stays in the flight band: the spheres are at the path's height
            assert!(g.x.iter().all(|p| (p[2] - 0.75).abs() < 1e-12));
        }
        // without obstacles the guess is the straight line in 6 s
        let g = initial_guess(&c, START, GOAL, V, &[], 0.05);
        let s = straight_line(&c, START, GOAL, V);
        for (p, q) in g.x.iter().zip(&s.x) {
            assert!(dist(*p, *q) < 1e-15);
        }
        assert!((g.t - 6.0).abs() < 1e-12);
    }

    #[test]
    fn a_guess_on_the_plane_of_every_centre_is_lifted_by_half_the_room() {
        let c = Cgl::new(16).unwrap();
        let sp = Sphere {
            center: [0.5, 0.0, 0.75],
            radius: 0.5,
        };
        let g = initial_guess(&c, START, GOAL, V, &[sp], 0.05);
        assert!(
            g.x.iter().all(|p| p[2] == 0.75),
            "steps 1–4 stay in the plane"
        );
        let mut x = g.x.clone();
        // Box z ∈ [0.5, 1.0]: equal room (0.25) on both sides, so up by h = 0.125.
        assert!(lift_off_common_plane(&mut x, c.nodes(), &[sp], (0.5, 1.0)));
        for (i, (p, q)) in x.iter().zip(&g.x).enumerate() {
            let want = 0.75 + 0.125 * (std::f64::consts::PI * c.nodes()[i]).sin();
            assert!(
                (p[2] - want).abs() < 1e-15,
                "node {i}: {} against {want}",
                p[2]
            );
            assert_eq!((p[0], p[1]), (q[0], q[1]), "node {i} moves only in z");
        }
        assert_eq!(x[0], START);
        assert_eq!(x[16], GOAL);
        // More room below (z ∈ [0.0, 0.9]: 0.75 down, 0.15 up): down by min(0.375, R = 0.5).
        let mut x = g.x.clone();
        assert!(lift_off_common_plane(&mut x, c.nodes(), &[sp], (0.0, 0.9)));
        assert!((x[8][2] - (0.75 - 0.375)).abs() < 1e-15, "{}", x[8][2]);
        // A tall box, or none above: capped at the largest radius.
        for top in [10.0, f64::INFINITY] {
            let mut x = g.x.clone();
            assert!(lift_off_common_plane(&mut x, c.nodes(), &[sp], (0.5, top)));
            assert!((x[8][2] - 1.25).abs() < 1e-15, "{}", x[8][2]);
        }
    }

    #[test]
    fn a_guess_off_the_plane_or_without_room_is_left_alone() {
        let c = Cgl::new(8).unwrap();
        let base = straight_line(&c, START, GOAL, V).x;
        let sphere = |z: f64| Sphere {
            center: [0.0, 0.0, z],
            radius: 0.5,
        };
        for (spheres, bounds) in [
            (vec![sphere(0.76)], (0.5, 1.0)), // a centre 1 cm off the plane
            (vec![sphere(0.75), sphere(0.7)], (0.5, 1.0)), // one of two off
            (vec![], (0.5, 1.0)),             // no sphere
            (vec![sphere(0.75)], (0.75, 0.75)), // no room
            (vec![sphere(0.75)], (f64::NAN, f64::NAN)), // no box
        ] {
            let mut x = base.clone();
            assert!(!lift_off_common_plane(&mut x, c.nodes(), &spheres, bounds));
            assert_eq!(x, base);
        }
        // A goal at another height: the guess is not in one horizontal plane.
        let mut x = straight_line(&c, START, [1.5, 1.5, 0.9], V).x;
        let before = x.clone();
        assert!(!lift_off_common_plane(
            &mut x,
            c.nodes(),
            &[sphere(0.75)],
            (0.5, 1.0)
        ));
        assert_eq!(x, before);
    }
}
