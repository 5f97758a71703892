//! Rig motion: smooth handheld walking and planar ground-robot driving around a closed loop.
//!
//! # Frames and units
//!
//! The world is z-up with the floor at `z = 0`; the rig frame is the IMU frame (x forward, y left,
//! z up). [`Motion::pose`] returns `T_world_rig` (maps rig points into the world). Metres, seconds,
//! radians; the config's angles are in degrees (`*_deg`) because people write them.
//!
//! # The path
//!
//! The scene's waypoints `w_0 … w_{n-1}` (a closed loop on the floor; a repeated last point is
//! dropped) are densified: each leg `w_i → w_{i+1}` is split into `⌈|leg| / h⌉` equal pieces
//! (`h` = `path_smoothing_m`). The points `P_0 … P_{N-1}` are the control points of a periodic,
//! uniform **quintic B-spline** `c(u)`, `u ∈ [0, N)`: on knot interval `i`, with `τ = u - i`,
//!
//! ```text
//! c(u) = Σ_{j=0..5} P_{(i+j-2) mod N} Σ_{k=0..5} M_kj τᵏ,
//! 120 M = [ 1  26  66  26   1  0]   (row k: coefficient of τᵏ, column j: control point)
//!         [-5 -50   0  50   5  0]
//!         [10  20 -60  20  10  0]
//!         [-10 20   0 -20  10  0]
//!         [ 5 -20  30 -20   5  0]
//!         [-1   5 -10  10  -5  1]
//! ```
//!
//! which is C⁴ everywhere, so position, velocity and acceleration (and the heading's rate and
//! acceleration) are continuous at every knot. Straight legs are followed exactly (a B-spline
//! reproduces equally spaced collinear points); a 90° corner is cut by about `h/3`. The curve
//! starts at `c(0) ≈ w_0` and goes towards `w_1`.
//!
//! The curve is parametrized by arc length: `S(u) = ∫₀ᵘ |c'(v)| dv` is tabulated at 8 sub-knots
//! per knot interval with 10-point Gauss–Legendre quadrature, and `u(s)` is found by Newton's
//! method on the same quadrature (to ~1e-14), so the distance travelled `s` and the curve point
//! are consistent to rounding. The loop repeats (`s mod L`) for as long as the duration needs.
//!
//! # The speed profile
//!
//! With the ramp time `T` (`ramp_s`), `ρ = t/T` and the quintic smoothstep
//! `r(ρ) = 10ρ³ - 15ρ⁴ + 6ρ⁵` (`r' = r'' = 0` at both ends), the distance travelled is
//! `s(t) = v T (2.5ρ⁴ - 3ρ⁵ + ρ⁶)` for `t < T` (so `ṡ = v r(ρ)`) and `s(t) = v T/2 + v (t - T)`
//! after. The rig starts at rest with zero acceleration at `t = 0`, so acceleration (and jerk)
//! is continuous from the rest before `t = 0`; for `t < 0` the state is the rest state at `t = 0`.
//! The same `r(ρ)` envelopes every sway term below, so the rig starts moving smoothly.
//!
//! # Handheld
//!
//! With `ψ(t)` the path heading (the direction of `c'`), `e(t) = r(ρ)` the envelope and
//! `A sin(2π f t + φ)` waves of random phase (from the seed):
//!
//! ```text
//! p = [c(u(s)), h] + Rz(ψ) e(t) [surge(t), sway(t), bob(t)]          (world, metres)
//!     surge, bob at the step frequency f_s, sway at the stride frequency f_s/2
//! R = Rz(ψ + e·yaw_look(t)) · Ry(e·pitch(t)) · Rx(e·roll(t))          (T_world_rig rotation)
//!     roll  = A_r (0.65 sin(2π·0.9 f_l t) + 0.35 sin(2π·2.3 f_l t) + 0.15 sin(2π f_s/2 t))
//!     pitch = A_p (0.65 sin(2π·1.1 f_l t) + 0.35 sin(2π·1.9 f_l t) + 0.10 sin(2π f_s t))
//!     yaw   = A_y (0.70 sin(2π·0.55 f_l t) + 0.30 sin(2π·1.4 f_l t) + 0.05 sin(2π f_s/2 t))
//! ```
//!
//! (each look frequency multiplier is jittered by ±15 % from the seed, phases are uniform), so
//! the rig turns 10–30° about all three axes every few seconds — enough to make a hand-eye
//! calibration observable — on top of the step-frequency jitter of a walk.
//!
//! # Ground robot
//!
//! `p = [c(u(s)), h]`, `R = Rz(ψ)`: planar, roll = pitch = 0, the yaw follows the path.
//!
//! # Derivatives
//!
//! Everything is evaluated with second-order Taylor jets in `t` (value, first and second
//! derivative), through the chain rule of the arc-length map
//! (`u̇ = ṡ/|c'|`, `ü = (s̈ - (c'·c''/|c'|) u̇²)/|c'|`), so [`MotionState`] is analytic:
//! `velocity = ṗ`, `acceleration = p̈` (world), and with ZYX angles `(φ, θ, ψ)` the body rate
//! `ω = [φ̇ - ψ̇ sin θ, θ̇ cos φ + ψ̇ cos θ sin φ, ψ̇ cos θ cos φ - θ̇ sin φ]` (rig frame), i.e.
//! `Ṙ = R ω^`.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{SE3, SO3};
use serde::{Deserialize, Serialize};

use super::SimulationError;

/// Dotted path of the motion settings in the simulation config.
const FIELD: &str = "motion";

/// How the rig moves (serde: `kind = "handheld" | "ground_robot"`, other fields as the variant).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionConfig {
    /// A person walking with the rig in hand.
    Handheld(HandheldConfig),
    /// A wheeled robot on a flat floor.
    GroundRobot(GroundRobotConfig),
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig::Handheld(HandheldConfig::default())
    }
}

/// Handheld walking (see the module doc for the model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HandheldConfig {
    /// Walking speed along the path, m/s (default 1.2; people walk at 1.0–1.5).
    pub speed_mps: f64,
    /// Height of the rig above the floor, m (default 1.4).
    pub height_m: f64,
    /// Step frequency, Hz (default 1.9): vertical bob and forward surge at this frequency,
    /// lateral sway at half of it.
    pub step_frequency_hz: f64,
    /// Vertical bob amplitude, m (default 0.025).
    pub bob_amplitude_m: f64,
    /// Lateral sway amplitude, m (default 0.025).
    pub sway_amplitude_m: f64,
    /// Forward surge amplitude, m (default 0.01).
    pub surge_amplitude_m: f64,
    /// Roll amplitude `A_r`, degrees (default 10).
    pub roll_amplitude_deg: f64,
    /// Pitch amplitude `A_p`, degrees (default 10).
    pub pitch_amplitude_deg: f64,
    /// Yaw look-around amplitude `A_y` on top of the path heading, degrees (default 20).
    pub yaw_amplitude_deg: f64,
    /// Base frequency `f_l` of the look-around rotations, Hz (default 0.2).
    pub look_frequency_hz: f64,
    /// Time to reach the walking speed from rest, s (default 1.5).
    pub ramp_s: f64,
    /// Control-point spacing `h` of the path spline, m (default 1.0; corners are cut by ~h/3).
    pub path_smoothing_m: f64,
}

impl Default for HandheldConfig {
    fn default() -> Self {
        Self {
            speed_mps: 1.2,
            height_m: 1.4,
            step_frequency_hz: 1.9,
            bob_amplitude_m: 0.025,
            sway_amplitude_m: 0.025,
            surge_amplitude_m: 0.01,
            roll_amplitude_deg: 10.0,
            pitch_amplitude_deg: 10.0,
            yaw_amplitude_deg: 20.0,
            look_frequency_hz: 0.2,
            ramp_s: 1.5,
            path_smoothing_m: 1.0,
        }
    }
}

/// Planar ground-robot driving (see the module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundRobotConfig {
    /// Driving speed along the path, m/s (default 0.8).
    pub speed_mps: f64,
    /// Height of the rig (IMU) above the floor, m (default 0.3).
    pub height_m: f64,
    /// Time to reach the driving speed from rest, s (default 2.0).
    pub ramp_s: f64,
    /// Control-point spacing `h` of the path spline, m (default 1.0).
    pub path_smoothing_m: f64,
}

impl Default for GroundRobotConfig {
    fn default() -> Self {
        Self { speed_mps: 0.8, height_m: 0.3, ramp_s: 2.0, path_smoothing_m: 1.0 }
    }
}

/// The rig's state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionState {
    /// `T_world_rig`.
    pub pose: SE3,
    /// Velocity of the rig origin, world frame, m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration of the rig origin, world frame, m/s² (gravity not included).
    pub acceleration: Vector3<f64>,
    /// Angular velocity `ω` with `Ṙ_world_rig = R ω^`, rig (body) frame, rad/s.
    pub angular_velocity: Vector3<f64>,
}

/// A smooth rig motion around a closed loop (see the module doc).
#[derive(Clone, Debug)]
pub struct Motion {
    config: MotionConfig,
    duration_s: f64,
    curve: LoopCurve,
    speed: f64,
    height: f64,
    ramp: f64,
    sway: Option<Sway>,
}

impl Motion {
    /// Builds the motion along the closed waypoint loop `path` (x, y on the floor, metres) for
    /// `duration_s` seconds; `seed` draws the sway phases and frequency jitter.
    ///
    /// Errors name the setting (`motion.speed_mps`, `path`, `duration_s`, …) when a value is
    /// out of range, or when the path has fewer than 3 distinct points or folds back on itself.
    pub fn new(
        config: &MotionConfig,
        path: &[Vector2<f64>],
        duration_s: f64,
        seed: u64,
    ) -> Result<Motion, SimulationError> {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(SimulationError::config("duration_s", "a positive, finite duration in seconds", duration_s));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (speed, height, ramp, smoothing, sway) = match config {
            MotionConfig::Handheld(c) => {
                check_range("speed_mps", c.speed_mps, 0.0, false, 3.0, "a walking speed in (0, 3] m/s")?;
                check_range("height_m", c.height_m, 0.0, true, 3.0, "a height in [0, 3] m")?;
                check_range("step_frequency_hz", c.step_frequency_hz, 0.0, false, 4.0, "a frequency in (0, 4] Hz")?;
                check_range("bob_amplitude_m", c.bob_amplitude_m, 0.0, true, 0.2, "an amplitude in [0, 0.2] m")?;
                check_range("sway_amplitude_m", c.sway_amplitude_m, 0.0, true, 0.2, "an amplitude in [0, 0.2] m")?;
                check_range("surge_amplitude_m", c.surge_amplitude_m, 0.0, true, 0.2, "an amplitude in [0, 0.2] m")?;
                check_range("roll_amplitude_deg", c.roll_amplitude_deg, 0.0, true, 45.0, "an angle in [0, 45]°")?;
                check_range("pitch_amplitude_deg", c.pitch_amplitude_deg, 0.0, true, 45.0, "an angle in [0, 45]°")?;
                check_range("yaw_amplitude_deg", c.yaw_amplitude_deg, 0.0, true, 90.0, "an angle in [0, 90]°")?;
                check_range("look_frequency_hz", c.look_frequency_hz, 0.0, false, 2.0, "a frequency in (0, 2] Hz")?;
                check_range("ramp_s", c.ramp_s, 0.0, false, 60.0, "a ramp time in (0, 60] s")?;
                check_range("path_smoothing_m", c.path_smoothing_m, 0.0, false, 20.0, "a spacing in (0, 20] m")?;
                let sway = Sway::draw(c, &mut rng);
                (c.speed_mps, c.height_m, c.ramp_s, c.path_smoothing_m, Some(sway))
            }
            MotionConfig::GroundRobot(c) => {
                check_range("speed_mps", c.speed_mps, 0.0, false, 5.0, "a driving speed in (0, 5] m/s")?;
                check_range("height_m", c.height_m, 0.0, true, 3.0, "a height in [0, 3] m")?;
                check_range("ramp_s", c.ramp_s, 0.0, false, 60.0, "a ramp time in (0, 60] s")?;
                check_range("path_smoothing_m", c.path_smoothing_m, 0.0, false, 20.0, "a spacing in (0, 20] m")?;
                (c.speed_mps, c.height_m, c.ramp_s, c.path_smoothing_m, None)
            }
        };
        let curve = LoopCurve::new(path, smoothing)?;
        Ok(Motion { config: config.clone(), duration_s, curve, speed, height, ramp, sway })
    }

    /// The configuration this motion was built from.
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }

    /// The duration given to [`Motion::new`], seconds. The motion is defined beyond it (it
    /// keeps going around the loop) and before 0 (at rest).
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Length of one lap of the smoothed loop, metres.
    pub fn loop_length_m(&self) -> f64 {
        self.curve.length
    }

    /// Distance travelled along the smoothed path by time `t` (sway excluded), metres.
    pub fn distance_at(&self, t: f64) -> f64 {
        self.progress(t).v
    }

    /// `T_world_rig` at `t` (seconds, finite).
    pub fn pose(&self, t: f64) -> SE3 {
        self.state(t).pose
    }

    /// Pose, velocity, acceleration and body angular velocity at `t` (seconds, finite); the
    /// rest state at `t = 0` for `t < 0`.
    pub fn state(&self, t: f64) -> MotionState {
        let t = t.max(0.0);
        let s = self.progress(t);
        let (c, dc) = self.curve.point_jets(s);
        // Heading ψ = atan2(c'_y, c'_x) of the curve tangent (defined at rest too).
        let heading = Jet::atan2(dc[1], dc[0]);
        let mut px = c[0];
        let mut py = c[1];
        let mut pz = Jet::constant(self.height);
        let (mut roll, mut pitch, mut yaw) = (Jet::constant(0.0), Jet::constant(0.0), heading);
        if let Some(sw) = &self.sway {
            let e = smoothstep_jet(t, self.ramp);
            let dx = e * Wave::sum(&sw.surge, t);
            let dy = e * Wave::sum(&sw.sway, t);
            let dz = e * Wave::sum(&sw.bob, t);
            let (sn, cs) = (heading.sin(), heading.cos());
            px = px + cs * dx - sn * dy;
            py = py + sn * dx + cs * dy;
            pz = pz + dz;
            roll = e * Wave::sum(&sw.roll, t);
            pitch = e * Wave::sum(&sw.pitch, t);
            yaw = yaw + e * Wave::sum(&sw.yaw, t);
        }
        let q = UnitQuaternion::from_euler_angles(roll.v, pitch.v, yaw.v);
        let (sr, cr) = roll.v.sin_cos();
        let (sp, cp) = pitch.v.sin_cos();
        let angular_velocity =
            Vector3::new(roll.d - yaw.d * sp, pitch.d * cr + yaw.d * cp * sr, yaw.d * cp * cr - pitch.d * sr);
        MotionState {
            pose: SE3::new(SO3::from_quaternion(q), Vector3::new(px.v, py.v, pz.v)),
            velocity: Vector3::new(px.d, py.d, pz.d),
            acceleration: Vector3::new(px.dd, py.dd, pz.dd),
            angular_velocity,
        }
    }

    /// The distance travelled `s(t)` as a jet (see "The speed profile").
    fn progress(&self, t: f64) -> Jet {
        let (v, big_t) = (self.speed, self.ramp);
        if t <= 0.0 {
            Jet::constant(0.0)
        } else if t < big_t {
            let r = t / big_t;
            let r2 = r * r;
            let r3 = r2 * r;
            Jet {
                v: v * big_t * r2 * r2 * (2.5 - 3.0 * r + r2),
                d: v * r3 * (10.0 - 15.0 * r + 6.0 * r2),
                dd: v / big_t * r2 * (30.0 - 60.0 * r + 30.0 * r2),
            }
        } else {
            Jet { v: v * big_t * 0.5 + v * (t - big_t), d: v, dd: 0.0 }
        }
    }
}

/// Checks `lo < x ≤ hi` (or `lo ≤ x ≤ hi` with `lo_inclusive`) and finiteness.
fn check_range(
    name: &str,
    x: f64,
    lo: f64,
    lo_inclusive: bool,
    hi: f64,
    expected: &str,
) -> Result<(), SimulationError> {
    let above = if lo_inclusive { x >= lo } else { x > lo };
    if x.is_finite() && above && x <= hi {
        Ok(())
    } else {
        Err(SimulationError::config(format!("{FIELD}.{name}"), expected, x))
    }
}

/// The smoothstep envelope `r(t/T)` as a jet (1 after `T`).
fn smoothstep_jet(t: f64, big_t: f64) -> Jet {
    if t <= 0.0 {
        Jet::constant(0.0)
    } else if t < big_t {
        let r = t / big_t;
        let r2 = r * r;
        Jet {
            v: r2 * r * (10.0 - 15.0 * r + 6.0 * r2),
            d: r2 * (30.0 - 60.0 * r + 30.0 * r2) / big_t,
            dd: r * (60.0 - 180.0 * r + 120.0 * r2) / (big_t * big_t),
        }
    } else {
        Jet::constant(1.0)
    }
}

/// A sinusoid `A sin(ω t + φ)`.
#[derive(Clone, Copy, Debug)]
struct Wave {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

impl Wave {
    /// `Σ A sin(ω t + φ)` as a jet in `t`.
    fn sum(waves: &[Wave], t: f64) -> Jet {
        let mut out = Jet::constant(0.0);
        for w in waves {
            let (s, c) = (w.omega * t + w.phase).sin_cos();
            out.v += w.amplitude * s;
            out.d += w.amplitude * w.omega * c;
            out.dd -= w.amplitude * w.omega * w.omega * s;
        }
        out
    }
}

/// The handheld sway waves (metres for offsets, radians for angles).
#[derive(Clone, Debug)]
struct Sway {
    surge: Vec<Wave>,
    sway: Vec<Wave>,
    bob: Vec<Wave>,
    roll: Vec<Wave>,
    pitch: Vec<Wave>,
    yaw: Vec<Wave>,
}

impl Sway {
    fn draw(c: &HandheldConfig, rng: &mut ChaCha8Rng) -> Sway {
        use std::f64::consts::TAU;
        let step = TAU * c.step_frequency_hz;
        let look = TAU * c.look_frequency_hz;
        let mut phase = || rng.random_range(0.0..TAU);
        let gait = phase();
        let stride = phase();
        let surge = vec![Wave { amplitude: c.surge_amplitude_m, omega: step, phase: gait }];
        let bob = vec![Wave { amplitude: c.bob_amplitude_m, omega: step, phase: gait + 0.5 * std::f64::consts::PI }];
        let sway = vec![Wave { amplitude: c.sway_amplitude_m, omega: 0.5 * step, phase: stride }];
        let look_waves = |amplitude_deg: f64, terms: [(f64, f64); 2], gait_term: (f64, f64), rng: &mut ChaCha8Rng| {
            let a = amplitude_deg.to_radians();
            let mut waves: Vec<Wave> = terms
                .iter()
                .map(|&(weight, multiplier)| Wave {
                    amplitude: a * weight,
                    omega: look * multiplier * rng.random_range(0.85..1.15),
                    phase: rng.random_range(0.0..TAU),
                })
                .collect();
            waves.push(Wave {
                amplitude: a * gait_term.0,
                omega: step * gait_term.1,
                phase: rng.random_range(0.0..TAU),
            });
            waves
        };
        let roll = look_waves(c.roll_amplitude_deg, [(0.65, 0.9), (0.35, 2.3)], (0.15, 0.5), rng);
        let pitch = look_waves(c.pitch_amplitude_deg, [(0.65, 1.1), (0.35, 1.9)], (0.10, 1.0), rng);
        let yaw = look_waves(c.yaw_amplitude_deg, [(0.70, 0.55), (0.30, 1.4)], (0.05, 0.5), rng);
        Sway { surge, sway, bob, roll, pitch, yaw }
    }
}

/// A second-order Taylor jet in time: value, first and second derivative.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Jet {
    v: f64,
    d: f64,
    dd: f64,
}

impl Jet {
    fn constant(v: f64) -> Jet {
        Jet { v, d: 0.0, dd: 0.0 }
    }

    fn sin(self) -> Jet {
        let (s, c) = self.v.sin_cos();
        Jet { v: s, d: c * self.d, dd: c * self.dd - s * self.d * self.d }
    }

    fn cos(self) -> Jet {
        let (s, c) = self.v.sin_cos();
        Jet { v: c, d: -s * self.d, dd: -s * self.dd - c * self.d * self.d }
    }

    /// `atan2(y, x)` with `ψ̇ = (x ẏ - y ẋ)/(x² + y²)` and its derivative.
    fn atan2(y: Jet, x: Jet) -> Jet {
        let n = x.v * y.d - y.v * x.d;
        let nd = x.v * y.dd - y.v * x.dd;
        let den = x.v * x.v + y.v * y.v;
        let den_d = 2.0 * (x.v * x.d + y.v * y.d);
        Jet { v: y.v.atan2(x.v), d: n / den, dd: (nd * den - n * den_d) / (den * den) }
    }
}

impl std::ops::Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet { v: self.v + o.v, d: self.d + o.d, dd: self.dd + o.dd }
    }
}

impl std::ops::Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        Jet { v: self.v - o.v, d: self.d - o.d, dd: self.dd - o.dd }
    }
}

impl std::ops::Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet { v: self.v * o.v, d: self.d * o.v + self.v * o.d, dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd }
    }
}

/// Basis matrix of the uniform quintic B-spline times 120: row k is the coefficient of `τᵏ`.
const QUINTIC: [[f64; 6]; 6] = [
    [1.0, 26.0, 66.0, 26.0, 1.0, 0.0],
    [-5.0, -50.0, 0.0, 50.0, 5.0, 0.0],
    [10.0, 20.0, -60.0, 20.0, 10.0, 0.0],
    [-10.0, 20.0, 0.0, -20.0, 10.0, 0.0],
    [5.0, -20.0, 30.0, -20.0, 5.0, 0.0],
    [-1.0, 5.0, -10.0, 10.0, -5.0, 1.0],
];

/// 10-point Gauss–Legendre nodes on `[-1, 1]` (positive half) and weights.
const GL_X: [f64; 5] = [
    0.148_874_338_981_631_2,
    0.433_395_394_129_247_2,
    0.679_409_568_299_024_4,
    0.865_063_366_688_984_5,
    0.973_906_528_517_171_7,
];
const GL_W: [f64; 5] = [
    0.295_524_224_714_752_9,
    0.269_266_719_309_996_3,
    0.219_086_362_515_982,
    0.149_451_349_150_580_6,
    0.066_671_344_308_688_1,
];

/// Sub-knots per knot interval in the arc-length table.
const SUB: usize = 8;

/// The periodic quintic B-spline of the densified loop, with its arc-length table.
#[derive(Clone, Debug)]
struct LoopCurve {
    /// Power-basis coefficients of each knot interval (see `interval_coefficients`).
    coefficients: Vec<[Vector2<f64>; 6]>,
    /// Arc length at the sub-knots `u = m / SUB`, `m = 0 … N·SUB` (last = `length`).
    table: Vec<f64>,
    length: f64,
}

impl LoopCurve {
    fn new(path: &[Vector2<f64>], spacing: f64) -> Result<LoopCurve, SimulationError> {
        if let Some(k) = path.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(SimulationError::config("path", "finite waypoints", format!("waypoint {k} = {:?}", path[k])));
        }
        let mut way: Vec<Vector2<f64>> = path.to_vec();
        if way.len() > 1 && (way[0] - way[way.len() - 1]).norm() < 1e-9 {
            way.pop();
        }
        if way.len() < 3 {
            return Err(SimulationError::config(
                "path",
                "a closed loop of at least 3 distinct waypoints",
                format!("{} waypoints", way.len()),
            ));
        }
        let n = way.len();
        let mut points = Vec::new();
        for i in 0..n {
            let (a, b) = (way[i], way[(i + 1) % n]);
            let leg = (b - a).norm();
            if leg < 1e-3 {
                return Err(SimulationError::config(
                    "path",
                    "consecutive waypoints at least 1 mm apart",
                    format!("waypoints {i} and {} are {leg} m apart", (i + 1) % n),
                ));
            }
            let pieces = ((leg / spacing).ceil() as usize).max(1);
            if points.len() + pieces > 1_000_000 {
                return Err(SimulationError::config(
                    "motion.path_smoothing_m",
                    "a spacing giving at most 1e6 spline points",
                    spacing,
                ));
            }
            points.extend((0..pieces).map(|k| a + (b - a) * (k as f64 / pieces as f64)));
        }
        let coefficients = (0..points.len()).map(|i| Self::interval_coefficients(&points, i)).collect();
        let mut curve = LoopCurve { coefficients, table: Vec::new(), length: 0.0 };
        // The tangent must never vanish (a path that folds back on itself would give a cusp).
        let segments = curve.coefficients.len();
        let mut min_speed = f64::INFINITY;
        let mut max_speed: f64 = 0.0;
        for i in 0..segments {
            for k in 0..=32 {
                let sp = curve.derivative(i, k as f64 / 32.0).norm();
                min_speed = min_speed.min(sp);
                max_speed = max_speed.max(sp);
            }
        }
        if !min_speed.is_finite() || min_speed <= 0.05 * max_speed.max(1e-12) {
            return Err(SimulationError::config(
                "path",
                "a loop that does not fold back on itself (no U-turn sharper than the smoothing)",
                format!("tangent speed ratio {:.3}", min_speed / max_speed),
            ));
        }
        let mut table = Vec::with_capacity(segments * SUB + 1);
        let mut acc = 0.0;
        table.push(0.0);
        for i in 0..segments {
            for m in 0..SUB {
                let a = m as f64 / SUB as f64;
                acc += curve.arc(i, a, a + 1.0 / SUB as f64);
                table.push(acc);
            }
        }
        curve.length = acc;
        curve.table = table;
        Ok(curve)
    }

    /// The power-basis coefficients `A_k` of interval `i`, `c(τ) = Σ_k A_k τᵏ`, with
    /// `A_k = Σ_j M_kj P_{(i+j-2) mod N} / 120`.
    fn interval_coefficients(points: &[Vector2<f64>], i: usize) -> [Vector2<f64>; 6] {
        let n = points.len();
        let mut a = [Vector2::zeros(); 6];
        for (k, row) in QUINTIC.iter().enumerate() {
            for (j, m) in row.iter().enumerate() {
                a[k] += points[(i + j + n - 2) % n] * (m / 120.0);
            }
        }
        a
    }

    /// `c'(τ)` on interval `i` (Horner).
    fn derivative(&self, i: usize, tau: f64) -> Vector2<f64> {
        let a = &self.coefficients[i];
        (((a[5] * (5.0 * tau) + a[4] * 4.0) * tau + a[3] * 3.0) * tau + a[2] * 2.0) * tau + a[1]
    }

    /// `c, c', c'', c'''` at `τ` on interval `i`.
    fn derivatives(&self, i: usize, tau: f64) -> [Vector2<f64>; 4] {
        let a = &self.coefficients[i];
        let t = tau;
        let c0 = ((((a[5] * t + a[4]) * t + a[3]) * t + a[2]) * t + a[1]) * t + a[0];
        let c1 = self.derivative(i, tau);
        let c2 = ((a[5] * (20.0 * t) + a[4] * 12.0) * t + a[3] * 6.0) * t + a[2] * 2.0;
        let c3 = (a[5] * (60.0 * t) + a[4] * 24.0) * t + a[3] * 6.0;
        [c0, c1, c2, c3]
    }

    /// `∫_a^b |c'(τ)| dτ` on interval `i` (10-point Gauss–Legendre).
    fn arc(&self, i: usize, a: f64, b: f64) -> f64 {
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        let mut sum = 0.0;
        for (x, w) in GL_X.iter().zip(GL_W) {
            sum += w * (self.derivative(i, mid - half * x).norm() + self.derivative(i, mid + half * x).norm());
        }
        sum * half
    }

    /// The curve point and tangent `c(u(s(t)))`, `c'(u(s(t)))` as jets in `t` (per axis).
    fn point_jets(&self, s: Jet) -> ([Jet; 2], [Jet; 2]) {
        let sm = s.v.rem_euclid(self.length);
        // Sub-knot interval containing sm.
        let m = match self.table.partition_point(|&x| x <= sm) {
            0 => 0,
            k => (k - 1).min(self.table.len() - 2),
        };
        let (i, sub) = (m / SUB, m % SUB);
        let a = sub as f64 / SUB as f64;
        let b = a + 1.0 / SUB as f64;
        let (s_a, s_b) = (self.table[m], self.table[m + 1]);
        let mut tau = a + (sm - s_a) / (s_b - s_a) * (b - a);
        for _ in 0..12 {
            let f = s_a + self.arc(i, a, tau) - sm;
            let step = f / self.derivative(i, tau).norm();
            tau = (tau - step).clamp(a, b);
            // Quadratic convergence: the next error is ~1e-16 once a step is below 1e-8.
            if step.abs() < 1e-8 {
                break;
            }
        }
        let [c, d1, d2, d3] = self.derivatives(i, tau);
        let speed = d1.norm();
        let u_d = s.d / speed;
        let u_dd = (s.dd - d1.dot(&d2) / speed * u_d * u_d) / speed;
        let jet = |k: usize, p: &Vector2<f64>, p1: &Vector2<f64>, p2: &Vector2<f64>| Jet {
            v: p[k],
            d: p1[k] * u_d,
            dd: p2[k] * u_d * u_d + p1[k] * u_dd,
        };
        ([jet(0, &c, &d1, &d2), jet(1, &c, &d1, &d2)], [jet(0, &d1, &d2, &d3), jet(1, &d1, &d2, &d3)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vector2<f64>> {
        vec![Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 6.0), Vector2::new(0.0, 6.0)]
    }

    #[test]
    fn spline_is_c4_across_knots() {
        let c = LoopCurve::new(&square(), 1.0).unwrap();
        let n = c.coefficients.len();
        for i in 0..n {
            let left = c.derivatives(i, 1.0);
            let right = c.derivatives((i + 1) % n, 0.0);
            for k in 0..4 {
                assert!((left[k] - right[k]).norm() < 1e-12, "interval {i}, derivative {k}");
            }
        }
    }

    #[test]
    fn straight_legs_are_followed() {
        let c = LoopCurve::new(&square(), 1.0).unwrap();
        // Interval 5 is centred on control points 3..8, all on the first leg (y = 0).
        let [p, d, ..] = c.derivatives(5, 0.3);
        assert!(p.y.abs() < 1e-12 && (d - Vector2::new(1.0, 0.0)).norm() < 1e-12);
        let perimeter = 32.0;
        assert!(c.length < perimeter && c.length > perimeter - 2.0, "{}", c.length);
    }

    #[test]
    fn arc_length_inversion_is_consistent() {
        let c = LoopCurve::new(&square(), 1.0).unwrap();
        let mut previous: Option<Vector2<f64>> = None;
        let h = 1e-3;
        for k in 0..30_000 {
            let s = k as f64 * h;
            let (p, _) = c.point_jets(Jet { v: s, d: 1.0, dd: 0.0 });
            let p = Vector2::new(p[0].v, p[1].v);
            if let Some(q) = previous {
                assert!(((p - q).norm() - h).abs() < 1e-9, "s = {s}");
            }
            previous = Some(p);
        }
    }
}
