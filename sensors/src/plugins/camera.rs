//! Camera plugin: a camera whose trajectory `T_world_camera` comes from visual odometry / SLAM,
//! metric (stereo, RGB-D, VIO) or monocular with an unknown scale `s` (camera units per metre).
//!
//! It contributes one SE(3) pose variable per VO pose and a [`VoBetweenFactor`] between
//! consecutive poses, with Zhang et al.'s speed-dependent covariance (eq. 13)
//! `Σ_rv = (v + λ) Σ_r0 / k`, `v` the speed over the step (see `rigcal_factors::vo_between`).
//!
//! * `metric = true`: the poses are the VO poses as they are, the factors have no scale.
//! * `metric = false` (default): the pose variables are metric, `T = (R, t / s₀)` with the
//!   initial scale `s₀` (`initial_scale`, default 1), and a scale variable `s` is added; each
//!   factor compares the VO motion divided by `s` with the metric motion of its poses.
//!
//! ```toml
//! [[sensors]]
//! type = "camera"
//! name = "cam0"
//! trajectory = { file = "orb_slam.tum" }
//! metric = false
//! initial_scale = 1.0                       # camera units per metre
//! vo_noise = { rotation_deg = 0.1, translation_m = 0.01, lambda = 0.1, k = 1.0 }
//! ```
//!
//! `vo_noise.rotation_deg` / `translation_m` are the standard deviations of `Σ_r0` (per axis,
//! per step); `lambda` and `k` are in metres per second (camera units per second when metric is
//! false and the speed is taken in the VO's units before a scale is known).

use crate::problem::CalibrationProblem;
use crate::sensor::{check_non_negative, check_positive, Sensor, SensorData, SensorError, SensorKind};
use crate::source::TrajectorySource;
use rigcal_engine::SE3;
use rigcal_factors::{SpeedDependentNoise, VoBetweenFactor};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The speed-dependent VO noise settings (eq. 13 of Zhang et al. 2023).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoNoise {
    /// Rotation standard deviation of `Σ_r0`, degrees per axis.
    pub rotation_deg: f64,
    /// Translation standard deviation of `Σ_r0`, metres per axis.
    pub translation_m: f64,
    /// Speed offset `λ` (m/s): the noise at standstill is `λ/k Σ_r0`.
    pub lambda: f64,
    /// Speed normalization `k` (m/s).
    pub k: f64,
}

impl Default for VoNoise {
    fn default() -> Self {
        Self { rotation_deg: 0.1, translation_m: 0.01, lambda: 0.1, k: 1.0 }
    }
}

impl VoNoise {
    fn check(&self, field: &str) -> Result<(), SensorError> {
        check_positive(&format!("{field}.rotation_deg"), self.rotation_deg)?;
        check_positive(&format!("{field}.translation_m"), self.translation_m)?;
        check_non_negative(&format!("{field}.lambda"), self.lambda)?;
        check_positive(&format!("{field}.k"), self.k)
    }

    /// The factor-level noise description.
    pub fn speed_dependent(&self, sensor: &str) -> Result<SpeedDependentNoise, SensorError> {
        let r = self.rotation_deg.to_radians();
        let t = self.translation_m;
        SpeedDependentNoise::from_std_devs([r, r, r, t, t, t], self.lambda, self.k)
            .map_err(|source| SensorError::Input { sensor: sensor.to_string(), source })
    }
}

fn default_scale() -> f64 {
    1.0
}

/// A camera with a VO trajectory; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Unique sensor name (its frame in outputs).
    pub name: String,
    /// Where its VO trajectory comes from.
    pub trajectory: TrajectorySource,
    /// Whether the VO is metric (no scale to estimate).
    #[serde(default)]
    pub metric: bool,
    /// Initial camera scale `s₀` (camera units per metre) when not metric.
    #[serde(default = "default_scale")]
    pub initial_scale: f64,
    /// VO noise.
    #[serde(default)]
    pub vo_noise: VoNoise,
}

#[typetag::serde(name = "camera")]
impl Sensor for Camera {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> SensorKind {
        SensorKind::Camera
    }

    fn bag(&self) -> Option<&Path> {
        self.trajectory.bag.as_deref()
    }

    fn check(&self, field: &str) -> Result<(), SensorError> {
        self.trajectory.check(&format!("{field}.trajectory"))?;
        check_positive(&format!("{field}.initial_scale"), self.initial_scale)?;
        if self.metric && self.initial_scale != 1.0 {
            return Err(SensorError::Config {
                field: format!("{field}.initial_scale"),
                message: "a metric camera has scale 1; remove initial_scale or set metric = false".into(),
            });
        }
        self.vo_noise.check(&format!("{field}.vo_noise"))
    }

    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError> {
        Ok(SensorData { trajectory: Some(self.trajectory.load(base_dir)?), ..SensorData::default() })
    }

    fn trajectory_hints(&self) -> Result<crate::sensor::TrajectoryHints, SensorError> {
        Ok(crate::sensor::TrajectoryHints {
            metric: self.metric,
            vo_noise: Some(self.vo_noise.speed_dependent(&self.name)?),
        })
    }

    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError> {
        let vo = data.trajectory.as_ref().ok_or_else(|| SensorError::Config {
            field: self.name.clone(),
            message: "no trajectory was loaded".into(),
        })?;
        if vo.len() < 2 {
            return Err(SensorError::TooLittleData {
                sensor: self.name.clone(),
                message: format!("its VO trajectory has {} pose(s), at least 2 are needed", vo.len()),
            });
        }
        let noise = self.vo_noise.speed_dependent(&self.name)?;
        let s0 = if self.metric { 1.0 } else { self.initial_scale };
        let mut initial = vo.clone();
        for pose in &mut initial.poses {
            *pose = SE3::new(pose.rotation, pose.translation / s0);
        }
        let scale = (!self.metric).then(|| problem.scale_variable(&self.name, s0));
        let poses = problem
            .add_pose_variables(&self.name, &initial)
            .ok_or_else(|| SensorError::Config {
                field: self.name.clone(),
                message: "the sensor name is used twice, or more than 26 sensors add poses".into(),
            })?
            .clone();
        let input = |source| SensorError::Input { sensor: self.name.clone(), source };
        for k in 1..vo.len() {
            let measured = vo.poses[k - 1].between(&vo.poses[k]);
            let dt = vo.stamps[k] - vo.stamps[k - 1];
            let (i, j) = (poses.keys[k - 1], poses.keys[k]);
            let factor = match scale {
                Some(s) => VoBetweenFactor::with_scale(i, j, s, measured, dt, &noise, s0),
                None => VoBetweenFactor::new(i, j, measured, dt, &noise),
            }
            .map_err(input)?;
            problem.graph.add(factor);
        }
        Ok(())
    }
}
