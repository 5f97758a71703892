//! The generic entry point [`decode`]: a serialized CDR message of a named type to a
//! [`RosMessage`]. Used by the typed bag reads and directly by fuzzers and tools.
//!
//! Type names are accepted in both spellings, `pkg/msg/Type` and `pkg/Type`.

use super::camera_info::CameraInfo;
use super::cdr::{normalize_type_name, CdrMessage, DecodeError};
use super::header::Header;
use super::image::{CompressedImage, Image};
use super::imu::Imu;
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
}

/// The full names (`pkg/msg/Type`) of the types [`decode`] supports.
pub const SUPPORTED_TYPES: [&str; 11] = [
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
];

/// Decodes `bytes` (a CDR message with its encapsulation header) as `type_name`.
///
/// Structural checks of the message (PointCloud2 layout, Image `step · height`) are part of
/// decoding; semantic ones (finite poses, unit quaternions) happen in the conversions of the
/// typed reads. Never panics.
pub fn decode(type_name: &str, bytes: &[u8]) -> Result<RosMessage, DecodeError> {
    let t = normalize_type_name(type_name);
    Ok(match t.as_str() {
        "std_msgs/Header" => RosMessage::Header(Header::from_cdr(bytes)?),
        "geometry_msgs/PoseStamped" => RosMessage::PoseStamped(PoseStamped::from_cdr(bytes)?),
        "geometry_msgs/PoseWithCovarianceStamped" => {
            RosMessage::PoseWithCovarianceStamped(PoseWithCovarianceStamped::from_cdr(bytes)?)
        }
        "nav_msgs/Odometry" => RosMessage::Odometry(Odometry::from_cdr(bytes)?),
        "geometry_msgs/TransformStamped" => RosMessage::TransformStamped(TransformStamped::from_cdr(bytes)?),
        "tf2_msgs/TFMessage" => RosMessage::TfMessage(TfMessage::from_cdr(bytes)?),
        "sensor_msgs/Imu" => RosMessage::Imu(Imu::from_cdr(bytes)?),
        "sensor_msgs/PointCloud2" => RosMessage::PointCloud2(PointCloud2::from_cdr(bytes)?),
        "sensor_msgs/CameraInfo" => RosMessage::CameraInfo(CameraInfo::from_cdr(bytes)?),
        "sensor_msgs/Image" => RosMessage::Image(Image::from_cdr(bytes)?),
        "sensor_msgs/CompressedImage" => RosMessage::CompressedImage(CompressedImage::from_cdr(bytes)?),
        _ => {
            return Err(DecodeError::new(
                "",
                format!("unsupported message type {type_name}; supported: {}", SUPPORTED_TYPES.join(", ")),
            ))
        }
    })
}
