//! CPU time of the calling thread, and the clock Ipopt's own timers read.
//!
//! Ipopt's `max_cpu_time` reads the CPU time of the whole *process*. With solves running in
//! parallel threads (the built-in linear solver needs no lock), or next to a busy control loop,
//! that clock runs several times faster than the solve's own, and solves stop with
//! "maximum CPU time exceeded" long before they used their budget. [`crate::Solver`] therefore
//! enforces `max_cpu_time` itself against this thread's clock.
//!
//! Ipopt 3.11 also times every step of every iteration (its `TimedTask`s, always on; 3.11 has no
//! `timing_statistics` option), and each start and end of a timer reads `Ipopt::CpuTime()` and
//! `Ipopt::SysTime()`, one `getrusage(RUSAGE_SELF)` system call each. `perf stat -e
//! 'syscalls:sys_enter_getrusage' uavtraj run scenarios/lab.toml --duration 30` counted 341 299
//! calls over 3018 iterations (113 per iteration, about 0.44 µs each on the 2-core machine: 6 %
//! of the loop). This module therefore defines those two functions itself: Ipopt's library
//! calls them through its PLT, so the definitions of the executable or of `libuavtraj.so` win
//! over Ipopt's own. [`ipopt_cpu_time`] and [`ipopt_sys_time`] read the calling thread's user
//! and system time (`getrusage(RUSAGE_THREAD)`) at most once per [`IPOPT_CLOCK_REFRESH`] of
//! monotonic time and answer from that reading in between. Nothing of a solve's answer depends
//! on them: the only limit Ipopt checks against its clock, `max_cpu_time`, is enforced by
//! [`crate::Solver`] against [`thread_cpu_time`] (Ipopt's own is set to 1e20). What changes is
//! Ipopt's timing statistics (`print_timing_statistics`, "Total CPU secs in IPOPT"): they count
//! the solving thread instead of the process, in steps of up to [`IPOPT_CLOCK_REFRESH`].

use std::cell::Cell;
use std::time::{Duration, Instant};

/// CPU time consumed by the calling thread so far, or `None` where the clock is unavailable.
pub fn thread_cpu_time() -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes into it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// Longest time [`ipopt_cpu_time`] and [`ipopt_sys_time`] answer from one reading of the thread's
/// clocks: 0.2 ms, against solves of 1 ms and more.
pub const IPOPT_CLOCK_REFRESH: Duration = Duration::from_micros(200);

/// One reading of the thread's clocks: when it was taken, user seconds, system seconds.
type Reading = (Instant, f64, f64);

thread_local! {
    static LAST_READING: Cell<Option<Reading>> = const { Cell::new(None) };
}

/// User and system CPU seconds of the calling thread, from `getrusage(RUSAGE_THREAD)` (or the
/// process's, where that fails; both as Ipopt 3.11's `CpuTime`/`SysTime` read them).
fn read_rusage() -> (f64, f64) {
    let seconds = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    for who in [libc::RUSAGE_THREAD, libc::RUSAGE_SELF] {
        // SAFETY: an all-zero `rusage` is a valid value (plain integers and timevals).
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: `usage` is a valid, writable rusage; getrusage only writes into it.
        if unsafe { libc::getrusage(who, &mut usage) } == 0 {
            return (seconds(usage.ru_utime), seconds(usage.ru_stime));
        }
    }
    (0.0, 0.0)
}

/// The thread's (user, system) CPU seconds, read again when the last reading is older than
/// [`IPOPT_CLOCK_REFRESH`]. Never goes backwards on one thread.
fn ipopt_clock() -> (f64, f64) {
    let now = Instant::now();
    LAST_READING
        .try_with(|cell| match cell.get() {
            Some((at, user, system)) if now.saturating_duration_since(at) < IPOPT_CLOCK_REFRESH => {
                (user, system)
            }
            _ => {
                let (user, system) = read_rusage();
                cell.set(Some((now, user, system)));
                (user, system)
            }
        })
        // Thread-local storage is being torn down: read the clock directly.
        .unwrap_or_else(|_| read_rusage())
}

/// Ipopt's `Ipopt::CpuTime()` (user CPU seconds), as this crate provides it: the calling thread's,
/// from a reading at most [`IPOPT_CLOCK_REFRESH`] old (see the module's documentation).
#[export_name = "_ZN5Ipopt7CpuTimeEv"]
pub extern "C" fn ipopt_cpu_time() -> f64 {
    ipopt_clock().0
}

/// Ipopt's `Ipopt::SysTime()` (system CPU seconds), as this crate provides it: the calling
/// thread's, from the same reading as [`ipopt_cpu_time`].
#[export_name = "_ZN5Ipopt7SysTimeEv"]
pub extern "C" fn ipopt_sys_time() -> f64 {
    ipopt_clock().1
}

#[cfg(test)]
mod tests {
    use super::thread_cpu_time;

    #[test]
    fn the_thread_clock_advances_with_work_and_not_with_sleep() {
        let t0 = thread_cpu_time().expect("thread clock");
        std::thread::sleep(std::time::Duration::from_millis(50));
        let slept = thread_cpu_time().expect("thread clock") - t0;
        let mut acc = 0u64;
        let start = std::time::Instant::now();
        while start.elapsed() < std::time::Duration::from_millis(50) {
            acc = acc.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(acc);
        let worked = thread_cpu_time().expect("thread clock") - t0 - slept;
        assert!(
            slept < std::time::Duration::from_millis(20),
            "sleeping used {slept:?}"
        );
        assert!(
            worked > std::time::Duration::from_millis(5),
            "busy loop used {worked:?}"
        );
    }
}
