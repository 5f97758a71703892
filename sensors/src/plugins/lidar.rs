//! LiDAR plugin: a LiDAR whose trajectory `T_world_lidar` comes from LiDAR(-inertial) odometry
//! (a TUM/KITTI/EuRoC/CSV file or a pose / TF topic of a bag).
//!
//! It contributes its trajectory as a fixed reference of the problem (the paper's LiDAR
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

use crate::plugins::noise::PoseNoise;
use crate::problem::CalibrationProblem;
use crate::sensor::{Sensor, SensorData, SensorError, SensorKind};
use crate::source::TrajectorySource;
use crate::trajectory::Trajectory;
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
    /// Where its trajectory comes from.
    pub trajectory: TrajectorySource,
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

    fn check(&self, field: &str) -> Result<(), SensorError> {
        self.trajectory.check(&format!("{field}.trajectory"))?;
        self.noise.check(&format!("{field}.noise"))
    }

    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError> {
        Ok(SensorData { trajectory: Some(self.trajectory.load(base_dir)?), ..SensorData::default() })
    }

    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError> {
        contribute_reference(&self.name, SensorKind::Lidar, data, &self.noise, problem)
    }
}
