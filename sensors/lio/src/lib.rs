//! # rigcal-lio
//!
//! LiDAR-inertial odometry, rigcal's LiDAR front end: from raw scans with per-point times and an
//! IMU stream to the LiDAR trajectory `T_world_lidar` with per-pose covariance.
//!
//! Depends on `rigcal-io` (scans as [`rigcal_io::LidarFrame`], IMU samples, recordings,
//! trajectories), `rigcal-factors` (IMU preintegration, point-to-plane factors) and
//! `rigcal-engine` (the smoother's optimizer). What it is not for: making scans (the simulator,
//! `rigcal-sim`, is only a dev-dependency of the tests) and calibrating (`rigcal-sensors`'s LiDAR
//! plugin runs it as its `odometry` source).
//!
//! One concept per file:
//!
//! * [`imu_propagation`]: the state `(R, p, v, b_a, b_g)` of `T_world_imu`, its 15-dimensional
//!   error state, IMU propagation with covariance between frames.
//! * [`deskew`]: per-point motion compensation with the propagated IMU poses.
//! * [`voxel_downsample`]: voxel-grid centroids (and the voxel hash shared with the map).
//! * [`local_map`]: a voxel-hash map of world points around the current pose, nearest
//!   neighbours and local planes.
//! * [`lio_odometry`]: the per-frame loop, an iterated error-state Kalman filter with
//!   point-to-plane scan-to-map updates (FAST-LIO2-like).
//! * [`metrics`]: ATE after SE(3) alignment, RPE, distance.
//! * [`initialization`]: the initial state from the IMU alone (gravity, gyro bias, static or
//!   moving start).
//! * [`degeneracy`]: weak registration directions (e.g. along a corridor), per frame and summed.
//! * [`bag_run`]: the odometry on a recording's PointCloud2 scans and Imu messages.
//! * [`smoother`]: the optional sliding-window smoother on the engine behind the filter (IMU
//!   preintegration, bias random walk and scan-to-map factors over the last `N` frames, the
//!   oldest marginalized into a prior), enabled by [`LioOptions::smoother`].
//!
//! Frames and conventions follow docs/conventions.md: `T_a_b` maps points of b into a, tangents `[ω; v]`
//! with right perturbation, metres, radians, seconds. The trajectory is a
//! [`rigcal_io::Trajectory`] (write it with [`rigcal_io::trajectory::write_tum`]).
//!
//! Without the smoother the filter's estimates are final per frame; with it, a frame's estimate
//! is final when it leaves the smoother's window.

pub mod bag_run;
pub mod degeneracy;
pub mod deskew;
pub mod error;
pub mod imu_propagation;
pub mod initialization;
pub mod lio_odometry;
pub mod local_map;
pub mod metrics;
pub mod smoother;
pub mod voxel_downsample;

pub use bag_run::{run_lio_on_bag, BagLioError, BagLioProgress, BagLioRun, BagLioSettings};
pub use degeneracy::{DegeneracySummary, FrameDegeneracy};
pub use error::LioError;
pub use imu_propagation::{ImuNoise, LioState, Matrix15};
pub use initialization::{initialize_from_imu, Initialization, InitializationOptions, StartMotion};
pub use lio_odometry::{FrameEstimate, LioOdometry, LioOptions};
pub use local_map::{LocalMap, LocalMapOptions};
pub use metrics::{evaluate, OdometryErrors};
pub use smoother::{Smoother, SmootherOptions, SmootherStep};
