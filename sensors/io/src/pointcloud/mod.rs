//! Point clouds as read from PCD and PLY files and from `sensor_msgs/PointCloud2` messages.
//!
//! A [`PointCloud`] holds positions `(x, y, z)` in metres in the sensor frame, plus any number of
//! named scalar channels (intensity, ring, per-point time, normals, rgb…), each as long as the
//! positions. Organized clouds (a `width × height` image of points, e.g. a Kinect frame) keep
//! their shape; points without a return are NaN there, as in PCL and ROS (`is_dense == false`).
//!
//! # Files
//!
//! * [`pcd`]: PCD v0.7 (v0.5/0.6 headers tolerated), `DATA ascii | binary | binary_compressed`;
//! * [`ply`]: PLY `ascii | binary_little_endian | binary_big_endian`, vertices kept, other
//!   elements (faces) skipped.
//!
//! Each has a pure `parse_*` function on bytes plus the `source` path used in errors, a `read_*`
//! file wrapper and a writer ([`write_pcd`], [`write_ply`]) that stores values losslessly;
//! [`read_point_cloud`] picks the reader by extension (then by the first bytes). Readers never
//! panic and never allocate from header counts before checking that the data can hold them;
//! errors ([`ReadError`]) name the file, header line, data line or byte offset, and what was
//! expected. Packed colours (`rgb`/`rgba` fields) are kept as the integer value of their 32
//! bits; [`unpack_rgb`] splits one.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use nalgebra::Vector3;

use crate::error::{read_bytes, ReadError};

mod input;
mod lzf;
mod output;
pub mod pcd;
pub mod ply;
mod scalar;

pub use pcd::{parse_pcd, read_pcd, write_pcd, PcdEncoding};
pub use ply::{parse_ply, read_ply, write_ply, write_ply_with, PlyEncoding};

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

/// Splits a packed colour (the value of an `rgb`/`rgba` channel: the `u32` `0xAARRGGBB` as an
/// integer f64) into `[r, g, b]`. `None` when the value is not an integer in `u32` range.
pub fn unpack_rgb(packed: f64) -> Option<[u8; 3]> {
    if !(packed.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&packed)) {
        return None;
    }
    let [_, r, g, b] = (packed as u32).to_be_bytes();
    Some([r, g, b])
}

/// Packs `[r, g, b]` into the value an `rgb` channel holds (`0x00RRGGBB` as f64).
pub fn pack_rgb([r, g, b]: [u8; 3]) -> f64 {
    f64::from(u32::from_be_bytes([0, r, g, b]))
}

/// Reads a point cloud, choosing the reader by extension (`.pcd`, `.ply`, case-insensitive) or,
/// for other names, by the first bytes (`ply` magic line, else a PCD header).
pub fn read_point_cloud(path: &Path) -> Result<PointCloud, ReadError> {
    let extension = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let data = read_bytes(path)?;
    match extension.as_deref() {
        Some("pcd") => parse_pcd(&data, path),
        Some("ply") => parse_ply(&data, path),
        _ if data.starts_with(b"ply") => parse_ply(&data, path),
        _ => parse_pcd(&data, path),
    }
}
