//! HS071 written as elements against the hand-coded `ipopt::test_problems::Hs071`: same optimum,
//! same iteration count, same derivatives; the limited-memory mode; the checker on both.

mod common;

use autodiff::{check_derivatives, hessian_options, CheckSettings, HessianMode};
use common::{hs071_elements, hs071_mixed};
use ipopt::test_problems::Hs071;
use ipopt::{Options, Problem, Solution, Solver, Start, Status};

fn options(mode: HessianMode) -> Options {
    let mut o = Options::new().with("tol", 1e-10);
    o.merge(&hessian_options(mode));
    o
}

fn solve(problem: &mut dyn Problem, mode: HessianMode) -> Solution {
    let solver = Solver::new(options(mode)).expect("valid options");
    solver
        .solve(problem, Start::Cold, None)
        .expect("solve runs")
}

fn assert_same_optimum(a: &Solution, b: &Solution) {
    assert_eq!(a.status, Status::SolveSucceeded);
    assert_eq!(b.status, Status::SolveSucceeded);
    assert!(
        (a.stats.objective - b.stats.objective).abs() < 1e-8,
        "{} vs {}",
        a.stats.objective,
        b.stats.objective
    );
    for (x, y) in a.iterate.x.iter().zip(&b.iterate.x) {
        assert!(
            (x - y).abs() < 1e-8,
            "{:?} vs {:?}",
            a.iterate.x,
            b.iterate.x
        );
    }
    for (x, y) in a.iterate.mult_g.iter().zip(&b.iterate.mult_g) {
        assert!(
            (x - y).abs() < 1e-8,
            "{:?} vs {:?}",
            a.iterate.mult_g,
            b.iterate.mult_g
        );
    }
}

#[test]
fn hs071_as_elements_matches_the_hand_coded_problem_iteration_for_iteration() {
    let hand = solve(&mut Hs071, HessianMode::Exact);
    let mut nlp = hs071_elements();
    let elem = solve(&mut nlp, HessianMode::Exact);
    let mut mixed_nlp = hs071_mixed();
    let mixed = solve(&mut mixed_nlp, HessianMode::Exact);
    println!(
        "HS071 iterations: hand-coded {}, elements {}, elements + linear terms {}",
        hand.stats.iterations, elem.stats.iterations, mixed.stats.iterations
    );
    assert_same_optimum(&hand, &elem);
    assert_same_optimum(&hand, &mixed);
    assert!((elem.stats.objective - Hs071::OPTIMUM).abs() < 1e-8);
    assert_eq!(elem.stats.iterations, hand.stats.iterations);
    assert_eq!(mixed.stats.iterations, hand.stats.iterations);
    assert!(hand.stats.iterations > 3);
    assert!(elem.stats.evaluations.hessian > 0);
}

#[test]
fn hs071_structures_match_the_hand_coded_layout() {
    let nlp = hs071_elements();
    let mut hr = vec![0; Hs071.hessian_nonzeros()];
    let mut hc = hr.clone();
    Hs071.hessian_structure(&mut hr, &mut hc);
    assert_eq!(nlp.hessian_structure(), (&hr[..], &hc[..]));
    let mut jr = vec![0; Hs071.jacobian_nonzeros()];
    let mut jc = jr.clone();
    Hs071.jacobian_structure(&mut jr, &mut jc);
    assert_eq!(nlp.jacobian_structure(), (&jr[..], &jc[..]));
}

#[test]
fn hs071_derivatives_equal_the_hand_coded_ones() {
    let mut nlp = hs071_elements();
    let mut hand = Hs071;
    let x = [1.3, 4.1, 3.7, 1.9];
    let lambda = [0.7, -1.3];
    let mut a = [vec![0.0; 4], vec![0.0; 2], vec![0.0; 8], vec![0.0; 10]];
    let mut b = a.clone();
    for (p, out) in [(&mut nlp as &mut dyn Problem, &mut a), (&mut hand, &mut b)] {
        out[0][0] = p.objective(&x, true).expect("f");
        p.constraints(&x, false, &mut out[1]).expect("g");
        p.jacobian_values(&x, false, &mut out[2]).expect("J");
        p.hessian_values(&x, false, 1.7, &lambda, true, &mut out[3])
            .expect("H");
        let mut grad = [0.0; 4];
        p.objective_gradient(&x, false, &mut grad).expect("grad");
        out[0][1..].copy_from_slice(&grad[1..]);
    }
    for (va, vb) in a.iter().zip(&b) {
        for (x, y) in va.iter().zip(vb) {
            assert!(
                (x - y).abs() <= 1e-13 * y.abs().max(1.0),
                "{va:?} vs {vb:?}"
            );
        }
    }
}

#[test]
fn limited_memory_mode_solves_hs071_without_any_hessian() {
    let mut nlp = hs071_elements();
    nlp.set_hessian_mode(HessianMode::LimitedMemory);
    assert_eq!(nlp.hessian_mode(), HessianMode::LimitedMemory);
    assert_eq!(Problem::hessian_nonzeros(&nlp), 0);
    // The structure of the exact mode is still available.
    assert_eq!(nlp.hessian_structure().0.len(), 10);
    let lm = solve(&mut nlp, HessianMode::LimitedMemory);
    let exact = solve(&mut Hs071, HessianMode::Exact);
    println!(
        "HS071 iterations: limited-memory {}, exact {}",
        lm.stats.iterations, exact.stats.iterations
    );
    assert_eq!(lm.status, Status::SolveSucceeded);
    assert!((lm.stats.objective - Hs071::OPTIMUM).abs() < 1e-7);
    // The quasi-Newton solve never asked for a Hessian (the exact one did).
    assert_eq!(lm.stats.evaluations.hessian, 0);
    assert!(exact.stats.evaluations.hessian > 0);
    // Without the option, Ipopt would ask for a Hessian the problem does not have.
    let err = Solver::new(Options::new())
        .expect("valid")
        .solve(&mut nlp, Start::Cold, None);
    assert!(
        err.is_err(),
        "exact-Hessian solve of a limited-memory Nlp must fail"
    );
}

#[test]
fn the_checker_passes_on_both_hs071s() {
    let x = [1.3, 4.1, 3.7, 1.9];
    let settings = CheckSettings::default();
    let mut nlp = hs071_elements();
    let ours = check_derivatives(&mut nlp, &x, &settings).expect("check runs");
    let hand = check_derivatives(&mut Hs071, &x, &settings).expect("check runs");
    println!("HS071 as elements:\n{ours}\nhand-coded HS071:\n{hand}");
    for report in [&ours, &hand] {
        assert!(report.passes(1e-6), "{report}");
        assert_eq!(report.blocks.len(), 3);
        assert_eq!(report.block("gradient").map(|b| b.entries_checked), Some(4));
        assert_eq!(report.block("jacobian").map(|b| b.entries_checked), Some(8));
        assert_eq!(report.block("hessian").map(|b| b.entries_checked), Some(10));
    }
    // In limited-memory mode there is no Hessian to check.
    nlp.set_hessian_mode(HessianMode::LimitedMemory);
    let lm = check_derivatives(&mut nlp, &x, &settings).expect("check runs");
    assert!(lm.block("hessian").is_none());
    assert!(lm.passes(1e-6));
}
