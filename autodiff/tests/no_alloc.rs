//! The evaluation path (f, ∇f, g, J, H through the `ipopt::Problem` methods) never allocates.
//!
//! This binary installs a counting global allocator; only allocations made by the measuring thread
//! inside the window count, so the test harness's own threads cannot disturb it.

mod common;

use common::{hs071_elements, planner_point, planner_shaped};
use ipopt::Problem;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Const-initialized and without destructor: reading it never allocates.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if MEASURING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every method forwards to the system allocator with the caller's arguments unchanged, so
// `System`'s guarantees are ours; the counting touches only an atomic and a const thread-local.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded unchanged (see above).
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f` and returns how many allocations this thread made meanwhile.
fn allocations_in(f: impl FnOnce()) -> usize {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    MEASURING.with(|m| m.set(true));
    f();
    MEASURING.with(|m| m.set(false));
    ALLOCATIONS.load(Ordering::SeqCst)
}

/// Evaluates everything at `points` in the orders Ipopt uses (and the Hessian first), writing
/// into preallocated buffers; returns a checksum so the work cannot be optimized away.
fn evaluate_all(problem: &mut dyn Problem, points: &[Vec<f64>], bufs: &mut Buffers) -> f64 {
    let mut sum = 0.0;
    for (k, x) in points.iter().enumerate() {
        let sigma = 1.0 + k as f64;
        if k % 2 == 0 {
            sum += problem.objective(x, true).expect("f");
            problem.constraints(x, false, &mut bufs.g).expect("g");
            problem
                .objective_gradient(x, false, &mut bufs.grad)
                .expect("grad");
            problem.jacobian_values(x, false, &mut bufs.jac).expect("J");
            problem
                .hessian_values(x, false, sigma, &bufs.lambda, true, &mut bufs.hess)
                .expect("H");
        } else {
            problem
                .hessian_values(x, true, sigma, &bufs.lambda, true, &mut bufs.hess)
                .expect("H");
            problem.jacobian_values(x, false, &mut bufs.jac).expect("J");
            problem
                .objective_gradient(x, false, &mut bufs.grad)
                .expect("grad");
            problem.constraints(x, false, &mut bufs.g).expect("g");
            sum += problem.objective(x, false).expect("f");
        }
        // Same point, other multipliers.
        problem
            .hessian_values(x, false, 0.5, &bufs.lambda, true, &mut bufs.hess)
            .expect("H");
        sum += bufs
            .g
            .iter()
            .chain(&bufs.grad)
            .chain(&bufs.jac)
            .chain(&bufs.hess)
            .sum::<f64>();
    }
    sum
}

struct Buffers {
    g: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    hess: Vec<f64>,
    lambda: Vec<f64>,
}

impl Buffers {
    fn for_problem(p: &dyn Problem) -> Self {
        let m = p.num_constraints();
        Self {
            g: vec![0.0; m],
            grad: vec![0.0; p.num_variables()],
            jac: vec![0.0; p.jacobian_nonzeros()],
            hess: vec![0.0; p.hessian_nonzeros()],
            lambda: (0..m).map(|i| (i as f64 * 0.37).sin()).collect(),
        }
    }
}

#[test]
fn evaluation_does_not_allocate() {
    // The counter works: an allocation inside the window is seen.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);

    let nodes = 12;
    let mut planner = planner_shaped(nodes).nlp;
    let points: Vec<Vec<f64>> = (0..4)
        .map(|k| planner_point(nodes, 0.1 * k as f64))
        .collect();
    let mut bufs = Buffers::for_problem(&planner);
    // Warm-up outside the window (nothing should be lazily allocated, but be fair).
    let expected = evaluate_all(&mut planner, &points, &mut bufs);
    let mut sum = 0.0;
    let count = allocations_in(|| sum = evaluate_all(&mut planner, &points, &mut bufs));
    assert_eq!(count, 0, "planner-shaped problem allocated {count} times");
    assert_eq!(sum, expected);
    assert!(bufs.hess.iter().any(|&v| v != 0.0));

    let mut hs = hs071_elements();
    let points = vec![vec![1.0, 5.0, 5.0, 1.0], vec![1.3, 4.1, 3.7, 1.9]];
    let mut bufs = Buffers::for_problem(&hs);
    let count = allocations_in(|| sum = evaluate_all(&mut hs, &points, &mut bufs));
    assert_eq!(count, 0, "HS071 allocated {count} times");
    assert!(sum.is_finite() && sum != 0.0);
}
