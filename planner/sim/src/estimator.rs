//! An obstacle tracker that gives the planner position, velocity and turn rate from past
//! observations only — what a real tracker would give — never the true future.

use planner::obstacle::{ObstacleModel, Prediction, PredictorKind};
use planner::vec3::dist;
use std::collections::VecDeque;

/// Below this |cross product| / (chord lengths) the three points count as collinear.
const COLLINEAR: f64 = 1e-6;

/// Estimates one obstacle's motion from a sliding window of position observations.
///
/// With three observations spanning the window (oldest, middle, newest) it fits the circle through
/// them in the horizontal plane: exact for the lab obstacle's circular motion, and for straight
/// motion (collinear points) it falls back to a second-order backward difference. When that
/// constant-turn model does not explain every observation in the window (a patrol's corner, a
/// change of speed), the turn-rate estimate is the constant velocity of the newest straight run
/// of observations instead: right from the second observation after a corner on, where the
/// circle through a corner would predict a tight loop for a whole window.
///
/// It also remembers the largest change of velocity seen across a manoeuvre
/// ([`ObstacleEstimator::largest_manoeuvre`]): an obstacle that has turned a corner may turn the
/// next one, and no predictor sees that before it happens.
#[derive(Debug, Clone)]
pub struct ObstacleEstimator {
    window: f64,
    radius: f64,
    history: VecDeque<(f64, [f64; 3])>,
    largest_manoeuvre: f64,
}

impl ObstacleEstimator {
    /// An estimator keeping `window` seconds of history for an obstacle of safety radius `radius`.
    pub fn new(window: f64, radius: f64) -> Self {
        Self {
            window,
            radius,
            history: VecDeque::new(),
            largest_manoeuvre: 0.0,
        }
    }

    /// Adds an observation (times must not decrease; an older one is ignored).
    pub fn observe(&mut self, t: f64, position: [f64; 3]) {
        if self.history.back().is_some_and(|(tl, _)| t <= *tl) {
            return;
        }
        self.history.push_back((t, position));
        // Keep one observation older than the window so that it is always fully spanned.
        while self.history.len() > 2 && self.history[1].0 <= t - self.window {
            self.history.pop_front();
        }
        if let Some(turn) = self.turn_model() {
            if self.worst_residual(&turn) > MANOEUVRE_TOLERANCE_M {
                let h = &self.history;
                let n = h.len();
                // The window spans the manoeuvre: its oldest step is (or is nearer to) the motion
                // before it, its newest step the motion after.
                let change = dist(
                    chord_velocity(h[0], h[1]),
                    chord_velocity(h[n - 2], h[n - 1]),
                );
                if change.is_finite() {
                    self.largest_manoeuvre = self.largest_manoeuvre.max(change);
                }
            }
        }
    }

    /// The largest change of velocity (m/s) across one manoeuvre seen so far: 0 for an obstacle
    /// that has kept to one constant turn (a circle, a line, standing still), the speed times
    /// 2 sin(θ/2) for a patrol that has turned a corner of θ. Times a reaction time, it bounds how
    /// far the obstacle gets from any prediction when it manoeuvres like that again before a
    /// re-plan that has seen it takes effect.
    pub fn largest_manoeuvre(&self) -> f64 {
        self.largest_manoeuvre
    }

    /// The constant-turn model through the window's oldest, middle and newest observations
    /// (`None` with fewer than three).
    fn turn_model(&self) -> Option<ObstacleModel> {
        let &(t2, p2) = self.history.back()?;
        let &(t0, p0) = self.history.front()?;
        if self.history.len() < 3 || t2 - t0 <= 0.0 {
            return None;
        }
        let mid = (t0 + t2) / 2.0;
        let &(t1, p1) = self
            .history
            .iter()
            .min_by(|a, b| (a.0 - mid).abs().total_cmp(&(b.0 - mid).abs()))?;
        let (velocity, turn_rate) = fit(t0, p0, t1, p1, t2, p2);
        Some(ObstacleModel {
            position: p2,
            radius: self.radius,
            prediction: Prediction::ConstantTurnRate {
                velocity,
                turn_rate,
            },
            t_ref: t2,
        })
    }

    /// The newest observation.
    pub fn latest(&self) -> Option<(f64, [f64; 3])> {
        self.history.back().copied()
    }

    /// The model of the requested kind at the newest observation's time.
    pub fn estimate(&self, kind: PredictorKind) -> Option<ObstacleModel> {
        let &(t2, p2) = self.history.back()?;
        let model = |prediction| ObstacleModel {
            position: p2,
            radius: self.radius,
            prediction,
            t_ref: t2,
        };
        if kind == PredictorKind::Static || self.history.len() < 2 {
            return Some(model(Prediction::Static));
        }
        let &(t0, p0) = self.history.front()?;
        let Some(turn) = self.turn_model() else {
            let v = [0, 1, 2].map(|a| (p2[a] - p0[a]) / (t2 - t0));
            return Some(model(Prediction::ConstantVelocity { velocity: v }));
        };
        Some(match (kind, turn.prediction) {
            (PredictorKind::ConstantVelocity, Prediction::ConstantTurnRate { velocity, .. }) => {
                model(Prediction::ConstantVelocity { velocity })
            }
            _ if self.worst_residual(&turn) <= MANOEUVRE_TOLERANCE_M => turn,
            // The window holds a manoeuvre (a corner, a change of speed): no constant turn
            // explains it, and the three-point circle through it would predict a loop that never
            // comes. What follows the manoeuvre is the best guess of what comes next.
            _ => model(Prediction::ConstantVelocity {
                velocity: self.straight_suffix_velocity(),
            }),
        })
    }

    /// The largest distance between an observation in the window and where `model` puts the
    /// obstacle at that time (the model is run backwards from its reference time).
    fn worst_residual(&self, model: &ObstacleModel) -> f64 {
        self.history
            .iter()
            .map(|&(t, p)| dist(p, model.position_at_f64(t)))
            .fold(0.0, f64::max)
    }

    /// Velocity of the longest run of newest observations that one constant velocity explains
    /// to [`MANOEUVRE_TOLERANCE_M`] (at least the two newest): the motion since the last
    /// manoeuvre.
    fn straight_suffix_velocity(&self) -> [f64; 3] {
        let h = &self.history;
        let n = h.len();
        let (tn, pn) = h[n - 1];
        let velocity = |start: (f64, [f64; 3])| chord_velocity(start, (tn, pn));
        let mut best = velocity(h[n - 2]);
        for s in (0..n.saturating_sub(2)).rev() {
            let (ts, ps) = h[s];
            let v = velocity((ts, ps));
            let explained = h.range(s + 1..n - 1).all(|&(t, p)| {
                dist(p, [0, 1, 2].map(|a| ps[a] + v[a] * (t - ts))) <= MANOEUVRE_TOLERANCE_M
            });
            if !explained {
                break;
            }
            best = v;
        }
        best
    }
}

/// How far an observation may lie from the fitted constant-turn motion before the window counts
/// as holding a manoeuvre (m). The simulated tracker sees the obstacles exactly, so this only
/// has to absorb rounding and the circle fit's conditioning; a tracker with measurement noise
/// needs it above the noise.
pub const MANOEUVRE_TOLERANCE_M: f64 = 2e-3;

/// The constant velocity that goes from one timed point to the other.
fn chord_velocity((ta, pa): (f64, [f64; 3]), (tb, pb): (f64, [f64; 3])) -> [f64; 3] {
    [0, 1, 2].map(|a| (pb[a] - pa[a]) / (tb - ta))
}

/// Velocity at `p2` and turn rate from three timed points.
fn fit(t0: f64, p0: [f64; 3], t1: f64, p1: [f64; 3], t2: f64, p2: [f64; 3]) -> ([f64; 3], f64) {
    let vz = (p2[2] - p0[2]) / (t2 - t0);
    let (ax, ay) = (p1[0] - p0[0], p1[1] - p0[1]);
    let (bx, by) = (p2[0] - p0[0], p2[1] - p0[1]);
    let cross = ax * by - ay * bx;
    let scale = (ax * ax + ay * ay).sqrt() * (bx * bx + by * by).sqrt();
    if t1 <= t0 || t2 <= t1 || scale == 0.0 || cross.abs() <= COLLINEAR * scale {
        // Straight (or too little motion): backward difference through the three points.
        let v = [0, 1, 2].map(|a| {
            let (d1, d2) = (t1 - t0, t2 - t1);
            if d1 > 0.0 && d2 > 0.0 {
                // Derivative at t2 of the parabola through the three points.
                let s01 = (p1[a] - p0[a]) / d1;
                let s12 = (p2[a] - p1[a]) / d2;
                s12 + (s12 - s01) * d2 / (d1 + d2)
            } else {
                (p2[a] - p0[a]) / (t2 - t0)
            }
        });
        return (v, 0.0);
    }
    // Circumcentre of p0, p1, p2 (relative to p0).
    let d = 2.0 * cross;
    let (a2, b2) = (ax * ax + ay * ay, bx * bx + by * by);
    let cx = p0[0] + (by * a2 - ay * b2) / d;
    let cy = p0[1] + (ax * b2 - bx * a2) / d;
    let ang = |p: [f64; 3]| (p[1] - cy).atan2(p[0] - cx);
    let wrap = |a: f64| {
        let mut a = a;
        while a > std::f64::consts::PI {
            a -= std::f64::consts::TAU;
        }
        while a < -std::f64::consts::PI {
            a += std::f64::consts::TAU;
        }
        a
    };
    // Sweep from p0 through p1 to p2, each step under half a turn.
    let sweep = wrap(ang(p1) - ang(p0)) + wrap(ang(p2) - ang(p1));
    let omega = sweep / (t2 - t0);
    let (rx, ry) = (p2[0] - cx, p2[1] - cy);
    ([-omega * ry, omega * rx, vz], omega)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab(t: f64) -> [f64; 3] {
        [0.5 * t.cos(), 0.5 * t.sin(), 0.75]
    }

    #[test]
    fn a_circle_is_recovered_exactly_from_past_observations() {
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=60 {
            let t = k as f64 / 60.0;
            e.observe(t, lab(t));
        }
        let m = e.estimate(PredictorKind::TurnRate).unwrap();
        assert_eq!(m.t_ref, 1.0);
        match m.prediction {
            Prediction::ConstantTurnRate {
                velocity,
                turn_rate,
            } => {
                assert!((turn_rate - 1.0).abs() < 1e-9, "ω = {turn_rate}");
                let v = [-0.5 * 1f64.sin(), 0.5 * 1f64.cos(), 0.0];
                for a in 0..3 {
                    assert!((velocity[a] - v[a]).abs() < 1e-9);
                }
            }
            other => panic!("{other:?}"),
        }
        // The prediction 3 s ahead matches the true circle.
        let p = m.position_at_f64(4.0);
        let truth = lab(4.0);
        for a in 0..3 {
            assert!((p[a] - truth[a]).abs() < 1e-8, "{p:?} vs {truth:?}");
        }
    }

    #[test]
    fn straight_motion_gives_constant_velocity_and_no_turn() {
        let mut e = ObstacleEstimator::new(0.5, 0.3);
        for k in 0..=30 {
            let t = k as f64 * 0.05;
            e.observe(t, [1.0 - 0.3 * t, 0.2 * t, 0.75]);
        }
        match e.estimate(PredictorKind::TurnRate).unwrap().prediction {
            Prediction::ConstantTurnRate {
                velocity,
                turn_rate,
            } => {
                assert_eq!(turn_rate, 0.0);
                assert!((velocity[0] + 0.3).abs() < 1e-9 && (velocity[1] - 0.2).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            e.estimate(PredictorKind::Static).unwrap().prediction,
            Prediction::Static
        ));
    }

    /// A patrol along (−1, 1) → (1, 1) → (1, −1) at 0.5 m/s: the corner (1, 1) at t = 4.
    fn patrol(t: f64) -> [f64; 3] {
        if t <= 4.0 {
            [-1.0 + 0.5 * t, 1.0, 0.75]
        } else {
            [1.0, 1.0 - 0.5 * (t - 4.0), 0.75]
        }
    }

    #[test]
    fn after_a_corner_the_turn_rate_estimate_follows_the_new_leg() {
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        // Observed at 60 Hz up to 0.1 s after the corner: the window still holds the old leg.
        for k in 0..=246 {
            let t = k as f64 / 60.0;
            e.observe(t, patrol(t));
        }
        let m = e.estimate(PredictorKind::TurnRate).unwrap();
        match m.prediction {
            Prediction::ConstantVelocity { velocity } => {
                assert!(velocity[0].abs() < 1e-9 && (velocity[1] + 0.5).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        // One second ahead it is where the patrol is (the circle through the corner would put
        // it about half a metre away).
        let t = 246.0 / 60.0 + 1.0;
        let p = m.position_at_f64(t);
        assert!(dist(p, patrol(t)) < 1e-9, "{p:?} vs {:?}", patrol(t));
    }

    #[test]
    fn before_the_corner_it_is_the_old_leg_and_on_a_circle_a_turn() {
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=230 {
            let t = k as f64 / 60.0;
            e.observe(t, patrol(t));
        }
        match e.estimate(PredictorKind::TurnRate).unwrap().prediction {
            Prediction::ConstantTurnRate {
                velocity,
                turn_rate,
            } => {
                assert_eq!(turn_rate, 0.0);
                assert!((velocity[0] - 0.5).abs() < 1e-9 && velocity[1].abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        // The lab's circle at 1.4 rad/s is no manoeuvre: its turn is kept.
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=120 {
            let t = k as f64 / 60.0;
            e.observe(t, [0.5 * (1.4 * t).cos(), 0.5 * (1.4 * t).sin(), 0.75]);
        }
        match e.estimate(PredictorKind::TurnRate).unwrap().prediction {
            Prediction::ConstantTurnRate { turn_rate, .. } => {
                assert!((turn_rate - 1.4).abs() < 1e-9, "ω = {turn_rate}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_corner_is_remembered_as_the_change_of_velocity_across_it() {
        // Before the corner: no manoeuvre. After it, and long after it has left the window: the
        // change from (0.5, 0) to (0, −0.5) m/s, |Δv| = 0.5 √2.
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=230 {
            let t = k as f64 / 60.0;
            e.observe(t, patrol(t));
        }
        assert_eq!(e.largest_manoeuvre(), 0.0);
        for k in 231..=480 {
            let t = k as f64 / 60.0;
            e.observe(t, patrol(t));
        }
        let expected = 0.5 * 2f64.sqrt();
        assert!(
            (e.largest_manoeuvre() - expected).abs() < 1e-9,
            "{} vs {expected}",
            e.largest_manoeuvre()
        );
        // A steady turn, however fast, and a straight line are no manoeuvre.
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=600 {
            let t = k as f64 / 60.0;
            e.observe(t, [0.5 * (1.4 * t).cos(), 0.5 * (1.4 * t).sin(), 0.75]);
        }
        assert_eq!(e.largest_manoeuvre(), 0.0);
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        for k in 0..=600 {
            let t = k as f64 / 60.0;
            e.observe(t, [-1.0 + 0.3 * t, 0.2 * t, 0.75]);
        }
        assert_eq!(e.largest_manoeuvre(), 0.0);
    }

    #[test]
    fn it_never_sees_the_future() {
        let mut e = ObstacleEstimator::new(0.5, 0.5);
        e.observe(1.0, lab(1.0));
        e.observe(0.5, lab(0.5)); // older: ignored
        assert_eq!(e.latest().unwrap().0, 1.0);
        assert!(matches!(
            e.estimate(PredictorKind::TurnRate).unwrap().prediction,
            Prediction::Static
        ));
    }
}
