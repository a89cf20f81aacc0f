//! The unpivoted factorization `A = L D Lᵀ` by supernodes: the same factors as
//! [`sparse::factor_in`](crate::sparse::factor_in), in the same storage, with the work done on
//! dense blocks.
//!
//! Why: the up-looking kernel of `sparse` spends one scattered multiply-add per entry of `L`
//! that an entry of `L` updates, whatever the shape. The KKT matrices of a pseudospectral
//! transcription have columns of `L` with identical structure side by side (the dense
//! differentiation matrix couples every node of a phase), so most of that work is products of
//! dense panels. Here each *fundamental* supernode (columns `j` whose structure is column
//! `j − 1`'s without row `j`) is a dense column-major panel; a descendant's update is formed
//! densely and scattered once per entry of the target, not once per multiply-add.
//!
//! Only the fundamental supernodes are used, so `L` has exactly the structure of the elimination
//! tree (no explicit zeros) and the factors are written into the same compressed columns as the
//! up-looking kernel writes: the triangular solves do not know which kernel ran. The rounding
//! differs (another order of the sums); `tests/supernodal.rs` compares the factors with a dense
//! LDLᵀ and with the up-looking kernel's.

use crate::multifrontal::Lower;
use crate::sparse::{is_no_pivot, reset, Breakdown, Symbolic, UpperCsc, NONE};
use multiversion::multiversion;

/// The first column of each fundamental supernode of the elimination tree `sym`, and `n` at the
/// end: column j joins j − 1's when it is its parent and has one entry fewer, which makes column
/// j − 1's structure {j} ∪ column j's.
fn fundamental_supernodes(sym: &Symbolic) -> Vec<usize> {
    let n = sym.parent.len();
    let mut first = vec![0usize];
    for j in 1..n {
        if !(sym.parent[j - 1] == j && sym.counts[j - 1] == sym.counts[j] + 1) {
            first.push(j);
        }
    }
    if n > 0 {
        first.push(n);
    }
    first
}

/// Columns of the widest fundamental supernode of `sym`, without building the [`Blocks`]: what
/// decides whether the supernodal kernel pays (`crate::SUPERNODAL_MIN_WIDTH`).
pub fn widest(sym: &Symbolic) -> usize {
    widest_of(&fundamental_supernodes(sym))
}

/// Columns of the widest supernode of the partition `first` (first columns, then `n`).
fn widest_of(first: &[usize]) -> usize {
    first.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
}

/// One update of a supernode's panel by a descendant: rows `p1..` of the descendant's rows below
/// its block, of which `p1..p2` fall into the target's columns; `rel..` is where the local rows
/// of those rows in the target's panel start in [`Blocks::rel`].
#[derive(Debug, Clone, Copy)]
struct Update {
    from: usize,
    p1: usize,
    p2: usize,
    rel: usize,
}

/// The fundamental supernodes of a pattern, their rows and the order of their updates: what the
/// numeric factorization needs that depends only on the pattern, worked out once.
#[derive(Debug, Clone)]
pub struct Blocks {
    /// First column of each supernode, and `n` at the end.
    first: Vec<usize>,
    /// The rows of `L` below each supernode's diagonal block, ascending:
    /// `below[below_ptr[s]..below_ptr[s + 1]]`.
    below_ptr: Vec<usize>,
    below: Vec<usize>,
    /// Where each supernode's panel (`size + rows below` rows by `size` columns, column-major)
    /// starts in the panel storage, and its end.
    panel_ptr: Vec<usize>,
    /// The updates each supernode receives, by target: `updates[update_ptr[s]..update_ptr[s + 1]]`.
    update_ptr: Vec<usize>,
    updates: Vec<Update>,
    /// The local row, in the target's panel, of each row of each update (pattern-only, so the
    /// numeric factorization maps no index).
    rel: Vec<u32>,
    /// The matrix's entries by supernode (`entries[entry_ptr[s]..entry_ptr[s + 1]]`): each one's
    /// position in `UpperCsc::values` and in the supernode's panel (an upper-triangle entry
    /// `(r, k)` is entry `(k, r)` of the panel of column `r`), so that a factorization that
    /// stops early has assembled nothing past where it stopped.
    entry_ptr: Vec<usize>,
    entries: Vec<(u32, u32)>,
    /// Rows of the tallest panel.
    tallest: usize,
    /// Columns of the widest supernode.
    widest: usize,
    /// Entries of `L` (below the diagonal), as [`Symbolic::nnz`].
    nnz: usize,
}

impl Blocks {
    /// The supernodes of the pattern of `a` with elimination tree and column counts `sym`, and
    /// `lower` the lower triangle of `a`'s pattern.
    pub fn of(a: &UpperCsc, sym: &Symbolic, lower: &Lower) -> Self {
        let n = a.n;
        // The row structure of every column of L, ascending (the up-looking reach, once).
        let mut col_ptr = vec![0usize; n + 1];
        for k in 0..n {
            col_ptr[k + 1] = col_ptr[k] + sym.counts[k];
        }
        let mut col_rows = vec![0usize; sym.nnz];
        let mut fill = col_ptr.clone();
        let mut flag = vec![NONE; n];
        for k in 0..n {
            flag[k] = k;
            for &row in &a.rows[a.colptr[k]..a.colptr[k + 1]] {
                let mut i = row;
                while i < k && flag[i] != k {
                    col_rows[fill[i]] = k;
                    fill[i] += 1;
                    flag[i] = k;
                    i = sym.parent[i];
                }
            }
        }
        let first = fundamental_supernodes(sym);
        let count = first.len() - 1;
        let mut below_ptr = vec![0usize; count + 1];
        let mut below = Vec::new();
        let mut panel_ptr = vec![0usize; count + 1];
        let mut supernode_of = vec![0usize; n];
        for s in 0..count {
            let (f, e) = (first[s], first[s + 1]);
            let size = e - f;
            supernode_of[f..e].fill(s);
            // Column f holds rows f + 1 .. e − 1 first, then the rows below the block.
            below.extend_from_slice(&col_rows[col_ptr[f] + size - 1..col_ptr[f + 1]]);
            below_ptr[s + 1] = below.len();
            let rows = size + below_ptr[s + 1] - below_ptr[s];
            panel_ptr[s + 1] = panel_ptr[s] + rows * size;
        }
        // Each supernode's rows below, cut into runs by the supernode they fall into: a run
        // starting at p1 updates that supernode with rows p1.. of the descendant.
        let mut by_target: Vec<Vec<Update>> = vec![Vec::new(); count];
        for d in 0..count {
            let rows = &below[below_ptr[d]..below_ptr[d + 1]];
            let mut p1 = 0;
            while p1 < rows.len() {
                let s = supernode_of[rows[p1]];
                let mut p2 = p1 + 1;
                while p2 < rows.len() && rows[p2] < first[s + 1] {
                    p2 += 1;
                }
                by_target[s].push(Update {
                    from: d,
                    p1,
                    p2,
                    rel: 0,
                });
                p1 = p2;
            }
        }
        // Local rows in each target panel (its block's columns first, then its rows below): of
        // the rows its updates bring, and of the matrix's entries, each entry (r, k), r ≤ k, of
        // the upper triangle being entry (k, r) of the panel of column r.
        let mut local = vec![0usize; n];
        let mut update_ptr = vec![0usize; count + 1];
        let mut updates = Vec::new();
        let mut rel = Vec::new();
        let mut entry_ptr = vec![0usize; count + 1];
        let mut entries = Vec::with_capacity(a.rows.len());
        for (s, list) in by_target.into_iter().enumerate() {
            let (f, e) = (first[s], first[s + 1]);
            for (j, l) in local[f..e].iter_mut().enumerate() {
                *l = j;
            }
            for (i, &r) in below[below_ptr[s]..below_ptr[s + 1]].iter().enumerate() {
                local[r] = e - f + i;
            }
            for mut up in list {
                up.rel = rel.len();
                let rows = &below[below_ptr[up.from]..below_ptr[up.from + 1]];
                rel.extend(rows[up.p1..].iter().map(|&r| local[r] as u32));
                updates.push(up);
            }
            update_ptr[s + 1] = updates.len();
            let ld = e - f + below_ptr[s + 1] - below_ptr[s];
            for j in f..e {
                for p in lower.ptr[j]..lower.ptr[j + 1] {
                    let at = (j - f) * ld + local[lower.rows[p]];
                    entries.push((lower.src[p] as u32, at as u32));
                }
            }
            entry_ptr[s + 1] = entries.len();
        }
        let tallest = (0..count)
            .map(|s| first[s + 1] - first[s] + below_ptr[s + 1] - below_ptr[s])
            .max()
            .unwrap_or(0);
        let widest = widest_of(&first);
        Self {
            first,
            below_ptr,
            below,
            panel_ptr,
            update_ptr,
            updates,
            rel,
            entry_ptr,
            entries,
            tallest,
            widest,
            nnz: sym.nnz,
        }
    }

    /// Number of supernodes.
    pub fn count(&self) -> usize {
        self.first.len() - 1
    }

    /// Number of columns of the largest supernode.
    pub fn widest(&self) -> usize {
        self.widest
    }
}

/// Work arrays of [`factor_in`], kept between calls.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    panels: Vec<f64>,
    column: Vec<f64>,
    pivot_row: Vec<f64>,
    terms: Vec<f64>,
}

/// Numeric factorization of `a` (the pattern of `blocks`) into the storage of
/// [`sparse::factor_in`](crate::sparse::factor_in): `d` (n pivots), `colptr` (n + 1), `li` /
/// `lx` (`L`'s row indices and values by columns, rows ascending). A pivot `k` with
/// `|d_k| ≤ tol[k]` (or not finite) and an entry of `L` above `max_l` stop it as there.
/// Returns the number of negative pivots.
///
/// Compiled for the baseline and for AVX2 + FMA, picked at the first call (the crate's *CPU
/// features*).
#[multiversion(targets("x86_64+avx2+fma"))]
#[allow(clippy::too_many_arguments)]
pub fn factor_in(
    a: &UpperCsc,
    blocks: &Blocks,
    tol: &[f64],
    max_l: f64,
    d: &mut [f64],
    colptr: &mut [i32],
    li: &mut [i32],
    lx: &mut [f64],
    scratch: &mut Scratch,
) -> Result<usize, Breakdown> {
    let Scratch {
        panels,
        column,
        pivot_row,
        terms,
    } = scratch;
    let count = blocks.count();
    // Each panel is cleared and assembled when its turn comes (see `Blocks::entries`).
    if panels.len() < blocks.panel_ptr[count] {
        panels.resize(blocks.panel_ptr[count], 0.0);
    }
    reset(column, blocks.tallest, 0.0);
    reset(pivot_row, blocks.widest, 0.0);
    reset(terms, blocks.widest, 0.0);
    let mut negative = 0;
    for s in 0..count {
        let (f, e) = (blocks.first[s], blocks.first[s + 1]);
        let size = e - f;
        let ld = size + blocks.below_ptr[s + 1] - blocks.below_ptr[s];
        let (done, rest) = panels.split_at_mut(blocks.panel_ptr[s]);
        let panel = &mut rest[..ld * size];
        panel.fill(0.0);
        for &(src, at) in &blocks.entries[blocks.entry_ptr[s]..blocks.entry_ptr[s + 1]] {
            panel[at as usize] += a.values[src as usize];
        }
        for (j, t) in terms[..size].iter_mut().enumerate() {
            *t = panel[j * ld + j].abs();
        }
        // The updates of the factored descendants: −L_d D_d L_dᵀ on the rows they share.
        for up in &blocks.updates[blocks.update_ptr[s]..blocks.update_ptr[s + 1]] {
            let from = up.from;
            let fd = blocks.first[from];
            let wd = blocks.first[from + 1] - fd;
            let ldd = wd + blocks.below_ptr[from + 1] - blocks.below_ptr[from];
            let pd = &done[blocks.panel_ptr[from]..blocks.panel_ptr[from + 1]];
            let m = ldd - wd - up.p1;
            let rel = &blocks.rel[up.rel..up.rel + m];
            let columns = up.p2 - up.p1;
            // Into one target column, each entry goes straight to its row. Into several, each
            // of the descendant's columns goes once into a dense column of the target's rows and
            // updates each target column with one contiguous axpy: one scattered store per entry
            // of L_d instead of one per multiply-add.
            for (t, &dt) in d[fd..fd + wd].iter().enumerate() {
                let lt = &pd[t * ldd + wd + up.p1..(t + 1) * ldd];
                if columns == 1 {
                    let lc = rel[0] as usize;
                    let coef = dt * lt[0];
                    terms[lc] += (coef * lt[0]).abs();
                    let target = &mut panel[lc * ld..(lc + 1) * ld];
                    for (&r, &l) in rel.iter().zip(lt) {
                        target[r as usize] -= l * coef;
                    }
                    continue;
                }
                for (&r, &l) in rel.iter().zip(lt) {
                    column[r as usize] = l;
                }
                for (&lc, &lc_value) in rel[..columns].iter().zip(lt) {
                    let lc = lc as usize;
                    let coef = dt * lc_value;
                    terms[lc] += (coef * lc_value).abs();
                    let target = &mut panel[lc * ld + lc..(lc + 1) * ld];
                    for (x, &w) in target.iter_mut().zip(&column[lc..ld]) {
                        *x -= w * coef;
                    }
                }
                for &r in rel {
                    column[r as usize] = 0.0;
                }
            }
        }
        // The dense block: right-looking, column by column.
        for j in 0..size {
            let (left, right) = panel.split_at_mut((j + 1) * ld);
            let col = &mut left[j * ld..];
            let dj = col[j];
            // Also a pivot at the rounding level of the terms that cancelled in it.
            if is_no_pivot(dj, terms[j], tol[f + j]) {
                return Err(Breakdown::Pivot(f + j));
            }
            if dj < 0.0 {
                negative += 1;
            }
            d[f + j] = dj;
            // The unscaled entries of the block's later rows, for the update below.
            pivot_row[j + 1..size].copy_from_slice(&col[j + 1..size]);
            let inv = 1.0 / dj;
            let mut largest = 0.0f64;
            for v in col[j + 1..].iter_mut() {
                *v *= inv;
                // NaN fails the test below through `largest`.
                largest = if v.abs() > largest || v.is_nan() {
                    v.abs()
                } else {
                    largest
                };
            }
            if largest > max_l || largest.is_nan() {
                return Err(Breakdown::Growth(f + j));
            }
            for c in j + 1..size {
                let vc = pivot_row[c];
                terms[c] += (col[c] * vc).abs();
                let target = &mut right[(c - j - 1) * ld..(c - j) * ld];
                for (x, &l) in target[c..].iter_mut().zip(&col[c..]) {
                    *x -= l * vc;
                }
            }
        }
    }
    // Out into compressed columns, as the up-looking kernel leaves them.
    let mut pos = 0usize;
    colptr[0] = 0;
    for s in 0..count {
        let (f, e) = (blocks.first[s], blocks.first[s + 1]);
        let size = e - f;
        let rows_below = &blocks.below[blocks.below_ptr[s]..blocks.below_ptr[s + 1]];
        let ld = size + rows_below.len();
        let panel = &panels[blocks.panel_ptr[s]..blocks.panel_ptr[s + 1]];
        for j in 0..size {
            let col = &panel[j * ld..(j + 1) * ld];
            for (r, &v) in col.iter().enumerate().take(size).skip(j + 1) {
                li[pos] = (f + r) as i32;
                lx[pos] = v;
                pos += 1;
            }
            for (&r, &v) in rows_below.iter().zip(&col[size..]) {
                li[pos] = r as i32;
                lx[pos] = v;
                pos += 1;
            }
            colptr[f + j + 1] = pos as i32;
        }
    }
    debug_assert_eq!(pos, blocks.nnz);
    Ok(negative)
}
