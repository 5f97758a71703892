//! A raw LiDAR scan as a driver gives it: points in the LiDAR frame, each at its own time.
//!
//! The LiDAR-inertial odometry (`rigcal-lio`) reads scans of this type, converted from a
//! recording's PointCloud2 messages or made by the simulator (`rigcal-sim`).

use nalgebra::Vector3;

/// One LiDAR frame as a driver gives it: raw points in the LiDAR frame at their own times.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LidarFrame {
    /// Frame start (s).
    pub stamp_s: f64,
    /// Points in the LiDAR frame at their own time (m).
    pub points: Vec<Vector3<f32>>,
    /// Time of each point after `stamp_s` (s, in `[0, 1/rate_hz)`).
    pub time_offsets_s: Vec<f32>,
    /// Lambertian intensity `albedo · cos(incidence)` of each point, in `[0, 1]`.
    pub intensities: Vec<f32>,
    /// Ring (spinning) or scan head (Livox) of each point.
    pub rings: Vec<u16>,
}

impl LidarFrame {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the frame has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}
