//! Target-based LiDAR–camera constraint measured along the LiDAR rays: the range error of each
//! board return to the board's plane.
//!
//! Same geometry and keys as [`crate::lidar_board_plane::LidarBoardPlaneFactor`] (`[T_lidar_camera,
//! T_camera_board]`, the board plane `z = 0` of the board frame, LiDAR points `p_k` in the LiDAR
//! frame), but the residual is the distance *along the ray* `d̂_k = p_k / |p_k|` from the point
//! to the plane, i.e. the error of the measured range:
//!
//! ```text
//! p_c = T_lidar_camera⁻¹ · p_k,   q = T_camera_board⁻¹ · p_c,   q_z = e_zᵀ q
//! d_c = R_lcᵀ d̂_k,                d_b = R_cbᵀ d_c,              r_k = q_z / d_b,z    (metres)
//! ∂r_k/∂δ = (∂q_z/∂δ · d_b,z − q_z · ∂d_b,z/∂δ) / d_b,z²
//! ∂q_z/∂δ_lc = e_zᵀ R_cbᵀ [p_c^, −I],   ∂d_b,z/∂δ_lc = e_zᵀ R_cbᵀ [d_c^, 0]
//! ∂q_z/∂δ_cb = e_zᵀ [q^, −I],           ∂d_b,z/∂δ_cb = e_zᵀ [d_b^, 0]
//! ```
//!
//! (right perturbations `T ← T · Exp([ω; v])`). Why: a LiDAR's noise is in the range, along
//! the ray. The perpendicular point-to-plane distance fitted by least squares (total least
//! squares) treats it as isotropic; on a board seen obliquely the noise's in-plane component is
//! correlated with its perpendicular one, which tilts the fitted plane by about
//! `σ² sin θ cos θ / (L²/12)` radians (`θ` the incidence angle, `L` the board's side): 0.4° for
//! σ = 2 cm on a 0.56 m board at 45°. The range residual has exactly the measurement's noise,
//! `σ` metres, and no such bias.
//!
//! The residual is undefined when a ray runs (nearly) parallel to the board,
//! `|d_b,z| < MIN_INCIDENCE_COS`. Validation: at least 3 finite, non-zero points that span a
//! plane, and a finite positive `σ`.

use crate::lidar_board_plane::{BoardGeometry, LidarBoardPlaneFactor, PlaneError};
use nalgebra::{DMatrixViewMut, Vector3};
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{Factor, FactorError, Key, Variable};
use serde::{Deserialize, Serialize};

/// Smallest `|cos|` of the angle between a ray and the board normal for which the range
/// residual is defined (rays within ~2.9° of the plane are rejected).
pub const MIN_INCIDENCE_COS: f64 = 0.05;

/// Range errors of LiDAR board returns; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LidarBoardRangeFactor {
    /// The same keys, points, noise (`σ` on each range) and kernel as the plane factor: only
    /// the residual differs.
    board: LidarBoardPlaneFactor,
}

impl LidarBoardRangeFactor {
    /// Keys `[T_lidar_camera, T_camera_board]`; `points` in the LiDAR frame (at least 3, not
    /// collinear, none at the origin); `range_sigma` metres on each range.
    pub fn new(
        lidar_camera: Key,
        camera_board: Key,
        points: &[Vector3<f64>],
        range_sigma: f64,
    ) -> Result<Self, PlaneError> {
        // The plane factor's validation (count, finiteness, collinearity, sigma).
        let board = LidarBoardPlaneFactor::new(lidar_camera, camera_board, points, range_sigma)?;
        if let Some(k) = points.iter().position(|p| p.norm() < 1e-9) {
            return Err(PlaneError::Degenerate(format!("point {k} is at the sensor origin (no ray direction)")));
        }
        Ok(Self { board })
    }

    rigcal_engine::impl_with_robust! {
        /// The same factor with a robust kernel (on the whole set's squared error).
        board.core
    }

    /// The LiDAR points on the board (LiDAR frame, metres).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.board.points
    }
}

#[typetag::serde]
impl Factor for LidarBoardRangeFactor {
    rigcal_engine::impl_factor_core!(board.core);
    fn residual_dim(&self) -> usize {
        self.board.residual_dim()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        mut jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let g = BoardGeometry::new(vars)?;
        let ez_rcbt = g.ez_rcbt;
        for (k, p) in self.points().iter().enumerate() {
            let (p_c, q) = g.camera_and_board(p);
            let d_c = g.r_lc_t * p.normalize();
            let d_b = g.r_cb_t * d_c;
            if d_b.z.abs() < MIN_INCIDENCE_COS {
                return Err(FactorError::Undefined(format!(
                    "ray {k} runs within {:.1}° of the board plane",
                    d_b.z.abs().asin().to_degrees()
                )));
            }
            let r = q.z / d_b.z;
            residual[k] = r;
            if let Some(jac) = jacobian.as_mut() {
                let inv = 1.0 / d_b.z;
                // Extrinsic: rotation and translation.
                let dq_rot = ez_rcbt * hat(&p_c);
                let dd_rot = ez_rcbt * hat(&d_c);
                for c in 0..3 {
                    jac[(k, c)] = (dq_rot[c] - r * dd_rot[c]) * inv;
                    jac[(k, 3 + c)] = -ez_rcbt[c] * inv;
                }
                // Board pose: row z of q^ is (−q_y, q_x, 0), of d_b^ is (−d_b,y, d_b,x, 0).
                jac[(k, 6)] = (-q.y + r * d_b.y) * inv;
                jac[(k, 7)] = (q.x - r * d_b.x) * inv;
                jac[(k, 8)] = 0.0;
                jac[(k, 9)] = 0.0;
                jac[(k, 10)] = 0.0;
                jac[(k, 11)] = -inv;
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
    use rigcal_engine::{SE3, SO3};

    /// Board returns: rays from the LiDAR origin to board points, with range noise.
    fn returns(rng: &mut StdRng, t_lc: &SE3, t_cb: &SE3, n: usize, sigma: f64) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                let b = Vector3::new(rng.random_range(0.0..0.6), rng.random_range(0.0..0.5), 0.0);
                let p = t_lc.act(&t_cb.act(&b));
                p + p.normalize() * sigma * rng.random_range(-1.0..1.0)
            })
            .collect()
    }

    fn board_in_front(rng: &mut StdRng) -> SE3 {
        SE3::new(
            SO3::exp(&Vector3::new(
                rng.random_range(-0.8..0.8),
                rng.random_range(-0.8..0.8),
                rng.random_range(-3.0..3.0),
            )),
            Vector3::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5), rng.random_range(1.5..4.0)),
        )
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(31);
        for _ in 0..200 {
            let t_lc = SE3::exp(&Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { 0.5 } else { 0.3 }));
            let t_cb = board_in_front(&mut rng);
            let pts = returns(&mut rng, &t_lc, &t_cb, 7, 0.1);
            let f = LidarBoardRangeFactor::new(Key(0), Key(1), &pts, 0.02).unwrap();
            // Evaluate away from the truth too.
            let moved = t_cb.compose(&SE3::exp(&Vector6::new(0.05, -0.03, 0.1, 0.02, 0.01, 0.05)));
            check_jacobians(&f, &[&t_lc, &moved], 1e-6, 1e-6).unwrap();
        }
    }

    #[test]
    fn the_residual_is_the_range_error() {
        let mut rng = StdRng::seed_from_u64(32);
        let t_lc = SE3::exp(&Vector6::new(0.1, -0.2, 0.05, 0.04, 0.06, 0.12));
        let t_cb = board_in_front(&mut rng);
        let exact = returns(&mut rng, &t_lc, &t_cb, 20, 0.0);
        let shifted: Vec<Vector3<f64>> = exact.iter().map(|p| p + p.normalize() * 0.03).collect();
        let f = LidarBoardRangeFactor::new(Key(0), Key(1), &shifted, 0.02).unwrap();
        let mut r = vec![0.0; 20];
        f.evaluate(&[&t_lc, &t_cb], &mut r, None).unwrap();
        // The sign follows the board normal's orientation; the magnitude is the range error.
        assert!(r.iter().all(|x| (x.abs() - 0.03).abs() < 1e-9), "{r:?}");
        let boxed: Box<dyn Factor> = Box::new(f);
        let back: Box<dyn Factor> = serde_json::from_str(&serde_json::to_string(&boxed).unwrap()).unwrap();
        let mut r2 = vec![0.0; 20];
        back.evaluate(&[&t_lc, &t_cb], &mut r2, None).unwrap();
        assert_eq!(r, r2);
        // Errors.
        assert!(LidarBoardRangeFactor::new(Key(0), Key(1), &exact[..2], 0.02).is_err());
        let mut with_origin = exact.clone();
        with_origin[3] = Vector3::zeros();
        assert!(matches!(
            LidarBoardRangeFactor::new(Key(0), Key(1), &with_origin, 0.02),
            Err(PlaneError::Degenerate(_))
        ));
        assert!(LidarBoardRangeFactor::new(Key(0), Key(1), &exact, -1.0).is_err());
        // Rays in the board's plane: the plane y = 0 of the LiDAR frame contains the rays to
        // points on it.
        let edge_on = SE3::new(SO3::exp(&Vector3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.0)), Vector3::zeros());
        assert!((edge_on.rotation.act(&Vector3::z()) - Vector3::y()).norm() < 1e-12);
        let in_plane = [Vector3::new(1.0, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.5), Vector3::new(3.0, 0.0, -0.5)];
        let f = LidarBoardRangeFactor::new(Key(0), Key(1), &in_plane, 0.02).unwrap();
        let mut r = vec![0.0; 3];
        assert!(matches!(f.evaluate(&[&SE3::identity(), &edge_on], &mut r, None), Err(FactorError::Undefined(_))));
    }
}
