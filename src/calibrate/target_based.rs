//! Target-based LiDAR–camera calibration (Zhang et al.'s Section III baseline, automatic): a
//! checkerboard seen at several poses by the camera and the LiDAR.
//!
//! # Per view
//!
//! * Camera: the inner corners `z_k` ([`detect_checkerboard`], sub-pixel, board order), the
//!   board pose `T_camera_board` by PnP ([`solve_board_pose`]: homography, then LM on the
//!   distorted reprojection error), and its plane `(n_c, d_c)` (`n_cᵀ p = d_c`, camera frame).
//! * LiDAR: the board's returns `p_i` ([`segment_board`]: free-standing board-sized planar
//!   cluster, optional ROI box), and their plane `(n_l, d_l)` (LiDAR frame).
//!
//! A view whose board is not found (or only partly) in the image or the cloud is skipped, with
//! the reason kept in its [`ViewOutcome`].
//!
//! # Solve
//!
//! 1. Observability: the camera-frame normals of the usable views must span 3-D space,
//!    `λ_min(Σ n nᵀ) / λ_max ≥ min_normal_spread` (three non-parallel normals); otherwise the
//!    translation (and, for one normal direction, a rotation) is unobserved and the run stops
//!    with [`TargetError::Degenerate`] rather than return a number.
//! 2. Closed form ([`extrinsic_from_planes`]): `R` the Kabsch rotation `n_l = R n_c`, `t` the
//!    least-squares solution of `n_lᵀ t = d_l − d_c`.
//! 3. Joint Levenberg–Marquardt over `X = T_lidar_camera` and every `T_camera_board,k`:
//!
//!    ```text
//!    r_pnp,k,m   = π(T_camera_board,k · P_m) − z_k,m                    (pixels, σ_px)
//!    r_range,k,i = q_z / d_b,z,  q = T_camera_board,k⁻¹ · X⁻¹ · p_k,i     (metres, σ_range)
//!    ```
//!
//!    ([`BoardPnpFactor`], [`LidarBoardRangeFactor`]: the range error along the ray `d̂ =
//!    p / |p|`, `d_b` its direction in the board frame; right perturbations `[ω; v]`). The
//!    range residual rather than the perpendicular point-to-plane distance
//!    ([`rigcal_sensors::factors::LidarBoardPlaneFactor`]) because LiDAR noise lies along the
//!    ray: the perpendicular fit tilts an obliquely seen board by up to ~0.5° at 2 cm noise.
//!    The report's plane residuals are the perpendicular distances `q_z`.
//! 4. Noise from the residuals: the problem is solved again with `σ_px` and `σ_range` set to
//!    the RMS residuals of the first solve (each at least a tenth of the configured value), so
//!    the marginal covariance of `X` (`(JᵀJ)⁻¹` Schur-complemented onto `X`, tangent `[ω; v]` of
//!    `T_lidar_camera`) reflects the data's actual noise.
//!
//! Units: pixels, metres, radians; frames as `docs/conventions.md` (`T_lidar_camera` maps camera points
//! into the LiDAR frame).

use nalgebra::{Matrix3, Matrix6, Vector2, Vector3};
use rigcal_engine::{FactorGraph, Key, Optimizer, SolverOptions, Termination, Values, SE3};
use rigcal_sensors::board_segmentation::{segment_board, RoiBox, SegmentationSettings};
use rigcal_sensors::checkerboard_detection::detect_checkerboard;
use rigcal_sensors::factors::board_pnp::{solve_board_pose, BoardPnpFactor, BoardTarget};
use rigcal_sensors::factors::camera_model::CameraModel;
use rigcal_sensors::factors::lidar_board_plane::{extrinsic_from_planes, Plane};
use rigcal_sensors::factors::lidar_board_range::LidarBoardRangeFactor;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a board view is not used ([`ViewOutcome::skipped`] holds its message).
#[derive(Debug, Error)]
enum ViewSkip {
    /// The checkerboard was not found in the image.
    #[error("image: {0}")]
    Image(rigcal_sensors::checkerboard_detection::CheckerboardError),
    /// The board pose could not be solved from the corners.
    #[error("PnP: {0}")]
    Pnp(rigcal_sensors::factors::board_pnp::BoardError),
    /// The board was not found in the LiDAR points.
    #[error("LiDAR: {0}")]
    Lidar(rigcal_sensors::board_segmentation::SegmentationError),
}

/// Settings of a target-based run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetSettings {
    /// Prior pixel noise of a detected corner (default 0.3 px).
    pub pixel_sigma: f64,
    /// Prior range noise of a board return (default 0.02 m).
    pub range_sigma_m: f64,
    /// Fewest usable views (default 3; at least 3).
    pub min_views: usize,
    /// Smallest `λ_min / λ_max` of the normals' scatter (default 0.005).
    pub min_normal_spread: f64,
    /// LiDAR board segmentation.
    pub segmentation: SegmentationSettings,
}

impl Default for TargetSettings {
    fn default() -> Self {
        Self {
            pixel_sigma: 0.3,
            range_sigma_m: 0.02,
            min_views: 3,
            min_normal_spread: 0.005,
            segmentation: SegmentationSettings::default(),
        }
    }
}

/// One board view: an image and the LiDAR cloud taken while the board was still.
#[derive(Clone, Copy, Debug)]
pub struct TargetView<'a> {
    /// mono8 pixels, row-major.
    pub image: &'a [u8],
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The LiDAR points (LiDAR frame, metres).
    pub points: &'a [Vector3<f64>],
    /// Optional region of interest for the board's returns.
    pub roi: Option<RoiBox>,
}

/// What happened to one view.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ViewOutcome {
    /// Index of the view in the input.
    pub index: usize,
    /// Why the view was not used (`None`: used).
    pub skipped: Option<String>,
    /// Detected corners (pixels, board order; empty when not found).
    pub corners: Vec<[f64; 2]>,
    /// Board returns found in the cloud.
    pub board_points: usize,
    /// RMS reprojection error of the PnP alone (pixels).
    pub pnp_rms_px: f64,
    /// Final reprojection residual norm per corner (pixels).
    pub reprojection_px: Vec<f64>,
    /// Final signed plane distance per board return (metres).
    pub plane_distance_m: Vec<f64>,
    /// Final `T_camera_board`.
    pub camera_board: Option<SE3>,
}

/// The result of a target-based run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TargetResult {
    /// `T_lidar_camera`.
    pub lidar_camera: SE3,
    /// Its covariance (`[ω; v]`, right perturbation).
    pub covariance: Matrix6<f64>,
    /// The closed-form estimate from the planes.
    pub initial: SE3,
    /// Views used.
    pub used_views: usize,
    /// Every view's outcome.
    pub views: Vec<ViewOutcome>,
    /// `λ_min / λ_max` of the normals' scatter.
    pub normal_spread: f64,
    /// Noise estimated from the residuals: pixels.
    pub pixel_sigma: f64,
    /// Noise estimated from the residuals: metres.
    pub range_sigma_m: f64,
    /// LM iterations of the final solve.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// Why a target-based run gave no extrinsic.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TargetError {
    /// A setting is invalid.
    #[error("target-based setting `{field}`: expected {expected}, got {got}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is valid.
        expected: &'static str,
        /// The value.
        got: String,
    },
    /// Too few views had the board in both sensors.
    #[error("{usable} of {views} board views usable, at least {needed} needed; skipped: {reasons}")]
    TooFewViews {
        /// Usable views.
        usable: usize,
        /// All views.
        views: usize,
        /// The minimum.
        needed: usize,
        /// Why views were skipped.
        reasons: String,
    },
    /// The board normals do not determine the extrinsic.
    #[error(
        "degenerate board poses: the {usable} normals do not span 3-D space (λ_min/λ_max = {spread:.2e} < {min:.2e}); \
         fewer than 3 non-parallel normals leave the translation along the common direction unobserved — tilt the board \
         differently between views"
    )]
    Degenerate {
        /// Usable views.
        usable: usize,
        /// The spread found.
        spread: f64,
        /// The threshold.
        min: f64,
    },
    /// The solver failed.
    #[error("target-based solve failed: {0}")]
    Solver(String),
}

struct Usable {
    index: usize,
    corners: Vec<Vector2<f64>>,
    points: Vec<Vector3<f64>>,
    camera_board: SE3,
    camera_plane: Plane,
    lidar_plane: Plane,
}

/// Runs the target-based calibration on `views` of `target` (inner corners; `outline_m` the
/// plate's width × height for the LiDAR segmentation) seen by `camera`. See the module
/// documentation.
pub fn calibrate_target_based(
    target: &BoardTarget,
    outline_m: (f64, f64),
    camera: &CameraModel,
    views: &[TargetView<'_>],
    settings: &TargetSettings,
) -> Result<TargetResult, TargetError> {
    let setting = |field, expected, got: f64| TargetError::Setting { field, expected, got: got.to_string() };
    if !(settings.pixel_sigma.is_finite() && settings.pixel_sigma > 0.0) {
        return Err(setting("pixel_sigma", "pixels > 0", settings.pixel_sigma));
    }
    if !(settings.range_sigma_m.is_finite() && settings.range_sigma_m > 0.0) {
        return Err(setting("range_sigma_m", "metres > 0", settings.range_sigma_m));
    }
    if settings.min_views < 3 {
        return Err(setting("min_views", "at least 3", settings.min_views as f64));
    }
    if !(settings.min_normal_spread.is_finite() && settings.min_normal_spread > 0.0) {
        return Err(setting("min_normal_spread", "a ratio > 0", settings.min_normal_spread));
    }
    let (rows, cols) = match target.layout() {
        rigcal_sensors::factors::board_pnp::BoardLayout::Checkerboard { rows, cols, .. } => (*rows, *cols),
        _ => return Err(setting("board", "a checkerboard target", f64::NAN)),
    };
    let mut outcomes = Vec::with_capacity(views.len());
    let mut usable = Vec::new();
    for (index, v) in views.iter().enumerate() {
        let mut out = ViewOutcome {
            index,
            skipped: None,
            corners: Vec::new(),
            board_points: 0,
            pnp_rms_px: f64::NAN,
            reprojection_px: Vec::new(),
            plane_distance_m: Vec::new(),
            camera_board: None,
        };
        let step = (|| -> Result<Usable, ViewSkip> {
            let det = detect_checkerboard(v.image, v.width, v.height, rows, cols).map_err(ViewSkip::Image)?;
            out.corners = det.corners.iter().map(|c| [c.x, c.y]).collect();
            let pose = solve_board_pose(target, &det.corners, camera, settings.pixel_sigma).map_err(ViewSkip::Pnp)?;
            out.pnp_rms_px = pose.rms_px;
            let seg = segment_board(v.points, outline_m.0, outline_m.1, v.roi.as_ref(), &settings.segmentation)
                .map_err(ViewSkip::Lidar)?;
            out.board_points = seg.indices.len();
            Ok(Usable {
                index,
                corners: det.corners,
                points: seg.indices.iter().map(|&i| v.points[i]).collect(),
                camera_board: pose.camera_board,
                camera_plane: Plane::from_board_pose(&pose.camera_board),
                lidar_plane: seg.plane,
            })
        })();
        match step {
            Ok(u) => usable.push(u),
            Err(why) => out.skipped = Some(why.to_string()),
        }
        outcomes.push(out);
    }
    if usable.len() < settings.min_views {
        let reasons: Vec<String> =
            outcomes.iter().filter_map(|o| o.skipped.as_ref().map(|s| format!("view {}: {s}", o.index))).collect();
        return Err(TargetError::TooFewViews {
            usable: usable.len(),
            views: views.len(),
            needed: settings.min_views,
            reasons: if reasons.is_empty() { "none".into() } else { reasons.join("; ") },
        });
    }
    let mut scatter = Matrix3::zeros();
    for u in &usable {
        scatter += u.camera_plane.normal * u.camera_plane.normal.transpose();
    }
    let e = scatter.symmetric_eigenvalues();
    let spread = e.min() / e.max();
    if spread.is_nan() || spread < settings.min_normal_spread {
        return Err(TargetError::Degenerate { usable: usable.len(), spread, min: settings.min_normal_spread });
    }
    let cam_planes: Vec<Plane> = usable.iter().map(|u| u.camera_plane).collect();
    let lid_planes: Vec<Plane> = usable.iter().map(|u| u.lidar_plane).collect();
    let initial = extrinsic_from_planes(&cam_planes, &lid_planes).map_err(|e| TargetError::Solver(e.to_string()))?;

    let x_key = Key::symbol('x', 0);
    let board_key = |k: usize| Key::symbol('b', k as u64);
    let solve = |px: f64,
                 range: f64,
                 start: &Values|
     -> Result<(Values, Matrix6<f64>, usize, Termination), TargetError> {
        let err = |e: String| TargetError::Solver(e);
        let mut graph = FactorGraph::new();
        for (k, u) in usable.iter().enumerate() {
            graph.add(
                BoardPnpFactor::new(board_key(k), target, &u.corners, *camera, px).map_err(|e| err(e.to_string()))?,
            );
            graph.add(
                LidarBoardRangeFactor::new(x_key, board_key(k), &u.points, range).map_err(|e| err(e.to_string()))?,
            );
        }
        let options = SolverOptions {
            max_iterations: 100,
            function_tolerance: 1e-12,
            gradient_tolerance: 1e-12,
            step_tolerance: 1e-12,
            ..SolverOptions::default()
        };
        let mut opt = Optimizer::new(&graph, start, &[], options).map_err(|e| err(e.to_string()))?;
        let summary = opt.run().map_err(|e| err(e.to_string()))?.clone();
        let cov = opt.marginal_covariance(&[x_key]).map_err(|e| err(e.to_string()))?;
        Ok((opt.values().clone(), Matrix6::from_fn(|i, j| cov.matrix[(i, j)]), summary.iterations, summary.termination))
    };
    let mut start = Values::new();
    let ins = |v: &mut Values, k: Key, p: SE3| v.insert(k, p).map_err(|e| TargetError::Solver(e.to_string()));
    ins(&mut start, x_key, initial)?;
    for (k, u) in usable.iter().enumerate() {
        ins(&mut start, board_key(k), u.camera_board)?;
    }
    let (first, _, _, _) = solve(settings.pixel_sigma, settings.range_sigma_m, &start)?;
    let (rms_px, rms_m) = residual_rms(&usable, target, camera, &first, x_key, board_key);
    let pixel_sigma = rms_px.max(settings.pixel_sigma / 10.0);
    let range_sigma_m = rms_m.max(settings.range_sigma_m / 10.0);
    let (values, covariance, iterations, termination) = solve(pixel_sigma, range_sigma_m, &first)?;
    let lidar_camera =
        *values.get::<SE3>(x_key).ok_or_else(|| TargetError::Solver("extrinsic missing from the result".into()))?;
    for (k, u) in usable.iter().enumerate() {
        let t_cb =
            *values.get::<SE3>(board_key(k)).ok_or_else(|| TargetError::Solver(format!("board pose {k} missing")))?;
        let o = &mut outcomes[u.index];
        o.camera_board = Some(t_cb);
        o.reprojection_px = reprojection(target, camera, &t_cb, &u.corners);
        o.plane_distance_m = plane_distances(&lidar_camera, &t_cb, &u.points);
    }
    Ok(TargetResult {
        lidar_camera,
        covariance,
        initial,
        used_views: usable.len(),
        views: outcomes,
        normal_spread: spread,
        pixel_sigma,
        range_sigma_m,
        iterations,
        termination,
    })
}

/// Per-corner reprojection residual norms (pixels); NaN where a corner does not project.
fn reprojection(target: &BoardTarget, camera: &CameraModel, t_cb: &SE3, corners: &[Vector2<f64>]) -> Vec<f64> {
    target
        .points()
        .iter()
        .zip(corners)
        .map(|(p, z)| camera.project_point(&t_cb.act(p)).map_or(f64::NAN, |uv| (uv - z).norm()))
        .collect()
}

/// Signed distances of LiDAR points to the board plane `z = 0` (metres), as the plane factor.
fn plane_distances(t_lc: &SE3, t_cb: &SE3, points: &[Vector3<f64>]) -> Vec<f64> {
    let to_board = t_lc.compose(t_cb).inverse();
    points.iter().map(|p| to_board.act(p).z).collect()
}

/// Range errors of LiDAR points to the board plane along their rays (metres), as the range
/// factor.
fn range_residuals(t_lc: &SE3, t_cb: &SE3, points: &[Vector3<f64>]) -> Vec<f64> {
    let to_board = t_lc.compose(t_cb).inverse();
    points
        .iter()
        .map(|p| {
            let d = to_board.rotation.act(&p.normalize());
            to_board.act(p).z / d.z
        })
        .collect()
}

fn residual_rms(
    usable: &[Usable],
    target: &BoardTarget,
    camera: &CameraModel,
    values: &Values,
    x_key: Key,
    board_key: impl Fn(usize) -> Key,
) -> (f64, f64) {
    let Some(x) = values.get::<SE3>(x_key) else { return (f64::NAN, f64::NAN) };
    let (mut px2, mut npx, mut m2, mut nm) = (0.0, 0usize, 0.0, 0usize);
    for (k, u) in usable.iter().enumerate() {
        let Some(t_cb) = values.get::<SE3>(board_key(k)) else { continue };
        for r in reprojection(target, camera, t_cb, &u.corners) {
            if r.is_finite() {
                px2 += r * r;
                npx += 2;
            }
        }
        for d in range_residuals(x, t_cb, &u.points) {
            m2 += d * d;
            nm += 1;
        }
    }
    ((px2 / npx.max(1) as f64).sqrt(), (m2 / nm.max(1) as f64).sqrt())
}
