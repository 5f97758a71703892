//! # rigcal-sim
//!
//! The rig simulator: scenes as geometry, rig motion, and the sensors that observe them, written
//! as ROS 2 recordings (MCAP) with their ground truth.
//!
//! Depends on `rigcal-io` (the recording writer and message types, scans, IMU samples, the pose
//! type of its config and truth files), `rigcal-factors` (camera model, board target),
//! `rigcal-engine` (SE(3)) and the random generators (`rand`, `rand_chacha`, `rand_distr`). What
//! it is not for: reading recordings (`rigcal-io`), odometry (`rigcal-lio`) and the sensor
//! plugins (`rigcal-sensors`), none of which depends on it at normal build time (the odometry's
//! and the plugins' tests use it); `rigcal simulate` in the root crate runs it.
//!
//! Frames (as `docs/conventions.md`): the world is z-up with the ground at `z = 0`; the rig frame is the
//! IMU frame (x forward, y left, z up); `T_imu_lidar` and `T_lidar_camera` are the extrinsics; the
//! camera frame is optical (z forward, x right, y down). Every pose `T_a_b` maps points of `b`
//! into `a`. Stamps are seconds on the LiDAR / IMU clock unless a field says otherwise; the camera
//! clock satisfies `t_lidar = t_camera + offset`.
//!
//! * [`scene`]: garage and corridor scenes as primitives, ray casting, surface texture.
//! * [`lidar`]: Livox-Horizon-like non-repetitive and spinning multi-line scan models.
//! * [`board`]: a checkerboard calibration target presented at a sequence of poses.
//! * [`camera`]: pinhole image rendering with distortion, low light and low texture.
//! * [`motion`]: smooth handheld walking and planar ground-robot motion.
//! * [`imu`]: 200 Hz IMU with white noise and bias random walk.
//! * [`visual_odometry`]: the camera's VO trajectory with drift, scale, losses and relocalization.
//! * [`recording`]: the whole recording (MCAP + truth); [`board_recording`]: the board session.
//! * [`rig`]: the simulation config and the ground truth.
//! * [`lio_input`]: LiDAR frames and IMU straight from the simulator, for odometry tests and
//!   benchmarks.
//! * [`error`]: the simulator's error type, [`SimulationError`].

pub mod board;
pub mod board_recording;
pub mod camera;
pub mod error;
pub mod imu;
pub mod lidar;
pub mod lio_input;
pub mod motion;
pub mod recording;
pub mod rig;
pub mod scene;
pub mod visual_odometry;

pub use error::SimulationError;

use nalgebra::Vector3;

/// Where a ray meets a scene surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Distance along the (unit) ray direction, metres.
    pub distance: f64,
    /// Hit point in the world frame, metres.
    pub point: Vector3<f64>,
    /// Unit surface normal at the hit, world frame, facing the ray origin.
    pub normal: Vector3<f64>,
    /// Diffuse reflectance (albedo) of the surface texture at the hit, in `[0, 1]`.
    pub albedo: f64,
    /// Index of the scene primitive that was hit.
    pub primitive: usize,
}

/// Anything rays can be cast against (the [`scene::Scene`], or a simple test geometry).
pub trait RayCaster: Sync {
    /// The nearest surface hit along `origin + s · direction` for `0 < s ≤ max_range`;
    /// `direction` is a unit vector in the world frame.
    fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit>;
}
