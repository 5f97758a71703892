//! IMU bias random walk between the biases of two keyframes.
//!
//! Variables `(b_i, b_j)`, each a 6-dimensional `VectorVariable` `[b_a; b_g]` (m/s², rad/s, the
//! order of GTSAM's `imuBias::ConstantBias`). Residual (6) and Jacobians:
//!
//! ```text
//! r = b_j − b_i,      ∂r/∂b_i = −I,      ∂r/∂b_j = I
//! ```
//!
//! For the continuous random-walk densities `B_a` (m/s³/√Hz) and `B_g` (rad/s²/√Hz, Kalibr's
//! `*_random_walk`, GTSAM's `biasAccCovariance = B_a² I`, `biasOmegaCovariance = B_g² I`) over
//! `Δt` seconds the covariance is `diag(B_a² Δt I₃, B_g² Δt I₃)` ([`ImuBiasRandomWalk::new`]);
//! [`ImuBiasRandomWalk::with_noise`] takes any noise model instead (GTSAM's `ImuFactorsExample`
//! uses a `BetweenFactor<ConstantBias>` with zero measurement and an isotropic σ, which is this
//! factor with that noise).

use crate::imu_preintegration::ImuError;
use nalgebra::DMatrixViewMut;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, VectorVariable};
use serde::{Deserialize, Serialize};

/// `b_j − b_i` with the random-walk covariance; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImuBiasRandomWalk {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
}

impl ImuBiasRandomWalk {
    /// The random walk over `dt` seconds with densities `accel_random_walk` (m/s³/√Hz) and
    /// `gyro_random_walk` (rad/s²/√Hz). Errors unless all three are finite and positive.
    pub fn new(
        bias_i: Key,
        bias_j: Key,
        accel_random_walk: f64,
        gyro_random_walk: f64,
        dt: f64,
    ) -> Result<Self, ImuError> {
        for (name, value) in
            [("accel_random_walk", accel_random_walk), ("gyro_random_walk", gyro_random_walk), ("dt", dt)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(ImuError::BadParameter { name, value });
            }
        }
        let (sa, sg) = (accel_random_walk * dt.sqrt(), gyro_random_walk * dt.sqrt());
        let noise = NoiseModel::diagonal(&[sa, sa, sa, sg, sg, sg]).map_err(|e| ImuError::Covariance(e.to_string()))?;
        Ok(Self { core: FactorCore::new([bias_i, bias_j], noise) })
    }

    /// The same residual with any 6-dimensional noise model. Errors if its dimension is not 6.
    pub fn with_noise(bias_i: Key, bias_j: Key, noise: NoiseModel) -> Result<Self, ImuError> {
        if noise.dim() != 6 {
            return Err(ImuError::Covariance(format!("noise model has dimension {}, expected 6", noise.dim())));
        }
        Ok(Self { core: FactorCore::new([bias_i, bias_j], noise) })
    }
}

fn bias<'a>(vars: &[&'a dyn Variable], index: usize) -> Result<&'a VectorVariable, FactorError> {
    let v = variable_as::<VectorVariable>(vars, index)?;
    if v.0.len() != 6 {
        return Err(FactorError::Undefined(format!("bias has dimension {}, expected 6", v.0.len())));
    }
    Ok(v)
}

#[typetag::serde]
impl Factor for ImuBiasRandomWalk {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let bi = bias(vars, 0)?;
        let bj = bias(vars, 1)?;
        for (k, r) in residual.iter_mut().enumerate() {
            *r = bj.0[k] - bi.0[k];
        }
        if let Some(mut jac) = jacobian {
            jac.fill(0.0);
            for k in 0..6 {
                jac[(k, k)] = -1.0;
                jac[(k, 6 + k)] = 1.0;
            }
        }
        Ok(())
    }
}
