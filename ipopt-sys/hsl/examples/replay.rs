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
//! bit for bit). Last, the unpivoted attempt alone with each of its two kernels (supernodal and
//! up-looking, whichever `ma27bd_` would pick), per successful and per failed call (the fastest
//! of the `K` passes of each call), and how far apart their factors are, beside the pivoted
//! path's fastest pass on the same two sets of calls (whether the attempt pays where `ma27bd_`
//! does not run it first depends on that pair). `--inertia OUT` writes
//! the negative-eigenvalue count of every call, one per line, to compare two builds.

use hsl::multifrontal::{self, Supernodes};
use hsl::record::Call;
use hsl::sparse::{self, UpperCsc};
use hsl::supernodal;
use std::time::Instant;

/// The unpivoted kernels the replay times.
#[derive(Clone, Copy)]
enum Kernel {
    Supernodal,
    UpLooking,
    RowReach,
}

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
    /// The elimination tree and the fundamental supernodes of the unpivoted kernels.
    sym: sparse::Symbolic,
    blocks: supernodal::Blocks,
    /// Each row's reach, for the up-looking kernel without the tree walk.
    reach: sparse::RowReach,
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
        let blocks = supernodal::Blocks::of(&mat, &sym, &lower);
        let reach = sparse::RowReach::of(&mat, &sym)?;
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
            sym,
            blocks,
            reach,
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
    let mut b = vec![0.0; n];
    a.product_into(&want, &mut b, false);
    let mut x = b.clone();
    if !multifrontal::solve(f.fronts, &f.ints, &f.reals, &mut x) {
        return f64::INFINITY;
    }
    let mut ax = vec![0.0; n];
    a.product_into(&x, &mut ax, false);
    let mut scale = vec![0.0; n];
    a.product_into(&x, &mut scale, true);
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
            "pattern {k}: n {}, nnz(L) {nnz}, longest column of L {longest}, sum of squared column counts {squares:.3e}, {} fundamental supernodes, the widest of {} columns",
            p.mat.n,
            p.blocks.count(),
            p.blocks.widest()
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
    // The fastest pass of each call too, to set beside the unpivoted attempt's below.
    let mut pivoted_fastest = Vec::with_capacity(calls.len());
    for (c, &k) in calls.iter().zip(&which) {
        let p = &mut patterns[k];
        let tol = p.load(c);
        let u = c.u.clamp(hsl::MIN_PIVOTED_THRESHOLD, 0.5);
        let mut fastest = f64::INFINITY;
        for pass in 0..=repeat {
            let started = Instant::now();
            let ok = multifrontal::factor_in(&p.mat, &p.lower, &p.sn, &tol, u, &mut ws).is_ok();
            let elapsed = started.elapsed().as_secs_f64();
            if pass > 0 || repeat == 0 {
                fastest = fastest.min(elapsed);
            }
            if pass > 0 {
                seconds += elapsed;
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
        pivoted_fastest.push(fastest);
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

    // The unpivoted attempt alone, by kernel (the supernodal one `ma27bd_` runs, and the
    // up-looking one of `sparse` as a reference), split by outcome, with where the failed ones
    // stopped and how far the two kernels' factors are apart.
    let mut up_scratch = sparse::Scratch::default();
    let mut sn_scratch = supernodal::Scratch::default();
    let (mut ok_n, mut bad_n, mut stop) = (0usize, 0usize, 0.0);
    let (mut up_ok, mut up_bad, mut sn_ok, mut sn_bad) = (0.0, 0.0, 0.0, 0.0);
    let (mut apart, mut disagree) = (0.0f64, 0usize);
    let (mut rows_y, mut rr_ok, mut rr_bad, mut rows_differ) = (Vec::new(), 0.0, 0.0, 0usize);
    let (mut piv_ok, mut piv_bad) = (0.0, 0.0);
    for ((c, &k), &piv) in calls.iter().zip(&which).zip(&pivoted_fastest) {
        let p = &mut patterns[k];
        let tol = p.load(c);
        let (sym, blocks) = (&p.sym, &p.blocks);
        let n = p.mat.n;
        let max_l = hsl::unpivoted_growth_limit(c.u);
        let reach = &p.reach;
        let mut run = |kernel: Kernel| {
            let (mut d, mut colptr) = (vec![0.0; n], vec![0i32; n + 1]);
            let (mut li, mut lx) = (vec![0i32; sym.nnz], vec![0.0; sym.nnz]);
            // The fastest of the passes: this machine's noise only ever adds time.
            let (mut result, mut seconds) = (Ok(0), f64::INFINITY);
            for pass in 0..=repeat {
                let started = Instant::now();
                result = match kernel {
                    Kernel::Supernodal => supernodal::factor_in(
                        &p.mat,
                        blocks,
                        &tol,
                        max_l,
                        &mut d,
                        &mut colptr,
                        &mut li,
                        &mut lx,
                        &mut sn_scratch,
                    ),
                    Kernel::UpLooking => sparse::factor_in(
                        &p.mat,
                        sym,
                        &tol,
                        max_l,
                        &mut d,
                        &mut colptr,
                        &mut li,
                        &mut lx,
                        &mut up_scratch,
                    ),
                    Kernel::RowReach => sparse::factor_rows(
                        &p.mat,
                        reach,
                        &tol,
                        max_l,
                        &mut d,
                        &mut colptr,
                        &mut li,
                        &mut lx,
                        &mut rows_y,
                    ),
                };
                if pass > 0 || repeat == 0 {
                    seconds = seconds.min(started.elapsed().as_secs_f64());
                }
            }
            (result, seconds, d, li, lx)
        };
        let (r_up, s_up, d_up, li_up, lx_up) = run(Kernel::UpLooking);
        let (r_sn, s_sn, d_sn, li_sn, lx_sn) = run(Kernel::Supernodal);
        let (r_rr, s_rr, d_rr, li_rr, lx_rr) = run(Kernel::RowReach);
        disagree += usize::from(r_up.is_ok() != r_sn.is_ok());
        // The row-reach kernel does the up-looking one's operations: the same outcome and, on
        // success, the same bits.
        let same = r_up == r_rr
            && (r_up.is_err()
                || (li_up == li_rr
                    && d_up
                        .iter()
                        .chain(&lx_up)
                        .map(|v| v.to_bits())
                        .eq(d_rr.iter().chain(&lx_rr).map(|v| v.to_bits()))));
        rows_differ += usize::from(!same);
        match r_up {
            Ok(_) => {
                ok_n += 1;
                piv_ok += piv;
                up_ok += s_up;
                sn_ok += s_sn;
                rr_ok += s_rr;
                if r_sn.is_ok() {
                    if li_up != li_sn {
                        apart = f64::INFINITY;
                    }
                    for (x, y) in d_up.iter().chain(&lx_up).zip(d_sn.iter().chain(&lx_sn)) {
                        apart = apart.max((x - y).abs() / x.abs().max(1.0));
                    }
                }
            }
            Err(sparse::Breakdown::Pivot(at) | sparse::Breakdown::Growth(at)) => {
                bad_n += 1;
                piv_bad += piv;
                up_bad += s_up;
                sn_bad += s_sn;
                rr_bad += s_rr;
                stop += at as f64 / n as f64;
            }
        }
    }
    let us = |s: f64, n: usize| s / n.max(1) as f64 * 1e6;
    println!(
        "unpivoted alone (fastest pass of each call):  supernodal {:.1} us per success ({ok_n}), {:.1} us per failure ({bad_n}); up-looking {:.1} and {:.1} us, stopping at {:.0} % of the order on average; outcomes differ on {disagree}, factors apart by up to {apart:.1e} (relative)",
        us(sn_ok, ok_n),
        us(sn_bad, bad_n),
        us(up_ok, ok_n),
        us(up_bad, bad_n),
        100.0 * stop / bad_n.max(1) as f64,
    );
    println!(
        "up-looking with each row's reach worked out once: {:.1} us per success, {:.1} us per failure; {rows_differ} calls differ from the up-looking kernel in outcome or bits",
        us(rr_ok, ok_n),
        us(rr_bad, bad_n),
    );
    // Whether running the attempt first pays depends on what the pivoted path costs on the calls
    // the attempt would factor: where it factors, few pivots are delayed.
    println!(
        "pivoted alone on the same calls (fastest pass): {:.1} us per call the unpivoted attempt factors, {:.1} us per call it does not",
        us(piv_ok, ok_n),
        us(piv_bad, bad_n),
    );
    if let Some(out) = inertia_out {
        let text: String = negative.iter().map(|v| format!("{v}\n")).collect();
        std::fs::write(out, text)?;
    }
    Ok(())
}
