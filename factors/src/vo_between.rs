//! Visual-odometry relative-pose factor between two camera poses, with an optional camera
//! scale and Zhang et al.'s speed-dependent covariance (eq. 13).
//!
//! # Measurement and frames
//!
//! Visual odometry measures the motion `Z ≈ T_i⁻¹ T_j` between camera frames `i` and `j`
//! (`T_i = T_world_camera(t_i)`), with its translation in camera units. The pose variables are
//! either in the same units ([`VoBetweenFactor::new`]: no scale) or metric with a scale variable
//! `s` (camera units per metre, [`VoBetweenFactor::with_scale`]), whose metric measurement is
//! `Z̃ = D_s(Z) = (R_Z, t_Z / s)`. (Zhang et al.'s "scaled camera trajectory": the pose variables
//! can then share the LiDAR world frame, see [`crate::lidar_trajectory_prior`].)
//!
//! # Residual (6, `[ω; v]`, as [`crate::BetweenSE3`])
//!
//! ```text
//! E = Z̃⁻¹ T_i⁻¹ T_j,   r = Log(E)
//! ∂r/∂T_i = −Jr⁻¹(r) Ad((T_i⁻¹ T_j)⁻¹)
//! ∂r/∂T_j = Jr⁻¹(r)
//! ∂r/∂s   = Jr⁻¹(r) Ad(E⁻¹) [0; R_Zᵀ t_Z / s²]       (Z̃(s + ds) = Z̃ Exp([0; −R_Zᵀ t_Z / s²] ds))
//! ```
//!
//! # Noise: speed-dependent covariance (eq. 13)
//!
//! The accuracy of a VO motion degrades with the speed of the camera. With the sampling period
//! `Δt` (seconds, the time between the two images) and the measured distance `S = ‖t_Z‖`,
//!
//! ```text
//! v    = S / Δt                           (speed)
//! Σ_rv = (v + λ) Σ_r0 / k                 (covariance of the measured motion)
//! ```
//!
//! Units: with a scale known at construction (`with_scale`, reference scale `s₀`) the speed is
//! metric, `v = ‖t_Z‖ / (s₀ Δt)` in metres per second, and `Σ_r0` is stated for the metric
//! motion `Z̃` (rad², m²); without a scale, `v` is in camera units per second and `Σ_r0` in
//! (rad², camera units²). `λ` has the units of `v`, `k` those of `v` too (so `(v + λ)/k` is
//! dimensionless). `Σ_rv` is the covariance of a right perturbation of `Z̃`, `Z̃_measured =
//! Z̃_true Exp(n)`; the residual's Jacobian with respect to `n` at the measurement (`r = 0`) is
//! `−I`, so `Σ_rv` is the residual covariance. [`VoBetweenFactor::set_reference_scale`]
//! recomputes the metric speed (and thus `Σ_rv`) for a new scale estimate.
//!
//! With a scale variable and poses that are themselves noisy (tied to LiDAR priors), the scale
//! is an errors-in-variables estimate and comes out biased high by about `(σ_t / ‖t_Z̃‖)²`
//! (relative) for short VO steps: 0.7 % in the two-stage test of `tests/hand_eye_recovery.rs`
//! (10 Hz steps of a few cm). Longer baselines (or the hand-eye stage) estimate `s` better.
//!
//! # Keys
//!
//! `[T_i, T_j]` or `[T_i, T_j, s]` (`s` a 1-D [`rigcal_engine::VectorVariable`]). A scale `≤ 0`
//! at evaluation gives [`FactorError::Undefined`].

use crate::pose_interpolation::{
    check_finite, check_pose, check_positive, noise_from_covariance6, CalibrationInputError,
};
use nalgebra::{DMatrixViewMut, Matrix6, Vector6};
use rigcal_engine::factor::{scalar_as, variable_as};
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// The speed-dependent VO covariance `Σ_rv = (v + λ) Σ_r0 / k` of eq. 13 (see the module
/// documentation for units). Validated on construction and on deserialization: `Σ_r0`
/// symmetric positive definite, `λ ≥ 0`, `k > 0`, all finite.
///
/// Serialized as `{"sigma_r0": [...], "lambda": λ, "k": k}` where `sigma_r0` is either six
/// variances (a diagonal `Σ_r0`, `[ω; v]` order) or the 36 entries of the full matrix
/// (column-major).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SpeedDependentNoiseData", into = "SpeedDependentNoiseData")]
pub struct SpeedDependentNoise {
    sigma_r0: Matrix6<f64>,
    lambda: f64,
    k: f64,
}

/// `Σ_r0` as written in files.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum CovarianceData {
    Diagonal([f64; 6]),
    Full(Box<Matrix6<f64>>),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpeedDependentNoiseData {
    sigma_r0: CovarianceData,
    lambda: f64,
    k: f64,
}

impl TryFrom<SpeedDependentNoiseData> for SpeedDependentNoise {
    type Error = CalibrationInputError;
    fn try_from(d: SpeedDependentNoiseData) -> Result<Self, Self::Error> {
        let sigma = match d.sigma_r0 {
            CovarianceData::Diagonal(v) => Matrix6::from_diagonal(&Vector6::from_column_slice(&v)),
            CovarianceData::Full(m) => *m,
        };
        SpeedDependentNoise::new(sigma, d.lambda, d.k)
    }
}

impl From<SpeedDependentNoise> for SpeedDependentNoiseData {
    fn from(n: SpeedDependentNoise) -> Self {
        let m = n.sigma_r0;
        let diagonal = (0..6).all(|i| (0..6).all(|j| i == j || m[(i, j)] == 0.0));
        let sigma_r0 = if diagonal {
            CovarianceData::Diagonal([m[(0, 0)], m[(1, 1)], m[(2, 2)], m[(3, 3)], m[(4, 4)], m[(5, 5)]])
        } else {
            CovarianceData::Full(Box::new(m))
        };
        SpeedDependentNoiseData { sigma_r0, lambda: n.lambda, k: n.k }
    }
}

impl SpeedDependentNoise {
    /// From the covariance at zero speed `Σ_r0`, the offset `λ ≥ 0` and the gain `k > 0`.
    pub fn new(sigma_r0: Matrix6<f64>, lambda: f64, k: f64) -> Result<Self, CalibrationInputError> {
        noise_from_covariance6("Σ_r0 of the speed-dependent VO noise", &sigma_r0)?;
        if !(lambda.is_finite() && lambda >= 0.0) {
            return Err(CalibrationInputError::Negative {
                what: "λ of the speed-dependent VO noise".into(),
                value: lambda,
            });
        }
        check_positive("gain k of the speed-dependent VO noise", k)?;
        Ok(Self { sigma_r0, lambda, k })
    }

    /// A diagonal `Σ_r0` from standard deviations (`[ω; v]` order).
    pub fn from_std_devs(sigmas: [f64; 6], lambda: f64, k: f64) -> Result<Self, CalibrationInputError> {
        for (i, s) in sigmas.iter().enumerate() {
            check_positive(&format!("standard deviation {i} of Σ_r0"), *s)?;
        }
        Self::new(Matrix6::from_diagonal(&Vector6::from_fn(|i, _| sigmas[i] * sigmas[i])), lambda, k)
    }

    /// `Σ_r0`.
    pub fn sigma_r0(&self) -> &Matrix6<f64> {
        &self.sigma_r0
    }

    /// `λ`.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// `k`.
    pub fn k(&self) -> f64 {
        self.k
    }

    /// `Σ_rv = (v + λ) Σ_r0 / k` at speed `v ≥ 0`; an error if `v + λ = 0` (a still camera with
    /// `λ = 0` would have a zero covariance).
    pub fn covariance(&self, speed: f64) -> Result<Matrix6<f64>, CalibrationInputError> {
        if !(speed.is_finite() && speed >= 0.0) {
            return Err(CalibrationInputError::Negative { what: "speed".into(), value: speed });
        }
        let f = (speed + self.lambda) / self.k;
        check_positive("(v + λ) / k of the speed-dependent VO noise (use λ > 0 for still cameras)", f)?;
        Ok(self.sigma_r0 * f)
    }
}

/// `Log(Z̃⁻¹ T_i⁻¹ T_j)` with `Σ_rv = (v + λ) Σ_r0 / k`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VoBetweenFactor {
    #[serde(flatten)]
    core: FactorCore,
    /// The measured motion `Z` (translation in camera units).
    measured: SE3,
    sampling_period: f64,
    speed_noise: SpeedDependentNoise,
    /// The scale at which the speed was computed (`None`: no scale, speed in camera units/s).
    reference_scale: Option<f64>,
    speed: f64,
}

impl VoBetweenFactor {
    /// Keys `[T_i, T_j]`: the poses are in the units of `measured` (no scale); the speed is in
    /// those units per second.
    pub fn new(
        i: Key,
        j: Key,
        measured: SE3,
        sampling_period: f64,
        noise: &SpeedDependentNoise,
    ) -> Result<Self, CalibrationInputError> {
        Self::build(vec![i, j], measured, sampling_period, noise, None)
    }

    /// Keys `[T_i, T_j, s]`: `measured` in camera units, poses metric; the speed is computed
    /// in metres per second with `reference_scale` (camera units per metre).
    pub fn with_scale(
        i: Key,
        j: Key,
        scale: Key,
        measured: SE3,
        sampling_period: f64,
        noise: &SpeedDependentNoise,
        reference_scale: f64,
    ) -> Result<Self, CalibrationInputError> {
        check_positive("reference camera scale", reference_scale)?;
        Self::build(vec![i, j, scale], measured, sampling_period, noise, Some(reference_scale))
    }

    fn build(
        keys: Vec<Key>,
        measured: SE3,
        sampling_period: f64,
        noise: &SpeedDependentNoise,
        reference_scale: Option<f64>,
    ) -> Result<Self, CalibrationInputError> {
        check_pose("measured VO motion", &measured)?;
        check_positive("VO sampling period", sampling_period)?;
        let mut f = Self {
            core: FactorCore::new(keys, NoiseModel::unit(6)),
            measured,
            sampling_period,
            speed_noise: noise.clone(),
            reference_scale,
            speed: 0.0,
        };
        f.update_noise()?;
        Ok(f)
    }

    fn update_noise(&mut self) -> Result<(), CalibrationInputError> {
        let distance = self.measured.translation.norm() / self.reference_scale.unwrap_or(1.0);
        let speed = distance / self.sampling_period;
        check_finite("VO speed", speed)?;
        let cov = self.speed_noise.covariance(speed)?;
        self.core.noise = noise_from_covariance6("speed-dependent VO covariance Σ_rv", &cov)?;
        self.speed = speed;
        Ok(())
    }

    rigcal_engine::impl_with_robust!();

    /// The measured motion `Z` (camera units).
    pub fn measured(&self) -> &SE3 {
        &self.measured
    }

    /// The speed used by the noise model (m/s with a scale, else camera units per second).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The residual covariance `Σ_rv`.
    pub fn covariance(&self) -> Matrix6<f64> {
        Matrix6::from_column_slice(self.core.noise.covariance().as_slice())
    }

    /// Recomputes the metric speed and `Σ_rv` at a new scale estimate (only for factors made by
    /// [`VoBetweenFactor::with_scale`]; an error otherwise).
    pub fn set_reference_scale(&mut self, scale: f64) -> Result<(), CalibrationInputError> {
        check_positive("reference camera scale", scale)?;
        if self.reference_scale.is_none() {
            return Err(CalibrationInputError::NotApplicable(
                "this VO factor has no scale variable; its speed is in camera units".into(),
            ));
        }
        let old = self.reference_scale.replace(scale);
        if let Err(e) = self.update_noise() {
            self.reference_scale = old;
            return Err(e);
        }
        Ok(())
    }
}

#[typetag::serde]
impl Factor for VoBetweenFactor {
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
                "VO factor has {} keys and got {} variables",
                self.core.keys.len(),
                vars.len()
            )));
        }
        let ti = variable_as::<SE3>(vars, 0)?;
        let tj = variable_as::<SE3>(vars, 1)?;
        let s = if vars.len() == 3 { scalar_as(vars, 2, "scale")? } else { 1.0 };
        if !(s.is_finite() && s > 0.0) {
            return Err(FactorError::Undefined(format!("camera scale s = {s} must be > 0")));
        }
        let zt = SE3::new(self.measured.rotation, self.measured.translation / s);
        let tij = ti.between(tj);
        let e = zt.between(&tij);
        let r = e.log();
        residual.copy_from_slice(r.as_slice());
        if let Some(mut jac) = jacobian {
            let jr_inv = SE3::right_jacobian_inv(&r);
            jac.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-jr_inv * tij.inverse().adjoint()));
            jac.fixed_view_mut::<6, 6>(0, 6).copy_from(&jr_inv);
            if vars.len() == 3 {
                let u = self.measured.rotation.inverse().act(&self.measured.translation) / (s * s);
                let eta = Vector6::new(0.0, 0.0, 0.0, u.x, u.y, u.z);
                jac.fixed_view_mut::<6, 1>(0, 12).copy_from(&(jr_inv * e.inverse().adjoint() * eta));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;
    use rigcal_engine::VectorVariable;

    fn random_pose(rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
        SE3::exp(&Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist }))
    }

    fn noise() -> SpeedDependentNoise {
        SpeedDependentNoise::from_std_devs([0.01, 0.01, 0.02, 0.05, 0.05, 0.1], 0.2, 1.5).unwrap()
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(23);
        for trial in 0..200 {
            let angle = [1e-7, 0.1, 1.0, 1.8][trial % 4];
            let ti = random_pose(&mut rng, 1.5, 3.0);
            let tj = random_pose(&mut rng, 1.5, 3.0);
            let s = rng.random_range(0.2..6.0);
            let zt = ti.between(&tj).compose(&random_pose(&mut rng, angle, 0.2));
            let z = SE3::new(zt.rotation, zt.translation * s);
            let f = VoBetweenFactor::with_scale(Key(0), Key(1), Key(2), z, 0.1, &noise(), s).unwrap();
            check_jacobians(&f, &[&ti, &tj, &VectorVariable::scalar(s)], 1e-6, 1e-5).unwrap();
            let f = VoBetweenFactor::new(Key(0), Key(1), zt, 0.1, &noise()).unwrap();
            check_jacobians(&f, &[&ti, &tj], 1e-6, 1e-5).unwrap();
        }
    }

    #[test]
    fn zero_residual_at_truth_and_speed_dependent_covariance() {
        let mut rng = StdRng::seed_from_u64(2);
        let ti = random_pose(&mut rng, 1.0, 3.0);
        let tj = random_pose(&mut rng, 1.0, 3.0);
        let s = 2.7;
        let zt = ti.between(&tj);
        let z = SE3::new(zt.rotation, zt.translation * s);
        let period = 0.05;
        let f = VoBetweenFactor::with_scale(Key(0), Key(1), Key(2), z, period, &noise(), s).unwrap();
        let mut r = [1.0; 6];
        f.evaluate(&[&ti, &tj, &VectorVariable::scalar(s)], &mut r, None).unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-12), "{r:?}");
        // Metric speed, eq. 13.
        let v = zt.translation.norm() / period;
        assert!((f.speed() - v).abs() < 1e-12 * v);
        let expected = noise().sigma_r0() * ((v + 0.2) / 1.5);
        assert!((f.covariance() - expected).amax() < 1e-9 * expected.amax());
        // Without a scale the speed is in camera units per second.
        let g = VoBetweenFactor::new(Key(0), Key(1), z, period, &noise()).unwrap();
        assert!((g.speed() - s * v).abs() < 1e-9 * s * v);
        // A new scale estimate changes the metric speed.
        let mut f = f;
        f.set_reference_scale(2.0 * s).unwrap();
        assert!((f.speed() - v / 2.0).abs() < 1e-12 * v);
        let mut g = g;
        assert!(g.set_reference_scale(1.0).is_err());
    }

    #[test]
    fn json_round_trip_through_dyn_factor() {
        let mut rng = StdRng::seed_from_u64(4);
        let (ti, tj) = (random_pose(&mut rng, 1.0, 3.0), random_pose(&mut rng, 1.0, 3.0));
        let z = random_pose(&mut rng, 1.0, 3.0);
        let mut full = *noise().sigma_r0();
        full[(0, 3)] = 1e-5;
        full[(3, 0)] = 1e-5;
        let n = SpeedDependentNoise::new(full, 0.1, 2.0).unwrap();
        let f: Box<dyn Factor> = Box::new(
            VoBetweenFactor::with_scale(Key(0), Key(1), Key(2), z, 0.1, &n, 1.7)
                .unwrap()
                .with_robust(RobustKernel::Cauchy(1.0)),
        );
        let json = serde_json::to_string(&f).unwrap();
        let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
        let sv = VectorVariable::scalar(1.9);
        let (mut r1, mut r2) = ([0.0; 6], [0.0; 6]);
        f.evaluate(&[&ti, &tj, &sv], &mut r1, None).unwrap();
        back.evaluate(&[&ti, &tj, &sv], &mut r2, None).unwrap();
        assert_eq!(r1, r2);
        assert_eq!(f.noise_model(), back.noise_model());
        // The noise parameters alone: diagonal and full forms.
        let d = serde_json::to_string(&noise()).unwrap();
        assert!(d.contains("\"sigma_r0\":[0.0001,"), "{d}");
        assert_eq!(serde_json::from_str::<SpeedDependentNoise>(&d).unwrap(), noise());
        let j = serde_json::to_string(&n).unwrap();
        assert_eq!(serde_json::from_str::<SpeedDependentNoise>(&j).unwrap(), n);
    }

    #[test]
    fn bad_input_is_an_error() {
        let c = *noise().sigma_r0();
        assert!(matches!(SpeedDependentNoise::new(c, 0.1, 0.0), Err(CalibrationInputError::NotPositive { .. })));
        assert!(matches!(SpeedDependentNoise::new(c, -0.1, 1.0), Err(CalibrationInputError::Negative { .. })));
        assert!(SpeedDependentNoise::new(c, f64::NAN, 1.0).is_err());
        let mut nd = c;
        nd[(4, 4)] = -1.0;
        let e = SpeedDependentNoise::new(nd, 0.1, 1.0).unwrap_err();
        assert!(e.to_string().contains("Σ_r0"), "{e}");
        let bad_json = r#"{"sigma_r0":[1,1,1,1,1,1],"lambda":0.1,"k":-2}"#;
        assert!(serde_json::from_str::<SpeedDependentNoise>(bad_json).is_err());
        // λ = 0 and a still camera: zero covariance.
        let still = SpeedDependentNoise::new(c, 0.0, 1.0).unwrap();
        assert!(VoBetweenFactor::new(Key(0), Key(1), SE3::identity(), 0.1, &still).is_err());
        assert!(VoBetweenFactor::new(Key(0), Key(1), SE3::identity(), 0.0, &noise()).is_err());
        assert!(VoBetweenFactor::with_scale(Key(0), Key(1), Key(2), SE3::identity(), 0.1, &noise(), 0.0).is_err());
        let f = VoBetweenFactor::with_scale(Key(0), Key(1), Key(2), SE3::identity(), 0.1, &noise(), 1.0).unwrap();
        let mut r = [0.0; 6];
        let p = SE3::identity();
        let err = f.evaluate(&[&p, &p, &VectorVariable::scalar(0.0)], &mut r, None).unwrap_err();
        assert!(matches!(err, FactorError::Undefined(_)));
    }
}
