//! The [`Factor`] trait: one term `0.5 ρ(‖W r(x_1..x_k)‖²)` of the cost.
//!
//! A factor names its variables ([`Factor::keys`]), the dimension `m` of its residual, its noise
//! model `W` and optional robust kernel `ρ`. [`Factor::evaluate`] computes the *unwhitened*
//! residual `r` and, when asked, its Jacobian with respect to the right perturbation of each
//! variable, `∂ r(x_1, .., x_i ⊕ δ, ..) / ∂δ` at `δ = 0`, as one `m × Σ dim(x_i)` column-major
//! matrix whose column blocks follow the order of the keys. The engine whitens, applies the
//! robust kernel and assembles the normal equations; a factor does nothing else.
//!
//! New factors are one file each (in `rigcal-factors`), registered for serialization by
//! `#[typetag::serde]` on their `impl Factor`; most hold a [`crate::FactorCore`] and take
//! `keys`, `noise_model` and `robust_kernel` from it with [`crate::impl_factor_core!`]. A factor without analytic Jacobians may call
//! [`crate::numeric::central_difference_jacobian`] from `evaluate`; the built-in factors are
//! analytic and their tests compare them with it ([`crate::numeric::check_jacobians`]).

use crate::key::Key;
use crate::noise::NoiseModel;
use crate::robust::RobustKernel;
use crate::variable::Variable;
use nalgebra::DMatrixViewMut;
use std::any::Any;
use std::fmt::Debug;
use thiserror::Error;

/// Why a factor could not be evaluated.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FactorError {
    /// Variable `index` (position in `keys()`) has the wrong type.
    #[error("variable {index} of the factor has type {found}, expected {expected}")]
    WrongVariableType {
        /// Position in the factor's keys.
        index: usize,
        /// Expected type.
        expected: &'static str,
        /// What was found (its Debug name).
        found: String,
    },
    /// The residual cannot be computed at this point (e.g. a point behind a camera).
    #[error("residual undefined: {0}")]
    Undefined(String),
}

/// Access to a factor's concrete type (implemented for every `'static` type).
pub trait AsAny {
    /// `self` as `&dyn Any`, for downcasting a `dyn Factor`.
    fn as_any(&self) -> &dyn Any;
}

impl<T: Any> AsAny for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// One term of the cost. See the module documentation.
#[typetag::serde(tag = "type")]
pub trait Factor: Send + Sync + Debug + AsAny {
    /// The variables this factor depends on, in the order of the Jacobian column blocks.
    fn keys(&self) -> &[Key];
    /// Dimension of the residual.
    fn residual_dim(&self) -> usize;
    /// The noise model whitening the residual.
    fn noise_model(&self) -> &NoiseModel;
    /// An optional robust kernel on the whitened squared norm.
    fn robust_kernel(&self) -> Option<&RobustKernel> {
        None
    }
    /// Computes the unwhitened residual into `residual` (`len == residual_dim()`) and, if
    /// `jacobian` is given, the `residual_dim × Σ dim` Jacobian (column blocks in key order).
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError>;
    /// A short human-readable type name (for error messages and reports).
    fn type_name(&self) -> &'static str {
        std::any::type_name::<Self>().rsplit("::").next().unwrap_or("factor")
    }
}

/// Downcasts a factor to its concrete type.
pub fn factor_as<T: Factor + 'static>(f: &dyn Factor) -> Option<&T> {
    f.as_any().downcast_ref::<T>()
}

/// Downcasts variable `index` of a factor, or returns [`FactorError::WrongVariableType`].
pub fn variable_as<'a, T: Variable>(vars: &[&'a dyn Variable], index: usize) -> Result<&'a T, FactorError> {
    crate::variable::downcast::<T>(vars[index]).ok_or_else(|| FactorError::WrongVariableType {
        index,
        expected: std::any::type_name::<T>().rsplit("::").next().unwrap_or("?"),
        found: format!("{:?}", vars[index]).chars().take(40).collect(),
    })
}

/// The value of a one-dimensional [`crate::VectorVariable`] (a scale, a time offset) at
/// position `index` of a factor's variables; `what` names it in the error.
pub fn scalar_as(vars: &[&dyn Variable], index: usize, what: &str) -> Result<f64, FactorError> {
    let v = variable_as::<crate::variable::VectorVariable>(vars, index)?;
    if v.0.len() != 1 {
        return Err(FactorError::Undefined(format!("{what} variable has dimension {}, expected 1", v.0.len())));
    }
    Ok(v.0[0])
}

/// Whitens an unwhitened residual of `factor` in place and returns its cost
/// `0.5 ρ(‖W r‖²)` (`0.5 ‖W r‖²` without a robust kernel); `+∞` if it is not finite. The one
/// definition of a factor's cost, used by every evaluation of the objective.
pub fn whitened_cost(factor: &dyn Factor, residual: &mut [f64]) -> f64 {
    factor.noise_model().whiten(residual);
    let s: f64 = residual.iter().map(|x| x * x).sum();
    let c = match factor.robust_kernel() {
        Some(k) => 0.5 * k.evaluate(s)[0],
        None => 0.5 * s,
    };
    if c.is_finite() {
        c
    } else {
        f64::INFINITY
    }
}
