//! Per-thread memory of the sparsity patterns the calling thread has analysed and factorized.
//!
//! Ipopt sends the same pattern (`N`, `NZ`, `IRN`, `ICN`) to `ma27ad_` at the start of every
//! solve and to `ma27bd_` at every iteration, with new values each time. What only depends on
//! the pattern is kept here, keyed on an exact copy of it (compared entry by entry, so a
//! different pattern can never be mistaken for a known one), for the few most recently used
//! patterns of each thread:
//!
//! * the analysis (`ma27ad_`): pivot order, `IKEEP` and storage sizes, computed once per
//!   pattern ([`analyse`]);
//! * the [`Plan`] of its factorizations: the permuted matrix's pattern, where each entry goes,
//!   the elimination tree, the supernodes ([`with_plan`]);
//!
//! The work arrays of the factorization ([`Scratch`]) are kept per thread too, so that once
//! they have grown to the problem a factorization allocates nothing.
//!
//! Each thread has its own memory (a solve runs on the thread that called `IpoptSolve`), so no
//! lock is taken and parallel solves cannot see each other's patterns.

use crate::{Analysis, Plan, Scratch};
use std::cell::RefCell;

/// Patterns remembered per thread (most recently used first).
pub const CAPACITY: usize = 4;

/// A pattern as `ma27bd_` sees it: order, entries and the pivot order it is factorized in.
struct Key {
    n: usize,
    irn: Vec<i32>,
    icn: Vec<i32>,
    order: Vec<i32>,
}

impl Key {
    fn matches(&self, n: usize, irn: &[i32], icn: &[i32], order: &[i32]) -> bool {
        self.n == n && self.irn == irn && self.icn == icn && self.order == order
    }
}

struct Entry {
    key: Key,
    plan: Plan,
}

thread_local! {
    static FACTORED: RefCell<Vec<Entry>> = const { RefCell::new(Vec::new()) };
    static SCRATCH: RefCell<Option<Scratch>> = const { RefCell::new(None) };
}

/// Runs `f` on the calling thread's [`Plan`] of the pattern (`n`, `irn`, `icn`,
/// pivot order `order`), made the first time the pattern is seen, and on the thread's work
/// arrays. `None` (and `f` not run) if `order` is not a valid pivot order.
pub fn with_plan<R>(
    n: usize,
    irn: &[i32],
    icn: &[i32],
    order: &[i32],
    f: impl FnOnce(&mut Plan, &mut Scratch) -> R,
) -> Option<R> {
    let with_scratch = |plan: &mut Plan| {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut scratch) => f(plan, scratch.get_or_insert_with(Scratch::default)),
            // Not reachable (no entry point calls another), but never worth a panic.
            Err(_) => f(plan, &mut Scratch::default()),
        })
    };
    FACTORED.with(|cell| {
        let Ok(mut entries) = cell.try_borrow_mut() else {
            let mut plan = Plan::new(n, irn, icn, order)?;
            return Some(with_scratch(&mut plan));
        };
        match entries
            .iter()
            .position(|e| e.key.matches(n, irn, icn, order))
        {
            Some(i) => entries[..=i].rotate_right(1),
            None => {
                let plan = Plan::new(n, irn, icn, order)?;
                entries.truncate(CAPACITY - 1);
                entries.insert(
                    0,
                    Entry {
                        key: Key {
                            n,
                            irn: irn.to_vec(),
                            icn: icn.to_vec(),
                            order: order.to_vec(),
                        },
                        plan,
                    },
                );
            }
        }
        Some(with_scratch(&mut entries[0].plan))
    })
}

/// An analysis of one pattern: its input (`use_given` and, if so, the order given in
/// `IKEEP(1..N)`) and everything it wrote.
struct Analysed {
    n: usize,
    irn: Vec<i32>,
    icn: Vec<i32>,
    given: Option<Vec<i32>>,
    ikeep: Vec<i32>,
    analysis: Analysis,
    ignored: usize,
}

thread_local! {
    static ANALYSED: RefCell<Vec<Analysed>> = const { RefCell::new(Vec::new()) };
}

/// [`crate::analyse`], answered from the calling thread's memory when the same pattern (and,
/// with `use_given`, the same given order) was analysed before: the same `IKEEP` and sizes,
/// copied. The second value tells whether it was.
pub fn analyse(
    n: usize,
    irn: &[i32],
    icn: &[i32],
    ikeep: &mut [i32],
    use_given: bool,
) -> (Result<(Analysis, usize), i32>, bool) {
    let given: Option<Vec<i32>> = use_given.then(|| ikeep.get(..n).unwrap_or(&[]).to_vec());
    let hit = ANALYSED.with(|cell| {
        let mut entries = cell.try_borrow_mut().ok()?;
        let i = entries
            .iter()
            .position(|e| e.n == n && e.irn == irn && e.icn == icn && e.given == given)?;
        entries[..=i].rotate_right(1);
        let e = &entries[0];
        ikeep.get_mut(..e.ikeep.len())?.copy_from_slice(&e.ikeep);
        Some((e.analysis, e.ignored))
    });
    if let Some(found) = hit {
        return (Ok(found), true);
    }
    let result = crate::analyse(n, irn, icn, ikeep, use_given);
    if let Ok((analysis, ignored)) = result {
        ANALYSED.with(|cell| {
            if let Ok(mut entries) = cell.try_borrow_mut() {
                entries.truncate(CAPACITY - 1);
                entries.insert(
                    0,
                    Analysed {
                        n,
                        irn: irn.to_vec(),
                        icn: icn.to_vec(),
                        given,
                        ikeep: ikeep.to_vec(),
                        analysis,
                        ignored,
                    },
                );
            }
        });
    }
    (result, false)
}

/// Forgets every pattern of the calling thread (after a caught panic, say).
pub fn clear() {
    FACTORED.with(|cell| {
        if let Ok(mut entries) = cell.try_borrow_mut() {
            entries.clear();
        }
    });
    SCRATCH.with(|cell| {
        if let Ok(mut scratch) = cell.try_borrow_mut() {
            *scratch = None;
        }
    });
    ANALYSED.with(|cell| {
        if let Ok(mut entries) = cell.try_borrow_mut() {
            entries.clear();
        }
    });
}
