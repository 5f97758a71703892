//! A 200 Hz IMU on the rig: gyroscope and accelerometer with white noise and bias random walk.
//!
//! # Model
//!
//! The IMU frame is the rig frame (x forward, y left, z up); [`Motion`] gives `T_world_rig` with
//! rotation `R = R_wb`, the world acceleration `a` and the body rate `ω`. Gravity is
//! `g = (0, 0, -gravity_mps2)` (world z up). At the stamps `t_k = t0 + k / rate` (`t_k ≤ t1`):
//!
//! ```text
//! ω_meas,k = ω(t_k)                 + b_g,k + n_g,k,   n_g,k ~ N(0, σ_g² I),  σ_g = N_g √rate
//! f_meas,k = R(t_k)ᵀ (a(t_k) - g)   + b_a,k + n_a,k,   n_a,k ~ N(0, σ_a² I),  σ_a = N_a √rate
//! b_g,k+1  = b_g,k + w_g,k,          w_g,k ~ N(0, σ_bg² I), σ_bg = B_g / √rate
//! b_a,k+1  = b_a,k + w_a,k,          w_a,k ~ N(0, σ_ba² I), σ_ba = B_a / √rate
//! ```
//!
//! with the continuous-time densities `N_g` (rad/s/√Hz), `N_a` (m/s²/√Hz), `B_g` (rad/s²/√Hz)
//! and `B_a` (m/s³/√Hz): the discretization of Kalibr's IMU noise model and GTSAM's
//! preintegration parameters (a white noise density times `√rate = 1/√Δt`, a random walk
//! density times `√Δt`). At rest the accelerometer reads `+9.81` along the rig's up axis.
//!
//! The defaults are the ADIS16448 of the EuRoC MAV datasets, as in Kalibr's `imu.yaml`:
//! `N_g = 1.6968e-4`, `N_a = 2.0e-3`, `B_g = 1.9393e-5`, `B_a = 3.0e-3`. Initial biases are
//! drawn from `N(0, σ²)` per axis (`gyro_bias_std`, `accel_bias_std`) unless given explicitly.
//! Each [`ImuSample`] carries the discrete noise covariances `σ_g² I` and `σ_a² I`.

use nalgebra::{Matrix3, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::motion::Motion;
use super::SimulationError;
use rigcal_io::ImuSample;

/// Dotted path of the IMU settings in the simulation config.
const FIELD: &str = "imu";

/// Most samples one call produces (~28 h at 200 Hz).
const MAX_SAMPLES: usize = 20_000_000;

/// IMU settings (see the module doc for the model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuConfig {
    /// Sample rate, Hz (default 200).
    pub rate_hz: f64,
    /// Gyroscope white noise density `N_g`, rad/s/√Hz (default 1.6968e-4).
    pub gyro_noise_density: f64,
    /// Accelerometer white noise density `N_a`, m/s²/√Hz (default 2.0e-3).
    pub accel_noise_density: f64,
    /// Gyroscope bias random walk density `B_g`, rad/s²/√Hz (default 1.9393e-5).
    pub gyro_bias_random_walk: f64,
    /// Accelerometer bias random walk density `B_a`, m/s³/√Hz (default 3.0e-3).
    pub accel_bias_random_walk: f64,
    /// Standard deviation of the initial gyroscope bias per axis, rad/s (default 2e-3);
    /// ignored when `gyro_bias` is set.
    pub gyro_bias_std: f64,
    /// Standard deviation of the initial accelerometer bias per axis, m/s² (default 2e-2);
    /// ignored when `accel_bias` is set.
    pub accel_bias_std: f64,
    /// Initial gyroscope bias, rad/s (default: drawn with `gyro_bias_std`).
    pub gyro_bias: Option<[f64; 3]>,
    /// Initial accelerometer bias, m/s² (default: drawn with `accel_bias_std`).
    pub accel_bias: Option<[f64; 3]>,
    /// Magnitude of gravity, m/s², along world −z (default 9.81).
    pub gravity_mps2: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            gyro_noise_density: 1.6968e-4,
            accel_noise_density: 2.0e-3,
            gyro_bias_random_walk: 1.9393e-5,
            accel_bias_random_walk: 3.0e-3,
            gyro_bias_std: 2e-3,
            accel_bias_std: 2e-2,
            gyro_bias: None,
            accel_bias: None,
            gravity_mps2: 9.81,
        }
    }
}

impl ImuConfig {
    /// A perfect IMU at `rate_hz`: no noise, no bias (for consistency checks).
    pub fn ideal(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            gyro_noise_density: 0.0,
            accel_noise_density: 0.0,
            gyro_bias_random_walk: 0.0,
            accel_bias_random_walk: 0.0,
            gyro_bias_std: 0.0,
            accel_bias_std: 0.0,
            gyro_bias: None,
            accel_bias: None,
            ..Self::default()
        }
    }

    /// Discrete gyroscope noise σ per sample, `N_g √rate`, rad/s.
    pub fn gyro_sigma(&self) -> f64 {
        self.gyro_noise_density * self.rate_hz.sqrt()
    }

    /// Discrete accelerometer noise σ per sample, `N_a √rate`, m/s².
    pub fn accel_sigma(&self) -> f64 {
        self.accel_noise_density * self.rate_hz.sqrt()
    }

    /// Gyroscope bias step σ per sample, `B_g / √rate`, rad/s.
    pub fn gyro_bias_step_sigma(&self) -> f64 {
        self.gyro_bias_random_walk / self.rate_hz.sqrt()
    }

    /// Accelerometer bias step σ per sample, `B_a / √rate`, m/s².
    pub fn accel_bias_step_sigma(&self) -> f64 {
        self.accel_bias_random_walk / self.rate_hz.sqrt()
    }

    /// Checks every setting; errors name the field (`imu.rate_hz`).
    pub fn validate(&self) -> Result<(), SimulationError> {
        let field = |name: &str| format!("{FIELD}.{name}");
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100_000.0) {
            return Err(SimulationError::config(field("rate_hz"), "a rate in (0, 100000] Hz", self.rate_hz));
        }
        for (name, x) in [
            ("gyro_noise_density", self.gyro_noise_density),
            ("accel_noise_density", self.accel_noise_density),
            ("gyro_bias_random_walk", self.gyro_bias_random_walk),
            ("accel_bias_random_walk", self.accel_bias_random_walk),
            ("gyro_bias_std", self.gyro_bias_std),
            ("accel_bias_std", self.accel_bias_std),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(SimulationError::config(field(name), "a finite value ≥ 0", x));
            }
        }
        for (name, b) in [("gyro_bias", self.gyro_bias), ("accel_bias", self.accel_bias)] {
            if let Some(b) = b {
                if !b.iter().all(|x| x.is_finite()) {
                    return Err(SimulationError::config(field(name), "three finite values", format!("{b:?}")));
                }
            }
        }
        if !(self.gravity_mps2.is_finite() && self.gravity_mps2 > 0.0 && self.gravity_mps2 < 100.0) {
            return Err(SimulationError::config(
                field("gravity_mps2"),
                "a gravity in (0, 100) m/s²",
                self.gravity_mps2,
            ));
        }
        Ok(())
    }
}

/// The simulated IMU stream with its true biases.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuSimulation {
    /// The measurements (stamps on the LiDAR / IMU clock, seconds).
    pub samples: Vec<ImuSample>,
    /// True gyroscope bias `b_g,k` at each sample, rad/s.
    pub gyro_bias: Vec<Vector3<f64>>,
    /// True accelerometer bias `b_a,k` at each sample, m/s².
    pub accel_bias: Vec<Vector3<f64>>,
}

/// Simulates the IMU on `motion` from `t0` to `t1` (seconds, `0 ≤ t0 < t1 ≤ duration`), drawing
/// the initial biases first and then, per sample, gyro noise, accel noise, gyro bias step and
/// accel bias step (so one seed gives one stream).
pub fn simulate_imu(
    motion: &Motion,
    config: &ImuConfig,
    t0: f64,
    t1: f64,
    rng: &mut ChaCha8Rng,
) -> Result<ImuSimulation, SimulationError> {
    config.validate()?;
    let end = motion.duration_s();
    if !(t0.is_finite() && t0 >= 0.0 && t0 < end) {
        return Err(SimulationError::config("imu.t0", format!("a start time in [0, {end}) s"), t0));
    }
    if !(t1.is_finite() && t1 > t0 && t1 <= end + 1e-9) {
        return Err(SimulationError::config("imu.t1", format!("an end time in ({t0}, {end}] s"), t1));
    }
    let dt = 1.0 / config.rate_hz;
    let count = ((t1 - t0) * config.rate_hz + 1e-9).floor() as usize + 1;
    if count > MAX_SAMPLES {
        return Err(SimulationError::config(
            "imu.rate_hz",
            format!("at most {MAX_SAMPLES} samples in [{t0}, {t1}] s"),
            format!("{} Hz ({count} samples)", config.rate_hz),
        ));
    }
    let gravity = Vector3::new(0.0, 0.0, -config.gravity_mps2);
    let normal3 = |rng: &mut ChaCha8Rng| {
        Vector3::new(StandardNormal.sample(rng), StandardNormal.sample(rng), StandardNormal.sample(rng))
    };
    let mut b_g = match config.gyro_bias {
        Some(b) => Vector3::from(b),
        None => normal3(rng) * config.gyro_bias_std,
    };
    let mut b_a = match config.accel_bias {
        Some(b) => Vector3::from(b),
        None => normal3(rng) * config.accel_bias_std,
    };
    let (sg, sa) = (config.gyro_sigma(), config.accel_sigma());
    let (sbg, sba) = (config.gyro_bias_step_sigma(), config.accel_bias_step_sigma());
    let gyro_cov = Matrix3::identity() * (sg * sg);
    let accel_cov = Matrix3::identity() * (sa * sa);
    let mut samples = Vec::with_capacity(count);
    let mut gyro_bias = Vec::with_capacity(count);
    let mut accel_bias = Vec::with_capacity(count);
    for k in 0..count {
        let t = t0 + k as f64 * dt;
        let state = motion.state(t);
        let specific_force = state.pose.rotation.inverse().act(&(state.acceleration - gravity));
        let n_g = normal3(rng) * sg;
        let n_a = normal3(rng) * sa;
        samples.push(ImuSample {
            stamp: t,
            angular_velocity: state.angular_velocity + b_g + n_g,
            linear_acceleration: specific_force + b_a + n_a,
            orientation_xyzw: None,
            angular_velocity_covariance: Some(gyro_cov),
            linear_acceleration_covariance: Some(accel_cov),
        });
        gyro_bias.push(b_g);
        accel_bias.push(b_a);
        b_g += normal3(rng) * sbg;
        b_a += normal3(rng) * sba;
    }
    Ok(ImuSimulation { samples, gyro_bias, accel_bias })
}
