//! [`QuaternionPose`]: a rigid transform as rigcal's files write it, a unit quaternion
//! `q_xyzw = [x, y, z, w]` and a translation `t_xyz_m` in metres, optionally with its 4x4
//! homogeneous `matrix` (row by row).
//!
//! One type for every file: the initial extrinsics of a calibration config
//! (`QuaternionPose<Finite>`, whose numbers are checked while parsing), the simulator's
//! extrinsics and `truth.json` (no matrix) and the calibration results (`calibration.json`,
//! with the matrix). Unknown keys are refused; `matrix` is written only when present.

use nalgebra::{Matrix4, Vector3};
use rigcal_engine::{SE3, SO3};
use serde::{Deserialize, Serialize};

/// Tolerance on `|‖q‖ − 1|` above which [`QuaternionPose::to_unit_se3`] refuses a quaternion
/// (below it the quaternion is normalized silently).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// A rigid transform: unit quaternion `[x, y, z, w]`, metres and, in result files, the matrix.
///
/// `T` is the number type of the quaternion and translation (`f64`, or a type that checks the
/// number while parsing, as the config's `Finite`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuaternionPose<T = f64> {
    /// Rotation, unit quaternion `[x, y, z, w]`.
    pub q_xyzw: [T; 4],
    /// Translation in metres.
    pub t_xyz_m: [T; 3],
    /// The 4x4 homogeneous matrix, row by row (result files only; not written when `None`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<[[f64; 4]; 4]>,
}

/// Why a [`QuaternionPose`] is not a rigid transform.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// `|‖q‖ − 1|` above [`QUATERNION_NORM_TOLERANCE`] (or a non-finite norm).
    #[error("q_xyzw must be a unit quaternion, its norm is {norm}")]
    NotUnitQuaternion {
        /// `‖q‖`.
        norm: f64,
    },
    /// A translation component is not finite.
    #[error("t_xyz_m must be finite metres, got {t_xyz_m:?}")]
    NonFiniteTranslation {
        /// The translation.
        t_xyz_m: [f64; 3],
    },
    /// The quaternion gives no rotation.
    #[error("q_xyzw is not a rotation")]
    NotRotation {
        /// `‖q‖`.
        norm: f64,
    },
}

impl PoseError {
    /// The setting at fault under `field` (the pose's dotted path, e.g.
    /// `extrinsics.T_imu_lidar`), what it should be and what it is: `(field.q_xyzw, "a unit
    /// quaternion [x, y, z, w]", norm)`, for errors that name a setting.
    pub fn setting(&self, field: &str) -> (String, &'static str, String) {
        match self {
            PoseError::NotUnitQuaternion { norm } => {
                (format!("{field}.q_xyzw"), "a unit quaternion [x, y, z, w]", norm.to_string())
            }
            PoseError::NonFiniteTranslation { t_xyz_m } => {
                (format!("{field}.t_xyz_m"), "finite metres", format!("{t_xyz_m:?}"))
            }
            PoseError::NotRotation { norm } => (format!("{field}.q_xyzw"), "a rotation", norm.to_string()),
        }
    }
}

impl QuaternionPose<f64> {
    /// `pose` as quaternion (`w ≥ 0`) and translation, without the matrix.
    pub fn from_se3(pose: &SE3) -> Self {
        let q = pose.rotation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        Self {
            q_xyzw: [s * q.i, s * q.j, s * q.k, s * q.w],
            t_xyz_m: [pose.translation.x, pose.translation.y, pose.translation.z],
            matrix: None,
        }
    }

    /// `pose` in the three forms of the result files: quaternion (`w ≥ 0`), translation and
    /// the 4x4 matrix.
    pub fn from_se3_with_matrix(pose: &SE3) -> Self {
        let m: Matrix4<f64> = pose.matrix();
        let mut matrix = [[0.0; 4]; 4];
        for (r, row) in matrix.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        Self { matrix: Some(matrix), ..Self::from_se3(pose) }
    }
}

impl<T: Copy + Into<f64>> QuaternionPose<T> {
    /// The quaternion `[x, y, z, w]` as numbers.
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        self.q_xyzw.map(Into::into)
    }

    /// The translation as numbers, metres.
    pub fn translation_m(&self) -> [f64; 3] {
        self.t_xyz_m.map(Into::into)
    }

    /// `‖q‖`.
    pub fn quaternion_norm(&self) -> f64 {
        let [x, y, z, w] = self.quaternion_xyzw();
        (x * x + y * y + z * z + w * w).sqrt()
    }

    /// Back to SE(3) from the quaternion (normalized, whatever its norm) and translation;
    /// `None` when the quaternion gives no rotation. The matrix is not read.
    pub fn to_se3(&self) -> Option<SE3> {
        let [x, y, z, w] = self.quaternion_xyzw();
        let r = SO3::from_quaternion_coeffs(w, x, y, z)?;
        Some(SE3::new(r, Vector3::from(self.translation_m())))
    }

    /// The pose, checked: a unit quaternion (within [`QUATERNION_NORM_TOLERANCE`]) and a finite
    /// translation.
    pub fn to_unit_se3(&self) -> Result<SE3, PoseError> {
        let norm = self.quaternion_norm();
        if !norm.is_finite() || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(PoseError::NotUnitQuaternion { norm });
        }
        let t_xyz_m = self.translation_m();
        if t_xyz_m.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFiniteTranslation { t_xyz_m });
        }
        self.to_se3().ok_or(PoseError::NotRotation { norm })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_forms_without_and_with_the_matrix() {
        let p = QuaternionPose::from_se3(&SE3::identity());
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(json, r#"{"q_xyzw":[0.0,0.0,0.0,1.0],"t_xyz_m":[0.0,0.0,0.0]}"#);
        assert_eq!(serde_json::from_str::<QuaternionPose>(&json).unwrap(), p);

        let m = QuaternionPose::from_se3_with_matrix(&SE3::identity());
        let json = serde_json::to_string(&m).unwrap();
        assert!(json.starts_with(r#"{"q_xyzw":[0.0,0.0,0.0,1.0],"t_xyz_m":[0.0,0.0,0.0],"matrix":[[1.0,"#), "{json}");
        assert_eq!(serde_json::from_str::<QuaternionPose>(&json).unwrap(), m);

        let e = serde_json::from_str::<QuaternionPose>(r#"{"q_xyzw":[0,0,0,1],"t_xyz_m":[0,0,0],"t":1}"#);
        assert!(e.unwrap_err().to_string().contains("unknown field `t`"));
    }

    #[test]
    fn checked_pose_errors() {
        let p = |q: [f64; 4], t: [f64; 3]| QuaternionPose { q_xyzw: q, t_xyz_m: t, matrix: None };
        let e = p([0.0, 0.0, 0.0, 2.0], [0.0; 3]).to_unit_se3().unwrap_err();
        assert_eq!(e.to_string(), "q_xyzw must be a unit quaternion, its norm is 2");
        assert_eq!(e.setting("T"), ("T.q_xyzw".into(), "a unit quaternion [x, y, z, w]", "2".into()));
        let e = p([0.0, 0.0, 0.0, 1.0], [f64::NAN, 0.0, 0.0]).to_unit_se3().unwrap_err();
        assert_eq!(e.setting("T"), ("T.t_xyz_m".into(), "finite metres", "[NaN, 0.0, 0.0]".into()));
        assert!(p([0.0, 0.0, 0.0, 1.0005], [1.0, 2.0, 3.0]).to_unit_se3().is_ok());
        // The unchecked form normalizes any non-zero quaternion.
        assert!(p([0.0, 0.0, 0.0, 2.0], [0.0; 3]).to_se3().is_some());
        assert!(p([0.0; 4], [0.0; 3]).to_se3().is_none());
    }
}
