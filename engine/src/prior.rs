//! [`VariablePrior`]: a Gaussian prior on any variable type.
//!
//! Residual `r = μ.local(x) = Log(μ⁻¹ x)` (for R^n: `x − μ`), dimension `dim(x)`, whitened by the
//! given noise model (covariance in the tangent space at `μ`, `[ω; v]` order for poses). The
//! Jacobian is computed by central differences, which makes it work for any [`Variable`]; the
//! SE(3) / SE(2) priors of `rigcal-factors` are the analytic versions for poses.

use crate::factor::{Factor, FactorError};
use crate::key::Key;
use crate::noise::NoiseModel;
use crate::numeric::central_difference_jacobian;
use crate::variable::Variable;
use nalgebra::DMatrixViewMut;
use serde::{Deserialize, Serialize};

/// A [`VariablePrior`] could not be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PriorError {
    /// The noise model's dimension is not the variable's.
    #[error("prior on {key}: noise has dimension {noise}, variable {variable}")]
    DimensionMismatch {
        /// The variable.
        key: Key,
        /// The noise model's dimension.
        noise: usize,
        /// The mean's (tangent) dimension.
        variable: usize,
    },
}

/// Prior `x ~ N(μ, Σ)` on the manifold of `x`.
#[derive(Debug, Serialize, Deserialize)]
pub struct VariablePrior {
    keys: [Key; 1],
    mean: Box<dyn Variable>,
    noise: NoiseModel,
}

impl VariablePrior {
    /// A prior on `key` with mean `mean`; the noise dimension must equal `mean.dim()`.
    pub fn new(key: Key, mean: Box<dyn Variable>, noise: NoiseModel) -> Result<Self, PriorError> {
        if noise.dim() != mean.dim() {
            return Err(PriorError::DimensionMismatch { key, noise: noise.dim(), variable: mean.dim() });
        }
        Ok(Self { keys: [key], mean, noise })
    }

    fn residual(&self, x: &dyn Variable, out: &mut [f64]) -> Result<(), FactorError> {
        if self.mean.local(x, out) {
            Ok(())
        } else {
            Err(FactorError::WrongVariableType { index: 0, expected: "the prior's type", found: format!("{x:?}") })
        }
    }
}

#[typetag::serde]
impl Factor for VariablePrior {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.mean.dim()
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        self.residual(vars[0], residual)?;
        if let Some(j) = jacobian {
            central_difference_jacobian(vars, residual.len(), 1e-6, j, |v, out| self.residual(v[0], out))?;
        }
        Ok(())
    }
}
