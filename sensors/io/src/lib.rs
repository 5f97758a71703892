//! # rigcal-io
//!
//! rigcal's readers and writers of sensor data and graph files, and the plain data types they produce:
//!
//! * [`error`]: the [`ReadError`] every reader returns (file, line / byte / message, expectation).
//! * [`trajectory`]: TUM, KITTI, EuRoC and CSV trajectory files.
//! * [`pointcloud`]: PCD and PLY point clouds.
//! * [`kitti_object`]: KITTI object-detection frames (scan, image, calibration) in rigcal's terms.
//! * [`bag`]: MCAP (and, with the `db3` feature, ROS 2 sqlite) recordings with ROS 2 CDR messages.
//! * [`imu`]: the [`ImuSample`] of IMU logs and `sensor_msgs/Imu` messages.
//! * [`scan`]: a raw LiDAR scan with per-point times ([`LidarFrame`]), as the odometry reads it
//!   and the simulator makes it.
//! * [`graph`]: the g2o and BAL graph formats, read into factors and values and written back.
//! * [`pose`]: [`QuaternionPose`], the quaternion-and-translation form of a rigid transform in
//!   rigcal's config, truth and result files.
//!
//! Depends on `rigcal-engine` (SE(3)) and `rigcal-factors` (camera model, pose snippets, the factors of graph files), MCAP,
//! image and YAML decoders; SQLite (rusqlite, bundled) only with the `db3` cargo feature, off by
//! default. What it is not for: sensor plugins and the calibration problem (`rigcal-sensors`),
//! the LiDAR-inertial odometry (`rigcal-lio`), the simulator (`rigcal-sim`). Reading a TUM file
//! needs neither SQLite nor the simulator (`tests/dependency_closure.rs` checks it).

pub mod bag;
pub mod error;
pub mod graph;
pub mod imu;
pub mod kitti_object;
pub mod pointcloud;
pub mod pose;
pub mod scan;
pub mod trajectory;

pub use error::{Location, ReadError};
pub use imu::ImuSample;
pub use pointcloud::PointCloud;
pub use pose::QuaternionPose;
pub use scan::LidarFrame;
pub use trajectory::Trajectory;
