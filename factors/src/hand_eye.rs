//! Hand-eye factor `A X = X B` on the LiDAR–camera extrinsic `X = T_lidar_camera`, with an
//! optional camera scale `s` and an optional time offset `δ`.
//!
//! # Measurements and frames
//!
//! One motion pair per factor, over the LiDAR stamps `t_a < t_b`:
//!
//! * LiDAR motion `A = T_world_lidar(t_a)⁻¹ T_world_lidar(t_b)` (metres), with covariance `Σ_A`
//!   (6x6, `[ω; v]`, right tangent: `A_measured = A_true · Exp(n_A)`, `n_A ~ N(0, Σ_A)`).
//! * Camera motion `B = T_c(τ_a)⁻¹ T_c(τ_b)` in the camera's own world frame and units
//!   (`t_camera = s · t_metric`, `s` = camera units per metre), with covariance `Σ_B` (same
//!   convention; translation part in camera units). Either `B` is given directly, or (with a
//!   time offset) it is interpolated on SE(3) from a stored camera-pose snippet at the camera
//!   times `τ_a = t_a − δ`, `τ_b = t_b − δ` (the convention `t_lidar = t_camera + δ`), see
//!   [`crate::pose_interpolation`].
//! * Or the other way round ([`HandEyeFactor::with_lidar_time_offset`]): the camera motion is
//!   given between two camera stamps `τ_a < τ_b` (camera poses where they were measured), and the
//!   LiDAR motion `A(δ) = L(τ_a + δ)⁻¹ L(τ_b + δ)` is interpolated from a stored LiDAR-pose
//!   snippet `L` (geodesic or cubic, [`crate::pose_interpolation::Interpolation`]).
//!
//! Why the second form: a time offset that moves queries of an interpolated trajectory moves
//! them relative to its samples, and the noise of an interpolated pose depends on where it falls
//! between two samples (geodesic: variance `((1 − α)² + α²) σ²`, half as large at mid-interval as
//! at a sample). With fixed weights the cost then prefers offsets that put the queries between
//! samples: the least-squares `δ` is biased towards half a sample period away from where the
//! noisy trajectory's samples are (errors in variables). Interpolating the trajectory with the
//! smaller, slower-varying noise (the LiDAR odometry) and keeping the noisier one (visual
//! odometry) at its own stamps removes most of it; a cubic interpolation keeps the LiDAR's
//! interpolation error (which also depends on `α`) small at 10 Hz.
//!
//! With the metric camera motion `B̃ = D_s(B) = (R_B, t_B / s)` the rigid rig gives
//! `A X = X B̃`.
//!
//! # Residual (6, `[ω; v]`, radians and metres in the camera frame at `t_b`)
//!
//! ```text
//! M = X⁻¹ A X          (the LiDAR motion seen in the camera frame)
//! E = B̃⁻¹ M = (X B̃)⁻¹ A X
//! r = Log(E)           (zero when A X = X B̃)
//! ```
//!
//! `D_s` (dividing translations by `s`) is a group automorphism of SE(3) with
//! `D_s(Exp([ω; v])) = Exp([ω; v/s])`, so a right perturbation of `B` by `η` is one of `B̃` by
//! `S η` with `S = diag(I₃, I₃ / s)`.
//!
//! # Jacobians (right perturbations, `Jr⁻¹ = Jr⁻¹(r)`)
//!
//! ```text
//! ∂r/∂X  = Jr⁻¹ (I − Ad(M⁻¹))                     X ← X Exp(d): E ← B̃⁻¹ Exp(−d) M Exp(d)
//! ∂r/∂s  = Jr⁻¹ Ad(E⁻¹) [0; R_Bᵀ t_B / s²]         B̃(s + ds) = B̃ Exp([0; −R_Bᵀ t_B / s²] ds)
//! ∂r/∂δ  = −Jr⁻¹ Ad(E⁻¹) S (Ad(B⁻¹) w_a − w_b)     T_c(τ − dδ) = T_c(τ) Exp(−w dδ)
//! ∂r/∂δ  = Jr⁻¹ Ad(X⁻¹) (u_b − Ad(A⁻¹) u_a)        (LiDAR interpolated) L(t + dδ) = L(t) Exp(u dδ)
//! ∂r/∂n_A = Jr⁻¹ Ad(X⁻¹)                          A ← A Exp(n_A)
//! ∂r/∂n_B = −Jr⁻¹ Ad(E⁻¹) S                       B ← B Exp(n_B)
//! ```
//!
//! with `w_a`, `w_b` the right-tangent velocities of the camera snippet at `τ_a`, `τ_b`: a
//! time offset `δ + dδ` moves the camera times by `−dδ`, so `B ← Exp(w_a dδ) B Exp(−w_b dδ) =
//! B Exp((Ad(B⁻¹) w_a − w_b) dδ)`. With the LiDAR interpolated, `u_a`, `u_b` are the LiDAR
//! snippet's velocities at `τ_a + δ`, `τ_b + δ`, which move by `+dδ`: `A ← Exp(−u_a dδ) A
//! Exp(u_b dδ) = A Exp((u_b − Ad(A⁻¹) u_a) dδ)`, a right perturbation of `A` that enters as
//! `∂r/∂n_A`.
//!
//! # Noise
//!
//! The residual covariance is the first-order propagation of both measurements,
//!
//! ```text
//! Σ_r = J_A Σ_A J_Aᵀ + J_B Σ_B J_Bᵀ,   J_A = ∂r/∂n_A, J_B = ∂r/∂n_B
//! ```
//!
//! evaluated at a reference `(X, s, δ)` given at construction ([`HandEyeReference`]), so the
//! weighting follows the geometry (Σ_A enters rotated by `Ad(X⁻¹)`, Σ_B's translation is divided
//! by `s`) rather than being a fixed guess. It is a constant of the factor during a solve (the
//! usual Gauss-Newton treatment of an estimate-dependent covariance); after a solve, call
//! [`HandEyeFactor::repropagate_noise`] (or [`HandEyeFactor::repropagate_noise_at`]) at the new
//! estimate and re-solve. Without a scale variable the scale is the known constant
//! `reference.scale` (1 for a metric camera); without a time-offset variable the camera motion is
//! given directly and `reference.time_offset` is unused.
//!
//! Known limitation of frozen weights: `Σ_r` depends on `s` (Σ_B's translation enters as
//! `Σ_B,t / s²`), and the minimizer of the cost with `Σ_r` held constant is not the minimizer of
//! the first-order (Sampson-type) cost `Σ rᵀ Σ_r(s)⁻¹ r`: the noisy camera translation divided by
//! `s` makes it an errors-in-variables regression whose scale is biased high by about
//! `(σ_B,t / (s ‖t_B̃‖))²` (relative; 7e-4 in `tests/hand_eye_recovery.rs`, ~0.6 σ there, and it
//! vanishes when Σ_B's translation is small). Re-propagation does not remove it; a noise model
//! that follows `s` inside the solve would.
//!
//! # Keys
//!
//! `[X, s?, δ?]`: `X` (SE3), then the scale (1-D [`rigcal_engine::VectorVariable`]) if present,
//! then the time offset (1-D, seconds) if present. Constructors: [`HandEyeFactor::new`] (`[X]`),
//! [`HandEyeFactor::with_scale`] (`[X, s]`), [`HandEyeFactor::with_time_offset`] and
//! [`HandEyeFactor::with_lidar_time_offset`] (`[X, δ]` or `[X, s, δ]`).
//!
//! At evaluation, a scale `≤ 0` or a time offset that moves a query outside its snippet gives
//! [`FactorError::Undefined`] (the solver rejects that trial step).

use crate::pose_interpolation::{
    check_covariance6, check_finite, check_pose, check_positive, noise_from_covariance6, symmetrize6, unscale_tangent,
    CalibrationInputError, PoseSnippet,
};
use nalgebra::{DMatrixViewMut, Matrix6, Vector6};
use rigcal_engine::factor::{scalar_as, variable_as};
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Values, Variable, VectorVariable, SE3};
use serde::{Deserialize, Serialize};

/// A measured relative motion with its covariance (`[ω; v]`, right tangent of the motion).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeasuredMotion {
    /// The motion `T(t_a)⁻¹ T(t_b)`.
    pub motion: SE3,
    /// Its covariance (6x6, symmetric positive definite).
    pub covariance: Matrix6<f64>,
}

impl MeasuredMotion {
    /// A motion and its covariance.
    pub fn new(motion: SE3, covariance: Matrix6<f64>) -> Self {
        Self { motion, covariance }
    }
}

/// A hand-eye residual and its Jacobians with respect to the two motions' noise
/// ([`HandEyeFactor::noise_linearization`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseLinearization {
    /// `r = Log((X B̃)⁻¹ A X)`.
    pub residual: Vector6<f64>,
    /// `∂r/∂n_A` (`A ← A Exp(n_A)`).
    pub lidar_jacobian: Matrix6<f64>,
    /// `∂r/∂n_B` (`B ← B Exp(n_B)`, translation in camera units).
    pub camera_jacobian: Matrix6<f64>,
}

/// The estimate at which a [`HandEyeFactor`]'s noise is propagated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandEyeReference {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Camera units per metre (the known scale if the factor has no scale variable).
    pub scale: f64,
    /// `δ` in seconds, `t_lidar = t_camera + δ` (unused without a time-offset variable).
    pub time_offset: f64,
}

impl HandEyeReference {
    /// A reference point.
    pub fn new(extrinsic: SE3, scale: f64, time_offset: f64) -> Self {
        Self { extrinsic, scale, time_offset }
    }
    /// A metric camera (`s = 1`) with no time offset.
    pub fn metric(extrinsic: SE3) -> Self {
        Self::new(extrinsic, 1.0, 0.0)
    }
    fn check(&self) -> Result<(), CalibrationInputError> {
        check_pose("reference extrinsic", &self.extrinsic)?;
        check_positive("reference camera scale", self.scale)?;
        check_finite("reference time offset", self.time_offset)
    }
}

/// Where the motions come from (serialized as the field `camera`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum CameraMotion {
    /// Both given directly (no time offset).
    Given { motion: SE3 },
    /// The camera motion interpolated from camera poses at `t_a − δ`, `t_b − δ`.
    Interpolated { poses: PoseSnippet, lidar_stamps: [f64; 2] },
    /// The camera motion given between camera stamps `τ_a`, `τ_b`; the LiDAR motion
    /// interpolated from LiDAR poses at `τ_a + δ`, `τ_b + δ`.
    LidarInterpolated { motion: SE3, lidar_poses: PoseSnippet, camera_stamps: [f64; 2] },
}

/// How `A` or `B` moves per unit `δ` (right tangent).
#[derive(Clone, Copy)]
enum DeltaRate {
    /// `B ← B Exp(η dδ)`.
    Camera(Vector6<f64>),
    /// `A ← A Exp(η dδ)`.
    Lidar(Vector6<f64>),
}

/// `Log((X B̃)⁻¹ A X)`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HandEyeFactor {
    #[serde(flatten)]
    core: FactorCore,
    has_scale: bool,
    lidar_motion: SE3,
    lidar_covariance: Matrix6<f64>,
    camera: CameraMotion,
    camera_covariance: Matrix6<f64>,
    reference: HandEyeReference,
}

/// Everything the residual and its Jacobians need at one point.
struct Linearization {
    r: Vector6<f64>,
    e: SE3,
    m: SE3,
    b: SE3,
    s: f64,
    jr_inv: Matrix6<f64>,
    /// The rate of `B` (`Ad(B⁻¹) w_a − w_b`) or of `A` (`u_b − Ad(A⁻¹) u_a`) per unit `δ`
    /// (time-offset variants only).
    eta_delta: Option<DeltaRate>,
}

impl HandEyeFactor {
    /// Keys `[X]`: the camera motion is metric up to the known scale `reference.scale`.
    pub fn new(
        extrinsic: Key,
        lidar: MeasuredMotion,
        camera: MeasuredMotion,
        reference: HandEyeReference,
    ) -> Result<Self, CalibrationInputError> {
        check_pose("camera motion", &camera.motion)?;
        Self::build(
            vec![extrinsic],
            false,
            lidar,
            CameraMotion::Given { motion: camera.motion },
            camera.covariance,
            reference,
        )
    }

    /// Keys `[X, s]`: the camera motion's translation is in camera units (`s` per metre).
    pub fn with_scale(
        extrinsic: Key,
        scale: Key,
        lidar: MeasuredMotion,
        camera: MeasuredMotion,
        reference: HandEyeReference,
    ) -> Result<Self, CalibrationInputError> {
        check_pose("camera motion", &camera.motion)?;
        Self::build(
            vec![extrinsic, scale],
            true,
            lidar,
            CameraMotion::Given { motion: camera.motion },
            camera.covariance,
            reference,
        )
    }

    /// Keys `[X, s, δ]` (or `[X, δ]` without a scale key): the LiDAR motion between the LiDAR
    /// stamps `t_a < t_b`, and the camera motion interpolated from `camera_poses` (camera world
    /// frame and units, camera stamps) at `t_a − δ`, `t_b − δ`, with covariance
    /// `camera_covariance` (that of the interpolated motion). The snippet must cover both
    /// camera times at the reference `δ`; it should extend by the largest expected change of
    /// `δ` on either side (see [`PoseSnippet::window`]), since a step that leaves it is rejected.
    #[allow(clippy::too_many_arguments)]
    pub fn with_time_offset(
        extrinsic: Key,
        scale: Option<Key>,
        time_offset: Key,
        lidar: MeasuredMotion,
        lidar_stamps: [f64; 2],
        camera_poses: PoseSnippet,
        camera_covariance: Matrix6<f64>,
        reference: HandEyeReference,
    ) -> Result<Self, CalibrationInputError> {
        let [ta, tb] = lidar_stamps;
        check_finite("LiDAR stamp t_a", ta)?;
        check_finite("LiDAR stamp t_b", tb)?;
        if tb <= ta {
            return Err(CalibrationInputError::BadSnippet(format!(
                "LiDAR stamps must satisfy t_a < t_b, got t_a = {ta} s, t_b = {tb} s"
            )));
        }
        let mut keys = vec![extrinsic];
        keys.extend(scale);
        keys.push(time_offset);
        Self::build(
            keys,
            scale.is_some(),
            lidar,
            CameraMotion::Interpolated { poses: camera_poses, lidar_stamps },
            camera_covariance,
            reference,
        )
    }

    /// Keys `[X, s, δ]` (or `[X, δ]` without a scale key): the camera motion `camera` (camera
    /// units, with its covariance) between the camera stamps `τ_a < τ_b`, and the LiDAR motion
    /// interpolated from `lidar_poses` (LiDAR clock, metres) at `τ_a + δ`, `τ_b + δ`, with
    /// covariance `lidar_covariance` (that of the interpolated motion). The snippet must cover
    /// both LiDAR times at the reference `δ` and should extend by the largest expected change
    /// of `δ` on either side (a step that leaves it is rejected).
    #[allow(clippy::too_many_arguments)]
    pub fn with_lidar_time_offset(
        extrinsic: Key,
        scale: Option<Key>,
        time_offset: Key,
        lidar_poses: PoseSnippet,
        camera_stamps: [f64; 2],
        lidar_covariance: Matrix6<f64>,
        camera: MeasuredMotion,
        reference: HandEyeReference,
    ) -> Result<Self, CalibrationInputError> {
        let [ta, tb] = camera_stamps;
        check_finite("camera stamp τ_a", ta)?;
        check_finite("camera stamp τ_b", tb)?;
        if tb <= ta {
            return Err(CalibrationInputError::BadSnippet(format!(
                "camera stamps must satisfy τ_a < τ_b, got τ_a = {ta} s, τ_b = {tb} s"
            )));
        }
        check_pose("camera motion", &camera.motion)?;
        reference.check()?;
        let timing = CameraMotion::LidarInterpolated { motion: camera.motion, lidar_poses, camera_stamps };
        let (a, _, _) = Self::motions(&SE3::identity(), &timing, reference.time_offset)?;
        let mut keys = vec![extrinsic];
        keys.extend(scale);
        keys.push(time_offset);
        Self::build(
            keys,
            scale.is_some(),
            MeasuredMotion::new(a, lidar_covariance),
            timing,
            camera.covariance,
            reference,
        )
    }

    fn build(
        keys: Vec<Key>,
        has_scale: bool,
        lidar: MeasuredMotion,
        camera: CameraMotion,
        camera_covariance: Matrix6<f64>,
        reference: HandEyeReference,
    ) -> Result<Self, CalibrationInputError> {
        check_pose("LiDAR motion", &lidar.motion)?;
        check_covariance6("LiDAR motion covariance", &lidar.covariance)?;
        check_covariance6("camera motion covariance", &camera_covariance)?;
        reference.check()?;
        let mut f = Self {
            core: FactorCore::new(keys, NoiseModel::unit(6)),
            has_scale,
            lidar_motion: lidar.motion,
            lidar_covariance: lidar.covariance,
            camera,
            camera_covariance,
            reference,
        };
        f.core.noise = f.propagate(&reference)?;
        Ok(f)
    }

    rigcal_engine::impl_with_robust!();

    /// The reference at which the noise was last propagated.
    pub fn reference(&self) -> &HandEyeReference {
        &self.reference
    }

    /// The measured LiDAR motion `A` (interpolated: at the time offset of construction).
    pub fn lidar_motion(&self) -> &SE3 {
        &self.lidar_motion
    }

    /// `true` if the factor has a scale variable.
    pub fn has_scale(&self) -> bool {
        self.has_scale
    }

    /// `true` if the factor has a time-offset variable.
    pub fn has_time_offset(&self) -> bool {
        !matches!(self.camera, CameraMotion::Given { .. })
    }

    /// The camera motion `B` (camera units) at time offset `δ` (ignored for a given motion).
    pub fn camera_motion(&self, time_offset: f64) -> Result<SE3, CalibrationInputError> {
        Self::motions(&self.lidar_motion, &self.camera, time_offset).map(|(_, b, _)| b)
    }

    /// The residual covariance `Σ_r` of the current noise model.
    pub fn residual_covariance(&self) -> Matrix6<f64> {
        Matrix6::from_column_slice(self.core.noise.covariance().as_slice())
    }

    /// Re-propagates `Σ_A`, `Σ_B` to the residual at a new reference (e.g. the estimate of a
    /// solve). Without a scale variable the known scale is kept.
    pub fn repropagate_noise(&mut self, reference: &HandEyeReference) -> Result<(), CalibrationInputError> {
        let mut reference = *reference;
        if !self.has_scale {
            reference.scale = self.reference.scale;
        }
        reference.check()?;
        self.core.noise = self.propagate(&reference)?;
        self.reference = reference;
        Ok(())
    }

    /// [`HandEyeFactor::repropagate_noise`] at the values of this factor's keys in `values`
    /// (a missing key or a wrong type is an error).
    pub fn repropagate_noise_at(&mut self, values: &Values) -> Result<(), CalibrationInputError> {
        let missing = |k: Key| CalibrationInputError::NonFinite { what: format!("value of variable {k} (missing)") };
        let expected = 1 + usize::from(self.has_scale) + usize::from(self.has_time_offset());
        if self.core.keys.len() != expected {
            return Err(CalibrationInputError::NotApplicable(format!(
                "hand-eye factor has {} keys, expected {expected}",
                self.core.keys.len()
            )));
        }
        let x = *values.get::<SE3>(self.core.keys[0]).ok_or_else(|| missing(self.core.keys[0]))?;
        let scalar = |k: Key| -> Result<f64, CalibrationInputError> {
            let v = values.get::<VectorVariable>(k).ok_or_else(|| missing(k))?;
            v.0.iter().next().copied().filter(|_| v.0.len() == 1).ok_or_else(|| missing(k))
        };
        let scale = if self.has_scale { scalar(self.core.keys[1])? } else { self.reference.scale };
        let time_offset = if self.has_time_offset() {
            scalar(self.core.keys[self.core.keys.len() - 1])?
        } else {
            self.reference.time_offset
        };
        self.repropagate_noise(&HandEyeReference::new(x, scale, time_offset))
    }

    /// `A`, `B` and their rate per unit `δ` (right tangent); `lidar` is the given LiDAR motion.
    fn motions(
        lidar: &SE3,
        timing: &CameraMotion,
        delta: f64,
    ) -> Result<(SE3, SE3, Option<DeltaRate>), CalibrationInputError> {
        // `what` names the query only when it fails (formatting it at every evaluation cost
        // more than the interpolation).
        let at = |poses: &PoseSnippet, t: f64, what: &dyn Fn() -> String| {
            poses.interpolate(t).map_err(|_| CalibrationInputError::NotCovered {
                what: what(),
                time: t,
                start: poses.start(),
                end: poses.end(),
            })
        };
        match timing {
            CameraMotion::Given { motion } => Ok((*lidar, *motion, None)),
            CameraMotion::Interpolated { poses, lidar_stamps: [ta, tb] } => {
                let (ca, wa) = at(poses, ta - delta, &|| format!("camera time t_a - δ (t_a = {ta} s, δ = {delta} s)"))?;
                let (cb, wb) = at(poses, tb - delta, &|| format!("camera time t_b - δ (t_b = {tb} s, δ = {delta} s)"))?;
                let b = ca.between(&cb);
                Ok((*lidar, b, Some(DeltaRate::Camera(b.inverse().adjoint() * wa - wb))))
            }
            CameraMotion::LidarInterpolated { motion, lidar_poses, camera_stamps: [ta, tb] } => {
                let (la, ua) =
                    at(lidar_poses, ta + delta, &|| format!("LiDAR time τ_a + δ (τ_a = {ta} s, δ = {delta} s)"))?;
                let (lb, ub) =
                    at(lidar_poses, tb + delta, &|| format!("LiDAR time τ_b + δ (τ_b = {tb} s, δ = {delta} s)"))?;
                let a = la.between(&lb);
                Ok((a, *motion, Some(DeltaRate::Lidar(ub - a.inverse().adjoint() * ua))))
            }
        }
    }

    fn linearize(&self, x: &SE3, s: f64, delta: f64) -> Result<Linearization, CalibrationInputError> {
        check_positive("camera scale", s)?;
        check_finite("time offset", delta)?;
        let (a, b, eta_delta) = Self::motions(&self.lidar_motion, &self.camera, delta)?;
        let bt = SE3::new(b.rotation, b.translation / s);
        let m = x.inverse().compose(&a).compose(x);
        let e = bt.between(&m);
        let r = e.log();
        Ok(Linearization { r, e, m, b, s, jr_inv: SE3::right_jacobian_inv(&r), eta_delta })
    }

    fn propagate(&self, reference: &HandEyeReference) -> Result<NoiseModel, CalibrationInputError> {
        let n = self.noise_linearization(reference)?;
        let (ja, jb) = (n.lidar_jacobian, n.camera_jacobian);
        let cov =
            symmetrize6(&(ja * self.lidar_covariance * ja.transpose() + jb * self.camera_covariance * jb.transpose()));
        noise_from_covariance6("propagated hand-eye residual covariance", &cov)
    }

    /// The residual at `reference` and its Jacobians with respect to the motions' noise,
    /// `J_A = ∂r/∂n_A` and `J_B = ∂r/∂n_B` (module documentation): what a noise model needs to
    /// say how a motion's covariance enters the residual, e.g. to estimate that noise from the
    /// residuals.
    pub fn noise_linearization(
        &self,
        reference: &HandEyeReference,
    ) -> Result<NoiseLinearization, CalibrationInputError> {
        let lin = self.linearize(&reference.extrinsic, reference.scale, reference.time_offset)?;
        Ok(NoiseLinearization {
            residual: lin.r,
            lidar_jacobian: lin.jr_inv * reference.extrinsic.inverse().adjoint(),
            camera_jacobian: -lin.jr_inv * lin.e.inverse().adjoint() * unscale_tangent(lin.s),
        })
    }
}

#[typetag::serde]
impl Factor for HandEyeFactor {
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
        let has_delta = self.has_time_offset();
        let expected = 1 + usize::from(self.has_scale) + usize::from(has_delta);
        if self.core.keys.len() != expected || vars.len() != expected {
            return Err(FactorError::Undefined(format!(
                "hand-eye factor expects {expected} variables, has {} keys and got {}",
                self.core.keys.len(),
                vars.len()
            )));
        }
        let x = variable_as::<SE3>(vars, 0)?;
        let s = if self.has_scale { scalar_as(vars, 1, "camera scale")? } else { self.reference.scale };
        let delta = if has_delta { scalar_as(vars, expected - 1, "time offset")? } else { 0.0 };
        let lin = self.linearize(x, s, delta).map_err(|e| FactorError::Undefined(e.to_string()))?;
        residual.copy_from_slice(lin.r.as_slice());
        if let Some(mut jac) = jacobian {
            let jx = lin.jr_inv * (Matrix6::identity() - lin.m.inverse().adjoint());
            jac.fixed_view_mut::<6, 6>(0, 0).copy_from(&jx);
            let jr_ad_einv = lin.jr_inv * lin.e.inverse().adjoint();
            let mut col = 6;
            if self.has_scale {
                let u = lin.b.rotation.inverse().act(&lin.b.translation) / (s * s);
                let eta = Vector6::new(0.0, 0.0, 0.0, u.x, u.y, u.z);
                jac.fixed_view_mut::<6, 1>(0, col).copy_from(&(jr_ad_einv * eta));
                col += 1;
            }
            match lin.eta_delta {
                Some(DeltaRate::Camera(eta)) => {
                    let jd = -(jr_ad_einv * unscale_tangent(s) * eta);
                    jac.fixed_view_mut::<6, 1>(0, col).copy_from(&jd);
                }
                Some(DeltaRate::Lidar(eta)) => {
                    let jd = lin.jr_inv * x.inverse().adjoint() * eta;
                    jac.fixed_view_mut::<6, 1>(0, col).copy_from(&jd);
                }
                None => {}
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose_interpolation::Interpolation;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;

    fn random_pose(rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
        SE3::exp(&Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist }))
    }

    fn scale_translation(t: &SE3, s: f64) -> SE3 {
        SE3::new(t.rotation, t.translation * s)
    }

    fn cov(rng: &mut StdRng) -> Matrix6<f64> {
        let a = Matrix6::from_fn(|_, _| rng.random_range(-0.01..0.01));
        a * a.transpose() + Matrix6::identity() * 1e-4
    }

    /// A camera snippet whose motion between `ta − δ` and `tb − δ` is `B = D_s(X⁻¹ A X) · noise`.
    fn camera_snippet(rng: &mut StdRng, n: usize, angle: f64) -> PoseSnippet {
        let mut t = rng.random_range(-3.0..3.0);
        let mut pose = random_pose(rng, 2.0, 4.0);
        let (mut stamps, mut poses) = (Vec::new(), Vec::new());
        for _ in 0..n {
            stamps.push(t);
            poses.push(pose);
            t += rng.random_range(0.02..0.1);
            pose = pose.compose(&random_pose(rng, angle, 0.5));
        }
        PoseSnippet::new(stamps, poses).unwrap()
    }

    fn avoid_knots(s: &PoseSnippet, t: f64) -> bool {
        s.stamps().iter().all(|k| (k - t).abs() > 1e-4)
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(17);
        let (kx, ks, kd) = (Key(0), Key(1), Key(2));
        let mut checked = 0;
        for trial in 0..200 {
            let angle = [1e-7, 0.1, 1.0, 1.8][trial % 4];
            let x = random_pose(&mut rng, 1.5, 0.5);
            let s = rng.random_range(0.3..5.0);
            let a = random_pose(&mut rng, 1.5, 2.0);
            let b =
                scale_translation(&x.inverse().compose(&a).compose(&x), s).compose(&random_pose(&mut rng, angle, 0.1));
            let lidar = MeasuredMotion::new(a, cov(&mut rng));
            let camera = MeasuredMotion::new(b, cov(&mut rng));
            let reference = HandEyeReference::new(random_pose(&mut rng, 0.5, 0.3), s * 1.1, 0.0);
            let sv = VectorVariable::scalar(s);
            let f = HandEyeFactor::new(kx, lidar.clone(), camera.clone(), reference).unwrap();
            check_jacobians(&f, &[&x], 1e-6, 1e-5).unwrap();
            let f = HandEyeFactor::with_scale(kx, ks, lidar.clone(), camera, reference).unwrap();
            check_jacobians(&f, &[&x, &sv], 1e-6, 1e-5).unwrap();
            // Time-offset variant: rotations per snippet step from tiny to large.
            let step = [1e-6, 0.05, 0.5, 1.2][trial % 4];
            let snippet = camera_snippet(&mut rng, 12, step);
            let delta = rng.random_range(-0.05..0.05);
            let ta = rng.random_range(snippet.stamps()[1]..snippet.stamps()[4]) + delta;
            let tb = rng.random_range(snippet.stamps()[6]..snippet.stamps()[10]) + delta;
            if !avoid_knots(&snippet, ta - delta) || !avoid_knots(&snippet, tb - delta) {
                continue;
            }
            let reference = HandEyeReference::new(x, s, delta);
            let dv = VectorVariable::scalar(delta);
            let f = HandEyeFactor::with_time_offset(
                kx,
                Some(ks),
                kd,
                lidar.clone(),
                [ta, tb],
                snippet.clone(),
                cov(&mut rng),
                reference,
            )
            .unwrap();
            check_jacobians(&f, &[&x, &sv, &dv], 1e-6, 1e-5).unwrap();
            let f = HandEyeFactor::with_time_offset(kx, None, kd, lidar, [ta, tb], snippet, cov(&mut rng), reference)
                .unwrap();
            check_jacobians(&f, &[&x, &dv], 1e-6, 1e-5).unwrap();
            // LiDAR-interpolated variant (geodesic and cubic LiDAR snippets); the camera stamps
            // are the query's LiDAR times minus δ. The cubic is C¹, so its queries may sit on
            // samples.
            let interpolation = [Interpolation::Geodesic, Interpolation::CubicHermite][trial % 2];
            let lidar_snippet = camera_snippet(&mut rng, 12, step).with_interpolation(interpolation);
            let ta = rng.random_range(lidar_snippet.stamps()[1]..lidar_snippet.stamps()[4]) - delta;
            let tb = rng.random_range(lidar_snippet.stamps()[6]..lidar_snippet.stamps()[10]) - delta;
            if interpolation == Interpolation::Geodesic
                && (!avoid_knots(&lidar_snippet, ta + delta) || !avoid_knots(&lidar_snippet, tb + delta))
            {
                continue;
            }
            let camera = MeasuredMotion::new(b, cov(&mut rng));
            let f = HandEyeFactor::with_lidar_time_offset(
                kx,
                Some(ks),
                kd,
                lidar_snippet.clone(),
                [ta, tb],
                cov(&mut rng),
                camera.clone(),
                reference,
            )
            .unwrap();
            check_jacobians(&f, &[&x, &sv, &dv], 1e-6, 1e-5).unwrap();
            let f = HandEyeFactor::with_lidar_time_offset(
                kx,
                None,
                kd,
                lidar_snippet,
                [ta, tb],
                cov(&mut rng),
                camera,
                reference,
            )
            .unwrap();
            check_jacobians(&f, &[&x, &dv], 1e-6, 1e-5).unwrap();
            checked += 1;
        }
        assert!(checked > 170, "only {checked} time-offset trials checked");
    }

    /// A snippet of a camera that moves as `D_s(T_wl(t + δ) X)` for a random LiDAR path.
    fn consistent_setup(rng: &mut StdRng) -> (SE3, f64, f64, SE3, [f64; 2], PoseSnippet) {
        let x = random_pose(rng, 1.0, 0.3);
        let (s, delta) = (2.7, 0.023);
        let lidar_at = |t: f64| SE3::exp(&Vector6::new(0.3 * t.sin(), 0.2 * t, -0.4 * t.cos(), t, 0.5 * t * t, 0.1));
        // Camera samples exactly on the LiDAR geodesic would not exist for a curved path, so
        // sample the camera at the LiDAR times shifted by δ: then t_a − δ, t_b − δ are knots.
        let stamps: Vec<f64> = (0..20).map(|k| k as f64 * 0.1).collect();
        let poses = stamps.iter().map(|t| scale_translation(&lidar_at(t + delta).compose(&x), s)).collect();
        let snippet = PoseSnippet::new(stamps, poses).unwrap();
        let (ta, tb) = (0.5 + delta, 1.2 + delta);
        let a = lidar_at(ta).between(&lidar_at(tb));
        (x, s, delta, a, [ta, tb], snippet)
    }

    #[test]
    fn zero_residual_at_truth() {
        let mut rng = StdRng::seed_from_u64(3);
        let (x, s, delta, a, stamps, snippet) = consistent_setup(&mut rng);
        let c = Matrix6::identity() * 1e-4;
        let reference = HandEyeReference::new(x, s, delta);
        let b = snippet.pose_at(stamps[0] - delta).unwrap().between(&snippet.pose_at(stamps[1] - delta).unwrap());
        let (sv, dv) = (VectorVariable::scalar(s), VectorVariable::scalar(delta));
        let mut r = [1.0; 6];
        let f =
            HandEyeFactor::with_scale(Key(0), Key(1), MeasuredMotion::new(a, c), MeasuredMotion::new(b, c), reference)
                .unwrap();
        f.evaluate(&[&x, &sv], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-9), "{r:?}");
        let f = HandEyeFactor::with_time_offset(
            Key(0),
            Some(Key(1)),
            Key(2),
            MeasuredMotion::new(a, c),
            stamps,
            snippet,
            c,
            reference,
        )
        .unwrap();
        f.evaluate(&[&x, &sv, &dv], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-9), "{r:?}");
        // The LiDAR interpolated instead, at the camera stamps + δ (LiDAR samples there).
        let lidar_stamps: Vec<f64> = (0..20).map(|k| k as f64 * 0.1 + delta).collect();
        let lidar_at = |t: f64| SE3::exp(&Vector6::new(0.3 * t.sin(), 0.2 * t, -0.4 * t.cos(), t, 0.5 * t * t, 0.1));
        let lidar_poses = lidar_stamps.iter().map(|&t| lidar_at(t)).collect();
        let lidar =
            PoseSnippet::new(lidar_stamps, lidar_poses).unwrap().with_interpolation(Interpolation::CubicHermite);
        let f = HandEyeFactor::with_lidar_time_offset(
            Key(0),
            Some(Key(1)),
            Key(2),
            lidar,
            [stamps[0] - delta, stamps[1] - delta],
            c,
            MeasuredMotion::new(b, c),
            reference,
        )
        .unwrap();
        f.evaluate(&[&x, &sv, &dv], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-9), "{r:?}");
        assert!(f.lidar_motion().between(&a).log().norm() < 1e-12);
        // Metric camera, no scale variable.
        let b1 = x.inverse().compose(&a).compose(&x);
        let f = HandEyeFactor::new(
            Key(0),
            MeasuredMotion::new(a, c),
            MeasuredMotion::new(b1, c),
            HandEyeReference::metric(x),
        )
        .unwrap();
        f.evaluate(&[&x], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-9), "{r:?}");
    }

    /// `J_A`, `J_B` against central differences of the residual in the motions' noise.
    #[test]
    fn noise_jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(41);
        let (kx, ks) = (Key::symbol('x', 0), Key::symbol('s', 0));
        for _ in 0..20 {
            let x = random_pose(&mut rng, 2.0, 0.5);
            let a = random_pose(&mut rng, 0.8, 1.0);
            let s = rng.random_range(0.3..3.0);
            let b =
                scale_translation(&x.inverse().compose(&a).compose(&x), s).compose(&random_pose(&mut rng, 0.05, 0.05));
            let reference = HandEyeReference::new(x, s, 0.0);
            let residual = |a: SE3, b: SE3| {
                let f = HandEyeFactor::with_scale(
                    kx,
                    ks,
                    MeasuredMotion::new(a, Matrix6::identity()),
                    MeasuredMotion::new(b, Matrix6::identity()),
                    reference,
                )
                .unwrap();
                f.noise_linearization(&reference).unwrap()
            };
            let n = residual(a, b);
            let h = 1e-6;
            for k in 0..6 {
                let e = Vector6::from_fn(|i, _| if i == k { h } else { 0.0 });
                let da = (residual(a.compose(&SE3::exp(&e)), b).residual
                    - residual(a.compose(&SE3::exp(&-e)), b).residual)
                    / (2.0 * h);
                let db = (residual(a, b.compose(&SE3::exp(&e))).residual
                    - residual(a, b.compose(&SE3::exp(&-e))).residual)
                    / (2.0 * h);
                assert!((da - n.lidar_jacobian.column(k)).norm() < 1e-6, "J_A column {k}");
                assert!((db - n.camera_jacobian.column(k)).norm() < 1e-6, "J_B column {k}");
            }
        }
    }

    #[test]
    fn noise_is_the_propagated_covariance() {
        // At the truth (r = 0): Σ_r = Ad(X⁻¹) Σ_A Ad(X⁻¹)ᵀ + Ad(E⁻¹)S Σ_B S Ad(E⁻¹)ᵀ with E = I.
        let mut rng = StdRng::seed_from_u64(9);
        let x = random_pose(&mut rng, 1.0, 0.3);
        let a = random_pose(&mut rng, 1.0, 2.0);
        let s = 2.0;
        let b = scale_translation(&x.inverse().compose(&a).compose(&x), s);
        let (ca, cb) = (cov(&mut rng), cov(&mut rng));
        let f = HandEyeFactor::with_scale(
            Key(0),
            Key(1),
            MeasuredMotion::new(a, ca),
            MeasuredMotion::new(b, cb),
            HandEyeReference::new(x, s, 0.0),
        )
        .unwrap();
        let adx = x.inverse().adjoint();
        let sm = unscale_tangent(s);
        let expected = adx * ca * adx.transpose() + sm * cb * sm;
        assert!((f.residual_covariance() - expected).amax() < 1e-12 * expected.amax().max(1.0) + 1e-15);
        // Monte-Carlo: the residual of noisy measurements has that covariance.
        let n = 20000;
        let la = ca.cholesky().unwrap().l();
        let lb = cb.cholesky().unwrap().l();
        let mut acc = Matrix6::zeros();
        let mut normal = || -> Vector6<f64> {
            Vector6::from_fn(|_, _| {
                let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
        };
        for _ in 0..n {
            let am = a.compose(&SE3::exp(&(la * normal())));
            let bm = b.compose(&SE3::exp(&(lb * normal())));
            let g = HandEyeFactor::with_scale(
                Key(0),
                Key(1),
                MeasuredMotion::new(am, ca),
                MeasuredMotion::new(bm, cb),
                HandEyeReference::new(x, s, 0.0),
            )
            .unwrap();
            let mut r = [0.0; 6];
            g.evaluate(&[&x, &VectorVariable::scalar(s)], &mut r, None).unwrap();
            let r = Vector6::from_column_slice(&r);
            acc += r * r.transpose();
        }
        let mc = acc / n as f64;
        let rel = (mc - expected).amax() / expected.amax();
        assert!(rel < 0.05, "Monte-Carlo covariance differs from the propagated one by {rel}");
    }

    #[test]
    fn json_round_trip_through_dyn_factor() {
        let mut rng = StdRng::seed_from_u64(5);
        let (x, s, delta, a, stamps, snippet) = consistent_setup(&mut rng);
        let c = cov(&mut rng);
        let f: Box<dyn Factor> = Box::new(
            HandEyeFactor::with_time_offset(
                Key(0),
                Some(Key(1)),
                Key(2),
                MeasuredMotion::new(a.compose(&random_pose(&mut rng, 0.01, 0.01)), c),
                stamps,
                snippet.clone(),
                c,
                HandEyeReference::new(x, s * 1.1, delta),
            )
            .unwrap()
            .with_robust(RobustKernel::Huber(2.0)),
        );
        let g: Box<dyn Factor> = Box::new(
            HandEyeFactor::with_lidar_time_offset(
                Key(0),
                Some(Key(1)),
                Key(2),
                snippet.clone().with_interpolation(Interpolation::CubicHermite),
                [stamps[0] - 2.0 * delta, stamps[1] - 2.0 * delta],
                c,
                MeasuredMotion::new(a, c),
                HandEyeReference::new(x, s * 1.1, delta),
            )
            .unwrap(),
        );
        for f in [f, g] {
            let json = serde_json::to_string(&f).unwrap();
            let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
            let (sv, dv) = (VectorVariable::scalar(s * 0.9), VectorVariable::scalar(delta + 0.01));
            let (mut r1, mut r2) = ([0.0; 6], [0.0; 6]);
            f.evaluate(&[&x, &sv, &dv], &mut r1, None).unwrap();
            back.evaluate(&[&x, &sv, &dv], &mut r2, None).unwrap();
            assert_eq!(r1, r2);
            assert_eq!(f.noise_model(), back.noise_model());
            assert_eq!(back.robust_kernel(), f.robust_kernel());
            assert_eq!(back.keys(), &[Key(0), Key(1), Key(2)]);
        }
    }

    #[test]
    fn bad_input_is_an_error_and_leaving_the_snippet_is_undefined() {
        let mut rng = StdRng::seed_from_u64(8);
        let (x, s, delta, a, stamps, snippet) = consistent_setup(&mut rng);
        let c = Matrix6::identity() * 1e-4;
        let good = MeasuredMotion::new(a, c);
        let reference = HandEyeReference::new(x, s, delta);
        let mut bad_cov = c;
        bad_cov[(2, 2)] = -1.0;
        let e = HandEyeFactor::new(Key(0), MeasuredMotion::new(a, bad_cov), good.clone(), reference).unwrap_err();
        assert!(e.to_string().contains("LiDAR motion covariance"), "{e}");
        let mut nan = a;
        nan.translation.y = f64::NAN;
        assert!(HandEyeFactor::new(Key(0), MeasuredMotion::new(nan, c), good.clone(), reference).is_err());
        let e =
            HandEyeFactor::with_scale(Key(0), Key(1), good.clone(), good.clone(), HandEyeReference::new(x, -2.0, 0.0))
                .unwrap_err();
        assert!(matches!(e, CalibrationInputError::NotPositive { .. }), "{e}");
        let far = HandEyeReference::new(x, s, 5.0);
        let e = HandEyeFactor::with_time_offset(Key(0), None, Key(2), good.clone(), stamps, snippet.clone(), c, far)
            .unwrap_err();
        assert!(matches!(e, CalibrationInputError::NotCovered { .. }), "{e}");
        let e =
            HandEyeFactor::with_lidar_time_offset(Key(0), None, Key(2), snippet.clone(), stamps, c, good.clone(), far)
                .unwrap_err();
        assert!(matches!(e, CalibrationInputError::NotCovered { .. }), "{e}");
        let e = HandEyeFactor::with_lidar_time_offset(
            Key(0),
            None,
            Key(2),
            snippet.clone(),
            [stamps[1], stamps[0]],
            c,
            good.clone(),
            reference,
        )
        .unwrap_err();
        assert!(e.to_string().contains("τ_a < τ_b"), "{e}");
        let e = HandEyeFactor::with_time_offset(
            Key(0),
            None,
            Key(2),
            good.clone(),
            [stamps[1], stamps[0]],
            snippet.clone(),
            c,
            reference,
        )
        .unwrap_err();
        assert!(e.to_string().contains("t_a < t_b"), "{e}");
        let mut f =
            HandEyeFactor::with_time_offset(Key(0), Some(Key(1)), Key(2), good, stamps, snippet, c, reference).unwrap();
        let mut r = [0.0; 6];
        let err =
            f.evaluate(&[&x, &VectorVariable::scalar(s), &VectorVariable::scalar(3.0)], &mut r, None).unwrap_err();
        assert!(matches!(err, FactorError::Undefined(_)), "{err}");
        let err =
            f.evaluate(&[&x, &VectorVariable::scalar(-1.0), &VectorVariable::scalar(delta)], &mut r, None).unwrap_err();
        assert!(matches!(err, FactorError::Undefined(_)), "{err}");
        assert!(f.repropagate_noise(&HandEyeReference::new(x, s, 4.0)).is_err());
        let mut values = Values::new();
        values.insert(Key(0), x).unwrap();
        values.insert(Key(1), VectorVariable::scalar(s * 1.5)).unwrap();
        values.insert(Key(2), VectorVariable::scalar(delta)).unwrap();
        f.repropagate_noise_at(&values).unwrap();
        assert_eq!(f.reference().scale, s * 1.5);
    }
}
