//! The raw-data source of a LiDAR plugin: scans and IMU of a recording, turned into the LiDAR
//! trajectory by rigcal's own LiDAR-inertial odometry ([`rigcal_lio::bag_run`]).
//!
//! ```toml
//! [[sensors]]
//! type = "lidar"
//! name = "lidar"
//! odometry = { bag = "run.mcap", scans = "/livox/lidar", imu = "/imu/data",
//!              gyro_noise_density = 1.7e-4, accel_noise_density = 2.0e-3,       # rad/s/√Hz, m/s²/√Hz
//!              gyro_random_walk = 2.0e-5, accel_random_walk = 3.0e-3 }          # rad/s²/√Hz, m/s³/√Hz
//! ```
//!
//! Optional keys: `T_imu_lidar = { q_xyzw = [...], t_xyz_m = [...] }` (else the bag's TF tree
//! between the IMU's and the clouds' frames), `gravity_mps2` (9.81), `point_time_field` and
//! `point_time_unit` (`s`, `ms`, `us`, `ns`) (else those of the LiDAR driver recognised from the
//! clouds' fields, Ouster, Velodyne, Hesai, RoboSense or Livox, see
//! [`rigcal_io::bag::point_formats`]; else the first of `time`, `t`, `timestamp`, `offset_time`,
//! `time_offset`, `stamp`, in seconds), `start_s` / `end_s` (header stamps of the scans),
//! `scan_voxel_m` (registration downsampling, 0.5 m). The noise densities are those of the IMU's
//! data sheet or Kalibr's `imu.yaml`, in the units above; they must be finite and `> 0`.
//!
//! The trajectory is `T_world_lidar` at each frame's end (`t_s + T`) with the odometry's
//! per-pose covariances; the world frame is gravity-aligned (z up) at the first scan. The run's
//! warnings (moving start, degenerate directions, frames without an update) go into
//! [`crate::SensorData::warnings`].

use crate::sensor::{check_positive, LoadProgress, SensorError};
use nalgebra::Vector3;
use rigcal_engine::SE3;
use rigcal_io::bag::{Bag, TimeRange};
use rigcal_io::pose::QuaternionPose;
use rigcal_lio::{run_lio_on_bag, BagLioRun, BagLioSettings, ImuNoise};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

fn default_gravity() -> f64 {
    9.81
}

/// Unit of a per-point time field.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PointTimeUnit {
    /// Seconds (Livox ROS 2 `time` as float, Velodyne `time`).
    #[default]
    #[serde(rename = "s")]
    Seconds,
    /// Milliseconds.
    #[serde(rename = "ms")]
    Milliseconds,
    /// Microseconds.
    #[serde(rename = "us")]
    Microseconds,
    /// Nanoseconds (Livox `offset_time`, Ouster `t`).
    #[serde(rename = "ns")]
    Nanoseconds,
}

impl PointTimeUnit {
    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            PointTimeUnit::Seconds => 1.0,
            PointTimeUnit::Milliseconds => 1e-3,
            PointTimeUnit::Microseconds => 1e-6,
            PointTimeUnit::Nanoseconds => 1e-9,
        }
    }
}

/// Raw scans + IMU of a recording; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarOdometrySource {
    /// The recording (`.mcap`, `.db3`, a rosbag2 folder, or a ROS 1 `.bag`); relative to the config's folder.
    pub bag: PathBuf,
    /// The `sensor_msgs/PointCloud2` topic.
    pub scans: String,
    /// The `sensor_msgs/Imu` topic.
    pub imu: String,
    /// Gyroscope white-noise density, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Accelerometer white-noise density, m/s²/√Hz.
    pub accel_noise_density: f64,
    /// Gyroscope bias random walk, rad/s²/√Hz.
    pub gyro_random_walk: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_random_walk: f64,
    /// Gravity magnitude, m/s².
    #[serde(default = "default_gravity")]
    pub gravity_mps2: f64,
    /// `T_imu_lidar`; absent: from the bag's TF tree.
    #[serde(default, rename = "T_imu_lidar", skip_serializing_if = "Option::is_none")]
    pub imu_lidar: Option<QuaternionPose>,
    /// The per-point time field; absent: the recognised driver's, else the first of the usual
    /// names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_time_field: Option<String>,
    /// Unit of the per-point time field; absent: the recognised driver's, else seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_time_unit: Option<PointTimeUnit>,
    /// Use scans from this header stamp on (seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// Use scans up to this header stamp (seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// Voxel edge of the scan downsampling for registration, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan_voxel_m: Option<f64>,
}

/// `T_imu_lidar` checked; the error is a [`SensorError::Config`] for `error_field` whose message
/// names the setting under `setting` in the words of the simulator's config errors (the text
/// these settings have always had).
fn imu_lidar(pose: &QuaternionPose, setting: &str, error_field: String) -> Result<SE3, SensorError> {
    pose.to_unit_se3().map_err(|e| {
        let (setting, expected, got) = e.setting(setting);
        SensorError::Config {
            field: error_field,
            message: format!("simulation setting `{setting}`: expected {expected}, got {got}"),
        }
    })
}

impl LidarOdometrySource {
    /// Checks the settings; `field` names this table (e.g. `sensors[0].odometry`).
    pub fn check(&self, field: &str) -> Result<(), SensorError> {
        for (key, v) in [
            ("gyro_noise_density", self.gyro_noise_density),
            ("accel_noise_density", self.accel_noise_density),
            ("gyro_random_walk", self.gyro_random_walk),
            ("accel_random_walk", self.accel_random_walk),
            ("gravity_mps2", self.gravity_mps2),
        ] {
            check_positive(&format!("{field}.{key}"), v)?;
        }
        if let Some(v) = self.scan_voxel_m {
            check_positive(&format!("{field}.scan_voxel_m"), v)?;
        }
        for (key, topic) in [("scans", &self.scans), ("imu", &self.imu)] {
            if topic.is_empty() {
                return Err(SensorError::Config {
                    field: format!("{field}.{key}"),
                    message: "expected a topic name".into(),
                });
            }
        }
        if let Some(p) = &self.imu_lidar {
            imu_lidar(p, &format!("{field}.T_imu_lidar"), format!("{field}.T_imu_lidar"))?;
        }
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

    /// The odometry settings these keys stand for.
    pub fn settings(&self) -> Result<BagLioSettings, SensorError> {
        let noise = ImuNoise {
            gravity: Vector3::new(0.0, 0.0, -self.gravity_mps2),
            gyro_noise_density: self.gyro_noise_density,
            accel_noise_density: self.accel_noise_density,
            gyro_bias_random_walk: self.gyro_random_walk,
            accel_bias_random_walk: self.accel_random_walk,
        };
        let mut s = BagLioSettings::new(self.scans.clone(), self.imu.clone(), noise);
        s.imu_lidar = match &self.imu_lidar {
            Some(p) => Some(imu_lidar(p, "T_imu_lidar", "odometry.T_imu_lidar".into())?),
            None => None,
        };
        s.point_time_field = self.point_time_field.clone();
        s.point_time_unit_s = self.point_time_unit.map(PointTimeUnit::seconds);
        s.scan_voxel_size = self.scan_voxel_m;
        if self.start_s.is_some() || self.end_s.is_some() {
            s.time_range =
                Some(TimeRange::new(self.start_s.unwrap_or(f64::NEG_INFINITY), self.end_s.unwrap_or(f64::INFINITY)));
        }
        Ok(s)
    }

    /// Runs the odometry for `sensor` (relative paths from `base_dir`), reporting progress.
    pub fn run(
        &self,
        sensor: &str,
        base_dir: &Path,
        progress: &mut dyn FnMut(LoadProgress),
    ) -> Result<BagLioRun, SensorError> {
        let path = if self.bag.is_absolute() { self.bag.clone() } else { base_dir.join(&self.bag) };
        let bag = Bag::open(&path)?;
        let settings = self.settings()?;
        run_lio_on_bag(&bag, &settings, &mut |p| {
            progress(LoadProgress {
                what: "LiDAR-inertial odometry",
                done: p.frames_done as u64,
                total: p.frames_total,
            })
        })
        .map_err(|e| SensorError::Odometry { sensor: sensor.to_string(), source: Box::new(e) })
    }
}
