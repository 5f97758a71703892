//! Edge alignment: a number for how well LiDAR depth discontinuities fall on image edges.
//!
//! After Levinson & Thrun, "Automatic Online Calibration of Cameras and Lasers" (RSS 2013):
//! where the LiDAR sees a depth discontinuity (the outline of a pole, a car, a wall corner)
//! the image usually has an intensity edge, so with the right extrinsic the projected
//! discontinuity points land on strong image edges, and any error moves them off.
//!
//! # LiDAR edge points ([`lidar_edge_points`])
//!
//! Within one scan in firing order (a spinning LiDAR's points ring by ring, azimuth
//! increasing, as in KITTI's `.bin`), points `i − 1` and `i + 1` are *scan neighbours* of `i`
//! when their azimuths (`atan2(y, x)` in the LiDAR frame) differ from `i`'s by less than
//! [`EdgeOptions::max_neighbour_azimuth_deg`] (a larger gap is a ring change or missing
//! returns). With ranges `r = |p|`, point `i` is an edge point when
//!
//! ```text
//! max(r_{i−1} − r_i, r_{i+1} − r_i) > min_range_jump_m
//! ```
//!
//! over its scan neighbours: it is the *near* side of a discontinuity (the far side is
//! partly occluded from the camera, which sits elsewhere, so Levinson & Thrun keep only the
//! near side too).
//!
//! # Image edge map ([`ImageEdgeMap`])
//!
//! 1. grey image `I` (Rec. 601 luma), Sobel gradient magnitude `G = √(G_x² + G_y²)` (edge
//!    pixels replicated at the border);
//! 2. normalized edge strength `E = min(1, G / G₉₉)`, `G₉₉` the 99th percentile of `G` over the
//!    image (a few saturated edges do not set the scale);
//! 3. Levinson & Thrun's inverse distance transform, which spreads each edge's strength to its
//!    neighbourhood with a geometric fall-off so that the score varies smoothly as the
//!    projection moves:
//!
//!    ```text
//!    D(p) = α E(p) + (1 − α) max_q E(q) γ^{‖p − q‖_∞}
//!    ```
//!
//!    computed exactly in two raster passes (forward over the 4 causal 8-neighbours, then
//!    backward over the other 4: max-product propagation with one factor `γ` per step yields
//!    the chessboard distance). Levinson & Thrun use `α = 1/3`, `γ = 0.98`; the default here is
//!    `γ = 0.9` (fall-off to one half in 6.6 px instead of 34 px), which separates a 1°
//!    rotation error (≈ 12 px in KITTI's images) more sharply.
//!
//! # Score ([`edge_alignment_score`])
//!
//! The LiDAR edge points are projected with the extrinsic under test, the splat-block z-buffer
//! of all the scan's points removes those hidden from the camera, and the score is the mean of
//! `D` (bilinear at the sub-pixel position) over the visible projected edge points:
//!
//! ```text
//! S = (1 / |V|) Σ_{i ∈ V} D(π(T_lidar_camera⁻¹ p_i))     ∈ [0, 1],  larger is better
//! ```
//!
//! With [`EdgeOptions::jump_weight_exponent`] `k > 0` the mean is weighted by `jump_i^k`
//! (Levinson & Thrun weight by `jump^0.5`); the default `k = 0` is the plain mean, which on
//! KITTI frames 000000 / 000001 separated perturbations as well as or better than `k = 0.5` or 1.
//! The mean (rather than Levinson & Thrun's sum) keeps `S` comparable between extrinsics that
//! bring different numbers of points into the image. `S` is relative: it compares extrinsics
//! on the same data; its absolute value depends on the scene's texture.

use image::RgbImage;
use nalgebra::Vector3;
use rigcal_engine::lie::SE3;
use rigcal_factors::camera_model::CameraModel;

use super::projection::{project_points, z_buffer_visibility, ZBufferOptions};
use super::VisualizeError;

/// Parameters of the edge-alignment score (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeOptions {
    /// A range step larger than this to a scan neighbour makes a LiDAR edge point, metres.
    pub min_range_jump_m: f64,
    /// Scan neighbours are at most this far apart in azimuth, degrees.
    pub max_neighbour_azimuth_deg: f64,
    /// Weight `α` of the edge pixel itself in the inverse distance transform.
    pub alpha: f64,
    /// Fall-off `γ` per pixel (chessboard distance) of the inverse distance transform.
    pub gamma: f64,
    /// Exponent `k` of the edge points' weights `w_i = jump_i^k` in the score (0: plain mean;
    /// Levinson & Thrun use 0.5).
    pub jump_weight_exponent: f64,
    /// The occlusion test applied to the projected points.
    pub z_buffer: ZBufferOptions,
}

impl Default for EdgeOptions {
    /// 0.5 m range steps between neighbours within 1° of azimuth; `α = 1/3`, `γ = 0.9`; plain mean
    /// (`k = 0`).
    fn default() -> Self {
        Self {
            min_range_jump_m: 0.5,
            max_neighbour_azimuth_deg: 1.0,
            alpha: 1.0 / 3.0,
            gamma: 0.9,
            jump_weight_exponent: 0.0,
            z_buffer: ZBufferOptions::default(),
        }
    }
}

impl EdgeOptions {
    fn validate(&self) -> Result<(), VisualizeError> {
        let checks: [(&'static str, f64, bool, &'static str); 5] = [
            ("min_range_jump_m", self.min_range_jump_m, self.min_range_jump_m > 0.0, "a finite number > 0"),
            (
                "max_neighbour_azimuth_deg",
                self.max_neighbour_azimuth_deg,
                self.max_neighbour_azimuth_deg > 0.0 && self.max_neighbour_azimuth_deg < 180.0,
                "in (0, 180)",
            ),
            ("alpha", self.alpha, (0.0..=1.0).contains(&self.alpha), "in [0, 1]"),
            ("gamma", self.gamma, self.gamma > 0.0 && self.gamma < 1.0, "in (0, 1)"),
            (
                "jump_weight_exponent",
                self.jump_weight_exponent,
                (0.0..=4.0).contains(&self.jump_weight_exponent),
                "in [0, 4]",
            ),
        ];
        for (name, value, ok, expected) in checks {
            if !(ok && value.is_finite()) {
                return Err(VisualizeError::InvalidOption { name, value, expected });
            }
        }
        Ok(())
    }
}

/// A LiDAR edge point: the near side of a depth discontinuity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgePoint {
    /// Index of the point in its scan.
    pub index: usize,
    /// Its range step `max(r_{i−1} − r_i, r_{i+1} − r_i)`, metres.
    pub jump_m: f64,
}

/// The near-side depth-discontinuity points of one scan in firing order (module
/// documentation), in scan order.
pub fn lidar_edge_points(points: &[Vector3<f64>], options: &EdgeOptions) -> Result<Vec<EdgePoint>, VisualizeError> {
    options.validate()?;
    let max_gap = options.max_neighbour_azimuth_deg.to_radians();
    let azimuth: Vec<f64> = points.iter().map(|p| p.y.atan2(p.x)).collect();
    let range: Vec<f64> = points.iter().map(|p| p.norm()).collect();
    let neighbours = |i: usize, j: usize| -> Option<f64> {
        let (ai, aj, rj) = (azimuth.get(i)?, azimuth.get(j)?, range.get(j)?);
        let mut d = (ai - aj).abs();
        if d > std::f64::consts::PI {
            d = 2.0 * std::f64::consts::PI - d;
        }
        (d < max_gap && rj.is_finite()).then_some(*rj)
    };
    let mut edges = Vec::new();
    for (i, &ri) in range.iter().enumerate() {
        if !ri.is_finite() || ri <= 0.0 {
            continue;
        }
        let before = i.checked_sub(1).and_then(|j| neighbours(i, j));
        let after = neighbours(i, i + 1);
        let jump = before.into_iter().chain(after).map(|rj| rj - ri).fold(f64::NEG_INFINITY, f64::max);
        if jump > options.min_range_jump_m {
            edges.push(EdgePoint { index: i, jump_m: jump });
        }
    }
    Ok(edges)
}

/// The image's edge strength after the inverse distance transform, `D ∈ [0, 1]` per pixel
/// (module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct ImageEdgeMap {
    width: usize,
    height: usize,
    values: Vec<f64>,
}

impl ImageEdgeMap {
    /// Builds `D` from an RGB image with `options.alpha` and `options.gamma`.
    pub fn new(image: &RgbImage, options: &EdgeOptions) -> Result<Self, VisualizeError> {
        options.validate()?;
        let (width, height) = image.dimensions();
        if width == 0 || height == 0 {
            return Err(VisualizeError::EmptyImage { width, height });
        }
        let (w, h) = (width as usize, height as usize);
        let grey: Vec<f64> = image
            .pixels()
            .map(|p| {
                let [r, g, b] = p.0;
                0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b)
            })
            .collect();
        let at = |x: isize, y: isize| -> f64 {
            let xc = x.clamp(0, w as isize - 1) as usize;
            let yc = y.clamp(0, h as isize - 1) as usize;
            grey.get(yc * w + xc).copied().unwrap_or(0.0)
        };
        let mut gradient = vec![0.0; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let gx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
                    - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
                let gy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
                    - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
                if let Some(g) = gradient.get_mut(y as usize * w + x as usize) {
                    *g = (gx * gx + gy * gy).sqrt();
                }
            }
        }
        let mut sorted = gradient.clone();
        sorted.sort_by(f64::total_cmp);
        let p99 = sorted.get(((sorted.len() - 1) as f64 * 0.99).round() as usize).copied().unwrap_or(0.0);
        let edge: Vec<f64> = gradient.iter().map(|g| if p99 > 0.0 { (g / p99).min(1.0) } else { 0.0 }).collect();
        let spread = chessboard_max_decay(&edge, w, h, options.gamma);
        let values = edge.iter().zip(&spread).map(|(e, m)| options.alpha * e + (1.0 - options.alpha) * m).collect();
        Ok(Self { width: w, height: h, values })
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// `D` at pixel `(column, row)`, 0 outside the image.
    pub fn at(&self, column: usize, row: usize) -> f64 {
        if column >= self.width {
            return 0.0;
        }
        self.values.get(row * self.width + column).copied().unwrap_or(0.0)
    }

    /// `D` interpolated bilinearly at `(u, v)` (pixel centres at integers), clamped to the
    /// image.
    pub fn sample(&self, u: f64, v: f64) -> f64 {
        let u = u.clamp(0.0, (self.width - 1) as f64);
        let v = v.clamp(0.0, (self.height - 1) as f64);
        let (i, j) = (u.floor() as usize, v.floor() as usize);
        let (i1, j1) = ((i + 1).min(self.width - 1), (j + 1).min(self.height - 1));
        let (a, b) = (u - i as f64, v - j as f64);
        (1.0 - a) * (1.0 - b) * self.at(i, j)
            + a * (1.0 - b) * self.at(i1, j)
            + (1.0 - a) * b * self.at(i, j1)
            + a * b * self.at(i1, j1)
    }
}

/// `M(p) = max_q E(q) γ^{‖p − q‖_∞}` by a forward and a backward raster pass.
fn chessboard_max_decay(edge: &[f64], w: usize, h: usize, gamma: f64) -> Vec<f64> {
    let mut m = edge.to_vec();
    let get = |m: &[f64], x: isize, y: isize| -> f64 {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            return 0.0;
        }
        m.get(y as usize * w + x as usize).copied().unwrap_or(0.0)
    };
    for y in 0..h as isize {
        for x in 0..w as isize {
            let best = [(-1, 0), (-1, -1), (0, -1), (1, -1)]
                .iter()
                .map(|(dx, dy)| get(&m, x + dx, y + dy))
                .fold(0.0, f64::max);
            if let Some(v) = m.get_mut(y as usize * w + x as usize) {
                *v = v.max(gamma * best);
            }
        }
    }
    for y in (0..h as isize).rev() {
        for x in (0..w as isize).rev() {
            let best =
                [(1, 0), (1, 1), (0, 1), (-1, 1)].iter().map(|(dx, dy)| get(&m, x + dx, y + dy)).fold(0.0, f64::max);
            if let Some(v) = m.get_mut(y as usize * w + x as usize) {
                *v = v.max(gamma * best);
            }
        }
    }
    m
}

/// The edge-alignment score of one extrinsic and what it was computed from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeAlignment {
    /// `S`, the mean of `D` under the visible projected LiDAR edge points (0–1, larger is
    /// better).
    pub score: f64,
    /// LiDAR edge points given.
    pub edge_points: usize,
    /// Of those, points projected into the image and visible (the mean's count).
    pub used_points: usize,
}

/// The score `S` of `t_lidar_camera` (module documentation). `points_lidar` are all the scan's
/// points (for the z-buffer), `edge_points` the edge points among them
/// ([`lidar_edge_points`]). Errors when no edge point is visible.
pub fn edge_alignment_score(
    edge_map: &ImageEdgeMap,
    points_lidar: &[Vector3<f64>],
    edge_points: &[EdgePoint],
    t_lidar_camera: &SE3,
    camera: &CameraModel,
    options: &EdgeOptions,
) -> Result<EdgeAlignment, VisualizeError> {
    options.validate()?;
    let (width, height) = (edge_map.width as u32, edge_map.height as u32);
    let projected = project_points(points_lidar, t_lidar_camera, camera, width, height);
    let visible = z_buffer_visibility(&projected, width, height, &options.z_buffer)?;
    // Weight of each point of the scan: 0 for points that are not edge points.
    let mut weight = vec![0.0; points_lidar.len()];
    for e in edge_points {
        if let Some(w) = weight.get_mut(e.index) {
            *w = e.jump_m.powf(options.jump_weight_exponent);
        }
    }
    let (mut sum, mut total, mut count) = (0.0, 0.0, 0usize);
    for (p, _) in projected.iter().zip(&visible).filter(|(_, v)| **v) {
        let w = weight.get(p.index).copied().unwrap_or(0.0);
        if w > 0.0 {
            sum += w * edge_map.sample(p.uv.x, p.uv.y);
            total += w;
            count += 1;
        }
    }
    if count == 0 {
        return Err(VisualizeError::NothingVisible { points: edge_points.len(), width, height });
    }
    Ok(EdgeAlignment { score: sum / total, edge_points: edge_points.len(), used_points: count })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_transform_decays_with_chessboard_distance() {
        let (w, h) = (9, 7);
        let mut e = vec![0.0; w * h];
        e[3 * w + 4] = 1.0;
        let m = chessboard_max_decay(&e, w, h, 0.5);
        for y in 0..h {
            for x in 0..w {
                let d = (x as i32 - 4).abs().max((y as i32 - 3).abs());
                assert!((m[y * w + x] - 0.5f64.powi(d)).abs() < 1e-12, "({x}, {y})");
            }
        }
    }

    #[test]
    fn edge_points_are_the_near_side_of_a_range_step() {
        // A ring sweeping 10 m wall, then a 5 m pole (points 5–7), then the wall again.
        let pts: Vec<Vector3<f64>> = (0..12)
            .map(|i| {
                let a = (i as f64 * 0.2).to_radians();
                let r = if (5..=7).contains(&i) { 5.0 } else { 10.0 };
                Vector3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect();
        let edges = lidar_edge_points(&pts, &EdgeOptions::default()).unwrap();
        assert_eq!(edges.iter().map(|e| e.index).collect::<Vec<_>>(), vec![5, 7]);
        assert!(edges.iter().all(|e| (e.jump_m - 5.0).abs() < 1e-9));
    }
}
