//! The generic entry points [`decode`] (a serialized CDR message of a named type to a
//! [`RosMessage`]) and [`decode_as`] (CDR or ROS 1, see [`Serialization`]). Used by the typed
//! bag reads and directly by fuzzers and tools.
//!
//! Type names are accepted in both spellings, `pkg/msg/Type` and `pkg/Type` (and ROS 1's
//! `tf/tfMessage` as `tf2_msgs/TFMessage`).

use super::camera_info::CameraInfo;
use super::cdr::{normalize_type_name, CdrMessage, DecodeError};
use super::header::Header;
use super::image::{CompressedImage, Image};
use super::imu::Imu;
use super::livox::LivoxCustomMsg;
use super::point_cloud2::PointCloud2;
use super::pose::{Odometry, PoseStamped, PoseWithCovarianceStamped};
use super::tf::{TfMessage, TransformStamped};

/// A decoded message of one of the supported types.
///
/// (Variants differ in size, Odometry being the largest at ~0.6 KiB; the enum is a transient
/// decode result, so it is not boxed.)
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum RosMessage {
    /// `std_msgs/msg/Header`.
    Header(Header),
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped(PoseStamped),
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    PoseWithCovarianceStamped(PoseWithCovarianceStamped),
    /// `nav_msgs/msg/Odometry`.
    Odometry(Odometry),
    /// `geometry_msgs/msg/TransformStamped`.
    TransformStamped(TransformStamped),
    /// `tf2_msgs/msg/TFMessage`.
    TfMessage(TfMessage),
    /// `sensor_msgs/msg/Imu`.
    Imu(Imu),
    /// `sensor_msgs/msg/PointCloud2`.
    PointCloud2(PointCloud2),
    /// `sensor_msgs/msg/CameraInfo`.
    CameraInfo(CameraInfo),
    /// `sensor_msgs/msg/Image`.
    Image(Image),
    /// `sensor_msgs/msg/CompressedImage`.
    CompressedImage(CompressedImage),
    /// `livox_ros_driver/CustomMsg` / `livox_ros_driver2/msg/CustomMsg`.
    LivoxCustomMsg(LivoxCustomMsg),
}

/// The full names (`pkg/msg/Type`) of the types [`decode`] supports.
pub const SUPPORTED_TYPES: [&str; 12] = [
    Header::TYPE_NAME,
    PoseStamped::TYPE_NAME,
    PoseWithCovarianceStamped::TYPE_NAME,
    Odometry::TYPE_NAME,
    TransformStamped::TYPE_NAME,
    TfMessage::TYPE_NAME,
    Imu::TYPE_NAME,
    PointCloud2::TYPE_NAME,
    CameraInfo::TYPE_NAME,
    Image::TYPE_NAME,
    CompressedImage::TYPE_NAME,
    LivoxCustomMsg::TYPE_NAME,
];

/// How a message payload is serialized.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Serialization {
    /// ROS 2 CDR with its encapsulation header (MCAP encoding / rosbag2 format `cdr`).
    Cdr,
    /// ROS 1 serialization (ROS 1 bags; MCAP encoding `ros1`), see [`super::ros1_decode`].
    Ros1,
}

impl Serialization {
    /// The serialization of a topic's format name (`cdr`, `ros1`; case-insensitive), `None` for
    /// any other.
    pub fn of_format(format: &str) -> Option<Self> {
        if format.eq_ignore_ascii_case("cdr") {
            Some(Self::Cdr)
        } else if format.eq_ignore_ascii_case("ros1") {
            Some(Self::Ros1)
        } else {
            None
        }
    }

    /// How errors name it: `CDR` or `ROS 1`.
    pub fn label(self) -> &'static str {
        match self {
            Self::Cdr => "CDR",
            Self::Ros1 => "ROS 1",
        }
    }

    /// Decodes one message of type `T` in this serialization.
    pub fn decode<T: CdrMessage>(self, bytes: &[u8]) -> Result<T, DecodeError> {
        match self {
            Self::Cdr => T::from_cdr(bytes),
            Self::Ros1 => T::from_ros1(bytes),
        }
    }
}

/// Decodes `bytes` (a CDR message with its encapsulation header) as `type_name`.
///
/// Structural checks of the message (PointCloud2 layout, Image `step · height`) are part of
/// decoding; semantic ones (finite poses, unit quaternions) happen in the conversions of the
/// typed reads. Never panics.
pub fn decode(type_name: &str, bytes: &[u8]) -> Result<RosMessage, DecodeError> {
    decode_as(Serialization::Cdr, type_name, bytes)
}

/// Decodes `bytes`, serialized as `serialization`, as `type_name` (as [`decode`] does for CDR).
pub fn decode_as(serialization: Serialization, type_name: &str, bytes: &[u8]) -> Result<RosMessage, DecodeError> {
    let s = serialization;
    let t = normalize_type_name(type_name);
    Ok(match t.as_str() {
        "std_msgs/Header" => RosMessage::Header(s.decode(bytes)?),
        "geometry_msgs/PoseStamped" => RosMessage::PoseStamped(s.decode(bytes)?),
        "geometry_msgs/PoseWithCovarianceStamped" => RosMessage::PoseWithCovarianceStamped(s.decode(bytes)?),
        "nav_msgs/Odometry" => RosMessage::Odometry(s.decode(bytes)?),
        "geometry_msgs/TransformStamped" => RosMessage::TransformStamped(s.decode(bytes)?),
        "tf2_msgs/TFMessage" => RosMessage::TfMessage(s.decode(bytes)?),
        "sensor_msgs/Imu" => RosMessage::Imu(s.decode(bytes)?),
        "sensor_msgs/PointCloud2" => RosMessage::PointCloud2(s.decode(bytes)?),
        "sensor_msgs/CameraInfo" => RosMessage::CameraInfo(s.decode(bytes)?),
        "sensor_msgs/Image" => RosMessage::Image(s.decode(bytes)?),
        "sensor_msgs/CompressedImage" => RosMessage::CompressedImage(s.decode(bytes)?),
        "livox_ros_driver/CustomMsg" | "livox_ros_driver2/CustomMsg" => RosMessage::LivoxCustomMsg(s.decode(bytes)?),
        _ => {
            return Err(DecodeError::new(
                "",
                format!("unsupported message type {type_name}; supported: {}", SUPPORTED_TYPES.join(", ")),
            ))
        }
    })
}
