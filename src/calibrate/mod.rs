//! The trajectory-based LiDAR-camera calibration pipeline (Zhang et al.'s method, made robust):
//! time alignment, association, closed-form initialization, two-stage / joint / sliding-window
//! estimation and the observability analysis.
//!
//! * [`time_offset`]: first time offset from the cross-correlation of angular speeds.
//! * [`time_offset_consistency`]: whether the data determine the time offset (split halves).
//! * [`association`]: SE(3) interpolation of the denser trajectory at the other's stamps, gaps,
//!   VO jumps (new map segments), motion pairs.
//! * [`refine`]: nonlinear hand-eye with scale and time offset, marginal covariance, weak
//!   directions held.
//! * [`trajectory_fusion`]: the camera trajectory optimized with the LiDAR trajectory as prior
//!   (two-stage stage one; with `X` and `δ` free, the joint problem).
//! * [`pipeline`]: the whole calibration from two trajectories, in the mode asked for.
//! * [`sliding_window`]: the extrinsic estimated online over a moving window, old camera poses
//!   marginalized into a prior.
//! * [`config_run`]: every pair of a TOML config through the pipeline; result files and report.
//! * [`target_based`]: the target-based (checkerboard) calibration: corners + PnP, LiDAR board
//!   plane, closed form from the planes, joint LM, covariance.
//! * [`truth_check`]: the estimate against a simulated recording's `truth.json`.
//! * [`noise_rounds`]: when a solve is repeated at re-propagated noise models.
//! * [`trajectory_noise`]: a trajectory's noise model (white jitter, random walk, drift per
//!   metre) and the covariance of a motion under it.
//! * [`noise_estimation`]: that noise estimated from the data (hand-eye residuals of motion
//!   pairs of several lengths).
//! * [`lidar_pose_noise`]: the LiDAR pose covariance at a time (the trajectory's or the
//!   configured one).
//! * `keyframes`: camera key frames along the VO chains (fusion and sliding window).
//! * [`input_checks`]: the checks of input trajectories shared by the entry points.

pub mod association;
pub mod config_run;
pub mod input_checks;
mod keyframes;
pub mod lidar_pose_noise;
pub mod noise_estimation;
pub mod noise_rounds;
pub mod pipeline;
pub mod refine;
pub mod sliding_window;
pub mod target_based;
pub mod target_run;
pub mod time_offset;
pub mod time_offset_consistency;
pub mod trajectory_fusion;
pub mod trajectory_noise;
pub mod truth_check;
