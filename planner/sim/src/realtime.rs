//! The optimizer in a background thread (paper §III-C): it re-solves from the newest request as
//! soon as its previous solve is done; the control loop reads the newest finished plan whenever it
//! likes and is never blocked by a solve.

use crate::slot::SolveRecord;
use planner::obstacle::ObstacleModel;
use planner::{Budget, Plan, Planner, SolveMode};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

/// What the optimizer should plan from: the newest state, obstacles and goal.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Time of the state, seconds (the clock the obstacle models use).
    pub t0: f64,
    /// Measured UAV position.
    pub start: [f64; 3],
    /// Obstacle predictions.
    pub obstacles: Vec<ObstacleModel>,
    /// Soft margins of the obstacles ([`planner::Planner::set_soft_margins`]; empty for none).
    pub soft_margins: Vec<f64>,
    /// The goal.
    pub goal: [f64; 3],
    /// The waypoints still to visit before the goal, in order ([`planner::Planner::set_waypoints`]);
    /// `None` keeps the planner's.
    pub waypoints: Option<Vec<[f64; 3]>>,
}

#[derive(Default)]
struct State {
    request: Option<PlanRequest>,
    newest: Option<Arc<Plan>>,
    /// Goal of the solve running now.
    running_goal: Option<[f64; 3]>,
    records: Vec<SolveRecord>,
    last_error: Option<String>,
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
    stop: AtomicBool,
    /// Raised when the goal changes under a running solve: the solve stops at its next iteration.
    cancel: Arc<AtomicBool>,
    epoch: Instant,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic in the optimizer thread must not take the control loop down with it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A planner running in its own thread.
pub struct BackgroundOptimizer {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for BackgroundOptimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BackgroundOptimizer")
            .finish_non_exhaustive()
    }
}

impl BackgroundOptimizer {
    /// Starts the thread. `budget` caps every solve (its `cancel` flag is replaced by the
    /// optimizer's own, raised at goal switches).
    pub fn start(mut planner: Planner, budget: Budget) -> Self {
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
            cancel: Arc::new(AtomicBool::new(false)),
            epoch: Instant::now(),
        });
        let s = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("uavtraj-optimizer".into())
            .spawn(move || {
                let budget = Budget {
                    cancel: Some(Arc::clone(&s.cancel)),
                    ..budget
                };
                loop {
                    let request = {
                        let mut st = s.lock();
                        loop {
                            if s.stop.load(Ordering::Relaxed) {
                                return;
                            }
                            if let Some(r) = st.request.take() {
                                st.running_goal = Some(r.goal);
                                // Cleared under the lock: a request for another goal raises it again.
                                s.cancel.store(false, Ordering::Relaxed);
                                break r;
                            }
                            st = s.wake.wait(st).unwrap_or_else(|e| e.into_inner());
                        }
                    };
                    let started = s.epoch.elapsed().as_secs_f64();
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        if planner.data().goal != request.goal {
                            planner.reset();
                        }
                        planner.set_goal(request.goal)?;
                        if let Some(w) = &request.waypoints {
                            if planner.data().waypoints != *w {
                                planner.set_waypoints(w.clone())?;
                            }
                        }
                        planner.set_start(request.start, request.t0)?;
                        planner.set_obstacles(request.obstacles.clone())?;
                        planner.set_soft_margins(request.soft_margins.clone())?;
                        planner.solve(SolveMode::Warm, &budget)
                    }));
                    let available = s.epoch.elapsed().as_secs_f64();
                    let mut st = s.lock();
                    st.running_goal = None;
                    // A newer request for another goal, or past a waypoint this one still
                    // visits, makes the result stale.
                    let stale = st.request.as_ref().is_some_and(|r| {
                        r.goal != request.goal
                            || (r.waypoints.is_some() && r.waypoints != request.waypoints)
                    });
                    match outcome {
                        Ok(Ok(plan)) => {
                            let dropped = stale;
                            st.records.push(SolveRecord {
                                dropped,
                                ..SolveRecord::of_plan(&plan, started, available)
                            });
                            if plan.converged() && !dropped {
                                st.newest = Some(Arc::new(plan));
                            }
                        }
                        Ok(Err(e)) => {
                            st.last_error = Some(e.to_string());
                            st.records.push(failed(started, available, "error"));
                        }
                        Err(_) => {
                            st.last_error = Some("the planner panicked".into());
                            st.records.push(failed(started, available, "panic"));
                        }
                    }
                }
            })
            .ok();
        Self { shared, thread }
    }

    /// Replaces the pending request with a newer one (the optimizer always plans from the newest).
    /// A goal different from the running solve's cancels that solve.
    pub fn request(&self, request: PlanRequest) {
        let mut st = self.shared.lock();
        if st.running_goal.is_some_and(|g| g != request.goal) {
            self.shared.cancel.store(true, Ordering::Relaxed);
        }
        st.request = Some(request);
        drop(st);
        self.shared.wake.notify_one();
    }

    /// The newest converged plan.
    pub fn newest_plan(&self) -> Option<Arc<Plan>> {
        self.shared.lock().newest.clone()
    }

    /// The last error of a solve, if any.
    pub fn last_error(&self) -> Option<String> {
        self.shared.lock().last_error.clone()
    }

    /// Number of finished slots so far.
    pub fn solves(&self) -> usize {
        self.shared.lock().records.len()
    }

    /// The record of the newest finished slot.
    pub fn last_record(&self) -> Option<SolveRecord> {
        self.shared.lock().records.last().cloned()
    }

    /// Whether the optimizer thread is running.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the thread (cancelling a running solve) and returns the record of every slot.
    pub fn stop(mut self) -> Vec<SolveRecord> {
        self.shutdown();
        std::mem::take(&mut self.shared.lock().records)
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.cancel.store(true, Ordering::Relaxed);
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BackgroundOptimizer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn failed(started: f64, available: f64, status: &str) -> SolveRecord {
    SolveRecord {
        started_at: started,
        available_at: available,
        status: status.into(),
        converged: false,
        regular_failed: true,
        infeasible: false,
        soft_margins_given_up: false,
        elastic: None,
        escape: None,
        certified: false,
        refinements: 0,
        warm: false,
        retried_cold: false,
        iterations: 0,
        solve_time_ms: (available - started) * 1e3,
        dropped: false,
        plan: None,
    }
}
