//! # rigcal-factors
//!
//! The factors of rigcal, one file per factor, each with its math (residual, frames, units,
//! noise) in its doc comment and analytic Jacobians checked against central differences in its
//! tests; what factors need to be built (camera models, IMU preintegration, SE(3) pose
//! interpolation, the k-d-tree point-cloud map of the ICP factors). Depends on `rigcal-engine`
//! only.
//!
//! What it is not for: solving (the engine is `rigcal-engine`; the solvers built on these
//! factors, closed-form and certified hand-eye, chordal initialization and ICP registration,
//! are `rigcal-solvers`) or reading files (the g2o / BAL graph formats and sensor recordings are `rigcal-io`).
//!
//! Adding a factor: one new file here with a struct holding a `#[serde(flatten)]`
//! [`FactorCore`](rigcal_engine::FactorCore) (keys, noise model, robust kernel) next to the
//! factor's own data, `#[typetag::serde] impl Factor` with
//! [`impl_factor_core!`](rigcal_engine::impl_factor_core) and the residual and Jacobians, the
//! doc-commented math and a Jacobian test using `rigcal_engine::numeric::check_jacobians`; then
//! a `pub mod` line below. Nothing in the engine changes.

pub mod between_se2;
pub mod between_se3;
pub mod board_pnp;
pub mod camera_model;
pub mod directional_prior_se3;
pub mod hand_eye;
pub mod imu_bias_random_walk;
pub mod imu_factor;
pub mod imu_preintegration;
pub mod lidar_board_plane;
pub mod lidar_board_range;
pub mod lidar_trajectory_prior;
pub mod pose_interpolation;
pub mod position_prior_se3;
pub mod prior_se2;
pub mod prior_se3;
pub mod reprojection;
pub mod snavely_camera;
pub mod snavely_reprojection;
pub mod vo_between;

pub use between_se2::BetweenSE2;
pub use between_se3::BetweenSE3;
pub use board_pnp::{solve_board_pose, BoardPnpFactor, BoardPose, BoardTarget};
pub use camera_model::{CameraModel, Distortion, DistortionKind};
pub use hand_eye::{HandEyeFactor, HandEyeReference, MeasuredMotion, NoiseLinearization};
pub use imu_bias_random_walk::ImuBiasRandomWalk;
pub use imu_factor::{ImuFactor, ImuFactorWithExtrinsic};
pub use imu_preintegration::{ImuError, ImuParams, NavState, PreintegratedImu};
pub use lidar_board_plane::LidarBoardPlaneFactor;
pub use lidar_board_range::LidarBoardRangeFactor;
pub use lidar_trajectory_prior::{LidarPriorReference, LidarTrajectoryPrior};
pub use pose_interpolation::{CalibrationInputError, PoseSnippet};
pub use position_prior_se3::PositionPriorSE3;
pub use prior_se2::PriorSE2;
pub use prior_se3::PriorSE3;
pub use reprojection::ReprojectionFactor;
pub use snavely_camera::SnavelyCamera;
pub use snavely_reprojection::SnavelyReprojection;
pub use vo_between::{SpeedDependentNoise, VoBetweenFactor};
pub mod icp_point_to_plane;
pub mod icp_point_to_point;
pub mod point_cloud_map;
pub use icp_point_to_plane::{IcpFactorError, IcpPointToPlaneFactor, PlaneCorrespondence};
pub use icp_point_to_point::{IcpPointToPointFactor, PointCorrespondence};
pub use point_cloud_map::{MapError, MapOptions, PointCloudMap};
