//! LiDAR scan models: a Livox-Horizon-like non-repetitive scanner and a spinning multi-line one,
//! with per-point timestamps and motion during the frame (raw, skewed points as a driver gives).
//!
//! # Frames and units
//!
//! The LiDAR frame is x forward, y left, z up. A direction with azimuth `α` (from x towards y)
//! and elevation `ε` (up from the x-y plane) is `d = (cos ε cos α, cos ε sin α, sin ε)`. Ranges
//! are metres, angles radians inside (degrees in the config), times seconds. `pose_at(t)` is
//! `T_world_lidar` at time `t`.
//!
//! # Timing and motion
//!
//! A frame starts at `stamp_s` and lasts `T = 1 / rate_hz`; its `N` firings are spread uniformly
//! over it, firing `i` at offset `τ_i = f32(i T / N)` (rounded to `f32` first, so that
//! `stamp_s + τ_i` recomputed from the stored offsets is exactly the time used). Firing `i` casts
//! the ray `origin = t_wl(t_i)`, `direction = R_wl(t_i) d_i` from the pose at its own time
//! `t_i = stamp_s + τ_i`; a return at true distance `s` gives the measured range
//! `r = s + σ n` (`n ~ N(0, 1)`, `σ = range_noise_m`) and the point `p_i = r d_i`, stored in the
//! LiDAR frame *at `t_i`* (no deskewing). Points are dropped with probability
//! `dropout_probability`, when the ray meets nothing within `max_range_m`, or when `r` falls
//! outside `[min_range_m, max_range_m]`. The intensity is Lambertian,
//! `I = albedo · cos θ ∈ [0, 1]` with `θ` the incidence angle (`cos θ = −n · d_world`); multiply
//! by 255 for a Livox-style reflectivity.
//!
//! # Scan patterns
//!
//! * **Livox Horizon** ([`LivoxHorizonConfig`]). The real pattern is proprietary; this model
//!   keeps its properties: several scan heads side by side, each drawing a rosette (two
//!   counter-rotating Risley prisms) whose coverage of the field of view grows with integration
//!   time and never repeats. Head `k` of `H` (firing `i` belongs to head `i mod H`) has the
//!   normalised pattern
//!   `s_k(τ) = ½ (e^{i(ω₁ₖ τ + φ₁ₖ)} + e^{i(ω₂ₖ τ + φ₂ₖ)})`, `|s_k| ≤ 1`,
//!   with incommensurate `ω₁ₖ > 0 > ω₂ₖ`, evaluated at the sensor's running time
//!   `τ = frame_index · T + τ_i`, so each frame continues where the previous one stopped and
//!   consecutive frames sample different directions. It maps to
//!   `α = α_k + w Re s_k`, `ε = (V/2) Im s_k`, with `w = 1.25 · F/(2H)` the half-width of a
//!   head, head centres `α_k` evenly spaced in `[−F/2 + w, F/2 − w]` (neighbouring heads
//!   overlap), and `F × V` the horizontal × vertical field of view: every direction lies inside
//!   `|α| ≤ F/2`, `|ε| ≤ V/2`. The ring of a point is its head index.
//! * **Spinning** ([`SpinningConfig`]). `C` channels at elevations evenly spaced from
//!   `vertical_fov_min_deg` (ring 0) to `vertical_fov_max_deg` (ring `C − 1`); the azimuth sweeps
//!   360° clockwise seen from above over the frame, starting behind the sensor:
//!   column `j` of `M = round(360° / horizontal_resolution_deg)` is at `α_j = π − 2π j / M`, and
//!   firing `i = j C + c` is channel `c` of column `j`. The pattern repeats every frame.
//!
//! # Determinism
//!
//! The random numbers of a frame (one uniform for the dropout, one normal for the range noise
//! per firing) are drawn sequentially from `rng` before the rays are cast in parallel, so the
//! same generator state gives the identical frame whatever the thread scheduling.

use super::{RayCaster, SimulationError};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use rigcal_engine::SE3;
use rigcal_io::scan::LidarFrame;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A LiDAR model and its settings (serialized with `model = "livox_horizon" | "spinning"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum LidarConfig {
    /// Livox-Horizon-like non-repetitive scanner.
    LivoxHorizon(LivoxHorizonConfig),
    /// Spinning multi-line scanner.
    Spinning(SpinningConfig),
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig::LivoxHorizon(LivoxHorizonConfig::default())
    }
}

/// Settings of the Livox-Horizon-like model (defaults: the Horizon's data sheet).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LivoxHorizonConfig {
    /// Frames per second (Hz).
    pub rate_hz: f64,
    /// Firings per frame (240 000 points/s at 10 Hz).
    pub points_per_frame: usize,
    /// Horizontal field of view (degrees, at most 180).
    pub horizontal_fov_deg: f64,
    /// Vertical field of view (degrees, at most 180).
    pub vertical_fov_deg: f64,
    /// Number of scan heads (laser lines) side by side.
    pub scan_heads: usize,
    /// Standard deviation of the range noise (m).
    pub range_noise_m: f64,
    /// Probability that a firing gives no return.
    pub dropout_probability: f64,
    /// Returns closer than this are dropped (m).
    pub min_range_m: f64,
    /// Returns farther than this are dropped (m).
    pub max_range_m: f64,
}

impl Default for LivoxHorizonConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            points_per_frame: 24_000,
            horizontal_fov_deg: 81.7,
            vertical_fov_deg: 25.1,
            scan_heads: 5,
            range_noise_m: 0.02,
            dropout_probability: 0.02,
            min_range_m: 0.5,
            max_range_m: 260.0,
        }
    }
}

/// Settings of the spinning multi-line model (defaults: a 32-line sensor, −16°…+15°, 0.2°).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpinningConfig {
    /// Revolutions (frames) per second (Hz).
    pub rate_hz: f64,
    /// Number of channels (rings).
    pub channels: usize,
    /// Elevation of the lowest channel (degrees).
    pub vertical_fov_min_deg: f64,
    /// Elevation of the highest channel (degrees).
    pub vertical_fov_max_deg: f64,
    /// Azimuth step between firings of a channel (degrees).
    pub horizontal_resolution_deg: f64,
    /// Standard deviation of the range noise (m).
    pub range_noise_m: f64,
    /// Probability that a firing gives no return.
    pub dropout_probability: f64,
    /// Returns closer than this are dropped (m).
    pub min_range_m: f64,
    /// Returns farther than this are dropped (m).
    pub max_range_m: f64,
}

impl Default for SpinningConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            channels: 32,
            vertical_fov_min_deg: -16.0,
            vertical_fov_max_deg: 15.0,
            horizontal_resolution_deg: 0.2,
            range_noise_m: 0.02,
            dropout_probability: 0.02,
            min_range_m: 0.5,
            max_range_m: 200.0,
        }
    }
}

/// One return of a firing: point (LiDAR frame), time offset, intensity, ring.
type Return = (Vector3<f32>, f32, f32, u16);

/// One firing of the scan pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Firing {
    /// Time after the frame start (s).
    pub time_offset_s: f32,
    /// Unit direction in the LiDAR frame.
    pub direction: Vector3<f64>,
    /// Ring (spinning) or scan head (Livox).
    pub ring: u16,
}

/// Range and dropout settings shared by the models.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Returns {
    range_noise_m: f64,
    dropout_probability: f64,
    min_range_m: f64,
    max_range_m: f64,
}

/// Angular rates and phases of a Livox scan head.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Head {
    centre: f64,
    w1: f64,
    w2: f64,
    p1: f64,
    p2: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Pattern {
    Livox { heads: Vec<Head>, half_width: f64, half_height: f64, points: usize },
    Spinning { elevations: Vec<(f64, f64)>, columns: usize },
}

/// A validated LiDAR model; see the module documentation for the scan patterns.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarModel {
    config: LidarConfig,
    period_s: f64,
    returns: Returns,
    pattern: Pattern,
}

/// Checks `lo ≤ v ≤ hi` (and finite) for the setting `lidar.<field>`.
fn check(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimulationError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimulationError::config(format!("lidar.{field}"), format!("a number in [{lo}, {hi}]"), v))
    }
}

/// Checks `lo < v ≤ hi` (and finite) for the setting `lidar.<field>`.
fn check_open(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimulationError> {
    if v.is_finite() && v > lo && v <= hi {
        Ok(())
    } else {
        Err(SimulationError::config(format!("lidar.{field}"), format!("a number in ({lo}, {hi}]"), v))
    }
}

fn check_count(field: &str, v: usize, lo: usize, hi: usize) -> Result<(), SimulationError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(SimulationError::config(format!("lidar.{field}"), format!("an integer in [{lo}, {hi}]"), v))
    }
}

fn check_returns(r: &Returns) -> Result<(), SimulationError> {
    check("range_noise_m", r.range_noise_m, 0.0, 10.0)?;
    check("dropout_probability", r.dropout_probability, 0.0, 1.0)?;
    check("min_range_m", r.min_range_m, 0.0, 1e4)?;
    check_open("max_range_m", r.max_range_m, r.min_range_m, 1e4)
}

/// Largest number of firings per frame.
const MAX_POINTS: usize = 10_000_000;

impl LidarModel {
    /// Validates `config` ([`SimulationError::Config`] names the field, e.g.
    /// `lidar.points_per_frame`) and precomputes the scan pattern.
    pub fn new(config: &LidarConfig) -> Result<LidarModel, SimulationError> {
        let (period_s, returns, pattern) = match config {
            LidarConfig::LivoxHorizon(c) => {
                check("rate_hz", c.rate_hz, 0.1, 1000.0)?;
                check_count("points_per_frame", c.points_per_frame, 1, MAX_POINTS)?;
                check_open("horizontal_fov_deg", c.horizontal_fov_deg, 0.0, 180.0)?;
                check_open("vertical_fov_deg", c.vertical_fov_deg, 0.0, 180.0)?;
                check_count("scan_heads", c.scan_heads, 1, 64)?;
                let returns = Returns {
                    range_noise_m: c.range_noise_m,
                    dropout_probability: c.dropout_probability,
                    min_range_m: c.min_range_m,
                    max_range_m: c.max_range_m,
                };
                check_returns(&returns)?;
                let f = c.horizontal_fov_deg.to_radians();
                let h = c.scan_heads;
                let half_width = (1.25 * f / (2.0 * h as f64)).min(f / 2.0);
                let heads = (0..h)
                    .map(|k| {
                        let kf = k as f64;
                        let centre = if h == 1 {
                            0.0
                        } else {
                            -f / 2.0 + half_width + kf * (f - 2.0 * half_width) / (h - 1) as f64
                        };
                        Head {
                            centre,
                            w1: 2.0 * PI * 97.31 * (1.0 + 0.0617 * kf),
                            w2: -2.0 * PI * 63.17 * (1.0 + 0.0433 * kf),
                            p1: 1.1 * kf,
                            p2: 2.3 * kf + 0.7,
                        }
                    })
                    .collect();
                let pattern = Pattern::Livox {
                    heads,
                    half_width,
                    half_height: c.vertical_fov_deg.to_radians() / 2.0,
                    points: c.points_per_frame,
                };
                (1.0 / c.rate_hz, returns, pattern)
            }
            LidarConfig::Spinning(c) => {
                check("rate_hz", c.rate_hz, 0.1, 1000.0)?;
                check_count("channels", c.channels, 1, 1024)?;
                check("vertical_fov_min_deg", c.vertical_fov_min_deg, -90.0, 90.0)?;
                if c.channels > 1 {
                    check_open("vertical_fov_max_deg", c.vertical_fov_max_deg, c.vertical_fov_min_deg, 90.0)?;
                } else {
                    check("vertical_fov_max_deg", c.vertical_fov_max_deg, c.vertical_fov_min_deg, 90.0)?;
                }
                check_open("horizontal_resolution_deg", c.horizontal_resolution_deg, 0.0, 360.0)?;
                let columns = ((360.0 / c.horizontal_resolution_deg).round() as usize).max(1);
                if columns * c.channels > MAX_POINTS {
                    return Err(SimulationError::config(
                        "lidar.horizontal_resolution_deg",
                        format!("at most {MAX_POINTS} points per frame (channels · 360° / resolution)"),
                        c.horizontal_resolution_deg,
                    ));
                }
                let returns = Returns {
                    range_noise_m: c.range_noise_m,
                    dropout_probability: c.dropout_probability,
                    min_range_m: c.min_range_m,
                    max_range_m: c.max_range_m,
                };
                check_returns(&returns)?;
                let (lo, hi) = (c.vertical_fov_min_deg.to_radians(), c.vertical_fov_max_deg.to_radians());
                let elevations = (0..c.channels)
                    .map(|k| {
                        let e = if c.channels == 1 { lo } else { lo + (hi - lo) * k as f64 / (c.channels - 1) as f64 };
                        (e.sin(), e.cos())
                    })
                    .collect();
                (1.0 / c.rate_hz, returns, Pattern::Spinning { elevations, columns })
            }
        };
        Ok(LidarModel { config: config.clone(), period_s, returns, pattern })
    }

    /// The settings.
    pub fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// Frame period `1 / rate_hz` (s).
    pub fn frame_period_s(&self) -> f64 {
        self.period_s
    }

    /// Firings per frame (before dropouts).
    pub fn points_per_frame(&self) -> usize {
        match &self.pattern {
            Pattern::Livox { points, .. } => *points,
            Pattern::Spinning { elevations, columns } => elevations.len() * columns,
        }
    }

    /// Number of rings (spinning channels, or Livox scan heads).
    pub fn rings(&self) -> usize {
        match &self.pattern {
            Pattern::Livox { heads, .. } => heads.len(),
            Pattern::Spinning { elevations, .. } => elevations.len(),
        }
    }

    /// Returns closer than this are dropped (m).
    pub fn min_range_m(&self) -> f64 {
        self.returns.min_range_m
    }

    /// Returns farther than this are dropped (m).
    pub fn max_range_m(&self) -> f64 {
        self.returns.max_range_m
    }

    /// The firings of frame `frame_index` in time order: offsets, LiDAR-frame directions, rings.
    pub fn firing_pattern(&self, frame_index: u64) -> Vec<Firing> {
        let n = self.points_per_frame();
        let dt = self.period_s / n as f64;
        match &self.pattern {
            Pattern::Livox { heads, half_width, half_height, .. } => {
                let t_frame = frame_index as f64 * self.period_s;
                (0..n)
                    .map(|i| {
                        let time_offset_s = (i as f64 * dt) as f32;
                        let k = i % heads.len();
                        let hd = &heads[k];
                        let tau = t_frame + time_offset_s as f64;
                        let (a1, a2) = (hd.w1 * tau + hd.p1, hd.w2 * tau + hd.p2);
                        let (re, im) = (0.5 * (a1.cos() + a2.cos()), 0.5 * (a1.sin() + a2.sin()));
                        let az = hd.centre + half_width * re;
                        let el = half_height * im;
                        Firing { time_offset_s, direction: direction(az, el), ring: k as u16 }
                    })
                    .collect()
            }
            Pattern::Spinning { elevations, columns } => {
                let c = elevations.len();
                (0..n)
                    .map(|i| {
                        let (j, ch) = (i / c, i % c);
                        let az = PI - 2.0 * PI * j as f64 / *columns as f64;
                        let (se, ce) = elevations[ch];
                        let (sa, ca) = az.sin_cos();
                        Firing {
                            time_offset_s: (i as f64 * dt) as f32,
                            direction: Vector3::new(ce * ca, ce * sa, se),
                            ring: ch as u16,
                        }
                    })
                    .collect()
            }
        }
    }

    /// Scans `scene` during frame `frame_index` starting at `frame_start_s`, with the LiDAR at
    /// `pose_at(t) = T_world_lidar(t)`; `rng` draws the dropouts and range noise.
    pub fn scan(
        &self,
        scene: &dyn RayCaster,
        frame_index: u64,
        frame_start_s: f64,
        pose_at: &(dyn Fn(f64) -> SE3 + Sync),
        rng: &mut ChaCha8Rng,
    ) -> LidarFrame {
        let firings = self.firing_pattern(frame_index);
        let draws: Vec<(f64, f64)> =
            (0..firings.len()).map(|_| (rng.random::<f64>(), rng.sample::<f64, _>(StandardNormal))).collect();
        let r = self.returns;
        let returns: Vec<Option<Return>> = firings
            .par_iter()
            .zip(draws.par_iter())
            .with_min_len(512)
            .map(|(f, &(u, n))| {
                if u < r.dropout_probability {
                    return None;
                }
                let pose = pose_at(frame_start_s + f.time_offset_s as f64);
                let dir_world = pose.rotation.act(&f.direction);
                let hit = scene.cast(&pose.translation, &dir_world, r.max_range_m)?;
                let range = hit.distance + r.range_noise_m * n;
                if !(r.min_range_m..=r.max_range_m).contains(&range) {
                    return None;
                }
                let cos_incidence = (-hit.normal.dot(&dir_world)).clamp(0.0, 1.0);
                let intensity = (hit.albedo * cos_incidence).clamp(0.0, 1.0) as f32;
                Some(((f.direction * range).cast::<f32>(), f.time_offset_s, intensity, f.ring))
            })
            .collect();
        let count = returns.iter().flatten().count();
        let mut frame = LidarFrame {
            stamp_s: frame_start_s,
            points: Vec::with_capacity(count),
            time_offsets_s: Vec::with_capacity(count),
            intensities: Vec::with_capacity(count),
            rings: Vec::with_capacity(count),
        };
        for (p, t, i, ring) in returns.into_iter().flatten() {
            frame.points.push(p);
            frame.time_offsets_s.push(t);
            frame.intensities.push(i);
            frame.rings.push(ring);
        }
        frame
    }
}

/// The unit direction of azimuth `az` and elevation `el` (see the module documentation).
fn direction(az: f64, el: f64) -> Vector3<f64> {
    let (sa, ca) = az.sin_cos();
    let (se, ce) = el.sin_cos();
    Vector3::new(ce * ca, ce * sa, se)
}
