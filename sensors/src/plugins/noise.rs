//! Noise settings shared by the plugins: a pose noise given as standard deviations.

use crate::sensor::{check_positive, SensorError};
use nalgebra::Matrix6;
use serde::{Deserialize, Serialize};

/// Isotropic rotation and translation standard deviations of a pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseNoise {
    /// Rotation standard deviation per axis, degrees.
    pub rotation_deg: f64,
    /// Translation standard deviation per axis, metres (camera units for a camera without
    /// known scale).
    pub translation_m: f64,
}

impl PoseNoise {
    /// Checks both are finite and `> 0`; `field` names the table.
    pub fn check(&self, field: &str) -> Result<(), SensorError> {
        check_positive(&format!("{field}.rotation_deg"), self.rotation_deg)?;
        check_positive(&format!("{field}.translation_m"), self.translation_m)
    }

    /// The 6x6 covariance in `[ω; v]` order (rad², m²).
    pub fn covariance(&self) -> Matrix6<f64> {
        let r = self.rotation_deg.to_radians().powi(2);
        let t = self.translation_m.powi(2);
        Matrix6::from_diagonal(&nalgebra::Vector6::new(r, r, r, t, t, t))
    }

    /// The standard deviations `[σω ×3 (rad); σv ×3]`.
    pub fn std_devs(&self) -> [f64; 6] {
        let r = self.rotation_deg.to_radians();
        let t = self.translation_m;
        [r, r, r, t, t, t]
    }
}
