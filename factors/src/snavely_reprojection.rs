//! Reprojection of a landmark into a Bundler / BAL camera ([`SnavelyCamera`]).
//!
//! Keys `[camera (SnavelyCamera, 9), landmark (Point3, world frame)]`; residual (2, pixels):
//!
//! ```text
//! P = R X + t,  p = −P_xy / P_z,  ρ = |p|²,  d = 1 + k1 ρ + k2 ρ²
//! r = f d p − uv
//! ```
//!
//! Jacobians (right perturbation `R ← R Exp(δω)`, so `∂P/∂δω = −R [X]×`; `∂P/∂t = I`;
//! `∂P/∂X = R`):
//!
//! ```text
//! ∂p/∂P   = −[1/P_z, 0, −P_x/P_z²; 0, 1/P_z, −P_y/P_z²]
//! ∂r/∂p   = f (d I + 2 (k1 + 2 k2 ρ) p pᵀ)
//! ∂r/∂f   = d p,   ∂r/∂k1 = f ρ p,   ∂r/∂k2 = f ρ² p
//! ```
//!
//! Noise: isotropic in pixels (BAL problems use σ = 1 px, so the cost is half the sum of
//! squared reprojection errors, Ceres's and GTSAM's convention). A point with `P_z = 0`
//! cannot be projected: the factor returns [`FactorError::Undefined`] and the step that led
//! there is rejected. (BAL's model has the camera looking down −z; points "behind" it, with
//! `P_z > 0`, are projected as the model says, as Ceres and GTSAM do.)

use crate::snavely_camera::SnavelyCamera;
use nalgebra::{DMatrixViewMut, Matrix2x3, Matrix3, Vector2};
use rigcal_engine::factor::variable_as;
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Point3, Variable};
use serde::{Deserialize, Serialize};

/// Pixel observation of a landmark by a Snavely camera; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SnavelyReprojection {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
    /// Observed pixel (origin at the image centre, y up).
    pub observed: Vector2<f64>,
}

impl SnavelyReprojection {
    /// Observation `observed` of landmark `point` by `camera`, with pixel noise `noise`.
    pub fn new(camera: Key, point: Key, observed: Vector2<f64>, noise: NoiseModel) -> Self {
        Self { core: FactorCore::new([camera, point], noise), observed }
    }
    rigcal_engine::impl_with_robust!();
}

#[typetag::serde]
impl Factor for SnavelyReprojection {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        2
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let cam = variable_as::<SnavelyCamera>(vars, 0)?;
        let x = variable_as::<Point3>(vars, 1)?.0;
        let r: Matrix3<f64> = cam.rotation.matrix();
        let pc = r * x + cam.translation;
        if pc.z.abs() < 1e-12 || !pc.z.is_finite() {
            return Err(FactorError::Undefined(format!("landmark at depth {:e} in the camera", pc.z)));
        }
        let iz = 1.0 / pc.z;
        let p = Vector2::new(-pc.x * iz, -pc.y * iz);
        let rho = p.norm_squared();
        let d = 1.0 + cam.k1 * rho + cam.k2 * rho * rho;
        let pred = cam.focal * d * p;
        residual[0] = pred.x - self.observed.x;
        residual[1] = pred.y - self.observed.y;
        if let Some(mut jac) = jacobian {
            let dp_dp3 = Matrix2x3::new(-iz, 0.0, pc.x * iz * iz, 0.0, -iz, pc.y * iz * iz);
            let dr_dp = cam.focal
                * (nalgebra::Matrix2::identity() * d + 2.0 * (cam.k1 + 2.0 * cam.k2 * rho) * p * p.transpose());
            let dr_dp3 = dr_dp * dp_dp3;
            jac.fixed_view_mut::<2, 3>(0, 0).copy_from(&(-dr_dp3 * r * hat(&x)));
            jac.fixed_view_mut::<2, 3>(0, 3).copy_from(&dr_dp3);
            jac.fixed_view_mut::<2, 1>(0, 6).copy_from(&(d * p));
            jac.fixed_view_mut::<2, 1>(0, 7).copy_from(&(cam.focal * rho * p));
            jac.fixed_view_mut::<2, 1>(0, 8).copy_from(&(cam.focal * rho * rho * p));
            jac.fixed_view_mut::<2, 3>(0, 9).copy_from(&(dr_dp3 * r));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..200 {
            let mut p = [0.0; 9];
            for v in p.iter_mut().take(3) {
                *v = rng.random_range(-2.5..2.5);
            }
            for v in p.iter_mut().skip(3).take(3) {
                *v = rng.random_range(-1.0..1.0);
            }
            p[6] = rng.random_range(300.0..900.0);
            p[7] = rng.random_range(-0.3..0.3);
            p[8] = rng.random_range(-0.1..0.1);
            let cam = SnavelyCamera::from_bal(&p);
            // A point in front of the camera (P_z < 0), |p| up to ~0.6.
            let pc =
                Vector3::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0), rng.random_range(-8.0..-5.0));
            let x = Point3(cam.rotation.inverse().act(&(pc - cam.translation)));
            let f = SnavelyReprojection::new(Key(0), Key(1), Vector2::new(10.0, -5.0), NoiseModel::unit(2));
            check_jacobians(&f, &[&cam, &x], 1e-6, 1e-5).unwrap();
        }
    }

    #[test]
    fn projects_as_the_bal_model_says() {
        // R = I, t = 0, f = 2, k1 = 0.5, k2 = 0.25; X = (1, 2, −4): p = (0.25, 0.5), ρ = 0.3125.
        let cam = SnavelyCamera::from_bal(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.5, 0.25]);
        let f = SnavelyReprojection::new(Key(0), Key(1), Vector2::zeros(), NoiseModel::unit(2));
        let mut r = [0.0; 2];
        f.evaluate(&[&cam, &Point3::new(1.0, 2.0, -4.0)], &mut r, None).unwrap();
        let d = 1.0 + 0.5 * 0.3125 + 0.25 * 0.3125 * 0.3125;
        assert!((r[0] - 2.0 * d * 0.25).abs() < 1e-14 && (r[1] - 2.0 * d * 0.5).abs() < 1e-14, "{r:?}");
        let err = f.evaluate(&[&cam, &Point3::new(1.0, 2.0, 0.0)], &mut r, None).unwrap_err();
        assert!(matches!(err, FactorError::Undefined(_)));
    }
}
