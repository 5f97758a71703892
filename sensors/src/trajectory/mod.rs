//! Trajectories: timestamped poses `T_world_body` from another system (LiDAR-inertial odometry,
//! visual SLAM, ground truth), as read from TUM, KITTI, EuRoC and CSV files or from bag topics.
//!
//! A [`Trajectory`] holds stamps `t_k` in seconds (strictly increasing after
//! [`Trajectory::validate`]) and poses `T_world_body(t_k)` as [`SE3`] (`T_a_b` maps points of `b`
//! into `a`, as everywhere in rigcal). Optional per-pose covariances are 6x6 in the tangent order
//! `[ω; v]` with right perturbation (`T = T̂ · Exp(δ)`, `δ ~ N(0, Σ)`), radians and metres.

use nalgebra::Matrix6;
use rigcal_engine::lie::SE3;
use rigcal_factors::PoseSnippet;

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

    /// The trajectory as a [`PoseSnippet`] for SE(3) interpolation (checks that the stamps are
    /// finite and strictly increasing).
    pub fn to_snippet(&self) -> Result<PoseSnippet, rigcal_factors::CalibrationInputError> {
        PoseSnippet::new(self.stamps.clone(), self.poses.clone())
    }
}
