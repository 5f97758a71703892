//! Real-trajectory evaluation cases: a published SLAM estimate (ORB-SLAM2, S-PTAM) as the
//! camera trajectory, and its ground truth moved by a known extrinsic as the LiDAR trajectory.
//!
//! With the ground truth `G(t) = T_w_camera(t)` and a chosen `X = T_lidar_camera`, the LiDAR
//! trajectory is `L(t) = G(t) X⁻¹` (so `L X = G`), subsampled to the LiDAR rate. The estimate is
//! the camera trajectory `T_c0_camera` with its own world, drift, noise, failures and (for
//! monocular runs) unknown scale: the calibration errors against `X` are those a real SLAM
//! system produces. The ground truth of the data sets is the camera (optical) frame for TUM
//! RGB-D and the left camera for KITTI, the frames of the estimates.

use rigcal_engine::SE3;
use rigcal_io::trajectory::{read_trajectory_with, DuplicateStamps, ReadOptions};
use rigcal_io::{ReadError, Trajectory};
use std::path::Path;

/// Reads a ground truth and an estimate and builds the (LiDAR, camera) pair for `extrinsic`,
/// the LiDAR sampled at `lidar_rate_hz` (every k-th ground-truth pose); repeated ground-truth
/// stamps keep the first pose. KITTI files without a times file get stamps `k · kitti_period`.
pub fn ground_truth_case(
    groundtruth: &Path,
    estimate: &Path,
    extrinsic: &SE3,
    lidar_rate_hz: f64,
    kitti_period: Option<f64>,
) -> Result<(Trajectory, Trajectory), ReadError> {
    let options = ReadOptions { duplicate_stamps: DuplicateStamps::KeepFirst, kitti_period, ..ReadOptions::default() };
    let gt = read_trajectory_with(groundtruth, None, &options)?;
    let camera = read_trajectory_with(estimate, None, &options)?;
    let n = gt.stamps.len();
    let span = if n > 1 { gt.stamps[n - 1] - gt.stamps[0] } else { 0.0 };
    let rate = if span > 0.0 { (n - 1) as f64 / span } else { lidar_rate_hz };
    let step = ((rate / lidar_rate_hz).round() as usize).max(1);
    let x_inv = extrinsic.inverse();
    let mut lidar = Trajectory::default();
    for k in (0..n).step_by(step) {
        lidar.stamps.push(gt.stamps[k]);
        lidar.poses.push(gt.poses[k].compose(&x_inv));
    }
    Ok((lidar, Trajectory { covariances: None, ..camera }))
}
