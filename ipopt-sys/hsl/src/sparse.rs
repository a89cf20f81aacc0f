//! Sparse symbolic analysis: the permuted upper triangle, the elimination tree, the column
//! counts of `L` and a postorder of the tree.
//!
//! The matrix comes as the upper triangle of the *permuted* matrix in compressed columns (column
//! `k` holds rows `i ≤ k`; duplicates are kept as separate entries and summed when used).

use multiversion::multiversion;

/// "No parent" in the elimination tree.
pub const NONE: usize = usize::MAX;

/// The upper triangle of the permuted matrix, by columns.
#[derive(Debug, Clone, Default)]
pub struct UpperCsc {
    /// Order.
    pub n: usize,
    /// Column pointers (`n + 1`).
    pub colptr: Vec<usize>,
    /// Row indices (each `≤` its column).
    pub rows: Vec<usize>,
    /// Values (summed when an entry appears twice).
    pub values: Vec<f64>,
}

impl UpperCsc {
    /// Builds the permuted upper triangle from 0-based triplets. `iperm[i]` is the position of
    /// original index `i`; entries with an index `≥ n` must have been filtered out.
    pub fn from_triplets(
        n: usize,
        iperm: &[usize],
        rows: &[usize],
        cols: &[usize],
        values: Option<&[f64]>,
    ) -> Self {
        let mut colptr = vec![0usize; n + 1];
        for (&r, &c) in rows.iter().zip(cols) {
            let (pr, pc) = (iperm[r], iperm[c]);
            colptr[pr.max(pc) + 1] += 1;
        }
        for k in 0..n {
            colptr[k + 1] += colptr[k];
        }
        let nnz = colptr[n];
        let mut next = colptr.clone();
        let mut out_rows = vec![0usize; nnz];
        let mut out_values = if values.is_some() {
            vec![0.0; nnz]
        } else {
            Vec::new()
        };
        for (k, (&r, &c)) in rows.iter().zip(cols).enumerate() {
            let (pr, pc) = (iperm[r], iperm[c]);
            let col = pr.max(pc);
            let at = next[col];
            next[col] += 1;
            out_rows[at] = pr.min(pc);
            if let Some(v) = values {
                out_values[at] = v[k];
            }
        }
        Self {
            n,
            colptr,
            rows: out_rows,
            values: out_values,
        }
    }
}

impl UpperCsc {
    /// `out = A x` for the symmetric matrix whose upper triangle this is, or `out = |A| |x|`
    /// with `absolute` (the scale of a componentwise backward error).
    pub fn product_into(&self, x: &[f64], out: &mut [f64], absolute: bool) {
        out.fill(0.0);
        let abs = |v: f64| if absolute { v.abs() } else { v };
        for k in 0..self.n {
            for p in self.colptr[k]..self.colptr[k + 1] {
                let (i, v) = (self.rows[p], abs(self.values[p]));
                out[i] += v * abs(x[k]);
                if i != k {
                    out[k] += v * abs(x[i]);
                }
            }
        }
    }
}

impl UpperCsc {
    /// The pattern of [`UpperCsc::from_triplets`] (no values) and, for each triplet, the
    /// position its value takes in `values`: filling `values[slot[k]] = value[k]` gives the
    /// matrix `from_triplets` builds.
    pub fn pattern_with_slots(
        n: usize,
        iperm: &[usize],
        rows: &[usize],
        cols: &[usize],
    ) -> (Self, Vec<usize>) {
        let mut colptr = vec![0usize; n + 1];
        for (&r, &c) in rows.iter().zip(cols) {
            colptr[iperm[r].max(iperm[c]) + 1] += 1;
        }
        for k in 0..n {
            colptr[k + 1] += colptr[k];
        }
        let nnz = colptr[n];
        let mut next = colptr.clone();
        let mut out_rows = vec![0usize; nnz];
        let mut slots = Vec::with_capacity(rows.len());
        for (&r, &c) in rows.iter().zip(cols) {
            let (pr, pc) = (iperm[r], iperm[c]);
            let col = pr.max(pc);
            let at = next[col];
            next[col] += 1;
            out_rows[at] = pr.min(pc);
            slots.push(at);
        }
        let pattern = Self {
            n,
            colptr,
            rows: out_rows,
            values: vec![0.0; nnz],
        };
        (pattern, slots)
    }
}

/// The elimination tree and the column counts of `L` (strictly below the diagonal).
#[derive(Debug, Clone)]
pub struct Symbolic {
    /// `parent[k]`, or [`NONE`] for a root.
    pub parent: Vec<usize>,
    /// Nonzeros of each column of `L`.
    pub counts: Vec<usize>,
    /// Total nonzeros of `L` (without the unit diagonal).
    pub nnz: usize,
}

/// Elimination tree and column counts of the pattern of `a`.
pub fn symbolic(a: &UpperCsc) -> Symbolic {
    let n = a.n;
    let mut parent = vec![NONE; n];
    let mut flag = vec![NONE; n];
    let mut counts = vec![0usize; n];
    for k in 0..n {
        flag[k] = k;
        for &row in &a.rows[a.colptr[k]..a.colptr[k + 1]] {
            let mut i = row;
            if i < k {
                while flag[i] != k {
                    if parent[i] == NONE {
                        parent[i] = k;
                    }
                    counts[i] += 1;
                    flag[i] = k;
                    i = parent[i];
                }
            }
        }
    }
    let nnz = counts.iter().sum();
    Symbolic {
        parent,
        counts,
        nnz,
    }
}

/// A postorder of the forest `parent` (children in increasing order): `post[k]` is the new
/// position of node `k`. Every node comes after its descendants, and each subtree is a
/// consecutive range.
pub fn postorder(parent: &[usize]) -> Vec<usize> {
    let n = parent.len();
    let mut head = vec![NONE; n];
    let mut next = vec![NONE; n];
    for k in (0..n).rev() {
        if parent[k] != NONE {
            next[k] = head[parent[k]];
            head[parent[k]] = k;
        }
    }
    let mut post = vec![0usize; n];
    let mut stack = Vec::new();
    let mut count = 0;
    for root in (0..n).filter(|&k| parent[k] == NONE) {
        stack.push(root);
        while let Some(&top) = stack.last() {
            let child = head[top];
            if child == NONE {
                stack.pop();
                post[top] = count;
                count += 1;
            } else {
                head[top] = next[child];
                stack.push(child);
            }
        }
    }
    post
}
/// Why the unpivoted factorization gave up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Breakdown {
    /// Pivot `k` is zero, tiny (`|d| ≤ tol[k]`) or not finite.
    Pivot(usize),
    /// An entry of `L` exceeds the growth bound `1/u` (the threshold test of MA27's `CNTL(1)`).
    Growth(usize),
}

/// The reach of row `k` of `L` in the elimination tree `parent`: the columns `i < k` of its
/// entries, left in `pattern[top..n]` in the order the up-looking kernels visit them (each
/// before its ancestors); returns `top`. `flag` marks the visited columns with `k` (so it must
/// hold no `k` before the call: [`NONE`] at the start and rows in increasing order).
fn reach_of_row(
    a: &UpperCsc,
    parent: &[usize],
    k: usize,
    flag: &mut [usize],
    pattern: &mut [usize],
) -> usize {
    let n = a.n;
    let mut top = n;
    flag[k] = k;
    for &row in &a.rows[a.colptr[k]..a.colptr[k + 1]] {
        let mut i = row;
        let mut len = 0;
        while flag[i] != k {
            pattern[len] = i;
            len += 1;
            flag[i] = k;
            i = parent[i];
        }
        while len > 0 {
            top -= 1;
            len -= 1;
            pattern[top] = pattern[len];
        }
    }
    top
}

/// Whether the pivot `dk`, left of the diagonal entry and the terms `d_i l_ki²` subtracted from
/// it whose magnitudes sum to `terms`, is no pivot: not finite, at most its tolerance `tol`, or
/// at the rounding level of the terms that cancelled in it (the same matrix summed in another
/// order could have left it zero, as the duplicated constraint rows of `tests/entry_points.rs`
/// do; the pivoted path decides on it). The supernodal kernel applies the same test.
pub(crate) fn is_no_pivot(dk: f64, terms: f64, tol: f64) -> bool {
    !dk.is_finite() || dk.abs() <= tol || dk.abs() <= crate::ZERO_PIVOT_RELATIVE * terms
}

/// Numeric factorization into caller storage: `d` (n pivots), `colptr` (n + 1 column pointers
/// of `L`, filled here), `li`/`lx` (row indices and values of `L`, `sym.nnz` each). `tol[k]`
/// is the zero-pivot tolerance of pivot `k` (see `is_no_pivot` for the rest of the test),
/// `max_l` the bound on `|L|`.
/// Returns the number of negative pivots.
#[allow(clippy::too_many_arguments)]
pub fn factor(
    a: &UpperCsc,
    sym: &Symbolic,
    tol: &[f64],
    max_l: f64,
    d: &mut [f64],
    colptr: &mut [i32],
    li: &mut [i32],
    lx: &mut [f64],
) -> Result<usize, Breakdown> {
    factor_in(
        a,
        sym,
        tol,
        max_l,
        d,
        colptr,
        li,
        lx,
        &mut Scratch::default(),
    )
}

/// Work arrays of [`factor_in`], kept between calls so that a factorization allocates nothing
/// once they have grown to the order.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    start: Vec<usize>,
    y: Vec<f64>,
    pattern: Vec<usize>,
    flag: Vec<usize>,
    fill: Vec<usize>,
}

/// Resizes `v` to `len` copies of `value` (reusing its allocation).
pub(crate) fn reset<T: Copy>(v: &mut Vec<T>, len: usize, value: T) {
    v.clear();
    v.resize(len, value);
}

/// [`factor`] with its work arrays in `scratch`.
#[allow(clippy::too_many_arguments)]
pub fn factor_in(
    a: &UpperCsc,
    sym: &Symbolic,
    tol: &[f64],
    max_l: f64,
    d: &mut [f64],
    colptr: &mut [i32],
    li: &mut [i32],
    lx: &mut [f64],
    scratch: &mut Scratch,
) -> Result<usize, Breakdown> {
    let n = a.n;
    let Scratch {
        start,
        y,
        pattern,
        flag,
        fill,
    } = scratch;
    reset(start, n + 1, 0);
    for k in 0..n {
        start[k + 1] = start[k] + sym.counts[k];
    }
    for (c, &s) in colptr.iter_mut().zip(start.iter()) {
        *c = s as i32;
    }
    reset(y, n, 0.0);
    reset(pattern, n, 0);
    reset(flag, n, NONE);
    reset(fill, n, 0);
    let mut negative = 0;
    // One tolerance per pivot (too few is a caller's bug, and panics here as indexing would).
    for (k, &tol_k) in tol[..n].iter().enumerate() {
        let top = reach_of_row(a, &sym.parent, k, flag, pattern);
        let entries = pattern[top..n]
            .iter()
            .map(|&i| (i, start[i], start[i] + fill[i]));
        let dk = eliminate_row(a, k, entries, tol_k, max_l, y, d, li, lx)?;
        // Row k's entries become part of their columns only now: the row itself reads the
        // columns' rows above it.
        for &i in &pattern[top..n] {
            li[start[i] + fill[i]] = k as i32;
            fill[i] += 1;
        }
        negative += usize::from(dk < 0.0);
    }
    Ok(negative)
}

/// Row `k` of the up-looking factorization: `y` (zero on entry, zero again on success) takes
/// column `k` of `a`, then each entry `(i, s, e)` of the row's reach in visiting order (column
/// `i`, whose rows above `k` are `li[s..e]`, and the entry's own position `e`) is solved for,
/// and the pivot `d[k]` is what is left. Returns the pivot.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn eliminate_row(
    a: &UpperCsc,
    k: usize,
    entries: impl Iterator<Item = (usize, usize, usize)>,
    tol: f64,
    max_l: f64,
    y: &mut [f64],
    d: &mut [f64],
    li: &[i32],
    lx: &mut [f64],
) -> Result<f64, Breakdown> {
    for p in a.colptr[k]..a.colptr[k + 1] {
        y[a.rows[p]] += a.values[p];
    }
    let mut dk = y[k];
    let mut terms = dk.abs();
    y[k] = 0.0;
    for (i, s, e) in entries {
        let yi = y[i];
        y[i] = 0.0;
        for (&r, &v) in li[s..e].iter().zip(&lx[s..e]) {
            y[r as usize] -= v * yi;
        }
        let l = yi / d[i];
        if l.abs() > max_l || !l.is_finite() {
            return Err(Breakdown::Growth(k));
        }
        dk -= l * yi;
        terms += (l * yi).abs();
        lx[e] = l;
    }
    if is_no_pivot(dk, terms, tol) {
        return Err(Breakdown::Pivot(k));
    }
    d[k] = dk;
    Ok(dk)
}

/// The pattern-only work of [`factor_in`] for one pattern, done once: each row's reach in the
/// elimination tree (the columns `i < k` of row `k` of `L`, in the order the up-looking kernel
/// visits them) and where each entry of `L` lands in `li`/`lx`, so that [`factor_rows`] does only
/// the arithmetic.
///
/// Why: at the lab's N = 16 (n = 314, nnz(L) = 2116, Σ c_j² = 3.2e4 over the column counts,
/// 282 fundamental supernodes of which the widest has 33 columns) neither kernel's arithmetic
/// is what costs: [`factor_in`] walks the tree and flags at every row, and
/// [`supernodal::factor_in`](crate::supernodal::factor_in) keeps books per supernode and per
/// update. On the warm calls of a 30 s lab record (`examples/replay.rs`, fastest of 4 passes,
/// 2026-12-24) they took 35.8 and 35.5 µs per call, this kernel 22.0 (see
/// [`SUPERNODAL_MIN_WIDTH`](crate::SUPERNODAL_MIN_WIDTH) for other degrees).
#[derive(Debug, Clone)]
pub struct RowReach {
    /// Row `k`'s entries are `cols[row_ptr[k]..row_ptr[k + 1]]`.
    row_ptr: Vec<usize>,
    /// The column `i` of each entry, and its position in `li`/`lx` (`at`): column `i`'s rows
    /// above `k` are `li[colptr[i]..at]` when row `k` is worked out.
    cols: Vec<u32>,
    at: Vec<u32>,
    /// `L`'s column pointers and row indices, as [`factor_in`] leaves them.
    colptr: Vec<i32>,
    li: Vec<i32>,
}

impl RowReach {
    /// The reach of every row of the pattern of `a`, whose elimination tree and column counts
    /// are `sym`. `None` if `L` has more entries than fit its 32-bit positions and indices.
    pub fn of(a: &UpperCsc, sym: &Symbolic) -> Option<Self> {
        let n = a.n;
        i32::try_from(sym.nnz.max(n)).ok()?;
        let mut start = vec![0usize; n + 1];
        for k in 0..n {
            start[k + 1] = start[k] + sym.counts[k];
        }
        let mut fill = vec![0usize; n];
        let mut flag = vec![NONE; n];
        let mut pattern = vec![0usize; n];
        let mut row_ptr = Vec::with_capacity(n + 1);
        row_ptr.push(0);
        let (mut cols, mut at) = (Vec::with_capacity(sym.nnz), Vec::with_capacity(sym.nnz));
        let mut li = vec![0i32; sym.nnz];
        for k in 0..n {
            let top = reach_of_row(a, &sym.parent, k, &mut flag, &mut pattern);
            for &i in &pattern[top..n] {
                let e = start[i] + fill[i];
                fill[i] += 1;
                li[e] = k as i32;
                cols.push(i as u32);
                at.push(e as u32);
            }
            row_ptr.push(cols.len());
        }
        Some(Self {
            row_ptr,
            cols,
            at,
            colptr: start.iter().map(|&v| v as i32).collect(),
            li,
        })
    }
}

/// [`factor_in`] with the pattern's [`RowReach`]: the same factors, bit for bit (the same
/// operations in the same order), the same breakdowns, and `y` a work array of any length.
///
/// Compiled for the baseline and for AVX2 + FMA, picked at the first call (the crate's *CPU
/// features*).
#[multiversion(targets("x86_64+avx2+fma"))]
#[allow(clippy::too_many_arguments)]
pub fn factor_rows(
    a: &UpperCsc,
    reach: &RowReach,
    tol: &[f64],
    max_l: f64,
    d: &mut [f64],
    colptr: &mut [i32],
    li: &mut [i32],
    lx: &mut [f64],
    y: &mut Vec<f64>,
) -> Result<usize, Breakdown> {
    let n = a.n;
    colptr.copy_from_slice(&reach.colptr);
    li.copy_from_slice(&reach.li);
    reset(y, n, 0.0);
    let mut negative = 0;
    // One tolerance per pivot (too few is a caller's bug, and panics here as indexing would).
    for (k, &tol_k) in tol[..n].iter().enumerate() {
        let range = reach.row_ptr[k]..reach.row_ptr[k + 1];
        let entries = reach.cols[range.clone()]
            .iter()
            .zip(&reach.at[range])
            .map(|(&i, &e)| (i as usize, reach.colptr[i as usize] as usize, e as usize));
        let dk = eliminate_row(a, k, entries, tol_k, max_l, y, d, li, lx)?;
        negative += usize::from(dk < 0.0);
    }
    Ok(negative)
}

/// Solves `L D Lᵀ x = b` in place (`x` is in the permuted order).
///
/// Compiled for the baseline and for AVX2 + FMA, picked at the first call (the crate's *CPU
/// features*).
#[multiversion(targets("x86_64+avx2+fma"))]
pub fn solve(d: &[f64], colptr: &[i32], li: &[i32], lx: &[f64], x: &mut [f64]) {
    let n = d.len();
    for j in 0..n {
        let xj = x[j];
        if xj != 0.0 {
            let (s, e) = (colptr[j] as usize, colptr[j + 1] as usize);
            for (&r, &v) in li[s..e].iter().zip(&lx[s..e]) {
                x[r as usize] -= v * xj;
            }
        }
    }
    for (xj, &dj) in x.iter_mut().zip(d) {
        *xj /= dj;
    }
    for j in (0..n).rev() {
        let (s, e) = (colptr[j] as usize, colptr[j + 1] as usize);
        let mut acc = x[j];
        for (&r, &v) in li[s..e].iter().zip(&lx[s..e]) {
            acc -= v * x[r as usize];
        }
        x[j] = acc;
    }
}
