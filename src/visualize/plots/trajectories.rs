//! The LiDAR trajectory with the camera trajectory before and after the alignment, top view
//! (Zhang et al.'s Fig. 4).
//!
//! *Before*: the camera positions as the VO gives them (camera units, its own first frame),
//! moved to start where the LiDAR starts. *After*: each camera pose `T_c0_c(τ)` taken into the
//! LiDAR world through the estimate, anchored at the first camera pose `τ₀` inside the LiDAR
//! trajectory: `T_w_l'(τ) = T_w_l(τ₀ + δ) · X · B(τ₀, τ) · X⁻¹`, with `B = T_c0_c(τ₀)⁻¹ T_c0_c(τ)`
//! and its translation divided by the scale `s` (camera units per metre; the first segment's).
//! The plotted "after" points are the positions of `T_w_l'`, the LiDAR positions the camera
//! motion implies; with a right calibration they fall on the LiDAR's own (VO drift aside).

use super::{colors, err, padded_range, DrawError, Plot, FONT};
use crate::calibrate::pipeline::PipelineResult;
use plotters::coord::Shift;
use plotters::prelude::*;
use rigcal_engine::SE3;
use rigcal_io::Trajectory;

/// The pose of `traj` at `t` (SE(3) interpolation), `None` outside it.
pub fn pose_at(traj: &Trajectory, t: f64) -> Option<SE3> {
    let s = &traj.stamps;
    if s.is_empty() || t < s[0] || t > *s.last()? {
        return None;
    }
    let k = s.partition_point(|&x| x <= t);
    if k == 0 {
        return traj.poses.first().copied();
    }
    if k >= s.len() {
        return traj.poses.last().copied();
    }
    let (t0, t1) = (s[k - 1], s[k]);
    let alpha = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(traj.poses[k - 1].interpolate(&traj.poses[k], alpha))
}

/// Top-view (x, y) positions of the LiDAR and of the camera before and after alignment.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryPlot {
    /// LiDAR positions, metres.
    pub lidar: Vec<(f64, f64)>,
    /// Camera positions as given (camera units), shifted to the LiDAR's start.
    pub camera_before: Vec<(f64, f64)>,
    /// LiDAR positions implied by the camera motion and the estimate, metres.
    pub camera_after: Vec<(f64, f64)>,
    /// RMS horizontal distance of `camera_after` to the LiDAR positions at the same times, m.
    pub rms_after_m: f64,
}

impl TrajectoryPlot {
    /// From the two input trajectories and the estimate.
    pub fn new(lidar: &Trajectory, camera: &Trajectory, result: &PipelineResult) -> Self {
        let xy = |p: &SE3| (p.translation.x, p.translation.y);
        let lidar_xy: Vec<(f64, f64)> = lidar.poses.iter().map(xy).collect();
        let delta = result.time_offset;
        let scale = result.scales.first().copied().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
        let x = result.extrinsic;
        let x_inv = x.inverse();
        let start = camera.stamps.iter().position(|&tau| pose_at(lidar, tau + delta).is_some());
        let (mut before, mut after) = (Vec::new(), Vec::new());
        let (mut sq, mut n) = (0.0, 0usize);
        if let Some(k0) = start {
            let anchor = pose_at(lidar, camera.stamps[k0] + delta).unwrap_or_else(SE3::identity);
            let c0_inv = camera.poses[k0].inverse();
            let origin = camera.poses[k0].translation;
            for (tau, pose) in camera.stamps.iter().zip(&camera.poses).skip(k0) {
                let d = pose.translation - origin;
                before.push((anchor.translation.x + d.x, anchor.translation.y + d.y));
                let mut b = c0_inv.compose(pose);
                b.translation /= scale;
                let implied = anchor.compose(&x).compose(&b).compose(&x_inv);
                after.push(xy(&implied));
                if let Some(l) = pose_at(lidar, tau + delta) {
                    let e = implied.translation - l.translation;
                    sq += e.x * e.x + e.y * e.y;
                    n += 1;
                }
            }
        }
        let rms_after_m = if n > 0 { (sq / n as f64).sqrt() } else { f64::NAN };
        Self { lidar: lidar_xy, camera_before: before, camera_after: after, rms_after_m }
    }
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    lidar: &[(f64, f64)],
    camera: &[(f64, f64)],
    camera_label: &str,
) -> Result<(), DrawError> {
    let (x0, x1) = padded_range(lidar.iter().chain(camera).map(|p| p.0), 0.05);
    let (y0, y1) = padded_range(lidar.iter().chain(camera).map(|p| p.1), 0.05);
    // Equal axis scales: widen the shorter span.
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = (f64::from(w.saturating_sub(80).max(1)), f64::from(h.saturating_sub(80).max(1)));
    let (sx, sy) = ((x1 - x0) / pw, (y1 - y0) / ph);
    let s = sx.max(sy);
    let (cx, cy) = ((x0 + x1) * 0.5, (y0 + y1) * 0.5);
    let (x0, x1, y0, y1) = (cx - s * pw * 0.5, cx + s * pw * 0.5, cy - s * ph * 0.5, cy + s * ph * 0.5);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").label_style((FONT, 13)).draw().map_err(err)?;
    chart
        .draw_series(LineSeries::new(lidar.iter().copied(), colors::BLUE.stroke_width(2)))
        .map_err(err)?
        .label("LiDAR")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colors::BLUE.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(camera.iter().copied(), colors::ORANGE.stroke_width(1)))
        .map_err(err)?
        .label(camera_label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colors::ORANGE.stroke_width(1)));
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(err)?;
    Ok(())
}

impl Plot for TrajectoryPlot {
    fn name(&self) -> &'static str {
        "trajectories"
    }

    fn caption(&self) -> String {
        format!(
            "Top view: the LiDAR trajectory with the camera trajectory as given (left) and mapped through the \
             estimated extrinsic and scale (right); RMS horizontal distance after alignment {:.3} m.",
            self.rms_after_m
        )
    }

    fn size(&self) -> (u32, u32) {
        (1000, 500)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        panel(&left, "before alignment", &self.lidar, &self.camera_before, "camera (as given, camera units)")?;
        panel(&right, "after alignment", &self.lidar, &self.camera_after, "camera · scale · extrinsic")?;
        Ok(())
    }
}
