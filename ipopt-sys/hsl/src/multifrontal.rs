//! Multifrontal LDLᵀ with threshold pivoting (1×1 and 2×2 pivots) and delayed pivots, the
//! scheme of MA27 itself (Duff & Reid 1983).
//!
//! The elimination tree of the analysed order is cut into fundamental supernodes (chains of
//! columns with nested patterns). Each supernode becomes a dense *front*: its own columns and the
//! pivots its children could not eliminate (the *fully summed* variables), then the rows below.
//! A front is assembled from the original entries of its columns and its children's update
//! matrices, and as many fully summed variables as pass the threshold test are eliminated:
//!
//! * a 1×1 pivot `d = F(j,j)` is accepted when `|d| ≥ u · max_{i≠j} |F(i,j)|`, so `|L| ≤ 1/u`;
//! * otherwise a 2×2 pivot `P` on `j` and its largest fully summed neighbour `r` is accepted when
//!   `|P⁻¹| [γ_j, γ_r]ᵀ ≤ [1/u, 1/u]ᵀ`, with `γ` the largest other entries of the two columns.
//!
//! A variable that passes neither is *delayed*: it joins the parent's front, where more of its
//! row is summed. At a root every variable is fully summed and, for `u ≤ ½`, a pivot that passes
//! always exists unless the matrix is singular (Duff, Reid, Munksgaard & Nielsen 1979); a root
//! that still cannot be finished therefore reports "singular". Inertia comes from the signs of
//! the 1×1 pivots and the determinants of the 2×2 ones, exact by Sylvester's law whenever the
//! factorization exists. Nothing is regularized: a singular matrix is reported as such.
//!
//! Without delays the fronts and the storage they need are fixed by the analysis
//! ([`Supernodes::storage`]); delays only ever add to them.
//!
//! A front's update matrix is its children's contributions below its pivots minus its own
//! `L₂₁ D L₂₁ᵀ`. When a front has at least [`Workspace::defer_min_rows`] rows below its pivots,
//! none of its pivots was delayed and its children reached at most half of those rows, the own
//! part is not formed: the parent subtracts it, for all such children
//! at once, from their `L₂₁` and `D` in the factors, and only the children's contributions are
//! passed on explicitly. On the lab's KKT matrices at N = 64 this skips 65 update matrices of
//! 190 × 190 (each computed, copied to the stack and added into the root front entry by entry);
//! replaying the 176 factorizations of a cold solve, the pivoted factorization went from
//! 6.12 to 2.40 ms (fastest of 3 alternating runs against the build before, `examples/replay.rs`,
//! 2026-12-15; docs/performance-log.md has the other degrees).
//!
//! The parent subtracts its deferred children's updates as products of dense blocks (faer's
//! kernels, one thread). On the lab's KKT matrices each child's `L₂₁` column is dense in
//! structure but nonzero on one axis's rows only (the entries that couple the axes are in the
//! parent's own columns), so the columns are read from the factors as their nonzero rows,
//! grouped by those rows, and each group is one product on its own rows (`Factors::grouped`);
//! at N = 64 the 191 × 191 update takes three products of 64 rows instead of one of 191.
//!
//! Within a front, runs of 1×1 pivots update the other fully summed columns in one pass: up to
//! [`PIVOT_RUN`] with the same operations in the same order as one pivot at a time, longer ones
//! (up to [`WIDE_RUN`]) through faer's products.

use crate::sparse::{reset, Symbolic, UpperCsc, NONE};
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};
use multiversion::multiversion;

/// Supernodes of up to this many columns are always merged into their parent by
/// [`Supernodes::relaxed`].
pub const RELAX_ALWAYS: usize = 2;

/// Largest share of explicit zeros [`Supernodes::relaxed`] accepts in a merged supernode of up
/// to 16 columns. It was 0.8: on the lab's KKT matrices that merged each collocation node's 8
/// columns into one front with 46 rows below, whose updates mostly multiplied stored zeros;
/// at 0.5 (with [`RELAX_ALWAYS`] 2, not 4) the pivoted factorization of those matrices took 30 %
/// less time (N = 16 and 32, replayed `ma27bd_` calls of the 150 s lab).
pub const RELAX_SMALL_SHARE: f64 = 0.5;

/// The supernode partition of the elimination tree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Supernodes {
    /// First column of each supernode, then `n` (length `ns + 1`).
    pub first: Vec<usize>,
    /// Parent supernode, or [`NONE`] for a root.
    pub parent: Vec<usize>,
    /// Order of each front without delays: its columns plus the rows below them.
    pub front: Vec<usize>,
    /// The rows below each supernode's columns, increasing, when worked out
    /// ([`Self::with_rows_below`]); [`factor_in`] otherwise gathers and sorts them per front.
    pub below: Option<RowsBelow>,
}

/// The rows below each supernode's columns: supernode `s` has `rows[ptr[s]..ptr[s + 1]]`.
///
/// They are the same with delayed pivots as without: a variable delayed from a child joins the
/// parent's fully summed ones, and a child's rows below are its ancestors' columns, so the
/// union a front gathers (its columns' rows, its children's rows below) never changes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RowsBelow {
    /// Start of each supernode's rows, then their total (length `ns + 1`).
    pub ptr: Vec<usize>,
    /// The rows, supernode after supernode.
    pub rows: Vec<usize>,
}

impl Supernodes {
    /// Fundamental supernodes of `sym`: column `j` joins `j − 1` when `j` is `j − 1`'s parent
    /// and only child and their patterns are nested (`count(j − 1) = count(j) + 1`). The order
    /// should be a postorder of the tree (as [`crate::analyse`] makes it) for chains to be
    /// consecutive; any order is correct, only the fronts get smaller.
    pub fn fundamental(sym: &Symbolic) -> Self {
        let n = sym.parent.len();
        let mut children = vec![0usize; n];
        for &p in &sym.parent {
            if p != NONE {
                children[p] += 1;
            }
        }
        let mut first = Vec::with_capacity(n + 1);
        for (j, &nc) in children.iter().enumerate() {
            let joins = j > 0
                && sym.parent[j - 1] == j
                && nc == 1
                && sym.counts[j - 1] == sym.counts[j] + 1;
            if !joins {
                first.push(j);
            }
        }
        first.push(n);
        let ns = first.len() - 1;
        let mut of = vec![0usize; n];
        for s in 0..ns {
            of[first[s]..first[s + 1]].fill(s);
        }
        let parent = (0..ns)
            .map(|s| match sym.parent[first[s + 1] - 1] {
                NONE => NONE,
                p => of[p],
            })
            .collect();
        let front = (0..ns)
            .map(|s| first[s + 1] - first[s] + sym.counts[first[s + 1] - 1])
            .collect();
        Self {
            first,
            parent,
            front,
            below: None,
        }
    }

    /// [`Self::fundamental`] supernodes, then each merged into its parent when that parent
    /// immediately follows it (the last child, in a postorder) and the merge stores few explicit
    /// zeros: always up to [`RELAX_ALWAYS`] columns, else while the zeros stay below a share of
    /// the front that shrinks as it grows (after CHOLMOD's rule, [`RELAX_SMALL_SHARE`] for up to
    /// 16 columns). Fewer, larger fronts trade a few zeros for much less assembly.
    pub fn relaxed(sym: &Symbolic) -> Self {
        let fund = Self::fundamental(sym);
        let ns = fund.len();
        if ns == 0 {
            return fund;
        }
        // Per group (identified by its last fundamental supernode): columns, rows below, zeros.
        let cols = |s: usize| fund.first[s + 1] - fund.first[s];
        let mut g_cols: Vec<usize> = (0..ns).map(cols).collect();
        let g_below: Vec<usize> = (0..ns).map(|s| fund.front[s] - cols(s)).collect();
        let mut g_zeros = vec![0usize; ns];
        let mut starts_group = vec![true; ns];
        for s in 0..ns - 1 {
            let p = s + 1;
            if fund.parent[s] != p {
                continue;
            }
            let (cc, bc, zc) = (g_cols[s], g_below[s], g_zeros[s]);
            let (cp, bp, zp) = (g_cols[p], g_below[p], g_zeros[p]);
            let ncols = cc + cp;
            let zeros = zc + zp + cc * (cp + bp - bc.min(cp + bp));
            let entries = ncols * (ncols + 1) / 2 + ncols * bp;
            let share = zeros as f64 / entries as f64;
            let merge = ncols <= RELAX_ALWAYS
                || (ncols <= 16 && share < RELAX_SMALL_SHARE)
                || (ncols <= 48 && share < 0.1)
                || share < 0.05;
            if merge {
                starts_group[p] = false;
                g_cols[p] = ncols;
                g_zeros[p] = zeros;
            }
        }
        let mut first = Vec::new();
        let mut group = vec![0usize; ns];
        for s in 0..ns {
            if starts_group[s] {
                first.push(fund.first[s]);
            }
            group[s] = first.len() - 1;
        }
        first.push(fund.first[ns]);
        let ng = first.len() - 1;
        let mut parent = vec![NONE; ng];
        let mut front = vec![0usize; ng];
        for s in 0..ns {
            let g = group[s];
            if s + 1 == ns || starts_group[s + 1] {
                // The group's last supernode: its parent and rows below are the group's.
                parent[g] = match fund.parent[s] {
                    NONE => NONE,
                    p => group[p],
                };
                front[g] = first[g + 1] - first[g] + g_below[s];
            }
        }
        Self {
            first,
            parent,
            front,
            below: None,
        }
    }

    /// The same supernodes with the rows below each worked out once from the lower triangle's
    /// pattern `lower`, so that a factorization neither gathers nor sorts them. Replaying the
    /// lab's records (`examples/replay.rs`, fastest of 6 alternating rounds, 2026-12-23), the
    /// multifrontal path took 10–14 % less time per call at N = 16, 32 and 64.
    pub fn with_rows_below(mut self, lower: &Lower) -> Self {
        let ns = self.len();
        let n = lower.ptr.len().saturating_sub(1);
        let mut stamp = vec![NONE; n];
        let (mut head, mut next) = (vec![NONE; ns], vec![NONE; ns]);
        for s in (0..ns).rev() {
            let p = self.parent[s];
            if p != NONE {
                next[s] = head[p];
                head[p] = s;
            }
        }
        let mut ptr = Vec::with_capacity(ns + 1);
        let mut rows = Vec::new();
        ptr.push(0);
        for (s, &children) in head.iter().enumerate() {
            let (first, last) = (self.first[s], self.first[s + 1]);
            let start = rows.len();
            for j in first..last {
                for &r in &lower.rows[lower.ptr[j]..lower.ptr[j + 1]] {
                    if r >= last && stamp[r] != s {
                        stamp[r] = s;
                        rows.push(r);
                    }
                }
            }
            let mut c = children;
            while c != NONE {
                for i in ptr[c]..ptr[c + 1] {
                    let r = rows[i];
                    if r >= last && stamp[r] != s {
                        stamp[r] = s;
                        rows.push(r);
                    }
                }
                c = next[c];
            }
            rows[start..].sort_unstable();
            ptr.push(rows.len());
        }
        self.below = Some(RowsBelow { ptr, rows });
        self
    }

    /// Number of supernodes.
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    /// True for the empty matrix.
    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// `(reals, integers)` the factors take without delayed pivots (see [`Factors`]).
    pub fn storage(&self) -> (usize, usize) {
        let (mut reals, mut ints) = (0, 0);
        for s in 0..self.len() {
            let (np, nf) = (self.first[s + 1] - self.first[s], self.front[s]);
            reals += front_reals(np, nf);
            ints += front_ints(np, nf);
        }
        (reals, ints)
    }
}

/// Reals of one front: `D` (two per pivot) and the trapezoid of `L` below the pivots.
pub fn front_reals(npiv: usize, nf: usize) -> usize {
    2 * npiv + npiv * nf - npiv * (npiv + 1) / 2
}

/// Integers of one front: `npiv`, `nf`, the pivot kinds and the `nf` indices.
pub fn front_ints(npiv: usize, nf: usize) -> usize {
    2 + npiv + nf
}

/// Pivot kinds in the factors.
pub mod kind {
    /// A 1×1 pivot.
    pub const ONE: i32 = 1;
    /// The first variable of a 2×2 pivot.
    pub const TWO_FIRST: i32 = 2;
    /// The second variable of a 2×2 pivot.
    pub const TWO_SECOND: i32 = 0;
}

/// The factors, front by front in elimination order.
///
/// `ints` holds, per front, `npiv`, `nf`, the `npiv` pivot kinds ([`kind`]) and the `nf` global
/// (permuted) indices: the pivots in elimination order, then the rows passed on. `reals` holds,
/// per front, `D` as two numbers per pivot (`(d, 0)` for a 1×1 pivot, `(a, b)` then `(c, 0)`
/// for a 2×2 pivot `[[a, b], [b, c]]`), then column `c` of `L` below its pivot (rows
/// `c + 1..nf`, `L(c + 1, c) = 0` inside a 2×2 pivot) for each pivot.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Factors {
    /// Integer part (see above).
    pub ints: Vec<i32>,
    /// Real part (see above).
    pub reals: Vec<f64>,
    /// Number of fronts.
    pub fronts: usize,
    /// Negative eigenvalues.
    pub negative: usize,
    /// 2×2 pivots.
    pub two_by_two: usize,
    /// Pivots delayed from a front to its parent (counted once per delay).
    pub delayed: usize,
    /// Largest front order.
    pub max_front: usize,
    /// Fronts whose own update was applied by their parent from the factors (see the module
    /// docs).
    pub deferred: usize,
    /// Fronts that subtracted their deferred children's updates group by group, not as one
    /// dense product: the children's `L₂₁` columns fall into groups by the rows where they are
    /// nonzero, and a group nonzero on the rows `S` only updates `F(S, S)`.
    pub grouped: usize,
}

/// An update matrix waiting for its parent, on the update stacks: its indices (the delayed
/// variables first) at `idx..idx + m` of the index stack, its lower triangle packed by columns
/// (`m (m + 1) / 2` values, column `b` from its diagonal down) at `values` of the value stack.
#[derive(Clone, Copy)]
struct Update {
    idx: usize,
    m: usize,
    delayed: usize,
    values: usize,
    /// A deferred front, whose own update was not formed (see [`Deferred`]).
    deferred: Option<Deferred>,
}

/// A front without delayed pivots whose own part of the update, `−L₂₁ D L₂₁ᵀ`, was not formed.
/// Its parent applies those parts of all such children at once, from their factors (`ints` at
/// `ip`, `reals` at `rp`, `npiv` pivots, order `nf`): one product instead of one update matrix
/// per child to compute, copy and add. At N = 64 the lab's root front has 65 such children, each
/// with a 190 × 190 update. What the front's own children added below its pivots is passed on
/// as a small explicit update: `pass` indices at `pass_idx` of the index stack, values (packed)
/// at the update's `values`.
#[derive(Clone, Copy)]
struct Deferred {
    ip: usize,
    rp: usize,
    npiv: usize,
    nf: usize,
    pass_idx: usize,
    pass: usize,
}

enum Pivot {
    One(usize),
    Two(usize, usize),
}

/// The lower triangle by columns of the matrix whose upper triangle is an [`UpperCsc`]: the
/// pattern, and where each entry's value sits in the upper triangle's `values`. It depends on
/// the pattern only, so it can be kept while the values change.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Lower {
    /// Column pointers (`n + 1`).
    pub ptr: Vec<usize>,
    /// Row indices (each `≥` its column).
    pub rows: Vec<usize>,
    /// Position of each entry in the upper triangle's `values`.
    pub src: Vec<usize>,
}

impl Lower {
    /// The lower triangle of `upper`'s pattern.
    pub fn of(upper: &UpperCsc) -> Self {
        let n = upper.n;
        let mut ptr = vec![0usize; n + 1];
        for &r in &upper.rows {
            ptr[r + 1] += 1;
        }
        for k in 0..n {
            ptr[k + 1] += ptr[k];
        }
        let mut next = ptr.clone();
        let mut rows = vec![0usize; upper.rows.len()];
        let mut src = vec![0usize; upper.rows.len()];
        for k in 0..n {
            for p in upper.colptr[k]..upper.colptr[k + 1] {
                let r = upper.rows[p];
                rows[next[r]] = k;
                src[next[r]] = p;
                next[r] += 1;
            }
        }
        Self { ptr, rows, src }
    }
}

/// Work arrays of [`factor_in`] and the factors it makes ([`Workspace::factors`]), kept between
/// calls so that a factorization allocates nothing once they have grown to the problem.
#[derive(Default)]
pub struct Workspace {
    /// Fronts with at least this many rows below their pivots (and no delayed pivot) have their
    /// own update applied by their parent, from the factors (see the module docs); `None`:
    /// [`DEFER_MIN_ROWS`].
    pub defer_min_rows: Option<usize>,
    /// A parent subtracts its deferred children's updates group by group (see
    /// [`Factors::grouped`]) when that costs at most this share of one dense product; `None`:
    /// [`GROUPED_MAX_SHARE`].
    pub grouped_max_share: Option<f64>,
    head: Vec<usize>,
    next: Vec<usize>,
    pending: Vec<Option<Update>>,
    live: Vec<usize>,
    idx_stack: Vec<usize>,
    value_stack: Vec<f64>,
    stamp: Vec<usize>,
    pos: Vec<usize>,
    idx: Vec<usize>,
    map: Vec<usize>,
    runs: Vec<(usize, usize)>,
    late: Vec<Update>,
    touched: Vec<bool>,
    pass: Vec<usize>,
    panel: Panel,
    buffer: Vec<f64>,
    ftol: Vec<f64>,
    kinds: Vec<i32>,
    d: Vec<(f64, f64)>,
    l1: Vec<f64>,
    l2: Vec<f64>,
    w: Vec<f64>,
    out: Factors,
}

impl Workspace {
    /// The factors of the last successful [`factor_in`].
    pub fn factors(&self) -> &Factors {
        &self.out
    }
}

/// Factorizes the matrix `upper` (upper triangle of the permuted matrix) on the fronts of
/// `sn`. `tol[k]` is the zero-pivot tolerance of index `k` and `u` the pivot threshold
/// (clamped to `(0, ½]`). Fails with the number of pivots eliminated when the matrix is
/// singular to working accuracy.
pub fn factor(upper: &UpperCsc, sn: &Supernodes, tol: &[f64], u: f64) -> Result<Factors, usize> {
    let mut ws = Workspace::default();
    factor_in(upper, &Lower::of(upper), sn, tol, u, &mut ws)?;
    Ok(std::mem::take(&mut ws.out))
}

/// [`factor`] with the lower triangle's pattern `lower` (of `upper`) given and all work arrays
/// in `ws`; the factors are [`Workspace::factors`].
///
/// Compiled for the baseline and for AVX2 + FMA, picked at the first call (see the crate's
/// *CPU features*). Every helper it calls is `#[inline(always)]`: a helper left out of line is
/// compiled once, for the baseline, and the AVX2 copy would run its loops two lanes wide.
#[multiversion(targets("x86_64+avx2+fma"))]
pub fn factor_in(
    upper: &UpperCsc,
    lower: &Lower,
    sn: &Supernodes,
    tol: &[f64],
    u: f64,
    ws: &mut Workspace,
) -> Result<(), usize> {
    let n = upper.n;
    let u = if u.is_finite() && u > 0.0 {
        u.min(0.5)
    } else {
        f64::MIN_POSITIVE
    };
    let (lower_ptr, lower_rows) = (&lower.ptr, &lower.rows);
    let ns = sn.len();
    let defer_min_rows = ws.defer_min_rows.unwrap_or(DEFER_MIN_ROWS);
    let grouped_max_share = ws.grouped_max_share.unwrap_or(GROUPED_MAX_SHARE);
    let Workspace {
        defer_min_rows: _,
        grouped_max_share: _,
        head,
        next,
        pending,
        live,
        idx_stack,
        value_stack,
        stamp,
        pos,
        idx,
        map,
        runs,
        late,
        touched,
        pass,
        panel,
        buffer,
        ftol,
        kinds,
        d,
        l1,
        l2,
        w,
        out,
    } = ws;
    let (reals, ints) = sn.storage();
    out.ints.clear();
    out.ints.reserve(ints);
    out.reals.clear();
    out.reals.reserve(reals);
    out.fronts = ns;
    out.negative = 0;
    out.two_by_two = 0;
    out.delayed = 0;
    out.max_front = 0;
    out.deferred = 0;
    out.grouped = 0;

    // Children of each supernode, as linked lists.
    reset(head, ns, NONE);
    reset(next, ns, NONE);
    for s in (0..ns).rev() {
        let p = sn.parent[s];
        if p != NONE {
            next[s] = head[p];
            head[p] = s;
        }
    }
    reset(pending, ns, None);
    // The supernodes whose updates are on the stacks, in the order they were pushed (so at
    // increasing stack positions).
    live.clear();
    // In a postorder the children's updates are always the top of the stacks when their parent
    // is assembled, so both stacks shrink back after each front; with any other order the
    // consumed entries just stay until the end of the call.
    idx_stack.clear();
    value_stack.clear();
    reset(stamp, n, NONE);
    reset(pos, n, 0);
    let mut eliminated = 0usize;

    for s in 0..ns {
        let (first, last) = (sn.first[s], sn.first[s + 1]);
        // The front's indices: the delayed variables, the own columns, then the rows below in
        // increasing order. With that order every child's update matrix (delayed variables
        // first, then increasing indices) and every original column map into the front
        // monotonically, so lower-triangle entries stay in the lower triangle.
        idx.clear();
        let mut c = head[s];
        while c != NONE {
            if let Some(up) = pending[c] {
                idx.extend_from_slice(&idx_stack[up.idx..up.idx + up.delayed]);
            }
            c = next[c];
        }
        idx.extend(first..last);
        let nfs = idx.len();
        let gather = |idx: &mut Vec<usize>, stamp: &mut Vec<usize>| {
            for &g in idx.iter() {
                stamp[g] = s;
            }
            for j in first..last {
                for &r in &lower_rows[lower_ptr[j]..lower_ptr[j + 1]] {
                    if stamp[r] != s {
                        stamp[r] = s;
                        idx.push(r);
                    }
                }
            }
            let mut c = head[s];
            while c != NONE {
                if let Some(up) = pending[c] {
                    for &g in &idx_stack[up.idx + up.delayed..up.idx + up.m] {
                        if stamp[g] != s {
                            stamp[g] = s;
                            idx.push(g);
                        }
                    }
                }
                c = next[c];
            }
            idx[nfs..].sort_unstable();
        };
        match &sn.below {
            Some(b) => {
                idx.extend_from_slice(&b.rows[b.ptr[s]..b.ptr[s + 1]]);
                if cfg!(debug_assertions) {
                    let mut check = idx[..nfs].to_vec();
                    gather(&mut check, stamp);
                    debug_assert_eq!(check, *idx, "supernode {s}: the rows below");
                }
            }
            None => gather(idx, stamp),
        }
        for (p, &g) in idx.iter().enumerate() {
            pos[g] = p;
        }
        let nf = idx.len();
        out.max_front = out.max_front.max(nf);

        // Only a front with enough rows below its fully summed ones can be deferred; the others
        // take the plain path, without the bookkeeping below.
        let may_defer = sn.parent[s] != NONE && nf - nfs >= defer_min_rows.max(1);
        // Which positions the children's updates reach: the columns below the fully summed
        // ones that nothing reaches are not read before the Schur update (and never, when the
        // front is deferred), so they are cleared only then.
        reset(touched, nf, !may_defer);
        let mut c = if may_defer { head[s] } else { NONE };
        while c != NONE {
            if let Some(up) = pending[c] {
                // A deferred child's passed-on indices are among its rows below.
                for &g in &idx_stack[up.idx..up.idx + up.m] {
                    touched[pos[g]] = true;
                }
            }
            c = next[c];
        }
        // Assembly. Only the lower triangle of the front is ever read or written, so only it is
        // cleared (the memset of whole fronts was a tenth of a factorization at N = 64).
        if buffer.len() < nf * nf {
            buffer.resize(nf * nf, 0.0);
        }
        let front = &mut buffer[..nf * nf];
        for j in (0..nf).filter(|&j| j < nfs || touched[j]) {
            front[j * nf + j..(j + 1) * nf].fill(0.0);
        }
        for j in first..last {
            let col = pos[j] * nf;
            for p in lower_ptr[j]..lower_ptr[j + 1] {
                front[pos[lower_rows[p]] + col] += upper.values[lower.src[p]];
            }
        }
        let mut lowest = (usize::MAX, usize::MAX);
        late.clear();
        let mut c = head[s];
        while c != NONE {
            if let Some(up) = pending[c].take() {
                lowest = lowest.min((up.idx, up.values));
                let (at, m) = match up.deferred {
                    Some(f) => {
                        late.push(up);
                        (f.pass_idx, f.pass)
                    }
                    None => (up.idx, up.m),
                };
                map.clear();
                map.extend(idx_stack[at..at + m].iter().map(|&g| pos[g]));
                let values = &value_stack[up.values..up.values + packed(m)];
                add_update(front, nf, map, values, runs);
            }
            c = next[c];
        }
        if !late.is_empty() {
            let grouped = apply_deferred(
                front,
                nf,
                late,
                idx_stack,
                pos,
                out,
                panel,
                grouped_max_share,
            );
            out.grouped += usize::from(grouped);
        }
        if lowest.0 != usize::MAX {
            // The stacks shrink back when no update still waiting lies above the ones consumed.
            live.retain(|&c| pending[c].is_some());
            let above = live
                .last()
                .and_then(|&c| pending[c])
                .is_some_and(|p| p.idx >= lowest.0);
            if !above {
                idx_stack.truncate(lowest.0.min(idx_stack.len()));
                value_stack.truncate(lowest.1.min(value_stack.len()));
            }
        }

        // Partial factorization of the fully summed block.
        ftol.clear();
        ftol.extend(idx.iter().map(|&g| tol[g]));
        kinds.clear();
        d.clear();
        let part = partial_factor(
            &mut buffer[..nf * nf],
            nf,
            nfs,
            idx,
            ftol,
            u,
            kinds,
            d,
            l1,
            l2,
        )
        .map_err(|done| eliminated + done)?;
        let npiv = kinds.len();
        let delayed = nfs - npiv;
        // Defer when no pivot was delayed and the children touched at most half the rows below
        // (passing those on stays cheaper than the whole update).
        pass.clear();
        if may_defer {
            pass.extend((nfs..nf).filter(|&p| touched[p]));
        }
        let defer = may_defer && delayed == 0 && 2 * pass.len() <= nf - nfs;
        if !defer {
            let front = &mut buffer[..nf * nf];
            for j in (nfs..nf).filter(|&j| !touched[j]) {
                front[j * nf + j..(j + 1) * nf].fill(0.0);
            }
            schur_update(&mut buffer[..nf * nf], nf, nfs, kinds, d, w);
        }
        let (ip, rp) = (out.ints.len(), out.reals.len());
        out.deferred += usize::from(defer);
        eliminated += npiv;
        if delayed > 0 && sn.parent[s] == NONE {
            return Err(eliminated);
        }
        out.delayed += delayed;
        out.negative += part.negative;
        out.two_by_two += part.two_by_two;

        // The factors of this front.
        out.ints.push(npiv as i32);
        out.ints.push(nf as i32);
        out.ints.extend_from_slice(kinds);
        out.ints.extend(idx.iter().map(|&g| g as i32));
        for &(x, y) in d.iter() {
            out.reals.extend([x, y]);
        }
        for c in 0..npiv {
            out.reals
                .extend_from_slice(&buffer[c + 1 + c * nf..(c + 1) * nf]);
        }

        // The update matrix for the parent.
        if sn.parent[s] != NONE && npiv < nf {
            let m = nf - npiv;
            let up = Update {
                idx: idx_stack.len(),
                m,
                delayed,
                values: value_stack.len(),
                deferred: defer.then_some(Deferred {
                    ip,
                    rp,
                    npiv,
                    nf,
                    pass_idx: idx_stack.len() + m,
                    pass: pass.len(),
                }),
            };
            idx_stack.extend_from_slice(&idx[npiv..]);
            if defer {
                idx_stack.extend(pass.iter().map(|&p| idx[p]));
                value_stack.reserve(packed(pass.len()));
                for (b, &pb) in pass.iter().enumerate() {
                    let col = pb * nf;
                    value_stack.extend(pass[b..].iter().map(|&pa| buffer[col + pa]));
                }
            } else {
                value_stack.reserve(packed(m));
                for b in 0..m {
                    let col = (npiv + b) * nf;
                    value_stack.extend_from_slice(&buffer[col + npiv + b..col + nf]);
                }
            }
            pending[s] = Some(up);
            live.push(s);
        }
    }
    if eliminated != n {
        return Err(eliminated);
    }
    Ok(())
}

/// Adds an update matrix (packed lower triangle, indices mapped to the front's positions `map`,
/// increasing) into the front. The positions mostly come in runs of consecutive ones (a child's
/// rows below are most of its parent's), so each column is added run by run, as slices.
#[inline(always)]
fn add_update(
    front: &mut [f64],
    nf: usize,
    map: &[usize],
    values: &[f64],
    runs: &mut Vec<(usize, usize)>,
) {
    let m = map.len();
    if m < RUNS_MIN_ROWS {
        let mut off = 0;
        for (b, &pb) in map.iter().enumerate() {
            let col = pb * nf;
            for (&pa, &v) in map[b..].iter().zip(&values[off..off + m - b]) {
                front[pa + col] += v;
            }
            off += m - b;
        }
        return;
    }
    runs.clear();
    let mut b = 0;
    while b < m {
        let mut e = b + 1;
        while e < m && map[e] == map[e - 1] + 1 {
            e += 1;
        }
        runs.push((b, e));
        b = e;
    }
    let mut off = 0;
    let mut first_run = 0;
    for (b, &pb) in map.iter().enumerate() {
        let col = pb * nf;
        if runs[first_run].1 <= b {
            first_run += 1;
        }
        let mut v = off;
        for &(rs, re) in &runs[first_run..] {
            let rs = rs.max(b);
            let len = re - rs;
            let at = col + map[rs];
            for (t, &x) in front[at..at + len].iter_mut().zip(&values[v..v + len]) {
                *t += x;
            }
            v += len;
        }
        off += m - b;
    }
}

/// Fronts with fewer rows below their pivots form their update as usual, by default
/// ([`Workspace::defer_min_rows`]): the deferred product's set-up (marking the rows, gathering
/// the panel) costs more than it saves on small updates. Replaying recorded lab factorizations
/// (`examples/replay.rs`, fastest of 3–5 alternating runs), deferring every front made N = 8
/// 2–17 % slower than before in three sittings; with 48, N = 8 and 16 (whose fronts have fewer
/// rows) are as before and N = 32 and 64 keep the gain.
pub const DEFER_MIN_ROWS: usize = 48;

/// Updates with fewer indices are added entry by entry: finding the runs costs more.
const RUNS_MIN_ROWS: usize = 16;

/// Work arrays of [`apply_deferred`].
#[derive(Default)]
struct Panel {
    mark: Vec<bool>,
    upos: Vec<usize>,
    uidx: Vec<usize>,
    panel: Vec<f64>,
    wpanel: Vec<f64>,
    tmp: Vec<f64>,
    groups: Groups,
}

/// Subtracts the updates `L₂₁ D L₂₁ᵀ` of the deferred children `late` from the front: their
/// `L₂₁` columns gathered side by side as `P` (rows: the front positions `U` any of them
/// touches), `W = P D`, then `F(U, U) −= P Wᵀ`: group by group when the columns fall into
/// groups with few nonzero rows (true is returned), else as one dense product.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn apply_deferred(
    front: &mut [f64],
    nf: usize,
    late: &[Update],
    idx_stack: &[usize],
    pos: &[usize],
    out: &Factors,
    ws: &mut Panel,
    grouped_max_share: f64,
) -> bool {
    let Panel {
        mark,
        upos,
        uidx,
        panel,
        wpanel,
        tmp,
        groups,
    } = ws;
    reset(mark, nf, false);
    for up in late {
        for &g in &idx_stack[up.idx..up.idx + up.m] {
            mark[pos[g]] = true;
        }
    }
    upos.clear();
    reset(uidx, nf, 0);
    for (p, _) in mark.iter().enumerate().filter(|(_, &m)| m) {
        uidx[p] = upos.len();
        upos.push(p);
    }
    let nu = upos.len();
    let k: usize = late.iter().flat_map(|up| up.deferred).map(|f| f.npiv).sum();
    groups.collect(late, idx_stack, pos, uidx, out);
    if groups.find(nu, k, grouped_max_share) {
        groups.subtract(front, nf, upos, tmp);
        return true;
    }
    groups.dense(panel, wpanel, nu, k);
    let p = MatRef::from_column_major_slice(&panel[..nu * k], nu, k);
    let w = MatRef::from_column_major_slice(&wpanel[..nu * k], nu, k);
    let first = upos.first().copied().unwrap_or(0);
    if nu > 0 && upos[nu - 1] - first == nu - 1 {
        // U is a block of consecutive positions: subtract in place.
        let dst = MatMut::from_column_major_slice_with_stride_mut(
            &mut front[first + first * nf..],
            nu,
            nu,
            nf,
        );
        lower_product(dst, Accum::Add, p, w, -1.0);
        return false;
    }
    tmp.resize(nu * nu, 0.0);
    let dst = MatMut::from_column_major_slice_mut(&mut tmp[..nu * nu], nu, nu);
    lower_product(dst, Accum::Replace, p, w, 1.0);
    scatter_subtract(front, nf, upos, &tmp[..nu * nu], nu);
    false
}

/// `F(U, U) −= C` for the lower triangle of the `nu × nu` matrix `c` (column-major), `U` the
/// increasing front positions `upos`.
#[inline(always)]
fn scatter_subtract(front: &mut [f64], nf: usize, upos: &[usize], c: &[f64], nu: usize) {
    for (j, &pj) in upos.iter().enumerate() {
        let fc = pj * nf;
        for (&pi, &v) in upos[j..].iter().zip(&c[j * nu + j..(j + 1) * nu]) {
            front[pi + fc] -= v;
        }
    }
}

/// The deferred children's `L₂₁` columns, each as its nonzero rows and their values, grouped by
/// those rows. On the lab's KKT matrices (the records of cold solves at N = 32 and 64) the
/// columns are dense in structure but each is nonzero on the rows of one axis only (one of
/// three interleaved sets); the entries that couple the axes are in the parent's own columns.
/// A column nonzero on the rows `S` only updates `F(S, S)`, so each group is one dense product
/// of `|S|` rows instead of a share of one over all `nu`.
#[derive(Default)]
struct Groups {
    /// Per column: a hash of its rows, and the column (sorted by hash, then column).
    keys: Vec<(u64, usize)>,
    /// Where each column starts in `rows` and `vals` (which run in step), then their length.
    at: Vec<usize>,
    /// Per column, what makes its column of `W = P D` from its own values and its 2×2
    /// partner's (on the same rows).
    scale: Vec<Scale>,
    rows: Vec<usize>,
    vals: Vec<f64>,
    /// The groups: ranges of `keys`.
    runs: Vec<(usize, usize)>,
    gp: Vec<f64>,
    gw: Vec<f64>,
    gpos: Vec<usize>,
}

/// A column of `W = P D`: `d · x` for a 1×1 pivot; for a 2×2 pivot `[a b; b c]`, the first
/// column `a x₀ + b x₁` and the second `b x₀ + c x₁`.
#[derive(Clone, Copy)]
enum Scale {
    One(f64),
    First(f64, f64),
    Second(f64, f64),
}

/// FNV-1a over a column's rows.
fn rows_hash(rows: &[usize]) -> u64 {
    rows.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &i| {
        (h ^ i as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Grouping pays off when the groups' products cost at most this share of the dense one
/// (`Σ |S|² · columns` against `nu² · k`), by default ([`Workspace::grouped_max_share`]).
pub const GROUPED_MAX_SHARE: f64 = 0.5;

impl Groups {
    /// Reads the children's columns from the factors: the rows (as positions `uidx` in `U`)
    /// where a column is nonzero, or for a 2×2 pivot where either of its two columns is, with
    /// the values there.
    #[inline(always)]
    fn collect(
        &mut self,
        late: &[Update],
        idx_stack: &[usize],
        pos: &[usize],
        uidx: &[usize],
        out: &Factors,
    ) {
        self.at.clear();
        self.scale.clear();
        self.rows.clear();
        self.vals.clear();
        for up in late {
            let Some(Deferred {
                ip,
                rp,
                npiv,
                nf: cnf,
                ..
            }) = up.deferred
            else {
                continue;
            };
            let m = cnf - npiv;
            let rows = &idx_stack[up.idx..up.idx + m];
            let kinds = &out.ints[ip + 2..ip + 2 + npiv];
            let dd = &out.reals[rp..rp + 2 * npiv];
            // Column p of L holds the child's positions p + 1..cnf; its last m are the rows
            // below.
            let below = |p: usize| {
                let lp = rp + 2 * npiv + p * cnf - p * (p + 1) / 2;
                &out.reals[lp + (npiv - p - 1)..lp + (cnf - p - 1)]
            };
            let mut p = 0;
            while p < npiv {
                let r0 = self.rows.len();
                if kinds[p] == kind::ONE {
                    for (&g, &x) in rows.iter().zip(below(p)) {
                        if x != 0.0 {
                            self.rows.push(uidx[pos[g]]);
                            self.vals.push(x);
                        }
                    }
                    self.at.push(r0);
                    self.scale.push(Scale::One(dd[2 * p]));
                    p += 1;
                } else {
                    let (x0, x1) = (below(p), below(p + 1));
                    for ((&g, &a), &b) in rows.iter().zip(x0).zip(x1) {
                        if a != 0.0 || b != 0.0 {
                            self.rows.push(uidx[pos[g]]);
                            self.vals.push(a);
                        }
                    }
                    let len = self.rows.len() - r0;
                    for ((&a, &b), _) in x0.iter().zip(x1).zip(rows) {
                        if a != 0.0 || b != 0.0 {
                            self.vals.push(b);
                        }
                    }
                    self.rows.extend_from_within(r0..r0 + len);
                    self.at.push(r0);
                    self.at.push(r0 + len);
                    let (a, b, c) = (dd[2 * p], dd[2 * p + 1], dd[2 * p + 2]);
                    self.scale.push(Scale::First(a, b));
                    self.scale.push(Scale::Second(b, c));
                    p += 2;
                }
            }
        }
        // The end of the last column.
        self.at.push(self.rows.len());
    }

    /// The rows of column `c`.
    fn col_rows(&self, c: usize) -> &[usize] {
        &self.rows[self.at[c]..self.at[c + 1]]
    }

    /// The values of column `c`.
    fn col_vals(&self, c: usize) -> &[f64] {
        &self.vals[self.at[c]..self.at[c + 1]]
    }

    /// Groups the `k` collected columns; false when the grouped products would not save
    /// enough (the dense product is then used).
    #[inline(always)]
    fn find(&mut self, nu: usize, k: usize, share: f64) -> bool {
        self.keys.clear();
        self.runs.clear();
        for c in 0..k {
            let rows = self.col_rows(c);
            if !rows.is_empty() {
                self.keys.push((rows_hash(rows), c));
            }
        }
        self.keys.sort_unstable();
        let (mut cost, dense) = (0.0, (nu * nu) as f64 * k as f64);
        let mut b = 0;
        while b < self.keys.len() {
            let (h, c0) = self.keys[b];
            let lead = self.col_rows(c0);
            let mut e = b + 1;
            while e < self.keys.len() && self.keys[e].0 == h {
                if self.col_rows(self.keys[e].1) != lead {
                    // A hash collision: not worth resolving.
                    return false;
                }
                e += 1;
            }
            cost += (lead.len() * lead.len()) as f64 * (e - b) as f64;
            self.runs.push((b, e));
            b = e;
        }
        cost <= share * dense
    }

    /// The values of column `c` of `W`, into `w`.
    #[inline(always)]
    fn w_column(&self, c: usize, w: &mut Vec<f64>) {
        let own = self.col_vals(c);
        match self.scale[c] {
            Scale::One(d) => w.extend(own.iter().map(|&x| d * x)),
            Scale::First(a, b) => {
                let partner = self.col_vals(c + 1);
                w.extend(own.iter().zip(partner).map(|(&x0, &x1)| a * x0 + b * x1));
            }
            Scale::Second(b, cc) => {
                let partner = self.col_vals(c - 1);
                w.extend(partner.iter().zip(own).map(|(&x0, &x1)| b * x0 + cc * x1));
            }
        }
    }

    /// Subtracts each group's product from the front.
    #[inline(always)]
    fn subtract(&mut self, front: &mut [f64], nf: usize, upos: &[usize], tmp: &mut Vec<f64>) {
        let (mut gp, mut gw, mut gpos) = (
            std::mem::take(&mut self.gp),
            std::mem::take(&mut self.gw),
            std::mem::take(&mut self.gpos),
        );
        for &(b, e) in &self.runs {
            let rows = self.col_rows(self.keys[b].1);
            let (m, kc) = (rows.len(), e - b);
            gp.clear();
            gw.clear();
            for &(_, c) in &self.keys[b..e] {
                gp.extend_from_slice(self.col_vals(c));
                self.w_column(c, &mut gw);
            }
            let p = MatRef::from_column_major_slice(&gp[..m * kc], m, kc);
            let w = MatRef::from_column_major_slice(&gw[..m * kc], m, kc);
            tmp.resize(m * m, 0.0);
            let dst = MatMut::from_column_major_slice_mut(&mut tmp[..m * m], m, m);
            lower_product(dst, Accum::Replace, p, w, 1.0);
            gpos.clear();
            gpos.extend(rows.iter().map(|&i| upos[i]));
            scatter_subtract(front, nf, &gpos, &tmp[..m * m], m);
        }
        (self.gp, self.gw, self.gpos) = (gp, gw, gpos);
    }

    /// The collected columns as the dense `nu × k` panels `P` and `W`.
    #[inline(always)]
    fn dense(&mut self, panel: &mut Vec<f64>, wpanel: &mut Vec<f64>, nu: usize, k: usize) {
        reset(panel, nu * k, 0.0);
        reset(wpanel, nu * k, 0.0);
        let mut w = std::mem::take(&mut self.gw);
        for c in 0..k {
            w.clear();
            self.w_column(c, &mut w);
            for ((&i, &x), &y) in self.col_rows(c).iter().zip(self.col_vals(c)).zip(&w) {
                panel[c * nu + i] = x;
                wpanel[c * nu + i] = y;
            }
        }
        self.gw = w;
    }
}

/// The lower triangle of `dst = accum(dst) + alpha · P Wᵀ`, at the speed of a dense product
/// (faer's kernels, sequential).
#[inline(always)]
fn lower_product(
    dst: MatMut<'_, f64>,
    accum: Accum,
    p: MatRef<'_, f64>,
    w: MatRef<'_, f64>,
    alpha: f64,
) {
    triangular::matmul(
        dst,
        BlockStructure::TriangularLower,
        accum,
        p,
        BlockStructure::Rectangular,
        w.transpose(),
        BlockStructure::Rectangular,
        alpha,
        Par::Seq,
    );
}

/// Entries of the packed lower triangle of an `m × m` matrix.
fn packed(m: usize) -> usize {
    m * (m + 1) / 2
}

/// What [`partial_factor`] eliminated (the pivots' kinds and `D` go to its `kinds`, `d`).
struct Partial {
    negative: usize,
    two_by_two: usize,
}

/// Swaps positions `k < p` of the front (rows and columns of the trailing matrix, and the rows
/// of the `L` columns already computed), with their indices and tolerances.
#[inline(always)]
fn swap(f: &mut [f64], nf: usize, k: usize, p: usize, idx: &mut [usize], tol: &mut [f64]) {
    if k == p {
        return;
    }
    debug_assert!(k < p);
    for j in 0..k {
        f.swap(k + j * nf, p + j * nf);
    }
    f.swap(k + k * nf, p + p * nf);
    for i in k + 1..p {
        f.swap(i + k * nf, p + i * nf);
    }
    for i in p + 1..nf {
        f.swap(i + k * nf, i + p * nf);
    }
    idx.swap(k, p);
    tol.swap(k, p);
}

/// Eliminates as many of the `nfs` fully summed variables of the dense front `f` (`nf × nf`,
/// lower triangle, column-major) as pass the threshold test. The pivots are moved to the
/// leading positions (with `idx` and `tol`); on return column `c < npiv` holds `L` below its
/// pivot (`L(c + 1, c) = 0` inside a 2×2 pivot, whose off-diagonal is in `d`) and the trailing
/// matrix from `npiv` on is the update matrix, the rejected (delayed) variables first. `Err`
/// gives the pivots eliminated before a fully summed row turned out to be zero.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn partial_factor(
    f: &mut [f64],
    nf: usize,
    nfs: usize,
    idx: &mut [usize],
    tol: &mut [f64],
    u: f64,
    kinds: &mut Vec<i32>,
    dd: &mut Vec<(f64, f64)>,
    l1: &mut Vec<f64>,
    l2: &mut Vec<f64>,
) -> Result<Partial, usize> {
    let mut out = Partial {
        negative: 0,
        two_by_two: 0,
    };
    let mut k = 0;
    while k < nfs {
        let Some(pivot) = choose(f, nf, k, nfs, u, tol).map_err(|_| k)? else {
            break;
        };
        match pivot {
            Pivot::One(j) => {
                swap(f, nf, k, j, idx, tol);
                // A run of 1×1 pivots, each the first candidate `choose` would try: the next
                // column is brought up to date by the run so far (it is all the test reads),
                // and the rest of the fully summed columns take the whole run in one pass.
                let mut b = 1;
                let mut current = k + 1;
                while b < WIDE_RUN && k + b < nfs {
                    let kb = k + b;
                    for c in k..kb {
                        let w = f[kb + c * nf];
                        if w != 0.0 {
                            let cj = w / f[c + c * nf];
                            let (src, dst) = f.split_at_mut(kb * nf);
                            let target = &mut dst[kb..nf];
                            for (t, &v) in target.iter_mut().zip(&src[c * nf + kb..(c + 1) * nf]) {
                                *t -= v * cj;
                            }
                        }
                    }
                    current = kb + 1;
                    if !first_candidate_passes(f, nf, kb, u, tol) {
                        break;
                    }
                    b += 1;
                }
                if b <= PIVOT_RUN {
                    run_update(f, nf, k, b, current, nfs);
                } else {
                    // `l1` is the 2×2 branch's scratch, free here.
                    wide_update(f, nf, k, b, current, nfs, l1);
                }
                for c in k..k + b {
                    let d = f[c + c * nf];
                    for v in &mut f[c * nf + c + 1..(c + 1) * nf] {
                        *v /= d;
                    }
                    if d < 0.0 {
                        out.negative += 1;
                    }
                    kinds.push(kind::ONE);
                    dd.push((d, 0.0));
                }
                k += b;
            }
            Pivot::Two(j, r) => {
                swap(f, nf, k, j, idx, tol);
                // Position k's old content is now at j.
                let r = if r == k { j } else { r };
                swap(f, nf, k + 1, r, idx, tol);
                let (a, b, c) = (f[k + k * nf], f[k + 1 + k * nf], f[k + 1 + (k + 1) * nf]);
                let det = a * c - b * b;
                l1.clear();
                l2.clear();
                for i in k + 2..nf {
                    let (v1, v2) = (f[i + k * nf], f[i + (k + 1) * nf]);
                    l1.push((v1 * c - v2 * b) / det);
                    l2.push((v2 * a - v1 * b) / det);
                }
                let (head, tail) = f.split_at_mut((k + 2) * nf);
                let (col_k, col_k1) = head[k * nf..].split_at(nf);
                for jj in k + 2..nfs.max(k + 2) {
                    let (w1, w2) = (col_k[jj], col_k1[jj]);
                    if w1 == 0.0 && w2 == 0.0 {
                        continue;
                    }
                    let start = (jj - k - 2) * nf;
                    let target = &mut tail[start + jj..start + nf];
                    let off = jj - k - 2;
                    for ((t, &x1), &x2) in target.iter_mut().zip(&l1[off..]).zip(&l2[off..]) {
                        *t -= x1 * w1 + x2 * w2;
                    }
                }
                f[k + 1 + k * nf] = 0.0;
                f[k + 2 + k * nf..(k + 1) * nf].copy_from_slice(l1);
                f[k + 2 + (k + 1) * nf..(k + 2) * nf].copy_from_slice(l2);
                if det < 0.0 {
                    out.negative += 1;
                } else if a < 0.0 {
                    out.negative += 2;
                }
                out.two_by_two += 1;
                kinds.extend([kind::TWO_FIRST, kind::TWO_SECOND]);
                dd.extend([(a, b), (c, 0.0)]);
                k += 2;
            }
        }
    }
    Ok(out)
}

/// Longest run of 1×1 pivots whose updates go to the other fully summed columns through the
/// kernel that keeps one pivot at a time's operations and their order (`run_update`; each
/// target column is read and written once per run, not once per pivot); longer runs, up to
/// [`WIDE_RUN`], go through faer's products. Replaying the record of a cold lab solve at N = 64 (`examples/replay.rs`,
/// 10 alternating rounds, 2026-12-23), runs of 8 took as long as runs of 4 (fastest round 1325
/// against 1296 µs per call); docs/performance-log.md (eleventh step) has runs of 4
/// against single pivots.
pub const PIVOT_RUN: usize = 4;

/// The threshold test of a 1×1 pivot `a` whose column's other entries are at most `gamma`:
/// `Ok(true)` when it passes, `Err` when the row is singular (non-finite, or zero but for a
/// negligible diagonal).
fn one_by_one(a: f64, gamma: f64, tol: f64, u: f64) -> Result<bool, ()> {
    if !a.is_finite() || !gamma.is_finite() || gamma == 0.0 && a.abs() <= tol {
        return Err(());
    }
    Ok(a.abs() > tol && a.abs() >= u * gamma)
}

/// Whether the first candidate of `choose` at position `k`, column `k` itself, passes as a 1×1
/// pivot: the same test on the same values (the column must be up to date; nothing else is
/// read). False also where `choose` would report a singular row; `choose` then says so.
#[inline(always)]
fn first_candidate_passes(f: &[f64], nf: usize, k: usize, u: f64, tol: &[f64]) -> bool {
    let gamma = abs_max(&f[k * nf + k + 1..(k + 1) * nf]);
    one_by_one(f[k + k * nf], gamma, tol[k], u) == Ok(true)
}

/// Longest run of 1×1 pivots; runs longer than [`PIVOT_RUN`] update the other fully summed
/// columns through faer's products (`wide_update`). Replaying the lab's records
/// (`examples/replay.rs`, fastest of 5 alternating rounds, 2026-12-23), runs of up to 16 took
/// 6–12 % less time per call than runs of up to 4 at N = 16, 32 and 64, and no more than runs
/// of up to 32 (at N = 16, 32, 64) or 64 (at N = 32, 64).
pub const WIDE_RUN: usize = 16;

/// [`run_update`] for a long run, as dense products: the square block of the fully summed
/// columns `from..nfs` (lower triangle) and the rows below it, each `−= V Wᵀ` with `V` the run's
/// columns (not yet divided) and `W = V D⁻¹` on the rows `from..nfs`. Rounding differs from
/// one pivot at a time (no term is skipped, the order is faer's).
#[inline(always)]
fn wide_update(
    f: &mut [f64],
    nf: usize,
    k: usize,
    b: usize,
    from: usize,
    nfs: usize,
    w: &mut Vec<f64>,
) {
    if from >= nfs {
        return;
    }
    let m = nfs - from;
    let (src, dst) = f.split_at_mut((k + b) * nf);
    w.clear();
    for i in 0..b {
        let c = (k + i) * nf;
        let d = src[c + k + i];
        w.extend(src[c + from..c + nfs].iter().map(|&v| v / d));
    }
    let wm = MatRef::from_column_major_slice(&w[..m * b], m, b);
    let top = MatRef::from_column_major_slice_with_stride(&src[k * nf + from..], m, b, nf);
    let at = (from - k - b) * nf;
    let square = MatMut::from_column_major_slice_with_stride_mut(&mut dst[at + from..], m, m, nf);
    lower_product(square, Accum::Add, top, wm, -1.0);
    if nf > nfs {
        let below =
            MatRef::from_column_major_slice_with_stride(&src[k * nf + nfs..], nf - nfs, b, nf);
        let rect =
            MatMut::from_column_major_slice_with_stride_mut(&mut dst[at + nfs..], nf - nfs, m, nf);
        faer::linalg::matmul::matmul(rect, Accum::Add, below, wm.transpose(), -1.0, Par::Seq);
    }
}

/// Subtracts the updates of the `b` pivots `k..k + b` (their columns not yet divided by the
/// pivots) from the fully summed columns `from..nfs`, rows from each column's diagonal down:
/// the terms of each entry in pivot order and each skipped where its multiplier is zero, so the
/// result is the one of `b` rank-1 updates in turn, bit for bit.
#[inline(always)]
fn run_update(f: &mut [f64], nf: usize, k: usize, b: usize, from: usize, nfs: usize) {
    let (src, dst) = f.split_at_mut((k + b) * nf);
    let cols = &src[k * nf..];
    // The kernels below take up to 4 terms.
    const _: () = assert!(PIVOT_RUN <= 4);
    let mut terms = [(0usize, 0.0f64); PIVOT_RUN];
    for jj in from..nfs {
        let mut n = 0;
        for i in 0..b {
            let w = cols[i * nf + jj];
            if w != 0.0 {
                terms[n] = (i * nf, w / cols[i * nf + k + i]);
                n += 1;
            }
        }
        let start = (jj - k - b) * nf;
        let target = &mut dst[start + jj..start + nf];
        match n {
            0 => {}
            1 => subtract_terms::<1>(target, cols, &terms, jj),
            2 => subtract_terms::<2>(target, cols, &terms, jj),
            3 => subtract_terms::<3>(target, cols, &terms, jj),
            _ => subtract_terms::<4>(target, cols, &terms, jj),
        }
    }
}

/// `target[i] −= Σ_q cols[o_q + jj + i] · c_q` over the first `Q` terms `(o_q, c_q)`, the
/// terms subtracted one after the other in their order (as `Q` rank-1 updates would).
#[inline(always)]
fn subtract_terms<const Q: usize>(
    target: &mut [f64],
    cols: &[f64],
    terms: &[(usize, f64)],
    jj: usize,
) {
    let len = target.len();
    let v: [&[f64]; Q] = std::array::from_fn(|q| &cols[terms[q].0 + jj..terms[q].0 + jj + len]);
    let c: [f64; Q] = std::array::from_fn(|q| terms[q].1);
    for (i, t) in target.iter_mut().enumerate() {
        let mut acc = *t;
        for q in 0..Q {
            acc -= v[q][i] * c[q];
        }
        *t = acc;
    }
}

/// The deferred update of the rows below the fully summed ones: `C −= L₂₁ D L₂₁ᵀ` over the
/// columns `nfs..nf`, with `L₂₁` the rows `nfs..nf` of the pivot columns. Column by column of
/// `C`, so each stays in cache while every pivot column is applied to it (the per-pivot rank-1
/// form streamed the whole block once per pivot).
#[inline(always)]
fn schur_update(
    f: &mut [f64],
    nf: usize,
    nfs: usize,
    kinds: &[i32],
    d: &[(f64, f64)],
    w: &mut Vec<f64>,
) {
    let npiv = kinds.len();
    if npiv == 0 || nfs >= nf {
        return;
    }
    let m = nf - nfs;
    // W = L₂₁ D (m × npiv, column-major).
    reset(w, m * npiv, 0.0);
    let mut c = 0;
    while c < npiv {
        let lc = &f[c * nf + nfs..(c + 1) * nf];
        if kinds[c] == kind::ONE {
            let d = d[c].0;
            for (wi, &l) in w[c * m..(c + 1) * m].iter_mut().zip(lc) {
                *wi = d * l;
            }
            c += 1;
        } else {
            let (a, b, cc) = (d[c].0, d[c].1, d[c + 1].0);
            let lc1 = &f[(c + 1) * nf + nfs..(c + 2) * nf];
            let (w0, w1) = w[c * m..(c + 2) * m].split_at_mut(m);
            for i in 0..m {
                w0[i] = a * lc[i] + b * lc1[i];
                w1[i] = b * lc[i] + cc * lc1[i];
            }
            c += 2;
        }
    }
    let (pivots, block) = f.split_at_mut(nfs * nf);
    for j in 0..m {
        let col = &mut block[j * nf + nfs + j..(j + 1) * nf];
        for c in 0..npiv {
            let wj = w[c * m + j];
            if wj != 0.0 {
                let l = &pivots[c * nf + nfs + j..(c + 1) * nf];
                for (t, &lv) in col.iter_mut().zip(l) {
                    *t -= lv * wj;
                }
            }
        }
    }
}

/// Chooses the next pivot among the fully summed positions `k..nfs` of the trailing matrix
/// `k..nf`, or `None` if none passes the threshold test. `Err` means a fully summed row is
/// zero: the matrix is singular.
#[inline(always)]
fn choose(
    f: &[f64],
    nf: usize,
    k: usize,
    nfs: usize,
    u: f64,
    tol: &[f64],
) -> Result<Option<Pivot>, ()> {
    for j in k..nfs {
        let ajj = f[j + j * nf];
        // Column j of the trailing matrix without its diagonal: row j of the columns k..j, then
        // column j below the diagonal. The largest fully summed entry (rows below nfs) is the
        // 2×2 partner; the rows below nfs only count for γ_j.
        let (mut gamma_j, mut r, mut ajr) = (0.0f64, NONE, 0.0f64);
        for i in k..j {
            let v = f[j + i * nf];
            gamma_j = bigger(gamma_j, v.abs());
            if v.abs() > ajr.abs() {
                ajr = v;
                r = i;
            }
        }
        let below = &f[j * nf + j + 1..(j + 1) * nf];
        let (summed, rest) = below.split_at(nfs - j - 1);
        for (i, &v) in (j + 1..).zip(summed) {
            gamma_j = bigger(gamma_j, v.abs());
            if v.abs() > ajr.abs() {
                ajr = v;
                r = i;
            }
        }
        gamma_j = bigger(gamma_j, abs_max(rest));
        if one_by_one(ajj, gamma_j, tol[j], u)? {
            return Ok(Some(Pivot::One(j)));
        }
        if r == NONE {
            continue;
        }
        let arr = f[r + r * nf];
        // Largest entries of columns j and r outside the 2×2 block.
        let gj = column_max(f, nf, k, j, r);
        let gr = column_max(f, nf, k, r, j);
        if arr.abs() > tol[r] && arr.abs() >= u * gr.max(ajr.abs()) {
            return Ok(Some(Pivot::One(r)));
        }
        let det = ajj * arr - ajr * ajr;
        let scale = (ajj * arr).abs().max(ajr * ajr);
        if det.is_finite() && det.abs() > crate::ZERO_PIVOT_RELATIVE * scale {
            let bound = det.abs() / u;
            if arr.abs() * gj + ajr.abs() * gr <= bound && ajr.abs() * gj + ajj.abs() * gr <= bound
            {
                return Ok(Some(Pivot::Two(j, r)));
            }
        }
    }
    Ok(None)
}

/// The larger of `a` and `b`, ignoring a NaN `b` as `f64::max` does (written as a comparison so
/// that the loops over a column vectorize).
#[inline]
fn bigger(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Largest absolute value in `s` (0 when empty; NaN ignored).
#[inline]
fn abs_max(s: &[f64]) -> f64 {
    s.iter().fold(0.0, |m, v| bigger(m, v.abs()))
}

/// Largest `|f(i, c)|` of the symmetric front (lower triangle stored, column-major) over the
/// rows `i` in `k..nf` other than `c` and `skip`.
#[inline(always)]
fn column_max(f: &[f64], nf: usize, k: usize, c: usize, skip: usize) -> f64 {
    let mut m = 0.0f64;
    for i in (k..c).filter(|&i| i != skip) {
        m = bigger(m, f[c + i * nf].abs());
    }
    let below = &f[c * nf + c + 1..(c + 1) * nf];
    if skip > c && skip < nf {
        let at = skip - c - 1;
        bigger(bigger(m, abs_max(&below[..at])), abs_max(&below[at + 1..]))
    } else {
        bigger(m, abs_max(below))
    }
}

/// One front of the factors as read back from storage.
struct FrontView<'a> {
    kinds: &'a [i32],
    idx: &'a [i32],
    d: &'a [f64],
    l: &'a [f64],
}

/// Where one front sits in the factors: `(ip, npiv, nf, rp)`, its offsets in `ints` and `reals`
/// and its numbers of pivots and indices.
type FrontAt = (usize, usize, usize, usize);

/// Splits the factors into fronts (into `out`), checking every size and index; false if they
/// are not a valid factorization of order `n`.
fn fronts(n: usize, fronts: usize, ints: &[i32], reals: &[f64], out: &mut Vec<FrontAt>) -> bool {
    out.clear();
    let (mut ip, mut rp) = (0usize, 0usize);
    for _ in 0..fronts {
        let (Some(&npiv), Some(&nf)) = (ints.get(ip), ints.get(ip + 1)) else {
            return false;
        };
        let (Ok(npiv), Ok(nf)) = (usize::try_from(npiv), usize::try_from(nf)) else {
            return false;
        };
        if npiv > nf || nf > n {
            return false;
        }
        let (Some(kinds), Some(idx)) = (
            ints.get(ip + 2..ip + 2 + npiv),
            ints.get(ip + 2 + npiv..ip + 2 + npiv + nf),
        ) else {
            return false;
        };
        if idx.iter().any(|&g| g < 0 || g as usize >= n) {
            return false;
        }
        let mut c = 0;
        while c < npiv {
            match kinds[c] {
                kind::ONE => c += 1,
                kind::TWO_FIRST if c + 1 < npiv && kinds[c + 1] == kind::TWO_SECOND => c += 2,
                _ => return false,
            }
        }
        if reals.len() < rp + front_reals(npiv, nf) {
            return false;
        }
        out.push((ip, npiv, nf, rp));
        ip += front_ints(npiv, nf);
        rp += front_reals(npiv, nf);
    }
    true
}

/// The front at `at` (checked by [`fronts`]).
fn view<'a>(ints: &'a [i32], reals: &'a [f64], at: FrontAt) -> FrontView<'a> {
    let (ip, npiv, nf, rp) = at;
    FrontView {
        kinds: &ints[ip + 2..ip + 2 + npiv],
        idx: &ints[ip + 2 + npiv..ip + 2 + npiv + nf],
        d: &reals[rp..rp + 2 * npiv],
        l: &reals[rp + 2 * npiv..rp + front_reals(npiv, nf)],
    }
}

thread_local! {
    /// The front offsets of [`solve`], kept so that a solve allocates nothing.
    static FRONTS: std::cell::RefCell<Vec<FrontAt>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Solves `L D Lᵀ x = b` in place (`x` in the permuted order) with factors of [`factor`] read
/// back from storage. Returns false if the storage does not hold valid factors of order
/// `x.len()`.
pub fn solve(fronts_count: usize, ints: &[i32], reals: &[f64], x: &mut [f64]) -> bool {
    FRONTS.with(|cell| match cell.try_borrow_mut() {
        Ok(mut at) => solve_in(fronts_count, ints, reals, x, &mut at),
        Err(_) => solve_in(fronts_count, ints, reals, x, &mut Vec::new()),
    })
}

/// Compiled for the baseline and for AVX2 + FMA, picked at the first call (the crate's *CPU
/// features*).
#[multiversion(targets("x86_64+avx2+fma"))]
fn solve_in(
    fronts_count: usize,
    ints: &[i32],
    reals: &[f64],
    x: &mut [f64],
    at: &mut Vec<FrontAt>,
) -> bool {
    let n = x.len();
    if !fronts(n, fronts_count, ints, reals, at) {
        return false;
    }
    let views = || at.iter().map(|&a| view(ints, reals, a));
    // L y = b.
    for f in views() {
        let (npiv, nf) = (f.kinds.len(), f.idx.len());
        let mut off = 0;
        for c in 0..npiv {
            let len = nf - c - 1;
            let xc = x[f.idx[c] as usize];
            if xc != 0.0 {
                for (&g, &l) in f.idx[c + 1..].iter().zip(&f.l[off..off + len]) {
                    x[g as usize] -= l * xc;
                }
            }
            off += len;
        }
    }
    // D z = y.
    for f in views() {
        let mut c = 0;
        while c < f.kinds.len() {
            if f.kinds[c] == kind::ONE {
                x[f.idx[c] as usize] /= f.d[2 * c];
                c += 1;
            } else {
                let (a, b, cc) = (f.d[2 * c], f.d[2 * c + 1], f.d[2 * c + 2]);
                let (i, j) = (f.idx[c] as usize, f.idx[c + 1] as usize);
                let det = a * cc - b * b;
                let (yi, yj) = (x[i], x[j]);
                x[i] = (cc * yi - b * yj) / det;
                x[j] = (a * yj - b * yi) / det;
                c += 2;
            }
        }
    }
    // Lᵀ x = z.
    for f in views().rev() {
        let (npiv, nf) = (f.kinds.len(), f.idx.len());
        let mut off = front_reals(npiv, nf) - 2 * npiv;
        for c in (0..npiv).rev() {
            let len = nf - c - 1;
            off -= len;
            let mut acc = x[f.idx[c] as usize];
            for (&g, &l) in f.idx[c + 1..].iter().zip(&f.l[off..off + len]) {
                acc -= l * x[g as usize];
            }
            x[f.idx[c] as usize] = acc;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Xorshift64: fixed pseudo-random numbers for the fronts below.
    struct Xorshift(u64);

    impl Xorshift {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }

        /// An `nf × nf` front, a third of its entries zero, the others over six decades.
        fn front(&mut self, nf: usize) -> Vec<f64> {
            (0..nf * nf)
                .map(|_| {
                    let r = self.next();
                    if r.is_multiple_of(3) {
                        0.0
                    } else {
                        let mag = 10f64.powi((r >> 8) as i32 % 7 - 3);
                        mag * ((r >> 20) as f64 / (1u64 << 44) as f64 - 0.5)
                    }
                })
                .collect()
        }
    }

    /// `b` rank-1 updates in turn, as `partial_factor` made them before pivot runs: column
    /// `k + i` (not yet divided by its pivot) updates each fully summed column `jj` from its
    /// diagonal down, skipped where its multiplier is zero.
    fn rank_one_in_turn(f: &mut [f64], nf: usize, k: usize, b: usize, from: usize, nfs: usize) {
        for i in 0..b {
            let c = k + i;
            let d = f[c + c * nf];
            for jj in from..nfs {
                let w = f[jj + c * nf];
                if w != 0.0 {
                    let cj = w / d;
                    for r in jj..nf {
                        f[r + jj * nf] -= f[r + c * nf] * cj;
                    }
                }
            }
        }
    }

    #[test]
    fn a_pivot_run_updates_bit_for_bit_as_its_rank_one_updates_in_turn() {
        // A fixed pseudo-random front, a third of its entries zero (so multipliers are skipped
        // in every pattern), magnitudes over six decades (so the order of the terms shows in
        // the rounding).
        let mut rng = Xorshift(0x2545_f491_4f6c_dd1d);
        let mut checked = 0;
        let shapes = [
            (40, 30, 3),
            (25, 25, 0),
            (60, 17, 5),
            (12, 12, 2),
            (33, 20, 9),
            (50, 50, 30),
        ];
        for (nf, nfs, k) in shapes {
            for b in 1..=PIVOT_RUN.min(nfs - k) {
                let from = k + b + (rng.next() % 2) as usize;
                if from > nfs {
                    continue;
                }
                let front = rng.front(nf);
                let (mut runs, mut turns) = (front.clone(), front.clone());
                run_update(&mut runs, nf, k, b, from, nfs);
                rank_one_in_turn(&mut turns, nf, k, b, from, nfs);
                let same = runs
                    .iter()
                    .zip(&turns)
                    .all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "nf {nf}, nfs {nfs}, k {k}, b {b}, from {from}");
                assert_ne!(runs, front, "nothing was updated");
                checked += 1;
            }
        }
        assert!(checked >= 20, "{checked} runs checked");
    }

    #[test]
    fn a_wide_run_updates_as_its_rank_one_updates_in_turn_to_rounding() {
        // The same kind of fronts, runs longer than `PIVOT_RUN`: faer's products round
        // differently, so each entry must agree to a few ulps of the sum of magnitudes of its
        // terms (computed alongside, independently of both kernels).
        let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15);
        let mut checked = 0;
        for (nf, nfs, k, b) in [
            (80, 70, 2, 32),
            (60, 60, 0, 9),
            (120, 40, 5, 20),
            (45, 45, 10, 30),
        ] {
            let mut front = rng.front(nf);
            // Pivots are nonzero.
            for i in 0..b {
                let c = k + i;
                front[c + c * nf] = 1.0 + (i % 3) as f64;
            }
            let from = k + b;
            let (mut wide, mut turns) = (front.clone(), front.clone());
            let mut w = Vec::new();
            wide_update(&mut wide, nf, k, b, from, nfs, &mut w);
            rank_one_in_turn(&mut turns, nf, k, b, from, nfs);
            for jj in from..nfs {
                for r in jj..nf {
                    let scale: f64 = front[r + jj * nf].abs()
                        + (0..b)
                            .map(|i| {
                                let c = (k + i) * nf;
                                (front[c + r] * front[c + jj] / front[c + k + i]).abs()
                            })
                            .sum::<f64>();
                    let (x, y) = (wide[r + jj * nf], turns[r + jj * nf]);
                    assert!(
                        (x - y).abs() <= 8.0 * f64::EPSILON * (b as f64) * scale,
                        "nf {nf}, k {k}, b {b}: entry ({r}, {jj}) {x:e} against {y:e}"
                    );
                }
            }
            assert_ne!(wide, front, "nothing was updated");
            // Columns before `from` are left alone.
            for jj in 0..from.min(nf) {
                assert_eq!(
                    &wide[jj * nf..(jj + 1) * nf],
                    &front[jj * nf..(jj + 1) * nf]
                );
            }
            checked += 1;
        }
        assert_eq!(checked, 4);
    }
}
