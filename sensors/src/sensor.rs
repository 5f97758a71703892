//! The sensor plugin interface: a [`Sensor`] reads its data and contributes variables and factors
//! to a [`CalibrationProblem`].
//!
//! Plugins are trait objects serialized with `typetag` (internally tagged by `type`), so a TOML
//! config lists them as
//!
//! ```toml
//! [[sensors]]
//! type = "camera"
//! name = "cam0"
//! trajectory = { file = "vo.tum" }
//! ```
//!
//! # Adding a sensor
//!
//! One new file in `sensors/src/plugins/` with a `#[derive(Serialize, Deserialize)]
//! #[serde(deny_unknown_fields)]` settings struct and `#[typetag::serde(name = "my-sensor")]
//! impl Sensor for MySensor`, plus its `pub mod` line in `plugins/mod.rs`. `check` rejects
//! impossible settings naming the field; `load` reads the data (returning [`SensorError`]s that
//! name the file); `contribute` adds its variables and factors. Nothing else changes: typetag
//! registers the type name, and the config, the CLI and the report pick it up.

use crate::problem::CalibrationProblem;
use rigcal_factors::CalibrationInputError;
use rigcal_io::error::ReadError;
use rigcal_io::imu::ImuSample;
use rigcal_io::trajectory::Trajectory;
use std::fmt;
use std::path::Path;

/// What kind of device a plugin stands for (used to pair sensors for calibration).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorKind {
    /// A LiDAR, whose trajectory comes from LiDAR(-inertial) odometry.
    Lidar,
    /// A camera, whose trajectory comes from visual odometry / SLAM.
    Camera,
    /// An inertial measurement unit.
    Imu,
    /// Poses from another system (ground truth, wheel odometry, GNSS/INS).
    PoseSource,
}

impl fmt::Display for SensorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SensorKind::Lidar => "lidar",
            SensorKind::Camera => "camera",
            SensorKind::Imu => "imu",
            SensorKind::PoseSource => "pose-source",
        })
    }
}

/// The data a sensor read from its sources.
#[derive(Clone, Debug, Default)]
pub struct SensorData {
    /// Its trajectory `T_world_sensor` (LiDAR odometry, VO, ground truth), if it has one.
    pub trajectory: Option<Trajectory>,
    /// IMU samples, for an IMU.
    pub imu: Vec<ImuSample>,
    /// What the loading noticed and a report should show (e.g. the LiDAR odometry's degenerate
    /// directions).
    pub warnings: Vec<String>,
}

/// Progress of a long [`Sensor::load_with_progress`] (e.g. the LiDAR odometry over the scans).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadProgress {
    /// What is running.
    pub what: &'static str,
    /// Items done (frames, messages).
    pub done: u64,
    /// Items in all, when known.
    pub total: Option<u64>,
}

/// A sensor could not be set up, read or added to the problem.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// A setting is impossible (`field` is its path in the config, e.g. `sensors[1].noise`).
    #[error("{field}: {message}")]
    Config {
        /// Path of the setting.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A data file or recording could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The data are too few for the sensor's role (e.g. a trajectory of one pose).
    #[error("sensor `{sensor}`: {message}")]
    TooLittleData {
        /// The sensor.
        sensor: String,
        /// What is missing.
        message: String,
    },
    /// The LiDAR-inertial odometry could not make the trajectory from the scans and IMU.
    #[error("sensor `{sensor}`: LiDAR-inertial odometry: {source}")]
    Odometry {
        /// The sensor.
        sensor: String,
        /// What went wrong (topic, message, reason).
        #[source]
        source: Box<rigcal_lio::BagLioError>,
    },
    /// The data cannot be used (too few poses, non-finite values, …).
    #[error("sensor `{sensor}`: {source}")]
    Input {
        /// The sensor.
        sensor: String,
        /// What is wrong.
        #[source]
        source: CalibrationInputError,
    },
}

/// How a sensor's trajectory enters a trajectory-based (hand-eye) calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryHints {
    /// The trajectory is metric (LiDAR odometry, ground truth, stereo / RGB-D VO); else its scale
    /// (units per metre) is estimated.
    pub metric: bool,
    /// The speed-dependent VO noise (eq. 13), for a camera.
    pub vo_noise: Option<rigcal_factors::SpeedDependentNoise>,
}

impl Default for TrajectoryHints {
    fn default() -> Self {
        Self { metric: true, vo_noise: None }
    }
}

/// A sensor of the rig; see the module documentation.
#[typetag::serde(tag = "type")]
pub trait Sensor: fmt::Debug + Send + Sync {
    /// The sensor's unique name in the config (also its frame name in outputs).
    fn name(&self) -> &str;

    /// The kind of device.
    fn kind(&self) -> SensorKind;

    /// Checks the settings; `field` is this sensor's path in the config (e.g. `sensors[0]`).
    fn check(&self, field: &str) -> Result<(), SensorError>;

    /// Reads the sensor's data; relative paths are taken from `base_dir` (the config's folder).
    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError>;

    /// [`Sensor::load`] for loads that take long (running an odometry), calling `progress` as
    /// it goes; the default calls `load`.
    fn load_with_progress(
        &self,
        base_dir: &Path,
        progress: &mut dyn FnMut(LoadProgress),
    ) -> Result<SensorData, SensorError> {
        let _ = progress;
        self.load(base_dir)
    }

    /// Adds the sensor's variables and factors for `data` to `problem`.
    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError>;
    /// How its trajectory enters a hand-eye calibration (default: metric, no VO noise).
    fn trajectory_hints(&self) -> Result<TrajectoryHints, SensorError> {
        Ok(TrajectoryHints::default())
    }

    /// The recording (bag) the sensor's data are read from, as its settings give it (relative
    /// to the config's folder), if any (default: none).
    fn bag(&self) -> Option<&Path> {
        None
    }
}

/// Checks that a setting is a finite value `> 0`.
pub fn check_positive(field: &str, value: f64) -> Result<(), SensorError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SensorError::Config {
            field: field.to_string(),
            message: format!("expected a finite value > 0, got {value}"),
        })
    }
}

/// Checks that a setting is a finite value `≥ 0`.
pub fn check_non_negative(field: &str, value: f64) -> Result<(), SensorError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SensorError::Config {
            field: field.to_string(),
            message: format!("expected a finite value >= 0, got {value}"),
        })
    }
}
