//! The `board` table of a `[[calibrate]]` pair with `method = "target"`: the checkerboard, where
//! its session is in the recording, and which image + cloud pairs are its views.
//!
//! ```toml
//! [[calibrate]]
//! reference = "lidar"
//! target = "camera"
//! method = "target"
//! truth = "truth.json"                      # optional
//! [calibrate.board]
//! recording = "recording.mcap"              # default: the bag the target sensor reads
//! squares_x = 13                            # squares, not inner corners
//! squares_y = 10
//! square_size_m = 0.05
//! border_m = 0.03                           # white border round the squares (LiDAR outline)
//! image_topic = "/board/image_raw"          # CompressedImage or Image
//! camera_info_topic = "/board/camera_info"
//! lidar_topic = "/board/lidar"
//! window_s = 0.4                            # the board is still for ± window_s round each image
//! remove_background = true                  # drop the scene every view shares before segmenting
//! # image_stamps_s = [1700000061.53, …]     # only these images (camera clock), or
//! # time_ranges_s = [[1700000061.0, 1700000062.0], …]   # one view per range (LiDAR clock)
//! ```
//!
//! # Views
//!
//! By default every image on `image_topic` is a view: the board is taken to be still for
//! `± window_s` round it, and the LiDAR frames stamped in `[τ + δ − window_s, τ + δ + window_s]`
//! (`τ` the image's stamp, `δ` the pair's `time_offset.initial_s`, `t_lidar = τ + δ`) are
//! accumulated (the rig is still). `image_stamps_s` keeps only the images with those stamps
//! (within 1 ms). `time_ranges_s` makes one view per range `[a, b]` (LiDAR clock): the first
//! image with `τ + δ` in it and every frame stamped in it.

use super::{Finite, Positive};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

fn default_image_topic() -> String {
    "/board/image_raw".into()
}
fn default_camera_info_topic() -> String {
    "/board/camera_info".into()
}
fn default_lidar_topic() -> String {
    "/board/lidar".into()
}
fn default_window() -> Positive {
    Positive(0.4)
}
fn default_pixel_sigma() -> Positive {
    Positive(0.3)
}
fn default_range_sigma() -> Positive {
    Positive(0.02)
}
fn default_min_views() -> usize {
    3
}
fn default_min_normal_spread() -> Positive {
    Positive(0.005)
}

/// `[calibrate.board]`; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardSettings {
    /// The recording (MCAP / ROS 2 bag) with the session, relative to the config; default the
    /// bag the pair's target sensor reads.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<PathBuf>,
    /// Squares along the board's x axis (3 to 100).
    pub squares_x: usize,
    /// Squares along its y axis (3 to 100).
    pub squares_y: usize,
    /// Side of a square, metres.
    pub square_size_m: Positive,
    /// White border round the squares, metres (≥ 0; the plate's outline for the LiDAR).
    #[serde(default = "zero")]
    pub border_m: Finite,
    /// Image topic (`sensor_msgs/msg/CompressedImage` or `Image`).
    #[serde(default = "default_image_topic")]
    pub image_topic: String,
    /// `sensor_msgs/msg/CameraInfo` topic (the intrinsics).
    #[serde(default = "default_camera_info_topic")]
    pub camera_info_topic: String,
    /// `sensor_msgs/msg/PointCloud2` topic.
    #[serde(default = "default_lidar_topic")]
    pub lidar_topic: String,
    /// Half-width of the still window round an image, seconds.
    #[serde(default = "default_window")]
    pub window_s: Positive,
    /// Only the images with these stamps (camera clock, seconds).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub image_stamps_s: Vec<Finite>,
    /// One view per `[start, end]` range (LiDAR clock, seconds).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub time_ranges_s: Vec<[Finite; 2]>,
    /// Prior corner noise, pixels.
    #[serde(default = "default_pixel_sigma")]
    pub pixel_sigma: Positive,
    /// Prior LiDAR range noise, metres.
    #[serde(default = "default_range_sigma")]
    pub range_sigma_m: Positive,
    /// Fewest usable views (≥ 3).
    #[serde(default = "default_min_views")]
    pub min_views: usize,
    /// Smallest `λ_min / λ_max` of the board normals' scatter.
    #[serde(default = "default_min_normal_spread")]
    pub min_normal_spread: Positive,
    /// Remove the scene every view shares before segmenting the board
    /// ([`crate::calibrate::target_run::remove_static_background`]).
    #[serde(default = "default_true")]
    pub remove_background: bool,
}

fn default_true() -> bool {
    true
}

fn zero() -> Finite {
    Finite(0.0)
}

impl BoardSettings {
    /// The checks serde cannot express, as `(key below board, message)`.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        for (key, v) in [("squares_x", self.squares_x), ("squares_y", self.squares_y)] {
            if !(3..=100).contains(&v) {
                return Err((key, format!("expected 3 to 100 squares (inner corners + 1), got {v}")));
            }
        }
        if self.square_size_m.0 > 1.0 {
            return Err(("square_size_m", format!("expected metres in (0, 1], got {}", self.square_size_m.0)));
        }
        if !(0.0..=1.0).contains(&self.border_m.0) {
            return Err(("border_m", format!("expected metres in [0, 1], got {}", self.border_m.0)));
        }
        for (key, t) in [
            ("image_topic", &self.image_topic),
            ("camera_info_topic", &self.camera_info_topic),
            ("lidar_topic", &self.lidar_topic),
        ] {
            if t.trim().is_empty() {
                return Err((key, "expected a topic name".into()));
            }
        }
        if self.min_views < 3 {
            return Err(("min_views", format!("expected at least 3 views, got {}", self.min_views)));
        }
        if !self.image_stamps_s.is_empty() && !self.time_ranges_s.is_empty() {
            return Err(("time_ranges_s", "give either image_stamps_s or time_ranges_s, not both".into()));
        }
        for [a, b] in &self.time_ranges_s {
            if a.0 >= b.0 {
                return Err((
                    "time_ranges_s",
                    format!("expected [start, end] with start < end, got [{}, {}]", a.0, b.0),
                ));
            }
        }
        Ok(())
    }

    /// The plate's outline, width × height (metres).
    pub fn outline_m(&self) -> (f64, f64) {
        let s = self.square_size_m.0;
        let b = self.border_m.0;
        (self.squares_x as f64 * s + 2.0 * b, self.squares_y as f64 * s + 2.0 * b)
    }
}
