//! The camera's visual odometry (VO): its trajectory `T_map_camera` with drift, scale, jitter,
//! tracking losses, frozen stretches and relocalizations into new maps.
//!
//! # Clocks, frames and units
//!
//! The truth `T_world_camera(t)` is given on the LiDAR clock `t`; the VO runs on the camera clock
//! `τ = t - δ` (`t_lidar = t_camera + δ`, `δ` = `time_offset_s`). Frames are at the multiples of
//! the period on the camera clock, `τ_k = k / rate`, for which `τ_k + δ ∈ [t0, t1]`. All event
//! times in [`VoConfig`] (`tracking_losses`, `frozen`, `relocalizations`) and the output stamps
//! and [`VoSegment`]s are on the camera clock. Poses are `T_map_camera` (camera optical frame)
//! with translations in camera units: `t_camera = s · t_metric`, `s` = camera units per metre
//! (`scale`; 1 for a metric, stereo or RGB-D, VO).
//!
//! # Drift: a random walk in the relative motion
//!
//! With the true relative motion `Δ_k = T_wc(τ_{k-1})⁻¹ T_wc(τ_k)` (metric), its travelled distance
//! `d_k = |t(Δ_k)|` and the frame period `Δτ`, the VO integrates noisy, scaled increments:
//!
//! ```text
//! Δ̃_k = Δ_k · Exp([ε_r; ε_t]),  ε_r ~ N(0, (σ_rm² d_k + σ_rs² Δτ) I),  ε_t ~ N(0, (σ_tm² d_k + σ_ts² Δτ) I)
//! V_k = V_{k-1} · (R(Δ̃_k), s(τ_k) · t(Δ̃_k))                    (the tracked pose, camera units)
//! output_k = V_k · Exp([j_r; s(τ_k) j_t]),  j_r ~ N(0, σ_jr² I), j_t ~ N(0, σ_jt² I)   (white jitter)
//! ```
//!
//! `σ_rm` = `rotation_drift_per_sqrt_m` (rad/√m), `σ_tm` = `translation_drift_per_sqrt_m`
//! (m/√m), `σ_rs`, `σ_ts` the per-√s densities. Errors accumulate with distance (and time), and
//! successive poses are correlated as a real VO's are; the jitter does not accumulate. On a
//! straight walk of length `D` in time `T` (constant camera orientation), the end-point error
//! has `E|e|² = 3(σ_tm² D + σ_ts² T) + ⅔(σ_rm² D³ + σ_rs² T D²) + 6σ_jt²` (metres²; the rotation
//! errors about the two axes across the motion swing the rest of the path), see
//! [`VoConfig::expected_translation_drift_m`]. The defaults (`σ_rm = 1e-3`, `σ_tm = 1e-2`,
//! `σ_rs = 5e-5`, `σ_ts = 2e-4`) give about 0.8 % of the distance after 100 m and a heading
//! drift of about 0.6° per 100 m (RMS), the order of ORB-SLAM-class VO on KITTI-style metrics.
//!
//! # Scale
//!
//! `s(τ) = s_m (1 + scale_drift_per_min)^((τ - τ_m)/60)` in map `m`, started at its first frame
//! `τ_m` with scale `s_m` (`scale` for the first map, `new_scale` after a relocalization). The
//! scale multiplies the increments, so a drifting scale bends the trajectory as in monocular VO.
//!
//! # Maps, losses, frozen stretches
//!
//! * The first map's frame is the first camera pose (the first output is the identity up to
//!   jitter).
//! * A tracking loss `[start_s, start_s + duration_s)` outputs no poses; the tracked pose keeps
//!   integrating the (drifting) motion, and at the first frame after it the VO relocalizes
//!   against its old map with a small jump `V ← V · Exp([σ_lr n_r; s σ_lt n_t])`
//!   (`loss_jump_rotation_rad`, `loss_jump_translation_m`); a new [`VoSegment`] starts with
//!   the same `map_index`.
//! * A frozen stretch outputs the last pose again at every frame (a stuck tracker); afterwards
//!   the output resumes from the tracked pose (a jump back). It does not split segments.
//! * A relocalization at `at_s` starts a new map at the first frame `τ ≥ at_s`: the tracked pose
//!   is reset to a random transform (rotation angle uniform in `[0, π)` about a uniform axis,
//!   translation `N(0, (relocalization_offset_m · new_scale)² I)`), the scale to `new_scale`.

use nalgebra::{Vector3, Vector6};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rigcal_engine::{SE3, SO3};
use serde::{Deserialize, Serialize};

use super::SimulationError;
use rigcal_io::Trajectory;

/// Dotted path of the VO settings in the simulation config.
const FIELD: &str = "vo";

/// Slack for comparing stamps with event times, seconds.
const EPS: f64 = 1e-9;

/// A time interval on the camera clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoInterval {
    /// Start, camera clock, seconds.
    pub start_s: f64,
    /// Length, seconds (> 0).
    pub duration_s: f64,
}

impl VoInterval {
    fn contains(&self, tau: f64) -> bool {
        tau >= self.start_s - EPS && tau < self.start_s + self.duration_s - EPS
    }
}

/// A relocalization into a new map.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoRelocalization {
    /// When, camera clock, seconds.
    pub at_s: f64,
    /// Scale of the new map, camera units per metre (1 for a metric VO).
    pub new_scale: f64,
}

/// VO settings (see the module doc for the model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoConfig {
    /// Frame rate, Hz (default 20).
    pub rate_hz: f64,
    /// Metric VO (stereo / RGB-D): `scale` must be 1 and does not drift (default false:
    /// monocular, unknown scale).
    pub metric: bool,
    /// Scale of the first map, camera units per metre (default 0.37).
    pub scale: f64,
    /// Relative scale change per minute (default 0.01; must be 0 for a metric VO).
    pub scale_drift_per_min: f64,
    /// Rotation random walk per √metre travelled, rad/√m (default 1e-3).
    pub rotation_drift_per_sqrt_m: f64,
    /// Translation random walk per √metre travelled, m/√m (default 1e-2).
    pub translation_drift_per_sqrt_m: f64,
    /// Rotation random walk per √second, rad/√s (default 5e-5).
    pub rotation_drift_per_sqrt_s: f64,
    /// Translation random walk per √second, m/√s (default 2e-4).
    pub translation_drift_per_sqrt_s: f64,
    /// White per-pose rotation jitter σ, rad (default 5e-4).
    pub jitter_rotation_rad: f64,
    /// White per-pose translation jitter σ, metres before scaling (default 2e-3).
    pub jitter_translation_m: f64,
    /// Rotation jump σ when tracking resumes after a loss, rad (default 2e-3).
    pub loss_jump_rotation_rad: f64,
    /// Translation jump σ when tracking resumes after a loss, metres (default 1e-2).
    pub loss_jump_translation_m: f64,
    /// Translation σ of a new map's origin after a relocalization, metres (default 2).
    pub relocalization_offset_m: f64,
    /// Stretches without poses, after which tracking resumes in the same map.
    pub tracking_losses: Vec<VoInterval>,
    /// Stretches where the VO repeats its last pose.
    pub frozen: Vec<VoInterval>,
    /// Relocalizations into new maps.
    pub relocalizations: Vec<VoRelocalization>,
    /// Time offset `δ`, seconds: `t_lidar = t_camera + δ` (default 0).
    pub time_offset_s: f64,
}

impl Default for VoConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            metric: false,
            scale: 0.37,
            scale_drift_per_min: 0.01,
            rotation_drift_per_sqrt_m: 1e-3,
            translation_drift_per_sqrt_m: 1e-2,
            rotation_drift_per_sqrt_s: 5e-5,
            translation_drift_per_sqrt_s: 2e-4,
            jitter_rotation_rad: 5e-4,
            jitter_translation_m: 2e-3,
            loss_jump_rotation_rad: 2e-3,
            loss_jump_translation_m: 1e-2,
            relocalization_offset_m: 2.0,
            tracking_losses: Vec::new(),
            frozen: Vec::new(),
            relocalizations: Vec::new(),
            time_offset_s: 0.0,
        }
    }
}

impl VoConfig {
    /// A perfect metric VO at `rate_hz`: scale 1, no drift, jitter, jumps or events.
    pub fn ideal_metric(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            metric: true,
            scale: 1.0,
            scale_drift_per_min: 0.0,
            rotation_drift_per_sqrt_m: 0.0,
            translation_drift_per_sqrt_m: 0.0,
            rotation_drift_per_sqrt_s: 0.0,
            translation_drift_per_sqrt_s: 0.0,
            jitter_rotation_rad: 0.0,
            jitter_translation_m: 0.0,
            loss_jump_rotation_rad: 0.0,
            loss_jump_translation_m: 0.0,
            ..Self::default()
        }
    }

    /// RMS end-point translation error (metres, before scaling) of a straight walk of
    /// `distance_m` in `duration_s` with a constant camera orientation:
    /// `√(3(σ_tm² D + σ_ts² T) + ⅔(σ_rm² D³ + σ_rs² T D²) + 6σ_jt²)`.
    pub fn expected_translation_drift_m(&self, distance_m: f64, duration_s: f64) -> f64 {
        let (d, t) = (distance_m, duration_s);
        let (rm, rs) = (self.rotation_drift_per_sqrt_m, self.rotation_drift_per_sqrt_s);
        let (tm, ts) = (self.translation_drift_per_sqrt_m, self.translation_drift_per_sqrt_s);
        let jt = self.jitter_translation_m;
        (3.0 * (tm * tm * d + ts * ts * t) + 2.0 / 3.0 * (rm * rm * d * d * d + rs * rs * t * d * d) + 6.0 * jt * jt)
            .sqrt()
    }

    /// Checks the settings that do not depend on the time range; errors name the field
    /// (`vo.rate_hz`).
    pub fn validate(&self) -> Result<(), SimulationError> {
        let field = |name: &str| format!("{FIELD}.{name}");
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(SimulationError::config(field("rate_hz"), "a rate in (0, 1000] Hz", self.rate_hz));
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(SimulationError::config(field("scale"), "a positive, finite scale", self.scale));
        }
        if self.metric && self.scale != 1.0 {
            return Err(SimulationError::config(field("scale"), "1 for a metric VO", self.scale));
        }
        let d = self.scale_drift_per_min;
        if !(d.is_finite() && d.abs() <= 0.5) {
            return Err(SimulationError::config(field("scale_drift_per_min"), "a relative drift in [-0.5, 0.5]", d));
        }
        if self.metric && d != 0.0 {
            return Err(SimulationError::config(field("scale_drift_per_min"), "0 for a metric VO", d));
        }
        for (name, x) in [
            ("rotation_drift_per_sqrt_m", self.rotation_drift_per_sqrt_m),
            ("translation_drift_per_sqrt_m", self.translation_drift_per_sqrt_m),
            ("rotation_drift_per_sqrt_s", self.rotation_drift_per_sqrt_s),
            ("translation_drift_per_sqrt_s", self.translation_drift_per_sqrt_s),
            ("jitter_rotation_rad", self.jitter_rotation_rad),
            ("jitter_translation_m", self.jitter_translation_m),
            ("loss_jump_rotation_rad", self.loss_jump_rotation_rad),
            ("loss_jump_translation_m", self.loss_jump_translation_m),
            ("relocalization_offset_m", self.relocalization_offset_m),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(SimulationError::config(field(name), "a finite value ≥ 0", x));
            }
        }
        if !(self.time_offset_s.is_finite() && self.time_offset_s.abs() <= 10.0) {
            return Err(SimulationError::config(
                field("time_offset_s"),
                "an offset in [-10, 10] s",
                self.time_offset_s,
            ));
        }
        for (i, r) in self.relocalizations.iter().enumerate() {
            let name = field(&format!("relocalizations[{i}].new_scale"));
            if !(r.new_scale.is_finite() && r.new_scale > 0.0) {
                return Err(SimulationError::config(name, "a positive, finite scale", r.new_scale));
            }
            if self.metric && r.new_scale != 1.0 {
                return Err(SimulationError::config(name, "1 for a metric VO", r.new_scale));
            }
        }
        Ok(())
    }

    /// Checks the event times against the camera-clock range `[tau0, tau1]`.
    fn validate_events(&self, tau0: f64, tau1: f64) -> Result<(), SimulationError> {
        for (list, intervals) in [("tracking_losses", &self.tracking_losses), ("frozen", &self.frozen)] {
            for (i, iv) in intervals.iter().enumerate() {
                let name = |f: &str| format!("{FIELD}.{list}[{i}].{f}");
                if !(iv.duration_s.is_finite() && iv.duration_s > 0.0) {
                    return Err(SimulationError::config(name("duration_s"), "a positive duration", iv.duration_s));
                }
                if !(iv.start_s.is_finite() && iv.start_s >= tau0 - EPS && iv.start_s + iv.duration_s <= tau1 + EPS) {
                    return Err(SimulationError::config(
                        name("start_s"),
                        format!("an interval inside the recording [{tau0}, {tau1}] s (camera clock)"),
                        format!("[{}, {}]", iv.start_s, iv.start_s + iv.duration_s),
                    ));
                }
                for (j, other) in intervals.iter().enumerate().take(i) {
                    if iv.start_s < other.start_s + other.duration_s && other.start_s < iv.start_s + iv.duration_s {
                        return Err(SimulationError::config(
                            name("start_s"),
                            format!("an interval not overlapping {list}[{j}]"),
                            iv.start_s,
                        ));
                    }
                }
            }
        }
        for (i, r) in self.relocalizations.iter().enumerate() {
            if !(r.at_s.is_finite() && r.at_s > tau0 && r.at_s <= tau1) {
                return Err(SimulationError::config(
                    format!("{FIELD}.relocalizations[{i}].at_s"),
                    format!("a time inside the recording ({tau0}, {tau1}] s (camera clock)"),
                    r.at_s,
                ));
            }
        }
        Ok(())
    }
}

/// A stretch of continuous tracking in one map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VoSegment {
    /// Stamp of the first pose, camera clock, seconds.
    pub start_s: f64,
    /// Stamp of the last pose, camera clock, seconds.
    pub end_s: f64,
    /// Scale at the first pose, camera units per metre.
    pub scale: f64,
    /// Scale at the last pose (differs from `scale` by the scale drift).
    pub end_scale: f64,
    /// Which map the poses are in (0 first; +1 at each relocalization).
    pub map_index: usize,
}

/// The simulated VO output.
#[derive(Clone, Debug, PartialEq)]
pub struct VoSimulation {
    /// `T_map_camera` in camera units, stamps on the camera clock, frame `vo_map`, child
    /// `camera`.
    pub trajectory: Trajectory,
    /// The tracked stretches in time order (split at tracking losses and relocalizations).
    pub segments: Vec<VoSegment>,
}

/// Simulates the VO of a camera whose true pose is `camera_pose_at(t) = T_world_camera` (LiDAR
/// clock) over `t ∈ [t0, t1]` (see the module doc). Errors name the setting (`vo.rate_hz`,
/// `vo.tracking_losses[0].start_s`, …).
pub fn simulate_vo(
    camera_pose_at: &dyn Fn(f64) -> SE3,
    t0: f64,
    t1: f64,
    config: &VoConfig,
    rng: &mut ChaCha8Rng,
) -> Result<VoSimulation, SimulationError> {
    config.validate()?;
    if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
        return Err(SimulationError::config("vo.t1", format!("an end time after t0 = {t0} s"), t1));
    }
    let offset = config.time_offset_s;
    let (tau0, tau1) = (t0 - offset, t1 - offset);
    config.validate_events(tau0, tau1)?;
    let rate = config.rate_hz;
    let k0 = (tau0 * rate - EPS).ceil() as i64;
    let k1 = (tau1 * rate + EPS).floor() as i64;
    if k1 <= k0 || k1 - k0 > 100_000_000 {
        return Err(SimulationError::config(
            "vo.rate_hz",
            format!("between 2 and 1e8 frames in [{t0}, {t1}] s"),
            format!("{rate} Hz ({} frames)", k1 - k0 + 1),
        ));
    }
    let mut relocalizations = config.relocalizations.clone();
    relocalizations.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));

    let dt = 1.0 / rate;
    let growth = 1.0 + config.scale_drift_per_min;
    let (rm2, rs2) = (config.rotation_drift_per_sqrt_m.powi(2), config.rotation_drift_per_sqrt_s.powi(2));
    let (tm2, ts2) = (config.translation_drift_per_sqrt_m.powi(2), config.translation_drift_per_sqrt_s.powi(2));

    let mut map_index = 0usize;
    let mut map_scale = config.scale;
    let mut map_start = k0 as f64 / rate;
    let mut tracked = SE3::identity();
    let mut previous_truth: Option<SE3> = None;
    let mut next_relocalization = 0usize;
    let mut epoch = 0usize;
    let mut lost = false;
    let mut last_key: Option<(usize, usize)> = None;
    let mut stamps = Vec::new();
    let mut poses: Vec<SE3> = Vec::new();
    let mut segments: Vec<VoSegment> = Vec::new();

    for k in k0..=k1 {
        let tau = k as f64 / rate;
        let truth = camera_pose_at(tau + offset);
        let q = truth.rotation.quaternion();
        if !(truth.translation.iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite())) {
            return Err(SimulationError::config(
                "vo.camera_pose_at",
                "finite camera poses",
                format!("a non-finite pose at t = {} s", tau + offset),
            ));
        }
        let scale_at = |map_scale: f64, map_start: f64| map_scale * growth.powf((tau - map_start) / 60.0);
        if let Some(prev) = previous_truth {
            let delta = prev.between(&truth);
            let distance = delta.translation.norm();
            let sr = (rm2 * distance + rs2 * dt).sqrt();
            let st = (tm2 * distance + ts2 * dt).sqrt();
            let step = delta.compose(&SE3::exp(&tangent(rng, sr, st)));
            tracked = tracked.compose(&SE3::new(step.rotation, step.translation * scale_at(map_scale, map_start)));
        }
        previous_truth = Some(truth);

        while next_relocalization < relocalizations.len() && relocalizations[next_relocalization].at_s <= tau + EPS {
            map_index += 1;
            map_scale = relocalizations[next_relocalization].new_scale;
            map_start = tau;
            next_relocalization += 1;
            tracked = random_map_origin(rng, config.relocalization_offset_m * map_scale);
        }
        let scale = scale_at(map_scale, map_start);

        if config.tracking_losses.iter().any(|l| l.contains(tau)) {
            lost = true;
            continue;
        }
        if lost {
            lost = false;
            epoch += 1;
            // Relocalized against the same map: a small jump (a new map needs none).
            if last_key.is_some_and(|(m, _)| m == map_index) {
                let jump = tangent(rng, config.loss_jump_rotation_rad, config.loss_jump_translation_m * scale);
                tracked = tracked.compose(&SE3::exp(&jump));
            }
        }
        let key = (map_index, epoch);
        let jitter = tangent(rng, config.jitter_rotation_rad, config.jitter_translation_m * scale);
        let pose = match poses.last() {
            Some(last) if last_key == Some(key) && config.frozen.iter().any(|f| f.contains(tau)) => *last,
            _ => tracked.compose(&SE3::exp(&jitter)),
        };
        if last_key != Some(key) {
            segments.push(VoSegment { start_s: tau, end_s: tau, scale, end_scale: scale, map_index });
            last_key = Some(key);
        }
        if let Some(segment) = segments.last_mut() {
            segment.end_s = tau;
            segment.end_scale = scale;
        }
        stamps.push(tau);
        poses.push(pose);
    }
    if poses.len() < 2 {
        return Err(SimulationError::config(
            "vo.tracking_losses",
            "losses that leave at least 2 tracked frames",
            format!("{} tracked frames", poses.len()),
        ));
    }
    Ok(VoSimulation {
        trajectory: Trajectory {
            stamps,
            poses,
            covariances: None,
            frame_id: Some("vo_map".to_string()),
            child_frame_id: Some("camera".to_string()),
        },
        segments,
    })
}

/// `[σ_r n_r; σ_t n_t]` with standard normal `n_r`, `n_t` (always six draws).
fn tangent(rng: &mut ChaCha8Rng, sigma_r: f64, sigma_t: f64) -> Vector6<f64> {
    let mut v = Vector6::zeros();
    for i in 0..6 {
        let n: f64 = StandardNormal.sample(rng);
        v[i] = n * if i < 3 { sigma_r } else { sigma_t };
    }
    v
}

/// A random map origin: rotation angle uniform in `[0, π)` about a uniform axis, translation
/// `N(0, σ² I)`.
fn random_map_origin(rng: &mut ChaCha8Rng, sigma_t: f64) -> SE3 {
    let mut axis = Vector3::zeros();
    while axis.norm() < 1e-6 {
        axis = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
    }
    let angle = rng.random_range(0.0..std::f64::consts::PI);
    let translation = Vector3::from_fn(|_, _| {
        let n: f64 = StandardNormal.sample(rng);
        n * sigma_t
    });
    SE3::new(SO3::exp(&(axis.normalize() * angle)), translation)
}
