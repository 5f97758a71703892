//! The simulation config (one TOML file) and the ground truth a simulated recording ships with.
//!
//! A [`SimulationConfig`] names the scene, the rig's motion, each sensor's model and the rig's
//! extrinsics; [`SimulationConfig::build`] checks every setting and builds the models into a
//! [`Rig`]. The truth ([`SimulationTruth`], written as `truth.json`) uses the conventions of
//! `docs/conventions.md`: `T_lidar_camera` maps camera points into the LiDAR frame, `T_imu_lidar` LiDAR
//! points into the IMU (rig) frame, `t_lidar = t_camera + time_offset_s`, and the camera scale
//! is camera units per metre, one per visual-odometry map segment.
//!
//! The LiDAR trajectory a LiDAR-inertial odometry would produce is modelled, until rigcal's own
//! LIO front end runs on the simulated scans, by the same error model as the visual odometry
//! ([`super::visual_odometry`]) with a metric scale: drift along the distance travelled plus
//! small per-pose jitter (`[lidar_odometry]`).

use super::board::BoardConfig;
use super::camera::{CameraConfig, CameraRenderer};
use super::imu::ImuConfig;
use super::lidar::{LidarConfig, LidarModel};
use super::motion::{Motion, MotionConfig};
use super::scene::{Scene, SceneConfig};
use super::visual_odometry::VoConfig;
use super::SimulationError;
use nalgebra::Vector3;
use rigcal_engine::{SE3, SO3};
use rigcal_io::pose::QuaternionPose;
use serde::{Deserialize, Serialize};

/// The pose of a config or truth file setting; `field` names the setting in errors.
pub fn pose_se3(pose: &QuaternionPose, field: &str) -> Result<SE3, SimulationError> {
    pose.to_unit_se3().map_err(|e| {
        let (field, expected, got) = e.setting(field);
        SimulationError::config(field, expected, got)
    })
}

/// The rig's extrinsics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicsConfig {
    /// `T_imu_lidar`: LiDAR points into the IMU (rig) frame.
    #[serde(rename = "T_imu_lidar")]
    pub imu_lidar: QuaternionPose,
    /// `T_lidar_camera`: camera (optical frame) points into the LiDAR frame.
    #[serde(rename = "T_lidar_camera")]
    pub lidar_camera: QuaternionPose,
}

impl Default for ExtrinsicsConfig {
    /// A handheld rig: a Livox-like LiDAR 8 cm in front of the IMU, the camera looking forward
    /// 12 cm above and 6 cm to the left of the LiDAR, turned by a few degrees (a rig as mounted,
    /// not an ideal one).
    fn default() -> Self {
        let forward = SO3::from_quaternion_coeffs(0.5, -0.5, 0.5, -0.5).expect("unit quaternion");
        let mount = SO3::exp(&Vector3::new(0.02, -0.035, 0.05));
        Self {
            imu_lidar: QuaternionPose { q_xyzw: [0.0, 0.0, 0.0, 1.0], t_xyz_m: [0.08, 0.0, 0.03], matrix: None },
            lidar_camera: QuaternionPose::from_se3(&SE3::new(mount.compose(&forward), Vector3::new(0.04, 0.06, 0.12))),
        }
    }
}

/// What goes into the recording and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Write every n-th LiDAR frame as PointCloud2 (0: no point clouds; the LiDAR odometry
    /// trajectory is written either way).
    pub point_clouds_every: u32,
    /// Image encoding: `jpeg` (sensor_msgs/CompressedImage), `raw` (sensor_msgs/Image mono8)
    /// or `none`.
    pub images: ImageRecording,
    /// JPEG quality, 1–100.
    pub jpeg_quality: u8,
    /// Wall-clock stamp of the recording's start, seconds since the Unix epoch.
    pub clock_start_s: f64,
    /// The PointCloud2 fields: `full` (`x y z intensity time ring`) or `xyzt` (`x y z time`,
    /// 16 bytes a point: what the odometry needs, for small recordings).
    pub point_fields: PointFields,
    /// When > 0, point coordinates are rounded to the binary step `2^⌊log2 r⌋` metres (e.g.
    /// 0.001 → 2⁻¹⁰ m = 0.98 mm), below the range noise; the zeroed low mantissa bits make the
    /// zstd chunks smaller (the scans of a 30 s, 1000-point walk: 3.6 MB → 2.9 MB with `xyzt`;
    /// 4.6 MB with `full` fields unrounded). 0 stores the simulated values.
    pub point_resolution_m: f64,
    /// zstd level of the MCAP chunks, 1–22 (0: the library's default, 3). 19 makes the demo's
    /// recording (`configs/simulate_demo.toml`) 22 % smaller than 3 (6.5 → 5.0 MB); it is slower
    /// to write, not to read.
    pub zstd_level: u32,
}

/// Which fields the simulated PointCloud2 messages carry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointFields {
    /// `x y z intensity time` (float32) and `ring` (uint16).
    #[default]
    Full,
    /// `x y z time` (float32).
    Xyzt,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            point_clouds_every: 1,
            images: ImageRecording::Jpeg,
            jpeg_quality: 85,
            clock_start_s: 1.7e9,
            point_fields: PointFields::Full,
            point_resolution_m: 0.0,
            zstd_level: 0,
        }
    }
}

/// How images are recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageRecording {
    /// `sensor_msgs/msg/CompressedImage`, JPEG.
    Jpeg,
    /// `sensor_msgs/msg/Image`, mono8.
    Raw,
    /// No images.
    None,
}

/// A whole simulation: scene, motion, sensors, extrinsics, recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationConfig {
    /// What the recording is, for the reader of `truth.json`.
    #[serde(default)]
    pub description: Option<String>,
    /// Seed of every random draw; the same config and seed give the same recording.
    pub seed: u64,
    /// Length of the recording, seconds.
    pub duration_s: f64,
    /// The scene.
    pub scene: SceneConfig,
    /// The rig's motion.
    pub motion: MotionConfig,
    /// The LiDAR.
    pub lidar: LidarConfig,
    /// The IMU.
    #[serde(default)]
    pub imu: ImuConfig,
    /// The camera's images.
    #[serde(default)]
    pub camera: CameraConfig,
    /// The camera's visual odometry (scale, drift, losses, time offset).
    pub visual_odometry: VoConfig,
    /// Error model of the LiDAR trajectory (a LiDAR-inertial odometry's output).
    pub lidar_odometry: VoConfig,
    /// Extrinsics.
    #[serde(default)]
    pub extrinsics: ExtrinsicsConfig,
    /// Recording options.
    #[serde(default)]
    pub record: RecordConfig,
    /// A checkerboard presented to the still rig before the motion (`[board]`; none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<BoardConfig>,
}

/// The models a [`SimulationConfig`] describes, checked and built.
pub struct Rig {
    /// The config it was built from.
    pub config: SimulationConfig,
    /// The scene.
    pub scene: Scene,
    /// The rig motion (`T_world_imu`).
    pub motion: Motion,
    /// The LiDAR model.
    pub lidar: LidarModel,
    /// The camera renderer.
    pub camera: CameraRenderer,
    /// `T_imu_lidar`.
    pub imu_lidar: SE3,
    /// `T_lidar_camera`.
    pub lidar_camera: SE3,
}

impl SimulationConfig {
    /// Checks the settings and builds the models.
    pub fn build(&self) -> Result<Rig, SimulationError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return Err(SimulationError::config("duration_s", "seconds in (0, 3600]", self.duration_s));
        }
        if !(1..=100).contains(&self.record.jpeg_quality) {
            return Err(SimulationError::config("record.jpeg_quality", "1 to 100", self.record.jpeg_quality));
        }
        let r = self.record.point_resolution_m;
        if !(r.is_finite() && (0.0..=0.1).contains(&r)) {
            return Err(SimulationError::config("record.point_resolution_m", "metres in [0, 0.1]", r));
        }
        if self.record.zstd_level > 22 {
            return Err(SimulationError::config("record.zstd_level", "0 (default) to 22", self.record.zstd_level));
        }
        if !(self.record.clock_start_s.is_finite() && self.record.clock_start_s >= 0.0) {
            return Err(SimulationError::config("record.clock_start_s", "seconds ≥ 0", self.record.clock_start_s));
        }
        let imu_lidar = pose_se3(&self.extrinsics.imu_lidar, "extrinsics.T_imu_lidar")?;
        let lidar_camera = pose_se3(&self.extrinsics.lidar_camera, "extrinsics.T_lidar_camera")?;
        self.imu.validate()?;
        if let Some(board) = &self.board {
            board.validate()?;
        }
        self.visual_odometry.validate().map_err(|e| e.under("visual_odometry"))?;
        self.lidar_odometry.validate().map_err(|e| e.under("lidar_odometry"))?;
        let scene = Scene::build(&self.scene, self.seed)?;
        let path = scene.walk_path();
        let motion = Motion::new(&self.motion, &path, self.duration_s, self.seed ^ 0x6d6f_7469_6f6e)?;
        let lidar = LidarModel::new(&self.lidar)?;
        let camera = CameraRenderer::new(&self.camera)?;
        Ok(Rig { config: self.clone(), scene, motion, lidar, camera, imu_lidar, lidar_camera })
    }
}

impl Rig {
    /// True `T_world_lidar` at LiDAR-clock time `t`.
    pub fn lidar_pose(&self, t: f64) -> SE3 {
        self.motion.pose(t).compose(&self.imu_lidar)
    }

    /// True `T_world_camera` at LiDAR-clock time `t`.
    pub fn camera_pose(&self, t: f64) -> SE3 {
        self.lidar_pose(t).compose(&self.lidar_camera)
    }
}

/// One visual-odometry map segment of the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleSegment {
    /// Start, camera clock (recording stamps), seconds.
    pub start_s: f64,
    /// End, camera clock, seconds.
    pub end_s: f64,
    /// Camera units per metre (1 for a metric camera trajectory).
    pub scale: f64,
    /// Which VO map (0 first; a relocalization starts a new one).
    pub map_index: usize,
}

/// The ground truth of a simulated recording (`truth.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulationTruth {
    /// What made the file.
    pub generator: String,
    /// The simulation's description.
    pub description: Option<String>,
    /// The seed.
    pub seed: u64,
    /// `T_lidar_camera`.
    #[serde(rename = "T_lidar_camera")]
    pub lidar_camera: QuaternionPose,
    /// `T_imu_lidar`.
    #[serde(rename = "T_imu_lidar")]
    pub imu_lidar: QuaternionPose,
    /// `t_lidar = t_camera + time_offset_s`.
    pub time_offset_s: f64,
    /// Whether the camera trajectory is metric (scale 1).
    pub camera_metric: bool,
    /// The camera scale per VO map segment.
    pub camera_scale: Vec<ScaleSegment>,
    /// Recording start (LiDAR clock), seconds.
    pub start_s: f64,
    /// Recording end (LiDAR clock), seconds.
    pub end_s: f64,
    /// Gyroscope bias at the start, rad/s.
    pub gyro_bias_start: [f64; 3],
    /// Accelerometer bias at the start, m/s².
    pub accel_bias_start: [f64; 3],
    /// Distance the rig travelled, metres.
    pub distance_m: f64,
    /// Topics of the recording and what they carry.
    pub topics: Vec<TopicTruth>,
    /// Files next to `truth.json` and what they hold.
    pub files: Vec<TopicTruth>,
    /// The board session after the motion (`[board]`), when simulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<super::board_recording::BoardTruth>,
}

/// A topic (or file) of a recording and what it carries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TopicTruth {
    /// The topic name (or file name).
    pub name: String,
    /// Message type (or file format).
    pub kind: String,
    /// Number of messages (or poses).
    pub count: usize,
    /// What it is.
    pub what: String,
}
