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

/// Linear constraint terms in compressed rows: row `rows[k]` is the sum of `coefs[j] x[cols[j]]`
/// over `j` in `starts[k]..starts[k + 1]`.
///
/// The collocation rows of a pseudospectral transcription are dense in their phase's nodes (the
/// differentiation matrix), so at degree 16 these terms are most of a values pass. Added term by
/// term into `g[row]`, each term waits for the previous one's store to `g[row]`; summed per row
/// in four independent partial sums, they do not wait on each other.
#[derive(Debug, Clone, Default)]
pub(crate) struct LinearRows {
    rows: Vec<usize>,
    starts: Vec<usize>,
    cols: Vec<usize>,
    coefs: Vec<f64>,
}

impl LinearRows {
    /// From terms sorted row-major.
    fn new(terms: &[(usize, usize, f64)]) -> Self {
        let mut out = Self {
            starts: vec![0],
            ..Self::default()
        };
        for &(row, col, c) in terms {
            if out.rows.last() != Some(&row) {
                if !out.rows.is_empty() {
                    out.starts.push(out.cols.len());
                }
                out.rows.push(row);
            }
            out.cols.push(col);
            out.coefs.push(c);
        }
        if !out.rows.is_empty() {
            out.starts.push(out.cols.len());
        }
        out
    }

    /// `g[row] += Σ coef x[col]` for every row.
    pub(crate) fn add_into(&self, x: &[f64], g: &mut [f64]) {
        for (k, &row) in self.rows.iter().enumerate() {
            let range = self.starts[k]..self.starts[k + 1];
            let (cols, coefs) = (&self.cols[range.clone()], &self.coefs[range]);
            let mut partial = [0.0; 4];
            let mut col_chunks = cols.chunks_exact(4);
            let mut coef_chunks = coefs.chunks_exact(4);
            for (cs, ws) in (&mut col_chunks).zip(&mut coef_chunks) {
                for i in 0..4 {
                    partial[i] += ws[i] * x[cs[i]];
                }
            }
            let mut sum = (partial[0] + partial[1]) + (partial[2] + partial[3]);
            for (&c, &w) in col_chunks.remainder().iter().zip(coef_chunks.remainder()) {
                sum += w * x[c];
            }
            g[row] += sum;
        }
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
