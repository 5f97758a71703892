//! IMU samples as read from `sensor_msgs/Imu` messages or CSV logs.
//!
//! Angular velocity in rad/s and specific force (accelerometer reading, gravity included) in
//! m/s², both in the IMU frame, at a stamp in seconds.

use nalgebra::{Matrix3, Vector3};

/// One IMU measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuSample {
    /// Stamp in seconds.
    pub stamp: f64,
    /// Angular velocity ω in rad/s, IMU frame.
    pub angular_velocity: Vector3<f64>,
    /// Specific force (accelerometer reading) in m/s², IMU frame.
    pub linear_acceleration: Vector3<f64>,
    /// Orientation estimate `q_world_imu` as `[x, y, z, w]`, when the driver provides one.
    pub orientation_xyzw: Option<[f64; 4]>,
    /// Gyroscope covariance (rad²/s²), when the source gives one.
    pub angular_velocity_covariance: Option<Matrix3<f64>>,
    /// Accelerometer covariance (m²/s⁴), when the source gives one.
    pub linear_acceleration_covariance: Option<Matrix3<f64>>,
}
