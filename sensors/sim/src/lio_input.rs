//! LIO input straight from the rig simulator (no bag in between): the LiDAR frames with
//! per-point times, the IMU stream, the true `T_world_lidar` at the frames' reference times and
//! the rig they come from (its extrinsic, IMU noise, scan period and true initial state give the
//! odometry's options and start). For tests and benchmarks.
//!
//! Frame `k` starts at `t_s = k T` (`T` the LiDAR period) and its state is at `t_e = t_s + T`;
//! the IMU runs over `[0, duration]` on the same clock (the simulator's LiDAR / IMU clock, s).
//! The initial state is the true IMU state at `t = 0` with zero biases (the simulator draws
//! unknown biases), and a covariance from the simulator's bias spreads.

use crate::camera::CameraConfig;
use crate::imu::simulate_imu;
use crate::imu::ImuConfig;
use crate::lidar::LidarConfig;
use crate::motion::MotionConfig;
use crate::rig::{ExtrinsicsConfig, RecordConfig, Rig, SimulationConfig};
use crate::scene::SceneConfig;
use crate::visual_odometry::VoConfig;
use crate::SimulationError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigcal_engine::SE3;
use rigcal_io::scan::LidarFrame;
use rigcal_io::ImuSample;

/// A simulated LIO recording (see the module documentation).
pub struct SimulatedLioInput {
    /// The rig it was simulated with.
    pub rig: Rig,
    /// The LiDAR frames, in order.
    pub frames: Vec<LidarFrame>,
    /// The IMU samples over the whole recording.
    pub imu: Vec<ImuSample>,
    /// True `T_world_lidar` at each frame's reference time `t_e`.
    pub truth: Vec<SE3>,
    /// The frames' reference times `t_e`, s.
    pub truth_stamps: Vec<f64>,
}

/// The simulator's default rig (`configs/simulate_garage_handheld.toml`'s settings: handheld
/// walk, Livox-Horizon-like LiDAR with 24,000 points per frame at 10 Hz, 200 Hz IMU) in `scene`
/// with `lidar`, `duration_s` long; its LiDAR odometry stream is ideal (metric, no drift), so
/// the config can also be recorded with [`crate::recording::simulate_recording`].
pub fn default_config(scene: SceneConfig, lidar: LidarConfig, duration_s: f64, seed: u64) -> SimulationConfig {
    SimulationConfig {
        description: Some("LIO benchmark recording".into()),
        seed,
        duration_s,
        scene,
        motion: MotionConfig::default(),
        lidar,
        imu: ImuConfig::default(),
        camera: CameraConfig::default(),
        visual_odometry: VoConfig::default(),
        lidar_odometry: VoConfig::ideal_metric(10.0),
        extrinsics: ExtrinsicsConfig::default(),
        record: RecordConfig::default(),
        board: None,
    }
}

/// Simulates `config` (its scene, motion, LiDAR and IMU; `duration_s` long) for the LIO.
pub fn simulate_lio_input(config: &SimulationConfig) -> Result<SimulatedLioInput, SimulationError> {
    let rig = config.build()?;
    let duration = config.duration_s;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(1);
    let imu = simulate_imu(&rig.motion, &config.imu, 0.0, duration, &mut rng)?.samples;
    let period = rig.lidar.frame_period_s();
    let n_frames = ((duration / period) + 1e-9).floor() as u64;
    let n_frames = n_frames.saturating_sub(1);
    let lidar_pose = |t: f64| rig.lidar_pose(t);
    let mut frames = Vec::with_capacity(n_frames as usize);
    let (mut truth, mut truth_stamps) = (Vec::new(), Vec::new());
    for k in 0..n_frames {
        let t_s = k as f64 * period;
        let mut r = ChaCha8Rng::seed_from_u64(config.seed);
        r.set_stream((1 << 32) + k);
        frames.push(rig.lidar.scan(&rig.scene, k, t_s, &lidar_pose, &mut r));
        truth.push(rig.lidar_pose(t_s + period));
        truth_stamps.push(t_s + period);
    }
    Ok(SimulatedLioInput { rig, frames, imu, truth, truth_stamps })
}
