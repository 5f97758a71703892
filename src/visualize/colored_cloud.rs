//! The coloured point cloud: every LiDAR point the camera sees, with the image's colour there.
//!
//! [`colored_cloud`] projects the points ([`project_points`]), keeps those the splat-block
//! z-buffer finds visible ([`z_buffer_visibility`]), and gives each the bilinear interpolation
//! of the image's RGB at its sub-pixel position `(u, v)` (pixel centres at integer
//! coordinates): with `i = ⌊u⌋`, `j = ⌊v⌋`, `a = u − i`, `b = v − j`,
//!
//! ```text
//! c = (1−a)(1−b) I(i, j) + a(1−b) I(i+1, j) + (1−a) b I(i, j+1) + a b I(i+1, j+1)
//! ```
//!
//! rounded to 8 bits (at the last column / row the missing neighbour is the edge pixel). The
//! result is a [`PointCloud`] in the (reference) LiDAR frame with `red green blue` channels
//! (0–255 integers, which the PLY writer stores as `uchar`, what viewers expect) and a `depth`
//! channel (camera-frame depth, metres). A good calibration paints road markings on the road
//! and a car's colour on the car; a bad one smears the background over object borders.

use image::RgbImage;
use nalgebra::Vector3;
use rigcal_engine::lie::SE3;
use rigcal_factors::camera_model::CameraModel;
use rigcal_io::pointcloud::{Channel, PointCloud};

use super::projection::{project_points, z_buffer_visibility, ZBufferOptions};
use super::VisualizeError;

/// How the coloured cloud is made.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColoredCloudOptions {
    /// The occlusion test.
    pub z_buffer: ZBufferOptions,
}

/// Bilinear RGB of `image` at `(u, v)` (inside the pixel centres).
pub fn sample_bilinear(image: &RgbImage, u: f64, v: f64) -> [u8; 3] {
    let (w, h) = image.dimensions();
    let (i, j) = (u.floor().max(0.0) as u32, v.floor().max(0.0) as u32);
    let (i, j) = (i.min(w.saturating_sub(1)), j.min(h.saturating_sub(1)));
    let (i1, j1) = ((i + 1).min(w.saturating_sub(1)), (j + 1).min(h.saturating_sub(1)));
    let (a, b) = ((u - f64::from(i)).clamp(0.0, 1.0), (v - f64::from(j)).clamp(0.0, 1.0));
    let px = |x: u32, y: u32| image.get_pixel_checked(x, y).map(|p| p.0).unwrap_or([0, 0, 0]);
    let (c00, c10, c01, c11) = (px(i, j), px(i1, j), px(i, j1), px(i1, j1));
    let mut out = [0u8; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let ch = |c: [u8; 3]| c.get(k).copied().map(f64::from).unwrap_or(0.0);
        let value =
            (1.0 - a) * (1.0 - b) * ch(c00) + a * (1.0 - b) * ch(c10) + (1.0 - a) * b * ch(c01) + a * b * ch(c11);
        *o = value.round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// The visible LiDAR-frame points with the image's colour (module documentation). Errors when
/// the image is empty or no point is visible.
pub fn colored_cloud(
    image: &RgbImage,
    points_lidar: &[Vector3<f64>],
    t_lidar_camera: &SE3,
    camera: &CameraModel,
    options: &ColoredCloudOptions,
) -> Result<PointCloud, VisualizeError> {
    let (width, height) = image.dimensions();
    if width == 0 || height == 0 {
        return Err(VisualizeError::EmptyImage { width, height });
    }
    let projected = project_points(points_lidar, t_lidar_camera, camera, width, height);
    let visibility = z_buffer_visibility(&projected, width, height, &options.z_buffer)?;
    let mut points = Vec::new();
    let (mut red, mut green, mut blue, mut depth) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (p, _) in projected.iter().zip(&visibility).filter(|(_, v)| **v) {
        let Some(point) = points_lidar.get(p.index) else { continue };
        let [r, g, b] = sample_bilinear(image, p.uv.x, p.uv.y);
        points.push(*point);
        red.push(f64::from(r));
        green.push(f64::from(g));
        blue.push(f64::from(b));
        depth.push(p.depth);
    }
    if points.is_empty() {
        return Err(VisualizeError::NothingVisible { points: points_lidar.len(), width, height });
    }
    let channels = [("red", red), ("green", green), ("blue", blue), ("depth", depth)]
        .into_iter()
        .map(|(name, values)| Channel { name: name.into(), values })
        .collect();
    Ok(PointCloud { width: points.len(), height: 1, points, channels, stamp: None, frame_id: None })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_sampling_interpolates_between_pixel_centres() {
        let mut img = RgbImage::new(2, 2);
        img.put_pixel(0, 0, image::Rgb([0, 0, 0]));
        img.put_pixel(1, 0, image::Rgb([200, 100, 0]));
        img.put_pixel(0, 1, image::Rgb([0, 100, 200]));
        img.put_pixel(1, 1, image::Rgb([200, 200, 200]));
        assert_eq!(sample_bilinear(&img, 0.0, 0.0), [0, 0, 0]);
        assert_eq!(sample_bilinear(&img, 1.0, 1.0), [200, 200, 200]);
        assert_eq!(sample_bilinear(&img, 0.5, 0.0), [100, 50, 0]);
        assert_eq!(sample_bilinear(&img, 0.5, 0.5), [100, 100, 100]);
    }
}
