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
//! `Ipopt::SysTime()`, one `getrusage(RUSAGE_SELF)` system call each, and
//! `Ipopt::WallclockTime()`, one `gettimeofday`. `perf stat -e
//! 'syscalls:sys_enter_getrusage' uavtraj run scenarios/lab.toml --duration 30` counted 341 299
//! calls over 3018 iterations (113 per iteration, about 0.44 µs each on the 2-core machine: 6 %
//! of the loop). This module therefore defines the three functions itself: Ipopt's library
//! calls them through its PLT, so the definitions of the executable or of `libuavtraj.so` win
//! over Ipopt's own. [`ipopt_cpu_time`] and [`ipopt_sys_time`] read the calling thread's user
//! and system time (`getrusage(RUSAGE_THREAD)`), and [`ipopt_wallclock_time`] the monotonic
//! clock, once per [`IPOPT_CLOCK_CALLS`] calls of the three on a thread, and answer from that
//! reading in between.
//!
//! The reading is refreshed by a count of calls rather than by its age, because telling its age
//! takes a clock read too: a first version re-read the thread's clocks when the reading was
//! 0.2 ms old, and still read the monotonic clock at every call. Uprobes on the three functions
//! (`perf probe`, `perf stat` of `uavtraj run scenarios/lab.toml --duration 10`, 2026-12-24)
//! counted 112 879 calls over 656 iterations, 172 per iteration; a C loop on the 2-core machine
//! put `clock_gettime(CLOCK_MONOTONIC)` at 33–50 ns, `gettimeofday` at 34–36 ns and
//! `getrusage(RUSAGE_THREAD)` at 0.79–0.80 µs, so about 7 µs per iteration went to the clocks, and
//! with a reading per 256 calls 0.6 µs.
//!
//! Nothing of a solve's answer depends on these clocks: the only limit Ipopt checks against
//! them, `max_cpu_time`, is enforced by [`crate::Solver`] against [`thread_cpu_time`] (Ipopt's
//! own is set to 1e20), and Ipopt 3.11 has no wall-time limit. What changes is Ipopt's timing
//! statistics (`print_timing_statistics`, "Total CPU secs in IPOPT"): they count the solving
//! thread instead of the process, and each timer's start and end are read up to
//! [`IPOPT_CLOCK_CALLS`] calls late (at 172 calls per iteration, about one and a half iterations
//! of the lab problem), so short tasks may read zero and the totals are exact only to that
//! granularity.

use std::cell::Cell;
use std::sync::OnceLock;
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

/// Calls of [`ipopt_cpu_time`], [`ipopt_sys_time`] and [`ipopt_wallclock_time`] on one thread
/// answered from one reading of the clocks (the first of them reads them).
pub const IPOPT_CLOCK_CALLS: u32 = 256;

/// One reading of the thread's clocks, and how many more calls it answers.
#[derive(Debug, Clone, Copy)]
struct Reading {
    /// User CPU seconds of the thread.
    user: f64,
    /// System CPU seconds of the thread.
    system: f64,
    /// Seconds of the monotonic clock since [`wall_origin`].
    wall: f64,
    /// Calls left before the next reading.
    left: u32,
}

thread_local! {
    static LAST_READING: Cell<Option<Reading>> = const { Cell::new(None) };
}

/// The origin of [`ipopt_wallclock_time`]: the first time any thread read it. One for the
/// process, so that the answers of all threads are on the same time axis.
fn wall_origin() -> Instant {
    static ORIGIN: OnceLock<Instant> = OnceLock::new();
    *ORIGIN.get_or_init(Instant::now)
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

/// A fresh reading of all three clocks, good for [`IPOPT_CLOCK_CALLS`] calls.
fn read_clocks() -> Reading {
    let origin = wall_origin();
    let (user, system) = read_rusage();
    Reading {
        user,
        system,
        wall: origin.elapsed().as_secs_f64(),
        left: IPOPT_CLOCK_CALLS,
    }
}

/// The thread's clocks as of the last reading, read again every [`IPOPT_CLOCK_CALLS`] calls.
/// Never goes backwards on one thread.
fn ipopt_clock() -> Reading {
    LAST_READING
        .try_with(|cell| {
            let mut reading = match cell.get() {
                Some(r) if r.left > 0 => r,
                _ => read_clocks(),
            };
            reading.left -= 1;
            cell.set(Some(reading));
            reading
        })
        // Thread-local storage is being torn down: read the clocks directly.
        .unwrap_or_else(|_| read_clocks())
}

/// Ipopt's `Ipopt::CpuTime()` (user CPU seconds), as this crate provides it: the calling thread's,
/// from a reading at most [`IPOPT_CLOCK_CALLS`] calls old (see the module's documentation).
#[export_name = "_ZN5Ipopt7CpuTimeEv"]
pub extern "C" fn ipopt_cpu_time() -> f64 {
    ipopt_clock().user
}

/// Ipopt's `Ipopt::SysTime()` (system CPU seconds), as this crate provides it: the calling
/// thread's, from the same reading as [`ipopt_cpu_time`].
#[export_name = "_ZN5Ipopt7SysTimeEv"]
pub extern "C" fn ipopt_sys_time() -> f64 {
    ipopt_clock().system
}

/// Ipopt's `Ipopt::WallclockTime()` (seconds), as this crate provides it: the monotonic clock's
/// seconds since the first call in the process, from the same reading as [`ipopt_cpu_time`].
/// Ipopt's own reads `gettimeofday`, which can jump; only differences of it are used (its timing
/// statistics).
#[export_name = "_ZN5Ipopt13WallclockTimeEv"]
pub extern "C" fn ipopt_wallclock_time() -> f64 {
    ipopt_clock().wall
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
