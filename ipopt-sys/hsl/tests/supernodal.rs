//! The unpivoted kernels, supernodal (`hsl::supernodal`) and up-looking (`hsl::sparse`, with the
//! tree walked at every row and with each row's reach worked out once), against a dense LDLᵀ
//! written out here, each other, the closed-form inertia of quasi-definite matrices, and
//! singular matrices whose last pivot is zero in exact arithmetic.

mod common;
use common::Rng;
use hsl::multifrontal::Lower;
use hsl::sparse::{self, Breakdown, UpperCsc};
use hsl::supernodal::{self, Blocks};

/// A symmetric matrix by its lower-triangle triplets (0-based, duplicates summed).
struct Triplets {
    n: usize,
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn new(n: usize) -> Self {
        Self {
            n,
            rows: vec![],
            cols: vec![],
            vals: vec![],
        }
    }
    fn push(&mut self, i: usize, j: usize, v: f64) {
        self.rows.push(i.max(j));
        self.cols.push(i.min(j));
        self.vals.push(v);
    }
    /// The dense matrix in the order `iperm` (the new position of each index).
    fn dense(&self, iperm: &[usize]) -> Vec<Vec<f64>> {
        let mut m = vec![vec![0.0; self.n]; self.n];
        for k in 0..self.vals.len() {
            let (i, j) = (iperm[self.rows[k]], iperm[self.cols[k]]);
            m[i][j] += self.vals[k];
            if i != j {
                m[j][i] += self.vals[k];
            }
        }
        m
    }
    fn upper(&self, iperm: &[usize]) -> UpperCsc {
        UpperCsc::from_triplets(self.n, iperm, &self.rows, &self.cols, Some(&self.vals))
    }
}

/// `[[H, Jᵀ], [J, −C]]` with `H` (n × n) and `C` (m × m) symmetric positive definite: every
/// symmetric permutation has an LDLᵀ factorization without pivoting, with `n` positive and `m`
/// negative pivots (Vanderbei's quasi-definite matrices). The first `dense` constraint rows are
/// full in the first `dense` variables, as the collocation rows of a phase are in its nodes, so
/// that the factors have wide supernodes; other entries are there with probability `extra`.
fn quasi_definite(rng: &mut Rng, n: usize, m: usize, dense: usize, extra: f64) -> Triplets {
    let mut t = Triplets::new(n + m);
    for i in 0..n {
        t.push(i, i, 4.0 + rng.next());
        for j in 0..i {
            if rng.next() < extra {
                t.push(i, j, 0.3 * rng.sym());
            }
        }
    }
    for r in 0..m {
        t.push(n + r, n + r, -(0.5 + rng.next()));
        for j in 0..n {
            if (r < dense && j < dense) || rng.next() < 1.5 * extra {
                t.push(n + r, j, rng.sym());
            }
        }
    }
    t
}

fn random_order(rng: &mut Rng, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        p.swap(i, rng.below(i + 1));
    }
    p
}

/// LDLᵀ of a dense symmetric matrix without pivoting: (`d`, `L` with unit diagonal).
fn dense_ldlt(a: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    let mut d = vec![0.0; n];
    for j in 0..n {
        let mut dj = a[j][j];
        for k in 0..j {
            dj -= l[j][k] * l[j][k] * d[k];
        }
        d[j] = dj;
        l[j][j] = 1.0;
        for i in j + 1..n {
            let mut v = a[i][j];
            for k in 0..j {
                v -= l[i][k] * l[j][k] * d[k];
            }
            l[i][j] = v / dj;
        }
    }
    (d, l)
}

/// Factors in the compressed-column storage both kernels fill.
struct Factors {
    negative: usize,
    d: Vec<f64>,
    colptr: Vec<i32>,
    li: Vec<i32>,
    lx: Vec<f64>,
}

impl Factors {
    /// Storage for the factors of `a`.
    fn for_matrix(a: &UpperCsc, sym: &sparse::Symbolic) -> Self {
        Factors {
            negative: 0,
            d: vec![0.0; a.n],
            colptr: vec![0; a.n + 1],
            li: vec![0; sym.nnz],
            lx: vec![0.0; sym.nnz],
        }
    }
}

fn supernodal_factors(a: &UpperCsc, max_l: f64) -> (Result<Factors, Breakdown>, Blocks) {
    let sym = sparse::symbolic(a);
    let blocks = Blocks::of(a, &sym, &Lower::of(a));
    let tol = vec![0.0; a.n];
    let mut f = Factors::for_matrix(a, &sym);
    let r = supernodal::factor_in(
        a,
        &blocks,
        &tol,
        max_l,
        &mut f.d,
        &mut f.colptr,
        &mut f.li,
        &mut f.lx,
        &mut supernodal::Scratch::default(),
    );
    (r.map(|negative| Factors { negative, ..f }), blocks)
}

fn up_looking_factors(a: &UpperCsc) -> Factors {
    up_looking(a, false, f64::INFINITY)
        .expect("a quasi-definite matrix factorizes without pivoting")
}

/// The up-looking factorization of `a`, walking the tree at every row (`rows = false`) or with
/// the rows' reach worked out first (`rows = true`), at a zero tolerance.
fn up_looking(a: &UpperCsc, rows: bool, max_l: f64) -> Result<Factors, Breakdown> {
    let sym = sparse::symbolic(a);
    let tol = vec![0.0; a.n];
    let mut f = Factors::for_matrix(a, &sym);
    let r = if rows {
        let reach = sparse::RowReach::of(a, &sym).expect("small enough");
        sparse::factor_rows(
            a,
            &reach,
            &tol,
            max_l,
            &mut f.d,
            &mut f.colptr,
            &mut f.li,
            &mut f.lx,
            &mut Vec::new(),
        )
    } else {
        sparse::factor(
            a,
            &sym,
            &tol,
            max_l,
            &mut f.d,
            &mut f.colptr,
            &mut f.li,
            &mut f.lx,
        )
    };
    r.map(|negative| Factors { negative, ..f })
}

/// `[[H, Jᵀ], [J, 0]]` with `H` symmetric but not definite and some diagonal entries of `H`
/// zero: an unpivoted factorization may break down anywhere, at a zero pivot or on growth.
fn indefinite(rng: &mut Rng, n: usize, m: usize, extra: f64) -> Triplets {
    let mut t = Triplets::new(n + m);
    for i in 0..n {
        if rng.next() < 0.8 {
            t.push(i, i, 2.0 * rng.sym());
        }
        for j in 0..i {
            if rng.next() < extra {
                t.push(i, j, rng.sym());
            }
        }
    }
    for r in 0..m {
        for j in 0..n {
            if rng.next() < 2.0 * extra {
                t.push(n + r, j, rng.sym());
            }
        }
    }
    t
}

/// Where an unpivoted LDLᵀ of the dense matrix `a` breaks down, by [`dense_ldlt`]: `Ok(None)`
/// when it does not, `Ok(Some(b))` at the first row `k` with a multiplier `|L[k][i]|` above
/// `max_l` (a row's multipliers come before its pivot, as in the kernels) or a pivot that
/// vanishes beside the terms it was computed from, and `Err(k)` when row `k` is too close to
/// either line to tell from another summation order.
fn dense_breakdown(a: &[Vec<f64>], max_l: f64) -> Result<Option<Breakdown>, usize> {
    let (d, l) = dense_ldlt(a);
    for k in 0..a.len() {
        let mut growth = false;
        for v in l[k][..k].iter().map(|v| v.abs()) {
            if max_l.is_finite() && (v - max_l).abs() <= 1e-9 * max_l {
                return Err(k);
            }
            growth |= v > max_l;
        }
        if growth {
            return Ok(Some(Breakdown::Growth(k)));
        }
        let terms = a[k][k].abs() + (0..k).map(|i| l[k][i] * l[k][i] * d[i].abs()).sum::<f64>();
        if d[k].abs() <= 1e-15 * terms {
            return Ok(Some(Breakdown::Pivot(k)));
        }
        if d[k].abs() <= 1e-12 * terms {
            return Err(k);
        }
    }
    Ok(None)
}

#[test]
fn the_row_reach_kernel_does_the_up_looking_kernels_operations_bit_for_bit() {
    let mut rng = Rng(0x0dd_5eed);
    let (mut factored, mut pivot, mut growth) = (0, 0, 0);
    let (mut pivot_checked, mut growth_checked) = (0, 0);
    for case in 0..60 {
        let (n, m) = (5 + case % 9 * 4, 2 + case % 4 * 3);
        let t = if case % 2 == 0 {
            quasi_definite(&mut rng, n, m, [0, 5, 12][case % 3].min(n).min(m), 0.15)
        } else {
            indefinite(&mut rng, n, m, 0.2)
        };
        let iperm = random_order(&mut rng, n + m);
        let a = t.upper(&iperm);
        // A tight growth bound on every fourth case (all quasi-definite: no zero pivot first).
        let max_l = if case % 4 == 0 { 0.1 } else { f64::INFINITY };
        let walked = up_looking(&a, false, max_l);
        let reached = up_looking(&a, true, max_l);
        match (&walked, &reached) {
            (Ok(w), Ok(r)) => {
                factored += 1;
                assert_eq!(w.negative, r.negative, "case {case}");
                assert_eq!(w.colptr, r.colptr, "case {case}");
                assert_eq!(w.li, r.li, "case {case}");
                let bits = |f: &Factors| -> Vec<u64> {
                    f.d.iter().chain(&f.lx).map(|v| v.to_bits()).collect()
                };
                assert_eq!(bits(w), bits(r), "case {case}");
                // And both are the dense LDLᵀ of the permuted matrix.
                let (d, l) = dense_ldlt(&t.dense(&iperm));
                let scale = d.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                for (k, (&got, &want)) in r.d.iter().zip(&d).enumerate() {
                    assert!(
                        (got - want).abs() <= 1e-9 * scale,
                        "case {case}: d[{k}] {got} against {want}"
                    );
                }
                let dense = dense_breakdown(&t.dense(&iperm), max_l);
                assert!(
                    matches!(dense, Ok(None) | Err(_)),
                    "case {case}: factored, but the dense factorization says {dense:?}"
                );
                for (j, w) in r.colptr.windows(2).enumerate() {
                    for p in w[0] as usize..w[1] as usize {
                        let i = r.li[p] as usize;
                        assert!(
                            (r.lx[p] - l[i][j]).abs() <= 1e-8 * (1.0 + l[i][j].abs()),
                            "case {case}: L[{i}][{j}] {} against {}",
                            r.lx[p],
                            l[i][j]
                        );
                    }
                }
            }
            (Err(w), Err(r)) => {
                assert_eq!(w, r, "case {case}");
                match r {
                    Breakdown::Pivot(_) => pivot += 1,
                    Breakdown::Growth(_) => growth += 1,
                }
                // The row and the kind, independently: the dense factorization of the same
                // permuted matrix, unless a row before it is too close to a line to tell.
                match dense_breakdown(&t.dense(&iperm), max_l) {
                    Ok(dense) => {
                        assert_eq!(dense.as_ref(), Some(r), "case {case}");
                        match r {
                            Breakdown::Pivot(_) => pivot_checked += 1,
                            Breakdown::Growth(_) => growth_checked += 1,
                        }
                    }
                    Err(k) => {
                        let at = match r {
                            Breakdown::Pivot(k) | Breakdown::Growth(k) => *k,
                        };
                        assert!(
                            k <= at,
                            "case {case}: unclear row {k} after the breakdown {r:?}"
                        );
                    }
                }
            }
            _ => panic!(
                "case {case}: {:?} against {:?}",
                walked.err(),
                reached.err()
            ),
        }
    }
    // The cases must exercise both outcomes and both breakdowns.
    assert!(
        factored >= 20 && pivot >= 3 && growth >= 3,
        "{factored} factored, {pivot} zero pivots, {growth} growth"
    );
    // Most breakdowns were checked against the dense factorization.
    assert!(
        2 * pivot_checked >= pivot && 2 * growth_checked >= growth,
        "checked {pivot_checked} of {pivot} zero pivots, {growth_checked} of {growth} growth"
    );
}

#[test]
fn supernodal_factors_are_the_dense_ldlt_of_quasi_definite_matrices() {
    let mut rng = Rng(0x51de_b10c);
    let mut widest = 0;
    for case in 0..24 {
        let (n, m) = (6 + case % 7 * 5, 3 + case % 5 * 4);
        let dense = [0, 4, 12, 30][case % 4].min(n).min(m);
        let t = quasi_definite(&mut rng, n, m, dense, 0.1);
        let iperm = if case % 3 == 0 {
            (0..n + m).collect()
        } else {
            random_order(&mut rng, n + m)
        };
        let a = t.upper(&iperm);
        let (result, blocks) = supernodal_factors(&a, f64::INFINITY);
        let f = result.unwrap_or_else(|e| panic!("case {case}: {e:?}"));
        widest = widest.max(blocks.widest());
        // Sylvester: n positive and m negative pivots, whatever the order.
        assert_eq!(f.negative, m, "case {case}");
        // Every entry against the dense factorization of the same permuted matrix.
        let (d, l) = dense_ldlt(&t.dense(&iperm));
        let scale = d.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        for (k, (&got, &want)) in f.d.iter().zip(&d).enumerate() {
            assert!(
                (got - want).abs() <= 1e-12 * scale,
                "case {case}: d[{k}] {got} against {want}"
            );
        }
        let mut entries = 0;
        for (j, w) in f.colptr.windows(2).enumerate() {
            for p in w[0] as usize..w[1] as usize {
                let i = f.li[p] as usize;
                assert!(i > j, "case {case}: row {i} in column {j}");
                assert!(
                    (f.lx[p] - l[i][j]).abs() <= 1e-11 * (1.0 + l[i][j].abs()),
                    "case {case}: L[{i}][{j}] {} against {}",
                    f.lx[p],
                    l[i][j]
                );
                entries += 1;
            }
        }
        // No entry of the dense L is left out of the stored structure.
        let stored: usize = (0..n + m)
            .map(|i| (0..i).filter(|&j| l[i][j].abs() > 1e-14).count())
            .sum();
        assert!(
            stored <= entries,
            "case {case}: {stored} nonzeros, {entries} stored"
        );
        // The same structure as the up-looking kernel's, entry for entry.
        let up = up_looking_factors(&a);
        assert_eq!(up.colptr, f.colptr, "case {case}");
        assert_eq!(up.li, f.li, "case {case}");
        assert_eq!(up.negative, f.negative, "case {case}");
    }
    assert!(
        widest >= 30,
        "the cases must have wide supernodes ({widest})"
    );
}

#[test]
fn a_zero_pivot_and_a_large_multiplier_stop_it_at_their_column() {
    // [[1, 1, 1], [1, 1, 1], [1, 1, 2]]: pivots 1, 0 (exactly), so it stops at column 1.
    let mut t = Triplets::new(3);
    for i in 0..3 {
        for j in 0..=i {
            t.push(i, j, if i == 2 && j == 2 { 2.0 } else { 1.0 });
        }
    }
    let (r, blocks) = supernodal_factors(&t.upper(&[0, 1, 2]), f64::INFINITY);
    assert_eq!(blocks.widest(), 3);
    assert_eq!(r.err(), Some(Breakdown::Pivot(1)));
    // [[1e-8, 1], [1, 1]]: L[1][0] = 1e8 exceeds the bound 1e6 (growth), not under 1e9.
    let mut t = Triplets::new(2);
    t.push(0, 0, 1e-8);
    t.push(1, 0, 1.0);
    t.push(1, 1, 1.0);
    let (r, _) = supernodal_factors(&t.upper(&[0, 1]), 1e6);
    assert_eq!(r.err(), Some(Breakdown::Growth(0)));
    let (r, _) = supernodal_factors(&t.upper(&[0, 1]), 1e9);
    let f = r.expect("under the bound");
    assert_eq!(f.negative, 1, "d = 1e-8, 1 − 1e8");
    // A NaN entry of L is growth too.
    let mut t = Triplets::new(2);
    t.push(0, 0, 1.0);
    t.push(1, 0, f64::NAN);
    t.push(1, 1, 1.0);
    let (r, _) = supernodal_factors(&t.upper(&[0, 1]), 1e6);
    assert_eq!(r.err(), Some(Breakdown::Growth(0)));
}

#[test]
fn a_singular_matrix_stops_at_its_zero_pivot_whatever_the_rounding_left_of_it() {
    // B Bᵀ with B random n × (n − 1): positive semidefinite of rank n − 1, so the last pivot is
    // zero in exact arithmetic. Rounding leaves a residue; at the rounding level of the terms
    // that cancelled in it, every kernel must call it a zero pivot even with a zero tolerance.
    let mut rng = Rng(0xdead_beef);
    let mut residues = 0;
    for case in 0..20 {
        let n = 3 + case % 8;
        let b: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..n - 1).map(|_| rng.sym()).collect())
            .collect();
        let mut t = Triplets::new(n);
        for i in 0..n {
            for j in 0..=i {
                t.push(i, j, (0..n - 1).map(|k| b[i][k] * b[j][k]).sum());
            }
        }
        let order: Vec<usize> = (0..n).collect();
        let (r, _) = supernodal_factors(&t.upper(&order), f64::INFINITY);
        assert_eq!(r.err(), Some(Breakdown::Pivot(n - 1)), "case {case}");
        for rows in [false, true] {
            let r = up_looking(&t.upper(&order), rows, f64::INFINITY);
            assert_eq!(
                r.err(),
                Some(Breakdown::Pivot(n - 1)),
                "case {case}, up-looking, rows' reach first: {rows}"
            );
        }
        let (d, _) = dense_ldlt(&t.dense(&order));
        residues += usize::from(d[n - 1] != 0.0);
    }
    // The dense factorization leaves residues: the test would pass on exact zeros alone
    // otherwise.
    assert!(residues >= 10, "{residues} of 20 cases leave a residue");
}

/// Through `hsl::analyse`, `hsl::factorize` and `hsl::solve`, as `ma27ad_`, `ma27bd_` and
/// `ma27cd_` run them: (`pivoted`, negative pivots, largest relative residual of a solve).
fn through_the_entry_points(t: &Triplets) -> (bool, usize, f64) {
    let n = t.n;
    let irn: Vec<i32> = t.rows.iter().map(|&r| r as i32 + 1).collect();
    let icn: Vec<i32> = t.cols.iter().map(|&c| c as i32 + 1).collect();
    let mut ikeep = vec![0; 3 * n];
    hsl::analyse(n, &irn, &icn, &mut ikeep, false).expect("analysis");
    let size = 4 * n * n + 10 * t.vals.len();
    let mut a = vec![0.0; size];
    a[..t.vals.len()].copy_from_slice(&t.vals);
    let mut iw = vec![0; size];
    let f = hsl::factorize(n, &irn, &icn, &mut a, &mut iw, &ikeep, 1e-8, 0.0).expect("factors");
    let want: Vec<f64> = (0..n).map(|i| 1.0 + (i % 5) as f64).collect();
    let dense = t.dense(&(0..n).collect::<Vec<_>>());
    let b: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| dense[i][j] * want[j]).sum())
        .collect();
    let mut x = b.clone();
    assert!(hsl::solve(&a, &iw, &mut x, &mut vec![0.0; n]));
    let residual = (0..n)
        .map(|i| {
            let ax: f64 = (0..n).map(|j| dense[i][j] * x[j]).sum();
            (ax - b[i]).abs() / b.iter().fold(1.0f64, |s, v| s.max(v.abs()))
        })
        .fold(0.0, f64::max);
    (f.pivoted, f.negative, residual)
}

/// The widest fundamental supernode of `t` in the order `hsl::analyse` gives it.
fn widest_in_the_analysed_order(t: &Triplets) -> usize {
    let irn: Vec<i32> = t.rows.iter().map(|&r| r as i32 + 1).collect();
    let icn: Vec<i32> = t.cols.iter().map(|&c| c as i32 + 1).collect();
    let mut ikeep = vec![0; 3 * t.n];
    hsl::analyse(t.n, &irn, &icn, &mut ikeep, false).expect("analysis");
    let iperm: Vec<usize> = ikeep[..t.n].iter().map(|&p| p as usize - 1).collect();
    let a = t.upper(&iperm);
    let sym = sparse::symbolic(&a);
    Blocks::of(&a, &sym, &Lower::of(&a)).widest()
}

/// The quasi-definite `t` with `m` constraint rows factorizes without pivoting through the entry
/// points, with `m` negative pivots and a solve to rounding.
fn factors_unpivoted_through_the_entry_points(t: &Triplets, m: usize, case: usize) {
    let (pivoted, negative, residual) = through_the_entry_points(t);
    assert!(
        !pivoted,
        "case {case}: a quasi-definite matrix needs no pivoting"
    );
    assert_eq!(negative, m, "case {case}");
    assert!(residual < 1e-12, "case {case}: residual {residual:e}");
}

#[test]
fn wide_supernodes_take_the_supernodal_kernel_through_the_entry_points() {
    let mut rng = Rng(0xfeed_face);
    for case in 0..6 {
        let (n, m) = (80 + 10 + 3 * case, 80 + case);
        let t = quasi_definite(&mut rng, n, m, 80, 0.005);
        // The analysed order must give this pattern a supernode wide enough for the kernel.
        let widest = widest_in_the_analysed_order(&t);
        assert!(
            widest >= hsl::SUPERNODAL_MIN_WIDTH,
            "case {case}: widest supernode {widest}"
        );
        factors_unpivoted_through_the_entry_points(&t, m, case);
    }
}

#[test]
fn narrow_supernodes_take_the_row_reach_kernel_through_the_entry_points() {
    let mut rng = Rng(0xface_feed);
    for case in 0..6 {
        let (n, m) = (30 + 4 * case, 20 + case);
        let t = quasi_definite(&mut rng, n, m, 20, 0.02);
        let widest = widest_in_the_analysed_order(&t);
        assert!(
            (16..hsl::SUPERNODAL_MIN_WIDTH).contains(&widest),
            "case {case}: widest supernode {widest}"
        );
        factors_unpivoted_through_the_entry_points(&t, m, case);
    }
}
