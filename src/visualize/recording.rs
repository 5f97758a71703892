//! Validation frames from a rigcal recording (a ROS 2 bag with a LiDAR `PointCloud2` topic, a
//! camera `CompressedImage` / `Image` topic and its `CameraInfo`, as `rigcal simulate` writes):
//! one camera image with the LiDAR scan nearest in time, the scan's points moved into the LiDAR
//! frame at the image's time through the LiDAR trajectory.
//!
//! Clocks (docs/conventions.md): the image stamp `τ` is on the camera clock, the LiDAR's on its own;
//! `t_lidar = τ + δ`. A scan whose points carry a per-point `time` channel (seconds from the
//! scan stamp; raw, not deskewed) is deskewed: point `p` at `t = stamp + dt` goes to
//! `T_w_l(τ + δ)⁻¹ T_w_l(t) p` with the trajectory interpolated on SE(3). Points at times the
//! trajectory does not cover are dropped.
//!
//! The topics are found by type; the intrinsics come from the `CameraInfo` nearest the image
//! (`plumb_bob` / `rational_polynomial` with `[k1, k2, p1, p2, k3]`, or `equidistant`).

use super::plots::trajectories::pose_at;
use super::{
    colored_cloud, edge_alignment_score, lidar_edge_points, render_overlay, ColoredCloudOptions, EdgeAlignment,
    EdgeOptions, ImageEdgeMap, OverlayOptions, VisualizeError,
};
use image::RgbImage;
use nalgebra::Vector3;
use rigcal_engine::SE3;
use rigcal_factors::camera_model::{CameraModel, Distortion};
use rigcal_io::bag::camera_info::CameraInfo;
use rigcal_io::bag::image::ImageMessage;
use rigcal_io::bag::Bag;
use rigcal_io::pointcloud::PointCloud;
use rigcal_io::Trajectory;
use std::path::{Path, PathBuf};

/// `T_lidar_camera · Exp([ω; v])` with `ω`, `v` along the camera axis `(1, 1, 1)/√3` of
/// lengths `deg` (converted to radians) and `m`: a deliberate miscalibration.
pub fn perturb(t_lidar_camera: &SE3, deg: f64, m: f64) -> SE3 {
    let axis = Vector3::new(1.0, 1.0, 1.0).normalize();
    let w = axis * deg.to_radians();
    let v = axis * m;
    t_lidar_camera.compose(&SE3::exp(&nalgebra::Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)))
}

/// What a recording lacks or holds wrongly for a validation frame.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// Reading the bag failed.
    #[error("{0}")]
    Read(#[from] rigcal_io::ReadError),
    /// A needed topic is missing.
    #[error("{path}: no {what} topic (topics: {topics})")]
    MissingTopic {
        /// The bag.
        path: PathBuf,
        /// What kind of topic.
        what: &'static str,
        /// The topics it has.
        topics: String,
    },
    /// The frame index is out of range.
    #[error("frame {frame} does not exist: the recording has {images} image(s) (frames 0 … {last})", last = images.saturating_sub(1))]
    NoFrame {
        /// Requested frame.
        frame: usize,
        /// Images in the recording.
        images: usize,
    },
    /// The data cannot be used.
    #[error("{0}")]
    Data(String),
    /// Rendering failed.
    #[error(transparent)]
    Visualize(#[from] VisualizeError),
}

/// The image, camera and LiDAR topics of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordingTopics {
    /// Images (`sensor_msgs/msg/CompressedImage` or `Image`).
    pub image: String,
    /// Intrinsics (`sensor_msgs/msg/CameraInfo`).
    pub camera_info: String,
    /// LiDAR scans (`sensor_msgs/msg/PointCloud2`).
    pub cloud: String,
}

impl RecordingTopics {
    /// Finds the topics by type; `None` when one is missing.
    pub fn find(bag: &Bag) -> Result<Self, RecordingError> {
        let by = |suffixes: &[&str]| {
            bag.topics().iter().find(|t| suffixes.iter().any(|s| t.type_name.ends_with(s))).map(|t| t.name.clone())
        };
        let missing = |what| RecordingError::MissingTopic {
            path: bag.path().to_path_buf(),
            what,
            topics: bag.topics().iter().map(|t| format!("{} [{}]", t.name, t.type_name)).collect::<Vec<_>>().join(", "),
        };
        Ok(Self {
            image: by(&["/CompressedImage", "msg/Image", "sensor_msgs/Image"]).ok_or_else(|| missing("image"))?,
            camera_info: by(&["/CameraInfo"]).ok_or_else(|| missing("CameraInfo"))?,
            cloud: by(&["/PointCloud2"]).ok_or_else(|| missing("PointCloud2"))?,
        })
    }
}

/// The camera model of a `CameraInfo`.
pub fn camera_model(info: &CameraInfo) -> Result<CameraModel, RecordingError> {
    let d = |i: usize| info.d.get(i).copied().unwrap_or(0.0);
    let distortion = match info.distortion_model.as_str() {
        _ if info.d.iter().all(|v| *v == 0.0) => Distortion::None,
        "plumb_bob" | "rational_polynomial" | "radtan" => {
            Distortion::RadialTangential { k1: d(0), k2: d(1), p1: d(2), p2: d(3), k3: d(4) }
        }
        "equidistant" | "fisheye" => Distortion::Equidistant { k1: d(0), k2: d(1), k3: d(2), k4: d(3) },
        other => return Err(RecordingError::Data(format!("CameraInfo distortion model `{other}` is not supported"))),
    };
    CameraModel::new(info.k[0], info.k[4], info.k[2], info.k[5], distortion)
        .map_err(|e| RecordingError::Data(format!("CameraInfo intrinsics: {e}")))
}

/// Decodes an image message to RGB.
pub fn decode_image(m: &ImageMessage) -> Result<RgbImage, RecordingError> {
    match m {
        ImageMessage::Compressed(c) => image::load_from_memory(&c.data)
            .map(|i| i.to_rgb8())
            .map_err(|e| RecordingError::Data(format!("decoding the {} image: {e}", c.format))),
        ImageMessage::Raw(r) => {
            let (w, h) = (r.width, r.height);
            let step = r.step as usize;
            let channels = match r.encoding.as_str() {
                "mono8" | "8UC1" => 1,
                "rgb8" | "bgr8" => 3,
                other => return Err(RecordingError::Data(format!("image encoding `{other}` is not supported"))),
            };
            let mut out = RgbImage::new(w, h);
            for (x, y, px) in out.enumerate_pixels_mut() {
                let get = |k: usize| r.data.get(y as usize * step + x as usize * channels + k).copied().unwrap_or(0);
                px.0 = match (channels, r.encoding.as_str()) {
                    (1, _) => [get(0); 3],
                    (_, "bgr8") => [get(2), get(1), get(0)],
                    _ => [get(0), get(1), get(2)],
                };
            }
            Ok(out)
        }
    }
}

/// One validation frame.
#[derive(Clone, Debug)]
pub struct ValidationFrame {
    /// Image index in the recording.
    pub index: usize,
    /// Images in the recording.
    pub images: usize,
    /// Image stamp, camera clock, seconds.
    pub image_stamp: f64,
    /// Stamp of the scan used, LiDAR clock, seconds.
    pub scan_stamp: f64,
    /// The image.
    pub image: RgbImage,
    /// The camera.
    pub camera: CameraModel,
    /// The scan's points in the LiDAR frame at the image time, in firing order.
    pub points: Vec<Vector3<f64>>,
    /// The scan's points as recorded (sensor frame at their own times), in firing order, for
    /// the depth discontinuities.
    pub raw_points: Vec<Vector3<f64>>,
    /// Whether the per-point times were used to deskew.
    pub deskewed: bool,
}

/// Reads frame `frame` of the recording (the image index; `None`: the image with a scan
/// closest in time), its scan moved through `lidar` (`T_world_lidar`, LiDAR clock) with the
/// time offset `delta` (`t_lidar = τ + δ`).
pub fn read_validation_frame(
    bag_path: &Path,
    lidar: &Trajectory,
    delta: f64,
    frame: Option<usize>,
) -> Result<ValidationFrame, RecordingError> {
    let bag = Bag::open(bag_path)?;
    let topics = RecordingTopics::find(&bag)?;
    let infos = bag.read_camera_info(&topics.camera_info, None)?;
    // Stamps first (images are decoded only for the chosen frame).
    let mut image_stamps = Vec::new();
    for m in bag.read_images(&topics.image, None)? {
        image_stamps.push(m?.stamp());
    }
    // Scan stamps one scan at a time (a long recording's scans are not all held in memory).
    let mut scan_stamps = Vec::new();
    for c in bag.read_point_clouds(&topics.cloud, None)? {
        scan_stamps.push(c?.stamp.unwrap_or(f64::NAN));
    }
    if image_stamps.is_empty() {
        return Err(RecordingError::NoFrame { frame: frame.unwrap_or(0), images: 0 });
    }
    if scan_stamps.is_empty() {
        return Err(RecordingError::Data(format!("{}: the topic {} has no scan", bag_path.display(), topics.cloud)));
    }
    let nearest_scan = |tau: f64| -> (usize, f64) {
        scan_stamps
            .iter()
            .enumerate()
            .map(|(k, &s)| (k, (s - (tau + delta)).abs()))
            .filter(|(_, d)| d.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY))
    };
    let covered = |tau: f64| pose_at(lidar, tau + delta).is_some();
    let index = match frame {
        Some(f) if f >= image_stamps.len() => {
            return Err(RecordingError::NoFrame { frame: f, images: image_stamps.len() })
        }
        Some(f) => f,
        None => (0..image_stamps.len())
            .filter(|&i| covered(image_stamps[i]))
            .min_by(|&a, &b| nearest_scan(image_stamps[a]).1.total_cmp(&nearest_scan(image_stamps[b]).1))
            .unwrap_or(0),
    };
    let tau = image_stamps[index];
    let t_image = tau + delta;
    let ref_pose = pose_at(lidar, t_image).ok_or_else(|| {
        RecordingError::Data(format!(
            "image {index} (t_lidar {t_image:.3} s) is outside the LiDAR trajectory ({:.3} … {:.3} s)",
            lidar.stamps.first().copied().unwrap_or(f64::NAN),
            lidar.stamps.last().copied().unwrap_or(f64::NAN)
        ))
    })?;
    let (k, _) = nearest_scan(tau);
    let cloud: PointCloud = bag.read_point_clouds(&topics.cloud, None)?.nth(k).ok_or_else(|| {
        RecordingError::Data(format!("{}: scan {k} of {} vanished", bag_path.display(), topics.cloud))
    })??;
    let stamp = scan_stamps[k];
    let times = cloud.channel("time").map(|t| t.to_vec());
    let ref_inv = ref_pose.inverse();
    let mut points = Vec::with_capacity(cloud.points.len());
    let mut raw_points = Vec::with_capacity(cloud.points.len());
    // Poses per millisecond of scan time (a scan lasts ~0.1 s).
    let mut cache: std::collections::HashMap<i64, Option<SE3>> = std::collections::HashMap::new();
    for (i, p) in cloud.points.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let dt = times.as_ref().and_then(|t| t.get(i).copied()).unwrap_or(0.0);
        let key = (dt * 1e3).round() as i64;
        let pose = *cache.entry(key).or_insert_with(|| pose_at(lidar, stamp + key as f64 * 1e-3));
        if let Some(pose) = pose {
            points.push(ref_inv.compose(&pose).act(p));
            raw_points.push(*p);
        }
    }
    if points.is_empty() {
        return Err(RecordingError::Data(format!(
            "the scan at {stamp:.3} s is outside the LiDAR trajectory: nothing to project"
        )));
    }
    let info = infos
        .iter()
        .min_by(|a, b| (a.stamp() - tau).abs().total_cmp(&(b.stamp() - tau).abs()))
        .ok_or_else(|| RecordingError::Data(format!("the topic {} has no message", topics.camera_info)))?;
    let camera = camera_model(info)?;
    let message = bag
        .read_images(&topics.image, None)?
        .nth(index)
        .ok_or(RecordingError::NoFrame { frame: index, images: image_stamps.len() })??;
    let image = decode_image(&message)?;
    Ok(ValidationFrame {
        index,
        images: image_stamps.len(),
        image_stamp: tau,
        scan_stamp: stamp,
        image,
        camera,
        points,
        raw_points,
        deskewed: times.is_some(),
    })
}

/// The overlay, coloured cloud and edge score of a frame under one extrinsic.
#[derive(Clone, Debug)]
pub struct FrameValidation {
    /// The overlay PNG.
    pub overlay_png: Vec<u8>,
    /// Points drawn / visible.
    pub overlay_points: (usize, usize),
    /// The coloured cloud (binary PLY).
    pub cloud_ply: Vec<u8>,
    /// Points in the coloured cloud.
    pub cloud_points: usize,
    /// The edge-alignment score.
    pub edge: EdgeAlignment,
}

impl ValidationFrame {
    /// The edge-alignment score of `t_lidar_camera` on this frame.
    pub fn edge_score(&self, t_lidar_camera: &SE3) -> Result<EdgeAlignment, RecordingError> {
        let options = EdgeOptions::default();
        let map = ImageEdgeMap::new(&self.image, &options)?;
        let edges = lidar_edge_points(&self.raw_points, &options)?;
        Ok(edge_alignment_score(&map, &self.points, &edges, t_lidar_camera, &self.camera, &options)?)
    }

    /// Overlay, coloured cloud and edge score under `t_lidar_camera`.
    pub fn validate(&self, t_lidar_camera: &SE3) -> Result<FrameValidation, RecordingError> {
        let overlay =
            render_overlay(&self.image, &self.points, t_lidar_camera, &self.camera, &OverlayOptions::default())?;
        let cloud =
            colored_cloud(&self.image, &self.points, t_lidar_camera, &self.camera, &ColoredCloudOptions::default())?;
        let ply = rigcal_io::pointcloud::write_ply_with(&cloud, rigcal_io::pointcloud::PlyEncoding::BinaryLittleEndian);
        Ok(FrameValidation {
            overlay_png: super::encode_png(&overlay.image)?,
            overlay_points: (overlay.projected, overlay.visible),
            cloud_ply: ply,
            cloud_points: cloud.len(),
            edge: self.edge_score(t_lidar_camera)?,
        })
    }
}
