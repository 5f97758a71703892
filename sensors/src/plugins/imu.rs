//! IMU plugin: `sensor_msgs/Imu` samples from a bag topic, with the noise densities of the
//! device (as in Kalibr's `imu.yaml`).
//!
//! It contributes its samples to the problem for the factors that use them (IMU
//! preintegration, which belongs to the LiDAR-inertial odometry front end); it adds no
//! variables by itself. `load` checks that the samples are finite and their stamps strictly
//! increasing.
//!
//! ```toml
//! [[sensors]]
//! type = "imu"
//! name = "imu"
//! bag = "run.mcap"
//! topic = "/imu"
//! gyro_noise_density = 1.7e-4          # rad / s / √Hz
//! accel_noise_density = 2.0e-3         # m / s² / √Hz
//! gyro_random_walk = 1.9e-5            # rad / s² / √Hz
//! accel_random_walk = 3.0e-3           # m / s³ / √Hz
//! ```

use crate::problem::CalibrationProblem;
use crate::sensor::{check_positive, Sensor, SensorData, SensorError, SensorKind};
use rigcal_io::bag::Bag;
use rigcal_io::bag::TimeRange;
use rigcal_io::error::{Location, ReadError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An IMU read from a bag; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Imu {
    /// Unique sensor name.
    pub name: String,
    /// The recording.
    pub bag: PathBuf,
    /// The `sensor_msgs/Imu` topic.
    pub topic: String,
    /// Gyroscope white-noise density, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Accelerometer white-noise density, m/s²/√Hz.
    pub accel_noise_density: f64,
    /// Gyroscope bias random walk, rad/s²/√Hz.
    pub gyro_random_walk: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_random_walk: f64,
    /// Keep samples from this time on (seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// Keep samples up to this time (seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
}

#[typetag::serde(name = "imu")]
impl Sensor for Imu {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> SensorKind {
        SensorKind::Imu
    }

    fn bag(&self) -> Option<&Path> {
        Some(&self.bag)
    }

    fn check(&self, field: &str) -> Result<(), SensorError> {
        check_positive(&format!("{field}.gyro_noise_density"), self.gyro_noise_density)?;
        check_positive(&format!("{field}.accel_noise_density"), self.accel_noise_density)?;
        check_positive(&format!("{field}.gyro_random_walk"), self.gyro_random_walk)?;
        check_positive(&format!("{field}.accel_random_walk"), self.accel_random_walk)?;
        for (key, v) in [("start_s", self.start_s), ("end_s", self.end_s)] {
            if v.is_some_and(|v| !v.is_finite()) {
                return Err(SensorError::Config {
                    field: format!("{field}.{key}"),
                    message: "expected a finite time in seconds".into(),
                });
            }
        }
        if let (Some(a), Some(b)) = (self.start_s, self.end_s) {
            if b <= a {
                return Err(SensorError::Config {
                    field: format!("{field}.end_s"),
                    message: format!("must be after start_s = {a}, got {b}"),
                });
            }
        }
        Ok(())
    }

    fn load(&self, base_dir: &Path) -> Result<SensorData, SensorError> {
        let path = if self.bag.is_absolute() { self.bag.clone() } else { base_dir.join(&self.bag) };
        let bag = Bag::open(&path)?;
        let range = (self.start_s.is_some() || self.end_s.is_some())
            .then(|| TimeRange::new(self.start_s.unwrap_or(f64::NEG_INFINITY), self.end_s.unwrap_or(f64::INFINITY)));
        let samples = bag.read_imu(&self.topic, range)?;
        for (i, pair) in samples.windows(2).enumerate() {
            if pair[1].stamp <= pair[0].stamp || !pair[1].stamp.is_finite() {
                return Err(ReadError::format(
                    &path,
                    Location::Message { topic: self.topic.clone(), index: i + 1 },
                    format!("IMU stamp {} s is not after the previous one, {} s", pair[1].stamp, pair[0].stamp),
                )
                .into());
            }
        }
        Ok(SensorData { imu: samples, ..SensorData::default() })
    }

    fn contribute(&self, data: &SensorData, problem: &mut CalibrationProblem) -> Result<(), SensorError> {
        if data.imu.len() < 2 {
            return Err(SensorError::TooLittleData {
                sensor: self.name.clone(),
                message: format!("{} IMU sample(s) on {}, at least 2 are needed", data.imu.len(), self.topic),
            });
        }
        problem.add_imu_samples(&self.name, data.imu.clone());
        Ok(())
    }
}
