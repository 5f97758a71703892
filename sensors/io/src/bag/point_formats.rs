//! Which LiDAR driver wrote a point topic, told from its PointCloud2 fields (or its message
//! type), and the per-point time convention that follows.
//!
//! # Formats
//!
//! | driver (point type) | fields (offset: datatype) | time field |
//! |---|---|---|
//! | Ouster, `ouster_ros` (`ouster_ros::Point`) | x 0, y 4, z 8, intensity 16: f32; `t` 20: u32; reflectivity 24, ring 26, ambient 28: u16; range 32: u32 | `t`, u32 ns after the header stamp |
//! | Velodyne, `velodyne_pointcloud` (`PointcloudXYZIRT`) | x 0, y 4, z 8, intensity 12: f32; ring 16: u16; `time` 18: f32 | `time`, f32 s after the header stamp |
//! | Hesai, `HesaiLidar_General_ROS` (`PointXYZIT`) | x 0, y 4, z 8, intensity 16: f32; `timestamp` 24: f64; ring 32: u16 | `timestamp`, f64 s since the epoch |
//! | RoboSense, `rslidar_sdk` (`XYZIRT`) | x 0, y 4, z 8, intensity 12: f32; ring 16: u16; `timestamp` 18: f64 | `timestamp`, f64 s since the epoch |
//! | Livox PointCloud2, `livox_ros_driver2` (`LivoxPointXyzrtlt`) | x 0, y 4, z 8, intensity 12: f32; tag 16, line 17: u8; `timestamp` 18: f64 | `timestamp`, f64 ns since the epoch |
//! | Livox PointCloud2 with offsets | x, y, z, intensity / reflectivity, tag, line; `offset_time`: u32 | `offset_time`, u32 ns after the header stamp |
//! | Livox `CustomMsg` ([`super::livox`]) | the message's points | `offset_time`, ns after the header stamp |
//!
//! # Detection
//!
//! By field names and datatypes, offsets aside (drivers differ in padding between versions):
//! a `t` of u32 is Ouster; a `time` of f32 beside a `ring` is Velodyne; `tag` and `line` are
//! Livox (time `timestamp` f64 or `offset_time` u32); a `timestamp` of f64 beside a u16 `ring`
//! is Hesai when the timestamp comes before the ring in the point, RoboSense when after. Any
//! other layout is not recognised: the readers then fall back to the generic rule (the first
//! of [`crate::pointcloud::TIME_FIELD_NAMES`] present, in the unit the configuration gives).

use super::livox::is_livox_custom;
use super::point_cloud2::{PointCloud2, PointField, FLOAT32, FLOAT64, UINT16, UINT32};
use super::{Bag, RosMessage};
use crate::error::ReadError;
use std::fmt;

/// The LiDAR driver a point topic comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LidarDriver {
    /// Ouster (`ouster_ros`).
    Ouster,
    /// Velodyne (`velodyne_pointcloud`).
    Velodyne,
    /// Hesai (`HesaiLidar_General_ROS` and successors).
    Hesai,
    /// RoboSense (`rslidar_sdk`).
    Robosense,
    /// Livox PointCloud2 (`livox_ros_driver`, `livox_ros_driver2`).
    LivoxPointCloud2,
    /// Livox `CustomMsg`.
    LivoxCustomMsg,
}

impl LidarDriver {
    /// Human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            LidarDriver::Ouster => "Ouster",
            LidarDriver::Velodyne => "Velodyne",
            LidarDriver::Hesai => "Hesai",
            LidarDriver::Robosense => "RoboSense",
            LidarDriver::LivoxPointCloud2 => "Livox PointCloud2",
            LidarDriver::LivoxCustomMsg => "Livox CustomMsg",
        }
    }
}

/// What the per-point times are counted from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeReference {
    /// Offsets after the message's header stamp.
    HeaderStamp,
    /// Absolute times since the Unix epoch.
    Epoch,
}

/// A recognised point format: the driver and its per-point time convention.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PointFormat {
    /// The driver.
    pub driver: LidarDriver,
    /// The per-point time channel of the converted [`crate::pointcloud::PointCloud`].
    pub time_field: String,
    /// Seconds per unit of the time field (1, or 1e-9 for nanoseconds).
    pub time_unit_s: f64,
    /// What the times are counted from.
    pub time_reference: TimeReference,
}

impl fmt::Display for PointFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let unit = if self.time_unit_s == 1.0 { "s" } else { "ns" };
        let from = match self.time_reference {
            TimeReference::HeaderStamp => "after the header stamp",
            TimeReference::Epoch => "since the epoch",
        };
        write!(f, "{} (per-point time `{}`, {unit} {from})", self.driver.name(), self.time_field)
    }
}

fn format(driver: LidarDriver, field: &str, unit_s: f64, reference: TimeReference) -> PointFormat {
    PointFormat { driver, time_field: field.to_string(), time_unit_s: unit_s, time_reference: reference }
}

/// The format of a PointCloud2 with these fields, `None` when not recognised (see the module
/// documentation for the rules).
pub fn detect_fields(fields: &[PointField]) -> Option<PointFormat> {
    let get =
        |name: &str, datatype: u8| fields.iter().find(|f| f.name == name && f.datatype == datatype && f.count >= 1);
    let has = |name: &str| fields.iter().any(|f| f.name == name);
    use TimeReference::{Epoch, HeaderStamp};
    if get("t", UINT32).is_some() {
        return Some(format(LidarDriver::Ouster, "t", 1e-9, HeaderStamp));
    }
    if has("tag") && has("line") {
        if get("timestamp", FLOAT64).is_some() {
            return Some(format(LidarDriver::LivoxPointCloud2, "timestamp", 1e-9, Epoch));
        }
        if get("offset_time", UINT32).is_some() {
            return Some(format(LidarDriver::LivoxPointCloud2, "offset_time", 1e-9, HeaderStamp));
        }
        return None;
    }
    if get("time", FLOAT32).is_some() && has("ring") {
        return Some(format(LidarDriver::Velodyne, "time", 1.0, HeaderStamp));
    }
    if let (Some(ts), Some(ring)) = (get("timestamp", FLOAT64), get("ring", UINT16)) {
        let driver = if ts.offset < ring.offset { LidarDriver::Hesai } else { LidarDriver::Robosense };
        return Some(format(driver, "timestamp", 1.0, Epoch));
    }
    None
}

/// The format of messages of `type_name` whose first message is `first` (a PointCloud2's
/// fields, or the Livox custom message type).
pub fn detect(type_name: &str, first: Option<&PointCloud2>) -> Option<PointFormat> {
    if is_livox_custom(type_name) {
        return Some(format(LidarDriver::LivoxCustomMsg, "offset_time", 1e-9, TimeReference::HeaderStamp));
    }
    detect_fields(&first?.fields)
}

impl Bag {
    /// The point format of `topic` (a `sensor_msgs/PointCloud2` topic, told from its first
    /// message, or a Livox `CustomMsg` topic); `None` for other types, an empty topic or fields
    /// that match no known driver.
    pub fn point_format(&self, topic: &str) -> Result<Option<PointFormat>, ReadError> {
        let Some(t) = self.topic(topic) else {
            return Err(self.file_error(format!("no topic {topic}")));
        };
        if is_livox_custom(&t.type_name) {
            return Ok(detect(&t.type_name, None));
        }
        if !super::cdr::same_type(&t.type_name, "sensor_msgs/PointCloud2") {
            return Ok(None);
        }
        match self.read_decoded(topic, None)?.next() {
            Some(Ok(RosMessage::PointCloud2(pc))) => Ok(detect(&t.type_name, Some(&pc))),
            Some(Err(e)) => Err(e),
            _ => Ok(None),
        }
    }
}
