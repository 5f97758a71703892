//! `sensor_msgs/msg/Imu` and its conversion to [`ImuSample`].
//!
//! # CDR layout (`float64`)
//!
//! ```text
//! Imu { Header header;
//!       Quaternion orientation;           float64[9] orientation_covariance;
//!       Vector3 angular_velocity;         float64[9] angular_velocity_covariance;      // rad/s
//!       Vector3 linear_acceleration;      float64[9] linear_acceleration_covariance; } // m/s²
//! ```
//!
//! All vectors are in the IMU frame `header.frame_id`; the orientation is `q_world_imu`.
//! Covariances are row-major 3x3 (rad², rad²/s², m²/s⁴). By the message's convention a covariance
//! of all zeros means "unknown" and element 0 set to `-1` means "this quantity is not provided";
//! both become `None` in [`ImuSample`] (and a not-provided orientation drops the orientation).

use super::cdr::{nested, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::{check_finite, Header};
use super::pose::{read_vector3, Quaternion};
use crate::imu::ImuSample;
use nalgebra::{Matrix3, Vector3};

/// `sensor_msgs/msg/Imu`.
#[derive(Clone, Debug, PartialEq)]
pub struct Imu {
    /// Stamp and IMU frame.
    pub header: Header,
    /// Orientation estimate `q_world_imu`.
    pub orientation: Quaternion,
    /// Row-major orientation covariance (`-1` in element 0: no orientation).
    pub orientation_covariance: [f64; 9],
    /// Angular velocity (rad/s).
    pub angular_velocity: [f64; 3],
    /// Row-major gyroscope covariance.
    pub angular_velocity_covariance: [f64; 9],
    /// Specific force (m/s²).
    pub linear_acceleration: [f64; 3],
    /// Row-major accelerometer covariance.
    pub linear_acceleration_covariance: [f64; 9],
}

impl Default for Imu {
    fn default() -> Self {
        Self {
            header: Header::default(),
            orientation: Quaternion::default(),
            orientation_covariance: [0.0; 9],
            angular_velocity: [0.0; 3],
            angular_velocity_covariance: [0.0; 9],
            linear_acceleration: [0.0; 3],
            linear_acceleration_covariance: [0.0; 9],
        }
    }
}

/// `None` for an unknown (all zero) or not-provided (`-1` first) covariance.
fn covariance3(field: &str, c: &[f64; 9]) -> Result<Option<Matrix3<f64>>, DecodeError> {
    if c[0] == -1.0 || c.iter().all(|v| *v == 0.0) {
        return Ok(None);
    }
    check_finite(field, c)?;
    Ok(Some(Matrix3::from_row_slice(c)))
}

impl Imu {
    /// The sample: stamp from the header, values checked finite, covariances per the module doc.
    pub fn to_sample(&self) -> Result<ImuSample, DecodeError> {
        check_finite("angular_velocity", &self.angular_velocity)?;
        check_finite("linear_acceleration", &self.linear_acceleration)?;
        let q = self.orientation;
        let orientation_xyzw = if self.orientation_covariance[0] == -1.0 || [q.x, q.y, q.z, q.w] == [0.0; 4] {
            None
        } else {
            let r = q.to_so3("orientation")?;
            let u = r.quaternion();
            Some([u.i, u.j, u.k, u.w])
        };
        Ok(ImuSample {
            stamp: self.header.stamp.seconds(),
            angular_velocity: Vector3::from(self.angular_velocity),
            linear_acceleration: Vector3::from(self.linear_acceleration),
            orientation_xyzw,
            angular_velocity_covariance: covariance3("angular_velocity_covariance", &self.angular_velocity_covariance)?,
            linear_acceleration_covariance: covariance3(
                "linear_acceleration_covariance",
                &self.linear_acceleration_covariance,
            )?,
        })
    }

    /// The message of a sample in `frame_id` (unknown covariances as zeros, no orientation as
    /// `-1` in element 0 of the orientation covariance).
    pub fn from_sample(s: &ImuSample, frame_id: &str) -> Self {
        let cov = |m: &Option<Matrix3<f64>>| {
            let mut out = [0.0; 9];
            if let Some(m) = m {
                for (k, v) in out.iter_mut().enumerate() {
                    *v = m[(k / 3, k % 3)];
                }
            }
            out
        };
        let (orientation, orientation_covariance) = match s.orientation_xyzw {
            Some([x, y, z, w]) => (Quaternion { x, y, z, w }, [0.0; 9]),
            None => {
                let mut c = [0.0; 9];
                c[0] = -1.0;
                (Quaternion::default(), c)
            }
        };
        Self {
            header: Header::new(s.stamp, frame_id),
            orientation,
            orientation_covariance,
            angular_velocity: [s.angular_velocity.x, s.angular_velocity.y, s.angular_velocity.z],
            angular_velocity_covariance: cov(&s.angular_velocity_covariance),
            linear_acceleration: [s.linear_acceleration.x, s.linear_acceleration.y, s.linear_acceleration.z],
            linear_acceleration_covariance: cov(&s.linear_acceleration_covariance),
        }
    }
}

impl CdrMessage for Imu {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/Imu";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let orientation = nested(r, "orientation", Quaternion::read)?;
        let orientation_covariance = r.f64_array::<9>("orientation_covariance")?;
        let angular_velocity = nested(r, "angular_velocity", read_vector3)?;
        let angular_velocity_covariance = r.f64_array::<9>("angular_velocity_covariance")?;
        let linear_acceleration = nested(r, "linear_acceleration", read_vector3)?;
        let linear_acceleration_covariance = r.f64_array::<9>("linear_acceleration_covariance")?;
        Ok(Self {
            header,
            orientation,
            orientation_covariance,
            angular_velocity,
            angular_velocity_covariance,
            linear_acceleration,
            linear_acceleration_covariance,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.orientation.write(w);
        w.f64_array(&self.orientation_covariance);
        w.f64_array(&self.angular_velocity);
        w.f64_array(&self.angular_velocity_covariance);
        w.f64_array(&self.linear_acceleration);
        w.f64_array(&self.linear_acceleration_covariance);
    }
}
