//! # rigcal-sensors
//!
//! Sensor plugins, recording readers (trajectories, MCAP / ROS 2 bags, point clouds) and the rig
//! simulator: the layer that turns recordings into variables and factors.
//!
//! * [`error`]: the [`ReadError`] every reader returns (file, line / byte / message, expectation).
//! * [`trajectory`]: TUM, KITTI, EuRoC and CSV trajectory files.
//! * [`pointcloud`]: PCD and PLY point clouds.
//! * [`kitti_object`]: KITTI object-detection frames (scan, image, calibration) in rigcal's terms.
//! * [`bag`]: MCAP (and ROS 2 sqlite) recordings with ROS 2 CDR messages.
//! * [`checkerboard_detection`]: checkerboard inner corners in an image, in board order;
//!   [`board_segmentation`]: the board's returns in a LiDAR cloud.
//! * [`simulation`]: the rig simulator (scenes, motion, LiDAR, IMU, camera, visual odometry).
//! * [`sensor`]: the [`Sensor`] plugin trait; [`plugins`]: LiDAR, camera, IMU, pose source;
//!   [`source`]: where a trajectory comes from; [`problem`]: the [`CalibrationProblem`] they fill.
//!
//! What it is not for: the factors themselves (`rigcal-factors`) and the solver
//! (`rigcal-engine`). Layering: `rigcal → rigcal-sensors → rigcal-factors → rigcal-engine`.

pub mod bag;
pub mod board_segmentation;
pub mod checkerboard_detection;
pub mod error;
pub mod imu;
pub mod kitti_object;
pub mod lio;
pub mod plugins;
pub mod pointcloud;
pub mod problem;
pub mod sensor;
pub mod simulation;
pub mod source;
pub mod trajectory;

pub use error::{Location, ReadError};
pub use imu::ImuSample;
pub use pointcloud::PointCloud;
pub use problem::CalibrationProblem;
pub use rigcal_factors as factors;
pub use sensor::{LoadProgress, Sensor, SensorData, SensorError, SensorKind, TrajectoryHints};
pub use source::TrajectorySource;
pub use trajectory::Trajectory;
