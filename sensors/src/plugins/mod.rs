//! The built-in sensor plugins, one file each. See [`crate::sensor`] for how to add one.

pub mod camera;
pub mod imu;
pub mod lidar;
pub mod lidar_odometry;
pub mod noise;
pub mod pose_source;

pub use camera::Camera;
pub use imu::Imu;
pub use lidar::Lidar;
pub use pose_source::PoseSource;
