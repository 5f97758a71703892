//! Sparse Cholesky `H = L Lᵀ` of the normal equations, with the symbolic analysis done once.
//!
//! The fill-reducing ordering is computed on the *block* graph (approximate minimum degree,
//! faer's AMD, on `B` blocks instead of `n` scalars, as Ceres does) and expanded to a scalar
//! permutation that keeps each block's scalars together. faer's symbolic factorization then
//! uses the supernodal numeric factorization for block problems (see [`supernodal_policy`]). Every
//! iteration only refills the values: the pattern, the permutation, the symbolic structure,
//! the factor's value buffer and the scratch memory are allocated here, once.

use super::structure::BlockStructure;
use crate::error::EngineError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// A reusable sparse Cholesky factorization of matrices with one fixed pattern.
pub struct SparseCholesky {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    factor_mem: MemBuffer,
    solve_mem: MemBuffer,
    par: Par,
    factorized: bool,
    /// `true` if faer chose the supernodal factorization.
    pub supernodal: bool,
}

impl SparseCholesky {
    /// Symbolic analysis of the pattern of `structure`.
    pub fn new(structure: &BlockStructure) -> Result<Self, EngineError> {
        let n = structure.n;
        let (perm, perm_inv) = block_amd_permutation(structure)?;
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &structure.col_ptr, None, &structure.row_idx);
        let perm_ref = PermRef::new_checked(&perm, &perm_inv, n);
        let symbolic = factorize_symbolic_cholesky(
            pattern,
            Side::Upper,
            SymmetricOrdering::Custom(perm_ref),
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: supernodal_policy(structure),
                ..Default::default()
            },
        )
        .map_err(|e| EngineError::Linear(format!("symbolic Cholesky: {e:?}")))?;
        // The numeric factorization is sequential whatever the thread count: faer's parallel
        // supernodal kernels sum in a different order, and results must be bit-identical for
        // any thread count. (Linearization, the other half of an iteration, is parallel.)
        let par = Par::Seq;
        let factor_mem = MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()))
            .map_err(|_| EngineError::Linear("out of memory for the factorization workspace".into()))?;
        let solve_mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, par))
            .map_err(|_| EngineError::Linear("out of memory for the solve workspace".into()))?;
        let supernodal = matches!(symbolic.raw(), faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(_));
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self { symbolic, l_values, factor_mem, solve_mem, par, factorized: false, supernodal })
    }

    /// Number of non-zeros of the factor `L`.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// Numeric factorization of the matrix with the structure's pattern and these values.
    /// Returns `Err(column)` (the scalar column in the *original* order where the factorization
    /// met a non-positive pivot) if the matrix is not numerically positive definite.
    pub fn factorize(&mut self, structure: &BlockStructure, values: &[f64]) -> Result<(), usize> {
        let n = structure.n;
        let a = SparseColMatRef::new(
            SymbolicSparseColMatRef::new_checked(n, n, &structure.col_ptr, None, &structure.row_idx),
            values,
        );
        self.factorized = false;
        let res = self.symbolic.factorize_numeric_llt(
            &mut self.l_values,
            a,
            Side::Upper,
            LltRegularization::default(),
            self.par,
            MemStack::new(&mut self.factor_mem),
            Default::default(),
        );
        match res {
            Ok(_) => {
                self.factorized = true;
                Ok(())
            }
            Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                // faer reports the pivot in the permuted order, 0-based from the supernodal
                // factorization (dense kernel index + supernode start) but 1-based from the
                // simplicial one (`k + 1` for column k); undo both, then the permutation.
                let permuted = if self.supernodal { index } else { index.saturating_sub(1) }.min(n - 1);
                Err(self.symbolic.perm().map(|p| p.arrays().0[permuted]).unwrap_or(permuted))
            }
        }
    }

    /// Solves `H x = rhs` in place with the last successful factorization.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        assert!(self.factorized, "solve before a successful factorization");
        let n = rhs.len();
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        let mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
        llt.solve_in_place_with_conj(Conj::No, mat, self.par, MemStack::new(&mut self.solve_mem));
    }

    /// Solves for several right-hand sides stored column-major in `rhs` (`n × k`).
    pub fn solve_many_in_place(&mut self, rhs: &mut [f64], k: usize) {
        assert!(self.factorized, "solve before a successful factorization");
        let n = rhs.len() / k.max(1);
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        let mut mem = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(k, self.par));
        let mat = MatMut::from_column_major_slice_mut(rhs, n, k);
        llt.solve_in_place_with_conj(Conj::No, mat, self.par, MemStack::new(&mut mem));
    }
}

/// Supernodal factorization for block problems of some size (blocks of 3 or more scalars
/// form dense supernodes that faer factorizes with dense kernels; measured 2x faster than the
/// simplicial factorization on parking-garage), faer's flop-ratio heuristic otherwise.
fn supernodal_policy(s: &BlockStructure) -> faer::sparse::linalg::SupernodalThreshold {
    let blocks = s.block_dims.len().max(1);
    if s.n >= 300 && s.n >= 3 * blocks {
        faer::sparse::linalg::SupernodalThreshold::FORCE_SUPERNODAL
    } else {
        faer::sparse::linalg::SupernodalThreshold::AUTO
    }
}

/// AMD on the block graph, expanded to scalars (each block's scalars stay contiguous and in
/// order).
fn block_amd_permutation(s: &BlockStructure) -> Result<(Vec<usize>, Vec<usize>), EngineError> {
    let nb = s.block_dims.len();
    let mut bperm = vec![0usize; nb];
    let mut bperm_inv = vec![0usize; nb];
    if nb > 0 {
        let pattern = SymbolicSparseColMatRef::new_checked(nb, nb, &s.block_col_ptr, None, &s.block_rows);
        let mut mem = MemBuffer::try_new(amd::order_scratch::<usize>(nb, s.block_rows.len()))
            .map_err(|_| EngineError::Linear("out of memory for the ordering".into()))?;
        amd::order(&mut bperm, &mut bperm_inv, pattern, amd::Control::default(), MemStack::new(&mut mem))
            .map_err(|e| EngineError::Linear(format!("AMD ordering: {e:?}")))?;
    }
    let mut perm = Vec::with_capacity(s.n);
    for &b in &bperm {
        let o = s.block_offsets[b];
        perm.extend(o..o + s.block_dims[b]);
    }
    let mut perm_inv = vec![0usize; s.n];
    for (new, &old) in perm.iter().enumerate() {
        perm_inv[old] = new;
    }
    Ok((perm, perm_inv))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `nb` blocks of `dim` scalars on a chain with links `i → i + 7`; values diagonally
    /// dominant except the last scalar of block `blind`, whose row and column are zero.
    fn singular_system(nb: usize, dim: usize, blind: usize) -> (BlockStructure, Vec<f64>, usize) {
        let mut factors = Vec::new();
        for i in 0..nb {
            for j in [i + 1, i + 7] {
                if j < nb {
                    factors.push(vec![Some(i as u32), Some(j as u32)]);
                }
            }
        }
        let dims: Vec<Vec<usize>> = factors.iter().map(|_| vec![dim, dim]).collect();
        let (s, _) = BlockStructure::new(vec![dim; nb], &factors, &dims);
        let zero = s.block_offsets[blind] + dim - 1;
        let mut values = vec![0.0; s.nnz()];
        for c in 0..s.n {
            let rows = &s.row_idx[s.col_ptr[c]..s.col_ptr[c + 1]];
            for (v, &r) in values[s.col_ptr[c]..s.col_ptr[c + 1]].iter_mut().zip(rows) {
                *v = if r == zero || c == zero {
                    0.0
                } else if r == c {
                    100.0
                } else {
                    0.1
                };
            }
        }
        (s, values, zero)
    }

    fn check(nb: usize, dim: usize, blind: usize, supernodal: bool) {
        let (s, values, zero) = singular_system(nb, dim, blind);
        let mut chol = SparseCholesky::new(&s).unwrap();
        assert_eq!(chol.supernodal, supernodal);
        let perm = chol.symbolic.perm().unwrap().arrays().0.to_vec();
        let position = perm.iter().position(|&c| c == zero).unwrap();
        assert_ne!(position, zero, "the ordering must move the column for this test to mean something");
        assert_eq!(chol.factorize(&s, &values), Err(zero));
    }

    #[test]
    fn a_simplicial_failure_names_the_zero_column_in_the_original_order() {
        check(30, 2, 11, false);
    }

    #[test]
    fn a_supernodal_failure_names_the_zero_column_in_the_original_order() {
        check(120, 3, 53, true);
    }
}
