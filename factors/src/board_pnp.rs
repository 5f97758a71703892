//! Calibration-board PnP: the pose of a planar target from one image, as a factor and solved.
//!
//! A [`BoardTarget`] lists the target's points `P_k` in the board frame, all on its plane
//! `z = 0` (metres): a checkerboard's inner corners (`rows × cols`, corner `k = i·cols + j` at
//! `(j·s, i·s, 0)` for square size `s`), or an explicit list. One image observes them at pixels
//! `z_k` (same order). The board pose in the camera is `T_camera_board` (`p_c = T_camera_board ·
//! P`).
//!
//! # The factor
//!
//! [`BoardPnpFactor`], keys `[T_camera_board (SE3)]`, or `[T_camera_board, intrinsics
//! (VectorVariable)]` after [`BoardPnpFactor::with_intrinsics`] (intrinsics layout in
//! [`crate::camera_model`]). Residual (`2N`, pixels), noise `σ` pixels on every coordinate:
//!
//! ```text
//! r_{2k..2k+2} = π(R P_k + t; θ) − z_k
//! ∂r_k/∂δ = J_π(p_c) · [−R P_k^, R]             (T ← T · Exp([ω; v]): p_c + R(ω × P_k + v))
//! ∂r_k/∂θ = ∂π/∂θ
//! ```
//!
//! Any corner at depth `≤ MIN_DEPTH` makes the residual undefined (the engine rejects the
//! step). A robust kernel, if set, applies to the whole image (one factor), not per corner.
//!
//! # The solve ([`solve_board_pose`])
//!
//! 1. Unproject every corner to its undistorted normalized ray `(x_k, y_k, 1)`
//!    ([`CameraModel::unproject`]).
//! 2. Homography `(x, y, 1)ᵀ ~ H (X, Y, 1)ᵀ` by the normalized DLT (Hartley: both point sets
//!    translated to their centroid and scaled to mean distance √2; `h` the right singular
//!    vector of the smallest singular value of the `2N × 9` system).
//! 3. `H = λ [r1 r2 t]`: `λ = 2 / (‖h1‖ + ‖h2‖)` with the sign giving positive depths;
//!    `R = U Vᵀ` from the SVD of `[r1 r2 r1×r2]` (nearest rotation, det +1).
//! 4. Refine with Levenberg-Marquardt on the engine with one [`BoardPnpFactor`] (the distorted
//!    reprojection error), and return the pose with its covariance `(JᵀJ/σ²)⁻¹` in the tangent
//!    space of the estimate (`[ω; v]`, right perturbation).
//!
//! Errors: fewer than 4 corners, a corner count different from the target's, non-finite
//! pixels, collinear corners or board points (no unique homography), corners that cannot be
//! undistorted, a board (partly) behind the camera.

use crate::camera_model::{CameraError, CameraModel, MIN_DEPTH};
use crate::reprojection::{camera_from, undefined};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix2, Matrix3, Matrix3x6, Matrix6, Vector2, Vector3};
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{
    Factor, FactorCore, FactorError, FactorGraph, Key, NoiseModel, Optimizer, SolverOptions, Termination, Values,
    Variable, SE3, SO3,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Problems with a board target, its observation or the pose solve.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BoardError {
    /// The target description is invalid.
    #[error("invalid board target: {0}")]
    InvalidTarget(String),
    /// Fewer than 4 corners.
    #[error("{found} corners observed; a board pose needs at least 4")]
    TooFewCorners {
        /// Corners given.
        found: usize,
    },
    /// The corners do not match the target's points one to one.
    #[error("{corners} corners for {points} board points")]
    CountMismatch {
        /// Corners given.
        corners: usize,
        /// Board points.
        points: usize,
    },
    /// A corner or pixel sigma is not finite / not positive.
    #[error("{0}")]
    BadMeasurement(String),
    /// The corners (or board points) are collinear: the pose is not determined.
    #[error("degenerate observation: {0}")]
    Degenerate(String),
    /// The board would be (partly) behind the camera.
    #[error("board point {index} is behind the camera (depth {depth:.6} m)")]
    BehindCamera {
        /// The point.
        index: usize,
        /// Its depth.
        depth: f64,
    },
    /// A camera-model problem (e.g. a corner that cannot be undistorted).
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The engine failed (refinement or covariance).
    #[error("board pose refinement failed: {0}")]
    Solver(String),
}

/// How a board target is described (its serialized form).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BoardLayout {
    /// A checkerboard's inner corners: `rows × cols`, square size in metres; corner
    /// `k = i·cols + j` is at `(j·s, i·s, 0)`.
    Checkerboard {
        /// Inner-corner rows.
        rows: usize,
        /// Inner-corner columns.
        cols: usize,
        /// Square size (metres).
        square_size: f64,
    },
    /// Explicit points on the board plane `z = 0` (board frame, metres).
    Points {
        /// The points `[x, y, z]` (`z` must be 0).
        points: Vec<[f64; 3]>,
    },
}

/// A validated planar calibration target. See the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BoardLayout", into = "BoardLayout")]
pub struct BoardTarget {
    layout: BoardLayout,
    points: Vec<Vector3<f64>>,
}

impl TryFrom<BoardLayout> for BoardTarget {
    type Error = BoardError;
    fn try_from(layout: BoardLayout) -> Result<Self, BoardError> {
        let points: Vec<Vector3<f64>> = match &layout {
            BoardLayout::Checkerboard { rows, cols, square_size } => {
                let s = *square_size;
                if !(s.is_finite() && s > 0.0) {
                    return Err(BoardError::InvalidTarget(format!("square size {s} must be finite and > 0")));
                }
                if *rows < 2 || *cols < 2 || rows.saturating_mul(*cols) > 1_000_000 {
                    return Err(BoardError::InvalidTarget(format!(
                        "a checkerboard needs at least 2x2 inner corners (and at most 10^6), got {rows}x{cols}"
                    )));
                }
                (0..*rows)
                    .flat_map(|i| (0..*cols).map(move |j| Vector3::new(j as f64 * s, i as f64 * s, 0.0)))
                    .collect()
            }
            BoardLayout::Points { points } => {
                let pts: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::new(p[0], p[1], p[2])).collect();
                if pts.len() < 4 {
                    return Err(BoardError::InvalidTarget(format!("{} points; at least 4 are needed", pts.len())));
                }
                for (k, p) in pts.iter().enumerate() {
                    if !p.iter().all(|x| x.is_finite()) {
                        return Err(BoardError::InvalidTarget(format!("point {k} is not finite")));
                    }
                    if p.z != 0.0 {
                        return Err(BoardError::InvalidTarget(format!(
                            "point {k} has z = {}; board points lie on the plane z = 0",
                            p.z
                        )));
                    }
                }
                let xy: Vec<Vector2<f64>> = pts.iter().map(|p| p.xy()).collect();
                if let Some(why) = collinear(&xy) {
                    return Err(BoardError::InvalidTarget(format!("the board points are {why}")));
                }
                pts
            }
        };
        Ok(BoardTarget { layout, points })
    }
}

impl From<BoardTarget> for BoardLayout {
    fn from(t: BoardTarget) -> Self {
        t.layout
    }
}

impl BoardTarget {
    /// A checkerboard of `rows × cols` inner corners with squares of `square_size` metres.
    pub fn checkerboard(rows: usize, cols: usize, square_size: f64) -> Result<Self, BoardError> {
        BoardLayout::Checkerboard { rows, cols, square_size }.try_into()
    }

    /// A target from explicit points on the board plane `z = 0` (at least 4, not collinear).
    pub fn from_points(points: &[Vector3<f64>]) -> Result<Self, BoardError> {
        BoardLayout::Points { points: points.iter().map(|p| [p.x, p.y, p.z]).collect() }.try_into()
    }

    /// The points in the board frame (corners in the order of the module documentation).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always `false` (a valid target has at least 4 points).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The description it was built from.
    pub fn layout(&self) -> &BoardLayout {
        &self.layout
    }
}

/// `None` if the 2-D points span a plane; otherwise why not ("collinear", "coincident").
fn collinear(pts: &[Vector2<f64>]) -> Option<&'static str> {
    let n = pts.len() as f64;
    let c = pts.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let mut s = Matrix2::zeros();
    for p in pts {
        let d = p - c;
        s += d * d.transpose();
    }
    let e = s.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi.is_nan() || hi <= 0.0 {
        Some("coincident")
    } else if lo <= 1e-10 * hi {
        Some("collinear")
    } else {
        None
    }
}

/// Reprojection of every board point in one image; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BoardPnpFactor {
    #[serde(flatten)]
    core: FactorCore,
    points: Vec<Vector3<f64>>,
    measured: Vec<Vector2<f64>>,
    /// The camera model (its intrinsics are used unless an intrinsics variable is attached).
    pub camera: CameraModel,
    #[serde(default)]
    has_intrinsics: bool,
}

impl BoardPnpFactor {
    /// The factor for one image of `target`: `corners[k]` observes `target.points()[k]`, with
    /// pixel noise `pixel_sigma`; key `[T_camera_board]`.
    pub fn new(
        camera_board: Key,
        target: &BoardTarget,
        corners: &[Vector2<f64>],
        camera: CameraModel,
        pixel_sigma: f64,
    ) -> Result<Self, BoardError> {
        if corners.len() != target.len() {
            return Err(BoardError::CountMismatch { corners: corners.len(), points: target.len() });
        }
        Self::from_correspondences(camera_board, target.points(), corners, camera, pixel_sigma)
    }

    /// The factor for explicit correspondences `points[k] ↔ corners[k]` (e.g. a partly
    /// detected board; the points need not be planar here), at least 4.
    pub fn from_correspondences(
        camera_board: Key,
        points: &[Vector3<f64>],
        corners: &[Vector2<f64>],
        camera: CameraModel,
        pixel_sigma: f64,
    ) -> Result<Self, BoardError> {
        if corners.len() != points.len() {
            return Err(BoardError::CountMismatch { corners: corners.len(), points: points.len() });
        }
        if corners.len() < 4 {
            return Err(BoardError::TooFewCorners { found: corners.len() });
        }
        if let Some(k) = corners.iter().position(|c| !c.iter().all(|x| x.is_finite())) {
            return Err(BoardError::BadMeasurement(format!("corner {k} is not finite")));
        }
        if let Some(k) = points.iter().position(|c| !c.iter().all(|x| x.is_finite())) {
            return Err(BoardError::InvalidTarget(format!("point {k} is not finite")));
        }
        let noise = NoiseModel::isotropic(2 * corners.len(), pixel_sigma)
            .map_err(|e| BoardError::BadMeasurement(format!("pixel sigma: {e}")))?;
        Ok(Self {
            core: FactorCore::new(vec![camera_board], noise),
            points: points.to_vec(),
            measured: corners.to_vec(),
            camera,
            has_intrinsics: false,
        })
    }

    /// Makes the intrinsics a variable: `key` (a `VectorVariable` in the layout of the factor's
    /// camera model) becomes the second key.
    pub fn with_intrinsics(mut self, key: Key) -> Self {
        if !self.has_intrinsics {
            self.core.keys.push(key);
            self.has_intrinsics = true;
        }
        self
    }

    rigcal_engine::impl_with_robust! {
        /// The same factor with a robust kernel (on the whole image's squared error).
    }

    /// The board points `P_k` (board frame, metres).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The observed pixels `z_k`, in the order of [`BoardPnpFactor::points`].
    pub fn measured(&self) -> &[Vector2<f64>] {
        &self.measured
    }
}

#[typetag::serde]
impl Factor for BoardPnpFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        2 * self.points.len()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        mut jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let t_cb = rigcal_engine::factor::variable_as::<SE3>(vars, 0)?;
        let camera = camera_from(&self.camera, vars, self.has_intrinsics.then_some(1))?;
        let r: Matrix3<f64> = t_cb.rotation.matrix();
        let n_intr = camera.num_parameters();
        for (k, (p, z)) in self.points.iter().zip(&self.measured).enumerate() {
            let p_c = r * p + t_cb.translation;
            let proj = camera.project_fixed(&p_c).map_err(undefined)?;
            residual[2 * k] = proj.uv.x - z.x;
            residual[2 * k + 1] = proj.uv.y - z.y;
            if let Some(jac) = jacobian.as_mut() {
                let mut d = Matrix3x6::zeros();
                d.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-r * hat(p)));
                d.fixed_view_mut::<3, 3>(0, 3).copy_from(&r);
                jac.fixed_view_mut::<2, 6>(2 * k, 0).copy_from(&(proj.d_point * d));
                if self.has_intrinsics {
                    for c in 0..n_intr {
                        jac[(2 * k, 6 + c)] = proj.d_intrinsics[(0, c)];
                        jac[(2 * k + 1, 6 + c)] = proj.d_intrinsics[(1, c)];
                    }
                }
            }
        }
        Ok(())
    }
}

/// A board pose estimated from one image.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BoardPose {
    /// `T_camera_board` (refined).
    pub camera_board: SE3,
    /// Its covariance (6x6, `[ω; v]`, right perturbation of `camera_board`), from the pixel
    /// sigma given to [`solve_board_pose`].
    pub covariance: Matrix6<f64>,
    /// The closed-form (homography) estimate the refinement started from.
    pub initial: SE3,
    /// RMS reprojection error per pixel coordinate after refinement (pixels).
    pub rms_px: f64,
    /// Iterations of the refinement.
    pub iterations: usize,
    /// Why the refinement stopped.
    pub termination: Termination,
}

/// Similarity normalization of 2-D points (Hartley): `T` maps them to centroid 0 and mean
/// distance √2.
fn normalization(pts: &[Vector2<f64>]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let c = pts.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let mean_dist = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    let s = std::f64::consts::SQRT_2 / mean_dist.max(1e-300);
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// Homography `x ~ H X` from the board plane `X = (X, Y)` to points `x` by the normalized DLT.
fn homography(board: &[Vector2<f64>], image: &[Vector2<f64>]) -> Result<Matrix3<f64>, BoardError> {
    let tb = normalization(board);
    let ti = normalization(image);
    let n = board.len();
    // At least 9 rows so the SVD yields all 9 right singular vectors.
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for k in 0..n {
        let p = tb * Vector3::new(board[k].x, board[k].y, 1.0);
        let q = ti * Vector3::new(image[k].x, image[k].y, 1.0);
        let (x, y) = (q.x / q.z, q.y / q.z);
        for c in 0..3 {
            a[(2 * k, 3 + c)] = -p[c];
            a[(2 * k, 6 + c)] = y * p[c];
            a[(2 * k + 1, c)] = p[c];
            a[(2 * k + 1, 6 + c)] = -x * p[c];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.ok_or_else(|| BoardError::Degenerate("SVD failed".into()))?;
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (smallest, second) = (order[0], order[1]);
    if sv[second].is_nan() || sv[second] <= 1e-9 * sv.max() {
        return Err(BoardError::Degenerate(
            "the homography is not unique (points in a degenerate configuration)".into(),
        ));
    }
    let h = v_t.row(smallest);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let ti_inv = ti.try_inverse().ok_or_else(|| BoardError::Degenerate("normalization".into()))?;
    Ok(ti_inv * hn * tb)
}

/// The nearest rotation (Frobenius) to a 3x3 matrix, `U diag(1, 1, det(U Vᵀ)) Vᵀ`.
fn nearest_rotation(m: &Matrix3<f64>) -> Result<Matrix3<f64>, BoardError> {
    let svd = m.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v)) => (u, v),
        _ => return Err(BoardError::Degenerate("SVD of the rotation failed".into())),
    };
    let d = (u * v_t).determinant().signum();
    Ok(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t)
}

fn check_corners(target: &BoardTarget, corners: &[Vector2<f64>]) -> Result<(), BoardError> {
    if corners.len() < 4 {
        return Err(BoardError::TooFewCorners { found: corners.len() });
    }
    if corners.len() != target.len() {
        return Err(BoardError::CountMismatch { corners: corners.len(), points: target.len() });
    }
    if let Some(k) = corners.iter().position(|c| !c.iter().all(|x| x.is_finite())) {
        return Err(BoardError::BadMeasurement(format!("corner {k} is not finite")));
    }
    Ok(())
}

/// The closed-form board pose `T_camera_board` from the homography (steps 1–3 of the module
/// documentation), without refinement.
pub fn initialize_board_pose(
    target: &BoardTarget,
    corners: &[Vector2<f64>],
    camera: &CameraModel,
) -> Result<SE3, BoardError> {
    check_corners(target, corners)?;
    let rays: Vec<Vector2<f64>> =
        corners.iter().map(|c| camera.unproject(c).map(|r| r.xy())).collect::<Result<_, _>>()?;
    if let Some(why) = collinear(&rays) {
        return Err(BoardError::Degenerate(format!("the corners are {why}")));
    }
    let board: Vec<Vector2<f64>> = target.points().iter().map(|p| p.xy()).collect();
    let h = homography(&board, &rays)?;
    let (h1, h2, h3) = (h.column(0).into_owned(), h.column(1).into_owned(), h.column(2).into_owned());
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    // Depth of point k is λ (H (X, Y, 1))_z: choose the sign making the mean depth positive.
    let w: Vec<f64> = board.iter().map(|p| (h * Vector3::new(p.x, p.y, 1.0)).z).collect();
    if w.iter().sum::<f64>() < 0.0 {
        lambda = -lambda;
    }
    if !lambda.is_finite() {
        return Err(BoardError::Degenerate("homography scale".into()));
    }
    for (index, wk) in w.iter().enumerate() {
        let depth = lambda * wk;
        if depth.is_nan() || depth <= MIN_DEPTH {
            return Err(BoardError::BehindCamera { index, depth });
        }
    }
    let r1 = h1 * lambda;
    let r2 = h2 * lambda;
    let t = h3 * lambda;
    let m = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let r = nearest_rotation(&m)?;
    let pose = SE3::new(SO3::from_matrix(&r), t);
    for (index, p) in target.points().iter().enumerate() {
        let depth = pose.act(p).z;
        if depth.is_nan() || depth <= MIN_DEPTH {
            return Err(BoardError::BehindCamera { index, depth });
        }
    }
    Ok(pose)
}

/// The board pose from one image of `target` (`corners[k]` observes `target.points()[k]`)
/// with pixel noise `pixel_sigma`: closed form, then LM refinement, with covariance. See the
/// module documentation.
pub fn solve_board_pose(
    target: &BoardTarget,
    corners: &[Vector2<f64>],
    camera: &CameraModel,
    pixel_sigma: f64,
) -> Result<BoardPose, BoardError> {
    check_corners(target, corners)?;
    let key = Key::symbol('b', 0);
    let factor = BoardPnpFactor::new(key, target, corners, *camera, pixel_sigma)?;
    let initial = initialize_board_pose(target, corners, camera)?;
    let mut graph = FactorGraph::new();
    graph.add(factor);
    let mut values = Values::new();
    values.insert(key, initial).map_err(|e| BoardError::Solver(e.to_string()))?;
    let options = SolverOptions {
        max_iterations: 50,
        function_tolerance: 1e-14,
        gradient_tolerance: 1e-14,
        step_tolerance: 1e-14,
        ..SolverOptions::default()
    };
    let solver_err = |e: rigcal_engine::EngineError| BoardError::Solver(e.to_string());
    let mut opt = Optimizer::new(&graph, &values, &[], options).map_err(solver_err)?;
    let summary = opt.run().map_err(solver_err)?.clone();
    let cov = opt.marginal_covariance(&[key]).map_err(solver_err)?;
    let result = opt.values();
    let pose = *result.get::<SE3>(key).ok_or_else(|| BoardError::Solver("pose missing from the result".into()))?;
    // cost = 0.5 Σ (r/σ)² over 2N coordinates.
    let rms_px = (2.0 * summary.final_cost / (2 * corners.len()) as f64).sqrt() * pixel_sigma;
    Ok(BoardPose {
        camera_board: pose,
        covariance: Matrix6::from_fn(|i, j| cov.matrix[(i, j)]),
        initial,
        rms_px,
        iterations: summary.iterations,
        termination: summary.termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera_model::test_support::cameras;
    use nalgebra::Vector6;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;
    use rigcal_engine::VectorVariable;

    /// A pose of a 9x6 / 0.05 m board in front of the camera, centred roughly on the axis.
    fn board_pose(rng: &mut StdRng) -> SE3 {
        let tilt = Vector3::new(rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6), rng.random_range(-3.0..3.0));
        let r = SO3::exp(&tilt);
        let centre = Vector3::new(0.2, 0.125, 0.0);
        let pos = Vector3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.2..0.2), rng.random_range(1.0..3.0));
        // p_c = R (P − centre) + pos.
        SE3::new(r, pos - r.act(&centre))
    }

    fn observe(camera: &CameraModel, target: &BoardTarget, pose: &SE3) -> Vec<Vector2<f64>> {
        target.points().iter().map(|p| camera.project_point(&pose.act(p)).unwrap()).collect()
    }

    #[test]
    fn jacobians_match_central_differences() {
        let target = BoardTarget::checkerboard(3, 4, 0.05).unwrap();
        let mut rng = StdRng::seed_from_u64(9);
        for cam in cameras() {
            for trial in 0..200 {
                let pose = board_pose(&mut rng);
                let corners: Vec<Vector2<f64>> = observe(&cam, &target, &pose)
                    .iter()
                    .map(|c| c + Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)))
                    .collect();
                let f = BoardPnpFactor::new(Key(0), &target, &corners, cam, 0.5).unwrap();
                if trial % 2 == 0 {
                    check_jacobians(&f, &[&pose], 1e-6, 1e-5).unwrap();
                } else {
                    let intr = VectorVariable::from_slice(&cam.parameters());
                    let f = f.with_intrinsics(Key(1));
                    check_jacobians(&f, &[&pose, &intr], 1e-6, 1e-5).unwrap();
                }
            }
        }
    }

    #[test]
    fn zero_residual_at_truth_and_serde_round_trip() {
        let target = BoardTarget::checkerboard(6, 9, 0.05).unwrap();
        let mut rng = StdRng::seed_from_u64(2);
        for cam in cameras() {
            let pose = board_pose(&mut rng);
            let corners = observe(&cam, &target, &pose);
            let f = BoardPnpFactor::new(Key(4), &target, &corners, cam, 0.3)
                .unwrap()
                .with_robust(RobustKernel::Cauchy(3.0));
            let mut r = vec![1.0; f.residual_dim()];
            f.evaluate(&[&pose], &mut r, None).unwrap();
            assert!(r.iter().all(|x| x.abs() < 1e-9));
            let moved = pose.compose(&SE3::exp(&Vector6::new(0.01, -0.02, 0.0, 0.01, 0.0, 0.03)));
            f.evaluate(&[&moved], &mut r, None).unwrap();
            let boxed: Box<dyn Factor> = Box::new(f);
            let back: Box<dyn Factor> = serde_json::from_str(&serde_json::to_string(&boxed).unwrap()).unwrap();
            let mut r2 = vec![0.0; back.residual_dim()];
            back.evaluate(&[&moved], &mut r2, None).unwrap();
            assert_eq!(r, r2);
            assert_eq!(back.noise_model(), boxed.noise_model());
        }
        // The target itself round-trips (as its layout).
        let json = serde_json::to_string(&target).unwrap();
        assert!(json.contains("checkerboard"));
        assert_eq!(serde_json::from_str::<BoardTarget>(&json).unwrap(), target);
    }

    #[test]
    fn closed_form_and_refinement_recover_the_pose() {
        let target = BoardTarget::checkerboard(6, 9, 0.05).unwrap();
        let mut rng = StdRng::seed_from_u64(21);
        for cam in cameras() {
            for _ in 0..10 {
                let pose = board_pose(&mut rng);
                let corners = observe(&cam, &target, &pose);
                let init = initialize_board_pose(&target, &corners, &cam).unwrap();
                let e0 = init.between(&pose).log();
                assert!(e0.amax() < 1e-7, "closed form error {e0}");
                let sol = solve_board_pose(&target, &corners, &cam, 0.3).unwrap();
                let e = sol.camera_board.between(&pose).log();
                assert!(e.amax() < 1e-9, "refined error {e}");
                assert!(sol.rms_px < 1e-6);
                assert!(sol.covariance.symmetric_eigenvalues().min() > 0.0);
            }
        }
    }

    #[test]
    fn error_cases() {
        assert!(BoardTarget::checkerboard(1, 9, 0.05).is_err());
        assert!(BoardTarget::checkerboard(6, 9, 0.0).is_err());
        assert!(BoardTarget::checkerboard(6, 9, f64::NAN).is_err());
        let line: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64 * 0.1, i as f64 * 0.2, 0.0)).collect();
        assert!(matches!(BoardTarget::from_points(&line), Err(BoardError::InvalidTarget(_))));
        let off_plane = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.1),
            Vector3::new(1.0, 1.0, 0.0),
        ];
        assert!(BoardTarget::from_points(&off_plane).is_err());
        assert!(BoardTarget::from_points(&off_plane[..3]).is_err());
        let bad: Result<BoardTarget, _> =
            serde_json::from_str(r#"{"kind":"checkerboard","rows":0,"cols":3,"square_size":0.1}"#);
        assert!(bad.is_err());

        let cam = cameras()[0];
        let square = BoardTarget::from_points(&[
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.3, 0.0, 0.0),
            Vector3::new(0.3, 0.3, 0.0),
            Vector3::new(0.0, 0.3, 0.0),
        ])
        .unwrap();
        let pose = SE3::new(SO3::exp(&Vector3::new(0.1, 0.2, 0.0)), Vector3::new(-0.1, -0.1, 1.5));
        let corners = observe(&cam, &square, &pose);
        // Exactly 4 corners are enough.
        let sol = solve_board_pose(&square, &corners, &cam, 1.0).unwrap();
        assert!(sol.camera_board.between(&pose).log().amax() < 1e-9);
        assert!(matches!(
            solve_board_pose(&square, &corners[..3], &cam, 1.0),
            Err(BoardError::TooFewCorners { found: 3 })
        ));
        let target = BoardTarget::checkerboard(6, 9, 0.05).unwrap();
        assert!(matches!(solve_board_pose(&target, &corners, &cam, 1.0), Err(BoardError::CountMismatch { .. })));
        let mut nan = corners.clone();
        nan[1].x = f64::NAN;
        assert!(matches!(solve_board_pose(&square, &nan, &cam, 1.0), Err(BoardError::BadMeasurement(_))));
        assert!(matches!(solve_board_pose(&square, &corners, &cam, 0.0), Err(BoardError::BadMeasurement(_))));
        // Collinear corners.
        let line_px: Vec<Vector2<f64>> =
            (0..4).map(|i| Vector2::new(100.0 + 10.0 * i as f64, 200.0 + 5.0 * i as f64)).collect();
        assert!(matches!(solve_board_pose(&square, &line_px, &cam, 1.0), Err(BoardError::Degenerate(_))));
        // A board crossing the camera plane: a pinhole "image" made by dividing by z of either
        // sign is fitted exactly by a homography, but some depths are negative.
        let crossing = SE3::new(SO3::exp(&Vector3::new(0.0, 1.2, 0.0)), Vector3::new(0.0, 0.0, 0.1));
        let px: Vec<Vector2<f64>> = square
            .points()
            .iter()
            .map(|p| {
                let q = crossing.act(p);
                Vector2::new(cam.fx() * q.x / q.z + cam.cx(), cam.fy() * q.y / q.z + cam.cy())
            })
            .collect();
        assert!(square.points().iter().any(|p| crossing.act(p).z < 0.0));
        assert!(matches!(initialize_board_pose(&square, &px, &cam), Err(BoardError::BehindCamera { .. })));
        // A factor evaluated at a pose with the board behind the camera is undefined.
        let f = BoardPnpFactor::new(Key(0), &square, &corners, cam, 1.0).unwrap();
        let behind = SE3::new(SO3::identity(), Vector3::new(0.0, 0.0, -1.0));
        let mut r = vec![0.0; 8];
        assert!(matches!(f.evaluate(&[&behind], &mut r, None), Err(FactorError::Undefined(_))));
    }
}
