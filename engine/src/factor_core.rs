//! [`FactorCore`]: the part every factor has, its keys, noise model and optional robust kernel.
//!
//! A factor holds a `FactorCore` next to its own data (measurement, camera, preintegration...)
//! and gets the three [`Factor`](crate::Factor) methods that only read it, `keys`,
//! `noise_model` and `robust_kernel`, from [`impl_factor_core!`](crate::impl_factor_core); its
//! builder `with_robust` from [`impl_with_robust!`](crate::impl_with_robust). What is left in the
//! factor's file is its math: the residual, its Jacobians and their doc comment.
//!
//! ```
//! use nalgebra::DMatrixViewMut;
//! use rigcal_engine::factor::variable_as;
//! use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Variable, VectorVariable};
//! use serde::{Deserialize, Serialize};
//!
//! /// `x − z` on a 1-dimensional vector variable.
//! #[derive(Clone, Debug, Serialize, Deserialize)]
//! pub struct ScalarPrior {
//!     #[serde(flatten)]
//!     core: FactorCore<[Key; 1]>,
//!     measured: f64,
//! }
//!
//! impl ScalarPrior {
//!     pub fn new(key: Key, measured: f64, noise: NoiseModel) -> Self {
//!         Self { core: FactorCore::new([key], noise), measured }
//!     }
//!     rigcal_engine::impl_with_robust!();
//! }
//!
//! #[typetag::serde]
//! impl Factor for ScalarPrior {
//!     rigcal_engine::impl_factor_core!();
//!     fn residual_dim(&self) -> usize {
//!         1
//!     }
//!     fn evaluate(
//!         &self,
//!         vars: &[&dyn Variable],
//!         residual: &mut [f64],
//!         jacobian: Option<DMatrixViewMut<'_, f64>>,
//!     ) -> Result<(), FactorError> {
//!         residual[0] = variable_as::<VectorVariable>(vars, 0)?.0[0] - self.measured;
//!         if let Some(mut j) = jacobian {
//!             j[(0, 0)] = 1.0;
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let f = ScalarPrior::new(Key(3), 2.0, NoiseModel::unit(1)).with_robust(rigcal_engine::RobustKernel::Huber(1.0));
//! assert_eq!(f.keys(), &[Key(3)]);
//! assert!(f.robust_kernel().is_some());
//! // The core's fields sit at the factor's top level in the serialized form.
//! let json = serde_json::to_value(&f).unwrap();
//! assert!(json.get("keys").is_some() && json.get("noise").is_some() && json.get("robust").is_some());
//! ```
//!
//! Serialized form: with `#[serde(flatten)]` the core adds the fields `keys`, `noise` and
//! (only when a kernel is set) `robust` at the top level of the factor, the layout the factors
//! had when each declared those fields itself. `K` is the type of the keys: a fixed-size array
//! `[Key; N]` for a factor with a fixed number of variables (deserialization then refuses any
//! other count, as before), `Vec<Key>` for a variable number.
//!
//! A factor may still implement `keys`, `noise_model` and `robust_kernel` by hand (the engine's
//! own [`VariablePrior`](crate::VariablePrior) and [`MarginalPrior`](crate::MarginalPrior) do):
//! the core and the macros are a convenience, not part of the [`Factor`](crate::Factor) trait.

use crate::key::Key;
use crate::noise::NoiseModel;
use crate::robust::RobustKernel;
use serde::{Deserialize, Serialize};

/// The keys, noise model and optional robust kernel of a factor; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FactorCore<K = Vec<Key>> {
    /// The variables of the factor, in the order of its Jacobian column blocks.
    pub keys: K,
    /// The noise model whitening the residual.
    pub noise: NoiseModel,
    /// The robust kernel on the whitened squared norm, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustKernel>,
}

impl<K: AsRef<[Key]>> FactorCore<K> {
    /// Keys and noise model, no robust kernel.
    pub fn new(keys: K, noise: NoiseModel) -> Self {
        Self { keys, noise, robust: None }
    }

    /// The same core with the robust kernel `kernel`.
    pub fn with_robust(mut self, kernel: RobustKernel) -> Self {
        self.robust = Some(kernel);
        self
    }

    /// The keys as a slice.
    pub fn keys(&self) -> &[Key] {
        self.keys.as_ref()
    }

    /// The noise model.
    pub fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }

    /// The robust kernel, if any.
    pub fn robust_kernel(&self) -> Option<&RobustKernel> {
        self.robust.as_ref()
    }
}

/// Inside an `impl Factor for T` block: `keys`, `noise_model` and `robust_kernel` read from the
/// [`FactorCore`] in field `core` of `T` (or in the field path given, e.g.
/// `impl_factor_core!(board.core)`).
#[macro_export]
macro_rules! impl_factor_core {
    () => {
        $crate::impl_factor_core!(core);
    };
    ($($field:ident).+) => {
        fn keys(&self) -> &[$crate::Key] {
            self.$($field).+.keys()
        }
        fn noise_model(&self) -> &$crate::NoiseModel {
            self.$($field).+.noise_model()
        }
        fn robust_kernel(&self) -> ::core::option::Option<&$crate::RobustKernel> {
            self.$($field).+.robust_kernel()
        }
    };
}

/// Inside an inherent `impl T` block: the builder `pub fn with_robust(self, kernel) -> Self`
/// setting the robust kernel of the [`FactorCore`] in field `core` (or in the field path given).
/// Doc comments written before the optional field path replace the default one.
#[macro_export]
macro_rules! impl_with_robust {
    (@emit [$(#[$attr:meta])+] []) => {
        $crate::impl_with_robust!(@emit [$(#[$attr])+] [core]);
    };
    (@emit [$(#[$attr:meta])+] [$($field:ident).+]) => {
        $(#[$attr])+
        pub fn with_robust(mut self, kernel: $crate::RobustKernel) -> Self {
            self.$($field).+.robust = ::core::option::Option::Some(kernel);
            self
        }
    };
    ($($field:ident).*) => {
        $crate::impl_with_robust!(@emit [#[doc = "The same factor with a robust kernel."]] [$($field).*]);
    };
    ($(#[$attr:meta])+ $($field:ident).*) => {
        $crate::impl_with_robust!(@emit [$(#[$attr])+] [$($field).*]);
    };
}
