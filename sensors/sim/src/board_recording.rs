//! The board session ([`super::board`]) in `rigcal simulate`'s recording, after the motion, and
//! its truth (`truth.json` → `board`).
//!
//! # Messages (stamps `record.clock_start_s + t`, `t` on the LiDAR clock unless said)
//!
//! | topic (`[board]` key) | type | stamp |
//! |---|---|---|
//! | `image_topic` (`/board/image_raw`) | `CompressedImage` JPEG with `record.images = "jpeg"`, else `Image` mono8 | camera clock `τ = t − offset`, the hold's middle |
//! | `camera_info_topic` (`/board/camera_info`) | `CameraInfo` | as the image |
//! | `lidar_topic` (`/board/lidar`) | `PointCloud2` with the recording's `record.point_fields` (not rounded by `point_resolution_m`) | frame start |
//!
//! Pose `k`'s image and its `lidar_frames_per_pose` frames (centred on the image's time) are the
//! only messages of its hold; a frame is logged when its sweep ends, an image at its LiDAR time.
//! The board's topics default to their own names; naming the recording's topics puts the
//! session on them (it comes after the motion, so the trajectory streams are unchanged).
//!
//! # Truth
//!
//! [`BoardTruth`]: the board's geometry and, per pose, the hold, the image stamp and the true
//! `T_camera_board` / `T_lidar_board` (frames as `docs/conventions.md`).

use super::board::BoardSession;
use super::rig::{ImageRecording, PointFields, Rig, TopicTruth};
use super::SimulationError;
use rigcal_io::bag::header::Header;
use rigcal_io::bag::image::CompressedImage;
use rigcal_io::bag::mcap_write::BagWriter;
use rigcal_io::bag::point_cloud2::{PointCloud2, PointField};
use rigcal_io::pointcloud::{Channel, PointCloud};
use rigcal_io::pose::QuaternionPose;
use rigcal_io::scan::LidarFrame;
use serde::{Deserialize, Serialize};
use std::io::{Seek, Write};
use std::path::Path;

/// One board pose of the session, as `truth.json` records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardPoseTruth {
    /// Start of the hold, LiDAR clock (recording stamps), seconds.
    pub start_s: f64,
    /// End of the hold, seconds.
    pub end_s: f64,
    /// The image's stamp, camera clock (recording stamps), seconds.
    pub image_stamp_s: f64,
    /// True `T_camera_board`.
    #[serde(rename = "T_camera_board")]
    pub camera_board: QuaternionPose,
    /// True `T_lidar_board`.
    #[serde(rename = "T_lidar_board")]
    pub lidar_board: QuaternionPose,
}

/// The board session in `truth.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardTruth {
    /// Squares along the board's x axis.
    pub squares_x: usize,
    /// Squares along y.
    pub squares_y: usize,
    /// Side of a square, metres.
    pub square_size_m: f64,
    /// White border, metres.
    pub border_m: f64,
    /// The session's topics: images, camera infos, LiDAR frames.
    pub image_topic: String,
    /// Camera infos.
    pub camera_info_topic: String,
    /// LiDAR frames.
    pub lidar_topic: String,
    /// The poses in order.
    pub poses: Vec<BoardPoseTruth>,
}

fn ns(stamp_s: f64) -> u64 {
    (stamp_s * 1e9).round().max(0.0) as u64
}

enum Message<'a> {
    Image(usize),
    Frame(&'a LidarFrame),
}

/// Simulates the rig's board session (if its config has a `[board]`) and writes it into `bag`
/// (named `bag_path` in errors); returns its truth and the topics written. `should_stop` is
/// polled before each pose.
pub fn write_board_session<W: Write + Seek>(
    rig: &Rig,
    bag: &mut BagWriter<W>,
    bag_path: &Path,
    should_stop: &dyn Fn() -> bool,
) -> Result<Option<(BoardTruth, Vec<TopicTruth>)>, SimulationError> {
    if should_stop() {
        return Err(SimulationError::Interrupted);
    }
    let Some(session) = rig.board_session()? else { return Ok(None) };
    let cfg = &rig.config;
    let clock = cfg.record.clock_start_s;
    let offset = cfg.visual_odometry.time_offset_s;
    let board = &session.config;
    let err =
        |e: rigcal_io::ReadError| SimulationError::Output { path: bag_path.to_path_buf(), message: e.to_string() };
    let fields: Vec<(&str, u8)> = match cfg.record.point_fields {
        PointFields::Full => vec![("x", 7), ("y", 7), ("z", 7), ("intensity", 7), ("time", 7), ("ring", 4)],
        PointFields::Xyzt => vec![("x", 7), ("y", 7), ("z", 7), ("time", 7)],
    };
    let (point_fields, point_step): (Vec<PointField>, u32) = PointField::packed(&fields);
    let period = rig.lidar.frame_period_s();

    let mut messages: Vec<(f64, Message)> = Vec::new();
    for (k, v) in session.views.iter().enumerate() {
        messages.push((v.image.stamp_s + offset, Message::Image(k)));
        messages.extend(v.frames.iter().map(|f| (f.stamp_s + period, Message::Frame(f))));
    }
    messages.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut images, mut clouds) = (0usize, 0usize);
    for (log_t, m) in &messages {
        let log_ns = ns(clock + log_t);
        match m {
            Message::Image(k) => {
                if should_stop() {
                    return Err(SimulationError::Interrupted);
                }
                let rendered = &session.views[*k].image;
                let stamp = clock + rendered.stamp_s;
                let header = Header::new(stamp, "camera");
                match cfg.record.images {
                    ImageRecording::Jpeg => {
                        let data = rendered.image.to_jpeg(cfg.record.jpeg_quality)?;
                        let msg = CompressedImage { header, format: "jpeg".into(), data };
                        bag.write(&board.image_topic, log_ns, &msg).map_err(err)?;
                    }
                    ImageRecording::Raw | ImageRecording::None => {
                        bag.write(&board.image_topic, log_ns, &rendered.image.to_ros_image(header)).map_err(err)?;
                    }
                }
                bag.write(&board.camera_info_topic, log_ns, &rig.camera.camera_info(stamp, "camera")).map_err(err)?;
                images += 1;
            }
            Message::Frame(frame) => {
                let stamp = clock + frame.stamp_s;
                let cloud = PointCloud {
                    points: frame.points.iter().map(|p| p.cast::<f64>()).collect(),
                    channels: vec![
                        Channel {
                            name: "intensity".into(),
                            values: frame.intensities.iter().map(|&v| f64::from(v)).collect(),
                        },
                        Channel {
                            name: "time".into(),
                            values: frame.time_offsets_s.iter().map(|&v| f64::from(v)).collect(),
                        },
                        Channel { name: "ring".into(), values: frame.rings.iter().map(|&v| f64::from(v)).collect() },
                    ],
                    width: frame.points.len(),
                    height: 1,
                    stamp: Some(stamp),
                    frame_id: Some("lidar".into()),
                };
                let msg = PointCloud2::from_point_cloud(
                    &cloud,
                    Header::new(stamp, "lidar"),
                    point_fields.clone(),
                    point_step,
                    false,
                )
                .map_err(|e| SimulationError::Output { path: bag_path.to_path_buf(), message: e.to_string() })?;
                bag.write(&board.lidar_topic, log_ns, &msg).map_err(err)?;
                clouds += 1;
            }
        }
    }
    let image_kind = match cfg.record.images {
        ImageRecording::Jpeg => "sensor_msgs/msg/CompressedImage",
        _ => "sensor_msgs/msg/Image",
    };
    let topic = |name: &str, kind: &str, count: usize, what: &str| TopicTruth {
        name: name.into(),
        kind: kind.into(),
        count,
        what: what.into(),
    };
    let topics = vec![
        topic(&board.image_topic, image_kind, images, "board session: one image per still board pose, camera clock"),
        topic(&board.camera_info_topic, "sensor_msgs/msg/CameraInfo", images, "board session: intrinsics"),
        topic(
            &board.lidar_topic,
            "sensor_msgs/msg/PointCloud2",
            clouds,
            "board session: LiDAR frames of the still board poses",
        ),
    ];
    Ok(Some((board_truth(&session, clock), topics)))
}

/// The truth of `session` with recording stamps (`clock` added; images on the camera clock).
fn board_truth(session: &BoardSession, clock: f64) -> BoardTruth {
    let c = &session.config;
    BoardTruth {
        squares_x: c.squares_x,
        squares_y: c.squares_y,
        square_size_m: c.square_size_m,
        border_m: c.border_m,
        image_topic: c.image_topic.clone(),
        camera_info_topic: c.camera_info_topic.clone(),
        lidar_topic: c.lidar_topic.clone(),
        poses: session
            .views
            .iter()
            .map(|v| BoardPoseTruth {
                start_s: clock + v.start_s,
                end_s: clock + v.start_s + c.hold_s,
                image_stamp_s: clock + v.image.stamp_s,
                camera_board: QuaternionPose::from_se3(&v.camera_board),
                lidar_board: QuaternionPose::from_se3(&v.lidar_board),
            })
            .collect(),
    }
}
