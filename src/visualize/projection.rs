//! LiDAR points into the image, and the z-buffer that keeps only the points the camera sees.
//!
//! # Accumulating scans
//!
//! [`accumulate_scans`] brings scans taken at LiDAR poses `T_world_lidar(i)` into the LiDAR
//! frame at the image's time, `T_world_lidar(ref)`:
//! `p_ref = T_world_lidar(ref)⁻¹ · T_world_lidar(i) · p_i`. A single scan is the case of one
//! scan whose pose equals the reference (identity, say).
//!
//! # Projection
//!
//! [`project_points`] maps `p_c = T_lidar_camera⁻¹ p_l` and keeps the points with
//! `z_c > min_depth` whose pixel `π(p_c)` (through the [`CameraModel`], with its distortion)
//! lies in `[0, width − 1] × [0, height − 1]`, i.e. within the pixel centres, so that the
//! nearest pixel and the four bilinear neighbours exist. For a distorted model, points far
//! outside the field of view can fold back into the image (the radial polynomial is not
//! monotonic beyond its calibrated range); those are dropped by requiring that the normalized
//! coordinates `(x/z, y/z)` stay within [`MAX_TAN_HALF_FOV`].
//!
//! # Z-buffer (splat-block depth test)
//!
//! LiDAR points are sparse samples, not surfaces, so a per-pixel z-buffer of single pixels
//! lets background points shine through the gaps between the rows of a nearer object. Instead
//! [`z_buffer_visibility`] treats each point as a square splat of `(2r + 1)²` pixels
//! (`r` = [`ZBufferOptions::splat_radius_px`], larger than half the spacing between LiDAR rows
//! in the image):
//!
//! 1. every projected point writes its depth `z_c` into each pixel of its block, keeping the
//!    minimum: `Z(q) = min { z_j : q in block(j) }`;
//! 2. point `i` at nearest pixel `q_i` is visible when
//!    `z_i − Z(q_i) ≤ max(abs_tolerance_m, rel_tolerance · z_i)`.
//!
//! Points of the same surface differ little in depth and pass the tolerance; a point behind a
//! nearer object whose splats cover its pixel fails it. The price is that at grazing angles
//! (far ground) a point may be culled by a slightly nearer neighbouring row when the depth step
//! between rows exceeds the tolerance; the tolerance trades this against leaks.

use nalgebra::{Vector2, Vector3};
use rigcal_engine::lie::SE3;
use rigcal_factors::camera_model::{CameraModel, Distortion};

use super::VisualizeError;

/// Largest `|x/z|`, `|y/z|` of a point projected through a distorted model (about 80° off
/// axis); beyond it the distortion polynomial is not trusted.
pub const MAX_TAN_HALF_FOV: f64 = 6.0;

/// One LiDAR scan with the LiDAR's pose when it was taken.
#[derive(Clone, Copy, Debug)]
pub struct LidarScan<'a> {
    /// `T_world_lidar` at the scan's time.
    pub t_world_lidar: SE3,
    /// The scan's points in the LiDAR frame.
    pub points: &'a [Vector3<f64>],
}

/// A LiDAR point that projects into the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedPoint {
    /// Index of the point in the list given to [`project_points`].
    pub index: usize,
    /// Pixel coordinates `(u, v)`.
    pub uv: Vector2<f64>,
    /// Depth `z_c` in the camera frame, metres.
    pub depth: f64,
}

impl ProjectedPoint {
    /// The nearest pixel `(column, row)`.
    pub fn pixel(&self) -> (usize, usize) {
        (self.uv.x.round() as usize, self.uv.y.round() as usize)
    }
}

/// The z-buffer's splat size and depth tolerance (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZBufferOptions {
    /// Half-side `r` of a point's square splat, pixels (0 = per-pixel test).
    pub splat_radius_px: usize,
    /// Absolute depth tolerance, metres.
    pub abs_tolerance_m: f64,
    /// Depth tolerance relative to the point's depth.
    pub rel_tolerance: f64,
}

impl Default for ZBufferOptions {
    /// `r = 3` px (KITTI's HDL-64E rows are about 5 px apart at 10 m in a 720 px focal length
    /// image), 0.3 m or 10 % of the depth.
    fn default() -> Self {
        Self { splat_radius_px: 3, abs_tolerance_m: 0.3, rel_tolerance: 0.1 }
    }
}

/// Brings `scans` into the LiDAR frame at `t_world_lidar_ref` (module documentation), in scan
/// order then point order.
pub fn accumulate_scans(scans: &[LidarScan<'_>], t_world_lidar_ref: &SE3) -> Vec<Vector3<f64>> {
    let ref_inv = t_world_lidar_ref.inverse();
    let mut out = Vec::with_capacity(scans.iter().map(|s| s.points.len()).sum());
    for scan in scans {
        let t = ref_inv.compose(&scan.t_world_lidar);
        out.extend(scan.points.iter().map(|p| t.act(p)));
    }
    out
}

/// Projects LiDAR-frame points into a `width × height` image; returns those in front of the
/// camera and within the pixel centres (module documentation), in input order.
pub fn project_points(
    points_lidar: &[Vector3<f64>],
    t_lidar_camera: &SE3,
    camera: &CameraModel,
    width: u32,
    height: u32,
) -> Vec<ProjectedPoint> {
    let t_camera_lidar = t_lidar_camera.inverse();
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let distorted = !matches!(camera.distortion(), Distortion::None);
    let mut out = Vec::new();
    for (index, p) in points_lidar.iter().enumerate() {
        let pc = t_camera_lidar.act(p);
        // `is_nan` too: a non-finite point is dropped, not projected.
        if pc.z.is_nan() || pc.z <= rigcal_factors::camera_model::MIN_DEPTH {
            continue;
        }
        if distorted && ((pc.x / pc.z).abs() > MAX_TAN_HALF_FOV || (pc.y / pc.z).abs() > MAX_TAN_HALF_FOV) {
            continue;
        }
        let Ok(uv) = camera.project_point(&pc) else { continue };
        if (0.0..=w).contains(&uv.x) && (0.0..=h).contains(&uv.y) {
            out.push(ProjectedPoint { index, uv, depth: pc.z });
        }
    }
    out
}

/// For each of `projected` (points inside a `width × height` image), whether it survives the
/// splat-block z-buffer test (module documentation).
pub fn z_buffer_visibility(
    projected: &[ProjectedPoint],
    width: u32,
    height: u32,
    options: &ZBufferOptions,
) -> Result<Vec<bool>, VisualizeError> {
    if width == 0 || height == 0 {
        return Err(VisualizeError::EmptyImage { width, height });
    }
    for (name, value) in [("abs_tolerance_m", options.abs_tolerance_m), ("rel_tolerance", options.rel_tolerance)] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(VisualizeError::InvalidOption { name, value, expected: "a finite number >= 0" });
        }
    }
    let (w, h) = (width as usize, height as usize);
    let r = options.splat_radius_px;
    let mut zbuf = vec![f64::INFINITY; w * h];
    for p in projected {
        let (cu, cv) = p.pixel();
        let (u0, u1) = (cu.saturating_sub(r), (cu + r).min(w - 1));
        let (v0, v1) = (cv.saturating_sub(r), (cv + r).min(h - 1));
        for v in v0..=v1 {
            if let Some(row) = zbuf.get_mut(v * w + u0..=v * w + u1) {
                for z in row {
                    if p.depth < *z {
                        *z = p.depth;
                    }
                }
            }
        }
    }
    Ok(projected
        .iter()
        .map(|p| {
            let (u, v) = p.pixel();
            let nearest = zbuf.get(v * w + u).copied().unwrap_or(f64::INFINITY);
            p.depth - nearest <= options.abs_tolerance_m.max(options.rel_tolerance * p.depth)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accumulation_maps_into_the_reference_frame() {
        let a = SE3::new(rigcal_engine::lie::SO3::exp(&Vector3::new(0.0, 0.0, 0.3)), Vector3::new(1.0, 2.0, 0.0));
        let b = SE3::new(rigcal_engine::lie::SO3::exp(&Vector3::new(0.1, 0.0, -0.2)), Vector3::new(-1.0, 0.5, 0.2));
        let pts = [Vector3::new(3.0, -1.0, 0.5)];
        let out = accumulate_scans(&[LidarScan { t_world_lidar: a, points: &pts }], &b);
        let world = a.act(&pts[0]);
        assert!((b.act(&out[0]) - world).norm() < 1e-12);
    }
}
