//! Replays recorded `ma27bd_` calls outside Ipopt, to time and check the factorization on the
//! matrices a real solve sent.
//!
//! Record: `UAVTRAJ_KKT_RECORD=kkt.bin uavtraj solve scenarios/lab.toml --nodes 64` (or any run
//! with the built-in linear solver; see [`hsl::record`]). Replay:
//!
//! ```text
//! cargo run --release -p hsl --example replay -- kkt.bin [--repeat K] [--inertia OUT]
//! ```
//!
//! For every call, in order, it factorizes the matrix as `ma27bd_` does (the unpivoted attempt,
//! then the pivoted path when it fails), and separately with the pivoted (multifrontal) path
//! alone. It prints the mean time per call of each (over `K` passes after a first, untimed one;
//! default 3), how many calls took which path, the pivoted path's delayed pivots, 2×2 pivots and
//! deferred fronts per call (and how many fronts took their deferred children's updates group
//! by group), and the largest componentwise backward error of a solve with the
//! pivoted factors, and a digest of the pivoted factors' bits (equal digests: the same factors,
//! bit for bit). `--inertia OUT` writes the negative-eigenvalue count of every call, one per
//! line, to compare two builds.

use hsl::multifrontal::{self, Supernodes};
use hsl::record::Call;
use hsl::sparse::{self, UpperCsc};
use std::time::Instant;

/// What only depends on a call's pattern and pivot order.
struct Pattern {
    irn: Vec<i32>,
    icn: Vec<i32>,
    order: Vec<i32>,
    plan: hsl::Plan,
    mat: UpperCsc,
    slots: Vec<usize>,
    lower: multifrontal::Lower,
    sn: Supernodes,
    /// Nonzeros of `L`, its longest column, and `Σ_j c_j²` (the simplicial path's
    /// multiply-adds, up to a factor) over its column counts `c_j`.
    shape: (usize, usize, f64),
}

impl Pattern {
    fn of(c: &Call) -> Option<Self> {
        let iperm: Vec<usize> = c.order.iter().map(|&p| p as usize - 1).collect();
        let rows: Vec<usize> = c.irn.iter().map(|&v| v as usize - 1).collect();
        let cols: Vec<usize> = c.icn.iter().map(|&v| v as usize - 1).collect();
        let (mat, slots) = UpperCsc::pattern_with_slots(c.n, &iperm, &rows, &cols);
        let sym = sparse::symbolic(&mat);
        let lower = multifrontal::Lower::of(&mat);
        // As `ma27bd_` keeps them: the rows below each front worked out once.
        let sn = Supernodes::relaxed(&sym).with_rows_below(&lower);
        Some(Self {
            irn: c.irn.clone(),
            icn: c.icn.clone(),
            order: c.order.clone(),
            plan: hsl::Plan::new(c.n, &c.irn, &c.icn, &c.order)?,
            lower,
            sn,
            shape: (
                sym.nnz,
                sym.counts.iter().copied().max().unwrap_or(0),
                sym.counts.iter().map(|&c| (c * c) as f64).sum(),
            ),
            mat,
            slots,
        })
    }

    fn matches(&self, c: &Call) -> bool {
        self.irn == c.irn && self.icn == c.icn && self.order == c.order
    }

    /// The permuted matrix with the call's values, and each index's zero-pivot tolerance as
    /// `ma27bd_` computes it.
    fn load(&mut self, c: &Call) -> Vec<f64> {
        self.mat.values.fill(0.0);
        for (&at, &v) in self.slots.iter().zip(&c.a) {
            self.mat.values[at] += v;
        }
        let mut tol = Vec::new();
        hsl::zero_pivot_tolerances(&self.mat, c.zero, &mut tol);
        tol
    }
}

/// Largest componentwise backward error `|b − A x|_i / (|A| |x| + |b|)_i` of a solve of
/// `A x = b` with the multifrontal factors.
fn backward_error(a: &UpperCsc, f: &multifrontal::Factors) -> f64 {
    let n = a.n;
    let want: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64 * 0.1).collect();
    let product = |x: &[f64], out: &mut [f64], abs: bool| {
        for k in 0..n {
            for p in a.colptr[k]..a.colptr[k + 1] {
                let (i, v) = (a.rows[p], if abs { a.values[p].abs() } else { a.values[p] });
                let (xk, xi) = if abs {
                    (x[k].abs(), x[i].abs())
                } else {
                    (x[k], x[i])
                };
                out[i] += v * xk;
                if i != k {
                    out[k] += v * xi;
                }
            }
        }
    };
    let mut b = vec![0.0; n];
    product(&want, &mut b, false);
    let mut x = b.clone();
    if !multifrontal::solve(f.fronts, &f.ints, &f.reals, &mut x) {
        return f64::INFINITY;
    }
    let mut ax = vec![0.0; n];
    product(&x, &mut ax, false);
    let mut scale = vec![0.0; n];
    product(&x, &mut scale, true);
    (0..n)
        .map(|i| (b[i] - ax[i]).abs() / (scale[i] + b[i].abs()).max(f64::MIN_POSITIVE))
        .fold(0.0, f64::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: replay FILE [--repeat K] [--inertia OUT]")?;
    let (mut repeat, mut inertia_out) = (3usize, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--repeat" => repeat = args.next().ok_or("--repeat K")?.parse()?,
            "--inertia" => inertia_out = Some(args.next().ok_or("--inertia OUT")?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let calls = hsl::record::read(std::path::Path::new(&path))?;
    if calls.is_empty() {
        return Err("the record holds no call".into());
    }
    let mut patterns: Vec<Pattern> = Vec::new();
    let mut which = Vec::with_capacity(calls.len());
    for c in &calls {
        let k = match patterns.iter().position(|p| p.matches(c)) {
            Some(k) => k,
            None => {
                patterns.push(Pattern::of(c).ok_or("a call has an invalid pivot order")?);
                patterns.len() - 1
            }
        };
        which.push(k);
    }
    let n_max = calls.iter().map(|c| c.n).max().unwrap_or(0);
    println!(
        "{} calls, {} patterns, n up to {n_max}",
        calls.len(),
        patterns.len()
    );
    for (k, p) in patterns.iter().enumerate() {
        let (nnz, longest, squares) = p.shape;
        println!(
            "pattern {k}: n {}, nnz(L) {nnz}, longest column of L {longest}, sum of squared column counts {squares:.3e}",
            p.mat.n
        );
    }

    // As ma27bd_ does it.
    let mut scratch = hsl::Scratch::default();
    let la = calls
        .iter()
        .map(|c| 8 * (c.a.len() + c.n * c.n / 4))
        .max()
        .unwrap_or(0);
    let mut a = vec![0.0; la.max(1 << 16)];
    let mut iw = vec![0i32; la.max(1 << 16)];
    // Calls by path, and how many of each path's calls were singular.
    let (mut unpivoted, mut pivoted) = (0usize, 0usize);
    let (mut failed, mut failed_pivoted) = (0usize, 0usize);
    let mut negative = Vec::with_capacity(calls.len());
    let mut seconds = 0.0;
    for pass in 0..=repeat {
        let started = Instant::now();
        for (c, &k) in calls.iter().zip(&which) {
            a[..c.a.len()].copy_from_slice(&c.a);
            let plan = &mut patterns[k].plan;
            let (result, trace) =
                hsl::factorize_planned(plan, &mut scratch, &mut a, &mut iw, c.u, c.zero);
            if pass == 0 {
                pivoted += usize::from(trace.pivoted);
                match result {
                    Ok(f) => {
                        unpivoted += usize::from(!trace.pivoted);
                        negative.push(f.negative as i64)
                    }
                    Err(_) => {
                        failed += 1;
                        failed_pivoted += usize::from(trace.pivoted);
                        negative.push(-1);
                    }
                }
            }
        }
        if pass > 0 {
            seconds += started.elapsed().as_secs_f64();
        }
    }
    let per_call = |s: f64| s / (repeat.max(1) * calls.len()) as f64 * 1e6;
    println!(
        "as ma27bd_:       {:9.1} us per call; {unpivoted} unpivoted, {pivoted} pivoted; {failed} \
         singular ({failed_pivoted} of them on the pivoted path)",
        per_call(seconds),
    );

    // The pivoted path alone.
    let mut ws = multifrontal::Workspace::default();
    let (mut delayed, mut two, mut deferred, mut grouped) = (0, 0, 0, 0);
    let (mut max_front, mut worst) = (0, 0.0f64);
    // A hash of the bits of every call's factors (FNV-1a's steps, a word at a time): equal
    // digests, bit-identical factors.
    let mut digest = 0xcbf2_9ce4_8422_2325u64;
    let mut seconds = 0.0;
    for (c, &k) in calls.iter().zip(&which) {
        let p = &mut patterns[k];
        let tol = p.load(c);
        let u = c.u.clamp(hsl::MIN_PIVOTED_THRESHOLD, 0.5);
        for pass in 0..=repeat {
            let started = Instant::now();
            let ok = multifrontal::factor_in(&p.mat, &p.lower, &p.sn, &tol, u, &mut ws).is_ok();
            if pass > 0 {
                seconds += started.elapsed().as_secs_f64();
            } else if ok {
                let f = ws.factors();
                delayed += f.delayed;
                two += f.two_by_two;
                deferred += f.deferred;
                grouped += f.grouped;
                max_front = max_front.max(f.max_front);
                worst = worst.max(backward_error(&p.mat, f));
                for v in &f.reals {
                    digest = (digest ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3);
                }
            }
        }
    }
    let mean = |v: usize| v as f64 / calls.len() as f64;
    println!(
        "pivoted alone:    {:9.1} us per call; per call {:.1} delayed, {:.1} 2x2, {:.1} deferred fronts, {:.1} grouped parents; largest front {max_front}; backward error up to {worst:.1e}; factors' digest {digest:016x}",
        per_call(seconds),
        mean(delayed),
        mean(two),
        mean(deferred),
        mean(grouped),
    );
    if let Some(out) = inertia_out {
        let text: String = negative.iter().map(|v| format!("{v}\n")).collect();
        std::fs::write(out, text)?;
    }
    Ok(())
}
