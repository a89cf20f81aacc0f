//! CPU time of the calling thread.
//!
//! Ipopt's `max_cpu_time` reads the CPU time of the whole *process*. With solves running in
//! parallel threads (the built-in linear solver needs no lock), or next to a busy control loop,
//! that clock runs several times faster than the solve's own, and solves stop with
//! "maximum CPU time exceeded" long before they used their budget. [`crate::Solver`] therefore
//! enforces `max_cpu_time` itself against this thread's clock.

use std::time::Duration;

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
