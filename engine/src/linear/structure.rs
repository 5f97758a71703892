//! The block sparsity pattern of the normal equations `H δ = −g`, built once per problem.
//!
//! Variables that are not held fixed are *blocks* `0..B` of sizes `d_b`, at scalar offsets
//! `o_b`. A factor on blocks `{b_1..b_k}` couples every pair, so block `(i, j)` of
//! `H = Σ J_fᵀ J_f` is structurally non-zero iff a factor touches both. `H` is stored as the
//! **upper triangle** of a scalar CSC matrix (the layout faer's sparse Cholesky reads with
//! `Side::Upper`): column `o_j + c` of block column `j` holds, in increasing row order, the full
//! columns of the off-diagonal blocks `(i, j)`, `i < j`, then rows `o_j .. o_j + c` of the
//! diagonal block. So within a column the rows of block `i` are contiguous: value
//! `(o_i + r, o_j + c)` sits at `col_ptr[o_j + c] + slot(i, j) + r`, where `slot` is the
//! block's row position inside the column. Each factor stores its slots once
//! ([`FactorSlots`]); assembly never searches or allocates.

use std::collections::HashMap;

/// Where one `(block_i, block_j)` product of a factor goes (with `block_i ≤ block_j`).
#[derive(Clone, Copy, Debug)]
pub struct PairSlot {
    /// Position of the row variable within the factor's keys.
    pub local_row: u16,
    /// Position of the column variable within the factor's keys.
    pub local_col: u16,
    /// Row offset of the row block inside each column of the column block.
    pub slot: u32,
    /// Block index of the column variable.
    pub block_col: u32,
    /// `true` for a diagonal block (only the upper triangle is stored).
    pub diagonal: bool,
}

/// For one factor: per key its block (or `None` when the variable is fixed), and its pairs.
#[derive(Clone, Debug, Default)]
pub struct FactorSlots {
    /// Block of each key of the factor, `None` if fixed.
    pub blocks: Vec<Option<u32>>,
    /// Column offset of each key inside the factor's Jacobian.
    pub jac_cols: Vec<usize>,
    /// Total width of the factor's Jacobian (sum of its variables' dimensions).
    pub jac_width: usize,
    /// Every pair of free keys, ordered so that the row block ≤ the column block.
    pub pairs: Vec<PairSlot>,
}

/// The scalar upper-triangular CSC pattern of `H` with its block bookkeeping.
#[derive(Clone, Debug)]
pub struct BlockStructure {
    /// Size of each block.
    pub block_dims: Vec<usize>,
    /// Scalar offset of each block.
    pub block_offsets: Vec<usize>,
    /// Scalar dimension `n`.
    pub n: usize,
    /// CSC column pointers (`n + 1`).
    pub col_ptr: Vec<usize>,
    /// CSC row indices.
    pub row_idx: Vec<usize>,
    /// Index into the values of each scalar diagonal entry.
    pub diag_index: Vec<usize>,
    /// Block-level upper pattern (`block_col_ptr`, `block_rows`), for block orderings.
    pub block_col_ptr: Vec<usize>,
    /// Block-level row indices, sorted in each block column (diagonal last).
    pub block_rows: Vec<usize>,
}

impl BlockStructure {
    /// Builds the pattern from the block sizes and, per factor, the blocks it touches
    /// (`None` = fixed variable). Returns the structure and the slots of every factor.
    pub fn new(
        block_dims: Vec<usize>,
        factor_blocks: &[Vec<Option<u32>>],
        factor_dims: &[Vec<usize>],
    ) -> (Self, Vec<FactorSlots>) {
        let nb = block_dims.len();
        let mut block_offsets = Vec::with_capacity(nb);
        let mut n = 0;
        for &d in &block_dims {
            block_offsets.push(n);
            n += d;
        }
        // Block rows of each block column (i ≤ j), always including the diagonal.
        let mut cols: Vec<Vec<u32>> = (0..nb).map(|j| vec![j as u32]).collect();
        for blocks in factor_blocks {
            for a in blocks.iter().flatten() {
                for b in blocks.iter().flatten() {
                    if a < b {
                        cols[*b as usize].push(*a);
                    }
                }
            }
        }
        for c in &mut cols {
            c.sort_unstable();
            c.dedup();
        }
        let mut block_col_ptr = Vec::with_capacity(nb + 1);
        let mut block_rows = Vec::new();
        block_col_ptr.push(0);
        // slot of (i, j) = sum of dims of the rows above i in column j.
        let mut slot_of: HashMap<(u32, u32), u32> = HashMap::new();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut diag_index = Vec::with_capacity(n);
        col_ptr.push(0);
        for j in 0..nb {
            let mut off = 0u32;
            for &i in &cols[j] {
                slot_of.insert((i, j as u32), off);
                off += block_dims[i as usize] as u32;
                block_rows.push(i as usize);
            }
            block_col_ptr.push(block_rows.len());
            let dj = block_dims[j];
            for c in 0..dj {
                for &i in &cols[j] {
                    let oi = block_offsets[i as usize];
                    let rows = if i as usize == j { c + 1 } else { block_dims[i as usize] };
                    for r in 0..rows {
                        row_idx.push(oi + r);
                    }
                }
                diag_index.push(row_idx.len() - 1);
                col_ptr.push(row_idx.len());
            }
        }
        let slots = factor_blocks
            .iter()
            .zip(factor_dims)
            .map(|(blocks, dims)| {
                let mut jac_cols = Vec::with_capacity(dims.len());
                let mut acc = 0;
                for d in dims {
                    jac_cols.push(acc);
                    acc += d;
                }
                let mut pairs = Vec::new();
                for (la, a) in blocks.iter().enumerate() {
                    for (lb, b) in blocks.iter().enumerate() {
                        if let (Some(a), Some(b)) = (a, b) {
                            // Each unordered pair once; row block ≤ column block. (A key
                            // appears at most once per factor: checked by the optimizer.)
                            if a < b || (a == b && la == lb) {
                                pairs.push(PairSlot {
                                    local_row: la as u16,
                                    local_col: lb as u16,
                                    slot: slot_of[&(*a, *b)],
                                    block_col: *b,
                                    diagonal: a == b,
                                });
                            }
                        }
                    }
                }
                FactorSlots { blocks: blocks.clone(), jac_cols, jac_width: acc, pairs }
            })
            .collect();
        (
            BlockStructure { block_dims, block_offsets, n, col_ptr, row_idx, diag_index, block_col_ptr, block_rows },
            slots,
        )
    }

    /// Number of stored (upper-triangular) non-zeros.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_of_a_chain_with_a_fixed_variable() {
        // blocks 0 (dim 2), 1 (dim 3); factor A on (fixed, 0), factor B on (0, 1).
        let (s, slots) =
            BlockStructure::new(vec![2, 3], &[vec![None, Some(0)], vec![Some(0), Some(1)]], &[vec![2, 2], vec![2, 3]]);
        assert_eq!(s.n, 5);
        // column 0: row 0; column 1: rows 0,1; columns 2..5: rows 0,1 then diag rows.
        assert_eq!(s.col_ptr, vec![0, 1, 3, 6, 10, 15]);
        assert_eq!(&s.row_idx[3..6], &[0, 1, 2]);
        for (c, &d) in s.diag_index.iter().enumerate() {
            assert_eq!(s.row_idx[d], c);
        }
        assert_eq!(slots[0].pairs.len(), 1);
        assert_eq!(slots[1].pairs.len(), 3);
        let off = slots[1].pairs.iter().find(|p| !p.diagonal).unwrap();
        assert_eq!((off.local_row, off.local_col, off.slot), (0, 1, 0));
        let d1 = slots[1].pairs.iter().find(|p| p.diagonal && p.local_row == 1).unwrap();
        assert_eq!(d1.slot, 2);
    }
}
