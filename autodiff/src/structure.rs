//! Assembly of the sparse structures: the Jacobian nonzeros (linear terms and constraint-element
//! instances, duplicates merged) and the lower-triangular Hessian nonzeros (element instances,
//! duplicates merged), each sorted row-major, with lookups from `(row, col)` to the position of the
//! nonzero. Computed once, in [`crate::NlpBuilder::build`].

use crate::element::Target;
use crate::group::GroupOps;
use ipopt::Index;

/// A sorted, duplicate-free list of `(row, col)` nonzeros with `i32` copies for Ipopt.
#[derive(Debug, Clone, Default)]
pub(crate) struct Pattern {
    pairs: Vec<(usize, usize)>,
    pub rows: Vec<Index>,
    pub cols: Vec<Index>,
}

impl Pattern {
    /// Sorts and merges `pairs`; `None` if an index does not fit Ipopt's `int`.
    fn new(mut pairs: Vec<(usize, usize)>) -> Option<Self> {
        pairs.sort_unstable();
        pairs.dedup();
        Index::try_from(pairs.len()).ok()?;
        let mut rows = Vec::with_capacity(pairs.len());
        let mut cols = Vec::with_capacity(pairs.len());
        for &(r, c) in &pairs {
            rows.push(Index::try_from(r).ok()?);
            cols.push(Index::try_from(c).ok()?);
        }
        Some(Self { pairs, rows, cols })
    }

    /// Number of nonzeros.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Position of the nonzero `(row, col)`, which must be part of the pattern.
    fn position(&self, row: usize, col: usize) -> usize {
        match self.pairs.binary_search(&(row, col)) {
            Ok(p) => p,
            // Every lookup is of a pair that was inserted when the pattern was made.
            Err(_) => unreachable!("({row}, {col}) is not in the sparsity pattern"),
        }
    }
}

/// The assembled structures and the constant parts of the derivatives.
#[derive(Debug, Clone, Default)]
pub(crate) struct Structure {
    /// Jacobian nonzeros.
    pub jacobian: Pattern,
    /// Lower-triangular Hessian nonzeros.
    pub hessian: Pattern,
    /// Merged linear objective terms `(col, coef)`, sorted by column.
    pub obj_linear: Vec<(usize, f64)>,
    /// Merged linear constraint terms, row by row, for the values pass
    /// ([`LinearRows::add_into`]).
    pub con_linear_rows: LinearRows,
    /// The objective gradient's constant part (the linear objective coefficients).
    pub grad_base: Vec<f64>,
    /// The Jacobian values' constant part (the linear coefficients at their positions).
    pub jac_base: Vec<f64>,
}

/// Linear constraint terms in compressed rows: a row is the sum of `coefs[j] x[cols[j]]` over its
/// terms `j`.
///
/// The collocation rows of a pseudospectral transcription are dense in their phase's nodes (the
/// differentiation matrix), so at degree 16 these terms are most of a values pass. Added term by
/// term into `g[row]`, each term waits for the previous one's store to `g[row]`; summed per row
/// in four independent partial sums, they do not wait on each other.
///
/// The three axes' rows of a node share their coefficients, and their columns are the same
/// nodes' next variables (`x(j, a) = base + 3 j + a`). Such rows are summed three at a time: one
/// load of each coefficient and column serves three sums, and the three values it multiplies
/// are adjacent. Each row's sum keeps the order of its own four partial sums, so a row of a
/// triple is the same number, bit for bit, as that row summed alone.
#[derive(Debug, Clone, Default)]
pub(crate) struct LinearRows {
    single: RowSums<1>,
    triple: RowSums<3>,
}

/// Rows summed `W` at a time: the rows `rows[k]` share the terms `starts[k]..starts[k + 1]`, the
/// `a`-th of them over the columns `cols[j] + a`.
#[derive(Debug, Clone)]
struct RowSums<const W: usize> {
    rows: Vec<[usize; W]>,
    starts: Vec<usize>,
    cols: Vec<usize>,
    coefs: Vec<f64>,
}

impl<const W: usize> Default for RowSums<W> {
    fn default() -> Self {
        Self {
            rows: Vec::new(),
            starts: vec![0],
            cols: Vec::new(),
            coefs: Vec::new(),
        }
    }
}

impl<const W: usize> RowSums<W> {
    fn push(&mut self, rows: [usize; W], cols: &[usize], coefs: &[f64]) {
        self.rows.push(rows);
        self.cols.extend_from_slice(cols);
        self.coefs.extend_from_slice(coefs);
        self.starts.push(self.cols.len());
    }

    /// `g[rows[k][a]] += Σ_j coefs[j] x[cols[j] + a]` for every `k` and `a`.
    fn add_into(&self, x: &[f64], g: &mut [f64]) {
        for (k, rows) in self.rows.iter().enumerate() {
            let range = self.starts[k]..self.starts[k + 1];
            let sums = dot::<W>(&self.cols[range.clone()], &self.coefs[range], x);
            for (&row, s) in rows.iter().zip(sums) {
                g[row] += s;
            }
        }
    }
}

/// The `W` sums `Σ_j coefs[j] x[cols[j] + a]`, `a < W`, each in four partial sums over the
/// four-wide chunks of its terms, added pairwise, then the remaining terms in order.
#[inline(always)]
fn dot<const W: usize>(cols: &[usize], coefs: &[f64], x: &[f64]) -> [f64; W] {
    let mut partial = [[0.0; 4]; W];
    let mut col_chunks = cols.chunks_exact(4);
    let mut coef_chunks = coefs.chunks_exact(4);
    for (cs, ws) in (&mut col_chunks).zip(&mut coef_chunks) {
        for i in 0..4 {
            let xs = &x[cs[i]..cs[i] + W];
            for a in 0..W {
                partial[a][i] += ws[i] * xs[a];
            }
        }
    }
    let mut sums = [0.0; W];
    for a in 0..W {
        sums[a] = (partial[a][0] + partial[a][1]) + (partial[a][2] + partial[a][3]);
    }
    for (&c, &w) in col_chunks.remainder().iter().zip(coef_chunks.remainder()) {
        let xs = &x[c..c + W];
        for a in 0..W {
            sums[a] += w * xs[a];
        }
    }
    sums
}

impl LinearRows {
    /// From terms sorted row-major. Three consecutive rows become a triple when they have the
    /// same number of terms, the same coefficients bit for bit, and the second's and third's
    /// columns are the first's plus one and plus two.
    fn new(terms: &[(usize, usize, f64)]) -> Self {
        // The rows, each a range of `terms`.
        let mut spans: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
        for (j, &(row, _, _)) in terms.iter().enumerate() {
            match spans.last_mut() {
                Some((r, span)) if *r == row => span.end = j + 1,
                _ => spans.push((row, j..j + 1)),
            }
        }
        let cols = |k: usize| terms[spans[k].1.clone()].iter().map(|t| t.1);
        let coef_bits = |k: usize| terms[spans[k].1.clone()].iter().map(|t| t.2.to_bits());
        let follows = |k: usize, shift: usize| {
            spans[k + shift].1.len() == spans[k].1.len()
                && coef_bits(k + shift).eq(coef_bits(k))
                && cols(k + shift).eq(cols(k).map(|c| c + shift))
        };
        let mut out = Self::default();
        let mut k = 0;
        while k < spans.len() {
            let first = &terms[spans[k].1.clone()];
            let (c, w): (Vec<usize>, Vec<f64>) = first.iter().map(|t| (t.1, t.2)).unzip();
            if k + 2 < spans.len() && follows(k, 1) && follows(k, 2) {
                out.triple
                    .push([spans[k].0, spans[k + 1].0, spans[k + 2].0], &c, &w);
                k += 3;
            } else {
                out.single.push([spans[k].0], &c, &w);
                k += 1;
            }
        }
        out
    }

    /// `g[row] += Σ coef x[col]` for every row.
    pub(crate) fn add_into(&self, x: &[f64], g: &mut [f64]) {
        self.single.add_into(x, g);
        self.triple.add_into(x, g);
    }
}

/// Sums the coefficients of equal keys (the input in any order, the output sorted by key).
fn merge<K: Ord + Copy>(mut terms: Vec<(K, f64)>) -> Vec<(K, f64)> {
    terms.sort_by_key(|t| t.0);
    let mut out: Vec<(K, f64)> = Vec::with_capacity(terms.len());
    for (k, c) in terms {
        match out.last_mut() {
            Some(last) if last.0 == k => last.1 += c,
            _ => out.push((k, c)),
        }
    }
    out
}

impl Structure {
    /// Assembles the structures from validated input and gives every group its scatter positions.
    /// `None` if the structure's size or an index does not fit Ipopt's 32-bit `int`.
    pub(crate) fn assemble(
        num_variables: usize,
        linear: &[(Target, usize, f64)],
        groups: &mut [Box<dyn GroupOps>],
    ) -> Option<Self> {
        let obj_linear = merge(
            linear
                .iter()
                .filter(|t| t.0 == Target::Objective)
                .map(|&(_, col, c)| (col, c))
                .collect(),
        );
        let con_linear: Vec<(usize, usize, f64)> = merge(
            linear
                .iter()
                .filter_map(|&(t, col, c)| match t {
                    Target::Constraint(row) => Some(((row, col), c)),
                    Target::Objective => None,
                })
                .collect(),
        )
        .into_iter()
        .map(|((r, c), v)| (r, c, v))
        .collect();

        let mut jac_pairs: Vec<(usize, usize)> = con_linear.iter().map(|t| (t.0, t.1)).collect();
        let mut hess_pairs = Vec::new();
        for group in groups.iter() {
            group.visit(&mut |vars, target| {
                if let Target::Constraint(row) = target {
                    jac_pairs.extend(vars.iter().map(|&v| (row, v)));
                }
                for (a, &va) in vars.iter().enumerate() {
                    for (b, &vb) in vars[..=a].iter().enumerate() {
                        if !group.hessian_is_zero(a, b) {
                            hess_pairs.push((va.max(vb), va.min(vb)));
                        }
                    }
                }
            });
        }
        let jacobian = Pattern::new(jac_pairs)?;
        let hessian = Pattern::new(hess_pairs)?;
        for group in groups.iter_mut() {
            group.assign(&|r, c| jacobian.position(r, c), &|r, c| {
                hessian.position(r, c)
            });
        }

        let mut grad_base = vec![0.0; num_variables];
        for &(col, c) in &obj_linear {
            grad_base[col] += c;
        }
        let mut jac_base = vec![0.0; jacobian.len()];
        for &(row, col, c) in &con_linear {
            jac_base[jacobian.position(row, col)] += c;
        }
        Some(Self {
            jacobian,
            hessian,
            obj_linear,
            con_linear_rows: LinearRows::new(&con_linear),
            grad_base,
            jac_base,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_sums_equal_keys_and_sorts() {
        let m = merge(vec![(3, 1.0), (1, 2.0), (3, 0.5), (2, -1.0), (1, 1.0)]);
        assert_eq!(m, vec![(1, 3.0), (2, -1.0), (3, 1.5)]);
    }

    /// A row's sum in the order the values pass has always used, written out here: four partial
    /// sums over the four-wide chunks, added pairwise, then the remaining terms in order.
    fn reference_sum(terms: &[(usize, f64)], x: &[f64]) -> f64 {
        let mut p = [0.0; 4];
        let whole = terms.len() / 4 * 4;
        for (j, &(c, w)) in terms[..whole].iter().enumerate() {
            p[j % 4] += w * x[c];
        }
        let mut sum = (p[0] + p[1]) + (p[2] + p[3]);
        for &(c, w) in &terms[whole..] {
            sum += w * x[c];
        }
        sum
    }

    /// Rows of the collocation shape (three axes' rows with the same coefficients over the
    /// columns `base + 3 j + a`) of 1 to 19 terms, among rows that miss that shape by one thing
    /// each. Every row's value is its own sum in the reference order, bit for bit, whether it
    /// was summed in a triple or alone; and exactly the rows of the right shape form triples.
    #[test]
    fn rows_summed_three_at_a_time_are_each_rows_own_sum_bit_for_bit() {
        let x: Vec<f64> = (0..400)
            .map(|i| ((i as f64) * 0.618_033_988_7).sin() * 10f64.powi(i % 7 - 3))
            .collect();
        // (row, col, coef) for a row over the columns `base + 3 j + shift`.
        let row_terms = |row: usize, len: usize, base: usize, shift: usize, seed: usize| {
            (0..len)
                .map(|j| {
                    let w =
                        ((seed * 31 + j * 7) as f64 * 0.377).cos() * 1e-3f64.powi((j % 3) as i32);
                    (row, base + 3 * j + shift, w)
                })
                .collect::<Vec<_>>()
        };
        let mut terms = Vec::new();
        let mut row = 0;
        let mut want_triples = 0;
        for len in 1..=19 {
            let base = 2 * len;
            // A node's three axes: a triple.
            for a in 0..3 {
                terms.extend(row_terms(row, len, base, a, len));
                row += 1;
            }
            want_triples += 1;
            // Three rows whose last one has a coefficient one bit off: not a triple.
            for a in 0..3 {
                let mut t = row_terms(row, len, base, a, len);
                if a == 2 {
                    let last = t.len() - 1;
                    t[last].2 = f64::from_bits(t[last].2.to_bits() ^ 1);
                }
                terms.extend(t);
                row += 1;
            }
            // Three rows whose columns step by two: not a triple.
            for a in 0..3 {
                terms.extend(row_terms(row, len, base, 2 * a, len));
                row += 1;
            }
            // Three rows with one term fewer in the middle one: not a triple.
            for a in 0..3 {
                let n = if a == 1 { len - 1 } else { len };
                if n > 0 {
                    terms.extend(row_terms(row, n, base, a, len));
                }
                row += 1;
            }
            // A row left out between them (no terms), then two matching rows: not a triple.
            row += 1;
            for a in 0..2 {
                terms.extend(row_terms(row, len, base, a, len));
                row += 1;
            }
        }
        let rows = LinearRows::new(&terms);
        assert_eq!(rows.triple.rows.len(), want_triples);
        assert_eq!(
            rows.single.rows.len() + 3 * rows.triple.rows.len(),
            {
                let mut r: Vec<usize> = terms.iter().map(|t| t.0).collect();
                r.dedup();
                r.len()
            },
            "every row is summed once"
        );
        let start: Vec<f64> = (0..row).map(|r| r as f64 * 0.5 - 3.0).collect();
        let mut g = start.clone();
        rows.add_into(&x, &mut g);
        for r in 0..row {
            let own: Vec<(usize, f64)> = terms
                .iter()
                .filter(|t| t.0 == r)
                .map(|t| (t.1, t.2))
                .collect();
            let want = if own.is_empty() {
                start[r]
            } else {
                start[r] + reference_sum(&own, &x)
            };
            assert_eq!(
                g[r].to_bits(),
                want.to_bits(),
                "row {r}: {} against {want}",
                g[r]
            );
        }
    }

    /// Rows of 1 to 9 terms (the four-wide chunks and their remainders), rows with no terms
    /// between them, and a `g` that already holds values: each row gets its plain dot product.
    #[test]
    fn linear_rows_add_each_rows_dot_product() {
        let x: Vec<f64> = (0..12).map(|i| 0.37 * i as f64 - 1.1).collect();
        let mut terms = Vec::new();
        for (k, len) in (1..=9).enumerate() {
            let row = 2 * k + 1;
            for j in 0..len {
                terms.push((
                    row,
                    (3 * j + k) % 12,
                    0.5 + 0.25 * j as f64 - 0.1 * k as f64,
                ));
            }
        }
        let rows = LinearRows::new(&terms);
        let mut g: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let mut want = g.clone();
        for &(row, col, c) in &terms {
            want[row] += c * x[col];
        }
        rows.add_into(&x, &mut g);
        for (r, (a, b)) in g.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-13, "row {r}: {a} against {b}");
        }
        assert_eq!(g[0], 0.0, "rows without terms stay as they were");
        assert_eq!(g[18], 18.0);
        let empty = LinearRows::new(&[]);
        empty.add_into(&x, &mut g);
    }

    #[test]
    fn pattern_is_sorted_and_unique() {
        let p = Pattern::new(vec![(2, 1), (0, 0), (2, 1), (1, 0)]).expect("fits");
        assert_eq!(p.rows, vec![0, 1, 2]);
        assert_eq!(p.cols, vec![0, 0, 1]);
        assert_eq!(p.position(2, 1), 2);
    }
}
