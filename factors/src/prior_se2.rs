//! Absolute-pose prior on SE(2): `e = Log(Z⁻¹ T)` (`[ω; vx; vy]`), `∂e/∂δ = Jr⁻¹(e)`.

use nalgebra::DMatrixViewMut;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE2};
use serde::{Deserialize, Serialize};

/// `Log(Z⁻¹ T)` on SE(2).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PriorSE2 {
    #[serde(flatten)]
    core: FactorCore<[Key; 1]>,
    /// The prior mean.
    pub measured: SE2,
}

impl PriorSE2 {
    /// A prior on `key`.
    pub fn new(key: Key, measured: SE2, noise: NoiseModel) -> Self {
        Self { core: FactorCore::new([key], noise), measured }
    }
}

#[typetag::serde]
impl Factor for PriorSE2 {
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
        let t = variable_as::<SE2>(vars, 0)?;
        let e = self.measured.between(t).log();
        residual.copy_from_slice(e.as_slice());
        if let Some(mut jac) = jacobian {
            jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&SE2::right_jacobian_inv(&e));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use rigcal_engine::numeric::check_jacobians;

    #[test]
    fn jacobians_match_central_differences() {
        for k in 0..50 {
            let a = SE2::new(0.06 * k as f64 - 1.5, Vector2::new(1.0, -2.0));
            let b = SE2::new(-0.05 * k as f64 + 1.0, Vector2::new(0.3 * k as f64, 2.0));
            let f = PriorSE2::new(Key(0), a, NoiseModel::unit(3));
            check_jacobians(&f, &[&b], 1e-6, 1e-6).unwrap();
        }
    }
}
