//! Initial LIO state from the IMU alone (no ground truth): gravity direction, gyroscope bias and
//! the initial covariance, with a test of whether the rig was static.
//!
//! # Math
//!
//! The samples `(ω̃_k, f̃_k)` in the window `[t0, t0 + W]` are used (measurement model of
//! [`super::imu_propagation`]: `ω̃ = ω + b_g + η_g`, `f̃ = Rᵀ(a − g) + b_a + η_a`).
//!
//! * **Static test**: the rig is taken as static when the gyroscope's RMS about its mean is below
//!   `static_gyro_rms` (rad/s), the accelerometer's RMS about its mean is below `static_accel_rms`
//!   (m/s²) and `| |f̄| − g |` is below `static_accel_rms` too.
//! * **Static start**: `a = 0`, so `f̄ = R₀ᵀ(−g) + b_a`: the world z axis (up) seen in the IMU is
//!   `u = f̄ / |f̄|`; `R₀` is the smallest rotation taking `u` to `e_z` (yaw is the free gauge of the
//!   odometry, set to that of the IMU axes); `b_g = ω̄` (mean gyro); `b_a = 0` (its component
//!   along gravity is not separable from `g`, the rest is left to the filter); `v₀ = 0`.
//! * **Moving start** (the test fails, e.g. a recording cut in the middle of a walk): the body
//!   rotations `R_0k = Π Exp(ω̃_j Δt)` over the window are integrated (bias taken as 0), and the
//!   specific forces are averaged in the frame of the first sample,
//!   `f̄₀ = mean_k R_0k f̃_k = R₀ᵀ (Δv / W − g) + …`. The up direction is taken from `f̄₀` as above;
//!   its error is about `|Δv| / (W g)` rad (`Δv` the velocity change over the window), so the
//!   initial roll / pitch variance and the velocity variance (`v₀ = 0`, unknown) are set large
//!   and the LiDAR updates pull the state in. `b_g = 0` with the bias prior's variance.
//!
//! The covariance of `[δθ; δp; δv; δb_a; δb_g]` is block diagonal: the tilt variance about the two
//! body axes perpendicular to `u` (from the up direction's uncertainty), a tiny variance about `u`
//! (yaw) and of the position (they are the gauge), the velocity and bias variances above.

use super::error::LioError;
use super::imu_propagation::{block, LioState, Matrix15};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rigcal_engine::SO3;
use rigcal_io::ImuSample;

/// Settings of [`initialize_from_imu`] (seconds, rad/s, m/s²).
#[derive(Clone, Debug, PartialEq)]
pub struct InitializationOptions {
    /// Window length `W`, s.
    pub window_s: f64,
    /// Gravity magnitude `g`, m/s².
    pub gravity_mps2: f64,
    /// Largest gyroscope RMS about the mean of a static rig, rad/s.
    pub static_gyro_rms: f64,
    /// Largest accelerometer RMS about the mean (and `| |f̄| − g |`) of a static rig, m/s².
    pub static_accel_rms: f64,
    /// Prior standard deviation of the accelerometer bias, m/s².
    pub accel_bias_std: f64,
    /// Prior standard deviation of the gyroscope bias when it is not measured (moving start), rad/s.
    pub gyro_bias_std: f64,
    /// Standard deviation of the unknown initial velocity of a moving start, m/s.
    pub moving_velocity_std: f64,
}

impl Default for InitializationOptions {
    fn default() -> Self {
        Self {
            window_s: 0.25,
            gravity_mps2: 9.81,
            static_gyro_rms: 0.02,
            static_accel_rms: 0.1,
            accel_bias_std: 0.05,
            gyro_bias_std: 0.01,
            moving_velocity_std: 2.0,
        }
    }
}

/// How the start was judged (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartMotion {
    /// The rig was static over the window: gravity and gyro bias measured.
    Static,
    /// The rig moved: gravity from the rotation-compensated mean, bias and velocity unknown.
    Moving,
}

/// The initial state and what it was made from.
#[derive(Clone, Debug, PartialEq)]
pub struct Initialization {
    /// The state at `time_s` (`T_world_imu` gravity-aligned, z up).
    pub state: LioState,
    /// Its covariance.
    pub covariance: Matrix15,
    /// The state's time, s (the window start `t0`).
    pub time_s: f64,
    /// Static or moving start.
    pub start: StartMotion,
    /// IMU samples in the window.
    pub samples: usize,
    /// Gyroscope RMS about the mean over the window, rad/s.
    pub gyro_rms: f64,
    /// Accelerometer RMS about the mean over the window, m/s².
    pub accel_rms: f64,
    /// `|f̄|` over the window, m/s².
    pub mean_specific_force: f64,
}

impl Initialization {
    /// One line for reports: static or moving, with the figures that decided it.
    pub fn describe(&self) -> String {
        match self.start {
            StartMotion::Static => format!(
                "static start ({} IMU samples: gyro RMS {:.4} rad/s, accel RMS {:.3} m/s², |f| {:.3} m/s²); \
                 gravity and gyro bias from the IMU",
                self.samples, self.gyro_rms, self.accel_rms, self.mean_specific_force
            ),
            StartMotion::Moving => format!(
                "moving start ({} IMU samples: gyro RMS {:.4} rad/s, accel RMS {:.3} m/s², |f| {:.3} m/s²); \
                 gravity from the rotation-compensated mean, velocity and gyro bias left to the filter",
                self.samples, self.gyro_rms, self.accel_rms, self.mean_specific_force
            ),
        }
    }
}

fn rms_about_mean(values: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<Vector3<f64>>() / n;
    let var = values.iter().map(|v| (v - mean).norm_squared()).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The rotation `R₀ = T_world_imu` rotation taking the up direction `up` (IMU frame) to `e_z`.
fn level_rotation(up: &Vector3<f64>) -> SO3 {
    let q = UnitQuaternion::rotation_between(up, &Vector3::z())
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    SO3::from_quaternion(q)
}

/// The initial state at `t0` (s) from the time-sorted IMU `samples` (see the module
/// documentation). Errors when fewer than 10 samples lie in the window or the mean specific
/// force is far from gravity (below `g / 2`: a free fall or a wrong unit).
pub fn initialize_from_imu(
    samples: &[ImuSample],
    t0: f64,
    options: &InitializationOptions,
) -> Result<Initialization, LioError> {
    let o = options;
    let first = samples.partition_point(|s| s.stamp < t0);
    let end = samples.partition_point(|s| s.stamp <= t0 + o.window_s);
    let window = &samples[first..end.max(first)];
    if window.len() < 10 {
        return Err(LioError::Initialization {
            stamp_s: t0,
            reason: format!("{} IMU sample(s) in [{t0}, {}] s; at least 10 are needed", window.len(), t0 + o.window_s),
        });
    }
    let gyro: Vec<Vector3<f64>> = window.iter().map(|s| s.angular_velocity).collect();
    let acc: Vec<Vector3<f64>> = window.iter().map(|s| s.linear_acceleration).collect();
    let (gyro_mean, gyro_rms) = rms_about_mean(&gyro);
    let (acc_mean, accel_rms) = rms_about_mean(&acc);
    let g = o.gravity_mps2;
    let norm = acc_mean.norm();
    let is_static = gyro_rms <= o.static_gyro_rms
        && gyro_mean.norm() <= 5.0 * o.static_gyro_rms
        && accel_rms <= o.static_accel_rms
        && (norm - g).abs() <= o.static_accel_rms;
    let (up, bias_gyro, start) = if is_static {
        (acc_mean, gyro_mean, StartMotion::Static)
    } else {
        // Rotation-compensated mean specific force in the first sample's frame.
        let mut r = SO3::identity();
        let mut sum = Vector3::zeros();
        for (k, s) in window.iter().enumerate() {
            sum += r.act(&s.linear_acceleration);
            if let Some(next) = window.get(k + 1) {
                r = r.compose(&SO3::exp(&(s.angular_velocity * (next.stamp - s.stamp))));
            }
        }
        (sum / window.len() as f64, Vector3::zeros(), StartMotion::Moving)
    };
    let up_norm = up.norm();
    if !(up_norm.is_finite() && up_norm > 0.5 * g) {
        return Err(LioError::Initialization {
            stamp_s: t0,
            reason: format!(
                "mean specific force {up_norm:.3} m/s² over the first {} s is far below gravity {g} m/s² \
                 (free fall, or accelerations not in m/s²?)",
                o.window_s
            ),
        });
    }
    let state = LioState {
        rotation: level_rotation(&(up / up_norm)),
        position: Vector3::zeros(),
        velocity: Vector3::zeros(),
        bias_acc: Vector3::zeros(),
        bias_gyro,
    };
    let n = window.len() as f64;
    let (tilt_var, vel_var, bg_var) = match start {
        StartMotion::Static => {
            let tilt = (o.accel_bias_std / g).powi(2) + accel_rms.powi(2) / (n * g * g);
            (tilt.max(1e-8), (0.05f64).powi(2), (gyro_rms.powi(2) / n).max(1e-10) + 1e-8)
        }
        StartMotion::Moving => ((0.05f64).powi(2), o.moving_velocity_std.powi(2), o.gyro_bias_std.powi(2)),
    };
    let mut p = Matrix15::zeros();
    // Tilt about the two body axes perpendicular to up; the yaw (about up) is the gauge.
    let u = up / up_norm;
    let rot = (Matrix3::identity() - u * u.transpose()) * tilt_var + u * u.transpose() * 1e-8;
    p.fixed_view_mut::<3, 3>(block::ROT, block::ROT).copy_from(&rot);
    for i in 0..3 {
        p[(block::POS + i, block::POS + i)] = 1e-8;
        p[(block::VEL + i, block::VEL + i)] = vel_var;
        p[(block::BA + i, block::BA + i)] = o.accel_bias_std.powi(2);
        p[(block::BG + i, block::BG + i)] = bg_var;
    }
    Ok(Initialization {
        state,
        covariance: p,
        time_s: t0,
        start,
        samples: window.len(),
        gyro_rms,
        accel_rms,
        mean_specific_force: norm,
    })
}
