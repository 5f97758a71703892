//! The projection overlay: LiDAR points as depth-coloured discs over the greyed image.
//!
//! [`render_overlay`] projects the points ([`project_points`]), culls hidden ones with the
//! splat-block z-buffer ([`z_buffer_visibility`]), and draws each visible point as a filled
//! disc of radius [`OverlayOptions::point_radius_px`] coloured by its depth, far points first so
//! that nearer discs lie on top. The image underneath is turned to grey (Rec. 601 luma) and
//! dimmed ([`OverlayOptions::background_brightness`]) so that the colours of the points stand
//! out. A good calibration shows the discs' colour steps on the image's object outlines (poles,
//! car edges, building corners); a rotation error shifts them all, a translation error shifts
//! near points more than far ones.
//!
//! # Colour map
//!
//! Depth `z` is mapped to `s = (far − z) / (far − near)` clamped to `[0, 1]` and coloured with
//! Google's Turbo map (Mikhailov 2019, "Turbo, an improved rainbow colormap for visualization"):
//! near points red, far points blue, perceptually ordered. [`turbo`] evaluates the published
//! degree-5 polynomial approximation of the Turbo look-up table (Ruofei Du's GLSL version,
//! max error below 1/255 per channel):
//!
//! ```text
//! c(s) = a0 + a1 s + a2 s² + a3 s³ + a4 s⁴ + a5 s⁵   per channel, clamped to [0, 1]
//! ```
//!
//! `near` and `far` are [`OverlayOptions::depth_range_m`], or by default the 2nd and 98th
//! percentiles of the visible points' depths (robust to a few very near / far returns).
//!
//! The PNG is encoded in memory ([`encode_png`]) so that the caller writes it atomically
//! with `rigcal::output` ([`write_overlay_png`] for a single file).

use std::path::Path;

use image::{ImageEncoder, Rgb, RgbImage};
use nalgebra::Vector3;
use rigcal_engine::lie::SE3;
use rigcal_factors::camera_model::CameraModel;

use super::projection::{project_points, z_buffer_visibility, ProjectedPoint, ZBufferOptions};
use super::VisualizeError;

/// Turbo polynomial coefficients `a0 … a5` per channel (red, green, blue).
const TURBO: [[f64; 6]; 3] = [
    [0.13572138, 4.61539260, -42.66032258, 132.13108234, -152.94239396, 59.28637943],
    [0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604],
    [0.10667330, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973],
];

/// The Turbo colour of `s` in `[0, 1]` (clamped; NaN gives the colour of 0) as 8-bit RGB
/// (module documentation).
pub fn turbo(s: f64) -> [u8; 3] {
    let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) };
    TURBO.map(|a| {
        let c = a.iter().rev().fold(0.0, |acc, &k| acc * s + k);
        (c.clamp(0.0, 1.0) * 255.0).round() as u8
    })
}

/// How the overlay is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayOptions {
    /// Radius of a point's disc, pixels.
    pub point_radius_px: f64,
    /// Brightness of the greyed image under the points, `0` (black) to `1` (full).
    pub background_brightness: f64,
    /// Depths coloured red and blue, metres; `None` for the 2nd / 98th percentiles.
    pub depth_range_m: Option<(f64, f64)>,
    /// The occlusion test.
    pub z_buffer: ZBufferOptions,
}

impl Default for OverlayOptions {
    /// Discs of radius 2 px over the image at 60 % brightness, automatic depth range.
    fn default() -> Self {
        Self {
            point_radius_px: 2.0,
            background_brightness: 0.6,
            depth_range_m: None,
            z_buffer: ZBufferOptions::default(),
        }
    }
}

/// What [`render_overlay`] drew.
#[derive(Clone, Debug)]
pub struct Overlay {
    /// The image with the points.
    pub image: RgbImage,
    /// Points that project into the image.
    pub projected: usize,
    /// Of those, points drawn (visible by the z-buffer).
    pub visible: usize,
    /// The depth range of the colour map, metres (red, blue).
    pub depth_range_m: (f64, f64),
}

/// The `q`-quantile (0–1) of `values` (sorted in place), by the nearest rank.
fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let k = ((values.len().saturating_sub(1)) as f64 * q).round() as usize;
    values.get(k).copied().unwrap_or(f64::NAN)
}

/// Draws the LiDAR-frame points over `image` through `t_lidar_camera` and `camera` (module
/// documentation). Errors when the options are invalid, the image is empty or no point is
/// visible.
pub fn render_overlay(
    image: &RgbImage,
    points_lidar: &[Vector3<f64>],
    t_lidar_camera: &SE3,
    camera: &CameraModel,
    options: &OverlayOptions,
) -> Result<Overlay, VisualizeError> {
    let (width, height) = image.dimensions();
    if width == 0 || height == 0 {
        return Err(VisualizeError::EmptyImage { width, height });
    }
    let r = options.point_radius_px;
    if !(r.is_finite() && (0.0..=50.0).contains(&r)) {
        return Err(VisualizeError::InvalidOption { name: "point_radius_px", value: r, expected: "0 to 50" });
    }
    let b = options.background_brightness;
    if !(0.0..=1.0).contains(&b) {
        return Err(VisualizeError::InvalidOption { name: "background_brightness", value: b, expected: "0 to 1" });
    }
    let projected = project_points(points_lidar, t_lidar_camera, camera, width, height);
    let visibility = z_buffer_visibility(&projected, width, height, &options.z_buffer)?;
    let mut visible: Vec<ProjectedPoint> =
        projected.iter().zip(&visibility).filter(|(_, v)| **v).map(|(p, _)| *p).collect();
    if visible.is_empty() {
        return Err(VisualizeError::NothingVisible { points: points_lidar.len(), width, height });
    }
    let (near, far) = match options.depth_range_m {
        Some((near, far)) => {
            if !(near.is_finite() && far.is_finite() && far > near) {
                return Err(VisualizeError::InvalidOption {
                    name: "depth_range_m (far)",
                    value: far,
                    expected: "finite near < far",
                });
            }
            (near, far)
        }
        None => {
            let mut depths: Vec<f64> = visible.iter().map(|p| p.depth).collect();
            let near = quantile(&mut depths, 0.02);
            let far = quantile(&mut depths, 0.98);
            (near, if far > near { far } else { near + 1.0 })
        }
    };
    let mut out = RgbImage::new(width, height);
    for (dst, src) in out.pixels_mut().zip(image.pixels()) {
        let [red, green, blue] = src.0;
        let luma = 0.299 * f64::from(red) + 0.587 * f64::from(green) + 0.114 * f64::from(blue);
        let g = (luma * b).round().clamp(0.0, 255.0) as u8;
        *dst = Rgb([g, g, g]);
    }
    // Far first, so nearer discs are drawn over farther ones.
    visible.sort_by(|a, b| b.depth.total_cmp(&a.depth));
    let reach = r.ceil() as i64;
    let r2 = r * r;
    for p in &visible {
        let colour = Rgb(turbo((far - p.depth) / (far - near)));
        let (cu, cv) = (p.uv.x.round() as i64, p.uv.y.round() as i64);
        for dv in -reach..=reach {
            for du in -reach..=reach {
                let (u, v) = (cu + du, cv + dv);
                if u < 0 || v < 0 || u >= i64::from(width) || v >= i64::from(height) {
                    continue;
                }
                let (dx, dy) = (u as f64 - p.uv.x, v as f64 - p.uv.y);
                if dx * dx + dy * dy <= r2.max(0.25) {
                    out.put_pixel(u as u32, v as u32, colour);
                }
            }
        }
    }
    Ok(Overlay { image: out, projected: projected.len(), visible: visible.len(), depth_range_m: (near, far) })
}

/// Encodes an RGB image as PNG bytes.
pub fn encode_png(image: &RgbImage) -> Result<Vec<u8>, VisualizeError> {
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(image.as_raw(), image.width(), image.height(), image::ExtendedColorType::Rgb8)
        .map_err(|e| VisualizeError::Encode { what: "PNG", message: e.to_string() })?;
    Ok(bytes)
}

/// Writes `image` as a PNG file atomically (a temporary file, then a rename).
pub fn write_overlay_png(path: &Path, image: &RgbImage) -> Result<(), VisualizeError> {
    let bytes = encode_png(image)?;
    crate::output::write_atomic(path, &bytes).map_err(|source| VisualizeError::Io { path: path.to_path_buf(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbo_runs_from_dark_blue_to_dark_red() {
        // (The polynomial's very ends are dark; blue and red dominate from 0.1 / up to 0.9.)
        let [r0, _, b0] = turbo(0.1);
        let [r1, _, b1] = turbo(0.9);
        assert!(b0 > r0 && r1 > b1, "{:?} {:?}", turbo(0.1), turbo(0.9));
        let [_, g_mid, _] = turbo(0.5);
        assert!(g_mid > 200, "the middle of Turbo is bright green-yellow: {:?}", turbo(0.5));
        assert_eq!(turbo(-3.0), turbo(0.0));
        assert_eq!(turbo(7.0), turbo(1.0));
    }
}
