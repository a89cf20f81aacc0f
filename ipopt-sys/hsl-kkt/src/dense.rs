//! Dense Bunch–Kaufman `P L D Lᵀ Pᵀ` with 1×1 and 2×2 pivots (the fallback when the sparse
//! unpivoted factorization breaks down).
//!
//! Storage is LAPACK's `dsytf2` convention, lower triangle, column-major `a[i + j n]`; `ipiv[k]`
//! is `p + 1` for a 1×1 pivot at `k` after swapping rows/columns `k` and `p`, and `-(p + 1)` on
//! both `k` and `k + 1` for a 2×2 pivot after swapping `k + 1` and `p`. Interchanges touch only
//! the trailing submatrix; the solve applies them step by step.

/// `(1 + √17) / 8`: the Bunch–Kaufman constant that bounds element growth.
const ALPHA: f64 = 0.640_388_203_202_208_4;

/// Inertia of a successful factorization.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Inertia {
    /// Negative eigenvalues.
    pub negative: usize,
    /// 2×2 pivots used.
    pub two_by_two: usize,
}

/// Factorizes the `n × n` symmetric matrix whose lower triangle is in `a` (column-major). Fails
/// with the number of pivots found (the numerical rank so far) when every remaining entry of the
/// pivot column is `≤ tol[k]` in magnitude: the matrix is singular to working accuracy. `tol`
/// holds a zero tolerance per index and is permuted along with the interchanges.
pub fn factor(
    n: usize,
    a: &mut [f64],
    ipiv: &mut [i32],
    tol: &mut [f64],
) -> Result<Inertia, usize> {
    let at = |i: usize, j: usize| i + j * n;
    let mut inertia = Inertia {
        negative: 0,
        two_by_two: 0,
    };
    let mut k = 0;
    while k < n {
        let absakk = a[at(k, k)].abs();
        let (mut imax, mut colmax) = (k, 0.0f64);
        for i in k + 1..n {
            let v = a[at(i, k)].abs();
            if v > colmax || v.is_nan() {
                colmax = v;
                imax = i;
            }
        }
        if absakk.is_nan() || colmax.is_nan() {
            return Err(k);
        }
        if absakk.max(colmax) <= tol[k] {
            return Err(k);
        }
        let (kp, kstep) = if absakk >= ALPHA * colmax {
            (k, 1)
        } else {
            // Largest off-diagonal magnitude in row/column imax of the trailing matrix.
            let mut rowmax = 0.0f64;
            for j in k..imax {
                rowmax = rowmax.max(a[at(imax, j)].abs());
            }
            for i in imax + 1..n {
                rowmax = rowmax.max(a[at(i, imax)].abs());
            }
            if absakk >= ALPHA * colmax * (colmax / rowmax) {
                (k, 1)
            } else if a[at(imax, imax)].abs() >= ALPHA * rowmax {
                (imax, 1)
            } else {
                (imax, 2)
            }
        };
        let kk = k + kstep - 1;
        if kp != kk {
            // Symmetric interchange of kk and kp (kp > kk) in the trailing matrix.
            for i in kp + 1..n {
                a.swap(at(i, kk), at(i, kp));
            }
            for j in kk + 1..kp {
                a.swap(at(j, kk), at(kp, j));
            }
            a.swap(at(kk, kk), at(kp, kp));
            tol.swap(kk, kp);
            if kstep == 2 {
                a.swap(at(k + 1, k), at(kp, k));
            }
        }
        if kstep == 1 {
            let dkk = a[at(k, k)];
            if dkk < 0.0 {
                inertia.negative += 1;
            }
            let r = 1.0 / dkk;
            for j in k + 1..n {
                let w = a[at(j, k)] * r;
                if w != 0.0 {
                    for i in j..n {
                        a[at(i, j)] -= a[at(i, k)] * w;
                    }
                }
                a[at(j, k)] = w;
            }
            ipiv[k] = (kp + 1) as i32;
        } else {
            let (a11, a21, a22) = (a[at(k, k)], a[at(k + 1, k)], a[at(k + 1, k + 1)]);
            let det = a11 * a22 - a21 * a21;
            if det < 0.0 {
                inertia.negative += 1;
            } else if a11 + a22 < 0.0 {
                inertia.negative += 2;
            }
            inertia.two_by_two += 1;
            // W = [a(j,k) a(j,k+1)] D⁻¹, computed in LAPACK's scaled form for accuracy.
            let d11 = a22 / a21;
            let d22 = a11 / a21;
            let t = 1.0 / (d11 * d22 - 1.0);
            let d21 = t / a21;
            for j in k + 2..n {
                let wk = d21 * (d11 * a[at(j, k)] - a[at(j, k + 1)]);
                let wkp1 = d21 * (d22 * a[at(j, k + 1)] - a[at(j, k)]);
                for i in j..n {
                    a[at(i, j)] -= a[at(i, k)] * wk + a[at(i, k + 1)] * wkp1;
                }
                a[at(j, k)] = wk;
                a[at(j, k + 1)] = wkp1;
            }
            ipiv[k] = -((kp + 1) as i32);
            ipiv[k + 1] = -((kp + 1) as i32);
        }
        k += kstep;
    }
    Ok(inertia)
}

/// Solves `A x = b` in place with the factors of [`factor`].
pub fn solve(n: usize, a: &[f64], ipiv: &[i32], b: &mut [f64]) {
    let at = |i: usize, j: usize| i + j * n;
    // L D y = P b, step by step.
    let mut k = 0;
    while k < n {
        if ipiv[k] > 0 {
            let kp = ipiv[k] as usize - 1;
            b.swap(k, kp);
            let bk = b[k];
            for i in k + 1..n {
                b[i] -= a[at(i, k)] * bk;
            }
            b[k] /= a[at(k, k)];
            k += 1;
        } else {
            let kp = (-ipiv[k]) as usize - 1;
            b.swap(k + 1, kp);
            let (bk, bk1) = (b[k], b[k + 1]);
            for i in k + 2..n {
                b[i] -= a[at(i, k)] * bk + a[at(i, k + 1)] * bk1;
            }
            let akm1k = a[at(k + 1, k)];
            let akm1 = a[at(k, k)] / akm1k;
            let ak = a[at(k + 1, k + 1)] / akm1k;
            let denom = akm1 * ak - 1.0;
            let bkm1 = bk / akm1k;
            let bkk = bk1 / akm1k;
            b[k] = (ak * bkm1 - bkk) / denom;
            b[k + 1] = (akm1 * bkk - bkm1) / denom;
            k += 2;
        }
    }
    // Lᵀ x = y, undoing the interchanges in reverse.
    let mut k = n;
    while k > 0 {
        let j = k - 1;
        if ipiv[j] > 0 {
            let mut s = b[j];
            for i in j + 1..n {
                s -= a[at(i, j)] * b[i];
            }
            b[j] = s;
            b.swap(j, ipiv[j] as usize - 1);
            k -= 1;
        } else {
            // j = second row of the 2×2 block (j - 1, j).
            let (mut s1, mut s0) = (b[j], b[j - 1]);
            for i in j + 1..n {
                s1 -= a[at(i, j)] * b[i];
                s0 -= a[at(i, j - 1)] * b[i];
            }
            b[j] = s1;
            b[j - 1] = s0;
            b.swap(j, (-ipiv[j]) as usize - 1);
            k -= 2;
        }
    }
}
