//! IMU propagation of the LIO state between LiDAR frames, with its error-state covariance and the
//! IMU poses along the way (for deskewing).
//!
//! # State, frames, units
//!
//! The state ([`LioState`]) is the IMU (body) pose in the world, `T_world_imu = (R, p)`, the
//! world velocity `v` of the IMU origin (m/s), and the biases `b_a` (m/s², accelerometer) and
//! `b_g` (rad/s, gyroscope). The world frame has gravity `g` (m/s², `(0, 0, −9.81)` for z up).
//! Measurements follow [`rigcal_factors::imu_preintegration`]: `ω̃ = ω + b_g + η_g`,
//! `ã = Rᵀ(a − g) + b_a + η_a`.
//!
//! The error state is 15-dimensional, `δx = [δθ; δp; δv; δb_a; δb_g]` with the right
//! perturbation on the rotation, `R = R̂ Exp(δθ)`, and additive errors elsewhere (world frame for
//! `δp`, `δv`). Its covariance is [`Matrix15`].
//!
//! # Discrete propagation (one IMU step of `Δt` seconds)
//!
//! Each step uses the measurement at the middle of the step, linearly interpolated between the
//! two surrounding samples (midpoint rule; held constant after the last sample, at most
//! `max_gap` seconds): `ω = ω̃ − b_g`, `a = ã − b_a`, `a_w = R a + g`;
//!
//! ```text
//! p ← p + v Δt + ½ a_w Δt²      v ← v + a_w Δt      R ← R Exp(ω Δt)
//! P ← F P Fᵀ + Q
//! F = I + [ Exp(ωΔt)ᵀ−I   0    0     0          −Jr(ωΔt)Δt ]   (rows δθ, δp, δv, δb_a, δb_g)
//!         [ −½R[a]×Δt²    0    IΔt   −½RΔt²      0         ]
//!         [ −R[a]×Δt      0    0     −RΔt        0         ]
//!         [ 0             0    0     0           0         ]
//!         [ 0             0    0     0           0         ]
//! Q = diag(σ_g²Δt I, ¼σ_a²Δt³ I, σ_a²Δt I, σ_ba²Δt I, σ_bg²Δt I)
//! ```
//!
//! with `σ_g`, `σ_a` the white-noise densities (rad/s/√Hz, m/s²/√Hz) and `σ_bg`, `σ_ba` the bias
//! random walks (rad/s²/√Hz, m/s³/√Hz).

use super::error::LioError;
use nalgebra::{Matrix3, SMatrix, Vector3};
use rigcal_engine::lie::hat;
use rigcal_engine::{SE3, SO3};
use rigcal_io::ImuSample;

/// A 15×15 matrix (covariance of `[δθ; δp; δv; δb_a; δb_g]`).
pub type Matrix15 = SMatrix<f64, 15, 15>;
/// A 15-vector (an error state `[δθ; δp; δv; δb_a; δb_g]`).
pub type Vector15 = SMatrix<f64, 15, 1>;

/// Offsets of the blocks of the error state.
pub mod block {
    /// `δθ` (rad, right perturbation of `R_world_imu`).
    pub const ROT: usize = 0;
    /// `δp` (m, world).
    pub const POS: usize = 3;
    /// `δv` (m/s, world).
    pub const VEL: usize = 6;
    /// `δb_a` (m/s²).
    pub const BA: usize = 9;
    /// `δb_g` (rad/s).
    pub const BG: usize = 12;
}

/// The navigation state of the odometry at one time (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LioState {
    /// `R_world_imu`.
    pub rotation: SO3,
    /// Position of the IMU in the world, m.
    pub position: Vector3<f64>,
    /// World velocity of the IMU origin, m/s.
    pub velocity: Vector3<f64>,
    /// Accelerometer bias, m/s².
    pub bias_acc: Vector3<f64>,
    /// Gyroscope bias, rad/s.
    pub bias_gyro: Vector3<f64>,
}

impl LioState {
    /// `T_world_imu`.
    pub fn pose(&self) -> SE3 {
        SE3::new(self.rotation, self.position)
    }

    /// `self ⊞ δ` (right perturbation on the rotation, additive elsewhere).
    pub fn boxplus(&self, d: &Vector15) -> LioState {
        let seg = |o: usize| Vector3::new(d[o], d[o + 1], d[o + 2]);
        LioState {
            rotation: self.rotation.compose(&SO3::exp(&seg(block::ROT))),
            position: self.position + seg(block::POS),
            velocity: self.velocity + seg(block::VEL),
            bias_acc: self.bias_acc + seg(block::BA),
            bias_gyro: self.bias_gyro + seg(block::BG),
        }
    }

    /// `self ⊟ other` such that `other ⊞ (self ⊟ other) = self`.
    pub fn boxminus(&self, other: &LioState) -> Vector15 {
        let mut d = Vector15::zeros();
        d.fixed_rows_mut::<3>(block::ROT).copy_from(&other.rotation.inverse().compose(&self.rotation).log());
        d.fixed_rows_mut::<3>(block::POS).copy_from(&(self.position - other.position));
        d.fixed_rows_mut::<3>(block::VEL).copy_from(&(self.velocity - other.velocity));
        d.fixed_rows_mut::<3>(block::BA).copy_from(&(self.bias_acc - other.bias_acc));
        d.fixed_rows_mut::<3>(block::BG).copy_from(&(self.bias_gyro - other.bias_gyro));
        d
    }
}

/// Noise of the IMU and gravity (see the module documentation for units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuNoise {
    /// Gravity in the world, m/s².
    pub gravity: Vector3<f64>,
    /// Gyroscope white-noise density, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Accelerometer white-noise density, m/s²/√Hz.
    pub accel_noise_density: f64,
    /// Gyroscope bias random walk, rad/s²/√Hz.
    pub gyro_bias_random_walk: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_random_walk: f64,
}

/// One IMU pose `T_world_imu(t)` recorded during propagation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    /// Time, s.
    pub t: f64,
    /// `R_world_imu(t)`.
    pub rotation: SO3,
    /// IMU position in the world, m.
    pub position: Vector3<f64>,
}

/// The IMU measurement at `t` from time-sorted `samples`: linear interpolation between the two
/// samples around `t`, the first / last sample outside them (the caller checks the gaps).
pub(crate) fn measurement_at(samples: &[ImuSample], t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let j = samples.partition_point(|s| s.stamp <= t);
    if j == 0 {
        let s = &samples[0];
        return (s.linear_acceleration, s.angular_velocity);
    }
    if j == samples.len() {
        let s = &samples[j - 1];
        return (s.linear_acceleration, s.angular_velocity);
    }
    let (a, b) = (&samples[j - 1], &samples[j]);
    let alpha = ((t - a.stamp) / (b.stamp - a.stamp)).clamp(0.0, 1.0);
    (
        a.linear_acceleration * (1.0 - alpha) + b.linear_acceleration * alpha,
        a.angular_velocity * (1.0 - alpha) + b.angular_velocity * alpha,
    )
}

/// Propagates `state` and `covariance` over `interval = (t0, t1)` (seconds, `t0 < t1`) with the
/// time-sorted `samples`, appending the IMU pose at `t0` and after every step to `poses`.
/// Steps end at every sample stamp inside `(t0, t1)` and at `t1`. Errors if no sample lies in
/// `[t0 − max_gap, t1]`, or if the samples leave a gap longer than `max_gap` seconds anywhere in
/// `[t0, t1]` (including before the first and after the last sample).
pub fn propagate(
    state: &mut LioState,
    covariance: &mut Matrix15,
    samples: &[ImuSample],
    interval: (f64, f64),
    noise: &ImuNoise,
    max_gap: f64,
    poses: &mut Vec<PoseSample>,
) -> Result<(), LioError> {
    let (t0, t1) = interval;
    let first = samples.partition_point(|s| s.stamp < t0 - max_gap);
    let end = samples.partition_point(|s| s.stamp <= t1);
    if first >= end {
        return Err(LioError::NoImu { from_s: t0, to_s: t1, last_s: samples.last().map(|s| s.stamp) });
    }
    let used = &samples[first..end];
    // Gaps: before the first sample, between samples, after the last.
    let mut cursor = t0;
    for s in used {
        let gap = s.stamp - cursor;
        if gap > max_gap {
            return Err(LioError::ImuGap { gap_s: gap, at_s: cursor, max_gap_s: max_gap });
        }
        cursor = cursor.max(s.stamp);
    }
    if t1 - cursor > max_gap {
        return Err(LioError::ImuGap { gap_s: t1 - cursor, at_s: cursor, max_gap_s: max_gap });
    }
    // Include one sample after t1 for the interpolation, when there is one.
    let interp = &samples[first..(end + 1).min(samples.len())];
    poses.push(PoseSample { t: t0, rotation: state.rotation, position: state.position });
    let mut t = t0;
    let mut k = used.partition_point(|s| s.stamp <= t0);
    while t < t1 {
        let next = if k < used.len() { used[k].stamp.min(t1) } else { t1 };
        k += 1;
        let dt = next - t;
        if dt <= 1e-12 {
            t = next;
            continue;
        }
        let (acc, gyro) = measurement_at(interp, t + 0.5 * dt);
        step(state, covariance, &acc, &gyro, dt, noise);
        t = next;
        poses.push(PoseSample { t, rotation: state.rotation, position: state.position });
    }
    Ok(())
}

/// One propagation step (see the module documentation) with the raw measurements `acc` (m/s²)
/// and `gyro` (rad/s) held for `dt` seconds.
pub fn step(
    state: &mut LioState,
    covariance: &mut Matrix15,
    acc: &Vector3<f64>,
    gyro: &Vector3<f64>,
    dt: f64,
    noise: &ImuNoise,
) {
    use block::*;
    let w = gyro - state.bias_gyro;
    let a = acc - state.bias_acc;
    let r = state.rotation.matrix();
    let dr = SO3::exp(&(w * dt));
    let a_w = r * a + noise.gravity;
    let ra_hat = r * hat(&a);
    let mut f = Matrix15::identity();
    f.fixed_view_mut::<3, 3>(ROT, ROT).copy_from(&dr.matrix().transpose());
    f.fixed_view_mut::<3, 3>(ROT, BG).copy_from(&(-SO3::right_jacobian(&(w * dt)) * dt));
    f.fixed_view_mut::<3, 3>(POS, ROT).copy_from(&(-0.5 * dt * dt * ra_hat));
    f.fixed_view_mut::<3, 3>(POS, VEL).copy_from(&(Matrix3::identity() * dt));
    f.fixed_view_mut::<3, 3>(POS, BA).copy_from(&(-0.5 * dt * dt * r));
    f.fixed_view_mut::<3, 3>(VEL, ROT).copy_from(&(-dt * ra_hat));
    f.fixed_view_mut::<3, 3>(VEL, BA).copy_from(&(-dt * r));
    let mut p = f * *covariance * f.transpose();
    let sg2 = noise.gyro_noise_density.powi(2) * dt;
    let sa2 = noise.accel_noise_density.powi(2) * dt;
    let sbg2 = noise.gyro_bias_random_walk.powi(2) * dt;
    let sba2 = noise.accel_bias_random_walk.powi(2) * dt;
    for i in 0..3 {
        p[(ROT + i, ROT + i)] += sg2;
        p[(POS + i, POS + i)] += 0.25 * sa2 * dt * dt;
        p[(VEL + i, VEL + i)] += sa2;
        p[(BA + i, BA + i)] += sba2;
        p[(BG + i, BG + i)] += sbg2;
    }
    *covariance = 0.5 * (p + p.transpose());
    state.position += state.velocity * dt + 0.5 * a_w * dt * dt;
    state.velocity += a_w * dt;
    state.rotation = state.rotation.compose(&dr);
}

/// `T_world_imu(t)` from the time-sorted `poses` of one propagation: linear interpolation (on
/// SO(3) and R³) between the two poses around `t`, the first / last pose outside them.
pub fn pose_at(poses: &[PoseSample], t: f64) -> (SO3, Vector3<f64>) {
    let j = poses.partition_point(|s| s.t <= t);
    if j == 0 {
        return (poses[0].rotation, poses[0].position);
    }
    if j == poses.len() {
        let s = &poses[j - 1];
        return (s.rotation, s.position);
    }
    let (a, b) = (&poses[j - 1], &poses[j]);
    let alpha = ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0);
    (a.rotation.slerp(&b.rotation, alpha), a.position * (1.0 - alpha) + b.position * alpha)
}
