//! Target-based LiDAR–camera constraint: LiDAR points on a calibration board lie on its plane.
//!
//! The board's plane is `z = 0` of the board frame, whose pose in the camera is
//! `T_camera_board` (from board PnP, [`crate::board_pnp`]); the extrinsic is `T_lidar_camera`
//! (`p_lidar = T_lidar_camera · p_camera`). For LiDAR points `p_k` (LiDAR frame, metres)
//! segmented on the board, residual `k` (of `N`, metres) is the signed distance to the plane:
//!
//! ```text
//! p_c = T_lidar_camera⁻¹ · p_k,   q = T_camera_board⁻¹ · p_c,   r_k = e_zᵀ q
//! ∂r_k/∂δ_lc = e_zᵀ R_cbᵀ [p_c^, −I]          (right perturbations T ← T · Exp([ω; v]))
//! ∂r_k/∂δ_cb = e_zᵀ [q^, −I]
//! ```
//!
//! Keys `[T_lidar_camera, T_camera_board]` (both SE3). The board pose is a variable so that a
//! joint target-based calibration (this factor with [`crate::board_pnp::BoardPnpFactor`] per
//! board pose) estimates both; hold it fixed in the optimizer for a two-stage solve. Noise:
//! `σ` metres on each point's distance (isotropic, dimension `N`); an optional robust kernel
//! applies to the whole set (one factor). This is the target-based baseline of Zhang et al.'s
//! Section III comparison: one board pose constrains only the 3 degrees of freedom of its
//! plane, so several poses with different normals are needed (at least three non-parallel
//! normals for the translation).
//!
//! Validation: at least 3 finite points, not collinear (they must determine a plane), and a
//! finite positive `σ`.
//!
//! Also here: [`fit_plane`] (least-squares plane of points) and [`extrinsic_from_planes`], the
//! closed-form initialization of `T_lidar_camera` from matched planes: with plane `(n, d)`
//! meaning `nᵀ p = d`, `n_l = R n_c` and `d_l = d_c + n_lᵀ t`, so `R` is the Kabsch rotation of
//! the normals and `t` the linear least-squares solution of `n_l,iᵀ t = d_l,i − d_c,i`.

use nalgebra::{DMatrixViewMut, Matrix3, SymmetricEigen, Vector3};
use rigcal_engine::factor::variable_as;
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3, SO3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Problems with board-plane data.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlaneError {
    /// Fewer than 3 points.
    #[error("{found} points on the board; at least 3 are needed")]
    TooFewPoints {
        /// Points given.
        found: usize,
    },
    /// A point is not finite.
    #[error("point {0} is not finite")]
    NonFinite(usize),
    /// The points do not determine a plane, or the planes do not determine the extrinsic.
    #[error("degenerate: {0}")]
    Degenerate(String),
    /// The range sigma is not finite and positive.
    #[error("range sigma {0} must be finite and > 0")]
    BadSigma(f64),
    /// Plane lists of different lengths.
    #[error("{camera} camera planes for {lidar} LiDAR planes")]
    CountMismatch {
        /// Camera planes.
        camera: usize,
        /// LiDAR planes.
        lidar: usize,
    },
}

/// A plane `{p : nᵀ p = d}` with unit normal `n`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Signed distance of the plane from the origin along `normal`.
    pub distance: f64,
}

impl Plane {
    /// The plane `z = 0` of a board with pose `T_camera_board`, in the camera frame, oriented
    /// away from the origin (`distance ≥ 0`).
    pub fn from_board_pose(camera_board: &SE3) -> Self {
        let n = camera_board.rotation.act(&Vector3::z());
        Plane { normal: n, distance: n.dot(&camera_board.translation) }.oriented()
    }

    /// The same plane with the normal flipped, if needed, so that `distance ≥ 0`.
    pub fn oriented(self) -> Self {
        if self.distance < 0.0 {
            Plane { normal: -self.normal, distance: -self.distance }
        } else {
            self
        }
    }

    /// Signed distance `nᵀ p − d`.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) - self.distance
    }
}

/// Checks that points are finite and span a plane; returns their centroid and scatter
/// eigen-decomposition.
fn plane_scatter(points: &[Vector3<f64>]) -> Result<(Vector3<f64>, SymmetricEigen<f64, nalgebra::U3>), PlaneError> {
    if points.len() < 3 {
        return Err(PlaneError::TooFewPoints { found: points.len() });
    }
    if let Some(k) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(PlaneError::NonFinite(k));
    }
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p) / points.len() as f64;
    let mut s = Matrix3::zeros();
    for p in points {
        let d = p - c;
        s += d * d.transpose();
    }
    let eig = SymmetricEigen::new(s);
    let mut e: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    e.sort_by(f64::total_cmp);
    if e[2].is_nan() || e[2] <= 0.0 || e[1] <= 1e-10 * e[2] {
        return Err(PlaneError::Degenerate("the points are collinear or coincident".into()));
    }
    Ok((c, eig))
}

/// The least-squares plane through points (at least 3, not collinear), oriented so that
/// `distance ≥ 0`.
pub fn fit_plane(points: &[Vector3<f64>]) -> Result<Plane, PlaneError> {
    let (c, eig) = plane_scatter(points)?;
    let i = eig.eigenvalues.imin();
    let n = eig.eigenvectors.column(i).normalize();
    Ok(Plane { normal: n, distance: n.dot(&c) }.oriented())
}

/// `T_lidar_camera` from the same board planes seen in the camera frame and in the LiDAR frame
/// (see the module documentation). Both lists must be oriented alike (e.g. both with
/// `distance ≥ 0`, true when both sensors see the board from the same side); at least three
/// planes with linearly independent normals.
pub fn extrinsic_from_planes(camera: &[Plane], lidar: &[Plane]) -> Result<SE3, PlaneError> {
    if camera.len() != lidar.len() {
        return Err(PlaneError::CountMismatch { camera: camera.len(), lidar: lidar.len() });
    }
    if camera.len() < 3 {
        return Err(PlaneError::Degenerate(format!("{} planes; at least 3 are needed", camera.len())));
    }
    let mut m = Matrix3::zeros();
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (pc, pl) in camera.iter().zip(lidar) {
        m += pl.normal * pc.normal.transpose();
        a += pl.normal * pl.normal.transpose();
        b += pl.normal * (pl.distance - pc.distance);
    }
    let e = a.symmetric_eigenvalues();
    if e.min().is_nan() || e.min() <= 1e-6 * e.max() {
        return Err(PlaneError::Degenerate("the plane normals do not span 3-D space".into()));
    }
    let svd = m.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v)) => (u, v),
        _ => return Err(PlaneError::Degenerate("SVD failed".into())),
    };
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    let t = a.try_inverse().ok_or_else(|| PlaneError::Degenerate("singular normal system".into()))? * b;
    Ok(SE3::new(SO3::from_matrix(&r), t))
}

/// The two poses of a board factor (`[T_lidar_camera, T_camera_board]`) and the rotations its
/// per-point geometry uses; shared with [`crate::lidar_board_range::LidarBoardRangeFactor`].
pub(crate) struct BoardGeometry {
    /// `T_lidar_camera`.
    pub t_lc: SE3,
    /// `T_camera_board`.
    pub t_cb: SE3,
    /// `R_lcᵀ`.
    pub r_lc_t: Matrix3<f64>,
    /// `R_cbᵀ`.
    pub r_cb_t: Matrix3<f64>,
    /// Row z of `R_cbᵀ` (the board normal's row, used by the extrinsic block).
    pub ez_rcbt: nalgebra::RowVector3<f64>,
}

impl BoardGeometry {
    /// From the factor's two variables.
    pub fn new(vars: &[&dyn Variable]) -> Result<Self, FactorError> {
        let t_lc = *variable_as::<SE3>(vars, 0)?;
        let t_cb = *variable_as::<SE3>(vars, 1)?;
        let r_lc_t: Matrix3<f64> = t_lc.rotation.matrix().transpose();
        let r_cb_t: Matrix3<f64> = t_cb.rotation.matrix().transpose();
        let ez_rcbt = r_cb_t.row(2).into_owned();
        Ok(Self { t_lc, t_cb, r_lc_t, r_cb_t, ez_rcbt })
    }

    /// A LiDAR point in the camera frame and in the board frame: `(p_c, q)`.
    pub fn camera_and_board(&self, p: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let p_c = self.r_lc_t * (p - self.t_lc.translation);
        (p_c, self.r_cb_t * (p_c - self.t_cb.translation))
    }
}

/// Point-to-board-plane distances of LiDAR points; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LidarBoardPlaneFactor {
    #[serde(flatten)]
    pub(crate) core: FactorCore<[Key; 2]>,
    /// The LiDAR points on the board (LiDAR frame, metres).
    pub points: Vec<Vector3<f64>>,
}

impl LidarBoardPlaneFactor {
    /// Keys `[T_lidar_camera, T_camera_board]`; `points` in the LiDAR frame (at least 3, not
    /// collinear); `range_sigma` metres on each point-to-plane distance.
    pub fn new(
        lidar_camera: Key,
        camera_board: Key,
        points: &[Vector3<f64>],
        range_sigma: f64,
    ) -> Result<Self, PlaneError> {
        plane_scatter(points)?;
        if !(range_sigma.is_finite() && range_sigma > 0.0) {
            return Err(PlaneError::BadSigma(range_sigma));
        }
        let noise = NoiseModel::isotropic(points.len(), range_sigma).map_err(|_| PlaneError::BadSigma(range_sigma))?;
        Ok(Self { core: FactorCore::new([lidar_camera, camera_board], noise), points: points.to_vec() })
    }

    rigcal_engine::impl_with_robust! {
        /// The same factor with a robust kernel (on the whole set's squared error).
    }
}

#[typetag::serde]
impl Factor for LidarBoardPlaneFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        self.points.len()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        mut jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let g = BoardGeometry::new(vars)?;
        let ez_rcbt = g.ez_rcbt;
        for (k, p) in self.points.iter().enumerate() {
            let (p_c, q) = g.camera_and_board(p);
            residual[k] = q.z;
            if let Some(jac) = jacobian.as_mut() {
                // e_zᵀ R_cbᵀ [p_c^, −I].
                let rot = ez_rcbt * hat(&p_c);
                // e_zᵀ [q^, −I]: row z of q^ is (−q_y, q_x, 0).
                for c in 0..3 {
                    jac[(k, c)] = rot[c];
                    jac[(k, 3 + c)] = -ez_rcbt[c];
                }
                jac[(k, 6)] = -q.y;
                jac[(k, 7)] = q.x;
                jac[(k, 8)] = 0.0;
                jac[(k, 9)] = 0.0;
                jac[(k, 10)] = 0.0;
                jac[(k, 11)] = -1.0;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;

    fn random_pose(rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
        let mut xi = Vector6::zeros();
        for k in 0..6 {
            xi[k] = rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist };
        }
        SE3::exp(&xi)
    }

    /// Board points (board frame, z = 0) mapped into the LiDAR frame.
    fn lidar_points(rng: &mut StdRng, t_lc: &SE3, t_cb: &SE3, n: usize, noise: f64) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                let b = Vector3::new(
                    rng.random_range(0.0..0.5),
                    rng.random_range(0.0..0.4),
                    rng.random_range(-noise..=noise),
                );
                t_lc.act(&t_cb.act(&b))
            })
            .collect()
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(13);
        for _ in 0..200 {
            let t_lc = random_pose(&mut rng, 2.0, 1.0);
            let t_cb = random_pose(&mut rng, 2.0, 3.0);
            let pts = lidar_points(&mut rng, &t_lc, &t_cb, 7, 0.1);
            let f = LidarBoardPlaneFactor::new(Key(0), Key(1), &pts, 0.02).unwrap();
            check_jacobians(&f, &[&t_lc, &t_cb], 1e-6, 1e-6).unwrap();
        }
    }

    #[test]
    fn zero_residual_at_truth_and_serde_round_trip() {
        let mut rng = StdRng::seed_from_u64(14);
        let t_lc = random_pose(&mut rng, 1.0, 0.5);
        let t_cb = random_pose(&mut rng, 1.0, 2.0);
        let pts = lidar_points(&mut rng, &t_lc, &t_cb, 50, 0.0);
        let f = LidarBoardPlaneFactor::new(Key(0), Key(1), &pts, 0.02).unwrap().with_robust(RobustKernel::Huber(2.0));
        let mut r = vec![1.0; 50];
        f.evaluate(&[&t_lc, &t_cb], &mut r, None).unwrap();
        assert!(r.iter().all(|x| x.abs() < 1e-12));
        // Moving the board along its own plane leaves the residual zero; across it, not.
        let slid = t_cb.compose(&SE3::exp(&Vector6::new(0.0, 0.0, 0.3, 0.1, -0.2, 0.0)));
        f.evaluate(&[&t_lc, &slid], &mut r, None).unwrap();
        assert!(r.iter().all(|x| x.abs() < 1e-12));
        let lifted = t_cb.compose(&SE3::exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.05)));
        f.evaluate(&[&t_lc, &lifted], &mut r, None).unwrap();
        assert!(r.iter().all(|x| (x + 0.05).abs() < 1e-12));
        let moved = t_lc.compose(&SE3::exp(&Vector6::new(0.02, 0.01, -0.03, 0.05, 0.0, 0.1)));
        f.evaluate(&[&moved, &t_cb], &mut r, None).unwrap();
        let boxed: Box<dyn Factor> = Box::new(f);
        let back: Box<dyn Factor> = serde_json::from_str(&serde_json::to_string(&boxed).unwrap()).unwrap();
        let mut r2 = vec![0.0; 50];
        back.evaluate(&[&moved, &t_cb], &mut r2, None).unwrap();
        assert_eq!(r, r2);
        assert_eq!(back.robust_kernel(), Some(&RobustKernel::Huber(2.0)));
    }

    #[test]
    fn planes_give_the_extrinsic_in_closed_form() {
        let mut rng = StdRng::seed_from_u64(15);
        let t_lc = random_pose(&mut rng, 1.0, 0.5);
        let mut cam = Vec::new();
        let mut lid = Vec::new();
        for _ in 0..5 {
            // Boards in front of the camera, facing it.
            let t_cb = SE3::new(
                SO3::exp(&Vector3::new(rng.random_range(-0.7..0.7), rng.random_range(-0.7..0.7), 0.0)),
                Vector3::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5), rng.random_range(1.0..3.0)),
            );
            cam.push(Plane::from_board_pose(&t_cb));
            let pts = lidar_points(&mut rng, &t_lc, &t_cb, 30, 0.0);
            let plane = fit_plane(&pts).unwrap();
            assert!(pts.iter().all(|p| plane.signed_distance(p).abs() < 1e-12));
            lid.push(plane);
        }
        let est = extrinsic_from_planes(&cam, &lid).unwrap();
        assert!(est.between(&t_lc).log().amax() < 1e-9);
        assert!(matches!(extrinsic_from_planes(&cam[..2], &lid[..2]), Err(PlaneError::Degenerate(_))));
        assert!(matches!(extrinsic_from_planes(&cam, &lid[..3]), Err(PlaneError::CountMismatch { .. })));
        let parallel = vec![cam[0]; 4];
        assert!(matches!(extrinsic_from_planes(&parallel, &[lid[0]; 4]), Err(PlaneError::Degenerate(_))));
    }

    #[test]
    fn error_cases() {
        let p = [Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 0.0, 1.0)];
        assert!(matches!(
            LidarBoardPlaneFactor::new(Key(0), Key(1), &p, 0.02),
            Err(PlaneError::TooFewPoints { found: 2 })
        ));
        let line: Vec<Vector3<f64>> = (0..10).map(|i| Vector3::new(i as f64, 2.0 * i as f64, 1.0)).collect();
        assert!(matches!(LidarBoardPlaneFactor::new(Key(0), Key(1), &line, 0.02), Err(PlaneError::Degenerate(_))));
        let same = vec![Vector3::new(1.0, 2.0, 3.0); 5];
        assert!(matches!(fit_plane(&same), Err(PlaneError::Degenerate(_))));
        let mut ok: Vec<Vector3<f64>> =
            vec![Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 0.0, 1.0), Vector3::new(0.0, 1.0, 1.0)];
        assert!(LidarBoardPlaneFactor::new(Key(0), Key(1), &ok, 0.02).is_ok());
        assert!(matches!(LidarBoardPlaneFactor::new(Key(0), Key(1), &ok, 0.0), Err(PlaneError::BadSigma(_))));
        assert!(matches!(LidarBoardPlaneFactor::new(Key(0), Key(1), &ok, f64::NAN), Err(PlaneError::BadSigma(_))));
        ok[1].y = f64::INFINITY;
        assert!(matches!(LidarBoardPlaneFactor::new(Key(0), Key(1), &ok, 0.02), Err(PlaneError::NonFinite(1))));
        let f = LidarBoardPlaneFactor::new(
            Key(0),
            Key(1),
            &line[..2].iter().chain(&[Vector3::new(0.0, 5.0, 1.0)]).copied().collect::<Vec<_>>(),
            0.1,
        )
        .unwrap();
        let mut r = [0.0; 3];
        let not_pose = rigcal_engine::Point3::new(0.0, 0.0, 0.0);
        assert!(matches!(
            f.evaluate(&[&SE3::identity(), &not_pose], &mut r, None),
            Err(FactorError::WrongVariableType { index: 1, .. })
        ));
    }
}
