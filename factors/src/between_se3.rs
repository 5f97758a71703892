//! Relative-pose factor on SE(3) (odometry, loop closures, pose-graph edges).
//!
//! Measures `Z ≈ T_i⁻¹ T_j` (pose of frame j in frame i). Residual (6, `[ω; v]`, radians and
//! metres):
//!
//! ```text
//! e = Log(Z⁻¹ T_i⁻¹ T_j)                       (full SE(3) logarithm, as GTSAM's BetweenFactor)
//! ∂e/∂δ_j = Jr⁻¹(e)
//! ∂e/∂δ_i = −Jr⁻¹(e) · Ad(T_j⁻¹ T_i)
//! ```
//!
//! with right perturbations `T ← T · Exp(δ)`: perturbing `T_j` gives `E · Exp(δ)` and
//! `Log(E Exp(δ)) ≈ e + Jr⁻¹(e) δ`; perturbing `T_i` gives
//! `Z⁻¹ Exp(−δ) T_i⁻¹ T_j = E · Exp(−Ad(E⁻¹ Z⁻¹) δ)` with `E⁻¹ Z⁻¹ = T_j⁻¹ T_i`.
//! The noise model is the covariance of `e` (in g2o files, the information given for
//! `[t; q.vec]` reordered to `[ω; v]`).

use nalgebra::{DMatrixViewMut, Matrix6};
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// `Log(Z⁻¹ T_i⁻¹ T_j)`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BetweenSE3 {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
    /// The measured relative pose `Z = T_i⁻¹ T_j`.
    pub measured: SE3,
}

impl BetweenSE3 {
    /// A between factor from `i` to `j`.
    pub fn new(i: Key, j: Key, measured: SE3, noise: NoiseModel) -> Self {
        Self { core: FactorCore::new([i, j], noise), measured }
    }
    rigcal_engine::impl_with_robust!();
}

#[typetag::serde]
impl Factor for BetweenSE3 {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let ti = variable_as::<SE3>(vars, 0)?;
        let tj = variable_as::<SE3>(vars, 1)?;
        let tij = ti.between(tj);
        let e = self.measured.between(&tij).log();
        residual.copy_from_slice(e.as_slice());
        if let Some(mut jac) = jacobian {
            let jr_inv = SE3::right_jacobian_inv(&e);
            let ad: Matrix6<f64> = tij.inverse().adjoint();
            jac.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-jr_inv * ad));
            jac.fixed_view_mut::<6, 6>(0, 6).copy_from(&jr_inv);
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

    fn random_pose(rng: &mut StdRng, angle: f64) -> SE3 {
        let mut xi = Vector6::zeros();
        for k in 0..6 {
            xi[k] = rng.random_range(-1.0..1.0) * if k < 3 { angle } else { 3.0 };
        }
        SE3::exp(&xi)
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(7);
        for trial in 0..200 {
            let angle = [1e-7, 0.1, 1.0, 1.8][trial % 4];
            let ti = random_pose(&mut rng, 1.5);
            let tj = random_pose(&mut rng, 1.5);
            // Residuals from tiny to large (up to ~π-0.2 in rotation).
            let z = ti.between(&tj).compose(&random_pose(&mut rng, angle));
            let f = BetweenSE3::new(Key(0), Key(1), z, NoiseModel::unit(6));
            check_jacobians(&f, &[&ti, &tj], 1e-6, 1e-6).unwrap();
        }
    }

    #[test]
    fn zero_residual_at_the_measurement() {
        let mut rng = StdRng::seed_from_u64(1);
        let ti = random_pose(&mut rng, 1.0);
        let tj = random_pose(&mut rng, 1.0);
        let f = BetweenSE3::new(Key(0), Key(1), ti.between(&tj), NoiseModel::unit(6));
        let mut r = [1.0; 6];
        f.evaluate(&[&ti, &tj], &mut r, None).unwrap();
        assert!(r.iter().all(|x| x.abs() < 1e-12));
    }
}
