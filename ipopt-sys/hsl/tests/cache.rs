//! The per-thread pattern cache behind the entry points: repeated analyses of one pattern are
//! answered from it (and agree with a fresh analysis), a changed pattern gets its own analysis
//! and plan, and factorizations through the cached plan and work arrays give exactly what the
//! uncached [`hsl::factorize`] gives, with the inertia and solution of a dense computation
//! (nalgebra) whichever path (unpivoted or pivoted) each matrix takes, in any sequence.
//!
//! Every test runs its calls on a fresh thread, so that the cache (and the counters) start empty
//! and other tests cannot disturb them.

mod common;
use common::Rng;
use hsl::counters::{current, current_reuse};
use hsl::{ma27ad_, ma27bd_, ma27cd_, ma27id_, CNTL_LEN, ICNTL_LEN, INFO_LEN};
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A symmetric matrix as 1-based triplets (one triangle, duplicates summed).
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
    /// The same pattern with other values.
    fn with_values(&self, val: Vec<f64>) -> Self {
        assert_eq!(val.len(), self.val.len());
        Self {
            val,
            ..self.clone()
        }
    }
}

/// What `ma27ad_` returned.
#[derive(Clone, Debug, PartialEq)]
struct Analysed {
    ikeep: Vec<i32>,
    nsteps: i32,
    info: [i32; INFO_LEN],
    ops: f64,
}

fn controls() -> ([i32; ICNTL_LEN], [f64; CNTL_LEN]) {
    let mut icntl = [0; ICNTL_LEN];
    let mut cntl = [0.0; CNTL_LEN];
    // SAFETY: arrays of MA27's lengths.
    unsafe { ma27id_(icntl.as_mut_ptr(), cntl.as_mut_ptr()) };
    cntl[0] = 1e-8; // Ipopt's ma27_pivtol
    (icntl, cntl)
}

/// `ma27ad_` as Ipopt calls it (`IFLAG = 0`), or with the order `given` (`IFLAG = 1`).
fn analyse(t: &Triplets, given: Option<&[i32]>) -> Analysed {
    let (n, nz) = (t.n as i32, t.val.len() as i32);
    let (icntl, cntl) = controls();
    let liw = 2 * (2 * nz + 3 * n + 1);
    let mut iw = vec![0; liw as usize];
    let mut ikeep = vec![0; 3 * t.n];
    if let Some(g) = given {
        ikeep[..t.n].copy_from_slice(g);
    }
    let mut iw1 = vec![0; 2 * t.n];
    let (mut nsteps, iflag) = (0, i32::from(given.is_some()));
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
        ikeep,
        nsteps,
        info,
        ops,
    }
}

/// What `ma27bd_` (grown on -3/-4 as Ipopt does) and one `ma27cd_` gave.
#[derive(Debug)]
struct Solved {
    info: [i32; INFO_LEN],
    /// The factors: `A` and `IW` as `ma27bd_` left them.
    a: Vec<f64>,
    iw: Vec<i32>,
    x: Vec<f64>,
}

fn factor_and_solve(t: &Triplets, an: &Analysed, b: &[f64]) -> Solved {
    let (n, nz) = (t.n as i32, t.val.len() as i32);
    let (icntl, cntl) = controls();
    let mut la = t.val.len().max(an.info[4] as usize);
    let mut liw = an.info[5] as usize;
    for _ in 0..10 {
        let mut a = vec![0.0; la];
        a[..t.val.len()].copy_from_slice(&t.val);
        let mut iw = vec![0; liw];
        let (la_i, liw_i) = (la as i32, liw as i32);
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
                &la_i,
                iw.as_mut_ptr(),
                &liw_i,
                an.ikeep.as_ptr(),
                &an.nsteps,
                &mut maxfrt,
                iw1.as_mut_ptr(),
                icntl.as_ptr(),
                cntl.as_ptr(),
                info.as_mut_ptr(),
            )
        };
        match info[0] {
            -3 => liw = 2 * info[1] as usize,
            -4 => la = 2 * info[1] as usize,
            _ => {
                let mut x = b.to_vec();
                let mut w = vec![0.0; maxfrt as usize];
                let mut iw1 = vec![0; an.nsteps.max(1) as usize];
                // SAFETY: every array has the length MA27CD documents.
                unsafe {
                    ma27cd_(
                        &n,
                        a.as_ptr(),
                        &la_i,
                        iw.as_ptr(),
                        &liw_i,
                        w.as_mut_ptr(),
                        &maxfrt,
                        x.as_mut_ptr(),
                        iw1.as_mut_ptr(),
                        &an.nsteps,
                        icntl.as_ptr(),
                        cntl.as_ptr(),
                    )
                };
                return Solved { info, a, iw, x };
            }
        }
    }
    panic!("no convergence of the workspace protocol");
}

/// Negative eigenvalues and the solution of `m x = b`, by nalgebra (eigenvalues, LU).
fn dense_reference(m: &DMatrix<f64>, b: &[f64]) -> (usize, Vec<f64>) {
    let e = SymmetricEigen::new(m.clone()).eigenvalues;
    let big = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(
        e.iter().all(|v| v.abs() > 1e-9 * big),
        "the test matrix must be clearly nonsingular: {e}"
    );
    let neg = e.iter().filter(|v| **v < 0.0).count();
    let x = m
        .clone()
        .lu()
        .solve(&DVector::from_column_slice(b))
        .expect("nonsingular");
    (neg, x.iter().copied().collect())
}

fn assert_matches_dense(t: &Triplets, s: &Solved, b: &[f64], what: &str) {
    let (neg, x) = dense_reference(&t.dense(), b);
    assert_eq!(s.info[0], 0, "{what}: INFO {:?}", &s.info[..2]);
    assert_eq!(s.info[14] as usize, neg, "{what}: negative eigenvalues");
    let scale = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    for (i, (got, want)) in s.x.iter().zip(&x).enumerate() {
        assert!(
            (got - want).abs() <= 1e-9 * scale,
            "{what}: x[{i}] = {got}, dense {want}"
        );
    }
}

/// The pattern of a KKT matrix `[[H, Jᵀ], [J, −δ I]]`: `H` (n × n) tridiagonal, `J` (m × n)
/// with the entries (r, r), (r, r + 1) and a few random ones, every diagonal entry present.
fn kkt_pattern(rng: &mut Rng, n: usize, m: usize) -> Triplets {
    let mut t = Triplets::new(n + m);
    for i in 0..n {
        t.push(i, i, 0.0);
        if i > 0 {
            t.push(i, i - 1, 0.0);
        }
    }
    for r in 0..m {
        t.push(n + r, r, 0.0);
        t.push(n + r, (r + 1) % n, 0.0);
        for j in 0..n {
            if j != r && j != (r + 1) % n && rng.next() < 0.15 {
                t.push(n + r, j, 0.0);
            }
        }
        t.push(n + r, n + r, 0.0);
    }
    t
}

/// Values on `kkt_pattern(n, m)`, drawn until the matrix is clearly nonsingular:
/// `needs_pivots` false gives a quasi-definite matrix (`H` diagonally dominant positive,
/// `δ = 1`), whose unpivoted LDLᵀ exists in any order with small multipliers; true gives a zero
/// diagonal (`H` with only its off-diagonal, `δ = 0`), whose first pivot in any order is zero,
/// so the pivoted path must run.
fn kkt_values(rng: &mut Rng, t: &Triplets, n: usize, needs_pivots: bool) -> Triplets {
    loop {
        let val = (0..t.val.len())
            .map(|k| {
                let (i, j) = (t.irn[k] as usize - 1, t.icn[k] as usize - 1);
                match (i < n, j < n, i == j, needs_pivots) {
                    (true, true, true, false) => 4.0 + rng.next(),
                    (true, true, false, false) => 0.5 * rng.sym(),
                    (true, true, true, true) => 0.0,
                    (true, true, false, true) => 1.0 + rng.next(),
                    (false, false, _, false) => -1.0,
                    (false, false, _, true) => 0.0,
                    // J: a dominant (r, r) entry keeps it of full rank.
                    _ if i - n == j => 3.0 + rng.next(),
                    _ => rng.sym(),
                }
            })
            .collect();
        let m = t.with_values(val);
        let e = SymmetricEigen::new(m.dense()).eigenvalues;
        let (lo, hi) = e.iter().fold((f64::INFINITY, 0.0f64), |(l, h), v| {
            (l.min(v.abs()), h.max(v.abs()))
        });
        if lo > 1e-6 * hi {
            return m;
        }
    }
}

fn rhs(n: usize) -> Vec<f64> {
    (0..n).map(|i| ((i * 7) % 5) as f64 - 2.0).collect()
}

#[test]
fn a_repeated_pattern_is_analysed_once_and_a_changed_one_again() {
    std::thread::spawn(|| {
        let mut rng = Rng(0x1234_5678);
        let p1 = kkt_pattern(&mut rng, 12, 5);
        // Same order and number of entries, one column index moved: a different pattern.
        let mut p2 = p1.clone();
        let k = p2.irn.len() - 2;
        p2.icn[k] = if p2.icn[k] == 1 { 2 } else { 1 };
        assert_ne!(p1.icn, p2.icn);
        let fresh = |t: &Triplets| {
            let mut ikeep = vec![0; 3 * t.n];
            let (an, _) = hsl::analyse(t.n, &t.irn, &t.icn, &mut ikeep, false).unwrap();
            (ikeep, an)
        };

        let r0 = current_reuse();
        let first = analyse(&p1, None);
        assert_eq!(current_reuse().since(&r0).analyses_reused, 0, "first sight");
        let again = analyse(&p1, None);
        assert_eq!(current_reuse().since(&r0).analyses_reused, 1, "a hit");
        assert_eq!(again, first, "a hit returns what the analysis returned");
        let (ikeep, an) = fresh(&p1);
        assert_eq!(first.ikeep, ikeep, "the uncached analysis agrees");
        assert_eq!(
            (first.info[4], first.info[5]),
            (an.la as i32, an.liw as i32)
        );

        let other = analyse(&p2, None);
        assert_eq!(
            current_reuse().since(&r0).analyses_reused,
            1,
            "a new pattern"
        );
        assert_eq!(other.ikeep, fresh(&p2).0);
        // Back to the first pattern: still remembered; a given order is a different input.
        assert_eq!(analyse(&p1, None), first);
        assert_eq!(current_reuse().since(&r0).analyses_reused, 2);
        let reversed: Vec<i32> = (1..=p1.n as i32).rev().collect();
        let given = analyse(&p1, Some(&reversed));
        assert_eq!(
            current_reuse().since(&r0).analyses_reused,
            2,
            "IFLAG = 1: new"
        );
        let mut ikeep = vec![0; 3 * p1.n];
        ikeep[..p1.n].copy_from_slice(&reversed);
        hsl::analyse(p1.n, &p1.irn, &p1.icn, &mut ikeep, true).unwrap();
        assert_eq!(given.ikeep, ikeep);
        assert_eq!(analyse(&p1, Some(&reversed)), given);
        assert_eq!(current_reuse().since(&r0).analyses_reused, 3);
        // More patterns than the cache holds: the oldest is analysed again, correctly.
        let r1 = current_reuse();
        let mut extra = Vec::new();
        for s in 0..hsl::cache::CAPACITY as u64 {
            let p = kkt_pattern(&mut Rng(99 + s), 9, 4);
            extra.push(analyse(&p, None));
        }
        assert_eq!(current_reuse().since(&r1).analyses_reused, 0);
        assert_eq!(analyse(&p1, None), first);
        assert_eq!(current_reuse().since(&r1).analyses_reused, 0, "evicted");
        assert_eq!(current().analyses, 11, "every call counts as an analysis");
    })
    .join()
    .unwrap();
}

#[test]
fn cached_factorizations_equal_uncached_ones_bit_for_bit() {
    std::thread::spawn(|| {
        let mut rng = Rng(0xabcdef);
        let (n, m) = (16, 7);
        let pattern = kkt_pattern(&mut rng, n, m);
        let an = analyse(&pattern, None);
        let b = rhs(n + m);
        for step in 0..12 {
            let t = kkt_values(&mut rng, &pattern, n, step % 3 == 1);
            let s = factor_and_solve(&t, &an, &b);
            // The uncached factorization (a fresh plan and fresh work arrays) with the same
            // storage.
            let mut a = vec![0.0; s.a.len()];
            a[..t.val.len()].copy_from_slice(&t.val);
            let mut iw = vec![0; s.iw.len()];
            let f = hsl::factorize(t.n, &t.irn, &t.icn, &mut a, &mut iw, &an.ikeep, 1e-8, 0.0)
                .expect("factorization");
            assert_eq!(f.negative, s.info[14] as usize, "step {step}");
            assert_eq!(
                a[..f.la_used],
                s.a[..f.la_used],
                "step {step}: the real factors"
            );
            assert_eq!(
                iw[..f.liw_used],
                s.iw[..f.liw_used],
                "step {step}: the integer part"
            );
            let mut x = b.clone();
            let mut work = vec![0.0; t.n];
            assert!(hsl::solve(&a, &iw, &mut x, &mut work));
            assert_eq!(x, s.x, "step {step}: the solution");
            assert_matches_dense(&t, &s, &b, &format!("step {step}"));
        }
    })
    .join()
    .unwrap();
}

#[test]
fn pivoted_and_unpivoted_matrices_of_one_pattern_alternate_correctly() {
    // A matrix that needs pivots after one that did not, and the reverse, on one cached plan:
    // each takes its own path and has the dense inertia and solution.
    std::thread::spawn(|| {
        let mut rng = Rng(0x5151);
        let (n, m) = (20, 9);
        let pattern = kkt_pattern(&mut rng, n, m);
        let an = analyse(&pattern, None);
        let b = rhs(n + m);
        let kinds = [false, true, true, false, true, false, false, true];
        for (step, &needs) in kinds.iter().enumerate() {
            let before = current();
            let t = kkt_values(&mut rng, &pattern, n, needs);
            let s = factor_and_solve(&t, &an, &b);
            let d = current().since(&before);
            let what = format!("step {step} (needs pivots: {needs})");
            assert_eq!(d.pivoted > 0, needs, "{what}: {d:?}");
            assert_eq!(s.iw[0], if needs { 3 } else { 1 }, "{what}: layout");
            assert_matches_dense(&t, &s, &b, &what);
        }
    })
    .join()
    .unwrap();
}

#[test]
fn patterns_that_change_between_factorizations_get_their_own_plans() {
    // Same order and number of entries but other positions, or the same pattern in another
    // pivot order: interleaved, on one thread and on several at once.
    let run = |seed: u64| {
        let mut rng = Rng(seed);
        let (n, m) = (14, 6);
        let p1 = kkt_pattern(&mut rng, n, m);
        let mut p2 = p1.clone();
        // Move one J entry (keeps NZ and N): a different pattern.
        let k = p2.irn.iter().rposition(|&r| r as usize > n).unwrap() - 1;
        let col = (p2.icn[k] as usize % n) + 1;
        p2.icn[k] = col as i32;
        let a1 = analyse(&p1, None);
        let a2 = analyse(&p2, None);
        let reversed: Vec<i32> = (1..=p1.n as i32).rev().collect();
        let a3 = analyse(&p1, Some(&reversed));
        let b = rhs(n + m);
        for step in 0..9 {
            let needs = step % 2 == 0;
            let (p, an) = match step % 3 {
                0 => (&p1, &a1),
                1 => (&p2, &a2),
                _ => (&p1, &a3),
            };
            let t = kkt_values(&mut rng, p, n, needs);
            let s = factor_and_solve(&t, an, &b);
            assert_matches_dense(&t, &s, &b, &format!("seed {seed}, step {step}"));
        }
    };
    run(7);
    let threads: Vec<_> = (0..4)
        .map(|i| std::thread::spawn(move || (0..20).for_each(|r| run(100 * i + r))))
        .collect();
    for t in threads {
        t.join().unwrap();
    }
}
