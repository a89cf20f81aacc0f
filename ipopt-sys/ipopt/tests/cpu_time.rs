//! `max_cpu_time` counts the CPU time of the solving thread, not of the whole process (Ipopt's
//! own clock), so parallel solves and busy neighbours cannot end a solve early.

use ipopt::test_problems::Hs071;
use ipopt::{thread_cpu_time, Control, IterationInfo, Options, Solver, Start, Status};
use std::time::Duration;

/// Burns `d` of this thread's CPU time. (Burning wall time instead made the counts depend on how
/// busy the machine was: under load 60 ms of wall time are less CPU, and the solve ran on.)
fn burn(d: Duration) {
    let start = thread_cpu_time().expect("thread clock");
    let mut acc = 1u64;
    while thread_cpu_time().expect("thread clock") - start < d {
        for _ in 0..1000 {
            acc = acc.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
    }
    std::hint::black_box(acc);
}

fn solver(limit: f64) -> Solver {
    Solver::new(
        Options::new()
            .with("tol", 1e-10)
            .with("max_cpu_time", limit),
    )
    .expect("options")
}

#[test]
fn cpu_burnt_by_other_threads_does_not_count() {
    // Every iteration another thread burns 60 ms of CPU while this one waits for it: the
    // process's CPU clock passes the 0.25 s limit after five iterations, this thread's never.
    let mut observer = |_: &IterationInfo| {
        std::thread::spawn(|| burn(Duration::from_millis(60)))
            .join()
            .expect("burner");
        Control::Continue
    };
    let sol = solver(0.25)
        .solve(&mut Hs071, Start::Cold, Some(&mut observer))
        .expect("solve");
    assert_eq!(sol.status, Status::SolveSucceeded);
    assert!(
        sol.stats.iterations >= 5,
        "{} iterations",
        sol.stats.iterations
    );
}

#[test]
fn cpu_burnt_by_the_solving_thread_counts() {
    let mut observer = |_: &IterationInfo| {
        burn(Duration::from_millis(60));
        Control::Continue
    };
    let sol = solver(0.1)
        .solve(&mut Hs071, Start::Cold, Some(&mut observer))
        .expect("solve");
    assert_eq!(sol.status, Status::MaximumCpuTimeExceeded);
    assert!(
        (1..=3).contains(&sol.stats.iterations),
        "stopped after {} iterations",
        sol.stats.iterations
    );
}

/// Where the process's dynamic linker resolves `name` from the global scope, which is where
/// `libipopt.so`'s calls through its PLT go.
fn resolved(name: &std::ffi::CStr) -> usize {
    // SAFETY: `name` is a NUL-terminated string; RTLD_DEFAULT searches the global scope and only
    // returns an address (null when the symbol is nowhere).
    unsafe { libc::dlsym(libc::RTLD_DEFAULT, name.as_ptr()) as usize }
}

#[test]
fn ipopts_own_timers_read_this_crates_clock() {
    // Load and use Ipopt first, so that its library is in the global scope.
    let sol = solver(10.0)
        .solve(&mut Hs071, Start::Cold, None)
        .expect("solve");
    assert_eq!(sol.status, Status::SolveSucceeded);
    assert_eq!(
        resolved(c"_ZN5Ipopt7CpuTimeEv"),
        ipopt::ipopt_cpu_time as *const () as usize,
        "Ipopt::CpuTime() resolves to Ipopt's own getrusage clock"
    );
    assert_eq!(
        resolved(c"_ZN5Ipopt7SysTimeEv"),
        ipopt::ipopt_sys_time as *const () as usize,
        "Ipopt::SysTime() resolves to Ipopt's own getrusage clock"
    );
    assert_eq!(
        resolved(c"_ZN5Ipopt13WallclockTimeEv"),
        ipopt::ipopt_wallclock_time as *const () as usize,
        "Ipopt::WallclockTime() resolves to Ipopt's own gettimeofday clock"
    );
}

/// The three clocks of Ipopt's timers, counting the calls made on this thread: on a new thread
/// the first call reads the clocks, and so does every `IPOPT_CLOCK_CALLS`-th after it.
mod clock {
    use std::cell::Cell;

    thread_local! {
        static CALLS: Cell<u32> = const { Cell::new(0) };
    }

    fn count() {
        CALLS.with(|c| c.set(c.get() + 1));
    }

    pub fn cpu() -> f64 {
        count();
        ipopt::ipopt_cpu_time()
    }

    pub fn sys() -> f64 {
        count();
        ipopt::ipopt_sys_time()
    }

    pub fn wall() -> f64 {
        count();
        ipopt::ipopt_wallclock_time()
    }

    /// Calls the clocks until the next call reads them afresh.
    pub fn use_up_the_reading() {
        while !CALLS
            .with(Cell::get)
            .is_multiple_of(ipopt::IPOPT_CLOCK_CALLS)
        {
            wall();
        }
    }
}

/// Runs `f` on a new thread, whose clock readings start afresh.
fn on_a_new_thread(f: impl FnOnce() + Send + 'static) {
    std::thread::spawn(f).join().expect("test thread");
}

#[test]
fn ipopts_clock_is_read_once_per_so_many_calls() {
    on_a_new_thread(|| {
        // The first call reads the clocks; the next IPOPT_CLOCK_CALLS − 1 calls of any of the
        // three answer from that reading, however much time passes, and the call after them
        // reads again.
        let (wall, cpu, sys) = (clock::wall(), clock::cpu(), clock::sys());
        std::thread::sleep(Duration::from_millis(20));
        burn(Duration::from_millis(20));
        for k in 3..ipopt::IPOPT_CLOCK_CALLS {
            match k % 3 {
                0 => assert_eq!(clock::wall(), wall),
                1 => assert_eq!(clock::cpu(), cpu),
                _ => assert_eq!(clock::sys(), sys),
            }
        }
        let later = clock::wall();
        assert!(
            (0.039..1.0).contains(&(later - wall)),
            "the wall clock moved {} s over 40 ms",
            later - wall
        );
        let used = clock::cpu() + clock::sys() - cpu - sys;
        assert!(
            (0.019..0.5).contains(&used),
            "Ipopt's clock moved {used} s over 20 ms of work"
        );
    });
}

#[test]
fn ipopts_clock_counts_this_thread_only() {
    on_a_new_thread(|| {
        // User plus system time: the kernel splits a thread's CPU time between the two by
        // sampling, and `burn` spends part of its time in `clock_gettime`.
        let ipopt_clock = || clock::cpu() + clock::sys();
        let t0 = ipopt_clock();
        let w0 = clock::wall();
        let c0 = thread_cpu_time().expect("thread clock");
        // Another thread burns 80 ms while this one waits: the process's CPU time grows by
        // that much, this thread's does not; the wall clock does.
        std::thread::spawn(|| burn(Duration::from_millis(80)))
            .join()
            .expect("burner");
        clock::use_up_the_reading();
        let waited = ipopt_clock() - t0;
        assert!(waited < 0.02, "waiting counted {waited} s");
        let wall = clock::wall() - w0;
        assert!(
            wall >= 0.08,
            "the wall clock moved {wall} s over 80 ms of work"
        );
        burn(Duration::from_millis(80));
        clock::use_up_the_reading();
        let worked = ipopt_clock() - t0;
        let used = (thread_cpu_time().expect("thread clock") - c0).as_secs_f64();
        assert!(
            (worked - used).abs() <= 1e-3,
            "Ipopt's clock moved {worked} s while this thread used {used} s"
        );
    });
}
