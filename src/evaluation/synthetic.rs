//! Realistic synthetic LiDAR and camera trajectories with a known extrinsic, scale and time
//! offset, for the evaluation suite and the tests.
//!
//! # Model
//!
//! The rig body follows `T_w_l(t)` (the LiDAR pose): a handheld walk (1.2 m/s around a loop of
//! radius 10 m with vertical sway, roll / pitch ±12° and head turns), a ground robot (the
//! same path, yaw only, constant height) or a car ([`road_course_pose`]: straights of 150 m
//! joined by 90° turns of radius 15 m, at a constant speed, with the slight pitch and roll of
//! a road). The LiDAR odometry samples it at `lidar_rate_hz`
//! with per-pose noise (right perturbation, `σ_r` rad, `σ_t` m). The camera
//! `T_w_c(t) = T_w_l(t) X` is seen by visual odometry on its own clock `τ = t − δ`
//! (`t_lidar = t_camera + δ`) at `camera_rate_hz`, in the world of its first pose
//! `c0 = T_w_c(τ₀ + δ)`, with translations multiplied by the scale `s` (camera units per metre;
//! optionally drifting linearly by `scale_drift` over the recording) and per-pose noise.
//!
//! VO failures can be injected: a frozen stretch (the pose stops updating), a gap (no poses)
//! and a relocalization into a new map (from then on the poses are expressed in a new,
//! arbitrary world with a new scale).

use nalgebra::{Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{SE3, SO3};
use rigcal_io::Trajectory;

/// A VO failure to inject (times on the camera clock, seconds from the start).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VoFailure {
    /// The pose stays at its value at `start` until `end`.
    Frozen {
        /// Start.
        start: f64,
        /// End.
        end: f64,
    },
    /// No poses between `start` and `end`.
    Gap {
        /// Start.
        start: f64,
        /// End.
        end: f64,
    },
    /// From `at` on, poses are in a new map (world moved by a random transform) with `scale`.
    Relocalization {
        /// When.
        at: f64,
        /// The new map's scale.
        scale: f64,
    },
}

/// A synthetic recording's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Random seed.
    pub seed: u64,
    /// Ground robot (yaw only, constant height) instead of handheld.
    pub planar: bool,
    /// Duration, seconds.
    pub duration_s: f64,
    /// LiDAR odometry rate.
    pub lidar_rate_hz: f64,
    /// Camera rate.
    pub camera_rate_hz: f64,
    /// True `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// True time offset `δ`, seconds.
    pub time_offset_s: f64,
    /// True scale at the start (camera units per metre); 1 for a metric camera.
    pub scale: f64,
    /// Relative scale change over the recording (0.02: the scale ends 2 % larger).
    pub scale_drift: f64,
    /// LiDAR pose noise: rotation (rad), translation (m).
    pub lidar_noise: (f64, f64),
    /// Camera pose noise: rotation (rad), translation (m, before scaling).
    pub camera_noise: (f64, f64),
    /// Angular excitation factor (1: the handheld default; 0.1: low excitation).
    pub excitation: f64,
    /// `Some(v)`: a car on the road course at `v` m/s instead of the handheld loop
    /// ([`road_course_pose`]).
    pub vehicle_speed_mps: Option<f64>,
    /// VO failures.
    pub failures: Vec<VoFailure>,
}

/// A typical camera-LiDAR extrinsic: camera looking forward (optical z along the LiDAR x),
/// mounted 8–12 cm away.
pub fn typical_extrinsic() -> SE3 {
    SE3::new(SO3::exp(&Vector3::new(-1.2, 0.1, -1.5)), Vector3::new(0.08, -0.12, 0.05))
}

impl Scenario {
    /// A 90 s handheld recording: LiDAR 10 Hz, camera 30 Hz, realistic noise (0.5 mrad / 2 mm
    /// LiDAR, 1 mrad / 3 mm camera), metric camera, no offset.
    pub fn handheld(seed: u64) -> Self {
        Self {
            seed,
            planar: false,
            duration_s: 90.0,
            lidar_rate_hz: 10.0,
            camera_rate_hz: 30.0,
            extrinsic: typical_extrinsic(),
            time_offset_s: 0.0,
            scale: 1.0,
            scale_drift: 0.0,
            lidar_noise: (0.0005, 0.002),
            camera_noise: (0.001, 0.003),
            excitation: 1.0,
            vehicle_speed_mps: None,
            failures: Vec::new(),
        }
    }

    /// A 60 s drive at 15 m/s on the road course ([`road_course_pose`]): LiDAR 10 Hz, camera
    /// 30 Hz with a monocular scale of 0.5, a roof-rack lever arm of ~0.6 m, the handheld's
    /// noise.
    pub fn vehicle(seed: u64) -> Self {
        Self {
            duration_s: 60.0,
            scale: 0.5,
            extrinsic: SE3::new(SO3::exp(&Vector3::new(-1.2, 0.1, -1.5)), Vector3::new(0.45, -0.3, 0.25)),
            vehicle_speed_mps: Some(15.0),
            ..Self::handheld(seed)
        }
    }

    /// The body (LiDAR) pose at time `t`.
    pub fn body_pose(&self, t: f64) -> SE3 {
        if let Some(v) = self.vehicle_speed_mps {
            return road_course_pose(v * t);
        }
        let w = 1.2 / 10.0;
        let e = self.excitation;
        let p = Vector3::new(
            10.0 * (w * t).cos(),
            10.0 * (w * t).sin(),
            if self.planar { 0.0 } else { 0.05 * e * (1.8 * t).sin() },
        );
        let yaw = w * t + std::f64::consts::FRAC_PI_2 + 0.4 * e * (0.37 * t).sin();
        let r = if self.planar {
            SO3::exp(&Vector3::new(0.0, 0.0, yaw))
        } else {
            SO3::exp(&Vector3::new(0.0, 0.0, yaw)).compose(&SO3::exp(&Vector3::new(
                0.21 * e * (0.9 * t).sin(),
                0.18 * e * (1.3 * t + 1.0).sin(),
                0.0,
            )))
        };
        SE3::new(r, p)
    }

    /// The LiDAR and camera trajectories.
    pub fn generate(&self) -> (Trajectory, Trajectory) {
        let mut rng = StdRng::seed_from_u64(self.seed);
        let n_l = (self.duration_s * self.lidar_rate_hz) as usize;
        let lidar = Trajectory {
            stamps: (0..n_l).map(|k| k as f64 / self.lidar_rate_hz).collect(),
            poses: (0..n_l)
                .map(|k| {
                    noisy(
                        &mut rng,
                        self.body_pose(k as f64 / self.lidar_rate_hz),
                        self.lidar_noise.0,
                        self.lidar_noise.1,
                    )
                })
                .collect(),
            ..Trajectory::default()
        };
        // Camera clock: starts 0.5 s in and ends 0.5 s early (room for the offset).
        let tau0 = 0.5;
        let n_c = ((self.duration_s - 1.0) * self.camera_rate_hz) as usize;
        let c0 = self.body_pose(tau0 + self.time_offset_s).compose(&self.extrinsic);
        let mut map = SE3::identity();
        let mut scale_base = self.scale;
        let mut stamps = Vec::with_capacity(n_c);
        let mut poses: Vec<SE3> = Vec::with_capacity(n_c);
        let mut frozen: Option<SE3> = None;
        for k in 0..n_c {
            let tau = tau0 + k as f64 / self.camera_rate_hz;
            let rel = tau - tau0;
            if self.failures.iter().any(|f| matches!(f, VoFailure::Gap { start, end } if rel >= *start && rel < *end)) {
                continue;
            }
            for f in &self.failures {
                if let VoFailure::Relocalization { at, scale } = f {
                    let prev = (k as f64 - 1.0) / self.camera_rate_hz;
                    if rel >= *at && prev < *at {
                        map = SE3::exp(&Vector6::new(0.3, -0.2, 0.9, 1.5, -0.7, 0.4));
                        scale_base = *scale;
                    }
                }
            }
            let s = scale_base * (1.0 + self.scale_drift * rel / self.duration_s);
            let m = c0.inverse().compose(&self.body_pose(tau + self.time_offset_s)).compose(&self.extrinsic);
            let m = noisy(&mut rng, m, self.camera_noise.0, self.camera_noise.1);
            let pose = map.compose(&SE3::new(m.rotation, m.translation * s));
            let in_frozen = self
                .failures
                .iter()
                .any(|f| matches!(f, VoFailure::Frozen { start, end } if rel >= *start && rel < *end));
            let pose = if in_frozen {
                *frozen.get_or_insert(poses.last().copied().unwrap_or(pose))
            } else {
                frozen = None;
                pose
            };
            stamps.push(tau);
            poses.push(pose);
        }
        (lidar, Trajectory { stamps, poses, ..Trajectory::default() })
    }
}

/// The pose of a car after `distance` metres on a road course: straights of 150 m joined by 90°
/// left turns of radius 15 m (x forward, z up), with the road's slight pitch (±1°, over 40 m)
/// and roll (±0.6°, over 55 m) and a 0.2 m rise and fall over 120 m.
pub fn road_course_pose(distance: f64) -> SE3 {
    const STRAIGHT: f64 = 150.0;
    const RADIUS: f64 = 15.0;
    let turn = std::f64::consts::FRAC_PI_2 * RADIUS;
    let (mut yaw, mut p) = (0.0f64, Vector3::zeros());
    let mut left = distance.max(0.0);
    while left > 0.0 {
        let dir = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        if left <= STRAIGHT {
            p += dir * left;
            break;
        }
        p += dir * STRAIGHT;
        left -= STRAIGHT;
        let centre = p + Vector3::new(-yaw.sin(), yaw.cos(), 0.0) * RADIUS;
        yaw += left.min(turn) / RADIUS;
        p = centre + Vector3::new(yaw.sin(), -yaw.cos(), 0.0) * RADIUS;
        left -= turn;
    }
    let tau = std::f64::consts::TAU;
    p.z = 0.2 * (tau * distance / 120.0).sin();
    let pitch = 1f64.to_radians() * (tau * distance / 40.0).sin();
    let roll = 0.6f64.to_radians() * (tau * distance / 55.0).sin();
    let r = SO3::exp(&Vector3::new(0.0, 0.0, yaw))
        .compose(&SO3::exp(&Vector3::new(0.0, pitch, 0.0)))
        .compose(&SO3::exp(&Vector3::new(roll, 0.0, 0.0)));
    SE3::new(r, p)
}

/// A standard normal sample (Box-Muller).
pub fn gauss(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0f64 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// `p · Exp(n)` with `n ~ N(0, diag(σ_r² I, σ_t² I))`.
pub fn noisy(rng: &mut StdRng, p: SE3, sigma_r: f64, sigma_t: f64) -> SE3 {
    if sigma_r == 0.0 && sigma_t == 0.0 {
        return p;
    }
    let n = Vector6::from_fn(|i, _| gauss(rng) * if i < 3 { sigma_r } else { sigma_t });
    p.compose(&SE3::exp(&n))
}
