//! The hand-eye evaluation suite: realistic synthetic recordings ([`synthetic`]) and real SLAM
//! trajectories against their ground truth ([`real`]), with the error of a calibration against
//! the known extrinsic ([`CalibrationError`]).

pub mod real;
pub mod synthetic;

use rigcal_engine::SE3;

/// The error of an estimated extrinsic against the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationError {
    /// Rotation error `‖Log(R_true⁻¹ R_est)‖`, degrees.
    pub rotation_deg: f64,
    /// Translation error `‖t_est − t_true‖`, metres.
    pub translation_m: f64,
}

impl CalibrationError {
    /// The error of `estimate` against `truth`.
    pub fn between(truth: &SE3, estimate: &SE3) -> Self {
        Self {
            rotation_deg: truth.rotation.inverse().compose(&estimate.rotation).log().norm().to_degrees(),
            translation_m: (estimate.translation - truth.translation).norm(),
        }
    }
}
