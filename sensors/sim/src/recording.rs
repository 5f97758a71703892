//! Running a [`Rig`] over its duration and writing what its sensors see as a ROS 2 recording
//! (MCAP, CDR), with the trajectories and the truth beside it.
//!
//! # Streams (times on the LiDAR / IMU clock `t`, from 0 to `duration_s`)
//!
//! | topic | type | frame | stamp |
//! |---|---|---|---|
//! | `/livox/lidar` | `sensor_msgs/msg/PointCloud2` (`x y z intensity time ring`, or `x y z time` with `record.point_fields = "xyzt"`; `time` in s from the stamp) | `lidar` | frame start `t_k = k / rate` |
//! | `/imu/data` | `sensor_msgs/msg/Imu` | `imu` | sample time |
//! | `/camera/image_raw/compressed` (or `/camera/image_raw`) | `CompressedImage` JPEG (or `Image` mono8) | `camera` | camera clock `τ = t − offset` |
//! | `/camera/camera_info` | `sensor_msgs/msg/CameraInfo` | `camera` | as the image |
//! | `/camera/vo/pose` | `geometry_msgs/msg/PoseStamped`, `T_vomap_camera` in camera units | `vo_map` | camera clock |
//! | `/lidar/odometry` | `geometry_msgs/msg/PoseStamped`, `T_odom_lidar`, metres | `odom` | LiDAR clock |
//! | `/tf` | `tf2_msgs/msg/TFMessage` `odom → lidar` | | LiDAR clock |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` `lidar → imu` (`T_lidar_imu`) | | start |
//! | `/board/…` (with `[board]`) | the board session after the motion, see [`super::board_recording`] | | after `duration_s` |
//!
//! Every stamp is written as `record.clock_start_s + stamp`. A LiDAR frame is logged when its
//! sweep ends (`t_k + 1/rate`), as a driver publishes it; everything else at its stamp's LiDAR
//! time. Messages are written in log-time order. Each random draw comes from its own ChaCha8
//! stream (`seed`, stream = sensor and frame index), so the recording does not depend on the
//! number of threads.

use super::imu::{simulate_imu, ImuSimulation};
use super::rig::{ImageRecording, PointFields, Rig, ScaleSegment, SimulationTruth, TopicTruth};
use super::visual_odometry::{simulate_vo, VoSimulation};
use super::SimulationError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigcal_io::bag::header::Header;
use rigcal_io::bag::image::{CompressedImage, Image};
use rigcal_io::bag::imu::Imu;
use rigcal_io::bag::mcap_write::BagWriter;
use rigcal_io::bag::point_cloud2::{PointCloud2, PointField};
use rigcal_io::bag::pose::{Pose, PoseStamped};
use rigcal_io::bag::tf::{TfMessage, Transform, TransformStamped};
use rigcal_io::pointcloud::{Channel, PointCloud};
use rigcal_io::pose::QuaternionPose;
use rigcal_io::trajectory::Trajectory;
use std::io::{Seek, Write};
use std::path::Path;

/// Topic names of a simulated recording.
pub mod topics {
    /// LiDAR point clouds.
    pub const LIDAR: &str = "/livox/lidar";
    /// IMU samples.
    pub const IMU: &str = "/imu/data";
    /// JPEG images.
    pub const IMAGE_COMPRESSED: &str = "/camera/image_raw/compressed";
    /// Raw mono8 images.
    pub const IMAGE_RAW: &str = "/camera/image_raw";
    /// Camera intrinsics.
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    /// The camera's visual-odometry poses.
    pub const VO_POSE: &str = "/camera/vo/pose";
    /// The LiDAR(-inertial) odometry poses.
    pub const LIDAR_ODOMETRY: &str = "/lidar/odometry";
    /// Dynamic transforms.
    pub const TF: &str = "/tf";
    /// Static transforms.
    pub const TF_STATIC: &str = "/tf_static";
}

/// Random streams (ChaCha8 stream ids) of the simulated sensors.
mod streams {
    pub const IMU: u64 = 1;
    pub const VO: u64 = 2;
    pub const LIDAR_ODOMETRY: u64 = 3;
    pub const LIDAR_FRAME: u64 = 1 << 32;
    pub const IMAGE: u64 = 2 << 32;
}

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// What a simulation produced besides the recording itself.
#[derive(Clone, Debug)]
pub struct SimulatedRecording {
    /// The truth (`truth.json`).
    pub truth: SimulationTruth,
    /// The LiDAR odometry trajectory `T_odom_lidar` (LiDAR clock, recording stamps).
    pub lidar_odometry: Trajectory,
    /// The camera's VO trajectory `T_vomap_camera` (camera clock, camera units).
    pub camera_vo: Trajectory,
    /// True `T_world_lidar` at the LiDAR frame stamps.
    pub truth_lidar: Trajectory,
    /// True `T_world_camera` at the VO stamps (on the LiDAR clock).
    pub truth_camera: Trajectory,
    /// IMU samples with their true biases.
    pub imu: ImuSimulation,
}

/// Progress of [`simulate_recording`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Simulated seconds done.
    pub done_s: f64,
    /// Simulated seconds in all.
    pub total_s: f64,
}

enum Event {
    Imu(usize),
    LidarFrame(u64),
    Image(u64),
    VoPose(usize),
    LidarOdometry(usize),
}

fn writer_error(path: &Path, e: impl std::fmt::Display) -> SimulationError {
    SimulationError::Output { path: path.to_path_buf(), message: e.to_string() }
}

fn ns(stamp_s: f64) -> u64 {
    (stamp_s * 1e9).round().max(0.0) as u64
}

/// Simulates the whole recording into `bag` (named `bag_path` in errors) and returns the
/// trajectories and the truth. `progress` is called after each LiDAR frame; `should_stop` is
/// polled before each LiDAR frame and image (the expensive events) and, once it answers `true`,
/// the simulation ends with [`SimulationError::Interrupted`] (the bag is then incomplete: the
/// caller discards it).
pub fn simulate_recording<W: Write + Seek>(
    rig: &Rig,
    bag: &mut BagWriter<W>,
    bag_path: &Path,
    progress: &mut dyn FnMut(Progress),
    should_stop: &dyn Fn() -> bool,
) -> Result<SimulatedRecording, SimulationError> {
    let cfg = &rig.config;
    let seed = cfg.seed;
    let duration = cfg.duration_s;
    let clock = cfg.record.clock_start_s;
    let offset = cfg.visual_odometry.time_offset_s;
    if cfg.lidar_odometry.time_offset_s != 0.0 {
        return Err(SimulationError::config(
            "lidar_odometry.time_offset_s",
            "0 (the LiDAR clock is the reference)",
            cfg.lidar_odometry.time_offset_s,
        ));
    }
    if !cfg.lidar_odometry.metric {
        return Err(SimulationError::config("lidar_odometry.metric", "true (LiDAR odometry is metric)", false));
    }
    if !(offset.is_finite() && offset.abs() < duration / 4.0) {
        return Err(SimulationError::config(
            "visual_odometry.time_offset_s",
            format!("|offset| < duration / 4 = {}", duration / 4.0),
            offset,
        ));
    }

    // The cheap streams first: IMU, VO and LiDAR odometry over the whole recording.
    let imu = simulate_imu(&rig.motion, &cfg.imu, 0.0, duration, &mut rng(seed, streams::IMU))?;
    let lidar_pose = |t: f64| rig.lidar_pose(t);
    let camera_pose = |t: f64| rig.camera_pose(t);
    // VO runs while the camera clock τ = t − offset and the LiDAR clock both lie in the recording.
    let (vo_t0, vo_t1) = (offset.max(0.0), duration + offset.min(0.0));
    let vo: VoSimulation = simulate_vo(&camera_pose, vo_t0, vo_t1, &cfg.visual_odometry, &mut rng(seed, streams::VO))
        .map_err(|e| e.under("visual_odometry"))?;
    let lio: VoSimulation =
        simulate_vo(&lidar_pose, 0.0, duration, &cfg.lidar_odometry, &mut rng(seed, streams::LIDAR_ODOMETRY))
            .map_err(|e| e.under("lidar_odometry"))?;

    let period = rig.lidar.frame_period_s();
    let n_frames = (duration / period).floor() as u64;
    let image_rate = cfg.camera.rate_hz;
    let n_images =
        if cfg.record.images == ImageRecording::None { 0 } else { ((vo_t1 - vo_t0) * image_rate).floor() as u64 };

    // Events in log-time order (LiDAR clock).
    let mut events: Vec<(f64, Event)> = Vec::new();
    events.extend(imu.samples.iter().enumerate().map(|(i, s)| (s.stamp, Event::Imu(i))));
    for k in 0..n_frames {
        events.push(((k + 1) as f64 * period, Event::LidarFrame(k)));
    }
    for k in 0..n_images {
        events.push((vo_t0 + k as f64 / image_rate, Event::Image(k)));
    }
    events.extend(vo.trajectory.stamps.iter().enumerate().map(|(i, &tau)| (tau + offset, Event::VoPose(i))));
    events.extend(lio.trajectory.stamps.iter().enumerate().map(|(i, &t)| (t, Event::LidarOdometry(i))));
    events.sort_by(|a, b| a.0.total_cmp(&b.0));

    let err = |e: rigcal_io::ReadError| writer_error(bag_path, e);
    let static_tf = TfMessage {
        transforms: vec![TransformStamped {
            header: Header::new(clock, "lidar"),
            child_frame_id: "imu".into(),
            transform: Transform::from_se3(&rig.imu_lidar.inverse()),
        }],
    };
    bag.write(topics::TF_STATIC, ns(clock), &static_tf).map_err(err)?;

    let mut counts = [0usize; 8];
    let fields: Vec<(&str, u8)> = match cfg.record.point_fields {
        PointFields::Full => vec![("x", 7), ("y", 7), ("z", 7), ("intensity", 7), ("time", 7), ("ring", 4)],
        PointFields::Xyzt => vec![("x", 7), ("y", 7), ("z", 7), ("time", 7)],
    };
    // Coordinates rounded to a binary step (see `RecordConfig::point_resolution_m`).
    let quantum = (cfg.record.point_resolution_m > 0.0).then(|| cfg.record.point_resolution_m.log2().floor().exp2());
    let quantize = |v: f32| match quantum {
        Some(q) => ((f64::from(v) / q).round() * q) as f32,
        None => v,
    };
    let (point_fields, point_step): (Vec<PointField>, u32) = PointField::packed(&fields);
    let mut truth_lidar =
        Trajectory { frame_id: Some("world".into()), child_frame_id: Some("lidar".into()), ..Default::default() };
    for (log_t, event) in &events {
        if matches!(event, Event::LidarFrame(_) | Event::Image(_)) && should_stop() {
            return Err(SimulationError::Interrupted);
        }
        let log_ns = ns(clock + log_t);
        match event {
            Event::Imu(i) => {
                let mut s = imu.samples[*i].clone();
                s.stamp += clock;
                bag.write(topics::IMU, log_ns, &Imu::from_sample(&s, "imu")).map_err(err)?;
                counts[0] += 1;
            }
            Event::LidarFrame(k) => {
                let t_k = *k as f64 * period;
                truth_lidar.stamps.push(clock + t_k);
                truth_lidar.poses.push(rig.lidar_pose(t_k));
                let every = cfg.record.point_clouds_every;
                if every > 0 && k % u64::from(every) == 0 {
                    let mut r = rng(seed, streams::LIDAR_FRAME + k);
                    let frame = rig.lidar.scan(&rig.scene, *k, t_k, &lidar_pose, &mut r);
                    let cloud = PointCloud {
                        points: frame.points.iter().map(|p| p.map(quantize).cast::<f64>()).collect(),
                        channels: vec![
                            Channel {
                                name: "intensity".into(),
                                values: frame.intensities.iter().map(|&v| f64::from(v)).collect(),
                            },
                            Channel {
                                name: "time".into(),
                                values: frame.time_offsets_s.iter().map(|&v| f64::from(v)).collect(),
                            },
                            Channel {
                                name: "ring".into(),
                                values: frame.rings.iter().map(|&v| f64::from(v)).collect(),
                            },
                        ],
                        width: frame.points.len(),
                        height: 1,
                        stamp: Some(clock + t_k),
                        frame_id: Some("lidar".into()),
                    };
                    let msg = PointCloud2::from_point_cloud(
                        &cloud,
                        Header::new(clock + t_k, "lidar"),
                        point_fields.clone(),
                        point_step,
                        false,
                    )
                    .map_err(|e| writer_error(bag_path, e))?;
                    bag.write(topics::LIDAR, log_ns, &msg).map_err(err)?;
                    counts[1] += 1;
                }
                progress(Progress { done_s: t_k + period, total_s: duration });
            }
            Event::Image(k) => {
                let t = vo_t0 + *k as f64 / image_rate;
                let stamp = clock + t - offset;
                let mut r = rng(seed, streams::IMAGE + k);
                let image = rig.camera.render(&rig.scene, &camera_pose, t, &mut r).image;
                let header = Header::new(stamp, "camera");
                match cfg.record.images {
                    ImageRecording::Jpeg => {
                        let data = image.to_jpeg(cfg.record.jpeg_quality)?;
                        let msg = CompressedImage { header, format: "jpeg".into(), data };
                        bag.write(topics::IMAGE_COMPRESSED, log_ns, &msg).map_err(err)?;
                    }
                    ImageRecording::Raw => {
                        let msg = Image {
                            header,
                            height: image.height,
                            width: image.width,
                            encoding: "mono8".into(),
                            is_bigendian: false,
                            step: image.width,
                            data: image.data.clone(),
                        };
                        bag.write(topics::IMAGE_RAW, log_ns, &msg).map_err(err)?;
                    }
                    ImageRecording::None => {}
                }
                bag.write(topics::CAMERA_INFO, log_ns, &rig.camera.camera_info(stamp, "camera")).map_err(err)?;
                counts[2] += 1;
            }
            Event::VoPose(i) => {
                let msg = PoseStamped {
                    header: Header::new(clock + vo.trajectory.stamps[*i], "vo_map"),
                    pose: Pose::from_se3(&vo.trajectory.poses[*i]),
                };
                bag.write(topics::VO_POSE, log_ns, &msg).map_err(err)?;
                counts[3] += 1;
            }
            Event::LidarOdometry(i) => {
                let stamp = clock + lio.trajectory.stamps[*i];
                let pose = &lio.trajectory.poses[*i];
                let msg = PoseStamped { header: Header::new(stamp, "odom"), pose: Pose::from_se3(pose) };
                bag.write(topics::LIDAR_ODOMETRY, log_ns, &msg).map_err(err)?;
                let tf = TfMessage {
                    transforms: vec![TransformStamped {
                        header: Header::new(stamp, "odom"),
                        child_frame_id: "lidar".into(),
                        transform: Transform::from_se3(pose),
                    }],
                };
                bag.write(topics::TF, log_ns, &tf).map_err(err)?;
                counts[4] += 1;
            }
        }
    }

    // The board session ([`super::board_recording`]) after the motion, if configured.
    let board = super::board_recording::write_board_session(rig, bag, bag_path, should_stop)?;

    let shift = |mut tr: Trajectory, frame: &str, child: &str| {
        for s in &mut tr.stamps {
            *s += clock;
        }
        tr.frame_id = Some(frame.into());
        tr.child_frame_id = Some(child.into());
        tr
    };
    let camera_vo = shift(vo.trajectory.clone(), "vo_map", "camera");
    let lidar_odometry = shift(lio.trajectory.clone(), "odom", "lidar");
    let truth_camera = Trajectory {
        stamps: camera_vo.stamps.iter().map(|&tau| tau + offset).collect(),
        poses: vo.trajectory.stamps.iter().map(|&tau| rig.camera_pose(tau + offset)).collect(),
        covariances: None,
        frame_id: Some("world".into()),
        child_frame_id: Some("camera".into()),
    };
    let distance_m = truth_lidar.poses.windows(2).map(|w| (w[1].translation - w[0].translation).norm()).sum();
    let image_topic = match cfg.record.images {
        ImageRecording::Raw => (topics::IMAGE_RAW, "sensor_msgs/msg/Image"),
        _ => (topics::IMAGE_COMPRESSED, "sensor_msgs/msg/CompressedImage"),
    };
    let topic = |name: &str, kind: &str, count: usize, what: &str| TopicTruth {
        name: name.into(),
        kind: kind.into(),
        count,
        what: what.into(),
    };
    let mut topics_list = vec![
        topic(
            topics::LIDAR,
            "sensor_msgs/msg/PointCloud2",
            counts[1],
            "LiDAR frames (raw, not deskewed; per-point `time` from the stamp)",
        ),
        topic(topics::IMU, "sensor_msgs/msg/Imu", counts[0], "IMU samples (with bias and white noise)"),
        topic(image_topic.0, image_topic.1, counts[2], "camera images, camera clock"),
        topic(topics::CAMERA_INFO, "sensor_msgs/msg/CameraInfo", counts[2], "intrinsics with each image"),
        topic(
            topics::VO_POSE,
            "geometry_msgs/msg/PoseStamped",
            counts[3],
            "visual odometry T_vomap_camera, camera units, camera clock",
        ),
        topic(
            topics::LIDAR_ODOMETRY,
            "geometry_msgs/msg/PoseStamped",
            counts[4],
            "LiDAR odometry T_odom_lidar, metres",
        ),
        topic(topics::TF, "tf2_msgs/msg/TFMessage", counts[4], "odom -> lidar"),
        topic(topics::TF_STATIC, "tf2_msgs/msg/TFMessage", 1, "lidar -> imu (the TF tree is odom -> lidar -> imu)"),
    ];
    topics_list.retain(|t| t.count > 0);
    let board = board.map(|(truth, topics)| {
        topics_list.extend(topics);
        truth
    });
    let truth = SimulationTruth {
        generator: format!("rigcal simulate {}", env!("CARGO_PKG_VERSION")),
        description: cfg.description.clone(),
        seed,
        lidar_camera: QuaternionPose::from_se3(&rig.lidar_camera),
        imu_lidar: QuaternionPose::from_se3(&rig.imu_lidar),
        time_offset_s: offset,
        camera_metric: cfg.visual_odometry.metric,
        camera_scale: vo
            .segments
            .iter()
            .map(|s| ScaleSegment {
                start_s: clock + s.start_s,
                end_s: clock + s.end_s,
                scale: s.scale,
                map_index: s.map_index,
            })
            .collect(),
        start_s: clock,
        end_s: clock + duration,
        gyro_bias_start: imu.gyro_bias.first().map(|b| [b.x, b.y, b.z]).unwrap_or_default(),
        accel_bias_start: imu.accel_bias.first().map(|b| [b.x, b.y, b.z]).unwrap_or_default(),
        distance_m,
        topics: topics_list,
        files: Vec::new(),
        board,
    };
    Ok(SimulatedRecording { truth, lidar_odometry, camera_vo, truth_lidar, truth_camera, imu })
}
