//! How accurate the unpivoted factorization is without its growth test, on recorded calls
//! (`hsl::UNBOUNDED_GROWTH_UP_TO`).
//!
//! ```text
//! cargo run --release -p hsl --example unpivoted_accuracy -- kkt.bin [EVERY]
//! ```
//!
//! For every `EVERY`-th call (default 10) of a record (`UAVTRAJ_KKT_RECORD`, see
//! [`hsl::record`]) it factorizes the matrix with the supernodal unpivoted kernel twice, with
//! the growth test `|L| ≤ 1e6` and without it, solves `A x = b` for a fixed `b` with the
//! second, and prints the normwise residual `‖Ax − b‖∞ / (‖A‖ ‖x‖ + ‖b‖)` (with the pivoted
//! multifrontal path's beside it), the componentwise backward error, the largest `|L|`, and
//! whether the negative pivots count the pivoted path's inertia.

use hsl::multifrontal::{self, Supernodes};
use hsl::sparse::{self, UpperCsc};
use hsl::supernodal;

fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// `‖A x − b‖∞ / (‖A‖ ‖x‖∞ + ‖b‖∞)`.
fn normwise(a: &UpperCsc, x: &[f64], b: &[f64]) -> f64 {
    let mut ax = vec![0.0; a.n];
    a.product_into(x, &mut ax, false);
    let r = ax
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
    r / (amax(&a.values) * amax(x) + amax(b))
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * q) as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: unpivoted_accuracy FILE [EVERY]")?;
    let every: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(10);
    let calls = hsl::record::read(std::path::Path::new(&path))?;
    let mut ws = multifrontal::Workspace::default();
    let mut scratch = supernodal::Scratch::default();
    let (mut tried, mut strict_ok, mut zero_pivot, mut same_inertia) = (0, 0, 0, 0);
    let (mut ours, mut pivoted, mut componentwise, mut largest) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for c in calls.iter().step_by(every.max(1)) {
        let n = c.n;
        let iperm: Vec<usize> = c.order.iter().map(|&p| p as usize - 1).collect();
        let rows: Vec<usize> = c.irn.iter().map(|&v| v as usize - 1).collect();
        let cols: Vec<usize> = c.icn.iter().map(|&v| v as usize - 1).collect();
        let (mut mat, slots) = UpperCsc::pattern_with_slots(n, &iperm, &rows, &cols);
        for (&at, &v) in slots.iter().zip(&c.a) {
            mat.values[at] += v;
        }
        let sym = sparse::symbolic(&mat);
        let lower = multifrontal::Lower::of(&mat);
        let blocks = supernodal::Blocks::of(&mat, &sym, &lower);
        let mut tol = Vec::new();
        hsl::zero_pivot_tolerances(&mat, c.zero, &mut tol);
        let (mut d, mut colptr) = (vec![0.0; n], vec![0i32; n + 1]);
        let (mut li, mut lx) = (vec![0i32; sym.nnz], vec![0.0; sym.nnz]);
        let mut run = |max_l: f64| {
            supernodal::factor_in(
                &mat,
                &blocks,
                &tol,
                max_l,
                &mut d,
                &mut colptr,
                &mut li,
                &mut lx,
                &mut scratch,
            )
        };
        tried += 1;
        strict_ok += usize::from(run(1e6).is_ok());
        let Ok(negative) = run(f64::INFINITY) else {
            zero_pivot += 1;
            continue;
        };
        let b: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64 * 0.1).collect();
        let mut x = b.clone();
        sparse::solve(&d, &colptr, &li, &lx, &mut x);
        ours.push(normwise(&mat, &x, &b));
        let (mut ax, mut scale) = (vec![0.0; n], vec![0.0; n]);
        mat.product_into(&x, &mut ax, false);
        mat.product_into(&x, &mut scale, true);
        componentwise.push(
            (0..n)
                .map(|i| (b[i] - ax[i]).abs() / (scale[i] + b[i].abs()))
                .fold(0.0, f64::max),
        );
        largest.push(amax(&lx));
        let sn = Supernodes::relaxed(&sym).with_rows_below(&lower);
        let u = c.u.clamp(hsl::MIN_PIVOTED_THRESHOLD, 0.5);
        if multifrontal::factor_in(&mat, &lower, &sn, &tol, u, &mut ws).is_ok() {
            let f = ws.factors();
            same_inertia += usize::from(f.negative == negative);
            let mut y = b.clone();
            if multifrontal::solve(f.fronts, &f.ints, &f.reals, &mut y) {
                pivoted.push(normwise(&mat, &y, &b));
            }
        }
    }
    let factored = tried - zero_pivot;
    println!(
        "{tried} calls: {strict_ok} pass the growth test |L| <= 1e6; without it {factored} factor ({zero_pivot} stop at a zero pivot), {same_inertia} of them with the pivoted path's inertia"
    );
    println!(
        "normwise residual without the test: median {:.1e}, max {:.1e} (pivoted path: median {:.1e}, max {:.1e})",
        quantile(&mut ours, 0.5),
        quantile(&mut ours, 1.0),
        quantile(&mut pivoted, 0.5),
        quantile(&mut pivoted, 1.0)
    );
    println!(
        "componentwise backward error: median {:.1e}, max {:.1e}; largest |L|: median {:.1e}, max {:.1e}",
        quantile(&mut componentwise, 0.5),
        quantile(&mut componentwise, 1.0),
        quantile(&mut largest, 0.5),
        quantile(&mut largest, 1.0)
    );
    Ok(())
}
