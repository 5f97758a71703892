//! Camera image rendering: a global-shutter mono8 camera that ray-casts a [`RayCaster`] scene
//! through a [`CameraModel`] (pinhole with lens distortion), with a simple light model, sensor
//! noise, auto exposure, vignetting and motion blur.
//!
//! # Geometry
//!
//! The camera frame is optical (z forward, x right, y down). Pixel `(col, row)` has its centre at
//! `uv = (col, row)` (the OpenCV convention of [`CameraModel`]: integer coordinates are pixel
//! centres, the image spans `[-0.5, width - 0.5] × [-0.5, height - 0.5]`). With
//! `supersampling = n`, each pixel is the box-filtered average of an `n × n` grid of samples at
//! `uv + ((i + ½)/n − ½, (j + ½)/n − ½)`. The ray of a sample is [`CameraModel::unproject`] of
//! its `uv` (the undistorted direction `(x, y, 1)`, normalized), rotated and shifted into the
//! world by `T_world_camera` and cast against the scene up to `max_range_m` (sub-samples use the
//! pixel centre's ray plus the inverse projection Jacobian times their offset, exact to a few
//! thousandths of a pixel). Samples whose pixel
//! cannot be undistorted (outside the region where the lens model is invertible) and rays that
//! hit nothing see the background. Rays are computed once, in [`CameraRenderer::new`].
//!
//! # Radiometry (units: "radiance units", electrons, DN)
//!
//! Surfaces are Lambertian with albedo `ρ ∈ [0, 1]` ([`SurfaceHit::albedo`]). The irradiance at
//! a hit point `p` with normal `n` is
//!
//! ```text
//! E(p) = illumination · ( ambient + Σ_k I_k · V_k(p) · max(0, n·l̂_k) / max(r_k², r_min²) )
//!        + I_h · max(0, a·d̂)^beam_exponent · max(0, n·l̂_h) / max(r_h², r_min²)
//! ```
//!
//! * `ambient`: uniform, direction-free light;
//! * the headlamp (intensity `I_h`) sits on the camera at `headlamp.offset_m` (camera frame) and
//!   points along the optical axis `a`; `d̂` is the unit vector from the lamp to `p`, `l̂_h` the
//!   unit vector from `p` to the lamp and `r_h` their distance (`cos θ / r²` falloff times a
//!   `cos^beam_exponent` beam profile);
//! * point lights `k` (e.g. ceiling lamps; intensity `I_k`, world position) with `l̂_k`, `r_k`
//!   as for the headlamp, and visibility `V_k ∈ {0, 1}` from a shadow ray when
//!   `lighting.shadows` is on (otherwise 1);
//! * `r_min = 0.05 m` keeps the inverse-square law finite at contact;
//! * `illumination` scales the environment's light, ambient and point lights (1 = normal,
//!   0.05–0.2 = a poorly lit interior); the headlamp is the rig's own light and is not scaled
//!   (it is off by default, `headlamp.intensity = 0`).
//!
//! With the defaults (ambient 1, `electrons_per_unit_radiance` 8000, full well 10 000 e⁻), a
//! mid-grey (albedo 0.5) surface in normal light is about 102 DN at gain 1, so the auto exposure
//! (target 100 DN) runs near unit gain at `illumination = 1`.
//!
//! An intensity `I` is the irradiance at 1 m on the beam axis of a surface facing the light. The
//! radiance leaving `p` is `L = ρ · E(p)` (the Lambertian `1/π` is folded into the units: an
//! albedo-1 surface under unit irradiance has unit radiance). Rays that hit nothing see
//! `L = illumination · background_radiance`.
//!
//! # Sensor (image formation, in order)
//!
//! 1. Optics: a sample's radiance is weighted by the vignetting `1 − v · (1 − cos⁴ θ)`, `θ` the
//!    angle of its ray from the optical axis, `v = vignetting ∈ [0, 1]` (0 = off, 1 = the full
//!    `cos⁴` law). The pixel signal `S` is the mean of its samples (over the sub-pixel grid and
//!    the sub-exposures, below).
//! 2. Exposure: the expected photo-electron count is
//!    `μ_e = S · electrons_per_unit_radiance · s_exp` (`s_exp ≤ 1` from auto exposure,
//!    below). `electrons_per_unit_radiance` is the sensitivity at the nominal (longest)
//!    exposure.
//! 3. Shot noise: `e = μ_e + √μ_e · N(0, 1)` (the Gaussian approximation of Poisson statistics,
//!    variance = signal), clipped to `[0, full_well_electrons]` (pixel saturation).
//! 4. Read noise: `+ N(0, σ_r²)` electrons with `σ_r = read_noise_dn / g₀`, where
//!    `g₀ = 255 / full_well_electrons` DN per electron is the base conversion gain (a full well
//!    is 255 DN at gain 1). Read noise is added before the analog gain, so raising the gain
//!    amplifies it too.
//! 5. Analog gain `G ≥ 1` and 8-bit quantization: `DN = clamp(round(G · g₀ · e), 0, 255)`.
//!
//! With `sensor.noise = false`, steps 3–4 are skipped (an ideal sensor, still saturated and
//! quantized).
//!
//! # Auto exposure and gain
//!
//! With `sensor.auto_exposure` on (the default), each frame is metered on its noise-free signal:
//! `m = mean over all pixels of g₀ · S · electrons_per_unit_radiance` (DN at nominal exposure and
//! gain 1). If `m > target_mean_dn` the exposure is shortened, `s_exp = target_mean_dn / m`,
//! `G = 1`; otherwise `s_exp = 1` and `G = min(target_mean_dn / m, max_gain)` (`max_gain` when
//! `m = 0`). So bright scenes are exposed down, and dark scenes keep their normal brightness by
//! gain — fewer photo-electrons, amplified: low light means *noisy* images, with the SNR falling
//! as `√(illumination)` (shot-noise limited) or faster (read-noise limited) — until the gain hits
//! `max_gain`, below which images also get darker. With `auto_exposure` off, `s_exp = 1` and
//! `G = sensor.gain` for every frame (dark images in low light). The shortened exposure does not
//! shorten the motion blur (a simplification: blur always spans `exposure_time_s`). The meter
//! has no memory (no convergence over frames).
//!
//! # Time and motion blur
//!
//! The shutter is global; `stamp_s` (camera clock) is the middle of the exposure. With
//! `motion_blur_samples = N > 1`, the signal is averaged over `N` sub-exposures at
//! `stamp_s + ((k + ½)/N − ½) · exposure_time_s`, `k = 0..N`, each rendered with its own pose
//! `pose_at(t) = T_world_camera(t)`; with `N = 1` the pose at `stamp_s` is used. The cost is
//! `supersampling² · N` ray casts per pixel (plus one shadow ray per point light and cast if
//! shadows are on).
//!
//! # Determinism
//!
//! [`CameraRenderer::render`] draws one `u64` from the caller's RNG per frame; row `r` then draws
//! its noise from `ChaCha8Rng::seed_from_u64(seed)` on stream `r`, in column order. Rows are
//! rendered in parallel (rayon) but the bytes depend only on the seed, never on the scheduling;
//! the auto-exposure mean is summed per row, then over rows in order.

use super::{RayCaster, SimulationError, SurfaceHit};
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use rigcal_engine::SE3;
use rigcal_factors::camera_model::{CameraModel, Distortion};
use rigcal_io::bag::{CameraInfo, Header, Image};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Prefix of the field names in [`SimulationError::Config`] errors of a [`CameraConfig`].
pub const CONFIG_PREFIX: &str = "camera";

/// Largest accepted image width or height (pixels).
pub const MAX_DIMENSION: u32 = 8192;

/// Largest number of cached sub-pixel rays, `width · height · supersampling²` (about 270 MB).
pub const MAX_RAY_SAMPLES: u64 = 1 << 25;

/// Distances below this (metres) count as this in the inverse-square law of the lights.
pub const MIN_LIGHT_DISTANCE_M: f64 = 0.05;

/// Offset (metres) of shadow-ray origins from the surface, along its normal.
const SHADOW_EPSILON_M: f64 = 1e-6;

/// The lens distortion model of a [`DistortionConfig`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistortionModel {
    /// No distortion (no coefficients).
    None,
    /// Radial-tangential (OpenCV `plumb_bob`, Kalibr `radtan`): `[k1, k2, p1, p2]` or
    /// `[k1, k2, p1, p2, k3]`.
    #[serde(alias = "radial_tangential", alias = "plumb_bob")]
    Radtan,
    /// Equidistant fisheye (OpenCV `fisheye`, Kalibr `equidistant`): `[k1, k2, k3, k4]`.
    #[serde(alias = "fisheye")]
    Equidistant,
}

/// Lens distortion of the simulated camera (formulas in
/// [`rigcal_factors::camera_model`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistortionConfig {
    /// The model.
    pub model: DistortionModel,
    /// Its coefficients, in the order of [`DistortionModel`]'s variants.
    #[serde(default)]
    pub coefficients: Vec<f64>,
}

impl Default for DistortionConfig {
    fn default() -> Self {
        Self { model: DistortionModel::None, coefficients: Vec::new() }
    }
}

impl DistortionConfig {
    /// The [`Distortion`] of this config; `prefix` is the dotted path of this config for errors.
    pub fn to_distortion(&self, prefix: &str) -> Result<Distortion, SimulationError> {
        let field = format!("{prefix}.coefficients");
        let c = &self.coefficients;
        if let Some(bad) = c.iter().find(|v| !v.is_finite()) {
            return Err(SimulationError::config(field, "finite coefficients", bad));
        }
        let count_error = |expected: &str| SimulationError::config(&field, expected, format!("{} values", c.len()));
        match self.model {
            DistortionModel::None => {
                if c.is_empty() {
                    Ok(Distortion::None)
                } else {
                    Err(count_error("no coefficients for model `none`"))
                }
            }
            DistortionModel::Radtan => match c.len() {
                4 | 5 => Ok(Distortion::RadialTangential {
                    k1: c[0],
                    k2: c[1],
                    p1: c[2],
                    p2: c[3],
                    k3: c.get(4).copied().unwrap_or(0.0),
                }),
                _ => Err(count_error("4 coefficients [k1, k2, p1, p2] (or 5 with k3) for model `radtan`")),
            },
            DistortionModel::Equidistant => match c.len() {
                4 => Ok(Distortion::Equidistant { k1: c[0], k2: c[1], k3: c[2], k4: c[3] }),
                _ => Err(count_error("4 coefficients [k1, k2, k3, k4] for model `equidistant`")),
            },
        }
    }
}

/// A light on the rig, at the camera, shining along the optical axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadlampConfig {
    /// Irradiance at 1 m on the beam axis (radiance units; 0 = off, the default). Not scaled by
    /// `illumination`.
    pub intensity: f64,
    /// Lamp position in the camera frame (metres).
    pub offset_m: [f64; 3],
    /// Beam profile exponent: the intensity falls as `cos^beam_exponent` of the angle off the
    /// optical axis (0 = isotropic over the front half-space).
    pub beam_exponent: f64,
}

impl Default for HeadlampConfig {
    fn default() -> Self {
        Self { intensity: 0.0, offset_m: [0.0; 3], beam_exponent: 2.0 }
    }
}

/// An isotropic point light fixed in the world (a ceiling lamp).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointLight {
    /// World position (metres).
    pub position_m: [f64; 3],
    /// Irradiance at 1 m of a surface facing the light (radiance units).
    pub intensity: f64,
}

/// The light model (see the module documentation for the formula).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightingConfig {
    /// Uniform ambient irradiance (radiance units).
    pub ambient: f64,
    /// The light on the rig.
    pub headlamp: HeadlampConfig,
    /// Lights fixed in the world.
    pub point_lights: Vec<PointLight>,
    /// Whether point lights cast shadows (one shadow ray per light and sample).
    pub shadows: bool,
}

impl Default for LightingConfig {
    fn default() -> Self {
        Self { ambient: 1.0, headlamp: HeadlampConfig::default(), point_lights: Vec::new(), shadows: true }
    }
}

/// The image sensor: sensitivity, noise and gain (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Whether to add shot and read noise (off: an ideal sensor, still quantized).
    pub noise: bool,
    /// Pixel capacity (electrons); 255 DN at gain 1.
    pub full_well_electrons: f64,
    /// Photo-electrons per unit radiance at the nominal exposure.
    pub electrons_per_unit_radiance: f64,
    /// Read noise standard deviation in DN at gain 1 (it scales with the gain).
    pub read_noise_dn: f64,
    /// Auto exposure and gain (on) or the fixed `gain` (off).
    pub auto_exposure: bool,
    /// Mean image brightness the auto exposure aims at (DN).
    pub target_mean_dn: f64,
    /// Largest analog gain of the auto exposure (16 = 24 dB).
    pub max_gain: f64,
    /// The analog gain when `auto_exposure` is off.
    pub gain: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            noise: true,
            full_well_electrons: 10_000.0,
            electrons_per_unit_radiance: 8_000.0,
            read_noise_dn: 0.5,
            auto_exposure: true,
            target_mean_dn: 100.0,
            max_gain: 16.0,
            gain: 1.0,
        }
    }
}

/// Settings of a simulated camera (serde, every field optional with the defaults below).
///
/// Errors of [`CameraConfig::validate`] name fields as `camera.<field>`
/// ([`CONFIG_PREFIX`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width (pixels; default 640).
    pub width: u32,
    /// Image height (pixels; default 480).
    pub height: u32,
    /// Focal length along x (pixels; default 460).
    pub fx: f64,
    /// Focal length along y (pixels; default 460).
    pub fy: f64,
    /// Principal point column (pixels; default `(width − 1)/2` of 640 = 319.5).
    pub cx: f64,
    /// Principal point row (pixels; default 239.5).
    pub cy: f64,
    /// Lens distortion (default none).
    pub distortion: DistortionConfig,
    /// Frame rate (Hz; default 20). The renderer does not use it; recorders do.
    pub rate_hz: f64,
    /// Scale of the environment's light (ambient, point lights, background; not the headlamp):
    /// 1 = normal (the default), 0.05–0.2 = poor light.
    pub illumination: f64,
    /// Exposure duration (seconds; default 0.01): the span of the motion blur. At most the
    /// frame period `1 / rate_hz`.
    pub exposure_time_s: f64,
    /// Sub-exposures averaged for motion blur (1 = none, the default; at most 64).
    pub motion_blur_samples: u32,
    /// Sub-pixel grid per axis for anti-aliasing (1–4; default 2, i.e. 2×2).
    pub supersampling: u32,
    /// Vignetting strength in `[0, 1]` (0 = off, the default; 1 = the `cos⁴` law).
    pub vignetting: f64,
    /// Longest ray (metres; default 100).
    pub max_range_m: f64,
    /// Radiance of rays that hit nothing (default 0, black).
    pub background_radiance: f64,
    /// The light model.
    pub lighting: LightingConfig,
    /// The sensor.
    pub sensor: SensorConfig,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 460.0,
            fy: 460.0,
            cx: 319.5,
            cy: 239.5,
            distortion: DistortionConfig::default(),
            rate_hz: 20.0,
            illumination: 1.0,
            exposure_time_s: 0.01,
            motion_blur_samples: 1,
            supersampling: 2,
            vignetting: 0.0,
            max_range_m: 100.0,
            background_radiance: 0.0,
            lighting: LightingConfig::default(),
            sensor: SensorConfig::default(),
        }
    }
}

/// `Ok` if `value` is finite and at least `min` (`strict`: above `min`).
fn check_min(field: &str, value: f64, min: f64, strict: bool) -> Result<(), SimulationError> {
    let ok = value.is_finite() && if strict { value > min } else { value >= min };
    if ok {
        Ok(())
    } else {
        let relation = if strict { ">" } else { "≥" };
        Err(SimulationError::config(
            format!("{CONFIG_PREFIX}.{field}"),
            format!("a finite value {relation} {min}"),
            value,
        ))
    }
}

fn check_finite3(field: &str, v: &[f64; 3]) -> Result<(), SimulationError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(SimulationError::config(format!("{CONFIG_PREFIX}.{field}"), "three finite values", format!("{v:?}")))
    }
}

impl CameraConfig {
    /// Checks every setting; the error names the first bad one (`camera.fx`).
    pub fn validate(&self) -> Result<(), SimulationError> {
        let p = CONFIG_PREFIX;
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_DIMENSION {
                return Err(SimulationError::config(format!("{p}.{name}"), format!("1..={MAX_DIMENSION} pixels"), v));
            }
        }
        check_min("fx", self.fx, 0.0, true)?;
        check_min("fy", self.fy, 0.0, true)?;
        check_min("cx", self.cx, f64::NEG_INFINITY, false)?;
        check_min("cy", self.cy, f64::NEG_INFINITY, false)?;
        self.distortion.to_distortion(&format!("{p}.distortion"))?;
        check_min("rate_hz", self.rate_hz, 0.0, true)?;
        check_min("illumination", self.illumination, 0.0, false)?;
        check_min("exposure_time_s", self.exposure_time_s, 0.0, false)?;
        if self.exposure_time_s > 1.0 / self.rate_hz {
            return Err(SimulationError::config(
                format!("{p}.exposure_time_s"),
                format!("at most the frame period 1 / rate_hz = {} s", 1.0 / self.rate_hz),
                self.exposure_time_s,
            ));
        }
        if !(1..=64).contains(&self.motion_blur_samples) {
            return Err(SimulationError::config(
                format!("{p}.motion_blur_samples"),
                "1..=64",
                self.motion_blur_samples,
            ));
        }
        if !(1..=4).contains(&self.supersampling) {
            return Err(SimulationError::config(format!("{p}.supersampling"), "1..=4", self.supersampling));
        }
        let samples = u64::from(self.width) * u64::from(self.height) * u64::from(self.supersampling).pow(2);
        if samples > MAX_RAY_SAMPLES {
            return Err(SimulationError::config(
                format!("{p}.supersampling"),
                format!("width · height · supersampling² ≤ {MAX_RAY_SAMPLES}"),
                format!("{} ({}×{}, supersampling {})", samples, self.width, self.height, self.supersampling),
            ));
        }
        if !(0.0..=1.0).contains(&self.vignetting) {
            return Err(SimulationError::config(format!("{p}.vignetting"), "a value in [0, 1]", self.vignetting));
        }
        check_min("max_range_m", self.max_range_m, 0.0, true)?;
        check_min("background_radiance", self.background_radiance, 0.0, false)?;

        let l = &self.lighting;
        check_min("lighting.ambient", l.ambient, 0.0, false)?;
        check_min("lighting.headlamp.intensity", l.headlamp.intensity, 0.0, false)?;
        check_min("lighting.headlamp.beam_exponent", l.headlamp.beam_exponent, 0.0, false)?;
        check_finite3("lighting.headlamp.offset_m", &l.headlamp.offset_m)?;
        for (i, light) in l.point_lights.iter().enumerate() {
            check_finite3(&format!("lighting.point_lights[{i}].position_m"), &light.position_m)?;
            check_min(&format!("lighting.point_lights[{i}].intensity"), light.intensity, 0.0, false)?;
        }

        let s = &self.sensor;
        check_min("sensor.full_well_electrons", s.full_well_electrons, 0.0, true)?;
        check_min("sensor.electrons_per_unit_radiance", s.electrons_per_unit_radiance, 0.0, true)?;
        check_min("sensor.read_noise_dn", s.read_noise_dn, 0.0, false)?;
        check_min("sensor.target_mean_dn", s.target_mean_dn, 0.0, true)?;
        if s.target_mean_dn > 255.0 {
            return Err(SimulationError::config(
                format!("{p}.sensor.target_mean_dn"),
                "a value in (0, 255]",
                s.target_mean_dn,
            ));
        }
        check_min("sensor.max_gain", s.max_gain, 1.0, false)?;
        check_min("sensor.gain", s.gain, 0.0, true)?;
        Ok(())
    }
}

/// An 8-bit single-channel image (`mono8`), row-major: pixel `(x, y)` is `data[y · width + x]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GrayImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width · height` bytes, row by row.
    pub data: Vec<u8>,
}

fn encode_error(format: &str, e: image::ImageError) -> SimulationError {
    SimulationError::Output { path: PathBuf::from(format!("<in-memory {format}>")), message: e.to_string() }
}

impl GrayImage {
    /// The value of pixel `(x, y)` (column, row), `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<u8> {
        if x < self.width && y < self.height {
            self.data.get(y as usize * self.width as usize + x as usize).copied()
        } else {
            None
        }
    }

    /// The image as PNG bytes (8-bit grayscale).
    pub fn to_png(&self) -> Result<Vec<u8>, SimulationError> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&self.data, self.width, self.height, image::ExtendedColorType::L8)
            .map_err(|e| encode_error("PNG", e))?;
        Ok(out)
    }

    /// The image as baseline JPEG bytes (grayscale) at `quality` 1–100 (an error outside).
    pub fn to_jpeg(&self, quality: u8) -> Result<Vec<u8>, SimulationError> {
        use image::ImageEncoder;
        if !(1..=100).contains(&quality) {
            return Err(SimulationError::config("jpeg_quality", "1..=100", quality));
        }
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
            .write_image(&self.data, self.width, self.height, image::ExtendedColorType::L8)
            .map_err(|e| encode_error("JPEG", e))?;
        Ok(out)
    }

    /// A `sensor_msgs/msg/Image` (`mono8`, `step = width`) with `header`.
    pub fn to_ros_image(&self, header: Header) -> Image {
        Image {
            header,
            height: self.height,
            width: self.width,
            encoding: "mono8".to_string(),
            is_bigendian: false,
            step: self.width,
            data: self.data.clone(),
        }
    }
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedImage {
    /// Mid-exposure stamp (seconds, camera clock).
    pub stamp_s: f64,
    /// The pixels.
    pub image: GrayImage,
    /// Analog gain applied (≥ 1 under auto exposure).
    pub gain: f64,
    /// Exposure relative to the nominal one (`s_exp ≤ 1`; below 1 when auto exposure darkened a
    /// bright scene).
    pub exposure_scale: f64,
}

/// The pose-dependent quantities of one sub-exposure.
struct SubExposure {
    origin: Vector3<f64>,
    rotation: Matrix3<f64>,
    lamp_position: Vector3<f64>,
    lamp_axis: Vector3<f64>,
}

/// Renders [`RenderedImage`]s of a [`RayCaster`] scene (see the module documentation).
#[derive(Clone, Debug)]
pub struct CameraRenderer {
    config: CameraConfig,
    model: CameraModel,
    /// Undistorted normalized `(x, y)` of every sample, `[row][col][sub-sample]`; NaN where the
    /// lens model cannot be inverted.
    rays: Vec<[f32; 2]>,
}

impl CameraRenderer {
    /// A renderer for `config` (validated; the error names the bad field).
    pub fn new(config: &CameraConfig) -> Result<Self, SimulationError> {
        config.validate()?;
        let distortion = config.distortion.to_distortion(&format!("{CONFIG_PREFIX}.distortion"))?;
        let model = CameraModel::new(config.fx, config.fy, config.cx, config.cy, distortion).map_err(|e| {
            SimulationError::config(format!("{CONFIG_PREFIX}.distortion.coefficients"), "a valid camera model", e)
        })?;
        let n = config.supersampling as usize;
        let (w, h) = (config.width as usize, config.height as usize);
        let offsets: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / n as f64 - 0.5).collect();
        let mut rays = vec![[f32::NAN; 2]; w * h * n * n];
        rays.par_chunks_mut(w * n * n).enumerate().for_each(|(row, out)| {
            for col in 0..w {
                let out = &mut out[col * n * n..(col + 1) * n * n];
                let centre = Vector2::new(col as f64, row as f64);
                // Sub-samples from the pixel centre's ray and the inverse of the projection
                // Jacobian `∂uv/∂(x, y)` there (the second-order error at ±⅓ px is a few
                // thousandths of a pixel for strong lenses); samples are undistorted one by one where that fails.
                let linear = model.unproject(&centre).ok().and_then(|r| {
                    let jac = model.project(&r).ok()?.d_point.fixed_columns::<2>(0).into_owned();
                    Some((r.xy(), jac.try_inverse()?))
                });
                for (j, dv) in offsets.iter().enumerate() {
                    for (i, du) in offsets.iter().enumerate() {
                        let delta = Vector2::new(*du, *dv);
                        let xy = match linear {
                            Some((xy, inv)) if n > 1 => Some(xy + inv * delta),
                            Some((xy, _)) => Some(xy),
                            None => model.unproject(&(centre + delta)).ok().map(|r| r.xy()),
                        };
                        if let Some(xy) = xy {
                            out[j * n + i] = [xy.x as f32, xy.y as f32];
                        }
                    }
                }
            }
        });
        Ok(Self { config: config.clone(), model, rays })
    }

    /// The camera model (intrinsics and distortion) the images are rendered with.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// The (validated) configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// Image width (pixels).
    pub fn width(&self) -> u32 {
        self.config.width
    }

    /// Image height (pixels).
    pub fn height(&self) -> u32 {
        self.config.height
    }

    /// Frame period `1 / rate_hz` (seconds).
    pub fn frame_period_s(&self) -> f64 {
        1.0 / self.config.rate_hz
    }

    /// The intrinsics as a ROS `sensor_msgs/msg/CameraInfo` at `stamp_s` in `frame_id` (the
    /// optical frame): `k = [fx 0 cx; 0 fy cy; 0 0 1]`, `r = I`, `p = [k | 0]`, and
    /// `distortion_model` `plumb_bob` with `d = [k1, k2, p1, p2, k3]` (zeros without distortion)
    /// or `equidistant` with `d = [k1, k2, k3, k4]`.
    pub fn camera_info(&self, stamp_s: f64, frame_id: &str) -> CameraInfo {
        let m = &self.model;
        let (fx, fy, cx, cy) = (m.fx(), m.fy(), m.cx(), m.cy());
        let (distortion_model, d) = match *m.distortion() {
            Distortion::None => ("plumb_bob", vec![0.0; 5]),
            Distortion::RadialTangential { k1, k2, p1, p2, k3 } => ("plumb_bob", vec![k1, k2, p1, p2, k3]),
            Distortion::Equidistant { k1, k2, k3, k4 } => ("equidistant", vec![k1, k2, k3, k4]),
        };
        CameraInfo {
            header: Header::new(stamp_s, frame_id),
            height: self.config.height,
            width: self.config.width,
            distortion_model: distortion_model.to_string(),
            d,
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x: 0,
            binning_y: 0,
            roi: Default::default(),
        }
    }

    /// Renders the frame at `stamp_s` (mid-exposure, camera clock) of `scene` seen from
    /// `pose_at(t) = T_world_camera(t)`, drawing one seed from `rng` for its noise.
    pub fn render(
        &self,
        scene: &dyn RayCaster,
        pose_at: &(dyn Fn(f64) -> SE3 + Sync),
        stamp_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> RenderedImage {
        let seed: u64 = rng.random();
        let c = &self.config;
        let (w, h) = (c.width as usize, c.height as usize);
        let n2 = (c.supersampling * c.supersampling) as usize;
        let blur = c.motion_blur_samples as usize;
        let lamp = &c.lighting.headlamp;
        let lamp_offset = Vector3::from(lamp.offset_m);
        let subs: Vec<SubExposure> = (0..blur)
            .map(|k| {
                let t = if blur == 1 {
                    stamp_s
                } else {
                    stamp_s + ((k as f64 + 0.5) / blur as f64 - 0.5) * c.exposure_time_s
                };
                let pose = pose_at(t);
                let rotation = pose.rotation.matrix();
                SubExposure {
                    origin: pose.translation,
                    rotation,
                    lamp_position: pose.translation + rotation * lamp_offset,
                    lamp_axis: rotation.column(2).into_owned(),
                }
            })
            .collect();
        let weight = 1.0 / (n2 * blur) as f64;

        // Pass 1: the noise-free signal S of every pixel (radiance units), and per-row sums.
        let mut signal = vec![0.0f64; w * h];
        let row_sums: Vec<f64> = signal
            .par_chunks_mut(w)
            .enumerate()
            .map(|(row, out)| {
                let rays = &self.rays[row * w * n2..(row + 1) * w * n2];
                let mut sum = 0.0;
                for (col, px) in out.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for r in &rays[col * n2..(col + 1) * n2] {
                        if r[0].is_nan() {
                            acc += c.illumination * c.background_radiance * blur as f64;
                            continue;
                        }
                        let d_cam = Vector3::new(f64::from(r[0]), f64::from(r[1]), 1.0).normalize();
                        let vignette = 1.0 - c.vignetting * (1.0 - d_cam.z.powi(4));
                        for sub in &subs {
                            acc += vignette * self.radiance(scene, sub, &(sub.rotation * d_cam));
                        }
                    }
                    *px = acc * weight;
                    sum += *px;
                }
                sum
            })
            .collect();

        // Exposure and gain.
        let s = &c.sensor;
        let g0 = 255.0 / s.full_well_electrons;
        let epu = s.electrons_per_unit_radiance;
        let (exposure_scale, gain) = if s.auto_exposure {
            let total: f64 = row_sums.iter().sum();
            let metered = g0 * epu * total / (w * h) as f64;
            if metered.is_nan() || metered <= 0.0 {
                (1.0, s.max_gain) // black frame: full gain
            } else if metered.is_infinite() {
                (1.0, 1.0) // cannot be metered: saturated
            } else if metered > s.target_mean_dn {
                (s.target_mean_dn / metered, 1.0)
            } else {
                (1.0, (s.target_mean_dn / metered).min(s.max_gain))
            }
        } else {
            (1.0, s.gain)
        };

        // Pass 2: noise, gain and quantization, one RNG stream per row.
        let read_sigma_e = s.read_noise_dn / g0;
        let dn_per_e = gain * g0;
        let mut data = vec![0u8; w * h];
        data.par_chunks_mut(w).zip(signal.par_chunks(w)).enumerate().for_each(|(row, (out, sig))| {
            let mut row_rng = ChaCha8Rng::seed_from_u64(seed);
            row_rng.set_stream(row as u64);
            for (px, &sv) in out.iter_mut().zip(sig) {
                // Bounded so that the shot noise of an overflowing signal stays finite.
                let mu = sv * epu * exposure_scale;
                let mu = if mu.is_nan() { 0.0 } else { mu.clamp(0.0, 1e300) };
                let e = if s.noise {
                    let shot: f64 = row_rng.sample(StandardNormal);
                    let read: f64 = row_rng.sample(StandardNormal);
                    (mu + mu.sqrt() * shot).clamp(0.0, s.full_well_electrons) + read_sigma_e * read
                } else {
                    mu.min(s.full_well_electrons)
                };
                // `as u8` saturates (and maps NaN to 0).
                *px = (dn_per_e * e).round().clamp(0.0, 255.0) as u8;
            }
        });

        RenderedImage { stamp_s, image: GrayImage { width: c.width, height: c.height, data }, gain, exposure_scale }
    }

    /// Radiance seen along the unit world direction `dir` from
    /// sub-exposure `sub`.
    fn radiance(&self, scene: &dyn RayCaster, sub: &SubExposure, dir: &Vector3<f64>) -> f64 {
        let c = &self.config;
        match scene.cast(&sub.origin, dir, c.max_range_m) {
            None => c.illumination * c.background_radiance,
            Some(hit) => {
                let albedo = if hit.albedo.is_finite() { hit.albedo.clamp(0.0, 1.0) } else { 0.0 };
                if albedo == 0.0 {
                    return 0.0;
                }
                albedo * self.irradiance(scene, sub, &hit)
            }
        }
    }

    /// Irradiance at a surface hit.
    fn irradiance(&self, scene: &dyn RayCaster, sub: &SubExposure, hit: &SurfaceHit) -> f64 {
        let l = &self.config.lighting;
        let min_r2 = MIN_LIGHT_DISTANCE_M * MIN_LIGHT_DISTANCE_M;
        let mut environment = l.ambient;
        let mut e = 0.0;
        if l.headlamp.intensity > 0.0 {
            let to_lamp = sub.lamp_position - hit.point;
            let r2 = to_lamp.norm_squared();
            if r2 > 0.0 {
                let r = r2.sqrt();
                let cos_surface = hit.normal.dot(&to_lamp) / r;
                let cos_beam = -sub.lamp_axis.dot(&to_lamp) / r;
                if cos_surface > 0.0 && cos_beam > 0.0 {
                    let beam =
                        if l.headlamp.beam_exponent == 0.0 { 1.0 } else { cos_beam.powf(l.headlamp.beam_exponent) };
                    e += l.headlamp.intensity * beam * cos_surface / r2.max(min_r2);
                }
            }
        }
        let environment_lights = if self.config.illumination > 0.0 { &l.point_lights[..] } else { &[] };
        for light in environment_lights {
            if light.intensity <= 0.0 {
                continue;
            }
            let to_light = Vector3::from(light.position_m) - hit.point;
            let r2 = to_light.norm_squared();
            if r2 <= 0.0 {
                continue;
            }
            let r = r2.sqrt();
            let dir = to_light / r;
            let cos_surface = hit.normal.dot(&dir);
            if cos_surface.is_nan() || cos_surface <= 0.0 {
                continue;
            }
            if l.shadows {
                let origin = hit.point + hit.normal * SHADOW_EPSILON_M;
                let reach = r - 2.0 * SHADOW_EPSILON_M;
                if reach > 0.0 && scene.cast(&origin, &dir, reach).is_some() {
                    continue;
                }
            }
            environment += light.intensity * cos_surface / r2.max(min_r2);
        }
        self.config.illumination * environment + e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The linearized sub-sample rays agree with exact undistortion.
    #[test]
    fn sub_sample_rays_match_exact_undistortion() {
        let cases = [
            (DistortionModel::Radtan, vec![-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05], 458.0),
            (DistortionModel::Equidistant, vec![-0.013, 0.02, -0.012, 0.003], 380.0),
            (DistortionModel::None, vec![], 460.0),
        ];
        for (model, coefficients, f) in cases {
            let config = CameraConfig {
                width: 160,
                height: 120,
                fx: f / 4.0,
                fy: f / 4.0,
                cx: 79.5,
                cy: 59.5,
                distortion: DistortionConfig { model, coefficients },
                supersampling: 3,
                ..CameraConfig::default()
            };
            let r = CameraRenderer::new(&config).unwrap();
            let n = 3;
            let mut worst = 0.0f64;
            for row in 0..120 {
                for col in 0..160 {
                    for j in 0..n {
                        for i in 0..n {
                            let off = |k: usize| (k as f64 + 0.5) / n as f64 - 0.5;
                            let uv = Vector2::new(col as f64 + off(i), row as f64 + off(j));
                            let cached = r.rays[((row * 160 + col) * n + j) * n + i];
                            let ray = Vector3::new(f64::from(cached[0]), f64::from(cached[1]), 1.0);
                            let back = r.model.project_point(&ray).unwrap();
                            worst = worst.max((back - uv).norm());
                        }
                    }
                }
            }
            assert!(worst < 5e-3, "{model:?}: sub-sample ray off by {worst} px");
        }
    }
}
