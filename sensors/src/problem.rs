//! The calibration problem that sensor plugins fill: a factor graph with its initial values,
//! plus the data that calibration factors refer to but that are not variables (reference
//! trajectories such as the LiDAR odometry, IMU streams).
//!
//! Each sensor gets its own key symbol (`A`, `B`, … in the order sensors first add variables),
//! so pose `k` of the second sensor is `Key::symbol('B', k)`; its scale variable (if any) is
//! `Key::symbol('s', n)` with `n` the sensor's index among sensors with a scale.

use crate::sensor::SensorKind;
use rigcal_engine::{FactorGraph, Key, Values, VectorVariable, SE3};
use rigcal_io::imu::ImuSample;
use rigcal_io::trajectory::Trajectory;
use std::collections::BTreeMap;

/// The pose variables one sensor added.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorPoses {
    /// Stamps of the poses (seconds).
    pub stamps: Vec<f64>,
    /// Their keys, one per stamp.
    pub keys: Vec<Key>,
}

/// A trajectory held fixed as a reference (not a variable), with its sensor kind.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceTrajectory {
    /// Kind of the sensor it belongs to.
    pub kind: SensorKind,
    /// The poses and, where known, their covariances.
    pub trajectory: Trajectory,
}

/// Factors, values and reference data of one calibration; see the module documentation.
#[derive(Debug, Default)]
pub struct CalibrationProblem {
    /// The factors.
    pub graph: FactorGraph,
    /// Initial values of every variable.
    pub values: Values,
    references: BTreeMap<String, ReferenceTrajectory>,
    poses: BTreeMap<String, SensorPoses>,
    scales: BTreeMap<String, Key>,
    imu: BTreeMap<String, Vec<ImuSample>>,
    symbols: BTreeMap<String, char>,
}

const SENSOR_SYMBOLS: &str = "ABCDEFGHIJKLMNOPQRSTUVWXYZ";

impl CalibrationProblem {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// The key symbol of `sensor`, allocated on first use; `None` past 26 sensors.
    pub fn symbol(&mut self, sensor: &str) -> Option<char> {
        if let Some(c) = self.symbols.get(sensor) {
            return Some(*c);
        }
        let c = SENSOR_SYMBOLS.chars().nth(self.symbols.len())?;
        self.symbols.insert(sensor.to_string(), c);
        Some(c)
    }

    /// Registers a fixed reference trajectory of `sensor` (replacing an earlier one).
    pub fn add_reference_trajectory(&mut self, sensor: &str, kind: SensorKind, trajectory: Trajectory) {
        self.references.insert(sensor.to_string(), ReferenceTrajectory { kind, trajectory });
    }

    /// The reference trajectory of `sensor`.
    pub fn reference_trajectory(&self, sensor: &str) -> Option<&ReferenceTrajectory> {
        self.references.get(sensor)
    }

    /// Every reference trajectory by sensor name.
    pub fn reference_trajectories(&self) -> &BTreeMap<String, ReferenceTrajectory> {
        &self.references
    }

    /// Adds one SE(3) pose variable per pose of `initial` for `sensor` and returns their keys.
    /// Returns `None` when the sensor already has pose variables or no symbol is left.
    pub fn add_pose_variables(&mut self, sensor: &str, initial: &Trajectory) -> Option<&SensorPoses> {
        if self.poses.contains_key(sensor) {
            return None;
        }
        let symbol = self.symbol(sensor)?;
        let keys: Vec<Key> = (0..initial.len() as u64).map(|k| Key::symbol(symbol, k)).collect();
        for (key, pose) in keys.iter().zip(&initial.poses) {
            self.values.insert_or_assign_boxed(*key, Box::new(*pose));
        }
        self.poses.insert(sensor.to_string(), SensorPoses { stamps: initial.stamps.clone(), keys });
        self.poses.get(sensor)
    }

    /// The pose variables of `sensor`.
    pub fn pose_variables(&self, sensor: &str) -> Option<&SensorPoses> {
        self.poses.get(sensor)
    }

    /// The scale variable of `sensor`, added with `initial` on first call.
    pub fn scale_variable(&mut self, sensor: &str, initial: f64) -> Key {
        if let Some(k) = self.scales.get(sensor) {
            return *k;
        }
        let key = Key::symbol('s', self.scales.len() as u64);
        self.values.insert_or_assign_boxed(key, Box::new(VectorVariable::scalar(initial)));
        self.scales.insert(sensor.to_string(), key);
        key
    }

    /// The scale variable of `sensor`, if it has one.
    pub fn scale_key(&self, sensor: &str) -> Option<Key> {
        self.scales.get(sensor).copied()
    }

    /// Registers the IMU samples of `sensor`.
    pub fn add_imu_samples(&mut self, sensor: &str, samples: Vec<ImuSample>) {
        self.imu.insert(sensor.to_string(), samples);
    }

    /// The IMU samples of `sensor`.
    pub fn imu_samples(&self, sensor: &str) -> Option<&[ImuSample]> {
        self.imu.get(sensor).map(Vec::as_slice)
    }

    /// The current value of pose variable `key`.
    pub fn pose(&self, key: Key) -> Option<&SE3> {
        self.values.get::<SE3>(key)
    }
}
