//! The four MA27 entry points called directly, as Ipopt calls them, on matrices with known
//! factors and inertia, and on random KKT-shaped matrices checked against a dense eigensolver.

mod common;
use common::Rng;
use hsl::{ma27ad_, ma27bd_, ma27cd_, ma27id_, CNTL_LEN, ICNTL_LEN, INFO_LEN};
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A symmetric matrix as 1-based triplets (either triangle, duplicates summed).
#[derive(Clone, Debug)]
struct Triplets {
    n: usize,
    irn: Vec<i32>,
    icn: Vec<i32>,
    val: Vec<f64>,
}

impl Triplets {
    fn new(n: usize) -> Self {
        Self {
            n,
            irn: vec![],
            icn: vec![],
            val: vec![],
        }
    }
    /// Adds `v` at (i, j) (0-based) — one triangle only.
    fn push(&mut self, i: usize, j: usize, v: f64) {
        self.irn.push(i as i32 + 1);
        self.icn.push(j as i32 + 1);
        self.val.push(v);
    }
    fn dense(&self) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.n, self.n);
        for k in 0..self.val.len() {
            let (i, j) = (self.irn[k] as usize - 1, self.icn[k] as usize - 1);
            m[(i, j)] += self.val[k];
            if i != j {
                m[(j, i)] += self.val[k];
            }
        }
        m
    }
}

struct Analysed {
    icntl: [i32; ICNTL_LEN],
    cntl: [f64; CNTL_LEN],
    ikeep: Vec<i32>,
    nsteps: i32,
    info: [i32; INFO_LEN],
}

fn analyse(t: &Triplets) -> Analysed {
    let (n, nz) = (t.n as i32, t.val.len() as i32);
    let mut icntl = [0; ICNTL_LEN];
    let mut cntl = [0.0; CNTL_LEN];
    // SAFETY: arrays of MA27's lengths.
    unsafe { ma27id_(icntl.as_mut_ptr(), cntl.as_mut_ptr()) };
    cntl[0] = 1e-8;
    let liw = 2 * (2 * nz + 3 * n + 1);
    let mut iw = vec![0; liw as usize];
    let mut ikeep = vec![0; 3 * t.n];
    let mut iw1 = vec![0; 2 * t.n];
    let (mut nsteps, iflag) = (0, 0);
    let mut info = [0; INFO_LEN];
    let mut ops = 0.0;
    // SAFETY: every array has the length MA27AD documents.
    unsafe {
        ma27ad_(
            &n,
            &nz,
            t.irn.as_ptr(),
            t.icn.as_ptr(),
            iw.as_mut_ptr(),
            &liw,
            ikeep.as_mut_ptr(),
            iw1.as_mut_ptr(),
            &mut nsteps,
            &iflag,
            icntl.as_ptr(),
            cntl.as_ptr(),
            info.as_mut_ptr(),
            &mut ops,
        )
    };
    Analysed {
        icntl,
        cntl,
        ikeep,
        nsteps,
        info,
    }
}

struct Factors {
    a: Vec<f64>,
    iw: Vec<i32>,
    maxfrt: i32,
    info: [i32; INFO_LEN],
    retries: usize,
}

/// One MA27BD call with workspaces of the given sizes (values copied into A(1..NZ)).
fn factor_once(t: &Triplets, an: &Analysed, la: usize, liw: usize) -> Factors {
    let (n, nz) = (t.n as i32, t.val.len() as i32);
    let mut a = vec![0.0; la];
    a[..t.val.len()].copy_from_slice(&t.val);
    let mut iw = vec![0; liw];
    let (la, liw) = (la as i32, liw as i32);
    let mut iw1 = vec![0; 2 * t.n];
    let mut maxfrt = 0;
    let mut info = [0; INFO_LEN];
    // SAFETY: every array has the length MA27BD documents.
    unsafe {
        ma27bd_(
            &n,
            &nz,
            t.irn.as_ptr(),
            t.icn.as_ptr(),
            a.as_mut_ptr(),
            &la,
            iw.as_mut_ptr(),
            &liw,
            an.ikeep.as_ptr(),
            &an.nsteps,
            &mut maxfrt,
            iw1.as_mut_ptr(),
            an.icntl.as_ptr(),
            an.cntl.as_ptr(),
            info.as_mut_ptr(),
        )
    };
    Factors {
        a,
        iw,
        maxfrt,
        info,
        retries: 0,
    }
}

/// Factorizes like Ipopt: sizes from the analysis, grown on -3/-4 from INFO(2).
fn factor(t: &Triplets, an: &Analysed, factor_init: f64) -> Factors {
    let mut la = (t.val.len()).max((factor_init * an.info[4] as f64) as usize);
    let mut liw = (factor_init * an.info[5] as f64) as usize;
    for retries in 0..10 {
        let mut f = factor_once(t, an, la, liw);
        match f.info[0] {
            -3 => liw = f.info[1] as usize,
            -4 => la = f.info[1] as usize,
            _ => {
                f.retries = retries;
                return f;
            }
        }
    }
    panic!("no convergence of the workspace protocol");
}

fn solve(f: &Factors, an: &Analysed, rhs: &mut [f64]) {
    let n = rhs.len() as i32;
    let (la, liw) = (f.a.len() as i32, f.iw.len() as i32);
    let mut w = vec![0.0; f.maxfrt as usize];
    let mut iw1 = vec![0; an.nsteps as usize];
    // SAFETY: every array has the length MA27CD documents.
    unsafe {
        ma27cd_(
            &n,
            f.a.as_ptr(),
            &la,
            f.iw.as_ptr(),
            &liw,
            w.as_mut_ptr(),
            &f.maxfrt,
            rhs.as_mut_ptr(),
            iw1.as_mut_ptr(),
            &an.nsteps,
            an.icntl.as_ptr(),
            an.cntl.as_ptr(),
        )
    };
}

/// Negative, zero and positive eigenvalue counts (zero: |λ| ≤ tol · max |λ|).
fn eigen_inertia(m: &DMatrix<f64>, rel: f64) -> (usize, usize, usize) {
    let e = SymmetricEigen::new(m.clone()).eigenvalues;
    let big = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let zero = e.iter().filter(|v| v.abs() <= rel * big).count();
    let neg = e.iter().filter(|v| **v < -rel * big).count();
    (neg, zero, e.len() - neg - zero)
}

fn residual(m: &DMatrix<f64>, x: &[f64], b: &[f64]) -> f64 {
    let r = m * DVector::from_column_slice(x) - DVector::from_column_slice(b);
    r.amax()
        / (m.amax() * DVector::from_column_slice(x).amax() + DVector::from_column_slice(b).amax())
}

#[test]
fn ma27id_sets_the_documented_defaults() {
    let mut icntl = [-1; ICNTL_LEN];
    let mut cntl = [-1.0; CNTL_LEN];
    // SAFETY: arrays of MA27's lengths.
    unsafe { ma27id_(icntl.as_mut_ptr(), cntl.as_mut_ptr()) };
    assert_eq!(&icntl[..3], &[6, 6, 0]);
    assert_eq!(&cntl[..3], &[0.1, 1.0, 0.0]);
}

#[test]
fn a_diagonal_matrix_has_its_sign_count_and_exact_solution() {
    let mut t = Triplets::new(4);
    for (i, d) in [2.0, -4.0, 0.5, -1.0].into_iter().enumerate() {
        t.push(i, i, d);
    }
    let an = analyse(&t);
    assert_eq!(an.info[0], 0);
    // Four 1×1 fronts: D takes two reals per pivot and there is no L.
    assert_eq!(an.info[4], 8, "LA for D only");
    let f = factor(&t, &an, 1.0);
    assert_eq!(f.info[0], 0);
    assert_eq!(f.info[14], 2, "INFO(15) = negative eigenvalues");
    assert_eq!(f.info[13], 0);
    let mut b = [2.0, 4.0, 1.0, 3.0];
    solve(&f, &an, &mut b);
    assert_eq!(b, [1.0, -1.0, 2.0, -3.0]);
}

#[test]
fn a_tridiagonal_spd_matrix_factors_without_pivoting() {
    // [[4,1,0],[1,4,1],[0,1,4]]: LDLᵀ d = 4, 15/4, 56/15; all positive.
    let mut t = Triplets::new(3);
    for i in 0..3 {
        t.push(i, i, 4.0);
    }
    t.push(1, 0, 1.0);
    t.push(1, 2, 1.0); // upper triangle entry: MA27 accepts either
    let an = analyse(&t);
    let f = factor(&t, &an, 1.0);
    assert_eq!((f.info[0], f.info[14], f.info[13]), (0, 0, 0));
    assert_eq!(f.info[15], 0, "no delayed pivot");
    assert_eq!(f.iw[0], 1, "simplicial (unpivoted) layout");
    let mut b = [5.0, 6.0, 5.0];
    solve(&f, &an, &mut b);
    for v in b {
        assert!((v - 1.0).abs() < 1e-14);
    }
}

#[test]
fn long_columns_go_straight_to_the_multifrontal_factorization_unless_any_growth_is_accepted() {
    // A dense matrix of order n: whatever the order, L's first column has n − 1 entries below
    // the diagonal. With the growth test on (CNTL(1) = 1e-6, as the planner's cold solves ask),
    // the unpivoted attempt runs first only below hsl::SIMPLICIAL_MAX_COLUMN; at Ipopt's 1e-8
    // (any growth accepted) it runs at every length. IW(1) tells which path made the factors (1 simplicial,
    // 3 multifrontal). Both must give the dense eigensolver's inertia and a solution with a small
    // residual.
    let limit = hsl::SIMPLICIAL_MAX_COLUMN;
    let tested = 1e-6;
    assert!(tested > hsl::UNBOUNDED_GROWTH_UP_TO);
    for (n, u, layout) in [
        (limit, tested, 1),
        (limit + 1, tested, 3),
        (limit + 1, hsl::UNBOUNDED_GROWTH_UP_TO, 1),
        (3 * limit, hsl::UNBOUNDED_GROWTH_UP_TO, 1),
    ] {
        // n·diag(±1, every third index negative) + ones: indefinite, far from singular.
        let mut t = Triplets::new(n);
        for i in 0..n {
            let d = if i % 3 == 0 { -(n as f64) } else { n as f64 };
            t.push(i, i, d + 1.0);
            for j in 0..i {
                t.push(i, j, 1.0);
            }
        }
        let mat = t.dense();
        let (neg, zero, _) = eigen_inertia(&mat, 1e-12);
        assert_eq!(zero, 0);
        let (an, f) = factor_at(&t, u, n);
        assert_eq!(f.iw[0], layout, "n = {n}, u = {u}: factor layout");
        assert_eq!(
            f.info[14] as usize, neg,
            "n = {n}, u = {u}: negative eigenvalues"
        );
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut x = b.clone();
        solve(&f, &an, &mut x);
        assert!(residual(&mat, &x, &b) < 1e-13, "n = {n}, u = {u}");
    }
}

#[test]
fn a_zero_diagonal_needs_a_two_by_two_pivot() {
    // [[0,1],[1,0]]: eigenvalues ±1; no 1×1 pivot exists.
    let mut t = Triplets::new(2);
    t.push(1, 0, 1.0);
    t.push(0, 0, 0.0);
    t.push(1, 1, 0.0);
    let an = analyse(&t);
    let f = factor(&t, &an, 5.0);
    assert_eq!(f.info[0], 0);
    assert_eq!(f.info[14], 1, "one negative eigenvalue");
    assert_eq!(f.info[13], 1, "one 2×2 pivot");
    let mut b = [3.0, 7.0];
    solve(&f, &an, &mut b);
    assert_eq!(b, [7.0, 3.0]);
}

#[test]
fn duplicates_are_summed_and_out_of_range_entries_reported() {
    let mut t = Triplets::new(2);
    t.push(0, 0, 1.0);
    t.push(0, 0, 1.0);
    t.push(1, 1, -3.0);
    let an = analyse(&t);
    assert_eq!(an.info[0], 0);
    let f = factor(&t, &an, 1.0);
    let mut b = [4.0, 3.0];
    solve(&f, &an, &mut b);
    assert_eq!(b, [2.0, -1.0]);
    assert_eq!(f.info[14], 1);

    let mut bad = t.clone();
    bad.irn.push(3);
    bad.icn.push(1);
    bad.val.push(1.0);
    let an = analyse(&bad);
    assert_eq!(
        (an.info[0], an.info[1]),
        (1, 1),
        "IFLAG 1: one entry ignored"
    );
}

#[test]
fn a_solve_refuses_factors_whose_indices_were_tampered_with() {
    // A tridiagonal SPD matrix of order 6: short columns, so the unpivoted simplicial path
    // factors it (tag 1). Its factors are `iw = [tag, n, nnz(L), perm (n), colptr (n + 1),
    // row indices of L (nnz)]`, `a = [d (n), L's values (nnz)]`.
    let n = 6;
    let mut t = Triplets::new(n);
    for i in 0..n {
        t.push(i, i, 4.0 + i as f64);
        if i > 0 {
            t.push(i, i - 1, -1.0);
        }
    }
    let an = analyse(&t);
    let f = factor(&t, &an, 5.0);
    assert_eq!(f.info[0], 0);
    assert_eq!(f.iw[0], 1, "the simplicial path factored it");
    let nnz = f.iw[2] as usize;
    assert!(nnz > 0);
    let b: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
    let x_dense = t
        .dense()
        .lu()
        .solve(&DVector::from_vec(b.clone()))
        .expect("nonsingular");

    let mut work = vec![0.0; n];
    let mut x = b.clone();
    assert!(hsl::solve(&f.a, &f.iw, &mut x, &mut work));
    for i in 0..n {
        assert!((x[i] - x_dense[i]).abs() < 1e-14, "x[{i}] = {}", x[i]);
    }

    let perm_at = 3;
    let rows_at = 3 + n + n + 1;
    let cases = [
        (rows_at, -1),
        (rows_at + nnz - 1, n as i32),
        (rows_at + nnz / 2, i32::MAX),
        (rows_at, i32::MIN),
        (perm_at, -1),
        (perm_at + n - 1, n as i32),
    ];
    for (at, bad) in cases {
        let mut iw = f.iw.clone();
        iw[at] = bad;
        let mut x = b.clone();
        assert!(
            !hsl::solve(&f.a, &iw, &mut x, &mut work),
            "iw[{at}] = {bad} was accepted"
        );
        assert!(x.iter().all(|v| v.is_nan()), "iw[{at}] = {bad}: {x:?}");
    }
}

#[test]
fn a_singular_matrix_is_reported_as_singular() {
    // [[1,1],[1,1]] has rank 1; the zero matrix has rank 0.
    let mut t = Triplets::new(2);
    t.push(0, 0, 1.0);
    t.push(1, 0, 1.0);
    t.push(1, 1, 1.0);
    let an = analyse(&t);
    let f = factor(&t, &an, 5.0);
    assert_eq!(f.info[0], -5);
    assert_eq!(f.info[1], 1, "INFO(2) = pivots found before the breakdown");
    // A solve with a failed factorization gives NaN, never garbage.
    let mut b = [1.0, 1.0];
    solve(&f, &an, &mut b);
    assert!(b.iter().all(|v| v.is_nan()));

    let mut z = Triplets::new(3);
    for i in 0..3 {
        z.push(i, i, 0.0);
    }
    let an = analyse(&z);
    assert_eq!(factor(&z, &an, 5.0).info[0], -5);
}

#[test]
fn a_small_pivot_in_a_row_of_large_entries_is_a_pivot_not_a_zero() {
    // [[1e12, 1e6], [1e6, 1 + s]]: eliminating the first index leaves the pivot
    // fl(1 + s) − 1e12/1e12, which is s to within 1.1e-16 (the rounding of 1 + s; the rest is
    // exact), so det ≈ 1e12 · s and the inertia is that of s. Barrier terms of 1e12 beside O(1) entries give KKT rows like
    // this one near a solution; a zero test relative to the row's largest entry (1e6) called
    // s = 1e-9 zero and sent Ipopt into its singular-matrix corrections.
    for s in [1e-9, -1e-9, 1e-12, -3e-7] {
        let mut t = Triplets::new(2);
        t.push(0, 0, 1e12);
        t.push(1, 0, 1e6);
        t.push(1, 1, 1.0 + s);
        let an = analyse(&t);
        let f = factor(&t, &an, 5.0);
        assert_eq!(f.info[0], 0, "s = {s}: reported singular");
        let negative = usize::from(s < 0.0);
        assert_eq!(
            f.info[14] as usize, negative,
            "s = {s}: negative eigenvalues"
        );
        // The solution itself is as ill-conditioned as the matrix (cond ≈ 1e12 / |s|); its
        // residual is what a stable factorization keeps small.
        let b = [2e6, 2.0 + s];
        let mut x = b;
        solve(&f, &an, &mut x);
        let r = residual(&t.dense(), &x, &b);
        assert!(r < 1e-12, "s = {s}: relative residual {r:e}, x = {x:?}");
    }
    // s = 0 is singular: the pivot is exactly zero.
    let mut t = Triplets::new(2);
    t.push(0, 0, 1e12);
    t.push(1, 0, 1e6);
    t.push(1, 1, 1.0);
    let an = analyse(&t);
    assert_eq!(factor(&t, &an, 5.0).info[0], -5);
}

#[test]
fn a_non_finite_matrix_is_singular_not_a_crash() {
    let mut t = Triplets::new(2);
    t.push(0, 0, f64::NAN);
    t.push(1, 1, 1.0);
    let an = analyse(&t);
    assert_eq!(factor(&t, &an, 5.0).info[0], -5);
}

#[test]
fn small_workspaces_get_minus_three_and_minus_four_with_the_size_needed() {
    let t = random_kkt(&mut Rng(7), 12, 5, 1e-2, 0.0, Singular::No);
    let an = analyse(&t);
    let (la, liw) = (an.info[4] as usize, an.info[5] as usize);
    let f = factor_once(&t, &an, la, 5);
    assert_eq!(f.info[0], -3);
    assert!(f.info[1] as usize >= liw.min(3 + 2 * t.n));
    let f = factor_once(&t, &an, t.val.len(), liw * 4);
    assert_eq!(f.info[0], -4);
    assert!(f.info[1] as usize > t.val.len());
    let f = factor_once(&t, &an, f.info[1] as usize, liw * 4);
    assert!(f.info[0] == 0 || f.info[0] == -4, "{:?}", f.info);
    let f = factor(&t, &an, 1.0);
    assert_eq!(f.info[0], 0);
}

#[derive(Clone, Copy, PartialEq)]
enum Singular {
    No,
    /// Two identical constraint rows, no constraint regularization.
    DuplicateRows,
    /// A variable in no constraint with a zero Hessian row/column.
    ZeroColumn,
}

/// [[H + δI, Jᵀ], [J, −εI]] with sparse random H (n×n), J (m×n), in triplets (lower triangle).
fn random_kkt(rng: &mut Rng, n: usize, m: usize, delta: f64, eps: f64, s: Singular) -> Triplets {
    let mut t = Triplets::new(n + m);
    let dead = if s == Singular::ZeroColumn {
        Some(n - 1)
    } else {
        None
    };
    for i in 0..n {
        let d = if Some(i) == dead {
            0.0
        } else {
            rng.sym() * 2.0 + delta
        };
        t.push(i, i, d);
        for j in 0..i {
            if rng.next() < 0.3 && Some(i) != dead && Some(j) != dead {
                t.push(i, j, rng.sym());
            }
        }
    }
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    for r in 0..m {
        let mut row = vec![];
        if s == Singular::DuplicateRows && r == m - 1 {
            row = rows[0].clone();
        } else {
            for j in 0..n {
                if (rng.next() < 0.4 || j == r % n) && Some(j) != dead {
                    row.push((j, rng.sym() * 3.0));
                }
            }
        }
        rows.push(row);
    }
    for (r, row) in rows.iter().enumerate() {
        for &(j, v) in row {
            t.push(n + r, j, v);
        }
        t.push(n + r, n + r, -eps);
    }
    t
}

#[test]
fn inertia_matches_a_dense_eigenvalue_count_on_random_kkt_matrices() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    // At Ipopt's `ma27_pivtol` (1e-8) the unpivoted attempt keeps any growth
    // (`hsl::UNBOUNDED_GROWTH_UP_TO`) and a solve is accurate after Ipopt's refinement; at 1e-6,
    // the tolerance Ipopt asks for when refinement fails, one solve is.
    let (mut pivoted, mut relaxed, mut most_steps) = (0, 0, 0);
    for case in 0..300 {
        let n = 2 + case % 23;
        let m = 1 + (case * 7) % n.max(2);
        let delta = [0.0, 1e-8, 1e-2, 1.0][case % 4];
        let eps = [0.0, 1e-8][(case / 4) % 2];
        let t = random_kkt(&mut rng, n, m.min(n), delta, eps, Singular::No);
        let mat = t.dense();
        let (neg, zero, _) = eigen_inertia(&mat, 1e-10);
        if zero > 0 {
            // Numerically singular or close: either answer is acceptable.
            continue;
        }
        let cond = {
            let e = SymmetricEigen::new(mat.clone()).eigenvalues;
            let (lo, hi) = e.iter().fold((f64::INFINITY, 0.0f64), |(l, h), v| {
                (l.min(v.abs()), h.max(v.abs()))
            });
            hi / lo
        };
        let mut strict_pivoted = false;
        for u in [1e-6, 1e-8] {
            let (an, f) = factor_at(&t, u, case);
            assert_eq!(
                f.info[14] as usize, neg,
                "case {case} (n {n}, m {m}), u {u}"
            );
            let took_pivots = f.info[13] > 0 || f.info[15] > 0;
            let b: Vec<f64> = (0..t.n).map(|_| rng.sym()).collect();
            let mut x = b.clone();
            solve(&f, &an, &mut x);
            let good = |x: &[f64]| residual(&mat, x, &b) < 1e-10 * cond.max(1.0);
            if u == 1e-6 {
                strict_pivoted = took_pivots;
                pivoted += usize::from(took_pivots);
            } else {
                relaxed += usize::from(strict_pivoted && !took_pivots);
                most_steps = most_steps.max(refine(&f, &an, &mat, &b, &mut x, good));
            }
            assert!(
                good(&x),
                "case {case}, u {u}: residual {} cond {cond:e} layout {}",
                residual(&mat, &x, &b),
                f.iw[0]
            );
        }
    }
    assert!(
        pivoted > 0,
        "some cases must need 2×2 or delayed pivots at u = 1e-6"
    );
    assert!(
        relaxed > 0,
        "some cases must factor unpivoted at u = 1e-8 where u = 1e-6 needed pivots"
    );
    assert!(most_steps > 0, "some relaxed solves must need refinement");
}

/// `t` analysed and factorized at pivot threshold `CNTL(1) = u`, which must succeed.
fn factor_at(t: &Triplets, u: f64, case: usize) -> (Analysed, Factors) {
    let mut an = analyse(t);
    an.cntl[0] = u;
    let f = factor(t, &an, 5.0);
    assert_eq!(f.info[0], 0, "case {case}, u {u}: {:?}", &f.info[..2]);
    (an, f)
}

/// Ipopt's iterative refinement with our factors: `x += A⁻¹ (b − A x)` until `good(x)`, at
/// most 10 times (Ipopt's `max_refinement_steps`). Returns the steps taken.
fn refine(
    f: &Factors,
    an: &Analysed,
    mat: &DMatrix<f64>,
    b: &[f64],
    x: &mut [f64],
    good: impl Fn(&[f64]) -> bool,
) -> usize {
    for step in 0..10 {
        if good(x) {
            return step;
        }
        let r = DVector::from_column_slice(b) - mat * DVector::from_column_slice(x);
        let mut dx: Vec<f64> = r.iter().copied().collect();
        solve(f, an, &mut dx);
        for (xi, d) in x.iter_mut().zip(&dx) {
            *xi += d;
        }
    }
    10
}

#[test]
fn delayed_pivots_outgrow_the_analysed_storage_and_succeed_on_retry() {
    // With exactly the storage the analysis asked for (Ipopt's factor 1), a factorization that
    // delays pivots needs more: the first call returns -3 or -4 with the size, the second works.
    let mut rng = Rng(0x5eed);
    let mut retried = 0;
    for case in 0..200 {
        let n = 6 + case % 19;
        let m = 2 + (case * 5) % (n - 2);
        let t = random_kkt(&mut rng, n, m, 0.0, 0.0, Singular::No);
        let mat = t.dense();
        if eigen_inertia(&mat, 1e-10).1 > 0 {
            continue;
        }
        let an = analyse(&t);
        let f = factor(&t, &an, 1.0);
        assert_eq!(f.info[0], 0, "case {case}");
        if f.info[15] == 0 {
            continue;
        }
        assert!(
            f.retries >= 1,
            "case {case}: delays fitted the analysed storage"
        );
        retried += 1;
        assert_eq!(f.info[14] as usize, eigen_inertia(&mat, 1e-10).0);
        let b: Vec<f64> = (0..t.n).map(|i| i as f64 - 2.0).collect();
        let mut x = b.clone();
        solve(&f, &an, &mut x);
        assert!(residual(&mat, &x, &b) < 1e-10, "case {case}");
    }
    assert!(retried >= 5, "only {retried} cases delayed a pivot");
}

#[test]
fn singular_kkt_matrices_are_reported_singular() {
    let mut rng = Rng(42);
    for case in 0..40 {
        let n = 4 + case % 9;
        let m = 2 + case % 3;
        let kind = if case % 2 == 0 {
            Singular::DuplicateRows
        } else {
            Singular::ZeroColumn
        };
        let t = random_kkt(&mut rng, n, m, 1e-2, 0.0, kind);
        let (_, zero, _) = eigen_inertia(&t.dense(), 1e-12);
        assert!(zero > 0, "case {case}: the test matrix must be singular");
        let an = analyse(&t);
        let f = factor(&t, &an, 5.0);
        assert_eq!(f.info[0], -5, "case {case}: {:?}", &f.info[..2]);
    }
}

#[test]
fn nearly_singular_kkt_matrices_keep_an_exact_inertia() {
    // Constraint regularization ε = 1e-9 on duplicated rows: nonsingular, one tiny eigenvalue.
    let mut rng = Rng(4242);
    for case in 0..40 {
        let n = 4 + case % 9;
        let m = 2 + case % 3;
        let t = random_kkt(&mut rng, n, m, 1e-2, 1e-6, Singular::DuplicateRows);
        let mat = t.dense();
        let (neg, zero, _) = eigen_inertia(&mat, 1e-13);
        assert_eq!(zero, 0);
        let an = analyse(&t);
        let f = factor(&t, &an, 5.0);
        assert_eq!(f.info[0], 0, "case {case}");
        assert_eq!(f.info[14] as usize, neg, "case {case}");
    }
}

/// The multifrontal factorization on its own (the entry points try the unpivoted one first):
/// inertia and solution on the random KKT matrices, in the analysed (postordered) order and in
/// the natural order (not a postorder, so updates are not consumed in stack order), with
/// fundamental and relaxed supernodes, at a permissive and at the strictest threshold.
#[test]
fn the_multifrontal_factorization_alone_has_the_exact_inertia() {
    use hsl::multifrontal::{self, Supernodes};
    use hsl::sparse::{self, UpperCsc};
    let mut rng = Rng(0xfeed_beef);
    let (mut delayed, mut two_by_two, mut checked) = (0, 0, 0);
    for case in 0..200 {
        let n = 2 + case % 23;
        let m = 1 + (case * 7) % n.max(2);
        let delta = [0.0, 1e-8, 1e-2, 1.0][case % 4];
        let t = random_kkt(&mut rng, n, m.min(n), delta, 0.0, Singular::No);
        let mat = t.dense();
        let (neg, zero, _) = eigen_inertia(&mat, 1e-10);
        if zero > 0 {
            continue;
        }
        let rows: Vec<usize> = t.irn.iter().map(|&r| r as usize - 1).collect();
        let cols: Vec<usize> = t.icn.iter().map(|&c| c as usize - 1).collect();
        let mut ikeep = vec![0; 3 * t.n];
        hsl::analyse(t.n, &t.irn, &t.icn, &mut ikeep, false).expect("analysis");
        let analysed: Vec<usize> = ikeep[..t.n].iter().map(|&p| p as usize - 1).collect();
        let natural: Vec<usize> = (0..t.n).collect();
        for iperm in [&analysed, &natural] {
            let a = UpperCsc::from_triplets(t.n, iperm, &rows, &cols, Some(&t.val));
            let sym = sparse::symbolic(&a);
            // The rows below each front gathered per factorization, and worked out once (debug
            // builds check those against the gathering on every front).
            let lower = multifrontal::Lower::of(&a);
            let once = Supernodes::relaxed(&sym).with_rows_below(&lower);
            assert!(once.below.is_some());
            for sn in [
                Supernodes::fundamental(&sym),
                Supernodes::relaxed(&sym),
                once,
            ] {
                for u in [1e-2, 0.5] {
                    let tol = vec![1e-14; t.n];
                    let f = multifrontal::factor(&a, &sn, &tol, u)
                        .unwrap_or_else(|r| panic!("case {case}: singular after {r} pivots"));
                    assert_eq!(f.negative, neg, "case {case}, u {u}");
                    delayed += f.delayed;
                    two_by_two += f.two_by_two;
                    // Solve in the permuted order: x_perm[iperm[i]] = b[i].
                    let b: Vec<f64> = (0..t.n).map(|i| (i % 5) as f64 - 2.0).collect();
                    let mut xp = vec![0.0; t.n];
                    for i in 0..t.n {
                        xp[iperm[i]] = b[i];
                    }
                    assert!(multifrontal::solve(f.fronts, &f.ints, &f.reals, &mut xp));
                    let x: Vec<f64> = (0..t.n).map(|i| xp[iperm[i]]).collect();
                    let cond = {
                        let e = SymmetricEigen::new(mat.clone()).eigenvalues;
                        let (lo, hi) = e.iter().fold((f64::INFINITY, 0.0f64), |(l, h), v| {
                            (l.min(v.abs()), h.max(v.abs()))
                        });
                        hi / lo
                    };
                    let r = residual(&mat, &x, &b);
                    assert!(
                        r < 1e-12 * cond.max(1.0),
                        "case {case}, u {u}: residual {r:e}"
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 400, "only {checked} factorizations checked");
    assert!(
        delayed > 0 && two_by_two > 0,
        "delayed {delayed}, 2×2 {two_by_two}"
    );
}

#[test]
fn the_thread_counters_count_each_call_and_the_pivoted_path() {
    use hsl::counters::{current, Counters};
    // Runs on its own thread: the counters are per thread, so other tests cannot disturb them.
    std::thread::spawn(|| {
        assert_eq!(current(), Counters::default());
        // SPD: the unpivoted path; [[0,1],[1,0]]: no 1×1 pivot exists, so the pivoted path.
        let mut spd = Triplets::new(2);
        spd.push(0, 0, 4.0);
        spd.push(1, 1, 3.0);
        spd.push(1, 0, 1.0);
        let mut swap = Triplets::new(2);
        swap.push(1, 0, 1.0);
        swap.push(0, 0, 0.0);
        swap.push(1, 1, 0.0);
        let (a1, a2) = (analyse(&spd), analyse(&swap));
        let f1 = factor(&spd, &a1, 5.0);
        let f2 = factor(&swap, &a2, 5.0);
        let mut b = [1.0, 1.0];
        solve(&f1, &a1, &mut b);
        solve(&f2, &a2, &mut b);
        solve(&f2, &a2, &mut b);
        let c = current();
        assert_eq!(
            (c.analyses, c.factorizations, c.pivoted, c.failed, c.solves),
            (2, 2, 1, 0, 3)
        );
        assert!(c.factorization_ns > 0 && c.solve_ns > 0 && c.analysis_ns > 0);
        // A singular matrix counts as failed (and as pivoted: the unpivoted attempt failed).
        let mut zero = Triplets::new(2);
        zero.push(0, 0, 0.0);
        zero.push(1, 1, 0.0);
        let a3 = analyse(&zero);
        let f3 = factor(&zero, &a3, 5.0);
        assert_eq!(f3.info[0], -5);
        let d = current().since(&c);
        assert_eq!(
            (d.analyses, d.factorizations, d.pivoted, d.failed),
            (1, 1, 1, 1)
        );
    })
    .join()
    .unwrap();
}

/// A KKT matrix shaped like the lab's pseudospectral ones, which the random ones above are too
/// small and too sparse to be: `q` nodes on 3 axes; each collocation row (multiplier λ) is dense
/// in its axis's positions (a random differentiation matrix `D`) and touches its control and a
/// shared duration `T`; each inequality row (multiplier y) ties a control and a position to a
/// slack whose barrier term is tiny (inactive) or huge (active), as near a solution; an obstacle
/// row per node ties its three axes together (with a slack, and a Hessian block). With
/// `coupled` false, the obstacle rows and Hessian blocks keep their places in the pattern but
/// hold exact zeros (but the obstacle rows' first axis): the axes are then coupled in structure
/// only, as the lab's deferred children are (each nonzero on one axis's rows).
fn collocation_kkt(rng: &mut Rng, q: usize, coupled: bool) -> Triplets {
    let near = if coupled { 1.0 } else { 0.0 };
    let axes = 3 * q;
    // Layout: x (axes), u (axes), T, s (axes), λ (axes), y (axes), obstacle slacks (q) and
    // multipliers (q).
    let (x, u, t_var, s, lam, y) = (0, axes, 2 * axes, 2 * axes + 1, 3 * axes + 1, 4 * axes + 1);
    let (os, ov) = (5 * axes + 1, 5 * axes + 1 + q);
    let mut t = Triplets::new(5 * axes + 1 + 2 * q);
    for i in 0..q {
        t.push(os + i, os + i, if rng.next() < 0.5 { 1e-10 } else { 1e6 });
        t.push(ov + i, ov + i, 0.0);
        t.push(ov + i, os + i, -1.0);
        for a in 0..3 {
            // The first axis keeps its entry, so the row stays nonsingular on its own.
            let w = if a == 0 { 1.0 } else { near };
            t.push(ov + i, x + a * q + i, w * rng.sym());
            for b in 0..a {
                t.push(x + a * q + i, x + b * q + i, near * 0.1 * rng.sym());
            }
        }
    }
    for k in 0..axes {
        t.push(x + k, x + k, 1e-4 + rng.next());
        t.push(u + k, u + k, 1e-4 * (1.0 + rng.next()));
        t.push(u + k, x + k, -1e-4);
        let sigma = if rng.next() < 0.5 { 1e-10 } else { 1e8 };
        t.push(s + k, s + k, sigma);
        t.push(lam + k, lam + k, 0.0);
        t.push(y + k, y + k, 0.0);
    }
    t.push(t_var, t_var, 1e-9);
    for a in 0..3 {
        for i in 0..q {
            let row = a * q + i;
            for j in 0..q {
                t.push(lam + row, x + a * q + j, 20.0 * rng.sym());
            }
            t.push(lam + row, u + row, -3.0);
            t.push(lam + row, t_var, rng.sym());
            t.push(y + row, u + row, 1.5);
            t.push(y + row, x + row, -1.5);
            t.push(y + row, s + row, -1.0);
        }
    }
    t
}

/// Largest componentwise backward error `|b − A x|_i / (|A| |x| + |b|)_i`: a wrong entry of the
/// factors shows in its own rows even when the matrix mixes 1e-10 and 1e8.
fn componentwise_error(m: &DMatrix<f64>, x: &[f64], b: &[f64]) -> f64 {
    let xv = DVector::from_column_slice(x);
    let r = m * &xv - DVector::from_column_slice(b);
    let scale = m.abs() * xv.abs() + DVector::from_column_slice(b).abs();
    (0..b.len())
        .map(|i| r[i].abs() / scale[i].max(f64::MIN_POSITIVE))
        .fold(0.0, f64::max)
}

/// The matrix of `t` in the order `hsl::analyse` chooses, and that order (the position of each
/// variable).
fn analysed(t: &Triplets) -> (hsl::sparse::UpperCsc, Vec<usize>) {
    let rows: Vec<usize> = t.irn.iter().map(|&r| r as usize - 1).collect();
    let cols: Vec<usize> = t.icn.iter().map(|&c| c as usize - 1).collect();
    let mut ikeep = vec![0; 3 * t.n];
    hsl::analyse(t.n, &t.irn, &t.icn, &mut ikeep, false).expect("analysis");
    let iperm: Vec<usize> = ikeep[..t.n].iter().map(|&p| p as usize - 1).collect();
    let a = hsl::sparse::UpperCsc::from_triplets(t.n, &iperm, &rows, &cols, Some(&t.val));
    (a, iperm)
}

/// Solves `m x = b` with multifrontal factors of `m` permuted by `iperm` (position of each
/// variable), and gives the componentwise backward error of `x`.
fn multifrontal_error(
    f: &hsl::multifrontal::Factors,
    iperm: &[usize],
    m: &DMatrix<f64>,
    b: &[f64],
) -> f64 {
    let mut xp = vec![0.0; b.len()];
    for (i, &p) in iperm.iter().enumerate() {
        xp[p] = b[i];
    }
    assert!(hsl::multifrontal::solve(
        f.fronts, &f.ints, &f.reals, &mut xp
    ));
    let x: Vec<f64> = iperm.iter().map(|&p| xp[p]).collect();
    componentwise_error(m, &x, b)
}

#[test]
fn pseudospectral_kkt_matrices_defer_updates_and_keep_the_exact_inertia() {
    use hsl::multifrontal::{self, Supernodes};
    use hsl::sparse;
    let mut rng = Rng(0x5eed_0fc0_ffee);
    let (mut deferred, mut delayed, mut checked) = (0, 0, 0);
    for case in 0..12 {
        let q = 4 + case % 6;
        let t = collocation_kkt(&mut rng, q, true);
        let mat = t.dense();
        let (neg, zero, _) = eigen_inertia(&mat, 1e-13);
        assert_eq!(
            zero, 0,
            "case {case}: the generator makes nonsingular matrices"
        );
        // Through the MA27 interface, as Ipopt calls it: at its ma27_pivtol (1e-8) the
        // unpivoted attempt keeps any growth and a solve is accurate after Ipopt's refinement
        // (`hsl::UNBOUNDED_GROWTH_UP_TO`); at 1e-6, where Ipopt goes when refinement fails, one
        // solve is.
        for u in [1e-8, 1e-6] {
            let (an, f) = factor_at(&t, u, case);
            assert_eq!(
                f.info[14] as usize, neg,
                "case {case}, u {u}: negative eigenvalues"
            );
            let b: Vec<f64> = (0..t.n).map(|_| rng.sym()).collect();
            let mut x_sol = b.clone();
            solve(&f, &an, &mut x_sol);
            let good = |x: &[f64]| componentwise_error(&mat, x, &b) < 1e-10;
            if u == 1e-8 {
                refine(&f, &an, &mat, &b, &mut x_sol, good);
            }
            let r = componentwise_error(&mat, &x_sol, &b);
            assert!(r < 1e-10, "case {case}, u {u}: backward error {r:e}");
        }
        // The multifrontal path alone, which defers the updates.
        let (a, iperm) = analysed(&t);
        let sym = sparse::symbolic(&a);
        // Every front that may be deferred is (these fronts are small), none is, the default.
        for defer_min_rows in [Some(0), Some(usize::MAX), None] {
            for u in [1e-4, 1e-2] {
                let tol = vec![1e-14; t.n];
                let mut ws = multifrontal::Workspace::default();
                ws.defer_min_rows = defer_min_rows;
                let lower = multifrontal::Lower::of(&a);
                multifrontal::factor_in(&a, &lower, &Supernodes::relaxed(&sym), &tol, u, &mut ws)
                    .unwrap_or_else(|r| panic!("case {case}: singular after {r} pivots"));
                let f = ws.factors();
                assert_eq!(f.negative, neg, "case {case}, u {u}, {defer_min_rows:?}");
                if defer_min_rows == Some(0) {
                    deferred += f.deferred;
                } else if defer_min_rows == Some(usize::MAX) {
                    assert_eq!(f.deferred, 0);
                }
                delayed += f.delayed;
                let b: Vec<f64> = (0..t.n).map(|i| (i % 7) as f64 - 3.0).collect();
                let r = multifrontal_error(f, &iperm, &mat, &b);
                assert!(
                    r < 1e-10,
                    "case {case}, u {u}, {defer_min_rows:?}: backward error {r:e}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 72);
    assert!(deferred > 0, "no front was deferred");
    assert!(
        delayed > 0,
        "no pivot was delayed: the tiny and huge barriers should need some"
    );
}

/// Where the axes are coupled in structure only (`collocation_kkt` with `coupled` false), the
/// deferred children's columns are nonzero on one axis's rows each, and their parents subtract
/// the updates axis by axis (`Factors::grouped`). Grouped or as one dense product (share 0),
/// coupled or not, the inertia must be the eigenvalues' (nalgebra's) and the solutions backward
/// stable.
#[test]
fn updates_grouped_by_their_nonzero_rows_give_the_exact_inertia() {
    use hsl::multifrontal::{self, Supernodes};
    use hsl::sparse;
    let mut rng = Rng(0x0a11_5eed_0b57);
    let (mut grouped, mut checked) = (0, 0);
    for case in 0..8 {
        let q = 6 + case % 4;
        for coupled in [false, true] {
            let t = collocation_kkt(&mut rng, q, coupled);
            let mat = t.dense();
            let (neg, zero, _) = eigen_inertia(&mat, 1e-13);
            if zero > 0 {
                // A near-singular draw (the decoupled rows leave less to lean on): its inertia
                // is not a fair test of any factorization.
                continue;
            }
            checked += 1;
            let (a, iperm) = analysed(&t);
            let sym = sparse::symbolic(&a);
            let lower = multifrontal::Lower::of(&a);
            let tol = vec![1e-14; t.n];
            for share in [None, Some(0.0)] {
                let mut ws = multifrontal::Workspace::default();
                ws.defer_min_rows = Some(0);
                ws.grouped_max_share = share;
                let sn = Supernodes::relaxed(&sym);
                multifrontal::factor_in(&a, &lower, &sn, &tol, 1e-2, &mut ws)
                    .unwrap_or_else(|r| panic!("case {case}: singular after {r} pivots"));
                let f = ws.factors();
                let what = format!("case {case}, coupled {coupled}, share {share:?}");
                assert_eq!(f.negative, neg, "{what}");
                assert!(f.deferred > 0, "{what}: nothing deferred");
                if share.is_some() {
                    assert_eq!(f.grouped, 0, "{what}");
                } else if !coupled {
                    grouped += f.grouped;
                }
                let b: Vec<f64> = (0..t.n).map(|i| (i % 5) as f64 - 2.0).collect();
                let r = multifrontal_error(f, &iperm, &mat, &b);
                assert!(r < 1e-10, "{what}: backward error {r:e}");
            }
        }
    }
    assert!(checked >= 12, "only {checked} of 16 draws were nonsingular");
    assert!(grouped > 0, "no parent grouped its deferred updates");
}
