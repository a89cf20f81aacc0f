//! Fill-reducing ordering: minimum degree on the explicit elimination graph.
//!
//! For the sizes this crate is meant for (a few thousand unknowns) the elimination graph is kept as
//! a dense bit matrix: eliminating a node ORs its row into each neighbour's row, so one step costs
//! `degree × n / 64` word operations and the whole ordering a few milliseconds at most. Larger
//! matrices use sorted adjacency vectors instead (same ordering, more time, far less memory).

/// Above this order the bit-matrix graph (`n² / 8` bytes) gives way to adjacency vectors.
const BITSET_LIMIT: usize = 12_000;

/// A minimum-degree elimination order of the symmetric pattern `adj` (adjacency lists without
/// self loops; duplicates allowed). Returns `order` with `order[k]` = the node eliminated k-th.
/// Ties go to the lowest index, so the result is deterministic.
pub fn minimum_degree(adj: &[Vec<usize>]) -> Vec<usize> {
    if adj.len() <= BITSET_LIMIT {
        minimum_degree_bitset(adj)
    } else {
        minimum_degree_lists(adj)
    }
}

fn minimum_degree_bitset(adj: &[Vec<usize>]) -> Vec<usize> {
    let n = adj.len();
    let words = n.div_ceil(64);
    let mut bits = vec![0u64; n * words];
    for (i, list) in adj.iter().enumerate() {
        for &j in list {
            if j != i {
                bits[i * words + j / 64] |= 1 << (j % 64);
                bits[j * words + i / 64] |= 1 << (i % 64);
            }
        }
    }
    let mut degree: Vec<u32> = (0..n)
        .map(|i| {
            bits[i * words..(i + 1) * words]
                .iter()
                .map(|w| w.count_ones())
                .sum()
        })
        .collect();
    let mut alive = vec![true; n];
    let mut order = Vec::with_capacity(n);
    let mut row_v = vec![0u64; words];
    for _ in 0..n {
        let v = (0..n)
            .filter(|&i| alive[i])
            .min_by_key(|&i| degree[i])
            .expect("a node is left");
        alive[v] = false;
        order.push(v);
        row_v.copy_from_slice(&bits[v * words..(v + 1) * words]);
        for (w, &word) in row_v.iter().enumerate() {
            let mut word = word;
            while word != 0 {
                let u = w * 64 + word.trailing_zeros() as usize;
                word &= word - 1;
                let row_u = &mut bits[u * words..(u + 1) * words];
                let mut count = 0;
                for (a, &b) in row_u.iter_mut().zip(&row_v) {
                    *a |= b;
                }
                row_u[u / 64] &= !(1 << (u % 64));
                row_u[v / 64] &= !(1 << (v % 64));
                for a in row_u.iter() {
                    count += a.count_ones();
                }
                degree[u] = count;
            }
        }
        bits[v * words..(v + 1) * words].fill(0);
    }
    order
}

fn minimum_degree_lists(adj: &[Vec<usize>]) -> Vec<usize> {
    let n = adj.len();
    let mut sets: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, list) in adj.iter().enumerate() {
        for &j in list {
            if j != i {
                sets[i].push(j);
                sets[j].push(i);
            }
        }
    }
    for s in &mut sets {
        s.sort_unstable();
        s.dedup();
    }
    let mut alive = vec![true; n];
    let mut order = Vec::with_capacity(n);
    let mut merged = Vec::new();
    for _ in 0..n {
        let v = (0..n)
            .filter(|&i| alive[i])
            .min_by_key(|&i| sets[i].len())
            .expect("a node is left");
        alive[v] = false;
        order.push(v);
        let nv = std::mem::take(&mut sets[v]);
        for &u in &nv {
            merged.clear();
            let su = &sets[u];
            let (mut a, mut b) = (0, 0);
            while a < su.len() || b < nv.len() {
                let x = match (su.get(a), nv.get(b)) {
                    (Some(&x), Some(&y)) if x < y => {
                        a += 1;
                        x
                    }
                    (Some(&x), Some(&y)) if x > y => {
                        b += 1;
                        y
                    }
                    (Some(&x), Some(_)) => {
                        a += 1;
                        b += 1;
                        x
                    }
                    (Some(&x), None) => {
                        a += 1;
                        x
                    }
                    (None, Some(&y)) => {
                        b += 1;
                        y
                    }
                    (None, None) => unreachable!(),
                };
                if x != u && x != v {
                    merged.push(x);
                }
            }
            std::mem::swap(&mut sets[u], &mut merged);
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_permutation(order: &[usize], n: usize) -> bool {
        let mut seen = vec![false; n];
        order.len() == n
            && order
                .iter()
                .all(|&i| i < n && !std::mem::replace(&mut seen[i], true))
    }

    #[test]
    fn an_arrow_matrix_eliminates_its_hub_last() {
        // Node 0 is connected to all others: eliminating it first would fill everything.
        let n = 6;
        let adj: Vec<Vec<usize>> = (0..n)
            .map(|i| if i == 0 { (1..n).collect() } else { vec![0] })
            .collect();
        let order = minimum_degree(&adj);
        assert!(is_permutation(&order, n));
        assert!(order[..n - 2].iter().all(|&i| i != 0), "{order:?}");
    }

    #[test]
    fn both_graph_representations_give_the_same_order() {
        let n = 40;
        let mut state = 12345u64;
        let adj: Vec<Vec<usize>> = (0..n)
            .map(|_| {
                (0..3)
                    .map(|_| {
                        state ^= state << 13;
                        state ^= state >> 7;
                        state ^= state << 17;
                        (state % n as u64) as usize
                    })
                    .collect()
            })
            .collect();
        let a = minimum_degree_bitset(&adj);
        let b = minimum_degree_lists(&adj);
        assert!(is_permutation(&a, n));
        assert_eq!(a, b);
    }
}
