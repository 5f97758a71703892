//! A `[[calibrate]]` pair with `method = "target"`: the board views read from a
//! recording ([`crate::config::board`] says which image + LiDAR frames make a view), solved by
//! [`super::target_based`], compared with the truth, and turned into the same
//! `calibration.json` entry as a trajectory pair.
//!
//! # Reading a view
//!
//! The intrinsics come from the first `CameraInfo` on the board's `camera_info_topic`
//! ([`camera_model`]). An image is decoded to 8-bit grey (luma of the RGB decode). The view's
//! LiDAR frames (stamped inside its window on the LiDAR clock, `t_lidar = τ + δ`) are
//! accumulated as they are: the rig and the board are still, so no deskewing is done.
//!
//! # Static background
//!
//! With `board.remove_background` (default), the scene that every view shares is removed before
//! the board is segmented: the points are binned into cubic voxels of
//! [`BACKGROUND_VOXEL_M`]; a voxel occupied in at least `max(⌈n/2⌉, min(n, 3))` of the `n`
//! views is background (the board moves between views, the rig and the scene do not), and its
//! points are dropped from every view. Without it, a board-sized planar patch of the scene (a
//! car door, a pillar) with more returns than the board can win the segmentation.
//!
//! # Output
//!
//! `T_lidar_camera` (frames as `docs/conventions.md`), its covariance (`[ω; v]` right perturbation, rad
//! and m) and observability: the board normals' spread `λ_min / λ_max`; the run stops with
//! [`TargetError::Degenerate`] below `min_normal_spread` and warns below ten times it. The time
//! offset is not estimated (`time_offset_s = null`).

use super::target_based::{calibrate_target_based, TargetError, TargetResult, TargetSettings, TargetView};
use crate::calibration_output::{CovarianceOutput, ExtrinsicOutput, ObservabilityOutput, TargetEstimationOutput};
use crate::config::board::BoardSettings;
use crate::evaluation::CalibrationError;
use crate::visualize::recording::{camera_model, decode_image};
use crate::visualize::{encode_png, render_overlay, OverlayOptions};
use image::RgbImage;
use nalgebra::Vector3;
use rigcal_engine::SE3;
use rigcal_factors::camera_model::CameraModel;
use rigcal_io::bag::Bag;
use rigcal_io::pose::QuaternionPose;
use rigcal_sensors::factors::board_pnp::BoardTarget;
use std::path::{Path, PathBuf};

/// Voxel side of the static-background test, metres.
pub const BACKGROUND_VOXEL_M: f64 = 0.1;

/// Drops from every view the points in voxels that at least `max(⌈n/2⌉, min(n, 3))` of the `n`
/// views occupy (see the module documentation); returns the points dropped per view.
pub fn remove_static_background(views: &mut [BoardViewData]) -> Vec<usize> {
    use std::collections::{HashMap, HashSet};
    let n = views.len();
    let key = |p: &Vector3<f64>| (p / BACKGROUND_VOXEL_M).map(|c| c.floor() as i64);
    let mut count: HashMap<Vector3<i64>, usize> = HashMap::new();
    for v in views.iter() {
        let occupied: HashSet<Vector3<i64>> = v.points.iter().map(key).collect();
        for k in occupied {
            *count.entry(k).or_default() += 1;
        }
    }
    let need = n.div_ceil(2).max(n.min(3));
    views
        .iter_mut()
        .map(|v| {
            let before = v.points.len();
            v.points.retain(|p| count.get(&key(p)).is_none_or(|&c| c < need));
            before - v.points.len()
        })
        .collect()
}

/// Stamps of `image_stamps_s` match an image within this, seconds.
pub const STAMP_TOLERANCE_S: f64 = 1e-3;

/// Why the board views could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BoardDataError {
    /// Reading the recording failed (missing file, topic, wrong type).
    #[error("board.recording {}: {message}", path.display())]
    Read {
        /// The recording.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The recording holds no usable view.
    #[error("board: {0}")]
    NoViews(String),
}

/// One view as read from the recording.
#[derive(Clone, Debug)]
pub struct BoardViewData {
    /// The image's stamp (camera clock), seconds.
    pub image_stamp_s: f64,
    /// The image (RGB decode, for the overlay).
    pub image: RgbImage,
    /// Its luma.
    pub gray: Vec<u8>,
    /// LiDAR frames accumulated.
    pub frames: usize,
    /// The accumulated points (LiDAR frame, metres).
    pub points: Vec<Vector3<f64>>,
}

/// Reads the views of `board` from `path`; `delta` the time offset `t_lidar = τ + δ`.
pub fn read_board_views(
    path: &Path,
    board: &BoardSettings,
    delta: f64,
) -> Result<(CameraModel, Vec<BoardViewData>), BoardDataError> {
    let read = |e: &dyn std::fmt::Display| BoardDataError::Read { path: path.to_path_buf(), message: e.to_string() };
    let bag = Bag::open(path).map_err(|e| read(&e))?;
    let info = bag
        .read_camera_info(&board.camera_info_topic, None)
        .map_err(|e| read(&e))?
        .into_iter()
        .next()
        .ok_or_else(|| read(&format!("the topic {} has no CameraInfo", board.camera_info_topic)))?;
    let camera = camera_model(&info).map_err(|e| read(&e))?;

    // Windows on the LiDAR clock, each with the image (index, stamp) that opens the view.
    let mut stamps = Vec::new();
    for m in bag.read_images(&board.image_topic, None).map_err(|e| read(&e))? {
        stamps.push(m.map_err(|e| read(&e))?.stamp());
    }
    if stamps.is_empty() {
        return Err(BoardDataError::NoViews(format!(
            "no image on {} in {} (no board views found)",
            board.image_topic,
            path.display()
        )));
    }
    let w = board.window_s.0;
    let mut windows: Vec<(usize, f64, f64)> = Vec::new();
    if !board.time_ranges_s.is_empty() {
        for (r, [a, b]) in board.time_ranges_s.iter().enumerate() {
            let k = stamps.iter().position(|&t| (a.0..=b.0).contains(&(t + delta))).ok_or_else(|| {
                BoardDataError::NoViews(format!(
                    "time_ranges_s[{r}] = [{}, {}] holds no image on {} (LiDAR clock, δ = {delta} s)",
                    a.0, b.0, board.image_topic
                ))
            })?;
            windows.push((k, a.0, b.0));
        }
    } else if !board.image_stamps_s.is_empty() {
        for (r, s) in board.image_stamps_s.iter().enumerate() {
            let k = stamps.iter().position(|&t| (t - s.0).abs() <= STAMP_TOLERANCE_S).ok_or_else(|| {
                BoardDataError::NoViews(format!(
                    "image_stamps_s[{r}] = {}: no image on {} within {STAMP_TOLERANCE_S} s",
                    s.0, board.image_topic
                ))
            })?;
            windows.push((k, stamps[k] + delta - w, stamps[k] + delta + w));
        }
    } else {
        windows.extend(stamps.iter().enumerate().map(|(k, &t)| (k, t + delta - w, t + delta + w)));
    }

    let mut points: Vec<Vec<Vector3<f64>>> = vec![Vec::new(); windows.len()];
    let mut frames = vec![0usize; windows.len()];
    for c in bag.read_point_clouds(&board.lidar_topic, None).map_err(|e| read(&e))? {
        let c = c.map_err(|e| read(&e))?;
        let Some(t) = c.stamp else { continue };
        for (v, (_, a, b)) in windows.iter().enumerate() {
            if (*a..=*b).contains(&t) {
                points[v].extend(c.points.iter().filter(|p| p.iter().all(|x| x.is_finite())).copied());
                frames[v] += 1;
            }
        }
    }
    let mut images: Vec<Option<RgbImage>> = vec![None; stamps.len()];
    let wanted: Vec<usize> = windows.iter().map(|w| w.0).collect();
    for (k, m) in bag.read_images(&board.image_topic, None).map_err(|e| read(&e))?.enumerate() {
        if wanted.contains(&k) {
            images[k] = Some(decode_image(&m.map_err(|e| read(&e))?).map_err(|e| read(&e))?);
        }
    }
    let mut views = Vec::with_capacity(windows.len());
    for (v, (k, _, _)) in windows.iter().enumerate() {
        let image = images[*k].clone().ok_or_else(|| read(&format!("image {k} vanished")))?;
        let gray = image::DynamicImage::ImageRgb8(image.clone()).to_luma8().into_raw();
        views.push(BoardViewData {
            image_stamp_s: stamps[*k],
            image,
            gray,
            frames: frames[v],
            points: std::mem::take(&mut points[v]),
        });
    }
    Ok((camera, views))
}

/// A calibrated `method = "target"` pair.
#[derive(Clone, Debug)]
pub struct TargetPairResult {
    /// Index in `[[calibrate]]`.
    pub index: usize,
    /// Reference (LiDAR) sensor.
    pub reference: String,
    /// Target (camera) sensor.
    pub target: String,
    /// The recording read.
    pub recording: PathBuf,
    /// The estimate and every view's outcome.
    pub result: TargetResult,
    /// Per view: image stamp (camera clock) and LiDAR frames accumulated.
    pub view_stamps: Vec<(f64, usize)>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// The truth file, the true `T_lidar_camera` and the error against it.
    pub truth: Option<(PathBuf, SE3, CalibrationError)>,
    /// The projection overlay of a used view through the estimate: (view, PNG, points
    /// projected / visible), or why there is none.
    pub overlay: Result<TargetOverlay, NoOverlay>,
}

/// Why a target pair has no projection overlay.
#[derive(Clone, Debug, thiserror::Error)]
pub enum NoOverlay {
    /// Every view was skipped.
    #[error("no used view")]
    NoUsedView,
    /// The overlay could not be drawn or encoded.
    #[error(transparent)]
    Render(std::sync::Arc<crate::visualize::VisualizeError>),
}

/// A board view's projection overlay: (view index, PNG bytes, (points projected, visible)).
pub type TargetOverlay = (usize, Vec<u8>, (usize, usize));

/// Why a target pair failed.
#[derive(Debug, thiserror::Error)]
pub enum TargetRunError {
    /// The views could not be read.
    #[error(transparent)]
    Data(#[from] BoardDataError),
    /// The calibration failed.
    #[error(transparent)]
    Target(#[from] TargetError),
}

impl TargetRunError {
    /// Whether the input is at fault (bad settings or data), not rigcal.
    pub fn is_input_error(&self) -> bool {
        !matches!(self, TargetRunError::Target(TargetError::Solver(_)))
    }
}

/// Runs one target pair: `recording` the resolved bag, `delta` the pair's
/// `time_offset.initial_s`, `truth` an already loaded true `T_lidar_camera` with its file.
pub fn run_target_pair(
    index: usize,
    (reference, target): (&str, &str),
    recording: &Path,
    board: &BoardSettings,
    delta: f64,
    truth: Option<(PathBuf, SE3)>,
) -> Result<TargetPairResult, TargetRunError> {
    let (camera, mut views) = read_board_views(recording, board, delta)?;
    if board.remove_background && views.len() >= 3 {
        remove_static_background(&mut views);
    }
    let board_target =
        BoardTarget::checkerboard(board.squares_y - 1, board.squares_x - 1, board.square_size_m.0).map_err(|e| {
            TargetError::Setting { field: "board.squares_x", expected: "a checkerboard", got: e.to_string() }
        })?;
    let settings = TargetSettings {
        pixel_sigma: board.pixel_sigma.0,
        range_sigma_m: board.range_sigma_m.0,
        min_views: board.min_views,
        min_normal_spread: board.min_normal_spread.0,
        ..TargetSettings::default()
    };
    let inputs: Vec<TargetView> = views
        .iter()
        .map(|v| TargetView {
            image: &v.gray,
            width: v.image.width(),
            height: v.image.height(),
            points: &v.points,
            roi: None,
        })
        .collect();
    let result = calibrate_target_based(&board_target, board.outline_m(), &camera, &inputs, &settings)?;
    let mut warnings = Vec::new();
    for o in &result.views {
        if let Some(why) = &o.skipped {
            warnings.push(format!("view {} (image {:.3} s) skipped: {why}", o.index, views[o.index].image_stamp_s));
        }
    }
    if result.normal_spread < 10.0 * settings.min_normal_spread {
        warnings.push(format!(
            "the board normals are barely spread (λ_min/λ_max = {:.2e}, limit {:.1e}): tilt the board more between views",
            result.normal_spread, settings.min_normal_spread
        ));
    }
    let overlay = match result.views.iter().find(|o| o.skipped.is_none()) {
        Some(o) => {
            let v = &views[o.index];
            render_overlay(&v.image, &v.points, &result.lidar_camera, &camera, &OverlayOptions::default())
                .and_then(|ov| encode_png(&ov.image).map(|png| (o.index, png, (ov.projected, ov.visible))))
                .map_err(|e| NoOverlay::Render(e.into()))
        }
        None => Err(NoOverlay::NoUsedView),
    };
    let truth = truth.map(|(path, x)| {
        let e = CalibrationError::between(&x, &result.lidar_camera);
        (path, x, e)
    });
    Ok(TargetPairResult {
        index,
        reference: reference.to_string(),
        target: target.to_string(),
        recording: recording.to_path_buf(),
        view_stamps: views.iter().map(|v| (v.image_stamp_s, v.frames)).collect(),
        result,
        warnings,
        truth,
        overlay,
    })
}

impl TargetPairResult {
    /// 3σ per axis: rotation (degrees) and translation (metres).
    pub fn three_sigma(&self) -> ([f64; 3], [f64; 3]) {
        let c = &self.result.covariance;
        let d = |i: usize| 3.0 * c[(i, i)].max(0.0).sqrt();
        ([d(0).to_degrees(), d(1).to_degrees(), d(2).to_degrees()], [d(3), d(4), d(5)])
    }

    /// The `calibration.json` entry (same schema as a trajectory pair's).
    pub fn to_output(&self) -> ExtrinsicOutput {
        let r = &self.result;
        ExtrinsicOutput {
            parent_frame: self.reference.clone(),
            child_frame: self.target.clone(),
            transform: QuaternionPose::from_se3_with_matrix(&r.lidar_camera),
            time_offset_s: None,
            time_offset_std_s: None,
            camera_scale: 1.0,
            camera_scale_std: None,
            covariance: CovarianceOutput::from_matrix(&r.covariance),
            observability: ObservabilityOutput {
                translation_weakly_observable: false,
                rotation_weakly_observable: false,
                threshold: 0.0,
                weak_directions: Vec::new(),
                time_offset: None,
            },
            estimation: None,
            target: Some(TargetEstimationOutput {
                method: "target".into(),
                views: r.views.len(),
                used_views: r.used_views,
                normal_spread: r.normal_spread,
                pixel_sigma: r.pixel_sigma,
                range_sigma_m: r.range_sigma_m,
                initial_transform: QuaternionPose::from_se3_with_matrix(&r.initial),
                warnings: self.warnings.clone(),
            }),
        }
    }

    /// The summary printed by the CLI and written to `report.txt`.
    pub fn summary(&self) -> String {
        let r = &self.result;
        let x = r.lidar_camera;
        let q = x.rotation.quaternion();
        let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
        let (sr, st) = self.three_sigma();
        let mut s = format!(
            "T_{}_{} (target method; {} of {} board views used, normal spread {:.3}):\n",
            self.reference,
            self.target,
            r.used_views,
            r.views.len(),
            r.normal_spread
        );
        s += &format!("  q_xyzw  [{:.6}, {:.6}, {:.6}, {:.6}]\n", sign * q.i, sign * q.j, sign * q.k, sign * q.w);
        s += &format!("  t_xyz_m [{:.4}, {:.4}, {:.4}]\n", x.translation.x, x.translation.y, x.translation.z);
        s += &format!(
            "  3σ rotation (deg, camera axes) [{:.3}, {:.3}, {:.3}], translation (m) [{:.4}, {:.4}, {:.4}]\n",
            sr[0], sr[1], sr[2], st[0], st[1], st[2]
        );
        s += &format!("  noise from the residuals: {:.3} px, {:.1} mm range\n", r.pixel_sigma, r.range_sigma_m * 1e3);
        if let Some((path, _, e)) = &self.truth {
            s += &format!(
                "  against {}: rotation {:.4}°, translation {:.2} mm\n",
                path.display(),
                e.rotation_deg,
                e.translation_m * 1e3
            );
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s
    }
}
