//! Test factors shared by the engine's integration tests.
//!
//! [`LinearFactor`]: `r = Σ_i A_i x_i − z` over vector variables, with constant Jacobians
//! `A_i`. Linear-Gaussian problems (exact from any linearization point), coordinate differences
//! that leave chosen coordinates unmeasured (rank-deficient systems) and gauge-free chains are
//! all instances of it.
//!
//! [`NumericBetween`]: the SE(3) relative pose `Log(Z⁻¹ T_i⁻¹ T_j)` with central-difference
//! Jacobians (the engine must not depend on the factors crate, so its tests carry their own).

#![allow(dead_code)]

use nalgebra::{DMatrix, DMatrixViewMut, DVector};
use rigcal_engine::factor::variable_as;
use rigcal_engine::numeric::central_difference_jacobian;
use rigcal_engine::{Factor, FactorError, Key, NoiseModel, Variable, VectorVariable, SE3};
use serde::{Deserialize, Serialize};

/// `r = Σ_i A_i x_i − z` (module documentation).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LinearFactor {
    /// One key per `A_i`.
    pub keys: Vec<Key>,
    /// `A_i`: rows = residual dimension, columns = the variable's dimension.
    pub a: Vec<DMatrix<f64>>,
    /// `z`.
    pub z: DVector<f64>,
    /// The noise.
    pub noise: NoiseModel,
}

impl LinearFactor {
    /// `x_j[c] − x_i[c] − z` for the coordinates `coords` of two vectors of dimensions
    /// `(dim_i, dim_j)` (keys `[i, j]`), or `x_i[c] − z` for one key; isotropic `σ`.
    pub fn coordinate_difference(keys: &[Key], dims: &[usize], coords: &[usize], z: f64, sigma: f64) -> Self {
        let select = |dim: usize, sign: f64| {
            let mut s = DMatrix::zeros(coords.len(), dim);
            for (r, &c) in coords.iter().enumerate() {
                s[(r, c)] = sign;
            }
            s
        };
        let a = match keys.len() {
            1 => vec![select(dims[0], 1.0)],
            _ => vec![select(dims[0], -1.0), select(dims[1], 1.0)],
        };
        Self {
            keys: keys.to_vec(),
            a,
            z: DVector::from_element(coords.len(), z),
            noise: NoiseModel::isotropic(coords.len(), sigma).expect("positive σ"),
        }
    }
}

#[typetag::serde(name = "EngineTestLinearFactor")]
impl Factor for LinearFactor {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.z.len()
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
        let mut r = -self.z.clone();
        for (i, a) in self.a.iter().enumerate() {
            let x = variable_as::<VectorVariable>(vars, i)?;
            r += a * &x.0;
        }
        residual.copy_from_slice(r.as_slice());
        if let Some(mut j) = jacobian {
            let mut o = 0;
            for a in &self.a {
                j.columns_mut(o, a.ncols()).copy_from(a);
                o += a.ncols();
            }
        }
        Ok(())
    }
}

/// `r = Log(z⁻¹ · x_i⁻¹ x_j)` on two SE(3) variables, central-difference Jacobian (module
/// documentation).
#[derive(Debug, Serialize, Deserialize)]
pub struct NumericBetween {
    /// `[x_i, x_j]`.
    pub keys: [Key; 2],
    /// The measured relative pose.
    pub z: SE3,
    /// Its noise.
    pub noise: NoiseModel,
}

impl NumericBetween {
    fn residual(&self, vars: &[&dyn Variable], out: &mut [f64]) -> Result<(), FactorError> {
        let xi = variable_as::<SE3>(vars, 0)?;
        let xj = variable_as::<SE3>(vars, 1)?;
        out.copy_from_slice(self.z.between(&xi.between(xj)).log().as_slice());
        Ok(())
    }
}

#[typetag::serde(name = "EngineTestNumericBetweenSE3")]
impl Factor for NumericBetween {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        6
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
        self.residual(vars, residual)?;
        if let Some(j) = jacobian {
            central_difference_jacobian(vars, 6, 1e-6, j, |v, out| self.residual(v, out))?;
        }
        Ok(())
    }
}
