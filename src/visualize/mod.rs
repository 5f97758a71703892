//! Checking a LiDAR–camera calibration by eye and by number: "seeing is believing".
//!
//! * [`projection`]: LiDAR points (one scan, or several accumulated through a LiDAR
//!   trajectory) into the image through `T_lidar_camera` and a [`CameraModel`], and the
//!   z-buffer that culls points hidden behind nearer ones.
//! * [`overlay`]: the projected points as depth-coloured discs over the greyed image (PNG).
//! * [`colored_cloud`]: each visible point with the image's colour under it (PLY).
//! * [`plots`]: the calibration report's plots (SVG and PNG).
//! * [`report`]: `report.html` (self-contained) and `report.md`.
//! * [`target_report`]: their sections for target-based pairs and the method comparison.
//! * [`recording`]: a validation frame (image + nearest scan, deskewed) from a rigcal
//!   recording, and its overlay, coloured cloud and edge score.
//! * [`edge_alignment`]: a score of how well LiDAR depth discontinuities fall on image edges
//!   (Levinson & Thrun 2013), larger is better; a miscalibration lowers it.
//!
//! Frames follow rigcal's convention (`T_a_b` maps points of `b` into `a`): a LiDAR point
//! `p_l` is at `p_c = T_lidar_camera⁻¹ p_l` in the camera frame. Pixel coordinates are those of
//! [`CameraModel`]: pixel `(i, j)` (column, row) has its centre at `(u, v) = (i, j)`.
//!
//! [`CameraModel`]: rigcal_factors::camera_model::CameraModel

pub mod colored_cloud;
pub mod edge_alignment;
pub mod overlay;
pub mod plots;
pub mod projection;
pub mod recording;
pub mod report;
pub mod target_report;

use std::path::PathBuf;

pub use colored_cloud::{colored_cloud, ColoredCloudOptions};
pub use edge_alignment::{
    edge_alignment_score, lidar_edge_points, EdgeAlignment, EdgeOptions, EdgePoint, ImageEdgeMap,
};
pub use overlay::{encode_png, render_overlay, turbo, OverlayOptions};
pub use projection::{
    accumulate_scans, project_points, z_buffer_visibility, LidarScan, ProjectedPoint, ZBufferOptions,
};

/// Problems building or writing a visualization.
#[derive(Debug, thiserror::Error)]
pub enum VisualizeError {
    /// An option is out of range.
    #[error("invalid option {name} = {value}: {expected}")]
    InvalidOption {
        /// Option name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is expected.
        expected: &'static str,
    },
    /// The image has no pixels.
    #[error("the image is empty ({width} x {height} pixels)")]
    EmptyImage {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// No LiDAR point projects into the image (wrong extrinsic, wrong frame, empty scan).
    #[error("no LiDAR point of {points} projects into the {width} x {height} image in front of the camera")]
    NothingVisible {
        /// Points given.
        points: usize,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// Encoding an image failed.
    #[error("encoding {what}: {message}")]
    Encode {
        /// What was encoded.
        what: &'static str,
        /// The encoder's message.
        message: String,
    },
    /// Writing a file failed.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
}
