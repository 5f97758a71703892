//! The LiDAR-inertial odometry on a recording: `sensor_msgs/PointCloud2` scans with per-point
//! times and `sensor_msgs/Imu` samples read from a bag, initialized from the IMU alone
//! ([`super::initialization`]), run frame by frame ([`super::lio_odometry`]), returning the
//! LiDAR trajectory `T_world_lidar` with per-pose covariances and what the run saw (start
//! motion, degenerate directions, lost frames).
//!
//! # Time and frames
//!
//! Stamps are header stamps in seconds. The per-point time field is the one named, else the one
//! of the driver recognised from the clouds' fields ([`rigcal_io::bag::point_formats`]: Ouster
//! `t`, Velodyne `time`, Hesai / RoboSense / Livox `timestamp`, Livox `offset_time` and
//! `CustomMsg`), else the first of [`rigcal_io::pointcloud::TIME_FIELD_NAMES`] present. Its values
//! are multiplied by `point_time_unit_s` when given, else by the recognised driver's unit (1e-9
//! for nanoseconds), else taken as seconds; values above 1e5 s are taken as absolute times and
//! the header stamp is subtracted.
//! The frame's start is `t_s = stamp + min_i τ_i` and each point's offset `τ_i − min τ`, so stamps
//! at the start or at the end of the sweep both work. The scan period `T` (the state of a frame
//! is at `t_s + T`) is the median spacing of the first frames' stamps.
//!
//! The extrinsic `T_imu_lidar` comes from the settings or, when absent, from the bag's TF tree
//! (`/tf_static`, `/tf`) between the IMU messages' `frame_id` and the clouds' `frame_id`.
//!
//! # Divergence
//!
//! The run stops with [`LioError::Diverged`] when more than `max_lost_frames` consecutive
//! frames find too few point-to-plane matches to update (the scans no longer fit the map) or
//! when the speed exceeds `max_speed_mps`.

use super::degeneracy::{DegeneracySummary, FrameDegeneracy};
use super::error::LioError;
use super::imu_propagation::ImuNoise;
use super::initialization::{initialize_from_imu, Initialization, InitializationOptions};
use super::lio_odometry::{LioOdometry, LioOptions};
use rigcal_engine::SE3;
use rigcal_io::bag::decode::RosMessage;
use rigcal_io::bag::{Bag, PointFormat, TimeRange};
use rigcal_io::error::ReadError;
use rigcal_io::pointcloud::{PointCloud, TIME_FIELD_NAMES};
use rigcal_io::scan::LidarFrame;
use rigcal_io::trajectory::Trajectory;
use std::collections::VecDeque;
use std::path::PathBuf;

/// Frames whose stamps set the scan period.
const PERIOD_FRAMES: usize = 20;
/// Per-point times above this (s) are absolute, not offsets from the header stamp.
const ABSOLUTE_TIME_S: f64 = 1e5;

/// What to read and how to run (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct BagLioSettings {
    /// The `sensor_msgs/PointCloud2` topic.
    pub scans_topic: String,
    /// The `sensor_msgs/Imu` topic.
    pub imu_topic: String,
    /// `T_imu_lidar`; `None` reads it from the bag's TF tree.
    pub imu_lidar: Option<SE3>,
    /// IMU noise densities and gravity (world z up).
    pub noise: ImuNoise,
    /// The per-point time field; `None` takes the recognised driver's, else the first of
    /// [`TIME_FIELD_NAMES`] present.
    pub point_time_field: Option<String>,
    /// Seconds per unit of the time field; `None` takes the recognised driver's unit, else 1.
    pub point_time_unit_s: Option<f64>,
    /// Scans (header stamps) to use; `None` for all.
    pub time_range: Option<TimeRange>,
    /// Initialization from the IMU.
    pub initialization: InitializationOptions,
    /// Relative eigenvalue below which a registration direction is weak.
    pub degeneracy_ratio: f64,
    /// More consecutive frames without a scan-to-map update than this: diverged.
    pub max_lost_frames: usize,
    /// A speed above this (m/s): diverged.
    pub max_speed_mps: f64,
    /// Voxel edge of the scan downsampling (m); `None` keeps [`LioOptions::new`]'s.
    pub scan_voxel_size: Option<f64>,
    /// The sliding-window smoother behind the filter ([`LioOptions::smoother`]; `None`: the
    /// filter alone).
    pub smoother: Option<super::smoother::SmootherOptions>,
}

impl BagLioSettings {
    /// Settings for the two topics with `noise`, TF extrinsic, time field in seconds.
    pub fn new(scans_topic: impl Into<String>, imu_topic: impl Into<String>, noise: ImuNoise) -> Self {
        Self {
            scans_topic: scans_topic.into(),
            imu_topic: imu_topic.into(),
            imu_lidar: None,
            noise,
            point_time_field: None,
            point_time_unit_s: None,
            time_range: None,
            initialization: InitializationOptions { gravity_mps2: noise.gravity.norm(), ..Default::default() },
            degeneracy_ratio: super::degeneracy::DEFAULT_DEGENERACY_RATIO,
            max_lost_frames: 10,
            max_speed_mps: 30.0,
            scan_voxel_size: None,
            smoother: None,
        }
    }
}

/// Progress of [`run_lio_on_bag`], reported after each frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BagLioProgress {
    /// Frames processed.
    pub frames_done: usize,
    /// Frames on the topic, when the bag's summary says.
    pub frames_total: Option<u64>,
}

/// The result of [`run_lio_on_bag`].
#[derive(Clone, Debug)]
pub struct BagLioRun {
    /// `T_world_lidar` at the frames' reference times with covariances (`[ω; v]`, rad², m²).
    pub trajectory: Trajectory,
    /// The initial state and how it was found.
    pub initialization: Initialization,
    /// Degenerate registration directions over the run.
    pub degeneracy: DegeneracySummary,
    /// Per-frame degeneracy (frames with an update), in order.
    pub frame_degeneracy: Vec<FrameDegeneracy>,
    /// Frames that kept the IMU prediction (too few matches), the first frame excluded.
    pub lost_frames: usize,
    /// Mean point-to-plane matches per frame.
    pub mean_correspondences: f64,
    /// The extrinsic used.
    pub imu_lidar: SE3,
    /// The scan period used, s.
    pub scan_period_s: f64,
    /// The per-point time field used.
    pub point_time_field: String,
    /// Seconds per unit of the time field used.
    pub point_time_unit_s: f64,
    /// The driver recognised from the clouds' fields, if any.
    pub point_format: Option<PointFormat>,
    /// Processing time of the odometry itself (reading excluded), s.
    pub odometry_seconds: f64,
}

impl BagLioRun {
    /// Warnings for a report: a moving start, degenerate directions (axes weak in ≥ 10 % of
    /// the frames), lost frames.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.initialization.start == super::initialization::StartMotion::Moving {
            w.push(format!("LiDAR odometry: {}", self.initialization.describe()));
        }
        w.extend(self.degeneracy.warnings(0.1));
        if self.lost_frames > 0 {
            w.push(format!(
                "LiDAR odometry: {} of {} frames kept the IMU prediction (too few scan-to-map matches)",
                self.lost_frames,
                self.trajectory.len()
            ));
        }
        w
    }
}

/// Why the odometry could not run on a recording.
#[derive(Debug, thiserror::Error)]
pub enum BagLioError {
    /// The bag or one of its messages could not be read (missing topic, wrong type, bad CDR).
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A scan has no per-point time field.
    #[error(
        "{}: {topic} message {index}: no per-point time field (looked for {looked}; the cloud has {fields}); \
         deskewing needs one (set `point_time_field`)",
        path.display()
    )]
    NoTimeField {
        /// The bag.
        path: PathBuf,
        /// The scans topic.
        topic: String,
        /// 0-based message index.
        index: usize,
        /// The names looked for.
        looked: String,
        /// The cloud's channels.
        fields: String,
    },
    /// The extrinsic could not be found in the bag's TF tree.
    #[error("{}: T_imu_lidar from TF ({imu_frame} -> {lidar_frame}): {message}; give `T_imu_lidar` in the config", path.display())]
    Extrinsic {
        /// The bag.
        path: PathBuf,
        /// The IMU messages' frame.
        imu_frame: String,
        /// The clouds' frame.
        lidar_frame: String,
        /// What was wrong.
        message: String,
    },
    /// The IMU does not cover the scans.
    #[error("{}: the IMU ({imu_topic}) does not cover the scans ({scans_topic}): {message}", path.display())]
    ImuCoverage {
        /// The bag.
        path: PathBuf,
        /// The IMU topic.
        imu_topic: String,
        /// The scans topic.
        scans_topic: String,
        /// The IMU span against the scan that needs it.
        message: String,
    },
    /// Too few scans to make a trajectory.
    #[error("{}: {topic} has {frames} scan(s) in the time range; at least 2 are needed", path.display())]
    TooFewScans {
        /// The bag.
        path: PathBuf,
        /// The scans topic.
        topic: String,
        /// Scans found.
        frames: usize,
    },
    /// The odometry failed on a frame (bad scan, bad option, diverged).
    #[error("{}: {topic} message {index}: {source}", path.display())]
    Odometry {
        /// The bag.
        path: PathBuf,
        /// The scans topic.
        topic: String,
        /// 0-based message index.
        index: usize,
        /// What happened.
        #[source]
        source: LioError,
    },
}

/// Why a scan has no usable per-point times (the reason of a [`LioError::MalformedScan`]).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
enum ScanTimeError {
    /// The PointCloud2 has no header stamp.
    #[error("the cloud has no header stamp")]
    MissingStamp,
    /// The time field is missing.
    #[error("no field {0}")]
    MissingField(String),
    /// The time field has only NaN / infinite values.
    #[error("field {0} has no finite value")]
    AllNonFinite(String),
}

/// A scan converted to a [`LidarFrame`] (see the module documentation for the time rules).
fn to_frame(cloud: &PointCloud, time_field: &str, unit_s: f64) -> Result<LidarFrame, ScanTimeError> {
    let stamp = cloud.stamp.ok_or(ScanTimeError::MissingStamp)?;
    let values = cloud.channel(time_field).ok_or_else(|| ScanTimeError::MissingField(time_field.to_string()))?;
    let mut times: Vec<f64> = values.iter().map(|v| v * unit_s).collect();
    let finite_min = times.iter().copied().filter(|t| t.is_finite()).fold(f64::INFINITY, f64::min);
    if !finite_min.is_finite() && !times.is_empty() {
        return Err(ScanTimeError::AllNonFinite(time_field.to_string()));
    }
    if finite_min > ABSOLUTE_TIME_S {
        for t in &mut times {
            *t -= stamp;
        }
    }
    let min = times.iter().copied().filter(|t| t.is_finite()).fold(f64::INFINITY, f64::min);
    let min = if min.is_finite() { min } else { 0.0 };
    let mut frame = LidarFrame { stamp_s: stamp + min, ..LidarFrame::default() };
    frame.points.reserve(cloud.len());
    frame.time_offsets_s.reserve(cloud.len());
    for (p, t) in cloud.points.iter().zip(&times) {
        if !(t.is_finite() && p.iter().all(|c| c.is_finite())) {
            continue;
        }
        frame.points.push(p.cast::<f32>());
        frame.time_offsets_s.push((t - min) as f32);
    }
    frame.intensities = vec![0.0; frame.points.len()];
    frame.rings = vec![0; frame.points.len()];
    Ok(frame)
}

/// The `frame_id` of the first message of the IMU topic.
fn imu_frame_id(bag: &Bag, topic: &str) -> Result<String, ReadError> {
    for m in bag.read_decoded(topic, None)? {
        if let RosMessage::Imu(imu) = m? {
            return Ok(imu.header.frame_id);
        }
    }
    Ok(String::new())
}

/// Runs the odometry over the scans of `bag` (see the module documentation); `progress` is
/// called after each frame.
pub fn run_lio_on_bag(
    bag: &Bag,
    settings: &BagLioSettings,
    progress: &mut dyn FnMut(BagLioProgress),
) -> Result<BagLioRun, BagLioError> {
    let path = bag.path().to_path_buf();
    let s = settings;
    // IMU over the scans' range with a margin (the range applies to the scans' header stamps).
    let imu_range = s.time_range.map(|r| TimeRange::new(r.start - 1.0, r.end + 1.0));
    let imu = bag.read_imu(&s.imu_topic, imu_range)?;
    let frames_total = bag.topic(&s.scans_topic).and_then(|t| t.message_count);
    let mut clouds = bag.read_point_clouds(&s.scans_topic, s.time_range)?;
    // Buffer the first frames for the scan period.
    let mut buffered: VecDeque<PointCloud> = VecDeque::new();
    for c in clouds.by_ref() {
        buffered.push_back(c?);
        if buffered.len() > PERIOD_FRAMES {
            break;
        }
    }
    if buffered.len() < 2 {
        return Err(BagLioError::TooFewScans { path, topic: s.scans_topic.clone(), frames: buffered.len() });
    }
    let first = &buffered[0];
    let point_format = bag.point_format(&s.scans_topic)?;
    let time_field = match (&s.point_time_field, &point_format) {
        (Some(f), _) => f.clone(),
        (None, Some(p)) => p.time_field.clone(),
        (None, None) => first.point_times().map(|(n, _)| n.to_string()).unwrap_or_default(),
    };
    let unit_s = match (s.point_time_unit_s, &point_format) {
        (Some(u), _) => u,
        (None, Some(p)) if p.time_field == time_field => p.time_unit_s,
        _ => 1.0,
    };
    if first.channel(&time_field).is_none() {
        return Err(BagLioError::NoTimeField {
            path,
            topic: s.scans_topic.clone(),
            index: 0,
            looked: s.point_time_field.clone().unwrap_or_else(|| TIME_FIELD_NAMES.join(", ")),
            fields: first.channels.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        });
    }
    let mut gaps: Vec<f64> =
        buffered.iter().zip(buffered.iter().skip(1)).filter_map(|(a, b)| Some(b.stamp? - a.stamp?)).collect();
    gaps.sort_by(f64::total_cmp);
    let period = gaps.get(gaps.len() / 2).copied().filter(|p| p.is_finite() && *p > 0.0).unwrap_or(0.1);

    let imu_lidar = match s.imu_lidar {
        Some(x) => x,
        None => {
            let lidar_frame = first.frame_id.clone().unwrap_or_default();
            let imu_frame = imu_frame_id(bag, &s.imu_topic)?;
            let extrinsic_err = |message: String| BagLioError::Extrinsic {
                path: path.clone(),
                imu_frame: imu_frame.clone(),
                lidar_frame: lidar_frame.clone(),
                message,
            };
            let tf = bag.read_tf(None).map_err(|e| extrinsic_err(e.to_string()))?;
            let stamp_ns = (first.stamp.unwrap_or(0.0) * 1e9).round() as i64;
            tf.lookup(&imu_frame, &lidar_frame, stamp_ns)
                .map_err(|e| extrinsic_err(e.to_string()))?
                .ok_or_else(|| extrinsic_err("no transform at the first scan's stamp".into()))?
        }
    };

    let mut options = LioOptions::new(imu_lidar, s.noise);
    options.scan_period_s = period;
    if let Some(v) = s.scan_voxel_size {
        options.scan_voxel_size = v;
    }
    options.smoother = s.smoother.clone();
    let coverage = |message: String| BagLioError::ImuCoverage {
        path: path.clone(),
        imu_topic: s.imu_topic.clone(),
        scans_topic: s.scans_topic.clone(),
        message,
    };
    let imu_span = match (imu.first(), imu.last()) {
        (Some(a), Some(b)) => (a.stamp, b.stamp),
        _ => return Err(coverage("no IMU sample in the scans' time range".into())),
    };
    let frame0 = to_frame(first, &time_field, unit_s).map_err(|m| BagLioError::Odometry {
        path: path.clone(),
        topic: s.scans_topic.clone(),
        index: 0,
        source: LioError::MalformedScan { stamp_s: first.stamp.unwrap_or(f64::NAN), reason: m.to_string() },
    })?;
    let t0 = frame0.stamp_s;
    if imu_span.0 > t0 + options.max_imu_gap_s {
        return Err(coverage(format!("the IMU starts at {:.6} s, after the first scan at {t0:.6} s", imu_span.0)));
    }
    let init = initialize_from_imu(&imu, t0, &s.initialization).map_err(|e| BagLioError::Odometry {
        path: path.clone(),
        topic: s.scans_topic.clone(),
        index: 0,
        source: e,
    })?;
    let mut lio = LioOdometry::new(options, init.state, init.covariance, init.time_s)
        .map_err(|e| BagLioError::Odometry { path: path.clone(), topic: s.scans_topic.clone(), index: 0, source: e })?;

    let mut next_imu = 0;
    let mut lost = 0usize;
    let mut lost_run = 0usize;
    let mut degeneracy = Vec::new();
    let mut odometry_seconds = 0.0;
    let mut index = 0usize;
    let mut pending = buffered;
    loop {
        let cloud = match pending.pop_front() {
            Some(c) => c,
            None => match clouds.next() {
                Some(c) => c?,
                None => break,
            },
        };
        let odo_err = |source: LioError| BagLioError::Odometry {
            path: path.clone(),
            topic: s.scans_topic.clone(),
            index,
            source,
        };
        let frame = to_frame(&cloud, &time_field, unit_s).map_err(|m| {
            odo_err(LioError::MalformedScan { stamp_s: cloud.stamp.unwrap_or(f64::NAN), reason: m.to_string() })
        })?;
        let t_e = frame.stamp_s + period;
        if t_e > imu_span.1 + lio.options().max_imu_gap_s {
            return Err(coverage(format!(
                "the IMU ends at {:.6} s, but the scan {index} at {:.6} s needs it up to {t_e:.6} s",
                imu_span.1, frame.stamp_s
            )));
        }
        while next_imu < imu.len() && imu[next_imu].stamp <= t_e + lio.options().max_imu_gap_s {
            lio.push_imu(&imu[next_imu]).map_err(odo_err)?;
            next_imu += 1;
        }
        let had_map = !lio.map().is_empty();
        let min_correspondences = lio.options().min_correspondences;
        let e = lio.process(&frame).map_err(odo_err)?;
        odometry_seconds += e.seconds;
        if had_map && e.iterations == 0 {
            lost += 1;
            lost_run += 1;
            if lost_run > s.max_lost_frames {
                return Err(odo_err(LioError::Diverged {
                    stamp_s: frame.stamp_s,
                    reason: format!(
                        "{lost_run} consecutive frames found fewer than {} scan-to-map matches (last {})",
                        min_correspondences, e.correspondences
                    ),
                }));
            }
        } else {
            lost_run = 0;
        }
        let speed = e.state.velocity.norm();
        if speed.is_nan() || speed > s.max_speed_mps {
            return Err(odo_err(LioError::Diverged {
                stamp_s: frame.stamp_s,
                reason: format!("speed {speed:.1} m/s above the limit {} m/s", s.max_speed_mps),
            }));
        }
        if e.iterations > 0 {
            degeneracy.push(FrameDegeneracy::of(&e.information, &e.world_lidar.rotation, &imu_lidar.rotation));
        }
        index += 1;
        progress(BagLioProgress { frames_done: index, frames_total });
    }
    lio.finish().map_err(|source| BagLioError::Odometry {
        path: path.clone(),
        topic: s.scans_topic.clone(),
        index: index.saturating_sub(1),
        source,
    })?;
    let trajectory = lio.trajectory();
    if trajectory.len() < 2 {
        return Err(BagLioError::TooFewScans { path, topic: s.scans_topic.clone(), frames: trajectory.len() });
    }
    let est = lio.estimates();
    let mean_correspondences = est.iter().map(|e| e.correspondences as f64).sum::<f64>() / est.len() as f64;
    Ok(BagLioRun {
        trajectory,
        initialization: init,
        degeneracy: DegeneracySummary::new(&degeneracy, s.degeneracy_ratio),
        frame_degeneracy: degeneracy,
        lost_frames: lost,
        mean_correspondences,
        imu_lidar,
        scan_period_s: period,
        point_time_field: time_field,
        point_time_unit_s: unit_s,
        point_format,
        odometry_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rigcal_io::pointcloud::Channel;

    fn cloud(times: Vec<f64>) -> PointCloud {
        let n = times.len();
        PointCloud {
            points: (0..n).map(|i| Vector3::new(1.0 + i as f64, 0.0, 0.0)).collect(),
            channels: vec![Channel { name: "t".into(), values: times }],
            width: n,
            height: 1,
            stamp: Some(100.0),
            frame_id: Some("lidar".into()),
        }
    }

    #[test]
    fn relative_absolute_and_end_stamped_times() {
        let f = to_frame(&cloud(vec![0.0, 0.05, 0.1]), "t", 1.0).unwrap();
        assert_eq!(f.stamp_s, 100.0);
        assert_eq!(f.time_offsets_s, vec![0.0, 0.05, 0.1]);
        // Nanoseconds.
        let f = to_frame(&cloud(vec![0.0, 5e7, 1e8]), "t", 1e-9).unwrap();
        assert!((f.time_offsets_s[2] - 0.1).abs() < 1e-6);
        // Stamped at the end of the sweep: negative offsets.
        let f = to_frame(&cloud(vec![-0.1, -0.05, 0.0]), "t", 1.0).unwrap();
        assert!((f.stamp_s - 99.9).abs() < 1e-12);
        assert!((f.time_offsets_s[2] - 0.1).abs() < 1e-6);
        // Absolute times (epoch seconds, above ABSOLUTE_TIME_S).
        let mut c = cloud(vec![1.7e9, 1.7e9 + 0.05, 1.7e9 + 0.1]);
        c.stamp = Some(1.7e9);
        let f = to_frame(&c, "t", 1.0).unwrap();
        assert_eq!(f.stamp_s, 1.7e9);
        assert!((f.time_offsets_s[1] - 0.05).abs() < 1e-6);
        assert!(to_frame(&cloud(vec![f64::NAN; 3]), "t", 1.0).is_err());
    }
}
