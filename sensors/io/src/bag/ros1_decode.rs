//! ROS 1 message serialization, as stored in ROS 1 bags (and in MCAP channels with message
//! encoding `ros1`).
//!
//! # Layout
//!
//! A ROS 1 message is its fields in the order of the `.msg` definition, with no header, no
//! padding and no alignment, every number little-endian:
//!
//! * `bool`, `int8`, `uint8`, `byte`, `char`: one byte; `int16` … `float64`: 2, 4 or 8 bytes;
//! * `string`: a `uint32` byte count, then the bytes (no NUL terminator);
//! * `T[]` (variable-length array): a `uint32` element count, then the elements;
//! * `T[N]` (fixed array): the `N` elements, no count;
//! * `time`: `uint32 sec; uint32 nsec`; `duration`: `int32 sec; int32 nsec`;
//! * nested messages: their fields in order.
//!
//! `std_msgs/Header` is `uint32 seq; time stamp; string frame_id` (ROS 2 dropped `seq`).
//! `sensor_msgs/CameraInfo` names its matrices `D K R P` (ROS 2: `d k r p`); `tf/tfMessage` has
//! the layout of `tf2_msgs/TFMessage`. Every other supported type has the same fields as in
//! ROS 2, so the message types of this module's siblings read both serializations through
//! [`CdrReader`] (in its ROS 1 mode, [`CdrReader::ros1`]) and produce the same values; errors name
//! the field path the same way (`pose.covariance: expected 288 bytes, 40 left`).

#[cfg(doc)]
use super::cdr::CdrReader;
use super::cdr::DecodeError;
use super::decode::{decode_as, RosMessage, Serialization};

/// Decodes `bytes` (one ROS 1 serialized message) as `type_name` (`pkg/Type`, or `pkg/msg/Type`).
/// Never panics.
pub fn decode_ros1(type_name: &str, bytes: &[u8]) -> Result<RosMessage, DecodeError> {
    decode_as(Serialization::Ros1, type_name, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::cdr::CdrMessage;
    use crate::bag::{CameraInfo, Header};

    /// `uint32 seq; time stamp; string frame_id`, written by hand.
    fn header(seq: u32, sec: u32, nsec: u32, frame: &str) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&seq.to_le_bytes());
        b.extend_from_slice(&sec.to_le_bytes());
        b.extend_from_slice(&nsec.to_le_bytes());
        b.extend_from_slice(&(frame.len() as u32).to_le_bytes());
        b.extend_from_slice(frame.as_bytes());
        b
    }

    #[test]
    fn header_skips_seq_and_reads_an_unpadded_string() {
        let b = header(7, 1_600_000_000, 250_000_000, "map");
        let h = Header::from_ros1(&b).unwrap();
        assert_eq!(h.stamp.sec, 1_600_000_000);
        assert_eq!(h.stamp.nanosec, 250_000_000);
        assert_eq!(h.frame_id, "map");
        // The same bytes are not a CDR message (no encapsulation header).
        assert!(Header::from_cdr(&b).is_err());
    }

    #[test]
    fn stamp_beyond_int32_and_bad_nsec_are_errors_naming_the_field() {
        let e = Header::from_ros1(&header(0, u32::MAX, 0, "a")).unwrap_err();
        assert_eq!(e.field, "stamp.sec", "{e}");
        let e = Header::from_ros1(&header(0, 1, 1_000_000_000, "a")).unwrap_err();
        assert_eq!(e.field, "stamp.nsec", "{e}");
    }

    #[test]
    fn camera_info_errors_use_the_ros1_field_names() {
        // Header, height, width, distortion_model "plumb_bob", D of 5, then K cut short.
        let mut b = header(1, 10, 0, "cam");
        b.extend_from_slice(&480u32.to_le_bytes());
        b.extend_from_slice(&640u32.to_le_bytes());
        b.extend_from_slice(&9u32.to_le_bytes());
        b.extend_from_slice(b"plumb_bob");
        b.extend_from_slice(&5u32.to_le_bytes());
        for v in [0.1f64, -0.2, 0.0, 0.0, 0.01] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&500.0f64.to_le_bytes());
        let e = CameraInfo::from_ros1(&b).unwrap_err();
        assert_eq!(e.field, "K", "{e}");
        assert!(e.message.contains("expected 72 bytes, 8 left"), "{e}");
    }

    #[test]
    fn tf_message_alias_decodes_as_tf2() {
        // tfMessage with zero transforms.
        let m = decode_ros1("tf/tfMessage", &0u32.to_le_bytes()).unwrap();
        assert!(matches!(m, RosMessage::TfMessage(t) if t.transforms.is_empty()));
        assert!(decode_ros1("std_msgs/String", &[]).is_err());
    }
}
