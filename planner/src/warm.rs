//! The warm start of a re-solve, in one place: the previous plan shifted to the present
//! (docs/design.md §4) and the Ipopt options a warm solve runs with.

use crate::cgl::Cgl;
use crate::plan::Plan;
use crate::transcription::{Layout, ProblemData, MIN_PHASE_DURATION};
use ipopt::{Iterate, Options};

/// Warm-start options of the planner, over [`ipopt::default_warm_options`]: the barrier starts
/// at `μ = 1e-9` (the previous solve ended near there) and warm solves stop at `tol = 1e-7`.
///
/// Measured on the lab receding-horizon sequence (20 re-solves after 0.1 s each, N = 16, `cargo
/// run --release -p planner --example receding`): mean warm iterations 20.8 with Ipopt's
/// `mu_init = 1e-4` warm default, 12.9 with 1e-6, 8.6 with 1e-8, 5.0 with 1e-9 + `tol 1e-7`;
/// `mu_strategy adaptive` reached 6.2 but costs more per iteration.
///
/// `min_refinement_steps = 0`: Ipopt still measures the residual of every linear solve and
/// refines while it is above `residual_ratio_max` (1e-10), but no longer does one refinement
/// step (a residual and a second triangular solve) whatever the residual. Warm solves only: the
/// same receding sequence takes the same iterations at N = 8…64, while cold solves, whose KKT
/// systems are much worse conditioned, took 73 / 76 / 75 / 98 iterations instead of
/// 78 / 74 / 73 / 88 (`cargo run --release -p planner --example receding -- N segment
/// linear=builtin min_refinement_steps=0`). The 150 s lab (`uavtraj run scenarios/lab.toml`,
/// three alternating runs each, 2026-12-21 22:15 UTC, 2-core machine): 5.18 → 4.87 s wall
/// (medians), 13 162 → 13 154 iterations, the same goal times.
pub fn default_options() -> Options {
    Options::new()
        .with("mu_init", 1e-9)
        .with("tol", 1e-7)
        .with("min_refinement_steps", 0)
}

/// The starting point of a warm re-solve of `data` from the converged plan `prev`: its
/// polynomials evaluated on the new nodes of `[t0, T_prev]`, every later phase as it was, with
/// `prev`'s multipliers (the rows and bounds keep their order, so they still fit). `None` when
/// `prev` flies to another goal or over another number of legs, or when its first leg has run
/// out (less than two shortest phases left): the warm solve then starts cold.
///
/// The start node is the measured state. When that is off the plan by `δ` (the APF's
/// correction, tracking lag, noise), the first phase is moved as the autopilot would fly it back
/// onto the same phase end under the same commands plus a constant offset, `x += δ (e^{−K t} −
/// e^{−K T}) / (1 − e^{−K T})`, so that the start satisfies the collocation rows instead of
/// leaving them a residual of `D_i0 δ`. With `δ = 0` (a UAV that flies its plan exactly, as in
/// `uavtraj bench`'s receding sequence) nothing changes. Measured on the lab loop, `uavtraj run
/// scenarios/lab.toml [--nodes N --duration 30]`, 2026-12-22, 2-core machine
/// (docs/performance-log.md, seventh step): 150 s, Ipopt iterations 13 154 → 11 079, wall
/// 5.04 / 5.77 / 6.16 → 4.27 / 4.83 / 5.49 s (three alternating runs of each build), the same
/// 16 legs and goal times; 30 s at N = 8 / 16 / 32 / 64, 2332 / 2655 / 4445 / 8206 → 1769 / 2303 / 4043 / 7844
/// iterations.
pub fn shifted_start(prev: &Plan, data: &ProblemData, l: Layout, cgl: &Cgl) -> Option<Iterate> {
    if prev.goal != data.goal || prev.trajectory.phases.len() != data.phases() {
        return None;
    }
    let first = &prev.trajectory.phases[0];
    let elapsed = data.t0 - first.start_time;
    let remaining = first.duration - elapsed;
    if !(0.0..).contains(&elapsed) || remaining <= 2.0 * MIN_PHASE_DURATION {
        return None;
    }
    let mut iterate = prev.iterate.clone();
    let x = &mut iterate.x;
    for (p, phase) in prev.trajectory.phases.iter().enumerate() {
        let (s, t) = if p == 0 {
            (data.t0, remaining)
        } else {
            (phase.start_time, phase.duration)
        };
        for (i, tau) in cgl.nodes().iter().enumerate() {
            let time = s + tau * t;
            let (xp, up) = (
                prev.trajectory.position(time),
                prev.trajectory.control(time),
            );
            for a in 0..3 {
                x[l.x(p, i, a)] = xp[a];
                x[l.u(p, i, a)] = up[a];
            }
        }
        x[l.t(p)] = t;
        x[l.s(p)] = s;
    }
    // The measured start is off the plan (the APF's correction, tracking, noise): relax the
    // displacement along the dynamics rather than pin node 0 alone, which would leave the
    // collocation rows a residual of D_i0 δ (the largest entry of D grows as N²).
    let planned = prev.trajectory.position(data.t0);
    for a in 0..3 {
        let offset = Relaxation::new(data.start[a] - planned[a], data.gains[a], remaining);
        for (i, &tau) in cgl.nodes().iter().enumerate() {
            let (dx, du) = offset.at(tau);
            x[l.x(0, i, a)] += dx;
            x[l.u(0, i, a)] += du;
        }
        // Exact already, but written so rounding cannot move the pinned start.
        x[l.x(0, 0, a)] = data.start[a];
    }
    commands_into_the_velocity_box(x, data, l, prev.trajectory.phases.len(), cgl.len());
    Some(iterate)
}

/// Moves each node's command `u_i` to the nearest one whose velocity `K (u_i − x_i)` lies in the
/// velocity box (and `u_i` in the control box, where the two meet). The previous plan met the
/// velocity rows at its own nodes only, and the start's relaxation above adds the speed of
/// taking the offset back: at a plan that flies at the speed bound the shifted start broke the
/// box by 0.1–0.30 m/s in 562 of the 150 s lab's 1484 warm solves (a throw-away diagnostic that
/// evaluated each start's rows), and the longest of them began in Ipopt's restoration phase. In
/// the box the start leaves the collocation rows a residual instead, which costs Ipopt less: `uavtraj run scenarios/lab.toml` took 10 342 Ipopt
/// iterations instead of 11 034 (the same 16 legs and mean leg time, the smallest clearance
/// 0.24444 → 0.24436 m), and 30 s at N = 8 and 32 1560 and 3826 instead of 1721 and 4019
/// (2026-12-23, docs/performance-log.md, twelfth step).
fn commands_into_the_velocity_box(
    x: &mut [f64],
    data: &ProblemData,
    l: Layout,
    phases: usize,
    nodes: usize,
) {
    let (v_lo, v_hi) = data.velocity_box;
    let (u_lo, u_hi) = data.control_box;
    for p in 0..phases {
        for i in 0..nodes {
            for a in 0..3 {
                let xv = x[l.x(p, i, a)];
                let lo = (xv + v_lo[a] / data.gains[a]).max(u_lo[a]);
                let hi = (xv + v_hi[a] / data.gains[a]).min(u_hi[a]);
                if lo <= hi {
                    let u = &mut x[l.u(p, i, a)];
                    *u = u.clamp(lo, hi);
                }
            }
        }
    }
}

/// How the first-order autopilot `ẋ = K (u − x)` takes a displacement `δ` of the start back to
/// the same phase end over a phase of duration `T`: the position's offset is
/// `δ (e^{−K t} − e^{−K T}) / (1 − e^{−K T})` (zero at `t = T`) and the command's a constant
/// `−δ e^{−K T} / (1 − e^{−K T})`, so the offsets solve the dynamics exactly.
#[derive(Debug, Clone, Copy)]
struct Relaxation {
    delta: f64,
    decay: f64,
    floor: f64,
}

impl Relaxation {
    fn new(delta: f64, gain: f64, duration: f64) -> Self {
        Relaxation {
            delta,
            decay: gain * duration,
            floor: (-gain * duration).exp(),
        }
    }

    /// The offsets of position and command at the phase's normalized time `tau ∈ [0, 1]`.
    fn at(self, tau: f64) -> (f64, f64) {
        let scale = self.delta / (1.0 - self.floor);
        (
            scale * ((-self.decay * tau).exp() - self.floor),
            -scale * self.floor,
        )
    }
}
