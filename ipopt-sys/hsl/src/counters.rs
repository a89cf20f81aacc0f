//! Per-thread counters of the entry points: how often Ipopt analyses, factorizes and solves, how
//! many factorizations needed pivoting, and the time each kind of call took.
//!
//! They are what `uavtraj bench` splits a solve's time with. Each thread has its own (a solve runs
//! on the thread that called `IpoptSolve`), so solves in parallel threads do not mix, and reading
//! them takes no lock. The cost is one clock read at the start and end of each call.

use std::cell::Cell;
use std::time::Instant;

/// Counts and times of the calling thread's calls, since the thread started. Read them with
/// [`current`] or, across the C boundary, with [`crate::uavtraj_kkt_counters`]; subtract two
/// readings to measure a stretch of work.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// `ma27ad_` calls.
    pub analyses: u64,
    /// `ma27bd_` calls.
    pub factorizations: u64,
    /// Factorizations that took the pivoted (multifrontal) path because the unpivoted attempt
    /// failed the threshold test, successful or not.
    pub pivoted: u64,
    /// Factorizations that ended in an error (singular, storage too small, bad input).
    pub failed: u64,
    /// `ma27cd_` calls.
    pub solves: u64,
    /// Time in `ma27ad_`, nanoseconds.
    pub analysis_ns: u64,
    /// Time in `ma27bd_`, nanoseconds.
    pub factorization_ns: u64,
    /// Time in `ma27cd_`, nanoseconds.
    pub solve_ns: u64,
}

impl Counters {
    /// The work done between `earlier` and `self` (field by field, saturating).
    pub fn since(&self, earlier: &Counters) -> Counters {
        Counters {
            analyses: self.analyses.saturating_sub(earlier.analyses),
            factorizations: self.factorizations.saturating_sub(earlier.factorizations),
            pivoted: self.pivoted.saturating_sub(earlier.pivoted),
            failed: self.failed.saturating_sub(earlier.failed),
            solves: self.solves.saturating_sub(earlier.solves),
            analysis_ns: self.analysis_ns.saturating_sub(earlier.analysis_ns),
            factorization_ns: self
                .factorization_ns
                .saturating_sub(earlier.factorization_ns),
            solve_ns: self.solve_ns.saturating_sub(earlier.solve_ns),
        }
    }
}

thread_local! {
    static COUNTERS: Cell<Counters> = const {
        Cell::new(Counters {
            analyses: 0,
            factorizations: 0,
            pivoted: 0,
            failed: 0,
            solves: 0,
            analysis_ns: 0,
            factorization_ns: 0,
            solve_ns: 0,
        })
    };
}

/// The calling thread's counters.
pub fn current() -> Counters {
    COUNTERS.with(Cell::get)
}

/// Adds to the calling thread's counters.
pub(crate) fn record(update: impl FnOnce(&mut Counters)) {
    COUNTERS.with(|c| {
        let mut v = c.get();
        update(&mut v);
        c.set(v);
    });
}

/// Nanoseconds since `start`, saturating.
pub(crate) fn elapsed_ns(start: Instant) -> u64 {
    u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX)
}

/// Counts of the work the per-thread [`crate::cache`] saved, kept apart from [`Counters`]
/// (whose C layout the `ipopt` crate mirrors). Read them with [`current_reuse`] or, across
/// the C boundary, with [`crate::uavtraj_kkt_reuse_counters`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Reuse {
    /// `ma27ad_` calls answered from the cache (same pattern as an earlier analysis).
    pub analyses_reused: u64,
}

impl Reuse {
    /// The work saved between `earlier` and `self` (field by field, saturating).
    pub fn since(&self, earlier: &Reuse) -> Reuse {
        Reuse {
            analyses_reused: self.analyses_reused.saturating_sub(earlier.analyses_reused),
        }
    }
}

thread_local! {
    static REUSE: Cell<Reuse> = const {
        Cell::new(Reuse { analyses_reused: 0 })
    };
}

/// The calling thread's [`Reuse`] counters.
pub fn current_reuse() -> Reuse {
    REUSE.with(Cell::get)
}

/// Adds to the calling thread's [`Reuse`] counters.
pub(crate) fn record_reuse(update: impl FnOnce(&mut Reuse)) {
    REUSE.with(|c| {
        let mut v = c.get();
        update(&mut v);
        c.set(v);
    });
}
