//! The IMU factor: a preintegrated IMU measurement ([`PreintegratedImu`]) between two navigation
//! states and the bias at the first (Forster et al. 2017; GTSAM's `ImuFactor`).
//!
//! # Variables
//!
//! [`ImuFactor`]: `(T_n_bi: SE3, v_i: Vector(3), T_n_bj: SE3, v_j: Vector(3), b_i: Vector(6))`
//! with poses of the IMU (body) in the navigation frame, world velocities of the IMU origin (m/s)
//! and the bias `b = [b_a; b_g]` (m/s², rad/s). Poses are perturbed on the right,
//! `T ← T Exp([φ; ρ])`, so at `δ = 0` `R ← R Exp(φ)` and `p ← p + R ρ`; velocities and bias
//! additively.
//!
//! # Residual (9: `[r_ΔR; r_Δv; r_Δp]`, rad, m/s, m)
//!
//! With `Δt`, gravity `g`, the bias-corrected increments `ΔR̄, Δv̄, Δp̄` of
//! [`PreintegratedImu::corrected_deltas`] at `b_i`:
//!
//! ```text
//! r_ΔR = Log(ΔR̄ᵀ R_iᵀ R_j)
//! r_Δv = R_iᵀ (v_j − v_i − g Δt) − Δv̄
//! r_Δp = R_iᵀ (p_j − p_i − v_i Δt − ½ g Δt²) − Δp̄
//! ```
//!
//! The noise model is the preintegrated covariance (same order). Jacobians (`E = ΔR̄ᵀ R_iᵀ R_j`,
//! `φ_b = ∂R/∂b_g δb_g`, `x_v`, `x_p` the vectors inside `R_iᵀ(·)`):
//!
//! ```text
//! ∂r_ΔR/∂φ_i = −Jr⁻¹(r_ΔR) R_jᵀ R_i      ∂r_ΔR/∂φ_j = Jr⁻¹(r_ΔR)
//! ∂r_ΔR/∂b_g = −Jr⁻¹(r_ΔR) Eᵀ Jr(φ_b) ∂R/∂b_g
//! ∂r_Δv/∂φ_i = [R_iᵀ x_v]×   ∂r_Δv/∂v_i = −R_iᵀ   ∂r_Δv/∂v_j = R_iᵀ   ∂r_Δv/∂b = −[∂v/∂b_a, ∂v/∂b_g]
//! ∂r_Δp/∂φ_i = [R_iᵀ x_p]×   ∂r_Δp/∂ρ_i = −I     ∂r_Δp/∂ρ_j = R_iᵀ R_j   ∂r_Δp/∂v_i = −R_iᵀ Δt
//! ∂r_Δp/∂b = −[∂p/∂b_a, ∂p/∂b_g]
//! ```
//!
//! # With an extrinsic
//!
//! [`ImuFactorWithExtrinsic`] takes the poses of another body frame (e.g. the LiDAR,
//! `T_n_li`) and the extrinsic `T_body_imu` (SE3, sixth key), and evaluates the residual above at
//! the IMU poses `T_n_imu = T_n_body · T_body_imu`. The velocities stay those of the IMU origin.
//! Chain rule: `T Exp(δ) X = T X Exp(Ad(X⁻¹) δ)`, so `∂r/∂δ_body = ∂r/∂δ_imu · Ad(X⁻¹)` and
//! `∂r/∂δ_X = ∂r/∂δ_imu,i + ∂r/∂δ_imu,j`.

use crate::imu_preintegration::{ImuError, PreintegratedImu};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, SMatrix, Vector3, Vector6};
use rigcal_engine::factor::variable_as;
use rigcal_engine::lie::hat;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, VectorVariable, SE3, SO3};
use serde::{Deserialize, Serialize};

/// Residual and Jacobian blocks of the IMU residual at IMU poses.
struct ImuResidual {
    r: SMatrix<f64, 9, 1>,
    /// Columns: pose_i (6), v_i (3), pose_j (6), v_j (3), bias (6).
    jac: SMatrix<f64, 9, 24>,
}

fn vector3(vars: &[&dyn Variable], index: usize, what: &str) -> Result<Vector3<f64>, FactorError> {
    let v = variable_as::<VectorVariable>(vars, index)?;
    if v.0.len() != 3 {
        return Err(FactorError::Undefined(format!("{what} has dimension {}, expected 3", v.0.len())));
    }
    Ok(Vector3::new(v.0[0], v.0[1], v.0[2]))
}

fn bias6(vars: &[&dyn Variable], index: usize) -> Result<Vector6<f64>, FactorError> {
    let v = variable_as::<VectorVariable>(vars, index)?;
    if v.0.len() != 6 {
        return Err(FactorError::Undefined(format!("bias has dimension {}, expected 6", v.0.len())));
    }
    Ok(Vector6::from_column_slice(v.0.as_slice()))
}

fn noise_from(pim: &PreintegratedImu) -> Result<NoiseModel, ImuError> {
    if pim.samples() == 0 {
        return Err(ImuError::Empty);
    }
    let c = pim.covariance();
    let cov = DMatrix::from_fn(9, 9, |r, k| c[(r, k)]);
    NoiseModel::from_covariance(&cov).map_err(|e| ImuError::Covariance(e.to_string()))
}

fn imu_residual(
    pim: &PreintegratedImu,
    ti: &SE3,
    vi: &Vector3<f64>,
    tj: &SE3,
    vj: &Vector3<f64>,
    bias: &Vector6<f64>,
    want_jacobian: bool,
) -> ImuResidual {
    let (dr, dv, dp) = pim.corrected_deltas(bias);
    let t = pim.delta_t();
    let g = pim.params().gravity;
    let ri = ti.rotation.matrix();
    let rit = ri.transpose();
    let rj = tj.rotation.matrix();
    let e = dr.inverse().compose(&ti.rotation.inverse()).compose(&tj.rotation);
    let r_r = e.log();
    let x_v = vj - vi - g * t;
    let x_p = tj.translation - ti.translation - vi * t - g * (0.5 * t * t);
    let r_v = rit * x_v - dv;
    let r_p = rit * x_p - dp;
    let mut r = SMatrix::<f64, 9, 1>::zeros();
    r.fixed_rows_mut::<3>(0).copy_from(&r_r);
    r.fixed_rows_mut::<3>(3).copy_from(&r_v);
    r.fixed_rows_mut::<3>(6).copy_from(&r_p);
    let mut jac = SMatrix::<f64, 9, 24>::zeros();
    if want_jacobian {
        let jr_inv = SO3::right_jacobian_inv(&r_r);
        let dbg = (bias - pim.bias_hat()).fixed_rows::<3>(3).into_owned();
        let phi_b = pim.d_r_d_bg() * dbg;
        let eye = Matrix3::identity();
        // Rotation rows.
        jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-jr_inv * rj.transpose() * ri));
        jac.fixed_view_mut::<3, 3>(0, 9).copy_from(&jr_inv);
        jac.fixed_view_mut::<3, 3>(0, 21)
            .copy_from(&(-jr_inv * e.matrix().transpose() * SO3::right_jacobian(&phi_b) * pim.d_r_d_bg()));
        // Velocity rows.
        jac.fixed_view_mut::<3, 3>(3, 0).copy_from(&hat(&(rit * x_v)));
        jac.fixed_view_mut::<3, 3>(3, 6).copy_from(&(-rit));
        jac.fixed_view_mut::<3, 3>(3, 15).copy_from(&rit);
        jac.fixed_view_mut::<3, 3>(3, 18).copy_from(&(-pim.d_v_d_ba()));
        jac.fixed_view_mut::<3, 3>(3, 21).copy_from(&(-pim.d_v_d_bg()));
        // Position rows.
        jac.fixed_view_mut::<3, 3>(6, 0).copy_from(&hat(&(rit * x_p)));
        jac.fixed_view_mut::<3, 3>(6, 3).copy_from(&(-eye));
        jac.fixed_view_mut::<3, 3>(6, 6).copy_from(&(-rit * t));
        jac.fixed_view_mut::<3, 3>(6, 12).copy_from(&(rit * rj));
        jac.fixed_view_mut::<3, 3>(6, 18).copy_from(&(-pim.d_p_d_ba()));
        jac.fixed_view_mut::<3, 3>(6, 21).copy_from(&(-pim.d_p_d_bg()));
    }
    ImuResidual { r, jac }
}

/// The preintegrated IMU factor on `(pose_i, vel_i, pose_j, vel_j, bias_i)`; see the module
/// documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImuFactor {
    #[serde(flatten)]
    core: FactorCore<[Key; 5]>,
    /// The preintegrated measurement.
    pub preintegrated: PreintegratedImu,
}

impl ImuFactor {
    /// A factor from a preintegration between keyframes i and j. Errors if nothing was
    /// integrated or the covariance is not positive definite.
    pub fn new(
        pose_i: Key,
        vel_i: Key,
        pose_j: Key,
        vel_j: Key,
        bias_i: Key,
        preintegrated: PreintegratedImu,
    ) -> Result<Self, ImuError> {
        let noise = noise_from(&preintegrated)?;
        Ok(Self { core: FactorCore::new([pose_i, vel_i, pose_j, vel_j, bias_i], noise), preintegrated })
    }
}

#[typetag::serde]
impl Factor for ImuFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        9
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let ti = variable_as::<SE3>(vars, 0)?;
        let vi = vector3(vars, 1, "velocity i")?;
        let tj = variable_as::<SE3>(vars, 2)?;
        let vj = vector3(vars, 3, "velocity j")?;
        let b = bias6(vars, 4)?;
        let out = imu_residual(&self.preintegrated, ti, &vi, tj, &vj, &b, jacobian.is_some());
        residual.copy_from_slice(out.r.as_slice());
        if let Some(mut jac) = jacobian {
            jac.fixed_view_mut::<9, 24>(0, 0).copy_from(&out.jac);
        }
        Ok(())
    }
}

/// The IMU factor on the poses of another body frame through the extrinsic `T_body_imu`:
/// keys `(T_n_body_i, vel_i, T_n_body_j, vel_j, bias_i, T_body_imu)`; velocities are the IMU
/// origin's. See the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ImuFactorWithExtrinsic {
    #[serde(flatten)]
    core: FactorCore<[Key; 6]>,
    /// The preintegrated measurement (in the IMU frame).
    pub preintegrated: PreintegratedImu,
}

impl ImuFactorWithExtrinsic {
    /// A factor between body poses `pose_i`, `pose_j` with the extrinsic `T_body_imu` at key
    /// `extrinsic`. Errors as [`ImuFactor::new`].
    pub fn new(
        pose_i: Key,
        vel_i: Key,
        pose_j: Key,
        vel_j: Key,
        bias_i: Key,
        extrinsic: Key,
        preintegrated: PreintegratedImu,
    ) -> Result<Self, ImuError> {
        let noise = noise_from(&preintegrated)?;
        Ok(Self { core: FactorCore::new([pose_i, vel_i, pose_j, vel_j, bias_i, extrinsic], noise), preintegrated })
    }
}

#[typetag::serde]
impl Factor for ImuFactorWithExtrinsic {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        9
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let bi = variable_as::<SE3>(vars, 0)?;
        let vi = vector3(vars, 1, "velocity i")?;
        let bj = variable_as::<SE3>(vars, 2)?;
        let vj = vector3(vars, 3, "velocity j")?;
        let b = bias6(vars, 4)?;
        let x = variable_as::<SE3>(vars, 5)?;
        let ti = bi.compose(x);
        let tj = bj.compose(x);
        let out = imu_residual(&self.preintegrated, &ti, &vi, &tj, &vj, &b, jacobian.is_some());
        residual.copy_from_slice(out.r.as_slice());
        if let Some(mut jac) = jacobian {
            let ad = x.inverse().adjoint();
            let ji = out.jac.fixed_view::<9, 6>(0, 0).into_owned();
            let jj = out.jac.fixed_view::<9, 6>(0, 9).into_owned();
            jac.fixed_view_mut::<9, 6>(0, 0).copy_from(&(ji * ad));
            jac.fixed_view_mut::<9, 3>(0, 6).copy_from(&out.jac.fixed_view::<9, 3>(0, 6));
            jac.fixed_view_mut::<9, 6>(0, 9).copy_from(&(jj * ad));
            jac.fixed_view_mut::<9, 3>(0, 15).copy_from(&out.jac.fixed_view::<9, 3>(0, 15));
            jac.fixed_view_mut::<9, 6>(0, 18).copy_from(&out.jac.fixed_view::<9, 6>(0, 18));
            jac.fixed_view_mut::<9, 6>(0, 24).copy_from(&(ji + jj));
        }
        Ok(())
    }
}
