//! A thread-safe sparse symmetric-indefinite solver behind HSL MA27's Fortran interface.
//!
//! Ipopt's HSL loader (`linear_solver ma27` in a build without HSL compiled in) `dlopen`s
//! `libhsl.so` and looks up `ma27id_`, `ma27ad_`, `ma27bd_` and `ma27cd_`. This crate builds
//! such a library (`libhsl.so`, SONAME `libhsl.so`) with its own algorithms, written in Rust:
//!
//! * [`ma27ad_`] — analysis: a minimum-degree fill-reducing order of the symmetric pattern,
//!   postordered along its elimination tree, the supernodes (fronts) and the exact storage the
//!   factors need without delayed pivots (`INFO(5)`, `INFO(6)`).
//! * [`ma27bd_`] — factorization: first a simplicial LDLᵀ in the analysed order without
//!   pivoting, accepted when no pivot is tiny or non-finite and, at `u = CNTL(1)` above
//!   Ipopt's default `1e-8`, every entry passes MA27's threshold test (`|L| ≤ 1/u`, `u`
//!   clamped to `[1e-6, ½]`); at `u ≤ 1e-8` it accepts any growth
//!   ([`UNBOUNDED_GROWTH_UP_TO`]: Ipopt refines every solve and raises `CNTL(1)` where
//!   refinement fails). It is the cheapest route for small fronts; with the growth test every
//!   warm lab factorization near a solution failed it (multipliers past `1/u`), without it
//!   2326 of 2336 calls of a 30 s lab record at N = 16 take it. With the growth test on it only
//!   runs when `L`'s longest column is shorter than [`SIMPLICIAL_MAX_COLUMN`] (above that, the
//!   lab from N = 20, it fails too often for its cost); without the test it runs at any length
//!   (691 of the 720 calls of a receding N = 64 record factor on it, at half the pivoted path's
//!   time). Otherwise, or when it fails, a multifrontal LDLᵀ over the
//!   supernodes with threshold pivoting (1×1 and 2×2 pivots, `u ≥ 1e-4`) that delays to the
//!   parent front the variables no acceptable pivot can be found for (see [`multifrontal`]).
//!   `INFO(15)` is the exact number of negative eigenvalues. A matrix that leaves a pivot of at most
//!   [`ZERO_PIVOT_ROW_RELATIVE`] (1e-20) times its row's largest entry, or of at most `CNTL(3)`,
//!   is singular (`INFO(1) = -5`), which Ipopt answers with regularization: the solver never
//!   perturbs the matrix itself.
//! * [`ma27cd_`] — solve with the factors.
//! * [`ma27id_`] — default controls.
//!
//! Ipopt's loader tolerates missing symbols of the other HSL codes (MA57, MA77, MA86, MA97, MC19,
//! MC68: their `LSL_isXXavailable` just return false), so nothing else is exported. MC19 scaling
//! (`linear_system_scaling mc19`) is therefore unavailable and must stay off: Ipopt would abort
//! the process when it tries to call it (the `ipopt` crate sets `linear_system_scaling none`).
//!
//! Beside MA27's four, the library exports three symbols of its own, which the `ipopt` crate
//! looks up: [`uavtraj_kkt_version`] (the marker that tells it from a real HSL library),
//! [`uavtraj_kkt_counters`] and [`uavtraj_kkt_reuse_counters`]. Their names and the marker's
//! text are the library's C ABI, not the crate's name: they keep the `uavtraj_kkt` prefix from
//! before the crate was named `hsl`, which also keeps them out of HSL's own `hsl_` namespace.
//!
//! # State and threads
//! All the state of a factorization lives in the caller's arrays `A`, `IW`, `IKEEP` (layouts
//! below); the library has no shared global or static data, and can run on any number of
//! threads at once. What it keeps is per thread and only saves work: the [`counters`], and the
//! [`cache`] of the last few sparsity patterns the thread analysed and factorized (an analysis
//! of the same pattern is copied, not recomputed; a factorization reuses the pattern's [`Plan`]
//! and the thread's work arrays, so once they have grown it allocates nothing). The cache is
//! keyed on an exact copy of `N`, `IRN`, `ICN` (and the pivot order), so a changed pattern is
//! never mistaken for a known one; its memory stays with the thread until it exits. Every entry
//! point catches panics: nothing unwinds into the caller (`INFO(1) = -99`, or a NaN solution
//! from `ma27cd_`), and a caught panic clears the thread's cache. The one process-wide thing is
//! the optional [`record`] of the factorizations' inputs, a file opened (and locked per call)
//! only when `UAVTRAJ_KKT_RECORD` is set.
//!
//! # CPU features
//! The numeric kernels ([`multifrontal::factor_in`], [`supernodal::factor_in`],
//! [`sparse::factor_rows`], both triangular solves) are compiled twice, for the x86-64 baseline
//! (SSE2: two `f64` lanes) and for AVX2 + FMA (four), and the first call picks the copy the CPU
//! runs (the `multiversion` crate: one feature detection per process, then an atomic load per
//! call). Both copies are one source with the same operations in the same order (Rust neither
//! fuses a multiply and an add nor reorders a sum on its own), so they give the same factors bit
//! for bit: on the 58 recorded `ma27bd_` calls of a cold lab solve at N = 16 and 64, the pivoted
//! factors' digests of the build before and after are equal, natively (AVX2) and under
//! `qemu-x86_64 -cpu Westmere`, which has no AVX2 (digests from `examples/replay.rs`), and the
//! lab run's `trajectory.csv` is byte-identical with either build's `libhsl.so` (`uavtraj run
//! scenarios/lab.toml --out DIR`; the performance log's twenty-fourth step). The bits do depend
//! on the CPU through faer, which picks its own SIMD kernels at run time: those digests differ
//! between the two CPUs, with either build. On the same records, a factorization as `ma27bd_` does it took
//! 743 µs instead of 1097 at N = 64 and 89 instead of 119 at N = 16 (medians of 6 alternating
//! runs, AMD EPYC with AVX-512). `scripts/test-baseline-cpu` runs this crate's tests under qemu
//! on a CPU without AVX2, so the baseline copies are tested too.
//!
//! # `INFO(1)` values
//! | value | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | (`ma27ad_`) entries with an index outside `1..=N` were ignored; `INFO(2)` counts them |
//! | -1 | `N < 1` |
//! | -2 | `NZ < 0` |
//! | -3 | `LIW` too small; `INFO(2)` = the size needed |
//! | -4 | `LA` too small; `INFO(2)` = the size needed |
//! | -5 | the matrix is singular (a zero pivot, as above); `INFO(2)` = pivots found before |
//! | -7 | `IKEEP` does not hold a valid pivot order (call `ma27ad_` first) |
//! | -99 | internal error (a caught panic) |
//!
//! After `-3`/`-4` the caller grows the array and calls `ma27bd_` again with the matrix values
//! refilled in `A(1..NZ)` (they may have been overwritten), as Ipopt does.
//!
//! # Storage after `ma27bd_`
//! `IW(1)` = layout tag (1 simplicial, 3 multifrontal, 0 invalid), `IW(2)` = `N`, `IW(3)` =
//! nonzeros of `L` (simplicial) or number of fronts (multifrontal), then the pivot order (`N`,
//! 0-based original index of each position). Simplicial: `IW` continues with the column pointers
//! (`N + 1`) and row indices of `L`; `A` holds `D` (`N`) then `L`. Multifrontal: `IW` continues
//! with the integer part of [`multifrontal::Factors`] and `A` holds its real part. `MAXFRT` is
//! set to `N` (Ipopt sizes `W` of `ma27cd_` by it, and the solve uses it to permute).
//! `INFO(14)` = 2×2 pivots, `INFO(15)` = negative eigenvalues, `INFO(16)` = delayed pivots (not
//! an MA27 field). `INFO(5)`/`INFO(6)` from the analysis cover both layouts without delays.

pub mod cache;
pub mod counters;
pub mod multifrontal;
pub mod ordering;
pub mod record;
pub mod sparse;
pub mod supernodal;

use multifrontal::Supernodes;
use sparse::UpperCsc;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// Length of MA27's `ICNTL`.
pub const ICNTL_LEN: usize = 30;
/// Length of MA27's `CNTL`.
pub const CNTL_LEN: usize = 5;
/// Length of MA27's `INFO`.
pub const INFO_LEN: usize = 20;

const TAG_INVALID: i32 = 0;
const TAG_SIMPLICIAL: i32 = 1;
const TAG_MULTIFRONTAL: i32 = 3;
const HEADER: usize = 3;

/// A pivot is zero when `|d| ≤ ZERO_PIVOT_ROW_RELATIVE · max_j |a_kj|` (its row in the original
/// matrix), or `≤ CNTL(3)`.
///
/// Close to MA27's own rule, under which only a pivot of exactly zero (or `≤ CNTL(3)`, 0 by
/// default and in Ipopt) is zero. A 1×1 pivot must pass the threshold test `|d| ≥ u·γ` as well,
/// so a tiny pivot beside larger entries of its column is delayed, not accepted. The row's largest
/// original entry says little about a pivot's rounding error: near a solution a KKT row can hold
/// an entry of 1e6 beside a barrier term of 1e12, and its pivot after elimination is a difference
/// of O(1) numbers. At `64 ε` (1.4e-14) this rule called such pivots zero: Ipopt then took the
/// matrix for singular and corrected it, and on the paper's NLP at N = 16 and 32 our solver took
/// 180 and 220 iterations where MUMPS took 128 and 99 (`scripts/bench-peer --cases
/// lab/paper/reg --nodes 16,32 --no-warm`). At `1e-20` the counts are MUMPS's. It is not zero
/// because rounding can leave a residue on an exactly singular matrix: one of the duplicated-row
/// KKT matrices of `tests/entry_points.rs` keeps a pivot between `1e-30` and `1e-25` of its row.
pub const ZERO_PIVOT_ROW_RELATIVE: f64 = 1e-20;

/// A 2×2 pivot is singular when `|det| ≤ ZERO_PIVOT_RELATIVE · max(|a_jj a_rr|, a_jr²)`: the
/// determinant is a difference of those two products, so this is a test of cancellation, which
/// `ZERO_PIVOT_ROW_RELATIVE` is not.
pub const ZERO_PIVOT_RELATIVE: f64 = 64.0 * f64::EPSILON;

/// With the growth test on (`CNTL(1)` above [`UNBOUNDED_GROWTH_UP_TO`]) the unpivoted
/// (simplicial) attempt runs first only when the longest column of `L` (in the analysed order,
/// without pivoting) has fewer entries than this; otherwise the multifrontal factorization runs
/// at once. Without the growth test the attempt runs at any length: it then nearly always
/// factors, and on its supernodal kernel it costs half the pivoted path. Replayed
/// (`examples/replay.rs`, as `ma27bd_`, per call, records of `uavtraj run --nodes 64
/// --duration 5`, `--nodes 32 --duration 10` and `uavtraj solve --nodes 64`, 2026-12-24): a receding N = 64 record 2192 → 1096 µs (691 of 720 calls
/// unpivoted), a receding N = 32 record 567 → 321 µs (1056 of 1116), a cold N = 64 one the
/// same (its solves ask for `CNTL(1)` = 1e-6).
///
/// The simplicial path works column by column with scattered updates; the multifrontal one
/// works on dense fronts, which pays once the fronts are large. In the lab's KKT matrices the
/// longest column is the dense block that the Chebyshev differentiation matrix couples (46
/// entries at N = 16, 58 at N = 20, 94 at N = 32, 190 at N = 64). Recorded cold solves replayed
/// (`examples/replay.rs`, mean per call, the unpivoted attempt first against the multifrontal
/// path alone): 155 against 198 µs at N = 16 (static, two-obstacles and moving-obstacle alike),
/// 290 against 263 at N = 20, 865 against 604 at N = 32, 5539 against 2460 at N = 64.
pub const SIMPLICIAL_MAX_COLUMN: usize = 52;

/// The unpivoted attempt runs on supernodes ([`supernodal::factor_in`]) when the pattern's widest
/// fundamental supernode has at least this many columns, and row by row with each row's reach
/// worked out once ([`sparse::factor_rows`]) otherwise: the supernodal kernel pays a fixed cost
/// per supernode and per update that only long dense columns repay. Replayed (`cargo run
/// --release -p hsl --example replay -- FILE --repeat 3`, the fastest pass of each successful
/// unpivoted factorization, records of `uavtraj run scenarios/lab.toml --nodes N --duration 5`,
/// 2026-12-24, 2-core machine, a stress batch running beside), row-reach against supernodal µs
/// per call by degree and widest supernode: N = 8 (16 columns) 7.0 / 13.2, N = 12 (25) 12.4 /
/// 22.8, N = 16 (33; a 30 s record) 22.0 / 35.5, N = 20 (41) 57.6 / 73.3, N = 24 (50) 62.2 /
/// 77.2, N = 32 (66) 131.3 / 137.0, N = 40 (83) 262.7 / 236.1, N = 48 (100) 426.5 / 377.5, N =
/// 64 (130) 1162 / 918. The up-looking kernel that walks the tree at every row
/// ([`sparse::factor_in`], the same operations as the row-reach one) took 9.5, 19.8, 35.8, 77.6,
/// 95.7, 186.0, 384.6, 552.3 and 1402 µs.
pub const SUPERNODAL_MIN_WIDTH: usize = 72;

/// Smallest pivot threshold `u` of the unpivoted (simplicial) attempt (`|L| ≤ 1/u`), whatever
/// `CNTL(1)` asks for above [`UNBOUNDED_GROWTH_UP_TO`].
pub const MIN_PIVOT_THRESHOLD: f64 = 1e-6;

/// At `CNTL(1)` up to this (Ipopt's default `ma27_pivtol`), the unpivoted attempt accepts any
/// growth of `L`: only its zero-pivot tests stop it ([`unpivoted_growth_limit`]).
///
/// Near a solution every warm KKT matrix of the lab failed the growth test `|L| ≤ 1/u` (at
/// `u = 1e-6` and at Ipopt's `1e-8` alike) and went to the pivoted path, twice as slow as the
/// unpivoted kernel, though the unpivoted factors were good for Ipopt: on the 234 sampled calls
/// of a 30 s lab record at N = 16, largest `|L|` 1e9–3e12, the normwise residual of a solve
/// `‖Ax − b‖∞ / (‖A‖ ‖x‖ + ‖b‖)` was at most 3.2e-13 (median 2.6e-19), and the negative
/// pivots counted the pivoted path's inertia in all 233 that factored. The componentwise
/// backward error of one solve is larger (median 2.6e-7): rows small beside the barrier terms
/// are solved less accurately. Ipopt refines every solve until its residual ratio is below
/// `residual_ratio_max` (1e-10), and where refinement fails it asks for more quality by
/// raising `CNTL(1)` (to 1e-6, then 3.2e-5 and 1e-4); from then on the growth test holds as
/// before. Measured (docs/performance-log.md, eighteenth step): the same iterations, 1.5 instead
/// of 1.06 solves per factorization, and the 150 s lab 21 % faster.
pub const UNBOUNDED_GROWTH_UP_TO: f64 = 1e-8;

/// The largest `|L|` the unpivoted attempt accepts at pivot threshold `u` (`CNTL(1)`): any at
/// `u ≤ UNBOUNDED_GROWTH_UP_TO` (and at a `u` that is not a number), else `1/u` with `u`
/// clamped to [`MIN_PIVOT_THRESHOLD`]`..=0.5`.
pub fn unpivoted_growth_limit(u: f64) -> f64 {
    if u > UNBOUNDED_GROWTH_UP_TO {
        1.0 / u.clamp(MIN_PIVOT_THRESHOLD, 0.5)
    } else {
        // Also a `u` that is not a number: no comparison holds for it.
        f64::INFINITY
    }
}

/// Smallest pivot threshold `u` of the pivoted (multifrontal) factorization, Ipopt's largest
/// (`ma27_pivtolmax`). The pivoted path only runs once the unpivoted attempt has failed, so it
/// can afford care: at `u = 1e-6` it accepted pivots with `|L|` near `1/u` on small random KKT
/// matrices and left relative residuals of 6e-8 on well-conditioned ones; `1e-2` was safe too
/// but delayed 14 times as many pivots on the lab's KKT matrix (and took 2.4 times as long).
pub const MIN_PIVOTED_THRESHOLD: f64 = 1e-4;

/// Error codes in `INFO(1)` (see the crate docs).
pub mod flag {
    /// Success.
    pub const OK: i32 = 0;
    /// Out-of-range entries ignored (analysis warning).
    pub const OUT_OF_RANGE: i32 = 1;
    /// `N < 1`.
    pub const BAD_N: i32 = -1;
    /// `NZ < 0`.
    pub const BAD_NZ: i32 = -2;
    /// `LIW` too small.
    pub const LIW_TOO_SMALL: i32 = -3;
    /// `LA` too small.
    pub const LA_TOO_SMALL: i32 = -4;
    /// Singular matrix.
    pub const SINGULAR: i32 = -5;
    /// Invalid pivot order in `IKEEP`.
    pub const BAD_IKEEP: i32 = -7;
    /// Internal error.
    pub const INTERNAL: i32 = -99;
}

/// Default controls (MA27's documented defaults; this solver reads `CNTL(1)`, the pivot
/// threshold `u`, and `CNTL(3)`, the absolute zero-pivot tolerance).
pub fn default_controls(icntl: &mut [i32], cntl: &mut [f64]) {
    icntl.fill(0);
    if icntl.len() >= 3 {
        icntl[0] = 6;
        icntl[1] = 6;
        icntl[2] = 0;
    }
    cntl.fill(0.0);
    if cntl.len() >= 3 {
        cntl[0] = 0.1;
        cntl[1] = 1.0;
        cntl[2] = 0.0;
    }
}

/// Result of [`analyse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Analysis {
    /// Storage `LA` the factorization needs without pivoting (`INFO(5)`).
    pub la: usize,
    /// Storage `LIW` the factorization needs without pivoting (`INFO(6)`).
    pub liw: usize,
    /// Nonzeros of `L`.
    pub nnz_l: usize,
    /// Fronts (supernodes) of the factorization.
    pub fronts: usize,
    /// Largest front order.
    pub max_front: usize,
    /// Flop estimate.
    pub ops: f64,
}

/// The triplets with both indices in `1..=n`, 0-based, with their positions in the input.
fn valid_entries(n: usize, irn: &[i32], icn: &[i32]) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut rows = Vec::with_capacity(irn.len());
    let mut cols = Vec::with_capacity(irn.len());
    let mut keep = Vec::with_capacity(irn.len());
    for (k, (&r, &c)) in irn.iter().zip(icn).enumerate() {
        if r >= 1 && c >= 1 && (r as usize) <= n && (c as usize) <= n {
            rows.push(r as usize - 1);
            cols.push(c as usize - 1);
            keep.push(k);
        }
    }
    (rows, cols, keep)
}

/// Reads the pivot order `IKEEP(1..N)` (position of each index, 1-based) as `iperm` (0-based).
fn read_iperm(n: usize, ikeep: &[i32]) -> Option<Vec<usize>> {
    let mut seen = vec![false; n];
    let mut iperm = Vec::with_capacity(n);
    for &p in ikeep.get(..n)? {
        if p < 1 || p as usize > n || std::mem::replace(&mut seen[p as usize - 1], true) {
            return None;
        }
        iperm.push(p as usize - 1);
    }
    Some(iperm)
}

/// MA27AD in safe Rust: computes a minimum-degree pivot order into `ikeep[..n]` (or checks and
/// keeps the caller's when `use_given`), and the storage the factorization needs.
pub fn analyse(
    n: usize,
    irn: &[i32],
    icn: &[i32],
    ikeep: &mut [i32],
    use_given: bool,
) -> Result<(Analysis, usize), i32> {
    let (rows, cols, _) = valid_entries(n, irn, icn);
    let ignored = irn.len() - rows.len();
    let iperm = match use_given.then(|| read_iperm(n, ikeep)).flatten() {
        Some(p) => p,
        None => {
            let mut adj = vec![Vec::new(); n];
            for (&r, &c) in rows.iter().zip(&cols) {
                if r != c {
                    adj[r.min(c)].push(r.max(c));
                }
            }
            let order = ordering::minimum_degree(&adj);
            let mut iperm = vec![0; n];
            for (pos, &i) in order.iter().enumerate() {
                iperm[i] = pos;
            }
            iperm
        }
    };
    // A postorder of the elimination tree has the same fill and makes the chains of the tree
    // (the supernodes) consecutive.
    let pattern = UpperCsc::from_triplets(n, &iperm, &rows, &cols, None);
    let post = sparse::postorder(&sparse::symbolic(&pattern).parent);
    let iperm: Vec<usize> = iperm.iter().map(|&p| post[p]).collect();
    let pattern = UpperCsc::from_triplets(n, &iperm, &rows, &cols, None);
    let sym = sparse::symbolic(&pattern);
    let sn = Supernodes::relaxed(&sym);
    for (k, &p) in ikeep.iter_mut().zip(&iperm) {
        *k = p as i32 + 1;
    }
    // The rest of IKEEP: the elimination tree and column counts (informative only).
    for (k, &p) in ikeep.iter_mut().skip(n).zip(&sym.parent) {
        *k = if p == sparse::NONE { 0 } else { p as i32 + 1 };
    }
    for (k, &c) in ikeep.iter_mut().skip(2 * n).zip(&sym.counts) {
        *k = c as i32;
    }
    let ops = sym.counts.iter().map(|&c| (c * c) as f64).sum::<f64>() + sym.nnz as f64;
    let (reals, ints) = sn.storage();
    let analysis = Analysis {
        la: reals.max(n + sym.nnz).max(irn.len()),
        liw: HEADER + n + ints.max(n + 1 + sym.nnz),
        nnz_l: sym.nnz,
        fronts: sn.len(),
        max_front: sn.front.iter().copied().max().unwrap_or(0),
        ops,
    };
    Ok((analysis, ignored))
}

/// What [`factorize`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Factorization {
    /// Negative eigenvalues (`INFO(15)`).
    pub negative: usize,
    /// 2×2 pivots (`INFO(14)`).
    pub two_by_two: usize,
    /// Pivots delayed from a front to its parent (`INFO(16)`, this solver's own).
    pub delayed: usize,
    /// Largest front order, with delays.
    pub max_front: usize,
    /// Real storage used (`INFO(9)`).
    pub la_used: usize,
    /// Integer storage used (`INFO(10)`).
    pub liw_used: usize,
    /// The unpivoted attempt failed and the pivoted (multifrontal) path made the factors.
    pub pivoted: bool,
}

/// Failure of [`factorize`]: an `INFO(1)` code and its `INFO(2)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Failure {
    /// `INFO(1)`.
    pub flag: i32,
    /// `INFO(2)`.
    pub detail: i64,
}

fn fail(flag: i32, detail: usize) -> Failure {
    Failure {
        flag,
        detail: detail as i64,
    }
}

/// How [`factorize_planned`] came to its result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Trace {
    /// The unpivoted attempt ran: `Some(true)` it made the factors, `Some(false)` it failed the
    /// threshold test (or met a zero pivot). `None`: it did not run (the storage was too small
    /// for it, or the input was invalid).
    pub simplicial: Option<bool>,
    /// The pivoted (multifrontal) factorization ran.
    pub pivoted: bool,
}

/// MA27BD in safe Rust: factorizes the matrix whose entries are `a[..nz]` at `(irn, icn)` in the
/// pivot order `ikeep[..n]`; the factors go into `a` and `iw`. `u` is the pivot threshold
/// (`CNTL(1)`), `zero` the absolute zero-pivot tolerance (`CNTL(3)`).
#[allow(clippy::too_many_arguments)] // MA27BD's own argument list
pub fn factorize(
    n: usize,
    irn: &[i32],
    icn: &[i32],
    a: &mut [f64],
    iw: &mut [i32],
    ikeep: &[i32],
    u: f64,
    zero: f64,
) -> Result<Factorization, Failure> {
    if let Some(h) = iw.first_mut() {
        *h = TAG_INVALID;
    }
    if a.len() < irn.len() {
        return Err(fail(flag::LA_TOO_SMALL, irn.len()));
    }
    let mut plan = Plan::new(n, irn, icn, ikeep).ok_or(fail(flag::BAD_IKEEP, 0))?;
    factorize_planned(&mut plan, &mut Scratch::default(), a, iw, u, zero).0
}

/// What a factorization needs that depends only on the pattern (`N`, `IRN`, `ICN`) and the pivot
/// order, worked out once and kept (per thread, see [`cache`]) while Ipopt refactorizes the
/// same pattern with new values: the permuted upper triangle (its values refilled each time),
/// where each input entry goes in it, the elimination tree and column counts, and, once the
/// pivoted path has run, the supernodes and the lower triangle's pattern.
#[derive(Debug, Clone)]
pub struct Plan {
    nz: usize,
    iperm: Vec<usize>,
    /// Position in `mat.values` of each input entry, [`sparse::NONE`] for one out of range.
    slot: Vec<usize>,
    mat: UpperCsc,
    sym: sparse::Symbolic,
    sn: Option<Supernodes>,
    lower: Option<multifrontal::Lower>,
    /// The kernel of the unpivoted path and what it needs of the pattern, chosen when it first
    /// runs (see [`SUPERNODAL_MIN_WIDTH`]).
    kernel: Option<Unpivoted>,
    /// Whether the unpivoted attempt runs first under the growth test: only when `L`'s longest
    /// column is shorter than [`SIMPLICIAL_MAX_COLUMN`] (without the test it always runs).
    simplicial_first: bool,
}

impl Plan {
    /// The plan of the pattern (`irn`, `icn`) of order `n` in the pivot order `ikeep[..n]`;
    /// `None` if that is not a valid pivot order.
    pub fn new(n: usize, irn: &[i32], icn: &[i32], ikeep: &[i32]) -> Option<Self> {
        let iperm = read_iperm(n, ikeep)?;
        let (rows, cols, keep) = valid_entries(n, irn, icn);
        let (mat, slots) = UpperCsc::pattern_with_slots(n, &iperm, &rows, &cols);
        let mut slot = vec![sparse::NONE; irn.len()];
        for (&k, &at) in keep.iter().zip(&slots) {
            slot[k] = at;
        }
        let sym = sparse::symbolic(&mat);
        let longest = sym.counts.iter().copied().max().unwrap_or(0);
        Some(Self {
            nz: irn.len(),
            iperm,
            slot,
            mat,
            sym,
            sn: None,
            lower: None,
            kernel: None,
            simplicial_first: longest < SIMPLICIAL_MAX_COLUMN,
        })
    }
}

/// The kernel of a pattern's unpivoted attempt, with what it needs of the pattern.
#[derive(Debug, Clone)]
enum Unpivoted {
    /// [`supernodal::factor_in`] on the pattern's fundamental supernodes.
    Supernodal(supernodal::Blocks),
    /// [`sparse::factor_rows`] with each row's reach.
    Rows(sparse::RowReach),
}

impl Unpivoted {
    /// The kernel [`SUPERNODAL_MIN_WIDTH`] picks for the pattern of `mat`, `lower` its lower
    /// triangle, built only for the supernodal kernel.
    fn of(mat: &UpperCsc, sym: &sparse::Symbolic, lower: &mut Option<multifrontal::Lower>) -> Self {
        let rows = (supernodal::widest(sym) < SUPERNODAL_MIN_WIDTH)
            .then(|| sparse::RowReach::of(mat, sym))
            .flatten();
        match rows {
            Some(reach) => Self::Rows(reach),
            // Also a pattern too large for the row-reach kernel's 32-bit positions.
            None => {
                let lower = lower.get_or_insert_with(|| multifrontal::Lower::of(mat));
                Self::Supernodal(supernodal::Blocks::of(mat, sym, lower))
            }
        }
    }
}

/// Work arrays of a factorization, kept (per thread) between calls: once grown to the problem,
/// a factorization allocates nothing.
#[derive(Default)]
pub struct Scratch {
    tol: Vec<f64>,
    rows: Vec<f64>,
    supernodal: supernodal::Scratch,
    pivoted: multifrontal::Workspace,
}

/// [`factorize`] with the pattern's [`Plan`] (of the same `irn`, `icn` and pivot order) and the
/// work arrays given; the values are `a[..nz]`. Also tells which paths ran.
pub fn factorize_planned(
    plan: &mut Plan,
    scratch: &mut Scratch,
    a: &mut [f64],
    iw: &mut [i32],
    u: f64,
    zero: f64,
) -> (Result<Factorization, Failure>, Trace) {
    let mut trace = Trace::default();
    let nz = plan.nz;
    if let Some(h) = iw.first_mut() {
        *h = TAG_INVALID;
    }
    if a.len() < nz {
        return (Err(fail(flag::LA_TOO_SMALL, nz)), trace);
    }
    for (&at, &v) in plan.slot.iter().zip(&a[..nz]) {
        if at != sparse::NONE {
            plan.mat.values[at] = v;
        }
    }
    let mat = &plan.mat;
    // Counted, not `any`: without an early exit the test is a vector loop.
    if mat.values.iter().filter(|v| !v.is_finite()).count() != 0 {
        // NaN or Inf in the matrix: nothing can be factorized.
        return (Err(fail(flag::SINGULAR, 0)), trace);
    }
    zero_pivot_tolerances(mat, zero, &mut scratch.tol);
    let max_l = unpivoted_growth_limit(u);
    let u = if u.is_finite() { u } else { 0.0 };
    let u_pivoted = u.clamp(MIN_PIVOTED_THRESHOLD, 0.5);
    // First the unpivoted attempt where it is the cheaper path (short columns, or any length
    // when any growth is accepted); if a pivot fails the test, the pivoted factorization.
    let unpivoted = if plan.simplicial_first || max_l == f64::INFINITY {
        simplicial(plan, scratch, a, iw, max_l, &mut trace)
    } else {
        None
    };
    let result = match unpivoted {
        Some(f) => Ok(f),
        None => pivoted(plan, scratch, a, iw, u_pivoted, &mut trace),
    };
    (result, trace)
}

/// The zero-pivot tolerance of each (permuted) index of `mat` into `tol`:
/// `ZERO_PIVOT_ROW_RELATIVE` times the largest entry of its own row of the matrix, or `zero`
/// (`CNTL(3)`) if larger. KKT matrices near a solution mix barrier terms of 1e12 and more with
/// O(1) rows, and a tolerance relative to the largest entry overall would call perfectly good
/// pivots of the small rows zero.
pub fn zero_pivot_tolerances(mat: &UpperCsc, zero: f64, tol: &mut Vec<f64>) {
    sparse::reset(tol, mat.n, 0.0);
    // Comparisons rather than `f64::max` (NaN never wins either way), and each column's own
    // largest entry kept in a register: the scattered row updates are the only stores left.
    // The same tolerances, bit for bit; `perf record` of `examples/replay` on a cold N = 64
    // record (2026-12-23): this function's share of the samples 3.0 → 2.1 %.
    // The row update is a select and an unconditional store, not a branch around the store:
    // whether an entry beats its row's maximum so far is a coin toss the branch predictor lost
    // (`perf annotate` of the lab loop, 2026-12-24: a third of this function's samples on that
    // branch and its jump).
    for k in 0..mat.n {
        let (start, end) = (mat.colptr[k], mat.colptr[k + 1]);
        let mut column = 0.0f64;
        for (&r, &v) in mat.rows[start..end].iter().zip(&mat.values[start..end]) {
            let v = v.abs();
            if v > column {
                column = v;
            }
            let t = tol[r];
            tol[r] = if v > t { v } else { t };
        }
        if column > tol[k] {
            tol[k] = column;
        }
    }
    for t in tol.iter_mut() {
        *t = zero.max(ZERO_PIVOT_ROW_RELATIVE * *t);
    }
}

/// Writes the pivot order into the header of `iw` (`N` entries after the first three).
fn write_order(head: &mut [i32], iperm: &[usize]) {
    for (i, &p) in iperm.iter().enumerate() {
        head[HEADER + p] = i as i32;
    }
}

/// The simplicial factorization without pivoting, in the analysed order: when no pivot is zero
/// and no entry of `L` exceeds `max_l` ([`unpivoted_growth_limit`]) it is the cheapest way to
/// the factors. `None` when it fails or does not fit.
fn simplicial(
    plan: &mut Plan,
    scratch: &mut Scratch,
    a: &mut [f64],
    iw: &mut [i32],
    max_l: f64,
    trace: &mut Trace,
) -> Option<Factorization> {
    let (mat, sym, n) = (&plan.mat, &plan.sym, plan.mat.n);
    let liw_simplicial = HEADER + n + (n + 1) + sym.nnz;
    let la_simplicial = (n + sym.nnz).max(plan.nz);
    if iw.len() < liw_simplicial || a.len() < la_simplicial {
        return None;
    }
    // The lower triangle is the pivoted path's too: built once per pattern, for whichever runs
    // first; the supernodes only where they pay.
    let kernel = plan
        .kernel
        .get_or_insert_with(|| Unpivoted::of(mat, sym, &mut plan.lower));
    let (head, rest) = iw.split_at_mut(HEADER + n);
    let (colptr, rest) = rest.split_at_mut(n + 1);
    let li = &mut rest[..sym.nnz];
    let (d, rest) = a.split_at_mut(n);
    let lx = &mut rest[..sym.nnz];
    let tol = &scratch.tol;
    let factored = match kernel {
        Unpivoted::Supernodal(blocks) => supernodal::factor_in(
            mat,
            blocks,
            tol,
            max_l,
            d,
            colptr,
            li,
            lx,
            &mut scratch.supernodal,
        ),
        Unpivoted::Rows(reach) => {
            sparse::factor_rows(mat, reach, tol, max_l, d, colptr, li, lx, &mut scratch.rows)
        }
    };
    trace.simplicial = Some(factored.is_ok());
    let negative = factored.ok()?;
    head[1] = n as i32;
    head[2] = sym.nnz as i32;
    write_order(head, &plan.iperm);
    head[0] = TAG_SIMPLICIAL;
    Some(Factorization {
        negative,
        two_by_two: 0,
        delayed: 0,
        max_front: 0,
        la_used: n + sym.nnz,
        liw_used: liw_simplicial,
        pivoted: false,
    })
}

/// The multifrontal factorization with pivoting (the supernodes and the lower triangle are only
/// worked out the first time, the simplicial path does not need them).
fn pivoted(
    plan: &mut Plan,
    scratch: &mut Scratch,
    a: &mut [f64],
    iw: &mut [i32],
    u: f64,
    trace: &mut Trace,
) -> Result<Factorization, Failure> {
    trace.pivoted = true;
    let n = plan.mat.n;
    let lower = plan
        .lower
        .get_or_insert_with(|| multifrontal::Lower::of(&plan.mat));
    let sn = plan
        .sn
        .get_or_insert_with(|| Supernodes::relaxed(&plan.sym).with_rows_below(lower));
    let ws = &mut scratch.pivoted;
    multifrontal::factor_in(&plan.mat, lower, sn, &scratch.tol, u, ws)
        .map_err(|rank| fail(flag::SINGULAR, rank))?;
    let factors = ws.factors();
    let liw = HEADER + n + factors.ints.len();
    let la = factors.reals.len().max(plan.nz);
    if iw.len() < liw {
        return Err(fail(flag::LIW_TOO_SMALL, liw));
    }
    if a.len() < la {
        return Err(fail(flag::LA_TOO_SMALL, la));
    }
    a[..factors.reals.len()].copy_from_slice(&factors.reals);
    let (head, rest) = iw.split_at_mut(HEADER + n);
    rest[..factors.ints.len()].copy_from_slice(&factors.ints);
    head[1] = n as i32;
    head[2] = factors.fronts as i32;
    write_order(head, &plan.iperm);
    head[0] = TAG_MULTIFRONTAL;
    Ok(Factorization {
        negative: factors.negative,
        two_by_two: factors.two_by_two,
        delayed: factors.delayed,
        max_front: factors.max_front,
        la_used: factors.reals.len(),
        liw_used: liw,
        pivoted: true,
    })
}

/// MA27CD in safe Rust: solves with the factors in `a`/`iw` in place of `rhs`. Returns false
/// (and fills `rhs` with NaN) if `iw` holds no valid factorization of order `rhs.len()`.
pub fn solve(a: &[f64], iw: &[i32], rhs: &mut [f64], work: &mut [f64]) -> bool {
    let ok = solve_checked(a, iw, rhs, work);
    if !ok {
        rhs.fill(f64::NAN);
    }
    ok
}

/// Whether every index lies in `0..n`.
///
/// Every triangular solve checks all of `L`'s row indices (2116 at the lab's N = 16) before it
/// trusts them. Counted without an early exit, the check is a vector loop; `any` walked it index
/// by index and took three quarters of `solve`'s own samples (`perf annotate` of the lab loop,
/// 2026-12-24).
fn all_below(indices: &[i32], n: usize) -> bool {
    // As u32 a negative index is 2^31 or more, beyond any order an `i32` header can state.
    let n = u32::try_from(n).unwrap_or(u32::MAX);
    indices.iter().filter(|&&i| i as u32 >= n).count() == 0
}

fn solve_checked(a: &[f64], iw: &[i32], rhs: &mut [f64], work: &mut [f64]) -> bool {
    let n = rhs.len();
    if iw.len() < HEADER + n || iw[1] < 0 || iw[1] as usize != n || iw[2] < 0 || work.len() < n {
        return false;
    }
    let perm = &iw[HEADER..HEADER + n];
    if !all_below(perm, n) {
        return false;
    }
    let w = &mut work[..n];
    for (wk, &p) in w.iter_mut().zip(perm) {
        *wk = rhs[p as usize];
    }
    let body = &iw[HEADER + n..];
    match iw[0] {
        TAG_SIMPLICIAL => {
            let nnz = iw[2] as usize;
            let (Some(colptr), Some(li), Some(d), Some(lx)) = (
                body.get(..n + 1),
                body.get(n + 1..n + 1 + nnz),
                a.get(..n),
                a.get(n..n + nnz),
            ) else {
                return false;
            };
            let monotone = colptr.windows(2).all(|w| w[0] >= 0 && w[0] <= w[1]);
            if !monotone || colptr[n] as usize != nnz || !all_below(li, n) {
                return false;
            }
            sparse::solve(d, colptr, li, lx, w);
        }
        TAG_MULTIFRONTAL => {
            if !multifrontal::solve(iw[2] as usize, body, a, w) {
                return false;
            }
        }
        _ => return false,
    }
    for (wk, &p) in w.iter().zip(perm) {
        rhs[p as usize] = *wk;
    }
    true
}

// ---------------------------------------------------------------------------------------------
// The Fortran entry points.

/// A slice over a Fortran array, empty when the length is not positive or the pointer is null.
///
/// # Safety
/// `p` must point to at least `len` valid elements when `len > 0` and `p` is not null.
unsafe fn slice<'a, T>(p: *const T, len: i64) -> &'a [T] {
    if p.is_null() || len <= 0 {
        &[]
    } else {
        // SAFETY: the caller guarantees `len` readable elements at `p`.
        unsafe { std::slice::from_raw_parts(p, len as usize) }
    }
}

/// Mutable counterpart of [`slice`].
///
/// # Safety
/// `p` must point to at least `len` valid, unaliased elements when `len > 0` and `p` is not null.
unsafe fn slice_mut<'a, T>(p: *mut T, len: i64) -> &'a mut [T] {
    if p.is_null() || len <= 0 {
        &mut []
    } else {
        // SAFETY: the caller guarantees `len` writable, unaliased elements at `p`.
        unsafe { std::slice::from_raw_parts_mut(p, len as usize) }
    }
}

/// Reads a Fortran scalar (0 for a null pointer).
///
/// # Safety
/// `p` must be null or point to a readable `i32`.
unsafe fn scalar(p: *const i32) -> i32 {
    if p.is_null() {
        0
    } else {
        // SAFETY: non-null, readable by the caller's contract.
        unsafe { *p }
    }
}

/// `MA27ID(ICNTL, CNTL)`: sets the default controls.
///
/// # Safety
/// `icntl` must point to 30 writable integers and `cntl` to 5 writable doubles (or be null).
#[no_mangle]
pub unsafe extern "C" fn ma27id_(icntl: *mut i32, cntl: *mut f64) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the array lengths of MA27's interface, by the caller's contract.
        let (icntl, cntl) = unsafe {
            (
                slice_mut(icntl, ICNTL_LEN as i64),
                slice_mut(cntl, CNTL_LEN as i64),
            )
        };
        default_controls(icntl, cntl);
    }));
}

/// `MA27AD(N, NZ, IRN, ICN, IW, LIW, IKEEP, IW1, NSTEPS, IFLAG, ICNTL, CNTL, INFO, OPS)`:
/// analysis. `IFLAG = 1` on entry uses the pivot order given in `IKEEP(1..N)` if it is a valid
/// permutation. On exit `IKEEP(1..N)` is the pivot order, `NSTEPS = N`, `INFO(5)`/`INFO(6)` the
/// `LA`/`LIW` the factorization needs without pivoting, `OPS` a flop estimate. `IW` and `IW1` are
/// not used. A repeated call with the same pattern (and `IFLAG`, and given order) on the same
/// thread copies the earlier result ([`cache::analyse`]; counted in [`counters::Reuse`]).
///
/// # Safety
/// The arrays must have MA27's lengths: `IRN`, `ICN` `NZ`; `IKEEP` `3 N`; `INFO` 20; `ICNTL` 30;
/// `CNTL` 5; scalars must be valid pointers.
#[no_mangle]
pub unsafe extern "C" fn ma27ad_(
    n: *const i32,
    nz: *const i32,
    irn: *const i32,
    icn: *const i32,
    _iw: *mut i32,
    _liw: *const i32,
    ikeep: *mut i32,
    _iw1: *mut i32,
    nsteps: *mut i32,
    iflag: *const i32,
    _icntl: *const i32,
    _cntl: *const f64,
    info: *mut i32,
    ops: *mut f64,
) {
    let started = Instant::now();
    // SAFETY: INFO has 20 entries by the caller's contract.
    let info = unsafe { slice_mut(info, INFO_LEN as i64) };
    info.fill(0);
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: scalars are valid pointers by the caller's contract.
        let (n, nz, given) = unsafe { (scalar(n), scalar(nz), scalar(iflag)) };
        if n < 1 {
            return Err(flag::BAD_N);
        }
        if nz < 0 {
            return Err(flag::BAD_NZ);
        }
        // SAFETY: lengths from MA27's interface, by the caller's contract.
        let (irn, icn, ikeep) = unsafe {
            (
                slice(irn, nz as i64),
                slice(icn, nz as i64),
                slice_mut(ikeep, 3 * n as i64),
            )
        };
        if irn.len() != nz as usize || icn.len() != nz as usize || ikeep.len() != 3 * n as usize {
            return Err(flag::INTERNAL);
        }
        let (result, reused) = cache::analyse(n as usize, irn, icn, ikeep, given == 1);
        if reused {
            counters::record_reuse(|c| c.analyses_reused += 1);
        }
        result.map(|r| (r, n))
    }));
    if result.is_err() {
        cache::clear();
    }
    let clamp = |v: usize| v.min(i32::MAX as usize) as i32;
    match result {
        Ok(Ok(((an, ignored), n))) => {
            info[0] = if ignored > 0 {
                flag::OUT_OF_RANGE
            } else {
                flag::OK
            };
            info[1] = clamp(ignored);
            for (i, v) in [
                (2, an.la),
                (3, an.liw),
                (4, an.la),
                (5, an.liw),
                (6, an.la),
                (7, an.liw),
            ] {
                info[i] = clamp(v);
            }
            // SAFETY: valid scalar pointers by the caller's contract.
            unsafe {
                if !nsteps.is_null() {
                    *nsteps = n;
                }
                if !ops.is_null() {
                    *ops = an.ops;
                }
            }
        }
        Ok(Err(code)) => info[0] = code,
        Err(_) => info[0] = flag::INTERNAL,
    }
    counters::record(|c| {
        c.analyses += 1;
        c.analysis_ns += counters::elapsed_ns(started);
    });
}

/// `MA27BD(N, NZ, IRN, ICN, A, LA, IW, LIW, IKEEP, NSTEPS, MAXFRT, IW1, ICNTL, CNTL, INFO)`:
/// factorization of the matrix with values `A(1..NZ)`. `INFO(1)` as in the crate docs;
/// `INFO(2)` the size needed after `-3`/`-4`; `INFO(14)` 2×2 pivots; `INFO(15)` negative
/// eigenvalues; `MAXFRT = N`.
///
/// # Safety
/// MA27's lengths: `IRN`, `ICN` `NZ`; `A` `LA`; `IW` `LIW`; `IKEEP` `3 N`; `ICNTL` 30; `CNTL` 5;
/// `INFO` 20; scalars must be valid pointers.
#[no_mangle]
pub unsafe extern "C" fn ma27bd_(
    n: *const i32,
    nz: *const i32,
    irn: *const i32,
    icn: *const i32,
    a: *mut f64,
    la: *const i32,
    iw: *mut i32,
    liw: *const i32,
    ikeep: *const i32,
    _nsteps: *const i32,
    maxfrt: *mut i32,
    _iw1: *mut i32,
    _icntl: *const i32,
    cntl: *const f64,
    info: *mut i32,
) {
    let started = Instant::now();
    // SAFETY: INFO has 20 entries by the caller's contract.
    let info = unsafe { slice_mut(info, INFO_LEN as i64) };
    info.fill(0);
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: scalars are valid pointers by the caller's contract.
        let (n, nz, la, liw) = unsafe { (scalar(n), scalar(nz), scalar(la), scalar(liw)) };
        if n < 1 {
            return Err(fail(flag::BAD_N, 0));
        }
        if nz < 0 {
            return Err(fail(flag::BAD_NZ, 0));
        }
        // SAFETY: lengths from MA27's interface, by the caller's contract.
        let (irn, icn, a, iw, ikeep, cntl) = unsafe {
            (
                slice(irn, nz as i64),
                slice(icn, nz as i64),
                slice_mut(a, la as i64),
                slice_mut(iw, liw as i64),
                slice(ikeep, 3 * n as i64),
                slice(cntl, CNTL_LEN as i64),
            )
        };
        if irn.len() != nz as usize || icn.len() != nz as usize {
            return Err(fail(flag::BAD_NZ, 0));
        }
        let u = cntl.first().copied().unwrap_or(0.1);
        let zero = cntl.get(2).copied().unwrap_or(0.0).max(0.0);
        if !maxfrt.is_null() {
            // SAFETY: valid scalar pointer by the caller's contract.
            unsafe { *maxfrt = n };
        }
        let n = n as usize;
        if let Some(h) = iw.first_mut() {
            *h = TAG_INVALID;
        }
        if a.len() < irn.len() {
            return Err(fail(flag::LA_TOO_SMALL, irn.len()));
        }
        let order = ikeep.get(..n).unwrap_or(&[]);
        record::append(record::CallRef {
            n,
            irn,
            icn,
            a: &a[..irn.len()],
            order,
            u,
            zero,
        });
        let (result, trace) = cache::with_plan(n, irn, icn, order, |plan, scratch| {
            factorize_planned(plan, scratch, a, iw, u, zero)
        })
        .ok_or(fail(flag::BAD_IKEEP, 0))?;
        counters::record(|c| c.pivoted += u64::from(trace.pivoted));
        result
    }));
    if result.is_err() {
        cache::clear();
    }
    let clamp = |v: usize| v.min(i32::MAX as usize) as i32;
    match result {
        Ok(Ok(f)) => {
            info[0] = flag::OK;
            info[8] = clamp(f.la_used);
            info[9] = clamp(f.liw_used);
            info[13] = clamp(f.two_by_two);
            info[14] = clamp(f.negative);
            info[15] = clamp(f.delayed);
        }
        Ok(Err(e)) => {
            info[0] = e.flag;
            info[1] = e.detail.clamp(0, i32::MAX as i64) as i32;
        }
        Err(_) => info[0] = flag::INTERNAL,
    }
    let failed = info[0] != flag::OK;
    counters::record(|c| {
        c.factorizations += 1;
        c.failed += u64::from(failed);
        c.factorization_ns += counters::elapsed_ns(started);
    });
}

/// `MA27CD(N, A, LA, IW, LIW, W, MAXFRT, RHS, IW1, NSTEPS, ICNTL, CNTL)`: solves with the
/// factors of [`ma27bd_`], overwriting `RHS(1..N)` with the solution. `W` (length `MAXFRT`) is
/// used as workspace when `MAXFRT ≥ N`. Without a valid factorization the solution is NaN.
///
/// # Safety
/// MA27's lengths: `A` `LA`; `IW` `LIW`; `W` `MAXFRT`; `RHS` `N`; scalars valid pointers.
#[no_mangle]
pub unsafe extern "C" fn ma27cd_(
    n: *const i32,
    a: *const f64,
    la: *const i32,
    iw: *const i32,
    liw: *const i32,
    w: *mut f64,
    maxfrt: *const i32,
    rhs: *mut f64,
    _iw1: *mut i32,
    _nsteps: *const i32,
    _icntl: *const i32,
    _cntl: *const f64,
) {
    let started = Instant::now();
    // SAFETY: scalars are valid pointers by the caller's contract.
    let (n, la, liw, maxfrt) = unsafe { (scalar(n), scalar(la), scalar(liw), scalar(maxfrt)) };
    // SAFETY: RHS has N entries by the caller's contract.
    let rhs = unsafe { slice_mut(rhs, n as i64) };
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: lengths from MA27's interface, by the caller's contract.
        let (a, iw) = unsafe { (slice(a, la as i64), slice(iw, liw as i64)) };
        let given: &mut [f64] = if maxfrt >= n {
            // SAFETY: W has MAXFRT entries by the caller's contract.
            unsafe { slice_mut(w, maxfrt as i64) }
        } else {
            &mut []
        };
        if given.len() >= rhs.len() {
            solve(a, iw, rhs, given)
        } else {
            let mut own = vec![0.0; rhs.len()];
            solve(a, iw, rhs, &mut own)
        }
    }));
    if result.is_err() {
        rhs.fill(f64::NAN);
    }
    counters::record(|c| {
        c.solves += 1;
        c.solve_ns += counters::elapsed_ns(started);
    });
}

/// Copies the calling thread's [`counters::Counters`] into `*out` (nothing when `out` is null).
///
/// # Safety
/// `out` must be null or valid for one write of a `Counters`.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_kkt_counters(out: *mut counters::Counters) {
    let _ = catch_unwind(|| {
        if !out.is_null() {
            // SAFETY: not null and writable by the caller's contract.
            unsafe { out.write(counters::current()) };
        }
    });
}

/// Copies the calling thread's [`counters::Reuse`] into `*out` (nothing when `out` is null).
///
/// # Safety
/// `out` must be null or valid for one write of a `Reuse`.
#[no_mangle]
pub unsafe extern "C" fn uavtraj_kkt_reuse_counters(out: *mut counters::Reuse) {
    let _ = catch_unwind(|| {
        if !out.is_null() {
            // SAFETY: not null and writable by the caller's contract.
            unsafe { out.write(counters::current_reuse()) };
        }
    });
}

/// Marker that tells this library from a real HSL `libhsl.so`: returns a NUL-terminated
/// identification string (`"uavtraj-kkt <version>"`), valid for the life of the process.
#[no_mangle]
pub extern "C" fn uavtraj_kkt_version() -> *const std::ffi::c_char {
    concat!("uavtraj-kkt ", env!("CARGO_PKG_VERSION"), "\0")
        .as_ptr()
        .cast()
}

#[cfg(test)]
mod tests {
    use super::{unpivoted_growth_limit, MIN_PIVOT_THRESHOLD};

    /// Any growth at and below Ipopt's `ma27_pivtol`, and where `CNTL(1)` is no number; `1/u`
    /// above it, with `u` clamped as before.
    #[test]
    fn the_growth_limit_is_unbounded_only_at_ipopts_pivot_tolerance_and_below() {
        for u in [1e-8, 1e-12, 0.0, -1.0, f64::NAN] {
            assert_eq!(unpivoted_growth_limit(u), f64::INFINITY, "u = {u}");
        }
        assert_eq!(unpivoted_growth_limit(2e-8), 1.0 / MIN_PIVOT_THRESHOLD);
        assert_eq!(unpivoted_growth_limit(1e-6), 1e6);
        assert_eq!(unpivoted_growth_limit(1e-4), 1e4);
        assert_eq!(unpivoted_growth_limit(0.9), 2.0);
        assert_eq!(unpivoted_growth_limit(f64::INFINITY), 2.0);
    }
}
