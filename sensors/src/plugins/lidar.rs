//! LiDAR plugin: a LiDAR whose trajectory `T_world_lidar` comes from LiDAR(-inertial) odometry:
//! either a finished trajectory (a TUM/KITTI/EuRoC/CSV file or a pose / TF topic of a bag), or
//! the raw scans and IMU of a recording, run through rigcal's LiDAR-inertial odometry
//! ([`super::lidar_odometry`]).
//!
//! It contributes its trajectory as a fixed reference of the problem (Zhang et al.'s LiDAR
//! trajectory prior): calibration factors interpolate it on SE(3). Per-pose covariances come from
//! the source when it has them (`PoseWithCovarianceStamped`, `Odometry`), else from `noise`
//! (isotropic, `[ω; v]`, rad² / m²).
//!
//! ```toml
//! [[sensors]]
//! type = "lidar"
//! name = "lidar"
//! trajectory = { file = "lidar.tum" }
//! noise = { rotation_deg = 0.05, translation_m = 0.005 }   # optional, default shown
//! ```
//!
//! or, from raw data (exactly one of `trajectory` and `odometry`):
//!
//! ```toml
//! [[sensors]]
//! type = "lidar"
//! name = "lidar"
//! odometry = { bag = "run.mcap", scans = "/livox/lidar", imu = "/imu/data",
//!              gyro_noise_density = 1.7e-4, accel_noise_density = 2.0e-3,
//!              gyro_random_walk = 2.0e-5, accel_random_walk = 3.0e-3 }
//! ```

use crate::plugins::lidar_odometry::LidarOdometrySource;
use crate::plugins::noise::PoseNoise;
use crate::problem::CalibrationProblem;
use crate::sensor::{LoadProgress, Sensor, SensorData, SensorError, SensorKind};
use crate::source::TrajectorySource;
use rigcal_io::trajectory::Trajectory;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Default LiDAR odometry pose noise: 0.05° and 5 mm per axis.
pub const DEFAULT_LIDAR_NOISE: PoseNoise = PoseNoise { rotation_deg: 0.05, translation_m: 0.005 };

fn default_noise() -> PoseNoise {
    DEFAULT_LIDAR_NOISE
}

/// A LiDAR with an odometry trajectory; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lidar {
    /// Unique sensor name (its frame in outputs).
    pub name: String,
    /// Where its finished trajectory comes from (or give `odometry`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectorySource>,
    /// The raw scans and IMU to run the LiDAR-inertial odometry on (or give `trajectory`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry: Option<LidarOdometrySource>,
    /// Pose noise used where the source has no covariance.
    #[serde(default = "default_noise")]
    pub noise: PoseNoise,
}

/// Checks that a trajectory has at least two poses (one motion) and fills missing covariances
/// from `noise`.
pub(crate) fn reference_with_noise(
    sensor: &str,
    trajectory: &Trajectory,
    noise: &PoseNoise,
) -> Result<Trajectory, SensorError> {
    if trajectory.len() < 2 {
        return Err(SensorError::TooLittleData {
            sensor: sensor.to_string(),
            message: format!("its trajectory has {} pose(s), at least 2 are needed", trajectory.len()),
        });
    }
    let mut t = trajectory.clone();
    if t.covariances.is_none() {
        t.covariances = Some(vec![noise.covariance(); t.len()]);
    }
    Ok(t)
}

/// Registers the loaded trajectory of `sensor` as a fixed reference of `problem` (shared by the
/// trajectory-reference plugins: LiDAR and pose source).
pub(crate) fn contribute_reference(
    sensor: &str,
    kind: SensorKind,
    data: &SensorData,
    noise: &PoseNoise,
    problem: &mut CalibrationProblem,
) -> Result<(), SensorError> {
    let trajectory = data
        .trajectory
        .as_ref()
        .ok_or_else(|| SensorError::Config { field: sensor.to_string(), message: "no trajectory was loaded".into() })?;
    let reference = reference_with_noise(sensor, trajectory, noise)?;
    problem.add_reference_trajectory(sensor, kind, reference);
    Ok(())
}

#[typetag::serde(name = "lidar")]
impl Sensor for Lidar {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> SensorKind {
        SensorKind::Lidar
    }

    fn bag(&self) -> Option<&Path> {
        self.odometry
            .as_ref()
            .map(|o| o.bag.as_path())
            .or_else(|| self.trajectory.as_ref().and_then(|t| t.bag.as_deref()))
    }

    fn check(&self, field: &str) -> Result<(), SensorError> {
        match (&self.trajectory, &self.odometry) {
            (Some(t), None) => t.check(&format!("{field}.trajectory"))?,
            (None, Some(o)) => o.check(&format!("{field}.odometry"))?,
            (Some(_), Some(_)) => {
                return Err(SensorError::Config {
                    field: format!("{field}.odometry"),
                    message: "give either `trajectory` (a finished LiDAR trajectory) or `odometry` (raw scans \
                              + IMU), not both"
                        .into(),
                })
            }
            (None, None) => {
                return Err(SensorError::Config {
                    field: field.to_string(),
                    message: "expected `trajectory = { … }` (a LiDAR trajectory) or `odometry = { bag = …, \
                              scans = …, imu = …, … }` (raw scans + IMU)"
                        .into(),
                })
            }
        }
        self.noise.check(&format!("{field}.noise"))
    }

    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError> {
        self.load_with_progress(base_dir, &mut |_| {})
    }

    fn load_with_progress(
        &self,
        base_dir: &Path,
        progress: &mut dyn FnMut(LoadProgress),
    ) -> Result<SensorData, SensorError> {
        match (&self.trajectory, &self.odometry) {
            (Some(t), _) => Ok(SensorData { trajectory: Some(t.load(base_dir)?), ..SensorData::default() }),
            (None, Some(o)) => {
                let run = o.run(&self.name, base_dir, progress)?;
                let warnings = run.warnings();
                Ok(SensorData { trajectory: Some(run.trajectory), warnings, ..SensorData::default() })
            }
            (None, None) => Err(SensorError::Config {
                field: self.name.clone(),
                message: "no `trajectory` and no `odometry` source".into(),
            }),
        }
    }

    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError> {
        contribute_reference(&self.name, SensorKind::Lidar, data, &self.noise, problem)
    }
}
