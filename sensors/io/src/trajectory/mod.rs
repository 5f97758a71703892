//! Trajectories: timestamped poses `T_world_body` from another system (LiDAR-inertial odometry,
//! visual SLAM, ground truth), as read from TUM, KITTI, EuRoC and CSV files or from bag topics.
//!
//! A [`Trajectory`] holds stamps `t_k` in seconds (strictly increasing after
//! [`Trajectory::validate`]) and poses `T_world_body(t_k)` as [`SE3`] (`T_a_b` maps points of `b`
//! into `a`, as everywhere in rigcal). Optional per-pose covariances are 6x6 in the tangent order
//! `[ω; v]` with right perturbation (`T = T̂ · Exp(δ)`, `δ ~ N(0, Σ)`), radians and metres.
//!
//! # Files
//!
//! | format | module | columns | stamps |
//! |---|---|---|---|
//! | TUM | [`tum`] | `t tx ty tz qx qy qz qw` | seconds |
//! | KITTI | [`kitti`] | `r11 r12 r13 tx r21 … r33 tz` + times file | seconds (times file) |
//! | EuRoC | [`euroc`] | `timestamp, p xyz, q wxyz, …` (CSV) | nanoseconds |
//! | CSV | [`csv`] | found by header name | configurable |
//!
//! Each reader has a pure `parse_*` function (text plus the `source` path used in errors, for
//! fuzzing and in-memory use) and a `read_*` wrapper; [`read_trajectory`] picks the reader from
//! [`TrajectoryFormat`] or [`detect`]. Readers never panic: any malformed input is a
//! [`ReadError`] naming the file, the 1-based line, the column and what was expected. The checks
//! shared by all readers are listed in the private `text` module doc: finite numbers, unit
//! quaternions within [`QUATERNION_NORM_TOLERANCE`] (then normalized), rotation matrices within
//! [`ROTATION_MATRIX_TOLERANCE`], strictly increasing stamps ([`DuplicateStamps`]), at least
//! one pose. [`write_tum`], [`write_kitti`] (+ [`write_kitti_times`]) and [`write_euroc`] write
//! trajectories back in shortest round-trip number form.

use std::path::Path;

use nalgebra::Matrix6;
use rigcal_engine::lie::SE3;
use rigcal_factors::PoseSnippet;

use crate::error::ReadError;

pub mod csv;
pub mod euroc;
pub mod format;
pub mod kitti;
pub mod options;
mod text;
pub mod tum;

pub use csv::{parse_csv, parse_csv_with, read_csv, read_csv_with, CsvOptions};
pub use euroc::{parse_euroc, parse_euroc_with, read_euroc, read_euroc_with, write_euroc};
pub use format::{detect, read_trajectory, read_trajectory_counted, read_trajectory_with, TrajectoryFormat};
pub use kitti::{
    find_kitti_times, parse_kitti, parse_kitti_with, parse_kitti_with_period, read_kitti, read_kitti_with, write_kitti,
    write_kitti_times,
};
pub use options::ReadOptions;
pub use text::{DuplicateStamps, TimeUnit, QUATERNION_NORM_TOLERANCE, ROTATION_MATRIX_TOLERANCE};
pub use tum::{parse_tum, parse_tum_with, read_tum, read_tum_with, write_tum};

/// Timestamped poses `T_world_body(t_k)`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// Stamps in seconds.
    pub stamps: Vec<f64>,
    /// Poses `T_world_body` at the stamps.
    pub poses: Vec<SE3>,
    /// Optional per-pose covariances, `[ω; v]` order, right perturbation (rad², m²).
    pub covariances: Option<Vec<Matrix6<f64>>>,
    /// Name of the world (parent) frame, when the source names it.
    pub frame_id: Option<String>,
    /// Name of the body (child) frame, when the source names it.
    pub child_frame_id: Option<String>,
}

impl Trajectory {
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.stamps.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }

    /// Time span `(first, last)` in seconds, `None` when empty.
    pub fn time_range(&self) -> Option<(f64, f64)> {
        Some((*self.stamps.first()?, *self.stamps.last()?))
    }

    /// Checks the invariants the readers guarantee: as many poses (and covariances, when
    /// present) as stamps, finite stamps strictly increasing, finite poses. `source` names the
    /// trajectory in the error, which gives the 0-based index of the offending pose.
    pub fn validate(&self, source: &Path) -> Result<(), ReadError> {
        if self.poses.len() != self.stamps.len() {
            return Err(ReadError::in_file(
                source,
                format!("{} poses for {} stamps: expected one pose per stamp", self.poses.len(), self.stamps.len()),
            ));
        }
        if let Some(c) = &self.covariances {
            if c.len() != self.stamps.len() {
                return Err(ReadError::in_file(
                    source,
                    format!("{} covariances for {} stamps: expected one per stamp", c.len(), self.stamps.len()),
                ));
            }
        }
        let mut previous: Option<f64> = None;
        for (k, (t, pose)) in self.stamps.iter().zip(&self.poses).enumerate() {
            if !t.is_finite() {
                return Err(ReadError::in_file(source, format!("pose {k}: stamp {t} is not finite")));
            }
            if let Some(p) = previous {
                if *t <= p {
                    return Err(ReadError::in_file(
                        source,
                        format!("pose {k}: stamp {t} is not after stamp {p} of pose {}: expected strictly increasing stamps", k - 1),
                    ));
                }
            }
            previous = Some(*t);
            let q = pose.rotation.quaternion();
            if !(pose.translation.iter().all(|c| c.is_finite()) && q.coords.iter().all(|c| c.is_finite())) {
                return Err(ReadError::in_file(source, format!("pose {k}: expected a finite pose")));
            }
        }
        Ok(())
    }

    /// The trajectory as a [`PoseSnippet`] for SE(3) interpolation (checks that the stamps are
    /// finite and strictly increasing).
    pub fn to_snippet(&self) -> Result<PoseSnippet, rigcal_factors::CalibrationInputError> {
        PoseSnippet::new(self.stamps.clone(), self.poses.clone())
    }
}
