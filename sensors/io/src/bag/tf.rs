//! Transforms: `geometry_msgs/msg/{Transform, TransformStamped}` and `tf2_msgs/msg/TFMessage`,
//! the messages of the `/tf` and `/tf_static` topics.
//!
//! # CDR layout
//!
//! ```text
//! Transform         { Vector3 translation; Quaternion rotation }      // float64, metres
//! TransformStamped  { Header header; string child_frame_id; Transform transform }
//! TFMessage         { sequence<TransformStamped> transforms }
//! ```
//!
//! # Frames
//!
//! A `TransformStamped` with `header.frame_id = parent` and `child_frame_id = child` is
//! `T_parent_child`: it maps points of the child frame into the parent frame (the pose of the
//! child in the parent). `/tf_static` transforms hold for all time; `/tf` ones at their stamp.

use super::cdr::{nested, nested_seq, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::{check_finite, Header};
use super::pose::{read_vector3, Quaternion};
use rigcal_engine::lie::SE3;

/// `geometry_msgs/msg/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Transform {
    /// Translation in metres.
    pub translation: [f64; 3],
    /// Rotation.
    pub rotation: Quaternion,
}

impl Transform {
    /// The message of a transformation.
    pub fn from_se3(t: &SE3) -> Self {
        Self {
            translation: [t.translation.x, t.translation.y, t.translation.z],
            rotation: Quaternion::from_so3(&t.rotation),
        }
    }

    /// The transformation, checking finiteness and the quaternion norm; `field` names it.
    pub fn to_se3(&self, field: &str) -> Result<SE3, DecodeError> {
        check_finite(&format!("{field}.translation"), &self.translation)?;
        let r = self.rotation.to_so3(&format!("{field}.rotation"))?;
        Ok(SE3::new(r, self.translation.into()))
    }

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let translation = nested(r, "translation", read_vector3)?;
        let rotation = nested(r, "rotation", Quaternion::read)?;
        Ok(Self { translation, rotation })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.f64_array(&self.translation);
        self.rotation.write(w);
    }
}

/// `geometry_msgs/msg/TransformStamped`: `T_parent_child` at a stamp.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// `T_parent_child`.
    pub transform: Transform,
}

impl CdrMessage for TransformStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TransformStamped";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let child_frame_id = r.string("child_frame_id")?;
        let transform = nested(r, "transform", Transform::read)?;
        Ok(Self { header, child_frame_id, transform })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.transform.write(w);
    }
}

/// Smallest CDR size of a `TransformStamped` (stamp, two empty strings, 7 doubles), used to
/// bound the sequence count before allocating (a ROS 1 one is at least 76 bytes, so the bound
/// holds for both).
const MIN_TRANSFORM_STAMPED_BYTES: usize = 8 + 5 + 5 + 56;

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl CdrMessage for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let transforms = nested_seq(r, "transforms", MIN_TRANSFORM_STAMPED_BYTES, TransformStamped::read)?;
        Ok(Self { transforms })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
}
