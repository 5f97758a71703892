//! Poses: `geometry_msgs/msg/{Point, Quaternion, Pose, PoseStamped, PoseWithCovariance,
//! PoseWithCovarianceStamped, Twist, TwistWithCovariance}` and `nav_msgs/msg/Odometry`, with the
//! conversion to rigcal's [`SE3`] and covariance convention.
//!
//! # CDR layout (all `float64`, metres, radians, m/s, rad/s)
//!
//! ```text
//! Point / Vector3            { x, y, z }
//! Quaternion                 { x, y, z, w }                     // ROS order: w last
//! Pose                       { Point position; Quaternion orientation }
//! PoseStamped                { Header header; Pose pose }
//! PoseWithCovariance         { Pose pose; float64[36] covariance }
//! PoseWithCovarianceStamped  { Header header; PoseWithCovariance pose }
//! Twist                      { Vector3 linear; Vector3 angular }
//! TwistWithCovariance        { Twist twist; float64[36] covariance }
//! Odometry                   { Header header; string child_frame_id;
//!                              PoseWithCovariance pose; TwistWithCovariance twist }
//! ```
//!
//! # Frames
//!
//! A pose message in frame `header.frame_id` (the parent, e.g. `map` or `odom`) of a body
//! (`child_frame_id` for odometry, e.g. `base_link`) is `T_parent_body`: it maps points of the
//! body into the parent frame, i.e. it is `T_world_body` of a rigcal [`crate::Trajectory`].
//!
//! # Covariance conversion
//!
//! ROS stores the 6x6 pose covariance row-major in the order `[x, y, z, rx, ry, rz]`, i.e.
//! `[δp; δθ]`, *in the parent frame*: the perturbed pose is
//! `(R, p) = (Exp(δθ) R̂, p̂ + δp)` (translation and fixed-axis rotation errors about the parent
//! axes). rigcal perturbs on the right in the body frame with rotation first:
//! `T = T̂ · Exp(ξ)`, `ξ = [ω; v]`, so to first order `R = R̂ Exp(ω)` and `p = p̂ + R̂ v`. Hence
//! `δθ = R̂ ω`, `δp = R̂ v`, i.e. `ξ = diag(R̂ᵀ, R̂ᵀ) · P · [δp; δθ]` where `P` swaps the two
//! 3-blocks, and
//!
//! ```text
//! Σ_rigcal = J Σ_ros Jᵀ,   J = diag(R̂ᵀ, R̂ᵀ) · P
//! ```
//!
//! (`diag(R̂ᵀ, R̂ᵀ)` is the adjoint of the pure rotation `R̂⁻¹`). [`ros_pose_covariance_to_rigcal`]
//! does this, [`rigcal_pose_covariance_to_ros`] the inverse. The conversion is a congruence, so a
//! symmetric positive semi-definite matrix stays so.

use super::cdr::{nested, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::{check_finite, Header};
use nalgebra::{Matrix3, Matrix6};
use rigcal_engine::lie::{SE3, SO3};

/// Largest accepted deviation of a quaternion's norm from 1 (the quaternion is then normalized).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// `geometry_msgs/msg/Quaternion` (ROS order `x, y, z, w`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    /// `x` (i) coefficient.
    pub x: f64,
    /// `y` (j) coefficient.
    pub y: f64,
    /// `z` (k) coefficient.
    pub z: f64,
    /// Scalar part.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    /// The quaternion of a rotation.
    pub fn from_so3(r: &SO3) -> Self {
        let q = r.quaternion();
        Self { x: q.i, y: q.j, z: q.k, w: q.w }
    }

    /// The rotation, checking that the coefficients are finite and of norm 1 within
    /// [`QUATERNION_NORM_TOLERANCE`]; `field` names the quaternion in errors.
    pub fn to_so3(&self, field: &str) -> Result<SO3, DecodeError> {
        let c = [self.x, self.y, self.z, self.w];
        check_finite(field, &c)?;
        let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(DecodeError::new(
                field,
                format!("expected a unit quaternion, got [x y z w] = {c:?} (norm {norm})"),
            ));
        }
        SO3::from_quaternion_coeffs(self.w, self.x, self.y, self.z)
            .ok_or_else(|| DecodeError::new(field, format!("expected a unit quaternion, got {c:?}")))
    }

    /// Reads `x, y, z, w`.
    pub fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        Ok(Self { x: r.f64("x")?, y: r.f64("y")?, z: r.f64("z")?, w: r.f64("w")? })
    }

    /// Writes `x, y, z, w`.
    pub fn write(&self, w: &mut CdrWriter) {
        w.f64_array(&[self.x, self.y, self.z, self.w]);
    }
}

/// Reads a `Point` / `Vector3` (`x, y, z`).
pub fn read_vector3(r: &mut CdrReader<'_>) -> DecodeResult<[f64; 3]> {
    Ok([r.f64("x")?, r.f64("y")?, r.f64("z")?])
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Position in metres.
    pub position: [f64; 3],
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// The pose of a transformation.
    pub fn from_se3(t: &SE3) -> Self {
        Self {
            position: [t.translation.x, t.translation.y, t.translation.z],
            orientation: Quaternion::from_so3(&t.rotation),
        }
    }

    /// The transformation, checking finiteness and the quaternion norm; `field` names the pose.
    pub fn to_se3(&self, field: &str) -> Result<SE3, DecodeError> {
        check_finite(&format!("{field}.position"), &self.position)?;
        let r = self.orientation.to_so3(&format!("{field}.orientation"))?;
        Ok(SE3::new(r, self.position.into()))
    }

    /// Reads `position, orientation`.
    pub fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let position = nested(r, "position", read_vector3)?;
        let orientation = nested(r, "orientation", Quaternion::read)?;
        Ok(Self { position, orientation })
    }

    /// Writes `position, orientation`.
    pub fn write(&self, w: &mut CdrWriter) {
        w.f64_array(&self.position);
        self.orientation.write(w);
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance, `[x y z rx ry rz]` order, parent frame (see the module doc).
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

impl PoseWithCovariance {
    /// Reads `pose, covariance`.
    pub fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let pose = nested(r, "pose", Pose::read)?;
        let covariance = r.f64_array::<36>("covariance")?;
        Ok(Self { pose, covariance })
    }

    /// Writes `pose, covariance`.
    pub fn write(&self, w: &mut CdrWriter) {
        self.pose.write(w);
        w.f64_array(&self.covariance);
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The pose `T_parent_body`.
    pub pose: Pose,
}

impl CdrMessage for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let pose = nested(r, "pose", Pose::read)?;
        Ok(Self { header, pose })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The pose and its covariance.
    pub pose: PoseWithCovariance,
}

impl CdrMessage for PoseWithCovarianceStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let pose = nested(r, "pose", PoseWithCovariance::read)?;
        Ok(Self { header, pose })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// `geometry_msgs/msg/TwistWithCovariance` (the twist is in the child frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwistWithCovariance {
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity (rad/s).
    pub angular: [f64; 3],
    /// Row-major 6x6 covariance, `[vx vy vz wx wy wz]` order.
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self { linear: [0.0; 3], angular: [0.0; 3], covariance: [0.0; 36] }
    }
}

impl TwistWithCovariance {
    /// Reads `twist { linear, angular }, covariance`.
    pub fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let (linear, angular) =
            nested(r, "twist", |r| Ok((nested(r, "linear", read_vector3)?, nested(r, "angular", read_vector3)?)))?;
        let covariance = r.f64_array::<36>("covariance")?;
        Ok(Self { linear, angular, covariance })
    }

    /// Writes `twist { linear, angular }, covariance`.
    pub fn write(&self, w: &mut CdrWriter) {
        w.f64_array(&self.linear);
        w.f64_array(&self.angular);
        w.f64_array(&self.covariance);
    }
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Odometry {
    /// Stamp and parent (odometry) frame.
    pub header: Header,
    /// Body frame of the pose and frame of the twist.
    pub child_frame_id: String,
    /// Pose `T_parent_child` with covariance (parent frame).
    pub pose: PoseWithCovariance,
    /// Twist in the child frame.
    pub twist: TwistWithCovariance,
}

impl CdrMessage for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let child_frame_id = r.string("child_frame_id")?;
        let pose = nested(r, "pose", PoseWithCovariance::read)?;
        let twist = nested(r, "twist", TwistWithCovariance::read)?;
        Ok(Self { header, child_frame_id, pose, twist })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        self.twist.write(w);
    }
}

/// The Jacobian `J = diag(Rᵀ, Rᵀ) · P` from ROS `[δp; δθ]` (parent frame) to rigcal `[ω; v]`
/// (body frame, right perturbation).
fn ros_to_rigcal_jacobian(rotation: &SO3) -> Matrix6<f64> {
    let rt: Matrix3<f64> = rotation.matrix().transpose();
    let mut j = Matrix6::zeros();
    // ω = Rᵀ δθ: rows 0..3, columns 3..6; v = Rᵀ δp: rows 3..6, columns 0..3.
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&rt);
    j.fixed_view_mut::<3, 3>(3, 0).copy_from(&rt);
    j
}

/// Converts a ROS pose covariance (row-major `[x y z rx ry rz]`, parent frame) of a pose with
/// rotation `rotation` into rigcal's `[ω; v]` right-perturbation body-frame covariance
/// `J Σ Jᵀ` (see the module doc). The result is symmetrized.
pub fn ros_pose_covariance_to_rigcal(covariance: &[f64; 36], rotation: &SO3) -> Matrix6<f64> {
    let s = Matrix6::from_row_slice(covariance);
    let j = ros_to_rigcal_jacobian(rotation);
    let c = j * s * j.transpose();
    (c + c.transpose()) * 0.5
}

/// The inverse of [`ros_pose_covariance_to_rigcal`]: a rigcal `[ω; v]` body-frame covariance as
/// the ROS row-major `[x y z rx ry rz]` parent-frame array.
pub fn rigcal_pose_covariance_to_ros(covariance: &Matrix6<f64>, rotation: &SO3) -> [f64; 36] {
    let j = ros_to_rigcal_jacobian(rotation);
    // J is orthogonal (a permutation times a rotation), so J⁻¹ = Jᵀ.
    let c = j.transpose() * covariance * j;
    let c = (c + c.transpose()) * 0.5;
    let mut out = [0.0; 36];
    for (k, v) in out.iter_mut().enumerate() {
        *v = c[(k / 6, k % 6)];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector3, Vector6};

    #[test]
    fn covariance_conversion_matches_perturbation() {
        // A ROS perturbation [δp; δθ] (parent frame) maps to ξ = J [δp; δθ] with
        // (Exp(δθ) R, p + δp) ≈ T · Exp(ξ).
        let r = SO3::exp(&Vector3::new(0.3, -0.5, 1.1));
        let t = SE3::new(r, Vector3::new(1.0, 2.0, 3.0));
        let dp = Vector3::new(1e-6, -2e-6, 0.5e-6);
        let dth = Vector3::new(-1e-6, 0.7e-6, 2e-6);
        let perturbed = SE3::new(SO3::exp(&dth).compose(&r), t.translation + dp);
        let xi = t.inverse().compose(&perturbed).log();
        let j = ros_to_rigcal_jacobian(&r);
        let mut ros = Vector6::zeros();
        ros.fixed_rows_mut::<3>(0).copy_from(&dp);
        ros.fixed_rows_mut::<3>(3).copy_from(&dth);
        assert!((j * ros - xi).norm() < 1e-11, "{:?} vs {:?}", j * ros, xi);
        // Round trip of a covariance.
        let mut c = [0.0; 36];
        for i in 0..6 {
            c[i * 6 + i] = (i + 1) as f64;
        }
        c[1] = 0.3;
        c[6] = 0.3;
        let back = rigcal_pose_covariance_to_ros(&ros_pose_covariance_to_rigcal(&c, &r), &r);
        for (a, b) in c.iter().zip(back.iter()) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
