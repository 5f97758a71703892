//! Trajectory-pair generators for the study, unlike `evaluation::synthetic` (white per-pose
//! noise on a 10 m loop): five motion models, white and random-walk noise families with
//! step-proportional terms, camera stamp jitter, scale drift, relocalizations and gaps; and the
//! Fisher information of this generating model ([`cramer_rao_bound`]).
//!
//! # Motion (the LiDAR / rig frame: x forward, y left, z up; world z up)
//!
//! * `handheld`: a meandering walk (heading a sum of slow sinusoids, not a loop) at
//!   1.2 ± 0.15 m/s, 3 cm lateral sway at the 0.9 Hz step frequency, 2 cm vertical bob at
//!   1.8 Hz, head yaw ±20°, pitch ±7°, roll ±6°;
//! * `vehicle`: a road course of straights (180–300 m) joined by 90° turns (radius 20 m, the
//!   heading eased by a smoothstep), 15–20 m/s on the straights and 6 m/s in the turns
//!   (accelerating over 80 m), roll with the lateral and pitch with the longitudinal
//!   acceleration (0.01 rad per m/s²), a 2 % grade wave and 0.1° road vibration;
//! * `drone`: a 3D figure-eight (Gerono lemniscate 24 × 10 m, ±2 m in height, 20 s period,
//!   ~4 m/s), yaw ±35° with the lap, tilted along its acceleration (thrust `a + g ẑ`);
//! * `slow`: a 0.2 m/s stroll with gentle rotation (±9° yaw, ±5° pitch, ±3° roll);
//! * `planar`: a ground robot at 0.6 ± 0.2 m/s, yaw only, constant height: the extrinsic's
//!   translation along the yaw axis is not observable.
//!
//! Heading-integrated paths are integrated at 200 Hz (midpoint rule) and sampled by cubic
//! Hermite interpolation of the position (with its velocity) and linear interpolation of the
//! heading; the drone is analytic.
//!
//! # Sensors
//!
//! The extrinsic `X = T_lidar_camera` is the forward-looking optical mount (camera z along the
//! LiDAR x) turned by `rotation_deg` about an axis, with a lever arm of `lever_arm_m` along a
//! direction, both from the cell's seed. LiDAR poses `T_i = T_w_l(t_i)` at `lidar_rate_hz`
//! from `t = 0`. Camera exposures at `t_k = 1 + k / camera_rate_hz` (LiDAR clock) up to one
//! second before the end, stamped `τ_k = t_k − δ + j_k` on the camera clock
//! (`t_lidar = t_camera + δ`), `j_k ~ N(0, σ_j²)` redrawn until the stamps increase strictly.
//! The camera pose is `C_k = T_w_l(t_k) X`; in VO segment `m` (a new one after each
//! relocalization, which starts after its gap) the scale is
//! `s_k = s_m (1 + β (τ_k − τ_{m,0}) / D)` (`β` the relative drift over the recording of
//! duration `D`) and `S(s, T) = (R, s t)` scales a pose's translation.
//!
//! # Noise
//!
//! Per frame, `σ_r = rotation + drift_deg_per_m · d` and `σ_t = translation + step_percent/100 · d`
//! for a frame of true step `d` metres (camera translations in camera units: times `s_k`); a
//! random-walk increment over a gap of `n` frames has its per-frame parts times `√n`.
//!
//! * `white`: LiDAR `L_i = T_i Exp(w_i)`; camera `P_k = S(s_k, M_m C_k) Exp(w_k)` with
//!   `M_0 = C_0⁻¹` (the first pose is the VO origin) and `M_m` an arbitrary map for `m ≥ 1`;
//! * `random-walk`: LiDAR `L_0 = T_0`, `L_{i+1} = L_i (T_i⁻¹ T_{i+1}) Exp(n_i)`; camera
//!   `P_{m,0} = S(s_m, M_m C_{m,0})`, `P_{k+1} = P_k S(s_k, C_k⁻¹ C_{k+1}) Exp(n_k)`: the error
//!   of the increments accumulates (drift), the variance of the endpoint grows linearly with the
//!   number of steps;
//!
//! with `w, n ~ N(0, diag(σ_r² I₃, σ_t² I₃))` (`[ω; v]`, right perturbation). The family is one
//! per trajectory (rotation and translation have their own magnitudes), so that the noise terms
//! can be recovered from the measurements one by one, as the bound below needs.
//!
//! # The Cramér–Rao bound of this model
//!
//! Parameters: the extrinsic `X` (right perturbation `[ω; v]`, the error's tangent), the time
//! offset `δ`, per segment the scale `s_m` (monocular), the drift `β_m` (when the cell drifts)
//! and the map `M_m` (white camera only: a random-walk camera's segment origin is its first pose,
//! which then carries no noise term); and as nuisance the body trajectory, represented by the
//! true LiDAR poses `T_i` (right perturbations; `T_0` fixed for a random-walk LiDAR, whose
//! origin it is) with the SE(3) geodesic between them, and, with stamp jitter, the true exposure
//! times `t_k`. The measurements (the two trajectories and the camera stamps) depend on them
//! through independent Gaussian noise terms, each whitened:
//!
//! * LiDAR white: `Log(T_i⁻¹ L_i) / σ_i`; random walk: `Log((T_i⁻¹ T_{i+1})⁻¹ L_i⁻¹ L_{i+1}) / σ_i`;
//! * camera white: `Log(S(s_k, M_m T(t_k) X)⁻¹ P_k) / σ_k`; random walk:
//!   `Log(S(s_k, (T(t_k) X)⁻¹ T(t_{k+1}) X)⁻¹ P_k⁻¹ P_{k+1}) / σ_k` within a segment;
//! * stamps: `(t_k − τ_k − δ) / σ_j` (without jitter `t_k = τ_k + δ` exactly);
//!
//! with `T(t)` the geodesic between the LiDAR poses around `t`. The Fisher information is
//! `JᵀJ` of these residuals at the noise-free measurements (first order in the noise,
//! [`super::metrics`]), their Jacobians by central differences; the LiDAR poses and exposure
//! times are eliminated (banded Schur complement), then the nuisance globals, and the bound on
//! `X` is the inverse. Approximations, stated: the noise σ are known constants (at the truth),
//! so the information the noise level carries about the scale is ignored; the body motion
//! between LiDAR poses is the geodesic (the calibration model's, not the generator's smooth
//! curve); the stamp redraws (strictly increasing) are ignored. The LiDAR noise is included, so
//! the bound is not the optimistic "LiDAR known" one.

use super::grid::{Cell, Failure, FailureKind, Family, MotionKind, NoiseSpec};
use super::metrics::{cramer_rao, CramerRao, FisherError, FisherProblem, Param};
use crate::evaluation::synthetic::gauss;
use nalgebra::{DVector, Matrix3, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{SE3, SO3};
use rigcal_io::Trajectory;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, PI};

/// The truth of a generated pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Truth {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// `δ`, seconds (`t_lidar = t_camera + δ`).
    pub time_offset_s: f64,
    /// Scale of each VO segment at its start (camera units per metre).
    pub scales: Vec<f64>,
    /// Relative scale drift over the recording.
    pub scale_drift: f64,
}

/// A generated LiDAR / camera trajectory pair with its truth.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The LiDAR trajectory `T_world_lidar` (metric).
    pub lidar: Trajectory,
    /// The camera trajectory `T_c0_camera` (camera units).
    pub camera: Trajectory,
    /// The truth.
    pub truth: Truth,
    model: Model,
}

/// What the bound needs besides the measurements.
#[derive(Clone, Debug)]
struct Model {
    lidar_true: Vec<SE3>,
    /// σ (rotation rad, translation m) of LiDAR pose `i` (white) or increment `i → i+1`.
    lidar_sigma: Vec<(f64, f64)>,
    /// True exposure times `t_k` (LiDAR clock).
    camera_times: Vec<f64>,
    camera_segment: Vec<usize>,
    /// σ (rotation rad, translation camera units) of camera pose `k` (white) or increment
    /// `k → k+1` (random walk; unused at a segment's last pose).
    camera_sigma: Vec<(f64, f64)>,
    /// Map `M_m` per segment.
    maps: Vec<SE3>,
    /// First stamp `τ_{m,0}` per segment.
    segment_start: Vec<f64>,
}

/// A rig motion: the LiDAR pose `T_w_l(t)`.
#[derive(Clone, Debug)]
pub struct Motion {
    kind: MotionKind,
    phase: [f64; 8],
    /// Integrated paths: `(t, position, velocity, heading)` at 200 Hz.
    samples: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
    /// Vehicle only: the acceleration along the path and the yaw rate at the samples.
    vehicle: Vec<(f64, f64, f64)>,
}

const DT: f64 = 0.005;

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

fn rz(a: f64) -> SO3 {
    SO3::exp(&Vector3::new(0.0, 0.0, a))
}

/// `Rz(yaw) Ry(pitch) Rx(roll)`.
fn ypr(yaw: f64, pitch: f64, roll: f64) -> SO3 {
    rz(yaw).compose(&SO3::exp(&Vector3::new(0.0, pitch, 0.0))).compose(&SO3::exp(&Vector3::new(roll, 0.0, 0.0)))
}

/// The vehicle course: legs of (straight length, turn sign), repeated.
struct Course {
    legs: Vec<(f64, f64, f64)>,
    turn_len: f64,
}

impl Course {
    const RADIUS: f64 = 20.0;
    const TURN_SPEED: f64 = 6.0;
    const RAMP: f64 = 80.0;

    fn new(rng: &mut StdRng) -> Self {
        let legs = (0..40)
            .map(|_| {
                (
                    rng.random_range(180.0..300.0),
                    if rng.random_range(0.0..1.0) < 0.7 { 1.0 } else { -1.0 },
                    rng.random_range(15.0..20.0),
                )
            })
            .collect();
        Self { legs, turn_len: FRAC_PI_2 * Self::RADIUS }
    }

    /// Heading offset, speed and grade at arc length `s`.
    fn at(&self, s: f64) -> (f64, f64) {
        let mut start = 0.0;
        let mut heading = 0.0;
        for &(len, sign, vmax) in &self.legs {
            if s < start + len {
                let u = s - start;
                let ramp = smoothstep(u / Self::RAMP).min(smoothstep((len - u) / Self::RAMP));
                return (heading, Self::TURN_SPEED + (vmax - Self::TURN_SPEED) * ramp);
            }
            start += len;
            if s < start + self.turn_len {
                let u = (s - start) / self.turn_len;
                return (heading + sign * FRAC_PI_2 * smoothstep(u), Self::TURN_SPEED);
            }
            start += self.turn_len;
            heading += sign * FRAC_PI_2;
        }
        (heading, Self::TURN_SPEED)
    }
}

impl Motion {
    /// The motion of `kind`, its phases (and a vehicle's course) from `seed`, for `duration_s`.
    pub fn new(kind: MotionKind, seed: u64, duration_s: f64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed ^ 0x6d6f_7469_6f6e);
        let phase: [f64; 8] = std::array::from_fn(|_| rng.random_range(0.0..2.0 * PI));
        let mut m = Motion { kind, phase, samples: Vec::new(), vehicle: Vec::new() };
        let n = (duration_s / DT).ceil() as usize + 400;
        let ph = phase;
        match kind {
            MotionKind::Drone => {}
            MotionKind::Vehicle => {
                let course = Course::new(&mut rng);
                let mut s = 0.0;
                let mut p = Vector3::zeros();
                for _ in 0..n {
                    let (h, v) = course.at(s);
                    let (h2, v2) = course.at(s + 0.5 * v * DT);
                    let grade = 0.02 * (2.0 * PI * s / 400.0 + ph[0]).sin();
                    let vel = Vector3::new(h.cos(), h.sin(), grade) * v;
                    let (ha, va) = course.at(s + v * DT);
                    m.vehicle.push(((va - v) / DT, (ha - h) / DT, grade));
                    m.samples.push((p, vel, h));
                    p += Vector3::new(h2.cos(), h2.sin(), 0.02 * (2.0 * PI * (s + 0.5 * v * DT) / 400.0 + ph[0]).sin())
                        * v2
                        * DT;
                    s += v2 * DT;
                }
            }
            MotionKind::Handheld | MotionKind::Slow | MotionKind::Planar => {
                let mut p = Vector3::zeros();
                let heading_speed = |t: f64| -> (f64, f64) {
                    match kind {
                        MotionKind::Handheld => (
                            0.9 * (0.05 * t + ph[0]).sin()
                                + 0.5 * (0.13 * t + ph[1]).sin()
                                + 0.3 * (0.31 * t + ph[2]).sin(),
                            1.2 + 0.15 * (0.4 * t + ph[3]).sin(),
                        ),
                        MotionKind::Slow => (
                            0.4 * (0.03 * t + ph[0]).sin() + 0.2 * (0.07 * t + ph[1]).sin(),
                            0.2 + 0.03 * (0.2 * t + ph[2]).sin(),
                        ),
                        _ => (
                            0.8 * (0.06 * t + ph[0]).sin()
                                + 0.6 * (0.17 * t + ph[1]).sin()
                                + 0.2 * (0.5 * t + ph[2]).sin(),
                            0.6 + 0.2 * (0.2 * t + ph[3]).sin(),
                        ),
                    }
                };
                for k in 0..n {
                    let t = k as f64 * DT;
                    let (h, v) = heading_speed(t);
                    m.samples.push((p, Vector3::new(h.cos(), h.sin(), 0.0) * v, h));
                    let (h2, v2) = heading_speed(t + 0.5 * DT);
                    p += Vector3::new(h2.cos(), h2.sin(), 0.0) * v2 * DT;
                }
            }
        }
        m
    }

    /// The sample interval around `t` and the Hermite-interpolated position and the heading.
    fn path(&self, t: f64) -> (Vector3<f64>, f64, usize, f64) {
        let x = (t / DT).clamp(0.0, (self.samples.len() - 2) as f64);
        let i = (x.floor() as usize).min(self.samples.len() - 2);
        let u = x - i as f64;
        let (p0, v0, h0) = self.samples[i];
        let (p1, v1, h1) = self.samples[i + 1];
        let (u2, u3) = (u * u, u * u * u);
        let p = p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
            + v0 * DT * (u3 - 2.0 * u2 + u)
            + p1 * (-2.0 * u3 + 3.0 * u2)
            + v1 * DT * (u3 - u2);
        (p, h0 + (h1 - h0) * u, i, u)
    }

    /// The LiDAR (rig) pose `T_w_l(t)`.
    pub fn pose(&self, t: f64) -> SE3 {
        let ph = self.phase;
        match self.kind {
            MotionKind::Drone => {
                let w = 2.0 * PI / 20.0;
                let (a, b, c) = (12.0, 10.0, 2.0);
                let p = Vector3::new(
                    a * (w * t).sin(),
                    0.5 * b * (2.0 * w * t).sin(),
                    10.0 + c * (1.5 * w * t + ph[0]).sin(),
                );
                let acc = Vector3::new(
                    -a * w * w * (w * t).sin(),
                    -2.0 * b * w * w * (2.0 * w * t).sin(),
                    -c * 2.25 * w * w * (1.5 * w * t + ph[0]).sin(),
                );
                let yaw = 0.6 * (w * t + ph[1]).sin() + 0.3 * (0.37 * t + ph[2]).sin();
                let zb = (acc + Vector3::new(0.0, 0.0, 9.81)).normalize();
                let xc = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
                let yb = zb.cross(&xc).normalize();
                let xb = yb.cross(&zb);
                SE3::new(SO3::from_matrix(&Matrix3::from_columns(&[xb, yb, zb])), p)
            }
            MotionKind::Vehicle => {
                let (p, h, i, u) = self.path(t);
                let (a0, r0, g0) = self.vehicle[i];
                let (a1, r1, _) = self.vehicle[i + 1];
                let (acc, yaw_rate) = (a0 + (a1 - a0) * u, r0 + (r1 - r0) * u);
                let speed = self.samples[i].1.norm();
                let roll = 0.01 * speed * yaw_rate + 0.002 * (2.0 * PI * 1.7 * t + ph[1]).sin();
                let pitch = -g0.atan() - 0.01 * acc + 0.002 * (2.0 * PI * 2.3 * t + ph[2]).sin();
                SE3::new(ypr(h, pitch, roll), p + Vector3::new(0.0, 0.0, 1.8))
            }
            MotionKind::Handheld => {
                let (p, h, _, _) = self.path(t);
                let sway = rz(h).act(&Vector3::new(0.0, 0.03 * (2.0 * PI * 0.9 * t).sin(), 0.0));
                let p = p + sway + Vector3::new(0.0, 0.0, 1.4 + 0.02 * (2.0 * PI * 1.8 * t).sin());
                let yaw = h + 0.3 * (0.29 * t + ph[4]).sin() + 0.1 * (0.83 * t + ph[5]).sin();
                let pitch = 0.1 * (0.37 * t + ph[6]).sin() + 0.025 * (2.0 * PI * 1.8 * t).sin();
                let roll = 0.08 * (0.53 * t + ph[7]).sin() + 0.025 * (2.0 * PI * 0.9 * t).sin();
                SE3::new(ypr(yaw, pitch, roll), p)
            }
            MotionKind::Slow => {
                let (p, h, _, _) = self.path(t);
                let yaw = h + 0.15 * (0.11 * t + ph[4]).sin();
                let pitch = 0.08 * (0.09 * t + ph[5]).sin();
                let roll = 0.05 * (0.13 * t + ph[6]).sin();
                SE3::new(ypr(yaw, pitch, roll), p + Vector3::new(0.0, 0.0, 1.2))
            }
            MotionKind::Planar => {
                let (p, h, _, _) = self.path(t);
                SE3::new(rz(h), p + Vector3::new(0.0, 0.0, 0.3))
            }
        }
    }
}

/// The true extrinsic of `cell`: the optical forward mount turned by `rotation_deg` about an
/// axis and a lever arm of `lever_arm_m`, directions from the cell's seed.
pub fn true_extrinsic(cell: &Cell) -> SE3 {
    let mut rng = StdRng::seed_from_u64(cell.seed ^ 0x6578_7472);
    let mut unit = || {
        let v = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng));
        if v.norm() > 1e-9 {
            v.normalize()
        } else {
            Vector3::x()
        }
    };
    let axis = unit();
    let dir = unit();
    // Camera x right (−y_lidar), y down (−z_lidar), z forward (x_lidar).
    let mount = SO3::from_matrix(&Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0));
    let r = SO3::exp(&(axis * cell.extrinsic.rotation_deg.to_radians())).compose(&mount);
    SE3::new(r, dir * cell.extrinsic.lever_arm_m)
}

/// `S(s, T) = (R, s t)`.
fn scaled(s: f64, t: &SE3) -> SE3 {
    SE3::new(t.rotation, t.translation * s)
}

/// The SE(3) geodesic `a Exp(α Log(a⁻¹ b))`.
fn geodesic(a: &SE3, b: &SE3, alpha: f64) -> SE3 {
    a.compose(&SE3::exp(&(a.between(b).log() * alpha)))
}

/// σ (rotation rad, translation m) of a frame stepping `d` metres, the per-frame parts times
/// `√frames`.
fn sigma(n: &NoiseSpec, d: f64, frames: f64) -> (f64, f64) {
    let f = frames.max(1.0).sqrt();
    (
        n.rotation_deg.to_radians() * f + n.drift_deg_per_m.to_radians() * d,
        1e-3 * n.translation_mm * f + 0.01 * n.step_percent * d,
    )
}

/// A draw of `Exp(w)`, `w ~ N(0, diag(σ_r² I, σ_t² I))`, times `on` (0: noise-free).
fn draw(rng: &mut StdRng, (sr, st): (f64, f64), on: f64) -> SE3 {
    let w = Vector6::from_fn(|i, _| gauss(rng) * if i < 3 { sr } else { st });
    SE3::exp(&(w * on))
}

/// Generates the pair of run `seed` of `cell` (noise-free with `noise = false`: the same stamps,
/// the measurements at the truth).
pub fn generate(cell: &Cell, seed: u64, noise: bool) -> Generated {
    let on = if noise { 1.0 } else { 0.0 };
    let motion = Motion::new(cell.motion, cell.seed, cell.duration_s);
    let x = true_extrinsic(cell);
    let mut cell_rng = StdRng::seed_from_u64(cell.seed ^ 0x6d61_7073);
    let mut stamp_rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 1);
    let mut lidar_rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 2);
    let mut camera_rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 3);

    // LiDAR.
    let n_l = (cell.duration_s * cell.lidar_rate_hz).floor() as usize + 1;
    let lidar_stamps: Vec<f64> = (0..n_l).map(|i| i as f64 / cell.lidar_rate_hz).collect();
    let lidar_true: Vec<SE3> = lidar_stamps.iter().map(|&t| motion.pose(t)).collect();
    let step = |a: &SE3, b: &SE3| (b.translation - a.translation).norm();
    let ln = &cell.lidar_noise;
    let (lidar_poses, lidar_sigma): (Vec<SE3>, Vec<(f64, f64)>) = match ln.family {
        Family::White => (0..n_l)
            .map(|i| {
                let d =
                    if i > 0 { step(&lidar_true[i - 1], &lidar_true[i]) } else { step(&lidar_true[0], &lidar_true[1]) };
                let s = sigma(ln, d, 1.0);
                (lidar_true[i].compose(&draw(&mut lidar_rng, s, on)), s)
            })
            .unzip(),
        Family::RandomWalk => {
            let mut poses = vec![lidar_true[0]];
            let mut sig = Vec::with_capacity(n_l);
            for i in 0..n_l - 1 {
                let s = sigma(ln, step(&lidar_true[i], &lidar_true[i + 1]), 1.0);
                let next =
                    poses[i].compose(&lidar_true[i].between(&lidar_true[i + 1])).compose(&draw(&mut lidar_rng, s, on));
                poses.push(next);
                sig.push(s);
            }
            sig.push((1.0, 1.0));
            (poses, sig)
        }
    };

    // Camera exposures, stamps, segments.
    let delta = cell.time_offset_s;
    let jitter = 1e-3 * cell.camera_stamp_jitter_ms;
    let period = 1.0 / cell.camera_rate_hz;
    let mut failures: Vec<Failure> = cell.failures.clone();
    failures.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut times = Vec::new();
    let mut stamps: Vec<f64> = Vec::new();
    let mut segment_of = Vec::new();
    let mut frames_since = Vec::new();
    let mut scales = vec![if cell.camera_metric { 1.0 } else { cell.scale }];
    let mut k = 0usize;
    let mut last_kept: Option<usize> = None;
    loop {
        let t = 1.0 + k as f64 * period;
        if t > cell.duration_s - 1.0 {
            break;
        }
        k += 1;
        let j = if jitter > 0.0 { gauss(&mut stamp_rng) * jitter } else { 0.0 };
        let in_gap = failures.iter().any(|f| t >= f.at_s && t < f.at_s + f.gap_s);
        if in_gap {
            continue;
        }
        let seg = failures.iter().filter(|f| f.kind == FailureKind::Relocalization && t >= f.at_s + f.gap_s).count();
        let mut tau = t - delta + j;
        if let Some(&prev) = stamps.last() {
            let mut tries = 0;
            while tau <= prev + 0.2 * period && tries < 50 {
                tau = t - delta + gauss(&mut stamp_rng) * jitter;
                tries += 1;
            }
            tau = tau.max(prev + 0.2 * period);
        }
        frames_since.push(last_kept.map(|l| (k - 1 - l) as f64).unwrap_or(1.0));
        last_kept = Some(k - 1);
        times.push(t);
        stamps.push(tau);
        segment_of.push(seg);
    }
    for f in failures.iter().filter(|f| f.kind == FailureKind::Relocalization) {
        scales.push(if cell.camera_metric { 1.0 } else { f.scale.unwrap_or(1.0) });
    }
    let n_seg = scales.len();
    let cam_true: Vec<SE3> = times.iter().map(|&t| motion.pose(t).compose(&x)).collect();
    let mut segment_start = vec![f64::NAN; n_seg];
    let mut maps = vec![SE3::identity(); n_seg];
    for m in 0..n_seg {
        if let Some(k0) = segment_of.iter().position(|&s| s == m) {
            segment_start[m] = stamps[k0];
            let anchor = cam_true[k0].inverse();
            maps[m] = if m == 0 {
                anchor
            } else {
                let r = SO3::exp(&Vector3::new(
                    cell_rng.random_range(-1.5..1.5),
                    cell_rng.random_range(-1.5..1.5),
                    cell_rng.random_range(-1.5..1.5),
                ));
                let t = Vector3::new(
                    cell_rng.random_range(-5.0..5.0),
                    cell_rng.random_range(-5.0..5.0),
                    cell_rng.random_range(-5.0..5.0),
                );
                SE3::new(r, t).compose(&anchor)
            };
        }
    }
    let scale_at = |k: usize| {
        let m = segment_of[k];
        scales[m] * (1.0 + cell.scale_drift * (stamps[k] - segment_start[m]) / cell.duration_s)
    };
    let cn = &cell.camera_noise;
    let n_c = times.len();
    let mut camera_poses = Vec::with_capacity(n_c);
    let mut camera_sigma = Vec::with_capacity(n_c);
    match cn.family {
        Family::White => {
            for k in 0..n_c {
                let d = if k > 0 && segment_of[k - 1] == segment_of[k] {
                    step(&cam_true[k - 1], &cam_true[k])
                } else if k + 1 < n_c {
                    step(&cam_true[k], &cam_true[k + 1])
                } else {
                    0.0
                };
                let (sr, st) = sigma(cn, d, 1.0);
                let s = scale_at(k);
                let p = scaled(s, &maps[segment_of[k]].compose(&cam_true[k]));
                camera_poses.push(p.compose(&draw(&mut camera_rng, (sr, st * s), on)));
                camera_sigma.push((sr, st * s));
            }
        }
        Family::RandomWalk => {
            for k in 0..n_c {
                let s = scale_at(k);
                if k == 0 || segment_of[k - 1] != segment_of[k] {
                    camera_poses.push(scaled(s, &maps[segment_of[k]].compose(&cam_true[k])));
                } else {
                    let sp = scale_at(k - 1);
                    let (sr, st) = sigma(cn, step(&cam_true[k - 1], &cam_true[k]), frames_since[k]);
                    let inc = scaled(sp, &cam_true[k - 1].between(&cam_true[k]));
                    let next = camera_poses[k - 1].compose(&inc).compose(&draw(&mut camera_rng, (sr, st * sp), on));
                    camera_poses.push(next);
                    camera_sigma[k - 1] = (sr, st * sp);
                }
                camera_sigma.push((1.0, 1.0));
            }
        }
    }

    Generated {
        lidar: Trajectory { stamps: lidar_stamps, poses: lidar_poses, ..Trajectory::default() },
        camera: Trajectory { stamps, poses: camera_poses, ..Trajectory::default() },
        truth: Truth { extrinsic: x, time_offset_s: delta, scales, scale_drift: cell.scale_drift },
        model: Model {
            lidar_true,
            lidar_sigma,
            camera_times: times,
            camera_segment: segment_of,
            camera_sigma,
            maps,
            segment_start,
        },
    }
}

/// The parameter layout of the bound and the perturbed evaluation of the model.
struct Layout<'a> {
    cell: &'a Cell,
    g: &'a Generated,
    /// Global index of `δ`, and per segment of `s`, `β`, `M` (first of 6).
    scale: Vec<Option<usize>>,
    drift: Vec<Option<usize>>,
    map: Vec<Option<usize>>,
    globals: usize,
    /// Banded index of LiDAR pose `i` (first of 6) and of exposure time `k`.
    lidar: Vec<Option<usize>>,
    time: Vec<Option<usize>>,
    banded: usize,
}

const DELTA: usize = 6;

/// The model at the truth with at most one parameter moved.
struct At<'l, 'a> {
    l: &'l Layout<'a>,
    p: Option<(Param, f64)>,
}

impl At<'_, '_> {
    fn global(&self, i: usize) -> f64 {
        match self.p {
            Some((Param::Global(j), h)) if j == i => h,
            _ => 0.0,
        }
    }
    fn banded(&self, i: usize) -> f64 {
        match self.p {
            Some((Param::Banded(j), h)) if j == i => h,
            _ => 0.0,
        }
    }
    fn tangent(&self, start: usize, global: bool) -> Vector6<f64> {
        Vector6::from_fn(|i, _| if global { self.global(start + i) } else { self.banded(start + i) })
    }
    fn x(&self) -> SE3 {
        self.l.g.truth.extrinsic.compose(&SE3::exp(&self.tangent(0, true)))
    }
    fn delta(&self) -> f64 {
        self.l.g.truth.time_offset_s + self.global(DELTA)
    }
    fn scale(&self, k: usize) -> f64 {
        let m = self.l.g.model.camera_segment[k];
        let s = self.l.g.truth.scales[m] + self.l.scale[m].map_or(0.0, |i| self.global(i));
        let beta = self.l.cell.scale_drift + self.l.drift[m].map_or(0.0, |i| self.global(i));
        s * (1.0 + beta * (self.l.g.camera.stamps[k] - self.l.g.model.segment_start[m]) / self.l.cell.duration_s)
    }
    fn map(&self, m: usize) -> SE3 {
        let base = self.l.g.model.maps[m];
        match self.l.map[m] {
            Some(i) => base.compose(&SE3::exp(&self.tangent(i, true))),
            None => base,
        }
    }
    fn lidar(&self, i: usize) -> SE3 {
        let base = self.l.g.model.lidar_true[i];
        match self.l.lidar[i] {
            Some(b) => base.compose(&SE3::exp(&self.tangent(b, false))),
            None => base,
        }
    }
    fn time(&self, k: usize) -> f64 {
        match self.l.time[k] {
            Some(b) => self.l.g.model.camera_times[k] + self.banded(b),
            None => self.l.g.camera.stamps[k] + self.delta(),
        }
    }
    /// The camera pose `T(t_k) X` with the LiDAR bracket of the truth.
    fn camera(&self, k: usize) -> SE3 {
        let i = self.l.bracket(k);
        let st = &self.l.g.lidar.stamps;
        let alpha = (self.time(k) - st[i]) / (st[i + 1] - st[i]);
        geodesic(&self.lidar(i), &self.lidar(i + 1), alpha).compose(&self.x())
    }
}

fn whiten(r: Vector6<f64>, (sr, st): (f64, f64)) -> DVector<f64> {
    DVector::from_fn(6, |i, _| r[i] / if i < 3 { sr } else { st })
}

impl Layout<'_> {
    fn bracket(&self, k: usize) -> usize {
        let st = &self.g.lidar.stamps;
        let t = self.g.model.camera_times[k];
        st.partition_point(|&s| s <= t).saturating_sub(1).min(st.len() - 2)
    }

    /// Parameters of the camera pose `k` (time, bracket poses), and the segment's globals.
    fn camera_params(&self, k: usize, with_map: bool) -> Vec<Param> {
        let mut p: Vec<Param> = (0..6).map(Param::Global).collect();
        if self.time[k].is_none() {
            p.push(Param::Global(DELTA));
        }
        let m = self.g.model.camera_segment[k];
        p.extend(self.scale[m].map(Param::Global));
        p.extend(self.drift[m].map(Param::Global));
        if with_map {
            if let Some(i) = self.map[m] {
                p.extend((i..i + 6).map(Param::Global));
            }
        }
        p
    }

    fn local_params(&self, k: usize, into: &mut Vec<Param>) {
        if let Some(b) = self.time[k] {
            into.push(Param::Banded(b));
        }
        let i = self.bracket(k);
        for j in [i, i + 1] {
            if let Some(b) = self.lidar[j] {
                for c in b..b + 6 {
                    if !into.contains(&Param::Banded(c)) {
                        into.push(Param::Banded(c));
                    }
                }
            }
        }
    }

    fn step(&self, p: Param) -> f64 {
        match p {
            Param::Global(i) if self.scale.contains(&Some(i)) => {
                1e-6 * self.g.truth.scales.iter().cloned().fold(1.0, f64::max)
            }
            _ => 1e-6,
        }
    }
}

/// The Cramér–Rao bound on `X` of run `seed` of `cell` under the generating model (module
/// documentation).
pub fn cramer_rao_bound(cell: &Cell, seed: u64) -> Result<CramerRao, FisherError> {
    let g = generate(cell, seed, false);
    let n_seg = g.truth.scales.len();
    let monocular = !cell.camera_metric;
    let mut globals = DELTA + 1;
    let mut next = |n: usize| {
        let i = globals;
        globals += n;
        i
    };
    let scale: Vec<Option<usize>> = (0..n_seg).map(|_| monocular.then(|| next(1))).collect();
    let drift: Vec<Option<usize>> =
        (0..n_seg).map(|_| (monocular && cell.scale_drift != 0.0).then(|| next(1))).collect();
    let white_camera = cell.camera_noise.family == Family::White;
    let map: Vec<Option<usize>> = (0..n_seg).map(|_| white_camera.then(|| next(6))).collect();
    // Banded: LiDAR poses and exposure times merged in time order.
    let n_l = g.lidar.stamps.len();
    let n_c = g.camera.stamps.len();
    let jitter = 1e-3 * cell.camera_stamp_jitter_ms;
    let mut events: Vec<(f64, bool, usize)> = (0..n_l)
        .filter(|&i| !(i == 0 && cell.lidar_noise.family == Family::RandomWalk))
        .map(|i| (g.lidar.stamps[i], true, i))
        .collect();
    if jitter > 0.0 {
        events.extend((0..n_c).map(|k| (g.model.camera_times[k], false, k)));
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut lidar = vec![None; n_l];
    let mut time = vec![None; n_c];
    let mut banded = 0;
    for (_, is_lidar, i) in events {
        if is_lidar {
            lidar[i] = Some(banded);
            banded += 6;
        } else {
            time[i] = Some(banded);
            banded += 1;
        }
    }
    let layout = Layout { cell, g: &g, scale, drift, map, globals, lidar, time, banded };
    let l = &layout;
    let mut problem = FisherProblem::new(l.globals, l.banded);
    let add = |problem: &mut FisherProblem, params: Vec<Param>, f: &dyn Fn(&At) -> DVector<f64>| {
        let steps: Vec<f64> = params.iter().map(|&p| l.step(p)).collect();
        problem.add_numeric(params, &steps, |p| f(&At { l, p }))
    };
    // LiDAR.
    let lm = &g.lidar.poses;
    match cell.lidar_noise.family {
        Family::White => {
            for (i, measured) in lm.iter().enumerate() {
                let b = l.lidar[i].expect("white LiDAR poses are parameters");
                add(&mut problem, (b..b + 6).map(Param::Banded).collect(), &|a: &At| {
                    whiten(a.lidar(i).between(measured).log(), g.model.lidar_sigma[i])
                })?;
            }
        }
        Family::RandomWalk => {
            for i in 0..n_l - 1 {
                let params: Vec<Param> = [l.lidar[i], l.lidar[i + 1]]
                    .iter()
                    .flatten()
                    .flat_map(|&b| (b..b + 6).map(Param::Banded))
                    .collect();
                add(&mut problem, params, &|a: &At| {
                    let pred = a.lidar(i).between(&a.lidar(i + 1));
                    whiten(pred.between(&lm[i].between(&lm[i + 1])).log(), g.model.lidar_sigma[i])
                })?;
            }
        }
    }
    // Camera.
    let cm = &g.camera.poses;
    let seg = &g.model.camera_segment;
    for k in 0..n_c {
        match cell.camera_noise.family {
            Family::White => {
                let mut params = l.camera_params(k, true);
                l.local_params(k, &mut params);
                add(&mut problem, params, &|a: &At| {
                    let pred = scaled(a.scale(k), &a.map(seg[k]).compose(&a.camera(k)));
                    whiten(pred.between(&cm[k]).log(), g.model.camera_sigma[k])
                })?;
            }
            Family::RandomWalk => {
                if k + 1 < n_c && seg[k + 1] == seg[k] {
                    let mut params = l.camera_params(k, false);
                    l.local_params(k, &mut params);
                    l.local_params(k + 1, &mut params);
                    add(&mut problem, params, &|a: &At| {
                        let pred = scaled(a.scale(k), &a.camera(k).between(&a.camera(k + 1)));
                        whiten(pred.between(&cm[k].between(&cm[k + 1])).log(), g.model.camera_sigma[k])
                    })?;
                }
            }
        }
        if let Some(b) = l.time[k] {
            add(&mut problem, vec![Param::Banded(b), Param::Global(DELTA)], &|a: &At| {
                DVector::from_element(1, (a.time(k) - g.camera.stamps[k] - a.delta()) / jitter)
            })?;
        }
    }
    Ok(cramer_rao(&problem.global_information()?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::grid::{ExtrinsicSpec, NoiseSpec};

    fn cell(motion: MotionKind, family: Family) -> Cell {
        let noise =
            NoiseSpec { family, rotation_deg: 0.05, translation_mm: 5.0, step_percent: 0.0, drift_deg_per_m: 0.0 };
        Cell {
            name: "test".into(),
            held_out: false,
            motion,
            duration_s: 60.0,
            seed: 4,
            lidar_rate_hz: 10.0,
            camera_rate_hz: 20.0,
            camera_stamp_jitter_ms: 0.0,
            camera_metric: false,
            scale: 0.7,
            scale_drift: 0.0,
            time_offset_s: 0.04,
            extrinsic: ExtrinsicSpec { lever_arm_m: 0.3, rotation_deg: 25.0 },
            lidar_noise: noise,
            camera_noise: noise,
            failures: Vec::new(),
        }
    }

    /// Variance of the rotation error of the endpoints after `steps` frames of a static rig,
    /// over `runs` runs (the rotation alone: a random walk's translation error also grows from
    /// the rotation error).
    fn endpoint_variance(family: Family, steps: usize, runs: u64) -> f64 {
        let mut c = cell(MotionKind::Slow, family);
        c.lidar_noise.translation_mm = 1e-6;
        c.duration_s = steps as f64 / c.lidar_rate_hz;
        let mut sum = 0.0;
        let mut n = 0.0;
        for r in 0..runs {
            let g = generate(&c, r, true);
            let last = g.lidar.poses.len() - 1;
            let e = g.model.lidar_true[last].between(&g.lidar.poses[last]).log();
            sum += e.fixed_rows::<3>(0).norm_squared();
            n += 3.0;
        }
        sum / n
    }

    #[test]
    fn random_walk_endpoint_variance_grows_linearly_and_white_does_not() {
        // 300 runs × 3 components: the sample variance's relative σ is √(2/900) ≈ 5 %; the
        // bounds are > 6 σ away from the expected ratios (10 and 1).
        let sigma2 = 0.05f64.to_radians().powi(2);
        let (rw_100, rw_1000) =
            (endpoint_variance(Family::RandomWalk, 100, 300), endpoint_variance(Family::RandomWalk, 1000, 300));
        let ratio = rw_1000 / rw_100;
        assert!((6.5..14.0).contains(&ratio), "random walk: variance ratio {ratio}");
        assert!((rw_1000 / (1000.0 * sigma2) - 1.0).abs() < 0.3, "random walk: {rw_1000} vs {}", 1000.0 * sigma2);
        let (w_100, w_1000) = (endpoint_variance(Family::White, 100, 300), endpoint_variance(Family::White, 1000, 300));
        let ratio = w_1000 / w_100;
        assert!((0.7..1.4).contains(&ratio), "white: variance ratio {ratio}");
        assert!((w_1000 / sigma2 - 1.0).abs() < 0.3, "white: {w_1000} vs {sigma2}");
    }

    #[test]
    fn camera_stamps_increase_strictly_with_jitter() {
        let mut c = cell(MotionKind::Handheld, Family::White);
        c.camera_rate_hz = 30.0;
        c.camera_stamp_jitter_ms = 8.0;
        let g = generate(&c, 3, true);
        assert!(g.camera.stamps.windows(2).all(|w| w[1] > w[0]));
        // The jitter is there: stamps deviate from the exposure times minus δ.
        let dev: f64 = g
            .camera
            .stamps
            .iter()
            .zip(&g.model.camera_times)
            .map(|(s, t)| (t - c.time_offset_s - s).abs())
            .sum::<f64>()
            / g.camera.stamps.len() as f64;
        assert!(dev > 3e-3 && dev < 10e-3, "mean |jitter| {dev}");
    }

    #[test]
    fn vehicle_motion_reaches_its_speeds_and_mostly_yaws() {
        let m = Motion::new(MotionKind::Vehicle, 9, 120.0);
        let dt = 0.1;
        let (mut vmax, mut vmin) = (0.0f64, f64::MAX);
        let (mut turned, mut tilt) = (0.0f64, 0.0f64);
        for k in 0..1199 {
            let (a, b) = (m.pose(k as f64 * dt), m.pose((k + 1) as f64 * dt));
            let v = (b.translation - a.translation).norm() / dt;
            vmax = vmax.max(v);
            vmin = vmin.min(v);
            // The heading change, and how far the body z leans from the vertical.
            let (fa, fb) = (a.rotation.act(&Vector3::x()), b.rotation.act(&Vector3::x()));
            turned += ((fb.y.atan2(fb.x) - fa.y.atan2(fa.x) + PI).rem_euclid(2.0 * PI) - PI).abs();
            tilt = tilt.max(a.rotation.act(&Vector3::z()).z.clamp(-1.0, 1.0).acos());
        }
        assert!((15.0..=20.5).contains(&vmax), "top speed {vmax}");
        assert!((5.0..7.0).contains(&vmin), "slowest {vmin}");
        assert!(turned > PI, "turned {turned} rad");
        assert!(tilt < 3f64.to_radians(), "leans {}°", tilt.to_degrees());
    }

    #[test]
    fn handheld_walks_at_its_speed_and_planar_only_yaws() {
        let m = Motion::new(MotionKind::Handheld, 2, 60.0);
        let d = (0..600)
            .map(|k| (m.pose((k + 1) as f64 * 0.1).translation - m.pose(k as f64 * 0.1).translation).norm())
            .sum::<f64>();
        assert!((1.0..1.45).contains(&(d / 60.0)), "mean speed {}", d / 60.0);
        let p = Motion::new(MotionKind::Planar, 2, 60.0);
        for k in 0..100 {
            let r = p.pose(k as f64 * 0.5).rotation.log();
            assert!(r.x.abs() < 1e-12 && r.y.abs() < 1e-12);
        }
    }

    #[test]
    fn noise_free_pair_satisfies_the_hand_eye_relation() {
        let mut c = cell(MotionKind::Drone, Family::RandomWalk);
        c.failures = vec![Failure { kind: FailureKind::Relocalization, at_s: 30.0, gap_s: 1.0, scale: Some(1.5) }];
        let g = generate(&c, 1, false);
        assert_eq!(g.truth.scales, vec![0.7, 1.5]);
        let x = g.truth.extrinsic;
        let k = 10;
        let (ta, tb) = (g.model.camera_times[k], g.model.camera_times[k + 20]);
        let m = Motion::new(c.motion, c.seed, c.duration_s);
        let a = m.pose(ta).between(&m.pose(tb));
        let b = g.camera.poses[k].between(&g.camera.poses[k + 20]);
        let b = scaled(1.0 / 0.7, &b);
        let r = a.compose(&x).between(&x.compose(&b)).log();
        assert!(r.norm() < 1e-9, "AX vs XB {r}");
    }

    #[test]
    fn planar_motion_bound_has_one_unobservable_translation() {
        let mut c = cell(MotionKind::Planar, Family::White);
        c.duration_s = 30.0;
        let crb = cramer_rao_bound(&c, 1).unwrap();
        assert_eq!(crb.unobservable.len(), 1, "{:?}", crb.unobservable);
        let u = crb.unobservable[0];
        // Translation along the yaw axis: LiDAR z, in the camera frame R_Xᵀ z.
        let axis = true_extrinsic(&c).rotation.inverse().act(&Vector3::z());
        assert!(u.fixed_rows::<3>(0).norm() < 1e-3 && u.fixed_rows::<3>(3).dot(&axis).abs() > 0.999, "{u}");
        let full = cramer_rao_bound(&cell(MotionKind::Handheld, Family::White), 1).unwrap();
        assert!(full.unobservable.is_empty());
        assert!(full.rotation_deg > 0.0 && full.rotation_deg < 0.05 && full.translation_mm < 10.0, "{full:?}");
    }
}
