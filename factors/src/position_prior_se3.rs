//! Position prior on an SE(3) pose (GTSAM's `GPSFactor` for a `Pose3`): a GPS fix, a total
//! station or a motion-capture marker measuring where a body's origin is.
//!
//! Residual (3, metres): `r = p − z`, with `T = (R, p)` the pose `T_world_body` and `z` the
//! measured position of the body origin in the world frame. Jacobian for the right perturbation
//! `T ← T · Exp([ω; v])`, which moves the origin by `R v` to first order and leaves it unmoved by
//! `ω`: `∂r/∂[ω; v] = [0, R]`. The noise model is the covariance of the fix (m², world axes).

use nalgebra::{DMatrixViewMut, Vector3};
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};

/// `p − z`; see the module documentation.
/// Why [`PositionPriorSE3::new`] refused its arguments.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PositionPriorError {
    /// The noise model is not 3-dimensional.
    #[error("a position prior needs a 3-dimensional noise model, got {0}")]
    NoiseDimension(usize),
    /// The measured position has a NaN or infinite coordinate.
    #[error("the measured position is not finite: {0:?}")]
    NotFinite(Vector3<f64>),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PositionPriorSE3 {
    #[serde(flatten)]
    core: FactorCore<[Key; 1]>,
    /// The measured position `z` (metres, world frame).
    pub measured: Vector3<f64>,
}

impl PositionPriorSE3 {
    /// A position prior on `key` (an SE(3) pose); `noise` must be 3-dimensional.
    pub fn new(key: Key, measured: Vector3<f64>, noise: NoiseModel) -> Result<Self, PositionPriorError> {
        if noise.dim() != 3 {
            return Err(PositionPriorError::NoiseDimension(noise.dim()));
        }
        if !measured.iter().all(|v| v.is_finite()) {
            return Err(PositionPriorError::NotFinite(measured));
        }
        Ok(Self { core: FactorCore::new([key], noise), measured })
    }
    rigcal_engine::impl_with_robust! {
        /// The same factor with a robust kernel (GPS outliers).
    }
}

#[typetag::serde]
impl Factor for PositionPriorSE3 {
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
        let t = variable_as::<SE3>(vars, 0)?;
        residual.copy_from_slice((t.translation - self.measured).as_slice());
        if let Some(mut j) = jacobian {
            j.fill(0.0);
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&t.rotation.matrix());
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
    fn jacobian_matches_central_differences_and_residual_is_the_offset() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..50 {
            let xi = Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { 2.0 } else { 10.0 });
            let t = SE3::exp(&xi);
            let z = Vector3::from_fn(|_, _| rng.random_range(-5.0..5.0));
            let f = PositionPriorSE3::new(Key(0), z, NoiseModel::isotropic(3, 0.5).unwrap()).unwrap();
            check_jacobians(&f, &[&t], 1e-6, 1e-7).unwrap();
            let mut r = [0.0; 3];
            f.evaluate(&[&t], &mut r, None).unwrap();
            assert!((Vector3::from(r) - (t.translation - z)).norm() < 1e-12);
        }
    }

    #[test]
    fn bad_noise_dimension_and_non_finite_position_are_errors() {
        let e = PositionPriorSE3::new(Key(0), Vector3::zeros(), NoiseModel::isotropic(6, 1.0).unwrap()).unwrap_err();
        assert_eq!(e, PositionPriorError::NoiseDimension(6));
        assert!(e.to_string().contains("3-dimensional"), "{e}");
        let e = PositionPriorSE3::new(Key(0), Vector3::new(f64::NAN, 0.0, 0.0), NoiseModel::isotropic(3, 1.0).unwrap())
            .unwrap_err();
        assert!(matches!(e, PositionPriorError::NotFinite(_)), "{e}");
        assert!(e.to_string().contains("not finite"), "{e}");
    }
}
