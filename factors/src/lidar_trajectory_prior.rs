//! LiDAR-trajectory prior on a camera pose (Zhang et al.'s fusion of LiDAR trajectory and camera
//! poses, Section IV A/B, eqs. 14–15).
//!
//! # Measurement and frames
//!
//! The variable is the camera pose `C = T_world_camera(t)` at the camera stamp `t`, expressed in
//! the LiDAR world frame and metric. The LiDAR odometry gives `L = T_world_lidar(t + δ)`,
//! interpolated on SE(3) from a stored LiDAR pose snippet at the LiDAR time `t + δ` (the
//! convention `t_lidar = t_camera + δ`; see [`crate::pose_interpolation`]), with covariance
//! `Σ_L` (6x6, `[ω; v]`, right tangent of the interpolated pose, rad² and m²). With the extrinsic
//! `X = T_lidar_camera` the rig predicts `C = L X`.
//!
//! # Residual (6, `[ω; v]`, radians and metres in the camera frame)
//!
//! ```text
//! E = (L X)⁻¹ C = X⁻¹ L⁻¹ C,   r = Log(E)
//! ∂r/∂C   = Jr⁻¹(r)
//! ∂r/∂X   = −Jr⁻¹(r) Ad(E⁻¹)                 (X ← X Exp(d): E ← Exp(−d) E)
//! ∂r/∂δ   = −Jr⁻¹(r) Ad(E⁻¹) Ad(X⁻¹) w       (L(t + δ + dδ) = L Exp(w dδ))
//! ∂r/∂n_L = −Jr⁻¹(r) Ad(E⁻¹) Ad(X⁻¹)         (L ← L Exp(n_L))
//! ```
//!
//! with `w` the right-tangent velocity of the LiDAR snippet at `t + δ`.
//!
//! # Noise
//!
//! First-order propagation of `Σ_L` at the prior's own mean (`C = L X`, so `r = 0`, `E = I`):
//! `Σ_r = Ad(X⁻¹) Σ_L Ad(X⁻¹)ᵀ`, the LiDAR pose covariance moved to the camera frame, at the
//! reference extrinsic given at construction ([`LidarPriorReference`]). It is constant during
//! a solve; [`LidarTrajectoryPrior::repropagate_noise`] recomputes it at a new `X`.
//!
//! # Why this is eqs. 14–15
//!
//! The paper fuses, per camera node `i`, the VO pose `T_r` (covariance `Σ_ir` from the
//! speed-dependent VO noise, eq. 13) with the LiDAR trajectory datum `g_j` (covariance `Σ_gj`):
//! `A = Σ_ir⁻¹ + Σ_gj⁻¹` (eq. 14) and `ξ = A⁻¹ Σ_ir⁻¹ T_r + A⁻¹ Σ_gj⁻¹ g_j` (eq. 15). That is
//! the minimizer of `½‖ξ ⊖ T_r‖²_{Σ_ir⁻¹} + ½‖ξ ⊖ g_j‖²_{Σ_gj⁻¹}`: setting the gradient of the
//! (tangent-space, linearized) quadratic to zero gives exactly `A ξ = Σ_ir⁻¹ T_r + Σ_gj⁻¹ g_j`,
//! with `A` its Hessian, i.e. the information of the fused pose (`A⁻¹` its covariance). In the
//! factor graph the VO term is the chain of [`crate::VoBetweenFactor`]s (whose information
//! `Σ_rv⁻¹` is what `Σ_ir⁻¹` accumulates along the trajectory, the `Σ_i` of eq. 14) and the LiDAR
//! term is this factor (`Σ_gj` = `Σ_r` above). A least-squares solve of VO between factors plus
//! these priors therefore computes the same information-weighted fusion, for all nodes at once:
//! the Gauss-Newton normal equations `H δ = −g` are `Σ Jᵀ Σ⁻¹ J` sums over both kinds of terms,
//! `H` is the joint `A`, and its inverse (the engine's marginal covariance) is the fused
//! covariance. It is the batch (smoothing) form of Zhang et al.'s Kalman-style recursion, which is
//! its forward pass on a chain; it relinearizes until convergence instead of fusing once, so on
//! the nonlinear problem it is the exact minimizer, and on a linear-Gaussian one its first step
//! is eq. 15.
//!
//! # Keys
//!
//! `[C, X]` with a known time offset ([`LidarTrajectoryPrior::new`]) or `[C, X, δ]`
//! ([`LidarTrajectoryPrior::with_time_offset`]); `X` may be held fixed (two-stage calibration).
//! A time offset that moves `t + δ` outside the snippet gives [`FactorError::Undefined`].

use crate::pose_interpolation::{
    check_covariance6, check_finite, check_pose, noise_from_covariance6, symmetrize6, CalibrationInputError,
    PoseSnippet,
};
use nalgebra::{DMatrixViewMut, Matrix6};
use rigcal_engine::factor::{scalar_as, variable_as};
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// The estimate at which a [`LidarTrajectoryPrior`]'s noise is propagated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LidarPriorReference {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// `δ` in seconds (the known offset if the factor has no time-offset variable).
    pub time_offset: f64,
}

impl LidarPriorReference {
    /// A reference point.
    pub fn new(extrinsic: SE3, time_offset: f64) -> Self {
        Self { extrinsic, time_offset }
    }
}

/// `Log((T_world_lidar(t + δ) X)⁻¹ T_world_camera)`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LidarTrajectoryPrior {
    #[serde(flatten)]
    core: FactorCore,
    camera_stamp: f64,
    lidar_poses: PoseSnippet,
    lidar_covariance: Matrix6<f64>,
    reference: LidarPriorReference,
}

impl LidarTrajectoryPrior {
    /// Keys `[C, X]`, with the known time offset `reference.time_offset`: `lidar_poses`
    /// (`T_world_lidar` at LiDAR stamps) must cover `camera_stamp + δ`.
    pub fn new(
        camera_pose: Key,
        extrinsic: Key,
        camera_stamp: f64,
        lidar_poses: PoseSnippet,
        lidar_covariance: Matrix6<f64>,
        reference: LidarPriorReference,
    ) -> Result<Self, CalibrationInputError> {
        Self::build(vec![camera_pose, extrinsic], camera_stamp, lidar_poses, lidar_covariance, reference)
    }

    /// Keys `[C, X, δ]`: the snippet must cover `camera_stamp + reference.time_offset`, and
    /// should extend by the largest expected change of `δ` (see [`PoseSnippet::window`]).
    pub fn with_time_offset(
        camera_pose: Key,
        extrinsic: Key,
        time_offset: Key,
        camera_stamp: f64,
        lidar_poses: PoseSnippet,
        lidar_covariance: Matrix6<f64>,
        reference: LidarPriorReference,
    ) -> Result<Self, CalibrationInputError> {
        Self::build(vec![camera_pose, extrinsic, time_offset], camera_stamp, lidar_poses, lidar_covariance, reference)
    }

    fn build(
        keys: Vec<Key>,
        camera_stamp: f64,
        lidar_poses: PoseSnippet,
        lidar_covariance: Matrix6<f64>,
        reference: LidarPriorReference,
    ) -> Result<Self, CalibrationInputError> {
        check_finite("camera stamp", camera_stamp)?;
        check_covariance6("LiDAR pose covariance", &lidar_covariance)?;
        let mut f = Self {
            core: FactorCore::new(keys, NoiseModel::unit(6)),
            camera_stamp,
            lidar_poses,
            lidar_covariance,
            reference,
        };
        f.set_noise(reference)?;
        Ok(f)
    }

    rigcal_engine::impl_with_robust!();

    /// `true` if the factor has a time-offset variable.
    pub fn has_time_offset(&self) -> bool {
        self.core.keys.len() == 3
    }

    /// The camera stamp `t`.
    pub fn camera_stamp(&self) -> f64 {
        self.camera_stamp
    }

    /// The reference of the current noise model.
    pub fn reference(&self) -> &LidarPriorReference {
        &self.reference
    }

    /// The camera pose this prior predicts, `T_world_lidar(t + δ) X`.
    pub fn predicted_camera_pose(&self, extrinsic: &SE3, time_offset: f64) -> Result<SE3, CalibrationInputError> {
        if !self.lidar_poses.covers(self.camera_stamp + time_offset) {
            let what = format!("LiDAR time t + δ (t = {} s, δ = {time_offset} s)", self.camera_stamp);
            self.lidar_poses.check_covers(&what, self.camera_stamp + time_offset)?;
        }
        Ok(self.lidar_poses.pose_at(self.camera_stamp + time_offset)?.compose(extrinsic))
    }

    /// The residual covariance `Σ_r = Ad(X⁻¹) Σ_L Ad(X⁻¹)ᵀ`.
    pub fn residual_covariance(&self) -> Matrix6<f64> {
        Matrix6::from_column_slice(self.core.noise.covariance().as_slice())
    }

    /// Re-propagates `Σ_L` at a new reference `X` (and checks that the snippet covers the new
    /// `t + δ`). Without a time-offset variable the known offset is kept.
    pub fn repropagate_noise(&mut self, reference: &LidarPriorReference) -> Result<(), CalibrationInputError> {
        let mut reference = *reference;
        if !self.has_time_offset() {
            reference.time_offset = self.reference.time_offset;
        }
        self.set_noise(reference)
    }

    fn set_noise(&mut self, reference: LidarPriorReference) -> Result<(), CalibrationInputError> {
        check_pose("reference extrinsic", &reference.extrinsic)?;
        check_finite("reference time offset", reference.time_offset)?;
        self.predicted_camera_pose(&reference.extrinsic, reference.time_offset)?;
        let ad = reference.extrinsic.inverse().adjoint();
        let cov = symmetrize6(&(ad * self.lidar_covariance * ad.transpose()));
        self.core.noise = noise_from_covariance6("propagated LiDAR prior covariance", &cov)?;
        self.reference = reference;
        Ok(())
    }
}

#[typetag::serde]
impl Factor for LidarTrajectoryPrior {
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
        if vars.len() != self.core.keys.len() || !(2..=3).contains(&vars.len()) {
            return Err(FactorError::Undefined(format!(
                "LiDAR prior has {} keys and got {} variables",
                self.core.keys.len(),
                vars.len()
            )));
        }
        let c = variable_as::<SE3>(vars, 0)?;
        let x = variable_as::<SE3>(vars, 1)?;
        let delta = if vars.len() == 3 { scalar_as(vars, 2, "time offset")? } else { self.reference.time_offset };
        let t = self.camera_stamp + delta;
        if !t.is_finite() {
            return Err(FactorError::Undefined(format!("time offset δ = {delta} s is not finite")));
        }
        let (l, w) = self.lidar_poses.interpolate(t).map_err(|_| {
            FactorError::Undefined(format!(
                "LiDAR time t + δ = {t} s (t = {} s, δ = {delta} s) is outside the LiDAR snippet [{}, {}] s",
                self.camera_stamp,
                self.lidar_poses.start(),
                self.lidar_poses.end()
            ))
        })?;
        let e = l.compose(x).between(c);
        let r = e.log();
        residual.copy_from_slice(r.as_slice());
        if let Some(mut jac) = jacobian {
            let jr_inv = SE3::right_jacobian_inv(&r);
            let jx = -jr_inv * e.inverse().adjoint();
            jac.fixed_view_mut::<6, 6>(0, 0).copy_from(&jr_inv);
            jac.fixed_view_mut::<6, 6>(0, 6).copy_from(&jx);
            if vars.len() == 3 {
                let jd = jx * (x.inverse().adjoint() * w);
                jac.fixed_view_mut::<6, 1>(0, 12).copy_from(&jd);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;
    use rigcal_engine::VectorVariable;

    fn random_pose(rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
        SE3::exp(&Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist }))
    }

    fn snippet(rng: &mut StdRng, step: f64) -> PoseSnippet {
        let mut t = rng.random_range(-10.0..10.0);
        let mut p = random_pose(rng, 2.0, 10.0);
        let (mut stamps, mut poses) = (Vec::new(), Vec::new());
        for _ in 0..8 {
            stamps.push(t);
            poses.push(p);
            t += rng.random_range(0.05..0.15);
            p = p.compose(&random_pose(rng, step, 1.0));
        }
        PoseSnippet::new(stamps, poses).unwrap()
    }

    fn cov(rng: &mut StdRng) -> Matrix6<f64> {
        let a = Matrix6::from_fn(|_, _| rng.random_range(-0.01..0.01));
        a * a.transpose() + Matrix6::identity() * 1e-4
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(31);
        let mut checked = 0;
        for trial in 0..400 {
            let angle = [1e-7, 0.1, 1.0, 1.8][trial % 4];
            let step = [1e-6, 0.05, 0.5, 1.2][trial % 4];
            // Both interpolations: the geodesic and the C¹ cubic Hermite.
            let interpolation = if trial < 200 {
                crate::pose_interpolation::Interpolation::Geodesic
            } else {
                crate::pose_interpolation::Interpolation::CubicHermite
            };
            let s = snippet(&mut rng, step).with_interpolation(interpolation);
            let x = random_pose(&mut rng, 1.5, 0.5);
            let delta = rng.random_range(-0.05..0.05);
            let t = rng.random_range(s.stamps()[2]..s.stamps()[5]) - delta;
            if s.stamps().iter().any(|k| (k - (t + delta)).abs() < 1e-4) {
                continue;
            }
            let c = s.pose_at(t + delta).unwrap().compose(&x).compose(&random_pose(&mut rng, angle, 0.2));
            let reference = LidarPriorReference::new(random_pose(&mut rng, 1.0, 0.3), delta);
            let f =
                LidarTrajectoryPrior::with_time_offset(Key(0), Key(1), Key(2), t, s.clone(), cov(&mut rng), reference)
                    .unwrap();
            check_jacobians(&f, &[&c, &x, &VectorVariable::scalar(delta)], 1e-6, 1e-5).unwrap();
            let f = LidarTrajectoryPrior::new(Key(0), Key(1), t, s, cov(&mut rng), reference).unwrap();
            check_jacobians(&f, &[&c, &x], 1e-6, 1e-5).unwrap();
            checked += 1;
        }
        assert!(checked > 360, "only {checked} trials checked");
    }

    #[test]
    fn zero_residual_at_truth_and_noise_in_the_camera_frame() {
        let mut rng = StdRng::seed_from_u64(6);
        let s = snippet(&mut rng, 0.3);
        let x = random_pose(&mut rng, 1.0, 0.3);
        let delta = 0.023;
        let t = s.stamps()[3] + 0.04;
        let c = s.pose_at(t + delta).unwrap().compose(&x);
        let sl = cov(&mut rng);
        let f = LidarTrajectoryPrior::with_time_offset(
            Key(0),
            Key(1),
            Key(2),
            t,
            s,
            sl,
            LidarPriorReference::new(x, delta),
        )
        .unwrap();
        let mut r = [1.0; 6];
        f.evaluate(&[&c, &x, &VectorVariable::scalar(delta)], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-12), "{r:?}");
        let ad = x.inverse().adjoint();
        let expected = ad * sl * ad.transpose();
        assert!((f.residual_covariance() - expected).amax() < 1e-10 * expected.amax());
        assert!(f.predicted_camera_pose(&x, delta).unwrap().between(&c).log().norm() < 1e-12);
    }

    #[test]
    fn json_round_trip_through_dyn_factor() {
        let mut rng = StdRng::seed_from_u64(12);
        let s = snippet(&mut rng, 0.3);
        let x = random_pose(&mut rng, 1.0, 0.3);
        let t = s.stamps()[4] + 0.01;
        let c = random_pose(&mut rng, 1.0, 5.0);
        let f: Box<dyn Factor> = Box::new(
            LidarTrajectoryPrior::with_time_offset(
                Key(0),
                Key(1),
                Key(2),
                t,
                s,
                cov(&mut rng),
                LidarPriorReference::new(x, 0.0),
            )
            .unwrap()
            .with_robust(RobustKernel::Huber(1.5)),
        );
        let json = serde_json::to_string(&f).unwrap();
        let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
        let dv = VectorVariable::scalar(0.01);
        let (mut r1, mut r2) = ([0.0; 6], [0.0; 6]);
        f.evaluate(&[&c, &x, &dv], &mut r1, None).unwrap();
        back.evaluate(&[&c, &x, &dv], &mut r2, None).unwrap();
        assert_eq!(r1, r2);
        assert_eq!(f.noise_model(), back.noise_model());
    }

    #[test]
    fn bad_input_is_an_error_and_leaving_the_snippet_is_undefined() {
        let mut rng = StdRng::seed_from_u64(13);
        let s = snippet(&mut rng, 0.3);
        let x = random_pose(&mut rng, 1.0, 0.3);
        let t = s.stamps()[4];
        let reference = LidarPriorReference::new(x, 0.0);
        let mut bad = Matrix6::identity();
        bad[(0, 1)] = 3.0;
        bad[(1, 0)] = 3.0;
        let e = LidarTrajectoryPrior::new(Key(0), Key(1), t, s.clone(), bad, reference).unwrap_err();
        assert!(e.to_string().contains("LiDAR pose covariance"), "{e}");
        let e = LidarTrajectoryPrior::new(Key(0), Key(1), s.end() + 1.0, s.clone(), Matrix6::identity(), reference)
            .unwrap_err();
        assert!(matches!(e, CalibrationInputError::NotCovered { .. }), "{e}");
        assert!(LidarTrajectoryPrior::new(Key(0), Key(1), f64::NAN, s.clone(), Matrix6::identity(), reference).is_err());
        let mut f = LidarTrajectoryPrior::with_time_offset(
            Key(0),
            Key(1),
            Key(2),
            t,
            s.clone(),
            Matrix6::identity(),
            reference,
        )
        .unwrap();
        let mut r = [0.0; 6];
        let err = f.evaluate(&[&x, &x, &VectorVariable::scalar(100.0)], &mut r, None).unwrap_err();
        assert!(matches!(err, FactorError::Undefined(_)), "{err}");
        assert!(f.repropagate_noise(&LidarPriorReference::new(x, 100.0)).is_err());
        // Known offset: kept when re-propagating.
        let mut g =
            LidarTrajectoryPrior::new(Key(0), Key(1), t, s, Matrix6::identity(), LidarPriorReference::new(x, 0.01))
                .unwrap();
        g.repropagate_noise(&LidarPriorReference::new(SE3::identity(), 0.5)).unwrap();
        assert_eq!(g.reference().time_offset, 0.01);
    }
}
