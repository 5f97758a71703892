//! `rigcal inspect FILE`: what a recording or data file holds.
//!
//! * Bags (`.mcap`, `.db3`, rosbag2 folders, ROS 1 `.bag`): topics, message types, counts,
//!   rates and time range, like `ros2 bag info`, served from the MCAP summary or the ROS 1 bag's
//!   index when the file has one.
//! * Point clouds (`.pcd`, `.ply`): point count, organized shape, fields, finite points, bounds.
//! * Trajectory files (TUM, KITTI, EuRoC, CSV): format, pose count, time range, mean rate,
//!   path length and total rotation.

use rigcal_io::bag::{self, BagInfo};
use rigcal_io::pointcloud;
use rigcal_io::trajectory::{self, DuplicateStamps, ReadOptions, TrajectoryFormat};
use rigcal_io::ReadError;
use serde::Serialize;
use std::fmt;
use std::path::Path;

/// Summary of a trajectory file.
#[derive(Clone, Debug, Serialize)]
pub struct TrajectorySummary {
    /// The file.
    pub file: String,
    /// Its format.
    pub format: String,
    /// Number of poses.
    pub poses: usize,
    /// First stamp, seconds.
    pub start_s: f64,
    /// Last stamp, seconds.
    pub end_s: f64,
    /// Mean pose rate, Hz.
    pub rate_hz: f64,
    /// Sum of the translation steps, in the file's units.
    pub path_length: f64,
    /// Sum of the rotation angles of the steps, degrees.
    pub total_rotation_deg: f64,
    /// Whether per-pose covariances are present.
    pub has_covariances: bool,
    /// Problems found that did not stop the reading (repeated stamps).
    pub warnings: Vec<String>,
}

/// Summary of a point-cloud file.
#[derive(Clone, Debug, Serialize)]
pub struct PointCloudSummary {
    /// The file.
    pub file: String,
    /// Number of points (with NaN points of an organized cloud).
    pub points: usize,
    /// Points with finite coordinates.
    pub finite_points: usize,
    /// `width × height`.
    pub width: usize,
    /// Rows of an organized cloud (1 when unorganized).
    pub height: usize,
    /// Extra fields besides x, y, z.
    pub channels: Vec<String>,
    /// Per-point time field, if any.
    pub time_field: Option<String>,
    /// Axis-aligned bounds of the finite points, `[min, max]` per axis.
    pub bounds: Option<[[f64; 2]; 3]>,
}

/// What `rigcal inspect` found.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum InspectReport {
    /// A recording.
    Bag(BagInfo),
    /// A point cloud.
    PointCloud(PointCloudSummary),
    /// A trajectory.
    Trajectory(TrajectorySummary),
}

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Inspects `path`, choosing bag / point cloud / trajectory by its extension (a folder is a
/// rosbag2 bag).
pub fn inspect_path(path: &Path) -> Result<InspectReport, ReadError> {
    let ext = extension(path);
    if path.is_dir() || matches!(ext.as_str(), "mcap" | "db3" | "bag") {
        return Ok(InspectReport::Bag(bag::inspect(path)?));
    }
    if matches!(ext.as_str(), "pcd" | "ply") {
        let cloud = pointcloud::read_point_cloud(path)?;
        let finite: Vec<_> = cloud.finite_points().collect();
        let bounds = (!finite.is_empty()).then(|| {
            let mut b = [[f64::INFINITY, f64::NEG_INFINITY]; 3];
            for p in &finite {
                for (axis, bound) in b.iter_mut().enumerate() {
                    bound[0] = bound[0].min(p[axis]);
                    bound[1] = bound[1].max(p[axis]);
                }
            }
            b
        });
        return Ok(InspectReport::PointCloud(PointCloudSummary {
            file: path.display().to_string(),
            points: cloud.len(),
            finite_points: finite.len(),
            width: cloud.width,
            height: cloud.height,
            channels: cloud.channels.iter().map(|c| c.name.clone()).collect(),
            time_field: cloud.point_times().map(|(n, _)| n.to_string()),
            bounds,
        }));
    }
    let text = rigcal_io::error::read_text(path)?;
    let format = trajectory::detect(path, &text)?;
    let mut warnings = Vec::new();
    let t = match trajectory::read_trajectory(path, Some(format)) {
        Ok(t) => t,
        Err(e) if e.to_string().contains("repeats the stamp") => {
            let options = ReadOptions { duplicate_stamps: DuplicateStamps::KeepFirst, ..ReadOptions::default() };
            let t = trajectory::read_trajectory_with(path, Some(format), &options)?;
            warnings.push(format!("repeated stamps: the first pose of each repeat was kept ({e})"));
            t
        }
        Err(e) => return Err(e),
    };
    let (start_s, end_s) = t.time_range().unwrap_or((f64::NAN, f64::NAN));
    let mut path_length = 0.0;
    let mut rotation = 0.0;
    for w in t.poses.windows(2) {
        let d = w[0].between(&w[1]);
        path_length += d.translation.norm();
        rotation += d.rotation.log().norm();
    }
    let rate_hz = if t.len() > 1 && end_s > start_s { (t.len() - 1) as f64 / (end_s - start_s) } else { 0.0 };
    Ok(InspectReport::Trajectory(TrajectorySummary {
        file: path.display().to_string(),
        format: format_name(format).to_string(),
        poses: t.len(),
        start_s,
        end_s,
        rate_hz,
        path_length,
        total_rotation_deg: rotation.to_degrees(),
        has_covariances: t.covariances.is_some(),
        warnings,
    }))
}

fn format_name(f: TrajectoryFormat) -> &'static str {
    match f {
        TrajectoryFormat::Tum => "tum",
        TrajectoryFormat::Kitti => "kitti",
        TrajectoryFormat::Euroc => "euroc",
        TrajectoryFormat::Csv => "csv",
    }
}

impl fmt::Display for InspectReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InspectReport::Bag(info) => write!(f, "{info}"),
            InspectReport::PointCloud(c) => {
                writeln!(f, "File:          {}", c.file)?;
                writeln!(f, "Kind:          point cloud")?;
                writeln!(f, "Points:        {} ({} finite)", c.points, c.finite_points)?;
                if c.height > 1 {
                    writeln!(f, "Organized:     {} x {}", c.width, c.height)?;
                }
                writeln!(f, "Fields:        x y z {}", c.channels.join(" "))?;
                if let Some(t) = &c.time_field {
                    writeln!(f, "Point times:   {t}")?;
                }
                if let Some(b) = c.bounds {
                    writeln!(
                        f,
                        "Bounds:        x [{:.3}, {:.3}]  y [{:.3}, {:.3}]  z [{:.3}, {:.3}]",
                        b[0][0], b[0][1], b[1][0], b[1][1], b[2][0], b[2][1]
                    )?;
                }
                Ok(())
            }
            InspectReport::Trajectory(t) => {
                writeln!(f, "File:          {}", t.file)?;
                writeln!(f, "Kind:          trajectory ({})", t.format)?;
                writeln!(f, "Poses:         {}", t.poses)?;
                writeln!(f, "Time:          {:.6} .. {:.6} s ({:.3} s)", t.start_s, t.end_s, t.end_s - t.start_s)?;
                writeln!(f, "Rate:          {:.3} Hz", t.rate_hz)?;
                writeln!(f, "Path length:   {:.3}", t.path_length)?;
                writeln!(f, "Rotation:      {:.1} deg in total", t.total_rotation_deg)?;
                writeln!(f, "Covariances:   {}", if t.has_covariances { "yes" } else { "no" })?;
                for w in &t.warnings {
                    writeln!(f, "Warning:       {w}")?;
                }
                Ok(())
            }
        }
    }
}
