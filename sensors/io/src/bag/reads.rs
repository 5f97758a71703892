//! Typed reads of a [`Bag`]: trajectories (pose topics and TF chains), IMU samples, point
//! clouds, camera infos and images, each with an optional [`TimeRange`] on header stamps
//! ([`TimeRange::new`]) or log times ([`TimeRange::log`]; see [`super::Clock`]).
//!
//! Each read first checks that the topic exists (else the error lists the topics), that its type
//! is one the read accepts (else the error names the type found and the types accepted) and that
//! it is CDR (ROS 2) or ROS 1 serialized ([`Serialization`]). Per-message failures are errors at
//! `topic message N`.
//!
//! Frames and units: trajectories are `T_world_body` with `world = header.frame_id` and
//! `body = child_frame_id` (Odometry) or the requested child (TF); stamps are header stamps in
//! seconds; pose covariances are converted to rigcal's `[ω; v]` body-frame convention (see
//! [`super::pose`]); IMU, point-cloud and image data stay in their sensor frame.

use super::camera_info::CameraInfo;
use super::cdr::{same_type, CdrMessage, DecodeError};
use super::decode::{decode_as, RosMessage, Serialization};
use super::header::Header;
use super::image::{CompressedImage, Image, ImageMessage};
use super::imu::Imu;
use super::livox::{is_livox_custom, LivoxCustomMsg, LIVOX_CUSTOM_TYPES};
use super::point_cloud2::PointCloud2;
use super::pose::{ros_pose_covariance_to_rigcal, Odometry, Pose, PoseStamped, PoseWithCovarianceStamped};
use super::tf::TfMessage;
use super::tf_tree::TfBuffer;
use super::{split_range, Bag, BagMessage, Messages, TimeRange, TopicInfo};
use crate::error::ReadError;
use crate::imu::ImuSample;
use crate::pointcloud::PointCloud;
use crate::trajectory::Trajectory;
use nalgebra::Matrix6;

/// Types accepted by [`Bag::read_trajectory`].
pub const TRAJECTORY_TYPES: [&str; 3] =
    [PoseStamped::TYPE_NAME, PoseWithCovarianceStamped::TYPE_NAME, Odometry::TYPE_NAME];

/// Why one message could not be converted; its text is complete but for the location.
#[derive(Debug, thiserror::Error)]
enum MessageError {
    /// The payload does not decode as the topic's type.
    #[error("{} {type_name}: {source}", serialization.label())]
    Cdr {
        /// How the payload is serialized.
        serialization: Serialization,
        /// The topic's message type.
        type_name: String,
        /// What the decoder found.
        source: DecodeError,
    },
    /// The decoded message cannot be converted (a NaN, a bad field layout, …).
    #[error("{type_name}: {source}")]
    Content {
        /// The topic's message type.
        type_name: String,
        /// What the conversion found.
        source: DecodeError,
    },
}

/// Converts one message to its header stamp (ns) and `T`.
type Convert<T> = fn(&TopicInfo, &[u8]) -> Result<(i64, T), MessageError>;

/// A streaming typed read: each item is one decoded and converted message.
pub struct Decoded<'a, T> {
    bag: &'a Bag,
    messages: Messages<'a>,
    convert: Convert<T>,
    /// Header-stamp bounds (ns), when the range is on header stamps.
    header_range: Option<(i64, i64)>,
    done: bool,
}

impl<T> Iterator for Decoded<'_, T> {
    type Item = Result<T, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let m = match self.messages.next()? {
                Ok(m) => m,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            };
            match (self.convert)(m.topic, &m.data) {
                Err(e) => {
                    self.done = true;
                    return Some(Err(self.bag.message_error(&m.topic.name, m.index, e.to_string())));
                }
                Ok((stamp, value)) => {
                    if let Some((a, b)) = self.header_range {
                        if stamp < a || stamp > b {
                            continue;
                        }
                    }
                    return Some(Ok(value));
                }
            }
        }
    }
}

/// The serialization of `topic`'s messages (CDR unless the topic says `ros1`; the reads check
/// the format first, in `checked_topic`).
fn serialization(topic: &TopicInfo) -> Serialization {
    Serialization::of_format(&topic.serialization_format).unwrap_or(Serialization::Cdr)
}

/// Decodes `data` as `T`, the error prefixed with `CDR <type>:` (or `ROS 1 <type>:`).
fn cdr<T: CdrMessage>(topic: &TopicInfo, data: &[u8]) -> Result<T, MessageError> {
    let serialization = serialization(topic);
    serialization.decode(data).map_err(|source| MessageError::Cdr {
        serialization,
        type_name: topic.type_name.clone(),
        source,
    })
}

/// A conversion error of a message of `topic`, prefixed with `<type>:`.
fn content(topic: &TopicInfo) -> impl FnOnce(DecodeError) -> MessageError + '_ {
    move |source| MessageError::Content { type_name: topic.type_name.clone(), source }
}

/// The pose content of a trajectory message.
struct PoseSample {
    header: Header,
    pose: Pose,
    covariance: Option<[f64; 36]>,
    child: Option<String>,
    /// Field path of the pose, for errors.
    pose_field: &'static str,
}

fn pose_sample(topic: &TopicInfo, data: &[u8]) -> Result<PoseSample, MessageError> {
    let t = topic.type_name.as_str();
    if same_type(t, PoseStamped::TYPE_NAME) {
        let m: PoseStamped = cdr(topic, data)?;
        Ok(PoseSample { header: m.header, pose: m.pose, covariance: None, child: None, pose_field: "pose" })
    } else if same_type(t, PoseWithCovarianceStamped::TYPE_NAME) {
        let m: PoseWithCovarianceStamped = cdr(topic, data)?;
        Ok(PoseSample {
            header: m.header,
            pose: m.pose.pose,
            covariance: Some(m.pose.covariance),
            child: None,
            pose_field: "pose.pose",
        })
    } else {
        let m: Odometry = cdr(topic, data)?;
        Ok(PoseSample {
            header: m.header,
            pose: m.pose.pose,
            covariance: Some(m.pose.covariance),
            child: Some(m.child_frame_id),
            pose_field: "pose.pose",
        })
    }
}

fn imu_sample(topic: &TopicInfo, data: &[u8]) -> Result<(i64, ImuSample), MessageError> {
    let m: Imu = cdr(topic, data)?;
    Ok((m.header.stamp.nanos(), m.to_sample().map_err(content(topic))?))
}

fn point_cloud(topic: &TopicInfo, data: &[u8]) -> Result<(i64, PointCloud), MessageError> {
    if is_livox_custom(&topic.type_name) {
        let m: LivoxCustomMsg = cdr(topic, data)?;
        return Ok((m.header.stamp.nanos(), m.to_point_cloud().map_err(content(topic))?));
    }
    let m: PointCloud2 = cdr(topic, data)?;
    Ok((m.header.stamp.nanos(), m.to_point_cloud().map_err(content(topic))?))
}

fn camera_info(topic: &TopicInfo, data: &[u8]) -> Result<(i64, CameraInfo), MessageError> {
    let m: CameraInfo = cdr(topic, data)?;
    Ok((m.header.stamp.nanos(), m))
}

fn image(topic: &TopicInfo, data: &[u8]) -> Result<(i64, ImageMessage), MessageError> {
    let m = if same_type(&topic.type_name, CompressedImage::TYPE_NAME) {
        ImageMessage::Compressed(cdr(topic, data)?)
    } else {
        ImageMessage::Raw(cdr(topic, data)?)
    };
    Ok((m.header().stamp.nanos(), m))
}

/// The header stamp of a decoded message, when it has one (the first transform's for TF).
fn stamp_of(m: &RosMessage) -> Option<i64> {
    Some(match m {
        RosMessage::Header(h) => h.stamp.nanos(),
        RosMessage::PoseStamped(x) => x.header.stamp.nanos(),
        RosMessage::PoseWithCovarianceStamped(x) => x.header.stamp.nanos(),
        RosMessage::Odometry(x) => x.header.stamp.nanos(),
        RosMessage::TransformStamped(x) => x.header.stamp.nanos(),
        RosMessage::TfMessage(x) => x.transforms.first()?.header.stamp.nanos(),
        RosMessage::Imu(x) => x.header.stamp.nanos(),
        RosMessage::PointCloud2(x) => x.header.stamp.nanos(),
        RosMessage::CameraInfo(x) => x.header.stamp.nanos(),
        RosMessage::Image(x) => x.header.stamp.nanos(),
        RosMessage::CompressedImage(x) => x.header.stamp.nanos(),
        RosMessage::LivoxCustomMsg(x) => x.header.stamp.nanos(),
    })
}

fn any_message(topic: &TopicInfo, data: &[u8]) -> Result<(i64, RosMessage), MessageError> {
    let serialization = serialization(topic);
    let m = decode_as(serialization, &topic.type_name, data).map_err(|source| MessageError::Cdr {
        serialization,
        type_name: topic.type_name.clone(),
        source,
    })?;
    Ok((stamp_of(&m).unwrap_or(0), m))
}

impl Bag {
    /// The topic `name`, checked to exist, to have one of the `accepted` types and to be CDR or
    /// ROS 1 serialized.
    fn checked_topic(&self, name: &str, accepted: &[&str]) -> Result<&TopicInfo, ReadError> {
        let idx = self.topic_index(name)?;
        let t = self.topics().get(idx).ok_or_else(|| self.file_error(format!("no topic {name}")))?;
        if !accepted.iter().any(|a| same_type(a, &t.type_name)) {
            return Err(self.file_error(format!(
                "topic {name} has type {}; expected one of: {}",
                if t.type_name.is_empty() { "(none: no schema)" } else { &t.type_name },
                accepted.join(", ")
            )));
        }
        if Serialization::of_format(&t.serialization_format).is_none() {
            return Err(self.file_error(format!(
                "topic {name} has serialization format {:?}; expected cdr or ros1",
                t.serialization_format
            )));
        }
        Ok(t)
    }

    fn decoded<T>(
        &self,
        topic: &str,
        accepted: &[&str],
        range: Option<TimeRange>,
        convert: Convert<T>,
    ) -> Result<Decoded<'_, T>, ReadError> {
        self.checked_topic(topic, accepted)?;
        let (log, header_range) = split_range(range, self.path())?;
        let messages = self.messages(&[topic], log)?;
        Ok(Decoded { bag: self, messages, convert, header_range, done: false })
    }

    /// Every message of `topic` decoded generically (any type [`decode`] supports; a header
    /// range applies to the header stamp, for TF messages that of the first transform).
    pub fn read_decoded(&self, topic: &str, range: Option<TimeRange>) -> Result<Decoded<'_, RosMessage>, ReadError> {
        self.decoded(topic, &super::decode::SUPPORTED_TYPES, range, any_message)
    }

    /// The trajectory of a `geometry_msgs/PoseStamped`, `geometry_msgs/PoseWithCovarianceStamped`
    /// or `nav_msgs/Odometry` topic: header stamps (strictly increasing, else an error naming
    /// the message), poses `T_frame_child`, frame ids, and covariances converted to rigcal's
    /// `[ω; v]` body-frame convention (`None` for PoseStamped, or when every covariance is
    /// all zeros, ROS's "unknown").
    pub fn read_trajectory(&self, topic: &str, range: Option<TimeRange>) -> Result<Trajectory, ReadError> {
        let t = self.checked_topic(topic, &TRAJECTORY_TYPES)?;
        let type_name = t.type_name.clone();
        let mut traj = Trajectory::default();
        let mut covs: Vec<Matrix6<f64>> = Vec::new();
        let mut any_cov = false;
        let mut prev: Option<(i64, usize)> = None;
        let (log, header_range) = split_range(range, self.path())?;
        for m in self.messages(&[topic], log)? {
            let m = m?;
            let err = |msg: String| self.message_error(topic, m.index, msg);
            let s = pose_sample(m.topic, &m.data).map_err(|e| err(e.to_string()))?;
            let ns = s.header.stamp.nanos();
            if let Some((p, pi)) = prev {
                if ns <= p {
                    return Err(err(format!(
                        "{type_name}: header.stamp {:.9} s is not after {:.9} s of message {pi}; expected strictly increasing stamps",
                        ns as f64 * 1e-9,
                        p as f64 * 1e-9
                    )));
                }
            }
            prev = Some((ns, m.index));
            if let Some((a, b)) = header_range {
                if ns < a || ns > b {
                    continue;
                }
            }
            let pose = s.pose.to_se3(s.pose_field).map_err(|e| err(format!("{type_name}: {e}")))?;
            if let Some(c) = &s.covariance {
                super::header::check_finite("pose.covariance", c).map_err(|e| err(format!("{type_name}: {e}")))?;
                any_cov |= c.iter().any(|v| *v != 0.0);
                covs.push(ros_pose_covariance_to_rigcal(c, &pose.rotation));
            }
            match &traj.frame_id {
                None => traj.frame_id = Some(s.header.frame_id.clone()),
                Some(f) if *f != s.header.frame_id => {
                    return Err(err(format!(
                        "{type_name}: header.frame_id {:?} differs from {f:?} of the first message",
                        s.header.frame_id
                    )))
                }
                Some(_) => {}
            }
            if let Some(c) = s.child {
                match &traj.child_frame_id {
                    None => traj.child_frame_id = Some(c),
                    Some(f) if *f != c => {
                        return Err(err(format!(
                            "{type_name}: child_frame_id {c:?} differs from {f:?} of the first message"
                        )))
                    }
                    Some(_) => {}
                }
            }
            traj.stamps.push(ns as f64 * 1e-9);
            traj.poses.push(pose);
        }
        if any_cov && covs.len() == traj.len() {
            traj.covariances = Some(covs);
        }
        Ok(traj)
    }

    /// All transforms of `/tf` and `/tf_static` as a [`TfBuffer`]. A log-time `range` limits the
    /// `/tf` messages read (`/tf_static` is always read whole); a header range is ignored here
    /// (it applies to the trajectory stamps, see [`Bag::read_tf_trajectory`]). At least one of
    /// the two topics must exist.
    pub fn read_tf(&self, range: Option<TimeRange>) -> Result<TfBuffer, ReadError> {
        let has = |n: &str| self.topic(n).is_some();
        if !has("/tf") && !has("/tf_static") {
            let names: Vec<&str> = self.topics().iter().map(|t| t.name.as_str()).collect();
            return Err(self.file_error(format!("no /tf or /tf_static topic; the bag has: {}", names.join(", "))));
        }
        let mut buf = TfBuffer::new();
        for (topic, is_static) in [("/tf_static", true), ("/tf", false)] {
            if !has(topic) {
                continue;
            }
            let t = self.checked_topic(topic, &[TfMessage::TYPE_NAME])?;
            let type_name = t.type_name.clone();
            let r = match (range, is_static) {
                (Some(r), false) if r.clock == super::Clock::Log => Some(r),
                _ => None,
            };
            for m in self.messages(&[topic], r)? {
                let m: BagMessage<'_> = m?;
                let err = |msg: String| self.message_error(topic, m.index, msg);
                let tf: TfMessage = cdr(m.topic, &m.data).map_err(|e| err(e.to_string()))?;
                for (k, ts) in tf.transforms.iter().enumerate() {
                    let x = ts
                        .transform
                        .to_se3(&format!("transforms[{k}].transform"))
                        .map_err(|e| err(format!("{type_name}: {e}")))?;
                    buf.insert(&ts.header.frame_id, &ts.child_frame_id, ts.header.stamp.nanos(), x, is_static)
                        .map_err(|e| err(format!("{type_name}: transforms[{k}]: {e}")))?;
                }
            }
        }
        buf.finish();
        Ok(buf)
    }

    /// The trajectory `T_parent_child(t)` through the TF tree (see [`super::tf_tree`]): chain
    /// resolved through intermediate frames, static links included, dynamic links interpolated
    /// at the stamps of the chain's fastest dynamic link. A header `range` keeps the stamps in
    /// it (all of `/tf` is read, so links interpolate across its edges); a log `range` reads only
    /// the `/tf` messages logged in it (poses at its edges may then be missing where a slower
    /// link has no sample beyond them). Errors name the missing link when the frames are not
    /// connected.
    pub fn read_tf_trajectory(
        &self,
        parent: &str,
        child: &str,
        range: Option<TimeRange>,
    ) -> Result<Trajectory, ReadError> {
        let buf = self.read_tf(range)?;
        let (start, end) = split_range(range, self.path())?.1.unwrap_or((i64::MIN, i64::MAX));
        buf.trajectory(parent, child, start, end).map_err(|e| self.file_error(format!("TF {parent} -> {child}: {e}")))
    }

    /// The samples of a `sensor_msgs/Imu` topic, in log-time order (see [`super::imu`] for the
    /// covariance conventions).
    pub fn read_imu(&self, topic: &str, range: Option<TimeRange>) -> Result<Vec<ImuSample>, ReadError> {
        self.decoded(topic, &[Imu::TYPE_NAME], range, imu_sample)?.collect()
    }

    /// The clouds of a `sensor_msgs/PointCloud2` or Livox `CustomMsg` topic, decoded one at a
    /// time as the iterator is advanced (see [`super::point_cloud2`] and [`super::livox`] for the
    /// field mapping).
    pub fn read_point_clouds(
        &self,
        topic: &str,
        range: Option<TimeRange>,
    ) -> Result<Decoded<'_, PointCloud>, ReadError> {
        let [a, b] = LIVOX_CUSTOM_TYPES;
        self.decoded(topic, &[PointCloud2::TYPE_NAME, a, b], range, point_cloud)
    }

    /// The messages of a `sensor_msgs/CameraInfo` topic.
    pub fn read_camera_info(&self, topic: &str, range: Option<TimeRange>) -> Result<Vec<CameraInfo>, ReadError> {
        self.decoded(topic, &[CameraInfo::TYPE_NAME], range, camera_info)?.collect()
    }

    /// The images of a `sensor_msgs/Image` or `sensor_msgs/CompressedImage` topic, one at a
    /// time (bytes only; nothing is decompressed).
    pub fn read_images(&self, topic: &str, range: Option<TimeRange>) -> Result<Decoded<'_, ImageMessage>, ReadError> {
        self.decoded(topic, &[Image::TYPE_NAME, CompressedImage::TYPE_NAME], range, image)
    }
}
