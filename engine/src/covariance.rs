//! Marginal covariances of chosen variables at the current estimate.
//!
//! With `H = J̃ᵀ J̃` at the estimate (fixed variables excluded, so the gauge is removed), the
//! Laplace approximation of the posterior gives `Σ = H⁻¹`. For chosen variables with scalar
//! columns `C`, the joint marginal `Σ_CC` is read from `X = H⁻¹ E_C` (`E_C` the unit columns
//! of `C`), i.e. `|C|` sparse triangular solve pairs with the Cholesky factor: no dense inverse
//! of the whole system is formed. Covariances are in the tangent space of each variable
//! (`[ω; v]` for poses, right perturbation). A singular `H` (some direction not determined by
//! the factors) is reported with the variables involved, never returned as numbers.

use crate::error::EngineError;
use crate::key::Key;
use crate::optimizer::Optimizer;
use nalgebra::DMatrix;

/// The joint marginal covariance of some variables.
#[derive(Clone, Debug)]
pub struct MarginalCovariance {
    /// The variables, in the order of the blocks.
    pub keys: Vec<Key>,
    /// Dimension of each variable.
    pub dims: Vec<usize>,
    /// The joint covariance (`Σ dims` square).
    pub matrix: DMatrix<f64>,
}

impl MarginalCovariance {
    /// The covariance block of one variable.
    pub fn block(&self, key: Key) -> Option<DMatrix<f64>> {
        let i = self.keys.iter().position(|k| *k == key)?;
        let o: usize = self.dims[..i].iter().sum();
        let d = self.dims[i];
        Some(self.matrix.view((o, o), (d, d)).into_owned())
    }
}

impl Optimizer<'_> {
    /// Joint marginal covariance of `keys` at the current values.
    pub fn marginal_covariance(&mut self, keys: &[Key]) -> Result<MarginalCovariance, EngineError> {
        let mut cols = Vec::new();
        let mut dims = Vec::new();
        for k in keys {
            let i = self.keys.iter().position(|x| x == k).ok_or(EngineError::NoCovariance(*k))?;
            let b = self.var_block[i].ok_or(EngineError::NoCovariance(*k))? as usize;
            let o = self.structure.block_offsets[b];
            let d = self.structure.block_dims[b];
            cols.extend(o..o + d);
            dims.push(d);
        }
        self.linearize();
        if let Err(col) = self.factorize_damped(0.0) {
            return Err(EngineError::Indeterminate { keys: self.keys_of_columns(&[col]) });
        }
        let n = self.structure.n;
        let k = cols.len();
        let mut rhs = vec![0.0; n * k];
        for (j, &c) in cols.iter().enumerate() {
            rhs[j * n + c] = 1.0;
        }
        self.linear.solve_many_in_place(&mut rhs, k);
        let mut m: DMatrix<f64> = DMatrix::zeros(k, k);
        for j in 0..k {
            for (i, &c) in cols.iter().enumerate() {
                m[(i, j)] = rhs[j * n + c];
            }
        }
        let m = (&m + m.transpose()) * 0.5;
        if m.iter().any(|x| !x.is_finite()) || (0..k).any(|i| m[(i, i)] <= 0.0) {
            return Err(EngineError::Indeterminate { keys: keys.to_vec() });
        }
        Ok(MarginalCovariance { keys: keys.to_vec(), dims, matrix: m })
    }
}
