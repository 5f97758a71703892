//! Relative-pose factor on SE(2) (2D pose graphs).
//!
//! Measures `Z ≈ T_i⁻¹ T_j`. Residual (3, `[ω; vx; vy]`, radians and metres):
//!
//! ```text
//! e = Log(Z⁻¹ T_i⁻¹ T_j)                       (full SE(2) logarithm, as GTSAM 4.3's Pose2)
//! ∂e/∂δ_j = Jr⁻¹(e),   ∂e/∂δ_i = −Jr⁻¹(e) · Ad(T_j⁻¹ T_i)
//! ```
//!
//! (derivation as for [`crate::between_se3`]). g2o's `EDGE_SE2` information, given in
//! `[x, y, θ]` order, is reordered to `[θ, x, y]`.

use nalgebra::{DMatrixViewMut, Matrix3};
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE2};
use serde::{Deserialize, Serialize};

/// `Log(Z⁻¹ T_i⁻¹ T_j)` on SE(2); see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BetweenSE2 {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
    /// The measured relative pose.
    pub measured: SE2,
}

impl BetweenSE2 {
    /// A between factor from `i` to `j`.
    pub fn new(i: Key, j: Key, measured: SE2, noise: NoiseModel) -> Self {
        Self { core: FactorCore::new([i, j], noise), measured }
    }
    rigcal_engine::impl_with_robust!();
}

#[typetag::serde]
impl Factor for BetweenSE2 {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let ti = variable_as::<SE2>(vars, 0)?;
        let tj = variable_as::<SE2>(vars, 1)?;
        let tij = ti.between(tj);
        let e = self.measured.between(&tij).log();
        residual.copy_from_slice(e.as_slice());
        if let Some(mut jac) = jacobian {
            let jr_inv = SE2::right_jacobian_inv(&e);
            let ad: Matrix3<f64> = tij.inverse().adjoint();
            jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-jr_inv * ad));
            jac.fixed_view_mut::<3, 3>(0, 3).copy_from(&jr_inv);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(11);
        let pose = |rng: &mut StdRng| {
            SE2::new(
                rng.random_range(-3.1..3.1),
                Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)),
            )
        };
        for _ in 0..300 {
            let ti = pose(&mut rng);
            let tj = pose(&mut rng);
            let z = pose(&mut rng);
            let f = BetweenSE2::new(Key(0), Key(1), z, NoiseModel::unit(3));
            check_jacobians(&f, &[&ti, &tj], 1e-6, 1e-6).unwrap();
        }
    }
}
