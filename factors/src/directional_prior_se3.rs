//! Prior on chosen tangent directions of an SE(3) variable: holds the directions the data do
//! not determine (a weakly observable extrinsic direction) at a given value, leaving the others
//! to the data.
//!
//! # Residual (`k` ≤ 6 rows)
//!
//! With the prior mean `Z`, the error `e = Log(Z⁻¹ T)` (`[ω; v]`, radians and metres, in the
//! tangent space at `Z`, i.e. the child frame) and `U` a 6×k matrix with orthonormal columns
//! (the held directions):
//!
//! ```text
//! r = Uᵀ e,    ∂r/∂δ = Uᵀ Jr⁻¹(e)          (right perturbation T ← T · Exp(δ))
//! ```
//!
//! The noise is isotropic with standard deviation `σ` per held direction (the unit of each
//! direction is radians or metres according to which block of `[ω; v]` it lies in; a direction
//! mixing both has mixed units, so callers hold rotation and translation directions
//! separately).

use nalgebra::{DMatrix, DMatrixViewMut, Vector6};
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// `Uᵀ Log(Z⁻¹ T)`; see the module documentation.
/// Why [`DirectionalPriorSE3::new`] refused its arguments.
#[derive(Clone, Debug, thiserror::Error)]
pub enum DirectionalPriorError {
    /// No direction, or more than six.
    #[error("a directional prior holds 1 to 6 directions, got {0}")]
    DirectionCount(usize),
    /// Direction `i` is zero, not finite or in the span of the previous ones.
    #[error("direction {0} is zero, not finite or depends on the previous ones")]
    Dependent(usize),
    /// The standard deviation makes no noise model (`σ ≤ 0` or not finite).
    #[error(transparent)]
    Noise(#[from] rigcal_engine::NoiseError),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DirectionalPriorSE3 {
    #[serde(flatten)]
    core: FactorCore<[Key; 1]>,
    /// The prior mean `Z`.
    pub measured: SE3,
    /// The held directions (columns of `U`, unit, orthogonal).
    pub directions: Vec<[f64; 6]>,
}

impl DirectionalPriorSE3 {
    /// Holds `directions` (orthonormalized here) of `key` at `measured` with standard deviation
    /// `sigma`. Errors: no direction, more than 6, a zero or dependent direction, `sigma ≤ 0`.
    pub fn new(
        key: Key,
        measured: SE3,
        directions: &[Vector6<f64>],
        sigma: f64,
    ) -> Result<Self, DirectionalPriorError> {
        if directions.is_empty() || directions.len() > 6 {
            return Err(DirectionalPriorError::DirectionCount(directions.len()));
        }
        let mut basis: Vec<Vector6<f64>> = Vec::new();
        for (i, d) in directions.iter().enumerate() {
            let mut v = *d;
            for b in &basis {
                v -= b * b.dot(&v);
            }
            let n = v.norm();
            if !(n.is_finite() && n > 1e-9 * d.norm().max(1e-300)) || d.norm() == 0.0 {
                return Err(DirectionalPriorError::Dependent(i));
            }
            basis.push(v / n);
        }
        let noise = NoiseModel::isotropic(basis.len(), sigma)?;
        Ok(Self {
            core: FactorCore::new([key], noise),
            measured,
            directions: basis.iter().map(|b| (*b).into()).collect(),
        })
    }

    fn u(&self) -> DMatrix<f64> {
        DMatrix::from_fn(6, self.directions.len(), |r, c| self.directions[c][r])
    }
}

#[typetag::serde]
impl Factor for DirectionalPriorSE3 {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        self.directions.len()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let t = variable_as::<SE3>(vars, 0)?;
        let e = self.measured.between(t).log();
        let u = self.u();
        let r = u.transpose() * DMatrix::from_column_slice(6, 1, e.as_slice());
        residual.copy_from_slice(r.as_slice());
        if let Some(mut jac) = jacobian {
            let jr = SE3::right_jacobian_inv(&e);
            let j = u.transpose() * DMatrix::from_column_slice(6, 6, jr.as_slice());
            jac.copy_from(&j);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rigcal_engine::numeric::check_jacobians;

    #[test]
    fn jacobians_match_central_differences() {
        let z = SE3::exp(&Vector6::new(0.2, -0.1, 0.4, 1.0, 2.0, -0.5));
        let t = SE3::exp(&Vector6::new(0.25, -0.3, 0.1, 1.2, 1.7, -0.2));
        let dirs = [Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0), Vector6::new(0.3, 0.9, 0.1, 0.0, 0.0, 0.0)];
        let f = DirectionalPriorSE3::new(Key(0), z, &dirs, 1e-3).unwrap();
        check_jacobians(&f, &[&t], 1e-6, 1e-6).unwrap();
        let mut r = [0.0; 2];
        f.evaluate(&[&z], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-15));
    }

    #[test]
    fn refuses_bad_directions() {
        let z = SE3::identity();
        assert!(DirectionalPriorSE3::new(Key(0), z, &[], 1.0).is_err());
        assert!(DirectionalPriorSE3::new(Key(0), z, &[Vector6::zeros()], 1.0).is_err());
        let d = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(DirectionalPriorSE3::new(Key(0), z, &[d, d * 2.0], 1.0).is_err());
        assert!(DirectionalPriorSE3::new(Key(0), z, &[d], 0.0).is_err());
    }
}
