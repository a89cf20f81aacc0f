//! The closed loop on the wall clock, with the optimizer in a background thread.
//! A test binary of its own: solves are serialized process-wide, so another test solving in the
//! same process would steal the optimizer's time.

use sim::closed_loop::{run, Clock, LoopConfig};
use sim::scenario::Scenario;

#[test]
fn in_real_time_the_rates_beat_the_paper() {
    let mut s = Scenario::lab();
    s.experiment.duration_s = 5.0;
    s.experiment.control_rate_hz = 100.0;
    let mut c = LoopConfig::from_scenario(&s);
    c.clock = Clock::RealTime;
    let r = run(&s, &c, None).unwrap().summary;
    assert!(r.optimizer_hz > 10.0, "optimizer {} Hz", r.optimizer_hz);
    assert!(r.control_hz > 60.0, "control {} Hz", r.control_hz);
    assert_eq!(r.collisions, 0);
}
