//! Pose-source plugin: poses of the rig from another system (ground truth, GNSS/INS, wheel
//! odometry, a SLAM system other than the LiDAR's), used as a fixed reference exactly as the
//! LiDAR plugin's trajectory is (see [`crate::plugins::lidar`]).
//!
//! ```toml
//! [[sensors]]
//! type = "pose-source"
//! name = "ins"
//! trajectory = { bag = "run.mcap", topic = "/ins/odometry" }
//! noise = { rotation_deg = 0.1, translation_m = 0.02 }
//! ```

use crate::plugins::lidar::contribute_reference;
use crate::plugins::noise::PoseNoise;
use crate::problem::CalibrationProblem;
use crate::sensor::{Sensor, SensorData, SensorError, SensorKind};
use crate::source::TrajectorySource;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Poses from another system; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSource {
    /// Unique sensor name.
    pub name: String,
    /// Where the poses come from.
    pub trajectory: TrajectorySource,
    /// Pose noise used where the source has no covariance.
    pub noise: PoseNoise,
}

#[typetag::serde(name = "pose-source")]
impl Sensor for PoseSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> SensorKind {
        SensorKind::PoseSource
    }

    fn bag(&self) -> Option<&Path> {
        self.trajectory.bag.as_deref()
    }

    fn check(&self, field: &str) -> Result<(), SensorError> {
        self.trajectory.check(&format!("{field}.trajectory"))?;
        self.noise.check(&format!("{field}.noise"))
    }

    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError> {
        Ok(SensorData { trajectory: Some(self.trajectory.load(base_dir)?), ..SensorData::default() })
    }

    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError> {
        contribute_reference(&self.name, SensorKind::PoseSource, data, &self.noise, problem)
    }
}
