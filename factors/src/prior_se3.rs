//! Absolute-pose prior on SE(3).
//!
//! Residual (6, `[ω; v]`): `e = Log(Z⁻¹ T)`, Jacobian `∂e/∂δ = Jr⁻¹(e)` (right perturbation
//! `T ← T · Exp(δ)` gives `Log(E · Exp(δ)) ≈ e + Jr⁻¹(e) δ`). The noise model is the
//! covariance of the pose in its own tangent space (`[ω; v]`, radians and metres).

use nalgebra::DMatrixViewMut;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// `Log(Z⁻¹ T)`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PriorSE3 {
    #[serde(flatten)]
    core: FactorCore<[Key; 1]>,
    /// The prior mean `Z`.
    pub measured: SE3,
}

impl PriorSE3 {
    /// A prior on `key`.
    pub fn new(key: Key, measured: SE3, noise: NoiseModel) -> Self {
        Self { core: FactorCore::new([key], noise), measured }
    }
    rigcal_engine::impl_with_robust!();
}

#[typetag::serde]
impl Factor for PriorSE3 {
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
        let t = variable_as::<SE3>(vars, 0)?;
        let e = self.measured.between(t).log();
        residual.copy_from_slice(e.as_slice());
        if let Some(mut jac) = jacobian {
            jac.fixed_view_mut::<6, 6>(0, 0).copy_from(&SE3::right_jacobian_inv(&e));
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

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..200 {
            let mut a = Vector6::zeros();
            let mut b = Vector6::zeros();
            for k in 0..6 {
                a[k] = rng.random_range(-1.5..1.5);
                b[k] = rng.random_range(-1.5..1.5);
            }
            let f = PriorSE3::new(Key(3), SE3::exp(&a), NoiseModel::unit(6));
            check_jacobians(&f, &[&SE3::exp(&b)], 1e-6, 1e-6).unwrap();
        }
    }
}
