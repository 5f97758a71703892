//! Point clouds as read from PCD and PLY files and from `sensor_msgs/PointCloud2` messages.
//!
//! A [`PointCloud`] holds positions `(x, y, z)` in metres in the sensor frame, plus any number of
//! named scalar channels (intensity, ring, per-point time, normals, rgb…), each as long as the
//! positions. Organized clouds (a `width × height` image of points, e.g. a Kinect frame) keep
//! their shape; points without a return are NaN there, as in PCL and ROS (`is_dense == false`).

use nalgebra::Vector3;

/// Names that a per-point time channel goes by, in the order they are looked for
/// (Livox / Ouster / Velodyne / Hesai drivers and PCL).
pub const TIME_FIELD_NAMES: [&str; 6] = ["time", "t", "timestamp", "offset_time", "time_offset", "stamp"];

/// A named scalar channel of a point cloud.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// Field name as in the source (`intensity`, `time`, `normal_x`, `rgb`, …).
    pub name: String,
    /// One value per point.
    pub values: Vec<f64>,
}

/// Points in the sensor frame with named per-point channels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions in metres; NaN where an organized cloud has no return.
    pub points: Vec<Vector3<f64>>,
    /// Extra per-point channels, each with `points.len()` values.
    pub channels: Vec<Channel>,
    /// Width of an organized cloud (`points.len()` when unorganized).
    pub width: usize,
    /// Height of an organized cloud (1 when unorganized).
    pub height: usize,
    /// Acquisition stamp in seconds, when the source has one (a message header).
    pub stamp: Option<f64>,
    /// Sensor frame name, when the source has one.
    pub frame_id: Option<String>,
}

impl PointCloud {
    /// Number of points (including NaN points of an organized cloud).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The channel called `name`, if any.
    pub fn channel(&self, name: &str) -> Option<&[f64]> {
        self.channels.iter().find(|c| c.name == name).map(|c| c.values.as_slice())
    }

    /// The per-point time channel (first of [`TIME_FIELD_NAMES`] present), if any.
    pub fn point_times(&self) -> Option<(&str, &[f64])> {
        TIME_FIELD_NAMES.iter().find_map(|n| self.channel(n).map(|v| (*n, v)))
    }

    /// Whether every position is finite.
    pub fn is_dense(&self) -> bool {
        self.points.iter().all(|p| p.iter().all(|c| c.is_finite()))
    }

    /// The points with finite coordinates.
    pub fn finite_points(&self) -> impl Iterator<Item = &Vector3<f64>> {
        self.points.iter().filter(|p| p.iter().all(|c| c.is_finite()))
    }
}
