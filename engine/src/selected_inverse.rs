//! Selected inversion: the blocks of `Z = H⁻¹` on the sparsity pattern of the Cholesky factor
//! of a block-sparse symmetric positive definite `H`, without the rest of `Z`.
//!
//! `H` has `B` blocks of sizes `d_b`; its block pattern is symmetric. After a fill-reducing
//! ordering of the blocks (approximate minimum degree on the block graph, as the solver's own
//! factorization), `H = L Lᵀ` with `L` block lower triangular; `S_j` is the set of block rows
//! below the diagonal in block column `j` of `L` (the pattern of `H` plus fill, found by the
//! elimination tree: `S_j = pattern_j ∪ ⋃_{children c} S_c \ {j}`). `Z L = L⁻ᵀ` is upper
//! triangular with diagonal blocks `L_jj⁻ᵀ`, so block column `j` of that identity reads
//! (Takahashi, Fagan and Chen 1973; Erisman and Tinney 1975):
//!
//! ```text
//! B_k  = L_kj L_jj⁻¹                              (k ∈ S_j)
//! Z_ij = − Σ_{k ∈ S_j} Z_ik B_k                    (i ∈ S_j)
//! Z_jj = L_jj⁻ᵀ L_jj⁻¹ − Σ_{k ∈ S_j} Z_kjᵀ B_k
//! ```
//!
//! Columns go from the last to the first. Every `Z_ik` the sums need has `i, k ∈ S_j`, both
//! after `j`, and lies on the pattern of `L` (`S_j` minus its first element is contained in
//! the pattern of its parent: the filled graph is chordal), so it is already known. The work is
//! `O(Σ_j |S_j|² d³)`, the same order as the factorization itself; memory is that of `L`.
//! Every block of `H`'s pattern is on `L`'s, so the covariance blocks of the variables of any
//! factor can be read.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;
use nalgebra::DMatrix;
use std::collections::HashMap;

/// One block column `j` (in the elimination order) of `L` and of `Z`.
struct Column {
    /// Block rows below the diagonal (elimination order, increasing).
    rows: Vec<usize>,
    /// `L_kj` for the rows, then (after the inversion) `Z_kj`.
    off: Vec<DMatrix<f64>>,
    /// `L_jj⁻¹`, then `Z_jj`.
    diag: DMatrix<f64>,
}

/// The blocks of `H⁻¹` on the pattern of its block Cholesky factor (module documentation).
pub struct SelectedInverse {
    /// Elimination position of each original block.
    position: Vec<usize>,
    columns: Vec<Column>,
}

impl SelectedInverse {
    /// From block sizes `dims`, the upper block pattern of `H` (`col_ptr`, `rows`: for block
    /// column `j`, the block rows `i ≤ j`, diagonal included) and its values: `blocks[(i, j)]`
    /// (`i ≤ j`) is `H_ij`, `d_i × d_j`; a block of the pattern not in the map is zero.
    /// `Err(b)` names an original block where `H` is not numerically positive definite.
    pub fn new(
        dims: &[usize],
        col_ptr: &[usize],
        rows: &[usize],
        blocks: &HashMap<(usize, usize), DMatrix<f64>>,
    ) -> Result<Self, usize> {
        let nb = dims.len();
        let order = amd_order(nb, col_ptr, rows);
        let mut position = vec![0usize; nb];
        for (p, &b) in order.iter().enumerate() {
            position[b] = p;
        }
        // Neighbours of every block, in elimination positions.
        let mut adjacency: Vec<Vec<usize>> = vec![Vec::new(); nb];
        for j in 0..nb {
            for &i in &rows[col_ptr[j]..col_ptr[j + 1]] {
                if i != j {
                    adjacency[position[i]].push(position[j]);
                    adjacency[position[j]].push(position[i]);
                }
            }
        }
        // Symbolic factorization by the elimination tree.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); nb];
        let mut pattern: Vec<Vec<usize>> = Vec::with_capacity(nb);
        for j in 0..nb {
            let mut s: Vec<usize> = adjacency[j].iter().copied().filter(|&k| k > j).collect();
            for &c in &children[j] {
                s.extend(pattern[c].iter().copied().filter(|&k| k > j));
            }
            s.sort_unstable();
            s.dedup();
            if let Some(&parent) = s.first() {
                children[parent].push(j);
            }
            pattern.push(s);
        }
        let h = |a: usize, b: usize| -> DMatrix<f64> {
            // H block between elimination positions a and b, d_a × d_b.
            let (oa, ob) = (order[a], order[b]);
            let m =
                if oa <= ob { blocks.get(&(oa, ob)).cloned() } else { blocks.get(&(ob, oa)).map(|m| m.transpose()) };
            m.unwrap_or_else(|| DMatrix::zeros(dims[oa], dims[ob]))
        };
        let mut columns: Vec<Column> = pattern
            .into_iter()
            .enumerate()
            .map(|(j, s)| Column { off: s.iter().map(|&k| h(k, j)).collect(), rows: s, diag: h(j, j) })
            .collect();
        // Right-looking numeric factorization; the diagonal keeps L_jj⁻¹.
        for j in 0..nb {
            let a = (&columns[j].diag + columns[j].diag.transpose()) * 0.5;
            let Some(chol) = a.cholesky() else { return Err(order[j]) };
            let d = chol.l().nrows();
            let Some(linv) = chol.l().solve_lower_triangular(&DMatrix::identity(d, d)) else { return Err(order[j]) };
            if linv.iter().any(|x| !x.is_finite()) {
                return Err(order[j]);
            }
            let lt_inv = linv.transpose();
            let col = &mut columns[j];
            for m in &mut col.off {
                *m = &*m * &lt_inv;
            }
            col.diag = linv;
            let (s, l): (Vec<usize>, Vec<DMatrix<f64>>) = (col.rows.clone(), col.off.clone());
            for (p, &lrow) in s.iter().enumerate() {
                // Update column `lrow`: its diagonal and its rows k > lrow of S_j.
                let target = &mut columns[lrow];
                target.diag -= &l[p] * l[p].transpose();
                for (q, &k) in s.iter().enumerate().skip(p + 1) {
                    let at = target.rows.binary_search(&k).expect("the filled pattern is closed");
                    target.off[at] -= &l[q] * l[p].transpose();
                }
            }
        }
        // Selected inversion, last column first.
        for j in (0..nb).rev() {
            let linv = columns[j].diag.clone();
            let b: Vec<DMatrix<f64>> = columns[j].off.iter().map(|l| l * &linv).collect();
            let s = columns[j].rows.clone();
            let mut z_off = Vec::with_capacity(s.len());
            for &i in &s {
                let mut zij = DMatrix::zeros(dims[order[i]], dims[order[j]]);
                for (q, &k) in s.iter().enumerate() {
                    zij -= z_block(&columns, i, k) * &b[q];
                }
                z_off.push(zij);
            }
            let mut zjj = linv.transpose() * &linv;
            for (q, zkj) in z_off.iter().enumerate() {
                zjj -= zkj.transpose() * &b[q];
            }
            let col = &mut columns[j];
            col.diag = (&zjj + zjj.transpose()) * 0.5;
            col.off = z_off;
        }
        Ok(Self { position, columns })
    }

    /// `Z_ij = (H⁻¹)_ij` (`d_i × d_j`, original block indices) if it is on the pattern of `L`
    /// (every block of `H`'s pattern is).
    pub fn block(&self, i: usize, j: usize) -> Option<DMatrix<f64>> {
        let (a, b) = (*self.position.get(i)?, *self.position.get(j)?);
        if a == b {
            return Some(self.columns[a].diag.clone());
        }
        let (r, c) = if a > b { (a, b) } else { (b, a) };
        let at = self.columns[c].rows.binary_search(&r).ok()?;
        let m = &self.columns[c].off[at];
        Some(if a > b { m.clone() } else { m.transpose() })
    }
}

/// `Z` between elimination positions `i` and `k`, both already inverted.
fn z_block(columns: &[Column], i: usize, k: usize) -> DMatrix<f64> {
    if i == k {
        return columns[i].diag.clone();
    }
    let (r, c) = if i > k { (i, k) } else { (k, i) };
    let at = columns[c].rows.binary_search(&r).expect("the filled pattern is closed");
    if i > k {
        columns[c].off[at].clone()
    } else {
        columns[c].off[at].transpose()
    }
}

/// Approximate minimum degree order of the blocks (`order[p]` = block eliminated at `p`);
/// the natural order if the ordering fails.
fn amd_order(nb: usize, col_ptr: &[usize], rows: &[usize]) -> Vec<usize> {
    let natural: Vec<usize> = (0..nb).collect();
    if nb == 0 {
        return natural;
    }
    let mut perm = vec![0usize; nb];
    let mut perm_inv = vec![0usize; nb];
    let pattern = SymbolicSparseColMatRef::new_checked(nb, nb, col_ptr, None, rows);
    let Ok(mut mem) = MemBuffer::try_new(amd::order_scratch::<usize>(nb, rows.len())) else { return natural };
    match amd::order(&mut perm, &mut perm_inv, pattern, amd::Control::default(), MemStack::new(&mut mem)) {
        Ok(_) => perm,
        Err(_) => natural,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random SPD block matrix on a loopy block pattern, compared with the dense inverse.
    #[test]
    fn blocks_equal_the_dense_inverse() {
        let dims = [3usize, 2, 3, 1, 3, 2, 3, 3, 2, 1];
        let nb = dims.len();
        let offsets: Vec<usize> = dims.iter().scan(0, |a, d| Some(std::mem::replace(a, *a + d))).collect();
        let n: usize = dims.iter().sum();
        let mut links = vec![false; nb * nb];
        for i in 0..nb {
            for j in [i + 1, i + 4, i + 7] {
                if j < nb {
                    links[i * nb + j] = true;
                }
            }
        }
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        // H = Σ Jᵀ J over "factors" on linked pairs (so H is SPD with that pattern).
        let mut h = DMatrix::<f64>::identity(n, n) * 0.1;
        for i in 0..nb {
            for j in i..nb {
                if i == j || links[i * nb + j] {
                    let w = dims[i] + if i == j { 0 } else { dims[j] };
                    let jac = DMatrix::from_fn(4, w, |_, _| rnd());
                    let cols: Vec<usize> = (offsets[i]..offsets[i] + dims[i])
                        .chain(if i == j { 0..0 } else { offsets[j]..offsets[j] + dims[j] })
                        .collect();
                    let jtj = jac.transpose() * &jac;
                    for (a, &ca) in cols.iter().enumerate() {
                        for (b, &cb) in cols.iter().enumerate() {
                            h[(ca, cb)] += jtj[(a, b)];
                        }
                    }
                }
            }
        }
        let mut col_ptr = vec![0];
        let mut rows = Vec::new();
        let mut blocks = HashMap::new();
        for j in 0..nb {
            for i in 0..=j {
                if i == j || links[i * nb + j] {
                    rows.push(i);
                    blocks.insert((i, j), h.view((offsets[i], offsets[j]), (dims[i], dims[j])).into_owned());
                }
            }
            col_ptr.push(rows.len());
        }
        let z = SelectedInverse::new(&dims, &col_ptr, &rows, &blocks).unwrap();
        let dense = h.clone().try_inverse().unwrap();
        for j in 0..nb {
            for i in 0..nb {
                if i == j || links[i * nb + j] || links[j * nb + i] {
                    let got = z.block(i, j).unwrap();
                    let want = dense.view((offsets[i], offsets[j]), (dims[i], dims[j]));
                    assert!((&got - want).amax() < 1e-10 * dense.amax(), "block ({i}, {j})");
                }
            }
        }
        // A singular matrix names a block.
        let mut singular = blocks.clone();
        singular.insert((0, 0), DMatrix::zeros(3, 3));
        for j in 1..nb {
            singular.remove(&(0, j));
        }
        assert_eq!(SelectedInverse::new(&dims, &col_ptr, &rows, &singular).err(), Some(0));
    }
}
