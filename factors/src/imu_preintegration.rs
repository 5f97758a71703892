//! IMU preintegration on the manifold (Forster et al., "On-Manifold Preintegration for Real-Time
//! Visual-Inertial Odometry", IEEE T-RO 2017), as GTSAM's `PreintegratedImuMeasurements`.
//!
//! # Frames, units, conventions
//!
//! The navigation (world) frame `n` has a constant gravity vector `g` (m/s², e.g. `(0, 0, −9.81)`
//! for z up, `(0, 0, 0)` when the accelerometer already has gravity removed). The body frame `b`
//! is the IMU frame. A navigation state ([`NavState`]) is the pose `T_n_b` (SE(3), maps body
//! points into the world) and the velocity `v` of the body origin in the world (m/s). The
//! gyroscope measures `ω̃ = ω + b_g + η_g` (rad/s, body), the accelerometer the specific force
//! `ã = R_n_bᵀ (a − g) + b_a + η_a` (m/s², body). A bias is `[b_a; b_g]` (6, accelerometer
//! first, as GTSAM's `imuBias::ConstantBias`).
//!
//! # Preintegration (between keyframes i and j)
//!
//! With the bias `b̄` used for integration, `ω_k = ω̃_k − b̄_g`, `a_k = ã_k − b̄_a`, each sample held
//! constant over its `Δt_k` (zero-order hold, first order in `Δt_k` like GTSAM):
//!
//! ```text
//! Δp ← Δp + Δv Δt_k + ½ ΔR a_k Δt_k²
//! Δv ← Δv + ΔR a_k Δt_k
//! ΔR ← ΔR Exp(ω_k Δt_k)                                       (starting from I, 0, 0)
//! ```
//!
//! so that, for the true bias, `R_j = R_i ΔR`, `v_j = v_i + g Δt + R_i Δv`,
//! `p_j = p_i + v_i Δt + ½ g Δt² + R_i Δp` ([`PreintegratedImu::predict`]).
//!
//! # Bias correction
//!
//! A different bias `b = b̄ + δb` is applied to first order (Forster eq. 44):
//! `ΔR(b) ≈ ΔR Exp(∂R/∂b_g δb_g)`, `Δv(b) ≈ Δv + ∂v/∂b_a δb_a + ∂v/∂b_g δb_g`, and the same for `Δp`.
//! The Jacobians follow the recursion (with `ΔR`, `∂R/∂b_g` taken before the update,
//! `Jr_k = Jr(ω_k Δt_k)`):
//!
//! ```text
//! ∂p/∂b_a ← ∂p/∂b_a + ∂v/∂b_a Δt_k − ½ ΔR Δt_k²
//! ∂p/∂b_g ← ∂p/∂b_g + ∂v/∂b_g Δt_k − ½ ΔR [a_k]× ∂R/∂b_g Δt_k²
//! ∂v/∂b_a ← ∂v/∂b_a − ΔR Δt_k
//! ∂v/∂b_g ← ∂v/∂b_g − ΔR [a_k]× ∂R/∂b_g Δt_k
//! ∂R/∂b_g ← Exp(ω_k Δt_k)ᵀ ∂R/∂b_g − Jr_k Δt_k
//! ```
//!
//! # Covariance
//!
//! The 9×9 covariance `Σ` of the preintegration error `[δφ; δv; δp]` (rotation first, radians,
//! m/s, m; `ΔR̃ = ΔR Exp(δφ)`) is propagated with the discrete model
//!
//! ```text
//! Σ ← A Σ Aᵀ + B_g (σ_g²/Δt_k) B_gᵀ + B_a (σ_a²/Δt_k) B_aᵀ + diag(0, 0, σ_i² Δt_k I)
//! A = [ Exp(ω_k Δt_k)ᵀ          0      0 ]    B_g = [ Jr_k Δt_k ]    B_a = [ 0           ]
//!     [ −ΔR [a_k]× Δt_k         I      0 ]          [ 0         ]          [ ΔR Δt_k     ]
//!     [ −½ ΔR [a_k]× Δt_k²   I Δt_k    I ]          [ 0         ]          [ ½ ΔR Δt_k²  ]
//! ```
//!
//! where `σ_g` (rad/s/√Hz) and `σ_a` (m/s²/√Hz) are the continuous white-noise densities
//! (Kalibr's `gyroscope_noise_density`, `accelerometer_noise_density`; GTSAM's
//! `gyroscopeCovariance = σ_g² I`, `accelerometerCovariance = σ_a² I`) so the discrete sample
//! noise is `σ/√Δt_k`, and `σ_i` is GTSAM's integration noise (`integrationCovariance = σ_i² I`,
//! m/s/√Hz on the position's rate). The factor in [`crate::imu_factor`] uses `Σ` (reordered to
//! its residual `[r_ΔR; r_Δv; r_Δp]`, which is the same order) as its noise.

use nalgebra::{Matrix3, SMatrix, Vector3, Vector6};
use rigcal_engine::lie::hat;
use rigcal_engine::{SE3, SO3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A 9×9 matrix (covariance of `[δφ; δv; δp]`).
pub type Matrix9 = SMatrix<f64, 9, 9>;

/// Why a preintegration could not be set up, integrated or turned into a factor.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ImuError {
    /// A parameter is negative or not finite.
    #[error("IMU parameter {name} is {value}; expected a finite value ≥ 0")]
    BadParameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A measurement is not finite or its time step is not a finite positive number.
    #[error("IMU measurement {index}: {reason}")]
    BadMeasurement {
        /// Number of samples integrated before this one.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Nothing was integrated (the factor would constrain nothing).
    #[error("no IMU measurement was integrated")]
    Empty,
    /// The preintegrated covariance is not positive definite (e.g. zero noise densities).
    #[error("preintegrated covariance is not usable as a noise model: {0}")]
    Covariance(String),
}

/// Parameters of a preintegration (see the module documentation for units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImuParams {
    /// Gravity in the navigation frame, m/s² (e.g. `(0, 0, −9.81)` for z up).
    pub gravity: Vector3<f64>,
    /// Accelerometer white-noise density `σ_a`, m/s²/√Hz.
    pub accel_noise_density: f64,
    /// Gyroscope white-noise density `σ_g`, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Integration noise `σ_i` (GTSAM's `integrationCovariance = σ_i² I`), m/s/√Hz.
    pub integration_sigma: f64,
}

impl ImuParams {
    /// Parameters with gravity `(0, 0, −g)` (world z up, as the rig simulator).
    pub fn z_up(g: f64, accel_noise_density: f64, gyro_noise_density: f64, integration_sigma: f64) -> Self {
        Self { gravity: Vector3::new(0.0, 0.0, -g), accel_noise_density, gyro_noise_density, integration_sigma }
    }

    /// Checks that every value is finite and the densities are ≥ 0.
    pub fn validate(&self) -> Result<(), ImuError> {
        for (k, &g) in self.gravity.iter().enumerate() {
            if !g.is_finite() {
                return Err(ImuError::BadParameter { name: ["gravity.x", "gravity.y", "gravity.z"][k], value: g });
            }
        }
        for (name, value) in [
            ("accel_noise_density", self.accel_noise_density),
            ("gyro_noise_density", self.gyro_noise_density),
            ("integration_sigma", self.integration_sigma),
        ] {
            if !value.is_finite() || value < 0.0 {
                return Err(ImuError::BadParameter { name, value });
            }
        }
        Ok(())
    }
}

/// A navigation state: pose `T_n_b` and the world velocity of the body origin (m/s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavState {
    /// `T_n_b` (maps body points into the navigation frame).
    pub pose: SE3,
    /// Velocity of the body origin in the navigation frame, m/s.
    pub velocity: Vector3<f64>,
}

impl NavState {
    /// A state from its pose and velocity.
    pub fn new(pose: SE3, velocity: Vector3<f64>) -> Self {
        Self { pose, velocity }
    }
}

/// The preintegrated measurement between two keyframes. See the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreintegratedImu {
    params: ImuParams,
    /// Bias `[b_a; b_g]` the measurements were corrected with.
    bias_hat: Vector6<f64>,
    delta_t: f64,
    delta_r: SO3,
    delta_v: Vector3<f64>,
    delta_p: Vector3<f64>,
    /// Covariance of `[δφ; δv; δp]`.
    covariance: Matrix9,
    d_r_d_bg: Matrix3<f64>,
    d_v_d_ba: Matrix3<f64>,
    d_v_d_bg: Matrix3<f64>,
    d_p_d_ba: Matrix3<f64>,
    d_p_d_bg: Matrix3<f64>,
    samples: usize,
}

impl PreintegratedImu {
    /// An empty preintegration with parameters `params` and integration bias `bias_hat`
    /// (`[b_a; b_g]`). Errors if a parameter or the bias is not finite (or a density < 0).
    pub fn new(params: ImuParams, bias_hat: Vector6<f64>) -> Result<Self, ImuError> {
        params.validate()?;
        if let Some(k) = bias_hat.iter().position(|b| !b.is_finite()) {
            return Err(ImuError::BadParameter { name: "bias_hat", value: bias_hat[k] });
        }
        Ok(Self {
            params,
            bias_hat,
            delta_t: 0.0,
            delta_r: SO3::identity(),
            delta_v: Vector3::zeros(),
            delta_p: Vector3::zeros(),
            covariance: Matrix9::zeros(),
            d_r_d_bg: Matrix3::zeros(),
            d_v_d_ba: Matrix3::zeros(),
            d_v_d_bg: Matrix3::zeros(),
            d_p_d_ba: Matrix3::zeros(),
            d_p_d_bg: Matrix3::zeros(),
            samples: 0,
        })
    }

    /// Clears the integration and sets a new integration bias (GTSAM's
    /// `resetIntegrationAndSetBias`).
    pub fn reset(&mut self, bias_hat: Vector6<f64>) -> Result<(), ImuError> {
        *self = Self::new(self.params.clone(), bias_hat)?;
        Ok(())
    }

    /// Integrates one sample: specific force `acc` (m/s², body), angular rate `gyro` (rad/s,
    /// body), held for `dt` seconds. Errors (leaving `self` unchanged) if `dt` is not a finite
    /// positive number or a measurement is not finite.
    pub fn integrate(&mut self, acc: &Vector3<f64>, gyro: &Vector3<f64>, dt: f64) -> Result<(), ImuError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ImuError::BadMeasurement { index: self.samples, reason: format!("dt = {dt}; expected > 0") });
        }
        if !acc.iter().chain(gyro.iter()).all(|x| x.is_finite()) {
            return Err(ImuError::BadMeasurement {
                index: self.samples,
                reason: format!("non-finite acc {:?} or gyro {:?}", acc.as_slice(), gyro.as_slice()),
            });
        }
        let a = acc - self.bias_hat.fixed_rows::<3>(0);
        let w = gyro - self.bias_hat.fixed_rows::<3>(3);
        let theta = w * dt;
        let inc = SO3::exp(&theta);
        let inc_t = inc.matrix().transpose();
        let jr = SO3::right_jacobian(&theta);
        let r = self.delta_r.matrix();
        let ra_hat = r * hat(&a);
        let dt2 = dt * dt;

        // Bias Jacobians (with the ΔR and ∂R/∂b_g before this step).
        self.d_p_d_ba += self.d_v_d_ba * dt - r * (0.5 * dt2);
        self.d_p_d_bg += self.d_v_d_bg * dt - ra_hat * self.d_r_d_bg * (0.5 * dt2);
        self.d_v_d_ba -= r * dt;
        self.d_v_d_bg -= ra_hat * self.d_r_d_bg * dt;
        self.d_r_d_bg = inc_t * self.d_r_d_bg - jr * dt;

        // Covariance.
        let mut a_mat = Matrix9::identity();
        a_mat.fixed_view_mut::<3, 3>(0, 0).copy_from(&inc_t);
        a_mat.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-ra_hat * dt));
        a_mat.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-ra_hat * (0.5 * dt2)));
        a_mat.fixed_view_mut::<3, 3>(6, 3).copy_from(&(Matrix3::identity() * dt));
        let mut b_g = SMatrix::<f64, 9, 3>::zeros();
        b_g.fixed_view_mut::<3, 3>(0, 0).copy_from(&(jr * dt));
        let mut b_a = SMatrix::<f64, 9, 3>::zeros();
        b_a.fixed_view_mut::<3, 3>(3, 0).copy_from(&(r * dt));
        b_a.fixed_view_mut::<3, 3>(6, 0).copy_from(&(r * (0.5 * dt2)));
        let var_g = self.params.gyro_noise_density.powi(2) / dt;
        let var_a = self.params.accel_noise_density.powi(2) / dt;
        let mut cov =
            a_mat * self.covariance * a_mat.transpose() + b_g * b_g.transpose() * var_g + b_a * b_a.transpose() * var_a;
        let var_i = self.params.integration_sigma.powi(2) * dt;
        for k in 6..9 {
            cov[(k, k)] += var_i;
        }
        self.covariance = (cov + cov.transpose()) * 0.5;

        // The increments.
        self.delta_p += self.delta_v * dt + r * a * (0.5 * dt2);
        self.delta_v += r * a * dt;
        self.delta_r = self.delta_r.compose(&inc);
        self.delta_t += dt;
        self.samples += 1;
        Ok(())
    }

    /// The increments corrected to first order for the bias `bias` (`[b_a; b_g]`):
    /// `(ΔR(b), Δv(b), Δp(b))`.
    pub fn corrected_deltas(&self, bias: &Vector6<f64>) -> (SO3, Vector3<f64>, Vector3<f64>) {
        let db = bias - self.bias_hat;
        let dba = db.fixed_rows::<3>(0).into_owned();
        let dbg = db.fixed_rows::<3>(3).into_owned();
        let r = self.delta_r.compose(&SO3::exp(&(self.d_r_d_bg * dbg)));
        let v = self.delta_v + self.d_v_d_ba * dba + self.d_v_d_bg * dbg;
        let p = self.delta_p + self.d_p_d_ba * dba + self.d_p_d_bg * dbg;
        (r, v, p)
    }

    /// The state at `j` predicted from the state at `i` and the bias `bias` (`[b_a; b_g]`),
    /// with the first-order bias correction (see the module documentation).
    pub fn predict(&self, state_i: &NavState, bias: &Vector6<f64>) -> NavState {
        let (dr, dv, dp) = self.corrected_deltas(bias);
        let ri = state_i.pose.rotation;
        let t = self.delta_t;
        let g = self.params.gravity;
        let rotation = ri.compose(&dr);
        let velocity = state_i.velocity + g * t + ri.act(&dv);
        let position = state_i.pose.translation + state_i.velocity * t + g * (0.5 * t * t) + ri.act(&dp);
        NavState { pose: SE3::new(rotation, position), velocity }
    }

    /// The parameters.
    pub fn params(&self) -> &ImuParams {
        &self.params
    }
    /// The bias `[b_a; b_g]` the measurements were integrated with.
    pub fn bias_hat(&self) -> &Vector6<f64> {
        &self.bias_hat
    }
    /// Total integrated time `Δt = Σ Δt_k`, seconds.
    pub fn delta_t(&self) -> f64 {
        self.delta_t
    }
    /// Number of samples integrated.
    pub fn samples(&self) -> usize {
        self.samples
    }
    /// `ΔR` at the integration bias.
    pub fn delta_r(&self) -> &SO3 {
        &self.delta_r
    }
    /// `Δv` at the integration bias (m/s, frame of keyframe i).
    pub fn delta_v(&self) -> &Vector3<f64> {
        &self.delta_v
    }
    /// `Δp` at the integration bias (m, frame of keyframe i).
    pub fn delta_p(&self) -> &Vector3<f64> {
        &self.delta_p
    }
    /// The 9×9 covariance of `[δφ; δv; δp]`.
    pub fn covariance(&self) -> &Matrix9 {
        &self.covariance
    }
    /// `∂ΔR/∂b_g` (right-perturbation Jacobian, 3×3).
    pub fn d_r_d_bg(&self) -> &Matrix3<f64> {
        &self.d_r_d_bg
    }
    /// `∂Δv/∂b_a`.
    pub fn d_v_d_ba(&self) -> &Matrix3<f64> {
        &self.d_v_d_ba
    }
    /// `∂Δv/∂b_g`.
    pub fn d_v_d_bg(&self) -> &Matrix3<f64> {
        &self.d_v_d_bg
    }
    /// `∂Δp/∂b_a`.
    pub fn d_p_d_ba(&self) -> &Matrix3<f64> {
        &self.d_p_d_ba
    }
    /// `∂Δp/∂b_g`.
    pub fn d_p_d_bg(&self) -> &Matrix3<f64> {
        &self.d_p_d_bg
    }
}
